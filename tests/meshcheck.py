"""Checks of a finished run's moving mesh, for the tests of real runs: checkMesh at the
extreme plate positions, and the bed, which must not move (docs/design.md, "The OpenFOAM
case": frozenPointsZone plus a constrained displacement)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import SolverError
from pipeline.foam import logs
from pipeline.foam.foamcase import FoamCase
from pipeline.foam.tools import run_tool

EXTREMES = (("T/4", 0.25), ("3T/4", 0.75))  # plate at +A and at -A


def check_mesh_at_extremes(case_dir: Path) -> dict[str, dict[str, Any]]:
    """`checkMesh -time` at T/4 (plate at +A) and 3T/4 (plate at -A).

    Returns {"T/4": {...}, "3T/4": {...}}, each with `time` [s], `ok` (checkMesh printed
    "Mesh OK."), `max_non_orthogonality` [degrees] and `max_skewness` [-].
    """
    case = FoamCase(case_dir)
    params = case.record["parameters"]
    period = 1.0 / params["frequency"]
    out: dict[str, dict[str, Any]] = {}
    for label, q in EXTREMES:
        name = case.time_near(q * period, 0.5 * params["deltaT"]).path.name
        log = f"log.checkMesh-{label.replace('/', '_')}"
        run_tool(case.path, ["checkMesh", "-time", name], log=log)
        text = (case.path / log).read_text(errors="replace")
        out[label] = {"time": float(name), **logs.check_mesh_summary(text)}
    return out


def bed_displacement(case_dir: Path) -> float:
    """Largest |displacement| [m] of the bed points (y <= 0) over every written time."""
    case = FoamCase(case_dir)
    rest = case.points()
    bed = rest[:, 1] <= 0.0
    moved = case.moved_points()
    if not moved:
        raise SolverError(f"{case.path}: no moved points in any written time; has it run?")
    largest = 0.0
    for _, points in moved:
        largest = max(largest, float(np.max(np.linalg.norm(points[bed] - rest[bed], axis=1))))
    return largest

"""Read the sets the case samples every time step (postProcessing/bedSampling/<time>/*_p.xy).

Each set is a line of points; OpenFOAM writes one raw file per set and time, two columns
(coordinate along the set, kinematic p). Multiply by rho for pascals.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import HeapfoamError

Array = NDArray[np.float64]
SAMPLE_DIR = Path("postProcessing") / "bedSampling"
SETS = ("bedSurface", "bedDepth", "bedLine1", "bedLine2", "bedLine3", "bedLine4")


@dataclass(frozen=True)
class SampledSet:
    name: str
    coord: Array  # position along the set [m]
    time: Array  # [s]
    p: Array  # kinematic pressure [m^2/s^2], shape (time, coord)


def sample_times(case: Path) -> list[tuple[float, Path]]:
    """Sampled time folders in time order."""
    root = Path(case) / SAMPLE_DIR
    if not root.is_dir():
        return []
    found = []
    for d in root.iterdir():
        try:
            found.append((float(d.name), d))
        except ValueError:
            continue
    return sorted(found)


def read_set(case: Path, name: str, *, since: float = -np.inf) -> SampledSet:
    """One set at every sampled time (from `since` on)."""
    times, rows, coord = [], [], None
    for t, folder in sample_times(case):
        if t < since:
            continue
        path = folder / f"{name}_p.xy"
        if not path.is_file():
            continue  # a time step cut short by an interruption
        data = np.loadtxt(path, ndmin=2)
        if coord is None:
            coord = data[:, 0]
        if data.shape[0] != coord.size:
            continue
        times.append(t)
        rows.append(data[:, 1])
    if coord is None:
        raise HeapfoamError(f"{case}: no sampled set {name!r} under {SAMPLE_DIR}; has it run?")
    return SampledSet(name, coord, np.array(times), np.array(rows))

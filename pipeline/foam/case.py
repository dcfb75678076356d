"""Generate the OpenFOAM case of a scene from the runnable template `foam_templates/plate-bed`.

Every number of the case lives in one file, `<case>/parameters`, which every dictionary of
the template `#include`s. This module computes those numbers from a validated `Scene` and
writes them with PyFoam; it also writes `<case>/case.json` (the resolved scene, the level and
the parameters) so that a changed scene is detectable.

Mesh layout (see the template README): x levels 0, W, L; y levels -D, 0, H, H + t_p, H_w.
With n cells across the plate half-width (the mesh level's MESH_LEVELS entry) and dx = W / n:

* 0 < x < W: n cells graded towards the plate edge, `EDGE_EXPANSION` times finer at x = W
  than at x = 0. The bed pressure under the plate is set, up to a nearly uniform offset, by
  the flow round the plate edge; a uniform x spacing converges only to first order there and
  costs cells where the squeeze flow is smooth (measured: docs/results/cfd.md);
* W < x < L: geometric, from the edge cell up to `OUTER_LAST` dx at the side wall;
* the cells against the bed surface, both plate faces and in the plate row are
  <= h_w = `WALL_FRACTION` dx; the gap is graded from both walls to `GAP_EXPANSION` h_w in its
  middle; the bed and the water above the plate grow away from the bed surface and the plate.

A flexible plate (`[plate] kind = "flexible"`) bends: its patch moves by y = w(x) sin(omega t),
w = `pipeline.plate.deflection`. The overlay `foam_templates/plate-bed-flexible` replaces the
plate's `oscillatingDisplacement` by `timeVaryingMappedFixedValue` (mapMethod nearest), and
`generate` tabulates the motion in `constant/boundaryData/plate`: `points` = the plate patch
points as blockMesh places them, one folder per time step t_n = n deltaT, 0 <= t_n <= endTime,
each with the `pointDisplacement` of every point. The table's linear interpolation in time then
returns the intended displacement at every solver time. A rigid plate's case is unchanged.

Only validated, finite numbers (and words from fixed tuples) reach the dictionaries: an
OpenFOAM dictionary can run code (`#codeStream`), so nothing a user types is copied through.
"""

from __future__ import annotations

import contextlib
import filecmp
import importlib.util
import json
import math
import re
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from PyFoam.Basics.DataStructures import DictProxy
from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile

from pipeline.archive import write_if_changed
from pipeline.bed import SAMPLES_PER_MODE, modes_across, modes_for
from pipeline.errors import OptionError, RecordError
from pipeline.foam.foamcase import (
    CASE_JSON,
    CHUNK_CONTROL,
    PARAMETERS,
    FoamCase,
    is_written_time,
    time_name,
    vector_list_text,
)
from pipeline.foam.sampling import (
    BED_HEIGHT,
    BED_LINE_FRACTIONS,
    PROBE_LOCATIONS,
    SAMPLE_OFFSET,
    SAMPLES_PER_HALF_WIDTH,
    graded_positions,
    node_axes,
    probe_locations_text,
)
from pipeline.scene import FLOW_SECTIONS, MESH_LEVELS, MESH_LEVELS_3D, TIME_SCHEMES, Scene


def _templates() -> Path:
    """foam_templates/: beside the package in a checkout, installed beside it from a wheel
    (pyproject ships it as a data-only package)."""
    spec = importlib.util.find_spec("foam_templates")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("foam_templates is not installed beside the pipeline package")
    return Path(next(iter(spec.submodule_search_locations)))


TEMPLATE = _templates() / "plate-bed"  # the 2D slice
QUARTER_TEMPLATE = _templates() / "quarter-tank"  # the 3D quarter tank
TEMPLATES = {2: TEMPLATE, 3: QUARTER_TEMPLATE}
# Files that replace a template's own for a flexible plate (same relative paths).
FLEXIBLE_OVERLAYS = {dims: t.with_name(f"{t.name}-flexible") for dims, t in TEMPLATES.items()}
BOUNDARY_DATA = Path("constant") / "boundaryData" / "plate"
PARAVIEW = "case.foam"  # an empty file ParaView opens the case by

# Mesh layout, in units of dx = W / cells_per_half_width (see the module docstring). Changing
# any of these changes every case: regenerate tests/golden (tests/test_foam_case.py).
WALL_FRACTION = 0.25  # wall-adjacent cell height / dx
GAP_EXPANSION = 4.0  # mid-gap cell / wall cell
BED_EXPANSION = 10.0  # deepest bed cell / bed-surface cell
ABOVE_EXPANSION = 6.0  # cell at the lid / cell on the plate top
OUTER_LAST = 4.0  # cell at the side wall / dx (the outer block grows from the edge cell)
EDGE_EXPANSION = 10.0  # cell at x = 0 / cell at the plate edge x = W (the edge flow needs it)
Z_FRACTION = 0.05  # one-cell thickness in z / W (any value: the z direction is empty)

# Normalised (dimensionless) linear-solver residuals; OpenFOAM scales each residual by the
# field's own magnitude, so these do not depend on the scene. The symmetric systems are solved
# by conjugate gradients: on the moving mesh GAMG builds its levels again at every step, and
# without correctPhi's flux solve after each mesh motion (the pressure corrector makes the
# flux conservative in the same step) the 2D default runs in 0.6 of the time, its projection
# +0.02 % (docs/results/cfd.md, "What the time step and the correctors buy"). One outer
# corrector (PISO) and no non-orthogonal corrector (the moved mesh is at most 7 degrees
# non-orthogonal) are the cheapest correctors whose projection stays within 0.5 % of the finest
# run (cfd.md, "What the time step and the correctors buy").
SYMMETRIC_SOLVERS = ("PCG", "GAMG")
SWITCHES = ("yes", "no")
SOLVER_CONTROLS: dict[str, float | int | str] = {
    "symmetricSolver": "PCG",
    "correctPhi": "no",
    "pTolerance": 1e-8,
    "pRelTol": 0.01,
    "pcorrTolerance": 1e-8,
    "UTolerance": 1e-9,
    "motionTolerance": 1e-12,
    "nOuterCorrectors": 1,
    "nCorrectors": 2,
    "nNonOrthCorr": 0,
}

# [unit] meaning, written as a comment after each entry of `parameters`.
DOC: dict[str, str] = {
    "plateHalfWidth": "[m] W, plate half-width (plate spans 0 <= x <= W)",
    "tankHalfWidth": "[m] L, tank half-width (side wall at x = L)",
    "bedDepth": "[m] D, particle bed depth (bed is -D < y < 0)",
    "gapHeight": "[m] H, plate underside height above the bed surface",
    "plateThickness": "[m] tp, plate thickness",
    "waterDepth": "[m] Hw, pressure-release lid height above the bed surface",
    "amplitude": "[m] A, plate displacement amplitude (y)",
    "frequency": "[Hz] f (documentation; omega is used)",
    "permeability": "[m^2] kappa (documentation; darcyCoeff is used)",
    "nu": "[m^2/s] kinematic viscosity",
    "omega": "[rad/s] 2 pi f",
    "darcyCoeff": "[1/m^2] Darcy d = 1/kappa (isotropic)",
    "yBedBottom": "[m] -D",
    "yPlateTop": "[m] H + tp",
    "motionDiffusivityAlpha": "[1/m] 1/H; mesh-motion diffusivity exp(-alpha distanceToPlate)",
    "zThickness": "[m] one-cell thickness in z (empty direction)",
    "zMid": "[m] zThickness/2, z of the sampling points",
    "nxPlate": "[-] cells in x over 0..W",
    "gradeXPlate": "[-] expansion ratio over 0..W (< 1: fine at the plate edge)",
    "nxOuter": "[-] cells in x over W..L",
    "gradeXOuter": "[-] expansion ratio (last/first cell) over W..L",
    "nyBed": "[-] cells in y over the bed -D..0",
    "gradeYBed": "[-] expansion ratio over the bed (< 1: fine at the bed surface)",
    "nyGap": "[-] cells in y over the gap 0..H",
    "gradeYGap": "[-] multi-grading over the gap: fine at the bed surface and the plate",
    "nyPlate": "[-] cells in y over the plate thickness H..H+tp (uniform)",
    "nyAbove": "[-] cells in y over H+tp..Hw",
    "gradeYAbove": "[-] expansion ratio over H+tp..Hw (fine at the plate top)",
    "timeScheme": "[-] ddt scheme (fvSchemes)",
    "deltaT": "[s] 1/(f stepsPerPeriod)",
    "stepsPerPeriod": "[-] time steps per plate period (documentation; deltaT is used)",
    "endTime": "[s] maxPeriods/f; the runner ends each one-period chunk earlier",
    "writeEverySteps": "[-] field writes every stepsPerPeriod/4 steps: T/4, T/2, 3T/4, T, ...",
    "sampleEverySteps": "[-] bed pressure sampling interval in time steps",
    "writePrecision": "[-] significant digits of written fields and points",
    "timePrecision": "[-] significant digits of time-directory names",
    "symmetricSolver": "[-] solver of p, pcorr and cellDisplacement: PCG (DIC) or GAMG",
    "correctPhi": "[-] PIMPLE correctPhi: the flux solved again after each mesh motion",
    "pTolerance": "[-] p solver tolerance (normalised residual)",
    "pRelTol": "[-] p relative tolerance of the non-final correctors",
    "pcorrTolerance": "[-] pcorr (correctPhi) tolerance (normalised residual)",
    "UTolerance": "[-] U solver tolerance (normalised residual)",
    "motionTolerance": "[-] cellDisplacement solver tolerance (normalised residual)",
    "nOuterCorrectors": "[-] PIMPLE outer correctors",
    "nCorrectors": "[-] PIMPLE pressure correctors",
    "nNonOrthCorr": "[-] PIMPLE non-orthogonal correctors",
    "sampleXStart": "[m] first x of the horizontal bed lines",
    "sampleXEnd": "[m] L - 1e-6, last x of the horizontal bed lines",
    "sampleYSurface": "[m] y of the bed-surface line",
    "sampleYDeep": "[m] -D + 1e-6, bottom of the vertical bed line",
    "nSampleX": "[-] points on each horizontal bed line",
    "nSampleDepth": "[-] points on the vertical bed line x = 1e-6",
    "bedLineY1": "[m] y of bed line 1 (-D/8)",
    "bedLineY2": "[m] y of bed line 2 (-D/4)",
    "bedLineY3": "[m] y of bed line 3 (-D/2)",
    "bedLineY4": "[m] y of bed line 4 (-3D/4)",
    "nSubdomains": "[-] decomposePar subdomains (method simple)",
    "nSubdomainsX": "[-] simple decomposition: splits in x",
    # the 3D quarter tank only
    "plateHalfSpan": "[m] b, plate half-span (plate spans 0 <= z <= b)",
    "tankHalfSpan": "[m] Lz, tank half-span (side wall at z = Lz)",
    "nzPlate": "[-] cells in z over 0..b",
    "gradeZPlate": "[-] expansion ratio over 0..b (< 1: fine at the plate edge)",
    "nzOuter": "[-] cells in z over b..Lz",
    "gradeZOuter": "[-] expansion ratio (last/first cell) over b..Lz",
    "sampleZ": "[m] z of the centreline sets (1e-6)",
    "sampleZEnd": "[m] Lz - 1e-6, last z of the bed-surface grid",
    "nSampleZ": "[-] rows across z of the bed-surface grid `bedGrid`",
    "nSubdomainsZ": "[-] simple decomposition: splits in z",
    # a grown bed only (the heap's feedback): blockMesh's points lifted onto it (bedmesh.py)
    BED_HEIGHT: "[m] grown bed: surface height above y = 0 at each node column (z-major)",
}
GROWN_ONLY = frozenset({BED_HEIGHT})  # present only in a grown bed's case
# Entries of one geometry only: the slice's one-cell z direction, the quarter tank's z.
SLICE_ONLY = frozenset({"zThickness", "zMid"})
QUARTER_ONLY = frozenset(
    {
        "plateHalfSpan",
        "tankHalfSpan",
        "nzPlate",
        "gradeZPlate",
        "nzOuter",
        "gradeZOuter",
        "sampleZ",
        "sampleZEnd",
        "nSampleZ",
        "nSubdomainsZ",
    }
)
DECOMPOSITION = ("nSubdomains", "nSubdomainsX", "nSubdomainsZ")
WORDS: dict[str, tuple[str, ...]] = {
    "timeScheme": TIME_SCHEMES,
    "symmetricSolver": SYMMETRIC_SOLVERS,
    "correctPhi": SWITCHES,
}
MAY_BE_ZERO = frozenset({"nNonOrthCorr"})  # counts of which none is a valid choice
COUNTS = frozenset(
    name
    for name in DOC
    if name.startswith(("nx", "ny", "nz", "nS", "nO", "nC", "nN"))
    or name
    in {"stepsPerPeriod", "writeEverySteps", "sampleEverySteps", "writePrecision", "timePrecision"}
)


def resolve_cells(
    scene: Scene, level: str | None = None, cells: int | None = None, *, dims: int = 2
) -> int:
    """Cells across the plate half-width W: `cells` if given, else the level's (MESH_LEVELS
    in the slice, MESH_LEVELS_3D in the quarter tank)."""
    if cells is not None:
        if isinstance(cells, bool) or not isinstance(cells, int) or not 2 <= cells <= 1000:
            raise OptionError(f"cells_per_half_width = {cells!r}; allowed: a whole number 2..1000")
        return cells
    levels = MESH_LEVELS if dims == 2 else MESH_LEVELS_3D
    name = scene.mesh.level if level is None else level
    if name not in levels:
        raise OptionError(f"mesh level {name!r}; allowed: {', '.join(levels)}")
    return levels[name]


def check_ranks(ranks: Any, *, key: str = "--np") -> int:
    """MPI ranks (`key` names them in the error): a whole number >= 1 (1: serial)."""
    if isinstance(ranks, bool) or not isinstance(ranks, int) or ranks < 1:
        raise OptionError(f"{key} = {ranks!r}; allowed: a whole number >= 1 (1: serial)")
    return ranks


# The fewest cells a rank may hold: fewer, and the ranks exchange more than they compute (or
# decomposePar leaves a rank without a cell and the parallel run fails).
MIN_CELLS_PER_RANK = 20


def _fits(ranks: int, params: dict[str, Any]) -> bool:
    """Whether `decomposition(ranks)` leaves every rank MIN_CELLS_PER_RANK cells and at least
    one column of cells along each split direction."""
    split = decomposition(ranks, dims_of(params))
    return (
        ranks * MIN_CELLS_PER_RANK <= cell_count(params)
        and split["nSubdomainsX"] <= params["nxPlate"] + params["nxOuter"]
        and split.get("nSubdomainsZ", 1) <= params.get("nzPlate", 0) + params.get("nzOuter", 1)
    )


def check_ranks_fit(ranks: int, params: dict[str, Any]) -> None:
    """Refuse more MPI ranks than the case's cells can be split into (`_fits`), naming the
    cell count and the most ranks allowed."""
    if ranks == 1 or _fits(ranks, params):
        return
    top = next(
        r for r in range(cell_count(params) // MIN_CELLS_PER_RANK, 0, -1) if _fits(r, params)
    )
    raise OptionError(
        f"--np {ranks}: the case has {cell_count(params)} cells; allowed: 1..{top} ranks (at "
        f"least {MIN_CELLS_PER_RANK} cells and one column of cells across each split per rank)"
    )


def decomposition(ranks: int, dims: int) -> dict[str, int]:
    """decomposePar's `simple` split of `ranks` subdomains: along x in the slice; in the
    quarter tank across z first (the plate's rows of cells stay whole: (1 1 2) measured ~20 %
    faster than (2 1 1) on 2 ranks, docs/design.md, "Three dimensions"), then x, as evenly as
    the factors allow;
    never in y, the thin direction."""
    check_ranks(ranks)
    if dims == 2:
        return {"nSubdomains": ranks, "nSubdomainsX": ranks}
    across = min(f for f in range(1, ranks + 1) if ranks % f == 0 and f * f >= ranks)
    return {"nSubdomains": ranks, "nSubdomainsX": ranks // across, "nSubdomainsZ": across}


def smallest_cell(length: float, cells: int, expansion: float) -> float:
    """Smallest cell [m] of `cells` cells over `length` [m], largest/smallest = `expansion`.

    The cells form a geometric progression (blockMesh simpleGrading); one cell is not graded.
    """
    if cells == 1:
        return length
    if expansion == 1.0:
        return length / cells
    r = expansion ** (1.0 / (cells - 1))
    return length * (r - 1.0) / (r**cells - 1.0)


def graded_cells(length: float, first: float, expansion: float) -> int:
    """Fewest cells over `length` [m] whose smallest cell is <= `first` [m]."""
    for n in range(1, 100_001):
        if smallest_cell(length, n, expansion) <= first * (1.0 + 1e-12):
            return n
    raise OptionError(f"a graded block of {length:g} m needs more than 100000 cells")


def mesh_layout(scene: Scene, cells_per_half_width: int) -> dict[str, Any]:
    """blockMesh cell counts and gradings for n = `cells_per_half_width` cells across W."""
    W, L = scene.plate.half_width, scene.tank.half_width
    H, tp = scene.gap.height, scene.plate.thickness
    D, Hw = scene.tank.bed_depth, scene.tank.water_depth
    dx = W / cells_per_half_width
    wall = WALL_FRACTION * dx
    edge = smallest_cell(W, cells_per_half_width, EDGE_EXPANSION)
    outer = max(1.0, OUTER_LAST * dx / edge)
    half_gap = graded_cells(0.5 * H, wall, GAP_EXPANSION)
    return {
        "nxPlate": cells_per_half_width,
        "gradeXPlate": 1.0 / EDGE_EXPANSION,
        "nxOuter": graded_cells(L - W, edge, outer),
        "gradeXOuter": outer,
        "nyBed": graded_cells(D, wall, BED_EXPANSION),
        "gradeYBed": 1.0 / BED_EXPANSION,
        "nyGap": 2 * half_gap,
        # Both halves of the gap hold the same number of cells, graded towards the walls.
        "gradeYGap": [[0.5, 0.5, GAP_EXPANSION], [0.5, 0.5, 1.0 / GAP_EXPANSION]],
        "nyPlate": max(2, math.ceil(tp / wall - 1e-9)),
        "nyAbove": graded_cells(Hw - H - tp, wall, ABOVE_EXPANSION),
        "gradeYAbove": ABOVE_EXPANSION,
    }


def quarter_layout(scene: Scene, cells: int) -> dict[str, Any]:
    """The 3D quarter tank's cell counts and gradings: `cells` across W and at least half as
    many across the half-span b (a square plate: `cells` both ways; a long one is refined
    along x too, to keep its cells near cubes), the same spacing dx both ways; x and y as the
    slice's layout of W/dx cells across W (`mesh_layout`), z as x (the plate column graded to
    the edge z = b, the outer block grown from the edge cell to the wall)."""
    W, b = scene.plate.half_width, 0.5 * scene.plate.span
    dx = min(W, 2.0 * b) / cells
    layout = mesh_layout(scene, max(2, round(W / dx)))
    nz = max(2, round(b / dx))
    edge = smallest_cell(b, nz, EDGE_EXPANSION)
    outer = max(1.0, OUTER_LAST * dx / edge)
    return layout | {
        "nzPlate": nz,
        "gradeZPlate": 1.0 / EDGE_EXPANSION,
        "nzOuter": graded_cells(scene.tank.half_span - b, edge, outer),
        "gradeZOuter": outer,
    }


def cell_count(parameters: dict[str, Any]) -> int:
    """Cells of the blockMesh layout: 8 blocks (the slice) or 16 (the quarter tank) minus the
    plate hole."""
    p = parameters
    ny = p["nyBed"] + p["nyGap"] + p["nyPlate"] + p["nyAbove"]
    nz, hole_z = (p["nzPlate"] + p["nzOuter"], p["nzPlate"]) if "nzPlate" in p else (1, 1)
    return (p["nxPlate"] + p["nxOuter"]) * ny * nz - p["nxPlate"] * p["nyPlate"] * hole_z


def dims_of(parameters: dict[str, Any]) -> int:
    """2 for the slice's parameters, 3 for the quarter tank's."""
    return 3 if "nzPlate" in parameters else 2


def case_parameters(
    scene: Scene,
    level: str | None = None,
    *,
    cells_per_half_width: int | None = None,
    n_subdomains: int = 2,
    dims: int = 2,
    controls: Mapping[str, float | int | str] | None = None,
    bed_height: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """Every entry of the template's `parameters` file, computed from the scene.

    `level` is a MESH_LEVELS name (default: the scene's); `cells_per_half_width` overrides it
    with an explicit number of cells across W (tests, studies). deltaT = 1/(f steps) [s],
    writes every quarter period (so T/4 and 3T/4, the extreme plate positions, are written).
    `dims` = 2: the slice (template plate-bed); 3: the quarter tank (quarter-tank).
    `controls` replaces entries of SOLVER_CONTROLS (the bench's solver study).
    `bed_height` (x [m] -> h [m] in the slice; x, z [m] -> h [m] in the quarter tank, as the
    potential tiers take it) grows the bed: its heights at the node columns go to `bedHeight`
    (`grown_heights`). None: the flat bed, the case as ever.
    """
    if dims not in TEMPLATES:
        raise OptionError(f"dims = {dims!r}; allowed: 2 (the slice) or 3 (the quarter tank)")
    s, m = scene, scene.mesh
    n = resolve_cells(scene, level, cells_per_half_width, dims=dims)
    check_ranks(n_subdomains, key="n_subdomains")
    steps = m.steps_per_period
    if steps % 4:
        raise OptionError(
            f"[mesh] steps_per_period = {steps} must be a multiple of 4 (fields are written "
            "at T/4 and 3T/4, the extreme plate positions)"
        )
    W, L, D = s.plate.half_width, s.tank.half_width, s.tank.bed_depth
    H, tp = s.gap.height, s.plate.thickness
    f = s.forcing.frequency
    z = Z_FRACTION * W
    if dims == 2:
        geometry: dict[str, Any] = {"zThickness": z, "zMid": 0.5 * z, **mesh_layout(scene, n)}
    else:
        geometry = {
            "plateHalfSpan": 0.5 * s.plate.span,
            "tankHalfSpan": s.tank.half_span,
            **quarter_layout(scene, n),
        }
    params: dict[str, Any] = {
        "plateHalfWidth": W,
        "tankHalfWidth": L,
        "bedDepth": D,
        "gapHeight": H,
        "plateThickness": tp,
        "waterDepth": s.tank.water_depth,
        "amplitude": s.forcing.amplitude,
        "frequency": f,
        "permeability": s.bed.permeability,
        "nu": s.fluid.kinematic_viscosity,
        "omega": 2.0 * math.pi * f,
        "darcyCoeff": 1.0 / s.bed.permeability,
        "yBedBottom": -D,
        "yPlateTop": H + tp,
        "motionDiffusivityAlpha": 1.0 / H,
        **geometry,
        "timeScheme": m.time_scheme,
        "deltaT": 1.0 / (f * steps),
        "stepsPerPeriod": steps,
        "endTime": m.max_periods / f,
        "writeEverySteps": steps // 4,
        "sampleEverySteps": 1,
        "writePrecision": 15,
        "timePrecision": 10,
        **solver_controls(controls),
        "sampleXStart": SAMPLE_OFFSET,
        "sampleXEnd": L - SAMPLE_OFFSET,
        "sampleYSurface": -SAMPLE_OFFSET,
        "sampleYDeep": -D + SAMPLE_OFFSET,
        "nSampleX": round(SAMPLES_PER_HALF_WIDTH * L / W) + 1,
        "nSampleDepth": round(SAMPLES_PER_HALF_WIDTH * D / W) + 1,
        **{f"bedLineY{i}": -D * q for i, q in enumerate(BED_LINE_FRACTIONS, start=1)},
        **decomposition(n_subdomains, dims),
    }
    if dims == 3:  # the grid over (x, z), the centreline on its first row
        params |= {
            "nSampleX": SAMPLES_PER_MODE * modes_for(s) + 1,
            "sampleZ": SAMPLE_OFFSET,
            "sampleZEnd": s.tank.half_span - SAMPLE_OFFSET,
            "nSampleZ": SAMPLES_PER_MODE * modes_across(s) + 1,
        }
    check_ranks_fit(n_subdomains, params)
    if bed_height is not None:
        params[BED_HEIGHT] = grown_heights(scene, params, bed_height)
    _validate(params)
    return params


def grown_heights(scene: Scene, params: dict[str, Any], bed_height: Callable[..., Any]) -> list:
    """`bed_height` at the mesh's node columns [m], z-major (`sampling.node_heights`); refused
    unless finite, above the bed's floor and below the plate's lowest position H - A, where
    the moving mesh would have no gap left."""
    x, z = node_axes(params)
    h = np.asarray(bed_height(x) if dims_of(params) == 2 else bed_height(x[None, :], z[:, None]))
    D, lowest = params["bedDepth"], params["gapHeight"] - params["amplitude"]
    if not np.all(np.isfinite(h)) or np.min(h) <= -D or np.max(h) >= lowest:
        raise OptionError(
            f"bed_height of scene {scene.name!r}: from {np.min(h):.4g} to {np.max(h):.4g} m; "
            f"allowed: finite, above the bed's floor -D = {-D:.4g} m and below the plate's "
            f"lowest position H - A = {lowest:.4g} m"
        )
    return (
        np.broadcast_to(h, (z.size, x.size) if dims_of(params) == 3 else x.shape).ravel().tolist()
    )


def solver_controls(
    controls: Mapping[str, float | int | str] | None,
) -> dict[str, float | int | str]:
    """SOLVER_CONTROLS with `controls` in place of some of them (others refused)."""
    unknown = sorted(set(controls or {}) - set(SOLVER_CONTROLS))
    if unknown:
        raise OptionError(f"solver controls {unknown}; allowed: {', '.join(SOLVER_CONTROLS)}")
    return {**SOLVER_CONTROLS, **(controls or {})}


def _validate(params: dict[str, Any]) -> None:
    """Refuse anything but finite numbers and fixed words: these reach OpenFOAM dictionaries."""
    own = set(DOC) - (QUARTER_ONLY if dims_of(params) == 2 else SLICE_ONLY)
    unknown = sorted((set(params) ^ own) - GROWN_ONLY)
    if unknown:
        raise OptionError(f"parameters {unknown} are not documented template entries")

    def check(name: str, value: Any) -> None:
        if isinstance(value, list):
            for v in value:
                check(name, v)
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise OptionError(f"parameter {name} = {value!r} is not a number")
        elif not math.isfinite(value):
            raise OptionError(f"parameter {name} = {value!r} is not finite")

    for name, value in params.items():
        if name in WORDS:
            if value not in WORDS[name]:
                raise OptionError(f"parameter {name} = {value!r}; allowed: {WORDS[name]}")
            continue
        check(name, value)
        least = 0 if name in MAY_BE_ZERO else 1
        if name in COUNTS and not (isinstance(value, int) and value >= least):
            raise OptionError(f"parameter {name} = {value!r} must be a whole number >= {least}")


def parameters_text(params: dict[str, Any]) -> str:
    """The `parameters` file as PyFoam writes it (floats at full, round-trip precision)."""
    content = DictProxy()
    for name, value in params.items():
        content[name] = value
        content.addDecoration(name, f"// {DOC[name]}")
    writer = ParsedParameterFile("parameters", noHeader=True, dontRead=True, createZipped=False)
    writer.content = content
    return str(writer)


def case_record(scene: Scene, params: dict[str, Any], *, level: str | None, cells: int) -> str:
    """`case.json`: what the case was generated from, stable across regenerations."""
    record = {
        "template": TEMPLATES[dims_of(params)].name,
        # the flow's values alone: a heap setting is not an input of the case
        "scene": {k: v for k, v in scene.to_dict().items() if k == "name" or k in FLOW_SECTIONS},
        "inputs_sha256": scene.flow_sha256,
        "level": level,
        "cells_per_half_width": cells,
        "cells": cell_count(params),
        "parameters": params,
    }
    return record_text(record)


def record_text(record: dict[str, Any]) -> str:
    """case.json's text: stable across regenerations (sorted keys)."""
    return json.dumps(record, indent=2, sort_keys=True) + "\n"


def read_record(case_dir: Path) -> dict[str, Any]:
    """The case's `case.json` (raises OptionError if the folder is not a generated case);
    `FoamCase(case_dir).record`."""
    return FoamCase(case_dir).record


ON_OTHER_INPUTS = ("refuse", "aside", "discard")  # a case on disk made from other inputs


def generate(
    scene: Scene,
    case_dir: Path,
    *,
    level: str | None = None,
    on_other: str = "refuse",
    lock: contextlib.AbstractContextManager[Any] | None = None,
    water: Callable[..., Any] | None = None,
    **options: Any,
) -> Path:
    """Write the case of `scene` into `case_dir` (the CLI passes runs/<scene>/case, or
    runs/<scene>/case3d for `dims` = 3, the quarter tank); `level` and `options` are
    `case_parameters`'.

    Files whose content would not change are left alone (bytes and modification times), so a
    regeneration with the same inputs is a no-op for Make; another decomposition alone (a
    changed `n_subdomains`) keeps what ran (the runner decomposes the latest time again).
    A case made from other inputs (its `case.json` differs, or cannot be read) that holds
    what a run computed is, by `on_other`: refused with a RecordError naming what differs
    ("refuse"), moved aside to `<case>.replaced-<its digest>` ("aside", `--replace`), or
    cleaned ("discard": the scratch case of a grown bed or a benchmark). A non-empty folder
    that is not a generated case is refused rather than overwritten. `lock` (the case's) is
    held from the first file touched, once the inputs are known to be good. `water`: the added
    mass of a plate FEM's water (`pipeline.plate.deflection`), for a plate of `model = "fem"`.
    """
    case_dir = Path(case_dir)
    params = case_parameters(scene, level, **options)
    cells_per_half_width, dims = options.get("cells_per_half_width"), options.get("dims", 2)
    cells = resolve_cells(scene, level, cells_per_half_width, dims=dims)
    shown_level = None if cells_per_half_width is not None else (level or scene.mesh.level)
    record = case_record(scene, params, level=shown_level, cells=cells)
    with contextlib.nullcontext() if lock is None else lock:
        _write_case(scene, case_dir, params, record, dims=dims, on_other=on_other, water=water)
    return case_dir


def _write_case(
    scene: Scene,
    case_dir: Path,
    params: dict[str, Any],
    record: str,
    *,
    dims: int,
    on_other: str,
    water: Callable[..., Any] | None = None,
) -> None:
    record_path = case_dir / CASE_JSON
    if case_dir.exists():
        if not case_dir.is_dir():
            raise OptionError(f"case folder {case_dir} exists and is not a folder")
        if any(case_dir.iterdir()) and not record_path.is_file():
            raise OptionError(
                f"case folder {case_dir} is not empty and holds no {CASE_JSON}: "
                "refusing to overwrite something that is not a heapfoam case"
            )
        if record_path.is_file():
            old = record_path.read_bytes().decode(errors="replace")
            if not _same_case(old, record):
                _make_way(case_dir, old, record, on_other)
    case_dir.mkdir(parents=True, exist_ok=True)
    flexible = scene.plate.kind == "flexible"
    template = TEMPLATES[dims]
    _copy_tree(template, case_dir, params, overlay=FLEXIBLE_OVERLAYS[dims] if flexible else None)
    write_if_changed(case_dir / PARAMETERS, parameters_text(params))
    write_if_changed(case_dir / PROBE_LOCATIONS, probe_locations_text(params))
    if flexible:
        write_plate_motion(scene, params, case_dir, water=water)
    elif (case_dir / BOUNDARY_DATA).exists():  # a rigid plate: the table would be stale
        shutil.rmtree(case_dir / BOUNDARY_DATA)
        if not any((case_dir / BOUNDARY_DATA.parent).iterdir()):
            (case_dir / BOUNDARY_DATA.parent).rmdir()
    write_if_changed(case_dir / PARAVIEW, "")
    write_if_changed(record_path, record)


def _make_way(case_dir: Path, old: str, new: str, on_other: str) -> None:
    """Clear `case_dir`, generated from other inputs (`old` case.json), for the case `new`."""
    if on_other not in ON_OTHER_INPUTS:
        raise OptionError(f"on_other = {on_other!r}; allowed: {', '.join(ON_OTHER_INPUTS)}")
    if on_other == "discard" or not has_run(case_dir):
        clean_outputs(case_dir)
        return
    try:
        digest = str(json.loads(old).get("inputs_sha256", ""))[:8] or "old"
    except (json.JSONDecodeError, AttributeError):
        digest = "unreadable"
    if on_other == "aside":
        aside = case_dir.with_name(f"{case_dir.name}.replaced-{digest}")
        n = 1
        while aside.exists():
            n += 1
            aside = case_dir.with_name(f"{case_dir.name}.replaced-{digest}-{n}")
        case_dir.rename(aside)
        return
    raise RecordError(
        f"{case_dir} holds a run of other inputs than today's ({record_changes(old, new)}); "
        "nothing was changed: `--replace` keeps it aside and generates the case anew"
    )


def has_run(case_dir: Path) -> bool:
    """Whether a case holds what a run computed: a time folder past 0, samples, processors."""
    return any(
        p.name == "postProcessing"
        or p.name.startswith("processor")
        or (is_written_time(p.name) and float(p.name) > 0.0)
        for p in Path(case_dir).iterdir()
    )


def record_changes(old: str, new: str, most: int = 4) -> str:
    """What differs between two case.json texts, as `key: old -> new` (the first `most`)."""
    try:
        a = json.loads(old)
    except json.JSONDecodeError:
        return "its case.json cannot be read"
    b = json.loads(new)
    if not isinstance(a, dict):
        return "its case.json cannot be read"

    def flat(data: Any, prefix: str = "") -> dict[str, Any]:
        if not isinstance(data, dict):
            return {prefix: data}
        return {k: v for key, val in data.items() for k, v in flat(val, f"{prefix}{key}.").items()}

    fa = flat(a.get("scene", {})) | flat(a.get("parameters", {}), "parameters.")
    fb = flat(b["scene"]) | flat(b["parameters"], "parameters.")
    keys = [k for k in sorted(fa.keys() | fb.keys()) if fa.get(k) != fb.get(k)]
    shown = [f"{k.rstrip('.')}: {fa.get(k, '-')} -> {fb.get(k, '-')}" for k in keys[:most]]
    more = f", and {len(keys) - most} more" if len(keys) > most else ""
    return ", ".join(shown) + more if shown else "its record differs"


def _same_case(old: str, new: str) -> bool:
    """Whether two case.json texts describe one case: equal but for the decomposition and
    the scene's labels (a record of an older version kept the whole scene: its heap too)."""
    if old == new:
        return True
    try:
        a, b = json.loads(old), json.loads(new)
    except json.JSONDecodeError:
        return False
    if not isinstance(a, dict):
        return False
    for record in (a, b):
        for key in DECOMPOSITION:
            record.get("parameters", {}).pop(key, None)
        scene = record.get("scene", {})
        record["scene"] = {k: v for k, v in scene.items() if k in FLOW_SECTIONS}
        record.pop("inputs_sha256", None)
    return a == b


def decompose_for(case_dir: Path, ranks: int) -> None:
    """Rewrite a generated case's decomposition for `ranks` subdomains (its `parameters` and
    case.json), keeping everything it has run: decomposePar reads the new split."""
    case = FoamCase(case_dir)
    record = case.record
    params = dict(record["parameters"])
    check_ranks_fit(ranks, params)
    params |= decomposition(ranks, dims_of(params))
    record["parameters"] = params
    write_if_changed(case.path / PARAMETERS, parameters_text(params))
    write_if_changed(case.path / CASE_JSON, record_text(record))


def clean_outputs(case_dir: Path) -> None:
    """Remove what a run left in a generated case: mesh, time folders, samples, logs."""
    case_dir = Path(case_dir)
    for path in case_dir.iterdir():
        if (
            path.name in {"postProcessing", "dynamicCode"}
            or path.name.startswith(("processor", "log."))
            or is_written_time(path.name)
        ):
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
    mesh = case_dir / "constant" / "polyMesh"
    if mesh.is_dir():
        shutil.rmtree(mesh)
    (case_dir / CHUNK_CONTROL).unlink(missing_ok=True)
    (case_dir / "0" / "U.initial").unlink(missing_ok=True)


START_TIME = "0"  # the template's one time folder
MACRO = re.compile(r"\$(\w+)")


def expand_macros(text: str, params: dict[str, Any]) -> str:
    """`text` with every `$name` replaced by the number `parameters` gives it, as written
    there. The files of a time folder are read by other programs than OpenFOAM: VTK's
    OpenFOAM reader (ParaView's) expands no macro inside a list, `(0 $amplitude 0)`."""

    def value(match: re.Match[str]) -> str:
        name = match.group(1)
        number = params.get(name)
        if isinstance(number, bool) or not isinstance(number, int | float):
            raise OptionError(f"template macro ${name}: no number of that name in parameters")
        return str(number)

    return MACRO.sub(value, text)


def _copy_tree(
    source: Path, target: Path, params: dict[str, Any], *, overlay: Path | None = None
) -> None:
    """Copy the template, skipping its own prototype `parameters` and `system/bedProbes` (each
    case writes its own) and files already equal; the files of its time folder with their
    macros expanded (`expand_macros`).

    A file of `overlay` at the same relative path replaces the template's (the overlay holds
    no new paths), so a file is written at most once and an unchanged case is left alone.
    """
    for path in sorted(source.rglob("*")):
        rel = path.relative_to(source)
        dest = target / rel
        if overlay is not None and (overlay / rel).is_file():
            path = overlay / rel
        if path.is_dir():
            dest.mkdir(parents=True, exist_ok=True)
        elif rel.as_posix() in (PARAMETERS, PROBE_LOCATIONS.as_posix()):
            continue
        elif rel.parts[0] == START_TIME:
            write_if_changed(dest, expand_macros(path.read_text(), params))
        elif not (dest.is_file() and filecmp.cmp(path, dest, shallow=False)):
            shutil.copy2(path, dest)


# --- flexible plate: the tabulated plate motion -------------------------------------------


def plate_patch_points(params: dict[str, Any]) -> list[tuple[float, float, float]]:
    """The points [m] of patch `plate` as blockMesh places them (template blockMeshDict).

    The slice: underside y = H and top y = H + tp over the plate column's graded x nodes, the
    edge x = W over its uniform y nodes in between, each at both z planes (0 and zThickness).
    The quarter tank: underside and top over the plate's graded (x, z) nodes, the edges x = W
    and z = b over the y nodes in between (their corner line once).
    """
    W, H, tp = params["plateHalfWidth"], params["gapHeight"], params["plateThickness"]
    xs = graded_positions(W, params["nxPlate"], params["gradeXPlate"])
    ny = params["nyPlate"]
    heights = [H + tp * j / ny for j in range(1, ny)]
    if dims_of(params) == 2:
        faces = [(x, H) for x in xs] + [(x, H + tp) for x in xs]
        edge = [(W, y) for y in heights]
        return [(x, y, z) for z in (0.0, params["zThickness"]) for x, y in faces + edge]
    b = params["plateHalfSpan"]
    zs = graded_positions(b, params["nzPlate"], params["gradeZPlate"])
    faces = [(x, y, z) for y in (H, H + tp) for z in zs for x in xs]
    edge_x = [(W, y, z) for y in heights for z in zs]
    edge_z = [(x, y, b) for y in heights for x in xs[:-1]]
    return faces + edge_x + edge_z


def plate_motion_times(params: dict[str, Any]) -> list[float]:
    """Table times [s]: every time step t_n = n deltaT from 0 to endTime, both included."""
    dt = params["deltaT"]
    steps = round(params["endTime"] / dt)
    return [n * dt for n in range(steps + 1)]


def write_plate_motion(
    scene: Scene, params: dict[str, Any], case_dir: Path, *, water: Callable[..., Any] | None = None
) -> None:
    """`constant/boundaryData/plate`: the patch points and, at every time step t_n,
    pointDisplacement = (0, w sin(omega t_n), 0) [m], w = w(x) in the slice
    (`pipeline.plate.deflection`), w(x, z) in the quarter tank (`plate.deflection_xz`).

    Sampling every time step makes the table's linear interpolation in time exact at the
    solver's times. Folders of another table (a changed deltaT or endTime) are removed.
    """
    from pipeline.plate import deflection, deflection_xz

    points = plate_patch_points(params)
    x, z = (np.array([p[k] for p in points]) for k in (0, 2))
    if dims_of(params) == 2:
        w = np.asarray(deflection(scene, x, water=water))
    else:
        w = np.asarray(deflection_xz(scene, x, z, water=water))
    if not np.all(np.isfinite(w)):
        raise OptionError(f"scene {scene.name!r}: the plate deflection is not finite")
    root = Path(case_dir) / BOUNDARY_DATA
    root.mkdir(parents=True, exist_ok=True)
    write_if_changed(root / "points", vector_list_text(points))  # no header: a raw list
    omega = params["omega"]
    names = set()
    for t in plate_motion_times(params):
        name = time_name(t)
        names.add(name)
        folder = root / name
        folder.mkdir(exist_ok=True)
        y = w * math.sin(omega * t)
        write_if_changed(
            folder / "pointDisplacement", vector_list_text([(0.0, float(v), 0.0) for v in y])
        )
    for stale in root.iterdir():
        if stale.is_dir() and stale.name not in names:
            shutil.rmtree(stale)

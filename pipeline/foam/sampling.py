"""The bed sampling layout, shared by the case writer (`case`), the reader (`foamcase`) and the
fit (`bedfit`).

The templates' `bedProbes` function object (`probes`, `fixedLocations false`) writes the
kinematic p [m^2/s^2] (multiply by rho for pascals) of chosen cells at every time step into
`postProcessing/bedProbes/<start time>/p`, one row per step. The cells (`probed_cells`, their
centres listed in `system/bedProbes` by the generator) are those the extraction reads:

* every bed row under the centreline (the 3D case: under its first row of cells across z,
  whose values hold out to the symmetry plane z = 0), and
* over the whole bed, its top row and the first row of water above it.

A probe with `fixedLocations false` keeps its cell (a `sets` sampling searches for it again
at every step of the moving mesh), and these cells are the frozen bed's and the row beside it.

`sampled_sets` turns the probed cells into the sets the fit reads, at the same points as
ever (`SETS`, and `GRID` in 3D):

* `bedSurface`, y = -SAMPLE_OFFSET (the surface), x from SAMPLE_OFFSET to L - SAMPLE_OFFSET;
* `bedDepth`, the column x = SAMPLE_OFFSET from y = -SAMPLE_OFFSET down to -D + SAMPLE_OFFSET;
* `bedLine1..4`, horizontal lines at y = -D times BED_LINE_FRACTIONS, along the surface's x;
* `bedGrid` (3D), the surface over (x, z): nSampleZ rows of nSampleX points (the first row
  the centreline z = SAMPLE_OFFSET, where the 3D case's sets above lie), with
  `bed.SAMPLES_PER_MODE` points per cosine mode the gap resolves (`bed.modes_for`,
  `modes_across`), what the harmonic extension reads.

The surface value is the face value between the bed's top cell and the water cell above it
(the pressure's gradient jumps at the surface, so neither side extrapolates across it).
Values between cell centres are linear, as the solver interpolates them: a cell value is
second-order accurate at its centre, and a cubic through coarse cells near the plate's edge
overshoots. About the symmetry planes, the walls and the bed's floor the pressure is even (no flux
through any of them): the first centre's value holds out to them.

A grown bed (the heap's feedback on the CFD; `parameters` entry `bedHeight`, the surface's
height h at every node column) is the flat mesh with each column's bed stretched to -D..h and
its gap squeezed to h..H (`lift`; `pipeline.foam.bedmesh` moves blockMesh's points so). The
probes sit at the lifted centres, the surface value is read on the grown surface, and the
column and the bed lines follow the bed at the same fractions of its local depth.

Cases sampled before the probes (the template's `sets` in postProcessing/bedSampling/<time>/
<set>_p.xy, and the committed prototype sample) are read as they are (`FoamCase.read_set`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
PROBES = "bedProbes"
PROBE_DIR = Path("postProcessing") / PROBES
PROBE_FILE = "p"
PROBE_LOCATIONS = Path("system") / PROBES  # the probed cells' centres, for controlDict
SAMPLE_DIR = Path("postProcessing") / "bedSampling"  # the sets of cases sampled before
SURFACE = "bedSurface"
COLUMN = "bedDepth"
LINES = ("bedLine1", "bedLine2", "bedLine3", "bedLine4")
SETS = (SURFACE, COLUMN, *LINES)
GRID = "bedGrid"

SAMPLE_OFFSET = 1e-6  # [m] sampling points sit this far inside the boundaries
SAMPLES_PER_HALF_WIDTH = 75  # bed-line sampling density, points per W
BED_LINE_FRACTIONS = (0.125, 0.25, 0.5, 0.75)  # depths of bedLine1..4 / D


@dataclass(frozen=True)
class SampledSet:
    name: str
    coord: Array  # position along the set [m]
    time: Array  # [s]
    p: Array  # kinematic pressure [m^2/s^2], shape (time, coord)


def set_file(name: str) -> str:
    """The file name of set `name` in a sampled time folder (cases sampled by `sets`)."""
    return f"{name}_p.xy"


def grid_axes(parameters: Mapping[str, Any]) -> tuple[Array, Array]:
    """The 3D case's bed-surface grid `GRID`: x [m] (nSampleX points along each row) and z [m]
    (nSampleZ rows), SAMPLE_OFFSET inside the walls."""
    x = np.linspace(parameters["sampleXStart"], parameters["sampleXEnd"], parameters["nSampleX"])
    z = np.linspace(parameters["sampleZ"], parameters["sampleZEnd"], parameters["nSampleZ"])
    return x, z


# --- the probed cells ------------------------------------------------------------------------


def graded_positions(length: float, cells: int, expansion: float) -> list[float]:
    """Node positions [m] of `cells` cells over 0..`length` [m], last/first cell = `expansion`.

    blockMesh's simpleGrading: cell sizes in geometric progression, r = expansion^(1/(n-1)).
    """
    if cells == 1 or expansion == 1.0:
        return [length * i / cells for i in range(cells + 1)]
    r = expansion ** (1.0 / (cells - 1))
    return [length * (1.0 - r**i) / (1.0 - r**cells) for i in range(cells)] + [length]


def _nodes(start: float, blocks: list[tuple[float, int, float]]) -> Array:
    """Node positions [m] of consecutive graded blocks (length, cells, expansion) from `start`."""
    nodes = [start]
    for length, cells, expansion in blocks:
        nodes += [nodes[-1] + s for s in graded_positions(length, cells, expansion)[1:]]
    return np.array(nodes)


def _centres(start: float, blocks: list[tuple[float, int, float]]) -> Array:
    """Cell centres [m] of consecutive graded blocks (length, cells, expansion) from `start`."""
    a = _nodes(start, blocks)
    return 0.5 * (a[1:] + a[:-1])


def _x_blocks(p: Mapping[str, Any]) -> list[tuple[float, int, float]]:
    W, L = p["plateHalfWidth"], p["tankHalfWidth"]
    return [(W, p["nxPlate"], p["gradeXPlate"]), (L - W, p["nxOuter"], p["gradeXOuter"])]


def _z_blocks(p: Mapping[str, Any]) -> list[tuple[float, int, float]]:
    b, Z = p["plateHalfSpan"], p["tankHalfSpan"]
    return [(b, p["nzPlate"], p["gradeZPlate"]), (Z - b, p["nzOuter"], p["gradeZOuter"])]


def node_axes(p: Mapping[str, Any]) -> tuple[Array, Array]:
    """The mesh's node positions [m] along x and z (the slice: its one cell, 0 and zThickness)."""
    if "nzPlate" in p:
        return _nodes(0.0, _x_blocks(p)), _nodes(0.0, _z_blocks(p))
    return _nodes(0.0, _x_blocks(p)), np.array([0.0, p["zThickness"]])


@dataclass(frozen=True)
class CellAxes:
    """Centres of the mesh's cells [m] along x, y (the bed's rows bottom to top, then the
    water's first row) and z (the slice: its mid-plane), of the block layout `parameters`
    describes (`case.mesh_layout`, `case.quarter_layout`)."""

    x: Array
    y: Array
    z: Array

    @property
    def bed_rows(self) -> int:
        return self.y.size - 1


def cell_axes(p: Mapping[str, Any]) -> CellAxes:
    D = p["bedDepth"]
    x = _centres(0.0, _x_blocks(p))
    bed = _centres(-D, [(D, p["nyBed"], p["gradeYBed"])])
    # the gap's multi-grading: its lower half (a fraction of the cells over half of H) first
    (length, cells, expansion), _ = p["gradeYGap"]
    water = _centres(0.0, [(length * p["gapHeight"], round(cells * p["nyGap"]), expansion)])
    if "nzPlate" in p:
        z = _centres(0.0, _z_blocks(p))
    else:
        z = np.array([p["zMid"]])
    return CellAxes(x, np.append(bed, water[0]), z)


# --- a grown bed ------------------------------------------------------------------------------

BED_HEIGHT = "bedHeight"  # a grown bed's `parameters` entry: its heights at the node columns


def node_heights(p: Mapping[str, Any]) -> Array:
    """A grown bed's surface height above y = 0 [m] at the mesh's node columns, (z nodes, x
    nodes), z-major in `parameters`; the slice has one row, its two z planes alike. Zeros: a
    flat bed."""
    x, z = node_axes(p)
    rows = z.size if "nzPlate" in p else 1
    if BED_HEIGHT not in p:
        return np.zeros((rows, x.size))
    return np.asarray(p[BED_HEIGHT], float).reshape(rows, x.size)


def column_heights(p: Mapping[str, Any]) -> Array:
    """The grown bed's height [m] at the cell columns' centres, (z cells, x cells): the mean of
    each column's corners, the bilinear map's value at its centre."""
    h = node_heights(p)
    along_x = 0.5 * (h[:, 1:] + h[:, :-1])
    return along_x if h.shape[0] == 1 else 0.5 * (along_x[1:] + along_x[:-1])


def lift(p: Mapping[str, Any], y: Any, height: Any) -> Array:
    """How far up [m] a grown bed of surface height `height` [m] moves the flat mesh's y [m]:
    the bed -D..0 is stretched to -D..h and the gap 0..H squeezed to h..H, each linearly in
    y, so the bed cells stay the bed's (the porous zone is a list of cells) and nothing at or
    above the plate's underside moves."""
    D, H = p["bedDepth"], p["gapHeight"]
    y = np.asarray(y, float)
    share = np.where(y <= 0.0, (y + D) / D, np.clip((H - y) / H, 0.0, 1.0))
    return height * share


def probed_cells(p: Mapping[str, Any]) -> Array:
    """(k, j, i) of every probed cell (z, y, x indices into `cell_axes`), in probe order:
    each row of cells across z, rows in y bottom to top, x fastest (module docstring)."""
    axes = cell_axes(p)
    nx, ny, nz = axes.x.size, axes.y.size, axes.z.size
    top = (ny - 2, ny - 1)  # the bed's top row and the water's first
    cells = [
        (k, j, i) for k in range(nz) for j in (range(ny) if k == 0 else top) for i in range(nx)
    ]
    return np.array(cells, dtype=int)


def probe_locations(p: Mapping[str, Any]) -> Array:
    """The probed cells' centres [m], (n, 3), in probe order."""
    axes = cell_axes(p)
    k, j, i = probed_cells(p).T
    y = axes.y[j]
    return np.column_stack([axes.x[i], y + lift(p, y, column_heights(p)[k, i]), axes.z[k]])


def probe_locations_text(p: Mapping[str, Any]) -> str:
    """system/bedProbes: `bedProbeLocations (...)`, which controlDict includes at its top
    level (its probes read `$bedProbeLocations`)."""
    rows = "\n".join(f"    ({x!r} {y!r} {z!r})" for x, y, z in probe_locations(p).tolist())
    head = "// heapfoam: the probed cells' centres (pipeline.foam.sampling.probed_cells)"
    return f"{head}\nbedProbeLocations\n(\n{rows}\n);\n"


# --- from the probed cells to the sets ---------------------------------------------------


def linear_weights(
    nodes: Array, targets: Array, *, mirror: tuple[float | None, float | None] = (None, None)
) -> Array:
    """(targets, nodes) weights of linear interpolation between `nodes` (increasing). About
    a `mirror` end (low, high; None: none) the field is even, so the end node's mirror image
    stands beyond it; past an end without one, the end node's value holds."""
    nodes = np.asarray(nodes, float)
    index = np.arange(nodes.size)
    positions, owners = nodes, index
    low, high = mirror
    if low is not None:
        positions, owners = np.r_[2.0 * low - nodes[0], positions], np.r_[0, owners]
    if high is not None:
        positions, owners = np.r_[positions, 2.0 * high - nodes[-1]], np.r_[owners, index[-1]]
    picks = (owners[None, :] == index[:, None]).astype(float)  # (node, position)
    return np.stack([np.interp(targets, positions, pick) for pick in picks], axis=1)


def sampled_sets(p: Mapping[str, Any], time: Array, values: Array) -> dict[str, SampledSet]:
    """The sets (`SETS`, and `GRID` in 3D) from the probed cells' values (time, probe)."""
    axes = cell_axes(p)
    nt, bed = len(time), axes.bed_rows
    cells = np.full((nt, axes.z.size, axes.y.size, axes.x.size), np.nan)
    k, j, i = probed_cells(p).T
    cells[:, k, j, i] = values
    # the surface: the face value between the bed's top cell and the water's first (their
    # centres' heights above the surface, on a grown bed each column's own)
    heights = column_heights(p)
    below, above = (axes.y[r] + lift(p, axes.y[r], heights) - heights for r in (bed - 1, bed))
    surface = cells[:, :, bed - 1] + (cells[:, :, bed] - cells[:, :, bed - 1]) * below / (
        below - above
    )
    column = np.concatenate([cells[:, :, :bed], surface[:, :, None]], axis=2)  # (t, z, y, x)
    y = np.append(axes.y[:bed], 0.0)
    L, D = p["tankHalfWidth"], p["bedDepth"]
    along_x = (0.0, L)

    x = np.linspace(p["sampleXStart"], p["sampleXEnd"], p["nSampleX"])
    line_y = np.array([p[f"bedLineY{n}"] for n in range(1, len(LINES) + 1)])
    depth = np.linspace(p["sampleYSurface"], p["sampleYDeep"], p["nSampleDepth"])
    to_x = linear_weights(axes.x, x, mirror=along_x)
    to_lines = linear_weights(y, line_y, mirror=(-D, None))
    to_depth = linear_weights(y, depth, mirror=(-D, None))
    # the centreline: the slice's one row across z, or the 3D case's first, which holds out to
    # its symmetry plane (z = sampleZ lies between that row and its mirror image)
    along = column[:, 0] @ to_x.T  # (t, y, sample x); x[0] is the column's x, sampleXStart
    sets = {
        SURFACE: SampledSet(SURFACE, x, time, along[:, -1]),
        COLUMN: SampledSet(COLUMN, depth, time, np.einsum("dy,ty->td", to_depth, along[..., 0])),
    }
    on_lines = np.einsum("ly,tyx->tlx", to_lines, along)
    for n, name in enumerate(LINES):
        sets[name] = SampledSet(name, x, time, on_lines[:, n])
    if axes.z.size > 1:
        gx, gz = grid_axes(p)
        to_gx = linear_weights(axes.x, gx, mirror=along_x)
        to_gz = linear_weights(axes.z, gz, mirror=(0.0, p["tankHalfSpan"]))
        grid = np.einsum("az,tzx,bx->tab", to_gz, surface, to_gx).reshape(nt, -1)
        sets[GRID] = SampledSet(GRID, np.arange(gx.size * gz.size, dtype=float), time, grid)
    return sets

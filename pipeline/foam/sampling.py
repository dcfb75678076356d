"""The bed sampling layout, shared by the case writer (`case`) and the fit (`bedfit`).

The template's `bedSampling` function object samples six `uniform` sets every time step into
`postProcessing/bedSampling/<time>/<set>_p.xy`: two columns, the coordinate along the set [m]
and OpenFOAM's kinematic p [m^2/s^2] (multiply by rho for pascals). The sets:

* `bedSurface`, y = -SAMPLE_OFFSET, from x = SAMPLE_OFFSET to L - SAMPLE_OFFSET;
* `bedDepth`, the column x = SAMPLE_OFFSET from y = -SAMPLE_OFFSET down to -D + SAMPLE_OFFSET;
* `bedLine1..4`, horizontal lines at y = -D times BED_LINE_FRACTIONS, along the surface's x.

The 3D quarter tank samples these along its centreline z = SAMPLE_OFFSET, and the bed surface
over (x, z) as one `cloud` set `bedGrid` (nSampleZ rows of nSampleX points, the first row the
centreline's; its coordinate column is the point's index, `axis distance`). The grid holds
`bed.SAMPLES_PER_MODE` points per cosine mode the gap resolves (`bed.modes_for`,
`modes_across`), what the harmonic extension reads and no more: every point is written at
every time step.

Points sit SAMPLE_OFFSET inside the boundaries, so that each is found in a cell of the bed.
Reading the files of a case is `FoamCase.read_set` (pipeline.foam.foamcase).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
SAMPLE_DIR = Path("postProcessing") / "bedSampling"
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
    """The file name of set `name` in a sampled time folder."""
    return f"{name}_p.xy"


def set_points(parameters: Mapping[str, Any]) -> dict[str, int]:
    """Points of every set, from the case's parameters (nSampleX, nSampleDepth, nSampleZ)."""
    points = {name: parameters["nSampleX"] for name in SETS}
    points[COLUMN] = parameters["nSampleDepth"]
    if "nSampleZ" in parameters:
        points[GRID] = parameters["nSampleX"] * parameters["nSampleZ"]
    return points


def grid_axes(parameters: Mapping[str, Any]) -> tuple[Array, Array]:
    """The 3D case's bed-surface grid `GRID`: x [m] (nSampleX points along each row) and z [m]
    (nSampleZ rows), SAMPLE_OFFSET inside the walls."""
    x = np.linspace(parameters["sampleXStart"], parameters["sampleXEnd"], parameters["nSampleX"])
    z = np.linspace(parameters["sampleZ"], parameters["sampleZEnd"], parameters["nSampleZ"])
    return x, z

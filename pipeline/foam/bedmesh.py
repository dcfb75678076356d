"""A grown bed's mesh: blockMesh's flat mesh with every point lifted onto the grown bed.

The heap's feedback on the CFD (`pipeline.heap.feedback`) runs the case again on the bed the
heap grew to. Its `parameters` hold that bed as `bedHeight`, the surface's height at every
node column (`sampling.node_heights`); after blockMesh, `deform` moves each point up by
`sampling.lift`: the bed stretched to -D..h, the gap squeezed to h..H, column by column. The
cells keep their indices, so the porous zone, the frozen bed points topoSet makes from it and
every probe keep their meaning; the points are the motion solver's rest positions.

`python -m pipeline.foam.bedmesh CASE` does it by hand (the template's Allrun calls it for a
grown case); a flat case has no `bedHeight` and is left alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pipeline.archive import replacing
from pipeline.bed import bilinear
from pipeline.errors import SolverError
from pipeline.foam.foamcase import POLY_MESH, FoamCase, vector_list_text
from pipeline.foam.sampling import BED_HEIGHT, lift, node_axes, node_heights

POINTS = POLY_MESH / "points"


def lifted(parameters: dict, points: np.ndarray) -> np.ndarray:
    """`points` (n, 3) [m] of the flat mesh, each lifted onto the grown bed."""
    x, z = node_axes(parameters)
    heights = node_heights(parameters)
    px, py, pz = points.T
    if heights.shape[0] == 1:  # the slice: one row of node columns
        under = np.interp(px, x, heights[0])
    else:
        under = bilinear((z, x), heights, (pz, px))
    out = points.copy()
    out[:, 1] = py + lift(parameters, py, under)
    return out


def deform(case: FoamCase) -> bool:
    """Lift the case's blockMesh points onto its grown bed (atomically); False for a flat bed."""
    parameters = case.parameters
    if BED_HEIGHT not in parameters:
        return False
    path = case.path / POINTS
    text = path.read_text(errors="replace")
    if "FoamFile" not in text:
        raise SolverError(f"{path}: no FoamFile header; is it blockMesh's?")
    header = text[: text.index("}", text.index("FoamFile")) + 1]  # ascii: controlDict's
    moved = lifted(parameters, case.points())
    with replacing(path) as tmp:
        tmp.write_text(f"{header}\n\n{vector_list_text(moved.tolist())}")
    return True


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m pipeline.foam.bedmesh CASE")
    deform(FoamCase(Path(sys.argv[1])))

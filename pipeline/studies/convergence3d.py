"""The grid convergence of the 3D potential tier's centreline projection Pi on square-15hz.

Per grid (cells across W, ascending, at least three, nested: each the last bisected): Pi,
cells, CG iterations, the median wall time of `repeats` solves and its split [s]; then the
observed order p of the three finest (`potential3d.observed_order`, h = W / cells), the
Richardson extrapolation Pi_inf = Pi_3 + (Pi_3 - Pi_2) / ((h_2/h_3)^p - 1), and each grid's
relative error (Pi - Pi_inf) / Pi_inf.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

from pipeline.errors import OptionError
from pipeline.scene import Scene, load_scene
from pipeline.studies import SQUARE, by_run, markdown
from pipeline.tiers import median_time
from pipeline.tiers import potential3d as p3

TITLE = "The 3D potential tier: grid convergence of the centreline projection"
GRIDS, QUICK_GRIDS = (12, 24, 48), (6, 12, 24)
COLUMNS = {
    "cells_per_half_width": ("1", "cells across W", "d"),
    "cells": ("1", "fluid cells, quarter tank", ","),
    "iterations": ("1", "CG iterations", None),
    "wall_s": ("s", "median wall time", ".3g"),
    "projection_ratio": ("1", "centreline projection on the mode of (2.1)", ".5f"),
    "error": ("1", "relative error against Pi_inf", "+.2%"),
}


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    return convergence(load_scene(SQUARE), QUICK_GRIDS if quick else GRIDS)


def convergence(scene: Scene, grids: tuple[int, ...], *, repeats: int = 3) -> xr.Dataset:
    if len(grids) < 3 or list(grids) != sorted(set(grids)):
        raise OptionError(f"grids = {grids!r}: need at least three, strictly ascending")
    rows, steps = [], {}
    for n in grids:
        wall, sol = median_time(lambda n=n: p3.solve(scene, cells_per_half_width=n), repeats)
        row = {"cells_per_half_width": n, "cells": sol.cells, "iterations": sol.iterations}
        row |= {"wall_s": wall, "projection_ratio": p3.centreline_projection(scene, sol)}
        rows.append(row | {f"{k}_s": t for k, t in sol.times.items()})
        steps = {f"{k}_s": ("s", f"{k} time (the last solve)", None) for k in sol.times}
    pi = np.array([r["projection_ratio"] for r in rows])
    h = scene.plate.half_width / np.array(grids)
    order = p3.observed_order(h, pi)
    limit = pi[-1] + (pi[-1] - pi[-2]) / ((h[-2] / h[-1]) ** order - 1.0)
    for r in rows:
        r["error"] = (r["projection_ratio"] - limit) / limit
    ds = by_run(rows, COLUMNS | steps, ("cells_per_half_width",))
    ds["wall_s"].attrs["long_name"] += f" of {repeats}"
    return ds.assign_attrs(
        scene_name=scene.name,
        observed_order=order,
        design_order=p3.DESIGN_ORDER,
        edge_limited_order=p3.EDGE_ORDER,
        extrapolated_projection_ratio=float(limit),
        solver_tolerance=p3.TOLERANCE,
    )


def table(ds: xr.Dataset) -> str:
    a = ds.attrs
    return (
        f"{markdown(ds, COLUMNS)}\n\n"
        f"Observed order {a['observed_order']:.3f} (the plate edge's wedge limits it to "
        f"{a['edge_limited_order']:.3f}, the scheme's is {a['design_order']:g}), Pi_inf = "
        f"{a['extrapolated_projection_ratio']:.5f}; a run's grid is {p3.DEFAULT_CELLS} cells "
        "across W."
    )

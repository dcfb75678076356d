"""The error of the 2D slice on every built-in scene: each cheap 3D tier's centreline against
its 2D twin at their defaults (`fidelity.slice_errors`, what `--accuracy` counts)."""

from __future__ import annotations

from typing import Any

import xarray as xr

from pipeline import fidelity
from pipeline.scene import builtin_names, load_scene
from pipeline.studies import by_run

TITLE = "The 2D slice against the 3D tank (potential flow, default grids)"
COLUMNS = {
    "scene": ("1", "built-in scene", ""),
    "tiers": ("1", "2D tier / 3D tier", ""),
    "projection_2d": ("1", "2D slice: projection / P0", ".4f"),
    "projection_3d": ("1", "3D centreline: projection / P0", ".4f"),
    "ratio": ("1", "3D / 2D", ".3f"),
    "slice_error": ("1", "max abs(p_2D - p_3D) / max abs(p_3D) under the plate", ".1%"),
}


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    cuts = [(n, c) for n in builtin_names() for c in fidelity.slice_errors(load_scene(n))]
    rows = [
        {"scene": n, "tiers": f"{c.tier_2d} / {c.setting_3d.tier}", "slice_error": c.error}
        | dict(zip(("projection_2d", "projection_3d"), c.projections, strict=True))
        | {"ratio": c.projections[1] / c.projections[0]}
        for n, c in cuts
    ]
    return by_run(rows, COLUMNS, ("scene", "tiers"))

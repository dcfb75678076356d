"""The convergence of the plate FEM (docs/design.md, "The plate as a plate") on flexible-90hz:
the first two rod-driven modes dry and wet and the forced shape's node on the centreline at
the drive, over the plate's mesh (cells along W), the potential grid of the water's added mass
(cells across W) and the modes kept, each varied with the other two at their defaults. Not
measured by the quick bench."""

from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

from pipeline import platefem, tiers
from pipeline.plate import FEM_CELLS, FEM_MODES, Water, WetPlate
from pipeline.scene import Scene, load_scene
from pipeline.studies import by_run, markdown
from pipeline.tiers.potential3d import DEFAULT_CELLS as WATER_GRID

TITLE = "The plate FEM: convergence in its mesh, the water's grid and the modes kept"
SCENE = "flexible-90hz"
DEFAULTS = {"cells": FEM_CELLS, "grid": WATER_GRID, "count": FEM_MODES}
VARIED = {"cells": (4, 8, 16), "grid": (8, 16, 32), "count": (4, 6, 8)}
NAMES = {
    "cells": "plate mesh, cells along W",
    "grid": "potential grid, cells across W",
    "count": "modes kept",
}
COLUMNS = {
    "varied": ("1", "varied", ""),
    "value": ("1", "value", "d"),
    "dofs": ("1", "plate dofs", "d"),
    "f_dry_1": ("Hz", "f_1 dry", ".2f"),
    "f_dry_2": ("Hz", "f_2 dry", ".2f"),
    "f_wet_1": ("Hz", "f_1 wet", ".3f"),
    "f_wet_2": ("Hz", "f_2 wet", ".2f"),
    "node_x_m": ("m", "first node of the forced shape on the centreline", ".5f"),
}


def convergence(scene: Scene, water: Water | None) -> list[dict[str, Any]]:
    """A row a value of VARIED, the others at DEFAULTS: the plate solved in `water`."""
    rows = []
    for name, values in VARIED.items():
        for value in values:
            o = DEFAULTS | {name: value}
            wet_plate = WetPlate.build(
                scene,
                water,
                cells=o["cells"],
                count=o["count"],
                options={"cells_per_half_width": o["grid"]},
            )
            f_wet, _ = wet_plate.wet()
            shape = wet_plate.shape(scene.forcing.frequency)
            line = platefem.nodal_lines(wet_plate.fe, shape, scene.plate)[0]
            dry = wet_plate.dry.frequency_hz
            row = {"varied": NAMES[name], "value": value, "dofs": int(wet_plate.fe.basis.N)}
            row |= {"f_dry_1": float(dry[0]), "f_dry_2": float(dry[1])}
            row |= {"f_wet_1": float(np.asarray(f_wet)[0]), "f_wet_2": float(np.asarray(f_wet)[1])}
            nodes = line["centreline_x_m"]  # the forced shape's nodes, from the rod out
            rows.append(row | {"node_x_m": nodes[0] if nodes else np.nan})
    return rows


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset | None:
    if quick:
        return None
    scene = load_scene(SCENE).replace("plate", model="fem")
    rows = convergence(scene, tiers.water())
    return by_run(rows, COLUMNS, ("varied", "value")).assign_attrs(scene_name=SCENE)


def table(ds: xr.Dataset) -> str:
    defaults = ", ".join(f"{NAMES[k]} {v}" for k, v in DEFAULTS.items())
    return f"{markdown(ds, COLUMNS)}\n\nThe defaults: {defaults}."

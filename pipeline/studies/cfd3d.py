"""The plate as it is: the 3D CFD, square-15hz at each level and every rigid scene at the
coarse one, beside the cheap 3D tier (no viscosity, no bed) and the 2D CFD (the slice's error);
then every setting on square-15hz (the 2D ones from `fidelity.load`) against its finest level.
`fidelity.cfd_3d_slices` reads this archive (`make data` packages it). Cases are kept under
`out`/cfd3d-runs: a repeated bench reruns nothing. Not measured by the quick bench."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from tqdm import tqdm

from pipeline import fidelity, plots, theory, tiers
from pipeline.archive import cf
from pipeline.bed import projection_ratio
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.studies import SQUARE, by_run, front, markdown
from pipeline.studies.pareto import rigid_scenes

TITLE = "The plate as it is: OpenFOAM on the quarter tank, and every tier against it"
COLUMNS = {
    "scene": ("1", "built-in scene", ""),
    "level": ("1", "3D CFD mesh level", ""),
    "cells": ("1", "cells of the quarter tank", ","),
    "periods": ("1", "periods run", "d"),
    "converged": ("1", "periodic (1)", "d"),
    "wall_s": ("s", "mesh tools and solver, one run", ".4g"),
    "projection": ("1", "3D CFD centreline: projection / P0", ".4f"),
    "against_finest": ("1", "against the finest level", "+.2%"),
    "projection_potential3d": ("1", "3D potential flow: projection / P0", ".4f"),
    "projection_foam": ("1", "the 2D CFD: projection / P0", ".4f"),
    "slice_error": ("1", "max abs(p_2D CFD - p_3D CFD) / max abs(p_3D CFD)", ".1%"),
    "p_s": ("1", "centreline p_s / P0", None),
}
FRONT = {
    "setting": ("1", "tier and resolution on square-15hz", ""),
    "front_wall_s": ("s", "wall time (the CFD: one run; else a median)", ".4g"),
    "front_error": ("1", "max abs(p - p_ref) / max abs(p_ref) on the centreline", ".2%"),
}


def measure(out: Path, *, quick: bool, ranks: int) -> xr.Dataset | None:
    if quick:
        return None
    foam3d, foam2d = tiers.cfd(3), tiers.cfd(2)
    pot3d = tiers.grid(3)
    runs = [(SQUARE, level) for level in foam3d.grid]
    runs += [(n, "coarse") for n in rigid_scenes() if n != SQUARE]
    rows, twins, work = [], {}, out / "cfd3d-runs"
    for name, level in tqdm(runs, desc="3D CFD", unit="case", disable=None):
        scene = load_scene(name)
        W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
        s3 = foam3d.setting(level, "backward", scene.mesh.steps_per_period)
        m3 = foam3d.measure(scene, s3, work, x=None, ranks=ranks, repeats=1)
        if name not in twins:  # once a scene, whatever the 3D level
            m2 = foam2d.measure(scene, foam2d.default(scene), work, x=None, ranks=ranks, repeats=1)
            folder = RunFolder.of(scene)  # the potential flow keeps no case: nothing is written
            twins[name] = (m2, pot3d.compute(scene, pot3d.default(scene), folder).centreline())
        m2, p3 = twins[name]
        row = {"scene": name, "level": level, "cells": m3.cells, "periods": m3.periods}
        row |= {"converged": int(m3.converged), "wall_s": m3.wall_s}
        row |= {"projection": projection_ratio(m3.x, m3.p_s, W, P0)}
        row |= {"projection_potential3d": p3.projection()}
        row |= {"projection_foam": projection_ratio(m2.x, m2.p_s, W, P0)}
        row |= {"slice_error": fidelity.slice_error(m2.x, m2.p_s, m3.x, m3.p_s, W)}
        rows.append(row | {"p_s": np.interp(fidelity.XW, np.asarray(m3.x) / W, m3.p_s) / P0})
    ds = by_run(rows, COLUMNS, ("scene",)).assign_attrs(ranks=ranks)
    finest = ds["projection"][len(foam3d.grid) - 1]  # square-15hz's levels come first
    ds["against_finest"] = (ds["projection"] / finest - 1).where(ds["scene"] == SQUARE)
    ds["against_finest"].attrs = cf(*COLUMNS["against_finest"][:2])
    return ds.merge(against(ds, pot3d, out).swap_dims(run="setting"))


def against(ds: xr.Dataset, pot3d: Any, out: Path) -> xr.Dataset:
    """Every setting on square-15hz against the 3D CFD's finest level there (`ds`'s)."""
    scene = load_scene(SQUARE)
    W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
    pareto, _ = fidelity.load(out)
    in_2d, in_3d = (np.nonzero(d["scene"].values == SQUARE)[0] for d in (pareto, ds))
    labels = [fidelity.setting_of(pareto, i).label for i in in_2d]
    walls, profiles = [*pareto["wall_s"].values[in_2d]], [*pareto["p_s"].values[in_2d]]
    for s in pot3d.settings():
        m = pot3d.measure(scene, s, None, x=None, ranks=1, repeats=3)
        labels, walls = [*labels, s.label], [*walls, m.wall_s]
        profiles.append(np.interp(fidelity.XW, np.asarray(m.x) / W, m.p_s) / P0)
    labels += [f"{tiers.cfd(3).name} {level}" for level in ds["level"].values[in_3d]]
    walls += list(ds["wall_s"].values[in_3d])
    p = np.array([*profiles, *ds["p_s"].values[in_3d]])
    errors = np.max(np.abs(p - p[-1]), axis=1) / np.max(np.abs(p[-1]))
    rows = [dict(zip(FRONT, row, strict=True)) for row in zip(labels, walls, errors, strict=True)]
    found = by_run(rows, FRONT, ("setting",))
    found["front_error"].attrs["long_name"] += f", p_ref: {labels[-1]}"
    return found


def table(ds: xr.Dataset) -> str:
    order = np.argsort(ds["front_wall_s"].values, kind="stable")
    return (
        f"{ds.attrs['ranks']} rank(s), from rest; the 2D CFD at its default.\n\n"
        f"{markdown(ds, COLUMNS)}\n\nEvery tier on {SQUARE} by wall time, against "
        f"{ds['setting'].values[-1]}:\n\n{markdown(ds.isel(setting=order), FRONT, 'setting')}"
    )


def figure(ds: xr.Dataset) -> Any:
    fig, ax = plots.subplots(1, 1, figsize=(6.0, 4.5))
    front(ax, list(ds["setting"].values), ds["front_wall_s"].values, ds["front_error"].values)
    ax.set(ylabel=f"centreline error against {ds['setting'].values[-1]}")
    ax.set_title(f"{SQUARE}: the slice and the plate as it is")
    return fig

"""The fidelity ladder measured (docs/design.md, "The fidelity ladder"): every 2D setting on
every rigid built-in scene (quick: square-15hz), its wall time and its error against the top
2D rung's finest setting on the same scene, the reference (`fidelity` reads this archive for
`--accuracy`; `make data` packages it). CFD cases are kept under `out`/pareto-runs: a repeated
bench reruns nothing."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from tqdm import tqdm

from pipeline import fidelity, plots, theory, tiers
from pipeline.bed import projection_ratio
from pipeline.fidelity import XW
from pipeline.scene import builtin_names, load_scene
from pipeline.studies import SQUARE, by_run, front, markdown
from pipeline.tiers import Setting

TITLE = "Bed pressure: every 2D tier and setting, speed against error"
REPEATS = 5  # timed repeats of the tiers that solve in-process
LABELS = ("scene", "label", *(f.name for f in dataclasses.fields(Setting)))
COLUMNS = {
    "label": ("1", "setting", ""),
    "scene": ("1", "scene", None),
    "tier": ("1", "bed-pressure tier", None),
    "cells_per_half_width": ("1", "cells across W (a grid, or the CFD mesh level)", None),
    "level": ("1", "CFD mesh level", None),
    "time_scheme": ("1", "CFD ddtScheme", None),
    "steps_per_period": ("1", "CFD time steps per period", None),
    "cells": ("1", "cells", "d"),
    "periods": ("1", "CFD periods run", "d"),
    "converged": ("1", "CFD: periodic (1)", "d"),
    "fit_periods": ("1", "CFD periods fitted (the last two of a run never periodic)", "d"),
    "change": ("1", "CFD: max abs change of p_s from the fit window before", ".2e"),
    "repeats": ("1", "timed repeats", "d"),
    "wall_s": ("s", f"wall time (median of {REPEATS}; the CFD: one run)", ".4g"),
    "projection": ("1", "projection of p_s on cos(pi x/2W) / P0", ".4f"),
    "error": ("1", "max abs(p_s - p_ref) / max abs(p_ref) on 0 <= x <= W", ".2%"),
    "role": ("1", "the reference, or on the Pareto front of the others", ""),
    "p_s": ("1", "in-phase bed pressure / P0 under the plate", None),
}


def rigid_scenes() -> list[str]:
    return [n for n in builtin_names() if load_scene(n).plate.kind == "rigid"]


def measure(out: Path, *, quick: bool, ranks: int) -> xr.Dataset:
    names = [SQUARE] if quick else rigid_scenes()
    grid = [s for tier in fidelity.slice_ladder() for s in tier.settings(quick=quick)]
    ref, rows = fidelity.slice_ladder()[-1].reference(quick=quick), []
    bar = tqdm(total=len(names) * len(grid), desc="pareto", unit="setting", disable=None)
    for name in names:
        scene, here = load_scene(name), []
        W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
        for s in grid:
            bar.set_postfix_str(f"{name}: {s.label}")
            tier = tiers.get(s.tier)
            m = tier.measure(scene, s, out / "pareto-runs", x=XW * W, ranks=ranks, repeats=REPEATS)
            p = np.interp(XW, np.asarray(m.x) / W, m.p_s) / P0
            here.append(
                {"scene": name, **dataclasses.asdict(s), **vars(m), "p_s": p, "label": s.label}
            )
            here[-1] |= {"converged": int(m.converged), "projection": projection_ratio(XW, p, 1, 1)}
            bar.update()
        p_ref = next(r["p_s"] for r in here if r["label"] == ref.label)
        for r in here:
            r["error"] = np.max(np.abs(r["p_s"] - p_ref)) / np.max(np.abs(p_ref))
        is_ref = np.array([r["label"] == ref.label for r in here])  # its 0: by construction
        wall, error = (np.array([r[k] for r in here]) for k in ("wall_s", "error"))
        edge = fidelity.front(wall, np.where(is_ref, np.inf, error))
        for i, r in enumerate(here):
            r["role"] = "reference" if is_ref[i] else "front" if i in edge else ""
        rows += here
    bar.close()
    ds = by_run(rows, COLUMNS, LABELS)
    ds["error"].attrs["long_name"] += f", p_ref: {ref.label}"
    return ds.assign_attrs(scene_name=names[0], reference=ref.label, quick=int(quick), ranks=ranks)


def table(ds: xr.Dataset) -> str:
    """Each scene's settings by wall time, the reference and the Pareto front marked."""
    text = [f"The CFD is timed once: mesh tools and solver, {ds.attrs['ranks']} rank(s)."]
    for scene in dict.fromkeys(ds["scene"].values.tolist()):
        v = ds.isel(run=ds["scene"].values == scene).sortby("wall_s")
        text += [f"### {scene}", markdown(v, COLUMNS)]
    return "\n\n".join(text)


def figure(ds: xr.Dataset) -> Any:
    measured = ds.isel(run=ds["label"].values != ds.attrs["reference"])
    scenes = list(dict.fromkeys(ds["scene"].values.tolist()))
    fig, axes = plots.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 4.2))
    for ax, scene in zip(np.atleast_1d(axes), scenes, strict=True):
        v = measured.isel(run=measured["scene"].values == scene)
        front(ax, list(v["label"].values), v["wall_s"].values, v["error"].values)
        ax.set(ylabel="bed-pressure error", title=scene)
    fig.suptitle(f"bed pressure: speed against error (reference: {ds.attrs['reference']})")
    return fig

"""The heap model under (2.1), against the closed form (2.12): every registered scheme on
several cell counts, the median wall time of runs of `paper-linear` to t~ = T_END and its
largest error; and every model by the method of characteristics to its own repose onset
(REPOSE_DEG), and at the onset of `paper` against `paper`."""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import numpy as np
import xarray as xr

from pipeline import plots, theory, tiers
from pipeline.bed import ModalField
from pipeline.heap.grid import Grid
from pipeline.heap.model import MODELS, make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.solve import evolve
from pipeline.studies import by_run, markdown

TITLE = "The heap model under (2.1): its schemes' speed and error, its models' repose onsets"
T_END, REPOSE_DEG, SCHEME = 0.2, 17.0, "characteristics"  # SCHEME: the models'
CELLS, QUICK_CELLS = (25, 50, 100, 200, 400, 800), (25, 50, 100)
COLUMNS = {
    "scheme": ("1", "heap scheme", ""),
    "cells": ("1", "cells on [0, 2W]", "d"),
    "wall_s": ("s", f"median wall time to t~ = {T_END}", ".3g"),
    "max_error": ("1", "max abs(h - eq. (2.12)) at the end", ".2e"),
}
MODEL_COLUMNS = {
    "model": ("1", "heap model", ""),
    "onset_t": ("1", "t~ of its own repose onset", ".5f"),
    "centre_h": ("1", "centre h/W there", ".5f"),
    "edge_h": ("1", "edge h/W there", ".5f"),
    "centre_h_at_paper": ("1", "centre h/W at the onset of paper", ".5f"),
    "diff_from_paper": ("1", "max abs(h - h_paper)/W there", ".5f"),
}


def grow(model: Any, scheme: str, cells: int, t_end: float | None, slope: float = math.inf) -> Any:
    """`model` on [0, 2W] with `cells` cells to t~ = `t_end` or to the repose `slope`."""
    s, every = SCHEMES.get(scheme), t_end or 0.01  # t_end: its one output
    problem = HeapProblem(
        model, s, Grid.cells(2.0, cells), repose_slope=slope, t_end=t_end, output_interval=every
    )
    return evolve(problem)


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    (cells, repeats), field = ((QUICK_CELLS, 3) if quick else (CELLS, 7)), ModalField.theory()
    rows, model = [], make_model("paper-linear", field)
    for name in SCHEMES:
        for n in cells:
            wall, ev = tiers.median_time(partial(grow, model, name, n, T_END), repeats)
            error = np.max(np.abs(ev.h[-1] - theory.heap_linear(ev.x, T_END)))
            rows.append({"scheme": name, "cells": n, "wall_s": wall, "max_error": error})
    ds = by_run(rows, COLUMNS, ("scheme", "cells"))
    ds["wall_s"].attrs["long_name"] = f"median wall time of {repeats} runs to t~ = {T_END}"
    n, slope = 100 if quick else 400, math.tan(math.radians(REPOSE_DEG))
    own = {m: grow(make_model(m, field), SCHEME, n, None, slope) for m in MODELS}
    at_paper = {m: grow(make_model(m, field), SCHEME, n, own["paper"].t[-1]).h[-1] for m in MODELS}
    rows = [
        {
            "model": m,
            "onset_t": ev.t[-1],
            "centre_h": ev.h[-1, 0],
            "edge_h": ev.h[-1, -1],
            "centre_h_at_paper": at_paper[m][0],
            "diff_from_paper": np.max(np.abs(at_paper[m] - at_paper["paper"])),
        }
        for m, ev in own.items()
    ]
    models = by_run(rows, MODEL_COLUMNS, ("model",)).swap_dims(run="model")
    return ds.merge(models).assign_attrs(model_cells=n, repose_deg=REPOSE_DEG)


def table(ds: xr.Dataset) -> str:
    models = f"{ds.attrs['model_cells']} cells, `{SCHEME}`, repose angle {REPOSE_DEG:g} degrees"
    onset = f"(2.12)'s closed-form onset: t~ = {theory.repose_onset(REPOSE_DEG):.5f}"
    tables = (markdown(ds, COLUMNS), f"{models}:", markdown(ds, MODEL_COLUMNS, "model"), onset)
    return "\n\n".join(tables) + "."


def figure(ds: xr.Dataset) -> Any:
    fig, ax = plots.subplots(1, 1, figsize=(6.5, 4.5))
    for s in dict.fromkeys(ds["scheme"].values):
        v = ds.isel(run=ds["scheme"].values == s)
        w, e = v["wall_s"].values * 1e3, np.maximum(v["max_error"].values, 1e-17)
        ax.loglog(w, e, "o-", label=str(s))
        for n, wi, ei in zip(v["cells"].values, w, e, strict=True):
            ax.annotate(str(n), (wi, ei), fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.set(xlabel="median wall time [ms]", ylabel="max error against (2.12)")
    ax.set_title(f"heap schemes, paper-linear to t~ = {T_END} (labels: cells)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return fig

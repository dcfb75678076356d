"""The final shape past the repose slope (docs/design.md, "The final shape"), square-15hz:
every tier's heap past the onset (`heapfoam run --past-repose [--feedback]`: the slices on
the default grid, the plan views on PLAN_CELLS), with and without feedback where the tier
has it (the 3D CFD without: each of its recomputations is a 3D case); then on the potential
tier's bed pressure the failed layer on nested grids and two time steps, the observed order
of convergence of the final centre height and of the time it was reached, the Richardson
estimate of the finest grid's error, beside the first regime's balance run on (it fills the
gap)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from pipeline import archive, stages, tiers
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.heap.schemes import SCHEMES
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.studies import SQUARE, by_run, markdown

TITLE = "The final shape past the repose slope: grid and step convergence"
CELLS, QUICK_CELLS = (50, 100, 200, 400), (25, 50, 100)
COLUMNS = {
    "past_onset": ("1", "past the onset", ""),
    "cells": ("1", "cells across the heap domain", "d"),
    "step": ("1", "step, / the default (Courant number and output interval)", ".2f"),
    "stop": ("1", "stop", ""),
    "t_onset_s": ("s", "onset", ".1f"),
    "h_onset": ("1", "centre h/W at onset", ".5f"),
    "h_final": ("1", "final centre h/W", ".5f"),
    "ratio": ("1", "final / onset", ".4f"),
    "t_final_s": ("s", "final shape reached", ".1f"),
    "wall_s": ("s", "wall time", ".1f"),
}


PLAN_CELLS = 40  # plan view: the onset is grid-independent to 0.4 % from 40 x 40 (heap.md)


def _runs(quick: bool) -> list[tuple[str, tiers.Rung]]:
    """(feedback, the highest rung run): every rung without feedback, with it all but the top
    (the 3D CFD: each recomputation is a 3D case); quick, the cheap slices without."""
    ladder = tiers.ladder()
    if quick:
        return [("off", [t for t in ladder if t.cheap and t.dims == 2][-1])]
    return [("off", ladder[-1]), ("on", ladder[-2])]


def _slice_tier() -> tiers.Rung:
    """The convergence's tier: the cheapest slice that solves the flow in the tank."""
    return next(t for t in tiers.ladder() if t.dims == 2 and isinstance(t, tiers.FeedsBack))


TIER_COLUMNS = {
    "tier": ("1", "bed pressure", ""),
    "view": ("1", "heap", ""),
    "feedback": ("1", "feedback", ""),
    "tier_stop": ("1", "stop", ""),
    "tier_t_onset_s": ("s", "onset", ".1f"),
    "tier_h_onset": ("1", "centre h/W at onset", ".5f"),
    "tier_h_final": ("1", "final centre h/W", ".5f"),
    "tier_ratio": ("1", "final / onset", ".4f"),
    "tier_t_final_s": ("s", "final shape reached", ".1f"),
    "at_rest": ("1", "volume at rest off the failed bed, /W^2 or W^3", ".3g"),
    "updates": ("1", "feedback recomputations", "d"),
    "tier_wall_s": ("s", "heap wall time", ".1f"),
}


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    return _tiers(out, quick=quick, ranks=ranks).merge(_convergence(out, quick=quick))


def _tiers(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    rows = []
    for feedback, top in _runs(quick):
        scene = load_scene(SQUARE).replace(
            "heap", regime="past-repose", feedback=feedback, plan_cells=PLAN_CELLS
        )
        stages.run(scene, out / "final-shape-runs", ranks=ranks, progress=False, tier=top.name)
        heaps = RunFolder.of(scene, out / "final-shape-runs").for_heap(scene).heaps
        for path in sorted(heaps.glob("heap-*.nc")):
            a = archive.read(path).attrs
            if a.get("regime") != "past-repose" or a.get("feedback", "off") != feedback:
                continue  # a heap that never reached the onset, or a tier without feedback
            rows.append(
                {
                    "tier": a["pressure"],
                    "view": "plan view" if "cells_z" in a else "slice",
                    "feedback": feedback,
                    "tier_stop": a["stop"],
                    "tier_t_onset_s": a["t_onset_s"],
                    "tier_h_onset": a["h_centre_onset"],
                    "tier_h_final": a["h_centre_final"],
                    "tier_ratio": a["final_onset_ratio"],
                    "tier_t_final_s": a["t_final_s"] if a["stop"] == "steady" else math.nan,
                    "at_rest": a["volume_at_rest"],
                    "updates": int(a.get("feedback_updates", 0)),
                    "tier_wall_s": a["wall_time_s"],
                }
            )
    return by_run(rows, TIER_COLUMNS, ("tier", "view", "feedback")).rename(run="tier_run")


def _convergence(out: Any, *, quick: bool) -> xr.Dataset:
    cells = QUICK_CELLS if quick else CELLS
    scene = load_scene(SQUARE).replace("heap", regime="past-repose")
    tier = _slice_tier()
    bed = tier.compute(scene, tier.default(scene), RunFolder.of(scene, out / "runs"))
    # the step is the Courant limit or the time to the next output, whichever is shorter (the
    # output interval on the coarser grids): halving both halves the step on every grid
    every, cfl = scene.heap.output_interval, SCHEMES.get(scene.heap.scheme).cfl
    runs = [("failed-layer", n, 1.0) for n in cells]
    runs += [("failed-layer", cells[-2], 0.5), ("as-before", cells[1], 1.0)]
    rows = []
    for past_onset, n, share in runs:
        s = scene.replace(
            "heap", past_onset=past_onset, cells=n, output_interval=share * every, cfl=share * cfl
        )
        a = run_heap(HeapProblem.of(s, bed, field="extension")).attrs
        rows.append(
            {
                "past_onset": past_onset,
                "cells": n,
                "step": share,
                "stop": a["stop"],
                "t_onset_s": a["t_onset_s"],
                "h_onset": a["h_centre_onset"],
                "h_final": a["h_centre_final"],
                "ratio": a["final_onset_ratio"],
                "t_final_s": a["t_final_s"] if a["stop"] == "steady" else math.nan,
                "wall_s": a["wall_time_s"],
            }
        )
    return by_run(rows, COLUMNS, ("past_onset", "cells", "step"))


def observed_order(values: np.ndarray) -> tuple[float, float]:
    """From three values on grids each twice as fine: the observed order p =
    log2(|f1 - f2| / |f2 - f3|) and the Richardson estimate of the finest's error,
    |f2 - f3| / (2^p - 1) (NaN where the differences do not shrink)."""
    coarse, fine = abs(values[0] - values[1]), abs(values[1] - values[2])
    if not (fine > 0 and coarse > fine):
        return math.nan, math.nan
    p = math.log2(coarse / fine)
    return p, fine / (2**p - 1)


def _nested(ds: xr.Dataset) -> np.ndarray:
    """The runs on the nested grids: the failed layer at the default step."""
    return (ds["past_onset"].values == "failed-layer") & (ds["step"].values == 1.0)


def table(ds: xr.Dataset) -> str:
    nested = _nested(ds)
    tiers_run = f"Every tier (plan views on {PLAN_CELLS} x {PLAN_CELLS} cells):"
    lines = [tiers_run, "", markdown(ds, TIER_COLUMNS, "tier_run"), ""]
    lines += ["On the potential tier's pressure, slice:", "", markdown(ds, COLUMNS), ""]
    for name, label in (("h_final", "final centre height"), ("t_final_s", "time to it [s]")):
        v = ds[name].values[nested][-3:]
        p, error = observed_order(v)
        lines.append(
            f"- {label}, the three finest grids: observed order {p:.2f}, the finest's grid "
            f"error about {error:.2g} (Richardson); {v[-1]:.5g} on the finest."
        )
    return "\n".join(lines)


def figure(ds: xr.Dataset) -> Any:
    from pipeline import plots

    fig, ax = plots.subplots(1, 1, figsize=(6.5, 4.2))
    nested = _nested(ds)
    n = ds["cells"].values[nested]
    ax.semilogx(n, ds["h_final"].values[nested], "o-", label="final centre h/W")
    ax.semilogx(n, ds["h_onset"].values[nested], "s--", label="centre h/W at the onset")
    ax.set(xlabel="cells across the heap domain", ylabel="h(0) / W")
    ax.set_title("square-15hz, potential tier, failed layer past the onset")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return fig

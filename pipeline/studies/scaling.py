"""How a finer grid costs (docs/design.md, "The studies"): the wall time of each stage against
its cells on square-15hz, and the exponent of the power law fitted to it, so a user sees what
a grid twice as fine costs before running it; then what a second rank buys the 3D CFD and
what more ranks would by Amdahl's law: past this machine's two cores the route is a cluster,
the sweep's Slurm profile (`heapfoam sweep --profile`).

Measured here: the potential flow in 2D and 3D on its grids, the heap to the repose onset and
past it to the steady shape in a slice and in plan view, and the 3D CFD's levels on one
rank and on two (the full bench only). The CFD's cost against its mesh level is read from the
packaged archives of the studies `pareto` (2D) and `cfd3d` (3D), which timed every level when
they ran: its wall time per period, since the periods to the periodic state depend on the
level and the scene, not on the cost of a step.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from pipeline import fidelity, tiers
from pipeline.errors import OptionError
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.studies import SQUARE, by_run, markdown
from pipeline.tiers import median_time

TITLE = "How a finer grid costs: wall time against cells, and ranks"
COLUMNS = {
    "stage": ("1", "stage", ""),
    "resolution": ("1", "resolution", ""),
    "cells": ("1", "cells", "d"),
    "cells_x": ("1", "heap cells along x", None),  # the heap's grid, as `--accuracy` sets it
    "repeats": ("1", "runs (median of)", "d"),
    "ranks": ("1", "ranks", "d"),
    "wall_s": ("s", "wall time", ".3g"),
    "source": ("1", "measured by", ""),
    "t_onset_s": ("s", "repose onset", ".2f"),
    "h_onset": ("1", "centre h/W at the onset", ".4f"),
    "final_ratio": ("1", "final / onset centre height", ".4f"),
    "t_final_s": ("s", "final shape reached", ".1f"),
}
HEAP = ("cells_x", *fidelity.HEAP_ANSWERS)  # NaN where not a heap's
SLICE = (100, 200, 400, 800)  # the heap's cells on [0, 2W]
PLAN = (20, 40, 60, 100)  # plan cells along x, to the onset
PAST_PLAN = (20, 40, 60)  # past the onset (100 takes minutes: docs/results/speed.md)
QUICK_SLICE = (100, 200)  # the quick bench's
REPEATS = 3
AMDAHL_RANKS = (4, 8, 16, 32)
ACCURACIES = (0.001, 0.005, 0.01, 0.02, 0.05)  # the table of what `heap --accuracy` takes
RANK_LEVELS = ("coarse", "medium", "fine")  # the 3D CFD on one rank and two
BY_RANKS = "CFD in 3D, a period, by ranks"
MEASURED = "this study"


def row(stage: str, resolution: str, cells: int, wall: float, **more: Any) -> dict[str, Any]:
    """A row of the table: a heap's answers NaN unless `more` gives them."""
    out = {"stage": stage, "resolution": resolution, "cells": int(cells), "wall_s": wall}
    out |= {"repeats": REPEATS, "ranks": 1, "source": MEASURED} | dict.fromkeys(HEAP, math.nan)
    return out | more


def potential_rows(quick: bool, work: Path) -> list[dict[str, Any]]:
    """The cheap tiers on their grids (`GridTier.settings`); the quick bench: the 2D only."""
    scene, rows = load_scene(SQUARE), []
    for tier in tiers.ladder():
        if not (isinstance(tier, tiers.GridTier) and tier.cheap) or (quick and tier.dims == 3):
            continue
        for setting in tier.settings(quick=quick):
            m = tier.measure(scene, setting, work, x=None, ranks=1, repeats=REPEATS)
            rows.append(row(f"{tier.name} flow", tier.label(setting), m.cells, m.wall_s))
    return rows


def timed_heap(scene: Any, bed: Any, repeats: int) -> tuple[float, int, dict[str, float]]:
    """The median wall time of `repeats` heaps of `scene` on `bed`, the heap's cells, and
    where it reached the onset and its final shape (a grid's answers beside its cost)."""
    problem = HeapProblem.of(scene, bed)
    wall, ds = median_time(lambda: run_heap(problem), repeats)
    a = ds.attrs
    if scene.heap.regime == "past-repose":
        answers = {"t_onset_s": a["t_onset_s"], "h_onset": a["h_centre_onset"]}
        answers |= {"final_ratio": a["final_onset_ratio"], "t_final_s": a["t_final_s"]}
    else:  # it stopped at the onset: its last heights are the onset's, at the centre first
        answers = {
            "t_onset_s": a["t_stop"] * a["tau_s"],
            "h_onset": float(ds["h"].values[-1].flat[0]),
        }
    answers["cells_x"] = ds.sizes["x"]
    return wall, ds.sizes["x"] * ds.sizes.get("z", 1), answers


def heap_rows(quick: bool) -> list[dict[str, Any]]:
    """The heap on the potential flow's bed pressure, in a slice and in plan view."""
    scene, rows = load_scene(SQUARE), []
    past = scene.replace("heap", regime="past-repose")
    folder = RunFolder.of(scene)  # the potential flow keeps no case: nothing is written
    flat, plan = tiers.grid(2), tiers.grid(3)
    bed = flat.compute(scene, flat.default(scene), folder)
    for stage, base in (
        (fidelity.heap_stage(2, False), scene),
        (fidelity.heap_stage(2, True), past),
    ):
        for n in QUICK_SLICE if quick else SLICE:
            wall, cells, answers = timed_heap(base.replace("heap", cells=n), bed, REPEATS)
            rows.append(row(stage, f"{n} cells", cells, wall, **answers))
    if quick:
        return rows
    bed = plan.compute(scene, plan.default(scene), folder)
    for stage, base, grids, repeats in (
        (fidelity.heap_stage(3, False), scene, PLAN, REPEATS),
        (fidelity.heap_stage(3, True), past, PAST_PLAN, 1),
    ):
        for n in grids:
            wall, cells, answers = timed_heap(base.replace("heap", plan_cells=n), bed, repeats)
            more = {"repeats": repeats} | answers
            rows.append(row(stage, f"{n} plan cells", cells, wall, **more))
    return rows


def packaged_cfd_rows(out: Path) -> list[dict[str, Any]]:
    """The CFD on square-15hz at each mesh level, as the studies pareto and cfd3d timed it
    (their full archives in `out`, else the packaged ones): the default time scheme and the
    measured step a period nearest the default, a period's wall time (the whole run's over
    its periods)."""
    (pareto, at_2d), (cfd3d, at_3d) = (
        fidelity.load(out, f) for f in (fidelity.FILE, fidelity.FILE_3D)
    )
    mesh = load_scene(SQUARE).mesh
    slice_runs = (pareto["scene"] == SQUARE) & (pareto["tier"] == tiers.cfd(2).name)
    slice_runs &= pareto["time_scheme"] == mesh.time_scheme
    steps = pareto["steps_per_period"].values[slice_runs.values]
    nearest = steps[np.argmin(np.abs(steps - mesh.steps_per_period))]
    slice_runs &= pareto["steps_per_period"] == nearest
    return [
        *per_period(pareto, slice_runs, "CFD in a slice, a period", by("pareto", at_2d)),
        *per_period(cfd3d, cfd3d["scene"] == SQUARE, "CFD in 3D, a period", by("cfd3d", at_3d)),
    ]


def by(study: str, path: Path) -> str:
    """Who measured a row read from the archive at `path`: `study`, or its packaged copy."""
    return f"{study} (packaged)" if path.parent == fidelity.DATA else study


def per_period(ds: xr.Dataset, pick: xr.DataArray, stage: str, source: str) -> list[dict]:
    """A row a run `pick` of the packaged study's archive `ds`: its wall time over its
    periods, on the ranks the study ran."""
    repeats = ds["repeats"].values if "repeats" in ds else np.ones(ds.sizes["run"], int)
    steps = ds["steps_per_period"].values if "steps_per_period" in ds else None
    return [
        row(
            stage,
            f"level {ds['level'].values[i]}"
            + ("" if steps is None else f", {steps[i]} steps a period"),
            int(ds["cells"].values[i]),
            float(ds["wall_s"].values[i]) / int(ds["periods"].values[i]),
            repeats=int(repeats[i]),
            ranks=int(ds.attrs["ranks"]),
            source=source,
        )
        for i in np.flatnonzero(pick.values)
    ]


def rank_rows(work: Path) -> list[dict[str, Any]]:
    """The 3D CFD on one rank and on two at each level: a period's wall time
    (the run's, mesh tools and decomposition included, over its periods)."""
    scene, foam3d, rows = load_scene(SQUARE), tiers.cfd(3), []
    for level in RANK_LEVELS:
        setting = foam3d.setting(level, scene.mesh.time_scheme, scene.mesh.steps_per_period)
        for ranks in (1, 2):
            folder = work / f"ranks-{ranks}"
            m = foam3d.measure(scene, setting, folder, x=None, ranks=ranks, repeats=1)
            per_period = m.wall_s / m.periods
            more = {"repeats": 1, "ranks": ranks}
            rows.append(row(BY_RANKS, foam3d.label(setting), m.cells, per_period, **more))
    return rows


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    work = Path(out) / "scaling-runs"
    rows = potential_rows(quick, work) + heap_rows(quick) + packaged_cfd_rows(Path(out))
    if not quick:
        rows += rank_rows(work)
    return by_run(rows, COLUMNS, ("stage", "resolution"))


def exponent(cells: np.ndarray, wall: np.ndarray) -> float:
    """b of wall = a cells^b, fitted by least squares in log-log; NaN from fewer than 2 grids."""
    if len(cells) < 2:
        return math.nan
    return float(np.polyfit(np.log(cells), np.log(wall), 1)[0])


def amdahl(one: float, two: float) -> tuple[float, dict[int, float]]:
    """The parallel share p of a run from its wall times on one and two ranks, t(n) = t(1)
    ((1 - p) + p / n), and the speed-up 1 / ((1 - p) + p / n) it gives at `AMDAHL_RANKS`."""
    p = min(1.0, max(0.0, 2.0 * (1.0 - two / one)))
    return p, {n: 1.0 / ((1.0 - p) + p / n) for n in AMDAHL_RANKS}


def table(ds: xr.Dataset) -> str:
    stage, wall, cells = ds["stage"].values, ds["wall_s"].values, ds["cells"].values
    lines = [markdown(ds, COLUMNS), "", "The exponent b of wall time ~ cells^b, by stage:", ""]
    by_ranks = stage == BY_RANKS
    for name in dict.fromkeys(stage[~by_ranks]):
        pick = stage == name
        lines.append(f"- {name}: b = {exponent(cells[pick], wall[pick]):.2f}")
    ranks, resolution = ds["ranks"].values, ds["resolution"].values
    if np.any(by_ranks):
        lines += ["", "The 3D CFD on one rank and on two, and Amdahl's law through them:", ""]
    for level in dict.fromkeys(resolution[by_ranks]):
        at = by_ranks & (resolution == level)
        one, two = (float(wall[at & (ranks == r)][0]) for r in (1, 2))
        share, speedup = amdahl(one, two)
        projected = ", ".join(f"{n} ranks {s:.2f}" for n, s in speedup.items())
        lines.append(
            f"- {level} ({int(cells[at][0])} cells): {one:.3g} s a period on one rank, "
            f"{two:.3g} s on two (speed-up {one / two:.2f}); a parallel share of {share:.2f}, "
            f"which projects a speed-up of {projected}."
        )
    lines += ["", *accuracy_lines(ds)]
    return "\n".join(lines)


def accuracy_lines(ds: xr.Dataset) -> list[str]:
    """What `heap --accuracy A` takes from these rows (`fidelity.heap_grid`), for a few A."""
    stages = [(d, past) for d in (2, 3) for past in (False, True)]
    answered = np.isfinite(ds["t_onset_s"].values)
    stages = [
        sd
        for sd in stages
        if np.sum(answered & (ds["stage"] == fidelity.heap_stage(*sd)).values) > 1
    ]
    if not stages:
        return []
    head = " | ".join(f"`--accuracy {a:g}`" for a in ACCURACIES)
    out = ["The heap grid `heap --accuracy A` takes from these rows:", ""]
    out += [f"| heap | {head} |", "|---" * (len(ACCURACIES) + 1) + "|"]
    for dims, past in stages:
        cells = []
        for a in ACCURACIES:
            try:
                g = fidelity.heap_grid(a, dims, past, ds)
                cells.append(f"{g.cells} ({g.error:.2%}, {g.wall_s:.3g} s)")
            except OptionError as exc:
                cells.append(f"refused ({str(exc).rpartition('; ')[2]})")
        out.append(f"| {fidelity.heap_stage(dims, past)} | " + " | ".join(cells) + " |")
    return out

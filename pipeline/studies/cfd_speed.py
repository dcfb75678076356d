"""The CFD's run path, start and solver settings side by side: the coarse CFD of CASES (2D and
3D), each variant of VARIANTS run from scratch REPEATS times, alternating, each geometry on its
default ranks (`tiers.foam.DEFAULT_RANKS`: the slice serial, the quarter tank on 2; the
bench's --np is not used): periods to periodic, the solver's wall time per period and per cell
and step (medians), and the projection against the case's first variant, c5eba6e's path (a
pimpleFoam process per period, GAMG, correctPhi). Not measured by the quick bench."""

from __future__ import annotations

import statistics
from pathlib import Path

import xarray as xr
from tqdm import tqdm

from pipeline import theory, tiers
from pipeline.bed import projection_ratio
from pipeline.scene import load_scene
from pipeline.studies import SQUARE, by_run, markdown

TITLE = "The CFD's run path, start and solver settings"
REPEATS = 3
LOOSE = {"pTolerance": 1e-6, "pcorrTolerance": 1e-6, "UTolerance": 1e-7}
BEFORE = "c5eba6e's path"
DEFAULT = "default: all three"
GAMG = {"symmetricSolver": "GAMG"}
OLD = GAMG | {"correctPhi": "yes"}  # c5eba6e's solver settings
# name: the scene's [mesh] start, the solver controls replaced (foam.case.SOLVER_CONTROLS),
# and a solver process per period (c5eba6e's path) or one for the run
VARIANTS: dict[str, tuple[str, dict[str, float | int | str], bool]] = {
    BEFORE: ("rest", OLD, True),
    "one process (alone)": ("rest", OLD, False),
    "PCG (alone)": ("rest", {"correctPhi": "yes"}, True),
    "no correctPhi (alone)": ("rest", GAMG, True),
    DEFAULT: ("rest", {}, False),
    "potential-flow start": ("potential-flow", {}, False),
    "1 outer corrector": ("rest", {"nOuterCorrectors": 1}, False),
    "no non-orthogonal corrector": ("rest", {"nNonOrthCorr": 0}, False),
    "looser tolerances (1e-6)": ("rest", LOOSE, False),
}
# every variant on the 2D default; the default against c5eba6e's path on the 3D coarse case
# and on the other plate kinds: (scene, dims, variants)
CASES = (
    (SQUARE, 2, tuple(VARIANTS)),
    (SQUARE, 3, (BEFORE, DEFAULT)),
    ("rigid-long-30hz", 2, (BEFORE, DEFAULT)),
    ("flexible-60hz", 2, (BEFORE, DEFAULT)),
)
COLUMNS = {
    "scene": ("1", "built-in scene", ""),
    "dims": ("1", "dimensions", "d"),
    "variant": ("1", "start and solver settings", ""),
    "cells": ("1", "cells", "d"),
    "ranks": ("1", "MPI ranks (1: serial)", "d"),
    "periods": ("1", "periods run", "d"),
    "converged": ("1", "periodic (1)", "d"),
    "change_2": ("1", "cycle-to-cycle change of p_s after period 2", ".2e"),
    "change_last": ("1", "cycle-to-cycle change of p_s after the last period", ".2e"),
    "solver_s": ("s", "pimpleFoam wall time, median of the repeats", ".3g"),
    "s_per_period": ("s", "pimpleFoam wall time per period", ".3g"),
    "us_per_cell_step": ("us", "core time per cell and time step", ".3g"),
    "projection": ("1", "projection / P0 of the fitted p_s", ".4f"),
    "against_first": ("1", "against the case's first variant", "+.2%"),
}


def measure(out: Path, *, quick: bool, ranks: int) -> xr.Dataset | None:
    if quick:
        return None
    from pipeline.foam import bedfit, case, runner
    from pipeline.tiers.foam import ranks_for, start_field

    runs = [(n, d, v) for n, d, variants in CASES for v in variants]
    seconds: list[list[float]] = [[] for _ in runs]
    done: list = [None] * len(runs)
    bar = tqdm(total=REPEATS * len(runs), desc="cfd speed", unit="run", disable=None)
    for _ in range(REPEATS):
        for i, (name, dims, variant) in enumerate(runs):
            bar.set_postfix_str(f"{name} {dims}D {variant}")
            start, controls, each_period = VARIANTS[variant]
            s = load_scene(name).replace("mesh", start=start)
            where = out / "cfd-speed-runs" / f"{name}-{dims}d-{i}"
            n = ranks_for(dims, None)
            case.generate(
                s, where, n_subdomains=n, dims=dims, controls=controls, water=tiers.water()
            )
            case.clean_outputs(where)
            solved = runner.solve(
                s,
                where,
                ranks=n,
                progress=False,
                initial=start_field(s, dims),
                each_period=each_period,
            )
            seconds[i].append(solved.stage_seconds["pimpleFoam"])
            done[i] = (s, solved, bedfit.extract(s, where))
            bar.update()
    bar.close()
    rows, first = [], {}
    for (name, dims, variant), walls, (s, solved, fit) in zip(runs, seconds, done, strict=True):
        wall, steps = statistics.median(walls), solved.periods * s.mesh.steps_per_period
        P0, W = theory.pressure_amplitude(s), s.plate.half_width
        n = ranks_for(dims, None)
        row = {"scene": name, "dims": dims, "variant": variant, "cells": solved.cells, "ranks": n}
        row |= {"periods": solved.periods, "converged": int(solved.converged)}
        row |= {"change_2": solved.changes[0], "change_last": solved.changes[-1]}
        row |= {"solver_s": wall, "s_per_period": wall / solved.periods}
        row |= {"us_per_cell_step": 1e6 * wall * n / (solved.cells * steps)}
        row["projection"] = projection_ratio(fit["x"].values, fit["p_s"].values, W, P0)
        row["against_first"] = (
            row["projection"] / first.setdefault((name, dims), row["projection"]) - 1
        )
        rows.append(row)
    return by_run(rows, COLUMNS, ("scene", "variant")).assign_attrs(repeats=REPEATS)


def table(ds: xr.Dataset) -> str:
    runs = f"{ds.attrs['repeats']} runs of each from scratch, alternating"
    return f"{runs}.\n\n{markdown(ds, COLUMNS)}"

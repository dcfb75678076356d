"""The CFD's run path, time step, correctors and ranks side by side: the coarse CFD of CASES
(2D and 3D), each variant of VARIANTS run from scratch REPEATS times, alternating: periods to
periodic, the solver's wall and CPU time (medians), and the projection against the case's
finest run (the most steps, 2 outer and 1 non-orthogonal corrector) and against fa73e7e's
default (60 steps, 2 outer, 1 non-orthogonal). The defaults (`[mesh] steps_per_period`,
`foam.case.SOLVER_CONTROLS`) are the cheapest variant of the 2D square-15hz whose projection is
within 0.5 % of both (issue 25). Not measured by the quick bench."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from pathlib import Path

import xarray as xr
from tqdm import tqdm

from pipeline import theory, tiers
from pipeline.bed import projection_ratio
from pipeline.scene import load_scene
from pipeline.studies import SQUARE, by_run, markdown

TITLE = "The CFD's run path, time step, correctors and ranks"
REPEATS = 3


@dataclass(frozen=True)
class Variant:
    """A scene's `[mesh] steps_per_period`, the solver controls replaced
    (`foam.case.SOLVER_CONTROLS`), a solver process per period (c5eba6e's path) or one for
    the run, and the MPI ranks (None: `tiers.foam.ranks_for`)."""

    steps: int
    controls: dict[str, float | int | str] = field(default_factory=dict)
    each_period: bool = False
    ranks: int | None = None


def correctors(outer: int, non_orth: int) -> dict[str, float | int | str]:
    return {"nOuterCorrectors": outer, "nNonOrthCorr": non_orth}


def name(steps: int, outer: int, non_orth: int) -> str:
    return f"{steps} steps, {outer} outer, {non_orth} non-orth."


OLD = correctors(2, 1)  # fa73e7e's correctors
LOOSE = {"pTolerance": 1e-6, "pcorrTolerance": 1e-6, "UTolerance": 1e-7}  # 100 times looser
BEFORE = "c5eba6e's path (60 steps, 2 outer, 1 non-orth.; GAMG, correctPhi, a process a period)"
FINEST = name(120, 2, 1)
PREVIOUS = name(60, 2, 1)  # fa73e7e's default
DEFAULT = name(48, 1, 0)  # the default now
VARIANTS: dict[str, Variant] = {
    BEFORE: Variant(60, OLD | {"symmetricSolver": "GAMG", "correctPhi": "yes"}, True),
    **{
        name(steps, *c): Variant(steps, correctors(*c))
        for steps in (120, 60, 48, 40)
        for c in ((2, 1), (1, 0))
    },
    name(48, 2, 0): Variant(48, correctors(2, 0)),
    name(48, 1, 1): Variant(48, correctors(1, 1)),
    f"{DEFAULT}, tolerances 1e-6": Variant(48, LOOSE),
    f"{PREVIOUS}, 1 rank": Variant(60, OLD, ranks=1),
    f"{DEFAULT}, 1 rank": Variant(48, ranks=1),
    f"{DEFAULT}, 2 ranks": Variant(48, ranks=2),
}
BY_RANKS = tuple(v for v in VARIANTS if v.endswith(("rank", "ranks")))
# the whole table on the 2D default; the finest, fa73e7e's and today's default on the other
# plate kinds; the 3D coarse case on 1 and 2 ranks: (scene, dims, variants)
CASES = (
    (SQUARE, 2, (*(v for v in VARIANTS if v not in BY_RANKS), BY_RANKS[-1])),
    ("rigid-long-30hz", 2, (FINEST, PREVIOUS, DEFAULT)),
    ("flexible-60hz", 2, (FINEST, PREVIOUS, DEFAULT)),
    (SQUARE, 3, BY_RANKS),
)
COLUMNS = {
    "scene": ("1", "built-in scene", ""),
    "dims": ("1", "dimensions", "d"),
    "variant": ("1", "time steps a period, PIMPLE correctors, run path", ""),
    "cells": ("1", "cells", "d"),
    "ranks": ("1", "MPI ranks (1: serial)", "d"),
    "periods": ("1", "periods run", "d"),
    "converged": ("1", "periodic (1)", "d"),
    "change_last": ("1", "cycle-to-cycle change of p_s after the last period", ".2e"),
    "solver_s": ("s", "pimpleFoam wall time, median of the repeats", ".3g"),
    "cpu_s": ("s", "pimpleFoam CPU time (rank 0), median", ".3g"),
    "s_per_period": ("s", "pimpleFoam wall time per period", ".3g"),
    "us_per_cell_step": ("us", "core time per cell and time step", ".3g"),
    "projection": ("1", "projection / P0 of the fitted p_s", ".4f"),
    "against_finest": ("1", "against the finest run (120 steps, 2 outer, 1 non-orth.)", "+.2%"),
    "against_previous": ("1", "against fa73e7e's default (60 steps, 2 outer, 1 non-orth.)", "+.2%"),
}


def measure(out: Path, *, quick: bool, ranks: int) -> xr.Dataset | None:
    if quick:
        return None
    from pipeline.foam import bedfit, case, logs, runner
    from pipeline.tiers.foam import ranks_for, start_field

    runs = [(n, d, v) for n, d, variants in CASES for v in variants]
    seconds: list[list[tuple[float, float]]] = [[] for _ in runs]
    done: list = [None] * len(runs)
    bar = tqdm(total=REPEATS * len(runs), desc="cfd speed", unit="run", disable=None)
    for _ in range(REPEATS):
        for i, (scene, dims, label) in enumerate(runs):
            bar.set_postfix_str(f"{scene} {dims}D {label}")
            v = VARIANTS[label]
            s = load_scene(scene).replace("mesh", steps_per_period=v.steps)
            where = out / "cfd-speed-runs" / f"{scene}-{dims}d-{i}"
            n = ranks_for(v.ranks)
            case.generate(
                s, where, n_subdomains=n, dims=dims, controls=v.controls, water=tiers.water()
            )
            case.clean_outputs(where)
            solved = runner.solve(
                s,
                where,
                ranks=n,
                progress=False,
                initial=start_field(s, dims),
                each_period=v.each_period,
            )
            cpu = logs.cpu_seconds(where / "log.pimpleFoam")
            seconds[i].append((solved.stage_seconds["pimpleFoam"], cpu))
            done[i] = (s, n, solved, bedfit.extract(s, where))
            bar.update()
    bar.close()
    rows = []
    for (scene, dims, label), times, (s, n, solved, fit) in zip(runs, seconds, done, strict=True):
        wall = statistics.median(t[0] for t in times)
        steps = solved.periods * s.mesh.steps_per_period
        P0, W = theory.pressure_amplitude(s), s.plate.half_width
        row = {"scene": scene, "dims": dims, "variant": label, "cells": solved.cells, "ranks": n}
        row |= {"periods": solved.periods, "converged": int(solved.converged)}
        row |= {"change_last": solved.changes[-1]}
        row |= {"solver_s": wall, "cpu_s": statistics.median(t[1] for t in times)}
        row |= {"s_per_period": wall / solved.periods}
        row |= {"us_per_cell_step": 1e6 * wall * n / (solved.cells * steps)}
        row["projection"] = projection_ratio(fit["x"].values, fit["p_s"].values, W, P0)
        rows.append(row)
    for row in rows:
        case_of = [r for r in rows if (r["scene"], r["dims"]) == (row["scene"], row["dims"])]
        for key, ref in (("against_finest", FINEST), ("against_previous", PREVIOUS)):
            # the 3D rows' references: fa73e7e's default on one rank
            refs = [r for r in case_of if r["variant"].startswith(ref)]
            row[key] = row["projection"] / refs[0]["projection"] - 1 if refs else float("nan")
    return by_run(rows, COLUMNS, ("scene", "variant")).assign_attrs(repeats=REPEATS)


def table(ds: xr.Dataset) -> str:
    runs = f"{ds.attrs['repeats']} runs of each from scratch, alternating"
    return f"{runs}.\n\n{markdown(ds, COLUMNS)}"

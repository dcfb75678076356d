"""Today's code against the commit the speed work started from (BASE), side by side in one
run: each case as a user runs it, `python -m pipeline ...` in a fresh process, on BASE's tree
(checked out of this clone's git history into the bench folder) and on today's, one after the
other, with the answer each gives beside its time, so a time is compared at an unchanged answer.

The heap's time is the one its archive records (`wall_time_s`: the heap alone, not the bed
pressure, extracted before it); `show`'s is the second call's, the process's whole wall time.
The 2D CFD's side by side is the study `cfd-speed`'s.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any

import xarray as xr

from pipeline import archive, tiers
from pipeline.studies import SQUARE, by_run
from pipeline.tiers import median_time

TITLE = "Today against e1271e8, side by side: the same cases, the same answers"
BASE = "e1271e8"  # where issue 25's measurements were taken
TODAY = Path(__file__).resolve().parents[2]  # the tree `pipeline` is imported from
REPEATS = 3  # a case under a minute; a longer one runs once
SLOW = 60.0  # [s]
COLUMNS = {
    "case": ("1", "case", ""),
    "command": ("1", "command", ""),
    "base_s": ("s", f"{BASE}", ".3g"),
    "today_s": ("s", "today", ".3g"),
    "speedup": ("1", "speed-up", ".1f"),
    "answer": ("1", "answer compared", ""),
    "base_answer": ("1", f"{BASE}'s answer", ".6g"),
    "today_answer": ("1", "today's answer", ".6g"),
}
PLAN_CELLS = ("--set", "heap.plan_cells=100")


@dataclass(frozen=True)
class Case:
    name: str
    args: tuple[str, ...]  # the command's, after `python -m pipeline`
    answer: str | None  # the heap archive's attribute compared; None: a `show`, timed alone
    on_base: bool = True  # BASE's plan view past the onset gave no result in 10.5 min (issue 25)
    as_base: tuple[str, ...] = ()  # today's spelling of BASE's behaviour, where a default changed


def cases() -> tuple[Case, ...]:
    """The cases, on the potential flow of the slice and of the plate as it is."""
    flat, plan = tiers.grid(2).name, tiers.grid(3).name
    return (
        Case(
            f"plan view 100 x 100, {plan}, to the onset",
            ("heap", SQUARE, "--pressure", plan, *PLAN_CELLS),
            "t_stop",
        ),
        Case(
            f"slice, {flat}, past the onset, the first regime's balance on",
            ("heap", SQUARE, "--pressure", flat, "--past-repose"),
            "t_stop",  # it reaches the plate, in both: when
            as_base=("--set", "heap.past_onset=as-before"),
        ),
        Case(
            f"slice, {flat}, past the onset, today's default (the failed layer)",
            ("heap", SQUARE, "--pressure", flat, "--past-repose"),
            "h_centre_final",
            on_base=False,
        ),
        Case(
            f"plan view 100 x 100, {plan}, past the onset (the failed layer)",
            ("heap", SQUARE, "--pressure", plan, "--past-repose", *PLAN_CELLS),
            "h_centre_final",
            on_base=False,
        ),
        Case("show flexible-60hz, the second time", ("show", "flexible-60hz"), None),
    )


def checkout(out: Path) -> Path | None:
    """BASE's tree under `out`, from the git history of this package's clone (None if it is
    not a clone, as from a wheel)."""
    tree = out / f"tree-{BASE}"
    if (tree / "pipeline" / "__init__.py").is_file():
        return tree
    try:
        tar = subprocess.run(
            ["git", "archive", BASE, "pipeline"], cwd=TODAY, capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    with tarfile.open(fileobj=BytesIO(tar)) as files:
        files.extractall(tree, filter="data")
    return tree


def run(tree: Path, args: tuple[str, ...], runs: Path) -> None:
    """`python -m pipeline ARGS` on `tree`, its runs under `runs`."""
    env = os.environ | {"PYTHONPATH": str(tree)}
    subprocess.run(
        [sys.executable, "-m", "pipeline", *args, "--runs", str(runs)],
        cwd=runs.parent,
        env=env,
        check=True,
        capture_output=True,
    )


def timed(tree: Path, args: tuple[str, ...], answer: str | None, work: Path) -> tuple[float, float]:
    """The case's time on `tree` and its answer: a heap's archive time and attribute, or the
    second `show`'s wall time; the median over REPEATS where the first takes under SLOW."""
    runs = work / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    if answer is None:
        run(tree, args, runs)  # the first `show` solves and keeps what the second reads
        return median_time(lambda: run(tree, args, runs), REPEATS)[0], math.nan
    run(tree, extract(args), runs)
    times, value, out = [], math.nan, work / "heap.nc"
    while len(times) < (1 if times and times[0] > SLOW else REPEATS):
        run(tree, (*args, "--out", str(out)), runs)
        ds = archive.read(out)
        times.append(float(ds.attrs["wall_time_s"]))
        value = float(ds.attrs[answer])
    return statistics.median(times), value


def extract(args: tuple[str, ...]) -> tuple[str, ...]:
    """The `extract` a heap command `args` reads: its tier, and its scene with its --set
    (e1271e8 names a scene with a --set after it, and looks for its pressure there)."""
    sets = [a for i, a in enumerate(args) if "--set" in args[max(0, i - 1) : i + 1]]
    return ("extract", args[1], "--tier", args[args.index("--pressure") + 1], *sets)


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset | None:
    if quick:
        return None
    out = Path(out).resolve() / "since-runs"  # the runs are started in folders of their own
    base, rows = checkout(out), []
    for i, case in enumerate(cases()):
        row = {"case": case.name, "command": "heapfoam " + " ".join(case.args)}
        today = (*case.args, *case.as_base)
        now_s, now = timed(TODAY, today, case.answer, out / f"today-{i}")
        then_s, then = math.nan, math.nan
        if case.on_base and base is not None:
            then_s, then = timed(base, case.args, case.answer, out / f"base-{i}")
        row |= {"base_s": then_s, "today_s": now_s, "speedup": then_s / now_s}
        row |= {"answer": case.answer or "", "base_answer": then, "today_answer": now}
        rows.append(row)
    ds = by_run(rows, COLUMNS, ("case",))
    ds.attrs["base"] = BASE if base is not None else f"{BASE} (not in this install's history)"
    ds.attrs["as_base"] = json.dumps({c.name: " ".join(c.as_base) for c in cases() if c.as_base})
    return ds

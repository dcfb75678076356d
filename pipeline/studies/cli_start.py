"""The command line's start-up: the median wall time of repeated runs of each of COMMANDS in
a fresh process (`python -m pipeline ARGS`: the interpreter's start and every import)."""

from __future__ import annotations

import subprocess
import sys
from functools import partial
from typing import Any

import xarray as xr

from pipeline import tiers
from pipeline.studies import SQUARE, by_run

TITLE = "The command line's start-up, in a fresh process"
COMMANDS = (("--help",), ("show", SQUARE))
COLUMNS = {"command": ("1", "command", ""), "wall_s": ("s", "median wall time", ".3f")}


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    repeats, rows = 3 if quick else 7, []
    for args in COMMANDS:
        fresh = partial(subprocess.run, [sys.executable, "-m", "pipeline", *args], check=True)
        wall, _ = tiers.median_time(partial(fresh, capture_output=True), repeats)
        rows.append({"command": " ".join(("heapfoam", *args)), "wall_s": wall})
    ds = by_run(rows, COLUMNS, ("command",))
    ds["wall_s"].attrs["long_name"] += f" of {repeats}"
    return ds

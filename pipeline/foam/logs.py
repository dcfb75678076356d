"""Reading OpenFOAM's logs: the lines heapfoam looks for, in one place.

A log is not a dictionary: it is read line by line for the few lines OpenFOAM prints in a fixed
form (`Time = t`, `ExecutionTime = ... ClockTime = N s`, checkMesh's summary lines).
"""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path
from typing import Any

TAIL_LINES = 20
CLOCK_TAIL_BYTES = 65536  # ClockTime is searched in the last 64 kB of a solver log
MESH_OK = "Mesh OK."
TIME_LINE = re.compile(rb"^Time = ([-+0-9.eE]+)\s*$", re.MULTILINE)
CLOCK_TIME = re.compile(r"ClockTime\s*=\s*([0-9.eE+-]+)\s*s")
EXECUTION_TIME = re.compile(r"ExecutionTime\s*=\s*([0-9.eE+-]+)\s*s")
NON_ORTHOGONALITY = re.compile(r"Mesh non-orthogonality Max:\s*([0-9.eE+-]+)")
SKEWNESS = re.compile(r"Max skewness = ([0-9.eE+-]+)")


def log_tail(path: Path, *, lines: int = TAIL_LINES, start: int = 0) -> str:
    """The last `lines` lines of a log from byte `start` on."""
    try:
        with open(path, "rb") as fh:
            fh.seek(start)
            text = fh.read().decode(errors="replace")
    except OSError:
        return "(no log)"
    return "\n".join(text.rstrip().splitlines()[-lines:])


def last_time(chunk: bytes) -> float | None:
    """The last `Time = t` line of a piece of solver output [s], None without one."""
    times = TIME_LINE.findall(chunk)
    return float(times[-1]) if times else None


def clock_time(path: Path) -> float:
    """The last `ClockTime = N s` of a solver log [s] (whole seconds), NaN without one."""
    if not Path(path).is_file():
        return math.nan
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        fh.seek(max(0, fh.tell() - CLOCK_TAIL_BYTES))
        tail = fh.read().decode(errors="replace")
    found = CLOCK_TIME.findall(tail)
    return float(found[-1]) if found else math.nan


def cpu_seconds(path: Path) -> float:
    """The CPU seconds of every solver process a log holds (a run appends each process's log
    to one file): the sum of each process's last `ExecutionTime`, which restarts from 0 with
    each process (rank 0's in a parallel run); NaN without one."""
    text = Path(path).read_text(errors="replace") if Path(path).is_file() else ""
    times = [float(v) for v in EXECUTION_TIME.findall(text)]
    if not times:
        return math.nan
    ends = [a for a, b in itertools.pairwise(times) if b < a]
    return sum(ends) + times[-1]


def mesh_ok(text: str) -> bool:
    """checkMesh passed all its checks."""
    return MESH_OK in text


def check_mesh_summary(text: str) -> dict[str, Any]:
    """`ok`, `max_non_orthogonality` [degrees] and `max_skewness` [-] of a checkMesh log
    (NaN where the log lacks the line)."""
    non_orth = NON_ORTHOGONALITY.search(text)
    skew = SKEWNESS.search(text)
    return {
        "ok": mesh_ok(text),
        "max_non_orthogonality": float(non_orth.group(1)) if non_orth else math.nan,
        "max_skewness": float(skew.group(1)) if skew else math.nan,
    }

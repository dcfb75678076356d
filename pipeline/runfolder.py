"""The run folder of a scene, runs/<scene>: every path under it comes from here.

runs/<scene>/case/                  the OpenFOAM case (case3d/: the quarter tank's)
runs/<scene>/case-grown/            the CFD on the grown bed, the heap's feedback (case3d-grown/)
runs/<scene>/pressure*.nc           a tier's bed pressure (the tier names its file)
runs/<scene>/heap-<pressure>.nc     a heap archive, with its .png and .xdmf (ParaView) beside it
runs/<scene>/stages.json            the wall time and outcome of every stage
runs/<scene>/case.lock, stages.lock held while a process solves the case, writes stages.json
runs/<scene>/summary.md, compare.png, centre-height.png, flexible.png
runs/bench/                         the benchmarks (not a scene)
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import archive
from pipeline.errors import LockError
from pipeline.scene import Scene

DEFAULT_RUNS = Path("runs")


@dataclass(frozen=True)
class RunFolder:
    runs: Path  # the runs folder (--runs DIR)
    name: str  # the scene's name

    @classmethod
    def of(cls, scene: Scene, runs: Path = DEFAULT_RUNS) -> RunFolder:
        return cls(Path(runs), scene.name)

    @property
    def root(self) -> Path:
        return self.runs / self.name

    @property
    def case(self) -> Path:
        return self.root / "case"

    def pressure(self, archive: str) -> Path:
        """A tier's bed-pressure archive, by the file name the tier gives (Tier.archive)."""
        return self.root / archive

    def heap(self, pressure: str, *, extension: bool = False) -> Path:
        """The heap archive driven by tier `pressure`; `extension`: on the harmonic extension
        of a tier that also offers its sampled field."""
        return self.root / f"heap-{pressure}{'-extension' if extension else ''}.nc"

    @property
    def summary(self) -> Path:
        return self.root / "summary.md"

    def figure(self, name: str) -> Path:
        """compare, centre-height, flexible: runs/<scene>/<name>.png."""
        return self.root / f"{name}.png"

    # --- stages.json --------------------------------------------------------------------

    @property
    def stages_file(self) -> Path:
        return self.root / "stages.json"

    def recorded(self) -> dict[str, Any]:
        path = self.stages_file
        return json.loads(path.read_text()) if path.is_file() else {}

    def record(self, stage: str, entry: dict[str, Any]) -> None:
        """Keep what a stage did: read, changed and written under the run folder's lock
        (waiting for it: concurrent stages each keep their entry), through a temporary file
        of its own and a rename (a crash leaves the old file)."""
        self.root.mkdir(parents=True, exist_ok=True)
        with hold(self.root / "stages.lock", wait=True):
            data = self.recorded()
            data[stage] = entry
            with archive.replacing(self.stages_file) as tmp:
                tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")

    def solving(self, case: Path | None = None) -> contextlib.AbstractContextManager[None]:
        """The lock of `case` (default: the 2D case), held while a process solves it: a second
        one is refused with a LockError naming the holder. The lock file sits beside the case
        (<case>.lock), outside what an OpenFOAM user cleans."""
        case = self.case if case is None else Path(case)
        case.parent.mkdir(parents=True, exist_ok=True)
        return hold(case.with_name(f"{case.name}.lock"), what=f"the case {case}")


@contextlib.contextmanager
def hold(path: Path, *, what: str = "", wait: bool = False) -> Iterator[None]:
    """An exclusive lock on `path` for the `with` block (flock: the kernel releases it when the
    holder dies, so no stale lock outlives a killed run). The file names the holder (pid and
    command line); without `wait`, a held lock raises LockError with that name."""
    with open(path, "a+") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "another process"
            raise LockError(f"{what or path} is held by {holder} (lock {path})") from None
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()}: {archive.command_line()}\n")
        lock.flush()
        try:
            yield
        finally:
            lock.truncate(0)
            fcntl.flock(lock, fcntl.LOCK_UN)


def bench_folder(runs: Path = DEFAULT_RUNS) -> Path:
    return Path(runs) / "bench"

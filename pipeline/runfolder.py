"""The run folder of a scene: every path under runs/ comes from here (docs/design.md, "Records").

A folder's identity is the resolved scene's content, not its name: the flow's values
(`Scene.flow_sha256`: all but [heap]) name the run folder and the heap's values
(`Scene.heap_sha256`) a folder inside it, so two scenes that differ in any value never share
a folder, one scene however spelt always finds the same one, and a heap setting never
invalidates a pressure.

runs/<scene>-<flow8>/               the flow of one scene's values
    case/, case3d/                  the OpenFOAM cases (slice, quarter tank), case.lock beside
    pressure*.nc                    a tier's bed pressure (the tier names its file)
    plate-fem.npz                   the solved plate FEM of a flexible plate (`plate.kept_plate`)
    plate-fem.json                  what `show` says of it (`plate.shown`)
    stages.json                     what generate, solve and extract did, and their wall times
    heap-<heap8>/                   the heaps of one [heap] setting on those pressures:
        heap-<pressure>.nc          a heap archive; its .png, .xdmf, .h5 (ParaView) beside it
        case-grown/, case3d-grown/  the CFD on the grown bed (the heap's feedback)
        summary.md, compare.png, centre-height.png, flexible.png, regimes-<pressure>.png
        stages.json                 what heap and compare did
runs/bench/, runs/sweeps/           the benchmarks and the sweeps (never a scene's folder)
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pipeline import archive, locks
from pipeline.errors import RecordError
from pipeline.scene import Scene

DEFAULT_RUNS = Path("runs")
DIGEST_CHARS = 8  # of a SHA-256 in a folder name: 4e9 names, and still readable


def _heap_stage(stage: str) -> bool:
    """Whether stages.json's entry `stage` belongs to the heap folder."""
    return stage.startswith("heap") or stage in ("compare", "run") or stage.endswith("-grown")


@dataclass(frozen=True)
class RunFolder:
    runs: Path  # the runs folder (--runs DIR)
    name: str  # the folder under it: <scene>-<flow8>
    heap_name: str = ""  # the heap setting's folder in it, heap-<heap8> ("": the folder itself)

    @classmethod
    def of(cls, scene: Scene, runs: Path = DEFAULT_RUNS) -> RunFolder:
        flow, heap = scene.flow_sha256[:DIGEST_CHARS], scene.heap_sha256[:DIGEST_CHARS]
        return cls(Path(runs), f"{scene.name}-{flow}", f"heap-{heap}")

    def for_heap(self, scene: Scene) -> RunFolder:
        """The folder of `scene`'s heap settings beside this one's (the same flow)."""
        return replace(self, heap_name=RunFolder.of(scene).heap_name) if self.heap_name else self

    @property
    def root(self) -> Path:
        return self.runs / self.name

    @property
    def heaps(self) -> Path:
        return self.root / self.heap_name if self.heap_name else self.root

    @property
    def case(self) -> Path:
        return self.root / "case"

    @property
    def plate_fem(self) -> Path:
        """The solved plate FEM, kept for the inputs it was solved from (`plate.kept_plate`)."""
        return self.root / "plate-fem.npz"

    def pressure(self, archive: str) -> Path:
        """A tier's bed-pressure archive, by the file name the tier gives (Tier.archive)."""
        return self.root / archive

    def heap(self, pressure: str, *, extension: bool = False) -> Path:
        """The heap archive driven by tier `pressure`; `extension`: on the harmonic extension
        of a tier that also offers its sampled field."""
        return self.heaps / f"heap-{pressure}{'-extension' if extension else ''}.nc"

    @property
    def summary(self) -> Path:
        return self.heaps / "summary.md"

    def figure(self, name: str) -> Path:
        """compare, centre-height, flexible: <heap folder>/<name>.png."""
        return self.heaps / f"{name}.png"

    # --- stages.json --------------------------------------------------------------------

    def stages_file(self, stage: str = "") -> Path:
        """The stages.json that keeps `stage` (the heap folder's for heap and compare)."""
        return (self.heaps if _heap_stage(stage) else self.root) / "stages.json"

    def recorded(self) -> dict[str, Any]:
        """Every stage's entry, the flow's and the heap folder's."""
        out: dict[str, Any] = {}
        for path in dict.fromkeys((self.stages_file(), self.stages_file("heap"))):
            out |= _read_stages(path)
        return out

    def record(self, stage: str, entry: dict[str, Any]) -> None:
        """Keep what a stage did: read, changed and written under the file's lock (waiting
        for it: concurrent stages each keep their entry), through a temporary file of its own
        and a rename (a crash leaves the old file)."""
        path = self.stages_file(stage)
        path.parent.mkdir(parents=True, exist_ok=True)
        with locks.hold(path.with_suffix(".lock"), wait=True):
            data = _read_stages(path)
            data[stage] = entry
            with archive.replacing(path) as tmp:
                tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")

    def solving(self, case: Path | None = None) -> contextlib.AbstractContextManager[None]:
        """The lock of `case` (default: the 2D case), held by every process that writes it
        (generate, solve, a grown bed's run): another is refused with a LockError naming the
        holder. The lock file sits beside the case (<case>.lock), outside what an OpenFOAM
        user cleans."""
        case = self.case if case is None else Path(case)
        return locks.hold(_lock_of(case), what=f"the case {case}")

    def reading(self, case: Path | None = None) -> contextlib.AbstractContextManager[None]:
        """The lock of `case` shared with other readers: refused while a writer holds it."""
        case = self.case if case is None else Path(case)
        return locks.hold(_lock_of(case), what=f"the case {case}", shared=True)


def _lock_of(case: Path) -> Path:
    case = Path(case)
    return case.with_name(f"{case.name}.lock")


def _read_stages(path: Path) -> dict[str, Any]:
    """A stages.json, {} if there is none; a damaged one is a RecordError naming it."""
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        data = exc
    if not isinstance(data, dict):
        raise RecordError(
            f"{path} is damaged (not a JSON object: {str(data)[:60] or 'empty'}); it holds only "
            "the stages' wall times and solver records: move it aside and run the stage again"
        )
    return data


def bench_folder(runs: Path = DEFAULT_RUNS) -> Path:
    return Path(runs) / "bench"

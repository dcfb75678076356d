"""The run folder of a scene, runs/<scene>: every path under it comes from here.

runs/<scene>/case/                  the OpenFOAM case
runs/<scene>/pressure*.nc           a tier's bed pressure (the tier names its file)
runs/<scene>/heap-<pressure>.nc     a heap archive, with its .png and .vtu beside it
runs/<scene>/stages.json            the wall time and outcome of every stage
runs/<scene>/summary.md, compare.png, centre-height.png, flexible.png
runs/bench/                         the benchmarks (not a scene)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
        """Keep what a stage did (written atomically: a crash leaves the old file)."""
        data = self.recorded()
        data[stage] = entry
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = self.stages_file.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        tmp.replace(self.stages_file)


def bench_folder(runs: Path = DEFAULT_RUNS) -> Path:
    return Path(runs) / "bench"

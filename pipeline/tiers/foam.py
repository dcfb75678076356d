"""Tier `foam`: OpenFOAM's pimpleFoam in the 2D slice, laminar, dynamic mesh, Darcy porous
bed (DESIGN sections 2 and 4), run until the bed pressure is periodic, then fitted
(`pipeline.foam.bedfit`). `prepare` generates the case and runs it; `compute` extracts.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from pipeline.bed import BedPressure
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder
from pipeline.scene import MESH_LEVELS, TIME_SCHEMES, Scene
from pipeline.tiers import Measurement, Setting, Tier, register

# Steps per period the fidelity ladder measures at each level, each with every time scheme;
# the reference is the finest: the last level, backward, the most steps.
GRID = {"coarse": (40, 60, 120), "medium": (40, 60, 120), "fine": (60, 120)}
QUICK_GRID = {"coarse": (40, 60)}


def setting(level: str, time_scheme: str, steps: int) -> Setting:
    return Setting(Foam.name, MESH_LEVELS[level], level, time_scheme, steps)


def generate(scene: Scene, folder: RunFolder, *, level: str | None = None) -> Path:
    """runs/<scene>/case: the case of `scene` (an unchanged case is left untouched)."""
    from pipeline.foam import case

    start = time.perf_counter()
    path = case.generate(scene, folder.case, level=level)
    cells = case.read_record(path)["cells"]
    folder.record("generate", {"wall_s": time.perf_counter() - start, "cells": cells})
    return path


def solve(
    scene: Scene, folder: RunFolder, *, ranks: int = 2, progress: bool = True
) -> dict[str, Any]:
    """Run the generated case until periodic (a periodic case returns at once)."""
    from pipeline.foam import case, runner

    if not (folder.case / case.CASE_JSON).is_file():
        raise OptionError(f"no case in {folder.case}; run `heapfoam generate {scene.name}` first")
    result = runner.solve(scene, folder.case, ranks=ranks, progress=progress)
    entry = {
        "periods": result.periods,
        "converged": result.converged,
        "change": result.change,
        "changes": list(result.changes),
        "cells": result.cells,
        "ranks": ranks,
    }
    if result.stage_seconds:  # a finished case returns at once: keep the times of the real run
        entry["stage_seconds"] = result.stage_seconds
    else:
        entry["stage_seconds"] = folder.recorded().get("solve", {}).get("stage_seconds", {})
    folder.record("solve", entry)
    return entry


class Foam(Tier):
    name = "foam"
    rung = 3
    archive = "pressure.nc"
    style = ("tab:red", "-")
    marker = "o"
    samples_interior = True
    heap_label = "OpenFOAM, bending beam: heap model"

    def settings(self, *, quick: bool = False) -> list[Setting]:
        grid = QUICK_GRID if quick else GRID
        schemes = ("backward",) if quick else TIME_SCHEMES
        return [setting(lv, s, n) for lv, steps in grid.items() for s in schemes for n in steps]

    def reference(self, *, quick: bool = False) -> Setting:
        grid = QUICK_GRID if quick else GRID
        level = list(grid)[-1]
        return setting(level, "backward", max(grid[level]))

    def default(self, scene: Scene) -> Setting:
        m = scene.mesh
        return setting(m.level, m.time_scheme, m.steps_per_period)

    def label(self, s: Setting) -> str:
        return f"{self.name} {s.level} {s.time_scheme} {s.steps_per_period}"

    def apply(self, scene: Scene, s: Setting) -> Scene:
        return scene.replace(
            "mesh", level=s.level, time_scheme=s.time_scheme, steps_per_period=s.steps_per_period
        )

    def prepare(
        self, scene: Scene, setting: Setting, folder: RunFolder, *, ranks: int, progress: bool
    ) -> None:
        generate(scene, folder)
        solve(scene, folder, ranks=ranks, progress=progress)

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        """The bed pressure of the solved case in runs/<scene>/case (wall time: the CFD's)."""
        from pipeline.foam import bedfit

        solved = folder.recorded().get("solve", {})
        cfd = sum(solved.get("stage_seconds", {}).values()) or None
        ds = bedfit.extract(scene, folder.case, cfd_wall_s=cfd)
        return BedPressure.from_dataset(ds, tier=self.name)

    def measure(
        self, scene: Scene, setting: Setting, workdir: Any, *, x: Any, ranks: int, repeats: int
    ) -> Measurement:
        """One whole CFD run (mesh tools and solver); its result is kept in result.json
        beside the case, so an interrupted bench loses nothing it measured and a repeated one
        reruns only what changed."""
        from pipeline.foam import bedfit, case, runner

        folder = Path(workdir) / scene.name / self.label(setting).replace(" ", "-")
        scene = self.apply(scene, setting)
        case_dir = case.generate(scene, folder / "case", n_subdomains=ranks)
        record = (case_dir / case.CASE_JSON).read_text()
        kept = folder / "result.json"
        result = json.loads(kept.read_text()) if kept.is_file() else {}
        if result.get("case") != record or result.get("ranks") != ranks:
            case.clean_outputs(case_dir)  # time a whole run, not a resumed one
            solved = runner.solve(scene, case_dir, ranks=ranks, progress=False)
            result = {
                "case": record,
                "ranks": ranks,
                "wall_s": sum(solved.stage_seconds.values()),
                "cells": solved.cells,
                "periods": solved.periods,
                "converged": solved.converged,
            }
            _keep(kept, result)
        if "fit_periods" not in result:  # the profile, fitted as pressure.nc fits it
            ds = bedfit.extract(scene, case_dir)
            result |= {
                "fit_periods": ds.attrs["fit_periods"],
                "change": ds.attrs["periodic_change"],
                "x": ds["x"].values.tolist(),
                "p_s": ds["p_s"].values.tolist(),
            }
            _keep(kept, result)
        return Measurement(
            wall_s=result["wall_s"],
            x=result["x"],
            p_s=result["p_s"],
            cells=result["cells"],
            periods=result["periods"],
            converged=result["converged"],
            change=result["change"],
            fit_periods=result["fit_periods"],
        )

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        return [("OpenFOAM: viscosity, nonlinearity, Darcy bed", bed.attrs["projection_ratio"])]

    def notes(self, bed: BedPressure) -> list[str]:
        a = bed.attrs
        return [
            f"CFD: {a['cells']} cells, periodic change {a['periodic_change']:.2e} (tolerance "
            f"{a['periodic_tolerance']:.0e}: {a['periodic']}), fitted over "
            f"[{a['fit_t0_s']:.4f}, {a['fit_t1_s']:.4f}] s."
        ]


def _keep(path: Path, result: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result))
    tmp.replace(path)


register(Foam())

"""One point of a sweep, as its Snakemake job runs it: the base scene with the point's
overrides, then for each tier of the spec its bed pressure (prepared first where the tier
needs a case) and the heap on it, and compare where asked for.

Whatever happens the job writes points/<point>/status.json and exits 0: `status` "ok", or
"failed" with the `reason` (an invalid swept value, a solver that died), so one bad point
never stops the others and Snakemake sees its output. `heapfoam sweep --retry` reruns the
failed points: it first copies each one's status.json to status.previous.json (`set_aside`),
which `read_status` reads while status.json is missing (Snakemake removes a job's output as
the job starts), so a failure's reason holds until the point's new run replaces it.
"""

from __future__ import annotations

import json
import os
import socket
import time
import traceback
from pathlib import Path
from typing import Any

from pipeline import stages, tiers
from pipeline.errors import HeapfoamError
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene, load_scene, with_overrides
from pipeline.sweep.spec import Point, SweepSpec, spec_from_dict

SPEC_FILE = "spec.json"
STATUS_FILE = "status.json"
PREVIOUS_FILE = "status.previous.json"


def read_spec(sweep_dir: Path) -> SweepSpec:
    """The resolved spec `heapfoam sweep` wrote into the sweep's folder."""
    data = json.loads((Path(sweep_dir) / SPEC_FILE).read_text())
    return spec_from_dict(data, source=str(Path(sweep_dir) / SPEC_FILE))


def point_folder(sweep_dir: Path, name: str) -> RunFolder:
    """runs/sweeps/<sweep>/points/<point>: the point's run folder."""
    return RunFolder(Path(sweep_dir) / "points", name)


def status_path(sweep_dir: Path, name: str) -> Path:
    return point_folder(sweep_dir, name).root / STATUS_FILE


def previous_path(sweep_dir: Path, name: str) -> Path:
    return point_folder(sweep_dir, name).root / PREVIOUS_FILE


def read_status(sweep_dir: Path, name: str) -> dict[str, Any] | None:
    """The point's status.json; while a rerun has yet to write it, the status it replaces."""
    for path in (status_path(sweep_dir, name), previous_path(sweep_dir, name)):
        if path.is_file():
            return json.loads(path.read_text())
    return None


def set_aside(sweep_dir: Path, name: str) -> None:
    """Before a rerun: the point's status.json copied (atomically) to status.previous.json."""
    path = status_path(sweep_dir, name)
    if path.is_file():
        _write_atomic(previous_path(sweep_dir, name), path.read_text())


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def find_point(spec: SweepSpec, name: str) -> Point:
    for point in spec.points():
        if point.name == name:
            return point
    raise HeapfoamError(f"sweep {spec.name!r} has no point {name!r}")


def point_scene(spec: SweepSpec, point: Point) -> Scene:
    return with_overrides(load_scene(spec.base), point.overrides)


def run_stages(spec: SweepSpec, scene: Scene, folder: RunFolder) -> dict[str, float]:
    """The spec's tiers on one scene; the wall time of each stage [s]."""
    walls: dict[str, float] = {}
    for name in spec.tiers:
        tier = tiers.get(name)
        if tier.archive is not None:
            start = time.perf_counter()
            setting = tier.default(scene)
            if isinstance(tier, tiers.RunsCase):
                # progress: the CFD's line a period in job.log (never a terminal)
                tier.prepare(scene, setting, folder, ranks=spec.ranks, progress=True)
            stages.extract(scene, folder, tier=name, setting=setting)
            walls[f"extract-{name}"] = time.perf_counter() - start
        start = time.perf_counter()
        stages.heap(scene, folder, pressure=name, progress=False)
        walls[f"heap-{name}"] = time.perf_counter() - start
    if spec.compare:
        top = max((t for t in tiers.ladder() if t.name in spec.tiers), key=lambda t: t.rung)
        start = time.perf_counter()
        stages.compare(scene, folder, upto=top.name)
        walls["compare"] = time.perf_counter() - start
    return walls


def run_point(sweep_dir: Path, name: str) -> dict[str, Any]:
    """Run one point and write its status.json (atomically); return the status."""
    start = time.perf_counter()
    spec = read_spec(sweep_dir)
    point = find_point(spec, name)
    status: dict[str, Any] = {
        "point": name,
        "overrides": point.overrides,
        "host": socket.gethostname(),
        "slurm_job_id": os.environ.get("SLURM_JOB_ID", ""),
    }
    folder = point_folder(sweep_dir, name)
    try:
        scene = point_scene(spec, point)
        status["scene"] = scene.name
        status["stages"] = run_stages(spec, scene, folder)
        status |= {"status": "ok", "reason": ""}
    except HeapfoamError as exc:
        status |= {"status": "failed", "reason": " ".join(str(exc).split())}
    except Exception as exc:  # a bug or a crash fails this point alone, with its trace logged
        traceback.print_exc()
        status |= {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
    status["wall_s"] = time.perf_counter() - start
    _write_atomic(status_path(sweep_dir, name), json.dumps(status, indent=2, sort_keys=True) + "\n")
    previous_path(sweep_dir, name).unlink(missing_ok=True)  # replaced by the new status
    return status

import os
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

IN_CI = os.environ.get("CI", "").lower() == "true"


def last_period_p_s(case: Path, scene, periods: int):
    """p_s (kinematic) of the bed surface over period `periods` of a run of `scene`."""
    from pipeline.foam.runner import period_fit

    dt = 1.0 / (scene.forcing.frequency * scene.mesh.steps_per_period)
    return period_fit(case, scene.forcing.frequency, periods, dt)


def rel(a, b) -> float:
    """max |a - b| / max |b|."""
    import numpy as np

    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def require_openfoam() -> None:
    """Skip without OpenFOAM on a developer machine; in CI a missing OpenFOAM is a failure."""
    if shutil.which("pimpleFoam") is None:
        if IN_CI:
            pytest.fail("OpenFOAM (pimpleFoam) is not installed, and CI must run it")
        pytest.skip("OpenFOAM is not installed")


def heapfoam(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI as a user runs it, in a fresh process."""
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=900,
    )


def builtin_toml(name: str) -> str:
    """The text of a built-in scene file, for tests that edit it as a user would."""
    return (resources.files("pipeline") / "scenes" / f"{name}.toml").read_text()


def scene_file(folder: Path, builtin: str, name: str, mesh: str) -> Path:
    """`folder`/scene.toml: a built-in scene renamed `name`, with a [mesh] section of `mesh`."""
    text = builtin_toml(builtin).replace(f'name = "{builtin}"', f'name = "{name}"')
    path = folder / "scene.toml"
    path.write_text(f"{text}\n[mesh]\n{mesh}\n")
    return path


@pytest.fixture
def reliability(request):
    """`reliability(tried, status, kept)`: note a fault a test drives through the CLI for
    docs/reliability.md. `make reliability` runs the suite with HEAPFOAM_RELIABILITY set to a
    JSON-lines file and renders the page from it; otherwise the call only checks its inputs."""
    import json

    log = os.environ.get("HEAPFOAM_RELIABILITY")

    def record(tried: str, status: int, kept: str) -> None:
        assert tried and kept and isinstance(status, int)
        if log:
            entry = {"test": request.node.nodeid, "tried": tried, "status": status, "kept": kept}
            with open(log, "a") as out:
                out.write(json.dumps(entry) + "\n")

    return record


def session_folder(tmp_path_factory) -> Path:
    """A folder of this test session that every pytest-xdist worker shares (each worker's
    own temporary root is a folder in it)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session")
def potential_run(tmp_path_factory) -> Path:
    """A runs folder holding `heapfoam run square-15hz --tier potential`, made once per test
    session: the first worker to ask runs it under a file lock, the others wait for it and
    find it done. Never changed: a test copies it (`shutil.copytree`) into its own."""
    from filelock import FileLock

    root = session_folder(tmp_path_factory) / "potential-run"
    root.mkdir(exist_ok=True)
    runs, done = root / "runs", root / "done"
    with FileLock(str(root / "lock")):
        if not done.is_file():
            shutil.rmtree(runs, ignore_errors=True)
            out = heapfoam("run", "square-15hz", "--tier", "potential", "--runs", str(runs))
            assert out.returncode == 0, out.stderr
            done.touch()
    return runs


def the_run_folder(runs: Path):
    """The one run folder under `runs`, with its one heap folder (a test that ran one scene
    at one heap setting): a RunFolder whose paths say where each file went."""
    from pipeline.runfolder import RunFolder

    (root,) = [p for p in Path(runs).iterdir() if p.is_dir()]
    heaps = [p.name for p in root.glob("heap-*/")]
    assert len(heaps) <= 1, heaps
    return RunFolder(Path(runs), root.name, heaps[0] if heaps else "")

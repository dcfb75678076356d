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


def in_process(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI's `main` in this process, its output captured: what `heapfoam` runs, without
    the 1-2 s of imports a fresh interpreter pays, for the tests whose subject is what the
    commands keep and say, not the process (its exit on a signal, its start-up)."""
    import contextlib
    import io

    import pipeline
    from pipeline.cli import main

    program = Path(pipeline.__file__).with_name("__main__.py")  # sys.argv[0] of `-m pipeline`

    out, err, before, argv = io.StringIO(), io.StringIO(), Path.cwd(), sys.argv
    try:
        os.chdir(cwd or before)
        sys.argv = [str(program), *args]  # archives stamp `python -m pipeline ...`, as typed
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = main(list(args))
            except SystemExit as exc:  # argparse's usage errors
                status = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.chdir(before)
        sys.argv = argv
    return subprocess.CompletedProcess(["heapfoam", *args], status, out.getvalue(), err.getvalue())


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


SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"  # a CFD run's mesh and samples


def _sampled_tiers():
    """Every tier but a 3D CFD, whose case has no committed sample (the 2D CFD's stands for
    its): the ones `written` makes an archive of."""
    from pipeline import tiers

    return [t for t in tiers.ladder() if not (isinstance(t, tiers.RunsCase) and t.dims == 3)]


# The studies that need no OpenFOAM (run quick), and the packaged data `--accuracy` reads.
CHEAP_STUDIES = ("heap", "gap-to-width", "convergence3d", "slice-error", "cli-start")
PACKAGED = ("pareto.nc", "cfd3d.nc", "scaling.nc")


def _archive_kinds() -> list[str]:
    from pipeline import tiers

    sampled = _sampled_tiers()
    return [
        *(f"pressure {t.name}" for t in sampled if t.archive is not None),
        *(f"heap {t.name}" for t in sampled),
        *(f"heap {t.name}" for t in tiers.paper_forms()),
        *(f"study {name}" for name in CHEAP_STUDIES),
        *(f"packaged {name}" for name in PACKAGED),
    ]


ARCHIVE_KINDS = _archive_kinds()


@pytest.fixture(scope="session")
def written(tmp_path_factory) -> dict[str, Path]:
    """One archive of every kind (`ARCHIVE_KINDS`), each written by the stage that writes it:
    the bed pressure of every sampled tier (the CFD's from the committed sample case), the
    heaps on every tier in 1D and in plan view (each with its .xdmf beside it), the paper's
    forms on a flexible scene, the cheap studies (quick) and the packaged data. Made once per
    test session, as `potential_run` is (the modules that read it run on either worker), and
    never changed: a test that edits an archive writes its copy into its own folder."""
    import json

    from filelock import FileLock

    root = session_folder(tmp_path_factory) / "written"
    root.mkdir(exist_ok=True)
    index = root / "written.json"
    with FileLock(str(root / "lock")):
        if not index.is_file():
            shutil.rmtree(root / "runs", ignore_errors=True)
            paths = _write_every_kind(root / "runs")
            index.write_text(json.dumps({kind: str(path) for kind, path in paths.items()}))
    return {kind: Path(path) for kind, path in json.loads(index.read_text()).items()}


def _write_every_kind(runs: Path) -> dict[str, Path]:
    """`written`'s archives, into `runs`."""
    from pipeline import archive, stages, studies, tiers
    from pipeline.runfolder import RunFolder
    from pipeline.scene import load_scene

    square = load_scene("square-15hz").replace("heap", cells=40, plan_cells=16)
    folder = RunFolder.of(square, runs)
    shutil.copytree(SAMPLE, folder.case)  # the CFD's case: the committed sample
    out = {}
    for tier in _sampled_tiers():
        if tier.archive is not None:
            out[f"pressure {tier.name}"] = stages.extract(square, folder, tier=tier.name)
    for tier in _sampled_tiers():
        stages.heap(square, folder, pressure=tier.name, progress=False)
        out[f"heap {tier.name}"] = stages.heap_path(folder, tier.name)
    flexible = load_scene("flexible-60hz").replace("heap", cells=40)
    for tier in tiers.paper_forms():
        stages.heap(flexible, RunFolder.of(flexible, runs), pressure=tier.name, progress=False)
        out[f"heap {tier.name}"] = stages.heap_path(RunFolder.of(flexible, runs), tier.name)
    bench = runs / "bench"
    studies.run(bench, CHEAP_STUDIES, quick=True, ranks=1)
    out |= {f"study {name}": bench / f"{name}.nc" for name in CHEAP_STUDIES}
    for name in PACKAGED:
        packaged = resources.files("pipeline") / "data" / name
        out[f"packaged {name}"] = archive.write(archive.read(packaged), bench / f"packaged-{name}")
    assert sorted(out) == sorted(ARCHIVE_KINDS)
    return out


# pytest-xdist's loadscope gives each module to one worker, by default the modules of most
# tests first: a long module of few tests (test_slurm's two) then starts last while the other
# worker idles. These hold the longest runs (a full `--durations` run on 2 cores, longest
# first): they start first, the rest follow in file order (`make test`: --no-loadscope-reorder).
LONG_MODULES = (
    "test_sweep",
    "test_cli",
    "test_records",
    "test_foam3d",
    "test_fidelity",
    "test_sweep_records",
    "test_bad_inputs",
    "test_slurm",
)


def pytest_collection_modifyitems(items) -> None:
    rank = {name: i for i, name in enumerate(LONG_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: file order kept

"""The package installed from a wheel holds what it reads at run time: the OpenFOAM template
(`generate` copies it), the built-in scenes and sweeps, the packaged Pareto data; and, installed
into a fresh virtual environment, it generates the same case as the source tree and runs it
end to end with real OpenFOAM.

The fresh environment takes the package from the wheel alone and its dependencies from the
project's environment, through a .pth line naming that environment's site-packages: no
download, no copy (a second of setup), and the editable install there stays inert (a
directory named in a .pth file has its own .pth files left unread, so its finder never
loads). The test asserts that `pipeline` is imported from the fresh environment."""

from __future__ import annotations

import filecmp
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

from tests.conftest import require_openfoam

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(REPO), "-w", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    (built,) = out.glob("heapfoam-*.whl")
    return built


def test_the_wheel_carries_the_template_the_scenes_and_the_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    template = {
        str(p.relative_to(REPO)) for p in (REPO / "foam_templates").rglob("*") if p.is_file()
    }
    assert template and template <= names
    for folder, suffix in (("scenes", ".toml"), ("sweeps", ".toml"), ("data", ".nc")):
        shipped = {
            str(p.relative_to(REPO)) for p in (REPO / "pipeline" / folder).glob(f"*{suffix}")
        }
        assert shipped and shipped <= names, folder


def fresh_env(where: Path, wheel: Path) -> Path:
    """A new virtual environment holding the wheel; its bin folder."""
    venv.create(where, with_pip=False)
    python = where / "bin" / "python"
    site = Path(
        subprocess.check_output(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
            text=True,
        ).strip()
    )
    (site / "project-dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    install = ["install", "-q", "--no-deps", "--no-index", str(wheel)]
    done = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), *install],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return where / "bin"


# the coarse square, 2 periods of 24 steps (the run folder is named after these overrides)
TINY = ["--np", "1", "--set", "mesh.max_periods=2", "--set", "mesh.steps_per_period=24"]
TINY += ["--set", "heap.cells=40", "--set", "heap.plan_cells=16"]


def test_the_installed_wheel_generates_the_case_and_runs_it(tmp_path, wheel):
    require_openfoam()
    bin_dir = fresh_env(tmp_path / "env", wheel)
    imported = subprocess.check_output(
        [str(bin_dir / "python"), "-c", "import pipeline; print(pipeline.__file__)"],
        text=True,
        cwd=tmp_path,
    )
    assert imported.startswith(str(tmp_path / "env")), imported

    def heapfoam(program: Path, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [str(program), *args], capture_output=True, text=True, cwd=tmp_path, timeout=900
        )

    cases = {}
    for name, program in (("wheel", bin_dir / "heapfoam"), ("source", Path(sys.executable))):
        command = [program] if name == "wheel" else [program, "-m", "pipeline"]
        runs = tmp_path / f"runs-{name}"
        done = heapfoam(*command, "generate", "square-15hz", "--runs", str(runs), *TINY)
        assert done.returncode == 0, done.stderr
        (cases[name],) = runs.glob("*/case")
    same = filecmp.dircmp(cases["wheel"], cases["source"])
    assert not (same.left_only or same.right_only or same.diff_files), same.report()
    assert (cases["wheel"] / "system" / "controlDict").is_file()
    runs = tmp_path / "runs-wheel"
    done = heapfoam(bin_dir / "heapfoam", "run", "square-15hz", "--runs", str(runs), *TINY)
    assert done.returncode == 0, done.stderr
    root = cases["wheel"].parent
    (heaps,) = root.glob("heap-*/")
    assert (root / "pressure.nc").is_file() and (heaps / "heap-foam.nc").is_file()
    assert "OpenFOAM" in (heaps / "summary.md").read_text()

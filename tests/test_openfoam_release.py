"""heapfoam runs the OpenFOAM release it is tested with, v1912 (Debian's openfoam), and
refuses another with one line before any tool runs, exit 1: tried with a `blockMesh` first
on PATH that prints what another release's prints."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.errors import SolverError
from pipeline.foam import tools
from tests.conftest import require_openfoam

# The last line of `blockMesh -help` of each (openfoam.com prints its API in parentheses)
OTHERS = {
    "openfoam.com v2312": "Using: OpenFOAM-v2312 (2312) - visit www.openfoam.com",
    "openfoam.org 11": "Using: OpenFOAM-11 (see https://openfoam.org)",
    "no banner": "",
}


def fake_blockmesh(folder: Path, banner: str) -> tuple[Path, str]:
    """A `blockMesh` in `folder` whose -help prints `banner`; a PATH with it first."""
    folder.mkdir()
    tool = folder / "blockMesh"
    tool.write_text(f"#!/bin/sh\necho 'Usage: blockMesh [OPTIONS]'\necho '{banner}'\n")
    tool.chmod(tool.stat().st_mode | stat.S_IXUSR)
    return tool, f"{folder}{os.pathsep}{os.environ.get('PATH', '')}"


def test_the_installed_openfoam_is_the_supported_one():
    require_openfoam()
    assert tools.openfoam_release() == ("", "1912")  # Debian's build leaves the name empty
    tools.check_openfoam()


@pytest.mark.parametrize("release", OTHERS)
def test_another_release_is_refused(tmp_path, monkeypatch, release):
    tool, path = fake_blockmesh(tmp_path / "bin", OTHERS[release])
    monkeypatch.setenv("PATH", path)
    tools.openfoam_release.cache_clear()
    try:
        with pytest.raises(SolverError, match=r"supports OpenFOAM v1912 \(API 1912\) only") as err:
            tools.run_tool(tmp_path, ["blockMesh"], log="log.blockMesh")
    finally:
        tools.openfoam_release.cache_clear()
    assert str(err.value).startswith(f"blockMesh on PATH ({tool}) is ")
    assert "\n" not in str(err.value) and not (tmp_path / "log.blockMesh").exists()


def test_solve_refuses_another_release_in_one_line(tmp_path):
    _, path = fake_blockmesh(tmp_path / "bin", OTHERS["openfoam.com v2312"])
    env = {**os.environ, "PATH": path}

    def heapfoam(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "pipeline", *args, "--runs", str(tmp_path)],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )

    made = heapfoam("generate", "square-15hz")
    assert made.returncode == 0, made.stderr  # writing a case runs no OpenFOAM tool
    done = heapfoam("solve", "square-15hz")
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith("heapfoam: error: blockMesh on PATH (") and "OpenFOAM-v2312" in line
    assert not list(tmp_path.glob("*/case/log.*"))  # no tool ran

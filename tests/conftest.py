import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

IN_CI = os.environ.get("CI", "").lower() == "true"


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

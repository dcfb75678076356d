"""The package installed from a wheel holds what it reads at run time: the OpenFOAM template
(`generate` copies it), the built-in scenes and sweeps, the packaged Pareto data."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_the_wheel_carries_the_template_the_scenes_and_the_data(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(REPO), "-w", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    (wheel,) = tmp_path.glob("heapfoam-*.whl")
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

"""Figures leave the caller's matplotlib alone: importing the pipeline selects no backend (a
notebook keeps its own) and writing a figure needs neither pyplot nor a display."""

from __future__ import annotations

import os
import subprocess
import sys

SCRIPT = """
import sys
import matplotlib
from pipeline import plots, stages  # noqa: F401  (stages imports plots, as `run` does)
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
scene = load_scene("square-15hz").replace("heap", cells=40)
ds = run_heap(HeapProblem.of(scene, stages.bed_pressure(scene, "theory", RunFolder.of(scene))))
plots.save(plots.heap_profiles(ds), sys.argv[1])
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_the_pipeline_keeps_the_callers_backend_and_needs_no_pyplot(tmp_path):
    env = {**os.environ, "MPLBACKEND": "pdf"}  # the caller's choice, as a notebook makes one
    env.pop("DISPLAY", None)
    png = tmp_path / "heap.png"
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(png)], capture_output=True, text=True, env=env
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["pdf", "False"]
    assert png.read_bytes().startswith(b"\x89PNG")  # PNG by the suffix, whatever the backend

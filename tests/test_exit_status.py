"""The CLI's exit statuses (DESIGN section 8): 2 for bad usage and bad scenes, 1 for failures at
run time (a solver, I/O, a held lock: tests/test_locks.py, with 130 for an interrupt), and
--json on show, solve and run."""

from __future__ import annotations

import json

from tests.conftest import heapfoam, require_openfoam

TINY = ["--np", "1", "--set", "mesh.max_periods=2", "--set", "mesh.steps_per_period=24"]


def test_bad_usage_is_status_2(tmp_path):
    for args in (
        ("heap", "square-15hz", "--colour", "red"),
        ("solve", "square-15hz", "--np", "0"),
        ("nonsense",),
    ):
        out = heapfoam(*args, cwd=tmp_path)
        assert out.returncode == 2, (args, out.stderr)
        assert "Traceback" not in out.stderr
    assert not (tmp_path / "runs").exists()


def test_an_unwritable_runs_folder_is_status_1(tmp_path):
    (tmp_path / "runs").write_text("a file where the runs folder should be\n")
    out = heapfoam("heap", "square-15hz", "--runs", str(tmp_path / "runs"), "--cells", "40")
    assert out.returncode == 1, out.stderr
    assert out.stderr.startswith("heapfoam: error: ") and "Traceback" not in out.stderr
    assert str(tmp_path / "runs") in out.stderr


def test_a_failing_solver_is_status_1_and_keeps_its_log_lines(tmp_path):
    require_openfoam()
    runs = ["--runs", str(tmp_path / "runs")]
    assert heapfoam("generate", "square-15hz", *runs, *TINY).returncode == 0
    (case,) = (tmp_path / "runs").glob("*/case")
    (case / "system" / "blockMeshDict").write_text("FoamFile { version 2.0; }\nvertices (;\n")
    out = heapfoam("solve", "square-15hz", *runs, *TINY)
    assert out.returncode == 1, out.stderr
    first, *tail = out.stderr.rstrip().splitlines()
    assert first.startswith("heapfoam: error: blockMesh failed with exit status")
    assert len(tail) >= 3 and any("FOAM FATAL" in line for line in tail), out.stderr


def test_solve_and_run_print_json(tmp_path):
    runs = ["--runs", str(tmp_path / "runs"), "--set", "heap.cells=40"]
    out = heapfoam("run", "square-15hz", "--tier", "potential", "--json", *runs)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["summary"].endswith("summary.md") and "extract-potential" in data["stages"]
    require_openfoam()
    solve = ["square-15hz", "--runs", str(tmp_path / "cfd"), *TINY]
    assert heapfoam("generate", *solve).returncode == 0
    out = heapfoam("solve", *solve, "--json")
    assert out.returncode == 0, out.stderr
    entry = json.loads(out.stdout)
    assert entry["periods"] == 2 and entry["ranks"] == 1 and entry["cells"] > 0

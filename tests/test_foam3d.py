"""The 3D quarter tank with real OpenFOAM on a tiny mesh: the mesh blockMesh builds is the one
the generator counts, the bed stays frozen, the mesh holds at both extreme plate positions,
serial and 2 ranks agree, and the bed pressure under the plate is the 3D potential flow's
within what viscosity, the Darcy bed and the coarse mesh leave.

The tiny case has 4 cells across W, 24 steps per period and runs exactly 2 periods (its
periodic tolerance at the floor, 1e-8, is never reached).
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline import archive
from pipeline.foam import case as foamcase
from pipeline.foam.bedfit import surface_grid
from pipeline.foam.foamcase import FoamCase, read_points
from pipeline.foam.logs import TIME_LINE
from pipeline.foam.runner import solve
from pipeline.plate import deflection_xz
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene, load_scene
from pipeline.tiers import get
from tests.conftest import heapfoam, last_period_p_s, rel, require_openfoam, the_run_folder
from tests.meshcheck import bed_displacement, check_mesh_at_extremes

pytestmark = pytest.mark.foam

TINY_CELLS = 4
PERIODS = 2
REPO = Path(__file__).resolve().parents[1]


def tiny_scene() -> Scene:
    return load_scene("square-15hz").replace(
        "mesh", steps_per_period=24, max_periods=PERIODS, periodic_tolerance=1e-8
    )


def tiny_case(path, ranks: int):
    return foamcase.generate(
        tiny_scene(), path, cells_per_half_width=TINY_CELLS, n_subdomains=ranks, dims=3
    )


def last_p_s(case) -> np.ndarray:
    return last_period_p_s(case, tiny_scene(), PERIODS)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    require_openfoam()
    case = tiny_case(tmp_path_factory.mktemp("serial3d") / "case3d", 1)
    return case, solve(tiny_scene(), case, ranks=1, progress=False)


@pytest.fixture(scope="module")
def parallel(tmp_path_factory):
    require_openfoam()
    case = tiny_case(tmp_path_factory.mktemp("parallel3d") / "case3d", 2)
    return case, solve(tiny_scene(), case, ranks=2, progress=False)


def test_the_quarter_tank_holds_the_cells_the_generator_counts(serial):
    case, result = serial
    params = foamcase.read_record(case)["parameters"]
    assert result.cells == foamcase.cell_count(params)
    assert foamcase.read_record(case)["template"] == "quarter-tank"
    boundary = (case / "constant" / "polyMesh" / "boundary").read_text()
    for patch in ("symmetryX", "symmetryZ", "sideWall", "bedBottom", "lid", "plate"):
        assert patch in boundary
    assert "empty" not in boundary  # a 3D case: no one-cell direction


def test_serial_and_two_ranks_agree(serial, parallel):
    (s_case, _), (p_case, p_result) = serial, parallel
    assert {"decomposePar", "reconstructPar"} <= set(p_result.stage_seconds)
    assert foamcase.read_record(p_case)["parameters"]["nSubdomainsZ"] == 2  # split across z
    assert rel(last_p_s(p_case), last_p_s(s_case)) < 1e-3


def test_the_bed_does_not_move_and_the_mesh_holds(serial, parallel):
    for case, _ in (serial, parallel):
        assert bed_displacement(case) < 1e-9  # [m]
        checks = check_mesh_at_extremes(case)
        assert all(c["ok"] for c in checks.values()), checks


def test_the_bed_grid_holds_the_centreline(serial):
    """The grid's first row lies on the centreline set's points: the same pressure. A grid
    read in the wrong order would differ by order one; the two set types locate the corner
    point, 1e-6 m from both symmetry planes, in different cells (1e-5 apart, measured)."""
    case, _ = serial
    scene = tiny_scene()
    period = 1.0 / scene.forcing.frequency
    grid = surface_grid(scene, case, fit_t1=PERIODS * period, periods=1)
    line = scene.fluid.density * last_p_s(case)
    assert grid.fit.p_s.shape == (grid.z.size, grid.x.size)
    assert rel(grid.fit.p_s[0], line) < 1e-4


def test_an_interrupted_parallel_run_resumes_exactly(parallel, tmp_path):
    """Stopped (SIGTERM) in its second period on 2 ranks, after the write at 1.25 T, the run
    resumes from the processors' last whole time and ends as the run that was not stopped."""
    case = tiny_case(tmp_path / "case3d", 2)
    code = (
        "import sys; from pathlib import Path; from tests.test_foam3d import tiny_scene; "
        "from pipeline.foam.runner import solve; "
        "solve(tiny_scene(), Path(sys.argv[1]), ranks=2, progress=False)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, str(case)], cwd=REPO)
    log, deadline = case / "log.pimpleFoam", time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        times = TIME_LINE.findall(log.read_bytes()) if log.is_file() else []
        if times and float(times[-1]) > 1.3 / 15:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) != 0, "the run finished before it could be interrupted"
    resumed = solve(tiny_scene(), case, ranks=2, progress=False)
    assert "blockMesh" not in resumed.stage_seconds  # the mesh is not rebuilt
    assert resumed.periods == PERIODS
    assert rel(last_p_s(case), last_p_s(parallel[0])) < 1e-6


def test_the_tier_is_the_3d_potential_flow_within_the_viscous_share(serial, tmp_path):
    """foam3d's projection against potential3d's on the same geometry. In the slice the CFD
    stands 3 % from the potential tier (viscosity, the bed, nonlinearity: README); the tiny
    mesh adds its own error, which the 2D tiny case measures at 5 % (tests/test_foam_run.py):
    10 % bounds both."""
    case, _ = serial
    scene = tiny_scene()
    folder = RunFolder(tmp_path, scene.name)
    folder.root.mkdir(parents=True)
    (folder.root / "case3d").symlink_to(case)
    foam3d = get("foam3d")
    bed = foam3d.compute(scene, foam3d.default(scene), folder)
    assert bed.dims == 3 and bed.breadth == scene.tank.half_span
    potential3d = get("potential3d")
    reference = potential3d.compute(scene, potential3d.default(scene), folder)
    assert abs(bed.projection() / reference.projection() - 1.0) < 0.10
    # across the plate the suction falls off past the plate's side, as in potential flow
    ds = bed.to_dataset()
    assert ds["p_s"].dims == ("z", "x")


def test_the_3d_chain_through_the_command_line(tmp_path):
    """generate, solve, extract and heap with --tier foam3d, as a user types them, on the
    coarse quarter tank cut to 24 steps and 2 periods."""
    require_openfoam()
    tiny = [
        *("--set", "mesh.steps_per_period=24", "--set", "mesh.max_periods=2"),
        *("--set", "heap.plan_cells=24"),
    ]
    runs = ["--runs", str(tmp_path)]
    for args in (
        ["generate", "square-15hz", "--tier", "foam3d", *tiny],
        ["solve", "square-15hz", "--tier", "foam3d", "--np", "2", *tiny],
        ["extract", "square-15hz", "--tier", "foam3d", *tiny],
        ["heap", "square-15hz", "--pressure", "foam3d", *tiny],
    ):
        done = heapfoam(*args, *runs)
        assert done.returncode == 0, (args, done.stderr[-2000:])
    folder = the_run_folder(tmp_path)  # the scene with its overrides: one run folder
    pressure = archive.read(folder.pressure("pressure-foam3d.nc"))
    assert pressure["p_s"].dims == ("z", "x") and pressure.attrs["tier"] == "foam3d"
    heap = archive.read(folder.heap("foam3d"))
    assert "z" in heap["h"].dims
    assert (folder.root / "case3d" / "case.foam").is_file()


def test_np_below_one_is_a_usage_error(tmp_path):
    done = heapfoam("solve", "square-15hz", "--np", "0", "--runs", str(tmp_path))
    assert done.returncode == 2
    assert "--np" in done.stderr and "allowed: a whole number >= 1" in done.stderr


def test_a_bending_plate_moves_by_its_tabulated_shape_in_3d(tmp_path):
    """flexible-90hz in the quarter tank: the table's points are the plate patch's, and at
    T/4 and 3T/4 the patch sits at +-w(x, z) (`plate.deflection_xz`); the bed stays still."""
    require_openfoam()
    scene = (
        load_scene("flexible-90hz")
        .replace("plate", model="beam")  # the plate FEM's table is the same machinery
        .replace("mesh", steps_per_period=24, max_periods=2, periodic_tolerance=1e-8)
    )
    case = foamcase.generate(scene, tmp_path / "case3d", cells_per_half_width=2, dims=3)
    solve(scene, case, ranks=1, progress=False)
    p = foamcase.read_record(case)["parameters"]
    rest = read_points(case / "constant" / "polyMesh" / "points")
    table = np.array(foamcase.plate_patch_points(p))
    gaps = np.min(np.linalg.norm(rest[:, None, :] - table[None, :, :], axis=2), axis=0)
    assert gaps.max() < 1e-15  # every tabulated point is a mesh point
    on = np.min(np.linalg.norm(table[None, :, :] - rest[:, None, :], axis=2), axis=1) < 1e-15
    w = deflection_xz(scene, rest[on, 0], rest[on, 2])
    assert w.min() < -0.1 * scene.forcing.amplitude  # it bends: not a rigid motion
    for folder, moved in FoamCase(case).moved_points():
        t = round(folder.time / p["deltaT"]) * p["deltaT"]
        want = w * math.sin(p["omega"] * t)
        assert np.max(np.abs(moved[on, 1] - rest[on, 1] - want)) < 1e-9, folder.time
    assert bed_displacement(case) < 1e-9

"""Real OpenFOAM runs on a tiny mesh: serial = parallel, a frozen bed, sound meshes at the
extreme plate positions, exact resume after a signal, failures that carry their log, and (slow)
convergence of the bed pressure over the three mesh levels.

The tiny case has 6 cells across W (387 cells) and 24 steps per period; it runs exactly
3 periods (periodic_tolerance at its floor, 1e-8, is never reached), which keeps every test
comparing the same thing.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import RecordError, SolverError
from pipeline.foam.case import cell_count, generate, read_record
from pipeline.foam.foamcase import FoamCase
from pipeline.foam.logs import TIME_LINE, cpu_seconds
from pipeline.foam.runner import solve
from pipeline.harmonic import first_harmonic
from pipeline.scene import Scene, load_scene
from pipeline.theory import pressure_amplitude
from tests.conftest import last_period_p_s, rel, require_openfoam
from tests.meshcheck import bed_displacement, check_mesh_at_extremes

pytestmark = pytest.mark.foam

TINY_CELLS = 6  # cells across W
PERIODS = 3
REPO = Path(__file__).resolve().parents[1]


def tiny_scene() -> Scene:
    return load_scene("square-15hz").replace(
        "mesh", steps_per_period=24, max_periods=PERIODS, periodic_tolerance=1e-8
    )


def tiny_case(path: Path) -> Path:
    return generate(tiny_scene(), path, cells_per_half_width=TINY_CELLS)


def last_p_s(case) -> np.ndarray:
    return last_period_p_s(case, tiny_scene(), PERIODS)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    require_openfoam()
    case = tiny_case(tmp_path_factory.mktemp("serial") / "case")
    return case, solve(tiny_scene(), case, ranks=1, progress=False)


@pytest.fixture(scope="module")
def parallel(tmp_path_factory):
    require_openfoam()
    case = tiny_case(tmp_path_factory.mktemp("parallel") / "case")
    return case, solve(tiny_scene(), case, ranks=2, progress=False)


def test_serial_run_reports_what_it_did(serial):
    case, result = serial
    assert result.periods == PERIODS and not result.converged
    assert len(result.changes) == PERIODS - 1 and result.change == result.changes[-1]
    assert result.cells == cell_count(read_record(case)["parameters"])  # blockMesh's count
    assert set(result.stage_seconds) == {"blockMesh", "topoSet", "checkMesh", "pimpleFoam"}
    assert (case / "log.pimpleFoam").read_text().count("// heapfoam: pimpleFoam") == 1


def test_a_run_stopped_once_periodic_ends_at_that_period(serial, tmp_path):
    """One solver process runs all periods and is stopped once the periods fitted as they
    complete are periodic: here with the tolerance just above the serial run's c_3 (and
    below its c_2) and room for more periods, it stops after period 3, past it (it was
    stopped, not ended), and the case ends at 3 T: its times, its probes, the changes and
    p_s of the run that ended there by itself, the same arithmetic."""
    require_openfoam()
    c2, c3 = serial[1].changes
    assert c3 < c2, "the tiny case's changes do not fall: no tolerance stops it at period 3"
    scene = tiny_scene().replace(
        "mesh", periodic_tolerance=c3 * (1 + 1e-6), max_periods=PERIODS + 3
    )
    case = generate(scene, tmp_path / "case", cells_per_half_width=TINY_CELLS)
    result = solve(scene, case, ranks=1, progress=False)
    assert result.converged and result.periods == PERIODS
    assert result.changes == pytest.approx(serial[1].changes, rel=1e-12)
    steps = PERIODS * scene.mesh.steps_per_period
    assert len(TIME_LINE.findall((case / "log.pimpleFoam").read_bytes())) > steps
    end = PERIODS / scene.forcing.frequency
    assert max(t.time for t in FoamCase(case).times()) == pytest.approx(end, rel=1e-9)
    probed, _ = FoamCase(case).read_probes()
    assert probed.size == steps and probed[-1] == pytest.approx(end, rel=1e-9)
    assert rel(last_p_s(case), last_p_s(serial[0])) < 1e-12


def test_one_process_per_period_ends_where_one_process_does(serial, tmp_path):
    """`each_period` (a process per period, each restarted from the fields the last one
    wrote at 15 digits) ends where one process does, within the pressure solver's tolerance
    (pTolerance 1e-8): a restart perturbs each solve's start by the written digits, and every
    solve stops anywhere within its tolerance (measured: 1.2e-9)."""
    require_openfoam()
    case = tiny_case(tmp_path / "case")
    result = solve(tiny_scene(), case, ranks=1, progress=False, each_period=True)
    assert result.periods == PERIODS
    assert (case / "log.pimpleFoam").read_text().count("// heapfoam: pimpleFoam") == PERIODS
    assert rel(last_p_s(case), last_p_s(serial[0])) < 1e-8


def test_serial_and_parallel_agree(serial, parallel):
    require_openfoam()
    (s_case, _), (p_case, p_result) = serial, parallel
    assert {"decomposePar", "reconstructPar"} <= set(p_result.stage_seconds)
    assert rel(last_p_s(p_case), last_p_s(s_case)) < 1e-3
    # reconstructPar brought the fields home: the last period end is in the case root
    assert any(p.name.startswith("0.2") for p in p_case.iterdir())


def test_four_ranks_agree_with_serial(serial, tmp_path):
    """A case generated for 2 ranks, run on 4 (more ranks than this machine has cores): the
    runner decomposes it again, and the result is the serial one."""
    require_openfoam()
    case = generate(tiny_scene(), tmp_path / "case", cells_per_half_width=TINY_CELLS)
    result = solve(tiny_scene(), case, ranks=4, progress=False)
    assert read_record(case)["parameters"]["nSubdomains"] == 4
    assert len(list(case.glob("processor*"))) == 4 and result.periods == PERIODS
    assert rel(last_p_s(case), last_p_s(serial[0])) < 1e-3


def test_the_bed_does_not_move_and_the_mesh_holds(serial, parallel):
    require_openfoam()
    for case, _ in (serial, parallel):
        assert bed_displacement(case) < 1e-9  # [m]
        checks = check_mesh_at_extremes(case)
        assert set(checks) == {"T/4", "3T/4"}
        assert checks["T/4"]["time"] == pytest.approx(1 / 60, rel=1e-6)
        assert all(c["ok"] for c in checks.values()), checks


def test_the_default_moved_mesh_needs_no_non_orthogonal_corrector(tmp_path):
    """The default case of square-15hz (coarse, 48 steps) at its extreme plate positions: its
    cells stay within 7.5 degrees of orthogonal (measured 7.0 at T/4 and 7.1 at 3T/4, the
    Laplacian motion's shear at the plate edge), where the default's explicit non-orthogonal
    correction moved the projection by +0.02 % (docs/results/cfd.md). The motion depends
    only on the plate position, so the first period's extremes are every period's."""
    require_openfoam()
    scene = load_scene("square-15hz").replace("mesh", max_periods=2, periodic_tolerance=1e-8)
    case = generate(scene, tmp_path / "case", n_subdomains=1)
    solve(scene, case, ranks=1, progress=False)
    checks = check_mesh_at_extremes(case)
    assert all(c["ok"] for c in checks.values()), checks
    assert max(c["max_non_orthogonality"] for c in checks.values()) < 7.5, checks
    assert cpu_seconds(case / "log.pimpleFoam") > 0.0  # one process: its last ExecutionTime


def test_a_finished_case_is_not_run_again(serial):
    require_openfoam()
    case, first = serial
    again = solve(tiny_scene(), case, ranks=1, progress=False)
    assert again.stage_seconds == {}  # no mesh tool, no solver
    assert again.periods == first.periods and again.changes == first.changes


@pytest.mark.parametrize(
    ("target", "sig"),
    [("python", signal.SIGTERM), ("python", signal.SIGINT), ("solver", signal.SIGKILL)],
)
def test_an_interrupted_run_resumes_exactly(serial, tmp_path, target, sig):
    require_openfoam()
    case = tiny_case(tmp_path / "case")
    # A process started in the background inherits SIGINT ignored, and Python then keeps it
    # ignored: give the run Ctrl-C back as a terminal would, however the tests were started.
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from pathlib import Path; from pipeline.scene import load_scene; "
        "from pipeline.foam.runner import solve; "
        f"s = load_scene('square-15hz').replace('mesh', steps_per_period=24, "
        f"max_periods={PERIODS}, periodic_tolerance=1e-8); "
        "solve(s, Path(sys.argv[1]), ranks=1, progress=False)"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(case)], cwd=REPO, stderr=subprocess.DEVNULL
    )
    log = case / "log.pimpleFoam"
    deadline = time.monotonic() + 60
    # stop it in the middle of the second period, after the write at 1.25 T
    while time.monotonic() < deadline and proc.poll() is None:
        times = TIME_LINE.findall(log.read_bytes()) if log.is_file() else []
        if times and float(times[-1]) > 1.3 / 15:
            break
        time.sleep(0.005)
    if target == "python":
        proc.send_signal(sig)
    else:
        solvers = [p for p in _processes_in(case) if "pimpleFoam" in _command(p)]
        assert solvers, "the solver had already stopped"
        os.kill(solvers[0], sig)
    assert proc.wait(timeout=30) != 0, "the run finished before it could be interrupted"
    assert not list(case.glob("0.2*")), "stopped before the end"
    assert not any("pimpleFoam" in _command(p) for p in _processes_in(case)), "left running"

    resumed = solve(tiny_scene(), case, ranks=1, progress=False)
    assert "blockMesh" not in resumed.stage_seconds  # the mesh is not rebuilt
    assert resumed.periods == PERIODS
    assert rel(last_p_s(case), last_p_s(serial[0])) < 1e-6


def _command(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


def _processes_in(case: Path) -> list[int]:
    """Processes whose working directory is the case (a leftover solver would be one)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if Path(os.readlink(entry / "cwd")) == case.resolve():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def test_a_case_from_another_scene_is_refused(tmp_path):
    case = tiny_case(tmp_path / "case")
    other = tiny_scene().replace("forcing", frequency=20.0)
    with pytest.raises(RecordError, match="generated from other values than scene"):
        solve(other, case, ranks=1, progress=False)
    assert not (case / "log.blockMesh").exists()  # refused before anything ran


@pytest.mark.parametrize(
    ("file", "old", "new", "tool", "says"),
    [
        ("system/fvSolution", "$symmetricSolver", "noSuchSolver", "pimpleFoam", "noSuchSolver"),
        ("system/blockMeshDict", "hex (0 1 4 3", "hex (0 1 4 99", "blockMesh", "FOAM FATAL"),
    ],
)
def test_a_failing_tool_raises_with_its_log(tmp_path, file, old, new, tool, says):
    require_openfoam()
    case = tiny_case(tmp_path / "case")
    path = case / file
    path.write_text(path.read_text().replace(old, new, 1))
    outside = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(SolverError, match=rf"^{tool} failed") as caught:
        solve(tiny_scene(), case, ranks=1, progress=False)
    message = str(caught.value)
    assert f"log.{tool}" in message and says in message
    assert 5 <= len(message.splitlines()) <= 25  # the tail of the log, not all of it
    assert sorted(p.name for p in tmp_path.iterdir()) == outside
    assert (case / file).read_text().count(new) == 1  # the case is left as it was


def projection(case: Path, scene: Scene, *, periods: int) -> float:
    """(2/W) int_0^W p_s cos(pi x/2W) dx / P0 over the last `periods` periods [-]."""
    f, W = scene.forcing.frequency, scene.plate.half_width
    s = FoamCase(case).read_set("bedSurface")
    p_s = scene.fluid.density * first_harmonic(s.time, s.p, f, periods=periods).p_s
    under = s.coord <= W
    x = s.coord[under]
    integral = np.trapezoid(p_s[under] * np.cos(0.5 * math.pi * x / W), x)
    return 2.0 / W * integral / pressure_amplitude(scene)


@pytest.mark.slow
def test_bed_pressure_converges_over_the_mesh_levels(tmp_path):
    """Band: the coarse level's projection lies within 1.5 % of the fine level's, the medium
    level's within 1 %, all in [2.10, 2.20].

    Measured (T/60, backward, -np 2, 6 periods at most, fits over the last two periods):
    2.1316 (coarse, 1668 cells, periodic after 5 periods), 2.1393 (medium, 6430), 2.1500
    (fine, 25566). Medium and fine never become periodic to 1e-3: their edge vortices
    alternate from one period to the next (1-2 % in single-period fits), so two periods are
    fitted. About 5 minutes on 2 cores.
    """
    require_openfoam()
    scene = load_scene("square-15hz").replace("mesh", max_periods=6)
    found = {}
    for level in ("coarse", "medium", "fine"):
        case = generate(scene, tmp_path / level, level=level)
        solve(scene, case, ranks=2, progress=False)
        found[level] = projection(case, scene, periods=2)
    print(json.dumps(found))
    fine = found["fine"]
    assert abs(found["coarse"] / fine - 1) < 0.015, found
    assert abs(found["medium"] / fine - 1) < 0.01, found
    assert all(2.10 < v < 2.20 for v in found.values()), found


def test_a_run_can_start_from_the_potential_flow(serial, tmp_path):
    """`[mesh] start = "potential-flow"`: the run starts from the 2D potential flow at t = 0
    (the plate rising at A omega: the largest upward velocity at a cell centre is of that
    size; the bed cells still), and ends where the run from rest does, within the rest run's
    own period-to-period change (README: the start changes nothing measurable)."""
    require_openfoam()
    from pipeline.foam.runner import INITIAL_U, read_vectors
    from pipeline.tiers.foam import start_field

    scene = tiny_scene().replace("mesh", start="potential-flow")
    case = generate(scene, tmp_path / "case", cells_per_half_width=TINY_CELLS)
    solve(scene, case, ranks=1, progress=False, initial=start_field(scene, 2))
    u = read_vectors((case / INITIAL_U).read_text())
    p = read_record(case)["parameters"]
    speed = scene.forcing.amplitude * 2 * math.pi * scene.forcing.frequency
    assert u.shape == (cell_count(p), 3) and np.all(u[:, 2] == 0.0)
    assert u[:, 1].max() > 0.5 * speed
    still = np.sum(np.all(u == 0.0, axis=1))
    assert still >= (p["nxPlate"] + p["nxOuter"]) * p["nyBed"]  # every bed cell
    assert not (case / "0" / "C").exists()  # the centres were read and removed
    rest_case, rest = serial
    assert rel(last_p_s(case), last_p_s(rest_case)) <= 2.0 * rest.change

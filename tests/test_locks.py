"""One lock discipline: every writer of a case holds its lock, a reader of a case being
written is refused naming the holder, no OpenFOAM process outlives the lock that covers it,
and stages.json stays whole under concurrent stages. No test waits for a sleep to be long
enough: each waits for an event (a log line, a process state) with a deadline for failure."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.errors import LockError
from pipeline.locks import hold
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene, parse_overrides, with_overrides
from tests.conftest import heapfoam, require_openfoam

WRITERS, RECORDS = 4, 25
DEADLINE_S = 180  # a failure, not a wait: every loop below ends on its event long before


def _write_stages(root: str, writer: int) -> None:
    folder = RunFolder(Path(root), "scene")
    for i in range(RECORDS):
        folder.record(f"stage-{writer}-{i}", {"writer": writer, "i": i})


def test_concurrent_writers_keep_every_stage(tmp_path):
    workers = [
        multiprocessing.Process(target=_write_stages, args=(str(tmp_path), w))
        for w in range(WRITERS)
    ]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=120)
        assert w.exitcode == 0
    folder = RunFolder(tmp_path, "scene")
    recorded = json.loads(folder.stages_file().read_text())  # one whole JSON document
    expected = {f"stage-{w}-{i}" for w in range(WRITERS) for i in range(RECORDS)}
    assert set(recorded) == expected  # an unlocked read-change-write loses entries
    assert sorted(p.name for p in folder.root.iterdir()) == ["stages.json", "stages.lock"]


HOLD = """
import sys
from pathlib import Path
from pipeline.locks import hold
with hold(Path(sys.argv[1])):
    print("held", flush=True)
    sys.stdin.read()  # until the test closes our stdin
"""


def test_a_held_lock_names_its_holder_and_refuses_readers_too(tmp_path):
    lock = tmp_path / "case.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(lock)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        for shared in (False, True):
            with pytest.raises(LockError, match=rf"the case x is held by pid {holder.pid}: .*-c"):
                with hold(lock, what="the case x", shared=shared):
                    pass
    finally:
        holder.kill()
        holder.wait()
    with hold(lock):  # the kernel released the dead holder's lock: no stale lock
        assert lock.read_text().startswith("pid ")
    with hold(lock, shared=True), hold(lock, shared=True):  # readers share it
        pass


# A case that cannot become periodic before the test stops it (a tolerance no run meets, 200
# periods at most: minutes), so nothing below races the solver's end.
LONG = ["--set", "mesh.steps_per_period=24", "--set", "mesh.max_periods=200"]
LONG += ["--set", "mesh.periodic_tolerance=1e-8"]


def long_args(runs: Path) -> list[str]:
    return ["square-15hz", "--runs", str(runs), "--np", "1", *LONG]


def long_folder(runs: Path) -> RunFolder:
    scene = with_overrides(load_scene("square-15hz"), parse_overrides(LONG[1::2]))
    return RunFolder.of(scene, runs)


def solvers_of(case: Path) -> list[int]:
    """The pids of the OpenFOAM solvers running in `case` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            cwd = os.readlink(entry / "cwd")
        except OSError:
            continue
        if any(part.endswith(b"pimpleFoam") for part in cmd) and Path(cwd) == case.resolve():
            found.append(int(entry.name))
    return found


def start_solving(runs: Path) -> tuple[subprocess.Popen, RunFolder]:
    """`heapfoam solve` of the long case, returned once pimpleFoam has stepped (its log)."""
    args = long_args(runs)
    assert heapfoam("generate", *args).returncode == 0
    folder = long_folder(runs)
    first = subprocess.Popen(
        [sys.executable, "-m", "pipeline", "solve", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    log = folder.case / "log.pimpleFoam"
    deadline = time.monotonic() + DEADLINE_S
    while not (log.is_file() and "\nTime = " in log.read_text(errors="replace")):
        assert first.poll() is None, first.communicate()
        assert time.monotonic() < deadline, "pimpleFoam never started"
        time.sleep(0.1)
    return first, folder


def wait_for_time(log: Path, t: float) -> None:
    """Until pimpleFoam's log reaches simulated time `t` [s]."""
    deadline = time.monotonic() + DEADLINE_S
    while True:
        times = [line for line in log.read_text(errors="replace").splitlines()]
        reached = [float(ln.split("=")[1]) for ln in times if ln.startswith("Time = ")]
        if reached and reached[-1] >= t:
            return
        assert time.monotonic() < deadline, f"pimpleFoam never reached t = {t} s"
        time.sleep(0.1)


def test_writers_and_readers_of_a_case_being_solved_are_refused_and_sighup_exits_130(
    tmp_path, reliability
):
    require_openfoam()
    runs = tmp_path / "runs"
    first, folder = start_solving(runs)
    try:
        wait_for_time(folder.case / "log.pimpleFoam", 3.0 / 15.0)  # 3 periods: a fit to read
        entries = sorted(p.name for p in folder.case.iterdir())
        for command in ("solve", "generate", "extract"):
            refused = heapfoam(command, *long_args(runs)[:3], *LONG, *(
                ["--tier", "foam"] if command == "extract" else []
            ))  # fmt: skip
            assert refused.returncode == 1, refused.stderr
            assert f"is held by pid {first.pid}: " in refused.stderr
            assert "pipeline solve square-15hz" in refused.stderr
            reliability(f"`{command}` of a case another process is solving", 1, "the running solve")
        assert first.poll() is None  # the refusals left the first run alone
        assert set(entries) <= {p.name for p in folder.case.iterdir()}  # nothing was rewritten
        assert not folder.pressure("pressure.nc").exists()
    finally:
        first.send_signal(signal.SIGHUP)  # a closed terminal: as SIGTERM
        _, err = first.communicate(timeout=DEADLINE_S)
    assert first.returncode == 130, err
    assert err.strip().endswith("heapfoam: error: interrupted")
    assert "\r" not in err  # the solver's progress bar writes nothing into a log
    assert solvers_of(folder.case) == []
    reliability("SIGHUP of `heapfoam solve`", 130, "the periods solved so far, resumable")
    with hold(folder.case.with_name("case.lock")):  # released by the interrupted run
        pass
    partial = heapfoam("extract", "square-15hz", "--runs", str(runs), *LONG, "--tier", "foam")
    assert partial.returncode == 0, partial.stderr
    assert "warning: " in partial.stderr and "not periodic" in partial.stderr
    assert "heapfoam solve square-15hz --set" in partial.stderr  # the way on, as it was spelt
    reliability("`extract` of an interrupted, partial run", 0, "the archive, with a warning")
    grown = heapfoam("heap", "square-15hz", "--runs", str(runs), *LONG, "--pressure", "foam")
    assert grown.returncode == 0 and "not periodic" in grown.stderr, grown.stderr
    reliability("`heap` on the pressure of a partial run", 0, "the heap, with a warning")


def test_no_solver_outlives_the_lock_of_a_killed_heapfoam(tmp_path, reliability):
    require_openfoam()
    first, folder = start_solving(tmp_path / "runs")
    (solver,) = solvers_of(folder.case)
    lock = folder.case.with_name("case.lock")
    first.kill()  # SIGKILL: no handler runs
    first.communicate(timeout=DEADLINE_S)
    deadline = time.monotonic() + DEADLINE_S
    while True:  # the lock comes free only once the solver is gone (it holds the lock too)
        try:
            with hold(lock):
                break
        except LockError:
            assert time.monotonic() < deadline, "the solver outlived heapfoam"
            time.sleep(0.1)
    assert not Path(f"/proc/{solver}").exists() or _state(solver) == "Z"
    reliability("`kill -9` of `heapfoam solve`", -9, "the case locked until its solver ended")


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"

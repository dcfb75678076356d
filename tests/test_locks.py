"""One process a case, and stages.json safe under concurrent stages: a second `heapfoam solve`
on a case another process is solving is refused with status 1 and the holder's pid and
command; concurrent writers of stages.json each keep their entry."""

from __future__ import annotations

import json
import multiprocessing
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.runfolder import RunFolder, hold
from tests.conftest import heapfoam, require_openfoam

WRITERS, RECORDS = 4, 25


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
    recorded = json.loads(folder.stages_file.read_text())  # one whole JSON document
    expected = {f"stage-{w}-{i}" for w in range(WRITERS) for i in range(RECORDS)}
    assert set(recorded) == expected  # an unlocked read-change-write loses entries
    assert sorted(p.name for p in folder.root.iterdir()) == ["stages.json", "stages.lock"]


def test_a_held_lock_names_its_holder(tmp_path):
    lock = tmp_path / "case.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(lock)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        from pipeline.errors import LockError

        with pytest.raises(LockError, match=rf"the case x is held by pid {holder.pid}: .*-c"):
            with hold(lock, what="the case x"):
                pass
    finally:
        holder.kill()
        holder.wait()
    with hold(lock):  # the kernel released the dead holder's lock: no stale lock
        assert lock.read_text().startswith("pid ")


HOLD = """
import sys, time
from pathlib import Path
from pipeline.runfolder import hold
with hold(Path(sys.argv[1])):
    print("held", flush=True)
    time.sleep(120)
"""


def solve_args(runs: Path) -> list[str]:
    """A case that runs long enough to be met by a second solve (the coarse square, 8 periods
    at most); stopped by SIGINT long before."""
    return ["square-15hz", "--runs", str(runs), "--np", "1", "--set", "mesh.steps_per_period=24"]


def test_a_second_solve_on_a_held_case_is_refused_and_an_interrupt_exits_130(tmp_path):
    require_openfoam()
    args = solve_args(tmp_path / "runs")
    assert heapfoam("generate", *args).returncode == 0
    (root,) = (tmp_path / "runs").iterdir()
    lock = root / "case.lock"
    first = subprocess.Popen(
        [sys.executable, "-m", "pipeline", "solve", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (lock.is_file() and lock.read_text().startswith("pid")):
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.1)
        second = heapfoam("solve", *args)
        assert second.returncode == 1, second.stderr
        assert f"is held by pid {first.pid}: " in second.stderr
        assert "pipeline solve square-15hz" in second.stderr
        assert first.poll() is None  # the refusal left the first run alone
    finally:
        first.send_signal(signal.SIGINT)
        _, err = first.communicate(timeout=120)
    assert first.returncode == 130, err
    assert err.strip().endswith("heapfoam: error: interrupted")
    assert "\r" not in err  # the solver's progress bar writes nothing into a log
    with hold(lock):  # released by the interrupted run
        pass

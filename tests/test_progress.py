"""Progress bars on a terminal only: a log that is not a terminal (a Slurm job's) gets no
carriage-return updates, a terminal gets the bar; a CFD solve writes one line per period into
a log instead, with the elapsed time and the periodic-state change."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import re
import struct
import subprocess
import sys
import termios

from tests.conftest import heapfoam, require_openfoam

HEAP = ["-m", "pipeline", "heap", "square-15hz", "--cells", "200", "--scheme", "upwind"]
# A tiny CFD solve: the coarse slice, 24 steps a period, exactly 3 periods (the tolerance at
# its floor is never met), serial.
PERIODS = 3
TINY = [
    *("--np", "1", "--set", f"mesh.max_periods={PERIODS}", "--set", "mesh.steps_per_period=24"),
    *("--set", "mesh.periodic_tolerance=1e-8"),
]
PERIOD_LINE = re.compile(
    r"^pimpleFoam square-15hz: period (\d+) of at most 3, ([0-9.]+) s simulated, "
    r"([0-9.]+) s elapsed, (change: after the second period|change (\S+) against 1e-08: "
    r"not periodic yet)$"
)


def test_a_log_gets_no_carriage_returns(tmp_path):
    out = subprocess.run(
        [sys.executable, *HEAP, "--out", str(tmp_path / "h.nc")], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert "\r" not in out.stderr and "t~" not in out.stderr


def on_a_terminal(args: list[str]) -> bytes:
    """What a command writes on stderr when stderr is a terminal (a pty); it must succeed."""
    leader, follower = pty.openpty()
    # a terminal 100 columns wide (a new pty has none, and tqdm fits its bar to the width)
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen([sys.executable, *args], stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    seen = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the terminal closed with the process
            break
        if not chunk:
            break
        seen += chunk
    os.close(leader)
    assert proc.wait(timeout=600) == 0, seen[-2000:]
    return seen


def test_a_terminal_gets_the_bar(tmp_path):
    seen = on_a_terminal([*HEAP, "--out", str(tmp_path / "h.nc")])
    assert b"\r" in seen and b"heap upwind: t~ = 0.1" in seen  # the bar, redrawn in place


def test_a_solve_writes_a_line_per_period_into_a_log(tmp_path):
    require_openfoam()
    runs = ["--runs", str(tmp_path)]
    assert heapfoam("generate", "square-15hz", *runs, *TINY).returncode == 0
    out = heapfoam("solve", "square-15hz", *runs, *TINY, "--json")  # both streams piped
    assert out.returncode == 0, out.stderr
    assert "\r" not in out.stderr
    lines = [m for m in map(PERIOD_LINE.match, out.stderr.splitlines()) if m]
    assert len(lines) == PERIODS, out.stderr
    entry = json.loads(out.stdout)  # the progress lines leave --json's output alone
    for k, line in enumerate(lines, start=1):
        assert int(line[1]) == k
        assert float(line[2]) == float(f"{k / 15.0:.4g}")  # k periods of 15 Hz
        if k == 1:
            assert line[5] is None  # a change needs two periods to compare
        else:  # the change printed is the one the solve reports for that period
            assert line[5] == f"{entry['changes'][k - 2]:.2e}"
    elapsed = [float(line[3]) for line in lines]
    assert elapsed == sorted(elapsed)  # counted from the solve's start, period after period


def test_a_solve_on_a_terminal_draws_the_bar_and_no_lines(tmp_path):
    require_openfoam()
    runs = ["--runs", str(tmp_path)]
    assert heapfoam("generate", "square-15hz", *runs, *TINY).returncode == 0
    seen = on_a_terminal(["-m", "pipeline", "solve", "square-15hz", *runs, *TINY])
    assert b"\r" in seen and b"pimpleFoam square-15hz" in seen and b"s simulated" in seen
    assert b"elapsed," not in seen  # no period lines where the bar is drawn

"""Progress bars on a terminal only: a log that is not a terminal (a Slurm job's) gets no
carriage-return updates, a terminal gets the bar."""

from __future__ import annotations

import fcntl
import os
import pty
import struct
import subprocess
import sys
import termios

HEAP = ["-m", "pipeline", "heap", "square-15hz", "--cells", "200", "--scheme", "upwind"]


def test_a_log_gets_no_carriage_returns(tmp_path):
    out = subprocess.run(
        [sys.executable, *HEAP, "--out", str(tmp_path / "h.nc")], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert "\r" not in out.stderr and "t~" not in out.stderr


def test_a_terminal_gets_the_bar(tmp_path):
    leader, follower = pty.openpty()
    # a terminal 100 columns wide (a new pty has none, and tqdm fits its bar to the width)
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen(
        [sys.executable, *HEAP, "--out", str(tmp_path / "h.nc")],
        stdout=subprocess.DEVNULL,
        stderr=follower,
    )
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
    assert proc.wait(timeout=300) == 0
    assert b"\r" in seen and b"heap upwind: t~ = 0.1" in seen  # the bar, redrawn in place

"""Running an OpenFOAM tool in a case: its environment, its log, stopping it cleanly.

Every tool runs in its own process group with its output in `<case>/log.<tool>` (or another
log name); an interruption of Python (KeyboardInterrupt, or SIGTERM and SIGHUP turned into one
by `sigterm_as_interrupt`) stops exactly that group, mpirun and its ranks included. A tool never
outlives heapfoam unseen: it is sent SIGTERM when heapfoam dies (even of `kill -9`), and it
inherits the locks heapfoam holds (`pipeline.locks`), so a case stays locked while any process
of it runs. A failing tool raises `SolverError` with the tail of its log, and so does an
OpenFOAM release heapfoam does not support (`check_openfoam`), before any tool runs.
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any

from pipeline import locks
from pipeline.errors import SolverError
from pipeline.foam.logs import log_tail

FOAM_DIR = "/usr/share/openfoam"
POLL_SECONDS = 0.05  # how often a running tool's log is read for `on_output` and `stop`
# The parallel launcher, `{ranks}` replaced by the rank count. One case across machines:
# HEAPFOAM_MPIRUN="mpirun --hostfile hosts -np {ranks}" or, in a Slurm allocation,
# HEAPFOAM_MPIRUN="srun -n {ranks}" (docs/design.md, "Sweeps and scale-out").
MPIRUN_ENV = "HEAPFOAM_MPIRUN"
# The OpenFOAM releases heapfoam runs, by the API number their tools print: openfoam.com's
# v1912, Debian's `openfoam` package (bookworm), the one every test runs. The case template's
# dictionaries and boundary conditions are v1912's; other releases rename or drop some.
SUPPORTED_OPENFOAM = {"1912": "v1912"}
# `blockMesh -help` ends with "Using: OpenFOAM-<version> (<api>) ..." (openfoam.com; Debian
# leaves <version> empty) or "Using: OpenFOAM-<n> (see https://openfoam.org)"
USING = re.compile(r"Using: OpenFOAM-(?P<version>\S*) \((?P<api>[^)]*)\)")


def foam_env() -> dict[str, str]:
    """The environment every OpenFOAM tool needs (Debian package; mpirun as root)."""
    env = dict(os.environ)
    env.setdefault("WM_PROJECT_DIR", FOAM_DIR)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    return env


@cache
def openfoam_release() -> tuple[str, str] | None:
    """(version, api) of the OpenFOAM on PATH as its `blockMesh -help` names them, ("", "")
    if it names none; None without a blockMesh (running a tool then says it is not found)."""
    tool = shutil.which("blockMesh")
    if tool is None:
        return None
    try:
        out = subprocess.run(
            [tool, "-help"], capture_output=True, text=True, env=foam_env(), timeout=60
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return ("", "")
    found = USING.search(out)
    return (found["version"], found["api"]) if found else ("", "")


def check_openfoam() -> None:
    """Refuse an OpenFOAM release heapfoam does not support (`SUPPORTED_OPENFOAM`)."""
    release = openfoam_release()
    if release is None or release[1] in SUPPORTED_OPENFOAM:
        return
    version, api = release
    found = f"OpenFOAM-{version} ({api})" if api else "an OpenFOAM whose version it does not name"
    supported = ", ".join(f"{v} (API {a})" for a, v in SUPPORTED_OPENFOAM.items())
    raise SolverError(
        f"blockMesh on PATH ({shutil.which('blockMesh')}) is {found}; heapfoam supports "
        f"OpenFOAM {supported} only, Debian's openfoam package: install it "
        "(bash scripts/setup.sh) or put its tools first on PATH"
    )


def tool_command(args: list[str], *, ranks: int = 1, case_dir: Path | None = None) -> list[str]:
    """The command line of a tool: with `-case <case_dir>` when run from elsewhere, and under
    the launcher (`launcher`) for ranks > 1."""
    cmd = list(args)
    if case_dir is not None:
        cmd += ["-case", str(Path(case_dir).resolve())]
    if ranks > 1:
        cmd = [*launcher(ranks), *cmd, "-parallel"]
    return cmd


def launcher(ranks: int) -> list[str]:
    """`$HEAPFOAM_MPIRUN` with {ranks} filled in, else `mpirun -np ranks`, oversubscribed
    when the ranks outnumber this machine's cores (Open MPI refuses that otherwise)."""
    given = os.environ.get(MPIRUN_ENV)
    if given:
        return given.replace("{ranks}", str(ranks)).split()
    extra = ["--oversubscribe"] if ranks > (os.cpu_count() or 1) else []
    return ["mpirun", *extra, "-np", str(ranks)]


def run_tool(
    case_dir: Path,
    args: list[str],
    *,
    log: str,
    ranks: int = 1,
    append: bool = False,
    on_output: Callable[[bytes], None] | None = None,
    stop: Callable[[], bool] | None = None,
    cwd: Path | None = None,
) -> float:
    """Run an OpenFOAM tool in the case with its output in `<case>/<log>`; wall seconds.

    `cwd` (a folder inside the case) runs the tool there with `-case <case>` instead (see
    pipeline.foam.mappedplate.tool_cwd). `on_output` receives every new chunk of the log while
    the tool runs (progress bars). `stop`, asked after each chunk, ends the tool early when
    true (`stop_process_group`): the caller then has what it needs, and no error is raised.
    """
    check_openfoam()
    case_dir = Path(case_dir)
    cmd = tool_command(args, ranks=ranks, case_dir=None if cwd is None else case_dir)
    path = case_dir / log
    started = time.perf_counter()
    with open(path, "ab" if append else "wb") as out:
        start = out.tell()
        out.write(f"// heapfoam: {' '.join(cmd)}\n".encode())
        out.flush()
        proc = _start(cmd, out, case_dir if cwd is None else Path(cwd), tool=args[0])
        try:
            stopped = _follow(proc, path, start, on_output, stop)
        except BaseException:
            stop_process_group(proc)
            raise
    if proc.returncode != 0 and not stopped:
        how = (
            f"was killed by signal {-proc.returncode}"
            if proc.returncode < 0
            else f"failed with exit status {proc.returncode}"
        )
        raise SolverError(
            f"{args[0]} {how} in {case_dir}; last lines of {path}:\n" + log_tail(path, start=start)
        )
    return time.perf_counter() - started


def _start(cmd: list[str], out: Any, where: Path, *, tool: str) -> subprocess.Popen:
    """Start `cmd` in `where`, output to `out`, in a process group of its own."""
    env = foam_env()
    env["PWD"] = str(where.resolve())  # else OpenFOAM warns "PWD is not the cwd()"
    try:
        return subprocess.Popen(
            cmd,
            cwd=where,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
            pass_fds=locks.held_descriptors(),
            preexec_fn=_die_with_parent,
        )
    except FileNotFoundError:
        if cmd[0] != tool:  # the MPI launcher (tool_command) is what could not be started
            given = os.environ.get(MPIRUN_ENV)
            how = f"{MPIRUN_ENV} = {given!r}" if given else f"the default; {MPIRUN_ENV} unset"
            raise SolverError(
                f"{cmd[0]}: not found, the MPI launcher to run {tool} in parallel ({how}); "
                f"install Open MPI, set {MPIRUN_ENV} to a launcher on PATH, or run serially "
                "with --np 1"
            ) from None
        raise SolverError(f"{tool}: not found; is OpenFOAM installed (PATH)?") from None


PR_SET_PDEATHSIG = 1  # prctl(2): the signal a process gets when its parent thread ends


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when heapfoam ends, however it ends (Linux)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: the inherited lock still covers the run
        pass


def _follow(
    proc: subprocess.Popen,
    path: Path,
    start: int,
    on_output: Callable[[bytes], None] | None,
    stop: Callable[[], bool] | None = None,
) -> bool:
    """Wait for the process, feeding new log bytes to `on_output` every POLL_SECONDS; True if
    `stop` asked for it to end before it did (it is then stopped)."""
    offset = start
    while True:
        done = proc.poll() is not None
        if on_output is not None:
            with open(path, "rb") as fh:
                fh.seek(offset)
                new = fh.read()
            if new:
                offset += len(new)
                on_output(new)
        if done:
            return False
        if stop is not None and stop():
            stop_process_group(proc)
            return True
        try:
            proc.wait(timeout=POLL_SECONDS)
        except subprocess.TimeoutExpired:
            pass


def stop_process_group(proc: subprocess.Popen) -> None:
    """Stop a tool we started (its whole process group), politely first."""
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM and SIGHUP (a closed terminal) into KeyboardInterrupt meanwhile, so a
    running tool is stopped cleanly and its lock released after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)

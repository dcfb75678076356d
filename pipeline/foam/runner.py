"""Run a generated case: mesh, pimpleFoam one period at a time until the flow is periodic.

Stages, each logged in the case as `log.<tool>`: blockMesh, topoSet (pointZone bedPoints),
checkMesh, [decomposePar], pimpleFoam (serial, or `mpirun -np N pimpleFoam -parallel`; every
one-period chunk appends to `log.pimpleFoam`), [reconstructPar].

After each period k the first harmonic of the bed-surface pressure over that period is fitted
(DESIGN section 5), p ~ mean + p_s sin(2 pi f t) + p_c cos(2 pi f t), and the run stops once the
cycle-to-cycle change

    c_k = max_x |p_s^k - p_s^(k-1)| / max_x |p_s^k|

is below `scene.mesh.periodic_tolerance`, or gives up (converged = False) after
`scene.mesh.max_periods`; at least two periods are run, so that there is a pair to compare.

A run interrupted by a signal or a killed process resumes from its last complete written time
(fields are written every quarter period) on the next `solve`; the mesh is not rebuilt once it
exists. A case generated from another scene than the one passed is refused (OptionError):
regenerate it. A failing tool raises `SolverError` with the tail of its log. Nothing outside
the case folder is touched.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from pipeline.errors import OptionError, SolverError
from pipeline.foam.case import read_record
from pipeline.foam.sampling import SETS, read_set, sample_times
from pipeline.harmonic import first_harmonic
from pipeline.scene import Scene

Array = NDArray[np.float64]
FOAM_DIR = "/usr/share/openfoam"
TAIL_LINES = 20
CHUNK_CONTROL = Path("system") / "chunkControl"
# Files a written time folder must hold, complete, to be restarted from.
RESTART_FILES = ("U", "p", "phi", "pointDisplacement", "cellDisplacement", "polyMesh/points")
END_MARK = b"// ****"  # OpenFOAM closes every ascii file it writes with this banner
TIME_LINE = re.compile(rb"^Time = ([-+0-9.eE]+)\s*$", re.MULTILINE)


@dataclass(frozen=True)
class SolveResult:
    """What `solve` did. Times in seconds of wall clock; `change` is c_k of the last period."""

    periods: int  # whole periods simulated in the case (all runs together)
    converged: bool  # c_k < periodic_tolerance reached
    change: float  # last cycle-to-cycle change c_k [-] (NaN before period 2)
    stage_seconds: dict[str, float]  # wall time of each stage run by this call [s]
    cells: int
    changes: tuple[float, ...] = field(default=())  # c_2, c_3, ... [-]


def foam_env() -> dict[str, str]:
    """The environment every OpenFOAM tool needs (Debian package; mpirun as root)."""
    env = dict(os.environ)
    env.setdefault("WM_PROJECT_DIR", FOAM_DIR)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    return env


def log_tail(path: Path, *, lines: int = TAIL_LINES, start: int = 0) -> str:
    """The last `lines` lines of a log from byte `start` on."""
    try:
        with open(path, "rb") as fh:
            fh.seek(start)
            text = fh.read().decode(errors="replace")
    except OSError:
        return "(no log)"
    return "\n".join(text.rstrip().splitlines()[-lines:])


def run_tool(
    case_dir: Path,
    args: list[str],
    *,
    log: str,
    np: int = 1,
    append: bool = False,
    on_output: Callable[[bytes], None] | None = None,
    cwd: Path | None = None,
) -> float:
    """Run an OpenFOAM tool in the case with its output in `<case>/<log>`; wall seconds.

    `cwd` (a folder inside the case) runs the tool there with `-case <case>` instead; see
    `_tool_cwd`.

    The tool runs in its own process group, so an interruption of Python (KeyboardInterrupt,
    SIGTERM turned into one by `solve`) stops exactly it, mpirun and its ranks included.
    `on_output` receives every new chunk of the log while the tool runs (progress bars).
    """
    case_dir = Path(case_dir)
    tool = args[0]
    cmd = list(args)
    if cwd is not None:
        cmd += ["-case", str(case_dir.resolve())]
    if np > 1:
        cmd = ["mpirun", "-np", str(np), *cmd, "-parallel"]
    path = case_dir / log
    started = time.perf_counter()
    with open(path, "ab" if append else "wb") as out:
        start = out.tell()
        out.write(f"// heapfoam: {' '.join(cmd)}\n".encode())
        out.flush()
        try:
            env = foam_env()
            where = case_dir if cwd is None else Path(cwd)
            env["PWD"] = str(where.resolve())  # else OpenFOAM warns "PWD is not the cwd()"
            proc = subprocess.Popen(
                cmd,
                cwd=where,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                start_new_session=True,
            )
        except FileNotFoundError:
            raise SolverError(f"{tool}: not found; is OpenFOAM installed (PATH)?") from None
        try:
            _follow(proc, path, start, on_output)
        except BaseException:
            _stop(proc)
            raise
    if proc.returncode != 0:
        how = (
            f"was killed by signal {-proc.returncode}"
            if proc.returncode < 0
            else f"failed with exit status {proc.returncode}"
        )
        raise SolverError(
            f"{tool} {how} in {case_dir}; last lines of {path}:\n" + log_tail(path, start=start)
        )
    return time.perf_counter() - started


def _follow(
    proc: subprocess.Popen, path: Path, start: int, on_output: Callable[[bytes], None] | None
) -> None:
    """Wait for the process, feeding new log bytes to `on_output` every 0.2 s."""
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
            return
        try:
            proc.wait(timeout=0.2)
        except subprocess.TimeoutExpired:
            pass


def _stop(proc: subprocess.Popen) -> None:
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
def _sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into KeyboardInterrupt while solving, so the tool is stopped cleanly."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# --- case state -------------------------------------------------------------------------


def _time_dirs(root: Path) -> list[tuple[float, Path]]:
    """Time folders > 0 under `root`, in time order."""
    found = []
    if root.is_dir():
        for d in root.iterdir():
            try:
                t = float(d.name)
            except ValueError:
                continue
            if t > 0.0 and d.is_dir():
                found.append((t, d))
    return sorted(found)


def _complete(folder: Path) -> bool:
    """A written time folder to restart from: the restart files there, every file closed.

    A process killed while writing leaves a file cut short (U_0, meshPhi, ...); OpenFOAM
    closes every ascii file it writes with the END_MARK banner, so a missing banner shows it.
    """
    if not all((folder / name).is_file() for name in (*RESTART_FILES, "uniform/time")):
        return False
    for path in folder.rglob("*"):
        if not path.is_file():
            continue
        try:
            size = path.stat().st_size
            with open(path, "rb") as fh:
                fh.seek(max(0, size - 200))
                if END_MARK not in fh.read():
                    return False
        except OSError:
            return False
    return True


def _latest_complete(root: Path) -> float:
    """The last complete written time under `root` [s]; later, broken folders are removed."""
    for t, folder in reversed(_time_dirs(root)):
        if _complete(folder):
            return t
        _remove_tree(folder)  # cut short by an interruption: restart from the one before
    return 0.0


def _remove_tree(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True)


def _processor_dirs(case_dir: Path) -> list[Path]:
    return sorted(p for p in case_dir.glob("processor[0-9]*") if p.is_dir())


def _latest_parallel(case_dir: Path, np: int) -> float | None:
    """Latest time every processor folder holds complete, or None if not decomposed for np."""
    procs = _processor_dirs(case_dir)
    if (
        not procs
        or len(procs) != np
        or not all((p / "constant" / "polyMesh").is_dir() for p in procs)
    ):
        return None
    latest = min(_latest_complete(p) for p in procs)
    for p in procs:  # drop times not every rank reached, so latestTime agrees
        for t, folder in _time_dirs(p):
            if t > latest * (1 + 1e-12):
                _remove_tree(folder)
    return latest


def mesh_ready(case_dir: Path) -> bool:
    """blockMesh, topoSet and checkMesh have all completed for this case."""
    mesh = Path(case_dir) / "constant" / "polyMesh"
    zones = mesh / "pointZones"
    log = Path(case_dir) / "log.checkMesh"
    return (
        all((mesh / n).is_file() for n in ("points", "faces", "owner", "neighbour", "boundary"))
        and zones.is_file()
        and b"bedPoints" in zones.read_bytes()
        and log.is_file()
        and b"Mesh OK." in log.read_bytes()
    )


def cell_count(case_dir: Path) -> int:
    """Cells of the mesh, from the `note` of constant/polyMesh/owner."""
    head = (Path(case_dir) / "constant" / "polyMesh" / "owner").read_bytes()[:2000]
    match = re.search(rb"nCells:\s*(\d+)", head)
    if match is None:
        raise SolverError(f"{case_dir}: cannot read the cell count from constant/polyMesh/owner")
    return int(match.group(1))


# --- periodicity ------------------------------------------------------------------------


def period_fit(case_dir: Path, frequency: float, k: int, delta_t: float) -> Array:
    """p_s(x) [m^2/s^2, kinematic] of the bed-surface pressure over period k = 1, 2, ..."""
    period = 1.0 / frequency
    # The sample on the window's start (none for k = 1) only anchors the window: not fitted.
    since = (k - 1) * period - 0.5 * delta_t
    s = read_set(case_dir, "bedSurface", since=since)
    keep = s.time <= k * period + 0.5 * delta_t
    return first_harmonic(s.time[keep], s.p[keep], frequency).p_s


def cycle_change(p_s: Array, previous: Array) -> float:
    """max|p_s^k - p_s^(k-1)| / max|p_s^k| [-]."""
    return float(np.max(np.abs(p_s - previous)) / np.max(np.abs(p_s)))


def _history(case_dir: Path, frequency: float, periods: int, delta_t: float) -> list[float]:
    """c_k for k = 2..periods from the samples already in the case."""
    changes, previous = [], None
    for k in range(1, periods + 1):
        p_s = period_fit(case_dir, frequency, k, delta_t)
        if previous is not None:
            changes.append(cycle_change(p_s, previous))
        previous = p_s
    return changes


# --- the run ----------------------------------------------------------------------------


def _write_chunk_control(case_dir: Path, end_time: float) -> None:
    """The current one-period chunk, written by PyFoam as `parameters` is (full precision);
    startFrom latestTime makes every chunk a restart."""
    from PyFoam.Basics.DataStructures import DictProxy
    from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile

    content = DictProxy()
    content["startFrom"] = "latestTime"
    content["endTime"] = float(end_time)
    writer = ParsedParameterFile(
        str(Path(case_dir) / CHUNK_CONTROL), noHeader=True, dontRead=True, createZipped=False
    )
    writer.content = content
    writer.writeFile()


def _mesh(case_dir: Path, stages: dict[str, float]) -> None:
    for tool in ("blockMesh", "topoSet", "checkMesh"):
        stages[tool] = run_tool(case_dir, [tool], log=f"log.{tool}")
        if tool == "topoSet":
            zones = case_dir / "constant" / "polyMesh" / "pointZones"
            # v1912 silently ignores a missing frozenPointsZone, and the bed then moves.
            if not zones.is_file() or b"bedPoints" not in zones.read_bytes():
                raise SolverError(
                    f"topoSet: pointZone bedPoints missing in {zones}; last lines of "
                    f"log.topoSet:\n{log_tail(case_dir / 'log.topoSet')}"
                )
    log = (case_dir / "log.checkMesh").read_text(errors="replace")
    if "Mesh OK." not in log:
        raise SolverError(
            f"checkMesh: the mesh of {case_dir} fails its checks; last lines of "
            f"log.checkMesh:\n{log_tail(case_dir / 'log.checkMesh')}"
        )


# v1912's timeVaryingMappedFixedValue point patch reads its `value` entry twice (the base
# class and its own constructor); a nonuniform value is a compound token that can be taken only
# once, so every tool reading a written pointDisplacement of a bending plate (pimpleFoam on
# restart, decomposePar, reconstructPar) dies with "compound has already been transferred".
# Without `value` the patch evaluates its table at the time read, which is the same value.
PLATE_BLOCK = re.compile(rb"\n(\s*)plate\s*\{[^}]*\}")
MAPPED_VALUE = re.compile(rb"\n\s*value\s+nonuniform[^;]*;")


def _tool_cwd(case_dir: Path, scene: Scene) -> Path | None:
    """Where processor-case tools (pimpleFoam -parallel, reconstructPar) must run.

    v1912's timeVaryingMappedFixedValue point patch opens `Time::caseConstant()/boundaryData`
    relative to the working directory, not the case: "../constant" for a processor case. Run
    from `<case>/system` (with -case), that is `<case>/constant`. None: the case root.
    """
    return Path(case_dir) / "system" if scene.plate.kind == "flexible" else None


def drop_mapped_plate_values(case_dir: Path) -> int:
    """Remove the plate's nonuniform `value` from every written `pointDisplacement` (root and
    processor*) whose plate patch is timeVaryingMappedFixedValue; returns the files changed."""
    changed = 0
    for root in (Path(case_dir), *_processor_dirs(Path(case_dir))):
        for _, folder in _time_dirs(root):
            path = folder / "pointDisplacement"
            if not path.is_file():
                continue
            data = path.read_bytes()
            block = PLATE_BLOCK.search(data)
            if block is None or b"timeVaryingMappedFixedValue" not in block.group(0):
                continue
            fixed = MAPPED_VALUE.sub(b"", block.group(0))
            if fixed != block.group(0):
                tmp = path.with_name(path.name + ".tmp")
                tmp.write_bytes(data[: block.start()] + fixed + data[block.end() :])
                tmp.replace(path)
                changed += 1
    return changed


def _restart_time(case_dir: Path, params: dict[str, Any]) -> tuple[float, float]:
    """(latest, latest in the case root) [s]: the furthest complete written time, serial or
    decomposed, and the one the case root holds.

    Time folders cut short by an interruption are dropped, and so is a written time whose
    bed samples were not all written (OpenFOAM writes them after the fields, and does not
    sample the time it starts from): a restart from it would leave a hole in the period fit.
    """
    while True:
        root = _latest_complete(case_dir)
        procs = _latest_parallel(case_dir, len(_processor_dirs(case_dir)))
        latest = max(root, procs or 0.0)
        if latest == 0.0 or _sampled(case_dir, latest, params):
            break
        for folder_root in (case_dir, *_processor_dirs(case_dir)):
            for t, folder in _time_dirs(folder_root):
                if abs(t - latest) <= 1e-9 * latest:
                    _remove_tree(folder)
    for t, folder in sample_times(case_dir):  # after the restart time: rewritten by the run
        if t > latest + 0.5 * float(params["deltaT"]):
            _remove_tree(folder)
    return latest, root


def _lay_out(
    case_dir: Path,
    np: int,
    latest: float,
    root: float,
    stages: dict,
    *,
    tool_cwd: Path | None = None,
) -> None:
    """Bring the latest time to where the next chunk reads it: processor* or the root."""
    if np > 1:
        if _latest_parallel(case_dir, np) != latest:
            # fresh, or continuing serial results (or another rank count) in parallel
            stages["decomposePar"] = run_tool(
                case_dir, ["decomposePar", "-force", "-latestTime"], log="log.decomposePar"
            )
    elif root < latest:  # an earlier parallel run got further: continue from it serially
        stages["reconstructPar"] = run_tool(
            case_dir, ["reconstructPar", "-newTimes"], log="log.reconstructPar", cwd=tool_cwd
        )


def _sampled(case_dir: Path, t: float, params: dict[str, Any]) -> bool:
    """Every set of the bed sampling was written, whole, at time t."""
    points = {name: params["nSampleX"] for name in SETS}
    points["bedDepth"] = params["nSampleDepth"]
    for when, folder in sample_times(case_dir):
        if abs(when - t) <= 1e-9 * t:
            for name, n in points.items():
                path = folder / f"{name}_p.xy"
                if not path.is_file():
                    return False
                data = path.read_bytes()
                if not data.endswith(b"\n") or data.count(b"\n") != n:
                    return False
            return True
    return False


def solve(scene: Scene, case_dir: Path, *, np: int = 2, progress: bool = True) -> SolveResult:
    """Run the generated case until the bed pressure is periodic (module docstring).

    `np` = 1 runs serially, otherwise decomposePar and `mpirun -np np pimpleFoam -parallel`
    (the case must be generated with n_subdomains = np). Resumes whatever an earlier,
    interrupted call left; a finished case returns at once.
    """
    case_dir = Path(case_dir)
    record = read_record(case_dir)
    if record["scene"] != json.loads(json.dumps(scene.to_dict())):
        raise OptionError(
            f"{case_dir} was generated from another scene than {scene.name!r} as given now; "
            "generate the case again"
        )
    params = record["parameters"]
    if np > 1 and params["nSubdomains"] != np:
        raise SolverError(
            f"np = {np}, but the case in {case_dir} is decomposed into "
            f"{params['nSubdomains']} subdomains; generate it with n_subdomains = {np}"
        )
    f = scene.forcing.frequency
    period = 1.0 / f
    dt = float(params["deltaT"])
    m = scene.mesh
    stages: dict[str, float] = {}

    with _sigterm_as_interrupt():
        if not mesh_ready(case_dir):
            for stale in _processor_dirs(case_dir):
                _remove_tree(stale)
            _mesh(case_dir, stages)
        latest, root = _restart_time(case_dir, params)
        done = math.floor(latest / period + 1e-6)
        changes = _history(case_dir, f, done, dt)
        converged = bool(changes) and changes[-1] < m.periodic_tolerance
        previous = period_fit(case_dir, f, done, dt) if done >= 1 else None
        if not converged and done < m.max_periods:
            drop_mapped_plate_values(case_dir)
            _lay_out(case_dir, np, latest, root, stages, tool_cwd=_tool_cwd(case_dir, scene))
        bar = tqdm(
            total=round(m.max_periods * period, 12),
            initial=round(latest, 12),
            unit="s",
            unit_scale=False,
            desc=f"pimpleFoam {scene.name}",
            bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} s simulated [{elapsed}<{remaining}]",
            disable=not progress,
        )

        def on_output(chunk: bytes) -> None:
            times = TIME_LINE.findall(chunk)
            if times:
                bar.update(max(0.0, float(times[-1]) - bar.n))

        solver_seconds = 0.0
        try:
            while not converged and done < m.max_periods:
                _write_chunk_control(case_dir, (done + 1) * period)
                drop_mapped_plate_values(case_dir)
                solver_seconds += run_tool(
                    case_dir,
                    ["pimpleFoam"],
                    log="log.pimpleFoam",
                    np=np,
                    append=True,
                    on_output=on_output,
                    cwd=_tool_cwd(case_dir, scene) if np > 1 else None,
                )
                done += 1
                p_s = period_fit(case_dir, f, done, dt)
                if previous is not None:
                    changes.append(cycle_change(p_s, previous))
                    converged = changes[-1] < m.periodic_tolerance
                    bar.set_postfix_str(f"change {changes[-1]:.2g}")
                previous = p_s
        finally:
            bar.close()
        if solver_seconds:
            stages["pimpleFoam"] = solver_seconds
        par = _latest_parallel(case_dir, len(_processor_dirs(case_dir)))
        if par is not None and _latest_complete(case_dir) < par:
            # fields and moved points home: checkMesh -time and bed_displacement read them
            drop_mapped_plate_values(case_dir)
            stages["reconstructPar"] = run_tool(
                case_dir,
                ["reconstructPar", "-newTimes"],
                log="log.reconstructPar",
                cwd=_tool_cwd(case_dir, scene),
            )
        drop_mapped_plate_values(case_dir)  # leave files every OpenFOAM tool can read
    return SolveResult(
        periods=done,
        converged=converged,
        change=changes[-1] if changes else math.nan,
        stage_seconds=stages,
        cells=cell_count(case_dir),
        changes=tuple(changes),
    )


# --- mesh checks ------------------------------------------------------------------------


def _time_name_near(case_dir: Path, target: float, tolerance: float) -> str:
    for t, folder in _time_dirs(case_dir):
        if abs(t - target) <= tolerance:
            return folder.name
    raise SolverError(f"{case_dir}: no written time near t = {target:g} s; has it run?")


def check_mesh_at_extremes(case_dir: Path) -> dict[str, dict[str, Any]]:
    """`checkMesh -time` at T/4 (plate at +A) and 3T/4 (plate at -A).

    Returns {"T/4": {...}, "3T/4": {...}}, each with `time` [s], `ok` (checkMesh printed
    "Mesh OK."), `max_non_orthogonality` [degrees] and `max_skewness` [-].
    """
    case_dir = Path(case_dir)
    params = read_record(case_dir)["parameters"]
    period = 1.0 / params["frequency"]
    out: dict[str, dict[str, Any]] = {}
    for label, q in (("T/4", 0.25), ("3T/4", 0.75)):
        name = _time_name_near(case_dir, q * period, 0.5 * params["deltaT"])
        log = f"log.checkMesh-{label.replace('/', '_')}"
        run_tool(case_dir, ["checkMesh", "-time", name], log=log)
        text = (case_dir / log).read_text(errors="replace")
        non_orth = re.search(r"Mesh non-orthogonality Max:\s*([0-9.eE+-]+)", text)
        skew = re.search(r"Max skewness = ([0-9.eE+-]+)", text)
        out[label] = {
            "time": float(name),
            "ok": "Mesh OK." in text,
            "max_non_orthogonality": float(non_orth.group(1)) if non_orth else math.nan,
            "max_skewness": float(skew.group(1)) if skew else math.nan,
        }
    return out


def read_points(path: Path) -> Array:
    """An ascii OpenFOAM pointField file as an (n, 3) array [m]."""
    text = Path(path).read_text()
    body = text[text.index("FoamFile") :]
    body = body[body.index("}") + 1 :]
    match = re.search(r"^\s*(\d+)\s*\(", body, re.MULTILINE)
    if match is None:
        raise SolverError(f"{path}: not an ascii pointField")
    n = int(match.group(1))
    start = match.end()
    end = body.rindex(")")
    values = np.array(body[start:end].replace("(", " ").replace(")", " ").split(), dtype=float)
    if values.size != 3 * n:
        raise SolverError(f"{path}: {values.size // 3} points read, {n} announced")
    return values.reshape(n, 3)


def bed_displacement(case_dir: Path) -> float:
    """Largest |displacement| [m] of the bed points (y <= 0) over every written time."""
    case_dir = Path(case_dir)
    rest = read_points(case_dir / "constant" / "polyMesh" / "points")
    bed = rest[:, 1] <= 0.0
    largest = 0.0
    found = False
    for _, folder in _time_dirs(case_dir):
        points = folder / "polyMesh" / "points"
        if points.is_file():
            moved = read_points(points)
            largest = max(largest, float(np.max(np.linalg.norm(moved[bed] - rest[bed], axis=1))))
            found = True
    if not found:
        raise SolverError(f"{case_dir}: no moved points in any written time; has it run?")
    return largest

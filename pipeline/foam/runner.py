"""Run a generated case: mesh, pimpleFoam until the flow is periodic.

Stages, each logged in the case as `log.<tool>`: blockMesh, topoSet (pointZone bedPoints),
checkMesh, [decomposePar], pimpleFoam (serial, or `mpirun -np N pimpleFoam -parallel`; one
process for all periods, a resumed run appending to `log.pimpleFoam`), [reconstructPar].

As each period k completes (the bed probes hold its last step) the first harmonic of the
bed-surface pressure over that period is fitted (docs/design.md, "Bed pressure analysis"),
p ~ mean + p_s sin(2 pi f t) + p_c cos(2 pi f t), while the solver goes on; the run stops once
the cycle-to-cycle change

    c_k = max_x |p_s^k - p_s^(k-1)| / max_x |p_s^k|

is below `scene.mesh.periodic_tolerance`, or gives up (converged = False) after
`scene.mesh.max_periods`; at least two periods are run, so that there is a pair to compare.
Stopped once periodic, the solver has gone a few steps past the end of period k: what it
wrote after it is removed, so the case ends at k periods exactly.

A run interrupted by a signal or a killed process resumes from its last complete written time
(fields are written every quarter period) on the next `solve`; the mesh is not rebuilt once it
exists. A case generated from another scene than the one passed is refused (RecordError):
regenerate it. A failing tool raises `SolverError` with the tail of its log. Nothing outside
the case folder is touched.

Running a tool is pipeline.foam.tools, reading the case pipeline.foam.foamcase.
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PyFoam.Basics.DataStructures import DictProxy
from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile
from tqdm import tqdm

from pipeline.errors import RecordError, SolverError
from pipeline.foam import bedmesh, logs
from pipeline.foam.case import check_ranks, decompose_for
from pipeline.foam.foamcase import CHUNK_CONTROL, FoamCase, vector_list, vector_list_text
from pipeline.foam.mappedplate import drop_mapped_plate_values, tool_cwd
from pipeline.foam.sampling import SURFACE
from pipeline.foam.tools import run_tool, sigterm_as_interrupt
from pipeline.harmonic import first_harmonic
from pipeline.scene import FLOW_SECTIONS, Scene, values_sha256

Array = NDArray[np.float64]
MESH_TOOLS = ("blockMesh", "topoSet", "checkMesh")


@dataclass(frozen=True)
class SolveResult:
    """What `solve` did. Times in seconds of wall clock; `change` is c_k of the last period."""

    periods: int  # whole periods simulated in the case (all runs together)
    converged: bool  # c_k < periodic_tolerance reached
    change: float  # last cycle-to-cycle change c_k [-] (NaN before period 2)
    stage_seconds: dict[str, float]  # wall time of each stage run by this call [s]
    cells: int
    changes: tuple[float, ...] = field(default=())  # c_2, c_3, ... [-]


# --- periodicity ------------------------------------------------------------------------


def period_fit(case_dir: Path, frequency: float, k: int, delta_t: float) -> Array | None:
    """p_s(x) [m^2/s^2, kinematic] of the bed-surface pressure over period k = 1, 2, ...;
    None while the probes do not yet hold the period's last step (a running solver's)."""
    period = 1.0 / frequency
    # The sample on the window's start (none for k = 1) only anchors the window: not fitted.
    since = (k - 1) * period - 0.5 * delta_t
    s = FoamCase(case_dir).read_set(SURFACE, since=since)
    if s.time[-1] < k * period - 0.5 * delta_t:
        return None
    keep = s.time <= k * period + 0.5 * delta_t
    return first_harmonic(s.time[keep], s.p[keep], frequency).p_s


def cycle_change(p_s: Array, previous: Array) -> float:
    """max|p_s^k - p_s^(k-1)| / max|p_s^k| [-]."""
    return float(np.max(np.abs(p_s - previous)) / np.max(np.abs(p_s)))


@dataclass
class Periods:
    """The periods run so far, their cycle-to-cycle changes and the last period's p_s."""

    done: int
    tolerance: float
    changes: list[float] = field(default_factory=list)
    last: Array | None = None

    @property
    def converged(self) -> bool:
        return bool(self.changes) and self.changes[-1] < self.tolerance

    def add(self, p_s: Array) -> float | None:
        """Period `done` + 1 ran, with bed-surface p_s; its change c_k (None for the first)."""
        change = None if self.last is None else cycle_change(p_s, self.last)
        if change is not None:
            self.changes.append(change)
        self.last = p_s
        self.done += 1
        return change


def periods_in_case(case_dir: Path, scene: Scene, done: int, delta_t: float) -> Periods:
    """The first `done` periods, fitted from the samples already in the case."""
    periods = Periods(0, scene.mesh.periodic_tolerance)
    for k in range(1, done + 1):
        p_s = period_fit(case_dir, scene.forcing.frequency, k, delta_t)
        if p_s is None:  # restart_time keeps only written times the probes reach
            raise RecordError(f"{case_dir}: the bed probes end before period {k} does")
        periods.add(p_s)
    return periods


# --- restart ----------------------------------------------------------------------------


def latest_parallel(case: FoamCase, ranks: int) -> float | None:
    """Latest time every processor folder holds complete, or None if not decomposed for
    `ranks`; later times are removed, so that latestTime agrees on every rank."""
    procs = case.processors()
    if (
        not procs
        or len(procs) != ranks
        or not all((p.path / "constant" / "polyMesh").is_dir() for p in procs)
    ):
        return None
    latest = min(p.drop_broken_times() for p in procs)
    for p in procs:
        for folder in p.times():
            if folder.time > latest * (1 + 1e-12):
                folder.remove()
    return latest


def restart_time(case: FoamCase, params: dict[str, Any]) -> tuple[float, float]:
    """(latest, latest in the case root) [s]: the furthest complete written time, serial or
    decomposed, and the one the case root holds.

    Time folders cut short by an interruption are dropped, and so is a written time the bed
    probes have no row of (OpenFOAM writes it after the fields, and does not sample the time
    it starts from): a restart from it would leave a hole in the period fit. The probes'
    folders of runs from the restart time on are removed: the run writes them again.
    """
    probed = None
    while True:
        root = case.drop_broken_times()
        latest = max(root, latest_parallel(case, len(case.processors())) or 0.0)
        if latest == 0.0:
            break
        if probed is None:
            probed = case.read_probes()[0] if case.probe_folders() else np.array([])
        if np.any(np.abs(probed - latest) <= 1e-9 * latest):
            break
        for folder_root in (case, *case.processors()):
            for folder in folder_root.times():
                if abs(folder.time - latest) <= 1e-9 * latest:
                    folder.remove()
    for folder in case.probe_folders():
        if folder.time > latest - 0.5 * float(params["deltaT"]):
            folder.remove()
    return latest, root


def lay_out(
    case: FoamCase,
    ranks: int,
    latest: float,
    root: float,
    stages: dict[str, float],
    *,
    cwd: Path | None = None,
) -> None:
    """Bring the latest time to where the next chunk reads it: processor* or the root."""
    if ranks > 1:
        if latest_parallel(case, ranks) != latest:
            # fresh, or continuing serial results (or another rank count) in parallel
            stages["decomposePar"] = run_tool(
                case.path, ["decomposePar", "-force", "-latestTime"], log="log.decomposePar"
            )
    elif root < latest:  # an earlier parallel run got further: continue from it serially
        stages["reconstructPar"] = reconstruct(case, cwd=cwd)


def reconstruct(case: FoamCase, *, cwd: Path | None) -> float:
    """reconstructPar of the times the case root lacks; wall seconds."""
    return run_tool(case.path, ["reconstructPar", "-newTimes"], log="log.reconstructPar", cwd=cwd)


# --- the run ----------------------------------------------------------------------------


def build_mesh(case: FoamCase, stages: dict[str, float]) -> None:
    """blockMesh (a grown bed's points then lifted onto it, `bedmesh`), topoSet, checkMesh;
    SolverError if the bed zone is missing or the mesh fails its checks."""
    for stale in case.processors():  # decomposed from another mesh
        shutil.rmtree(stale.path, ignore_errors=True)
    for tool in MESH_TOOLS:
        stages[tool] = run_tool(case.path, [tool], log=f"log.{tool}")
        if tool == "blockMesh":
            bedmesh.deform(case)  # a grown bed: its points lifted onto it
        # v1912 silently ignores a missing frozenPointsZone, and the bed then moves.
        if tool == "topoSet" and not case.has_bed_points:
            zones = case.path / "constant" / "polyMesh" / "pointZones"
            raise SolverError(
                f"topoSet: pointZone bedPoints missing in {zones}; last lines of "
                f"log.topoSet:\n{case.log_tail('topoSet')}"
            )
    if not logs.mesh_ok(case.log("checkMesh").read_text(errors="replace")):
        raise SolverError(
            f"checkMesh: the mesh of {case.path} fails its checks; last lines of "
            f"log.checkMesh:\n{case.log_tail('checkMesh')}"
        )


def write_chunk_control(case: FoamCase, end_time: float) -> None:
    """The end of the current run, written by PyFoam as `parameters` is (full precision);
    startFrom latestTime makes every run a restart."""
    content = DictProxy()
    content["startFrom"] = "latestTime"
    content["endTime"] = float(end_time)
    writer = ParsedParameterFile(
        str(case.path / CHUNK_CONTROL), noHeader=True, dontRead=True, createZipped=False
    )
    writer.content = content
    writer.writeFile()


def recorded_parameters(scene: Scene, case: FoamCase) -> dict[str, Any]:
    """The recorded parameters of a case generated from `scene`."""
    record = case.record
    if values_sha256(record.get("scene", {}), FLOW_SECTIONS) != scene.flow_sha256:
        raise RecordError(
            f"{case.path} was generated from other values than scene {scene.name!r} has now; "
            "generate the case again (`--replace` keeps a solved one aside)"
        )
    return record["parameters"]


def progress_bar(scene: Scene, latest: float, *, progress: bool) -> tqdm:
    """Simulated seconds of pimpleFoam against the longest run, from `latest` [s]; drawn on
    a terminal only (`period_lines` writes a log's progress)."""
    period = 1.0 / scene.forcing.frequency
    return tqdm(
        total=round(scene.mesh.max_periods * period, 12),
        initial=round(latest, 12),
        unit="s",
        unit_scale=False,
        desc=f"pimpleFoam {scene.name}",
        bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} s simulated [{elapsed}<{remaining}]",
        disable=None if progress else True,  # None: a bar on a terminal only, no \r in logs
    )


def period_line(scene: Scene, periods: Periods, elapsed: float) -> str:
    """One line for a log when a period ends: how far the run is, the wall time since the
    solve began [s], the cycle-to-cycle change c_k against the tolerance (periodic state)."""
    m = scene.mesh
    simulated = periods.done / scene.forcing.frequency
    if not periods.changes:
        state = "change: after the second period"
    else:
        verdict = "periodic" if periods.converged else "not periodic yet"
        state = f"change {periods.changes[-1]:.2e} against {m.periodic_tolerance:.0e}: {verdict}"
    return (
        f"pimpleFoam {scene.name}: period {periods.done} of at most {m.max_periods}, "
        f"{simulated:.4g} s simulated, {elapsed:.1f} s elapsed, {state}"
    )


def period_lines(scene: Scene, *, progress: bool) -> Callable[[Periods], None] | None:
    """A log's progress: `period_line` on stderr after each period when stderr is not a
    terminal (a batch job's log, a pipe), where the bar would go; None on a terminal (the
    bar is drawn there) or without progress. Elapsed time counts from this call."""
    if not progress or sys.stderr.isatty():
        return None
    started = time.perf_counter()

    def say(periods: Periods) -> None:
        line = period_line(scene, periods, time.perf_counter() - started)
        print(line, file=sys.stderr, flush=True)

    return say


def run_periods(
    scene: Scene,
    case: FoamCase,
    periods: Periods,
    ranks: int,
    delta_t: float,
    bar: tqdm,
    say: Callable[[Periods], None] | None = None,
    *,
    each_period: bool = False,
) -> float:
    """pimpleFoam until periodic or max_periods, in one process that is stopped once the
    periods fitted as they complete are periodic; solver wall seconds. `each_period` runs
    one process per period instead, each restarted from the last one's end (heapfoam before
    issue 25; the bench compares the two). `say` hears of each period as it is fitted."""
    period = 1.0 / scene.forcing.frequency
    longest = scene.mesh.max_periods
    solver_time = [0.0]  # the last `Time = t` the solver printed [s]

    def on_output(chunk: bytes) -> None:
        t = logs.last_time(chunk)
        if t is not None:
            solver_time[0] = t
            bar.update(max(0.0, t - bar.n))

    def fit_completed(*, running: bool = True) -> bool:
        """Fit every period the probes hold whole; True once periodic. While the solver
        runs, a period is looked for once it has begun the step after the period's end."""
        while not periods.converged and periods.done < longest:
            k = periods.done + 1
            if running and solver_time[0] < k * period + 0.5 * delta_t:
                break
            p_s = period_fit(case.path, scene.forcing.frequency, k, delta_t)
            if p_s is None:
                break
            change = periods.add(p_s)
            if change is not None:
                bar.set_postfix_str(f"change {change:.2g}")
            if say is not None:
                say(periods)
        return periods.converged

    seconds = 0.0
    while not periods.converged and periods.done < longest:
        write_chunk_control(case, (periods.done + 1 if each_period else longest) * period)
        drop_mapped_plate_values(case.path)
        seconds += run_tool(
            case.path,
            ["pimpleFoam"],
            log="log.pimpleFoam",
            ranks=ranks,
            append=True,
            on_output=on_output,
            stop=fit_completed,
            cwd=tool_cwd(case.path, scene) if ranks > 1 else None,
        )
        fit_completed(running=False)
    end_at(case, periods.done * period, delta_t)
    return seconds


def end_at(case: FoamCase, end: float, delta_t: float) -> None:
    """Remove what a solver stopped past time `end` [s] wrote after it: its later time
    folders (root and processor*) and probe rows."""
    for root in (case, *case.processors()):
        for folder in root.times():
            if folder.time > end + 0.5 * delta_t:
                folder.remove()
    case.cut_probes_after(end, delta_t)


def bring_home(scene: Scene, case: FoamCase, stages: dict[str, float]) -> None:
    """reconstructPar what a parallel run wrote beyond the case root (checkMesh -time and
    bed_displacement read the fields and moved points there), and leave files every
    OpenFOAM tool can read."""
    par = latest_parallel(case, len(case.processors()))
    if par is not None and case.drop_broken_times() < par:
        drop_mapped_plate_values(case.path)
        stages["reconstructPar"] = reconstruct(case, cwd=tool_cwd(case.path, scene))
    drop_mapped_plate_values(case.path)


# --- the initial field ------------------------------------------------------------------

INITIAL_U = Path("0") / "U.initial"  # included by 0/U after its uniform internalField


def cell_centres(case: FoamCase, stages: dict[str, float]) -> Array:
    """The cell centres (n, 3) [m] of the case's mesh, by OpenFOAM's writeCellCentres."""
    stages["writeCellCentres"] = run_tool(
        case.path, ["postProcess", "-func", "writeCellCentres", "-time", "0"], log="log.centres"
    )
    written = [case.path / "0" / name for name in ("C", "Cx", "Cy", "Cz", "V")]
    try:
        return read_vectors(written[0].read_text())
    finally:
        for path in written:
            path.unlink(missing_ok=True)


def read_vectors(text: str) -> Array:
    """The internalField of an ascii volVectorField file, (n, 3): its `nonuniform
    List<vector>`, to the line that closes the list (the boundary fields follow)."""
    listed = text.partition("internalField")[2].partition("List<vector>")[2]
    return vector_list(listed[: listed.index("\n)") + 2], "internalField")


def write_initial_velocity(case: FoamCase, u: Array) -> None:
    """0/U.initial: the internalField the run starts from, (n, 3) [m/s]."""
    listed = vector_list_text(np.asarray(u, float).tolist()).removesuffix("\n")
    text = f"internalField   nonuniform List<vector>\n{listed};\n"
    (case.path / INITIAL_U).write_text(text)


def start_field(
    case: FoamCase, initial: Callable[[Array], Array] | None, stages: dict[str, float]
) -> None:
    """Before the first step: the velocity `initial` gives at the cell centres (the potential
    flow at t = 0), or rest."""
    (case.path / INITIAL_U).unlink(missing_ok=True)
    if initial is not None:
        write_initial_velocity(case, initial(cell_centres(case, stages)))


def solve(
    scene: Scene,
    case_dir: Path,
    *,
    ranks: int = 2,
    progress: bool = True,
    initial: Callable[[Array], Array] | None = None,
    each_period: bool = False,
) -> SolveResult:
    """Run the generated case until the bed pressure is periodic (module docstring).

    `ranks` = 1 runs serially, otherwise decomposePar and `mpirun -np ranks pimpleFoam
    -parallel` (a case generated for another number of subdomains is decomposed again).
    `initial` maps the cell centres (n, 3) [m] to the velocity (n, 3) [m/s] a run from t = 0
    starts with (default: rest). `each_period`: one solver process per period (`run_periods`).
    Resumes whatever an earlier, interrupted call left; a finished case returns at once.
    """
    case = FoamCase(case_dir)
    check_ranks(ranks)
    params = recorded_parameters(scene, case)
    if ranks > 1 and params["nSubdomains"] != ranks:
        decompose_for(case.path, ranks)
    dt = float(params["deltaT"])
    stages: dict[str, float] = {}
    say = period_lines(scene, progress=progress)
    with sigterm_as_interrupt():
        if not case.mesh_ready:
            build_mesh(case, stages)
        latest, root = restart_time(case, params)
        if latest == 0.0:
            start_field(case, initial, stages)
        done = math.floor(latest / (1.0 / scene.forcing.frequency) + 1e-6)
        periods = periods_in_case(case.path, scene, done, dt)
        if not periods.converged and periods.done < scene.mesh.max_periods:
            drop_mapped_plate_values(case.path)
            lay_out(case, ranks, latest, root, stages, cwd=tool_cwd(case.path, scene))
        bar = progress_bar(scene, latest, progress=progress)
        try:
            solver_seconds = run_periods(
                scene, case, periods, ranks, dt, bar, say=say, each_period=each_period
            )
        finally:
            bar.close()
        if solver_seconds:
            stages["pimpleFoam"] = solver_seconds
        bring_home(scene, case, stages)
    # The case's own controls again: `./Allrun` in it runs to its endTime, not to the run's.
    (case.path / CHUNK_CONTROL).unlink(missing_ok=True)
    cells = case.cells
    if cells is None:
        raise SolverError(f"{case.path}: cannot read the cell count from constant/polyMesh/owner")
    return SolveResult(
        periods=periods.done,
        converged=periods.converged,
        change=periods.changes[-1] if periods.changes else math.nan,
        stage_seconds=stages,
        cells=cells,
        changes=tuple(periods.changes),
    )

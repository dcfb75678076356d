"""An OpenFOAM case on disk as one object, in the manner of foamlib's `FoamCase`.

Everything heapfoam reads from a case is read here: its written time folders (and whether
each is complete), its `processor*` folders, the `parameters` file and the `case.json` record
of the generator (pipeline.foam.case), the cell count, the logs, the bed probes (read as
sets) and the moved points. Dictionaries are read with PyFoam's parser; logs with
pipeline.foam.logs.

    case = FoamCase("runs/square-15hz/case")
    case.parameters["deltaT"]          # as the generator wrote it
    [t.time for t in case.times()]     # written times > 0, in order
    case.read_set("bedSurface")        # SampledSet over every probed time

Nothing is cached: the case changes while a run writes it.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from PyFoam.Basics.DataStructures import BoolProxy, DictProxy
from PyFoam.Error import PyFoamException
from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile

from pipeline.errors import HeapfoamError, OptionError, RecordError, SolverError
from pipeline.foam import logs
from pipeline.foam.sampling import (
    PROBE_DIR,
    PROBE_FILE,
    SAMPLE_DIR,
    SampledSet,
    probed_cells,
    sampled_sets,
    set_file,
)

Array = NDArray[np.float64]
PARAMETERS = "parameters"
CASE_JSON = "case.json"
CHUNK_CONTROL = Path("system") / "chunkControl"
POLY_MESH = Path("constant") / "polyMesh"
MESH_FILES = ("points", "faces", "owner", "neighbour", "boundary")
BED_POINTS = "bedPoints"  # the pointZone topoSet makes; frozenPointsZone names it
# Files a written time folder must hold, complete, to be restarted from.
RESTART_FILES = ("U", "p", "phi", "pointDisplacement", "cellDisplacement", "polyMesh/points")
END_MARK = b"// ****"  # OpenFOAM closes every ascii file it writes with this banner
HEADER_BYTES = 65536  # a FoamFile header ends within this many bytes of the file's start


def parse_time(name: str) -> float | None:
    """The time [s] a folder name states, None if the name is not a number."""
    try:
        return float(name)
    except ValueError:
        return None


def is_written_time(name: str) -> bool:
    """A folder name of a time a run wrote (t > 0: the initial `0` belongs to the template)."""
    t = parse_time(name)
    return t is not None and t > 0.0


def time_name(t: float) -> str:
    """The folder name of time t [s] in the tables heapfoam writes: `0`, else repr (round trip)."""
    return "0" if t == 0.0 else repr(t)


class TimeFolder(NamedTuple):
    """A time folder: its time [s] and path."""

    time: float
    path: Path

    def complete(self) -> bool:
        """A written time to restart from: the restart files there, every file closed.

        A process killed while writing leaves a file cut short (U_0, meshPhi, ...); OpenFOAM
        closes every ascii file it writes with the END_MARK banner, so a missing banner shows
        it.
        """
        folder = self.path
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

    def remove(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def time_folders(root: Path, *, positive: bool = True) -> list[TimeFolder]:
    """Folders under `root` named by a time (> 0 with `positive`: `0` is the initial state),
    in time order."""
    found = []
    if Path(root).is_dir():
        for d in Path(root).iterdir():
            t = parse_time(d.name)
            if t is not None and (t > 0.0 or not positive) and d.is_dir():
                found.append(TimeFolder(t, d))
    return sorted(found)


def read_dictionary(path: Path) -> dict[str, Any]:
    """A headerless `name value;` dictionary (such as `parameters`) as PyFoam reads it.

    Short lists stay lists (no PyFoam vectors) and switches their words (`correctPhi no`), so
    values equal what PyFoam was given to write.
    """
    try:
        parsed = ParsedParameterFile(str(path), noHeader=True, noVectorOrTensor=True)
    except PyFoamException as exc:
        raise HeapfoamError(f"{path}: not an OpenFOAM dictionary ({exc})") from exc
    return {k: _plain(v) for k, v in parsed.getValueDict().items()}


def _plain(value: Any) -> Any:
    if isinstance(value, BoolProxy):
        return value.textual
    if isinstance(value, DictProxy | dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def read_header(path: Path) -> dict[str, Any]:
    """The FoamFile header of an OpenFOAM file, read by PyFoam from the file's first bytes only
    (mesh files can be large)."""
    with open(path, "rb") as fh:
        head = fh.read(HEADER_BYTES).decode(errors="replace")
    start = head.find("FoamFile")
    end = head.find("}", start)
    if start < 0 or end < 0:
        raise HeapfoamError(f"{path}: no FoamFile header in its first {HEADER_BYTES} bytes")
    parser = ParsedParameterFile(str(path), noBody=True, dontRead=True)
    parser.parse(head[: end + 1])
    return dict(parser.header)


def header_note(header: dict[str, Any]) -> dict[str, str]:
    """The `key:value` words of a header's note, e.g. nCells of a polyMesh file."""
    words = str(header.get("note", "")).strip('"').split()
    return dict(word.split(":", 1) for word in words if ":" in word)


def read_points(path: Path) -> Array:
    """An OpenFOAM pointField file, ascii or binary (`writeFormat binary`: the count, then the
    raw little-endian doubles between parentheses), or a headerless ascii vector list, as an
    (n, 3) array [m]."""
    data = Path(path).read_bytes()
    if b"FoamFile" in data:
        end = data.index(b"}", data.index(b"FoamFile")) + 1
        binary = re.search(rb"format\s+binary\s*;", data[:end]) is not None
        data = data[end:]
        if binary:
            found = re.search(rb"(\d+)\s*\(", data)
            if found is None:
                raise SolverError(f"{path}: not a binary pointField")
            n = int(found.group(1))
            if len(data) < found.end() + 24 * n:
                raise SolverError(f"{path}: cut short, {n} points announced")
            return np.frombuffer(data, "<f8", count=3 * n, offset=found.end()).reshape(n, 3)
    return vector_list(data.decode(errors="replace"), path)


def vector_list(text: str, where: object) -> Array:
    """The ascii vector list `N ( (x y z) ... )` that `text` holds (comment lines left out),
    as an (N, 3) array; `where` names it in errors."""
    body = "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("//"))
    count, _, rest = body.strip().partition("(")
    if not count.strip().isdigit() or ")" not in rest:
        raise SolverError(f"{where}: not an ascii pointField")
    n = int(count)
    values = np.array(rest[: rest.rindex(")")].replace("(", " ").replace(")", " ").split(), float)
    if values.size != 3 * n:
        raise SolverError(f"{where}: {values.size // 3} points read, {n} announced")
    return values.reshape(n, 3)


def vector_list_text(rows: Any) -> str:
    """The ascii vector list `N ( (x y z) ... )` of `rows` [(x, y, z)], at full precision, as
    `vector_list` reads it."""
    body = "\n".join(f"({x!r} {y!r} {z!r})" for x, y, z in rows)
    return f"{len(rows)}\n(\n{body}\n)\n"


class FoamCase:
    """The OpenFOAM case in folder `path` (a generated heapfoam case, or a processor* folder)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"FoamCase({str(self.path)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FoamCase) and other.path == self.path

    def __hash__(self) -> int:
        return hash(self.path)

    # --- what the generator wrote -------------------------------------------------------

    @property
    def parameters(self) -> dict[str, Any]:
        """The entries of `parameters` as written ({} without the file): numbers, words, lists."""
        path = self.path / PARAMETERS
        return read_dictionary(path) if path.is_file() else {}

    def required_parameters(self) -> dict[str, Any]:
        """`parameters`, which the reading of a run needs: missing, it is damaged data."""
        path = self.path / PARAMETERS
        if not path.is_file():
            raise RecordError(
                f"{path}: missing; the case's mesh layout is written there: run `heapfoam "
                "generate` for its scene again (it writes the file and keeps what the case ran)"
            )
        return read_dictionary(path)

    @property
    def record(self) -> dict[str, Any]:
        """`case.json` (raises OptionError if the folder is not a generated case)."""
        path = self.path / CASE_JSON
        if not path.is_file():
            raise OptionError(f"{self.path}: no {CASE_JSON}; generate the case first")
        try:
            record = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError):
            record = None
        if not isinstance(record, dict) or not isinstance(record.get("parameters"), dict):
            raise RecordError(
                f"{path} is damaged (not the record `generate` writes): the case cannot be "
                "trusted; `heapfoam generate --replace` keeps it aside and writes it anew"
            )
        return record

    # --- the mesh -----------------------------------------------------------------------

    @property
    def cells(self) -> int | None:
        """nCells of the header note of constant/polyMesh/owner, None without one."""
        owner = self.path / POLY_MESH / "owner"
        if not owner.is_file():
            return None
        n = header_note(read_header(owner)).get("nCells", "")
        return int(n) if n.isdigit() else None

    @property
    def mesh_ready(self) -> bool:
        """blockMesh, topoSet (pointZone bedPoints) and checkMesh have all completed."""
        mesh = self.path / POLY_MESH
        log = self.log("checkMesh")
        return (
            all((mesh / n).is_file() for n in MESH_FILES)
            and self.has_bed_points
            and log.is_file()
            and logs.mesh_ok(log.read_text(errors="replace"))
        )

    @property
    def has_bed_points(self) -> bool:
        """topoSet made the pointZone the bed's frozenPointsZone names."""
        zones = self.path / POLY_MESH / "pointZones"
        return zones.is_file() and BED_POINTS.encode() in zones.read_bytes()

    def points(self, folder: TimeFolder | None = None) -> Array:
        """Mesh points [m], (n, 3): at rest (constant/polyMesh), or as moved at `folder`."""
        root = self.path / "constant" if folder is None else folder.path
        return read_points(root / "polyMesh" / "points")

    def moved_points(self) -> list[tuple[TimeFolder, Array]]:
        """The moved points of every written time that holds them."""
        return [
            (folder, self.points(folder))
            for folder in self.times()
            if (folder.path / "polyMesh" / "points").is_file()
        ]

    # --- time folders -------------------------------------------------------------------

    def times(self) -> list[TimeFolder]:
        """Written time folders, t > 0 (`0` is the initial state), in time order."""
        return time_folders(self.path)

    def time_near(self, target: float, tolerance: float) -> TimeFolder:
        """The written time within `tolerance` [s] of `target` [s]."""
        for folder in self.times():
            if abs(folder.time - target) <= tolerance:
                return folder
        raise SolverError(f"{self.path}: no written time near t = {target:g} s; has it run?")

    def drop_broken_times(self) -> float:
        """Remove the time folders cut short after the last complete one; that time [s]
        (0 without one)."""
        for folder in reversed(self.times()):
            if folder.complete():
                return folder.time
            folder.remove()  # cut short by an interruption: restart from the one before
        return 0.0

    def processors(self) -> list[FoamCase]:
        """The processor* folders of a decomposed case, in rank order."""
        procs = (p for p in self.path.glob("processor[0-9]*") if p.is_dir())
        return [FoamCase(p) for p in sorted(procs)]

    # --- logs ---------------------------------------------------------------------------

    def log(self, tool: str) -> Path:
        """`log.<tool>` (a run appends every chunk of one tool to one log)."""
        return self.path / f"log.{tool}"

    def log_tail(self, tool: str, *, lines: int = logs.TAIL_LINES) -> str:
        return logs.log_tail(self.log(tool), lines=lines)

    def clock_time(self, tool: str = "pimpleFoam") -> float:
        """The solver's last ClockTime [s] (whole seconds), NaN without one."""
        return logs.clock_time(self.log(tool))

    # --- the bed sampling ---------------------------------------------------------------

    def probe_folders(self) -> list[TimeFolder]:
        """The bed probes' folders (postProcessing/bedProbes/<start time>), one per run."""
        return time_folders(self.path / PROBE_DIR, positive=False)

    def read_probes(self, *, since: float = -math.inf) -> tuple[Array, Array]:
        """(time [s], kinematic p (time, probe) [m^2/s^2]) of every probed step from `since`
        on, over every run's file: a run restarted from time t supersedes the rows after t
        of the runs before it, and a row cut short by an interruption is left out. A run's
        file missing or cut short before the last run's, or steps missing between the rows,
        is damaged data (RecordError, naming the file)."""
        folders = self.probe_folders()
        times, blocks, files = [], [], []
        for n, (_, folder) in enumerate(folders):
            path = folder / PROBE_FILE
            last = n + 1 == len(folders)
            if not path.is_file():
                if last:
                    continue  # the last run stopped before its first step
                raise RecordError(f"{path}: missing, and later runs follow it; {self._remake}")
            time, values = _probe_rows(path, remake=self._remake)
            if not time.size:
                if last:
                    continue
                raise RecordError(
                    f"{path}: holds no step, and later runs follow it; {self._remake}"
                )
            until = folders[n + 1].time if not last else math.inf
            keep = (time >= since) & (time <= until * (1 + 1e-9))
            times.append(time[keep])
            blocks.append(values[keep])
            files += [path] * int(keep.sum())
        if not times or not sum(t.size for t in times):
            raise HeapfoamError(f"{self.path}: no bed probes under {PROBE_DIR}; has it run?")
        time = np.concatenate(times)
        if time.size > 2:
            steps = np.diff(time)
            gaps = np.flatnonzero(steps > 1.5 * float(np.median(steps)))
            if gaps.size:
                i = int(gaps[0])
                raise RecordError(
                    f"{files[i]}: steps missing after t = {time[i]:.8g} s (the next probed "
                    f"step is t = {time[i + 1]:.8g} s): the file is cut short; {self._remake}"
                )
        return time, np.concatenate(blocks)

    def cut_probes_after(self, end: float, delta_t: float) -> None:
        """Remove the bed probes' rows after time `end` [s] (a solver stopped past it): each
        file is cut after its row at `end`, or after its last row before it, which a row cut
        short by the stop never precedes."""
        for _, folder in self.probe_folders():
            path = folder / PROBE_FILE
            if not path.is_file():
                continue
            lines = path.read_text(errors="replace").splitlines(keepends=True)
            kept = 0
            for n, line in enumerate(lines):
                if line.startswith("#") or not line.strip():
                    kept = n + 1
                    continue
                if not line.endswith("\n") or float(line.split()[0]) > end + 0.5 * delta_t:
                    break
                kept = n + 1
            if kept < len(lines):
                cut = path.with_name(path.name + ".cut")
                cut.write_text("".join(lines[:kept]))
                cut.replace(path)

    @property
    def _remake(self) -> str:
        """How to make a case's damaged samples again."""
        return (
            f"the case's samples are damaged: remove {self.path} and run `heapfoam generate` "
            "and `heapfoam solve` for its scene again"
        )

    def read_sets(self, *, since: float = -math.inf) -> dict[str, SampledSet]:
        """Every bed set (pipeline.foam.sampling) at every sampled time from `since` [s] on:
        from the probes, or as sampled in a case sampled by `sets`."""
        if not (self.path / PROBE_DIR).is_dir() and (self.path / SAMPLE_DIR).is_dir():
            return {name: self._read_sampled_set(name, since) for name in self._sampled_names()}
        time, values = self.read_probes(since=since)
        params = self.required_parameters()  # parsed once: a PyFoam read
        expected = len(probed_cells(params))
        if values.shape[1] != expected:
            raise HeapfoamError(
                f"{self.path}: {values.shape[1]} bed probes, its parameters place {expected}"
            )
        return sampled_sets(params, time, values)

    def read_set(self, name: str, *, since: float = -math.inf) -> SampledSet:
        """One bed set at every sampled time (from `since` [s] on)."""
        sets = self.read_sets(since=since)
        if name not in sets:
            raise HeapfoamError(f"{self.path}: no bed set {name!r}; it has {', '.join(sets)}")
        return sets[name]

    def _sampled_names(self) -> list[str]:
        suffix = set_file("")
        return sorted(
            {f.name[: -len(suffix)] for f in (self.path / SAMPLE_DIR).glob(f"*/*{suffix}")}
        )

    def _read_sampled_set(self, name: str, since: float) -> SampledSet:
        """A set of a case sampled by `sets`; the last time's file missing or cut short (an
        interruption) is left out, an earlier time's is damaged data (RecordError)."""
        found = [
            (t, folder / set_file(name))
            for t, folder in time_folders(self.path / SAMPLE_DIR, positive=False)
            if t >= since
        ]
        read = [(t, path, _set_rows(path)) for t, path in found]
        sizes = [data.shape[0] for _, _, data in read if data is not None]
        if not sizes:
            raise HeapfoamError(f"{self.path}: no set {name!r} sampled after t = {since} s")
        rows = max(set(sizes), key=sizes.count)  # the points of the set, as most times hold
        times, values, coord = [], [], None
        for n, (t, path, data) in enumerate(read):
            if data is None or data.shape[0] != rows:
                if n + 1 == len(read):
                    continue
                how = "missing" if not path.is_file() else f"cut short (not {rows} points)"
                raise RecordError(f"{path}: {how}, and later times follow it; {self._remake}")
            if coord is None:
                coord = data[:, 0]
            times.append(t)
            values.append(data[:, 1])
        return SampledSet(name, coord, np.array(times), np.array(values))


def _set_rows(path: Path) -> Array | None:
    """The (point, value) rows of a sampled set's file; None if it is missing or unreadable
    (cut short in a row)."""
    if not path.is_file():
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty file: "input contained no data"
            data = np.loadtxt(path, ndmin=2)
    except ValueError:
        return None
    return data if data.ndim == 2 and data.shape[0] and data.shape[1] >= 2 else None


def _probe_rows(path: Path, *, remake: str = "") -> tuple[Array, Array]:
    """(time, values) of one `probes` file: its `# Probe i` header lines count the columns;
    a last row cut short (an interrupted write) is dropped; a file otherwise unreadable is
    damaged data (RecordError, `remake` saying how to make it again)."""
    text = path.read_text(errors="replace")
    probes = sum(1 for line in text.splitlines() if line.startswith("# Probe "))
    rows = [line for line in text.splitlines(keepends=True) if not line.startswith("#")]
    if rows and (not rows[-1].endswith("\n") or len(rows[-1].split()) != probes + 1):
        rows.pop()
    if not text.strip():
        return np.empty(0), np.empty((0, 0))  # created, nothing written yet
    try:
        if not probes:
            raise ValueError("no '# Probe' header")
        data = np.array(" ".join(rows).split(), dtype=float).reshape(-1, probes + 1)
    except ValueError:
        raise RecordError(
            f"{path}: not a probes file of {probes} probes (cut short or damaged); {remake}"
        ) from None
    return data[:, 0], data[:, 1:]

"""netCDF archives: CF attributes, provenance, atomic writes.

Every archive goes through `write`, which makes it CF-1.10 clean as it writes (`conform`):
no _FillValue on coordinates, an `axis` on the coordinates of space and time, zlib on the
data variables large enough for it to pay. The checker (`compliance-checker --test cf:1.10`)
passes every archive the pipeline writes (tests/test_compliance.py).
"""

from __future__ import annotations

import contextlib
import datetime as dt
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline import __version__
from pipeline.scene import Scene

if TYPE_CHECKING:  # xarray loads when an archive is read or written: the CLI starts fast
    import xarray as xr


@cache
def openfoam_version() -> str:
    """The installed OpenFOAM's version, or 'none'."""
    if shutil.which("blockMesh") is None:
        return "none"
    try:
        out = subprocess.run(
            ["dpkg-query", "-W", "-f=${Version}", "openfoam"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"v{out.split('.')[0]} (Debian {out})" if out else "unknown"


def cf(units: str, long_name: str) -> dict[str, str]:
    """The attributes every variable and coordinate carries."""
    return {"units": units, "long_name": long_name}


def provenance(scene: Scene, *, wall_time_s: float, title: str) -> dict[str, str | float]:
    """Global attributes every archive carries."""
    return {
        "Conventions": "CF-1.10",
        "title": title,
        "institution": "heapfoam",
        "source": f"heapfoam {__version__}",
        "history": f"{dt.datetime.now(dt.UTC).isoformat(timespec='seconds')} {command_line()}",
        "references": "particle motion in a bed under an oscillated plate (J. Fluid Mech.)",
        "heapfoam_version": __version__,
        "openfoam_version": openfoam_version(),
        "scene_name": scene.name,
        "scene": scene.to_json(),
        "wall_time_s": float(wall_time_s),
    }


def command_line() -> str:
    """The command that is running, as a user would type it again."""
    program = Path(sys.argv[0])
    head = f"python -m {program.parent.name}" if program.name == "__main__.py" else program.name
    return " ".join([head or "python", *map(shlex.quote, sys.argv[1:])])


# The project's x runs along the plate, z across it, y up (depth down): CF's X, Y and Z. The
# heap's t~ is dimensionless: no axis T for it, which CF (and the checker) would read as a
# claim of time units; its seconds are the variable time_s.
AXES = {"X": r"x(_\w+)?", "Y": r"z(_\w+)?", "Z": r"depth|y_\w+", "T": r"time"}
STANDARD_NAMES = {"time": "time", "depth": "depth"}
# CF's time is counted from an epoch; the pipeline's from the plate's start, which the file
# states as this one (archive.read gives the seconds back, not dates)
TIME_UNITS = "s since 1970-01-01 00:00:00"
COMPRESS_FROM = 1024  # values: below this zlib saves less than its own header


def conform(ds: xr.Dataset) -> xr.Dataset:
    """`ds` ready for a CF-1.10 archive: coordinates without _FillValue, with their `axis`
    (and the standard names the checker expects of `time` and `depth`; time counted from
    TIME_UNITS' epoch), no standard name of time on a dimensionless time, zlib on the large
    data variables. `provenance` gives the global attributes; a producer without them gets
    Conventions here."""
    ds = ds.copy()
    ds.attrs.setdefault("Conventions", "CF-1.10")
    for name, coord in ds.coords.items():
        coord.encoding["_FillValue"] = None
        dimensional = coord.attrs.get("units", "1") != "1"
        if not dimensional and coord.attrs.get("standard_name") == "time":
            del coord.attrs["standard_name"]
        axis = next((a for a, pattern in AXES.items() if re.fullmatch(pattern, str(name))), None)
        if axis and name in ds.dims and (dimensional or axis != "T"):
            coord.attrs.setdefault("axis", axis)
            if name in STANDARD_NAMES:
                coord.attrs.setdefault("standard_name", STANDARD_NAMES[name])
            if axis == "T" and coord.attrs["units"] == "s":
                coord.attrs["units"] = TIME_UNITS
    for var in ds.data_vars.values():
        if var.size >= COMPRESS_FROM and var.dtype.kind in "fiub":
            for layout in ("contiguous", "chunksizes"):  # as read from a file: zlib needs chunks
                var.encoding.pop(layout, None)
            var.encoding.update(zlib=True, complevel=4)
    return ds


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A temporary path beside `path` (unique: concurrent writers never share one), renamed
    onto `path` when the block ends: a crash never leaves half a file, and the old one stays."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.stem}-", suffix=f"{path.suffix}.tmp", dir=path.parent
    )
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would hide the file from others
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_if_changed(path: Path, text: str) -> None:
    """`text` written to `path` through `replacing`, unless the file holds it already (its
    bytes and modification time then left alone, so Make and Snakemake see no change)."""
    if path.is_file() and path.read_text() == text:
        return
    with replacing(path) as tmp:
        tmp.write_text(text)


def write(ds: xr.Dataset, path: Path) -> Path:
    """Write the archive, CF-clean (`conform`), atomically (`replacing`)."""
    with replacing(path) as tmp:
        conform(ds).to_netcdf(tmp, engine="netcdf4")
    return Path(path)


def read(path: Path) -> xr.Dataset:
    """Open an archive fully into memory (the file is closed again); times stay seconds."""
    import xarray as xr

    with xr.open_dataset(path, engine="netcdf4", decode_times=False) as ds:
        return ds.load()


def read_sound(path: Path) -> xr.Dataset | None:
    """The archive at `path`, or None if there is none or it cannot be read (truncated,
    empty, not netCDF): a stage then writes it again rather than fail on its own output."""
    if not Path(path).is_file():
        return None
    try:
        return read(path)
    except (OSError, ValueError, RuntimeError, KeyError):
        return None


def write_heap_surface(ds: xr.Dataset, path: Path) -> Path:
    """The heap as ParaView opens it: a time series (XDMF, `path` with the suffix .xdmf, data
    inline, via meshio) of the bed at rest, points (x~, z~, 0) joined by quads, or for a slice
    h~(t~, x~) points (x~, 0, 0) joined by lines; point data h carries h~ at every archived
    t~ (ParaView's Warp By Scalar raises the surface by it). Written atomically."""
    import meshio
    import numpy as np

    plan = "z" in ds["h"].dims
    x = ds["x"].values
    z = ds["z"].values if plan else np.zeros(1)
    h = ds["h"].transpose("t", "x", "z").values if plan else ds["h"].values[:, :, None]
    X, Z = np.meshgrid(x, z, indexing="ij")
    nz = z.size
    if plan:
        i, j = np.meshgrid(np.arange(x.size - 1), np.arange(nz - 1), indexing="ij")
        corner = (i * nz + j).ravel()
        cells = [("quad", np.column_stack([corner, corner + nz, corner + nz + 1, corner + 1]))]
    else:
        cells = [("line", np.column_stack([np.arange(x.size - 1), np.arange(1, x.size)]))]
    points = np.column_stack([X.ravel(), Z.ravel(), np.zeros(X.size)])
    path = Path(path).with_suffix(".xdmf")
    with replacing(path) as tmp, meshio.xdmf.TimeSeriesWriter(tmp, data_format="XML") as writer:
        writer.write_points_cells(points, cells)
        for t, row in zip(ds["t"].values, h, strict=True):
            writer.write_data(float(t), point_data={"h": row.ravel()})
    return path

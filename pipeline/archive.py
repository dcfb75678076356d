"""netCDF archives: CF attributes, provenance, atomic writes.

Every archive goes through `write`, which makes it CF-1.10 clean as it writes (`conform`):
no _FillValue on coordinates, one coordinate claiming each axis of space and time, zlib on
the data variables large enough for it to pay. The checker (`compliance-checker --test cf:1.10`)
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


# The paper whose heap model heapfoam implements, by its title as the paper gives it. The copy
# the project was built from names no authors, journal, year or DOI: none is claimed here.
PAPER_TITLE = (
    "Particle motion in a bed under a rigid plate, submerged and oscillated over its surface, "
    "and bed morphologies induced by flexible plates"
)
REFERENCES = f"{PAPER_TITLE} (the paper whose heap model and equations heapfoam implements)"


def provenance(scene: Scene, *, wall_time_s: float, title: str) -> dict[str, str | float]:
    """Global attributes every archive carries."""
    return {
        "Conventions": "CF-1.10",
        "title": title,
        "institution": "heapfoam",
        "source": f"heapfoam {__version__}",
        "history": f"{dt.datetime.now(dt.UTC).isoformat(timespec='seconds')} {command_line()}",
        "references": REFERENCES,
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


# One coordinate claims each of CF's axes, so that a client asking for an axis (cf_xarray's
# ds.cf["X"]) gets one answer: per axis, the first coordinate matching the first of its
# patterns that matches any. x runs along the plate, z across it, y up (depth down): X, Y and
# Z; the other x- and y-like coordinates (x_gap, x_plate, x_bed, y_bed) keep their values but
# claim no axis. The heap's t~ is dimensionless: its time axis is the seconds, time_s.
AXES = {
    "X": (r"x", r"x_\w+"),
    "Y": (r"z", r"z_\w+"),
    "Z": (r"depth", r"y_\w+"),
    "T": (r"time_s",),
}
# How each axis is claimed. CF's `axis` (CF-1.10, 4) means longitude (X), latitude (Y), the
# vertical (Z) and a time with a date (T); only Z fits a laboratory tank. Given `axis` X and Y
# on a grid, CF (5.6) and its checker ask for true latitudes and longitudes; given `axis` T, a
# reference date (4.4), and an invented epoch made xarray decode dates (microsecond steps, a
# to_netcdf that fails on "s"). So time stays seconds, `units = "s"`, a plain number to every
# reader, and X, Y and T are claimed the Unidata CDM way, which cf_xarray and netCDF-Java read.
CLAIMS = {
    "X": {"_CoordinateAxisType": "GeoX"},
    "Y": {"_CoordinateAxisType": "GeoY"},
    "Z": {"axis": "Z"},
    "T": {"_CoordinateAxisType": "Time"},
}
STANDARD_NAMES = {"depth": "depth"}
COMPRESS_FROM = 1024  # values: below this zlib saves less than its own header


def axis_coordinates(ds: xr.Dataset) -> dict[str, str]:
    """The one coordinate of `ds` (a 1D one) that claims each CF axis it has (`AXES`)."""
    names = [str(n) for n, c in ds.coords.items() if c.ndim == 1]
    claims = {}
    for axis, patterns in AXES.items():
        for pattern in patterns:
            found = [n for n in names if re.fullmatch(pattern, n)]
            if found:
                claims[axis] = found[0]
                break
    return claims


def conform(ds: xr.Dataset) -> xr.Dataset:
    """`ds` ready for a CF-1.10 archive: coordinates without _FillValue, one coordinate per
    axis claiming it (`axis_coordinates`, as `CLAIMS` says) and no other claim, the
    standard name of `depth`, none of time, zlib on the large data variables. `provenance`
    gives the global attributes; a producer without them gets Conventions here."""
    ds = ds.copy()
    ds.attrs.setdefault("Conventions", "CF-1.10")
    claims = {name: axis for axis, name in axis_coordinates(ds).items()}
    for name, coord in ds.coords.items():
        coord.encoding["_FillValue"] = None
        for key in ("axis", "_CoordinateAxisType"):
            coord.attrs.pop(key, None)
        if coord.attrs.get("standard_name") == "time":  # no coordinate here has a date
            del coord.attrs["standard_name"]
        if str(name) in claims:
            coord.attrs.update(CLAIMS[claims[str(name)]])
        if name in STANDARD_NAMES:
            coord.attrs.setdefault("standard_name", STANDARD_NAMES[name])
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


@contextlib.contextmanager
def replacing_together(paths: list[Path]) -> Iterator[Path]:
    """A new temporary folder beside the first of `paths` (files in one folder), in which the
    block writes each of them by its name; when the block ends, each is renamed onto its path,
    the first last (the file that names the others), and the folder removed. A crash leaves
    the old files."""
    paths = [Path(p) for p in paths]
    paths[0].parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=f".{paths[0].stem}-", dir=paths[0].parent))
    try:
        yield folder
        for path in reversed(paths):
            os.replace(folder / path.name, path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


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
    """The heap as ParaView opens it: a time series (XDMF, `path` with the suffix .xdmf, its
    arrays in HDF5 beside it, the same name with .h5; via meshio) of the bed at rest, points
    (x~, z~, 0) joined by quads, or for a slice h~(t~, x~) points (x~, 0, 0) joined by lines;
    point data h carries h~ at every archived t~ (ParaView's Warp By Scalar raises the surface
    by it). Both files written atomically (`replacing_together`)."""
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
    # meshio opens the .h5 in the working directory and names it in the XDMF without a folder
    with replacing_together([path, path.with_suffix(".h5")]) as folder, contextlib.chdir(folder):
        with meshio.xdmf.TimeSeriesWriter(path.name, data_format="HDF") as writer:
            writer.write_points_cells(points, cells)
            # meshio 5.3 writes lines as an XDMF Polyline without NodesPerElement, which XDMF
            # requires of a Polyline: ParaView 5.11's reader aborts without it. Ours have 2.
            for topology in writer.domain.iter("Topology"):
                if topology.get("TopologyType") == "Polyline":
                    topology.set("NodesPerElement", "2")
            for t, row in zip(ds["t"].values, h, strict=True):
                writer.write_data(float(t), point_data={"h": row.ravel()})
    return path

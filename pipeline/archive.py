"""netCDF archives: CF attributes, provenance, atomic writes."""

from __future__ import annotations

import datetime as dt
import os
import shutil
import subprocess
import tempfile
from functools import cache
from pathlib import Path

import xarray as xr

from pipeline import __version__
from pipeline.scene import Scene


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
        "history": f"{dt.datetime.now(dt.UTC).isoformat(timespec='seconds')} created by heapfoam",
        "references": "particle motion in a bed under an oscillated plate (J. Fluid Mech.)",
        "heapfoam_version": __version__,
        "openfoam_version": openfoam_version(),
        "scene_name": scene.name,
        "scene": scene.to_json(),
        "wall_time_s": float(wall_time_s),
    }


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write(ds: xr.Dataset, path: Path) -> Path:
    """Write to a temporary file beside `path`, then rename: a crash never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".nc.tmp", dir=path.parent)
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine="netcdf4")
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would hide the archive from others
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read(path: Path) -> xr.Dataset:
    """Open an archive fully into memory (the file is closed again)."""
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()


def write_heap_surface(ds: xr.Dataset, path: Path) -> Path:
    """The heap as ParaView opens it (via meshio): for h~(t~, x~) one surface (VTK
    unstructured grid, `path`) with points (x~, t~, h~), quads joining neighbouring profiles;
    for a plan view h~(t~, x~, z~) a time series of the bed surface (XDMF, `path` with the
    suffix .xdmf), points (x~, z~, h~) at every archived t~. Point data h carries h~."""
    if "z" in ds["h"].dims:
        return _write_plan_series(ds, Path(path).with_suffix(".xdmf"))
    import meshio
    import numpy as np

    x, t, h = ds["x"].values, ds["t"].values, ds["h"].values
    nt, nx = h.shape
    X, T = np.meshgrid(x, t)
    points = np.column_stack([X.ravel(), T.ravel(), h.ravel()])
    i, j = np.meshgrid(np.arange(nt - 1), np.arange(nx - 1), indexing="ij")
    corner = (i * nx + j).ravel()
    quads = np.column_stack([corner, corner + 1, corner + nx + 1, corner + nx])
    mesh = meshio.Mesh(points, [("quad", quads)], point_data={"h": h.ravel()})
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    meshio.write(tmp, mesh, file_format="vtu")
    os.replace(tmp, path)
    return path


def _write_plan_series(ds: xr.Dataset, path: Path) -> Path:
    """h~(t~, x~, z~) as an XDMF time series of quads on the (x~, z~) grid, data inline."""
    import meshio
    import numpy as np

    x, z = ds["x"].values, ds["z"].values
    h = ds["h"].transpose("t", "x", "z").values
    X, Z = np.meshgrid(x, z, indexing="ij")
    nz = z.size
    i, j = np.meshgrid(np.arange(x.size - 1), np.arange(nz - 1), indexing="ij")
    corner = (i * nz + j).ravel()
    quads = np.column_stack([corner, corner + nz, corner + nz + 1, corner + 1])
    tmp = path.with_name(f".{path.name}.tmp")
    with meshio.xdmf.TimeSeriesWriter(tmp, data_format="XML") as writer:
        flat = np.column_stack([X.ravel(), Z.ravel(), np.zeros(X.size)])
        writer.write_points_cells(flat, [("quad", quads)])
        for t, row in zip(ds["t"].values, h, strict=True):
            writer.write_data(float(t), point_data={"h": row.ravel()})
    os.replace(tmp, path)
    return path

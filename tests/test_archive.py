import os
import stat
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import xarray as xr

from pipeline import archive
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.stages import bed_pressure


@pytest.fixture(scope="module")
def heap_ds() -> xr.Dataset:
    scene = load_scene("square-15hz").replace("heap", cells=48)
    return run_heap(HeapProblem.of(scene, bed_pressure(scene, "theory", RunFolder.of(scene))))


def test_heap_archive_round_trips(tmp_path, heap_ds):
    path = archive.write(heap_ds, tmp_path / "heap.nc")
    xr.testing.assert_identical(archive.read(path), archive.conform(heap_ds))


def test_heap_archive_layout_and_cf_attributes(heap_ds):
    assert heap_ds["h"].dims == ("t", "x")
    for name in list(heap_ds.variables):
        assert "units" in heap_ds[name].attrs, name
        assert "long_name" in heap_ds[name].attrs, name
    a = heap_ds.attrs
    assert a["Conventions"] == "CF-1.10"
    for key in (
        "model",
        "pressure",
        "scheme",
        "cells",
        "tau_s",
        "scene",
        "heapfoam_version",
        "openfoam_version",
        "wall_time_s",
    ):
        assert key in a, key
    assert load_scene("square-15hz").replace("heap", cells=48).to_json() == a["scene"]


def test_failed_write_leaves_the_earlier_archive(tmp_path, heap_ds):
    path = archive.write(heap_ds, tmp_path / "heap.nc")
    before = path.read_bytes()
    broken = heap_ds.assign(bad=("t", np.array([object()] * heap_ds.sizes["t"])))
    with pytest.raises(Exception):  # noqa: B017 - whatever netCDF raises, the old file stays
        archive.write(broken, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["heap.nc"]


def read_series(path):
    """Every step of an XDMF time series, as ParaView reads it: points, cells, (t, h)."""
    import meshio

    with meshio.xdmf.TimeSeriesReader(path) as reader:
        points, cells = reader.read_points_cells()
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    return points, cells, [(t, data["h"]) for t, data, _ in steps]


def test_heap_surface_is_a_time_series(tmp_path, heap_ds):
    path = archive.write_heap_surface(heap_ds, tmp_path / "heap.vtu")
    assert path == tmp_path / "heap.xdmf"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["heap.h5", "heap.xdmf"]
    # the arrays are binary, in the HDF5 file: the XDMF only names them
    formats = {e.get("Format") for e in ET.parse(path).iter("DataItem")}
    assert formats == {"HDF"} and path.stat().st_size < (tmp_path / "heap.h5").stat().st_size
    points, cells, steps = read_series(path)
    nt, nx = heap_ds["h"].shape
    np.testing.assert_array_equal(points[:, 0], heap_ds["x"].values)  # x~ along, not t~
    assert not points[:, 1:].any()
    assert [c.type for c in cells] == ["line"] and cells[0].data.shape == (nx - 1, 2)
    assert len(steps) == nt
    for (t, h), t_k, h_k in zip(steps, heap_ds["t"].values, heap_ds["h"].values, strict=True):
        assert t == t_k
        np.testing.assert_array_equal(h, h_k)


def test_plan_view_surface_is_a_time_series(tmp_path):
    x, z, t = np.linspace(0, 2, 5), np.linspace(0, 1, 3), np.array([0.0, 0.1])
    h = np.arange(t.size * x.size * z.size, dtype=float).reshape(t.size, x.size, z.size)
    ds = xr.Dataset({"h": (("t", "x", "z"), h)}, coords={"t": t, "x": x, "z": z})
    points, cells, steps = read_series(archive.write_heap_surface(ds, tmp_path / "plan.vtu"))
    assert points.shape == (x.size * z.size, 3) and cells[0].type == "quad"
    assert cells[0].data.shape == ((x.size - 1) * (z.size - 1), 4)
    np.testing.assert_array_equal(points[:, 0].reshape(x.size, z.size)[:, 0], x)
    np.testing.assert_array_equal(points[:, 1].reshape(x.size, z.size)[0], z)
    for (t_read, h_read), t_k, h_k in zip(steps, t, h, strict=True):
        assert t_read == t_k
        np.testing.assert_array_equal(h_read, h_k.ravel())


def test_archives_are_readable_as_the_umask_allows(tmp_path, heap_ds):
    old = os.umask(0o022)
    try:
        path = archive.write(heap_ds, tmp_path / "h.nc")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_a_failed_surface_write_leaves_the_earlier_pair(tmp_path, heap_ds):
    """The XDMF and its HDF5 are replaced together or not at all."""
    path = archive.write_heap_surface(heap_ds, tmp_path / "heap.xdmf")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(KeyError):
        archive.write_heap_surface(heap_ds.drop_vars("h"), path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before

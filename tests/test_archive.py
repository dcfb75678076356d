import os
import stat

import numpy as np
import pytest
import xarray as xr

from pipeline import archive
from pipeline.heap.run import bed_pressure, run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene


@pytest.fixture(scope="module")
def heap_ds() -> xr.Dataset:
    scene = load_scene("square-15hz").replace("heap", cells=48)
    return run_heap(scene, bed_pressure(scene, "theory", RunFolder.of(scene)))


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


def test_heap_surface_opens_as_vtk(tmp_path, heap_ds):
    import meshio

    path = archive.write_heap_surface(heap_ds, tmp_path / "heap.vtu")
    mesh = meshio.read(path)
    nt, nx = heap_ds["h"].shape
    assert mesh.points.shape == (nt * nx, 3)
    assert mesh.cells_dict["quad"].shape == ((nt - 1) * (nx - 1), 4)
    np.testing.assert_array_equal(mesh.point_data["h"], heap_ds["h"].values.ravel())
    np.testing.assert_array_equal(mesh.points[:, 2], heap_ds["h"].values.ravel())


def test_archives_are_readable_as_the_umask_allows(tmp_path, heap_ds):
    old = os.umask(0o022)
    try:
        path = archive.write(heap_ds, tmp_path / "h.nc")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644

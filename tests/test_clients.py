"""Every output opens in the program a researcher opens it with, tried with that program and
not with the package's own reader:

- every heap surface (.xdmf, the only XDMF the pipeline writes) in ParaView 5.11, by the reader
  its File > Open picks (`pvbatch --force-offscreen-rendering tests/paraview_surfaces.py`),
  with the archive's points, time steps and values of h;
- the OpenFOAM cases (the slice and the quarter tank as generated and meshed, a flexible
  plate's, both solved on tiny meshes) in VTK's OpenFOAM reader, ParaView's `.foam` reader
  (the `vtk` wheel), at every written time, zero included, with no error or warning;
- every netCDF archive (each tier's pressure, the 3D CFD's from the tiny quarter tank, the
  heaps in 1D and plan view, the paper's forms, the bench studies, the Pareto data, a sweep's
  sweep.nc) in xarray with its default
  decoding, its time in seconds, written back with `to_netcdf` and read again identical;
- the same archives in cf_xarray: one coordinate for each of the axes X, Y, Z and T the
  archive has, and none claimed for the others.

Each of these failed on the outputs of e1271e8 (ParaView aborted on a 1D heap, the reader
stopped at 0/pointDisplacement's macro, xarray decoded dates and could not write them back,
cf_xarray found two or three X axes). pvbatch and the `vtk` wheel are skipped where missing,
except in CI (CI=true), where a missing client fails.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from pipeline import archive
from tests.conftest import ARCHIVE_KINDS, CHEAP_STUDIES, IN_CI, PACKAGED, require_openfoam

HERE = Path(__file__).parent


def require(found: bool, what: str) -> None:
    """Skip without a client on a developer machine; in CI a missing client is a failure."""
    if not found:
        if IN_CI:
            pytest.fail(f"{what} is not installed, and CI must run it (scripts/ci-clients.sh)")
        pytest.skip(f"{what} is not installed")


# --- ParaView ---------------------------------------------------------------------------------

SURFACES = [k for k in ARCHIVE_KINDS if k.startswith("heap ")]


@pytest.fixture(scope="module")
def paraview(written) -> dict[str, dict]:
    """What ParaView's reader gave for each heap's .xdmf, by the heap's kind: one pvbatch
    for all, each file read in a process of its own (tests/paraview_surfaces.py), so an abort
    is reported for its file alone."""
    pvbatch = shutil.which("pvbatch")
    require(pvbatch is not None, "ParaView (pvbatch, Debian's paraview)")
    paths = {kind: written[kind].with_suffix(".xdmf") for kind in SURFACES}
    done = subprocess.run(
        [pvbatch, "--force-offscreen-rendering", str(HERE / "paraview_surfaces.py")]
        + [str(p) for p in paths.values()],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"pvbatch exit {done.returncode}:\n{done.stderr[-3000:]}"
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("surface ")]
    read = {found["path"]: found for found in (json.loads(ln[len("surface ") :]) for ln in lines)}
    return {kind: read[str(path)] | {"stderr": done.stderr} for kind, path in paths.items()}


@pytest.mark.parametrize("kind", SURFACES)
def test_paraview_reads_every_heap_surface(written, paraview, kind):
    got = paraview[kind]
    assert "signal" not in got, f"ParaView's reader ended by signal {got['signal']}:\n" + (
        "\n".join(ln for ln in got["stderr"].splitlines() if "Xdmf" in ln)
    )
    assert got["reader"].startswith("Xdmf3Reader")  # what File > Open uses for .xdmf
    ds = archive.read(written[kind])
    plan = "z" in ds["h"].dims
    nx, nz = ds.sizes["x"], ds.sizes.get("z", 1)
    np.testing.assert_array_equal(got["times"], ds["t"].values)  # t~, as written
    h = ds["h"].transpose("t", "x", "z").values if plan else ds["h"].values[:, :, None]
    for step, want in zip(got["steps"], h, strict=True):
        assert step["points"] == nx * nz
        assert step["cells"] == ((nx - 1) * (nz - 1) if plan else nx - 1)
        assert step["arrays"] == ["h"]
        np.testing.assert_array_equal(step["h"], want.ravel())  # float64, binary: exact
    xyz = np.array(got["steps"][0]["xyz"])
    np.testing.assert_array_equal(xyz[:, 0].reshape(nx, nz)[:, 0], ds["x"].values)
    if plan:
        np.testing.assert_array_equal(xyz[:, 1].reshape(nx, nz)[0], ds["z"].values)


# --- VTK's OpenFOAM reader ----------------------------------------------------------------


TINY = {"steps_per_period": 24, "max_periods": 2, "periodic_tolerance": 1e-8}  # 2 periods


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """square-15hz's slice (6 cells across W) and quarter tank (2) on tiny meshes, each solved
    for two periods in the run folder, and their bed pressures extracted: (scene, folder,
    {"pressure foam": pressure.nc, "pressure foam3d": pressure-foam3d.nc})."""
    require_openfoam()
    from pipeline import stages
    from pipeline.foam.case import generate
    from pipeline.foam.runner import solve
    from pipeline.runfolder import RunFolder
    from pipeline.scene import load_scene

    scene = load_scene("square-15hz").replace("mesh", **TINY)
    folder = RunFolder.of(scene, tmp_path_factory.mktemp("solved"))
    archives = {}
    for tier, cells, dims in (("foam", 6, 2), ("foam3d", 2, 3)):
        case = folder.root / ("case" if dims == 2 else "case3d")
        generate(scene, case, cells_per_half_width=cells, dims=dims)
        solve(scene, case, ranks=1, progress=False)
        archives[f"pressure {tier}"] = stages.extract(scene, folder, tier=tier)
    return scene, folder, archives


@pytest.fixture(scope="module")
def cases(tmp_path_factory, solved) -> dict[str, Path]:
    """The cases ParaView opens by their case.foam: the slice and the quarter tank as
    generated and meshed (blockMesh, topoSet: time 0 only), a flexible plate's slice, and the
    solved slice and quarter tank."""
    from pipeline.foam.case import generate
    from pipeline.foam.foamcase import FoamCase
    from pipeline.foam.runner import build_mesh
    from pipeline.scene import load_scene

    root = tmp_path_factory.mktemp("cases")
    square = load_scene("square-15hz").replace("mesh", **TINY)
    flexible = load_scene("flexible-60hz").replace("plate", model="beam").replace("mesh", **TINY)
    out = {
        "slice": generate(square, root / "slice", cells_per_half_width=6),
        "quarter tank": generate(square, root / "quarter", cells_per_half_width=2, dims=3),
        "flexible slice": generate(flexible, root / "flexible", cells_per_half_width=6),
    }
    for path in out.values():
        build_mesh(FoamCase(path), {})
    return out | {"solved slice": solved[1].case, "solved quarter tank": solved[1].root / "case3d"}


def read_foam_case(case: Path) -> tuple[list[float], list[dict], str]:
    """VTK's OpenFOAM reader on `case`/case.foam with every array on and time 0 kept: its
    time values, the internal mesh's cells and arrays at each, and what it printed."""
    try:
        from vtkmodules.vtkCommonCore import vtkOutputWindow, vtkStringOutputWindow
        from vtkmodules.vtkIOGeometry import vtkOpenFOAMReader
    except ImportError:
        require(False, "VTK (the vtk wheel, in the dev extras)")
    log = vtkStringOutputWindow()
    before = vtkOutputWindow.GetInstance()
    vtkOutputWindow.SetInstance(log)
    try:
        reader = vtkOpenFOAMReader()
        reader.SetFileName(str(case / "case.foam"))
        reader.SkipZeroTimeOff()
        reader.UpdateInformation()
        reader.EnableAllCellArrays()
        reader.EnableAllPointArrays()
        reader.EnableAllPatchArrays()
        values = reader.GetTimeValues()
        times = [values.GetValue(i) for i in range(values.GetNumberOfTuples())]
        steps = []
        for t in times:
            reader.UpdateTimeStep(t)
            mesh = reader.GetOutput().GetBlock(0)  # internalMesh
            cells, points = mesh.GetCellData(), mesh.GetPointData()
            steps.append(
                {
                    "cells": mesh.GetNumberOfCells(),
                    "cell arrays": {
                        cells.GetArrayName(i) for i in range(cells.GetNumberOfArrays())
                    },
                    "point arrays": {
                        points.GetArrayName(i) for i in range(points.GetNumberOfArrays())
                    },
                }
            )
    finally:
        vtkOutputWindow.SetInstance(before)
    return times, steps, log.GetOutput()


@pytest.mark.parametrize(
    "name", ["slice", "quarter tank", "flexible slice", "solved slice", "solved quarter tank"]
)
def test_vtk_openfoam_reader_reads_every_written_time(cases, name):
    from pipeline.foam.foamcase import FoamCase

    case = FoamCase(cases[name])
    times, steps, printed = read_foam_case(case.path)
    assert printed == ""  # no error, no warning
    written = [0.0] + [folder.time for folder in case.times()]
    np.testing.assert_allclose(times, written, rtol=1e-12, atol=0)  # the folder names
    assert len(written) > 1 if name.startswith("solved") else written == [0.0]
    for step in steps:
        assert step["cells"] == case.cells
        assert {"p", "U"} <= step["cell arrays"]
        assert "pointDisplacement" in step["point arrays"]


# --- xarray and cf_xarray -------------------------------------------------------------------


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """sweep.nc of a two-point sweep on (2.1) whose second point fails (its heap would reach
    the plate): a count of each kind and a reason of each kind."""
    from pipeline.sweep import workflow
    from pipeline.sweep.collect import sweep_folder

    tmp = tmp_path_factory.mktemp("sweep")
    spec = tmp / "two.toml"
    spec.write_text(
        'name = "two"\nbase = "square-15hz"\ntiers = ["theory"]\n[set]\n"heap.cells" = 40\n'
        '[axes]\n"heap.t_end" = [0.05, 100.0]\n'
    )
    with pytest.raises(workflow.PointsFailed, match="1 of 2 points failed"):
        workflow.sweep(str(spec), runs=tmp / "runs", cores=2, say=lambda _: None)
    return sweep_folder(tmp / "runs", "two") / "sweep.nc"


NETCDF = [*ARCHIVE_KINDS, "pressure foam3d", "sweep"]


def archive_path(kind: str, request) -> Path:
    """The archive of `kind`: the session's (`written`), the solved quarter tank's pressure
    (`solved`, which needs OpenFOAM), or the sweep's (`swept`)."""
    if kind == "sweep":
        return request.getfixturevalue("swept")
    if kind == "pressure foam3d":
        return request.getfixturevalue("solved")[2][kind]
    return request.getfixturevalue("written")[kind]


# The coordinate each archive kind's axes are, and no other: X along the plate, Y across it,
# Z down into the bed, T the seconds (a heap's t~ is dimensionless)
AXES = {
    **{k: {"X": "x", "T": "time_s"} for k in NETCDF if k.startswith("heap ")},
    "heap potential3d": {"X": "x", "Y": "z", "T": "time_s"},
    "pressure foam": {"X": "x", "Z": "depth", "T": "time_s"},
    "pressure foam3d": {"X": "x", "Y": "z", "Z": "depth", "T": "time_s"},
    "pressure potential": {"X": "x", "Z": "depth"},
    "pressure potential3d": {"X": "x", "Y": "z", "Z": "depth"},
    **{f"packaged {name}": {"X": "x_over_w"} for name in PACKAGED},
    "packaged scaling.nc": {},  # a table over grids, no axes
    **{f"study {name}": {} for name in CHEAP_STUDIES},  # tables over settings, no axes
    "sweep": {},
}


@pytest.mark.parametrize("kind", NETCDF)
def test_xarray_opens_writes_back_and_reopens_every_archive(tmp_path, request, kind):
    with xr.open_dataset(archive_path(kind, request)) as ds:  # default decoding
        opened = ds.load()
    for name in opened.variables:
        assert opened[name].dtype.kind not in "mM", f"{name} decoded as a date or a duration"
    if "time_s" in opened.coords:
        assert opened["time_s"].attrs["units"] == "s"
    opened.to_netcdf(tmp_path / "again.nc")
    with xr.open_dataset(tmp_path / "again.nc") as again:
        xr.testing.assert_identical(again.load(), opened)


def test_the_cfd_pressure_time_is_uniform_to_a_nanosecond(solved):
    """A CFD run's pressure.nc, opened by xarray's default decoding, samples the bed every
    time step, dt = 1/(f steps_per_period). Its times are OpenFOAM's time names at
    timePrecision 10 significant digits, within 5e-12 s of n dt for t < 1 s; decoded as
    datetime64 at microseconds they were up to 5e-7 s off (steps of 1.111 and 1.112 ms).
    (The committed sample's names have 6 digits: 5e-9 s, too coarse for this check.)"""
    scene, _, archives = solved
    with xr.open_dataset(archives["pressure foam"]) as ds:
        t = ds["time_s"].values
    assert t.dtype == np.float64
    dt = 1.0 / (scene.forcing.frequency * scene.mesh.steps_per_period)
    assert t.size == 2 * scene.mesh.steps_per_period  # two periods, every step
    assert np.max(np.abs(np.diff(t) - dt)) <= 1e-9


def test_the_heap_time_is_a_coordinate_of_h_in_seconds(written):
    with xr.open_dataset(written["heap potential3d"]) as ds:
        h = ds["h"].load()
        tau = ds.attrs["tau_s"]
    assert {"time_s", "cycles"} <= set(h.coords)
    np.testing.assert_array_equal(h["time_s"].values, h["t"].values * tau)  # one product
    at = h["time_s"].values[3]
    picked = h.set_xindex("time_s").sel(time_s=at)
    np.testing.assert_array_equal(picked.values, h.isel(t=3).values)


@pytest.mark.parametrize("kind", NETCDF)
def test_cf_xarray_finds_one_coordinate_per_axis(request, kind):
    import cf_xarray  # noqa: F401  (the .cf accessor)

    want = AXES[kind]
    with xr.open_dataset(archive_path(kind, request)) as ds:
        assert ds.cf.axes == {axis: [name] for axis, name in want.items()}
        for axis in "XYZT":
            if axis in want:
                assert ds.cf[axis].name == want[axis]
            else:
                with pytest.raises(KeyError):
                    ds.cf[axis]


def test_the_3d_cfd_pressure_passes_the_cf_checker(solved):
    """The one archive kind tests/test_compliance.py has no committed sample for."""
    from tests.test_compliance import cf_errors

    assert cf_errors(solved[2]["pressure foam3d"]) == []


@pytest.mark.parametrize("kind", NETCDF)
def test_every_archive_names_the_paper(request, kind):
    with xr.open_dataset(archive_path(kind, request)) as ds:
        assert archive.PAPER_TITLE in ds.attrs["references"]


def test_sweep_counts_are_integers_and_reasons_strings(swept):
    """On disk, as ncdump shows them: heap_count int16 with -1 where the failed point left
    none; reason a netCDF string holding the whole reason."""
    import netCDF4

    with netCDF4.Dataset(swept) as nc:
        count = nc["heap_count"]
        assert count.dtype == np.int16 and count.getncattr("_FillValue") == -1
        assert count[:].tolist() == [[1], [None]]  # masked where the point failed
        reason = nc["reason"]
        assert reason.dtype is str and reason.dimensions == ("heap_t_end",)
        assert reason[0] == "" and "would reach the plate" in reason[1]

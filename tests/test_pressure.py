"""pressure.nc: extraction of the committed OpenFOAM sample and of synthetic cases."""

from __future__ import annotations

import json
import math
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from pipeline import archive, stages, theory
from pipeline.bed import projection_ratio
from pipeline.errors import HeapfoamError, OptionError
from pipeline.foam import bedfit
from pipeline.foam.sampling import SETS
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene

SQUARE = load_scene("square-15hz")
SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
W = SQUARE.plate.half_width
L = SQUARE.tank.half_width
D = SQUARE.tank.bed_depth
F = SQUARE.forcing.frequency
RHO = SQUARE.fluid.density
P0 = theory.pressure_amplitude(SQUARE)
# foam_templates/plate-bed/README.md, mesh level 1: the prototype's projection / P0 of this run,
# from its own fit of all 301 points at every step of the last period (harmonic_bedSurface.txt).
PROTOTYPE_PROJECTION = 2.1306


@pytest.fixture(scope="module")
def sample() -> xr.Dataset:
    return bedfit.extract(SQUARE, SAMPLE)


# --- synthetic cases -------------------------------------------------------------------------

Signal = Callable[[np.ndarray, float], np.ndarray]  # (coordinate along the set, t) -> kinematic p


def write_case(
    root: Path, signal: Signal, *, periods: float, steps: int = 24, parameters: bool = True
) -> Path:
    """A case folder holding only what extraction reads: bed sampling and `parameters`.

    Time folders are named with 8 significant digits as OpenFOAM's timePrecision 8 does, and
    the signal is evaluated at the time the name says (so a fit can be exact to round-off).
    """
    x = np.linspace(1e-6, L - 1e-6, 61)
    depth = np.linspace(-1e-6, -D + 1e-6, 21)
    count = round(periods * steps)
    for i in range(1, count + 1):
        name = f"{i / (steps * F):.8g}"
        t = float(name)
        folder = root / "postProcessing" / "bedSampling" / name
        folder.mkdir(parents=True)
        for set_name in SETS:
            coord = depth if set_name == "bedDepth" else x
            y = _set_height(set_name, coord)
            values = (
                signal(coord, t) if set_name != "bedDepth" else signal(np.full_like(y, x[0]), t)
            )
            values = values * _decay(y)
            np.savetxt(folder / f"{set_name}_p.xy", np.column_stack([coord, values]), fmt="%.17g")
    if parameters:
        shutil.copy(SAMPLE / "parameters", root / "parameters")
    return root


def _set_height(name: str, coord: np.ndarray) -> np.ndarray:
    heights = {"bedSurface": -1e-6, "bedLine1": -D / 8, "bedLine2": -D / 4}
    heights |= {"bedLine3": -D / 2, "bedLine4": -3 * D / 4}
    return coord if name == "bedDepth" else np.full_like(coord, heights[name])


def _decay(y: np.ndarray | float) -> np.ndarray:
    return np.exp(0.5 * np.pi * np.asarray(y) / W)


def surface_shape(x: np.ndarray) -> np.ndarray:
    """The x-shape of the synthetic signals on the surface line, 1e-6 m into the bed."""
    return np.cos(0.5 * np.pi * x / W) * _decay(-1e-6)


def first_harmonic_signal(mean: float, s: float, c: float) -> Signal:
    """mean + s sin + c cos, each times a shape in x (kinematic p)."""
    w = 2 * np.pi * F

    def signal(x: np.ndarray, t: float) -> np.ndarray:
        shape = np.cos(0.5 * np.pi * x / W)
        return (mean + s * np.sin(w * t) + c * np.cos(w * t)) * shape

    return signal


# --- layout, CF attributes, round trip -------------------------------------------------------


def test_layout_follows_design_section_8(sample):
    dims = {
        "p_bed": ("time_s", "x"),
        "p_s": ("x",),
        "p_c": ("x",),
        "p_mean": ("x",),
        "residual": ("x",),
        "p_theory": ("x",),
        "p_s_depth": ("depth",),
        "p_theory_depth": ("depth",),
        "p_extension_depth": ("depth",),
        "p_s_bed": ("y_bed", "x_bed"),
    }
    assert {name: sample[name].dims for name in sample.data_vars} == dims
    assert sample.sizes == {"time_s": 30, "x": 61, "depth": 41, "y_bed": 5, "x_bed": 61}
    np.testing.assert_allclose(sample["y_bed"], [-0.75 * D, -0.5 * D, -0.25 * D, -D / 8, -1e-6])
    # p_bed is rho times the raw file, read here without the package's reader.
    raw = np.loadtxt(SAMPLE / "postProcessing" / "bedSampling" / "0.2" / "bedSurface_p.xy")
    np.testing.assert_array_equal(sample["x"], raw[:, 0])
    np.testing.assert_array_equal(sample["p_bed"].sel(time_s=0.2), RHO * raw[:, 1])
    # The surface row of the bed field is p_s itself.
    np.testing.assert_array_equal(sample["p_s_bed"].isel(y_bed=-1), sample["p_s"])


def test_every_variable_and_coordinate_has_units_and_long_name(sample):
    for name in sample.variables:
        assert sample[name].attrs.get("units"), name
        assert sample[name].attrs.get("long_name"), name
    assert all(sample[n].attrs["units"] == "Pa" for n in sample.data_vars)
    assert {sample[n].attrs["units"] for n in sample.coords} == {"s", "m"}


def test_global_attributes(sample):
    a = sample.attrs
    assert a["Conventions"] == "CF-1.10"
    assert json.loads(a["scene"]) == SQUARE.to_dict()
    for key in ("heapfoam_version", "openfoam_version", "wall_time_s", "history"):
        assert key in a, key
    assert a["p0_pa"] == pytest.approx(P0, rel=1e-15)
    # The case's own records: nCells of the owner header, ClockTime of the solver log.
    assert a["cells"] == 2440
    assert a["cfd_wall_s"] == 8.0 == a["wall_time_s"]
    for key in ("projection_ratio", "phase_lag_rad", "harmonic_residual", "periodic_change"):
        assert math.isfinite(a[key]), key
    given = bedfit.extract(SQUARE, SAMPLE, cfd_wall_s=12.5, cells=99)
    assert (given.attrs["cells"], given.attrs["cfd_wall_s"]) == (99, 12.5)


def test_round_trip(tmp_path, sample):
    path = archive.write(sample, tmp_path / "pressure.nc")
    xr.testing.assert_identical(archive.read(path), archive.conform(sample))  # CF attributes added


def test_the_extract_stage_writes_the_archive(tmp_path, sample):
    folder = RunFolder.of(SQUARE, tmp_path / "runs")
    shutil.copytree(SAMPLE, folder.case)
    back = archive.read(stages.extract(SQUARE, folder, tier="foam"))
    assert back.attrs["tier"] == "foam"
    xr.testing.assert_allclose(back, sample)
    assert back.attrs["projection_ratio"] == sample.attrs["projection_ratio"]


def test_failed_write_leaves_the_earlier_archive(tmp_path, sample):
    path = archive.write(sample, tmp_path / "pressure.nc")
    before = path.read_bytes()
    broken = sample.assign(bad=("x", np.array([object()] * sample.sizes["x"])))
    with pytest.raises(Exception):  # noqa: B017 - whatever netCDF raises, the old file stays
        archive.write(broken, path)
    # A case that cannot be extracted fails before anything is written.
    folder = RunFolder(tmp_path.parent, tmp_path.name)
    folder.case.mkdir()
    with pytest.raises(HeapfoamError, match="no bed probes"):
        stages.extract(SQUARE, folder, tier="foam")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case", "case.lock", "pressure.nc"]


# --- the harmonic fit ------------------------------------------------------------------------


def test_harmonic_fit_recovers_a_synthetic_signal_to_round_off(tmp_path):
    """mean + p_s sin + p_c cos over 2.5 periods at 24 steps, times from 8-digit names."""
    mean, s, c = 0.3, -0.7, 0.2
    case = write_case(tmp_path, first_harmonic_signal(mean, s, c), periods=2.5)
    ds = bedfit.extract(SQUARE, case)
    shape = surface_shape(ds["x"].values)
    scale = RHO * np.max(np.abs(shape))
    for name, value in (("p_mean", mean), ("p_s", s), ("p_c", c)):
        np.testing.assert_allclose(ds[name], RHO * value * shape, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(ds["residual"], 0.0, atol=1e-12 * scale)
    assert ds.attrs["harmonic_residual"] < 1e-12
    assert ds.attrs["periodic"] == "yes"
    assert ds.attrs["periodic_change"] < 1e-12
    # Exactly one whole period (24 samples) was fitted, ending at the last sample.
    assert ds.attrs["fit_t1_s"] == pytest.approx(2.5 / F, rel=1e-7)
    assert ds.attrs["fit_t1_s"] - ds.attrs["fit_t0_s"] == pytest.approx(1 / F, rel=1e-12)


def test_residual_is_the_rms_of_a_second_harmonic(tmp_path):
    w = 2 * np.pi * F
    a2 = 0.05

    def signal(x: np.ndarray, t: float) -> np.ndarray:
        return (np.sin(w * t) + a2 * np.sin(2 * w * t)) * np.cos(0.5 * np.pi * x / W)

    ds = bedfit.extract(SQUARE, write_case(tmp_path, signal, periods=2))
    shape = surface_shape(ds["x"].values)
    # 8-digit time names make the samples uneven by ~1e-9 s: the fit is exact to ~1e-7.
    np.testing.assert_allclose(ds["p_s"], RHO * shape, atol=1e-6 * RHO)
    np.testing.assert_allclose(ds["residual"], RHO * a2 / math.sqrt(2) * np.abs(shape), atol=1e-6)
    assert ds.attrs["harmonic_residual"] == pytest.approx(a2, rel=1e-6)


def test_phase_lag_is_positive_when_the_pressure_peaks_late(tmp_path):
    lag = 0.3
    w = 2 * np.pi * F

    def signal(x: np.ndarray, t: float) -> np.ndarray:
        return np.sin(w * t - lag) * np.cos(0.5 * np.pi * x / W)

    ds = bedfit.extract(SQUARE, write_case(tmp_path, signal, periods=2))
    assert ds.attrs["phase_lag_rad"] == pytest.approx(lag, abs=1e-7)
    assert ds.attrs["phase_lag_centre_rad"] == pytest.approx(lag, abs=1e-7)


def test_periodicity_is_measured_period_to_period(tmp_path):
    """An amplitude growing 1 % per period is 'not periodic' at the default tolerance 1e-3."""
    w = 2 * np.pi * F

    def signal(x: np.ndarray, t: float) -> np.ndarray:
        return (1.0 + 0.01 * F * t) * np.sin(w * t) * np.cos(0.5 * np.pi * x / W)

    ds = bedfit.extract(SQUARE, write_case(tmp_path / "grow", signal, periods=3))
    assert ds.attrs["periodic"] == "no"
    assert ds.attrs["periodic_change"] == pytest.approx(0.01 / 1.025, rel=0.05)
    one = bedfit.extract(SQUARE, write_case(tmp_path / "one", signal, periods=1))
    assert one.attrs["periodic"] == "unknown"
    assert math.isnan(one.attrs["periodic_change"])


def test_too_short_a_run_is_refused(tmp_path):
    case = write_case(tmp_path, first_harmonic_signal(0, 1, 0), periods=0.75)
    with pytest.raises(HeapfoamError, match=r"span 0\.75 periods .* run the case longer"):
        bedfit.extract(SQUARE, case)
    with pytest.raises(OptionError, match="periods = 0: need 1 or more"):
        bedfit.extract(SQUARE, SAMPLE, periods=0)


def test_a_case_of_another_scene_is_refused(tmp_path):
    case = tmp_path / "case"
    shutil.copytree(SAMPLE, case)
    text = (case / "parameters").read_text()
    (case / "parameters").write_text(re.sub(r"(?m)^bedDepth\s+0\.05;", "bedDepth 0.08;", text))
    with pytest.raises(HeapfoamError, match=r"bedDepth = 0\.08, but scene 'square-15hz' needs"):
        bedfit.extract(SQUARE, case)


def test_without_parameters_the_bed_lines_sit_where_the_template_puts_them(tmp_path, sample):
    case = write_case(tmp_path, first_harmonic_signal(0, 1, 0), periods=1, parameters=False)
    ds = bedfit.extract(SQUARE, case)
    np.testing.assert_allclose(ds["y_bed"], sample["y_bed"], rtol=1e-12)
    assert ds.attrs["cells"] == -1
    assert math.isnan(ds.attrs["cfd_wall_s"])


# --- the projection --------------------------------------------------------------------------


def test_projection_of_exact_2_1_is_one(sample):
    nodes = np.linspace(0.0, L, 161)  # 0 and W are nodes: the trapezoidal rule is exact here
    assert projection_ratio(nodes, P0 * np.cos(0.5 * np.pi * nodes / W), W, P0) == (
        pytest.approx(1.0, abs=1e-14)
    )
    # On the sampled points (offset 1e-6 m, W interpolated) and from the archive's p_theory.
    x = sample["x"].values
    assert projection_ratio(x, sample["p_theory"].values, W, P0) == pytest.approx(1.0, abs=1e-8)
    np.testing.assert_allclose(sample["p_theory"], P0 * np.cos(0.5 * np.pi * x / W), rtol=1e-14)


def test_projection_ratio_is_linear_and_ignores_the_profile_beyond_w():
    x = np.linspace(0.0, 2 * W, 81)
    p = np.where(x <= W, 1.0, 1e6)
    # (2/W) int_0^W cos(pi x/2W) dx = 4/pi, to the trapezoidal error of 40 intervals.
    assert projection_ratio(x, 3 * p, W, 1.0) == pytest.approx(12 / np.pi, rel=2e-4)


def test_projection_ratio_refuses_bad_input():
    x = np.linspace(0, 2 * W, 11)
    with pytest.raises(OptionError, match="1-D of one length"):
        projection_ratio(x, x[:-1], W, P0)
    with pytest.raises(OptionError, match="strictly ascending"):
        projection_ratio(x[::-1], x, W, P0)
    with pytest.raises(OptionError, match=r"the projection needs \[0, W"):
        projection_ratio(x[x < 0.5 * W], x[x < 0.5 * W], W, P0)
    with pytest.raises(OptionError, match="need a finite W > 0 and a finite P0 != 0"):
        projection_ratio(x, x, W, 0.0)


def test_committed_sample_gives_the_prototypes_projection(sample):
    """Two independent computations of projection / P0 for one run.

    The prototype fitted all 301 points at all 60 steps of the last period and integrated
    from its first point (1e-6 m); the sample keeps every 5th point at every 4th step. Their
    difference must lie within what the data say the number is worth: its change from one
    period to the next (the run is not yet periodic at the 1e-3 level, README).
    """
    proto = np.loadtxt(SAMPLE / "harmonic_bedSurface.txt")
    x, p_s = proto[:, 0], proto[:, 2]
    from_first_point = projection_ratio(x, p_s, W, P0) - 2 / W * x[0] * p_s[0] / P0
    assert from_first_point == pytest.approx(PROTOTYPE_PROJECTION, abs=5e-5)

    ours = sample.attrs["projection_ratio"]
    t = sample["time_s"].values
    earlier = bedfit.fit(t, sample["p_bed"].values, F, bedfit.fit_window(t, F, back=1))
    scatter = abs(ours - projection_ratio(sample["x"].values, earlier.p_s, W, P0))
    assert 1e-4 < scatter < 0.01  # a measured spread, not a degenerate one
    assert abs(ours - PROTOTYPE_PROJECTION) < scatter
    # Pointwise: thinning the steps can move a coefficient by at most sqrt(2) times the rms of
    # what the first harmonic leaves (Cauchy-Schwarz on the sampled residual).
    theirs = np.interp(sample["x"].values, x, p_s)
    assert np.all(np.abs(sample["p_s"].values - theirs) <= math.sqrt(2) * sample["residual"])


def test_decay_into_the_bed(sample):
    """(2.1)'s decay is printed for an unbounded bed; the CFD bed is D = 1.33 W deep on a
    floor, and its column is the harmonic extension of its surface (Darcy flow)."""
    depth = sample["depth"].values
    x0 = sample.attrs["x_column_m"]
    expected = P0 * np.exp(-0.5 * np.pi * depth / W) * np.cos(0.5 * np.pi * x0 / W)
    np.testing.assert_allclose(sample["p_theory_depth"], expected, rtol=1e-13)
    top = sample["p_s_depth"].values[0]
    assert top == pytest.approx(sample["p_s"].values[0], rel=1e-12)  # the same point
    misfit = np.max(np.abs(sample["p_extension_depth"] - sample["p_s_depth"])) / top
    assert misfit < 5e-3  # measured 3.1e-3
    # The floor holds the pressure up: at the floor the CFD keeps ~63 % of the surface value,
    # (2.1) only e^{-pi D/2W} = 12 %.
    assert sample["p_s_depth"].values[-1] / top > 0.6
    assert sample["p_theory_depth"].values[-1] / P0 < 0.13

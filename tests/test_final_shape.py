"""The heap past the repose slope to its final shape (docs/design.md, "The final shape"): the
failed layer's floor against the failure criterion of (2.1), exner on the failed layer keeping
the bed's volume and resting where the bed holds, and square-15hz on the potential tier
stopping at a steady shape below the plate, against the regime that fills the gap."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from pipeline import stages, theory
from pipeline.bed import BedPressure, ModalField
from pipeline.heap.grid import Grid
from pipeline.heap.model import BISECTIONS, Exner, FailedFloor
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import REACHED, run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene

SQUARE = load_scene("square-15hz")
W = SQUARE.plate.half_width
TOP = (SQUARE.gap.height - SQUARE.forcing.amplitude) / W
DEPTH = SQUARE.tank.bed_depth / W
# the bisection's bracket [-D, top] halved BISECTIONS times: the floor's error bound [W]
FLOOR_ERROR = (DEPTH + TOP) / 2**BISECTIONS


def _floor(gamma: float = theory.failure(SQUARE).weight_ratio) -> FailedFloor:
    return FailedFloor(ModalField.theory(), gamma, depth=DEPTH, top=TOP)


def test_the_failed_floor_under_eq_2_1_is_the_failure_criterion():
    """Under (2.1) the uplift e^{pi y/2} cos(pi x/2) equals Gamma at y = (2/pi) ln(Gamma/cos):
    at the centre the depth of `theory.failure`, at the surface its half-extent, and a column
    that holds up to the plate has no failed layer."""
    fail = theory.failure(SQUARE)
    x = np.linspace(0.0, 1.0, 401)[:-1]
    exact = np.clip(2 / np.pi * np.log(fail.weight_ratio / np.cos(np.pi * x / 2)), -DEPTH, TOP)
    floor = _floor()((x,), x.shape)
    assert np.max(np.abs(floor - exact)) <= FLOOR_ERROR
    assert -floor[0] * W == pytest.approx(fail.depth, abs=FLOOR_ERROR * W)
    surface = np.interp(0.0, floor, x)  # the floor rises through y~ = 0 at the extent
    assert surface * W == pytest.approx(fail.half_extent, rel=1e-3)  # the x grid's 1/400
    # no column fails up to the plate where Gamma > e^{pi top/2} (the uplift at the plate)
    assert np.all(_floor(1.01 * math.exp(np.pi * TOP / 2))((x,), x.shape) == TOP)


def test_exner_on_the_failed_layer_moves_only_the_failed_bed():
    """The flux is zero where the surface is at or below the floor (the bed there holds, and
    what avalanched onto it rests), and is exner's between the floor and the surface."""
    floor = _floor()
    model = Exner(ModalField.theory(), failed=floor)
    x = np.linspace(0.01, 1.99, 199)
    y_f = floor((x,), x.shape)
    h = 0.05 * np.cos(np.pi * x / 2)
    flux = model.flux(0, (x,), h)
    assert np.all(flux[h <= y_f] == 0.0) and np.any(h <= y_f)
    layer = ModalField.theory()(x, h, dy=-1, dx=1) - ModalField.theory()(x, y_f, dy=-1, dx=1)
    inside = h > y_f
    assert np.allclose(flux[inside], 2 / np.pi * layer[inside], rtol=1e-14, atol=0)
    assert np.all(model.speed(0, (x,), h)[~inside] == 0.0)


@pytest.fixture(scope="module")
def potential_bed(potential_run) -> BedPressure:
    return stages.bed_pressure(SQUARE, "potential", RunFolder.of(SQUARE, potential_run))


def _past_repose(bed: BedPressure, **heap) -> xr.Dataset:
    scene = SQUARE.replace("heap", regime="past-repose", **heap)
    return run_heap(HeapProblem.of(scene, bed, field="extension"))


def test_square_15hz_past_the_onset_stops_at_a_steady_shape(potential_bed):
    """The issue's figure 7a on the potential tier (1D): past the onset the heap settles (stop
    `steady`, not the plate) below 0.9 of the gap, at 1.3-2.5 times the onset's centre height
    (the experiment: about 1/0.6 = 1.7), between 60 and 600 s (the experiment: about two
    minutes); the bed volume is kept past the onset to round-off."""
    ds = _past_repose(potential_bed)
    a = ds.attrs
    assert (a["stop"], a["past_onset"]) == ("steady", "failed-layer")
    assert a["h_centre_final"] < 0.9 * TOP
    assert 1.3 <= a["final_onset_ratio"] <= 2.5
    assert 60.0 <= a["t_final_s"] <= 600.0 and a["t_final"] > a["t_onset"]
    after = ds["bed_volume"].values[ds["t"].values >= a["t_onset"]]
    assert np.ptp(after) <= 1e-12 * np.max(np.abs(after))
    assert a["growth_limit"].startswith("the failed layer")
    assert 0 < a["volume_at_rest"] < after[0] + np.sum(np.maximum(ds["h"].values[-1], 0))


def test_the_first_regimes_balance_past_the_onset_fills_the_gap(potential_bed):
    """`as-before`: the source of (2.10) lifts the surface for as long as it runs, so the heap
    grows to the plate; the stop says so, and the bed's volume grows."""
    ds = _past_repose(potential_bed, past_onset="as-before", cells=50)
    a = ds.attrs
    assert a["stop"] == "plate" and a["growth_limit"].startswith("none")
    assert float(np.max(ds["h"].values[-1])) == pytest.approx(TOP, rel=1e-9)
    volume = ds["bed_volume"].values
    assert volume[-1] > 2 * volume[np.searchsorted(ds["t"].values, a["t_onset"])]


def test_the_steady_tolerance_is_a_tenth_of_a_cells_rise_at_repose():
    from pipeline.heap.problem import steady_tolerance

    grid = Grid.cells(4.0, 200)
    slope = math.tan(math.radians(SQUARE.bed.repose_angle))
    assert steady_tolerance(SQUARE, grid) == pytest.approx(0.1 * slope * 0.02, rel=1e-15)
    given = SQUARE.replace("heap", steady_tolerance=3e-5)
    assert steady_tolerance(given, grid) == 3e-5


def test_theory_bed_pressure_runs_past_the_onset_in_process(tmp_path):
    """(2.1) itself: the same failed layer, a steady stop; the final shape is recorded when
    the centre height came within REACHED of its final value for good, before the rule fired."""
    scene = SQUARE.replace("heap", regime="past-repose", cells=100)
    bed = stages.bed_pressure(scene, "theory", RunFolder.of(scene, tmp_path))
    ds = run_heap(HeapProblem.of(scene, bed))
    a = ds.attrs
    assert a["stop"] == "steady" and a["t_onset"] < a["t_final"] < a["t_stop"]
    centre, t = ds["h"].values[:, 0], ds["t"].values
    settled = np.searchsorted(t, a["t_final"])  # the first archived time at or after it
    assert np.all(np.abs(centre[settled:] / centre[-1] - 1) <= REACHED)
    assert abs(centre[settled - 1] / centre[-1] - 1) > REACHED
    at = np.interp(a["t_final"], t, centre)  # linear between the archived times
    assert abs(at / centre[-1] - 1) == pytest.approx(REACHED, abs=1e-12)


def test_the_final_height_converges_in_the_grid(potential_bed):
    """On 25, 50 and 100 cells the final centre height converges (observed order above 1,
    the first-order Lie splitting of fluid and avalanche step), and the Richardson estimate
    of the finest grid's error is below 1 % of the height: the final shape is a property of
    the scene, not of the grid."""
    from pipeline.studies.final_shape import observed_order

    finals = [_past_repose(potential_bed, cells=n).attrs["h_centre_final"] for n in (25, 50, 100)]
    order, error = observed_order(np.array(finals))
    assert order > 1.0
    assert error < 0.01 * finals[-1]


def test_the_plan_view_past_the_onset_settles_below_the_plate():
    """potential3d (8 cells across W), plan view on 20 x 20 cells: the same failed layer stops
    the heap at a steady shape below 0.9 of the gap within 60-600 s, higher than at the onset,
    the volume kept to round-off. (Its final/onset ratio depends on the grids: 1.20 here, 1.33
    on 40 x 40 over 16 cells across W; docs/results/heap.md.)"""
    from pipeline.tiers import potential3d

    bed = potential3d.bed_pressure(SQUARE, cells_per_half_width=8)
    ds = _past_repose(bed, plan_cells=20)
    a = ds.attrs
    assert (a["stop"], a["past_onset"]) == ("steady", "failed-layer")
    assert a["h_centre_onset"] < a["h_centre_final"] < 0.9 * TOP
    assert 60.0 <= a["t_final_s"] <= 600.0
    after = ds["bed_volume"].values[ds["t"].values >= a["t_onset"]]
    assert np.ptp(after) <= 1e-12 * np.max(np.abs(after))

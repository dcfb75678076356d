"""The heap's feedback on its bed pressure (issue 13): the potential tiers on a grown bed (the
slice and the plan view), the harmonic field fitted on the grown surface, and the coupled heap
runs."""

import math

import numpy as np
import pytest

from pipeline import archive, stages, tiers
from pipeline.bed import ModalField, PlanField
from pipeline.errors import OptionError
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.tiers import potential, potential3d
from pipeline.tiers.grown import surface_fit

SCENE = load_scene("square-15hz")
W, H = SCENE.plate.half_width, SCENE.gap.height
SLOPE = math.tan(math.radians(17.0))


def test_a_bed_of_zero_height_is_the_flat_bed_bitwise():
    flat = potential.solve(SCENE, cells_per_half_width=16)
    zero = potential.solve(SCENE, cells_per_half_width=16, bed_height=lambda x: 0 * x)
    np.testing.assert_array_equal(zero.p_s, flat.p_s)


@pytest.mark.parametrize("centre", [0.1, 0.2, 0.3])
def test_a_grown_bed_raises_the_pressure_under_the_plate_less_than_a_narrowed_gap(centre):
    """A cone h = c - S x under the plate: the centre pressure rises (the gap narrows), but
    less than a gap narrowed everywhere by c would (H / (H - c W), the thin-gap scaling of
    (2.1)): measured +1.6 %, +7.4 %, +20 % against 1.22, 1.56, 2.15."""
    slope = math.tan(math.radians(17.0))
    flat = potential.solve(SCENE, cells_per_half_width=32)
    grown = potential.solve(
        SCENE,
        cells_per_half_width=32,
        bed_height=lambda x: W * np.maximum(centre - slope * x / W, 0.0),
    )
    ratio = grown.p_s[0] / flat.p_s[0]
    assert 1.0 < ratio < H / (H - centre * W)
    assert grown.floor[0] == pytest.approx(centre * W, abs=W / 32)


def test_surface_fit_on_a_flat_bed_is_the_profile_extension():
    x = np.linspace(0.0, 4.0, 161)
    g = np.cos(np.pi * x / 2) * np.exp(-x / 3)
    like = ModalField.from_profile(x, g, length=4.0, depth=1.3, modes=12)
    fitted = surface_fit(like, (x,), np.zeros_like(x), g)
    np.testing.assert_allclose(fitted.coefficients, like.coefficients, rtol=0, atol=1e-12)


def test_surface_fit_recovers_a_harmonic_field_from_its_trace_on_a_heap():
    """A field of 6 modes read on a cone h = 0.3 (1 - x/2): its coefficients come back."""
    k = np.arange(1, 7) * np.pi / 4.0
    known = ModalField(4.0, k, np.array([1.0, -0.4, 0.2, 0.1, -0.05, 0.02]), 1.3)
    x = np.linspace(0.0, 4.0, 161)
    h = np.maximum(0.3 * (1 - x / 2), 0.0)
    fitted = surface_fit(known, (x,), h, known(x, h))
    np.testing.assert_allclose(fitted.coefficients, known.coefficients, rtol=0, atol=1e-10)


def test_feedback_runs_the_heap_on_the_recomputed_pressure():
    """square-15hz, `exner` on the potential tier to t~ = 0.3 (past the onset), 50 cells:
    the pressure is recomputed each time h changes by 0.02 W, and the heap differs from the
    one on the flat bed's pressure."""
    scene = SCENE.replace(
        "heap", model="exner", cells=50, regime="past-repose", t_end=0.3, output_interval=0.05
    )
    bed = potential.bed_pressure(scene, cells_per_half_width=16)
    plain = run_heap(HeapProblem.of(scene, bed))
    fed = run_heap(HeapProblem.of(scene.replace("heap", feedback="on"), bed))
    # each recomputation follows a change of at least 0.02 W since the one before
    top = float(np.max(np.abs(fed["h"].values[-1])))
    assert 5 <= fed.attrs["feedback_updates"] <= top / 0.02
    times = [float(t) for t in fed.attrs["feedback_times"].split()]
    assert times == sorted(times) and times[-1] < 0.3
    assert "feedback" not in plain.attrs
    change = np.max(np.abs(fed["h"].values[-1] - plain["h"].values[-1]))
    assert change > 1e-3
    # the volume is kept by exner with avalanches and feedback alike
    dx = float(fed["x"][1] - fed["x"][0])
    assert abs(float(fed["h"].values[-1].sum()) * dx) < 1e-13


def test_feedback_is_refused_for_a_tier_that_cannot_be_solved_again():
    """(2.1) is a closed form, not a flow that could be solved again on the grown bed: it is
    refused with the key, the value and the allowed tiers."""
    tier = tiers.ladder()[0]
    bed = tier.compute(SCENE, tier.default(SCENE), None)
    allowed = r"allowed tiers: potential, potential3d, foam, foam3d"
    with pytest.raises(
        OptionError, match=rf"feedback = 'on' with the bed pressure of 'theory'.*{allowed}"
    ):
        run_heap(HeapProblem.of(SCENE.replace("heap", feedback="on"), bed))


# --- plan view: potential3d on the grown bed h(x, z) ---------------------------------------


def cone(centre: float):
    """h = c - S r about the plate centre, r = sqrt(x^2 + z^2) [m] -> [m]."""
    return lambda x, z: W * np.maximum(centre - SLOPE * np.hypot(x, z) / W, 0.0)


def test_potential3d_on_a_bed_of_zero_height_is_the_flat_bed_bitwise():
    flat = potential3d.solve(SCENE, cells_per_half_width=8)
    zero = potential3d.solve(SCENE, cells_per_half_width=8, bed_height=lambda x, z: 0 * x * z)
    np.testing.assert_array_equal(zero.p_s, flat.p_s)
    assert flat.floor is None and np.all(zero.floor == 0.0)


@pytest.mark.parametrize("centre", [0.1, 0.2, 0.3])
def test_a_grown_cone_raises_the_pressure_under_the_plate_less_than_a_narrowed_gap(centre):
    """A cone of centre height 0.1, 0.2, 0.3 W in the quarter tank: the centre pressure rises,
    less than a gap narrowed everywhere would (H / (H - c W)): measured +2.0 %, +9.5 %,
    +24 % at 16 cells; p_s is read on the bed's own height, c at the centre."""
    flat = potential3d.solve(SCENE, cells_per_half_width=16)
    grown = potential3d.solve(SCENE, cells_per_half_width=16, bed_height=cone(centre))
    ratio = grown.p_s[0, 0] / flat.p_s[0, 0]
    assert 1.0 < ratio < H / (H - centre * W)
    assert grown.floor[0, 0] == centre * W
    assert grown.floor.shape == grown.p_s.shape


def test_the_floor_follows_the_bed_through_the_cells():
    """A level bed raised in 8 steps through the two lowest vertical cells (8 cells across W,
    0.17 and 0.13 W): the centre pressure rises at every step, and each rise is within 1.5
    times the one before (measured 1.10-1.26, the gap narrowing). Cells taken out whole
    would leave it unchanged within a cell and jump at its face by about 4 steps' worth."""
    g = potential3d.grid(SCENE, 8)
    flat = potential3d.solve(SCENE, cells_per_half_width=8).p_s[0, 0]
    heights = np.linspace(0.0, g.yf[2], 9)[1:]
    p = [
        potential3d.solve(SCENE, cells_per_half_width=8, bed_height=lambda x, z, c=c: c + 0 * x * z)
        for c in heights
    ]
    rises = np.diff([flat, *(sol.p_s[0, 0] for sol in p)])
    assert np.all(rises > 0.0)
    assert np.all(rises[1:] / rises[:-1] < 1.5)
    assert all(np.all(sol.floor == c) for sol, c in zip(p, heights, strict=True))


def test_a_grown_bump_converges_at_second_order():
    """The centre pressure on a Gaussian bump 0.2 W exp(-(r / 0.5 W)^2), relative to the flat
    bed's, on the nested grids of 6, 12, 24 cells: observed order within 10 % of 2 (the faces
    cut at the linear bed; flat-floored columns give 1.0-1.3), and the extrapolation within
    its own error estimate (p_24 - p_inf) of the 64-cell value 1.13252 (measured). A cone's
    tip is a singular point of the bed, where the centre converges more slowly."""

    def bump(x, z):
        return W * 0.2 * np.exp(-((np.hypot(x, z) / (0.5 * W)) ** 2))

    grids = (6, 12, 24)
    ratio = np.array(
        [
            potential3d.solve(SCENE, cells_per_half_width=n, bed_height=bump).p_s[0, 0]
            / potential3d.solve(SCENE, cells_per_half_width=n).p_s[0, 0]
            for n in grids
        ]
    )
    h = W / np.asarray(grids, float)
    order = potential3d.observed_order(h, ratio)
    assert order == pytest.approx(2.0, rel=0.1)
    limit = ratio[-1] + (ratio[-1] - ratio[-2]) / ((h[-2] / h[-1]) ** order - 1.0)
    assert abs(limit - 1.13252) < abs(ratio[-1] - limit)


def test_a_bed_above_the_last_cells_under_the_plate_is_refused():
    with pytest.raises(OptionError, match=r"potential3d bed_height: .* allowed: 0 <= height <"):
        potential3d.solve(SCENE, cells_per_half_width=8, bed_height=lambda x, z: H + 0 * x * z)
    with pytest.raises(OptionError, match=r"potential3d bed_height: -0.001 to"):
        potential3d.solve(SCENE, cells_per_half_width=8, bed_height=lambda x, z: -1e-3 + 0 * x)


def test_plan_surface_fit_recovers_a_harmonic_field_from_its_trace_on_a_heap():
    """A plan field of 8 modes read on a cone h = 0.3 - S r: its coefficients come back."""
    kx = np.array([1, 2, 0, 1, 3, 2, 0, 1]) * np.pi / 4.0
    kz = np.array([0, 0, 1, 1, 0, 1, 2, 2]) * np.pi / 3.0
    c = np.array([1.0, -0.4, 0.3, 0.2, 0.1, -0.05, 0.04, 0.02])
    known = PlanField(4.0, 3.0, kx, kz, c, 1.3)
    x, z = np.linspace(0.0, 4.0, 41)[None, :], np.linspace(0.0, 3.0, 31)[:, None]
    h = np.maximum(0.3 - SLOPE * np.hypot(x, z), 0.0)
    fitted = surface_fit(known, (x, z), h, known(x, z, h))
    np.testing.assert_allclose(fitted.coefficients, c, rtol=0, atol=1e-10)


@pytest.fixture(scope="module")
def plan_bed():
    """potential3d's bed pressure of square-15hz at 8 cells across W."""
    return potential3d.bed_pressure(SCENE, cells_per_half_width=8)


def test_the_grown_field_on_a_flat_bed_is_the_flat_extension(plan_bed):
    """The refresh on h = 0 (40 x 40 cells) solves the flat bed again (bitwise the archive's
    p_s) and fits it on the same uniform resampling: the model on the flat bed's plan
    extension, to the fits' round-off."""
    problem = HeapProblem.of(SCENE.replace("heap", feedback="on", plan_cells=40), plan_bed)
    like = problem.model.field
    again = problem.feedback.grown(np.zeros(problem.grid.shape))
    scale = float(np.max(np.abs(like.coefficients)))
    np.testing.assert_allclose(again.coefficients, like.coefficients, rtol=0, atol=1e-10 * scale)


def test_feedback_in_plan_view_runs_the_heap_on_the_recomputed_pressure(plan_bed):
    """square-15hz in plan view, `exner` on potential3d (8 cells) to t~ = 0.4, past the onset
    (t~ = 0.29 at 40 cells): the pressure is recomputed as h changes by 0.02 W, the heap
    differs from the one on the flat bed's pressure, the volume is kept."""
    bed = plan_bed
    scene = SCENE.replace(
        "heap", model="exner", plan_cells=16, regime="past-repose", t_end=0.4, output_interval=0.1
    )
    plain = run_heap(HeapProblem.of(scene, bed))
    fed = run_heap(HeapProblem.of(scene.replace("heap", feedback="on"), bed))
    top = float(np.max(np.abs(fed["h"].values[-1])))
    assert 3 <= fed.attrs["feedback_updates"] <= top / 0.02
    assert fed.attrs["regime"] == "past-repose"
    change = np.max(np.abs(fed["h"].values[-1] - plain["h"].values[-1]))
    assert change > 1e-3
    cell = float(fed["x"][1] - fed["x"][0]) * float(fed["z"][1] - fed["z"][0])
    assert abs(float(fed["h"].values[-1].sum()) * cell) < 1e-13


def test_a_run_with_feedback_feeds_back_the_tiers_it_can(tmp_path):
    """`run --feedback` grows the potential tier's heap on its recomputed pressure and (2.1)'s,
    a flat bed's closed form, without; the comparison reads each."""
    scene = load_scene("square-15hz").replace("heap", feedback="on")
    folder = RunFolder.of(scene, tmp_path)
    assert stages.run(scene, tmp_path, tier="potential", progress=False) == folder.summary
    fed = archive.read(stages.heap_path(folder, "potential", "extension"))
    plain = archive.read(stages.heap_path(folder, "theory"))
    assert fed.attrs["feedback_updates"] >= 1 and "feedback_updates" not in plain.attrs

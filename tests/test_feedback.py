"""The heap's feedback on its bed pressure (issue 13): the potential tier on a grown bed, the
harmonic field fitted on the grown surface, and the coupled heap run."""

import math

import numpy as np
import pytest

from pipeline import tiers
from pipeline.bed import ModalField
from pipeline.errors import OptionError
from pipeline.heap.feedback import surface_fit
from pipeline.heap.run import run_heap
from pipeline.scene import load_scene
from pipeline.tiers import potential

SCENE = load_scene("square-15hz")
W, H = SCENE.plate.half_width, SCENE.gap.height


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
    fitted = surface_fit(like, x, np.zeros_like(x), g)
    np.testing.assert_allclose(fitted.coefficients, like.coefficients, rtol=0, atol=1e-12)


def test_surface_fit_recovers_a_harmonic_field_from_its_trace_on_a_heap():
    """A field of 6 modes read on a cone h = 0.3 (1 - x/2): its coefficients come back."""
    k = np.arange(1, 7) * np.pi / 4.0
    known = ModalField(4.0, k, np.array([1.0, -0.4, 0.2, 0.1, -0.05, 0.02]), 1.3)
    x = np.linspace(0.0, 4.0, 161)
    h = np.maximum(0.3 * (1 - x / 2), 0.0)
    fitted = surface_fit(known, x, h, known(x, h))
    np.testing.assert_allclose(fitted.coefficients, known.coefficients, rtol=0, atol=1e-10)


def test_feedback_runs_the_heap_on_the_recomputed_pressure():
    """square-15hz, `exner` on the potential tier to t~ = 0.3 (past the onset), 50 cells:
    the pressure is recomputed each time h changes by 0.02 W, and the heap differs from the
    one on the flat bed's pressure."""
    scene = SCENE.replace(
        "heap", model="exner", cells=50, regime="past-repose", t_end=0.3, output_interval=0.05
    )
    bed = potential.bed_pressure(scene, cells_per_half_width=16)
    plain = run_heap(scene, bed)
    fed = run_heap(scene.replace("heap", feedback="on"), bed)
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


def test_feedback_needs_the_potential_tier_in_a_slice():
    """(2.1) is a closed form, not a flow that could be solved again on the grown bed."""
    tier = tiers.ladder()[0]
    bed = tier.compute(SCENE, tier.default(SCENE), None)
    with pytest.raises(OptionError, match=r"feedback = 'on' needs the 'potential' tier"):
        run_heap(SCENE.replace("heap", feedback="on"), bed)

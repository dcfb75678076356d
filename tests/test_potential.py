import math

import numpy as np
import pytest

from pipeline import theory
from pipeline.errors import OptionError
from pipeline.scene import load_scene
from pipeline.tiers import potential

SQUARE = load_scene("square-15hz")


def gap_series(x: np.ndarray, W: float, H: float, terms: int = 400) -> np.ndarray:
    """Exact phi_1(x, 0) under a periodic plate array: phi_y = 1 at y = H, phi = 0 at x = W.

    phi = sum a_n cos(k_n x) cosh(k_n y), k_n = (n + 1/2) pi / W, a_n k_n sinh(k_n H) = the
    cosine coefficient of 1, 2 (-1)^n / (W k_n).
    """
    k = (np.arange(terms) + 0.5) * np.pi / W
    decay = np.exp(-k * H)  # 1/sinh(kH) = 2 e^{-kH} / (1 - e^{-2kH}), without overflow
    a = 2.0 * (-1.0) ** np.arange(terms) * 2.0 * decay / (W * k**2 * (1.0 - decay**2))
    return np.cos(np.outer(x, k)) @ a


def with_gap(gap_to_width: float):
    """The square plate over a gap H = ratio W, with A = H/20 and a mesh fine enough for it."""
    H = gap_to_width * SQUARE.plate.half_width
    scene = SQUARE.replace("mesh", level="fine").replace("forcing", amplitude=H / 20)
    return scene.replace("gap", height=H)


def projection(scene, x, p_s) -> float:
    W = scene.plate.half_width
    xx = np.concatenate([[0.0], x[x <= W], [W]])
    pp = np.interp(xx, x, p_s)
    return 2 / W * np.trapezoid(pp * np.cos(np.pi * xx / (2 * W)), xx)


def test_periodic_setting_converges_to_the_series_at_second_order():
    W, H = SQUARE.plate.half_width, SQUARE.gap.height
    grids = np.array([16, 32, 64, 128])
    errors = []
    for n in grids:
        sol = potential.solve(SQUARE, cells_per_half_width=int(n), setting="periodic")
        exact = gap_series(sol.x, W, H)
        errors.append(np.max(np.abs(sol.phi_bed - exact)) / np.max(np.abs(exact)))
    order = -np.polyfit(np.log(grids), np.log(errors), 1)[0]
    assert abs(order - 2.0) < 0.2, (order, errors)


@pytest.mark.parametrize("gap_to_width", [0.56, 0.28, 0.14])
def test_periodic_projection_is_x_over_sinh_x(gap_to_width):
    """The series' first term is the projection: ratio to P0 = s / sinh(s), s = pi H / 2W."""
    scene = with_gap(gap_to_width)
    sol = potential.solve(scene, cells_per_half_width=128, setting="periodic")
    ratio = projection(scene, sol.x, sol.p_s) / theory.pressure_amplitude(scene)
    s = math.pi * gap_to_width / 2
    assert ratio == pytest.approx(s / math.sinh(s), rel=2e-4)


def test_periodic_potential_tends_to_2_1_as_the_gap_closes():
    ratios = []
    for gap_to_width in (0.8, 0.4, 0.2, 0.1):
        scene = with_gap(gap_to_width)
        sol = potential.solve(scene, cells_per_half_width=96, setting="periodic")
        ratios.append(projection(scene, sol.x, sol.p_s) / theory.pressure_amplitude(scene))
    misfit = np.abs(1.0 - np.array(ratios))
    assert np.all(np.diff(misfit) < 0), ratios
    assert misfit[-1] < 0.005  # H/W = 0.1: within 0.5 % of (2.1)
    assert misfit[-1] / misfit[-2] == pytest.approx(0.25, rel=0.02)  # misfit ~ (H/W)^2


def test_tank_potential_converges_and_is_twice_2_1():
    """Re-entrant plate corners cost the second order: the observed order is ~1.3."""
    grids = [16, 32, 64, 128]
    ratios = []
    for n in grids:
        sol = potential.solve(SQUARE, cells_per_half_width=n)
        assert sol.p_s[0] > 0  # largest suction at the plate's lowest point, as (2.1)
        ratios.append(projection(SQUARE, sol.x, sol.p_s) / theory.pressure_amplitude(SQUARE))
    steps = np.abs(np.diff(ratios))
    order = np.log2(steps[:-1] / steps[1:])
    assert np.all((order > 1.1) & (order < 1.5)), order
    assert 2.0 < ratios[-1] < 2.1


def test_bad_settings():
    with pytest.raises(OptionError, match=r"potential setting 'array'; allowed: tank, periodic"):
        potential.solve(SQUARE, setting="array")
    with pytest.raises(OptionError, match=r"cells_per_half_width = 2: need at least 4"):
        potential.solve(SQUARE, cells_per_half_width=2)


def test_a_stiff_bending_plate_presses_like_a_rigid_one():
    """The plate's velocity follows plate.deflection; at E = 1e12 Pa its 90 Hz shape is within
    2.1 % of rigid (tests/test_plate.py), and so is the bed pressure."""
    flexible = load_scene("flexible-90hz").replace("plate", model="beam", youngs_modulus=1e12)
    rigid = flexible.replace("plate", kind="rigid")
    p_flex = potential.solve(flexible, cells_per_half_width=24).p_s
    p_rigid = potential.solve(rigid, cells_per_half_width=24).p_s
    spread = np.max(np.abs(p_flex / p_rigid - 1))
    assert 1e-3 < spread < 0.03


def test_bending_plate_at_60hz_sucks_part_of_the_bed_in_the_other_half_cycle():
    """Past the first beam mode (41 Hz) the centre and the tips move in opposition: p_s changes
    sign along the bed (under (2.1) it never does under the plate)."""
    scene = load_scene("flexible-60hz").replace("plate", model="beam")
    sol = potential.solve(scene, cells_per_half_width=24)
    p = sol.p_s[sol.x <= scene.plate.half_width]
    lobes = sorted([np.max(p), -np.min(p)])
    assert lobes[0] > 0.05 * lobes[1]  # both signs, the smaller lobe over 5 % of the larger

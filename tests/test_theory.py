import math

import numpy as np
import pytest
from scipy.optimize import brentq

from pipeline import plate, theory
from pipeline.scene import GRAVITY, load_scene

SQUARE = load_scene("square-15hz")


def test_suction_is_the_largest_negative_value_of_2_1():
    x = np.linspace(0, 0.0375, 7)
    y = np.linspace(-0.02, 0, 7)
    t = np.linspace(0, 1 / 15, 2001)
    p = theory.pressure(SQUARE, x[:, None, None], y[None, :, None], t[None, None, :])
    np.testing.assert_allclose(
        theory.suction_pressure(SQUARE, x[:, None], y[None, :]), p.min(axis=2), rtol=1e-6, atol=1e-9
    )


def test_velocities_are_darcy_on_the_suction():
    """(2.4)-(2.5) equal -kappa/(rho nu) grad p' of (2.2), scaled by A f."""
    s = SQUARE
    W, d = s.plate.half_width, 1e-7
    x, y = 0.3 * W, -0.2 * W
    k = (
        s.bed.permeability
        / (s.fluid.density * s.fluid.kinematic_viscosity)
        / (s.forcing.amplitude * s.forcing.frequency)
    )
    px = (theory.suction_pressure(s, x + d, y) - theory.suction_pressure(s, x - d, y)) / (2 * d)
    py = (theory.suction_pressure(s, x, y + d) - theory.suction_pressure(s, x, y - d)) / (2 * d)
    u, v = theory.velocities(s, x / W, y / W)
    assert u == pytest.approx(-k * px, rel=1e-7)
    assert v == pytest.approx(-k * py, rel=1e-7)


def test_heap_2_12_solves_2_10_linearised():
    """h_t - (2/pi) sin(pi x/2) h_x = cos(pi x/2), h(x, 0) = 0."""
    x = np.linspace(0.0, 2.0, 41)
    t, d = 0.37, 1e-6
    ht = (theory.heap_linear(x, t + d) - theory.heap_linear(x, t - d)) / (2 * d)
    hx = (theory.heap_linear(x + d, t) - theory.heap_linear(x - d, t)) / (2 * d)
    residual = ht - 2 / np.pi * np.sin(np.pi * x / 2) * hx - np.cos(np.pi * x / 2)
    assert np.max(np.abs(residual)) < 1e-8
    assert np.max(np.abs(theory.heap_linear(x, 0.0))) < 1e-15


def test_multi_heap_forms():
    x = np.linspace(0, 1, 301)
    t = 0.1
    two = theory.two_heap(x, t)
    assert x[np.argmax(two)] == pytest.approx(0.5, abs=0.004)  # peak of cos(pi x - pi/2)
    three = theory.three_heap(x, t)
    peaks = x[1:-1][(three[1:-1] > three[:-2]) & (three[1:-1] > three[2:])]
    # two equal heaps on 0 <= x <= 1: at the centre and at x = 2/3
    assert theory.three_heap(0.0, t) == pytest.approx(theory.three_heap(2 / 3, t), rel=1e-12)
    np.testing.assert_allclose(peaks, [2 / 3], atol=0.004)
    # (4.4) is continuous at x = 1/3, where (4.3) has its kink
    left, right = theory.three_heap(np.array([1 / 3 - 1e-9, 1 / 3 + 1e-9]), t)
    assert left == pytest.approx(right, abs=1e-8)
    p = theory.three_heap_pressure(SQUARE, np.array([0.0, 2 / 3]) * 0.0375, 0.0)
    np.testing.assert_allclose(p, -theory.pressure_amplitude(SQUARE), rtol=1e-12)


def test_repose_onset_is_the_steepest_slope_crossing():
    x = np.linspace(0, 2, 200001)
    target = math.tan(math.radians(17))

    def steepest(t):
        return np.max(np.abs(np.gradient(theory.heap_linear(x, t), x)))

    numeric = brentq(lambda t: steepest(t) - target, 0.01, 1.0, xtol=1e-12)
    assert theory.repose_onset(17.0) == pytest.approx(numeric, rel=1e-6)


def test_epsilon_of_the_appendix_example():
    """(A11) with kappa = 1e-9 cm^2, sigma = 2.65, f = 40 Hz, W = 3.75 cm: the paper says ~1e-6."""
    s = SQUARE.replace("bed", permeability=1e-13, particle_density=2650.0)
    s = s.replace("forcing", frequency=40.0, amplitude=0.7e-3)
    eps = theory.epsilon(s)
    assert 0.5e-6 < eps < 2e-6


def test_failure_boundary_has_gradient_equal_to_weight():
    s = SQUARE
    fail = theory.failure(s)
    assert fail.fails
    weight = s.bed.concentration * (s.bed.particle_density - s.fluid.density) * GRAVITY
    d = 1e-7

    def gradient(x, y, t):
        p = theory.pressure
        return -(p(s, x, y + d, t) - p(s, x, y - d, t)) / (2 * d)

    t_low = 0.75 / s.forcing.frequency  # plate at its lowest point
    assert gradient(fail.half_extent, 0.0, t_low) == pytest.approx(weight, rel=1e-6)
    assert gradient(0.0, -fail.depth, t_low) == pytest.approx(weight, rel=1e-6)
    assert gradient(0.0, 0.0, fail.phase_start / s.forcing.frequency) == pytest.approx(
        weight, rel=1e-6
    )
    strong = s.replace("bed", particle_density=25000.0, concentration=0.74)
    assert not theory.failure(strong.replace("forcing", amplitude=1e-5)).fails


def test_plate_frequencies_b3_b6():
    s = load_scene("flexible-60hz")
    modes = plate.paper_modes(s)
    # the paper's (B3) figures: 137 Hz and 372 Hz
    assert round(modes[0].f_dry_hz) == 137
    assert round(modes[1].f_dry_hz) == 372
    # (B6), mode 1: the paper says 41 Hz
    assert round(modes[0].f_wet_hz) == 41
    # (B6), mode 2 with xi = 1.0 gives 134 Hz; the paper prints 111 Hz
    assert modes[1].f_wet_hz == pytest.approx(133.8, abs=0.1)


def test_b6_is_b5_with_the_added_mass_of_b4():
    s = load_scene("flexible-90hz")
    p = s.plate
    lam, xi = plate.PAPER_LAMBDA[1], plate.PAPER_XI[1]
    J = p.span * p.thickness**3 / (12 * (1 - p.poisson_ratio**2))
    m_bar = p.density * p.span * p.thickness
    m_star = s.fluid.density * xi / math.pi * p.half_width * p.span
    omega = lam * math.sqrt(p.youngs_modulus * J / ((m_bar + m_star) * p.half_width**4))
    assert plate.wet_frequency(s, lam, xi) == pytest.approx(omega / (2 * math.pi), rel=1e-12)
    omega_dry = lam * math.sqrt(p.youngs_modulus * J / (m_bar * p.half_width**4))
    assert plate.dry_frequency(s, lam) == pytest.approx(omega_dry / (2 * math.pi), rel=1e-12)


def test_tau_and_p0_definitions():
    s = SQUARE
    # tau of (2.11) is also W / (A f K) with K the prefactor of (2.4)
    assert theory.tau(s) == pytest.approx(
        s.plate.half_width / (s.forcing.amplitude * s.forcing.frequency * theory.darcy_factor(s))
    )
    # P0 is the largest value of (2.1), at the centre of the bed surface
    assert theory.pressure(s, 0.0, 0.0, 0.25 / 15) == pytest.approx(theory.pressure_amplitude(s))


def test_two_heap_pressure_is_4_1():
    """(4.1): largest suction at x = W/2, none at the centre and the edge."""
    W = SQUARE.plate.half_width
    p = theory.two_heap_pressure(SQUARE, np.array([0.0, 0.5 * W, W]), 0.0)
    np.testing.assert_allclose(p, [0.0, -theory.pressure_amplitude(SQUARE), 0.0], atol=1e-9)

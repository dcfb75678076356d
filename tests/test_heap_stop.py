"""The heap time loop split into steppers and stop rules (issue 9): results as before the
split, each stop rule, and a slope-dependent flux through the grid schemes."""

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from pipeline import theory
from pipeline.bed import Array, ModalField
from pipeline.errors import OptionError, StabilityError
from pipeline.heap.grid import Grid
from pipeline.heap.model import MODELS, Balance, make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.solve import evolve, integrate
from pipeline.heap.stepper import make_stepper
from pipeline.heap.stop import AtRepose, AtTime, SteadyShape

THEORY = ModalField.theory()
GRID_SCHEMES = [s.name for s in SCHEMES.values() if s.faces is not None]
BEFORE = json.loads((Path(__file__).parent / "golden" / "heap_schemes.json").read_text())
# the reference runs of tests/golden/heap_schemes.json ("about" there)
FIELD = ModalField(2.0, np.pi / 2 * np.array([1.0, 3.0]), np.array([0.5, 0.1]), depth=1.5)
CASES = {
    "repose": {"repose_slope": 0.2, "output_interval": 0.05},
    "t_end": {"repose_slope": math.inf, "t_end": 0.17, "output_interval": 0.05},
}


def run_to(rules, scheme: str, field=THEORY, *, model: str = "paper-linear", cells: int = 64):
    grid = Grid.cells(field.length, cells)
    stepper = make_stepper(
        make_model(model, field), SCHEMES.get(scheme), grid, output_interval=0.05
    )
    return integrate(stepper, rules, output_interval=0.05)


def test_reference_covers_every_scheme_and_model():
    assert set(BEFORE["runs"]) == {f"{s}/{m}/{c}" for s in SCHEMES for m in MODELS for c in CASES}


@pytest.mark.parametrize("key", sorted(BEFORE["runs"]))
def test_every_scheme_and_model_as_before_the_split(key):
    """Stop, step count, archived times and heights of the code before the split, to 1e-12."""
    scheme, model, case = key.split("/")
    want = BEFORE["runs"][key]
    ev = evolve(
        HeapProblem(
            make_model(model, FIELD, mobile_depth=0.8),
            SCHEMES.get(scheme),
            Grid.cells(2.0, 128),
            h_max=2.0,
            **CASES[case],
        )
    )
    assert (ev.stop, ev.steps) == (want["stop"], want["steps"])
    np.testing.assert_allclose(ev.t, want["t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ev.h[-1], want["h_final"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ev.h.sum(axis=1), want["row_sums"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(SCHEMES))
def test_repose_rule_lands_on_the_crossing(name):
    """The steepest slope of the archived stop profile is tan 17 degrees to round-off, and
    every earlier profile is below it."""
    repose = math.tan(math.radians(17.0))
    ev = run_to([AtRepose(repose)], name, cells=200)
    dx = ev.x[1] - ev.x[0]
    assert ev.stop == "repose"
    assert steepest_face_slope(ev.h[-1], (dx,)) == pytest.approx(repose, abs=1e-10)
    assert max(steepest_face_slope(h, (dx,)) for h in ev.h[:-1]) < repose


@pytest.mark.parametrize("name", list(SCHEMES))
def test_end_time_rule_is_exact(name):
    """t_end off the output lattice: archived at every 0.05 and at 0.237 itself, exactly."""
    ev = run_to([AtTime(0.237)], name)
    assert ev.stop == "t_end"
    assert ev.t[-1] == 0.237
    np.testing.assert_allclose(ev.t[:-1], np.arange(5) * 0.05, rtol=0, atol=1e-15)
    assert np.max(np.abs(ev.h[-1] - theory.heap_linear(ev.x, 0.237))) < 5e-3


@pytest.mark.parametrize("name", list(SCHEMES))
def test_steady_rule_stops_a_bed_without_forcing_after_its_interval(name):
    """g = 0: nothing moves, so the shape is steady as soon as it can be judged, at the first
    step at or past t~ = interval (never before it)."""
    still = ModalField(2.0, np.array([np.pi / 2]), np.array([0.0]))
    ev = run_to([SteadyShape(1e-9, 0.3), AtTime(5.0)], name, still)
    assert ev.stop == "steady"
    assert 0.3 - 1e-12 <= ev.t[-1] <= 0.3 + 0.05 + 1e-12
    assert np.all(ev.h == 0.0)


@pytest.mark.parametrize("name", list(SCHEMES))
def test_steady_rule_does_not_stop_a_growing_heap(name):
    """Under (2.1) the heap grows like t at the centre: the change over 0.1 is ~0.1 >> 1e-3."""
    ev = run_to([SteadyShape(1e-3, 0.1), AtTime(0.6)], name)
    assert ev.stop == "t_end"
    # (the characteristics archive 12 * 0.05, one ulp past 0.6, as before the split)
    assert ev.t[-1] == pytest.approx(0.6, abs=1e-15)


def test_steady_rule_finds_the_steady_shape_of_a_stationary_forcing():
    """h_t = D h_xx + c cos(kx) from a flat bed settles on A cos(kx), A = c/(D k^2), at the
    rate r = D k^2: the change over an interval T is A (e^{rT} - 1) e^{-r t}, below the
    tolerance from t* = ln(A (e^{rT} - 1)/tol)/r on; the profile there is A cos(kx) to within
    tol/(e^{rT} - 1), plus the scheme's O(dx^2) error in the steady shape itself."""
    model, tol, interval = Diffusion(), 1e-6, 0.5
    grid = Grid.cells(2.0, 32)
    x, dx = grid.x, grid.spacing[0]
    stepper = make_stepper(model, SCHEMES.get("upwind"), grid, output_interval=0.5)
    ev = integrate(stepper, [SteadyShape(tol, interval), AtTime(20.0)], output_interval=0.5)
    rate = model.D * model.k**2
    amplitude = model.c / rate
    grown = math.expm1(rate * interval)
    onset = math.log(amplitude * grown / tol) / rate  # 10.9
    assert ev.stop == "steady"
    assert ev.t[-1] == pytest.approx(onset, abs=0.05)
    distance = np.max(np.abs(ev.h[-1] - amplitude * np.cos(model.k * x)))
    assert distance < tol / grown + (model.k * dx) ** 2 / 12 * amplitude


@pytest.mark.parametrize("name", list(SCHEMES))
def test_runs_that_never_stop_are_given_up_with_the_reason(name):
    still = ModalField(2.0, np.array([np.pi / 2]), np.array([0.0]))
    grid = Grid.cells(2.0, 16)
    stepper = make_stepper(
        make_model("paper", still), SCHEMES.get(name), grid, output_interval=0.05
    )
    seen = "" if name == "characteristics" else r" \(steepest slope 0\)"
    with pytest.raises(
        StabilityError,
        match=rf"never reached the repose slope 0.3 by t~ = 0.2{seen}; give an end time",
    ):
        integrate(stepper, [AtRepose(0.3)], output_interval=0.05, give_up=0.2)
    grid = Grid.cells(2.0, 16)
    stepper = make_stepper(make_model("paper-linear", THEORY), SCHEMES.get(name), grid)
    with pytest.raises(StabilityError, match=r"did not settle to max\|dh~\| < 1e-09 over t~ = 0.1"):
        integrate(stepper, [SteadyShape(1e-9, 0.1)], output_interval=0.05, give_up=0.4)


def test_bad_rules():
    grid = Grid.cells(2.0, 16)
    stepper = make_stepper(make_model("paper", THEORY), SCHEMES.get("upwind"), grid)
    with pytest.raises(OptionError, match=r"needs at least one stop rule"):
        integrate(stepper, [], output_interval=0.05)
    with pytest.raises(OptionError, match=r"t_end = -1: must be a positive number"):
        AtTime(-1)
    with pytest.raises(OptionError, match=r"tolerance = 0, interval = 1: both must be positive"):
        SteadyShape(0, 1)


@dataclass(frozen=True)
class Diffusion(Balance):
    """A toy slope-dependent flux: F = -D h_x, S = c cos(k x), no advection (a = 0)."""

    D: float = 0.5
    c: float = 1.0
    k: float = np.pi / 2
    uses_slope: ClassVar[bool] = True

    def flux(self, axis: int, at: tuple, h: Array, h_x: Array | None = None) -> Array:
        if h_x is None:
            raise AssertionError("the scheme did not pass the slope to a model that uses it")
        return -self.D * h_x

    def speed(self, axis: int, at: tuple, h: Array, h_x: Array | None = None) -> Array:
        return np.zeros_like(h)

    def diffusivity(self, axis: int, at: tuple, h: Array, h_x: Array | None = None) -> Array:
        return np.full_like(h, self.D)

    def source(self, at: tuple, h: Array) -> Array:
        return self.c * np.cos(self.k * at[0])

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]:
        raise AssertionError("a slope-dependent flux has no characteristic form")

    def exact(self, x: Array, t: float) -> Array:
        """The cosine mode from a flat bed: (c / D k^2)(1 - e^{-D k^2 t}) cos(k x)."""
        rate = self.D * self.k**2
        return self.c / rate * -np.expm1(-rate * t) * np.cos(self.k * x)


def diffuse(scheme: str, cells: int, t_end: float = 0.2):
    return evolve(
        HeapProblem(
            Diffusion(),
            SCHEMES.get(scheme),
            Grid.cells(2.0, cells),
            repose_slope=math.inf,
            t_end=t_end,
            output_interval=t_end,
        )
    )


# The order of D h_xx each scheme makes of the face (or node) slopes it passes: the two-point
# face difference (upwind, MUSCL), fourth-order node differences under WENO5; dt ~ dx^2 keeps
# the stepper's error at least as small.
DIFFUSION_ORDER = {"upwind": 2, "muscl": 2, "weno5": 4}


def test_every_grid_scheme_has_a_diffusion_order():
    assert set(DIFFUSION_ORDER) == set(GRID_SCHEMES)


@pytest.mark.parametrize("name", GRID_SCHEMES)
def test_slope_flux_matches_the_heat_equation_to_the_schemes_order(name):
    """Max error against the exact cosine mode on four grids; fitted slope within 10 %."""
    grids = np.array([16, 32, 64, 128])
    errors = []
    for cells in grids:
        ev = diffuse(name, int(cells))
        errors.append(np.max(np.abs(ev.h[-1] - Diffusion().exact(ev.x, 0.2))))
    order = np.polyfit(np.log(2.0 / grids), np.log(errors), 1)[0]
    assert abs(order - DIFFUSION_ORDER[name]) <= 0.1 * DIFFUSION_ORDER[name], (order, errors)


@pytest.mark.parametrize("name", GRID_SCHEMES)
def test_slope_flux_conserves_volume_to_round_off(name):
    """No flux through the walls and a source of zero mean: the volume stays zero, over
    hundreds of steps at the diffusive time-step limit."""
    ev = diffuse(name, 64, t_end=1.0)
    assert ev.steps > 500
    assert np.max(np.abs(ev.h[-1])) > 0.3
    assert np.max(np.abs(ev.h.sum(axis=1) * (2.0 / 64))) < 1e-13


def test_characteristics_refuse_a_slope_flux():
    with pytest.raises(OptionError, match=r"'characteristics' cannot run Diffusion: its flux"):
        diffuse("characteristics", 32)

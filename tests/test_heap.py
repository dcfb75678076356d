import math

import numpy as np
import pytest

from pipeline import theory
from pipeline.bed import ModalField
from pipeline.errors import OptionError, StabilityError
from pipeline.heap.grid import Grid
from pipeline.heap.model import MODELS, Exner, make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.solve import evolve

THEORY = ModalField.theory()
GRID_SCHEMES = [s.name for s in SCHEMES.values() if s.faces is not None]
# Grids for the order test: each scheme in its asymptotic range on (2.12) at t~ = 0.2.
GRIDS = {"upwind": (50, 100, 200, 400), "muscl": (50, 100, 200, 400), "weno5": (25, 50, 100, 200)}


def grow(model: str, scheme: str, cells: int, *, field=THEORY, mobile_depth=1.0, **options):
    """The heap of `model` on `field` by `scheme` on `cells` cells across the field's domain;
    `options` are HeapProblem's, with no repose stop unless a `repose_slope` is given."""
    return evolve(
        HeapProblem(
            make_model(model, field, mobile_depth=mobile_depth),
            SCHEMES.get(scheme),
            Grid.cells(field.length, cells),
            **{"repose_slope": np.inf, **options},
        )
    )


def max_error(scheme: str, cells: int, *, t_end: float = 0.2, cfl: float | None = None) -> float:
    ev = grow("paper-linear", scheme, cells, t_end=t_end, output_interval=t_end, cfl=cfl)
    assert ev.t[-1] == pytest.approx(t_end, rel=1e-12)
    return float(np.max(np.abs(ev.h[-1] - theory.heap_linear(ev.x, t_end))))


def test_every_grid_scheme_has_a_convergence_grid():
    assert set(GRIDS) == set(GRID_SCHEMES)


@pytest.mark.parametrize("name", GRID_SCHEMES)
def test_observed_order_matches_design_order(name):
    """Max error against (2.12) on four grids; the fitted slope within 10 % of the design order.

    dt shrinks as dx^(p/q) (p the spatial order, q the stepper's) so that the time error
    never hides the spatial order.
    """
    scheme = SCHEMES.get(name)
    stepper_order = len(scheme.stages)
    grids = np.array(GRIDS[name])
    errors = []
    for cells in grids:
        cfl = scheme.cfl * (grids[0] / cells) ** (scheme.order / stepper_order - 1)
        errors.append(max_error(name, int(cells), cfl=cfl))
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0), errors
    order = np.polyfit(np.log(2.0 / grids), np.log(errors), 1)[0]
    assert abs(order - scheme.order) <= 0.1 * scheme.order, (order, errors)


@pytest.mark.parametrize("cells", [16, 50, 200, 801])
def test_characteristics_match_2_12(cells):
    assert max_error("characteristics", cells) < 1e-8
    assert max_error("characteristics", cells, t_end=1.5) < 1e-8


def test_general_machinery_gives_the_coefficients_of_2_10():
    """(2.1)'s surface profile, fitted as a cosine series, gives (2.10)'s a and b exactly."""
    xs = np.linspace(0.0, 2.0, 101)
    fitted = ModalField.from_profile(
        xs, np.cos(np.pi * xs / 2), length=2.0, depth=math.inf, modes=12
    )
    x = Grid.cells(2.0, 64).x
    h = 0.2 * np.cos(np.pi * x / 2) ** 2
    for field in (THEORY, fitted):
        a, b = make_model("paper-linear", field).rates(x, h)
        np.testing.assert_allclose(a, -2 / np.pi * np.sin(np.pi * x / 2), atol=1e-14)
        np.testing.assert_allclose(b, np.cos(np.pi * x / 2), atol=1e-14)
        a, b = make_model("paper", field).rates(x, h)
        grow = np.exp(np.pi * h / 2)
        np.testing.assert_allclose(a, -2 / np.pi * grow * np.sin(np.pi * x / 2), atol=1e-14)
        np.testing.assert_allclose(b, grow * np.cos(np.pi * x / 2), atol=1e-14)


@pytest.mark.parametrize("name", list(MODELS))
def test_conservation_and_characteristic_forms_agree(name):
    """a = dF/dh and b = S - dF/dx|_h, checked by finite differences on a two-mode field."""
    field = ModalField(3.0, np.pi / 3 * np.array([1.0, 2.0]), np.array([0.7, -0.3]), depth=1.4)
    model = make_model(name, field, mobile_depth=0.8)
    x = np.linspace(0.1, 2.9, 15)
    h = 0.1 * np.sin(x)
    d = 1e-6
    a, b = model.rates(x, h)
    np.testing.assert_allclose(
        a, (model.flux(0, (x,), h + d) - model.flux(0, (x,), h - d)) / (2 * d), atol=1e-8
    )
    flux_x = (model.flux(0, (x + d,), h) - model.flux(0, (x - d,), h)) / (2 * d)
    np.testing.assert_allclose(b, model.source((x,), h) - flux_x, atol=1e-8)


def test_exner_coefficients_match_its_docstring():
    """For (2.1): h_t - e^{pi h/2} sin(pi x/2) h_x = (e^{pi h/2} - e^{-pi d/2}) cos(pi x/2)."""
    d = 0.6
    model = Exner(THEORY, mobile_depth=d)
    x = np.linspace(0.05, 1.95, 20)
    h = 0.15 * np.cos(x)
    a, b = model.rates(x, h)
    grow = np.exp(np.pi * h / 2)
    np.testing.assert_allclose(a, -grow * np.sin(np.pi * x / 2), atol=1e-14)
    np.testing.assert_allclose(
        b, (grow - np.exp(-np.pi * d / 2)) * np.cos(np.pi * x / 2), atol=1e-14
    )


@pytest.mark.parametrize("name", GRID_SCHEMES)
def test_exner_conserves_volume_to_round_off(name):
    """A long run (t~ = 2) on a two-mode field of moderate strength (the cosine at full
    strength reaches the plate before t~ = 1 once exp(pi h/2) is kept)."""
    field = ModalField(2.0, np.pi / 2 * np.array([1.0, 3.0]), np.array([0.1, 0.025]))
    ev = grow("exner", name, 400, field=field, t_end=2.0, output_interval=0.5)
    dx = ev.x[1] - ev.x[0]
    volume = ev.h.sum(axis=1) * dx
    assert ev.steps > 90
    assert np.max(np.abs(ev.h[-1])) > 0.1  # the heap grew
    assert np.max(np.abs(volume)) < 1e-13


def test_paper_models_do_not_conserve_volume():
    """The contrast that makes the exner test meaningful: (2.10) changes the bed volume."""
    ev = grow("paper", "weno5", 96, t_end=0.15, output_interval=0.15)
    assert abs(ev.h[-1].sum() * (2.0 / 96)) > 1e-3


@pytest.mark.parametrize("name", list(SCHEMES))
def test_repose_stop_lands_on_the_onset(name):
    """paper-linear stops where the steepest slope of (2.12) reaches tan 17 degrees."""
    ev = grow("paper-linear", name, 400, repose_slope=math.tan(math.radians(17)))
    assert ev.stop == "repose"
    tolerance = {"upwind": 2e-2, "muscl": 1e-3}.get(name, 1e-4)
    assert ev.t[-1] == pytest.approx(theory.repose_onset(17.0), rel=tolerance)
    np.testing.assert_allclose(np.diff(ev.t[:-1]), 0.01, rtol=1e-9)


def test_heap_reaching_the_plate_is_refused_before_it_runs():
    """With exp(pi h/2) kept the centre obeys dh/dt = e^{pi h/2} under (2.1) (h_x = 0 there),
    so h = -(2/pi) ln(1 - pi t/2) reaches h_max at t = (2/pi)(1 - e^{-pi h_max/2})."""
    h_max = 0.53
    reach = 2 / np.pi * (1 - np.exp(-np.pi * h_max / 2))
    with pytest.raises(StabilityError, match=r"would reach the plate .* at t~ = 0.3597") as info:
        grow("paper", "weno5", 64, t_end=3.0, h_max=h_max)
    assert f"{reach:.4g}" in str(info.value)
    # paper-linear grows like t at the centre and runs to t~ = 3
    ev = grow("paper-linear", "characteristics", 64, t_end=3.0, h_max=3.5, output_interval=1.0)
    assert np.max(np.abs(ev.h[-1] - theory.heap_linear(ev.x, 3.0))) < 1e-8


@pytest.mark.parametrize("name", GRID_SCHEMES)
def test_time_step_past_the_stability_limit_is_refused(name):
    top = SCHEMES.get(name).cfl_max
    with pytest.raises(OptionError, match=rf"cfl = {1.2 * top:g} is past the stab"):
        grow("paper-linear", name, 64, t_end=0.5, cfl=1.2 * top)
    ev = grow("paper-linear", name, 64, t_end=0.5, cfl=top, output_interval=0.5)
    assert np.max(np.abs(ev.h[-1] - theory.heap_linear(ev.x, 0.5))) < 0.02


def test_bad_options():
    with pytest.raises(OptionError, match=r"cells = 4: need at least 8"):
        grow("paper", "weno5", 4, repose_slope=0.3)
    with pytest.raises(OptionError, match=r"t_end = -1.0: must be a positive number"):
        grow("paper", "weno5", 64, repose_slope=0.3, t_end=-1.0)
    with pytest.raises(OptionError, match=r"unknown heap model 'linear'; allowed: paper-linear"):
        make_model("linear", THEORY)
    with pytest.raises(OptionError, match=r"modes = 60: need 1 <= modes <= 50"):
        ModalField.from_profile(
            np.linspace(0, 2, 101), np.zeros(101), length=2.0, depth=1.0, modes=60
        )

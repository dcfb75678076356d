"""Hard cases for the heap model (README, hard-case matrix): each runs stably with its error
stated, or is refused before it runs (see also tests/test_heap.py for the refusals)."""

import math

import numpy as np
import pytest

from pipeline import theory
from pipeline.bed import ModalField
from pipeline.heap.avalanche import Relaxation
from pipeline.heap.grid import Grid
from pipeline.heap.model import make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.solve import evolve
from pipeline.heap.stop import SteadyShape

REPOSE = math.tan(math.radians(17.0))
GRID = [s.name for s in SCHEMES.values() if s.faces is not None]


def kinked_field(modes: int = 12) -> ModalField:
    """(4.3)'s surface shape on 0 <= x~ <= 1 (kink at 1/3), continued harmonically."""
    x = np.linspace(0.0, 1.0, 1201)
    g = np.where(x <= 1 / 3, np.cos(1.5 * np.pi * x), np.cos(1.5 * np.pi * (x + 2 / 3)))
    return ModalField.from_profile(x, g, length=1.0, depth=math.inf, modes=modes)


def run(field, scheme: str, cells: int, t_end: float, model: str = "paper-linear"):
    return evolve(
        HeapProblem(
            make_model(model, field),
            SCHEMES.get(scheme),
            Grid.cells(field.length, cells),
            repose_slope=np.inf,
            t_end=t_end,
            output_interval=t_end,
        )
    )


@pytest.mark.parametrize("name", GRID)
def test_kinked_pressure_runs_stably(name):
    """Against the method of characteristics on the same field (12 modes), t~ = 0.1, 400
    cells: measured max errors 6.0e-3 (upwind), 9.1e-5 (muscl), 3.4e-7 (weno5)."""
    field = kinked_field()
    reference = run(field, "characteristics", 400, 0.1)
    h = run(field, name, 400, 0.1).h[-1]
    assert np.all(np.isfinite(h))
    bound = {"upwind": 1e-2, "muscl": 2e-4, "weno5": 1e-6}[name]
    assert np.max(np.abs(h - reference.h[-1])) < bound
    # the heaps of (4.4): one about the centre, one about x = 2/3, a trough at the kink
    x = reference.x
    kink = h[np.argmin(np.abs(x - 1 / 3))]
    assert h[x < 1 / 3].max() > kink + 0.1 and h[x > 1 / 3].max() > kink + 0.1


def test_noisy_pressure_changes_the_heap_by_a_few_percent():
    """1 % noise on 301 surface samples of (2.1), kept to 8 cosine modes (waves down to the
    gap height, the rule of heap/foamfield.modes_for): measured 1.7 % earlier repose onset
    and a heap changed by 3.0 % of its height (4 modes: 0.4 % and 0.7 %)."""
    rng = np.random.default_rng(1)
    x = np.linspace(0.0, 2.0, 301)
    clean = np.cos(np.pi * x / 2)
    noisy = clean * (1 + 0.01 * rng.standard_normal(x.size))
    runs = [
        evolve(
            HeapProblem(
                make_model(
                    "paper", ModalField.from_profile(x, g, length=2.0, depth=math.inf, modes=8)
                ),
                SCHEMES.get("weno5"),
                Grid.cells(2.0, 200),
                repose_slope=REPOSE,
            )
        )
        for g in (clean, noisy)
    ]
    h_clean, h_noisy = runs[0].h[-1], runs[1].h[-1]
    assert runs[1].t[-1] == pytest.approx(runs[0].t[-1], rel=0.025)
    assert np.max(np.abs(h_noisy - h_clean)) < 0.04 * np.max(h_clean)


def test_heap_to_t3_with_paper_linear_matches_2_12():
    """exp(pi h/2) dropped: bounded growth, h = t at the centre; WENO5 at 400 cells."""
    ev = run(ModalField.theory(), "weno5", 400, 3.0)
    assert np.max(np.abs(ev.h[-1] - theory.heap_linear(ev.x, 3.0))) < 1e-3


# Past the repose slope (issue 13): exner under (2.1) settles on the cone h = S (1 - x)
# (tests/test_avalanche.py derives it); measured 3.5e-7 to 4.6e-7 from it at the stop.


def past_repose(field, degrees: float, cells: int = 50):
    slope = math.tan(math.radians(degrees))
    ev = evolve(
        HeapProblem(
            make_model("exner", field),
            SCHEMES.get("weno5"),
            Grid.cells(2.0, cells),
            repose_slope=slope,
            past_repose=SteadyShape(1e-4, 0.5),
            output_interval=0.05,
        )
    )
    return ev, slope


@pytest.mark.parametrize("degrees", [10.0, 35.0])
def test_repose_angles_10_and_35_degrees_settle_on_their_cone(degrees):
    """Onset measured at t~ = 0.1360 (10 deg) and 0.3826 (35 deg), the final cone S (1 - x)
    to 1e-6, the slope never above S (1 + 1e-3) past the onset (measured 1 + 3e-6)."""
    ev, slope = past_repose(ModalField.theory(), degrees)
    dx = ev.x[1] - ev.x[0]
    assert ev.stop == "steady"
    assert np.max(np.abs(ev.h[-1] - slope * (1 - ev.x))) < 1e-6
    assert max(steepest_face_slope(h, (dx,)) for h in ev.h[ev.t >= ev.onset]) <= slope * (1 + 1e-3)


def test_noisy_pressure_past_the_repose_slope_settles_on_the_same_cone():
    """1 % noise as above: the onset moves (measured 2 % earlier), the final shape does not:
    it is set by the repose slope and the volume alone (to 1e-6, measured 3.7e-7)."""
    rng = np.random.default_rng(1)
    x = np.linspace(0.0, 2.0, 301)
    noisy = np.cos(np.pi * x / 2) * (1 + 0.01 * rng.standard_normal(x.size))
    field = ModalField.from_profile(x, noisy, length=2.0, depth=math.inf, modes=8)
    ev, _ = past_repose(field, 17.0)
    clean, _ = past_repose(ModalField.theory(), 17.0)
    assert ev.onset == pytest.approx(clean.onset, rel=0.025)
    assert np.max(np.abs(ev.h[-1] - clean.h[-1])) < 1e-6


def test_relaxation_of_a_steep_mound_in_a_slice_and_in_plan_view():
    """A Gaussian mound three times steeper than S, relaxed in one avalanche step: every face
    at or below S (1 + 1e-4), the volume kept to round-off; in plan view the relaxed mound
    is symmetric under x <-> z (the face gradient is isotropic) to the Newton tolerance."""
    x = (np.arange(80) + 0.5) * 0.025
    bump = 0.3 * np.exp(-(((x - 1.0) / 0.1) ** 2) / 2)  # max slope 1.82 ~ 6 S
    assert steepest_face_slope(bump, (0.025,)) > 3 * REPOSE
    relaxed, moved = Relaxation(REPOSE, (0.025,)).relax(bump, 0.01)
    assert steepest_face_slope(relaxed, (0.025,)) <= REPOSE * (1 + 1e-4)
    assert abs(relaxed.sum() - bump.sum()) * 0.025 < 1e-15
    assert moved > 0
    r = np.hypot(*np.meshgrid(x[:24], x[:24]))
    mound = 0.3 * np.exp(-((r / 0.2) ** 2) / 2)
    relaxed, _ = Relaxation(REPOSE, (0.025, 0.025)).relax(mound, 0.01)
    assert steepest_face_slope(relaxed, (0.025, 0.025)) <= REPOSE * (1 + 1e-4)
    assert abs(relaxed.sum() - mound.sum()) * 0.025**2 < 1e-15
    # to the Newton solve's tolerance, its round-off floor 32 eps S nu dt / d^2 = 3.5e-8 here
    np.testing.assert_allclose(relaxed, relaxed.T, rtol=0, atol=1e-7)

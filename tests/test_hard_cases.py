"""Hard cases for the heap model (README, hard-case matrix): each runs stably with its error
stated, or is refused before it runs (see also tests/test_heap.py for the refusals)."""

import math

import numpy as np
import pytest

from pipeline import theory
from pipeline.bed import ModalField
from pipeline.heap.model import make_model
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.solve import evolve

REPOSE = math.tan(math.radians(17.0))
GRID = [name for name, s in SCHEMES.items() if s.operator is not None]


def kinked_field(modes: int = 12) -> ModalField:
    """(4.3)'s surface shape on 0 <= x~ <= 1 (kink at 1/3), continued harmonically."""
    x = np.linspace(0.0, 1.0, 1201)
    g = np.where(x <= 1 / 3, np.cos(1.5 * np.pi * x), np.cos(1.5 * np.pi * (x + 2 / 3)))
    return ModalField.from_profile(x, g, length=1.0, depth=math.inf, modes=modes)


def run(field, scheme: str, cells: int, t_end: float, model: str = "paper-linear"):
    return evolve(
        make_model(model, field),
        SCHEMES[scheme],
        length=field.length,
        cells=cells,
        repose_slope=np.inf,
        t_end=t_end,
        output_interval=t_end,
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
            make_model("paper", ModalField.from_profile(x, g, length=2.0, depth=math.inf, modes=8)),
            SCHEMES["weno5"],
            length=2.0,
            cells=200,
            repose_slope=REPOSE,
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

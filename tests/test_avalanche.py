"""The regime past the repose slope (issue 13): the avalanche step (heap/avalanche.py) and the
two regimes of solve.grow, in a slice and in plan view.

Under (2.1) on [0, 2] with `exner` the fluid flux q = -(2/pi) sin(pi x/2)(e^{pi h/2} -
e^{-pi d/2}) points to the centre everywhere inside, so a steady shape needs the avalanche
flux to balance it at every face: the slope is the repose slope S everywhere, and with the
volume kept (zero) the final shape is the cone h = S (1 - x) exactly, whatever the grid, the
time step and the details of the pressure. That is the reference the tests below use.
"""

import math

import numpy as np
import pytest

from pipeline.bed import ModalField
from pipeline.errors import OptionError, StabilityError
from pipeline.heap.avalanche import Relaxation
from pipeline.heap.grid import Grid
from pipeline.heap.model import make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.solve import evolve
from pipeline.heap.stop import SteadyShape
from pipeline.scene import load_scene
from pipeline.tiers import potential3d
from tests.fields import Extruded

THEORY = ModalField.theory()
REPOSE = math.tan(math.radians(17.0))
STEADY = SteadyShape(1e-4, 0.5)  # [W] over 0.5 tau
# The steady rule stops when the change over 0.5 tau is < 1e-4; the cone is approached
# exponentially, measured 3.7e-7 from it at the stop on every grid below: bound 1e-6.
CONE = 1e-6
GRIDS = (25, 50, 100)


def past(cells: int, *, field=THEORY, slope: float = REPOSE, scheme="weno5", **options):
    return evolve(
        HeapProblem(
            make_model("exner", field),
            SCHEMES.get(scheme),
            Grid.cells(field.length, cells),
            repose_slope=slope,
            past_repose=STEADY,
            output_interval=0.05,
            **options,
        )
    )


def after_onset(ev) -> list[float]:
    dx = ev.x[1] - ev.x[0]
    return [steepest_face_slope(h, (dx,)) for h, t in zip(ev.h, ev.t, strict=True) if t >= ev.onset]


@pytest.mark.parametrize("cells", GRIDS)
def test_final_shape_is_the_cone_on_every_grid(cells):
    """Three grids: the final shape is h = S (1 - x) to 1e-6 on each (measured 3.7e-7)."""
    ev = past(cells)
    assert ev.stop == "steady"
    assert np.max(np.abs(ev.h[-1] - REPOSE * (1 - ev.x))) < CONE


def test_final_shape_does_not_depend_on_the_time_step():
    """Half the default Courant number: the same cone to 1e-6; the onset moves by the
    stepper's time error alone (measured 1.8e-6 in t~ at 50 cells)."""
    a, b = past(50), past(50, cfl=0.25)
    assert np.max(np.abs(a.h[-1] - b.h[-1])) < CONE
    assert a.onset == pytest.approx(b.onset, abs=1e-5)


@pytest.mark.parametrize("scheme", ["upwind", "muscl", "weno5"])
def test_slope_never_above_repose_past_the_onset_and_volume_kept(scheme):
    """Every archived profile past the onset: max|dh/dx| <= S (1 + 1e-3) (measured
    1 + 1.8e-6); the volume of `exner` with avalanches stays zero to round-off."""
    ev = past(50, scheme=scheme)
    dx = ev.x[1] - ev.x[0]
    assert max(after_onset(ev)) <= REPOSE * (1 + 1e-3)
    assert np.max(np.abs(ev.h.sum(axis=1) * dx)) < 1e-15
    assert ev.moved[-1] > 0.3  # the avalanches did move material (0.41 W^2 measured)
    before = ev.t < ev.onset
    assert np.all(ev.moved[before] == 0.0)
    assert np.all(np.diff(ev.moved) >= 0.0)


def test_the_first_regime_is_unchanged():
    """Up to the onset the run is the one that stops there, to round-off."""
    ev = past(50)
    first = evolve(
        HeapProblem(
            make_model("exner", THEORY),
            SCHEMES.get("weno5"),
            Grid.cells(2.0, 50),
            repose_slope=REPOSE,
            output_interval=0.05,
        )
    )
    assert ev.onset == first.t[-1]
    np.testing.assert_array_equal(ev.h[: first.t.size - 1], first.h[:-1])


def test_end_time_before_and_after_the_onset():
    early = past(50, t_end=0.1)
    assert (early.stop, math.isnan(early.onset)) == ("t_end", True)
    late = past(50, t_end=0.4)
    assert late.stop == "t_end" and late.t[-1] == 0.4 and late.onset < 0.4


def test_plan_view_on_a_field_the_same_across_gives_the_slices_final_shape():
    """Extruded (2.1): every row of the plan view's final shape is the slice's cone."""
    plan = evolve(
        HeapProblem(
            make_model("exner", Extruded(THEORY, 0.5)),
            SCHEMES.get("weno5"),
            Grid.cells((2.0, 0.5), (25, 8)),
            repose_slope=REPOSE,
            output_interval=0.05,
            past_repose=STEADY,
        )
    )
    assert plan.stop == "steady"
    assert np.max(np.abs(plan.h[-1] - REPOSE * (1 - plan.x)[None, :])) < CONE
    dx, dz = plan.x[1] - plan.x[0], plan.z[1] - plan.z[0]
    onward = plan.t >= plan.onset
    past_onset = [steepest_face_slope(h, (dz, dx)) for h in plan.h[onward]]
    assert max(past_onset) <= REPOSE * (1 + 1e-3)


def test_the_plan_view_archive_slope_stays_at_repose_past_the_onset():
    """square-15hz on potential3d (8 cells across W), `exner` on 16 x 16 plan cells to
    t~ = 0.4, past the onset: the archive's slope_max, the face gradient the avalanche holds
    (`heap/slope.py`), stays within S (1 + 1e-3) past the onset (measured 1 + 6e-7), where
    the cell-centred differences it replaced read 1.30 S on the same run (the cone's tip)."""
    scene = load_scene("square-15hz")
    scene = scene.replace(
        "heap", model="exner", plan_cells=16, regime="past-repose", t_end=0.4, output_interval=0.05
    )
    ds = run_heap(HeapProblem.of(scene, potential3d.bed_pressure(scene, cells_per_half_width=8)))
    after = ds["t"].values >= ds.attrs["t_onset"]
    assert ds.attrs["regime"] == "past-repose" and after.sum() >= 3
    assert float(ds["slope_max"][after].max()) <= ds.attrs["repose_slope"] * (1 + 1e-3)
    dx, dz = (float(ds[a][1] - ds[a][0]) for a in ("x", "z"))
    last = ds["h"].values[-1].T  # h[z, x]
    assert float(ds["slope_max"][-1]) == steepest_face_slope(last, (dz, dx))


def test_bad_options_are_refused():
    with pytest.raises(OptionError, match=r"'characteristics' computes each t~ from the flat"):
        past(25, scheme="characteristics")
    with pytest.raises(OptionError, match=r"repose slope -1.0: must be a positive number"):
        Relaxation(-1.0, (0.1,))
    with pytest.raises(OptionError, match=r"tolerance = 0.0, interval = 1.0: both must be"):
        SteadyShape(0.0, 1.0)


def test_a_steady_shape_never_reached_is_given_up_with_the_reason():
    """`paper-linear` keeps adding volume at the centre: no steady shape."""
    with pytest.raises(StabilityError, match=r"did not settle to max\|dh~\| < 0.0001 over"):
        evolve(
            HeapProblem(
                make_model("paper-linear", THEORY),
                SCHEMES.get("upwind"),
                Grid.cells(2.0, 25),
                repose_slope=REPOSE,
                past_repose=STEADY,
                output_interval=0.05,
            )
        )

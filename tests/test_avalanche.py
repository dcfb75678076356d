"""The regime past the repose slope (issue 13): the avalanche step (heap/avalanche.py) and the
two regimes of solve.grow, in a slice and in plan view.

Under (2.1) on [0, 2] with `exner` the fluid flux q = -(2/pi) sin(pi x/2)(e^{pi h/2} -
e^{-pi d/2}) points to the centre everywhere inside, so a steady shape needs the avalanche
flux to balance it at every face: the slope is the repose slope S everywhere, and with the
volume kept (zero) the final shape is the cone h = S (1 - x) exactly, whatever the grid, the
time step and the details of the pressure. That is the reference the tests below use.
"""

import itertools
import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from pipeline.bed import ModalField
from pipeline.errors import OptionError, StabilityError
from pipeline.heap import solve
from pipeline.heap.avalanche import (
    HALVINGS,
    NEWTON_ITERATIONS,
    RATE,
    RESIDUAL,
    Relaxation,
    _divergence,
)
from pipeline.heap.grid import Grid
from pipeline.heap.model import make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.slope import face_gradients, steepest_face_slope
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


class E1271e8(Relaxation):
    """The avalanche solve as it was at e1271e8 (before issue 25), the reference for the one
    that replaced it: damped semismooth Newton from h*, its Jacobian from 3^n products on
    cells coloured by index mod 3 per axis, then the continuation in nu dt by factors of 2,
    each stage 60 damped iterations passed on converged or not. (Its first try started from
    the last step's avalanche added to h*: a start only, for the same solve.)"""

    def _product(self, h, v):
        """d/de of div E(h + e v) at e = 0."""
        out = []
        for (n, t), (dn, dt) in zip(
            face_gradients(h, self.spacing), face_gradients(v, self.spacing), strict=True
        ):
            size = np.hypot(n, t)
            active = size > self.slope
            safe = np.where(active, size, 1.0)
            d = (1 - self.slope / safe) * dn + self.slope * n * (n * dn + t * dt) / safe**3
            out.append(np.where(active, d, 0.0))
        return _divergence(out, self.spacing)

    def coloured(self, h, lam):
        """I - lam dDiv/dh, column by column from one product per colour."""
        number = np.arange(h.size).reshape(h.shape)
        rows, cols, vals = [], [], []
        for colour in itertools.product(range(3), repeat=h.ndim):
            where = np.ix_(*(np.arange(c, s, 3) for c, s in zip(colour, h.shape, strict=True)))
            v = np.zeros(h.shape)
            v[where] = 1.0
            product = v - lam * self._product(h, v)
            centre = np.stack(np.meshgrid(*where, indexing="ij"), axis=-1).reshape(-1, h.ndim)
            for offset in itertools.product((-1, 0, 1), repeat=h.ndim):
                row = centre + np.array(offset)
                inside = np.all((row >= 0) & (row < np.array(h.shape)), axis=1)
                r, c = row[inside], centre[inside]
                rows.append(number[tuple(r.T)])
                cols.append(number[tuple(c.T)])
                vals.append(product[tuple(r.T)])
        size = h.size
        return sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), (size, size)
        )

    def _damped(self, h_star, h, lam, iterations, strict=True):
        floor = RESIDUAL + 32 * np.finfo(float).eps * self.slope * lam / min(self.spacing) ** 2
        r = self._residual(h_star, h, lam)
        size = float(np.max(np.abs(r)))
        for _ in range(iterations):
            if size <= floor:
                return h
            delta = spsolve(self.coloured(h, lam), r.ravel()).reshape(h.shape)
            for _ in range(30):
                trial, r_trial = h - delta, self._residual(h_star, h - delta, lam)
                if float(np.max(np.abs(r_trial))) < size:
                    break
                delta = 0.5 * delta
            h, r = trial, r_trial
            size = float(np.max(np.abs(r)))
        return h if size <= floor or not strict else None

    def _solve(self, h_star, lam, halvings=HALVINGS):
        if steepest_face_slope(h_star, self.spacing) <= self.slope:
            return h_star
        h = self._damped(h_star, h_star, lam, 40)
        if h is None:
            h, start = h_star, min(self.spacing) ** 2
            stages = max(2, math.ceil(math.log2(max(lam / start, 2.0))) + 1)
            for stage in np.geomspace(start, lam, stages):
                h = self._damped(h_star, h, float(stage), NEWTON_ITERATIONS, strict=False)
        relaxed = h_star + lam * _divergence(self.excess_flux(h), self.spacing)
        if steepest_face_slope(relaxed, self.spacing) <= self.slope * (1.0 + self.tolerance):
            return relaxed
        if halvings > 0:
            half = self._solve(h_star, 0.5 * lam, halvings - 1)
            return self._solve(half, 0.5 * lam, halvings - 1)
        return self._sweep(relaxed)


@pytest.mark.parametrize("spacing", [(0.05,), (0.1, 0.07)])
def test_the_jacobian_of_the_acting_faces_is_the_coloured_products(spacing):
    """The Jacobian assembled face by face equals e1271e8's, built from the Jacobian-vector
    products of the flux's own derivative, to round-off (1e-12 of its largest entry), on a
    rough surface with faces on both sides of S, in a slice and in plan view."""
    rng = np.random.default_rng(3)
    shape = (30,) if len(spacing) == 1 else (9, 11)
    h = np.cumsum(rng.normal(scale=0.03, size=shape), axis=-1) + rng.normal(scale=0.02, size=shape)
    relaxation = E1271e8(REPOSE, spacing)
    acting = sum(int(a.sum()) for a in relaxation.active_faces(h))
    assert 0 < acting < sum(a.size for a in relaxation.active_faces(h))
    new, old = (m.toarray() for m in (relaxation._jacobian(h, 3.0), relaxation.coloured(h, 3.0)))
    np.testing.assert_allclose(new, old, rtol=0, atol=1e-12 * np.max(np.abs(old)))


@pytest.mark.parametrize("spacing", [(0.05,), (0.1, 0.07)])
def test_the_line_search_residual_is_the_residual_at_the_trial(spacing):
    """The line search's trials (`Relaxation._along`, from the face gradients of h and of the
    step, on the faces that can reach S) give the residual of h - s delta, on a rough surface
    with faces on both sides of S, in a slice and in plan view: to the rounding of the face
    gradients, eps (|h| + |delta|) / d each, carried by lam / d into the residual (bound: 32
    times that: 1.1e-12 in plan view; measured 5.7e-14), where a face dropped that can act
    would leave an error of lam E / d. Along the step faces turn on (66 acting at s = 0, 74 at
    s = 1 in plan view): the restriction is exercised."""
    rng = np.random.default_rng(5)
    shape = (30,) if len(spacing) == 1 else (9, 11)
    h = np.cumsum(rng.normal(scale=0.03, size=shape), axis=-1) + rng.normal(scale=0.02, size=shape)
    h_star, delta, lam = (
        h + rng.normal(scale=0.01, size=shape),
        rng.normal(scale=0.02, size=shape),
        3.0,
    )
    relaxation = Relaxation(REPOSE, spacing)
    faces = relaxation._faces(face_gradients(h, spacing), None)
    along = relaxation._along(h_star, h, delta, lam, faces, face_gradients(delta, spacing))
    scale = np.max(np.abs(h)) + np.max(np.abs(delta))
    bound = 32 * np.finfo(float).eps * scale * lam / min(spacing) ** 2
    for s in (1.0, 0.5, 2.0**-5, 0.0):
        direct = relaxation._residual(h_star, h - s * delta, lam)
        assert np.max(np.abs(along(s) - direct)) <= bound
    acting = [sum(int(a.sum()) for a in relaxation.active_faces(h - s * delta)) for s in (0, 1)]
    assert acting[0] < acting[1]


def reference_run(monkeypatch, run):
    """`run()` with e1271e8's avalanche solve in place of today's."""
    with monkeypatch.context() as m:
        m.setattr(solve, "Relaxation", E1271e8)
        return run()


def floor(spacing: tuple[float, ...], dt: float) -> float:
    """The Newton solve's stopping residual at a step of dt [tau] (`Relaxation._newton`)."""
    return RESIDUAL + 32 * np.finfo(float).eps * REPOSE * RATE * dt / min(spacing) ** 2


def square_plan_view(cells: int, t_end: float):
    """square-15hz on potential3d (8 cells across W), `exner` on cells x cells in plan view."""
    scene = load_scene("square-15hz").replace(
        "heap",
        model="exner",
        plan_cells=cells,
        regime="past-repose",
        t_end=t_end,
        output_interval=0.05,
    )
    return evolve(HeapProblem.of(scene, potential3d.bed_pressure(scene, cells_per_half_width=8)))


@pytest.mark.parametrize("view", ["slice", "plan"])
def test_the_avalanche_step_is_e1271e8s_to_its_newton_tolerance(monkeypatch, view):
    """Today's avalanche solve against e1271e8's on a small case past the onset: the 1D cone
    of (2.1) on 50 cells to the steady shape, and square-15hz in plan view on 16 x 16 to
    t~ = 0.4 (potential3d). Both solves stop within the residual floor of `_newton`, and
    the relaxed heights h* + lam div E(h) lie within twice the residual of the exact step
    (|J^-1| <= 1: in a slice J is an M-matrix; assumed in plan view), so the two are 4
    floors apart a step at most, the floor taken at the longest step (the output interval,
    0.05): a bound of 1.7e-5 in the slice over 63 steps, 6.3e-8 in plan view over 9 (its
    cells 0.25 wide); measured 9.6e-10 and 9.9e-10. A step halved in one solve and not in the
    other moves the heights by 1e-3 or more (measured 2.5e-3 on square-15hz at 40 x 40)."""
    run = (lambda: past(50)) if view == "slice" else (lambda: square_plan_view(16, 0.4))
    new, old = run(), reference_run(monkeypatch, run)
    assert (new.stop, new.steps, new.onset) == (old.stop, old.steps, old.onset)
    np.testing.assert_array_equal(new.t, old.t)
    bound = 4 * floor(new.grid.array_spacing, 0.05) * new.steps
    assert np.max(np.abs(new.h - old.h)) <= bound


def test_a_slice_past_the_onset_needs_no_continuation(monkeypatch):
    """In a slice the first Newton iteration started from the faces within 10 % of S
    settles the acting set (module docstring of heap/avalanche.py): no step of the 1D cone
    falls to the continuation in nu dt, and the steps take 1.24 Newton steps (a Jacobian
    each) on average (measured: 78 for 63 steps)."""
    calls = {"newton_step": 0, "continuation": 0}
    for name in calls:
        method = getattr(Relaxation, f"_{name}")

        def counted(self, *args, _method=method, _name=name, **kwargs):
            calls[_name] += 1
            return _method(self, *args, **kwargs)

        monkeypatch.setattr(Relaxation, f"_{name}", counted)
    ev = past(50)
    assert calls["continuation"] == 0
    assert 0 < calls["newton_step"] <= 2 * ev.steps


@pytest.mark.parametrize("spacing", [(0.025,), (0.025, 0.025)])
def test_a_zero_step_leaves_the_relaxed_heights_as_they_are(spacing):
    """The first probe of a landing on the plate (`StepByStep.land`) is a step of dt = 0:
    on heights an avalanche step has relaxed it changes nothing, in a slice and in plan
    view (the continuation in nu dt has no stage to take there)."""
    x = (np.arange(24) + 0.5) * 0.025
    r = np.hypot(*np.meshgrid(x, x)) if len(spacing) == 2 else x
    relaxation = Relaxation(REPOSE, spacing)
    relaxed, _ = relaxation.relax(0.3 * np.exp(-((r / 0.2) ** 2) / 2), 0.01)
    again, moved = relaxation.relax(relaxed, 0.0)
    np.testing.assert_array_equal(again, relaxed)
    assert moved == 0.0

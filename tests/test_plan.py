"""The heap in plan view, the one solver on a grid of two axes: it is the slice's heap on a
field the same across, a constant state stays constant, `exner` keeps its volume, the quarter
domain's symmetry is exact, the schemes converge at their design orders to an exact solution,
the repose stop lands on |grad h| = tan(angle), and bad options are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline import theory
from pipeline.bed import BedPressure, ModalField, PlanField
from pipeline.errors import OptionError
from pipeline.heap.avalanche import RATE, RESIDUAL
from pipeline.heap.grid import Grid
from pipeline.heap.model import MODELS, make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.solve import evolve
from pipeline.heap.stop import SteadyShape
from tests.fields import Extruded

GRID_SCHEMES = [s.name for s in SCHEMES.values() if s.faces is not None]
REPOSE = math.tan(math.radians(17.0))
THEORY = ModalField.theory()


def plate_field(*, length: float = 4.0, breadth: float = 3.0, modes: int = 8) -> PlanField:
    """The harmonic extension of a plate-like suction: (2.1)'s cosine under the plate's
    quarter 0 <= x~, z~ <= 1, nothing beyond; a bed of depth 4/3 (square-15hz's D/W)."""
    x, z = np.linspace(0.0, length, 81), np.linspace(0.0, breadth, 61)
    px = np.where(x < 1.0, np.cos(0.5 * np.pi * x), 0.0)
    pz = np.where(z < 1.0, np.cos(0.5 * np.pi * z), 0.0)
    return PlanField.from_profile(
        x,
        z,
        np.outer(pz, px),
        length=length,
        breadth=breadth,
        depth=4 / 3,
        modes=modes,
        modes_z=modes,
    )


def plan_run(model: str, scheme: str, field, *, cells_x: int, cells_z: int, **options):
    return evolve(
        HeapProblem(
            make_model(model, field),
            SCHEMES.get(scheme),
            Grid.cells((field.length, field.breadth), (cells_x, cells_z)),
            **{"repose_slope": REPOSE, "output_interval": 0.02, **options},
        )
    )


# --- the slice as a special case ------------------------------------------------------------


@pytest.mark.parametrize("scheme", GRID_SCHEMES)
@pytest.mark.parametrize("model", list(MODELS))
def test_a_field_the_same_across_gives_the_slices_heap(model, scheme):
    """(2.1) taken across: every row of the plan-view heap is the slice's heap, every output
    time and the repose stop (1e-8 asked; the terms are the same, so it holds exactly)."""
    line = evolve(
        HeapProblem(
            make_model(model, THEORY),
            SCHEMES.get(scheme),
            Grid.cells(2.0, 40),
            repose_slope=REPOSE,
            output_interval=0.02,
        )
    )
    plan = plan_run(model, scheme, Extruded(THEORY, 1.5), cells_x=40, cells_z=9)
    assert plan.stop == line.stop == "repose"
    np.testing.assert_allclose(plan.t, line.t, rtol=0, atol=1e-12)
    assert plan.h.shape == (line.t.size, 9, 40)
    np.testing.assert_allclose(
        plan.h, np.broadcast_to(line.h[:, None, :], plan.h.shape), rtol=0, atol=1e-8
    )


def test_a_3d_extension_of_a_profile_the_same_across_gives_the_slices_heap():
    """Through the schema: a bed pressure p_s(z, x) = p_s(x) extended in 3D (its modes across
    vanish to round-off) grows the heap of its 2D extension, to 1e-8."""
    W, L, D, B = 0.0375, 0.15, 0.05, 0.1
    x, z = np.linspace(0.0, L, 161), np.linspace(0.0, B, 21)
    profile = np.where(x < W, np.cos(0.5 * np.pi * x / W), 0.0)
    bed = BedPressure("test", x, np.tile(profile, (z.size, 1)), 1.0, W, L, D, z=z, breadth=B)
    along, plan = bed.extension(modes=15), bed.extension(modes=15, modes_z=5)
    line = evolve(
        HeapProblem(
            make_model("exner", along),
            SCHEMES.get("weno5"),
            Grid.cells(along.length, 48),
            repose_slope=REPOSE,
            output_interval=0.02,
        )
    )
    grown = plan_run("exner", "weno5", plan, cells_x=48, cells_z=8)
    np.testing.assert_allclose(grown.t, line.t, rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        grown.h, np.broadcast_to(line.h[:, None, :], grown.h.shape), rtol=0, atol=1e-8
    )


class Level:
    """g = e^{y~}, the same everywhere across the bed: no horizontal flux, a uniform source."""

    length, breadth = 4.0, 3.0

    def __call__(self, x, z, y, *, dx: int = 0, dz: int = 0, dy: int = 0) -> np.ndarray:
        x, z, y = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, z, y)))
        return np.zeros(x.shape) if dx or dz else np.exp(y)


@pytest.mark.parametrize("scheme", GRID_SCHEMES)
@pytest.mark.parametrize("model", list(MODELS))
def test_a_constant_state_stays_constant(model, scheme):
    """On a field without horizontal variation the flat bed stays level in every cell, to the
    last bit, over both axes' flux sums and the four walls; it rises as its source says:
    not at all under `exner`, h~ = 2 t~/pi under `paper-linear`, faster under `paper`."""
    ev = plan_run(model, scheme, Level(), cells_x=16, cells_z=12, t_end=0.1, cfl=0.5)
    assert ev.steps > 1
    for h in ev.h:
        assert np.all(h == h.flat[0])
    rise = {"exner": 0.0, "paper-linear": 0.2 / np.pi}.get(model)
    if rise is None:
        assert ev.h[-1, 0, 0] > 0.2 / np.pi
    else:
        assert ev.h[-1, 0, 0] == pytest.approx(rise, rel=1e-12, abs=1e-300)


# --- conservation, symmetry, walls ----------------------------------------------------------


@pytest.mark.parametrize("scheme", GRID_SCHEMES)
def test_exner_keeps_its_volume_to_round_off(scheme):
    """Over 100+ steps under a plate-like 3D field the volume stays 0 (a flat start) to
    round-off of the heights it moves (measured: 4e-18 against 0.055 moved)."""
    ev = plan_run(
        "exner",
        scheme,
        plate_field(),
        cells_x=32,
        cells_z=24,
        t_end=0.07,
        cfl=0.01,
        output_interval=0.005,
    )
    assert ev.steps >= 100
    cell = math.prod(ev.grid.spacing)
    volume = ev.h.sum(axis=(1, 2)) * cell
    moved = np.abs(ev.h).sum(axis=(1, 2)) * cell
    assert moved[-1] > 1e-3
    assert np.max(np.abs(volume)) < 1e-15 * moved[-1]


@pytest.mark.parametrize("scheme", GRID_SCHEMES)
def test_nothing_crosses_the_walls(scheme):
    """The divergence of any heights under `exner` integrates to zero: the interior fluxes
    telescope and the four mirror walls carry none."""
    rng = np.random.default_rng(3)
    model = make_model("exner", plate_field())
    grid = Grid.cells((4.0, 3.0), (20, 15))
    h = 0.1 * rng.random(grid.shape)
    rate = SCHEMES.get(scheme).operator(model, grid, h)
    assert abs(rate.sum()) < 1e-14 * np.abs(rate).sum()


@pytest.mark.parametrize("scheme", GRID_SCHEMES)
@pytest.mark.parametrize("model", list(MODELS))
def test_a_field_symmetric_in_x_and_z_grows_a_symmetric_heap(model, scheme):
    """c_mn = c_nm on a square: h(x, z) = h(z, x) to round-off (the field's sums only differ
    in the order of the modes)."""
    field = plate_field(length=3.0, breadth=3.0, modes=6)
    m = np.rint(field.kx * 3.0 / np.pi).astype(int)
    n = np.rint(field.kz * 3.0 / np.pi).astype(int)
    index = {(a, b): i for i, (a, b) in enumerate(zip(m, n, strict=True))}
    mirrored = field.coefficients[[index[(b, a)] for a, b in zip(m, n, strict=True)]]
    symmetric = PlanField(
        3.0, 3.0, field.kx, field.kz, 0.5 * (field.coefficients + mirrored), field.depth
    )
    ev = plan_run(model, scheme, symmetric, cells_x=24, cells_z=24, t_end=0.05)
    assert np.max(np.abs(ev.h[-1])) > 1e-2
    np.testing.assert_allclose(ev.h, np.swapaxes(ev.h, 1, 2), rtol=0, atol=1e-13)


# --- accuracy -------------------------------------------------------------------------------

# g = cos(pi x/2) e^{pi y/2} + 1/2 cos(pi z/3) e^{pi y/3} on [0, 2] x [0, 3]: paper-linear's
# speeds are a_x(x), a_z(z), so h = h1(x, t) + h2(z, t) with each the slice's (2.12), scaled.
SEPARABLE = PlanField(
    2.0, 3.0, np.array([0.5 * np.pi, 0.0]), np.array([0.0, np.pi / 3]), np.array([1.0, 0.5])
)
# Grids (cells along x; dz = dx) in each scheme's asymptotic range at t~ = 0.2.
GRIDS = {"upwind": (25, 50, 100), "muscl": (25, 50, 100), "weno5": (32, 64, 128)}


def separable_exact(x: np.ndarray, z: np.ndarray, t: float) -> np.ndarray:
    """(2.12) along x, plus (2.12) across at xi = 2 z/3 and t' = (2/pi)(1/2)(pi/3) t = t/3."""
    return theory.heap_linear(x[None, :], t) + theory.heap_linear(2.0 * z[:, None] / 3.0, t / 3)


def test_every_grid_scheme_has_a_convergence_grid():
    assert set(GRIDS) == set(GRID_SCHEMES)


@pytest.mark.parametrize("name", GRID_SCHEMES)
def test_observed_order_matches_design_order(name):
    """Max error against the exact separable heap on three grids; the fitted slope within
    10 % of the design order. dt shrinks as dx^(p/q) (p the spatial order, q the stepper's),
    as in the slice's test, so that the time error never hides the spatial order."""
    scheme = SCHEMES.get(name)
    grids = np.array(GRIDS[name])
    errors = []
    for cells in grids:
        cfl = scheme.cfl * (grids[0] / cells) ** (scheme.order / len(scheme.stages) - 1)
        ev = plan_run(
            "paper-linear",
            name,
            SEPARABLE,
            cells_x=int(cells),
            cells_z=int(1.5 * cells),
            t_end=0.2,
            output_interval=0.2,
            cfl=cfl,
        )
        errors.append(np.max(np.abs(ev.h[-1] - separable_exact(ev.x, ev.z, 0.2))))
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0), errors
    order = np.polyfit(np.log(2.0 / grids), np.log(errors), 1)[0]
    assert abs(order - scheme.order) <= 0.1 * scheme.order, (order, errors)


@pytest.mark.parametrize("scheme", GRID_SCHEMES)
def test_the_repose_stop_lands_on_the_repose_slope(scheme):
    ev = plan_run("paper", scheme, plate_field(), cells_x=32, cells_z=24)
    spacing = ev.grid.array_spacing
    assert ev.stop == "repose"
    assert steepest_face_slope(ev.h[-1], spacing) == pytest.approx(REPOSE, abs=1e-10)
    assert steepest_face_slope(ev.h[-2], spacing) < REPOSE


# --- refusals -------------------------------------------------------------------------------


def test_bad_options_are_refused_naming_the_value():
    field = plate_field()
    with pytest.raises(OptionError, match=r"cells = 4: need at least 8 \(along x\)"):
        plan_run("exner", "weno5", field, cells_x=4, cells_z=16)
    with pytest.raises(OptionError, match=r"cells = 7: need at least 8 \(along z\)"):
        plan_run("exner", "weno5", field, cells_x=16, cells_z=7)
    with pytest.raises(OptionError, match=r"cfl = 1\.5 is past .*'muscl' \(0 < cfl <= 1:"):
        plan_run("exner", "muscl", field, cells_x=16, cells_z=16, cfl=1.5)
    with pytest.raises(OptionError, match="t_end = -1: must be a positive number"):
        plan_run("exner", "muscl", field, cells_x=16, cells_z=16, t_end=-1)
    with pytest.raises(OptionError, match=r"length along z = 0\.0: must be positive"):
        evolve(
            HeapProblem(
                make_model("exner", field),
                SCHEMES.get("weno5"),
                Grid.cells((4.0, 0.0), (16, 16)),
                repose_slope=REPOSE,
            )
        )
    with pytest.raises(OptionError, match="'exnr'; allowed: paper-linear, paper, exner"):
        make_model("exnr", field)
    with pytest.raises(OptionError, match="'characteristics' follows characteristics along one"):
        plan_run("exner", "characteristics", field, cells_x=16, cells_z=16)


# --- the field's height tables --------------------------------------------------------------


class DirectSum:
    """A plan field read point by point: the direct sum over its modes at every point, as
    every read was before the height tables (`pipeline.bed.GridTable`)."""

    def __init__(self, field: PlanField) -> None:
        self.field, self.length, self.breadth = field, field.length, field.breadth

    def __call__(self, x, z, y, **order) -> np.ndarray:
        return self.field(*np.broadcast_arrays(*(np.asarray(v, float) for v in (x, z, y))), **order)


def same_heaps(tables, direct, atol: float = 0.0) -> None:
    """The same steps and stop, times to 1e-12 and heights to 1e-12 of the largest (the fields
    agree to round-off, tests/test_bed.py; 1e-12 is the golden values' bound for the same
    arithmetic reordered), or to `atol` [W] where a solve's own tolerance is wider."""
    assert tables.stop == direct.stop and tables.steps == direct.steps
    np.testing.assert_allclose(tables.t, direct.t, rtol=1e-12, atol=0)
    scale = float(np.max(np.abs(direct.h)))
    np.testing.assert_allclose(tables.h, direct.h, rtol=0, atol=max(1e-12 * scale, atol))


@pytest.mark.parametrize("model", ["paper", "exner"])
def test_the_heap_on_the_height_tables_is_the_direct_sums(model):
    """The plan-view heap to the repose onset grown on the tables and on the direct sum."""
    same_heaps(
        *(
            plan_run(model, "weno5", f, cells_x=24, cells_z=18)
            for f in (plate_field(), DirectSum(plate_field()))
        )
    )


def test_past_the_onset_the_heap_on_the_height_tables_is_the_direct_sums():
    """Past the repose onset (exner and its avalanches, to t~ = 0.2, twice the onset):
    the same onset to 1e-12; after it each avalanche step is a Newton solve that stops within
    its residual floor, RESIDUAL + 32 eps S nu dt / d^2 (`avalanche.Relaxation._newton`), so
    two runs whose fluid steps differ by round-off may stop a floor apart on either side: the
    heights agree to 2 floors a step, dt at most the output interval."""
    past = SteadyShape(1e-3, 0.05)
    tables, direct = (
        plan_run("exner", "weno5", f, cells_x=12, cells_z=9, past_repose=past, t_end=0.2)
        for f in (plate_field(), DirectSum(plate_field()))
    )
    assert tables.onset < 0.15 and tables.t[-1] == 0.2
    assert tables.onset == pytest.approx(direct.onset, rel=1e-12, abs=0)
    d = min(tables.grid.spacing)
    floor = RESIDUAL + 32 * np.finfo(float).eps * REPOSE * RATE * 0.02 / d**2
    same_heaps(tables, direct, atol=2 * floor * tables.steps)

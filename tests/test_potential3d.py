"""The 3D potential tier: its wide-plate limit is the 2D tier, its symmetries are exact, its
grid convergence has the order the plate's edges allow, and bad grids are refused."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.sparse.linalg as sla

from pipeline import archive, theory, tiers
from pipeline.bed import BedPressure
from pipeline.errors import OptionError, SceneError
from pipeline.scene import Scene, load_scene
from pipeline.studies.convergence3d import convergence
from pipeline.tiers import Setting
from pipeline.tiers import potential3d as p3
from pipeline.tiers.potential import bed_pressure as bed_pressure_2d

SQUARE = load_scene("square-15hz")


def wide(scene: Scene, spans: float = 50.0) -> Scene:
    """The scene's plate `spans` W wide across, with the same margin past its side as past its
    end. Built with dataclasses.replace: the loader's range refuses a 1.9 m plate as a unit slip,
    and here it is the deliberate limit."""
    W, L = scene.plate.half_width, scene.tank.half_width
    span = spans * W
    return dataclasses.replace(
        scene,
        plate=dataclasses.replace(scene.plate, span=span),
        tank=dataclasses.replace(scene.tank, half_span=0.5 * span + (L - W)),
    )


def extrapolation_weight(faces: np.ndarray) -> float:
    """a in p(0) = p1 (1 + a) - a p2, the quadratic through the first two cell centres."""
    c = p3.Grid.centres(faces)
    return c[0] ** 2 / (c[1] ** 2 - c[0] ** 2)


def test_a_wide_plate_is_the_2d_slice():
    """Centreline 25 W from the plate's side (44 gaps H), the sideways escape is gone and the
    2D tier's projection must come back. Both discretisation errors are measured and small
    against the 1 % the issue asks: 3D at 24 cells 0.3 %, 2D at 128 cells 0.14 % above their
    extrapolated values (both converge from above, so their difference is smaller still)."""
    scene = wide(SQUARE)
    sol = p3.solve(scene, cells_per_half_width=24)
    two_d = bed_pressure_2d(scene, cells_per_half_width=128).attrs["projection_ratio"]
    assert p3.centreline_projection(scene, sol) == pytest.approx(two_d, rel=0.01)
    # the z direction is graded by the plate's own half-span: the wide plate costs few cells
    assert sol.cells < p3.solve(SQUARE, cells_per_half_width=24).cells


def test_the_bed_pressure_peaks_at_the_centre_and_falls_along_and_across():
    sol = p3.solve(SQUARE, cells_per_half_width=8)
    W, b = SQUARE.plate.half_width, 0.5 * SQUARE.plate.span
    along, across = sol.p_s[0, sol.x <= W], sol.p_s[sol.z <= b, 0]
    assert sol.p_s[0, 0] > 0.0  # suction (p_s > 0 is low pressure at the lowest plate point)
    assert np.all(np.diff(along) < 0.0)
    assert np.all(np.diff(across) < 0.0)


def test_square_plate_in_a_square_tank_is_symmetric_in_x_and_z():
    """The grid is the same in x and z, so the discrete solution is symmetric exactly; the
    iterative solve leaves an asymmetry bounded by its error |e| <= |r| / lambda_min(A),
    |r| = residual |b|, carried to the bed by the extrapolation weights (1 + 2a)."""
    scene = SQUARE
    assert scene.tank.half_span == scene.tank.half_width
    assert scene.plate.span == 2.0 * scene.plate.half_width
    n, tolerance = 8, 1e-10
    sol = p3.solve(scene, cells_per_half_width=n, tolerance=tolerance)
    g = p3.grid(scene, n)
    np.testing.assert_array_equal(g.xf, g.zf)
    matrix, rhs, _ = p3.assemble(scene, g)
    lam = sla.eigsh(matrix.tocsc(), k=1, sigma=0.0, which="LM", return_eigenvectors=False)[0]
    # the bed value and the two symmetry-plane values are each p1 (1 + a) - a p2
    weight = math.prod(1.0 + 2.0 * extrapolation_weight(f) for f in (g.yf, g.xf, g.zf))
    f = scene.forcing
    scale = scene.fluid.density * f.amplitude * (2.0 * math.pi * f.frequency) ** 2
    bound = 2.0 * weight * scale * sol.residual * np.linalg.norm(rhs) / lam
    asymmetry = np.abs(sol.p_s - sol.p_s.T).max()
    assert asymmetry <= bound
    assert sol.residual <= tolerance
    assert bound < 1e-6 * sol.p_s.max()  # the bound itself is tight enough to mean something


def test_grid_convergence_on_small_grids():
    """Nested grids 6, 12, 24 (each the last bisected). The scheme is second order for a
    smooth solution; the plate's edges are 270 degree wedges (phi ~ r^(2/3)), whose pollution
    limits a value on the bed to h^(4/3) asymptotically. The default grading toward the edges
    resolves them better on coarse grids: its observed order falls from about 1.8 toward 4/3
    as the grid is refined (measured up to 48 cells), so these grids are not yet in the
    asymptotic range. What holds: monotone convergence, an order between 4/3 and 2 (10 %
    either side), errors shrinking by 2^p per halving as Richardson's formula implies."""
    study = convergence(SQUARE, (6, 12, 24), repeats=1)
    order = study.attrs["observed_order"]
    assert 0.9 * p3.EDGE_ORDER <= order <= 1.1 * p3.DESIGN_ORDER
    assert np.all(np.diff(study["projection_ratio"].values) < 0.0)
    error = np.abs(study["error"].values)
    assert error[-2] / error[-1] == pytest.approx(2.0**order, rel=1e-9)
    assert np.all(np.diff(error) < 0.0)


def test_grading_by_one_reaches_the_edge_limited_order(monkeypatch):
    """With a mild grading (cell size doubling one W from an edge) the same small grids are in
    the asymptotic range, and the order is the plate edge's 2 lambda = 4/3 within 10 %."""
    monkeypatch.setattr(p3, "GROWTH", 1.0)
    study = convergence(SQUARE, (6, 12, 24), repeats=1)
    assert study.attrs["observed_order"] == pytest.approx(p3.EDGE_ORDER, rel=0.1)


@pytest.mark.parametrize("cells", [3, 0, 8.0])
def test_too_few_cells_are_refused(cells):
    with pytest.raises(OptionError, match=rf"cells_per_half_width = {cells!r}: need a whole"):
        p3.solve(SQUARE, cells_per_half_width=cells)


def test_convergence_needs_three_ascending_grids():
    with pytest.raises(OptionError, match=r"grids = \(16, 8, 32\): need at least three"):
        convergence(SQUARE, (16, 8, 32))


def test_the_tier_writes_the_schema_with_its_attributes(tmp_path):
    tier = tiers.get("potential3d")
    assert (tier.rung, tier.dims, tier.archive) == (2, 3, "pressure-potential3d.nc")
    bed = tier.compute(SQUARE, Setting("potential3d", 8), folder=None)
    assert bed.p_s.shape == (bed.z.size, bed.x.size)
    assert bed.z[0] == 0.0 and bed.x[0] == 0.0
    a = bed.attrs
    for key in ("p0_pa", "phase_lag_rad", "harmonic_residual", "cells", "scene"):
        assert key in a
    assert a["projection_ratio"] == pytest.approx(bed.projection(), rel=1e-12)
    assert a["tank_half_span_m"] == SQUARE.tank.half_span
    assert a["plate_half_span_m"] == 0.5 * SQUARE.plate.span
    np.testing.assert_allclose(bed.extra["p_theory"], theory.in_phase(SQUARE, bed.x))
    ((step, value),) = tier.decomposition(bed)
    assert "past the plate's sides" in step and value == a["projection_ratio"]
    ds = bed.to_dataset()
    assert ds["p_s"].dims == ("z", "x")
    m = tier.measure(SQUARE, Setting("potential3d", 8), tmp_path, x=None, ranks=1, repeats=1)
    np.testing.assert_allclose(m.p_s, bed.p_s[0], rtol=1e-6)


def test_the_archive_round_trips(tmp_path):
    bed = p3.bed_pressure(SQUARE, cells_per_half_width=6)
    path = archive.write(bed.to_dataset(), tmp_path / "pressure-potential3d.nc")
    back = BedPressure.from_dataset(archive.read(path))
    np.testing.assert_array_equal(back.z, bed.z)
    np.testing.assert_array_equal(back.p_s, bed.p_s)
    assert back.projection() == bed.attrs["projection_ratio"]
    back.check(SQUARE)


def test_across_a_long_plate_the_slice_across_comes_closer_than_the_slice_along():
    """Under the 3.5 x 17.5 cm plate the water escapes sideways: the 2D slice across the
    plate (the scene turned) is nearer the 3D centre pressure than the slice along it."""
    from pipeline.tiers import potential

    scene = load_scene("rigid-long-30hz")
    turned = scene.turned()
    assert (turned.plate.half_width, turned.plate.span) == (0.0175, 0.175)
    assert (turned.tank.half_width, turned.tank.half_span) == (0.18, 0.25)
    solid = p3.bed_pressure(scene).p_s[0, 0]
    along = potential.bed_pressure(scene).p_s[0]
    across = potential.bed_pressure(turned).p_s[0]
    assert abs(across / solid - 1) < abs(along / solid - 1)
    with pytest.raises(SceneError, match=r"only a rigid plate can be turned"):
        load_scene("flexible-60hz").turned()


def test_the_plan_view_heap_grows_on_the_scenes_grid():
    """[heap] plan_cells along x, the same spacing across: the archive's h(t, x, z)."""
    from pipeline.heap.problem import HeapProblem
    from pipeline.heap.run import run_heap

    scene = load_scene("rigid-long-30hz").replace("heap", plan_cells=24)
    ds = run_heap(HeapProblem.of(scene, p3.bed_pressure(scene, cells_per_half_width=8)))
    across = round(24 * scene.tank.half_span / scene.tank.half_width)
    assert ds["h"].dims == ("t", "x", "z") and ds["h"].shape[1:] == (24, across)
    assert ds.attrs["cells"] == 24 and ds.attrs["cells_z"] == across
    assert ds.attrs["stop"] == "repose"


def test_a_plate_velocity_the_same_across_the_span_is_the_beams_extruded():
    """The plate's velocity is v(x, z); the beam's shape gives w(x) at every z, by the same
    arithmetic as before the plate FEM (so today's values are unchanged bit for bit)."""
    from pipeline import plate

    scene = load_scene("flexible-90hz").replace("plate", model="beam")
    g = p3.grid(scene, 8)
    w = plate.deflection(scene, p3.Grid.centres(g.xf)) / scene.forcing.amplitude
    extruded = np.repeat(w[:, None], g.zf.size - 1, axis=1)
    _, rhs, _ = p3.assemble(scene, g)
    _, given, _ = p3.assemble(scene, g, velocity=extruded)
    np.testing.assert_array_equal(rhs, given)


def test_the_added_mass_is_symmetric_positive_and_quadratic_in_the_shapes():
    """M_a = rho (B^T A^-1 B + face terms) for shapes 1, x/W and 2: symmetric to the solves'
    tolerance, positive definite on independent shapes, and M(2, 2) = 4 M(1, 1),
    M(1, 2) = 2 M(1, 1) (linear solves: exact but for the CG residual, 1e-6)."""
    scene = load_scene("flexible-90hz")
    W = scene.plate.half_width

    def shapes(x, z):
        x, z = np.broadcast_arrays(x, z)
        return np.array([np.ones_like(x), x / W, 2.0 * np.ones_like(x)])

    m = p3.added_mass(scene, shapes, cells_per_half_width=6)
    np.testing.assert_array_equal(m, m.T)
    assert np.linalg.eigvalsh(m[:2, :2]).min() > 0.0
    assert m[2, 2] == pytest.approx(4.0 * m[0, 0], rel=1e-5)
    assert m[0, 2] == pytest.approx(2.0 * m[0, 0], rel=1e-5)

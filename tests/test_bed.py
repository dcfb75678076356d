"""The bed-pressure schema: archives round-trip, a 3D field has a centreline, and what a
profile implies (its projection on (2.1)'s mode, its harmonic extension) is computed once."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from pipeline import archive, bed, theory
from pipeline.bed import (
    TERMS_MAX,
    BedPressure,
    ModalField,
    PlanField,
    _vertical,
    modes_across,
    modes_for,
    vertical_series,
)
from pipeline.errors import OptionError
from pipeline.foam import bedfit
from pipeline.scene import load_scene
from pipeline.tiers import potential

SQUARE = load_scene("square-15hz")
SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
W, L, D = SQUARE.plate.half_width, SQUARE.tank.half_width, SQUARE.tank.bed_depth
P0 = theory.pressure_amplitude(SQUARE)


def cosine(z: np.ndarray | None = None) -> BedPressure:
    """(2.1)'s profile on [0, L] with 0 and W as nodes; in 3D scaled by 1 + (z/W)^2."""
    x = np.linspace(0.0, L, 161)
    p = P0 * np.cos(0.5 * np.pi * x / W)
    if z is not None:
        p = p[None, :] * (1.0 + (z[:, None] / W) ** 2)
    return BedPressure("test", x, p, P0, W, L, D, z=z, attrs={"projection_ratio": 1.0})


@pytest.mark.parametrize("source", ["potential", "foam"])
def test_every_archive_reads_into_the_schema_and_back(tmp_path, source):
    if source == "potential":
        ds = potential.bed_pressure(SQUARE).to_dataset()
    else:
        ds = bedfit.extract(SQUARE, SAMPLE).assign_attrs(tier="foam")
    bed = BedPressure.from_dataset(ds)
    xr.testing.assert_identical(bed.to_dataset(), ds)
    again = BedPressure.from_dataset(archive.read(archive.write(ds, tmp_path / "p.nc")))
    xr.testing.assert_identical(again.to_dataset(), archive.conform(ds))  # CF attributes added
    assert bed.dims == 2 and bed.centreline() is bed
    assert bed.projection() == ds.attrs["projection_ratio"]
    assert (bed.interior is not None) == (source == "foam")


def test_a_3d_field_round_trips_and_its_centreline_is_the_slice_z_0(tmp_path):
    z = np.array([0.0, 0.25 * W, 0.5 * W])
    bed = cosine(z)
    ds = bed.to_dataset()
    assert ds["p_s"].dims == ("z", "x") and ds["z"].attrs["units"] == "m"
    back = BedPressure.from_dataset(archive.read(archive.write(ds, tmp_path / "p3.nc")))
    assert back.dims == 3
    np.testing.assert_array_equal(back.p_s, bed.p_s)
    line = back.centreline()
    assert line.dims == 2
    np.testing.assert_array_equal(line.p_s, bed.p_s[0])
    # (2.1) itself projects on its own mode to round-off when 0 and W are nodes
    assert back.projection() == pytest.approx(1.0, abs=1e-14)


def test_the_extension_of_a_single_mode_is_that_mode():
    """cos(pi x / L) is the first mode of the tank's series: the extension holds it alone, with
    the decay cosh(k (y + D)) / cosh(k D) to the impermeable floor."""
    x = np.linspace(0.0, L, 201)
    bed = BedPressure("test", x, P0 * np.cos(np.pi * x / L), P0, W, L, D)
    field = bed.extension(modes=modes_for(SQUARE))
    k = np.pi * W / L
    assert field.coefficients[0] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(field.coefficients[1:], 0.0, atol=1e-12)
    exact = ModalField(L / W, np.array([k]), np.array([1.0]), depth=D / W)
    y = -np.linspace(0.0, D / W, 7)
    np.testing.assert_allclose(field(0.3, y), exact(0.3, y), atol=1e-12)
    column = bed.extension_column(0.0, -y * W, modes=modes_for(SQUARE))
    want = P0 * np.cosh(k * (y + D / W)) / math.cosh(k * D / W)
    np.testing.assert_allclose(column, want, rtol=1e-12)


def test_a_bed_pressure_of_other_dimensions_is_refused():
    other = SQUARE.replace("tank", bed_depth=0.08)
    with pytest.raises(OptionError, match=r"bed_depth_m = 0\.05, scene 'square-15hz' has 0\.08"):
        cosine().check(other)


def test_an_archive_without_its_geometry_is_refused():
    ds = cosine().to_dataset()
    del ds.attrs["p0_pa"]
    with pytest.raises(OptionError, match="lacks the attribute 'p0_pa'"):
        BedPressure.from_dataset(ds)


# --- the 3D harmonic extension (PlanField) ---------------------------------------------------

B = 0.12  # half-span [m] of the test fields (not L, so that x and z are told apart)


def plan(p_s, x: np.ndarray, z: np.ndarray) -> BedPressure:
    return BedPressure("test", x, p_s, P0, W, L, D, z=z, breadth=B)


def test_the_3d_extension_of_a_single_mode_is_that_mode_with_its_decay():
    """cos(2 pi x/L) cos(pi z/B) is the mode (2, 1): the fit holds it alone, decaying as
    cosh(k (y + D))/cosh(k D) with k = sqrt((2 pi/L)^2 + (pi/B)^2) (lengths in W)."""
    x, z = np.linspace(0.0, L, 121), np.linspace(0.0, B, 61)
    mode = np.cos(np.pi * z[:, None] / B) * np.cos(2 * np.pi * x[None, :] / L)
    field = plan(P0 * mode, x, z).extension(modes=modes_for(SQUARE), modes_z=8)
    assert isinstance(field, PlanField)
    big = np.abs(field.coefficients) > 1e-12
    assert big.sum() == 1
    assert field.kx[big][0] == pytest.approx(2 * np.pi * W / L, rel=1e-14)
    assert field.kz[big][0] == pytest.approx(np.pi * W / B, rel=1e-14)
    assert field.coefficients[big][0] == pytest.approx(1.0, abs=1e-12)
    k = math.hypot(2 * np.pi * W / L, np.pi * W / B)
    y = -np.linspace(0.0, D / W, 7)
    xs, zs = 0.3, 0.7
    want = math.cos(2 * np.pi * W / L * xs) * math.cos(np.pi * W / B * zs)
    want = want * np.cosh(k * (y + D / W)) / math.cosh(k * D / W)
    np.testing.assert_allclose(field(xs, zs, y), want, atol=1e-12)
    column = plan(P0 * mode, x, z).extension_column(0.0, -y * W, modes=modes_for(SQUARE), modes_z=8)
    np.testing.assert_allclose(column, P0 * np.cosh(k * (y + D / W)) / math.cosh(k * D / W))


def test_a_z_independent_surface_extends_as_the_1d_profile():
    """p_s(z, x) = p_s(x): the 3D field and its column equal the 2D extension's to round-off,
    every derivative along x and y, and nothing varies across."""
    x, z = np.linspace(0.0, L, 161), np.linspace(0.0, B, 41)
    profile = P0 * (np.cos(0.5 * np.pi * x / W) + 0.3 * np.cos(3 * np.pi * x / L) ** 3)
    bed = plan(np.tile(profile, (z.size, 1)), x, z)
    modes = modes_for(SQUARE)
    field_2d = bed.extension(modes=modes)  # no modes across: the centreline's 2D field, as before
    field = bed.extension(modes=modes, modes_z=6)
    assert isinstance(field_2d, ModalField) and isinstance(field, PlanField)
    xs = np.linspace(0.0, L / W, 23)[None, :]
    ys = -np.linspace(0.0, D / W, 9)[:, None]
    zs = np.full_like(xs * ys, 0.83)
    for dx in (0, 1, 2):
        for dy in (1, 0, -1, -2):
            got = field(xs, zs, ys, dx=dx, dy=dy)
            np.testing.assert_allclose(got, field_2d(xs, ys, dx=dx, dy=dy), rtol=0, atol=1e-12)
            np.testing.assert_allclose(field(xs, zs, ys, dx=dx, dz=1, dy=dy), 0.0, atol=1e-12)
    column = bed.extension_column(0.0, -ys[:, 0] * W, modes=modes, modes_z=6)
    np.testing.assert_allclose(column, bed.extension_column(0.0, -ys[:, 0] * W, modes=modes))


def test_a_random_plan_field_solves_laplace():
    """g_xx + g_zz + g_yy = 0 by fourth-order finite differences (step 2e-3: truncation and
    round-off both ~1e-10 of g_xx), and the derivatives the field reports agree with
    differences of its values."""
    rng = np.random.default_rng(7)
    m, n = np.meshgrid(np.arange(5), np.arange(4), indexing="ij")
    keep = (m + n > 0).ravel()
    Lx, Lz, Dd = 4.0, 3.0, 1.3
    field = PlanField(
        Lx,
        Lz,
        (m.ravel() * np.pi / Lx)[keep],
        (n.ravel() * np.pi / Lz)[keep],
        rng.normal(size=keep.sum()),
        Dd,
    )
    x, z, y = rng.uniform(0, Lx, 20), rng.uniform(0, Lz, 20), rng.uniform(-Dd, 0, 20)
    s = 2e-3

    def second(shift: tuple[float, float, float]) -> np.ndarray:
        def at(a: float) -> np.ndarray:
            return field(x + a * shift[0], z + a * shift[1], y + a * shift[2])

        return (-at(2 * s) + 16 * at(s) - 30 * at(0) + 16 * at(-s) - at(-2 * s)) / (12 * s**2)

    laplacian = second((1, 0, 0)) + second((0, 1, 0)) + second((0, 0, 1))
    scale = np.max(np.abs(second((1, 0, 0))))
    assert np.max(np.abs(laplacian)) < 1e-8 * scale
    np.testing.assert_allclose(second((1, 0, 0)), field(x, z, y, dx=2), atol=1e-8 * scale)
    np.testing.assert_allclose(second((0, 1, 0)), field(x, z, y, dz=2), atol=1e-8 * scale)
    # the horizontal Laplacian the field reports is minus g_yy, and the column integral
    # differentiates back to g and vanishes at the floor, where no fluid crosses (g_y = 0)
    horizontal = field(x, z, y, dx=2) + field(x, z, y, dz=2)
    np.testing.assert_allclose(horizontal, -second((0, 0, 1)), atol=1e-8 * scale)
    integral = (field(x, z, y + s, dy=-1) - field(x, z, y - s, dy=-1)) / (2 * s)
    g = field(x, z, y)
    np.testing.assert_allclose(integral, g, rtol=0, atol=1e-5 * np.max(np.abs(g)))
    np.testing.assert_allclose(field(x, z, np.full_like(y, -Dd), dy=-1), 0.0, atol=1e-14)
    np.testing.assert_allclose(field(x, z, np.full_like(y, -Dd), dy=1), 0.0, atol=1e-13)


def test_a_3d_archive_carries_its_breadth_and_the_scene_checks_it(tmp_path):
    x, z = np.linspace(0.0, L, 41), np.linspace(0.0, B, 11)
    bed = plan(P0 * np.ones((z.size, x.size)), x, z)
    ds = bed.to_dataset()
    assert ds.attrs["tank_half_span_m"] == B
    back = BedPressure.from_dataset(archive.read(archive.write(ds, tmp_path / "p.nc")))
    assert back.breadth == B
    xr.testing.assert_identical(back.to_dataset(), archive.conform(ds))  # CF attributes added
    assert "tank_half_span_m" not in cosine().to_dataset().attrs  # 2D archives unchanged
    if hasattr(SQUARE.tank, "half_span"):
        other = SQUARE.replace("tank", half_span=2 * B)
        with pytest.raises(OptionError, match=r"tank_half_span_m = 0\.12"):
            bed.check(other)


def test_a_3d_extension_refuses_what_it_cannot_do():
    x, z = np.linspace(0.0, L, 41), np.linspace(0.0, B, 11)
    bed = plan(P0 * np.ones((z.size, x.size)), x, z)
    with pytest.raises(OptionError, match=r"modes_z = 6: need 1 <= modes_z <= 5 for 11 points"):
        PlanField.from_profile(
            x / W, z / W, bed.p_s / P0, length=L / W, breadth=B / W, depth=D / W, modes=4, modes_z=6
        )
    with pytest.raises(OptionError, match="needs the breadth across"):
        replace(bed, breadth=None).extension(modes=4, modes_z=2)
    with pytest.raises(OptionError, match="modes_z = 2: a 2D bed pressure has no modes across"):
        cosine().extension(modes=4, modes_z=2)
    if not hasattr(SQUARE.tank, "half_span"):  # until the scene key lands
        with pytest.raises(OptionError, match=r"no tank\.half_span; give the breadth"):
            modes_across(SQUARE)
    assert modes_across(SQUARE, breadth=0.15) == math.ceil(2 * 0.15 / SQUARE.gap.height)


def test_a_plan_field_on_a_tensor_grid_equals_its_pointwise_values():
    """The tables-per-axis evaluation (x along one axis, z the other, y on the grid or
    constant) is the pointwise sum, every derivative, both orientations."""
    rng = np.random.default_rng(11)
    m, n = np.meshgrid(np.arange(6), np.arange(5), indexing="ij")
    keep = (m + n > 0).ravel()
    field = PlanField(
        4.0,
        3.0,
        (m.ravel() * np.pi / 4)[keep],
        (n.ravel() * np.pi / 3)[keep],
        rng.normal(size=keep.sum()),
        1.3,
    )
    x, z = rng.uniform(0, 4, 13), rng.uniform(0, 3, 9)
    heights = 0.2 * rng.random((9, 13)) - 0.1
    X, Z = np.meshgrid(x, z)
    for y in (heights, np.full((9, 13), -0.4)):
        for d in ({}, {"dx": 1}, {"dz": 2}, {"dx": 2, "dz": 1}):
            for dy in (1, 0, -1, -2):
                pointwise = field(X.ravel(), Z.ravel(), y.ravel(), dy=dy, **d).reshape(9, 13)
                rows = field(x[None, :], z[:, None], y, dy=dy, **d)
                cols = field(x[:, None], z[None, :], y.T, dy=dy, **d)
                np.testing.assert_allclose(rows, pointwise, rtol=1e-13, atol=1e-13)
                np.testing.assert_allclose(cols, pointwise.T, rtol=1e-13, atol=1e-13)


def test_the_rows_inside_the_bed_are_the_column_where_they_cross():
    """extension_rows and extension_column are one field: at the column's x (and z) they agree."""
    x = np.linspace(0.0, L, 201)
    bed = BedPressure("test", x, P0 * np.cos(np.pi * x / L) + 0.3 * P0, P0, W, L, D)
    heights = -np.array([0.125, 0.5]) * D
    rows = bed.extension_rows(heights, modes=modes_for(SQUARE))
    column = bed.extension_column(0.0, -heights, modes=modes_for(SQUARE))
    np.testing.assert_allclose(rows[:, 0], column, rtol=1e-13)
    z = np.linspace(0.0, B, 31)
    solid = plan(np.outer(1.0 + 0.5 * np.cos(np.pi * z / B), bed.p_s), x, z)
    rows = solid.extension_rows(heights, modes=8, modes_z=4)
    column = solid.extension_column(0.0, -heights, modes=8, modes_z=4)
    assert rows.shape == (2, z.size, x.size)
    np.testing.assert_allclose(rows[:, 0, 0], column, rtol=1e-13)


# --- the field read at the heap's heights: Chebyshev tables in height ------------------------


def random_plan_field(depth: float, seed: int = 3) -> PlanField:
    """A plan field of 6 x 5 modes up to k = 7.9 (square-15hz's plan field reaches 16.7)."""
    rng = np.random.default_rng(seed)
    m, n = np.meshgrid(np.arange(6), np.arange(5), indexing="ij")
    keep = (m + n > 0).ravel()
    kx, kz = (m.ravel() * np.pi / 2.0)[keep], (n.ravel() * np.pi / 1.5)[keep]
    return PlanField(4.0, 3.0, kx, kz, rng.normal(size=keep.sum()), depth)


@pytest.mark.parametrize("depth", [1.3, math.inf])
@pytest.mark.parametrize("dy", [1, 0, -1, -2])
@pytest.mark.parametrize("k", [0.8, 5.0, 16.7])
def test_a_modes_series_drops_what_its_bound_says(k, dy, depth):
    """The Chebyshev series of one mode's vertical factor on a height panel, cut after N terms,
    misses the factor by no more than the bound (`vertical_series`), and by no less than a
    quarter of it: the bound is neither wrong nor idle. Rounding of the sum: 64 eps of the
    factor."""
    kk = np.array([k])
    for low in (-0.25, 0.25, -0.875):
        high = low + 0.5
        series, largest, dropped = vertical_series(kk, depth, dy, low, high)
        t = np.linspace(-1.0, 1.0, 401)
        exact = _vertical(low + 0.5 * (high - low) * (t + 1.0), kk, depth, dy)[:, 0]
        rounding = 64 * np.finfo(float).eps * largest[0]
        assert np.max(np.abs(exact)) <= largest[0] * (1 + 1e-15)
        for terms in range(1, TERMS_MAX + 1):
            cut = np.polynomial.chebyshev.chebval(t, series[:terms, 0])
            miss, bound = np.max(np.abs(cut - exact)), dropped[terms, 0] * largest[0]
            assert miss <= bound + rounding, (terms, miss, bound)
            if 1e3 * rounding < bound < np.inf:
                assert miss >= 0.25 * bound, (terms, miss, bound)


@pytest.mark.parametrize("depth", [1.3, math.inf])
def test_a_plan_field_read_at_heights_is_its_direct_sum(depth):
    """On a tensor grid the field at varying heights comes from the height tables; at every
    derivative, heights across five panels, it is the direct sum over the modes to round-off:
    (Q + TERMS_MAX^2) eps of the largest sum of |terms| (Q modes summed, Clenshaw's recurrence of
    up to TERMS_MAX terms, the series' truncation below eps by construction)."""
    field = random_plan_field(depth)
    rng = np.random.default_rng(5)
    x, z = rng.uniform(0, 4, 17), rng.uniform(0, 3, 11)
    X, Z = np.meshgrid(x, z)
    heights = rng.uniform(-1.2, 1.2, X.shape)
    heights[0, :3] = [-0.25, 0.25, 0.75]  # on panel boundaries
    k, c = field.wavenumbers, field.coefficients
    tolerance = (k.size + TERMS_MAX**2) * np.finfo(float).eps
    for d in ({}, {"dx": 1}, {"dz": 1}, {"dx": 2}, {"dz": 2}):
        along = np.abs(np.cos(np.multiply.outer(X, field.kx))) * field.kx ** d.get("dx", 0)
        across = np.abs(np.cos(np.multiply.outer(Z, field.kz))) * field.kz ** d.get("dz", 0)
        for dy in (1, 0, -1, -2):
            terms = along * across * np.abs(c * _vertical(heights, k, depth, dy))
            scale = float(np.max(np.sum(terms, axis=-1)))
            direct = field(X.ravel(), Z.ravel(), heights.ravel(), dy=dy, **d).reshape(X.shape)
            rows = field(x[None, :], z[:, None], heights, dy=dy, **d)
            cols = field(x[:, None], z[None, :], heights.T, dy=dy, **d)
            np.testing.assert_allclose(rows, direct, rtol=0, atol=tolerance * scale)
            np.testing.assert_allclose(cols, direct.T, rtol=0, atol=tolerance * scale)
            kept = rows.copy()
            rows[:] = 0.0  # a caller's changes reach no table
            np.testing.assert_array_equal(field(x[None, :], z[:, None], heights, dy=dy, **d), kept)
        level = np.full(X.shape, -0.4)  # a constant level: one matrix product, kept
        direct = field(X.ravel(), Z.ravel(), level.ravel(), dx=1).reshape(X.shape)
        for _ in range(2):
            read = field(x[None, :], z[:, None], level, dx=1)
            np.testing.assert_allclose(read, direct, rtol=1e-13, atol=1e-13)
            read[:] = 0.0


def test_heights_past_the_tables_reach_are_summed_directly():
    """A blown-up step's heights (NaN, or spread over more than SPAN panels) are summed over
    the modes, so the run's own checks see what the direct sum gives: NaN where the height
    is, the field elsewhere."""
    field = random_plan_field(1.3)
    x, z = np.linspace(0, 4, 9), np.linspace(0, 3, 7)
    X, Z = np.meshgrid(x, z)
    heights = np.full(X.shape, 0.1)
    heights[2, 3], heights[4, 5] = np.nan, 30.0
    direct = field(X.ravel(), Z.ravel(), heights.ravel(), dx=1).reshape(X.shape)
    read = field(x[None, :], z[:, None], heights, dx=1)
    assert np.isnan(read[2, 3]) and np.isnan(direct[2, 3])
    fine = ~np.isnan(direct)
    np.testing.assert_allclose(read[fine], direct[fine], rtol=1e-13, atol=0)


def test_reads_past_the_tables_budget_are_summed_directly(monkeypatch):
    """A field whose tables would outgrow TABLE_BYTES reads the heights by the direct sum,
    and reads the same values."""
    field = random_plan_field(1.3)
    x, z = np.linspace(0, 4, 9), np.linspace(0, 3, 7)
    X, Z = np.meshgrid(x, z)
    heights = np.random.default_rng(2).uniform(-0.3, 0.6, X.shape)
    direct = field(X.ravel(), Z.ravel(), heights.ravel(), dz=1).reshape(X.shape)
    monkeypatch.setattr(bed, "TABLE_BYTES", 0)
    read = field(x[None, :], z[:, None], heights, dz=1)
    assert not any(grid.panels for grid in field._grids.values())
    np.testing.assert_allclose(read, direct, rtol=1e-13, atol=1e-13 * np.max(np.abs(direct)))

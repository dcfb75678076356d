"""The bed pressure every tier produces and every consumer reads (docs/design.md, "Bed pressure
analysis", "Heap model" and "Three dimensions").

A `BedPressure` is the in-phase amplitude p_s of the pressure the bed feels, coefficient of
sin(2 pi f t) with the plate displacement A sin(2 pi f t) (the largest suction is -p_s, at the
plate's lowest point), on the bed surface y = 0:

    p_s(x)      [Pa] for a 2D slice along the plate, x [m] from the plate centre;
    p_s(z, x)   [Pa] in three dimensions, z [m] across the plate (z = 0: the centreline).

Beside it: the quadrature part p_c, the field sampled inside the bed where a tier samples it,
an exact bed field where a tier knows one (eq. 2.1, the paper's closed forms), the scalar
attributes of its archive, and the tier's own further variables (time series, columns, the
periodic-array solution), carried into the archive unchanged.

What every tier's profile implies lives here, not in one tier's module:
- the projection on the mode of (2.1), Pi = (2/W) int_0^W p_s cos(pi x/2W) dx / P0;
- the centreline of a 3D field;
- the harmonic extension into the bed, the dimensionless field g = p_s/P0 continued by
  Laplace's equation down to an impermeable floor (`ModalField` along a slice, `PlanField`
  under the plan view of a 3D field).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from dataclasses import field as member
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import OptionError
from pipeline.scene import Scene

Array = NDArray[np.float64]
MIN_MODES = 4
SAMPLES_PER_MODE = 4  # a 3D surface series is fitted on at least this many samples per mode


def projection_ratio(x: ArrayLike, p_s: ArrayLike, W: float, P0: float) -> float:
    """Pi = (2/W) int_0^W p_s(x) cos(pi x / 2W) dx / P0 [-]: p_s projected on the mode of (2.1).

    x [m] ascending, p_s [Pa] at x, W the plate half-width [m], P0 the amplitude of (2.1) [Pa];
    any consistent length and pressure units do. Trapezoidal rule on the samples in [0, W], with
    p_s interpolated linearly at x = W and held constant from the first sample back to x = 0
    (sampled profiles start 1e-6 m off the symmetry plane, where dp_s/dx = 0). The trapezoidal
    rule is the exact integral of the linear interpolant, which is what cell-point sampling
    delivers, and for (2.1) itself it is exact to round-off when 0 and W are nodes (every odd
    derivative of cos^2(pi x/2W) vanishes at both ends).
    """
    x = np.asarray(x, float)
    p = np.asarray(p_s, float)
    if x.ndim != 1 or x.shape != p.shape:
        raise OptionError(f"x and p_s must be 1-D of one length; got {x.shape} and {p.shape}")
    if not (W > 0 and math.isfinite(W) and P0 != 0 and math.isfinite(P0)):
        raise OptionError(f"W = {W!r}, P0 = {P0!r}: need a finite W > 0 and a finite P0 != 0")
    if np.any(np.diff(x) <= 0):
        raise OptionError("x must be strictly ascending")
    if x[0] > 0.01 * W or x[-1] < W * (1.0 - 1e-9):
        raise OptionError(
            f"samples cover [{x[0]:.6g}, {x[-1]:.6g}]; the projection needs [0, W = {W:.6g}]"
        )
    inside = (x > 0.0) & (x < W)
    xs = np.concatenate([[0.0], x[inside], [W]])
    ps = np.concatenate([[p[0]], p[inside], [np.interp(W, x, p)]])
    return float(2.0 / W * np.trapezoid(ps * np.cos(0.5 * np.pi * xs / W), xs) / P0)


def from_centre(x: Array, p: Array) -> tuple[Array, Array]:
    """Samples that start off the symmetry plane (cell centres) extended to x = 0, where
    dp/dx = 0 by symmetry, so p(0) = p(x0) to second order: a projection then needs no
    sample near 0 however coarse the grid. Samples that hold x = 0 are returned as they are."""
    if x[0] <= 0.0:
        return x, p
    return np.insert(x, 0, 0.0), np.insert(p, 0, p[0])


def modes_for(scene: Scene) -> int:
    """ceil(2 L / H) cosine modes on [0, L]: down to the wavelength H and no further.

    The bed sees the plate through the gap H: a wave of wavenumber k along the bed is damped
    by ~cosh(k H) across it, so waves shorter than H (k > 2 pi / H, damped > 270 times) carry
    nothing but sampling noise (cell-point interpolation puts kinks at every cell face).
    """
    return max(MIN_MODES, math.ceil(2.0 * scene.tank.half_width / scene.gap.height))


def modes_across(scene: Scene, breadth: float | None = None) -> int:
    """ceil(2 B / H) cosine modes on [0, B] across the plate, B the tank's half-span [m].

    The argument of `modes_for` across: waves shorter than the gap H carry only sampling
    noise. `breadth` [m] stands in for the scene's `tank.half_span` (given, or a scene
    without that key).
    """
    span = getattr(scene.tank, "half_span", None) if breadth is None else breadth
    if span is None:
        raise OptionError(
            f"scene {scene.name!r} has no tank.half_span; give the breadth across [m]"
        )
    return max(MIN_MODES, math.ceil(2.0 * span / scene.gap.height))


def _check_modes(name: str, count: int, points: int) -> None:
    """A least-squares fit of `count` cosines needs at least two points a mode."""
    if count < 1 or count > points // 2:
        raise OptionError(
            f"{name} = {count}: need 1 <= {name} <= {points // 2} for {points} points"
        )


def _vertical(y: Array, k: Array, depth: float, dy: int) -> Array:
    """Y_k(y~) = cosh(k (y~ + D~)) / cosh(k D~) (e^{k y~} for D~ = inf) and its y-derivative
    (dy = 1) or antiderivatives from the floor (dy = -1, -2), at every y (rows) and k (columns)."""
    ky = np.multiply.outer(y, k)
    rising = np.exp(ky)
    if math.isinf(depth):
        falling = np.zeros_like(rising)
        norm = np.ones_like(k)
    else:  # cosh(k(y+D))/cosh(kD) written without overflow
        falling = np.exp(-ky - 2.0 * k * depth)
        norm = 1.0 + np.exp(-2.0 * k * depth)
    if dy == 1:
        return k * (rising - falling) / norm
    if dy == 0:
        return (rising + falling) / norm
    if dy == -1:
        return (rising - falling) / (k * norm)
    if dy == -2:
        return (rising + falling) / (k**2 * norm)
    raise OptionError(f"dy = {dy}: allowed 1, 0, -1, -2")


def _cosine_derivative(arg: Array, k: Array, order: int) -> Array:
    """d^order/dx^order cos(k x) at arg = k x, for order 0..3."""
    if order not in (0, 1, 2, 3):
        raise OptionError(f"derivative order {order}: allowed 0, 1, 2, 3")
    turn = (np.cos, lambda a: -np.sin(a), lambda a: -np.cos(a), np.sin)[order]
    return turn(arg) * k**order


def uniform_samples(extent: float, modes: int) -> Array:
    """SAMPLES_PER_MODE uniform samples per cosine mode over 0..extent, both ends included."""
    return np.linspace(0.0, extent, SAMPLES_PER_MODE * modes + 1)


def bilinear(axes: tuple[Array, Array], values: Array, at: tuple[Array, Array]) -> Array:
    """values[z, x] on the rectilinear grid `axes` (z, x), bilinear at the points `at`
    (z, x; broadcast together), held beyond the grid's ends."""
    from scipy.interpolate import RegularGridInterpolator

    inside = [np.clip(a, axis[0], axis[-1]) for a, axis in zip(at, axes, strict=True)]
    return RegularGridInterpolator(axes, values)(tuple(np.broadcast_arrays(*inside)))


@dataclass(frozen=True)
class ModalField:
    """A harmonic bed field: g = sum_n c_n cos(k_n x~) Y_n(y~), k_n = n pi / length.

    Dimensionless as the heap model reads it: x~ = x/W, y~ = y/W <= 0 into the bed, g = p_s/P0.
    Y_n = cosh(k_n (y~ + D~)) / cosh(k_n D~) for a bed of depth D~ on an impermeable floor
    (no flux at y~ = -D~), and Y_n = exp(k_n y~) for an unbounded bed (D~ = inf), the
    decay of (2.1). Each mode solves Laplace's equation, as Darcy flow in the bed requires.
    `field(x, y, dx=m, dy=n)`: the m-th x-derivative of n = 1: dg/dy, 0: g, -1: the column
    integral from the floor, -2: a second y-antiderivative (up to a function of x).
    """

    length: float
    wavenumbers: Array
    coefficients: Array
    depth: float = math.inf

    @classmethod
    def theory(cls) -> ModalField:
        """Eq. (2.1) under a periodic plate array: one mode cos(pi x~/2) e^{pi y~/2} on [0, 2]."""
        return cls(2.0, np.array([0.5 * np.pi]), np.array([1.0]))

    @classmethod
    def from_profile(
        cls, x: ArrayLike, g: ArrayLike, *, length: float, depth: float, modes: int
    ) -> ModalField:
        """The harmonic extension of a surface profile g(x~, 0): a least-squares cosine series.

        The mean (n = 0) drives no flow in a bed closed below and is left out.
        """
        x, g = np.asarray(x, float), np.asarray(g, float)
        _check_modes("modes", modes, x.size)
        k = np.arange(0, modes + 1) * np.pi / length
        basis = np.cos(np.outer(x, k))
        coef, *_ = np.linalg.lstsq(basis, g, rcond=None)
        return cls(length, k[1:], coef[1:], depth)

    def __call__(self, x: ArrayLike, y: ArrayLike, *, dx: int = 0, dy: int = 0) -> Array:
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        k = self.wavenumbers
        along = _cosine_derivative(np.multiply.outer(x, k), k, dx)
        return (along * _vertical(y, k, self.depth, dy)) @ self.coefficients


# Points x modes per block of a PlanField evaluation: blocks that stay in cache (measured:
# 2^16 is twice as fast as 2^21 on a 100 x 100 grid of 255 modes).
BLOCK = 1 << 16


@dataclass(frozen=True)
class PlanField:
    """A harmonic bed field under the plan view: on 0 <= x~ <= Lx~, 0 <= z~ <= Lz~, y~ <= 0,

        g = sum_q c_q cos(kx_q x~) cos(kz_q z~) Y_q(y~),  k_q = sqrt(kx_q^2 + kz_q^2),
        kx = m pi / Lx~, kz = n pi / Lz~,

    with Y_q = cosh(k_q (y~ + D~)) / cosh(k_q D~) over an impermeable floor at y~ = -D~
    (e^{k_q y~} for D~ = inf). Each mode solves Laplace's equation g_xx + g_zz + g_yy = 0, as
    Darcy flow in the bed requires; the (0, 0) mode is a constant, drives no flow and is not
    kept. Dimensionless as `ModalField`: lengths in W, g = p_s/P0. The modes are listed flat:
    `kx`, `kz`, `coefficients` of one length (a mode with kz = 0 is a 1D mode along x).

    `field(x, z, y, dx=i, dz=j, dy=n)`: the i-th x- and j-th z-derivative (0..3) of n = 1:
    dg/dy, 0: g, -1: the column integral from the floor, -2: a second y-antiderivative (up to
    a function of x and z), the meaning of `ModalField`'s dy.
    """

    length: float
    breadth: float
    kx: Array
    kz: Array
    coefficients: Array
    depth: float = math.inf
    # the `GridTable` of each tensor grid and horizontal derivative read
    _grids: dict[tuple, GridTable] = member(
        default_factory=dict, init=False, repr=False, compare=False
    )

    @property
    def wavenumbers(self) -> Array:
        return np.hypot(self.kx, self.kz)

    @classmethod
    def from_profile(
        cls,
        x: ArrayLike,
        z: ArrayLike,
        g: ArrayLike,
        *,
        length: float,
        breadth: float,
        depth: float,
        modes: int,
        modes_z: int,
    ) -> PlanField:
        """The harmonic extension of a surface field g(z~, x~) sampled on the tensor grid z x x:
        the least-squares fit of the modes m <= modes, n <= modes_z (the constant included,
        then dropped: it drives no flow in a bed closed below).

        The basis is a tensor product, so the least-squares solution is too (the
        pseudo-inverse of a Kronecker product is the product of the pseudo-inverses):
        C = pinv(Bx) (pinv(Bz) G)^T, two small fits instead of one dense system of
        (modes + 1)(modes_z + 1) columns.
        """
        x, z, g = np.asarray(x, float), np.asarray(z, float), np.asarray(g, float)
        if g.shape != (z.size, x.size):
            raise OptionError(f"g has shape {g.shape}; need (z, x) = {(z.size, x.size)}")
        _check_modes("modes", modes, x.size)
        _check_modes("modes_z", modes_z, z.size)
        kx = np.arange(0, modes + 1) * np.pi / length
        kz = np.arange(0, modes_z + 1) * np.pi / breadth
        across, *_ = np.linalg.lstsq(np.cos(np.outer(z, kz)), g, rcond=None)  # (n, x)
        coef, *_ = np.linalg.lstsq(np.cos(np.outer(x, kx)), across.T, rcond=None)  # (m, n)
        m, n = np.meshgrid(np.arange(modes + 1), np.arange(modes_z + 1), indexing="ij")
        keep = (m + n > 0).ravel()
        return cls(
            length,
            breadth,
            np.broadcast_to(kx[:, None], m.shape).ravel()[keep],
            np.broadcast_to(kz[None, :], m.shape).ravel()[keep],
            coef.ravel()[keep],
            depth,
        )

    def __call__(
        self,
        x: ArrayLike,
        z: ArrayLike,
        y: ArrayLike,
        *,
        dx: int = 0,
        dz: int = 0,
        dy: int = 0,
    ) -> Array:
        x, z, y = (np.asarray(v, float) for v in (x, z, y))
        grid = np.broadcast_shapes(x.shape, z.shape)
        if _outer(x, z) and np.broadcast_shapes(grid, y.shape) == grid:  # y on the grid
            return self._on_grid(x, z, y, dx, dz, dy)
        x, z, y = np.broadcast_arrays(x, z, y)
        flat = [v.ravel() for v in (x, z, y)]
        out = np.empty(x.size)
        step = max(1, BLOCK // max(1, self.kx.size))
        for start in range(0, x.size, step):
            part = slice(start, start + step)
            xs, zs, ys = (v[part] for v in flat)
            along = _cosine_derivative(np.multiply.outer(xs, self.kx), self.kx, dx)
            across = _cosine_derivative(np.multiply.outer(zs, self.kz), self.kz, dz)
            down = _vertical(ys, self.wavenumbers, self.depth, dy)
            out[part] = (along * across * down) @ self.coefficients
        return out.reshape(x.shape)

    def _on_grid(self, x: Array, z: Array, y: Array, dx: int, dz: int, dy: int) -> Array:
        """The field on a tensor grid: x varying along one axis of a 2D result, z along the
        other, y of the grid's shape or constant, read from the grid's `GridTable` (made on
        the first read: the heap reads the same grid at every stage of every step)."""
        key = (x.shape, x.tobytes(), z.shape, z.tobytes(), dx, dz)
        grid = self._grids.get(key)
        if grid is None:
            along = _cosine_derivative(np.multiply.outer(x.ravel(), self.kx), self.kx, dx)
            across = _cosine_derivative(np.multiply.outer(z.ravel(), self.kz), self.kz, dz)
            rows, cols = (along, across) if x.shape[1] == 1 else (across, along)
            grid = self._grids[key] = GridTable(self, rows, cols)
        if y.size == 0 or np.all(y == y.flat[0]):
            return grid.level(float(y.flat[0]) if y.size else 0.0, dy).copy()
        return grid.heights(np.broadcast_to(y, grid.shape), dy)


def _vertical_scale(k: Array, depth: float, dy: int) -> Array:
    """The per-mode factor of `_vertical`: k^dy / (1 + e^{-2 k D})."""
    norm = np.ones_like(k) if math.isinf(depth) else 1.0 + np.exp(-2.0 * k * depth)
    if dy not in (1, 0, -1, -2):
        raise OptionError(f"dy = {dy}: allowed 1, 0, -1, -2")
    return k**dy / norm


# The plan-view heap reads the field at y = h on the same grid at every stage of every step:
# only the heights change. At a point the field is F(y) = sum_q H_q c_q Y_q(y), H_q the
# horizontal factor, an entire function of y; a `GridTable` holds it on height panels of
# width w as Chebyshev series, read by Clenshaw's recurrence in at most TERMS_MAX steps a point
# instead of an exponential per mode. The series of each mode is known in closed form (Bessel):
# on y = m + r t, |t| <= 1, e^{k y} = e^{k m} (I_0(k r) + 2 sum_n I_n(k r) T_n(t)), so the
# table's coefficients are matrix products like the field's own.
#
# The error bound (tests/test_bed.py checks it against the direct sum). I_{n+1}(x) <=
# x/(2(n+1)) I_n(x) term by term in I_n's power series, so the terms dropped past N sum to at
# most tau_N(x) = 2 e^{-x} I_N(x) / (1 - x/(2(N+1))), x = k r, times the mode's largest
# factor on the panel [a, b], e^{k b} + e^{-k(a + 2D)}. A table keeps the fewest terms N for
# which sum_q M_q tau_N(k_q r) <= eps sum_q M_q, M_q the mode's largest term |H_q c_q Y_q| on
# the panel: the truncation is below the rounding of the direct sum itself (eps sum_q M_q),
# so the heaps on the table and on the direct sum differ by round-off, not by the scheme's
# error (tests/test_plan.py).
PANEL = 0.5  # [W] the height panels' width: panel 0, |y~| < 1/4, holds square-15hz's heap
# to its onset
SPAN = 8  # panels at most between a read's lowest and highest height: past it (a blown-up
# step, NaN) the heights are summed directly, as the run's checks expect them
TABLE_BYTES = 1 << 28  # a field's tables at most (256 MiB: 100 x 100 cells take 40 MiB); a
# read that would need more is summed directly
STRETCH = 6.0  # k w / 2 <= STRETCH for every mode: a field of higher k gets narrower panels
TERMS_MAX = 28  # tau_28(6) = 5.6e-19 < eps: any field's panel needs no more terms


@dataclass
class GridTable:
    """A `PlanField` read on one tensor grid, one horizontal derivative: its horizontal factors
    `rows` and `cols` (points, modes) along the result's two axes, computed once; the values
    at each constant level y~ read (the surface, the mobile layer's floor), computed once;
    and at varying heights, per y-order dy, Chebyshev series on panels [(j - 1/2) w,
    (j + 1/2) w] of y~ (centred on the flat bed: its heights straddle 0), each built when a
    height first falls in it (the error bound above)."""

    field: PlanField
    rows: Array
    cols: Array
    shape: tuple[int, int] = member(init=False)  # the grid's: (rows, cols)
    width: float = member(init=False)  # PANEL, halved until k w / 2 <= STRETCH for every k
    levels: dict[tuple[float, int], Array] = member(default_factory=dict, repr=False)
    panels: dict[tuple[int, int], Array] = member(default_factory=dict, repr=False)
    stacks: dict[tuple[int, int, int], Array] = member(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.shape = (self.rows.shape[0], self.cols.shape[0])
        k = float(np.max(self.field.wavenumbers, initial=0.0))
        self.width = PANEL
        while k * self.width / 2.0 > STRETCH:
            self.width /= 2.0

    def level(self, y: float, dy: int) -> Array:
        """The field at y~ = y everywhere on the grid: a matrix product."""
        if (y, dy) not in self.levels:
            f = self.field
            weight = f.coefficients * _vertical(np.asarray(y), f.wavenumbers, f.depth, dy)
            self.levels[y, dy] = (self.rows * weight) @ self.cols.T
        return self.levels[y, dy]

    def heights(self, y: Array, dy: int) -> Array:
        """The field at the heights y~ (the grid's shape), from the panels' series."""
        scaled = y / self.width + 0.5
        panel = np.floor(scaled)
        low, high = np.min(panel), np.max(panel)
        if not (np.isfinite(low) and np.isfinite(high)) or high - low > SPAN:
            return self._direct(y, dy)
        first, last = int(low), int(high)
        if not self._affords(first, last, dy):
            return self._direct(y, dy)
        t = 2.0 * (scaled - panel) - 1.0  # on [-1, 1] in each height's panel
        if first == last:
            return _clenshaw(self._panel(first, dy), t)
        series = self._stack(first, last, dy)  # (terms, panels, points)
        index = (panel - first).astype(np.intp).ravel()
        points = series[:, index, np.arange(index.size)].reshape(-1, *y.shape)
        return _clenshaw(points, t)

    def _direct(self, y: Array, dy: int) -> Array:
        """The direct sum over the modes at the heights y, in blocks of rows that stay in
        cache (BLOCK)."""
        f = self.field
        out = np.empty(self.shape)
        step = max(1, BLOCK // max(1, self.shape[1] * f.wavenumbers.size))
        for start in range(0, self.shape[0], step):
            part = slice(start, start + step)
            down = f.coefficients * _vertical(y[part], f.wavenumbers, f.depth, dy)
            out[part] = np.einsum("aq,bq,abq->ab", self.rows[part], self.cols, down)
        return out

    def _affords(self, first: int, last: int, dy: int) -> bool:
        """Whether the panels first..last (and their stack) are built or fit in what the
        field's tables may still take (TABLE_BYTES), at TERMS_MAX terms a panel."""
        new = sum((j, dy) not in self.panels for j in range(first, last + 1))
        if last > first and (first, last, dy) not in self.stacks:
            new += last - first + 1
        if new == 0:
            return True
        held = sum(
            a.nbytes
            for grid in self.field._grids.values()
            for a in (*grid.panels.values(), *grid.stacks.values())
        )
        return held + new * (TERMS_MAX + 1) * math.prod(self.shape) * 8 <= TABLE_BYTES

    def _panel(self, j: int, dy: int) -> Array:
        """The coefficients (terms, *grid) of panel j."""
        if (j, dy) not in self.panels:
            self.panels[j, dy] = self._build((j - 0.5) * self.width, (j + 0.5) * self.width, dy)
        return self.panels[j, dy]

    def _stack(self, first: int, last: int, dy: int) -> Array:
        """Panels first..last side by side, (terms, panels, points), the shorter series padded
        with zeros (which leave Clenshaw's sum as it was)."""
        if (first, last, dy) not in self.stacks:
            series = [
                self._panel(j, dy).reshape(-1, math.prod(self.shape))
                for j in range(first, last + 1)
            ]
            terms = max(s.shape[0] for s in series)
            stack = np.zeros((terms, len(series), series[0].shape[1]))
            for i, s in enumerate(series):
                stack[: s.shape[0], i] = s
            self.stacks[first, last, dy] = stack
        return self.stacks[first, last, dy]

    def _build(self, low: float, high: float, dy: int) -> Array:
        """The fewest terms of the panel [low, high] that the error bound (above) allows."""
        f = self.field
        series, largest, dropped = vertical_series(f.wavenumbers, f.depth, dy, low, high)
        reach = np.max(np.abs(self.rows), axis=0) * np.max(np.abs(self.cols), axis=0)
        size = np.abs(f.coefficients) * reach * largest  # M_q
        live = size > 0  # (a mode of no weight drops nothing, and inf * 0 is no bound)
        bound = dropped[:, live] @ size[live]
        enough = np.nonzero(bound <= np.finfo(float).eps * np.sum(size))[0]
        if enough.size == 0:  # excluded by STRETCH and TERMS_MAX (above)
            raise AssertionError(f"a height table needs more than {TERMS_MAX} terms")
        weight = f.coefficients * series[: enough[0]]
        # one matrix product for all the terms: a product per term costs a BLAS call each,
        # and those of a few thousand entries are what a loaded machine's threads slow most
        stacked = (self.rows[None] * weight[:, None, :]).reshape(-1, weight.shape[1])
        return (stacked @ self.cols.T).reshape(weight.shape[0], *self.shape)


def vertical_series(
    k: Array, depth: float, dy: int, low: float, high: float
) -> tuple[Array, Array, Array]:
    """Each mode's vertical factor Y_k (`_vertical`, order dy) on [low, high] as a Chebyshev
    series in t = (2 y - low - high) / (high - low): its coefficients (TERMS_MAX + 1, modes);
    the factor's bound max |Y_k| <= largest_k there; and dropped[N] (N = 0..TERMS_MAX), the
    bound on the series' terms past the first N, sum_{n >= N} |a_n| <= dropped[N] largest_k
    (infinite where the bound does not hold, and for N = 0)."""
    from scipy.special import ive  # loaded by the plan view's heap only

    x = 0.5 * (high - low) * k
    order = np.arange(TERMS_MAX + 1)[:, None]
    bessel = ive(order, x)  # I_n(x) e^{-x}, (terms, modes)
    rising = np.exp(k * high)  # e^{k m} I_n(k r) = e^{k b} ive(n, k r)
    series = rising * bessel
    largest = rising
    if not math.isinf(depth):
        # e^{-k(y + 2D)}: the series of e^{-k r t}, with (-1)^n, from e^{-k(a + 2D)}
        falling = np.exp(-k * (low + 2.0 * depth))
        sign = -1.0 if dy in (1, -1) else 1.0
        series = series + sign * (-1.0) ** order * falling * bessel
        largest = rising + falling
    series[1:] *= 2.0
    scale = _vertical_scale(k, depth, dy)
    ratio = x / (2.0 * (order + 1.0))  # I_{n+1}/I_n <= ratio for n >= N
    dropped = np.where(ratio < 1.0, 2.0 * bessel / np.maximum(1.0 - ratio, 1e-300), np.inf)
    dropped[0] = np.inf
    return scale * series, np.abs(scale) * largest, dropped


def _clenshaw(coefficients: Array, t: Array) -> Array:
    """sum_n coefficients[n] T_n(t), Clenshaw's recurrence b_n = 2 t b_{n+1} - b_{n+2} + a_n,
    for each point (the trailing axes), in place."""
    two_t = 2.0 * t
    latest, later, spare = np.zeros(t.shape), np.zeros(t.shape), np.empty(t.shape)
    for a in coefficients[:0:-1]:
        np.multiply(two_t, latest, out=spare)
        spare -= later
        spare += a
        latest, later, spare = spare, latest, later
    return t * latest - later + coefficients[0]


def _outer(x: Array, z: Array) -> bool:
    """Whether x and z are a tensor grid: 2D, x varying along one axis only, z the other."""
    if x.ndim != 2 or z.ndim != 2:
        return False
    return (x.shape[0] == 1 and z.shape[1] == 1) or (x.shape[1] == 1 and z.shape[0] == 1)


@dataclass(frozen=True)
class Interior:
    """The in-phase pressure sampled inside the bed: p_s(y, x) [Pa] on rows y [m] (ascending,
    -D < y <= 0, the last the surface row) at points x [m]."""

    y: Array
    x: Array
    p_s: Array


# Archive names of the schema's own variables; everything else a tier writes is `extra`.
SURFACE = ("p_s", "p_c")
INTERIOR = ("p_s_bed", "y_bed", "x_bed")
GEOMETRY = {  # BedPressure field -> archive attribute
    "half_width": "plate_half_width_m",
    "length": "tank_half_width_m",
    "bed_depth": "bed_depth_m",
    "p0": "p0_pa",
}
BREADTH = "tank_half_span_m"  # archived for a 3D field only (2D archives stay as they were)


@dataclass(frozen=True)
class BedPressure:
    """One tier's bed pressure (module docstring). Lengths [m], pressures [Pa].

    `length` is the half-width of the domain the heap grows on (no flux at x = 0 and x =
    length): the tank's L, or 2W for the periodic plate array of (2.1). `field` is an exact
    dimensionless bed field g(x~, y~) when the tier knows one (then `field_name` says what it
    is); otherwise the heap model builds one from the profile or the interior.

    `breadth` is the half-size of a 3D field's domain across the plate (no flux at z = 0 and
    z = breadth): the tank's half-span; None for a 2D slice.
    """

    tier: str
    x: Array
    p_s: Array  # (x,) or (z, x)
    p0: float
    half_width: float
    length: float
    bed_depth: float
    z: Array | None = None
    p_c: Array | None = None
    interior: Interior | None = None
    field: ModalField | None = member(default=None, repr=False)
    field_name: str = ""
    attrs: dict[str, Any] = member(default_factory=dict, repr=False)
    extra: xr.Dataset = member(default_factory=xr.Dataset, repr=False)
    # units and long_name of the schema's variables, where the tier states its own
    variable_attrs: dict[str, dict[str, Any]] = member(default_factory=dict, repr=False)
    breadth: float | None = None

    @property
    def dims(self) -> int:
        return 2 if self.z is None else 3

    # --- what a profile implies ---------------------------------------------------------

    def centreline(self) -> BedPressure:
        """The 2D slice z = 0 of a 3D field (a 2D field is its own centreline)."""
        if self.z is None:
            return self
        at = int(np.argmin(np.abs(self.z)))
        p_c = None if self.p_c is None else self.p_c[at]
        return replace(self, z=None, p_s=self.p_s[at], p_c=p_c)

    def projection(self, p: ArrayLike | None = None) -> float:
        """Pi of the centreline's p_s (or of `p` on the same x) [-], from x = 0 however coarse
        the samples (`from_centre`)."""
        line = self.centreline()
        x, q = from_centre(line.x, line.p_s if p is None else np.asarray(p, float))
        return projection_ratio(x, q, self.half_width, self.p0)

    def extension(
        self, *, modes: int, modes_z: int | None = None, p_s: ArrayLike | None = None
    ) -> ModalField | PlanField:
        """The harmonic extension of g = p_s/P0 (or of `p_s` [Pa] on the same points) into the
        bed, c by least squares on the surface samples (the mean drives no flow, left out):

          2D (no `modes_z`, or a 2D field): the centreline's
              g = sum_n c_n cos(n pi x~/L~) cosh(k_n (y~ + D~)) / cosh(k_n D~), a `ModalField`;
          3D (a 3D field and `modes_z`): the whole surface p_s(z, x),
              g = sum_mn c_mn cos(m pi x~/L~) cos(n pi z~/B~) cosh(k_mn (y~ + D~)) / cosh(k_mn D~),
              k_mn = sqrt((m pi/L~)^2 + (n pi/B~)^2), B = `breadth`, a `PlanField`.
        """
        if modes_z is not None and self.z is not None:
            return self._plan_extension(modes, modes_z, p_s)
        if modes_z is not None:
            raise OptionError(f"modes_z = {modes_z}: a 2D bed pressure has no modes across")
        line = self.centreline()
        W = self.half_width
        g = (line.p_s if p_s is None else np.asarray(p_s, float)) / self.p0
        return ModalField.from_profile(
            line.x / W, g, length=self.length / W, depth=self.bed_depth / W, modes=modes
        )

    def _plan_extension(self, modes: int, modes_z: int, p_s: ArrayLike | None) -> PlanField:
        assert self.z is not None
        if self.breadth is None:
            raise OptionError(
                f"tier {self.tier!r}: a 3D extension needs the breadth across (tank half-span) "
                "[m]; this bed pressure has none"
            )
        W = self.half_width
        g = (self.p_s if p_s is None else np.asarray(p_s, float)) / self.p0
        x, z = self.x, self.z
        if x.size < SAMPLES_PER_MODE * modes + 1 or z.size < SAMPLES_PER_MODE * modes_z + 1:
            # A 3D solver's grid is graded, its samples sparse towards the walls: the series
            # on them alone is ill-posed for the higher modes (coefficients of 1e20 were seen
            # on potential3d's default grid). Its linear interpolant, sampled uniformly
            # SAMPLES_PER_MODE times per mode, is fitted instead.
            x, z = uniform_samples(self.length, modes), uniform_samples(self.breadth, modes_z)
            g = bilinear((self.z, self.x), g, (z[:, None], x[None, :]))
        return PlanField.from_profile(
            x / W,
            z / W,
            g,
            length=self.length / W,
            breadth=self.breadth / W,
            depth=self.bed_depth / W,
            modes=modes,
            modes_z=modes_z,
        )

    def extension_column(
        self,
        x_column: float,
        depth: ArrayLike,
        *,
        modes: int,
        modes_z: int | None = None,
        z_column: float = 0.0,
    ) -> Array:
        """p_s continued into the bed as a harmonic (Darcy) field at x = x_column [m] (and
        z = z_column [m] in 3D, with `modes_z`), down `depth` [m] below the surface [Pa].

        The cosine series leaves out the mean (it drives no flow); it is added back here so
        the column compares with a sampled one directly. For a least-squares fit the residual
        is orthogonal to the constant, so the mean coefficient is the mean misfit.
        """
        W = self.half_width
        d = np.asarray(depth, float) / W
        g, mean = self._extension_and_mean(modes, modes_z)
        if isinstance(g, PlanField):
            at_x, at_z = np.full_like(d, x_column / W), np.full_like(d, z_column / W)
            return self.p0 * (g(at_x, at_z, -d) + mean)
        return self.p0 * (g(np.full_like(d, x_column / W), -d) + mean)

    def extension_rows(
        self, heights: ArrayLike, *, modes: int, modes_z: int | None = None
    ) -> Array:
        """The harmonic extension, its mean added back as in `extension_column`, on the
        surface samples at each of `heights` y [m] (<= 0) [Pa]: shape (heights, [z,] x)."""
        W = self.half_width
        g, mean = self._extension_and_mean(modes, modes_z)
        if isinstance(g, PlanField):
            xs, zs = self.x[None, :] / W, np.asarray(self.z)[:, None] / W
            return np.array([self.p0 * (g(xs, zs, y / W) + mean) for y in np.ravel(heights)])
        xs = self.centreline().x / W
        return np.array([self.p0 * (g(xs, y / W) + mean) for y in np.ravel(heights)])

    def _extension_and_mean(
        self, modes: int, modes_z: int | None
    ) -> tuple[ModalField | PlanField, float]:
        """The extension, and the mean it leaves out: for a least-squares fit the residual is
        orthogonal to the constant, so the mean coefficient is the mean misfit."""
        W = self.half_width
        g = self.extension(modes=modes, modes_z=modes_z)
        if isinstance(g, PlanField):
            xs, zs = np.meshgrid(self.x / W, np.asarray(self.z) / W)
            return g, float(np.mean(self.p_s / self.p0 - g(xs, zs, np.zeros_like(xs))))
        line = self.centreline()
        xs = line.x / W
        return g, float(np.mean(line.p_s / self.p0 - g(xs, np.zeros_like(xs))))

    def check(self, scene: Scene) -> None:
        """Refuse a bed pressure computed for other dimensions than `scene`'s."""
        want = {
            "half_width": scene.plate.half_width,
            "length": scene.tank.half_width,
            "bed_depth": scene.tank.bed_depth,
        }
        span = getattr(scene.tank, "half_span", None)  # a scene key not every scene has yet
        if span is not None and self.breadth is not None:
            want["breadth"] = span
        names = {**GEOMETRY, "breadth": BREADTH}
        for name, value in want.items():
            if name == "length" and self.field is not None:
                continue  # an exact field has its own domain (2W for the plate array of 2.1)
            got = getattr(self, name)
            if not math.isclose(got, value, rel_tol=1e-9):
                raise OptionError(
                    f"pressure archive has {names[name]} = {got:.6g}, scene {scene.name!r} "
                    f"has {value:.6g}: the archive belongs to another scene"
                )

    # --- archives -----------------------------------------------------------------------

    def to_dataset(self) -> xr.Dataset:
        """The archive (pressure*.nc): the schema's variables, the tier's extra ones, attrs."""
        ds = self.extra.copy()
        along = ("x",) if self.z is None else ("z", "x")
        ds["p_s"] = (along, self.p_s, self._attrs_of("p_s"))
        if self.p_c is not None:
            ds["p_c"] = (along, self.p_c, self._attrs_of("p_c"))
        if self.interior is not None:
            i = self.interior
            ds["p_s_bed"] = (("y_bed", "x_bed"), i.p_s, self._attrs_of("p_s_bed"))
            ds = ds.assign_coords(
                y_bed=("y_bed", i.y, self._attrs_of("y_bed")),
                x_bed=("x_bed", i.x, self._attrs_of("x_bed")),
            )
        coords = {"x": ("x", self.x, self._attrs_of("x"))}
        if self.z is not None:
            coords["z"] = ("z", self.z, self._attrs_of("z"))
        ds = ds.assign_coords(coords)
        geometry = {key: float(getattr(self, name)) for name, key in GEOMETRY.items()}
        if self.breadth is not None:
            geometry[BREADTH] = float(self.breadth)
        ds.attrs = {**self.attrs, **geometry, "tier": self.tier}
        return ds

    def _attrs_of(self, name: str) -> dict[str, Any]:
        return dict(self.variable_attrs.get(name, VARIABLE_ATTRS[name]))

    @classmethod
    def from_dataset(cls, ds: xr.Dataset, *, tier: str | None = None) -> BedPressure:
        """Read an archive written by `to_dataset` (or any dataset of its layout; `tier` names
        the tier of one that does not say)."""
        for key in (*(("tier",) if tier is None else ()), *GEOMETRY.values()):
            if key not in ds.attrs:
                raise OptionError(f"pressure archive lacks the attribute {key!r}")
        interior = None
        if "p_s_bed" in ds:
            interior = Interior(
                ds["y_bed"].values,
                ds["x_bed"].values,
                ds["p_s_bed"].transpose("y_bed", "x_bed").values,
            )
        own = [*SURFACE, *(INTERIOR if interior is not None else ())]
        kept = {n: dict(ds[n].attrs) for n in (*own, "x", "z") if n in ds.variables}
        attrs = {k: v for k, v in ds.attrs.items() if k not in ("tier", BREADTH)}
        extra = ds.drop_vars([n for n in (*own, "x", "z") if n in ds.variables])
        extra.attrs = {}
        along = ("x",) if "z" not in ds.dims else ("z", "x")
        return cls(
            tier=str(ds.attrs["tier"] if tier is None else tier),
            x=ds["x"].values,
            z=ds["z"].values if "z" in ds.dims else None,
            p_s=ds["p_s"].transpose(*along).values,
            p_c=ds["p_c"].transpose(*along).values if "p_c" in ds else None,
            p0=float(ds.attrs["p0_pa"]),
            half_width=float(ds.attrs["plate_half_width_m"]),
            length=float(ds.attrs["tank_half_width_m"]),
            bed_depth=float(ds.attrs["bed_depth_m"]),
            breadth=float(ds.attrs[BREADTH]) if BREADTH in ds.attrs else None,
            interior=interior,
            attrs=attrs,
            extra=extra,
            variable_attrs=kept,
        )


# Default attributes of the schema's variables (a tier's archive may state its own).
VARIABLE_ATTRS: dict[str, dict[str, str]] = {
    "p_s": {"units": "Pa", "long_name": "bed-surface pressure in phase with the plate"},
    "p_c": {"units": "Pa", "long_name": "bed-surface pressure in quadrature with the plate"},
    "p_s_bed": {"units": "Pa", "long_name": "in-phase pressure sampled in the porous bed"},
    "y_bed": {"units": "m", "long_name": "height of a sampled bed row (y = 0: surface)"},
    "x_bed": {"units": "m", "long_name": "distance from the plate centre"},
    "x": {"units": "m", "long_name": "distance from the plate centre along the bed surface"},
    "z": {"units": "m", "long_name": "distance from the centreline across the plate"},
}

"""The CFD's own field inside the bed as the heap model reads it (docs/design.md, "Heap model").

Dimensionless as `field.py` requires: x~ = x/W, y~ = y/W, g = p_s / P0, on the heap domain
0 <= x~ <= L/W (L the tank half-width) with no flux at both ends, over a bed of depth D~ = D/W
on an impermeable floor. `SampledField` is the bed pressure's `Interior` (p_s on the surface
and the four bed lines) as a tensor-product spline; the other field a tier's profile gives,
the harmonic extension of the surface profile (`BedPressure.extension`), uses the surface only.

On the committed square-15hz sample (tests/test_foamfield) the heap-model coefficients of the
two agree within ~1 % where they integrate the field over the column (advection) and ~3-4 %
where they take its vertical gradient at the surface (uplift); heap runs to the repose slope
agree within 2 % in stop time and 2.5 % in centre height. Interpolating rows sampled from a
harmonic field loses only 0.2-0.4 %: the rest is the CFD's own near-surface field, whose first
bed cell is less steep than the harmonic continuation of the surface profile.

Resolution: as the harmonic extension's (`pipeline.bed.modes_for`), spline knots every
L / modes_for along x; shorter waves carry nothing but sampling noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline, make_interp_spline

from pipeline.bed import Array, BedPressure
from pipeline.errors import OptionError

X_DEGREE = 5  # quintic along x: above y = 0 the models take d^2/dx^2 of g_xx and g_xxy
Y_DEGREE = 3  # cubic in y: its two end conditions are Laplace's at the surface and mirror


def _periodic_bases(knots: Array, degree: int) -> tuple[BSpline, ...]:
    """Every B-spline basis function on `knots` and its derivatives 1..degree - 1, as vectors."""
    count = knots.size - degree - 1
    basis = BSpline(knots, np.eye(count), degree, extrapolate=False)
    return (basis, *(basis.derivative(m) for m in range(1, degree)))


def _periodic_design(x: Array, bases: tuple[BSpline, ...], period: float, derivative: int) -> Array:
    """The periodic B-spline basis (or a derivative of it) at x: shape (x.size, n).

    The knots run uniformly from -degree h to (n + degree) h, period n h: basis functions i
    and i + n are one periodic function, so their columns are added.
    """
    basis = bases[derivative]
    degree = basis.k + derivative
    values = np.nan_to_num(basis(np.mod(x, period)))
    n = values.shape[1] - degree
    folded = values[:, :n].copy()
    folded[:, :degree] += values[:, n:]
    return folded


@dataclass(frozen=True)
class SampledField:
    """The sampled porous-zone field g = p_s_bed / P0 as a tensor-product spline.

    Along x~: a least-squares quintic spline on uniform knots that is periodic over 2 L~ and
    fitted to the rows mirrored in x~ = 0 (it is then exactly even about x~ = 0 and x~ = L~:
    the symmetry plane and the side wall pass no flux, and the mirrored ghost cells of the heap
    schemes see the mirrored field). Along y~: a cubic spline through the rows and their
    mirror images in the floor y~ = -D~ (no flux through the floor makes the field even about
    it, so g_y(-D~) = 0), with Laplace's equation g_yy = -g_xx as the end condition at the
    surface row. The column integrals (dy = -1, -2) are the spline's antiderivatives from the
    floor. Above the surface row, where heaps stand, g is continued by its Taylor series with
    Laplace's equation, g(y0 + s) = g0 + s g0_y - (s^2/2) g0_xx - (s^3/6) g0_xxy, and
    integrated term by term. For a mode of wavenumber k the truncation is (k s)^4 / 24 in g and
    (k s)^3 / 6 in g_y: 2e-4 and 3e-3 for k = pi/2 at s = 0.17, the centre height at the
    repose slope.
    """

    length: float  # L~ = L/W, the heap domain
    depth: float  # D~ = D/W
    top: float  # y~ of the surface row (-1e-6 m / W)
    knots: Array  # uniform periodic knots along x~ (period 2 L~)
    bases: tuple[BSpline, ...] = field(repr=False)  # the x basis and its derivatives
    columns: BSpline = field(repr=False)  # y~ -> x-spline coefficients of g
    integral_1: BSpline = field(repr=False)  # first antiderivative in y~
    integral_2: BSpline = field(repr=False)  # second antiderivative in y~

    @classmethod
    def from_bed(cls, bed: BedPressure, *, intervals: int) -> SampledField:
        """Build from the bed pressure's interior p_s(y, x); knots every L~ / intervals along
        x~ (`modes_for(scene)`, the resolution of the harmonic extension)."""
        if bed.interior is None:
            raise OptionError(f"the {bed.tier} bed pressure holds no field inside the bed")
        W, P0 = bed.half_width, bed.p0
        length, depth = bed.length / W, bed.bed_depth / W
        intervals = int(intervals)
        x = bed.interior.x / W
        y = bed.interior.y / W
        g = bed.interior.p_s / P0
        if y.size < 2 or np.any(np.diff(y) <= 0):
            raise OptionError(f"y_bed must hold two or more ascending rows; got {y * W}")
        if np.any(y > 0) or np.any(y <= -depth):
            raise OptionError(f"y_bed must lie in the bed (-D, 0]; got {y * W} m")
        if x[0] < 0 or x[-1] > length * (1 + 1e-9) or x.size < 2 * intervals:
            raise OptionError(
                f"x_bed must lie in [0, L] with at least {2 * intervals} points for "
                f"{intervals} knot intervals; got {x.size} points in [{x[0] * W}, {x[-1] * W}] m"
            )
        period = 2.0 * length
        h = length / intervals
        k = X_DEGREE
        knots = h * np.arange(-k, 2 * intervals + k + 1)
        # Rows mirrored in x~ = 0 (the periodic basis then mirrors them in x~ = L~ as well).
        xm = np.concatenate([x, period - x[::-1]])
        gm = np.concatenate([g, g[:, ::-1]], axis=1)
        bases = _periodic_bases(knots, k)
        design = _periodic_design(xm, bases, period, 0)
        rows, *_ = np.linalg.lstsq(design, gm.T, rcond=None)  # (n, rows)
        rows = rows.T
        # -g_xx of the surface row, projected on the same basis: Laplace at the surface.
        dense = np.linspace(0.0, period, 8 * 2 * intervals, endpoint=False)
        curvature = _periodic_design(dense, bases, period, 2) @ rows[-1]
        laplace, *_ = np.linalg.lstsq(
            _periodic_design(dense, bases, period, 0), -curvature, rcond=None
        )
        floor = -depth
        ym = np.concatenate([2.0 * floor - y[::-1], y])
        cm = np.concatenate([rows[::-1], rows])
        # The mirror image carries the same condition at its end (g_yy is even about the floor).
        bc = ([(2, laplace)], [(2, laplace)])
        columns = make_interp_spline(ym, cm, k=Y_DEGREE, bc_type=bc, axis=0)
        return cls(
            length=length,
            depth=depth,
            top=float(y[-1]),
            knots=knots,
            bases=bases,
            columns=columns,
            integral_1=columns.antiderivative(1),
            integral_2=columns.antiderivative(2),
        )

    def __call__(self, x: ArrayLike, y: ArrayLike, *, dx: int = 0, dy: int = 0) -> Array:
        """The dx-th x~-derivative of: dy = 1 g_y, 0 g, -1 int_{-D}^y g, -2 its y-integral."""
        if dx not in (0, 1, 2):
            raise OptionError(f"dx = {dx}: allowed 0, 1, 2")
        if dy not in (1, 0, -1, -2):
            raise OptionError(f"dy = {dy}: allowed 1, 0, -1, -2")
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        shape = x.shape
        x, y = x.ravel(), y.ravel()
        below = np.minimum(y, self.top)
        s = np.maximum(y - self.top, 0.0)  # height above the surface row

        def at(m: int, n: int) -> Array:
            return self._inside(x, below, m, n)

        # Taylor series above the surface row, every y-derivative past the first from Laplace:
        # g_yy = -g_xx, g_yyy = -g_xxy (s = 0 at and below the row, where only `at` remains).
        g0, g1 = at(dx, 0), at(dx, 1)
        c0, c1 = (at(dx + 2, 0), at(dx + 2, 1)) if np.any(s > 0) else (0.0, 0.0)
        if dy == 1:
            out = g1 - s * c0 - s**2 / 2 * c1
        elif dy == 0:
            out = g0 + s * g1 - s**2 / 2 * c0 - s**3 / 6 * c1
        elif dy == -1:
            out = at(dx, -1) + s * g0 + s**2 / 2 * g1 - s**3 / 6 * c0 - s**4 / 24 * c1
        else:
            out = (
                at(dx, -2)
                + s * at(dx, -1)
                + s**2 / 2 * g0
                + s**3 / 6 * g1
                - s**4 / 24 * c0
                - s**5 / 120 * c1
            )
        return out.reshape(shape)

    def _inside(self, x: Array, y: Array, dx: int, dy: int) -> Array:
        """At y~ at or below the surface row: the tensor-product spline and its integrals."""
        floor = -self.depth
        if dy == 1:
            coef = self.columns.derivative(1)(y)
        elif dy == 0:
            coef = self.columns(y)
        elif dy == -1:
            coef = self.integral_1(y) - self.integral_1(floor)
        else:
            coef = (
                self.integral_2(y)
                - self.integral_2(floor)
                - np.multiply.outer(y - floor, self.integral_1(floor))
            )
        basis = _periodic_design(x, self.bases, 2.0 * self.length, dx)
        return np.einsum("ij,ij->i", basis, coef)

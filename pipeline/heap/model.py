r"""The heap-model variants, each a balance law for the bed height h~ on any bed field, on one
horizontal axis (the slice, h~(x~, t~)) or two (the plan view, h~(x~, z~, t~)).

Every variant is a `Balance`, in conservation form, summed over the horizontal axes i,
  h_t + sum_i dF_i(x, h, h_x)/dx_i = S(x, h)     (finite-volume schemes)
and on one axis also in characteristic form
  dx/dt = a(x, h),  dh/dt = b(x, h)             (method of characteristics)
with a = dF/dh and b = S - dF/dx|_h. Lengths are in W, time in tau of (2.11), the field g in
P0 (see `field.py`); the factor 2/pi is (64/pi)/32, the ratio of P0's and K's prefactors.

While the bed is mobile Darcy's law gives the particle velocities (U, Wz, V) = (2/pi) (g_x,
g_z, g_y) [W/tau]. The mass balance U_x + Wz_z + V_y = 0 integrated over the mobile layer
-d <= y <= h (Leibniz's rule and the kinematic condition h_t + U h_x + Wz h_z - V = 0 at y = h;
the flow through the layer's floor V(-d) left out, as (2.6) leaves it out) is `exner`; (2.8)-
(2.10) advect h with the depth-averaged horizontal velocity and lift it with the surface
uplift (`paper`, `paper-linear`). On a field the same across (g_z = 0) every variant is the
slice's variant term by term: F_z = 0 and the z-terms of the sources vanish.

The flux may depend on the local slope h_x (an avalanche flux past the repose slope,
docs/design.md, "Past the repose slope"): such a model sets `uses_slope`, the grid schemes then
pass it the slope along the axis at their flux points, and its diffusivity D = -dF/dh_x
[W^2/tau] bounds their time step. Such a flux has no characteristic form. The fluid-transport
variants ignore h_x.

A model answers `flux(axis, at, h, h_x)` and `speed(axis, at, h, h_x)` along axis 0 (x) or
1 (z) and `source(at, h)`, at points at = (x,) or (x, z) that broadcast to h.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import reduce
from operator import add
from typing import ClassVar, Protocol

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array, BedField, PlanBedField
from pipeline.heap.grid import AXES
from pipeline.registry import HEAP_MODELS, Registry

TWO_OVER_PI = 2.0 / math.pi
Points = tuple[Array, ...]  # (x,) or (x, z) [W]
Field = BedField | PlanBedField


def along(axis: int, order: int = 1) -> dict[str, int]:
    """The field's keyword for `order` derivatives along horizontal axis `axis`."""
    return {f"d{AXES[axis]}": order}


def over_axes(term: Callable[[int], Array], at: Points) -> Array:
    """sum_i term(i) over the horizontal axes of the points `at`, in the axes' order."""
    return reduce(add, (term(axis) for axis in range(len(at))))


class Balance(Protocol):
    """A balance law h_t + sum_i dF_i(x, h, h_x)/dx_i = S(x, h) for h~ [W] in t~ [tau].

    flux F_i [W^2/tau], speed a_i = dF_i/dh [W/tau], diffusivity D_i = -dF_i/dh_x [W^2/tau]
    (zero unless `uses_slope`), source S [W/tau], and on one axis the `rates` (a, b) of the
    characteristic form. h_x is None for a model that does not use it. Subclassing gives the
    slope-free defaults.
    """

    field: Field
    uses_slope: ClassVar[bool] = False

    def flux(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array: ...

    def speed(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array: ...

    def source(self, at: Points, h: Array) -> Array: ...

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]: ...

    def diffusivity(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array:
        return np.zeros_like(h)

    def _column(
        self, axis: int, at: Points, h: Array, lower: Array, dy: int, order: int = 1
    ) -> Array:
        """(2/pi) d^order/dx_axis^order [G(h) - G(lower)], G the field's dy-th y-antiderivative:
        a flux between two levels (order 1) or its derivative along the axis (order 2)."""
        f, d = self.field, along(axis, order)
        return TWO_OVER_PI * (f(*at, h, dy=dy, **d) - f(*at, lower, dy=dy, **d))


# The registry: a name and its Balance class, registered by `@MODELS.add(name)` on the class;
# `make_model` builds it on a field, with the mobile depth if the class has a `mobile_depth`.
MODELS: Registry[Callable[..., Balance]] = HEAP_MODELS


@MODELS.add("paper-linear")
@dataclass(frozen=True)
class PaperLinear(Balance):
    """`paper-linear`: (2.10) with exp(pi h~/2) = 1; for (2.1) its solution is (2.12).

    h_t + a0 . grad h = b0, with the depth-averaged velocity a0 = (2/pi) grad int^0 g dy and
    the surface uplift b0 = (2/pi) dg/dy at y = 0: F_i = a0_i h, S = b0 + (div a0) h. For
    g = e^{pi y/2} cos(pi x/2): a0 = -(2/pi) sin(pi x/2), b0 = cos(pi x/2), as in (2.10).
    """

    field: Field

    def speed(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array:
        return TWO_OVER_PI * self.field(*at, np.zeros_like(h), dy=-1, **along(axis))

    def flux(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array:
        return self.speed(axis, at, h) * h

    def source(self, at: Points, h: Array) -> Array:
        f, zero = self.field, np.zeros_like(h)
        spread = over_axes(lambda axis: f(*at, zero, dy=-1, **along(axis, 2)), at)
        return TWO_OVER_PI * f(*at, zero, dy=1) + TWO_OVER_PI * spread * h

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]:
        return self.speed(0, (x,), h), TWO_OVER_PI * self.field(x, np.zeros_like(h), dy=1)


@MODELS.add("paper")
@dataclass(frozen=True)
class Paper(Balance):
    """`paper`: (2.10) as printed, exp(pi h~/2) kept: the field is evaluated at y = h.

    a_i = (2/pi) d/dx_i int^h g dy (the paper's depth average, its floor term dropped and
    1 + h ~ 1), b = (2/pi) dg/dy at y = h; F_i = int_0^h a_i dh' = (2/pi) [G2_i(h) - G2_i(0)]
    (G2: dy = -2 of the field), S = b + sum_i dF_i/dx_i|_h.
    """

    field: Field

    def speed(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array:
        return TWO_OVER_PI * self.field(*at, h, dy=-1, **along(axis))

    def flux(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array:
        return self._column(axis, at, h, np.zeros_like(h), -2)

    def source(self, at: Points, h: Array) -> Array:
        bend = over_axes(lambda axis: self._column(axis, at, h, np.zeros_like(h), -2, 2), at)
        return TWO_OVER_PI * self.field(*at, h, dy=1) + bend

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]:
        return self.speed(0, (x,), h), TWO_OVER_PI * self.field(x, h, dy=1)


@dataclass(frozen=True)
class FailedFloor:
    """The floor of the failed layer: at each point, the level y~_f below which the bed holds.

    The bed fails where the upward pressure gradient beats its buoyant weight,
    -dp'/dy > c (rho_p - rho_f) g; in the field's terms where the uplift (2/pi) g_y [W/tau]
    exceeds `weight_ratio` Gamma (`theory.failure`: the weight c (rho_p - rho_f) g in the
    units of (2/pi) P0/W). The failed layer is y~_f < y~ < h~ with y~_f the root of
    (2/pi) g_y = Gamma, found by bisection on [-depth, top] (the suction, strongest at the
    surface, weakens downwards); a column that holds to `top` has y~_f = top, one that
    fails to `depth` has y~_f = -depth (the bed's floor, as `theory.failure` clips it).
    With the weight in the particles' velocity, (2/pi) g_y - Gamma, the flow through the
    floor is zero: the exner balance over the failed layer drops no term.
    """

    field: Field
    weight_ratio: float  # Gamma [-]
    depth: float  # [W], the bed's
    top: float  # [W], the plate's lowest point (H - A)/W
    _levels: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def __call__(self, at: Points, shape: tuple[int, ...]) -> Array:
        """y~_f at the points `at`, broadcast to `shape` (cached per point set: the schemes
        ask at the same faces and centres every step)."""
        key = (shape, *(a.tobytes() for a in at))
        if key not in self._levels:
            self._levels[key] = self._bisect(at, shape)
        return self._levels[key]

    def _bisect(self, at: Points, shape: tuple[int, ...]) -> Array:
        def excess(y: Array) -> Array:
            return TWO_OVER_PI * self.field(*at, y, dy=1) - self.weight_ratio

        low, high = np.full(shape, -self.depth), np.full(shape, self.top)
        holds_at_top, fails_at_floor = excess(high) <= 0, excess(low) > 0
        for _ in range(BISECTIONS):
            mid = 0.5 * (low + high)
            up = excess(mid) > 0
            high, low = np.where(up, mid, high), np.where(up, low, mid)
        floor = 0.5 * (low + high)
        return np.where(holds_at_top, self.top, np.where(fails_at_floor, -self.depth, floor))


BISECTIONS = 48  # halvings of [-depth, top]: below 1e-13 W for a bed of a few W


@MODELS.add("exner")
@dataclass(frozen=True)
class Exner(Balance):
    """`exner`: the depth-integrated mass balance h_t + div q = 0, q_i = int_{floor}^{h} U_i dy.

    With U~_i = (2/pi) K dg/dx_i: F_i = (2/pi) [G_i(x, h) - G_i(x, floor)], G = int g dy, and
    S = 0, so the bed volume over the domain is conserved exactly (no flux through the walls).
    The floor is -d, a layer of fixed depth d~ = `mobile_depth`, or with a `failed` floor
    the failed layer's (`FailedFloor`): there a column whose surface is below its floor is
    at rest (F = 0), so what avalanches onto ground that holds stays there.
    Characteristic form (one axis, fixed depth): a = (2/pi) g_x(x, h), b = -dF/dx|_h, which
    for a harmonic field is (2/pi) [g_y(x, h) - g_y(x, -d)] (G_xx = -g_y); computed as -dF/dx
    so that it holds for sampled fields that are harmonic only approximately.

    For g = e^{pi y/2} cos(pi x/2):
      h_t - e^{pi h/2} sin(pi x/2) h_x = (e^{pi h/2} - e^{-pi d/2}) cos(pi x/2).
    Against (2.10) the advection coefficient is 1, not 2/pi: (2.10) advects with the depth
    average of U, the exact balance with U at the surface; and the source loses the floor
    term e^{-pi d/2} (0.208 for d = W).
    """

    field: Field
    mobile_depth: float = 1.0  # d~ = d/W
    failed: FailedFloor | None = None  # the failed layer's floor instead of -d

    def _floor(self, at: Points, h: Array) -> Array:
        if self.failed is None:
            return np.full_like(h, -self.mobile_depth)
        return np.minimum(self.failed(at, h.shape), h)  # an empty layer where h is below

    def speed(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array:
        a = TWO_OVER_PI * self.field(*at, h, **along(axis))
        return a if self.failed is None else np.where(self._floor(at, h) < h, a, 0.0)

    def flux(self, axis: int, at: Points, h: Array, h_x: Array | None = None) -> Array:
        return self._column(axis, at, h, self._floor(at, h), -1)

    def source(self, at: Points, h: Array) -> Array:
        return np.zeros_like(h)

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]:
        if self.failed is not None:
            raise OptionError(
                "exner on the failed layer has no characteristic form (its floor moves with "
                "x); choose a grid scheme"
            )
        floor = np.full_like(h, -self.mobile_depth)
        return self.speed(0, (x,), h), -self._column(0, (x,), h, floor, -1, 2)


def make_model(name: str, field: Field, **layer: object) -> Balance:
    """The variant `name` on `field`; of the moving layer's settings `layer` (`mobile_depth`
    d~, the `failed` floor), each goes to a variant that has it."""
    model = MODELS.get(name)
    takes = inspect.signature(model).parameters
    return model(field, **{k: v for k, v in layer.items() if k in takes})

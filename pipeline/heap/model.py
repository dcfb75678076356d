"""The heap-model variants, each a balance law for the bed height h~(x~, t~) on any bed field.

Every variant is a `Balance`, written in two equivalent forms, so that every scheme can run it:
  conservation form    h_t + dF(x, h, h_x)/dx = S(x, h)     (finite-volume schemes)
  characteristic form  dx/dt = a(x, h),  dh/dt = b(x, h)    (method of characteristics)
with a = dF/dh and b = S - dF/dx|_h. Lengths are in W, time in tau of (2.11), the field g in
P0 (see `field.py`); the factor 2/pi is (64/pi)/32, the ratio of P0's and K's prefactors.

The flux may depend on the local slope h_x (an avalanche flux past the repose slope, DESIGN
section 11): such a model sets `uses_slope`, the grid schemes then pass it h_x at their flux
points, and its diffusivity D = -dF/dh_x [W^2/tau] bounds their time step. Such a flux has no
characteristic form. The fluid-transport variants below ignore h_x.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array, BedField

TWO_OVER_PI = 2.0 / math.pi


class Balance(Protocol):
    """A balance law h_t + dF(x, h, h_x)/dx = S(x, h) for the bed height h~ [W] in t~ [tau].

    flux F [W^2/tau], speed a = dF/dh [W/tau], diffusivity D = -dF/dh_x [W^2/tau] (zero
    unless `uses_slope`), source S [W/tau], and `rates` (a, b) of the characteristic form.
    h_x is None for a model that does not use it. Subclassing gives the slope-free defaults.
    """

    uses_slope: ClassVar[bool] = False

    def flux(self, x: Array, h: Array, h_x: Array | None = None) -> Array: ...

    def speed(self, x: Array, h: Array, h_x: Array | None = None) -> Array: ...

    def source(self, x: Array, h: Array) -> Array: ...

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]: ...

    def diffusivity(self, x: Array, h: Array, h_x: Array | None = None) -> Array:
        return np.zeros_like(h)


@dataclass(frozen=True)
class PaperLinear(Balance):
    """`paper-linear`: (2.10) with exp(pi h~/2) = 1; for (2.1) its solution is (2.12).

    h_t + a0(x) h_x = b0(x), with the depth-averaged velocity a0 = (2/pi) d/dx int^0 g dy and
    the surface uplift b0 = (2/pi) dg/dy at y = 0. For g = e^{pi y/2} cos(pi x/2):
    a0 = -(2/pi) sin(pi x/2), b0 = cos(pi x/2), the coefficients of (2.10).
    """

    field: BedField

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]:
        zero = np.zeros_like(x)
        return TWO_OVER_PI * self.field(x, zero, dx=1, dy=-1), TWO_OVER_PI * self.field(
            x, zero, dy=1
        )

    def flux(self, x: Array, h: Array, h_x: Array | None = None) -> Array:
        return self.rates(x, h)[0] * h

    def speed(self, x: Array, h: Array, h_x: Array | None = None) -> Array:
        return self.rates(x, h)[0]

    def source(self, x: Array, h: Array) -> Array:
        zero = np.zeros_like(x)
        _, b = self.rates(x, h)
        return b + TWO_OVER_PI * self.field(x, zero, dx=2, dy=-1) * h


@dataclass(frozen=True)
class Paper(Balance):
    """`paper`: (2.10) as printed, exp(pi h~/2) kept: the field is evaluated at y = h.

    a = (2/pi) d/dx int^h g dy (the paper's depth average, its floor term dropped and
    1 + h ~ 1), b = (2/pi) dg/dy at y = h; F = int_0^h a dh'.
    """

    field: BedField

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]:
        return TWO_OVER_PI * self.field(x, h, dx=1, dy=-1), TWO_OVER_PI * self.field(x, h, dy=1)

    def flux(self, x: Array, h: Array, h_x: Array | None = None) -> Array:
        f = self.field
        return TWO_OVER_PI * (f(x, h, dx=1, dy=-2) - f(x, np.zeros_like(h), dx=1, dy=-2))

    def speed(self, x: Array, h: Array, h_x: Array | None = None) -> Array:
        return TWO_OVER_PI * self.field(x, h, dx=1, dy=-1)

    def source(self, x: Array, h: Array) -> Array:
        f = self.field
        flux_x = TWO_OVER_PI * (f(x, h, dx=2, dy=-2) - f(x, np.zeros_like(h), dx=2, dy=-2))
        return TWO_OVER_PI * f(x, h, dy=1) + flux_x


@dataclass(frozen=True)
class Exner(Balance):
    """`exner`: the depth-integrated mass balance h_t + dq/dx = 0, q = int_{-d}^{h} U dy.

    With U~ = (2/pi) K dg/dx: F = (2/pi) [G_x(x, h) - G_x(x, -d)], G = int g dy, and S = 0, so
    the bed volume over the domain is conserved exactly (no flux at both ends). The flow
    through the floor of the mobile layer, V(-d), is left out, as (2.6) leaves it out.
    Characteristic form: a = (2/pi) g_x(x, h), b = -dF/dx|_h, which for a harmonic field is
    (2/pi) [g_y(x, h) - g_y(x, -d)] (G_xx = -g_y); computed as -dF/dx so that it holds for
    sampled fields that are harmonic only approximately.

    For g = e^{pi y/2} cos(pi x/2):
      h_t - e^{pi h/2} sin(pi x/2) h_x = (e^{pi h/2} - e^{-pi d/2}) cos(pi x/2).
    Against (2.10) the advection coefficient is 1, not 2/pi: (2.10) advects with the depth
    average of U, the exact balance with U at the surface; and the source loses the floor
    term e^{-pi d/2} (0.208 for d = W).
    """

    field: BedField
    mobile_depth: float = 1.0  # d~ = d/W

    def rates(self, x: Array, h: Array) -> tuple[Array, Array]:
        f = self.field
        floor = np.full_like(h, -self.mobile_depth)
        flux_x = TWO_OVER_PI * (f(x, h, dx=2, dy=-1) - f(x, floor, dx=2, dy=-1))
        return TWO_OVER_PI * f(x, h, dx=1), -flux_x

    def flux(self, x: Array, h: Array, h_x: Array | None = None) -> Array:
        f = self.field
        floor = np.full_like(h, -self.mobile_depth)
        return TWO_OVER_PI * (f(x, h, dx=1, dy=-1) - f(x, floor, dx=1, dy=-1))

    def speed(self, x: Array, h: Array, h_x: Array | None = None) -> Array:
        return TWO_OVER_PI * self.field(x, h, dx=1)

    def source(self, x: Array, h: Array) -> Array:
        return np.zeros_like(h)


# The registry: a name and a constructor (field, *, mobile_depth) -> Balance.
MODELS: dict[str, Callable[..., Balance]] = {
    "paper-linear": lambda field, mobile_depth=1.0: PaperLinear(field),
    "paper": lambda field, mobile_depth=1.0: Paper(field),
    "exner": Exner,
}


def make_model(name: str, field: BedField, *, mobile_depth: float = 1.0) -> Balance:
    if name not in MODELS:
        raise OptionError(f"unknown heap model {name!r}; allowed: {', '.join(MODELS)}")
    return MODELS[name](field, mobile_depth=mobile_depth)

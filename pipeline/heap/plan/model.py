r"""The heap-model variants in plan view: balance laws for h~(x~, z~, t~) on a plan field.

Derivation, from the slice's forms (`pipeline/heap/model.py`). Lengths in W, t~ in tau of
(2.11), g = p_s/P0 (`field.py`); while the bed is mobile Darcy's law gives the particle
velocities along x, across (z) and up:

    U = (2/pi) g_x,   Wz = (2/pi) g_z,   V = (2/pi) g_y       [W/tau]

(2/pi = (64/pi)/32, the ratio of P0's and K's prefactors; K = W/(A f tau) is absorbed in tau).
The particle mass balance U_x + Wz_z + V_y = 0 (c constant), integrated over the mobile layer
-d <= y <= h with Leibniz's rule and the kinematic condition at the surface,
h_t + U h_x + Wz h_z - V = 0 at y = h, gives, the flow through the layer's floor V(-d) left
out as (2.6) leaves it out,

    h_t + dq_x/dx + dq_z/dz = 0,    q_x = int_{-d}^{h} U dy = (2/pi) [G_x(h) - G_x(-d)],
                                    q_z = int_{-d}^{h} Wz dy = (2/pi) [G_z(h) - G_z(-d)],

with G = int g dy (dy = -1 of the field): `exner`, conservative, the volume kept to round-off
(no flux through the four walls). Its characteristic speeds are dq/dh = (2/pi) (g_x, g_z)(h).

(2.8)-(2.10) in plan view advect h with the depth-averaged horizontal velocity (the floor
term dropped and 1 + h ~ 1 as in the slice) and lift it with the surface uplift:

    h_t + a_x h_x + a_z h_z = b,   (a_x, a_z) = (2/pi) (G_x, G_z)(h),   b = (2/pi) g_y(h):

`paper`, the field read at y = h (exp(pi h/2) kept). Written for finite volumes with
F_i(h) = int_0^h a_i dh' = (2/pi) [G2_i(h) - G2_i(0)] (G2 = dy = -2 of the field):

    h_t + dF_x/dx + dF_z/dz = b + dF_x/dx|_h + dF_z/dz|_h.

`paper-linear` reads the field at y = 0 (exp(pi h/2) = 1): a = (2/pi) (G_x, G_z)(0) and
b = (2/pi) g_y(0) do not depend on h, F_i = a_i h, and the source is b + (div a) h with
div a = (2/pi) (G_xx + G_zz)(0) (for a harmonic field -b: h_t + div(a h) = b (1 - h)).

On a field the same across (g_z = 0) every variant is the slice's variant term by term:
q_z = F_z = 0 and the z-terms of the sources vanish.

A plan balance answers `flux(axis, x, z, h)` and `speed(axis, x, z, h)` for axis "x" or "z"
(F [W^2/tau], dF/dh [W/tau]) and `source(x, z, h)` [W/tau], at points (x, z) of any shape.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.model import TWO_OVER_PI
from pipeline.heap.plan.field import PlanBedField

AXES = ("x", "z")


def along(axis: str, order: int = 1) -> dict[str, int]:
    """The field's derivative keyword for `order` derivatives along `axis`."""
    if axis not in AXES:
        raise OptionError(f"axis {axis!r}: allowed {', '.join(AXES)}")
    return {"dx": order} if axis == "x" else {"dz": order}


class PlanBalance(Protocol):
    """h_t + dF_x/dx + dF_z/dz = S for h~ [W] in t~ [tau] (module docstring)."""

    field: PlanBedField

    def flux(self, axis: str, x: Array, z: Array, h: Array) -> Array: ...

    def speed(self, axis: str, x: Array, z: Array, h: Array) -> Array: ...

    def source(self, x: Array, z: Array, h: Array) -> Array: ...


@dataclass(frozen=True)
class PlanPaperLinear:
    """`paper-linear` in plan view: h_t + a . grad h = b with a, b read at y = 0."""

    field: PlanBedField

    def speed(self, axis: str, x: Array, z: Array, h: Array) -> Array:
        return TWO_OVER_PI * self.field(x, z, np.zeros_like(h), dy=-1, **along(axis))

    def flux(self, axis: str, x: Array, z: Array, h: Array) -> Array:
        return self.speed(axis, x, z, h) * h

    def source(self, x: Array, z: Array, h: Array) -> Array:
        f, zero = self.field, np.zeros_like(h)
        spread = f(x, z, zero, dx=2, dy=-1) + f(x, z, zero, dz=2, dy=-1)
        return TWO_OVER_PI * f(x, z, zero, dy=1) + TWO_OVER_PI * spread * h


@dataclass(frozen=True)
class PlanPaper:
    """`paper` in plan view: (2.10) as printed in both directions, the field read at y = h."""

    field: PlanBedField

    def speed(self, axis: str, x: Array, z: Array, h: Array) -> Array:
        return TWO_OVER_PI * self.field(x, z, h, dy=-1, **along(axis))

    def flux(self, axis: str, x: Array, z: Array, h: Array) -> Array:
        return self._bend(axis, x, z, h, 1)

    def source(self, x: Array, z: Array, h: Array) -> Array:
        bend = self._bend("x", x, z, h, 2) + self._bend("z", x, z, h, 2)
        return TWO_OVER_PI * self.field(x, z, h, dy=1) + bend

    def _bend(self, axis: str, x: Array, z: Array, h: Array, order: int) -> Array:
        """(2/pi) d^order/d axis^order [G2(h) - G2(0)]: F_axis (order 1) or dF/d axis|_h."""
        f, d = self.field, along(axis, order)
        return TWO_OVER_PI * (f(x, z, h, dy=-2, **d) - f(x, z, np.zeros_like(h), dy=-2, **d))


@dataclass(frozen=True)
class PlanExner:
    """`exner` in plan view: h_t + div q = 0, q = int_{-d}^{h} (U, Wz) dy; d~ = mobile_depth."""

    field: PlanBedField
    mobile_depth: float = 1.0  # d~ = d/W

    def speed(self, axis: str, x: Array, z: Array, h: Array) -> Array:
        return TWO_OVER_PI * self.field(x, z, h, **along(axis))

    def flux(self, axis: str, x: Array, z: Array, h: Array) -> Array:
        f, d = self.field, along(axis)
        floor = np.full_like(h, -self.mobile_depth)
        return TWO_OVER_PI * (f(x, z, h, dy=-1, **d) - f(x, z, floor, dy=-1, **d))

    def source(self, x: Array, z: Array, h: Array) -> Array:
        return np.zeros_like(h)


# The registry, named as the slice's models: a constructor (field, *, mobile_depth).
PLAN_MODELS: dict[str, Callable[..., PlanBalance]] = {
    "paper-linear": lambda field, mobile_depth=1.0: PlanPaperLinear(field),
    "paper": lambda field, mobile_depth=1.0: PlanPaper(field),
    "exner": PlanExner,
}


def make_plan_model(name: str, field: PlanBedField, *, mobile_depth: float = 1.0) -> PlanBalance:
    if name not in PLAN_MODELS:
        raise OptionError(
            f"unknown plan-view heap model {name!r}; allowed: {', '.join(PLAN_MODELS)}"
        )
    return PLAN_MODELS[name](field, mobile_depth=mobile_depth)

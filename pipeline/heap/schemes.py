"""Numerical schemes for h_t + dF(x, h)/dx = S(x, h) on a uniform cell-centred grid.

A grid scheme is a pure spatial operator `(model, x, h, dx) -> dh/dt` paired with a
strong-stability-preserving Runge-Kutta stepper; the time loop lives in `solve.py`. Boundaries
are no-flux walls at x = 0 and x = length: ghost cells mirror the solution and the boundary
fluxes are zero, so a conservative model (`exner`) keeps its volume to round-off. The method
of characteristics integrates the characteristic form instead (`characteristics.py`).

A model whose flux depends on the slope (`Balance.uses_slope`) gets h_x where its flux is
evaluated: the two-point difference (h_{i+1} - h_i)/dx at each face (upwind, MUSCL), the
fourth-order central difference at each flux node (WENO5, whose nodes are the cell centres).
For a purely diffusive flux F = -D h_x this makes the schemes the second-order (upwind, MUSCL)
and fourth-order (WENO5) central discretisations of D h_xx. Slope-free models get h_x = None.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.model import Balance

Operator = Callable[[Balance, Array, Array, float], Array]


@dataclass(frozen=True)
class Scheme:
    name: str
    order: int | None  # design order of accuracy; None: exact at the nodes up to an ODE tolerance
    cfl: float  # default Courant number: dt = cfl dx / max|a|
    cfl_max: float  # the stability limit of the scheme with its stepper
    operator: Operator | None  # None: not a grid scheme (method of characteristics)
    stages: tuple[tuple[float, float, float], ...] = ()  # SSP-RK: u_i = c0 u + c1 u_{i-1} + c2 dt L
    description: str = ""


SCHEMES: dict[str, Scheme] = {}


def register(scheme: Scheme) -> Scheme:
    SCHEMES[scheme.name] = scheme
    return scheme


def get_scheme(name: str) -> Scheme:
    if name not in SCHEMES:
        raise OptionError(f"unknown heap scheme {name!r}; allowed: {', '.join(SCHEMES)}")
    return SCHEMES[name]


def _mirror(values: Array, n: int) -> Array:
    """Pad with n mirrored ghost cells at both walls."""
    return np.concatenate([values[n - 1 :: -1], values, values[: -n - 1 : -1]])


def _ghost_x(x: Array, dx: float, n: int) -> Array:
    """Cell centres extended by n mirrored cells (x reflected in each wall)."""
    left = x[0] - dx / 2.0
    right = x[-1] + dx / 2.0
    return np.concatenate([2 * left - x[n - 1 :: -1], x, 2 * right - x[: -n - 1 : -1]])


def _divergence(model: Balance, x: Array, h: Array, dx: float, face_flux: Array) -> Array:
    """dh/dt from interior face fluxes (len n-1), with zero flux through both walls."""
    flux = np.concatenate([[0.0], face_flux, [0.0]])
    return -(flux[1:] - flux[:-1]) / dx + model.source(x, h)


def _face_slope(model: Balance, h: Array, dx: float) -> Array | None:
    """h_x at the interior faces, (h_{i+1} - h_i)/dx, for a model that asks for it."""
    return np.diff(h) / dx if model.uses_slope else None


def _node_slope(model: Balance, h: Array, dx: float, n: int) -> Array | None:
    """h_x at the cell centres padded by n mirrored ghosts, fourth-order central differences."""
    if not model.uses_slope:
        return None
    g = _mirror(h, n + 2)
    return (g[:-4] - 8.0 * g[1:-3] + 8.0 * g[3:-1] - g[4:]) / (12.0 * dx)


def _riemann(
    model: Balance, xf: Array, left: Array, right: Array, slope: Array | None = None
) -> Array:
    """Upwind flux at faces xf; local Lax-Friedrichs where the speed changes sign.

    `slope` (h_x at the faces, or None) is the same on both sides: the face's one slope.
    """
    fl, fr = model.flux(xf, left, slope), model.flux(xf, right, slope)
    sl, sr = model.speed(xf, left, slope), model.speed(xf, right, slope)
    alpha = np.maximum(np.abs(sl), np.abs(sr))
    rusanov = 0.5 * (fl + fr) - 0.5 * alpha * (right - left)
    return np.where((sl >= 0) & (sr >= 0), fl, np.where((sl <= 0) & (sr <= 0), fr, rusanov))


def upwind(model: Balance, x: Array, h: Array, dx: float) -> Array:
    """First-order Godunov-type upwind finite volumes."""
    xf = 0.5 * (x[1:] + x[:-1])
    slope = _face_slope(model, h, dx)
    return _divergence(model, x, h, dx, _riemann(model, xf, h[:-1], h[1:], slope))


def muscl(model: Balance, x: Array, h: Array, dx: float) -> Array:
    """Second-order MUSCL reconstruction with the van Leer limiter."""
    g = _mirror(h, 1)
    back, fwd = g[1:-1] - g[:-2], g[2:] - g[1:-1]
    slope = np.where(back * fwd > 0, 2.0 * back * fwd / np.where(back + fwd == 0, 1, back + fwd), 0)
    left = (h + 0.5 * slope)[:-1]
    right = (h - 0.5 * slope)[1:]
    xf = 0.5 * (x[1:] + x[:-1])
    face_slope = _face_slope(model, h, dx)
    return _divergence(model, x, h, dx, _riemann(model, xf, left, right, face_slope))


def _weno5_face(v: Array) -> Array:
    """WENO-Z reconstruction at i+1/2 from the five values v[i-2..i+2] (columns of v)."""
    a, b, c, d, e = v
    q0 = (2 * a - 7 * b + 11 * c) / 6
    q1 = (-b + 5 * c + 2 * d) / 6
    q2 = (2 * c + 5 * d - e) / 6
    s0 = 13 / 12 * (a - 2 * b + c) ** 2 + 0.25 * (a - 4 * b + 3 * c) ** 2
    s1 = 13 / 12 * (b - 2 * c + d) ** 2 + 0.25 * (b - d) ** 2
    s2 = 13 / 12 * (c - 2 * d + e) ** 2 + 0.25 * (3 * c - 4 * d + e) ** 2
    tau5 = np.abs(s0 - s2)
    # eps = 1e-6 (heights are O(0.1-1)): smaller values let the weights wander on smooth but
    # nearly linear data and cost the fifth order on coarse grids (measured: tests/test_heap).
    eps = 1e-6
    w0 = 0.1 * (1 + tau5 / (s0 + eps))
    w1 = 0.6 * (1 + tau5 / (s1 + eps))
    w2 = 0.3 * (1 + tau5 / (s2 + eps))
    return (w0 * q0 + w1 * q1 + w2 * q2) / (w0 + w1 + w2)


def weno5(model: Balance, x: Array, h: Array, dx: float) -> Array:
    """Fifth-order finite-difference WENO-Z with global Lax-Friedrichs flux splitting."""
    n = 3
    xg, hg = _ghost_x(x, dx, n), _mirror(h, n)
    slope = _node_slope(model, h, dx, n)
    f = model.flux(xg, hg, slope)
    alpha = np.max(np.abs(model.speed(xg, hg, slope)))
    plus, minus = 0.5 * (f + alpha * hg), 0.5 * (f - alpha * hg)
    m = h.size
    # interior faces i+1/2, i = 0..m-2, in ghosted indices j = i + n
    j = np.arange(n, n + m - 1)
    from_left = _weno5_face(np.stack([plus[j + s] for s in (-2, -1, 0, 1, 2)]))
    from_right = _weno5_face(np.stack([minus[j + 1 - s] for s in (-2, -1, 0, 1, 2)]))
    return _divergence(model, x, h, dx, from_left + from_right)


EULER = ((0.0, 1.0, 1.0),)
SSPRK2 = ((0.0, 1.0, 1.0), (0.5, 0.5, 0.5))
SSPRK3 = ((0.0, 1.0, 1.0), (0.75, 0.25, 0.25), (1 / 3, 2 / 3, 2 / 3))

# Stability limits: upwind + Euler is monotone for cfl <= 1; MUSCL (TVD limiter) with SSP-RK2
# and WENO5 with SSP-RK3 are held to the same bound (SSP coefficient 1), which the tests check.
register(Scheme("upwind", 1, 0.9, 1.0, upwind, EULER, "first-order upwind, forward Euler"))
register(Scheme("muscl", 2, 0.5, 1.0, muscl, SSPRK2, "MUSCL with van Leer limiter, SSP-RK2"))
register(Scheme("weno5", 5, 0.5, 1.0, weno5, SSPRK3, "WENO5-Z finite differences, SSP-RK3"))
register(
    Scheme("characteristics", None, 0.0, math.inf, None, (), "method of characteristics, DOP853")
)


def step(scheme: Scheme, model: Balance, x: Array, h: Array, dx: float, dt: float) -> Array:
    """One SSP Runge-Kutta step of a grid scheme (Shu-Osher form)."""
    if scheme.operator is None:
        raise OptionError(f"scheme {scheme.name!r} is not a grid scheme")
    u = h
    for c0, c1, c2 in scheme.stages:
        u = c0 * h + c1 * u + c2 * dt * scheme.operator(model, x, u, dx)
    return u

"""Numerical schemes for h_t + sum_i dF_i(x, h)/dx_i = S(x, h) on a uniform cell-centred grid
of one or two horizontal axes (`grid.py`).

A grid scheme is its face fluxes along one axis, `faces(model, grid, axis, lines)`, computed
on every grid line along that axis at once (`Grid.along`), paired with a strong-stability-
preserving Runge-Kutta stepper; the spatial operator sums the axes dimension by dimension,

    dh/dt = -sum_i (F_i[+1/2] - F_i[-1/2]) / dx_i + S,

and the time loop lives in `solve.py`. Boundaries are no-flux walls at 0 and the length of
each axis: ghost cells mirror the solution and the wall fluxes are zero, so a conservative
model (`exner`) keeps its volume to round-off. The method of characteristics integrates the
characteristic form instead (`characteristics.py`, one axis only).

A model whose flux depends on the slope (`Balance.uses_slope`) gets h_x along the axis where
its flux is evaluated: the two-point difference (h_{i+1} - h_i)/dx at each face (upwind,
MUSCL), the fourth-order central difference at each flux node (WENO5, whose nodes are the
cell centres). For a purely diffusive flux F = -D h_x this makes the schemes the second-order
(upwind, MUSCL) and fourth-order (WENO5) central discretisations of D h_xx.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.grid import Grid
from pipeline.heap.model import Balance
from pipeline.registry import HEAP_SCHEMES, Registry

# (model, grid, axis, h along it) -> the fluxes at the interior faces of every grid line
Faces = Callable[[Balance, Grid, int, Array], Array]


@dataclass(frozen=True)
class Scheme:
    name: str
    order: int | None  # design order of accuracy; None: exact at the nodes up to an ODE tolerance
    cfl: float  # default Courant number: dt = cfl / sum_i max|a_i| / dx_i
    cfl_max: float  # the stability limit of the scheme with its stepper
    faces: Faces | None  # None: not a grid scheme (method of characteristics)
    stages: tuple[tuple[float, float, float], ...] = ()  # SSP-RK: u_i = c0 u + c1 u_{i-1} + c2 dt L
    description: str = ""

    def operator(self, model: Balance, grid: Grid, h: Array) -> Array:
        """dh/dt: the face fluxes of every axis, zero through the walls, and the source."""
        if self.faces is None:
            raise OptionError(f"scheme {self.name!r} is not a grid scheme")
        change = []
        for axis, d in enumerate(grid.spacing):
            inner = self.faces(model, grid, axis, grid.along(axis, h))
            wall = np.zeros((*inner.shape[:-1], 1))
            flux = np.concatenate([wall, inner, wall], axis=-1)
            change.append(grid.along(axis, np.diff(flux, axis=-1) / d))
        # summed from the first axis, not from 0: -0.0 stays -0.0, as on one axis alone
        return -sum(change[1:], change[0]) + model.source(grid.at_centres(), h)


SCHEMES: Registry[Scheme] = HEAP_SCHEMES


def _mirror(values: Array, n: int) -> Array:
    """Pad each grid line (the last axis) with n mirrored ghost cells at both walls."""
    return np.concatenate([values[..., n - 1 :: -1], values, values[..., : -n - 1 : -1]], axis=-1)


def _ghost(s: Array, ds: float, n: int) -> Array:
    """Cell centres extended by n mirrored cells (reflected in each wall)."""
    left = s[0] - ds / 2.0
    right = s[-1] + ds / 2.0
    return np.concatenate([2 * left - s[n - 1 :: -1], s, 2 * right - s[: -n - 1 : -1]])


def _face_points(grid: Grid, axis: int) -> tuple[Array, ...]:
    s = grid.centres[axis]
    return grid.points(axis, 0.5 * (s[1:] + s[:-1]))


def _face_slope(model: Balance, h: Array, ds: float) -> Array | None:
    """h_x at the interior faces, (h_{i+1} - h_i)/dx, for a model that asks for it."""
    return np.diff(h, axis=-1) / ds if model.uses_slope else None


def _node_slope(model: Balance, h: Array, ds: float, n: int) -> Array | None:
    """h_x at the cell centres padded by n mirrored ghosts, fourth-order central differences."""
    if not model.uses_slope:
        return None
    g = _mirror(h, n + 2)
    return (g[..., :-4] - 8.0 * g[..., 1:-3] + 8.0 * g[..., 3:-1] - g[..., 4:]) / (12.0 * ds)


def _riemann(
    model: Balance, axis: int, at: tuple[Array, ...], left: Array, right: Array, slope=None
) -> Array:
    """Upwind flux at faces `at`; local Lax-Friedrichs where the speed changes sign.

    `slope` (h_x at the faces, or None) is the same on both sides: the face's one slope.
    """
    fl, fr = model.flux(axis, at, left, slope), model.flux(axis, at, right, slope)
    sl, sr = model.speed(axis, at, left, slope), model.speed(axis, at, right, slope)
    alpha = np.maximum(np.abs(sl), np.abs(sr))
    rusanov = 0.5 * (fl + fr) - 0.5 * alpha * (right - left)
    return np.where((sl >= 0) & (sr >= 0), fl, np.where((sl <= 0) & (sr <= 0), fr, rusanov))


def upwind(model: Balance, grid: Grid, axis: int, h: Array) -> Array:
    """First-order Godunov-type upwind finite volumes."""
    slope = _face_slope(model, h, grid.spacing[axis])
    return _riemann(model, axis, _face_points(grid, axis), h[..., :-1], h[..., 1:], slope)


def muscl(model: Balance, grid: Grid, axis: int, h: Array) -> Array:
    """Second-order MUSCL reconstruction with the van Leer limiter."""
    g = _mirror(h, 1)
    back, fwd = g[..., 1:-1] - g[..., :-2], g[..., 2:] - g[..., 1:-1]
    slope = np.where(back * fwd > 0, 2.0 * back * fwd / np.where(back + fwd == 0, 1, back + fwd), 0)
    left = (h + 0.5 * slope)[..., :-1]
    right = (h - 0.5 * slope)[..., 1:]
    face_slope = _face_slope(model, h, grid.spacing[axis])
    return _riemann(model, axis, _face_points(grid, axis), left, right, face_slope)


def _weno5_face(v: Array) -> Array:
    """WENO-Z reconstruction at i+1/2 from the five values v[i-2..i+2] (the first axis of v)."""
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


def weno5(model: Balance, grid: Grid, axis: int, h: Array) -> Array:
    """Fifth-order finite-difference WENO-Z with global Lax-Friedrichs flux splitting (alpha
    the largest speed along the axis over the whole grid)."""
    n, ds = 3, grid.spacing[axis]
    at, hg = grid.points(axis, _ghost(grid.centres[axis], ds, n)), _mirror(h, n)
    slope = _node_slope(model, h, ds, n)
    f = model.flux(axis, at, hg, slope)
    alpha = np.max(np.abs(model.speed(axis, at, hg, slope)))
    plus, minus = 0.5 * (f + alpha * hg), 0.5 * (f - alpha * hg)
    # interior faces i+1/2, i = 0..m-2, in ghosted indices j = i + n
    j = np.arange(n, n + h.shape[-1] - 1)
    from_left = _weno5_face(np.stack([plus[..., j + s] for s in (-2, -1, 0, 1, 2)]))
    from_right = _weno5_face(np.stack([minus[..., j + 1 - s] for s in (-2, -1, 0, 1, 2)]))
    return from_left + from_right


EULER = ((0.0, 1.0, 1.0),)
SSPRK2 = ((0.0, 1.0, 1.0), (0.5, 0.5, 0.5))
SSPRK3 = ((0.0, 1.0, 1.0), (0.75, 0.25, 0.25), (1 / 3, 2 / 3, 2 / 3))

# Stability limits: upwind + Euler is monotone for cfl <= 1; MUSCL (TVD limiter) with SSP-RK2
# and WENO5 with SSP-RK3 are held to the same bound (SSP coefficient 1), which the tests check.
# On two axes the unsplit update is held to the same bound on the summed Courant number.
for _scheme in (
    Scheme("upwind", 1, 0.9, 1.0, upwind, EULER, "first-order upwind, forward Euler"),
    Scheme("muscl", 2, 0.5, 1.0, muscl, SSPRK2, "MUSCL with van Leer limiter, SSP-RK2"),
    Scheme("weno5", 5, 0.5, 1.0, weno5, SSPRK3, "WENO5-Z finite differences, SSP-RK3"),
    Scheme("characteristics", None, 0.0, math.inf, None, (), "method of characteristics, DOP853"),
):
    SCHEMES.register(_scheme.name, _scheme)


def step(scheme: Scheme, model: Balance, grid: Grid, h: Array, dt: float) -> Array:
    """One SSP Runge-Kutta step of a grid scheme (Shu-Osher form)."""
    u = h
    for c0, c1, c2 in scheme.stages:
        u = c0 * h + c1 * u + c2 * dt * scheme.operator(model, grid, u)
    return u

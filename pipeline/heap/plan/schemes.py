"""Plan-view schemes for h_t + dF_x/dx + dF_z/dz = S on a uniform cell-centred grid.

h is held as h[j, i] = h(z_j, x_i): rows across (z), columns along the plate (x), the
layout of a 3D tier's p_s(z, x). A scheme is a pure spatial operator
`(model, grid, h) -> dh/dt`, built dimension by dimension from the slice's schemes
(`pipeline/heap/schemes.py`): each direction's face fluxes by the slice's reconstruction and
upwinding applied to every grid line at once, then

    dh/dt = -(F_x[i+1/2] - F_x[i-1/2]) / dx - (F_z[j+1/2] - F_z[j-1/2]) / dz + S.

Walls at x~ = 0, length and z~ = 0, breadth: ghost cells mirror the solution (x or z reflected
in the wall) and the wall fluxes are zero, so `exner` keeps its volume to round-off. The steppers
are the slice's SSP Runge-Kutta stages; the stable step (`PlanGrid.step_size`) is
dt = cfl / (max|a_x|/dx + max|a_z|/dz) from the characteristic speeds a = dF/dh.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.plan.model import PlanBalance
from pipeline.heap.schemes import EULER, SSPRK2, SSPRK3, _ghost_x, _weno5_face


@dataclass(frozen=True)
class PlanGrid:
    """Cell centres x (cells_x,) and z (cells_z,) [W] with spacings dx, dz [W]."""

    x: Array
    z: Array
    dx: float
    dz: float

    @classmethod
    def cells(cls, length: float, breadth: float, cells_x: int, cells_z: int) -> PlanGrid:
        dx, dz = length / cells_x, breadth / cells_z
        return cls((np.arange(cells_x) + 0.5) * dx, (np.arange(cells_z) + 0.5) * dz, dx, dz)

    @property
    def shape(self) -> tuple[int, int]:
        return self.z.size, self.x.size

    def centres(self) -> tuple[Array, Array]:
        """(x, z) of the cell centres, (1, cells_x) and (cells_z, 1): they broadcast to h."""
        return self.x[None, :], self.z[:, None]

    def line(self, axis: str) -> tuple[Array, float, Array]:
        """Along `axis`: its centres, spacing, and the other axis's centres."""
        return (self.x, self.dx, self.z) if axis == "x" else (self.z, self.dz, self.x)


def lines(axis: str, h: Array) -> Array:
    """h with the `axis` direction last: every grid line along it is a row."""
    return h if axis == "x" else h.T


def points(axis: str, s: Array, other: Array) -> tuple[Array, Array]:
    """(x, z) of the points at positions s along `axis` on every line (rows: `other`), as a
    tensor grid: (1, s) and (other, 1), which broadcast to the lines (and which a `PlanField`
    evaluates by tables per axis)."""
    along_, across = s[None, :], other[:, None]
    return (along_, across) if axis == "x" else (across, along_)


def _mirror(values: Array, n: int) -> Array:
    """Pad each row with n mirrored ghost cells at both walls."""
    return np.concatenate([values[:, n - 1 :: -1], values, values[:, : -n - 1 : -1]], axis=1)


def _riemann(model: PlanBalance, axis: str, x: Array, z: Array, left: Array, right: Array) -> Array:
    """The slice's face flux: upwind, local Lax-Friedrichs where the speed changes sign."""
    fl, fr = model.flux(axis, x, z, left), model.flux(axis, x, z, right)
    sl, sr = model.speed(axis, x, z, left), model.speed(axis, x, z, right)
    alpha = np.maximum(np.abs(sl), np.abs(sr))
    rusanov = 0.5 * (fl + fr) - 0.5 * alpha * (right - left)
    return np.where((sl >= 0) & (sr >= 0), fl, np.where((sl <= 0) & (sr <= 0), fr, rusanov))


def _faces(s: Array) -> Array:
    return 0.5 * (s[1:] + s[:-1])


def upwind_faces(model: PlanBalance, grid: PlanGrid, axis: str, h: Array) -> Array:
    """First-order Godunov-type upwind fluxes at the interior faces along `axis`."""
    s, _, other = grid.line(axis)
    x, z = points(axis, _faces(s), other)
    return _riemann(model, axis, x, z, h[:, :-1], h[:, 1:])


def muscl_faces(model: PlanBalance, grid: PlanGrid, axis: str, h: Array) -> Array:
    """MUSCL fluxes, van Leer-limited slopes along `axis` (a TVD limiter)."""
    g = _mirror(h, 1)
    back, fwd = g[:, 1:-1] - g[:, :-2], g[:, 2:] - g[:, 1:-1]
    slope = np.where(back * fwd > 0, 2.0 * back * fwd / np.where(back + fwd == 0, 1, back + fwd), 0)
    s, _, other = grid.line(axis)
    x, z = points(axis, _faces(s), other)
    return _riemann(model, axis, x, z, (h + 0.5 * slope)[:, :-1], (h - 0.5 * slope)[:, 1:])


def weno5_faces(model: PlanBalance, grid: PlanGrid, axis: str, h: Array) -> Array:
    """WENO5-Z fluxes with global Lax-Friedrichs splitting along `axis` (alpha over the grid)."""
    n = 3
    s, ds, other = grid.line(axis)
    x, z = points(axis, _ghost_x(s, ds, n), other)
    hg = _mirror(h, n)
    f = model.flux(axis, x, z, hg)
    alpha = np.max(np.abs(model.speed(axis, x, z, hg)))
    plus, minus = 0.5 * (f + alpha * hg), 0.5 * (f - alpha * hg)
    j = np.arange(n, n + h.shape[1] - 1)  # interior faces i+1/2 in ghosted indices
    from_left = _weno5_face(np.stack([plus[:, j + k] for k in (-2, -1, 0, 1, 2)]))
    from_right = _weno5_face(np.stack([minus[:, j + 1 - k] for k in (-2, -1, 0, 1, 2)]))
    return from_left + from_right


Faces = Callable[[PlanBalance, PlanGrid, str, Array], Array]


def divergence(faces: Faces, model: PlanBalance, grid: PlanGrid, h: Array) -> Array:
    """dh/dt: the face fluxes of both directions, zero through the four walls, and S."""
    change = []
    for axis in ("x", "z"):
        inner = faces(model, grid, axis, lines(axis, h))
        wall = np.zeros((inner.shape[0], 1))
        flux = np.concatenate([wall, inner, wall], axis=1)
        change.append(lines(axis, (flux[:, 1:] - flux[:, :-1]) / grid.line(axis)[1]))
    x, z = grid.centres()
    return -change[0] - change[1] + model.source(x, z, h)


@dataclass(frozen=True)
class PlanScheme:
    name: str
    order: int  # design order of accuracy
    cfl: float  # default Courant number: dt = cfl / (max|a_x|/dx + max|a_z|/dz)
    cfl_max: float  # the stability limit of the scheme with its stepper
    faces: Faces
    stages: tuple[tuple[float, float, float], ...]  # SSP-RK: u_i = c0 u + c1 u_{i-1} + c2 dt L
    description: str = ""

    def operator(self, model: PlanBalance, grid: PlanGrid, h: Array) -> Array:
        return divergence(self.faces, model, grid, h)


PLAN_SCHEMES: dict[str, PlanScheme] = {}


def register(scheme: PlanScheme) -> PlanScheme:
    PLAN_SCHEMES[scheme.name] = scheme
    return scheme


def get_plan_scheme(name: str) -> PlanScheme:
    if name not in PLAN_SCHEMES:
        raise OptionError(
            f"unknown plan-view heap scheme {name!r}; allowed: {', '.join(PLAN_SCHEMES)}"
        )
    return PLAN_SCHEMES[name]


# The slice's schemes and Courant numbers; the unsplit two-direction update is held to the
# slice's bound on the summed Courant number (upwind + Euler is monotone for it <= 1).
register(PlanScheme("upwind", 1, 0.9, 1.0, upwind_faces, EULER, "first-order upwind, Euler"))
register(PlanScheme("muscl", 2, 0.5, 1.0, muscl_faces, SSPRK2, "MUSCL van Leer, SSP-RK2"))
register(PlanScheme("weno5", 5, 0.5, 1.0, weno5_faces, SSPRK3, "WENO5-Z by dimension, SSP-RK3"))


def step(scheme: PlanScheme, model: PlanBalance, grid: PlanGrid, h: Array, dt: float) -> Array:
    """One SSP Runge-Kutta step (Shu-Osher form, the slice's `schemes.step`)."""
    u = h
    for c0, c1, c2 in scheme.stages:
        u = c0 * h + c1 * u + c2 * dt * scheme.operator(model, grid, u)
    return u

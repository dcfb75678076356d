"""Tier `potential3d`: the `potential` tier in the scene's real three-dimensional tank.

Laplace's equation for the velocity potential phi_1 [m] of a unit upward plate velocity,

    d2 phi/dx2 + d2 phi/dy2 + d2 phi/dz2 = 0,

on the quarter domain 0 <= x <= L (tank.half_width), 0 <= z <= B (tank.half_span),
0 <= y <= H_water (tank.water_depth), with the plate, the box 0 <= x <= W, 0 <= z <= b =
span/2, H <= y <= H + t_p, cut out (docs/design.md, "Three dimensions"). Boundary conditions:
d(phi)/dn =
n_y v(x, z) on the plate's faces (v = 1 for a rigid plate; for a flexible one its shape
w(x, z)/A from `plate.deflection_xz`: the beam's or a measured one extruded across the span,
the plate FEM's over the plate, `added_mass` its water), phi = 0 on the pressure-release
lid, no flux through the end wall x = L, the side wall z = B, the (low-permeability) bed y = 0
and the symmetry planes x = 0 and z = 0. As in the 2D tier the plate velocity is
A omega cos(omega t), so p = -rho d(phi)/dt = rho A omega^2 phi_1 sin(omega t) and the in-phase
bed pressure is

    p_s(x, z) = rho A omega^2 phi_1(x, 0, z)   [Pa].

On a grown bed (`solve(bed_height=)`) the grid stays the flat bed's and the bed cuts it at
its own height (shaved cells, Adcroft, Hill & Marshall 1997, Mon. Weather Rev. 125, 2293):
each column's floor lies at the bed's height f at its centre, the cell f falls in keeps its
part above f, the cells below are taken out, and a face between two columns is open from the
bed's height there (linear between their centres) up; p_s is read on the floor at f
(`potential.on_floor`). The floor thus moves with the heap continuously, and f = 0 is the
flat bed bit for bit.

Finite volumes, cell-centred (seven-point), on a rectilinear grid graded away from the plate's
edges: cell size h(d) = h_f (1 + GROWTH d / l) at a distance d from the nearest plate edge
(l = W along x, b across, min(W, b) up), capped at CAP times the coarser edge size, h_f such
that n cells span W (and n span b). A grid of n = n0 2^k cells is the graded grid of
n0 >= BASE_CELLS with every cell bisected k times, so the grids of a convergence study
(`pipeline.studies.convergence3d`) are nested. The scheme is second order for a smooth
solution; the plate's edges are re-entrant 270 degree wedges where phi ~ r^(2/3), which limits
a value on the bed to O(h^(4/3)) asymptotically. The symmetric positive definite system is
solved by conjugate gradients preconditioned with classical (Ruge-Stuben) algebraic multigrid
(pyamg), to a relative residual of TOLERANCE.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pyamg
import scipy.sparse as sp
import xarray as xr
from numpy.typing import NDArray
from scipy.optimize import brentq

from pipeline import archive, plate, theory
from pipeline.archive import cf
from pipeline.bed import (
    BedPressure,
    PlanField,
    bilinear,
    modes_across,
    modes_for,
    projection_ratio,
    uniform_samples,
)
from pipeline.errors import OptionError, SolverError
from pipeline.foam.sampling import BED_LINE_FRACTIONS
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene
from pipeline.tiers import (
    Grown,
    Wets,
    register,
)
from pipeline.tiers.grown import bed_height, suction, surface_fit
from pipeline.tiers.potential import Potential, flow_at, inviscid_bed, on_floor

Array = NDArray[np.float64]
MIN_CELLS = 4  # cells across W, as the 2D tier: fewer leave the profile under the plate 3 samples
BASE_CELLS = 6  # the coarsest graded grid that finer ones bisect (`base_cells`)
DEFAULT_CELLS = 16
GRIDS = (8, 12, 16, 24, 32)  # the grids the fidelity ladder measures
QUICK_GRIDS = (8, 12, 16)
GROWTH = 8.0  # cell size grows by GROWTH h_f per W of distance from a plate edge
CAP = 16.0  # ... up to CAP h_f (toward the walls and the lid; `_graded`)
TOLERANCE = 1e-6  # relative residual |b - A phi| / |b|: moves Pi by < 1e-8 (measured)
DESIGN_ORDER = 2.0  # the seven-point finite-volume scheme on a smooth solution
EDGE_ORDER = 4.0 / 3.0  # 2 lambda, lambda = pi / (3 pi / 2): the plate edge's wedge


@dataclass(frozen=True)
class Grid:
    """Face coordinates along x, y, z [m], the fluid mask of the cells (x, y, z) about the
    plate, and the bed's height at each column's centre (x, z) [m]: 0 on the flat bed, the
    heap's on a grown one (`grown`; module docstring)."""

    xf: Array
    yf: Array
    zf: Array
    fluid: NDArray[np.bool_]
    floor: Array

    @staticmethod
    def centres(faces: Array) -> Array:
        return 0.5 * (faces[1:] + faces[:-1])

    @property
    def open(self) -> NDArray[np.bool_]:
        """The cells the flow fills: fluid, with part of their height above the bed."""
        return self.fluid & (self.yf[None, 1:, None] > self.floor[:, None, :])

    @property
    def heights(self) -> Array:
        """Each cell's fluid height (x, y, z) [m]: its width along y, from the floor up in
        the cell the floor cuts (negative below it, where no cell is open)."""
        return self.yf[None, 1:, None] - np.maximum(
            self.yf[None, :-1, None], self.floor[:, None, :]
        )

    def side_heights(self, axis: int) -> Array:
        """The open height [m] of each face across x (axis 0) or z (axis 2) between the
        cells of one level: their full height, but in the cell of the higher of the two
        floors from the bed's height at the face up, the bed linear between the columns'
        centres. (x - 1, y, z) or (x, y, z - 1)."""
        widths = np.diff(self.xf if axis == 0 else self.zf)
        lo, hi = [slice(None)] * 3, [slice(None)] * 3
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        shape = [1, 1, 1]
        shape[axis] = -1
        w_lo, w_hi = widths[:-1].reshape(shape), widths[1:].reshape(shape)
        f_lo, f_hi = self.floor[:, None, :][tuple(lo)], self.floor[:, None, :][tuple(hi)]
        at_face = (w_hi * f_lo + w_lo * f_hi) / (w_lo + w_hi)
        level = np.searchsorted(self.yf, np.maximum(f_lo, f_hi), side="right") - 1
        rows = np.arange(self.yf.size - 1)[None, :, None]
        bottom = np.where(rows == level, at_face, self.yf[None, :-1, None])
        return self.yf[None, 1:, None] - bottom

    def grown(self, bed_height: Callable[[Array, Array], Array]) -> Grid:
        """The grid on the bed grown to `bed_height`(x (n, 1), z (1, m)) [m] -> [m] at the
        columns' centres."""
        x, z = Grid.centres(self.xf), Grid.centres(self.zf)
        floor = np.broadcast_to(bed_height(x[:, None], z[None, :]), (x.size, z.size))
        return replace(self, floor=np.asarray(floor, float))


@dataclass(frozen=True)
class Potential3DSolution:
    x: Array  # 0, then the cell centres along the bed [m]
    z: Array  # 0, then the cell centres across the bed [m]
    phi_bed: Array  # phi_1(x, 0, z) [m], shape (z, x)
    p_s: Array  # in-phase bed pressure amplitude [Pa], shape (z, x)
    cells: int
    iterations: int
    residual: float  # the solve's relative residual
    times: dict[str, float]  # wall time of each step [s]
    centres: tuple[Array, Array, Array] | None = None  # the grid's cell centres x, y, z [m]
    phi: Array | None = None  # phi_1 (x, y, z) [m] on them, NaN in the plate
    floor: Array | None = None  # a grown bed: the surface each p_s is read on [m], (z, x)

    @property
    def centreline(self) -> Array:
        return self.p_s[0]


@dataclass(frozen=True)
class Sizing:
    """Cell size h(d) = min(h_fine (1 + GROWTH d / scale), h_cap) [m] at a distance d [m]
    from the nearest plate edge."""

    h_fine: float
    scale: float
    h_cap: float

    def __call__(self, d: Array) -> Array:
        return np.minimum(self.h_fine * (1.0 + GROWTH * d / self.scale), self.h_cap)


def _fine_size(edge: float, cells: int) -> float:
    """h_f that puts `cells` across [0, edge] graded from the edge:
    int_0^edge ds / h = (edge / (GROWTH h_f)) ln(1 + GROWTH) = cells (h_cap not reached)."""
    return edge * math.log1p(GROWTH) / (GROWTH * cells)


def _faces(a: float, b: float, fine: tuple[float, ...], size: Sizing, *, least: int = 2) -> Array:
    """Faces of [a, b] with cell sizes size(d), d the distance to the nearest point of
    `fine`: faces at equal steps of int ds / h, rounded to whole cells (at least `least`)."""
    s = np.linspace(a, b, 4001)
    h = size(np.min(np.abs(s[:, None] - np.asarray(fine)[None, :]), axis=1))
    count = np.concatenate([[0.0], np.cumsum(np.diff(s) * 0.5 * (1 / h[1:] + 1 / h[:-1]))])
    m = max(least, round(count[-1]))
    return np.interp(np.linspace(0.0, count[-1], m + 1), count, s)


def _axis(edge: float, wall: float, size: Sizing) -> Array:
    """Faces along x (or z): graded from the plate edge toward the centre and the wall."""
    inner = _faces(0.0, edge, (edge,), size)
    return np.concatenate([inner, _faces(edge, wall, (edge,), size)[1:]])


def _bisect(faces: Array, times: int) -> Array:
    """Every cell halved `times` times."""
    for _ in range(times):
        faces = np.sort(np.concatenate([faces, 0.5 * (faces[1:] + faces[:-1])]))
    return faces


def base_cells(cells_per_half_width: int) -> tuple[int, int]:
    """(n0, k) with n = n0 2^k, n0 >= BASE_CELLS: the grid of n is the graded grid of n0 with
    each cell halved k times, so the grids of 8, 16, 32 (or 6, 12, 24) are nested and their
    differences are discretisation error alone, not the rounding of cell counts."""
    n, k = cells_per_half_width, 0
    while n % 2 == 0 and n // 2 >= BASE_CELLS:
        n, k = n // 2, k + 1
    return n, k


def grid(scene: Scene, cells_per_half_width: int) -> Grid:
    """The graded grid of the quarter tank with the plate cut out (module docstring)."""
    whole = isinstance(cells_per_half_width, numbers.Integral)
    if not (whole and cells_per_half_width >= MIN_CELLS):
        raise OptionError(
            f"potential3d cells_per_half_width = {cells_per_half_width!r}: need a whole number "
            f">= {MIN_CELLS} (cells across the plate's half-width W)"
        )
    n0, k = base_cells(int(cells_per_half_width))
    xf, yf, zf = (_bisect(f, k) for f in _graded(scene, n0))
    flat = np.zeros((xf.size - 1, zf.size - 1))
    return Grid(xf, yf, zf, _plate_hole(scene, xf, yf, zf), flat)


def _graded(scene: Scene, cells_per_half_width: int) -> tuple[Array, Array, Array]:
    """Faces along x, y, z graded away from the plate's edges (module docstring)."""
    p, t = scene.plate, scene.tank
    W, b, H, tp = p.half_width, 0.5 * p.span, scene.gap.height, p.thickness
    hx, hz = _fine_size(W, cells_per_half_width), _fine_size(b, cells_per_half_width)
    # Far from the plate one cap for every direction: CAP times the coarser plate-edge size
    # (a narrow plate's fine cells across would otherwise fill the tank beside it).
    cap = CAP * max(hx, hz)
    xf = _axis(W, t.half_width, Sizing(hx, W, cap))
    zf = _axis(b, t.half_span, Sizing(hz, b, cap))
    # Vertically: the finer of the two edge sizes, graded from the plate's faces.
    up = Sizing(min(hx, hz), min(W, b), cap)
    yf = np.concatenate(
        [
            _faces(0.0, H, (H,), up),
            # one cell may hold the plate (it is a hole, not a field): tp / h_f cells, so
            # doubling the cells across W doubles them through the plate too
            _faces(H, H + tp, (H, H + tp), up, least=1)[1:],
            _faces(H + tp, t.water_depth, (H + tp,), up)[1:],
        ]
    )
    return xf, yf, zf


def _plate_hole(scene: Scene, xf: Array, yf: Array, zf: Array) -> NDArray[np.bool_]:
    """The fluid mask (x, y, z): every cell but those whose centre lies in the plate."""
    p, H = scene.plate, scene.gap.height
    xc, yc, zc = Grid.centres(xf), Grid.centres(yf), Grid.centres(zf)
    under = (xc < p.half_width)[:, None, None] & (zc < 0.5 * p.span)[None, None, :]
    return ~(under & ((yc > H) & (yc < H + p.thickness))[None, :, None])


def assemble(
    scene: Scene, g: Grid, *, velocity: Array | None = None
) -> tuple[sp.csr_matrix, Array, NDArray[np.int64]]:
    """The finite-volume system A phi = rhs and the index of each cell (-1: plate).

    Row i: sum over its faces of T (phi_i - phi_nb) = sum over its plate faces of
    (d phi / dn out of the cell) x face area, T = face area / centre distance [m]; a lid face
    (phi = 0 half a cell above the centre) adds area / (dy / 2) to the diagonal. `velocity`:
    the plate's upward velocity v(x, z) at the cell centres (x, z), else the scene's plate.
    """
    fluid = g.open
    index = -np.ones(fluid.shape, np.int64)
    n = int(fluid.sum())
    index[fluid] = np.arange(n)
    plate = ~g.fluid  # a grown bed's cells do not move: only the plate's faces drive the flow
    widths = [np.diff(f) for f in (g.xf, g.yf, g.zf)]
    rows, cols, vals = [], [], []
    diag = np.zeros(n)
    rhs = np.zeros(n)
    for axis in range(3):
        a, b, area, spacing = _neighbours(index, g, axis)
        trans = area / spacing
        both = (a >= 0) & (b >= 0)
        ia, ib, tab = a[both], b[both], trans[both]
        rows += [ia, ib]
        cols += [ib, ia]
        vals += [-tab, -tab]
        diag += np.bincount(ia, tab, n) + np.bincount(ib, tab, n)
        if axis == 1:  # the plate's underside and top: the fluid's normal velocity is +-v
            v = _plate_velocity(scene, g) if velocity is None else velocity
            v = np.broadcast_to(v[:, None, :], trans.shape)
            area = np.broadcast_to(area, trans.shape)
            below, above = (a >= 0) & plate[:, 1:, :], plate[:, :-1, :] & (b >= 0)
            rhs += np.bincount(a[below], (area * v)[below], n)
            rhs -= np.bincount(b[above], (area * v)[above], n)
    lid = index[:, -1, :]
    lid_area = np.outer(widths[0], widths[2])
    diag += np.bincount(lid.ravel(), (lid_area / (0.5 * widths[1][-1])).ravel(), n)
    rows.append(np.arange(n))
    cols.append(np.arange(n))
    vals.append(diag)
    matrix = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    return matrix, rhs, index


def _neighbours(
    index: NDArray[np.int64], g: Grid, axis: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], Array, Array]:
    """Cells on either side of each interior face normal to `axis`, the face's open area
    [m^2] and the distance between the two centres [m], broadcastable to the faces' shape;
    along y the cells' fluid heights are their widths (`Grid.heights`, `Grid.side_heights`)."""
    lo, hi = [slice(None)] * 3, [slice(None)] * 3
    lo[axis], hi[axis] = slice(None, -1), slice(1, None)
    dx, dz = np.diff(g.xf)[:, None, None], np.diff(g.zf)[None, None, :]
    if axis == 1:
        heights = g.heights
        return (
            index[tuple(lo)],
            index[tuple(hi)],
            dx * dz,
            0.5 * (heights[tuple(lo)] + heights[tuple(hi)]),
        )
    shape = [1, 1, 1]
    shape[axis] = -1
    widths = (dx if axis == 0 else dz).reshape(-1)
    spacing = (0.5 * (widths[:-1] + widths[1:])).reshape(shape)
    sides = g.side_heights(axis)
    area = sides * dz if axis == 0 else dx * sides
    return index[tuple(lo)], index[tuple(hi)], area, spacing


def _plate_velocity(scene: Scene, g: Grid) -> Array:
    """v(x, z) at the cell centres (x, z): 1 for a rigid plate, w(x, z)/A for a flexible one
    (`plate.deflection_xz`: the beam's or a measured shape the same at every z, the plate
    FEM's over the plate); the largest is 1."""
    x, z = Grid.centres(g.xf), Grid.centres(g.zf)
    w = plate.deflection_xz(scene, x[:, None], z[None, :], water=added_mass)
    return w / scene.forcing.amplitude


def _to_symmetry_plane(c: Array, f: Array, axis: int) -> tuple[Array, Array]:
    """A sample at c = 0 prepended to f along `axis`, from its first two with df/dc = 0 there
    (a symmetry plane): f = c0 + c2 c^2. The centreline is then the plate's own, not half a
    cell beside it, and the projection's integral starts at x = 0 on every grid."""
    f = np.moveaxis(f, axis, 0)
    c2 = (f[1] - f[0]) / (c[1] ** 2 - c[0] ** 2)
    out = np.concatenate([(f[0] - c2 * c[0] ** 2)[None], f])
    return np.insert(c, 0, 0.0), np.moveaxis(out, 0, axis)


def solve(
    scene: Scene,
    *,
    cells_per_half_width: int = DEFAULT_CELLS,
    tolerance: float = TOLERANCE,
    bed_height: Callable[[Array, Array], Array] | None = None,
) -> Potential3DSolution:
    """phi_1 in the quarter tank and the bed pressure p_s(x, z) [Pa] it implies.

    `bed_height` (x, z [m] -> the bed surface's height above the flat bed [m], >= 0), for the
    heap's feedback: the cells below the grown bed are taken out (`Grid.grown`), the bed
    surface stays impermeable, and p_s is read on each column's floor, kept as `floor`.
    None: the flat bed y = 0."""
    times: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(step: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        times[step] = now - clock
        clock = now

    g = grid(scene, cells_per_half_width)
    if bed_height is not None:
        g = g.grown(bed_height)
        _check_floor(scene, g)
    matrix, rhs, index = assemble(scene, g)
    lap("assemble")
    ml = pyamg.ruge_stuben_solver(matrix, max_coarse=500, coarse_solver="splu")
    lap("setup")
    phi, residuals, residual = _multigrid_cg(ml, matrix, rhs, tolerance)
    lap("solve")
    x, y, z = (Grid.centres(f) for f in (g.xf, g.yf, g.zf))
    phi_floor, _ = on_floor(phi, index, g.yf, y, g.floor)
    x0, phi_bed = _to_symmetry_plane(x, phi_floor, 0)
    z0, phi_bed = _to_symmetry_plane(z, phi_bed, 1)
    f = scene.forcing
    p_s = scene.fluid.density * f.amplitude * (2.0 * math.pi * f.frequency) ** 2 * phi_bed.T
    field = np.where(index >= 0, phi[index], np.nan)
    grown = None
    if bed_height is not None:  # the floor where p_s is read: the bed's own height there
        grown = np.broadcast_to(bed_height(x0[None, :], z0[:, None]), p_s.shape).astype(float)
    return Potential3DSolution(
        x0,
        z0,
        phi_bed.T,
        p_s,
        n_cells(g),
        len(residuals) - 1,
        residual,
        times,
        (x, y, z),
        field,
        grown,
    )


def _check_floor(scene: Scene, g: Grid) -> None:
    """A grown bed lies on the flat bed or above it, below the lower face of the last cell
    under the plate: its floor is read from two cells (`on_floor`)."""
    top = g.yf[np.searchsorted(g.yf, scene.gap.height) - 1]
    if not (np.all(g.floor >= 0.0) and np.all(g.floor < top)):
        raise OptionError(
            f"potential3d bed_height: {float(np.min(g.floor)):.4g} to "
            f"{float(np.max(g.floor)):.4g} m; allowed: 0 <= height < {top:.4g} m (the flat bed "
            "to the lower face of the last cell under the plate)"
        )


def _multigrid_cg(
    ml: Any, matrix: sp.csr_matrix, rhs: Array, tolerance: float
) -> tuple[Array, list[float], float]:
    """phi of A phi = rhs by CG preconditioned with the hierarchy `ml`, its residual history
    and its final relative residual (checked: a solver failure raises)."""
    residuals: list[float] = []
    phi = ml.solve(rhs, tol=tolerance, maxiter=200, accel="cg", residuals=residuals)
    residual = float(np.linalg.norm(rhs - matrix @ phi) / np.linalg.norm(rhs))
    if not residual <= 10.0 * tolerance:  # pyamg's stopping test reads its own residual
        raise SolverError(  # a solver failure, not a bad input
            f"potential3d: multigrid-CG stopped at relative residual {residual:.3g} "
            f"> {tolerance:g} after {len(residuals)} iterations"
        )
    return phi, residuals, residual


def added_mass(scene: Scene, shapes: Any, *, cells_per_half_width: int = DEFAULT_CELLS) -> Array:
    """The generalized added mass [kg] of the plate moving in the shapes w_i(x, z), each
    symmetric about x = 0 and z = 0 (`shapes(x, z)` -> (n, x, z) at the cell centres):

        M_a,ij = rho int_plate (phi_j below - phi_j above) w_i dA = rho b_i . A^-1 b_j + ...

    phi_j this tier's potential of the plate velocity w_j, b_i the plate faces' right-hand side
    of w_i; the second term carries phi from the cells' centres half a cell to the faces
    (d phi / dy = w there). Four quarters: the whole plate. Symmetric positive definite."""
    g = grid(scene, cells_per_half_width)
    x, z = Grid.centres(g.xf), Grid.centres(g.zf)
    velocities = np.asarray(shapes(x[:, None], z[None, :]), float)
    systems = [assemble(scene, g, velocity=v) for v in velocities]
    matrix = systems[0][0]
    ml = pyamg.ruge_stuben_solver(matrix, max_coarse=500, coarse_solver="splu")
    b = np.array([rhs for _, rhs, _ in systems])
    phi = np.array([_multigrid_cg(ml, matrix, rhs, TOLERANCE)[0] for rhs in b])
    p, H = scene.plate, scene.gap.height
    under = (x < p.half_width)[:, None] & (z < 0.5 * p.span)[None, :]
    dy = np.diff(g.yf)
    below, above = np.argmin(np.abs(g.yf - H)) - 1, np.argmin(np.abs(g.yf - H - p.thickness))
    area = np.outer(np.diff(g.xf), np.diff(g.zf)) * under * 0.5 * (dy[below] + dy[above])
    faces = np.einsum("ixz,jxz,xz->ij", velocities, velocities, area)
    m = 4.0 * scene.fluid.density * (b @ phi.T + faces)
    return 0.5 * (m + m.T)  # the solves' residuals leave an asymmetry of order TOLERANCE


def start_velocity(scene: Scene, points: Array) -> Array:
    """The 3D potential flow at t = 0 [m/s] at `points` (n, 3) [m]: the start field of the
    quarter tank's CFD run (`potential.start_velocity` is the slice's)."""
    sol = solve(scene)
    assert sol.centres is not None and sol.phi is not None
    return flow_at(scene, sol.centres, sol.phi, points)


def n_cells(g: Grid) -> int:
    return int(g.open.sum())


def _extra(scene: Scene, x: Array) -> xr.Dataset:
    """Beside p_s: (2.1) on the same x, and the plate's displacement amplitude."""
    x_plate = np.linspace(0.0, scene.plate.half_width, 101)
    return xr.Dataset(
        {
            "p_theory": (
                "x",
                theory.in_phase(scene, x),
                cf("Pa", "eq. (2.1) at y = 0, coefficient of sin: P0 cos(pi x/2W)"),
            ),
            "w_plate": (
                "x_plate",
                plate.deflection(scene, x_plate, water=added_mass),
                cf("m", "plate displacement amplitude on the centreline z = 0"),
            ),
        },
        coords={"x_plate": ("x_plate", x_plate, cf("m", "distance from the plate centre"))},
    )


def bed_pressure(scene: Scene, *, cells_per_half_width: int = DEFAULT_CELLS) -> BedPressure:
    """pressure-potential3d.nc: p_s(z, x) on the bed surface, (2.1) and the plate's shape."""
    start = time.perf_counter()
    sol = solve(scene, cells_per_half_width=cells_per_half_width)
    wall = time.perf_counter() - start
    W, D = scene.plate.half_width, scene.tank.bed_depth
    P0 = theory.pressure_amplitude(scene)
    attrs = archive.provenance(
        scene, wall_time_s=wall, title=f"bed pressure of {scene.name} (3D potential flow)"
    )
    attrs.update(
        p0_pa=float(P0),
        phase_lag_rad=0.0,
        harmonic_residual=0.0,
        cells=int(sol.cells),
        cells_per_half_width=int(cells_per_half_width),
        plate_half_width_m=float(W),
        plate_half_span_m=float(0.5 * scene.plate.span),
        tank_half_width_m=float(scene.tank.half_width),
        tank_half_span_m=float(scene.tank.half_span),
        bed_depth_m=float(D),
        solver_relative_residual=sol.residual,
        solver_iterations=int(sol.iterations),
    )
    extra = _extra(scene, sol.x)
    across = {"z": sol.z, "breadth": scene.tank.half_span}
    bed = inviscid_bed(scene, sol, Potential3D.name, attrs, extra, "3D potential", **across)
    bed.attrs["projection_ratio"] = bed.projection()
    # Into the bed the field is the harmonic extension in x and z: down the column x = z = 0,
    # and on the surface grid at the depths the CFD samples its bed lines.
    depth = np.linspace(0.0, D, 101)
    modes = {"modes": modes_for(scene), "modes_z": modes_across(scene)}
    column = bed.extension_column(0.0, depth, **modes)
    rows = -D * np.asarray(BED_LINE_FRACTIONS)
    inside = bed.extension_rows(rows, **modes)
    down = {**cf("m", "depth below the bed surface, -y"), "positive": "down"}
    extra = bed.extra.assign(
        p_s_depth=("depth", column, cf("Pa", "harmonic extension of p_s into the bed, x = z = 0")),
        p_theory_depth=(
            "depth",
            theory.in_phase(scene, 0.0, -depth),
            cf("Pa", "eq. (2.1) at x = 0: P0 exp(-pi depth/2W)"),
        ),
        p_s_inside=(
            ("y_inside", "z", "x"),
            inside,
            cf("Pa", "harmonic extension of p_s into the bed, at the heights y_inside"),
        ),
    ).assign_coords(
        depth=("depth", depth, down),
        y_inside=(
            "y_inside",
            rows,
            {**cf("m", "height in the bed (y = 0: surface)"), "positive": "up"},
        ),
    )
    return replace(bed, extra=extra)


def observed_order(h: Array, f: Array) -> float:
    """The order p of f(h) = f_0 + C h^p through the last three (h, f), h descending [-]:
    (f1 - f2) / (f2 - f3) = (h1^p - h2^p) / (h2^p - h3^p), solved for p in (0.1, 10)."""
    (h1, h2, h3), (f1, f2, f3) = h[-3:], f[-3:]
    ratio = (f1 - f2) / (f2 - f3)
    if not ratio > 1.0:
        return math.nan  # not monotone: outside the asymptotic range
    return float(brentq(lambda p: (h1**p - h2**p) / (h2**p - h3**p) - ratio, 0.1, 10.0, xtol=1e-12))


def centreline_projection(scene: Scene, sol: Potential3DSolution) -> float:
    """Pi of the centreline z = 0 (`bed.projection_ratio`) [-]."""
    P0 = theory.pressure_amplitude(scene)
    return projection_ratio(sol.x, sol.centreline, scene.plate.half_width, P0)


class Potential3D(Potential, Wets):
    name = "potential3d"
    rung = 2
    dims = 3
    twin = Potential.name  # the same flow in the slice: their gap is the slice's error
    archive = "pressure-potential3d.nc"
    grids, quick_grids, default_cells = GRIDS, QUICK_GRIDS, DEFAULT_CELLS
    flow, bed_pressure = staticmethod(solve), staticmethod(bed_pressure)

    def on_grown_bed(
        self, scene: Scene, bed: BedPressure, like: Any, grid: tuple[Array, ...], folder: RunFolder
    ) -> Grown:
        """`solve` on the grown bed h~[z, x], at the archive's resolution (`bed`'s); its
        graded surface samples resampled linearly on the uniform grid of SAMPLES_PER_MODE
        samples per mode before the fit, as a flat bed's extension is
        (`BedPressure.extension`), and fitted at the bed's own height there (the resampled
        p_s is the bed's pressure at the sample, where the bed's height is known, not
        interpolated)."""
        assert isinstance(like, PlanField) and bed.breadth is not None
        W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
        cells = int(bed.attrs["cells_per_half_width"])
        modes = round(float(np.max(like.kx)) * like.length / np.pi)
        modes_z = round(float(np.max(like.kz)) * like.breadth / np.pi)
        xu, zu = uniform_samples(bed.length, modes), uniform_samples(bed.breadth, modes_z)

        def grown(h: Array) -> Any:
            height = bed_height(grid, np.maximum(h, 0.0), W)
            sol = solve(scene, cells_per_half_width=cells, bed_height=height)
            on = (zu[:, None], xu[None, :])
            g = bilinear((sol.z, sol.x), suction(scene, sol.p_s), on) / P0
            floor = height(xu[None, :], zu[:, None]) / W
            return surface_fit(like, (xu[None, :] / W, zu[:, None] / W), floor, g)

        return grown

    added_mass = staticmethod(added_mass)  # the plate FEM's water (`tiers.water`)

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        return [
            (
                "potential flow in the real 3D tank: water escapes past the plate's sides too",
                bed.projection(),
            )
        ]

    def decomposition_notes(self, bed: BedPressure) -> list[str]:
        return []


register(Potential3D())

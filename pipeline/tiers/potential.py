"""Tier `potential`: linear inviscid flow in the scene's real geometry (docs/design.md, "The
fidelity ladder").

Laplace's equation for the velocity potential of a unit upward plate velocity, phi_1 (for a
flexible plate: its bending shape w(x)/A from `plate.deflection`), on the
2D half domain 0 <= x <= L, 0 <= y <= H_water with the plate (0 <= x <= W, H <= y <= H + t_p)
cut out: d(phi)/dn = n_y on the plate, no flux through the symmetry plane, the tank wall and the
(low-permeability) bed, phi = 0 on the pressure-release top. The plate velocity is
A omega cos(omega t), so p = -rho d(phi)/dt = rho A omega^2 phi_1 sin(omega t): the in-phase
bed pressure is p_s(x) = rho A omega^2 phi_1(x, 0).

`setting="periodic"` solves the setting of (2.1) instead: a periodic plate array, i.e. only the
gap under the plate, 0 <= x <= W, 0 <= y <= H, with p = 0 at the plate edge x = W and no tank.

Finite volumes on a rectilinear grid (second order), one sparse direct solve.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.sparse as sp
import xarray as xr
from numpy.typing import NDArray
from scipy.sparse.linalg import spsolve

from pipeline import archive, plate, theory
from pipeline.archive import cf
from pipeline.bed import BedPressure, from_centre, modes_for, projection_ratio
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene
from pipeline.tiers import (
    Described,
    FeedsBack,
    GridTier,
    Grown,
    Measurement,
    Setting,
    median_time,
    register,
    water,
)
from pipeline.tiers.grown import bed_height, suction, surface_fit

Array = NDArray[np.float64]
SETTINGS = ("tank", "periodic")
DEFAULT_CELLS = 64  # cells across W of a run
GRIDS = (16, 32, 64, 128)  # the grids the fidelity ladder measures
QUICK_GRIDS = (16, 32, 64)


@dataclass(frozen=True)
class PotentialSolution:
    x: Array  # cell centres along the bed [m]
    phi_bed: Array  # phi_1 at the bed surface y = 0 for unit plate velocity [m]
    p_s: Array  # in-phase bed pressure amplitude [Pa]
    cells: int
    setting: str
    spacing: float  # target cell size [m]
    yc: Array | None = None  # the grid's cell centres up from the bed surface [m]
    phi: Array | None = None  # phi_1 (x, yc) [m], NaN in the plate
    floor: Array | None = None  # a grown bed: the surface each p_s is read on, above y = 0 [m]

    @property
    def centreline(self) -> Array:
        return self.p_s


def _segments(edges: list[float], spacing: float) -> Array:
    """Face coordinates: each interval between given edges split uniformly, ~spacing wide."""
    faces = [edges[0]]
    for a, b in itertools.pairwise(edges):
        n = max(2, round((b - a) / spacing))
        faces.extend(np.linspace(a, b, n + 1)[1:])
    return np.array(faces)


def solve(
    scene: Scene,
    *,
    cells_per_half_width: int = DEFAULT_CELLS,
    setting: str = "tank",
    bed_height: Callable[[Array], Array] | None = None,
) -> PotentialSolution:
    """phi_1 on the scene's geometry and the bed pressure it implies.

    `bed_height` (x [m] -> the bed surface's height above the flat bed [m], >= 0), for the
    heap's feedback: the cells whose centre lies below the grown bed are taken out (a
    staircase: each column's floor is the face within half a cell of the surface), the bed
    surface stays impermeable, and
    p_s is read on each column's floor. None: the flat bed y = 0."""
    if setting not in SETTINGS:
        raise OptionError(f"potential setting {setting!r}; allowed: {', '.join(SETTINGS)}")
    if cells_per_half_width < 4:
        raise OptionError(f"cells_per_half_width = {cells_per_half_width}: need at least 4")
    W, H, tp = scene.plate.half_width, scene.gap.height, scene.plate.thickness
    L, top = scene.tank.half_width, scene.tank.water_depth
    h = W / cells_per_half_width
    if setting == "tank":
        xf = _segments([0.0, W, L], h)
        yf = _segments([0.0, H, H + tp, top], h)
    else:
        xf = _segments([0.0, W], h)
        yf = _segments([0.0, H], h)
    xc, yc = 0.5 * (xf[1:] + xf[:-1]), 0.5 * (yf[1:] + yf[:-1])
    dx, dy = np.diff(xf), np.diff(yf)
    nx, ny = dx.size, dy.size
    fluid = np.ones((nx, ny), bool)
    if setting == "tank":
        fluid[np.ix_(xc < W, (yc > H) & (yc < H + tp))] = False
    plate_cells = ~fluid  # the plate moves; a grown bed's cells below its surface do not
    if bed_height is not None:
        fluid &= yc[None, :] > np.asarray(bed_height(xc), float)[:, None]
    index = -np.ones((nx, ny), int)
    index[fluid] = np.arange(fluid.sum())
    n = int(fluid.sum())
    rows, cols, vals = [], [], []
    rhs = np.zeros(n)
    diag = np.zeros(n)

    def couple(a: Array, b: Array, trans: Array) -> None:
        """Interior faces between fluid cells a and b (index arrays) of transmissibility trans."""
        rows.extend([a, b])
        cols.extend([b, a])
        vals.extend([-trans, -trans])
        np.add.at(diag, a, trans)
        np.add.at(diag, b, trans)

    # x-faces between cells (i, j) and (i+1, j)
    tx = dy[None, :] / (0.5 * (dx[:-1] + dx[1:]))[:, None] * np.ones((nx - 1, ny))
    a, b = index[:-1, :], index[1:, :]
    both = (a >= 0) & (b >= 0)
    couple(a[both], b[both], tx[both])
    # y-faces between cells (i, j) and (i, j+1); fluid against plate gets the plate's flux
    ty = dx[:, None] / (0.5 * (dy[:-1] + dy[1:]))[None, :] * np.ones((nx, ny - 1))
    a, b = index[:, :-1], index[:, 1:]
    both = (a >= 0) & (b >= 0)
    couple(a[both], b[both], ty[both])
    # The plate's velocity along x: uniform for a rigid plate, its bending shape for a
    # flexible one, scaled so that the largest is 1.
    shape = plate.deflection(scene, xc, water=water()) / scene.forcing.amplitude
    width = np.broadcast_to((dx * shape)[:, None], (nx, ny - 1))
    below_plate = (a >= 0) & plate_cells[:, 1:]  # outward normal +y: d(phi)/dn = +v(x)
    np.add.at(rhs, a[below_plate], width[below_plate])
    above_plate = plate_cells[:, :-1] & (b >= 0)  # outward normal -y: d(phi)/dn = -v(x)
    np.add.at(rhs, b[above_plate], -width[above_plate])
    # the top edge: phi = 0 (tank lid), or the plate underside moving at unit speed (periodic)
    last = index[:, -1]
    if setting == "tank":
        diag[last] += dx / (0.5 * dy[-1])
    else:
        rhs[last] += dx * shape
        diag[index[-1, :]] += dy / (0.5 * dx[-1])  # phi = 0 at the plate edge x = W
    matrix = sp.csr_matrix(
        (
            np.concatenate([*vals, diag]),
            (np.concatenate([*rows, np.arange(n)]), np.concatenate([*cols, np.arange(n)])),
        ),
        shape=(n, n),
    )
    phi = spsolve(matrix.tocsc(), rhs)
    phi_bed, floor = on_floor(phi, index, yf, yc)
    f = scene.forcing
    p_s = scene.fluid.density * f.amplitude * (2.0 * math.pi * f.frequency) ** 2 * phi_bed
    field = np.full((nx, ny), np.nan)
    field[fluid] = phi
    grown = None if bed_height is None else floor
    return PotentialSolution(xc, phi_bed, p_s, n, setting, h, yc, field, grown)


def on_floor(
    phi: Array, index: NDArray, yf: Array, yc: Array, floor: Array | None = None
) -> tuple[Array, Array]:
    """phi on each column's floor y_f and y_f [m], for cells indexed (x, y) or (x, y, z):
    phi = c0 + c2 (y - y_f)^2 from the two lowest fluid cells, d(phi)/dy = 0 on the
    impermeable bed (second order). y_f is the lowest fluid cell's lower face (y_f = 0 on the
    flat bed), or `floor` where the bed cuts that cell at its own height (its fluid part
    from y_f to its upper face, centred between them)."""
    lowest = np.argmax(index >= 0, axis=1)
    first = np.take_along_axis(index, lowest[:, None], axis=1)[:, 0]
    second = np.take_along_axis(index, lowest[:, None] + 1, axis=1)[:, 0]
    p1, p2 = phi[first], phi[second]
    if floor is None:
        floor, centre = yf[lowest], yc[lowest]
    else:
        centre = 0.5 * (floor + yf[lowest + 1])
    d1, d2 = centre - floor, yc[lowest + 1] - floor
    c2 = (p2 - p1) / (d2**2 - d1**2)
    return p1 - c2 * d1**2, floor


def start_velocity(scene: Scene, points: Array) -> Array:
    """The flow at t = 0 [m/s] at `points` (n, 3) [m]: the plate rises at A omega through
    its mid position (displacement A sin(omega t)), so u = A omega grad(phi_1); none in the
    bed (y < 0). The CFD starts from it under `[mesh] start = "potential-flow"`, which
    shortens no run (measured: docs/results/cfd.md)."""
    sol = solve(scene)
    assert sol.yc is not None and sol.phi is not None
    return flow_at(scene, (sol.x, sol.yc), sol.phi, points)


def flow_at(scene: Scene, axes: tuple[Array, ...], phi: Array, points: Array) -> Array:
    """u = A omega grad(phi_1) [m/s] at `points` (n, 3) [m] from phi_1 on the cell centres
    `axes` (x, y[, z]) of a grid (NaN in the plate); zero in the bed (y < 0). Beside the
    plate, where the centred difference has no neighbour, the nearest cell's gradient."""
    from scipy.interpolate import NearestNDInterpolator, RegularGridInterpolator

    f = scene.forcing
    speed = f.amplitude * 2.0 * math.pi * f.frequency
    grads = np.gradient(phi, *axes)
    points = np.asarray(points, float)
    at = points[:, : len(axes)].copy()
    at[:, 1] = np.clip(at[:, 1], axes[1][0], axes[1][-1])
    known = np.all([np.isfinite(g) for g in grads], axis=0)
    centres = np.column_stack([c[known] for c in np.meshgrid(*axes, indexing="ij")])
    u = np.zeros((points.shape[0], 3))
    for k, g in enumerate(grads):
        on_grid = RegularGridInterpolator(axes, g, bounds_error=False, fill_value=None)
        value = on_grid(at)
        gap = ~np.isfinite(value)
        value[gap] = NearestNDInterpolator(centres, g[known])(at[gap])
        u[:, k] = speed * value
    u[points[:, 1] < 0.0] = 0.0
    return u


def gap_projection(scene: Scene) -> float:
    """The projection ratio of the periodic setting, exactly: s / sinh(s), s = pi H / 2W.

    Under the plate phi = sum a_n cos(k_n x) cosh(k_n y), k_n = (n + 1/2) pi / W, with
    a_n k_n sinh(k_n H) the cosine coefficient of the plate velocity; the n = 0 term is the
    projection on cos(pi x / 2W). As H/W -> 0 it tends to 1: (2.1) is the thin-gap limit.
    """
    s = 0.5 * math.pi * scene.gap.height / scene.plate.half_width
    return s / math.sinh(s)


def inviscid_bed(
    scene: Scene, sol: Any, tier: str, attrs: dict, extra: xr.Dataset, flow: str, **across: Any
) -> BedPressure:
    """The bed pressure of the linear inviscid `flow` solution `sol` (its p_s; no quadrature
    part) of `tier`; `across`: the 3D bed's z and breadth."""
    return BedPressure(
        tier=tier,
        x=sol.x,
        p_s=sol.p_s,
        p_c=np.zeros_like(sol.p_s),
        p0=theory.pressure_amplitude(scene),
        half_width=scene.plate.half_width,
        length=scene.tank.half_width,
        bed_depth=scene.tank.bed_depth,
        attrs=attrs,
        extra=extra,
        variable_attrs={
            "p_s": cf("Pa", f"bed-surface pressure in phase with the plate ({flow})"),
            "p_c": cf("Pa", "quadrature pressure: none in linear inviscid flow"),
        },
        **across,
    )


def bed_pressure(scene: Scene, *, cells_per_half_width: int = DEFAULT_CELLS) -> BedPressure:
    """pressure-potential.nc: the tank's p_s, and beside it the periodic array's, the plate's
    shape, (2.1) and the harmonic extension down the column at x = 0."""
    start = time.perf_counter()
    sol = solve(scene, cells_per_half_width=cells_per_half_width)
    wall = time.perf_counter() - start
    gap = solve(scene, cells_per_half_width=cells_per_half_width, setting="periodic")
    x_gap = np.append(gap.x, scene.plate.half_width)  # p = 0 at the plate edge
    p_gap = np.append(gap.p_s, 0.0)
    W, D = scene.plate.half_width, scene.tank.bed_depth
    P0 = theory.pressure_amplitude(scene)
    depth = np.linspace(0.0, D, 101)
    x_plate = np.linspace(0.0, W, 101)
    extra = xr.Dataset(
        {
            "p_theory": (
                "x",
                theory.in_phase(scene, sol.x),
                cf("Pa", "eq. (2.1) at y = 0, coefficient of sin: P0 cos(pi x/2W)"),
            ),
            "p_s_periodic": (
                "x_gap",
                p_gap,
                cf(
                    "Pa",
                    "in-phase bed pressure under a periodic plate array, p = 0 at the plate "
                    "edge (the setting of eq. 2.1)",
                ),
            ),
            "w_plate": (
                "x_plate",
                plate.deflection(scene, x_plate, water=water()),
                cf("m", "plate displacement amplitude, coefficient of sin(2 pi f t)"),
            ),
            "p_theory_depth": (
                "depth",
                theory.in_phase(scene, 0.0, -depth),
                cf("Pa", "eq. (2.1) at x = 0: P0 exp(-pi depth/2W)"),
            ),
        },
        coords={
            "x_plate": ("x_plate", x_plate, cf("m", "distance from the plate centre")),
            "x_gap": ("x_gap", x_gap, cf("m", "distance from the plate centre (periodic)")),
            "depth": (
                "depth",
                depth,
                {**cf("m", "depth below the bed surface, -y"), "positive": "down"},
            ),
        },
    )
    attrs = archive.provenance(
        scene, wall_time_s=wall, title=f"bed pressure of {scene.name} (potential flow)"
    )
    attrs.update(
        setting=sol.setting,
        p0_pa=float(P0),
        projection_ratio=projection_ratio(*from_centre(sol.x, sol.p_s), W, P0),
        projection_ratio_periodic=projection_ratio(*from_centre(x_gap, p_gap), W, P0),
        projection_ratio_periodic_exact=gap_projection(scene),
        phase_lag_rad=0.0,
        harmonic_residual=0.0,
        cells=int(sol.cells),
        cells_per_half_width=int(cells_per_half_width),
        tank_half_width_m=float(scene.tank.half_width),
        bed_depth_m=float(D),
        plate_half_width_m=float(W),
    )
    bed = inviscid_bed(scene, sol, Potential.name, attrs, extra, "potential")
    # The potential tier stops at the bed surface; into the bed it is the harmonic extension.
    column = bed.extension_column(0.0, depth, modes=modes_for(scene))
    doc = cf("Pa", "harmonic extension of p_s into a bed of depth D, at x = 0")
    return replace(bed, extra=extra.assign(p_s_depth=("depth", column, doc)))


class Potential(GridTier, FeedsBack, Described):
    name = "potential"
    rung = 1
    archive = "pressure-potential.nc"
    cheap = True
    floor_at_finest = True
    grids, quick_grids, default_cells = GRIDS, QUICK_GRIDS, DEFAULT_CELLS
    # the module's flow and bed pressure: potential3d's twin derives from this class
    flow, bed_pressure = staticmethod(solve), staticmethod(bed_pressure)

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        return self.bed_pressure(scene, cells_per_half_width=setting.cells_per_half_width)

    def measure(
        self, scene: Scene, setting: Setting, workdir: Any, *, x: Any, ranks: int, repeats: int
    ) -> Measurement:
        n = setting.cells_per_half_width
        wall, sol = median_time(lambda: self.flow(scene, cells_per_half_width=n), repeats)
        return Measurement(wall, sol.x, sol.centreline, cells=int(sol.cells), repeats=repeats)

    def on_grown_bed(
        self, scene: Scene, bed: BedPressure, like: Any, grid: tuple[Array, ...], folder: RunFolder
    ) -> Grown:
        """`solve` on the grown bed, at the archive's resolution (`bed`'s)."""
        W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
        cells = int(bed.attrs["cells_per_half_width"])

        def grown(h: Array) -> Any:
            height = bed_height(grid, np.maximum(h, 0.0), W)
            sol = solve(scene, cells_per_half_width=cells, bed_height=height)
            g = suction(scene, sol.p_s) / P0
            return surface_fit(like, (sol.x / W,), sol.floor / W, g)

        return grown

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        a = bed.attrs
        return [
            (
                "potential flow, periodic array (p = 0 at the plate edges): finite H/W",
                a["projection_ratio_periodic"],
            ),
            (
                "potential flow in the real tank: plate edge free, walls, thickness, lid",
                a["projection_ratio"],
            ),
        ]

    def decomposition_notes(self, bed: BedPressure) -> list[str]:
        return [
            "Periodic array, exactly: s / sinh(s) with s = pi H / 2W: "
            f"{bed.attrs['projection_ratio_periodic_exact']:.4f}."
        ]


register(Potential())

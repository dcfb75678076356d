r"""Avalanches past the repose slope: a critical-slope relaxation flux
(docs/design.md, "Past the repose slope").

The model. Past the first point at the repose slope S = tan(repose angle) the fluid transport
goes on steepening the heap; a granular surface steeper than S fails and flows down until its
slope is back at S. The continuum form of this is the critical-slope (excess-slope) relaxation
flux of the sandpile literature (the continuum limit of Bak, Tang & Wiesenfeld 1987; the thin,
fast rolling layer of the two-layer model of Bouchaud, Cates, Ravi Prakash & Edwards 1994,
J. Phys. I France 4, 1383, whose exchange term gamma (theta - theta_r) R empties the rolling
layer onto the static bed once the slope is back at repose; Roering, Kirchner & Dietrich 1999,
Water Resour. Res. 35, 853, on hillslopes):

    h_t + div(q_fluid + q_av) = S_fluid,    q_av = -nu E(grad h),
    E(g) = (|g| - S)_+ g / |g|,

a flux down the surface, nonzero only where the slope exceeds S, conservative (a divergence),
the same in one or two horizontal directions. nu [W^2/tau] is the rate at which an over-steep
slope relaxes. An avalanche in the experiment lasts about sqrt(W/g) ~ 0.06 s (W = 3.75 cm)
while the heap grows over tau ~ 10^2 s, so nu is taken huge, `RATE` = 1e6 W^2/tau: the
slope past repose it leaves, E ~ q_fluid / nu, is then ~1e-6, far below the 1e-3 S shown.

The discrete form. Cell-centred heights h_i (slice) or h_{j,i} (plan view, rows z, columns x),
spacings d_a along each axis a; at each interior face the surface gradient g = (g_n, g_t) of
`slope.py` (g_n across the face, g_t the mean tangential difference). The face flux is
nu E_n(g), zero through every wall, and the avalanche step after a fluid step (Lie
splitting, first order in dt) is backward Euler:

    h = h* + nu dt sum_a (E_{a,+1/2}(h) - E_{a,-1/2}(h)) / d_a,

solved by semismooth Newton. E is piecewise smooth, so its Jacobian is exact on the faces
where the flux acts (steeper than S) and zero elsewhere: a sparse matrix assembled face by
face from the acting faces alone (`Relaxation._jacobian`). A Newton iteration moves the edge
of the acting faces by about a cell, so the solve starts with the faces it will likely end
with: the first iteration takes every face within `START_MARGIN` of S in h* as acting (its
flux continued below S). In a slice the linear problem of a given set of acting faces is a
weighted graph Laplacian plus the identity (an M-matrix, tridiagonal), and from that start
the set settles in one or two iterations (measured on square-15hz past the repose slope, 200
cells: 789 Jacobians in 618 avalanche steps, none falling to the continuation below). In
plan view g_t, the mean of central differences, makes the Jacobian non-symmetric and the
problem non-monotone (the symmetric part of the Jacobian is indefinite): from that start the
acting set cycles (measured: none of 46 steps of square-15hz at 40 x 40 converged), so the
plan view, and any step that does not converge in `FAST_ITERATIONS`, follows nu dt up from
min(d)^2 (a continuation, each stage from the last, with backtracking on the residual): by
factors of `STRIDE`, and where a stage does not converge in `FAST_ITERATIONS` or its line
search stalls (`STALLED`), in factors of 2 as the solve did throughout before (e1271e8). The
line search's trials take the face gradients of the iterate and of the Newton step (they are
linear in h) and evaluate the flux on the faces that can reach S alone (`_along`). The last
Newton iterate's fluxes are applied to h* as a divergence, so sum h d^n is kept to round-off
whatever the residual.

The time-step limit. Explicit, the flux is a diffusion of h with dE_n/dg_n <= 1 where it acts:
stable only for nu dt <= min(d_a)^2 / (2n), n = 1 or 2, i.e. dt ~ 1e-10 tau at nu = 1e6: why
it is implicit. Backward Euler of a monotone diffusion is stable at any dt, so the step stays
the fluid scheme's own (dt = cfl dx / max|a|, the Courant limit, enforced as before); what the
avalanche step enforces is its outcome: a step after which a face slope is still above
S (1 + `TOLERANCE`) (the Newton solve not converged) is taken again as 2, 4, 8 avalanche steps
of nu dt / 2, / 4, / 8 in turn, then finished by explicit pseudo-time sweeps at the explicit
limit above (slow but sure), and past those raises StabilityError naming the slope left.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import solve_banded
from scipy.sparse.linalg import spsolve

from pipeline.errors import OptionError, StabilityError
from pipeline.heap.field import Array
from pipeline.heap.slope import face_gradients, steepest_face_slope
from pipeline.heap.stepper import StepByStep, Wrapped

RATE = 1e6  # nu [W^2/tau]: the avalanche's relaxation rate (module docstring)
TOLERANCE = 1e-4  # a face slope above S (1 + TOLERANCE) after a step is an error
START_MARGIN = 0.1  # the first Newton iteration takes the faces within 10 % of S as acting
# the continuation's factor in nu dt between stages: 16 takes 1135 Newton steps where factors
# of 2 took 3028 (square-15hz past the onset, plan view 40 x 40; 100 and 1e4 fall back more)
STRIDE = 16.0
FAST_ITERATIONS = 10  # a step whose Newton solve converges in these needs no continuation
# a stage of `STRIDE` whose line search falls 8 halvings short (a step 1/256 of Newton's) is
# given up for factors of 2 at once: square-15hz past the onset, plan view 100 x 100, took
# 7673 Newton steps and 41,160 residuals where iterating to FAST_ITERATIONS took 8261 and
# 51,148 (5: 7676 and 41,589; 11: 8364 and 47,909)
STALLED = 8
NEWTON_ITERATIONS = 60  # per stage of the continuation in nu dt
BACKTRACKS = 30  # halvings of a Newton step at most (`Relaxation._newton`)
HALVINGS = 3  # a step whose Newton solve fails is taken in 2, 4, 8 parts
SWEEPS = 200_000  # then explicit sweeps at the explicit limit (`Relaxation._sweep`)
SAFE = 1e-12  # a relative margin below S for the rounding of a bound on |g| (`_along`)
RESIDUAL = 1e-11  # [W]: the Newton solve's tolerance on max|h - h* - nu dt div E(h)|, plus
# the round-off floor of the residual (`Relaxation._newton`)


def _divergence(fluxes: list[Array], spacing: tuple[float, ...]) -> Array:
    """sum_a (F_{a,+1/2} - F_{a,-1/2}) / d_a with zero flux through the walls."""
    total = 0.0
    for axis, (flux, d) in enumerate(zip(fluxes, spacing, strict=True)):
        wall = np.zeros_like(np.take(flux, [0], axis))
        total = total + np.diff(np.concatenate([wall, flux, wall], axis=axis), axis=axis) / d
    return total


def _magnitude(normal: Array, tangent: Array) -> Array:
    """|g| at the faces; np.hypot's guard against overflow, three times the cost, is not
    needed by slopes of order one (in a slice sqrt(g_n^2) is |g_n| exactly)."""
    return np.sqrt(normal * normal + tangent * tangent)


@dataclass(frozen=True)
class Relaxation:
    """The avalanche step on h [W] (module docstring). `spacing` is (dx,) for a slice and
    (dz, dx) for the plan view's h[z, x] [W]; `rate` nu [W^2/tau]."""

    slope: float
    spacing: tuple[float, ...]
    rate: float = RATE
    tolerance: float = TOLERANCE

    def __post_init__(self) -> None:
        if not (math.isfinite(self.slope) and self.slope > 0):
            raise OptionError(f"repose slope {self.slope!r}: must be a positive number")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise OptionError(f"avalanche rate {self.rate!r}: must be a positive number")

    def _faces(
        self, gradients: list[tuple[Array, Array]], active: list[Array] | None
    ) -> list[tuple[Array, ...]]:
        """Per axis at its interior faces, from their gradients (`face_gradients`): g_n, g_t,
        |g| and where the flux acts: the faces steeper than S, or those of `active` (faces
        with |g| > 0, taken as acting whatever their slope, their flux continued below S)."""
        out = []
        for axis, (normal, tangent) in enumerate(gradients):
            size = _magnitude(normal, tangent)
            on = size > self.slope if active is None else active[axis]
            out.append((normal, tangent, size, on))
        return out

    def active_faces(self, h: Array, margin: float = 0.0) -> list[Array]:
        """Per axis, the faces steeper than S (1 - margin)."""
        return [_magnitude(n, t) > self.slope * (1 - margin) for n, t in self._gradients(h)]

    def _gradients(self, h: Array) -> list[tuple[Array, Array]]:
        return face_gradients(h, self.spacing)

    def excess_flux(self, h: Array, active: list[Array] | None = None) -> list[Array]:
        """E_n(g) = (|g| - S)_+ g_n / |g| at every interior face, per axis; on `active` faces
        (|g| - S) g_n / |g| whatever the sign of |g| - S (`_faces`)."""
        return self._flux(self._faces(self._gradients(h), active))

    def _flux(self, faces: list[tuple[Array, ...]]) -> list[Array]:
        return [
            np.where(on, (size - self.slope) * normal / np.where(on, size, 1.0), 0.0)
            for normal, _, size, on in faces
        ]

    def _residual(
        self, h_star: Array, h: Array, lam: float, active: list[Array] | None = None
    ) -> Array:
        """h - h* - lam div E(h) [W]."""
        return h - h_star - lam * _divergence(self.excess_flux(h, active), self.spacing)

    def _along(
        self,
        h_star: Array,
        h: Array,
        delta: Array,
        lam: float,
        faces: list[tuple[Array, ...]],
        step: list[tuple[Array, Array]],
    ) -> Callable[[float], Array]:
        """The residual at h - s delta as a function of s in [0, 1], for the line search, from
        the faces of h (`_faces`, none taken as acting) and the face gradients of delta: they
        are linear in h, g(h - s delta) = g(h) - s g(delta); and by the triangle inequality
        no face with |g(h)| + |g(delta)| <= S acts at any s (`SAFE` covers the rounding of
        the sum), so the flux is evaluated on the others alone (the heap's steep flanks, not
        the grid)."""
        limit = self.slope * (1.0 - SAFE)
        steep = []
        for axis, ((n0, t0, size, _), (nd, td)) in enumerate(zip(faces, step, strict=True)):
            near = np.flatnonzero(size + _magnitude(nd, td) > limit)
            low = np.ravel_multi_index(np.unravel_index(near, n0.shape), h.shape)
            high = low + math.prod(h.shape[axis + 1 :])  # the next cell along the axis
            g = [a.ravel()[near] for a in (n0, t0, nd, td)]
            steep.append((low, high, *g, self.spacing[axis]))

        def residual(s: float) -> Array:
            total = np.zeros(h.size)
            for low, high, n0, t0, nd, td, d in steep:
                normal = n0 - s * nd
                size = _magnitude(normal, t0 - s * td)
                on = size > self.slope
                flux = (size[on] - self.slope) * normal[on] / size[on] / d
                total += np.bincount(low[on], flux, h.size) - np.bincount(high[on], flux, h.size)
            return h - s * delta - h_star - lam * total.reshape(h.shape)

        return residual

    def _jacobian(self, h: Array, lam: float, active: list[Array] | None = None) -> sp.csr_matrix:
        """I - lam dDiv/dh (`_coupling`)."""
        faces = self._faces(self._gradients(h), active)
        rows, cols, vals = self._coupling(h.shape, lam, faces)
        return sp.identity(h.size, format="csr") + sp.csr_matrix(
            (vals, (rows, cols)), (h.size, h.size)
        )

    def _coupling(
        self, shape: tuple[int, ...], lam: float, faces: list[tuple[Array, ...]]
    ) -> tuple[Array, Array, Array]:
        """-lam dDiv/dh as (row, column, value) entries (repeats summed) on a grid of `shape`,
        assembled from the acting faces alone (`_faces`; the others carry no flux): the flux
        E_n(g_n, g_t) of a face depends on the two cells across it (g_n) and on their
        neighbours along the other axes (g_t, central differences; a neighbour past a wall
        is the cell itself). Its rows are those two cells: the flux leaves the low one
        (+E/d in its divergence) and enters the high one. Cells by their flat index."""
        strides = [math.prod(shape[a + 1 :]) for a in range(len(shape))]
        rows, cols, vals = [], [], []
        for axis, (n, t, size, on) in enumerate(faces):
            at = np.nonzero(on)
            low = np.ravel_multi_index(at, shape)  # the low cell of each acting face
            high = low + strides[axis]
            n, t, size, d = n[at], t[at], size[at], self.spacing[axis]
            across = 1 - self.slope / size + self.slope * n**2 / size**3  # dE_n/dg_n
            along = self.slope * n * t / size**3  # dE_n/dg_t
            columns, weights = [low, high], [-across / d, across / d]
            for other, e in enumerate(self.spacing):
                if other != axis:  # g_t = (c_low + c_high) / 2, c = (h_+ - h_-) / 2e
                    for cell in (low, high):
                        index, stride = (cell // strides[other]) % shape[other], strides[other]
                        columns += [cell + stride * (index < shape[other] - 1)]
                        columns += [cell - stride * (index > 0)]
                        weights += [along / (4 * e), -along / (4 * e)]
            column = np.concatenate(columns)
            w = lam / d * np.concatenate(weights)
            count = len(columns)
            rows += [np.tile(low, count), np.tile(high, count)]
            cols += [column, column]
            vals += [-w, w]
        if not rows:
            return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)

    def _newton_step(
        self, shape: tuple[int, ...], lam: float, faces: list[tuple[Array, ...]], r: Array
    ) -> Array:
        """J^-1 r (`_jacobian`) on the faces `faces` (`_faces`). The rows of cells next to no
        acting face are the identity's: there the step is r, and the rest solve the block of
        the cells the acting faces couple: tridiagonal in a slice (a cell couples its
        neighbours only, and coupled neighbours stay neighbours in the block's numbering), a
        sparse LU of those cells in plan view, not of the grid."""
        rows, cols, vals = self._coupling(shape, lam, faces)
        if rows.size == 0:
            return r
        r = r.ravel()
        coupled = np.zeros(r.size, dtype=bool)
        coupled[rows] = True
        number = np.cumsum(coupled) - 1  # a coupled cell's index in the block
        size, inside = int(number[-1]) + 1, coupled[cols]
        rhs = r[coupled] - np.bincount(
            number[rows[~inside]], vals[~inside] * r[cols[~inside]], minlength=size
        )
        row, col, vals = number[rows[inside]], number[cols[inside]], vals[inside]
        step = r.copy()
        if len(shape) == 1:
            bands = np.zeros((3, size))
            bands[1] = 1.0
            np.add.at(bands, (1 + row - col, col), vals)
            step[coupled] = solve_banded((1, 1), bands, rhs)
        else:
            diagonal = np.arange(size)
            block = sp.csc_matrix(
                (
                    np.concatenate([np.ones(size), vals]),
                    (np.concatenate([diagonal, row]), np.concatenate([diagonal, col])),
                ),
                (size, size),
            )
            step[coupled] = spsolve(block, rhs)
        return step.reshape(shape)

    def _newton(
        self,
        h_star: Array,
        h: Array,
        lam: float,
        iterations: int,
        *,
        start: list[Array] | None = None,
        give_up: int | None = None,
    ) -> tuple[Array, bool]:
        """Semismooth Newton on h - h* - lam div E(h) = 0 from h: the last iterate and
        whether it converged in `iterations`. With `start`, the faces the first iteration
        takes as acting (`_faces`), every step is taken in full: the start set is a guess
        the next iterations correct. Without, each step is halved until the residual falls,
        `BACKTRACKS` times at most (faces turning on and off make it kinked: a full step can
        overshoot), and then taken as it is: the next linearisation, a little further on,
        may see past the kink; or, after `give_up` halvings, the solve is given up as not
        converged. The face gradients of each iterate are those of the last and of its step
        (`_along`), not taken again from the heights."""
        # the residual's round-off floor: |g| - S loses eps S, which lam / d^2 magnifies
        floor = RESIDUAL + 32 * np.finfo(float).eps * self.slope * lam / min(self.spacing) ** 2
        damped = start is None
        gradients = self._gradients(h)
        r = self._residual(h_star, h, lam)
        size = float(np.max(np.abs(r)))
        for _ in range(iterations):
            if size <= floor:
                return h, True
            faces = self._faces(gradients, start)
            model = (
                r
                if start is None
                else h - h_star - lam * _divergence(self._flux(faces), self.spacing)
            )
            delta = self._newton_step(h.shape, lam, faces, model)
            start = None
            if damped:
                step = self._gradients(delta)
                along, s = self._along(h_star, h, delta, lam, faces, step), 1.0
                r = along(s)
                for halved in range(BACKTRACKS - 1):
                    if float(np.max(np.abs(r))) < size:
                        break
                    if halved == give_up:
                        return h, False
                    s *= 0.5
                    r = along(s)
                h = h - s * delta
                gradients = [
                    (n - s * dn, t - s * dt)
                    for (n, t), (dn, dt) in zip(gradients, step, strict=True)
                ]
            else:
                h = h - delta
                gradients = self._gradients(h)
                r = self._residual(h_star, h, lam)
            size = float(np.max(np.abs(r)))
        return h, size <= floor

    def relax(self, h_star: Array, dt: float) -> tuple[Array, float]:
        """The avalanche step after a fluid step of dt [tau]: the relaxed heights, and the
        volume the avalanches moved, half of sum |dh| times the cell [W^2 per unit span W in
        a slice, W^3 in plan view]."""
        relaxed = self._solve(h_star, self.rate * dt, HALVINGS)
        cell = math.prod(self.spacing)  # [W in a slice, W^2 in plan view]
        return relaxed, 0.5 * float(np.sum(np.abs(relaxed - h_star))) * cell

    def _solve(self, h_star: Array, lam: float, halvings: int) -> Array:
        """h = h* + lam div E(h) (module docstring); where its Newton solve fails, two
        avalanche steps of lam/2 in turn (up to `halvings` times)."""
        if steepest_face_slope(h_star, self.spacing) <= self.slope:
            return h_star
        converged = False
        if len(self.spacing) == 1:  # in plan view the start set cycles (module docstring)
            start = self.active_faces(h_star, START_MARGIN)
            h, converged = self._newton(h_star, h_star, lam, FAST_ITERATIONS, start=start)
        if not converged:
            h = self._continuation(h_star, lam)
        relaxed = h_star + lam * _divergence(self.excess_flux(h), self.spacing)
        steepest = steepest_face_slope(relaxed, self.spacing)
        if steepest <= self.slope * (1.0 + self.tolerance):
            return relaxed
        if halvings > 0:
            half = self._solve(h_star, 0.5 * lam, halvings - 1)
            return self._solve(half, 0.5 * lam, halvings - 1)
        return self._sweep(relaxed)

    def _continuation(self, h_star: Array, lam: float) -> Array:
        """Solve for growing nu dt, each stage from the last, from min(d)^2 (a spread of one
        cell) to lam: by factors of `STRIDE` while a stage converges in `FAST_ITERATIONS`
        (and no line search stalls, `STALLED`), else that factor again in factors of 2 (as
        e1271e8 did throughout). A stage not solved is passed on as it is (the step's outcome
        is judged by its slopes, `_solve`)."""
        low = min(self.spacing) ** 2
        # a step shorter than a cell's spread (the zero step `land` tries first) is one stage
        h, _ = self._newton(h_star, h_star, min(low, lam), NEWTON_ITERATIONS)
        while low < lam:
            high = min(lam, low * STRIDE)
            trial, converged = self._newton(h_star, h, high, FAST_ITERATIONS, give_up=STALLED)
            if not converged:
                halves = max(2, math.ceil(math.log2(high / low)) + 1)
                for stage in np.geomspace(low, high, halves)[1:]:
                    h, _ = self._newton(h_star, h, float(stage), NEWTON_ITERATIONS)
                trial = h
            h, low = trial, high
        return h

    def _sweep(self, h: Array) -> Array:
        """The last resort: explicit pseudo-time steps of the flux at its stability limit
        (nu dtau = 0.9 min(d)^2 / 2n), slow but sure, until no face slope exceeds
        S (1 + tolerance); each a divergence, so the volume is kept."""
        dtau = 0.9 * min(self.spacing) ** 2 / (2 * len(self.spacing))
        for _ in range(SWEEPS):
            if steepest_face_slope(h, self.spacing) <= self.slope * (1.0 + self.tolerance):
                return h
            h = h + dtau * _divergence(self.excess_flux(h), self.spacing)
        raise StabilityError(
            f"the avalanche step left a slope of {steepest_face_slope(h, self.spacing):.6g} "
            f"above the repose slope {self.slope:.6g} (1 + {self.tolerance:g}) after its "
            f"Newton solve, {2**HALVINGS} parts and {SWEEPS} explicit sweeps; take a smaller "
            "time step (--cfl)"
        )


@dataclass
class Avalanching(Wrapped):
    """The inner stepper's fluid step, then the avalanche step (`Relaxation.relax`).

    `moved` holds (t~, the volume moved by avalanches since the onset) after every accepted
    step; the trial steps of `land` move nothing that counts.
    """

    inner: StepByStep
    relaxation: Relaxation
    moved: list[tuple[float, float]]

    def advance(self, t: float, h: Array, dt: float) -> Array:
        relaxed, volume = self.relaxation.relax(self.inner.advance(t, h, dt), dt)
        self.moved.append((t + dt, self.moved[-1][1] + volume))
        return relaxed

    def _step(self, h: Array, dt: float) -> Array:
        return self.relaxation.relax(self.inner._step(h, dt), dt)[0]

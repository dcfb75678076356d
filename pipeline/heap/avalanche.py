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

solved by semismooth Newton (E is piecewise smooth; its Jacobian is assembled from 3^n
Jacobian-vector products on a colouring of the cells). The last Newton iterate's fluxes are
applied to h* as a divergence, so sum h d^n is kept to round-off whatever the Newton residual.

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

import itertools
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from pipeline.errors import OptionError, StabilityError
from pipeline.heap.field import Array
from pipeline.heap.slope import face_gradients, steepest_face_slope
from pipeline.heap.stepper import StepByStep, Wrapped

RATE = 1e6  # nu [W^2/tau]: the avalanche's relaxation rate (module docstring)
TOLERANCE = 1e-4  # a face slope above S (1 + TOLERANCE) after a step is an error
NEWTON_ITERATIONS = 60  # per stage of the continuation in nu dt
HALVINGS = 3  # a step whose Newton solve fails is taken in 2, 4, 8 parts
SWEEPS = 200_000  # then explicit sweeps at the explicit limit (`Relaxation._sweep`)
QUICK_ITERATIONS = 40  # a step whose Newton solve converges in these needs no continuation
RESIDUAL = 1e-11  # [W]: the Newton solve's tolerance on max|h - h* - nu dt div E(h)|, plus
# the round-off floor of the residual (`Relaxation._newton`)


def _divergence(fluxes: list[Array], spacing: tuple[float, ...]) -> Array:
    """sum_a (F_{a,+1/2} - F_{a,-1/2}) / d_a with zero flux through the walls."""
    total = 0.0
    for axis, (flux, d) in enumerate(zip(fluxes, spacing, strict=True)):
        wall = np.zeros_like(np.take(flux, [0], axis))
        total = total + np.diff(np.concatenate([wall, flux, wall], axis=axis), axis=axis) / d
    return total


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

    def excess_flux(self, h: Array) -> list[Array]:
        """E_n(g) = (|g| - S)_+ g_n / |g| at every interior face, per axis."""
        out = []
        for normal, tangent in face_gradients(h, self.spacing):
            size = np.hypot(normal, tangent)
            out.append(np.maximum(size - self.slope, 0.0) * normal / np.where(size > 0, size, 1))
        return out

    def _linearised(self, h: Array, v: Array) -> Array:
        """d/de of sum_a dE_a/d_a at h along v: the Jacobian-vector product."""
        out = []
        for (n, t), (dn, dt) in zip(
            face_gradients(h, self.spacing), face_gradients(v, self.spacing), strict=True
        ):
            size = np.hypot(n, t)
            active = size > self.slope
            safe = np.where(active, size, 1.0)
            d = (1 - self.slope / safe) * dn + self.slope * n * (n * dn + t * dt) / safe**3
            out.append(np.where(active, d, 0.0))
        return _divergence(out, self.spacing)

    def _jacobian(self, h: Array, lam: float) -> sp.csr_matrix:
        """I - lam dDiv/dh, from 3^n products on cells coloured (index mod 3) per axis."""
        shape, size = h.shape, h.size
        number = np.arange(size).reshape(shape)
        rows, cols, vals = [], [], []
        offsets = list(itertools.product((-1, 0, 1), repeat=h.ndim))
        for colour in itertools.product(range(3), repeat=h.ndim):
            where = np.ix_(*(np.arange(c, s, 3) for c, s in zip(colour, shape, strict=True)))
            v = np.zeros(shape)
            v[where] = 1.0
            product = v - lam * self._linearised(h, v)
            centre = np.stack(np.meshgrid(*where, indexing="ij"), axis=-1).reshape(-1, h.ndim)
            for offset in offsets:
                row = centre + np.array(offset)
                inside = np.all((row >= 0) & (row < np.array(shape)), axis=1)
                r, c = row[inside], centre[inside]
                rows.append(number[tuple(r.T)])
                cols.append(number[tuple(c.T)])
                vals.append(product[tuple(r.T)])
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), (size, size)
        )

    def _newton(
        self, h_star: Array, h: Array, lam: float, iterations: int, *, strict: bool = True
    ) -> Array | None:
        """Semismooth Newton on h - h* - lam div E(h) = 0 from h, with backtracking on the
        residual; None if it has not converged in `iterations` (the last iterate if not
        `strict`)."""

        def residual(h: Array) -> Array:
            return h - h_star - lam * _divergence(self.excess_flux(h), self.spacing)

        # the residual's round-off floor: |g| - S loses eps S, which lam / d^2 magnifies
        floor = RESIDUAL + 32 * np.finfo(float).eps * self.slope * lam / min(self.spacing) ** 2
        r = residual(h)
        size = float(np.max(np.abs(r)))
        for _ in range(iterations):
            if size <= floor:
                return h
            delta = spsolve(self._jacobian(h, lam).tocsc(), r.ravel()).reshape(h.shape)
            # faces turning on and off make the residual kinked: a full step can overshoot
            for _ in range(30):
                trial, r_trial = h - delta, residual(h - delta)
                if float(np.max(np.abs(r_trial))) < size:
                    break
                delta = 0.5 * delta
            h, r = trial, r_trial
            size = float(np.max(np.abs(r)))
        return h if size <= floor or not strict else None

    def relax(self, h_star: Array, dt: float, guess: Array | None = None) -> tuple[Array, float]:
        """The avalanche step after a fluid step of dt [tau]: the relaxed heights, and the
        volume the avalanches moved, half of sum |dh| times the cell [W^2 per unit span W in
        a slice, W^3 in plan view]. `guess`: a start for the Newton solve (the previous
        step's avalanche added to h*, whose over-steep faces are nearly this step's)."""
        relaxed = self._solve(h_star, self.rate * dt, guess, HALVINGS)
        cell = math.prod(self.spacing)  # [W in a slice, W^2 in plan view]
        return relaxed, 0.5 * float(np.sum(np.abs(relaxed - h_star))) * cell

    def _solve(self, h_star: Array, lam: float, guess: Array | None, halvings: int) -> Array:
        """h = h* + lam div E(h) (module docstring); where its Newton solve fails, two
        avalanche steps of lam/2 in turn (up to `halvings` times)."""
        if steepest_face_slope(h_star, self.spacing) <= self.slope:
            return h_star
        h = None if guess is None else self._newton(h_star, guess, lam, QUICK_ITERATIONS)
        if h is None:
            h = self._newton(h_star, h_star, lam, QUICK_ITERATIONS)
        if h is None:
            # the over-steep region must spread further than a few cells in this step (each
            # Newton iteration moves the edge of the active faces by about one cell): solve
            # for growing nu dt, from min(d)^2 (a spread of one cell) by factors of 2
            h, start = h_star, min(self.spacing) ** 2
            stages = max(2, math.ceil(math.log2(max(lam / start, 2.0))) + 1)
            for stage in np.geomspace(start, lam, stages):
                h = self._newton(h_star, h, float(stage), NEWTON_ITERATIONS, strict=False)
        relaxed = h_star + lam * _divergence(self.excess_flux(h), self.spacing)
        steepest = steepest_face_slope(relaxed, self.spacing)
        if steepest <= self.slope * (1.0 + self.tolerance):
            return relaxed
        if halvings > 0:
            half = self._solve(h_star, 0.5 * lam, None, halvings - 1)
            return self._solve(half, 0.5 * lam, None, halvings - 1)
        return self._sweep(relaxed)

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
    last: Array | None = None  # the last accepted avalanche step's change of h

    def advance(self, t: float, h: Array, dt: float) -> Array:
        fluid = self.inner.advance(t, h, dt)
        relaxed, volume = self.relaxation.relax(fluid, dt, self._guess(fluid))
        self.last = relaxed - fluid
        self.moved.append((t + dt, self.moved[-1][1] + volume))
        return relaxed

    def _step(self, h: Array, dt: float) -> Array:
        fluid = self.inner._step(h, dt)
        return self.relaxation.relax(fluid, dt, self._guess(fluid))[0]

    def _guess(self, fluid: Array) -> Array | None:
        return None if self.last is None else fluid + self.last

"""The plate's natural frequencies (paper Appendix B).

The half plate is a cantilever of length W clamped at the drive rod. The paper takes the
coefficients lambda_k from a table for cantilever plates (Song 1986, a/W ~ 0.67) and the
added-mass coefficients xi_k from Yadykin et al. (2003).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pipeline.scene import Scene

# The paper's coefficients, mode 1 and mode 2 (Appendix B).
PAPER_LAMBDA = (3.5, 9.5)
PAPER_XI = (1.5, 1.0)


@dataclass(frozen=True)
class PlateMode:
    mode: int
    f_dry_hz: float  # (B3)
    f_wet_hz: float  # (B6), with the added mass (B4)


def dry_frequency(scene: Scene, lam: float) -> float:
    """Eq. (B3): omega_k = lambda_k H_plate/(2 W^2) sqrt(E / (3 (1 - nu^2) rho)); returns f [Hz]."""
    p = scene.plate
    omega = (
        lam
        * p.thickness
        / (2.0 * p.half_width**2)
        * math.sqrt(p.youngs_modulus / (3.0 * (1.0 - p.poisson_ratio**2) * p.density))
    )
    return omega / (2.0 * math.pi)


def wet_frequency(scene: Scene, lam: float, xi: float) -> float:
    """Eq. (B6): (B3) with the added mass per unit area (xi/pi) rho_f W of (B4); f [Hz]."""
    p = scene.plate
    h = p.thickness
    areal_mass = p.density * h + xi / math.pi * scene.fluid.density * p.half_width
    omega = (
        lam
        * h
        / (2.0 * p.half_width**2)
        * math.sqrt(p.youngs_modulus * h / (3.0 * (1.0 - p.poisson_ratio**2) * areal_mass))
    )
    return omega / (2.0 * math.pi)


def paper_modes(scene: Scene) -> list[PlateMode]:
    """Modes 1 and 2 with the paper's lambda_k and xi_k."""
    return [
        PlateMode(k + 1, dry_frequency(scene, lam), wet_frequency(scene, lam, xi))
        for k, (lam, xi) in enumerate(zip(PAPER_LAMBDA, PAPER_XI, strict=True))
    ]


# --- the half plate as an Euler-Bernoulli cantilever (issue: flexible plates) -----------------


def cantilever_roots(count: int) -> list[float]:
    """The first roots lambda_k of cos(lambda) cosh(lambda) = -1 (clamped-free beam):
    1.8751, 4.6941, 7.8548, ...; omega_k = lambda_k^2 sqrt(EI / (m W^4))."""
    from scipy.optimize import brentq

    def f(lam: float) -> float:
        return math.cos(lam) * math.cosh(lam) + 1.0

    return [brentq(f, (k + 0.5) * math.pi - 1.2, (k + 0.5) * math.pi + 1.2) for k in range(count)]


@dataclass(frozen=True)
class Beam:
    """The half plate as a beam of length W clamped at the drive rod.

    EI = E a h^3 / (12 (1 - nu^2)) [N m^2], as (B2); mass per unit length m = rho a h [kg/m],
    plus the added mass m* = rho_f (xi/pi) W a of (B4) when wet.
    """

    length: float  # W [m]
    rigidity: float  # EI [N m^2]
    mass: float  # [kg/m]
    added_mass: float  # [kg/m]

    @classmethod
    def of(cls, scene: Scene, *, xi: float = PAPER_XI[0]) -> Beam:
        p = scene.plate
        rigidity = p.youngs_modulus * p.span * p.thickness**3 / (12.0 * (1.0 - p.poisson_ratio**2))
        added = scene.fluid.density * xi / math.pi * p.half_width * p.span
        return cls(p.half_width, rigidity, p.density * p.span * p.thickness, added)

    def frequencies(self, count: int = 3, *, wet: bool = True) -> list[float]:
        """Natural frequencies f_k [Hz] of the clamped-free beam."""
        m = self.mass + (self.added_mass if wet else 0.0)
        scale = math.sqrt(self.rigidity / (m * self.length**4)) / (2.0 * math.pi)
        return [lam**2 * scale for lam in cantilever_roots(count)]

    def forced_shape(self, x, frequency: float, *, wet: bool = True):
        """Steady deflection w(x) for a unit rod motion at the clamp, sin(2 pi f t) in phase.

        EI w'''' = m omega^2 w, w(0) = 1, w'(0) = 0, w''(W) = w'''(W) = 0 (free end), with
        w = c1 cos(bx) + c2 sin(bx) + c3 cosh(bx) + c4 sinh(bx), b^4 = m omega^2 / EI.
        Resonant where cos(bW) cosh(bW) = -1, the eigenvalues of `frequencies`.
        """
        import numpy as np

        m = self.mass + (self.added_mass if wet else 0.0)
        b = (m * (2.0 * math.pi * frequency) ** 2 / self.rigidity) ** 0.25
        L = b * self.length
        c, s, ch, sh = math.cos(L), math.sin(L), math.cosh(L), math.sinh(L)
        rows = np.array(
            [
                [1.0, 0.0, 1.0, 0.0],  # w(0) = 1
                [0.0, 1.0, 0.0, 1.0],  # w'(0) = 0 (divided by b)
                [-c, -s, ch, sh],  # w''(W) = 0 (divided by b^2)
                [s, -c, sh, ch],  # w'''(W) = 0 (divided by b^3)
            ]
        )
        coef = np.linalg.solve(rows, np.array([1.0, 0.0, 0.0, 0.0]))
        bx = b * np.asarray(x, float)
        return coef @ np.array([np.cos(bx), np.sin(bx), np.cosh(bx), np.sinh(bx)])


def deflection(scene: Scene, x, *, frequency: float | None = None):
    """The plate's displacement amplitude along x [m]: rigid plates move as a whole (A), a
    flexible one takes its measured shape if the scene gives one, else the beam's forced shape
    at the drive frequency; scaled so that the largest displacement along the plate is A (the
    paper's definition of the amplitude)."""
    import numpy as np

    x = np.asarray(x, float)
    A = scene.forcing.amplitude
    if scene.plate.kind == "rigid":
        return np.full_like(x, A)
    if scene.plate.measured:  # a filmed plate: its shape at the drive frequency, as given
        w = np.asarray(scene.plate.deflection_w)
        return A * np.interp(np.abs(x), scene.plate.deflection_x, w) / w[np.argmax(np.abs(w))]
    f = scene.forcing.frequency if frequency is None else frequency
    beam = Beam.of(scene)
    dense = beam.forced_shape(np.linspace(0.0, beam.length, 2001), f)
    peak = dense[np.argmax(np.abs(dense))]
    return A * beam.forced_shape(x, f) / peak


def shape_nodes(scene: Scene) -> list[float]:
    """Positions x [m] along the half plate where the forced shape changes sign."""
    import numpy as np

    x = np.linspace(0.0, scene.plate.half_width, 4001)
    w = deflection(scene, x)
    flips = np.nonzero(np.sign(w[1:]) != np.sign(w[:-1]))[0]
    return [float(x[i] - w[i] * (x[i + 1] - x[i]) / (w[i + 1] - w[i])) for i in flips]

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

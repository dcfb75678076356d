"""First-harmonic fit of a periodic signal (DESIGN section 5).

p(x, t) ~ p_mean(x) + p_s(x) sin(2 pi f t) + p_c(x) cos(2 pi f t) over whole periods; p_s is in
phase with the plate displacement A sin(2 pi f t), so the largest suction is -p_s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import OptionError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Harmonic:
    mean: Array
    p_s: Array  # in phase with the plate displacement
    p_c: Array  # in quadrature (phase lag)
    residual: Array  # rms of what the first harmonic leaves, over the fitted window
    window: tuple[float, float]  # the fitted times [t0, t1]

    @property
    def amplitude(self) -> Array:
        return np.hypot(self.p_s, self.p_c)

    @property
    def phase_lag(self) -> Array:
        """Lag of the pressure behind -(plate acceleration) direction, atan2(p_c, p_s) [rad]."""
        return np.arctan2(self.p_c, self.p_s)


def first_harmonic(t: Array, p: Array, frequency: float, *, periods: int = 1) -> Harmonic:
    """Least-squares fit over the last `periods` whole periods of samples p[time, ...]."""
    t = np.asarray(t, float)
    p = np.asarray(p, float)
    period = 1.0 / frequency
    t1 = t[-1]
    t0 = t1 - periods * period
    if t0 < t[0] - 1e-9 * period:
        raise OptionError(
            f"periods = {periods}: the samples span {(t1 - t[0]) / period:.3g} periods only"
        )
    keep = t > t0 + 1e-9 * period  # one period holds its end point, not its start
    if keep.sum() < 4:
        raise OptionError(f"only {keep.sum()} samples in the fitted window; need 4 or more")
    w = 2.0 * math.pi * frequency * t[keep]
    basis = np.stack([np.ones_like(w), np.sin(w), np.cos(w)], axis=1)
    values = p[keep].reshape(keep.sum(), -1)
    coef, *_ = np.linalg.lstsq(basis, values, rcond=None)
    rest = values - basis @ coef
    shape = p.shape[1:]
    return Harmonic(
        mean=coef[0].reshape(shape),
        p_s=coef[1].reshape(shape),
        p_c=coef[2].reshape(shape),
        residual=np.sqrt(np.mean(rest**2, axis=0)).reshape(shape),
        window=(float(t0), float(t1)),
    )

"""First-harmonic fit of a periodic signal (docs/design.md, "Bed pressure analysis").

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


def first_harmonic(t: Array, p: Array, frequency: float, *, periods: int = 1) -> Harmonic:
    """Least-squares fit over the last `periods` whole periods of samples p[time, ...].

    The window (t1 - periods T, t1] holds its end sample, not its start (the same phase);
    membership allows half a sampling interval, because OpenFOAM's time names carry 8
    significant digits and the opening sample can land a hair either side of t1 - periods T.
    """
    t = np.asarray(t, float)
    p = np.asarray(p, float)
    if t.size < 4:
        raise OptionError(f"only {t.size} samples; need 4 or more")
    period = 1.0 / frequency
    half_step = 0.5 * float(np.median(np.diff(t)))
    t1 = t[-1]
    t0 = t1 - periods * period
    if t0 < t[0] - 3 * half_step:
        raise OptionError(
            f"periods = {periods}: the samples span {(t1 - t[0]) / period:.3g} periods only"
        )
    keep = t > t0 + half_step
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

"""Bed pressure fields for the heap model.

A field is the dimensionless in-phase pressure amplitude in the bed, g(x~, y~) = p_s / P0,
with x~ = x/W along the bed and y~ = y/W <= 0 into it. While the bed is mobile the pressure
is -P0 g (the suction phase), so Darcy's law gives the particle velocities
U~ = (2/pi) K dg/dx~, V~ = (2/pi) K dg/dy~ with K = W/(A f tau); (2.4)-(2.5) are this with
g = e^{pi y~/2} cos(pi x~/2).

Every field answers one question, `field(x, y, dx=m, dy=n)`: the m-th x-derivative of
  n = 1: dg/dy,   n = 0: g,   n = -1: the column integral from the bed floor, int_{-D}^{y} g dy',
  n = -2: a second y-antiderivative (defined up to a function of x, which the models cancel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.errors import OptionError

Array = NDArray[np.float64]


class BedField(Protocol):
    length: float  # the heap domain is 0 <= x~ <= length, no flux at both ends

    def __call__(self, x: ArrayLike, y: ArrayLike, *, dx: int = 0, dy: int = 0) -> Array: ...


@dataclass(frozen=True)
class ModalField:
    """A harmonic bed field: g = sum_n c_n cos(k_n x~) Y_n(y~), k_n = n pi / length.

    Y_n = cosh(k_n (y~ + D~)) / cosh(k_n D~) for a bed of depth D~ on an impermeable floor
    (no flux at y~ = -D~), and Y_n = exp(k_n y~) for an unbounded bed (D~ = inf), the
    decay of (2.1). Each mode solves Laplace's equation, as Darcy flow in the bed requires.
    """

    length: float
    wavenumbers: Array
    coefficients: Array
    depth: float = math.inf

    @classmethod
    def theory(cls) -> ModalField:
        """Eq. (2.1) under a periodic plate array: one mode cos(pi x~/2) e^{pi y~/2} on [0, 2]."""
        return cls(2.0, np.array([0.5 * np.pi]), np.array([1.0]))

    @classmethod
    def from_profile(
        cls, x: ArrayLike, g: ArrayLike, *, length: float, depth: float, modes: int
    ) -> ModalField:
        """The harmonic extension of a surface profile g(x~, 0): a least-squares cosine series.

        The mean (n = 0) drives no flow in a bed closed below and is left out.
        """
        x, g = np.asarray(x, float), np.asarray(g, float)
        if modes < 1 or modes > x.size // 2:
            raise OptionError(
                f"modes = {modes}: need 1 <= modes <= {x.size // 2} for {x.size} points"
            )
        k = np.arange(0, modes + 1) * np.pi / length
        basis = np.cos(np.outer(x, k))
        coef, *_ = np.linalg.lstsq(basis, g, rcond=None)
        return cls(length, k[1:], coef[1:], depth)

    def __call__(self, x: ArrayLike, y: ArrayLike, *, dx: int = 0, dy: int = 0) -> Array:
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        k = self.wavenumbers
        kx = np.multiply.outer(x, k)
        along = (np.cos, lambda a: -np.sin(a), lambda a: -np.cos(a))[dx](kx) * k**dx
        return (along * self._vertical(y, dy)) @ self.coefficients

    def _vertical(self, y: Array, dy: int) -> Array:
        k = self.wavenumbers
        ky = np.multiply.outer(y, k)
        rising = np.exp(ky)
        if math.isinf(self.depth):
            falling = np.zeros_like(rising)
            norm = np.ones_like(k)
        else:  # cosh(k(y+D))/cosh(kD) written without overflow
            falling = np.exp(-ky - 2.0 * k * self.depth)
            norm = 1.0 + np.exp(-2.0 * k * self.depth)
        if dy == 1:
            return k * (rising - falling) / norm
        if dy == 0:
            return (rising + falling) / norm
        if dy == -1:
            return (rising - falling) / (k * norm)
        if dy == -2:
            return (rising + falling) / (k**2 * norm)
        raise OptionError(f"dy = {dy}: allowed 1, 0, -1, -2")

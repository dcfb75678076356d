"""The bed pressure field the heap model reads.

A field is the dimensionless in-phase pressure amplitude in the bed, g(x~, y~) = p_s / P0,
with x~ = x/W along the bed and y~ = y/W <= 0 into it (and z~ = z/W across it in plan view).
While the bed is mobile the pressure is -P0 g (the suction phase), so Darcy's law gives the
particle velocities U~ = (2/pi) K dg/dx~, V~ = (2/pi) K dg/dy~ with K = W/(A f tau);
(2.4)-(2.5) are this with g = e^{pi y~/2} cos(pi x~/2).

Every field answers one question, `field(x, [z,] y, dx=m, [dz=j,] dy=n)`: the m-th x- (and
j-th z-) derivative of
  n = 1: dg/dy,   n = 0: g,   n = -1: the column integral from the bed floor, int_{-D}^{y} g dy',
  n = -2: a second y-antiderivative (defined up to a function of x, which the models cancel).
The fields: `pipeline.bed.ModalField` (a harmonic series: eq. 2.1, the harmonic extension of
any tier's profile), `pipeline.heap.foamfield.SampledField` (the CFD's sampled bed) and, in
plan view, `pipeline.bed.PlanField` (the harmonic extension of a 3D tier's p_s(z, x)).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

# pipeline.bed's Array, not imported from there: the scene reads the heap's registries, and
# pipeline.bed imports the scene
Array = NDArray[np.float64]


class BedField(Protocol):
    length: float  # the heap domain is 0 <= x~ <= length, no flux at both ends

    def __call__(self, x: ArrayLike, y: ArrayLike, *, dx: int = 0, dy: int = 0) -> Array: ...


class PlanBedField(Protocol):
    length: float  # no flux at x~ = 0 and x~ = length
    breadth: float  # no flux at z~ = 0 and z~ = breadth

    def __call__(
        self, x: ArrayLike, z: ArrayLike, y: ArrayLike, *, dx: int = 0, dz: int = 0, dy: int = 0
    ) -> Array: ...

"""The bed pressure field the heap model reads.

A field is the dimensionless in-phase pressure amplitude in the bed, g(x~, y~) = p_s / P0,
with x~ = x/W along the bed and y~ = y/W <= 0 into it. While the bed is mobile the pressure
is -P0 g (the suction phase), so Darcy's law gives the particle velocities
U~ = (2/pi) K dg/dx~, V~ = (2/pi) K dg/dy~ with K = W/(A f tau); (2.4)-(2.5) are this with
g = e^{pi y~/2} cos(pi x~/2).

Every field answers one question, `field(x, y, dx=m, dy=n)`: the m-th x-derivative of
  n = 1: dg/dy,   n = 0: g,   n = -1: the column integral from the bed floor, int_{-D}^{y} g dy',
  n = -2: a second y-antiderivative (defined up to a function of x, which the models cancel).
The fields: `pipeline.bed.ModalField` (a harmonic series: eq. 2.1, the harmonic extension of
any tier's profile) and `pipeline.heap.foamfield.SampledField` (the CFD's sampled bed).
"""

from __future__ import annotations

from typing import Protocol

from numpy.typing import ArrayLike

from pipeline.bed import Array


class BedField(Protocol):
    length: float  # the heap domain is 0 <= x~ <= length, no flux at both ends

    def __call__(self, x: ArrayLike, y: ArrayLike, *, dx: int = 0, dy: int = 0) -> Array: ...

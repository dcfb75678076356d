"""The bed field under the plan view: g(x~, z~, y~) = p_s/P0 in the bed beneath the quarter
domain 0 <= x~ <= length, 0 <= z~ <= breadth (lengths in W, y~ <= 0 into the bed).

Every plan field answers `field(x, z, y, dx=i, dz=j, dy=n)`: the i-th x- and j-th
z-derivative of n = 1: dg/dy, 0: g, -1: the column integral from the floor, -2: a second
y-antiderivative (the meaning of the slice's `BedField`, see `pipeline/heap/field.py`). The
fields: `pipeline.bed.PlanField` (the harmonic extension of a 3D tier's surface p_s(z, x))
and `Extruded` (a slice's field taken unchanged across, the 2D tiers seen in plan view).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from pipeline.heap.field import Array, BedField


class PlanBedField(Protocol):
    length: float  # no flux at x~ = 0 and x~ = length
    breadth: float  # no flux at z~ = 0 and z~ = breadth

    def __call__(
        self, x: ArrayLike, z: ArrayLike, y: ArrayLike, *, dx: int = 0, dz: int = 0, dy: int = 0
    ) -> Array: ...


@dataclass(frozen=True)
class Extruded:
    """g(x~, z~, y~) = line(x~, y~) on 0 <= z~ <= breadth: a slice's field, the same across.

    Every z-derivative is exactly zero, so the plan-view heap on it is the slice's heap.
    """

    line: BedField
    breadth: float

    @property
    def length(self) -> float:
        return self.line.length

    def __call__(
        self, x: ArrayLike, z: ArrayLike, y: ArrayLike, *, dx: int = 0, dz: int = 0, dy: int = 0
    ) -> Array:
        x, _, y = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, z, y)))
        if dz:
            return np.zeros(x.shape)
        return self.line(x, y, dx=dx, dy=dy)

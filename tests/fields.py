"""A bed field for the tests of the plan-view heap: a slice's field taken unchanged across."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pipeline.heap.field import Array, BedField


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

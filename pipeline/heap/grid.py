"""The heap's grid: uniform cells on one horizontal axis (the slice, x~) or two (the plan view,
x~ along the plate and z~ across it, the quarter domain of a 3D bed pressure), lengths in W.

Heights are held h[x] on one axis and h[z, x] on two (rows across, the layout of a 3D tier's
p_s(z, x)), so coordinate axis k is array axis ndim - 1 - k. Every operator is written for
the grid lines along one axis at a time (`along`: that axis moved last), which is how the
schemes' flux sums run dimension by dimension and how a slice is the one-axis case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array

AXES = ("x", "z")  # the horizontal coordinates in their order: along the plate, across it
MIN_CELLS = 8


@dataclass(frozen=True)
class Grid:
    """Cell centres [W] and spacing [W] per horizontal axis, x first; walls at 0 and the
    length of each axis."""

    centres: tuple[Array, ...]
    spacing: tuple[float, ...]
    lengths: tuple[float, ...]

    @classmethod
    def cells(cls, lengths: float | tuple[float, ...], counts: int | tuple[int, ...]) -> Grid:
        """`counts` uniform cells on [0, length] per axis; a bare number is the slice."""
        lengths = lengths if isinstance(lengths, tuple) else (lengths,)
        counts = counts if isinstance(counts, tuple) else (counts,)
        if len(lengths) != len(counts) or not 1 <= len(counts) <= len(AXES):
            raise OptionError(f"lengths {lengths} and cells {counts}: one of each per axis")
        for axis, length, count in zip(AXES, lengths, counts, strict=False):
            if not (math.isfinite(length) and length > 0):
                raise OptionError(f"length along {axis} = {length!r}: must be positive [W]")
            if count < MIN_CELLS:
                raise OptionError(f"cells = {count}: need at least {MIN_CELLS} (along {axis})")
        spacing = tuple(length / count for length, count in zip(lengths, counts, strict=True))
        centres = tuple((np.arange(n) + 0.5) * d for n, d in zip(counts, spacing, strict=True))
        return cls(centres, spacing, lengths)

    @property
    def ndim(self) -> int:
        return len(self.centres)

    @property
    def shape(self) -> tuple[int, ...]:
        """The shape of h: (x,) or (z, x)."""
        return tuple(c.size for c in reversed(self.centres))

    @property
    def array_spacing(self) -> tuple[float, ...]:
        """The spacings in the order of h's array axes: (dx,) or (dz, dx)."""
        return tuple(reversed(self.spacing))

    @property
    def x(self) -> Array:
        return self.centres[0]

    def along(self, axis: int, h: Array) -> Array:
        """h with coordinate `axis` moved to the last array axis: every grid line along it a
        row (its own inverse for two axes: a transpose)."""
        return np.moveaxis(h, self.ndim - 1 - axis, -1)

    def points(self, axis: int, s: Array) -> tuple[Array, ...]:
        """The coordinates (x, [z]) of positions s along `axis` on every grid line, shaped to
        broadcast against `along(axis, h)`: a tensor grid, which a plan field reads by tables
        per axis."""
        out = []
        for k, c in enumerate(self.centres):
            shape = [1] * self.ndim
            shape[self.ndim - 1 - k] = -1
            out.append(self.along(axis, np.reshape(s if k == axis else c, shape)))
        return tuple(out)

    def at_centres(self) -> tuple[Array, ...]:
        """The coordinates (x, [z]) of the cell centres, broadcasting to h."""
        return self.points(0, self.centres[0])

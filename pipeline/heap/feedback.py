"""The heap's feedback on the bed pressure (DESIGN section 11): the pressure recomputed on the
grown bed, quasi-statically (the heap grows over hundreds of cycles, the flow settles in a few).

`Coupled` wraps a grid stepper: before a step from h, if max|h - h_ref| >= `change` [W] since
the bed pressure was last computed (h_ref, first the flat bed), it recomputes the model on the
bed grown to h (`refresh`) and steps on with it. The interval is thus set by the change in h,
not by time; `updates` keeps the t~ of each recomputation.

`surface_fit` is the field the heap model reads on a grown bed: the harmonic field
g = sum_n c_n cos(k_n x~) Y_n(y~) of the flat bed's field (its wavenumbers and depth, Laplace's
equation in the bed, no flux through its floor) whose trace on the grown surface y~ = h~(x~)
is the new surface pressure, g(x~, h~(x~)) = p_s(x~)/P0, by least squares; the mean (n = 0,
Y_0 = 1) is fitted and left out, as `ModalField.from_profile` does on a flat bed, which it
reproduces exactly there. The CFD tier is not fed back (its bed mesh stays flat).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pipeline.bed import ModalField
from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.model import Balance
from pipeline.heap.stepper import StepByStep, Wrapped


def surface_fit(like: ModalField, x: ArrayLike, height: ArrayLike, g: ArrayLike) -> ModalField:
    """The field with `like`'s wavenumbers and depth whose values at (x~, height~) fit g."""
    x, height, g = (np.asarray(v, float) for v in (x, height, g))
    if not x.shape == height.shape == g.shape:
        raise OptionError(
            f"x, height, g: one shape needed; got {x.shape}, {height.shape}, {g.shape}"
        )
    modes = [
        ModalField(like.length, np.array([k]), np.array([1.0]), like.depth)(x, height)
        for k in like.wavenumbers
    ]
    basis = np.column_stack([np.ones_like(x), *modes])
    coef, *_ = np.linalg.lstsq(basis, g, rcond=None)
    return ModalField(like.length, like.wavenumbers, coef[1:], like.depth)


@dataclass
class Coupled(Wrapped):
    """The inner grid stepper with its model recomputed on the grown bed (module docstring)."""

    inner: StepByStep
    refresh: Callable[[Array], Balance]
    change: float  # [W]
    reference: Array | None = None
    updates: list[float] = field(default_factory=list)

    def advance(self, t: float, h: Array, dt: float) -> Array:
        if self.reference is None:
            self.reference = h
        elif float(np.max(np.abs(h - self.reference))) >= self.change:
            self.inner.model = self.refresh(h)
            self.reference = h
            self.updates.append(t)
        return self.inner.advance(t, h, dt)

    def _step(self, h: Array, dt: float) -> Array:
        return self.inner._step(h, dt)

"""The heap's feedback on the bed pressure (docs/design.md, "Past the repose slope"): the
pressure recomputed on the grown bed, quasi-statically (the heap grows over hundreds of cycles,
the flow settles in a few).

`Coupled` wraps a grid stepper (a slice's or the plan view's): before a step from h, if
max|h - h_ref| >= `change` [W] since the bed pressure was last computed (h_ref, first the flat
bed), it recomputes the model on the bed grown to h (`Feedback.refresh`) and steps on with it.
The interval is thus set by the change in h, not by time; `updates` keeps the t~ of each
recomputation.

The refresh asks the bed's tier for its flow on the grown bed, through the registry
(`problem.HeapProblem.of`): a tier that can declares it (`tiers.FeedsBack`, `on_grown_bed`),
and the field the heap model reads there is the flat bed's modes fitted to the new surface
pressure (`tiers.grown.surface_fit`). Today the potential tiers solve again with the cells
below the heap taken out (the eroded bed held at y = 0, where their grids start), and the CFD
on its flat mesh with the points lifted onto the grown bed, up to a share of the plate's lowest
position; (2.1) and the paper's forms are closed forms of a flat bed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.heap.field import Array
from pipeline.heap.model import Balance
from pipeline.heap.stepper import StepByStep, Wrapped


@dataclass(frozen=True)
class Feedback:
    """Recompute the model once h~ has changed by `change` [W]: `refresh` is h~ -> the model
    on the bed grown to h~ (None: the last one holds, as for a CFD past its gap)."""

    change: float
    refresh: Callable[[Array], Balance | None]


@dataclass
class Coupled(Wrapped):
    """The inner grid stepper with its model recomputed on the grown bed (module docstring)."""

    inner: StepByStep
    feedback: Feedback
    reference: Array | None = None
    updates: list[float] = field(default_factory=list)

    def advance(self, t: float, h: Array, dt: float) -> Array:
        if self.reference is None:
            self.reference = h
        elif float(np.max(np.abs(h - self.reference))) >= self.feedback.change:
            model = self.feedback.refresh(h)
            if model is not None:
                self.inner.model = model
                self.reference = h
                self.updates.append(t)
        return self.inner.advance(t, h, dt)

    def _step(self, h: Array, dt: float) -> Array:
        return self.inner._step(h, dt)

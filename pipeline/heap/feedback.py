"""The heap's feedback on the bed pressure (docs/design.md, "Past the repose slope"): the
pressure recomputed on the grown bed, quasi-statically (the heap grows over hundreds of cycles,
the flow settles in a few).

`Coupled` wraps a grid stepper (a slice's or the plan view's): before a step from h, if
max|h - h_ref| >= `change` [W] since the bed pressure was last computed (h_ref, first the flat
bed), it remakes the model on the field of the bed grown to h (`Feedback.grown`) and steps on
with it. The interval is thus set by the change in h, not by time; `updates` keeps the t~ of
each recomputation.

The grown field comes from the bed's tier, through the registry (`problem.HeapProblem.of`): a
tier that can declares it (`tiers.FeedsBack`, `on_grown_bed`), and the field the heap model
reads there is the flat bed's modes fitted to the new surface pressure
(`tiers.grown.surface_fit`). Today the potential tiers solve again with the cells
below the heap taken out (the eroded bed held at y = 0, where their grids start), and the CFD
on its flat mesh with the points lifted onto the grown bed, up to a share of the plate's lowest
position; (2.1) and the paper's forms are closed forms of a flat bed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline import tiers
from pipeline.heap.field import Array
from pipeline.heap.model import Balance, Field
from pipeline.heap.stepper import StepByStep, Wrapped


@dataclass(frozen=True)
class Feedback:
    """Remake the model once h~ has changed by `change` [W]: `grown` is h~ -> the field on the
    bed grown to h~ (None: the last one holds, as for a CFD past its gap), `make` the model
    on a field."""

    change: float
    grown: tiers.Grown
    make: Callable[[Field], Balance]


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
            field = self.feedback.grown(h)
            if field is not None:
                self.inner.model = self.feedback.make(field)
                self.reference = h
                self.updates.append(t)
        return self.inner.advance(t, h, dt)

    def _step(self, h: Array, dt: float) -> Array:
        return self.inner._step(h, dt)

"""The heap's feedback on the bed pressure (docs/design.md, "Past the repose slope"): the
pressure recomputed on the grown bed, quasi-statically (the heap grows over hundreds of cycles,
the flow settles in a few).

`Coupled` wraps a grid stepper (a slice's or the plan view's): before a step from h, if
max|h - h_ref| >= `change` [W] since the bed pressure was last computed (h_ref, first the flat
bed), it recomputes the model on the bed grown to h (`refresh`) and steps on with it. The
interval is thus set by the change in h, not by time; `updates` keeps the t~ of each
recomputation.

`grown_field` asks the bed's tier for its flow on the grown bed, through the registry: a
tier that can declares it (`tiers.FeedsBack`, `on_grown_bed`), and the field the heap model
reads there is the flat bed's modes fitted to the new surface pressure
(`tiers.grown.surface_fit`). Today the potential tiers solve again with the cells below the
heap taken out (the eroded bed held at y = 0, where their grids start), and the CFD on its
flat mesh with the points lifted onto the grown bed, up to a share of the plate's lowest
position; (2.1) and the paper's forms are closed forms of a flat bed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline import tiers
from pipeline.bed import BedPressure, ModalField, PlanField
from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.model import Balance
from pipeline.heap.stepper import StepByStep, Wrapped
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene

Field = ModalField | PlanField


@dataclass
class Coupled(Wrapped):
    """The inner grid stepper with its model recomputed on the grown bed (module docstring)."""

    inner: StepByStep
    refresh: Callable[[Array], Balance | None]
    change: float  # [W]
    reference: Array | None = None
    updates: list[float] = field(default_factory=list)

    def advance(self, t: float, h: Array, dt: float) -> Array:
        if self.reference is None:
            self.reference = h
        elif float(np.max(np.abs(h - self.reference))) >= self.change:
            model = self.refresh(h)
            if model is not None:  # None: the last field holds (a CFD past its gap)
                self.inner.model = model
                self.reference = h
                self.updates.append(t)
        return self.inner.advance(t, h, dt)

    def _step(self, h: Array, dt: float) -> Array:
        return self.inner._step(h, dt)


# the heap's heights h~ -> the field on the bed grown to them (None: the last one holds)
Grown = tiers.Grown


def grown_field(
    scene: Scene,
    bed: BedPressure,
    like: Field,
    grid: tuple[Array, ...],
    folder: RunFolder | None = None,
) -> Grown:
    """h~ -> the field on the bed grown to h~ (module docstring); `like` is the flat bed's
    field, `grid` the heap's cell centres (x~,) or (x~, z~) [W], `folder` the run folder the
    CFD keeps its grown case in (the scene's under ./runs if None)."""
    folder = RunFolder.of(scene) if folder is None else folder
    tier = tiers.able(bed.tier, tiers.FeedsBack) if bed.tier in tiers.TIERS else None
    if tier is None or tier.dims != bed.dims or not isinstance(like, ModalField | PlanField):
        allowed = ", ".join(t.name for t in tiers.having(tiers.FeedsBack))
        raise OptionError(
            f"[heap] feedback = 'on' with the bed pressure of {bed.tier!r} ({bed.dims}D): "
            f"allowed tiers: {allowed}, the flows solved again on the grown bed ((2.1) and "
            "the paper's forms are a flat bed's closed forms)"
        )
    return tier.on_grown_bed(scene, bed, like, grid, folder)

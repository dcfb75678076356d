"""The heap problem: what a heap run is, resolved once from a scene, a tier's bed pressure and
the bed field asked for (docs/design.md, "Heap model"). The scene enters the heap here and
nowhere else: the solver (`solve.evolve`) and the archive (`run.heap_dataset`) read the
problem. A problem resolved from a scene has an `Origin`, what its archive records; one built
by hand (a test, a study) has none.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from pipeline import archive, theory, tiers
from pipeline.bed import BedPressure, ModalField, PlanField, modes_across, modes_for
from pipeline.errors import OptionError
from pipeline.heap.feedback import Feedback
from pipeline.heap.foamfield import SampledField
from pipeline.heap.grid import MIN_CELLS, Grid
from pipeline.heap.model import Balance, FailedFloor, Field, make_model
from pipeline.heap.schemes import SCHEMES, Scheme
from pipeline.heap.stop import AtTime, SteadyShape
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene

BED_FIELDS = ("sampled", "extension")


@dataclass(frozen=True)
class Origin:
    """What the archive of a scene's heap records beside the heights: the scales [SI], the
    model, tier and bed field by name, and the scene's values it repeats as given."""

    attrs: dict[str, str | float]  # archive.provenance of the scene; the run fills wall_time_s
    model: str  # the registered name
    pressure: str  # the tier of the bed pressure
    bed_field: str  # what the field is: "sampled", "extension", "rectified extension", ...
    half_width: float  # W [m], the unit of length
    tau: float  # (2.11) [s], the unit of time
    p0: float  # (2.1)'s amplitude [Pa], the unit of the field
    frequency: float  # the plate's [Hz], for cycles
    half_span: float  # the plate's half-span [W]
    steady_cycles: float  # [heap] steady_cycles, the steady rule's interval in cycles


@dataclass(frozen=True)
class HeapProblem:
    """A heap run from a flat bed (`solve.evolve`): to the repose slope max|grad h~| =
    `repose_slope`, or to t~ = `t_end` when one is given; with `past_repose` on past it, the
    slope held there, to that steady shape (or t_end); never past h~ = `h_max`, the plate's
    lowest point (H - A)/W. Lengths in W, times in tau."""

    model: Balance  # on the bed field, with its mobile depth
    scheme: Scheme
    grid: Grid
    repose_slope: float  # tan(repose angle)
    t_end: float | None = None
    h_max: float = math.inf
    past_repose: SteadyShape | None = None  # None: the first regime only
    # the balance past the onset, made on the bed field then in use (None: `model` goes on)
    past_onset: Callable[[Field], Balance] | None = None
    output_interval: float = 0.01
    cfl: float | None = None  # None: the scheme's own
    feedback: Feedback | None = None  # the bed pressure recomputed on the grown bed
    origin: Origin | None = None

    def __post_init__(self) -> None:
        if self.t_end is not None:
            AtTime(self.t_end)  # the rule's own check
        if self.cfl is not None and not 0 < self.cfl <= self.scheme.cfl_max:
            raise OptionError(
                f"cfl = {self.cfl:g} is past the stability limit of scheme "
                f"{self.scheme.name!r} (0 < cfl <= {self.scheme.cfl_max:g}: dt <= cfl / "
                "sum_i max|a_i|/dx_i); choose a smaller cfl"
            )
        stepwise = self.past_repose is not None or self.feedback is not None
        if stepwise and self.scheme.faces is None:
            raise OptionError(
                f"scheme {self.scheme.name!r} computes each t~ from the flat bed; the regime "
                "past the repose slope and the feedback need a grid scheme"
            )

    @classmethod
    def of(
        cls,
        scene: Scene,
        bed: BedPressure,
        *,
        field: str = "sampled",
        folder: RunFolder | None = None,
    ) -> HeapProblem:
        """The heap of `scene` on `bed`, reading the bed field `field` (`field_choice`). A 3D
        bed pressure grows the heap in plan view on the quarter domain, a grid of two axes
        with the spacing across that along. `folder`: where the CFD's feedback keeps its case
        on the grown bed (the scene's under ./runs if None)."""
        h = scene.heap
        g, name = _bed_field(scene, bed, field_choice(scene, field))
        if bed.dims == 3:
            across = max(MIN_CELLS, round(h.plan_cells * g.breadth / g.length))
            grid = Grid.cells((g.length, g.breadth), (h.plan_cells, across))
        else:
            grid = Grid.cells(g.length, h.cells)
        make = partial(_model_on, scene)
        W, tau, frequency = scene.plate.half_width, theory.tau(scene), scene.forcing.frequency
        steady = past_onset = None
        if h.regime == "past-repose":  # the steady rule's interval, given in plate cycles
            steady = SteadyShape(steady_tolerance(scene, grid), h.steady_cycles / (tau * frequency))
            if h.past_onset == "failed-layer":
                past_onset = partial(
                    _model_on, scene.replace("heap", model="exner", mobile_depth="failure")
                )
        title = f"heap of {scene.name}" + (" in plan view" if grid.ndim == 2 else "")
        return cls(
            make(g),
            SCHEMES.get(h.scheme),
            grid,
            repose_slope=math.tan(math.radians(scene.bed.repose_angle)),
            t_end=None if math.isnan(h.t_end) else h.t_end,
            h_max=(scene.gap.height - scene.forcing.amplitude) / W,
            past_repose=steady,
            past_onset=past_onset,
            output_interval=h.output_interval,
            cfl=None if math.isnan(h.cfl) else h.cfl,
            feedback=_feedback(scene, bed, g, grid, make, folder),
            origin=Origin(
                # the wall time is the run's, which heap_dataset writes
                attrs=archive.provenance(scene, wall_time_s=math.nan, title=title),
                model=h.model,
                pressure=bed.tier,
                bed_field=name,
                half_width=W,
                tau=tau,
                p0=theory.pressure_amplitude(scene),
                frequency=frequency,
                half_span=0.5 * scene.plate.span / W,
                steady_cycles=h.steady_cycles,
            ),
        )


def field_choice(scene: Scene, asked: str) -> str:
    """The bed field a heap of `scene` reads, of BED_FIELDS: the one asked for, but the
    harmonic extension with feedback (the field on a grown bed is harmonic,
    `tiers.grown.surface_fit`, so the flat bed's is too, from the start)."""
    if asked not in BED_FIELDS:
        raise OptionError(f"unknown bed field {asked!r}; allowed: {', '.join(BED_FIELDS)}")
    return "extension" if scene.heap.feedback == "on" else asked


def _bed_field(scene: Scene, bed: BedPressure, choice: str) -> tuple[Field, str]:
    """The dimensionless field the heap model reads, and what it is: the tier's exact field
    if it has one; for a bending plate the harmonic extension of |p_s|; else the sampled
    interior of a slice where chosen and sampled, or the harmonic extension of the profile."""
    if bed.field is not None:
        return bed.field, bed.field_name
    modes = modes_for(scene)
    across = {"modes_z": modes_across(scene, bed.breadth)} if bed.dims == 3 else {}
    if scene.plate.kind == "flexible":
        # Where a bending plate makes p_s change sign, that part of the bed is sucked in the
        # other half of the cycle: each part fails under its own suction, so the mobile-phase
        # field is |p_s| (the construction behind (4.1) and (4.3)), extended harmonically.
        return bed.extension(modes=modes, p_s=np.abs(bed.p_s), **across), "rectified extension"
    if choice == "sampled" and bed.interior is not None and not across:
        return SampledField.from_bed(bed, intervals=modes), "sampled"
    return bed.extension(modes=modes, **across), "extension"


def steady_tolerance(scene: Scene, grid: Grid) -> float:
    """[heap] steady_tolerance [W], or by default a tenth of the rise of one cell at the repose
    slope, tan(angle) min(dx): a change the grid does not resolve in the shape's flanks."""
    given = scene.heap.steady_tolerance
    if not math.isnan(given):
        return given
    return 0.1 * math.tan(math.radians(scene.bed.repose_angle)) * min(grid.spacing)


def _model_on(scene: Scene, g: Field) -> Balance:
    """The scene's heap model on the bed field g, with its moving layer (`exner`'s): of a
    fixed depth d~ = d/W, or the layer the field `g` fails (`FailedFloor`)."""
    W, h = scene.plate.half_width, scene.heap
    if h.mobile_depth != "failure":
        depth = 1.0 if h.mobile_depth == "half-width" else scene.tank.bed_depth / W
        return make_model(h.model, g, mobile_depth=depth)
    fail = theory.failure(scene)
    floor = FailedFloor(
        g,
        fail.weight_ratio,
        depth=scene.tank.bed_depth / W,
        top=(scene.gap.height - scene.forcing.amplitude) / W,
    )
    return make_model(h.model, g, failed=floor)


def _feedback(
    scene: Scene,
    bed: BedPressure,
    like: Field,
    grid: Grid,
    make: Callable[[Field], Balance],
    folder: RunFolder | None,
) -> Feedback | None:
    """The feedback the scene asks for (None: none): the model `make`s on the field of the
    grown bed, which the bed's tier solves again (`tiers.FeedsBack`, `heap/feedback.py`) on
    the modes of the flat bed's field `like`."""
    if scene.heap.feedback == "off":
        return None
    tier = tiers.able(bed.tier, tiers.FeedsBack) if bed.tier in tiers.TIERS else None
    if tier is None or tier.dims != bed.dims or not isinstance(like, ModalField | PlanField):
        allowed = ", ".join(t.name for t in tiers.having(tiers.FeedsBack))
        raise OptionError(
            f"[heap] feedback = 'on' with the bed pressure of {bed.tier!r} ({bed.dims}D): "
            f"allowed tiers: {allowed}, the flows solved again on the grown bed ((2.1) and "
            "the paper's forms are a flat bed's closed forms)"
        )
    grown = tier.on_grown_bed(scene, bed, like, grid.centres, folder or RunFolder.of(scene))
    return Feedback(scene.heap.feedback_change, grown, make)

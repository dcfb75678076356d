"""From a scene and a bed pressure to a heap archive, heap*.nc
(docs/design.md, "Contracts and the command line")."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import xarray as xr

from pipeline import archive, theory, tiers
from pipeline.archive import cf
from pipeline.bed import BedPressure, ModalField, PlanField, modes_across, modes_for
from pipeline.errors import OptionError, RecordError, SceneError
from pipeline.heap.feedback import Coupled, grown_field
from pipeline.heap.field import BedField
from pipeline.heap.foamfield import SampledField
from pipeline.heap.grid import MIN_CELLS, Grid
from pipeline.heap.model import Balance, make_model
from pipeline.heap.peaks import heap_count, heap_peaks
from pipeline.heap.schemes import get_scheme
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.solve import Evolution, PastRepose, evolve
from pipeline.heap.stepper import StepByStep
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene

BED_FIELDS = ("sampled", "extension")


def bed_pressure(scene: Scene, pressure: str, folder: RunFolder) -> BedPressure:
    """The bed pressure of tier `pressure`: read from its archive in the run folder, or
    computed at its default resolution by a tier that keeps none (eq. 2.1, the paper's forms).
    An archive of other flow values than the scene's (`flow_sha256`), or damaged, is refused
    with the command that extracts it again."""
    tier = tiers.get(pressure)
    tier.check(scene)
    if tier.archive is None:
        return tier.compute(scene, tier.default(scene), folder)
    path = folder.pressure(tier.archive)
    again = f"`{scene.again('extract', '--tier', pressure, runs=folder.runs)}`"
    if not path.is_file():
        raise OptionError(f"--pressure {pressure} needs {path}; make it with {again}")
    ds = archive.read_sound(path)
    if ds is None:
        raise RecordError(f"{path} is damaged (not a readable netCDF archive); {again} writes it")
    if ds.attrs.get("flow_sha256") != scene.flow_sha256:
        raise RecordError(
            f"{path} was made from other values than scene {scene.name!r} has now; "
            f"extract it again: {again}"
        )
    bed = BedPressure.from_dataset(ds)
    bed.check(scene)
    return bed


def heap_field(scene: Scene, field: str) -> str:
    """The field asked for, but the harmonic extension with feedback: the field on a grown bed
    is harmonic (`tiers.grown.surface_fit`), so the flat bed's is too, from the start."""
    return "extension" if scene.heap.feedback == "on" else field


def bed_field(scene: Scene, bed: BedPressure, field: str = "sampled") -> tuple[BedField, str]:
    """The dimensionless field the heap model reads, and what it is: the tier's exact field
    if it has one; for a bending plate the harmonic extension of |p_s|; else the sampled
    interior where asked for and sampled, or the harmonic extension of the profile."""
    if field not in BED_FIELDS:
        raise OptionError(f"unknown bed field {field!r}; allowed: {', '.join(BED_FIELDS)}")
    if bed.field is not None:
        return bed.field, bed.field_name
    modes = modes_for(scene)
    if bed.dims == 3:
        across = modes_across(scene, bed.breadth)
        if scene.plate.kind == "flexible":  # rectified, as in the slice (below)
            rectified = np.abs(bed.p_s)
            return bed.extension(modes=modes, modes_z=across, p_s=rectified), (
                "rectified extension"
            )
        return bed.extension(modes=modes, modes_z=across), "extension"
    if scene.plate.kind == "flexible":
        # Where a bending plate makes p_s change sign, that part of the bed is sucked in the
        # other half of the cycle: each part fails under its own suction, so the mobile-phase
        # field is |p_s| (the construction behind (4.1) and (4.3)), extended harmonically.
        rectified = np.abs(bed.centreline().p_s)
        return bed.extension(modes=modes, p_s=rectified), "rectified extension"
    if heap_field(scene, field) == "sampled" and bed.interior is not None:
        return SampledField.from_bed(bed, intervals=modes), "sampled"
    return bed.extension(modes=modes), "extension"


def mobile_depth(scene: Scene) -> float:
    """The depth of the moving layer d~ = d/W for `exner`."""
    W = scene.plate.half_width
    choice = scene.heap.mobile_depth
    if choice == "half-width":
        return 1.0
    if choice == "bed":
        return scene.tank.bed_depth / W
    fail = theory.failure(scene)
    if not fail.fails:
        raise SceneError(
            f"[heap] mobile_depth = 'failure', but the bed of {scene.name!r} does not fail "
            f"(weight/suction gradient = {fail.weight_ratio:.3g} >= 1); use 'half-width' or 'bed'"
        )
    return fail.depth / W


def run_heap(
    scene: Scene,
    bed: BedPressure,
    *,
    field: str = "sampled",
    progress: bool = False,
    folder: RunFolder | None = None,
) -> xr.Dataset:
    """Grow the heap of `scene` on a bed pressure; return its archive. A 3D bed pressure
    grows the heap in plan view on the quarter domain, a grid of two axes with the spacing
    across that along. `folder`: where the CFD's feedback keeps its case on the grown bed
    (`feedback.grown_field`)."""
    h = scene.heap
    g, used = bed_field(scene, bed, field)
    if bed.dims == 3:
        lengths = (g.length, g.breadth)
        cells = (h.plan_cells, max(MIN_CELLS, round(h.plan_cells * g.breadth / g.length)))
    else:
        lengths, cells = (g.length,), (h.cells,)
    depth = mobile_depth(scene)
    repose = math.tan(math.radians(scene.bed.repose_angle))
    W = scene.plate.half_width
    past = past_repose(scene)
    coupled: list[Coupled] = []
    ev = evolve(
        make_model(h.model, g, mobile_depth=depth),
        get_scheme(h.scheme),
        length=lengths,
        cells=cells,
        repose_slope=repose,
        t_end=None if math.isnan(h.t_end) else h.t_end,
        output_interval=h.output_interval,
        h_max=(scene.gap.height - scene.forcing.amplitude) / W,
        cfl=None if math.isnan(h.cfl) else h.cfl,
        progress=progress,
        past_repose=past,
        coupling=_coupling(
            scene,
            bed,
            g,
            Grid.cells(lengths, cells).centres,
            lambda field: make_model(h.model, field, mobile_depth=depth),
            coupled,
            folder,
        ),
    )
    ds = heap_dataset(scene, ev, pressure=bed.tier, bed_field=used, repose_slope=repose)
    _feedback_attrs(ds, scene, coupled)
    return ds if past is None else _past_repose_attrs(ds, scene, ev)


def _coupling(
    scene: Scene,
    bed: BedPressure,
    like: BedField | PlanField,
    grid: tuple[np.ndarray, ...],
    make: Callable[[ModalField | PlanField], Balance],
    made: list[Coupled],
    folder: RunFolder | None,
) -> Callable[[StepByStep], StepByStep] | None:
    """The coupling of the heap to its bed pressure (`heap/feedback.py`) when the scene asks
    for it: the flow solved again on the grown bed, the model `make`s on its field; None
    without feedback. Appended to `made` when built."""
    if scene.heap.feedback == "off":
        return None
    grown = grown_field(scene, bed, like, grid, folder)

    def refresh(h: np.ndarray) -> Balance | None:
        field = grown(h)
        return None if field is None else make(field)

    def couple(stepper: StepByStep) -> StepByStep:
        made.append(Coupled(stepper, refresh, scene.heap.feedback_change))
        return made[-1]

    return couple


def _feedback_attrs(ds: xr.Dataset, scene: Scene, made: list[Coupled]) -> None:
    """What the feedback adds to an archive: its interval and the t~ of each recomputation."""
    if made:
        ds.attrs.update(
            feedback="on",
            feedback_change=float(scene.heap.feedback_change),
            feedback_updates=len(made[0].updates),
            feedback_times=" ".join(f"{t:.5f}" for t in made[0].updates),
        )


def past_repose(scene: Scene) -> PastRepose | None:
    """The regime past the repose slope the scene asks for: its steady-shape rule, the
    interval given in plate cycles turned into t~; None for the first regime only."""
    h = scene.heap
    if h.regime != "past-repose":
        return None
    cycles_per_tau = theory.tau(scene) * scene.forcing.frequency
    return PastRepose(h.steady_tolerance, h.steady_cycles / cycles_per_tau)


def _past_repose_attrs(ds: xr.Dataset, scene: Scene, ev) -> xr.Dataset:
    """What the regime past the repose slope adds to an archive: the regime, the onset, the
    final centre height, the time to the final shape and the volume moved by avalanches."""
    W = scene.plate.half_width
    tau = theory.tau(scene)
    plan = "z" in ds["h"].dims
    volume = cf("1", f"volume moved by avalanches since the onset, /W^{3 if plan else 2}")
    ds["avalanche_volume"] = ("t", ev.moved, volume)
    centre = ds["h"].values[:, 0, 0] if plan else ds["h"].values[:, 0]
    reached = not math.isnan(ev.onset)
    onset_index = int(np.searchsorted(ev.t, ev.onset)) if reached else -1
    ds.attrs.update(
        regime="past-repose" if reached else "linear",
        t_onset=float(ev.onset),
        t_onset_s=float(ev.onset * tau),
        h_centre_onset=float(centre[onset_index]) if reached else math.nan,
        h_centre_final=float(centre[-1]),
        t_final=float(ev.t[-1]),
        t_final_s=float(ev.t[-1] * tau),
        cycles_final=float(ev.t[-1] * tau * scene.forcing.frequency),
        avalanche_volume=float(ev.moved[-1]),
        avalanche_volume_m=float(ev.moved[-1] * W ** (3 if plan else 2)),
        steady_tolerance=float(scene.heap.steady_tolerance),
        steady_cycles=float(scene.heap.steady_cycles),
    )
    return ds


def _in_seconds(scene: Scene, t: np.ndarray) -> dict[str, tuple]:
    """t~ as physical time t~ tau [s] and as plate cycles [-]."""
    tau = theory.tau(scene)
    return {
        "time_s": ("t", t * tau, cf("s", "physical time t~ tau")),
        "cycles": ("t", t * tau * scene.forcing.frequency, cf("1", "plate oscillation cycles")),
    }


def _heap_attrs(
    ds: xr.Dataset, scene: Scene, ev, *, pressure: str, bed_field: str, repose_slope: float
) -> None:
    """The attributes every heap archive carries
    (docs/design.md, "Contracts and the command line")."""
    ds.attrs.update(
        model=scene.heap.model,
        pressure=pressure,
        bed_field=bed_field,
        scheme=scene.heap.scheme,
        cells=int(scene.heap.cells),
        tau_s=float(theory.tau(scene)),
        p0_pa=float(theory.pressure_amplitude(scene)),
        stop=ev.stop,
        t_stop=float(ev.t[-1]),
        repose_slope=float(repose_slope),
        steps=int(ev.steps),
    )


def heap_dataset(
    scene: Scene, ev: Evolution, *, pressure: str, bed_field: str, repose_slope: float
) -> xr.Dataset:
    """The heap archive: h~ over (t, x) in a slice, with the heap of (2.12) beside it, and
    over (t, x, z) in plan view."""
    plan = ev.grid.ndim == 2
    slopes = np.array([steepest_face_slope(row, ev.grid.array_spacing) for row in ev.h])
    height = cf("1", "bed height above the flat bed, h/W")
    data = (
        {"h": (("t", "x", "z"), np.transpose(ev.h, (0, 2, 1)), height)}
        if plan
        else {
            "h": (("t", "x"), ev.h, height),
            "h_2_12": (
                ("t", "x"),
                theory.heap_linear(ev.x[None, :], ev.t[:, None]),
                cf("1", "heap of eq. (2.12) (paper-linear under eq. 2.1), h/W"),
            ),
        }
    )
    steepest = f"steepest face slope max|{'grad h' if plan else 'dh/dx'}| (heap/slope.py)"
    coords = {
        "t": ("t", ev.t, {**cf("1", "dimensionless time t/tau"), "standard_name": "time"}),
        "x": ("x", ev.x, cf("1", "distance from the plate centre along the plate, x/W")),
    }
    if plan:
        coords["z"] = ("z", ev.z, cf("1", "distance from the centreline across the plate, z/W"))
    ds = xr.Dataset(
        {
            **data,
            "slope_max": ("t", np.array(slopes), cf("1", steepest)),
        },
        coords=coords | _in_seconds(scene, ev.t),  # h.set_xindex("time_s").sel(time_s=...)
    )
    title = f"heap of {scene.name}" + (" in plan view" if plan else "")
    ds.attrs = archive.provenance(scene, wall_time_s=ev.wall_s, title=title)
    _heap_attrs(ds, scene, ev, pressure=pressure, bed_field=bed_field, repose_slope=repose_slope)
    if plan:
        ds.attrs.update(
            cells=int(ev.x.size),
            cells_z=int(ev.z.size),
            plate_half_span_w=float(0.5 * scene.plate.span / scene.plate.half_width),
        )
    # the peaks along the centre line z~ = 0 (row 0 in plan view); x~ = 0 is the plate's centre
    peaks = heap_peaks(ev.x, ev.h[-1].reshape(-1, ev.x.size)[0])
    ds.attrs["heap_peaks_x"] = " ".join(f"{p:.4f}" for p in peaks)
    ds.attrs["heap_count"] = heap_count(peaks)  # beneath the plate, |x~| <= 1
    return ds

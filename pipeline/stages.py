"""The stages of a run, each a function of a scene and its run folder (docs/design.md).

    prepare (the CFD: generate, solve) -> extract (each archived tier) -> heap (each tier)
    -> compare

Every stage records its wall time in stages.json, which `compare` reports, and every artifact
the digests of what it was made from (docs/design.md, "Records"): a pressure archive the
flow's values (`flow_sha256`), a heap archive those, the heap's values and the content of the
pressure it read (`inputs_sha256`), the summary the digests of every archive in it. Stages are
cheap to repeat: an unchanged case is not rewritten, a periodic run is not rerun and a heap
grown from the same inputs is kept, so a repeated `run` runs no OpenFOAM. Which tiers there
are comes from the registry (`pipeline.tiers`); nothing here knows one by name.
"""

from __future__ import annotations

import hashlib
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from pipeline import __version__, archive, plots, report, tiers
from pipeline.bed import BedPressure
from pipeline.errors import OptionError, RecordError
from pipeline.heap.problem import HeapProblem, field_choice
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene
from pipeline.tiers import Setting


def extract(scene: Scene, folder: RunFolder, *, tier: str, setting: Setting | None = None) -> Path:
    """The bed-pressure archive of an archived tier (at `setting`, default the tier's own)."""
    t = tiers.get(tier)
    if t.archive is None:
        allowed = ", ".join(a.name for a in tiers.archived())
        raise OptionError(f"tier {tier!r} keeps no archive to extract; allowed: {allowed}")
    t.check(scene)
    start = time.perf_counter()
    bed = t.compute(scene, setting or t.default(scene), folder)
    ds = bed.to_dataset()
    ds.attrs["flow_sha256"] = scene.flow_sha256
    out = archive.write(ds, folder.pressure(t.archive))
    folder.record(
        f"extract-{tier}",
        {"wall_s": time.perf_counter() - start, "pressure_sha256": pressure_digest(bed)},
    )
    if ds.attrs.get("periodic") == "no":  # a partial or unsettled run: said where it is read
        _not_periodic(scene, folder, out)
    return out


def _not_periodic(scene: Scene, folder: RunFolder, path: Path) -> None:
    """Say on the console that `path` comes from a CFD run that is not periodic."""
    print(
        f"heapfoam: warning: {path} is fitted from a CFD run that is not periodic (partial, or "
        f"unsettled in [mesh] max_periods): resume it with "
        f"`{scene.again('solve', runs=folder.runs)}`, then extract again",
        file=sys.stderr,
    )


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
    again = scene.again("extract", "--tier", pressure, runs=folder.runs)
    if not path.is_file():
        raise OptionError(f"--pressure {pressure} needs {path}; make it with `{again}`")
    ds = _sound(path, again)
    if ds.attrs.get("periodic") == "no":
        _not_periodic(scene, folder, path)
    if ds.attrs.get("flow_sha256") != scene.flow_sha256:
        raise RecordError(
            f"{path} was made from other values than scene {scene.name!r} has now; "
            f"extract it again: `{again}`"
        )
    bed = BedPressure.from_dataset(ds)
    bed.check(scene)
    return bed


def heap_path(folder: RunFolder, pressure: str, field: str = "sampled") -> Path:
    """Where `heap` archives the heap of tier `pressure` on bed field `field` (in the heap
    setting's folder: its regime and feedback are the folder's)."""
    extension = field == "extension" and tiers.get(pressure).samples_interior
    return folder.heap(pressure, extension=extension)


def heap_scene(scene: Scene, pressure: str) -> Scene:
    """The scene a run grows the heap of tier `pressure` from: `[heap] feedback` only where
    that tier's flow is solved again on the grown bed (`tiers.FeedsBack`); on the others ((2.1),
    the paper's forms) without, so that `run --feedback` feeds back what it can."""
    if scene.heap.feedback == "on" and tiers.able(pressure, tiers.FeedsBack) is None:
        return scene.replace("heap", feedback="off")
    return scene


def heap(
    scene: Scene,
    folder: RunFolder,
    *,
    pressure: str,
    field: str = "sampled",
    out: Path | None = None,
    progress: bool = True,
) -> xr.Dataset:
    """Grow the heap on a tier's bed pressure; archive it with its figure and its surface (XDMF).

    With `out`, the archive goes there and nothing is written under the run folder. An archive
    already grown from the same inputs (`inputs_sha256`: the flow's and the heap's values, the
    bed pressure's content, the field, the package version) is kept and returned: a repeated
    run grows nothing; one of other inputs, or damaged, is grown again."""
    if out is not None and Path(out).suffix != ".nc":
        raise OptionError(f"--out {out}: the archive must end in .nc")
    bed = bed_pressure(scene, pressure, folder)
    field = field_choice(scene, field)
    path = heap_path(folder, pressure, field) if out is None else Path(out)
    pressure_sha256 = pressure_digest(bed)
    key = inputs_digest(scene, pressure_sha256, field)
    if path.with_suffix(".png").is_file():
        kept = archive.read_sound(path)
        if kept is not None and kept.attrs.get("inputs_sha256") == key:
            return kept
    ds = run_heap(HeapProblem.of(scene, bed, field=field, folder=folder), progress=progress)
    ds.attrs |= {
        "inputs_sha256": key,
        "flow_sha256": scene.flow_sha256,
        "heap_sha256": scene.heap_sha256,
        "pressure_sha256": pressure_sha256,
    }
    archive.write(ds, path)
    plan = "z" in ds["h"].dims
    plots.save((plots.plan_view if plan else plots.heap_profiles)(ds), path.with_suffix(".png"))
    archive.write_heap_surface(ds, path.with_suffix(".xdmf"))
    if "t_onset" in ds.attrs:  # figure 7a: this heap and its twin with(out) feedback, if grown
        _regimes_figure(scene, folder if out is None else None, path, pressure, field, ds)
    if out is None:
        folder.record(f"heap-{pressure}", {"wall_s": ds.attrs["wall_time_s"], "path": str(path)})
    return ds


def _regimes_figure(
    scene: Scene, folder: RunFolder | None, path: Path, pressure: str, field: str, ds: xr.Dataset
) -> None:
    """regimes-<pressure>.png beside the archive: the centre height through both regimes,
    with the heaps past the repose slope with and without feedback of the same flow (each
    in its heap setting's folder; none without a run folder)."""
    heaps, twins = {}, {"off": "no feedback", "on": "feedback"} if folder is not None else {}
    for feedback, label in twins.items():
        twin_scene = scene.replace("heap", regime="past-repose", feedback=feedback)
        twin = heap_path(folder.for_heap(twin_scene), pressure, field)
        kept = ds if twin == path else archive.read_sound(twin)
        if kept is not None and kept.attrs.get("feedback", feedback) == feedback:
            heaps[label] = kept
    heaps = heaps or {"past the repose slope": ds}
    plots.save(plots.regimes(heaps), path.with_name(f"regimes-{pressure}.png"))


def pressure_digest(bed: BedPressure) -> str:
    """The content of a bed pressure as one SHA-256: its tier, coordinates and values."""
    digest = hashlib.sha256(bed.tier.encode())
    for values in (bed.x, bed.z, bed.p_s, bed.interior.p_s if bed.interior else None):
        if values is not None:
            digest.update(np.ascontiguousarray(values, dtype=float).tobytes())
    return digest.hexdigest()


def inputs_digest(scene: Scene, pressure_sha256: str, field: str) -> str:
    """What a heap archive is grown from, as one SHA-256: the flow's and the heap's values
    (the scales P0 and tau come from the first), the bed pressure's content
    (`pressure_digest`), the bed field asked for and the package version."""
    parts = (scene.flow_sha256, scene.heap_sha256, pressure_sha256, field, __version__)
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def compare(scene: Scene, folder: RunFolder, *, upto: str | None = None) -> Path:
    """compare.png, centre-height.png (flexible.png) and summary.md from the archives the
    other stages wrote: the bed pressures of the cheap tiers and of the ladder up to `upto`
    (default: its top), and the heaps on them. Archives of other inputs than the scene's
    (`check_made_from`) are refused, never summarised together; the summary ends with the
    digest of every archive it read."""
    start = time.perf_counter()
    rungs = _rungs(upto)
    pressures: dict[str, BedPressure] = {}
    read: dict[Path, xr.Dataset] = {}
    for t in tiers.archived():
        path = folder.pressure(t.archive)
        if (t.cheap or t in rungs) and path.is_file():
            read[path] = _sound(path, scene.again("extract", "--tier", t.name, runs=folder.runs))
            pressures[t.name] = BedPressure.from_dataset(read[path])

    def heap_file(pressure: str) -> Path:  # a run past the repose slope compares its own heaps
        return heap_path(folder, pressure, field_choice(heap_scene(scene, pressure), "sampled"))

    heaps = {}
    for t in _heaped(scene, rungs):
        if (path := heap_file(t.name)).is_file():
            again = scene.again("heap", "--pressure", t.name, runs=folder.runs)
            heaps[t.name] = read[path] = _sound(path, again)
    if not pressures or not heaps:
        raise OptionError(
            f"compare needs a pressure archive (pressure*.nc) and heap archives in "
            f"{folder.heaps}; run `{scene.again('run', runs=folder.runs)}`"
        )
    check_made_from(scene, folder, pressures, heaps)
    forms = {t.name: heaps.pop(t.name) for t in tiers.paper_forms() if t.name in heaps}
    theory = tiers.ladder()[0]
    reference = theory.compute(scene, theory.default(scene), folder)
    plots.save(plots.comparison(reference, pressures, heaps, scene=scene), folder.figure("compare"))
    plots.save(plots.centre_height(heaps), folder.figure("centre-height"))
    flexible = scene.plate.kind == "flexible"
    if flexible and any("w_plate" in bed.extra for bed in pressures.values()):
        driven = heaps[list(heaps)[-1]]  # the highest tier run
        plots.save(plots.flexible_plate(pressures, driven, scene=scene), folder.figure("flexible"))
    made_from = {
        str(p.relative_to(folder.root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in read
    }
    folder.record("compare", {"wall_s": time.perf_counter() - start, "made_from": made_from})
    across = across_slices(scene, pressures, folder)
    text = report.summary(scene, reference, pressures, heaps, folder.recorded(), across)
    if flexible:
        text += "\n" + report.paper_forms_table(scene, {**heaps, **forms}) + "\n"
    text += "\n" + report.made_from_table(scene, made_from) + "\n"
    with archive.replacing(folder.summary) as tmp:  # a temporary of its own, then a rename
        tmp.write_text(text)
    return folder.summary


def _sound(path: Path, again: str) -> xr.Dataset:
    """The archive at `path`, or a RecordError naming it and the command that writes it."""
    ds = archive.read_sound(path)
    if ds is None:
        raise RecordError(f"{path} is damaged (not a readable netCDF archive); `{again}` writes it")
    return ds


def check_made_from(
    scene: Scene, folder: RunFolder, pressures: dict[str, BedPressure], heaps: dict[str, xr.Dataset]
) -> None:
    """Refuse (RecordError) a heap archive grown from other inputs than the scene's today:
    other flow or heap values, or another content of the pressure archive it read."""
    for name, ds in heaps.items():
        own = heap_scene(scene, name)
        path = heap_path(folder, name, field_choice(own, "sampled"))
        again = f"`{own.again('heap', '--pressure', name, runs=folder.runs)}`"
        a = ds.attrs
        if a.get("flow_sha256") != scene.flow_sha256 or a.get("heap_sha256") != own.heap_sha256:
            raise RecordError(
                f"{path} was grown from other scene values than {scene.name!r} has now; "
                f"grow it again: {again}"
            )
        if name in pressures and a.get("pressure_sha256") != pressure_digest(pressures[name]):
            raise RecordError(
                f"{path} was grown from another {name} pressure than the archive holds now "
                f"(extracted again since); grow it again: {again}"
            )


def across_slices(
    scene: Scene, pressures: dict[str, BedPressure], folder: RunFolder
) -> dict[str, BedPressure]:
    """Under a rigid plate narrower than long, the 2D twin of each 3D tier present on the
    scene turned across the plate (`Scene.turned`): the slice across, at its default."""
    if scene.plate.kind != "rigid" or scene.plate.span >= 2.0 * scene.plate.half_width:
        return {}
    turned = scene.turned()
    out = {}
    for tier_3d in (tiers.get(t) for t in pressures if tiers.get(t).dims == 3):
        twin = tiers.twin(tier_3d)
        if twin is not None and twin.dims == 2 and twin in tiers.ladder():
            out[twin.name] = twin.compute(turned, twin.default(turned), folder)
    return out


def _heaped(scene: Scene, rungs: list[tiers.Rung]) -> list[tiers.Tier]:
    """The tiers a run grows heaps on: the rungs, and under a bending plate the paper's forms
    (for their table)."""
    return [*rungs, *(tiers.paper_forms() if scene.plate.kind == "flexible" else ())]


def _rungs(upto: str | None) -> list[tiers.Rung]:
    ladder = tiers.ladder()
    top = tiers.top() if upto is None else tiers.get(upto)
    return [t for t in ladder if t.rung <= top.rung]


def run(
    scene: Scene,
    runs: Path,
    *,
    ranks: int | None = None,
    progress: bool = True,
    setting: Setting | None = None,
    tier: str | None = None,
    replace: bool = False,
) -> Path:
    """Every stage, in order, up the ladder to `tier` (default `tiers.top()`, all but what
    runs on request), in the run folder of the scene under `runs`; returns summary.md. A
    fidelity setting (`run --accuracy`) climbs the ladder only to its tier, with its
    resolution (so in the folder of the scene at that resolution): the CFD runs only for a
    CFD setting. The cheap tiers' pressures are always extracted, for the comparison; for a
    bending plate the heaps on the paper's forms are grown too, for its table. `replace`:
    a solved case of other inputs is kept aside, not refused."""
    if setting and tier and setting.tier != tier:
        raise OptionError(f"--tier {tier} and a setting of {setting.tier}; allowed: one tier")
    name = setting.tier if setting else tier
    top = tiers.get(name) if name else tiers.top()
    scene = setting.apply(scene) if setting else scene
    folder = RunFolder.of(scene, runs)
    folder.record("run", {"setting": setting.label if setting else None})
    rungs = _rungs(top.name)
    for t in tiers.archived():
        if t in rungs or t.cheap:
            chosen = setting if t is top and setting else t.default(scene)
            if isinstance(t, tiers.RunsCase):
                t.prepare(scene, chosen, folder, ranks=ranks, progress=progress, replace=replace)
            extract(scene, folder, tier=t.name, setting=chosen)
    for t in _heaped(scene, rungs):
        heap(heap_scene(scene, t.name), folder, pressure=t.name, progress=progress and t in rungs)
    return compare(scene, folder, upto=top.name)

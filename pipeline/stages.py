"""The stages of a run, each a function of a scene and its run folder (DESIGN section 1).

    prepare (the CFD: generate, solve) -> extract (each archived tier) -> heap (each tier)
    -> compare

Every stage records its wall time in runs/<scene>/stages.json, which `compare` reports.
Stages are cheap to repeat: an unchanged case is not rewritten and a periodic run is not
rerun, so a repeated `run` runs no OpenFOAM. Which tiers there are comes from the registry
(`pipeline.tiers`); nothing here knows one by name.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np
import xarray as xr

from pipeline import __version__, archive, plots, report, tiers
from pipeline.bed import BedPressure
from pipeline.errors import OptionError
from pipeline.heap.feedback import FED_BACK
from pipeline.heap.run import bed_pressure, heap_field, run_heap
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
    out = archive.write(bed.to_dataset(), folder.pressure(t.archive))
    folder.record(f"extract-{tier}", {"wall_s": time.perf_counter() - start})
    return out


def heap_path(folder: RunFolder, pressure: str, field: str = "sampled", variant: str = "") -> Path:
    """Where `heap` archives the heap of tier `pressure` on bed field `field`; `variant` (of
    `heap_variant`) names a heap past the repose slope or with feedback apart."""
    extension = field == "extension" and tiers.get(pressure).samples_interior
    path = folder.heap(pressure, extension=extension)
    return path.with_name(f"{path.stem}{variant}{path.suffix}")


def heap_variant(scene: Scene) -> str:
    """'' for a heap to the repose slope; '-past-repose' and/or '-feedback' otherwise."""
    h = scene.heap
    return ("-past-repose" if h.regime == "past-repose" else "") + (
        "-feedback" if h.feedback == "on" else ""
    )


def as_grown(scene: Scene, pressure: str) -> Scene:
    """The scene a run grows the heap of tier `pressure` with: `[heap] feedback` only where
    that tier's flow is solved again on the grown bed (`FED_BACK`); on the others ((2.1), the
    paper's forms) without, so that `run --feedback` feeds back what it can."""
    if scene.heap.feedback == "on" and pressure not in FED_BACK:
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
    already grown from the same inputs (the scene, the bed pressure's values, the field, the
    package version: `inputs_sha256`) is kept and returned: a repeated run grows nothing."""
    if out is not None and Path(out).suffix != ".nc":
        raise OptionError(f"--out {out}: the archive must end in .nc")
    bed = bed_pressure(scene, pressure, folder)
    field = heap_field(scene, field)
    variant = heap_variant(scene)
    path = heap_path(folder, pressure, field, variant) if out is None else Path(out)
    key = inputs_digest(scene, bed, field)
    if path.is_file() and path.with_suffix(".png").is_file():
        kept = archive.read(path)
        if kept.attrs.get("inputs_sha256") == key:
            return kept
    ds = run_heap(scene, bed, field=field, progress=progress, folder=folder)
    ds.attrs["inputs_sha256"] = key
    archive.write(ds, path)
    plan = "z" in ds["h"].dims
    plots.save((plots.plan_view if plan else plots.heap_profiles)(ds), path.with_suffix(".png"))
    archive.write_heap_surface(ds, path.with_suffix(".xdmf"))
    if "t_onset" in ds.attrs:  # figure 7a: this heap and its twin with(out) feedback, if grown
        _regimes_figure(folder, path, pressure, field, ds, out is None)
    if out is None:
        folder.record(f"heap-{pressure}", {"wall_s": ds.attrs["wall_time_s"], "path": str(path)})
    return ds


def _regimes_figure(
    folder: RunFolder, path: Path, pressure: str, field: str, ds: xr.Dataset, in_folder: bool
) -> None:
    """regimes-<pressure>.png beside the archive: the centre height through both regimes,
    with the run folder's heaps past the repose slope with and without feedback."""
    heaps = {}
    variants = {"-past-repose": "no feedback", "-past-repose-feedback": "feedback"}
    for variant, label in variants.items() if in_folder else ():
        twin = heap_path(folder, pressure, field, variant)
        if twin.is_file():
            heaps[label] = ds if twin == path else archive.read(twin)
    heaps = heaps or {"past the repose slope": ds}
    plots.save(plots.regimes(heaps), path.with_name(f"regimes-{pressure}.png"))


def inputs_digest(scene: Scene, bed: BedPressure, field: str) -> str:
    """What a heap archive is grown from, as one SHA-256: the scene, the bed pressure's tier,
    coordinates and values, the bed field asked for and the package version."""
    digest = hashlib.sha256()
    for text in (scene.to_json(), bed.tier, field, __version__):
        digest.update(text.encode())
    for values in (bed.x, bed.z, bed.p_s, bed.interior.p_s if bed.interior else None):
        if values is not None:
            digest.update(np.ascontiguousarray(values, dtype=float).tobytes())
    return digest.hexdigest()


def compare(scene: Scene, folder: RunFolder, *, upto: str | None = None) -> Path:
    """compare.png, centre-height.png (flexible.png) and summary.md from the archives the
    other stages wrote: the bed pressures of the cheap tiers and of the ladder up to `upto`
    (default: its top), and the heaps on them."""
    start = time.perf_counter()
    rungs = _rungs(upto)
    pressures: dict[str, BedPressure] = {}
    for t in tiers.archived():
        path = folder.pressure(t.archive)
        if (t.cheap or t in rungs) and path.is_file():
            pressures[t.name] = BedPressure.from_dataset(archive.read(path))

    def grown(pressure: str) -> Path:  # a run past the repose slope compares its own heaps
        return heap_path(folder, pressure, variant=heap_variant(as_grown(scene, pressure)))

    heaps = {t.name: archive.read(path) for t in rungs if (path := grown(t.name)).is_file()}
    if not pressures or not heaps:
        raise OptionError(
            f"compare needs a pressure archive (pressure*.nc) and heap archives in "
            f"{folder.root}; run `heapfoam run {scene.name}`"
        )
    theory = tiers.ladder()[0]
    reference = theory.compute(scene, theory.default(scene), folder)
    plots.save(plots.comparison(reference, pressures, heaps, scene=scene), folder.figure("compare"))
    plots.save(plots.centre_height(heaps), folder.figure("centre-height"))
    flexible = scene.plate.kind == "flexible"
    if flexible and any("w_plate" in bed.extra for bed in pressures.values()):
        driven = heaps[list(heaps)[-1]]  # the highest tier run
        plots.save(plots.flexible_plate(pressures, driven, scene=scene), folder.figure("flexible"))
    folder.record("compare", {"wall_s": time.perf_counter() - start})
    across = across_slices(scene, pressures, folder)
    text = report.summary(scene, reference, pressures, heaps, folder.recorded(), across)
    if flexible:
        forms = {
            t.name: archive.read(path)
            for t in tiers.paper_forms()
            if (path := grown(t.name)).is_file()
        }
        text += "\n" + report.paper_forms_table(scene, {**heaps, **forms}) + "\n"
    with archive.replacing(folder.summary) as tmp:  # a temporary of its own, then a rename
        tmp.write_text(text)
    return folder.summary


def across_slices(
    scene: Scene, pressures: dict[str, BedPressure], folder: RunFolder
) -> dict[str, BedPressure]:
    """Under a rigid plate narrower than long, the 2D twin of each 3D tier present on the
    scene turned across the plate (`Scene.turned`): the slice across, at its default."""
    if scene.plate.kind != "rigid" or scene.plate.span >= 2.0 * scene.plate.half_width:
        return {}
    turned = scene.turned()
    out = {}
    for solid in (tiers.get(t) for t in pressures if tiers.get(t).dims == 3):
        for twin in tiers.ladder():
            if twin.dims == 2 and twin.family and twin.family == solid.family:
                out[twin.name] = twin.compute(turned, twin.default(turned), folder)
    return out


def _rungs(upto: str | None) -> list[tiers.Tier]:
    ladder = tiers.ladder()
    top = tiers.top() if upto is None else tiers.get(upto)
    return [t for t in ladder if t.rung <= top.rung]


def run(
    scene: Scene,
    folder: RunFolder,
    *,
    ranks: int | None = None,
    progress: bool = True,
    setting: Setting | None = None,
    tier: str | None = None,
) -> Path:
    """Every stage, in order, up the ladder to `tier` (default `tiers.top()`, all but what
    runs on request); returns summary.md. A fidelity setting (`run --accuracy`) climbs
    the ladder only to its tier, with its resolution: the CFD runs only for a CFD setting.
    The cheap tiers' pressures are always extracted, for the comparison; for a bending plate
    the heaps on the paper's forms are grown too, for its table."""
    if setting and tier and setting.tier != tier:
        raise OptionError(f"--tier {tier} and a setting of {setting.tier}; allowed: one tier")
    name = setting.tier if setting else tier
    top = tiers.get(name) if name else tiers.top()
    scene = setting.apply(scene) if setting else scene
    folder.record("run", {"setting": setting.label if setting else None})
    rungs = _rungs(top.name)
    for t in tiers.archived():
        if t in rungs or t.cheap:
            chosen = setting if t is top and setting else t.default(scene)
            t.prepare(scene, chosen, folder, ranks=ranks, progress=progress)
            extract(scene, folder, tier=t.name, setting=chosen)
    for t in rungs:
        heap(as_grown(scene, t.name), folder, pressure=t.name, progress=progress)
    if scene.plate.kind == "flexible":
        for t in tiers.paper_forms():
            heap(as_grown(scene, t.name), folder, pressure=t.name, progress=False)
    return compare(scene, folder, upto=top.name)

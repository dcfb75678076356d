"""The points of a sweep stacked into one dataset, runs/sweeps/<name>/sweep.nc.

One dimension per axis, named after its scene key with dots as underscores
(`forcing_frequency`), the axis values as its coordinate (with `zip = true` one dimension
`point`, every axis a coordinate along it), and `tier` for what each tier gives:

    projection_ratio(..., tier)    Pi, the bed pressure's projection on (2.1)'s mode / P0
    onset_t, onset_s, onset_cycles(..., tier)   when the heap reaches the repose slope
                                   (NaN where it never did)
    centre_height(..., tier)       h~ at the plate centre when the heap stopped
    heap_count(..., tier)          heaps beneath the plate, heap_peak_x(..., tier, peak)
    wall_time_s(...), extract_wall_time_s / heap_wall_time_s(..., tier)
    status(...)                    0 ok, 1 failed, 2 not run; reason(...) why it failed

A sweep past the repose slope or with feedback ([set] "heap.regime" = "past-repose",
"heap.feedback" = "on") reads each point's heap-<tier>[-extension]-past-repose[-feedback].nc
(a CFD heap with feedback reads the harmonic extension: `heap.problem.field_choice`), and its
archives' regime attributes are columns too (NaN for a heap that stops at the onset):
h_centre_onset, h_centre_final, final_onset_ratio, t_final, t_final_s, cycles_final,
avalanche_volume, volume_at_rest,
feedback_updates (..., tier); onset_t is the archive's t_onset.

Missing values are NaN, so a failed point leaves a hole; the counts (heap_count,
feedback_updates) are whole numbers on disk, int16 with the fill value -1 there (`COUNTS`;
xarray shows it as NaN). `reason` and `scene_name` are netCDF strings of any length.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from pipeline import archive, plots, stages, tiers
from pipeline.archive import cf
from pipeline.bed import BedPressure
from pipeline.errors import OptionError
from pipeline.heap.problem import field_choice
from pipeline.runfolder import RunFolder
from pipeline.scene import SECTIONS, Scene, load_scene, scene_from_dict
from pipeline.sweep.point import SPEC_FILE, point_folder, point_scene, read_spec, read_status

STATUS = {"ok": 0, "failed": 1, "missing": 2}


def sweep_folder(runs: Path, name: str) -> Path:
    """runs/sweeps/<name>."""
    return Path(runs) / "sweeps" / name


def axis_attrs(key: str) -> dict[str, str]:
    """A swept key's units and meaning, from the scene's field metadata."""
    section, _, name = key.partition(".")
    fields = {f.name: f for f in dataclasses.fields(SECTIONS[section])}
    meta = fields[name].metadata if name in fields else {}
    return {
        **cf(meta.get("unit", "1"), f"{key}: {meta.get('doc', key)}"),
        "scene_key": key,
    }


# Past the repose slope (`heap --past-repose`): the archive's regime attributes, one column each.
REGIME = {
    "h_centre_onset": cf("1", "past the repose slope: centre height at the onset, h/W"),
    "h_centre_final": cf("1", "past the repose slope: final centre height, h/W"),
    "t_final": cf("1", "past the repose slope: time to the final shape, t~ = t/tau"),
    "t_final_s": cf("s", "past the repose slope: time to the final shape, t~ tau"),
    "cycles_final": cf("1", "past the repose slope: plate cycles to the final shape"),
    "final_onset_ratio": cf("1", "past the repose slope: final over onset centre height"),
    "avalanche_volume": cf("1", "past the repose slope: volume moved by avalanches, /W^2 or W^3"),
    "volume_at_rest": cf("1", "past the repose slope: heap volume on bed that holds, /W^2 or W^3"),
    "feedback_updates": cf("1", "feedback: recomputations of the bed pressure on the grown bed"),
}


def tier_values(folder: RunFolder, name: str, scene: Scene) -> dict[str, Any]:
    """What one tier left in the folder of a point of `scene` (NaN where it left nothing): its
    heap past the repose slope or with feedback where the scene asks for one."""
    out: dict[str, Any] = {"projection_ratio": math.nan}
    tier = tiers.get(name)
    heap_file = stages.heap_path(folder, name, field_choice(scene, "sampled"))
    if not heap_file.is_file():
        return out
    ds = archive.read(heap_file)
    if tier.archive is not None:
        bed = BedPressure.from_dataset(archive.read(folder.pressure(tier.archive)))
    else:
        scene = scene_from_dict(json.loads(ds.attrs["scene"]), source=str(heap_file))
        bed = tier.compute(scene, tier.default(scene), folder)
    # the onset: where a run to the repose slope stops, or past it the archive's t_onset (an
    # archived time in both; NaN where never reached)
    first_stop = ds["t"].values[-1] if ds.attrs["stop"] == "repose" else math.nan
    onset = float(ds.attrs.get("t_onset", first_stop))
    at = np.flatnonzero(ds["t"].values == onset)
    peaks = [float(p) for p in str(ds.attrs.get("heap_peaks_x", "")).split()]
    out |= {
        "projection_ratio": bed.projection(),
        "onset_t": onset,
        "onset_s": float(ds["time_s"].values[at[0]]) if at.size else math.nan,
        "onset_cycles": float(ds["cycles"].values[at[0]]) if at.size else math.nan,
        "centre_height": float(ds["h"].values[-1].flat[0]),
        "heap_count": float(ds.attrs["heap_count"]),
        "heap_peak_x": peaks,
        "heap_wall_time_s": float(ds.attrs["wall_time_s"]),
        **{key: float(ds.attrs.get(key, math.nan)) for key in REGIME},
    }
    return out


PER_TIER = {
    "projection_ratio": cf("1", "projection of the bed pressure on (2.1)'s mode over P0, Pi"),
    "onset_t": cf("1", "time the heap reaches the repose slope, t~ = t/tau"),
    "onset_s": cf("s", "time the heap reaches the repose slope, t~ tau"),
    "onset_cycles": cf("1", "plate cycles until the heap reaches the repose slope"),
    "centre_height": cf("1", "bed height at the plate centre when the heap stopped, h/W"),
    "heap_count": cf("1", "heaps beneath the plate, |x~| <= 1"),
    "heap_wall_time_s": cf("s", "wall time of the heap stage"),
    "extract_wall_time_s": cf("s", "wall time of the bed-pressure stage (prepare, extract)"),
    **REGIME,
}
COUNTS = ("heap_count", "feedback_updates")  # whole numbers, stored as integers
COUNT_FILL = np.int16(-1)  # where a point left no value: no count is negative


def sweep_dataset(sweep_dir: Path) -> xr.Dataset:
    spec = read_spec(sweep_dir)
    points = spec.points()
    shape = spec.shape
    dims = ("point",) if spec.zip else tuple(a.dim for a in spec.axes)
    nt = len(spec.tiers)
    per_tier = {k: np.full((*shape, nt), np.nan) for k in PER_TIER}
    peaks: dict[tuple, list[float]] = {}
    wall = np.full(shape, np.nan)
    status = np.full(shape, STATUS["missing"], dtype=np.int8)
    reason = np.full(shape, "", dtype=object)
    scene_name = np.full(shape, "", dtype=object)
    for point in points:
        got = read_status(sweep_dir, point.name)
        if got is None:
            reason[point.index] = "not run"
            continue
        status[point.index] = STATUS[got["status"]]
        reason[point.index] = got["reason"]
        scene_name[point.index] = got.get("scene", "")
        wall[point.index] = got["wall_s"]
        if got["status"] != "ok":
            continue
        folder = point_folder(sweep_dir, point.name)
        scene = point_scene(spec, point)
        for j, name in enumerate(spec.tiers):
            values = tier_values(folder, name, scene)
            values["extract_wall_time_s"] = got["stages"].get(f"extract-{name}", math.nan)
            for key in PER_TIER:
                per_tier[key][(*point.index, j)] = values.get(key, math.nan)
            peaks[(*point.index, j)] = values.get("heap_peak_x", [])
    npeak = max([len(p) for p in peaks.values()] + [1])
    peak_x = np.full((*shape, nt, npeak), np.nan)
    for index, found in peaks.items():
        peak_x[index][: len(found)] = found
    coords: dict[str, Any] = {
        "tier": (
            "tier",
            np.array(spec.tiers, dtype=object),
            {"long_name": "bed-pressure tier", "units": "1"},
        )
    }
    for axis in spec.axes:
        dim = "point" if spec.zip else axis.dim
        coords[axis.dim] = (dim, np.array(axis.values), axis_attrs(axis.key))
    if spec.zip:
        coords["point"] = ("point", np.arange(shape[0]), cf("1", "point of the zipped axes"))
    data = {key: ((*dims, "tier"), per_tier[key], attrs) for key, attrs in PER_TIER.items()}
    data["heap_peak_x"] = (
        (*dims, "tier", "peak"),
        peak_x,
        cf("1", "heap crest positions x~ = x/W from the centre, NaN-padded"),
    )
    data["wall_time_s"] = (dims, wall, cf("s", "wall time of the point's job"))
    data["status"] = (
        dims,
        status,
        {
            **cf("1", "outcome of the point's job"),
            "flag_values": np.array(list(STATUS.values()), dtype=np.int8),
            "flag_meanings": " ".join(STATUS),
        },
    )
    data["reason"] = (dims, reason, cf("1", "why the point failed (empty: it did not)"))
    data["scene_name"] = (dims, scene_name, cf("1", "the point's scene (base-<8 hex>)"))
    ds = xr.Dataset(data, coords=coords)
    for key in COUNTS:  # NaN is written as the fill value
        ds[key].encoding.update(dtype="int16", _FillValue=COUNT_FILL)
    base = load_scene(spec.base)
    ds.attrs = archive.provenance(
        base, wall_time_s=float(np.nansum(wall)), title=f"sweep {spec.name}"
    )
    ds.attrs["sweep"] = spec.to_json()
    ds.attrs["sweep_name"] = spec.name
    ds.attrs["points_ok"] = int(np.sum(status == STATUS["ok"]))
    ds.attrs["points_failed"] = int(np.sum(status == STATUS["failed"]))
    return ds


def collect(sweep_dir: Path) -> Path:
    """Write sweep.nc (atomically) and the phase diagrams beside it; return sweep.nc."""
    from pipeline.sweep import figures  # matplotlib only when writing

    sweep_dir = Path(sweep_dir)
    ds = sweep_dataset(sweep_dir)
    out = archive.write(ds, sweep_dir / "sweep.nc")
    for name, fig in figures.all_figures(ds).items():
        plots.save(fig, sweep_dir / f"{name}.png")
    return out


def collect_named(runs: Path, name: str) -> Path:
    """`heapfoam collect NAME`: runs/sweeps/<name>/sweep.nc from the points done so far."""
    folder = sweep_folder(runs, name)
    if not (folder / SPEC_FILE).is_file():
        raise OptionError(f"collect {name!r}: no sweep in {folder}; run `heapfoam sweep` first")
    return collect(folder)

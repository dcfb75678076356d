"""summary.md: the bed pressure and the heaps of a scene, tier by tier, as markdown tables.

Every table is rendered from archives (bed pressures and heap datasets) and the run folder's
stage record; nothing here computes physics but the closed forms' repose onsets.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from pipeline import plots, theory, tiers
from pipeline.bed import BedPressure
from pipeline.heap.peaks import heap_count, heap_peaks
from pipeline.scene import Scene

# Heaps beneath the flexible plate in the experiments (paper section 4.2, figure 5).
PAPER_HEAP_COUNTS = {30.0: 1, 60.0: 2, 90.0: 3}


def summary(
    scene: Scene,
    reference: BedPressure,
    pressures: dict[str, BedPressure],
    heaps: dict[str, xr.Dataset],
    stages: dict[str, Any],
    across: dict[str, BedPressure] | None = None,
) -> str:
    """The whole summary but a flexible plate's table of the paper's forms."""
    lines = [
        f"# {scene.name}: bed pressure and heaps, tier by tier",
        "",
        scene.description,
        "",
        "| bed pressure | projection on cos(pi x/2W), / P0 | phase lag [rad] | harmonic residual |",
        "|---|---:|---:|---:|",
        f"| {reference.tier} (2.1) | 1 | 0 | 0 |",
    ]
    for tier, bed in pressures.items():
        t = bed.attrs
        lines.append(
            f"| {tier} | {t['projection_ratio']:.4f} | {t.get('phase_lag_rad', 0.0):.4f} | "
            f"{t.get('harmonic_residual', 0.0):.4f} |"
        )
    if len(pressures) > 0:
        lines += ["", decomposition_table(reference, pressures)]
    notes = [n for tier, bed in pressures.items() for n in _described(tier).notes(bed)]
    scales = plots.scales(reference.p0, theory.tau(scene))  # as every figure prints them
    lines += ["", " ".join([f"{scales}.", *notes])]
    lines += ["", *heap_table(heaps)]
    if past := final_shape_table(heaps):
        lines += ["", *past]
    if sliced := slice_table(pressures, heaps, across):
        lines += ["", "The 2D slice against the plate as it is (3D):", "", sliced]
    if chosen := stages.get("run", {}).get("setting"):
        lines += ["", f"Run with the setting `--accuracy` chose: {chosen}."]
    lines += ["", *stage_table(stages), ""]
    return "\n".join(lines)


def decomposition_table(reference: BedPressure, pressures: dict[str, BedPressure]) -> str:
    """From (2.1) to the highest 2D tier one step at a time, each step with what it adds;
    then each 3D tier, its factor over its 2D twin (the same physics): the slice's step."""
    steps = [
        (label, value, None) for label, value in _described(reference.tier).decomposition(reference)
    ]
    notes = []
    in_2d = {t: b for t, b in pressures.items() if tiers.get(t).dims == 2}
    in_3d = {t: b for t, b in pressures.items() if tiers.get(t).dims == 3}
    for tier, bed in [*in_2d.items(), *in_3d.items()]:
        twin = tiers.twin(tier) if tier in in_3d else None  # a 3D step: over its 2D twin
        over = in_2d[twin.name].projection() if twin is not None and twin.name in in_2d else None
        steps += [(label, value, over) for label, value in _described(tier).decomposition(bed)]
        notes += _described(tier).decomposition_notes(bed)
    lines = ["| step | projection / P0 | factor over the step before |", "|---|---:|---:|"]
    previous = None
    for label, value, over in steps:
        base = previous if over is None else over
        factor = "" if base is None else f"{value / base:.4f}"
        if over is not None:
            factor += " (over its 2D twin)"
        lines.append(f"| {label} | {value:.4f} | {factor} |")
        if over is None:
            previous = value
    return "\n".join(lines) + ("\n\n" + " ".join(notes) if notes else "")


def _described(tier: str) -> tiers.Described:
    """The tier's description of its step (`tiers.Described`), or none (no steps, no notes)."""
    return tiers.able(tier, tiers.Described) or tiers.Described()


def heap_table(heaps: dict[str, xr.Dataset]) -> list[str]:
    lines = [
        "| heap driven by | model | scheme | stop | t~ | time [s] | cycles | centre h/W | "
        "heaps beneath the plate (peaks at x/W) |",
        "|---|---|---|---|---:|---:|---:|---:|---|",
    ]
    for tier, ds in heaps.items():
        t = ds.attrs
        lines.append(
            f"| {tier} ({t['bed_field']}) | {t['model']} | {t['scheme']} | {t['stop']} | "
            f"{t['t_stop']:.4f} | {ds['time_s'].values[-1]:.1f} | {ds['cycles'].values[-1]:.0f} | "
            f"{_heap_values(ds)['h']:.4f} | {t['heap_count']} ({t['heap_peaks_x']}) |"
        )
    return lines


def final_shape_table(heaps: dict[str, xr.Dataset]) -> list[str]:
    """The heaps grown past the repose slope: onset and final shape in t~ and seconds, the
    onset's share of the final height beside the paper's (section 5: about 60 %, within
    about two minutes), the volumes and what ended the growth ([] if none went past)."""
    past = {tier: ds.attrs for tier, ds in heaps.items() if ds.attrs.get("regime") == "past-repose"}
    if not past:
        return []
    lines = [
        "Past the repose slope (figure 7a; the experiment: the onset at about "
        f"{100 * plots.PAPER_ONSET_SHARE:.0f} % of the final height, the final shape within "
        f"about {plots.PAPER_FINAL_S:.0f} s):",
        "",
        "| heap driven by | past the onset | onset t~ (s) | centre h/W at onset | final from "
        "t~ (s) | final centre h/W | onset / final | volume at rest off the failed bed | "
        "what ended the growth |",
        "|---|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for tier, a in past.items():
        lines.append(
            f"| {tier} | {a['past_onset']} | {a['t_onset']:.4f} ({a['t_onset_s']:.0f}) | "
            f"{a['h_centre_onset']:.4f} | {a['t_final']:.4f} ({a['t_final_s']:.0f}) | "
            f"{a['h_centre_final']:.4f} | {100 / a['final_onset_ratio']:.0f} % | "
            f"{a['volume_at_rest']:.3g} | {a['growth_limit']} |"
        )
    return lines


def stage_table(stages: dict[str, Any]) -> list[str]:
    lines = ["| stage | wall time [s] |", "|---|---:|"]
    for stage, entry in stages.items():
        if stage == "solve":
            for tool, seconds in entry.get("stage_seconds", {}).items():
                lines.append(f"| solve: {tool} | {seconds:.2f} |")
        elif isinstance(entry.get("wall_s"), float) and math.isfinite(entry["wall_s"]):
            lines.append(f"| {stage} | {entry['wall_s']:.2f} |")
    return lines


def paper_forms_table(scene: Scene, heaps: dict[str, xr.Dataset]) -> str:
    """Heaps beneath a flexible plate: the heap model on every tier's bed pressure (the
    paper's forms (4.1), (4.3) among them), each form beside its closed form (4.2), (4.4),
    and the counts the paper observed."""
    lines = [
        "| heaps driven by | heaps beneath the plate | peaks at x/W | t~ at the stop |",
        "|---|---:|---|---:|",
    ]
    repose = math.tan(math.radians(scene.bed.repose_angle))
    forms = tiers.paper_forms()
    order = [tiers.ladder()[0], *forms, *tiers.ladder()[1:]]
    for tier in order:
        if tier.name in heaps:
            t = heaps[tier.name].attrs
            lines.append(
                f"| {plots.heap_label(tier.name)} | {t['heap_count']} | {t['heap_peaks_x']} | "
                f"{t['t_stop']:.4f} |"
            )
        if tier in forms:
            t_on, x, h = tier.onset(repose)
            peaks = heap_peaks(x, h)
            lines.append(
                f"| {tier.solution}, closed form at its repose onset | "
                f"{heap_count(peaks)} | {' '.join(f'{p:.4f}' for p in peaks)} | {t_on:.4f} |"
            )
    observed = PAPER_HEAP_COUNTS.get(float(scene.forcing.frequency))
    seen = "not observed" if observed is None else str(observed)
    lines.append(f"| paper, observed at {scene.forcing.frequency:g} Hz | {seen} | | |")
    return "\n".join(lines)


def _heap_values(ds: xr.Dataset) -> dict[str, float]:
    """A heap archive's values at its stop, on the centreline for a plan view."""
    h = ds["h"].values[-1]
    centre = float(h.flat[0])  # x = 0 (and z = 0): the first cell of each axis
    return {
        "t": float(ds.attrs["t_stop"]),
        "s": float(ds["time_s"].values[-1]),
        "cycles": float(ds["cycles"].values[-1]),
        "h": centre,
        "count": int(ds.attrs["heap_count"]),
    }


def _profile_error(x: np.ndarray, p: np.ndarray, x3: np.ndarray, p3: np.ndarray, edge: float):
    """max |p - p_3D| / max |p_3D| on the 3D samples under the plate (x3 <= edge)."""
    keep = x3 <= edge
    return float(np.max(np.abs(np.interp(x3[keep], x, p) - p3[keep])) / np.max(np.abs(p3[keep])))


def across_notes(pressures: dict[str, BedPressure], across: dict[str, BedPressure]) -> str:
    """The slice across the plate (`Scene.turned`) and the slice along it, each against the
    3D tier's profile on its own axis: which slice comes closer."""
    notes = []
    for reference in (t for t in pressures if tiers.get(t).dims == 3):
        tank = pressures[reference]
        for tier, turned in across.items():
            along = pressures[tier].centreline()
            e_along = _profile_error(along.x, along.p_s, tank.x, tank.p_s[0], tank.half_width)
            # the turned plate's half-width is the real plate's half-span
            e_across = _profile_error(
                turned.x, turned.p_s, tank.z, tank.p_s[:, 0], turned.half_width
            )
            centre = turned.p_s[0] / tank.p_s[0, 0] - 1.0
            closer = "across" if e_across < e_along else "along"
            notes.append(
                f"{tier} across the plate (the scene turned) against {reference} along z at "
                f"x = 0: centre pressure {centre:+.1%}, profile under the plate off by "
                f"{e_across:.1%}, against {e_along:.1%} for the slice along the plate: the "
                f"slice {closer} the plate comes closer."
            )
    return " ".join(notes)


def slice_table(
    pressures: dict[str, BedPressure],
    heaps: dict[str, xr.Dataset],
    across: dict[str, BedPressure] | None = None,
) -> str:
    """The error of the 2D slice: every 2D tier beside every 3D one (its centreline z = 0),
    the bed pressure and the heap it grows to its stop ("" without a 3D tier); with `across`
    (2D tiers on the scene turned across a long plate), which slice comes closer."""
    in_3d = [t for t in pressures if tiers.get(t).dims == 3]
    if not in_3d:
        return ""
    lines = [
        "| tier | dims | projection / P0 | centre p_s / P0 | stop t~ | stop [s] | cycles | "
        "centre h/W | heaps |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    values: dict[str, dict[str, float]] = {}
    for tier, bed in pressures.items():
        line = bed.centreline()
        v = {"projection": bed.projection(), "centre": float(line.p_s[0] / bed.p0)}
        if tier in heaps:
            v |= _heap_values(heaps[tier])
        values[tier] = v
        heap = (
            f"{v['t']:.4f} | {v['s']:.1f} | {v['cycles']:.0f} | {v['h']:.4f} | {v['count']}"
            if tier in heaps
            else "| | | |"
        )
        lines.append(
            f"| {tier} | {tiers.get(tier).dims} | {v['projection']:.4f} | {v['centre']:.4f} | "
            f"{heap} |"
        )
    notes = []
    for reference in in_3d:
        ref = values[reference]
        for tier, v in values.items():
            if tiers.get(tier).dims == 3:
                continue
            shared = [k for k in ("projection", "centre", "s", "h") if k in v and k in ref]
            names = {"projection": "projection", "centre": "centre pressure", "s": "stop time"}
            names["h"] = "centre height"
            diffs = ", ".join(f"{names[k]} {v[k] / ref[k] - 1.0:+.1%}" for k in shared)
            notes.append(f"{tier} (2D slice) against {reference}: {diffs}.")
    if across:
        for tier, turned in across.items():
            centre = float(turned.p_s[0] / next(iter(pressures.values())).p0)
            lines.append(f"| {tier} across the plate | 2 | | {centre:.4f} | | | | | |")
        notes.append(across_notes(pressures, across))
    return "\n".join(lines) + "\n\n" + " ".join(notes)


def made_from_table(scene: Scene, made_from: dict[str, str]) -> str:
    """What the summary was made from: the scene's digests and every archive's (SHA-256 of
    its bytes), so that any number above traces back to the files it came from."""
    lines = [
        f"Made from the flow values `{scene.flow_sha256[:16]}` and the heap values "
        f"`{scene.heap_sha256[:16]}` of scene {scene.name!r}, and:",
        "",
        "| archive | SHA-256 |",
        "|---|---|",
    ]
    lines += [f"| {name} | `{digest[:16]}` |" for name, digest in sorted(made_from.items())]
    return "\n".join(lines)

"""The stages of a run, each a function of a scene and the runs folder (DESIGN section 1).

    generate -> solve -> extract (foam; potential) -> heap (theory, potential, foam) -> compare

Every stage records its wall time in runs/<scene>/stages.json, which `compare` reports.
Stages are cheap to repeat: `generate` leaves an unchanged case untouched, and `solve` returns
at once for a case that is already periodic, so a repeated `run` runs no OpenFOAM.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from pipeline import archive, plots, theory
from pipeline.errors import OptionError
from pipeline.fidelity import Setting
from pipeline.heap.field import Array
from pipeline.heap.peaks import heap_count, heap_peaks
from pipeline.heap.run import PAPER_FORMS, pressure_archive, run_heap
from pipeline.scene import Scene

HEAP_TIERS = ("theory", "potential", "foam")  # the fidelity ladder, cheapest first


def folder(scene: Scene, runs: Path) -> Path:
    return Path(runs) / scene.name


def case_folder(scene: Scene, runs: Path) -> Path:
    return folder(scene, runs) / "case"


def heap_archive(scene: Scene, runs: Path, pressure: str, field: str = "sampled") -> Path:
    suffix = "-extension" if pressure == "foam" and field == "extension" else ""
    return folder(scene, runs) / f"heap-{pressure}{suffix}.nc"


def _record(scene: Scene, runs: Path, stage: str, entry: dict[str, Any]) -> None:
    path = folder(scene, runs) / "stages.json"
    data = json.loads(path.read_text()) if path.is_file() else {}
    data[stage] = entry
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def recorded(scene: Scene, runs: Path) -> dict[str, Any]:
    path = folder(scene, runs) / "stages.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def generate(scene: Scene, runs: Path, *, level: str | None = None) -> Path:
    from pipeline.foam import case

    start = time.perf_counter()
    path = case.generate(scene, case_folder(scene, runs), level=level)
    cells = case.read_record(path)["cells"]
    _record(scene, runs, "generate", {"wall_s": time.perf_counter() - start, "cells": cells})
    return path


def solve(scene: Scene, runs: Path, *, np: int = 2, progress: bool = True) -> dict[str, Any]:
    from pipeline.foam import runner

    case_dir = case_folder(scene, runs)
    if not (case_dir / "case.json").is_file():
        raise OptionError(f"no case in {case_dir}; run `heapfoam generate {scene.name}` first")
    result = runner.solve(scene, case_dir, np=np, progress=progress)
    entry = {
        "periods": result.periods,
        "converged": result.converged,
        "change": result.change,
        "changes": list(result.changes),
        "cells": result.cells,
        "np": np,
    }
    if result.stage_seconds:  # a finished case returns at once: keep the times of the real run
        entry["stage_seconds"] = result.stage_seconds
    else:
        entry["stage_seconds"] = recorded(scene, runs).get("solve", {}).get("stage_seconds", {})
    _record(scene, runs, "solve", entry)
    return entry


def extract(
    scene: Scene, runs: Path, *, tier: str = "foam", potential_cells: int | None = None
) -> Path:
    """pressure.nc (foam) or pressure-potential.nc (potential, on `potential_cells` across W,
    default the tier's own)."""
    from pipeline import potential, pressure

    start = time.perf_counter()
    out = pressure_archive(scene, tier, runs)
    if tier == "foam":
        solved = recorded(scene, runs).get("solve", {})
        cfd = sum(solved.get("stage_seconds", {}).values()) or None
        pressure.extract_to(scene, case_folder(scene, runs), out, cfd_wall_s=cfd)
    elif tier == "potential":
        grid = {} if potential_cells is None else {"cells_per_half_width": potential_cells}
        archive.write(potential.potential_dataset(scene, **grid), out)
    else:
        raise OptionError(f"unknown extraction tier {tier!r}; allowed: foam, potential")
    _record(scene, runs, f"extract-{tier}", {"wall_s": time.perf_counter() - start})
    return out


def heap(
    scene: Scene,
    runs: Path,
    *,
    pressure: str = "theory",
    field: str = "sampled",
    out: Path | None = None,
    progress: bool = True,
) -> xr.Dataset:
    out = heap_archive(scene, runs, pressure, field) if out is None else Path(out)
    if out.suffix != ".nc":
        raise OptionError(f"--out {out}: the archive must end in .nc")
    ds = run_heap(scene, pressure=pressure, field=field, runs=runs, progress=progress)
    archive.write(ds, out)
    plots.save(plots.heap_profiles(ds), out.with_suffix(".png"))
    archive.write_heap_surface(ds, out.with_suffix(".vtu"))
    _record(scene, runs, f"heap-{pressure}", {"wall_s": ds.attrs["wall_time_s"], "path": str(out)})
    return ds


def compare(scene: Scene, runs: Path, *, tiers: tuple[str, ...] = HEAP_TIERS) -> Path:
    """compare.png, centre-height.png and summary.md from the archives of the other stages
    (those of `tiers` that exist)."""
    start = time.perf_counter()
    root = folder(scene, runs)
    pressures = {
        tier: archive.read(path)
        for tier in ("foam", "potential")
        if (tier == "potential" or tier in tiers)
        and (path := pressure_archive(scene, tier, runs)).is_file()
    }
    heaps = {
        tier: archive.read(path)
        for tier in tiers
        if (path := heap_archive(scene, runs, tier)).is_file()
    }
    if not pressures or not heaps:
        raise OptionError(
            f"compare needs a pressure archive (pressure*.nc) and heap archives in {root}; "
            f"run `heapfoam run {scene.name}`"
        )
    plots.save(plots.comparison(pressures, heaps, scene=scene), root / "compare.png")
    plots.save(plots.centre_height(heaps), root / "centre-height.png")
    if scene.plate.kind == "flexible" and "potential" in pressures:
        driven = heaps[list(heaps)[-1]]  # the highest tier run
        plots.save(plots.flexible_plate(pressures, driven, scene=scene), root / "flexible.png")
    forms = {}
    if scene.plate.kind == "flexible":  # the paper's rigid-plate forms, for the summary
        forms = {form: heap(scene, runs, pressure=form, progress=False) for form in PAPER_FORMS}
    _record(scene, runs, "compare", {"wall_s": time.perf_counter() - start})
    summary = root / "summary.md"
    tmp = summary.with_suffix(".md.tmp")
    text = summary_text(scene, pressures, heaps, recorded(scene, runs))
    if scene.plate.kind == "flexible":
        text += "\n" + paper_forms_table(scene, {**heaps, **forms}) + "\n"
    tmp.write_text(text)
    tmp.replace(summary)
    return summary


def summary_text(
    scene: Scene,
    pressures: dict[str, xr.Dataset],
    heaps: dict[str, xr.Dataset],
    stages: dict[str, Any],
) -> str:
    lines = [
        f"# {scene.name}: bed pressure and heaps, tier by tier",
        "",
        scene.description,
        "",
        "| bed pressure | projection on cos(pi x/2W), / P0 | phase lag [rad] | harmonic residual |",
        "|---|---:|---:|---:|",
        "| theory (2.1) | 1 | 0 | 0 |",
    ]
    for tier, ds in pressures.items():
        t = ds.attrs
        lines.append(
            f"| {tier} | {t['projection_ratio']:.4f} | {t.get('phase_lag_rad', 0.0):.4f} | "
            f"{t.get('harmonic_residual', 0.0):.4f} |"
        )
    if "potential" in pressures:
        lines += ["", decomposition_table(pressures)]
    lines += ["", f"P0 = {next(iter(pressures.values())).attrs['p0_pa']:.2f} Pa."]
    if "foam" in pressures:
        a = pressures["foam"].attrs
        lines[-1] += (
            f" CFD: {a['cells']} cells, periodic change {a['periodic_change']:.2e} (tolerance "
            f"{a['periodic_tolerance']:.0e}: {a['periodic']}), fitted over "
            f"[{a['fit_t0_s']:.4f}, {a['fit_t1_s']:.4f}] s."
        )
    lines += [
        "",
        "| heap driven by | model | scheme | stop | t~ | time [s] | cycles | centre h/W | "
        "heaps beneath the plate (peaks at x/W) |",
        "|---|---|---|---|---:|---:|---:|---:|---|",
    ]
    for tier, ds in heaps.items():
        t = ds.attrs
        lines.append(
            f"| {tier} ({t['bed_field']}) | {t['model']} | {t['scheme']} | {t['stop']} | "
            f"{t['t_stop']:.4f} | {ds['time_s'].values[-1]:.1f} | {ds['cycles'].values[-1]:.0f} | "
            f"{ds['h'].values[-1, 0]:.4f} | {t['heap_count']} ({t['heap_peaks_x']}) |"
        )
    if chosen := stages.get("run", {}).get("setting"):
        lines += ["", f"Run with the setting `--accuracy` chose: {chosen}."]
    lines += ["", "| stage | wall time [s] |", "|---|---:|"]
    for stage, entry in stages.items():
        if stage == "solve":
            for tool, seconds in entry.get("stage_seconds", {}).items():
                lines.append(f"| solve: {tool} | {seconds:.2f} |")
        elif isinstance(entry.get("wall_s"), float) and math.isfinite(entry["wall_s"]):
            lines.append(f"| {stage} | {entry['wall_s']:.2f} |")
    lines.append("")
    return "\n".join(lines)


# Heaps beneath the flexible plate in the experiments (paper section 4.2, figure 5).
PAPER_HEAP_COUNTS = {30.0: 1, 60.0: 2, 90.0: 3}
CLOSED_FORMS = {
    "two-plates": ("(4.2)", theory.two_heap),
    "three-plates": ("(4.4)", theory.three_heap),
}
FORM_LABELS = {
    "theory": "(2.1), one rigid plate: heap model",
    "two-plates": "(4.1), two rigid plates: heap model",
    "three-plates": "(4.3), three rigid plates: heap model",
    "potential": "potential flow, bending beam: heap model",
    "foam": "OpenFOAM, bending beam: heap model",
}


def closed_form_heap(form: str, repose_slope: float, *, points: int = 2001) -> tuple[float, Array]:
    """A closed form (4.2) or (4.4) beneath the plate, 0 <= x~ <= 1, at its repose onset: the
    t~ at which its steepest slope reaches `repose_slope`. Returns (t~, h~ on `points` x~)."""
    from scipy.optimize import brentq

    _, shape = CLOSED_FORMS[form]
    x = np.linspace(0.0, 1.0, points)

    def excess(t: float) -> float:
        return float(np.max(np.abs(np.gradient(shape(x, t), x)))) - repose_slope

    t = brentq(excess, 1e-9, 10.0, xtol=1e-10)
    return t, shape(x, t)


def paper_forms_table(scene: Scene, heaps: dict[str, xr.Dataset]) -> str:
    """Heaps beneath a flexible plate: the heap model on (2.1), on the paper's two- and
    three-plate suctions (4.1), (4.3) and on the bending plate's potential and CFD pressures,
    beside the closed forms (4.2), (4.4) and the counts the paper observed."""
    lines = [
        "| heaps driven by | heaps beneath the plate | peaks at x/W | t~ at the stop |",
        "|---|---:|---|---:|",
    ]
    repose = math.tan(math.radians(scene.bed.repose_angle))
    x = np.linspace(0.0, 1.0, 2001)
    for tier in ("theory", "two-plates", "three-plates", "potential", "foam"):
        if tier in heaps:
            t = heaps[tier].attrs
            lines.append(
                f"| {FORM_LABELS[tier]} | {t['heap_count']} | {t['heap_peaks_x']} | "
                f"{t['t_stop']:.4f} |"
            )
        if tier in CLOSED_FORMS:
            t_on, h = closed_form_heap(tier, repose)
            peaks = heap_peaks(x, h)
            lines.append(
                f"| {CLOSED_FORMS[tier][0]}, closed form at its repose onset | "
                f"{heap_count(peaks)} | {' '.join(f'{p:.4f}' for p in peaks)} | {t_on:.4f} |"
            )
    observed = PAPER_HEAP_COUNTS.get(float(scene.forcing.frequency))
    seen = "not observed" if observed is None else str(observed)
    lines.append(f"| paper, observed at {scene.forcing.frequency:g} Hz | {seen} | | |")
    return "\n".join(lines)


def decomposition_table(pressures: dict[str, xr.Dataset]) -> str:
    """From (2.1) to the CFD one step at a time, each step with what it adds."""
    pot = pressures["potential"].attrs
    steps = [
        ("(2.1): thin gap, periodic plate array, lowest mode", 1.0),
        (
            "potential flow, periodic array (p = 0 at the plate edges): finite H/W",
            pot["projection_ratio_periodic"],
        ),
        (
            "potential flow in the real tank: plate edge free, walls, thickness, lid",
            pot["projection_ratio"],
        ),
    ]
    if "foam" in pressures:
        steps.append(
            (
                "OpenFOAM: viscosity, nonlinearity, Darcy bed",
                pressures["foam"].attrs["projection_ratio"],
            )
        )
    lines = ["| step | projection / P0 | factor over the step before |", "|---|---:|---:|"]
    previous = None
    for label, value in steps:
        factor = "" if previous is None else f"{value / previous:.4f}"
        lines.append(f"| {label} | {value:.4f} | {factor} |")
        previous = value
    lines.append(
        f"\nPeriodic array, exactly: s / sinh(s) with s = pi H / 2W: "
        f"{pot['projection_ratio_periodic_exact']:.4f}."
    )
    return "\n".join(lines)


def run(
    scene: Scene,
    runs: Path,
    *,
    np: int = 2,
    progress: bool = True,
    setting: Setting | None = None,
) -> Path:
    """Every stage, in order; returns summary.md. A fidelity setting (`run --accuracy`) climbs
    the ladder only to its tier, with its resolution: the CFD runs only for a foam setting.
    The potential pressure (under a second) is always extracted, for the comparison."""
    tier = setting.tier if setting else "foam"
    scene = setting.apply(scene) if setting else scene
    _record(scene, runs, "run", {"setting": setting.label if setting else None})
    cells = setting.cells_per_half_width if tier == "potential" else None
    if tier == "foam":
        generate(scene, runs)
        solve(scene, runs, np=np, progress=progress)
        extract(scene, runs, tier="foam")
    extract(scene, runs, tier="potential", potential_cells=cells)
    tiers = HEAP_TIERS[: HEAP_TIERS.index(tier) + 1]
    for t in tiers:
        heap(scene, runs, pressure=t, progress=progress)
    return compare(scene, runs, tiers=tiers)

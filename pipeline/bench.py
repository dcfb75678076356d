"""Benchmarks (`make bench`): speed against error, measured side by side on this machine.

Heap schemes: for every registered scheme and several cell counts, the median wall time of
repeated runs of `paper-linear` under (2.1) to t~ = 0.2 and the largest error against (2.12).
Models: `paper-linear`, `paper` and `exner` each to its own repose onset, and their difference
at the onset of `paper`. Bed-pressure tiers: every setting of the fidelity ladder on every rigid
built-in scene (pipeline.fidelity), with its Pareto front.
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from pipeline import archive, fidelity, plots, theory
from pipeline.archive import cf
from pipeline.heap.field import ModalField
from pipeline.heap.model import MODELS, make_model
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.solve import evolve
from pipeline.scene import load_scene

T_BENCH = 0.2
CELLS = (25, 50, 100, 200, 400, 800)
QUICK_CELLS = (25, 50, 100)


def heap_schemes(*, quick: bool = False) -> xr.Dataset:
    """Median wall time and max error against (2.12) at t~ = 0.2, per scheme and cell count."""
    cells = QUICK_CELLS if quick else CELLS
    repeats = 3 if quick else 7
    model = make_model("paper-linear", ModalField.theory())
    names = list(SCHEMES)
    wall = np.full((len(names), len(cells)), np.nan)
    error = np.full_like(wall, np.nan)
    for i, name in enumerate(names):
        for j, n in enumerate(cells):
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                ev = evolve(
                    model,
                    SCHEMES[name],
                    length=2.0,
                    cells=n,
                    repose_slope=math.inf,
                    t_end=T_BENCH,
                    output_interval=T_BENCH,
                )
                times.append(time.perf_counter() - start)
            wall[i, j] = statistics.median(times)
            error[i, j] = np.max(np.abs(ev.h[-1] - theory.heap_linear(ev.x, T_BENCH)))
    ds = xr.Dataset(
        {
            "wall_s": (
                ("scheme", "cells"),
                wall,
                cf("s", f"median wall time of {repeats} runs to t~ = {T_BENCH}"),
            ),
            "max_error": (
                ("scheme", "cells"),
                error,
                cf("1", "max |h - eq. (2.12)| at the end"),
            ),
        },
        coords={
            "scheme": ("scheme", names, cf("1", "heap scheme")),
            "cells": ("cells", np.array(cells), cf("1", "cells on [0, 2W]")),
        },
    )
    ds.attrs = archive.provenance(
        load_scene("square-15hz"),
        wall_time_s=float(np.nansum(wall)),
        title="heap schemes: speed against error",
    )
    ds.attrs.update(model="paper-linear", pressure="theory", t_end=T_BENCH, repeats=repeats)
    return ds


def models_at_repose(*, cells: int = 400) -> list[dict[str, float | str]]:
    """Each model to its own repose onset (characteristics), and each at the onset of `paper`."""
    field = ModalField.theory()
    slope = math.tan(math.radians(17.0))
    rows = []
    onset = {}
    for name in MODELS:
        ev = evolve(
            make_model(name, field),
            SCHEMES["characteristics"],
            length=2.0,
            cells=cells,
            repose_slope=slope,
        )
        onset[name] = float(ev.t[-1])
        rows.append(
            {
                "model": name,
                "onset_t": onset[name],
                "centre_h": float(ev.h[-1, 0]),
                "edge_h": float(ev.h[-1, -1]),
                "volume": float(ev.h[-1].sum() * 2 / cells),
            }
        )
    t_ref = onset["paper"]
    profiles = {}
    for name in MODELS:
        ev = evolve(
            make_model(name, field),
            SCHEMES["characteristics"],
            length=2.0,
            cells=cells,
            repose_slope=math.inf,
            t_end=t_ref,
            output_interval=t_ref,
        )
        profiles[name] = ev.h[-1]
    for row in rows:
        diff = profiles[row["model"]] - profiles["paper"]
        row["max_diff_from_paper_at_paper_onset"] = float(np.max(np.abs(diff)))
        row["centre_h_at_paper_onset"] = float(profiles[row["model"]][0])
    return rows


def scheme_table(ds: xr.Dataset) -> str:
    lines = ["| scheme | cells | median wall [ms] | max error vs (2.12) |", "|---|---:|---:|---:|"]
    for s in ds["scheme"].values:
        for n in ds["cells"].values:
            w = ds["wall_s"].sel(scheme=s, cells=n).item()
            e = ds["max_error"].sel(scheme=s, cells=n).item()
            lines.append(f"| {s} | {n} | {1e3 * w:.2f} | {e:.2e} |")
    return "\n".join(lines)


def model_table(rows: list[dict]) -> str:
    lines = [
        "| model | own repose onset t~ | centre h/W there | edge h/W there | centre h/W at "
        "paper's onset | max abs diff from paper at paper's onset |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['onset_t']:.5f} | {r['centre_h']:.5f} | {r['edge_h']:.5f} | "
            f"{r['centre_h_at_paper_onset']:.5f} | {r['max_diff_from_paper_at_paper_onset']:.5f} |"
        )
    return "\n".join(lines)


def scheme_figure(ds: xr.Dataset) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for s in ds["scheme"].values:
        w = ds["wall_s"].sel(scheme=s).values
        e = np.maximum(ds["max_error"].sel(scheme=s).values, 1e-17)
        ax.loglog(w * 1e3, e, "o-", label=str(s))
        for n, wi, ei in zip(ds["cells"].values, w, e, strict=True):
            ax.annotate(
                str(n), (wi * 1e3, ei), fontsize=6, xytext=(3, 3), textcoords="offset points"
            )
    ax.axhline(1e-6, color="0.5", ls=":", lw=0.8)
    ax.axvline(50, color="0.5", ls=":", lw=0.8)
    ax.set(
        xlabel="median wall time [ms]",
        ylabel="max error against (2.12)",
        title=f"heap schemes, paper-linear to t~ = {T_BENCH} (labels: cells)",
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return fig


def pareto_table(ds: xr.Dataset, scene: str) -> str:
    """One scene's settings by wall time; the Pareto front marked (the reference, whose
    error is 0 by construction, is not on it)."""
    rows = _measured(ds, scene)
    front = set(rows[fidelity.front(ds["wall_s"].values[rows], ds["error"].values[rows])])
    lines = [
        "| setting | cells | periods | wall [s] | projection / P0 | error | front |",
        "|---|---:|---:|---:|---:|---:|:-:|",
    ]
    every = np.nonzero(ds["scene"].values == scene)[0]
    for i in every[np.argsort(ds["wall_s"].values[every], kind="stable")]:
        v = ds.isel(run=i)
        label = fidelity.setting_of(ds, i).label
        periods = int(v["periods"])
        shown = f"{periods}{'' if int(v['converged']) else ' (not periodic)'}" if periods else ""
        error = "reference" if i not in rows else f"{float(v['error']):.2%}"
        lines.append(
            f"| {label} | {int(v['cells'])} | {shown} | {float(v['wall_s']):.4g} | "
            f"{float(v['projection']):.4f} | {error} | {'x' if i in front else ''} |"
        )
    return "\n".join(lines)


def _measured(ds: xr.Dataset, scene: str) -> np.ndarray:
    """The scene's rows but the reference's."""
    ref = ds.attrs["reference"]
    return np.array(
        [
            i
            for i in np.nonzero(ds["scene"].values == scene)[0]
            if fidelity.setting_of(ds, i).label != ref
        ],
        int,
    )


def tier_agreement(ds: xr.Dataset, scene: str) -> str:
    """The potential tier (64 cells) against the default CFD (coarse, backward, 60 steps)."""
    rows = {fidelity.setting_of(ds, i).label: i for i in np.nonzero(ds["scene"].values == scene)[0]}
    pot, cfd = rows.get("potential 64"), rows.get("foam coarse backward 60")
    if pot is None or cfd is None:
        return ""
    pr, fr = (float(ds["projection"].values[i]) for i in (pot, cfd))
    ratio = float(ds["wall_s"].values[cfd] / ds["wall_s"].values[pot])
    return (
        f"potential 64 against foam coarse backward 60: projection {pr:.4f} against {fr:.4f} "
        f"({pr / fr - 1.0:+.2%}), {ratio:.0f} times less wall time."
    )


def pareto_figure(ds: xr.Dataset) -> plt.Figure:
    scenes = list(dict.fromkeys(ds["scene"].values.tolist()))
    fig, axes = plt.subplots(
        1, len(scenes), figsize=(4.2 * len(scenes), 4.2), squeeze=False, constrained_layout=True
    )
    markers = {"theory": "s", "potential": "^", "foam": "o"}
    for ax, scene in zip(axes[0], scenes, strict=True):
        rows = _measured(ds, scene)
        wall, error = ds["wall_s"].values[rows], np.maximum(ds["error"].values[rows], 1e-4)
        for tier, marker in markers.items():
            pick = ds["tier"].values[rows] == tier
            ax.loglog(wall[pick], error[pick], marker, ls="none", label=tier, alpha=0.8)
        edge = fidelity.front(wall, error)
        ax.loglog(wall[edge], error[edge], "k-", lw=0.8, label="Pareto front")
        for i, w, e in zip(rows, wall, error, strict=True):
            label = fidelity.setting_of(ds, i).label.replace("foam ", "")
            ax.annotate(label, (w, e), fontsize=5, xytext=(2, 2), textcoords="offset points")
        ax.set(xlabel="wall time [s]", ylabel="bed-pressure error", title=scene)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"bed pressure: speed against error (reference: {ds.attrs['reference']})")
    return fig


def run(out: Path, *, quick: bool = False, ranks: int = 2) -> Path:
    """Write runs/bench/: heap-schemes.{nc,png}, pressure-pareto.{nc,png} and bench.md."""
    out.mkdir(parents=True, exist_ok=True)
    ds = heap_schemes(quick=quick)
    archive.write(ds, out / "heap-schemes.nc")
    plots.save(scheme_figure(ds), out / "heap-schemes.png")
    rows = models_at_repose(cells=100 if quick else 400)
    pareto = fidelity.sweep(out / "pareto-runs", quick=quick, ranks=ranks)
    archive.write(pareto, out / fidelity.FILE)
    plots.save(pareto_figure(pareto), out / "pressure-pareto.png")
    text = [
        "# heapfoam benchmarks",
        "",
        f"Measured by `heapfoam bench{' --quick' if quick else ''} --np {ranks}` on this machine "
        f"(heapfoam {ds.attrs['heapfoam_version']}).",
        "",
        f"## Heap schemes: `paper-linear` under (2.1) to t~ = {T_BENCH}, "
        f"median of {ds.attrs['repeats']} runs",
        "",
        scheme_table(ds),
        "",
        "## Heap models under (2.1), method of characteristics, repose angle 17 degrees",
        "",
        model_table(rows),
        f"\n(2.12)'s closed-form onset: t~ = {theory.repose_onset(17.0):.5f}.",
        "",
        "## Bed pressure: every tier and setting (pressure-pareto.png)",
        "",
        f"Error: {pareto['error'].attrs['long_name']}. Wall time: median of "
        f"{int(pareto['repeats'].max())} repeats for theory and potential; one run each for foam "
        f"(mesh tools and solver, {ranks} rank(s)).",
    ]
    for scene in dict.fromkeys(pareto["scene"].values.tolist()):
        text += [
            "",
            f"### {scene}",
            "",
            pareto_table(pareto, scene),
            "",
            tier_agreement(pareto, scene),
        ]
    text.append("")
    path = out / "bench.md"
    path.write_text("\n".join(text))
    return path

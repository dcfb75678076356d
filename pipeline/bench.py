"""Benchmarks (`make bench`): speed against error, measured side by side on this machine.

Heap schemes: for every registered scheme and several cell counts, the median wall time of
repeated runs of `paper-linear` under (2.1) to t~ = 0.2 and the largest error against (2.12).
Models: `paper-linear`, `paper` and `exner` each to its own repose onset, and their difference
at the onset of `paper`.
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from pipeline import archive, plots, theory
from pipeline.archive import cf
from pipeline.heap.field import ModalField
from pipeline.heap.model import MODELS, make_model
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.solve import evolve
from pipeline.scene import MESH_LEVELS, load_scene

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


def cfd_levels(out: Path, *, quick: bool = False, ranks: int = 2) -> xr.Dataset:
    """The CFD on square-15hz at every mesh level and two time schemes: wall time of the
    solver stages (one run each; the CFD is too slow for repeats) and the projection ratio,
    with its error against the finest level with `backward`."""
    from pipeline import pressure
    from pipeline.foam import case, runner

    scene = load_scene("square-15hz")
    levels = ["coarse", "medium"] if quick else list(MESH_LEVELS)
    schemes = ["backward"] if quick else ["backward", "Euler"]
    wall = np.full((len(levels), len(schemes)), np.nan)
    ratio = np.full_like(wall, np.nan)
    cells = np.zeros(len(levels), int)
    periods = np.zeros_like(wall)
    for i, level in enumerate(levels):
        for j, scheme in enumerate(schemes):
            case_dir = out / f"cfd-{level}-{scheme}" / "case"
            case.generate(scene, case_dir, level=level, time_scheme=scheme, n_subdomains=ranks)
            case.clean_outputs(case_dir)  # time a whole run, not a resumed one
            result = runner.solve(scene, case_dir, np=ranks, progress=False)
            wall[i, j] = sum(result.stage_seconds.values())
            periods[i, j] = result.periods
            cells[i] = result.cells
            ratio[i, j] = pressure.extract(scene, case_dir).attrs["projection_ratio"]
    reference = ratio[-1, 0]
    ds = xr.Dataset(
        {
            "wall_s": (
                ("level", "time_scheme"),
                wall,
                cf("s", f"wall time of mesh tools and solver, np = {ranks}"),
            ),
            "projection_ratio": (
                ("level", "time_scheme"),
                ratio,
                cf("1", "projection of p_s on cos(pi x/2W) / P0"),
            ),
            "error": (
                ("level", "time_scheme"),
                np.abs(ratio / reference - 1.0),
                cf("1", f"relative difference from {levels[-1]}/backward"),
            ),
            "periods": (
                ("level", "time_scheme"),
                periods,
                cf("1", "periods run until periodic"),
            ),
            "cells": ("level", cells, cf("1", "mesh cells")),
        },
        coords={
            "level": ("level", levels, cf("1", "mesh level")),
            "time_scheme": (
                "time_scheme",
                schemes,
                cf("1", "OpenFOAM ddtScheme"),
            ),
        },
    )
    ds.attrs = archive.provenance(
        scene, wall_time_s=float(np.nansum(wall)), title="CFD mesh levels: speed against error"
    )
    return ds


def cfd_table(ds: xr.Dataset) -> str:
    lines = [
        "| level | cells | time scheme | periods | wall [s] | projection / P0 | "
        "difference from finest |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    for level in ds["level"].values:
        for scheme in ds["time_scheme"].values:
            v = ds.sel(level=level, time_scheme=scheme)
            lines.append(
                f"| {level} | {int(v['cells'])} | {scheme} | {int(v['periods'])} | "
                f"{float(v['wall_s']):.1f} | {float(v['projection_ratio']):.4f} | "
                f"{float(v['error']):.2%} |"
            )
    return "\n".join(lines)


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


def run(out: Path, *, quick: bool = False) -> Path:
    """Write runs/bench/heap-schemes.{nc,png} and bench.md; return the markdown path."""
    out.mkdir(parents=True, exist_ok=True)
    ds = heap_schemes(quick=quick)
    archive.write(ds, out / "heap-schemes.nc")
    plots.save(scheme_figure(ds), out / "heap-schemes.png")
    rows = models_at_repose(cells=100 if quick else 400)
    cfd = cfd_levels(out, quick=quick)
    archive.write(cfd, out / "cfd-levels.nc")
    text = [
        "# heapfoam benchmarks",
        "",
        f"Measured by `heapfoam bench{' --quick' if quick else ''}` on this machine "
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
        "## CFD on square-15hz: mesh levels and time schemes (one run each, 2 ranks)",
        "",
        cfd_table(cfd),
        "",
    ]
    path = out / "bench.md"
    path.write_text("\n".join(text))
    return path

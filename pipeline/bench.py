"""Benchmarks (`make bench`): speed against error, measured side by side on this machine.

Heap schemes: for every registered scheme and several cell counts, the median wall time of
repeated runs of `paper-linear` under (2.1) to t~ = 0.2 and the largest error against (2.12).
Models: `paper-linear`, `paper` and `exner` each to its own repose onset, and their difference
at the onset of `paper`. Bed-pressure tiers: every setting of the fidelity ladder on every rigid
built-in scene (pipeline.fidelity), with its Pareto front. The command line's start-up:
`heapfoam --help` and `heapfoam show`, each in a fresh process.
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from tqdm import tqdm

from pipeline import archive, fidelity, plots, theory, tiers
from pipeline.archive import cf
from pipeline.bed import ModalField, projection_ratio
from pipeline.heap.grid import Grid
from pipeline.heap.model import MODELS, make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.solve import evolve
from pipeline.runfolder import RunFolder
from pipeline.scene import builtin_names, load_scene
from pipeline.tiers import potential, potential3d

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
            wall[i, j], ev = tiers.median_time(partial(_to_t, model, name, n, T_BENCH), repeats)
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
    ds.attrs.update(
        model="paper-linear", pressure=tiers.ladder()[0].name, t_end=T_BENCH, repeats=repeats
    )
    return ds


def _to_t(model: Any, scheme: str, cells: int, t_end: float) -> Any:
    """`model` on [0, 2W] with `cells` cells to t~ = `t_end`, no repose: its last output."""
    return evolve(
        HeapProblem(
            model,
            SCHEMES.get(scheme),
            Grid.cells(2.0, cells),
            repose_slope=math.inf,
            t_end=t_end,
            output_interval=t_end,
        )
    )


def models_at_repose(*, cells: int = 400) -> list[dict[str, float | str]]:
    """Each model to its own repose onset (characteristics), and each at the onset of `paper`."""
    field = ModalField.theory()
    slope = math.tan(math.radians(17.0))
    rows = []
    onset = {}
    for name in MODELS:
        ev = evolve(
            HeapProblem(
                make_model(name, field),
                SCHEMES.get("characteristics"),
                Grid.cells(2.0, cells),
                repose_slope=slope,
            )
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
    profiles = {
        name: _to_t(make_model(name, field), "characteristics", cells, t_ref).h[-1]
        for name in MODELS
    }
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
    return _table(
        "| model | own repose onset t~ | centre h/W there | edge h/W there | centre h/W at "
        "paper's onset | max abs diff from paper at paper's onset |",
        "|---|---:|---:|---:|---:|---:|",
        (
            f"| {r['model']} | {r['onset_t']:.5f} | {r['centre_h']:.5f} | {r['edge_h']:.5f} | "
            f"{r['centre_h_at_paper_onset']:.5f} | {r['max_diff_from_paper_at_paper_onset']:.5f} |"
            for r in rows
        ),
    )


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


GAPS = (0.05, 0.1, 0.2, 0.28, 0.4, 0.56, 0.8, 1.1, 1.5)  # H/W
QUICK_GAPS = (0.1, 0.28, 0.56)


def gap_study(*, quick: bool = False) -> xr.Dataset:
    """From (2.1) to the tank, over H/W: the square plate with its gap varied (A = H/20, the
    water above the plate kept), the projection of the potential bed pressure on (2.1)'s mode
    in the periodic setting of (2.1) (numerical and exact, s/sinh s) and in the real tank.
    Grids hold at least 16 (periodic) and 8 (tank) cells across the gap."""
    base = load_scene("square-15hz")
    above = base.tank.water_depth - base.gap.height
    W = base.plate.half_width
    gaps = np.array(QUICK_GAPS if quick else GAPS)
    out = {"periodic": [], "tank": []}
    start = time.perf_counter()
    for r in gaps:
        H = r * W
        scene = (
            base.replace("mesh", level="fine")
            .replace("forcing", amplitude=H / 20)
            .replace("tank", water_depth=H + above)
            .replace("gap", height=H)
        )
        P0 = theory.pressure_amplitude(scene)
        for setting, per_gap in (("periodic", 16), ("tank", 8)):
            n = max(64, math.ceil(per_gap / r))
            sol = potential.solve(scene, cells_per_half_width=n, setting=setting)
            p = np.interp(fidelity.XW, sol.x / W, sol.p_s) / P0
            out[setting].append(projection_ratio(fidelity.XW, p, 1.0, 1.0))
    s = 0.5 * np.pi * gaps
    ds = xr.Dataset(
        {
            "periodic": ("gap_to_width", out["periodic"], cf("1", "periodic array, numerical")),
            "periodic_exact": ("gap_to_width", s / np.sinh(s), cf("1", "periodic: s / sinh s")),
            "tank": ("gap_to_width", out["tank"], cf("1", "the real tank")),
        },
        coords={"gap_to_width": ("gap_to_width", gaps, cf("1", "H / W"))},
    )
    for name in ("periodic", "periodic_exact", "tank"):
        ds[name].attrs["long_name"] += ": projection on cos(pi x/2W) / P0"
    wall = time.perf_counter() - start
    ds.attrs = archive.provenance(base, wall_time_s=wall, title="bed pressure over H/W")
    return ds


def _table(head: str, rule: str, rows: Any) -> str:
    """A Markdown table: its head, its alignment rule, then `rows`."""
    return "\n".join([head, rule, *rows])


def gap_table(ds: xr.Dataset) -> str:
    return _table(
        "| H/W | (2.1) | periodic, numerical | periodic, s/sinh s | tank |",
        "|---:|---:|---:|---:|---:|",
        (
            f"| {r:g} | 1 | {float(v['periodic']):.4f} | {float(v['periodic_exact']):.4f} | "
            f"{float(v['tank']):.4f} |"
            for r, v in ((r, ds.sel(gap_to_width=r)) for r in ds["gap_to_width"].values)
        ),
    )


def gap_figure(ds: xr.Dataset) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(6, 4.2), constrained_layout=True)
    r = ds["gap_to_width"].values
    ax.axhline(1.0, color="k", lw=0.8, label="(2.1)")
    ax.plot(r, ds["periodic_exact"], "-", color="C0", label="periodic array, s / sinh s")
    ax.plot(r, ds["periodic"], "o", color="C0", label="periodic array, numerical")
    ax.plot(r, ds["tank"], "s-", color="C1", label="real tank (potential)")
    ax.axvline(0.56, color="0.6", ls=":", lw=0.8)
    ax.set(
        xlabel="H / W",
        ylabel="projection on cos(pi x/2W) / P0",
        title="square plate, gap varied: (2.1) is the thin-gap limit of the periodic array",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def convergence_table(ds: xr.Dataset) -> str:
    """Each grid's projection, cells, wall time and error against the extrapolated value."""
    a = ds.attrs
    lines = [
        "| cells across W | cells | wall [s] | projection / P0 | error |",
        "|---:|---:|---:|---:|---:|",
    ]
    for n in ds["cells_per_half_width"].values:
        v = ds.sel(cells_per_half_width=n)
        lines.append(
            f"| {int(n)} | {int(v['cells'])} | {float(v['wall_s']):.3g} | "
            f"{float(v['projection_ratio']):.5f} | {float(v['error']):+.2%} |"
        )
    lines.append(
        f"\nObserved order {a['observed_order']:.3f} (the plate edge's wedge limits it to "
        f"{a['edge_limited_order']:.3f}; the scheme's {a['design_order']}), extrapolated "
        f"projection {a['extrapolated_projection_ratio']:.5f}; the default grid is "
        f"{potential3d.DEFAULT_CELLS} cells across W."
    )
    return "\n".join(lines)


def slice_study() -> xr.Dataset:
    """Every built-in scene: the 2D potential tier against the 3D one's centreline at their
    defaults (the fidelity ladder's slice error), and the two projections."""
    names = builtin_names()
    flat, solid, error = [], [], []
    for name in names:
        scene = load_scene(name)
        (cut,) = fidelity.slice_errors(scene)
        flat.append(cut.projections[0])
        solid.append(cut.projections[1])
        error.append(cut.error)
    ds = xr.Dataset(
        {
            "projection_2d": ("scene", flat, cf("1", "2D slice: projection / P0")),
            "projection_3d": ("scene", solid, cf("1", "3D centreline: projection / P0")),
            "slice_error": (
                "scene",
                error,
                cf("1", "max |p_2D - p_3D| / max |p_3D| under the plate, on the centreline"),
            ),
        },
        coords={"scene": ("scene", names, cf("1", "built-in scene"))},
    )
    ds.attrs = archive.provenance(
        load_scene(names[0]), wall_time_s=0.0, title="the error of the 2D slice"
    )
    return ds


def slice_table(ds: xr.Dataset) -> str:
    def row(name: str) -> str:
        v = ds.sel(scene=name)
        p2, p3 = float(v["projection_2d"]), float(v["projection_3d"])
        return f"| {name} | {p2:.4f} | {p3:.4f} | {p3 / p2:.3f} | {float(v['slice_error']):.1%} |"

    return _table(
        "| scene | 2D slice projection | 3D centreline projection | 3D / 2D | slice error |",
        "|---|---:|---:|---:|---:|",
        map(row, ds["scene"].values),
    )


def _by_run(
    rows: list[dict[str, Any]], columns: dict[str, tuple[str, str]], labels: tuple[str, ...]
) -> xr.Dataset:
    """One variable a column (its units, its long name) over the runs `rows`, the columns
    `labels` as coordinates."""
    values = {k: [row[k] for row in rows] for k in columns}
    meta = {k: ("run", values[k], cf(*columns[k])) for k in columns}
    return xr.Dataset({k: v for k, v in meta.items() if k not in labels}).assign_coords(
        {k: meta[k] for k in labels}
    )


def inviscid_3d() -> tiers.Rung:
    """The cheap 3D tier: the CFD's geometry without viscosity and the bed."""
    return next(t for t in tiers.ladder() if t.dims == 3 and t.cheap)


def cfd_3d_study(out: Path, *, ranks: int) -> xr.Dataset:
    """The 3D CFD (`foam3d`): square-15hz at each of its levels, every rigid built-in scene at
    the coarse one; beside each, potential3d's projection (the same geometry without
    viscosity and the bed) and the 2D CFD at its default, for the slice error measured with
    viscosity and the bed. Cases are kept under `out` (a repeated bench reruns nothing)."""
    foam3d, foam2d, pot3d = tiers.cfd(3), tiers.cfd(2), inviscid_3d()
    runs = [("square-15hz", level) for level in foam3d.grid]
    runs += [(n, "coarse") for n in fidelity.rigid_scenes() if n != "square-15hz"]
    columns: list[dict[str, Any]] = []
    profiles = []
    twins: dict[str, tuple[Any, Any]] = {}  # the 2D CFD and potential3d of each scene
    bar = tqdm(total=len(runs), desc="3D CFD", unit="case", disable=None)
    for name, level in runs:
        scene = load_scene(name)
        W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
        bar.set_postfix_str(f"{name} {level}")
        s3 = foam3d.setting(level, "backward", scene.mesh.steps_per_period)
        m3 = foam3d.measure(scene, s3, out, x=None, ranks=ranks, repeats=1)
        if name not in twins:  # once a scene, whatever the 3D level
            m2 = foam2d.measure(scene, foam2d.default(scene), out, x=None, ranks=ranks, repeats=1)
            folder = RunFolder.of(scene)  # the potential flow keeps no case: nothing is written
            twins[name] = (m2, pot3d.compute(scene, pot3d.default(scene), folder).centreline())
        m2, p3 = twins[name]
        values = {
            "scene": name,
            "level": level,
            "cells": m3.cells,
            "periods": m3.periods,
            "converged": int(m3.converged),
            "wall_s": m3.wall_s,
            "projection": projection_ratio(m3.x, m3.p_s, W, P0),
            "projection_potential3d": p3.projection(),
            "projection_foam": projection_ratio(m2.x, m2.p_s, W, P0),
            "slice_error": fidelity.slice_error(m2.x, m2.p_s, m3.x, m3.p_s, W),
        }
        columns.append(values)
        profiles.append(np.interp(fidelity.XW, np.asarray(m3.x) / W, m3.p_s) / P0)
        bar.update()
    bar.close()
    ds = _by_run(columns, COLUMNS_3D, ("scene",))
    ds["p_s"] = (("run", "x_over_w"), np.array(profiles), cf("1", "centreline p_s / P0"))
    ds = ds.assign_coords(x_over_w=("x_over_w", fidelity.XW, cf("1", "x / W")))
    ds.attrs = archive.provenance(
        load_scene(runs[0][0]),
        wall_time_s=float(sum(c["wall_s"] for c in columns)),
        title="the 3D CFD",
    )
    ds.attrs["ranks"] = ranks
    return ds


# The CFD's start and solver settings measured side by side (`cfd_speed_study`): name, the
# scene's [mesh] start, the solver controls replaced (pipeline.foam.case.SOLVER_CONTROLS).
SPEED_VARIANTS = (
    ("today", "rest", {}),
    ("potential-flow start", "potential-flow", {}),
    ("1 outer corrector", "rest", {"nOuterCorrectors": 1}),
    ("no non-orthogonal corrector", "rest", {"nNonOrthCorr": 0}),
    (
        "looser tolerances (1e-6)",
        "rest",
        {"pTolerance": 1e-6, "pcorrTolerance": 1e-6, "UTolerance": 1e-7},
    ),
)


# What the speed study runs: (scene, dims, the variants): every variant on the 2D default,
# the ones that differ there on the 3D coarse case and on the other plate kinds.
SPEED_CASES = (
    ("square-15hz", 2, tuple(v[0] for v in SPEED_VARIANTS)),
    ("square-15hz", 3, ("today", "potential-flow start")),
    ("rigid-long-30hz", 2, ("today", "1 outer corrector")),
    ("flexible-60hz", 2, ("today", "1 outer corrector")),
)


def cfd_speed_study(out: Path, *, ranks: int, repeats: int = 2) -> xr.Dataset:
    """The coarse CFD of `SPEED_CASES` (2D and 3D), each start and solver variant run from
    scratch `repeats` times, alternating: periods to periodic, the solver's wall time per
    period and per cell and step (medians), and the projection against the case's first
    variant ("today")."""
    from pipeline.foam import bedfit, case, runner
    from pipeline.tiers.foam import start_field

    settings = {v[0]: v for v in SPEED_VARIANTS}
    runs = [(n, d, settings[v]) for n, d, names in SPEED_CASES for v in names]
    seconds: dict[int, list[float]] = {i: [] for i in range(len(runs))}
    done: dict[int, Any] = {}
    bar = tqdm(total=repeats * len(runs), desc="cfd speed", unit="run", disable=None)
    for _ in range(repeats):
        for i, (name, dims, (variant, start, controls)) in enumerate(runs):
            bar.set_postfix_str(f"{name} {dims}D {variant}")
            s = load_scene(name).replace("mesh", start=start)
            where = case.generate(
                s,
                out / f"{name}-{dims}d-{i}",
                n_subdomains=ranks,
                dims=dims,
                controls=controls,
                water=tiers.water(),
            )
            case.clean_outputs(where)
            solved = runner.solve(
                s, where, ranks=ranks, progress=False, initial=start_field(s, dims)
            )
            seconds[i].append(solved.stage_seconds["pimpleFoam"])
            done[i] = (s, solved, bedfit.extract(s, where))
            bar.update()
    bar.close()
    rows: list[dict[str, Any]] = []
    for i, (name, dims, (variant, _, _)) in enumerate(runs):
        s, solved, ds = done[i]
        W, P0 = s.plate.half_width, theory.pressure_amplitude(s)
        wall = statistics.median(seconds[i])
        steps = solved.periods * s.mesh.steps_per_period
        values = {
            "scene": name,
            "dims": dims,
            "variant": variant,
            "cells": solved.cells,
            "periods": solved.periods,
            "converged": int(solved.converged),
            "change_2": solved.changes[0],
            "change_last": solved.changes[-1],
            "solver_s": wall,
            "s_per_period": wall / solved.periods,
            "us_per_cell_step": 1e6 * wall * ranks / (solved.cells * steps),
            "projection": projection_ratio(ds["x"].values, ds["p_s"].values, W, P0),
        }
        rows.append(values)
    data = _by_run(rows, SPEED_COLUMNS, ("scene", "variant"))
    data.attrs = archive.provenance(
        load_scene(runs[0][0]),
        wall_time_s=float(sum(map(sum, seconds.values()))),
        title="the CFD's start and solver settings",
    )
    data.attrs.update(ranks=ranks, repeats=repeats)
    return data


SPEED_COLUMNS = {
    "scene": ("1", "built-in scene"),
    "dims": ("1", "2: the slice, 3: the quarter tank"),
    "variant": ("1", "start and solver settings"),
    "cells": ("1", "cells"),
    "periods": ("1", "periods run to periodic (or to max_periods)"),
    "converged": ("1", "1: periodic within the tolerance"),
    "change_2": ("1", "cycle-to-cycle change of p_s after the second period"),
    "change_last": ("1", "cycle-to-cycle change of p_s after the last period"),
    "solver_s": ("s", "pimpleFoam wall time, median of the repeats"),
    "s_per_period": ("s", "pimpleFoam wall time per period"),
    "us_per_cell_step": ("us", "core-microseconds per cell and time step"),
    "projection": ("1", "projection / P0 of the fitted p_s"),
}


def cfd_speed_table(ds: xr.Dataset) -> str:
    lines = [
        "| scene | case | variant | cells | periods | change after 2 / last | solver [s] | "
        "s per period | core-us per cell and step | projection / P0 | against today |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    first: dict[tuple[str, int], float] = {}
    for i in range(ds.sizes["run"]):
        v = ds.isel(run=i)
        key = (str(v["scene"].values), int(v["dims"]))
        pr = float(v["projection"])
        today = first.setdefault(key, pr)
        lines.append(
            f"| {key[0]} | {key[1]}D | {v['variant'].values} | {int(v['cells'])} | "
            f"{int(v['periods'])}{'' if int(v['converged']) else ' (not periodic)'} | "
            f"{float(v['change_2']):.2e} / {float(v['change_last']):.2e} | "
            f"{float(v['solver_s']):.3g} | {float(v['s_per_period']):.3g} | "
            f"{float(v['us_per_cell_step']):.3g} | {pr:.4f} | {pr / today - 1.0:+.2%} |"
        )
    return "\n".join(lines)


COLUMNS_3D = {
    "scene": ("1", "built-in scene"),
    "level": ("1", "foam3d mesh level"),
    "cells": ("1", "cells of the quarter tank"),
    "periods": ("1", "periods run"),
    "converged": ("1", "1: periodic within the scene's tolerance"),
    "wall_s": ("s", "mesh tools and solver, one run"),
    "projection": ("1", "foam3d centreline: projection / P0"),
    "projection_potential3d": ("1", "potential3d centreline: projection / P0"),
    "projection_foam": ("1", "the 2D CFD at its default: projection / P0"),
    "slice_error": ("1", "max |p_foam - p_foam3d| / max |p_foam3d| under the plate"),
}


def plate_as_it_is(pareto: xr.Dataset, cfd3d: xr.Dataset, *, repeats: int = 3) -> xr.Dataset:
    """The Pareto front spanning the 2D and 3D tiers on square-15hz: every 2D setting of the
    fidelity ladder, potential3d on each of its grids and foam3d on each level, their
    centreline profiles under the plate against foam3d's finest (the plate as it is, with
    viscosity and the bed)."""
    name = "square-15hz"
    scene = load_scene(name)
    W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
    square = np.nonzero(cfd3d["scene"].values == name)[0]
    reference = cfd3d["p_s"].values[square[-1]]
    labels, walls, profiles = [], [], []
    flat = np.nonzero(pareto["scene"].values == name)[0]
    for i in flat:
        labels.append(fidelity.setting_of(pareto, i).label)
        walls.append(float(pareto["wall_s"].values[i]))
        profiles.append(pareto["p_s"].values[i])
    pot3d = inviscid_3d()
    for s in pot3d.settings():
        m = pot3d.measure(scene, s, None, x=None, ranks=1, repeats=repeats)
        labels.append(s.label)
        walls.append(m.wall_s)
        profiles.append(np.interp(fidelity.XW, np.asarray(m.x) / W, m.p_s) / P0)
    for i in square:
        labels.append(f"{tiers.cfd(3).name} {cfd3d['level'].values[i]}")
        walls.append(float(cfd3d["wall_s"].values[i]))
        profiles.append(cfd3d["p_s"].values[i])
    p = np.array(profiles)
    error = np.max(np.abs(p - reference), axis=1) / np.max(np.abs(reference))
    ds = xr.Dataset(
        {
            "wall_s": ("run", walls, cf("s", "wall time (the CFD: one run; else a median)")),
            "error": ("run", error, cf("1", "max |p - p_foam3d fine| / max |p_foam3d fine|")),
            "p_s": (("run", "x_over_w"), p, cf("1", "centreline p_s / P0")),
        },
        coords={
            "setting": ("run", labels, cf("1", "tier and resolution")),
            "x_over_w": ("x_over_w", fidelity.XW, cf("1", "x / W")),
        },
    )
    ds.attrs = archive.provenance(
        scene,
        wall_time_s=float(sum(walls)),
        title="speed against error, 2D and 3D tiers, against foam3d fine",
    )
    return ds


def plate_as_it_is_table(ds: xr.Dataset) -> str:
    edge = set(fidelity.front(ds["wall_s"].values, ds["error"].values).tolist())
    return _table(
        "| setting | wall [s] | error against foam3d fine | front |",
        "|---|---:|---:|:-:|",
        (
            f"| {v['setting'].values} | {float(v['wall_s']):.4g} | {float(v['error']):.2%} | "
            f"{'x' if i in edge else ''} |"
            for i, v in (
                (i, ds.isel(run=int(i))) for i in np.argsort(ds["wall_s"].values, kind="stable")
            )
        ),
    )


def plate_as_it_is_figure(ds: xr.Dataset) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(6.0, 4.5), constrained_layout=True)
    wall, error = ds["wall_s"].values, np.maximum(ds["error"].values, 1e-4)
    names = [str(s).split()[0] for s in ds["setting"].values]
    for tier in tiers.ladder():
        pick = np.array([n == tier.name for n in names])
        if pick.any():
            ax.loglog(wall[pick], error[pick], plots.marker(tier.name), ls="none", label=tier.name)
    edge = fidelity.front(wall, error)
    ax.loglog(wall[edge], error[edge], "k-", lw=0.8, label="Pareto front")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("centreline error against foam3d fine")
    ax.set_title("square-15hz: the slice and the plate as it is")
    ax.legend(fontsize=8)
    return fig


def cfd_3d_table(ds: xr.Dataset) -> str:
    """The 3D CFD by run, its error against square-15hz's finest level where it has one."""
    finest = ds.isel(run=[i for i, s in enumerate(ds["scene"].values) if s == "square-15hz"][-1])
    lines = [
        "| scene | level | cells | periods | wall [s] | projection / P0 | against finest | "
        "potential3d | foam3d / potential3d | 2D CFD | slice error |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for i in range(ds.sizes["run"]):
        v = ds.isel(run=i)
        name, pr = str(v["scene"].values), float(v["projection"])
        against = f"{pr / float(finest['projection']) - 1.0:+.2%}" if name == "square-15hz" else ""
        p3 = float(v["projection_potential3d"])
        lines.append(
            f"| {name} | {v['level'].values} | {int(v['cells'])} | {int(v['periods'])}"
            f"{'' if int(v['converged']) else ' (not periodic)'} | {float(v['wall_s']):.4g} | "
            f"{pr:.4f} | {against} | {p3:.4f} | {pr / p3:.3f} | "
            f"{float(v['projection_foam']):.4f} | {float(v['slice_error']):.1%} |"
        )
    return "\n".join(lines)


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
        unsettled = f" (not periodic: last {int(v['fit_periods'])} fitted)"
        shown = f"{periods}{'' if int(v['converged']) else unsettled}" if periods else ""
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
    """The default setting of the ladder's second-highest rung against its top's (the
    potential tier on 64 cells against the CFD on its coarse level, backward, 60 steps)."""
    rows = {fidelity.setting_of(ds, i).label: i for i in np.nonzero(ds["scene"].values == scene)[0]}
    scene_ = load_scene(scene)
    lower, top = (t.default(scene_).label for t in tiers.ladder()[-2:])
    low, high = rows.get(lower), rows.get(top)
    if low is None or high is None:
        return ""
    pr, fr = (float(ds["projection"].values[i]) for i in (low, high))
    ratio = float(ds["wall_s"].values[high] / ds["wall_s"].values[low])
    return (
        f"{lower} against {top}: projection {pr:.4f} against {fr:.4f} "
        f"({pr / fr - 1.0:+.2%}), {ratio:.0f} times less wall time."
    )


def pareto_figure(ds: xr.Dataset) -> plt.Figure:
    scenes = list(dict.fromkeys(ds["scene"].values.tolist()))
    fig, axes = plt.subplots(
        1, len(scenes), figsize=(4.2 * len(scenes), 4.2), squeeze=False, constrained_layout=True
    )
    top = tiers.ladder()[-1].name  # its labels are shown without it: the marker tells
    for ax, scene in zip(axes[0], scenes, strict=True):
        rows = _measured(ds, scene)
        wall, error = ds["wall_s"].values[rows], np.maximum(ds["error"].values[rows], 1e-4)
        for tier in tiers.ladder():
            pick = ds["tier"].values[rows] == tier.name
            ax.loglog(
                wall[pick],
                error[pick],
                plots.marker(tier.name),
                ls="none",
                label=tier.name,
                alpha=0.8,
            )
        edge = fidelity.front(wall, error)
        ax.loglog(wall[edge], error[edge], "k-", lw=0.8, label="Pareto front")
        for i, w, e in zip(rows, wall, error, strict=True):
            label = fidelity.setting_of(ds, i).label.removeprefix(f"{top} ")
            ax.annotate(label, (w, e), fontsize=5, xytext=(2, 2), textcoords="offset points")
        ax.set(xlabel="wall time [s]", ylabel="bed-pressure error", title=scene)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"bed pressure: speed against error (reference: {ds.attrs['reference']})")
    return fig


CLI_COMMANDS = (("--help",), ("show", "square-15hz"))


def cli_start(*, repeats: int = 7) -> dict[str, float]:
    """The median wall time [s] of `repeats` runs of each of CLI_COMMANDS in a fresh process
    (`python -m pipeline ARGS`: the interpreter's start and every import included)."""
    walls: dict[str, float] = {}
    for args in CLI_COMMANDS:
        command = [sys.executable, "-m", "pipeline", *args]
        fresh = partial(subprocess.run, command, check=True, capture_output=True)
        walls[" ".join(args)], _ = tiers.median_time(fresh, repeats)
    return walls


def cli_table(walls: dict[str, float]) -> str:
    rows = (f"| `heapfoam {args}` | {wall:.3f} |" for args, wall in walls.items())
    return _table("| command | wall [s] |", "|---|---:|", rows)


def run(out: Path, *, quick: bool = False, ranks: int = 2) -> Path:
    """Write runs/bench/: heap-schemes.{nc,png}, gap-to-width.{nc,png},
    potential3d-convergence.nc, slice-error.nc, pressure-pareto.{nc,png} and bench.md."""
    out.mkdir(parents=True, exist_ok=True)
    ds = heap_schemes(quick=quick)
    archive.write(ds, out / "heap-schemes.nc")
    plots.save(scheme_figure(ds), out / "heap-schemes.png")
    rows = models_at_repose(cells=100 if quick else 400)
    gaps = gap_study(quick=quick)
    archive.write(gaps, out / "gap-to-width.nc")
    plots.save(gap_figure(gaps), out / "gap-to-width.png")
    grids = (6, 12, 24) if quick else (12, 24, 48)  # nested: one grid halved, twice
    square, start = load_scene("square-15hz"), time.perf_counter()
    solid = potential3d.convergence(square, grids)
    title = "3D potential tier: grid convergence of the centreline projection"
    solid.attrs = archive.provenance(
        square, wall_time_s=time.perf_counter() - start, title=title
    ) | dict(solid.attrs)
    archive.write(solid, out / "potential3d-convergence.nc")
    slices = slice_study()
    archive.write(slices, out / "slice-error.nc")
    pareto = fidelity.sweep(out / "pareto-runs", quick=quick, ranks=ranks)
    archive.write(pareto, out / fidelity.FILE)
    cfd3d = None if quick else cfd_3d_study(out / "foam3d-runs", ranks=ranks)
    speed = None if quick else cfd_speed_study(out / "cfd-speed-runs", ranks=ranks)
    spanning = None
    if cfd3d is not None and speed is not None:
        archive.write(cfd3d, out / "foam3d.nc")
        archive.write(speed, out / "cfd-speed.nc")
        spanning = plate_as_it_is(pareto, cfd3d)
        archive.write(spanning, out / "pressure-pareto-3d.nc")
        plots.save(plate_as_it_is_figure(spanning), out / "pressure-pareto-3d.png")
    plots.save(pareto_figure(pareto), out / "pressure-pareto.png")
    repeats = 3 if quick else 7
    start_up = cli_start(repeats=repeats)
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
        "## Bed pressure over H/W: from (2.1) to the tank (gap-to-width.png)",
        "",
        gap_table(gaps),
        "",
        "## The 3D potential tier: grid convergence on square-15hz",
        "",
        convergence_table(solid),
        "",
        "## The 2D slice against the 3D tank (potential flow, default grids)",
        "",
        slice_table(slices),
        "",
        f"## The CFD's start and solver settings (cfd-speed.nc, {ranks} rank(s))",
        "",
        cfd_speed_table(speed) if speed is not None else "Not measured by the quick bench.",
        "",
        "## OpenFOAM in 3D: the quarter tank (foam3d.nc)",
        "",
        cfd_3d_table(cfd3d) if cfd3d is not None else "Not measured by the quick bench.",
        "",
        f"## The command line's start-up, median of {repeats} runs in a fresh process",
        "",
        cli_table(start_up),
        "",
        "## The slice and the plate as it is: 2D and 3D tiers against foam3d fine, "
        "square-15hz (pressure-pareto-3d.png)",
        "",
        plate_as_it_is_table(spanning)
        if spanning is not None
        else "Not measured by the quick bench.",
        "",
        "## Bed pressure: every tier and setting (pressure-pareto.png)",
        "",
        f"Error: {pareto['error'].attrs['long_name']}. Wall time: median of "
        f"{int(pareto['repeats'].max())} repeats for the tiers that solve in-process; one run "
        f"each for the CFD (mesh tools and solver, {ranks} rank(s)).",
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

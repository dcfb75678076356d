"""The flexible plates' final heaps (docs/design.md, "The final shape"): in plan view on the 3D
potential tier's bed pressure, past the repose slope to the steady shape, the heaps beneath
the plate at 30, 60 and 90 Hz with the whole plate in water (`[plate] model = "fem"`) at three
radii of the drive rod, which the paper does not give, and with the half-plate beam, against
the counts the paper observed (section 4.2, figure 5); rigid-long-30hz beside them, whose one
heap the paper saw elongated along the plate (section 4.1). The grids are coarser than
`[heap] plan_cells`' 100, for the 2D avalanche step's cost: the plate FEM at the assumed radius
on 20 and 40 plan cells (a count is a result where both agree), every other case on 20. Beside
each case its forced shape and the uplift that grows the heap: the rod's motion against A, the
shape's nodes and where the surface uplift (2/pi) g_y peaks along the centre line; beside each
heap its count at the repose onset. `profile` gives a case's profiles along the centre line.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from pipeline import plate, tiers
from pipeline.heap.model import TWO_OVER_PI
from pipeline.heap.peaks import heap_peaks
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene, load_scene
from pipeline.studies import by_run, markdown

TITLE = "The flexible plates' final heaps in plan view: the plate FEM, the beam, the rod's radius"
OBSERVED = {"flexible-30hz": 1, "flexible-60hz": 2, "flexible-90hz": 3, "rigid-long-30hz": 1}
RODS = (0.0025, 0.005, 0.01)  # [m]: the scenes' assumed 2.5 mm, twice and four times it
CELLS = (20, 40)  # plan cells along x: the onset is grid-independent to 0.4 % from 40
QUICK = ("flexible-90hz", "fem", RODS[0], 20)  # the quick bench: one scene, one small grid
UPLIFT_TO = 1.5  # [W]: the uplift's profile reaches past the plate's end to where it falls off
HALF = 0.5  # the elongation is measured on the heap's half-height contour
CASE_COLUMNS = {
    "scene": ("1", "scene", ""),
    "plate_model": ("1", "plate", ""),
    "rod_mm": ("mm", "rod radius", ".1f"),
    "f_wet_hz": ("Hz", "first wet mode", ".1f"),
    "rod_to_amplitude": ("1", "rod motion / A", ".3f"),
    "shape_nodes": ("1", "forced shape's nodes x/W", ""),
    "uplift_peaks": ("1", "surface uplift (2/pi) g_y peaks at x/W", ""),
    "uplift_centre": ("1", "centre uplift / peak uplift", ".3f"),
}
RUN_COLUMNS = {
    "scene": ("1", "scene", ""),
    "plate_model": ("1", "plate", ""),
    "rod_mm": ("mm", "rod radius", ".1f"),
    "cells": ("1", "plan cells along x", "d"),
    "stop": ("1", "stop", ""),
    "onset_peaks": ("1", "at the onset: peaks x/W", ""),
    "onset_centre": ("1", "at the onset: centre h / tallest h", ".3f"),
    "heaps": ("1", "final heaps", "d"),
    "observed": ("1", "observed", "d"),
    "peaks": ("1", "peaks x/W", ""),
    "centre_to_tallest": ("1", "centre h / tallest h", ".3f"),
    "tallest": ("1", "tallest final h/W", ".4f"),
    "tallest_ratio": ("1", "tallest final / at onset", ".3f"),
    "t_final_s": ("s", "final shape reached", ".1f"),
    "elongation": ("1", "half-height length / breadth", ".2f"),
    "wall_s": ("s", "heap wall time", ".0f"),
}
COLUMNS = CASE_COLUMNS | RUN_COLUMNS


def cases(quick: bool) -> list[tuple[str, str, float, int]]:
    """(scene, plate model, rod radius [m], plan cells) of each run, in the table's order: the
    plate FEM at the assumed radius on both grids, the other radii, the beam and the rigid
    plate on the coarser (where the plate FEM's counts are the finer grid's)."""
    if quick:
        return [QUICK]
    flexible = [n for n in OBSERVED if n.startswith("flexible")]
    fem = [
        (n, "fem", r, c) for n in flexible for r in RODS for c in CELLS[: 2 if r == RODS[0] else 1]
    ]
    beam = [(n, "beam", math.nan, CELLS[0]) for n in flexible]
    return [*fem, *beam, ("rigid-long-30hz", "rigid", math.nan, CELLS[0])]


def cost(run: tuple[str, str, float, int]) -> tuple[bool, int]:
    """The order runs start in, the costliest first: 30 Hz (its two early peaks merge slowly),
    then by cells."""
    return (not run[0].endswith("-30hz"), -run[3])


def scene_of(name: str, model: str, rod: float) -> Scene:
    """The built-in scene `name` with the plate model and rod radius of the case, past the
    repose slope."""
    scene = load_scene(name).replace("heap", regime="past-repose")
    if scene.plate.kind == "flexible":
        scene = scene.replace("plate", model=model)
        if model == "fem":
            scene = scene.replace("plate", rod_radius=rod)
    return scene


def forced(scene: Scene, problem: HeapProblem) -> dict[str, Any]:
    """The case's plate and uplift: its first wet mode, the rod's motion against A, the forced
    shape's nodes, and the surface uplift (2/pi) g_y of the flat bed along the centre line:
    where it peaks and its centre's share of the peak (it grows the heap and fails the bed)."""
    p, water, W, A = scene.plate, tiers.water(), scene.plate.half_width, scene.forcing.amplitude
    if p.kind == "rigid":
        f_wet = math.nan
    elif p.model == "fem":
        f_wet = plate.fem_modes(scene, water)[0]["f_wet_hz"]
    else:
        f_wet = plate.Beam.of(scene).frequencies(1)[0]
    x = np.linspace(0.0, UPLIFT_TO, 601)
    zero = np.zeros_like(x)
    uplift = TWO_OVER_PI * problem.model.field(x, zero, zero, dy=1)
    peaks = heap_peaks(x, uplift)  # as the heaps are found, with their prominence
    nodes = plate.shape_nodes(scene, water=water)
    return {
        "f_wet_hz": f_wet,
        "rod_to_amplitude": float(plate.deflection(scene, [0.0], water=water)[0]) / A,
        "shape_nodes": " ".join(f"{n / W:.3f}" for n in nodes) or "none",
        "uplift_peaks": " ".join(f"{s:.3f}" for s in peaks),
        "uplift_centre": float(uplift[0] / np.max(uplift)),
    }


def reach(h: np.ndarray, s: np.ndarray, level: float) -> float:
    """Where the profile h(s), falling from its first point, first drops below `level`
    (linear between the cells about it); NaN if it does not."""
    below = np.nonzero(h < level)[0]
    if below.size == 0 or below[0] == 0:
        return math.nan
    i = below[0]
    return float(np.interp(level, [h[i], h[i - 1]], [s[i], s[i - 1]]))


def elongation(h: np.ndarray, x: np.ndarray, z: np.ndarray) -> float:
    """One heap on the centre: how far the contour at half its tallest point reaches along the
    plate over how far across, on the axes through the centre (h over (x, z)); NaN if the
    centre lies outside that contour. The top may sit off the centre by a cell or two."""
    level = HALF * np.max(h)
    return reach(h[:, 0], x, level) / reach(h[0, :], z, level)


def final(ds: xr.Dataset, observed: int) -> dict[str, Any]:
    """What a plan-view heap archive says of the final shape."""
    a, h = ds.attrs, ds["h"].values
    onset = int(np.searchsorted(ds["t"].values, a["t_onset"]))
    tallest = float(np.max(h[-1]))
    at_onset = heap_peaks(ds["x"].values, h[onset, :, 0])
    return {
        "stop": a["stop"],
        "onset_peaks": " ".join(f"{p:.4f}" for p in at_onset) or "none",
        "onset_centre": float(h[onset, 0, 0] / np.max(h[onset])),
        "heaps": int(a["heap_count"]),
        "observed": observed,
        "peaks": a["heap_peaks_x"] or "none",
        "centre_to_tallest": float(h[-1, 0, 0]) / tallest,
        "tallest": tallest,
        "tallest_ratio": tallest / float(np.max(h[onset])),
        "t_final_s": a["t_final_s"] if a["stop"] == "steady" else math.nan,
        "elongation": (  # of one heap on the centre only
            elongation(h[-1], ds["x"].values, ds["z"].values)
            if a["heap_peaks_x"] == "0.0000"
            else math.nan
        ),
        "wall_s": a["wall_time_s"],
    }


def measure_run(out: Path, name: str, model: str, rod: float, cells: int) -> dict[str, Any]:
    """One run's row: its case's bed pressure, forced shape and uplift, and its final heap."""
    tier = tiers.grid(3)
    scene = scene_of(name, model, rod).replace("heap", plan_cells=cells)
    bed = tier.compute(scene, tier.default(scene), RunFolder.of(scene, out / "runs"))
    problem = HeapProblem.of(scene, bed)
    row = {"scene": name, "plate_model": model, "rod_mm": rod * 1e3, "cells": cells}
    return row | forced(scene, problem) | final(run_heap(problem), OBSERVED[name])


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    runs = cases(quick)
    with ProcessPoolExecutor(max(1, min(ranks, len(runs)))) as pool:  # a run a process
        order = sorted(range(len(runs)), key=lambda i: cost(runs[i]))
        started = {i: pool.submit(measure_run, Path(out), *runs[i]) for i in order}
        rows = [started[i].result() for i in range(len(runs))]
    ds = by_run(rows, COLUMNS, ("scene", "plate_model", "rod_mm", "cells"))
    ds.attrs["scene_name"] = QUICK[0]
    return ds


def counts(ds: xr.Dataset, pick: np.ndarray) -> str:
    """The final counts of the runs `pick` scene by scene on each grid: '2/2/3 on 40 cells',
    and the counts observed."""
    grids = []
    for n in dict.fromkeys(ds["cells"].values[pick]):
        at = pick & (ds["cells"].values == n)
        grids.append(f"{'/'.join(str(c) for c in ds['heaps'].values[at])} on {n} cells")
    observed = ds["observed"].values[pick & (ds["cells"].values == ds["cells"].values[pick][0])]
    return ", ".join(grids) + f" (observed {'/'.join(str(c) for c in observed)})"


def table(ds: xr.Dataset) -> str:
    first = ds["cells"].values == ds["cells"].values[0]
    cases = markdown(ds.isel(run=first), CASE_COLUMNS)
    lines = ["The plate and the uplift of each case:", "", cases, ""]
    lines += ["The final heaps:", "", markdown(ds, RUN_COLUMNS), ""]
    model, rod = ds["plate_model"].values, ds["rod_mm"].values
    for r in RODS:
        if np.any(pick := (model == "fem") & np.isclose(rod, r * 1e3)):
            lines.append(f"- fem, rod {r * 1e3:g} mm: {counts(ds, pick)}.")
    if np.any(model == "beam"):
        lines.append(f"- beam: {counts(ds, model == 'beam')}.")
    return "\n".join(lines)


def profile(name: str, model: str, rod: float = RODS[0]) -> str:
    """A case's profiles along the centre line on the flat bed, x/W from 0 to 1.2: the forced
    shape w/A, the field |p_s| extended into the bed at the surface and a fifth of W down, the
    surface uplift (2/pi) g_y, the failed layer's floor y_f and the failed layer's flux
    q = (2/pi) int_{y_f}^0 g_x dy (negative: toward the centre)."""
    scene = scene_of(name, model, rod).replace("heap", plan_cells=CELLS[0])
    tier = tiers.grid(3)
    problem = HeapProblem.of(scene, tier.compute(scene, tier.default(scene), RunFolder.of(scene)))
    g, floor = problem.model.field, problem.past_onset(problem.model.field).failed
    x = np.linspace(0.0, 1.2, 13)
    zero = np.zeros_like(x)
    w = plate.deflection(scene, x * scene.plate.half_width, water=tiers.water())
    y_f = floor((x, zero), x.shape)
    flux = []
    for xi, yi in zip(x, y_f, strict=True):
        y = np.linspace(min(yi, 0.0), 0.0, 201)
        flux.append(TWO_OVER_PI * np.trapezoid(g(np.full_like(y, xi), 0.0 * y, y, dx=1), y))
    columns = {
        "x/W": x,
        "w/A": w / scene.forcing.amplitude,
        "|p_s| at y=0": g(x, zero, zero),
        "at y=-0.2W": g(x, zero, zero - 0.2),
        "uplift": TWO_OVER_PI * g(x, zero, zero, dy=1),
        "y_f/W": y_f,
        "flux q": np.array(flux),
    }
    rows = [" | ".join(columns), " | ".join("---:" for _ in columns)]
    rows += [" | ".join(f"{v[i]:.4f}" for v in columns.values()) for i in range(x.size)]
    return "\n".join(f"| {row} |" for row in rows)

"""The fidelity ladder, measured (docs/design.md, "The fidelity ladder"): wall time against the
error of the bed
pressure for every tier and setting, and the cheapest setting that meets a requested accuracy.

A setting is a tier with its resolution (`pipeline.tiers.Setting`): each rung of the ladder
names the resolutions it offers. The error of a setting is

    max over 0 <= x <= W of |p_s(x) - p_ref(x)| / max |p_ref|,

p_ref the in-phase bed pressure of the top rung's finest setting on the same scene
(`reference()`):
the profile under the plate is what drives the heap. The reference's own error is not known (0
by construction), so it is never offered as meeting an accuracy, and an accuracy finer than the
reference's own change from one fit window to the next is refused: it is not resolved.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from tqdm import tqdm

from pipeline import archive, theory, tiers
from pipeline.archive import cf
from pipeline.bed import projection_ratio
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder, bench_folder
from pipeline.scene import Scene, builtin_names, load_scene
from pipeline.tiers import Setting

XW = np.linspace(0.0, 1.0, 121)  # x/W of the compared profiles
FILE = "pressure-pareto.nc"
FILE_3D = "foam3d.nc"  # the bench's 3D CFD study (`bench.cfd_3d_study`)
# Measured by `make bench` and copied here, so `show --accuracy` works in a fresh clone.
PACKAGED = Path(__file__).parent / "data" / FILE
PACKAGED_3D = Path(__file__).parent / "data" / FILE_3D


def rigid_scenes() -> list[str]:
    return [n for n in builtin_names() if load_scene(n).plate.kind == "rigid"]


def flat_ladder() -> list[tiers.Rung]:
    """The rungs that solve the 2D slice: measured against the finest of them. A 3D tier is
    measured against its 2D twin instead (`slice_errors`): that difference is the slice's."""
    return [t for t in tiers.ladder() if t.dims == 2]


def settings(*, quick: bool = False) -> list[Setting]:
    """Every 2D rung's settings, the cheapest rung first."""
    return [s for tier in flat_ladder() for s in tier.settings(quick=quick)]


def reference(quick: bool = False) -> Setting:
    """The finest setting of the top 2D rung."""
    return flat_ladder()[-1].reference(quick=quick)


@dataclass(frozen=True)
class SliceError:
    """The error of the 2D slice on one scene: a 2D tier's profile under the plate against
    the centreline of its 3D twin (the same physics, `tiers.twin`), both at their defaults:
    max over 0 <= x <= W of |p_2D - p_3D| / max |p_3D|."""

    flat: str  # the 2D tier
    solid: Setting  # the 3D tier at its default
    error: float
    wall_s: float  # the 3D tier's wall time [s]
    projections: tuple[float, float]  # the 2D tier's and the 3D centreline's, / P0
    grid_error: float = 0.0  # the 3D tier's own error against its finest level, if measured


def slice_error(x2: Any, p2: Any, x3: Any, p3: Any, half_width: float) -> float:
    """max over 0 <= x <= W of |p_2D - p_3D| / max |p_3D|, the profiles (x [m], p) on the
    ladder's points XW."""
    on3 = np.interp(XW, np.asarray(x3) / half_width, p3)
    on2 = np.interp(XW, np.asarray(x2) / half_width, p2)
    return float(np.max(np.abs(on2 - on3)) / np.max(np.abs(on3)))


def slice_errors(scene: Scene) -> list[SliceError]:
    """Every cheap 3D tier against its 2D twin on `scene` (each computed once: seconds); the
    3D CFD's slice error is the bench's (`bench.cfd_3d_study`): it takes minutes."""
    W = scene.plate.half_width
    folder = RunFolder.of(scene)  # nothing is read or written: the twins keep no case
    out = []
    for solid in (t for t in tiers.ladder() if t.dims == 3 and t.cheap):
        twins = [t for t in flat_ladder() if t is tiers.twin(solid)]
        if not twins:
            continue
        start = time.perf_counter()
        p3 = solid.compute(scene, solid.default(scene), folder).centreline()
        wall = time.perf_counter() - start
        p2 = twins[0].compute(scene, twins[0].default(scene), folder)
        error = slice_error(p2.x, p2.p_s, p3.x, p3.p_s, W)
        projections = (p2.projection(), p3.projection())
        out.append(SliceError(twins[0].name, solid.default(scene), error, wall, projections))
    return out


def cfd_3d_slices(scene: Scene, bench: Path | None = None) -> list[SliceError]:
    """The 3D CFD on `scene` as the bench's 3D study measured it (the full bench's
    `foam3d.nc` in `bench`, default runs/bench, else the packaged copy): at the default level,
    its slice error against the 2D CFD, its wall time, and its grid error, max |p - p_finest|
    / max |p_finest| under the plate, from the one scene the study refines (square-15hz);
    [] where the study did not run the scene."""
    local = (bench_folder() if bench is None else Path(bench)) / FILE_3D
    path = next((p for p in (local, PACKAGED_3D) if p.is_file()), None)
    if path is None:
        return []
    ds = archive.read(path)
    solid = tiers.cfd(3)
    level = scene.mesh.level
    names, levels = ds["scene"].values.tolist(), ds["level"].values.tolist()
    refined = [i for i, n in enumerate(names) if n == "square-15hz"]
    here = [
        i
        for i, (n, lv) in enumerate(zip(names, levels, strict=True))
        if n == scene.name and lv == level
    ]
    at_level = [i for i in refined if levels[i] == level]
    if not here or not at_level:
        return []
    finest = ds["p_s"].values[refined[-1]]
    grid = float(np.max(np.abs(ds["p_s"].values[at_level[0]] - finest)) / np.max(np.abs(finest)))
    v = ds.isel(run=here[0])
    steps = scene.mesh.steps_per_period
    return [
        SliceError(
            tiers.cfd(2).name,
            solid.setting(level, "backward", steps),
            float(v["slice_error"]),
            float(v["wall_s"]),
            (float(v["projection_foam"]), float(v["projection"])),
            grid,
        )
    ]


def measure(scene: Scene, s: Setting, folder: Path, *, ranks: int, repeats: int) -> dict:
    """Wall time [s], cells and p_s/P0 on x/W in [0, 1] of one setting; for the CFD also the
    periods run, whether they became periodic, the fit window and its change."""
    W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
    m = tiers.get(s.tier).measure(scene, s, folder, x=XW * W, ranks=ranks, repeats=repeats)
    p = np.interp(XW, np.asarray(m.x) / W, m.p_s) / P0
    return {
        "wall_s": m.wall_s,
        "cells": m.cells,
        "periods": m.periods,
        "converged": m.converged,
        "change": m.change,
        "fit_periods": m.fit_periods,
        "repeats": m.repeats,
        "p_s": p,
    }


def sweep(
    out: Path,
    *,
    scenes: list[str] | None = None,
    quick: bool = False,
    ranks: int = 2,
    repeats: int = 5,
) -> xr.Dataset:
    """Every setting on every scene (default: the rigid built-ins; quick: square-15hz), the
    error of each against the reference of its scene. CFD runs are kept under `out`."""
    names = scenes or (["square-15hz"] if quick else rigid_scenes())
    grid = settings(quick=quick)
    ref = reference(quick)
    rows, profiles = [], []
    bar = tqdm(total=len(names) * len(grid), desc="pareto", unit="setting", disable=None)
    for name in names:
        scene = load_scene(name)
        measured = {}
        for s in grid:
            bar.set_postfix_str(f"{name}: {s.label}")
            measured[s] = measure(scene, s, out, ranks=ranks, repeats=repeats)
            bar.update()
        p_ref = measured[ref]["p_s"]
        for s, m in measured.items():
            error = float(np.max(np.abs(m["p_s"] - p_ref)) / np.max(np.abs(p_ref)))
            projection = projection_ratio(XW, m["p_s"], 1.0, 1.0)
            rows.append(
                {
                    "scene": name,
                    **dataclasses.asdict(s),
                    **m,
                    "error": error,
                    "projection": projection,
                }
            )
            profiles.append(m["p_s"])
    bar.close()
    return _dataset(rows, np.array(profiles), ref=ref, quick=quick, ranks=ranks)


def _dataset(rows: list[dict], profiles, *, ref: Setting, quick: bool, ranks: int) -> xr.Dataset:
    col = {k: [r[k] for r in rows] for k in rows[0] if k != "p_s"}
    text = {
        "scene": "scene",
        "tier": "bed-pressure tier",
        "level": "CFD mesh level",
        "time_scheme": "CFD ddtScheme",
    }
    whole = {
        "cells_per_half_width": "cells across W (a grid, or the CFD mesh level)",
        "steps_per_period": "CFD time steps per period",
    }
    coords = {k: ("run", np.array(col[k], str), cf("1", doc)) for k, doc in text.items()}
    coords |= {k: ("run", np.array(col[k], int), cf("1", doc)) for k, doc in whole.items()}
    coords["x_over_w"] = ("x_over_w", XW, cf("1", "x / W"))
    data = {
        "wall_s": ("run", np.array(col["wall_s"]), cf("s", "wall time (median of repeats)")),
        "error": (
            "run",
            np.array(col["error"]),
            cf("1", f"max |p_s - p_ref| / max |p_ref| on 0 <= x <= W, p_ref: {ref.label}"),
        ),
        "cells": ("run", np.array(col["cells"], int), cf("1", "cells of the solve")),
        "periods": ("run", np.array(col["periods"], int), cf("1", "CFD periods run")),
        "converged": ("run", np.array(col["converged"], int), cf("1", "CFD: periodic (1)")),
        "change": (
            "run",
            np.array(col["change"], float),
            cf(
                "1",
                "CFD: max |dp_s| / max |p_s| between the fit window and the one before (the "
                "last period; the last two for a run that never became periodic)",
            ),
        ),
        "fit_periods": ("run", np.array(col["fit_periods"], int), cf("1", "CFD: periods fitted")),
        "repeats": ("run", np.array(col["repeats"], int), cf("1", "timed repeats")),
        "projection": (
            "run",
            np.array(col["projection"]),
            cf("1", "projection of p_s on cos(pi x/2W) / P0"),
        ),
        "p_s": (
            ("run", "x_over_w"),
            profiles,
            cf("1", "in-phase bed pressure / P0 under the plate"),
        ),
    }
    ds = xr.Dataset(data, coords=coords)
    ds.attrs = archive.provenance(
        load_scene(rows[0]["scene"]),
        wall_time_s=float(ds["wall_s"].sum()),
        title="bed-pressure tiers: speed against error",
    )
    ds.attrs.update(reference=ref.label, quick=int(quick), ranks=ranks)
    return ds


def setting_of(ds: xr.Dataset, i: int) -> Setting:
    v = ds.isel(run=i)
    return Setting(
        str(v["tier"].values),
        int(v["cells_per_half_width"]),
        str(v["level"].values),
        str(v["time_scheme"].values),
        int(v["steps_per_period"]),
    )


def front(wall: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the Pareto front (no other point is both faster and more accurate), by wall."""
    order = np.argsort(wall, kind="stable")
    keep, best = [], np.inf
    for i in order:
        if error[i] < best:
            keep.append(i)
            best = error[i]
    return np.array(keep, int)


@dataclass(frozen=True)
class Choice:
    setting: Setting
    error: float  # measured (worst over scenes where the scene itself was not benchmarked)
    wall_s: float
    basis: str  # which benchmarked scenes the numbers come from
    source: str  # the Pareto archive
    slice_error: float = 0.0  # the 2D slice's own error, counted on every 2D setting


def load(bench: Path | None = None) -> tuple[xr.Dataset, Path]:
    """The full bench's archive in `bench` (default runs/bench) if there is one, else the
    packaged copy."""
    local = (bench_folder() if bench is None else Path(bench)) / FILE
    for path in (local, PACKAGED):
        if path.is_file():
            ds = archive.read(path)
            if not ds.attrs.get("quick", 0) or path == PACKAGED:
                return ds, path
    raise OptionError(f"no Pareto data ({local} or {PACKAGED}); run `make bench`")


def choose(
    scene: Scene,
    accuracy: float,
    pareto: xr.Dataset,
    source: str = "",
    slices: tuple[SliceError, ...] | list[SliceError] = (),
) -> Choice:
    """The cheapest measured setting whose bed-pressure error is within `accuracy`: from the
    scene's own rows if it was benchmarked, else the worst case over every benchmarked scene.

    The slice counts (`slices`, measured on this scene): a 2D setting is credited with its
    error against the 2D reference plus the slice's own error, |p - p_true| <= |p - p_ref2D|
    + |p_ref2D - p_true|, the 2D reference's distance from the plate as it is estimated by
    the 2D twin's from its 3D tier. A 3D tier is then a candidate too, credited with its twin's
    error (the physics both leave out; none for the CFD's twin, the reference's tier) plus its
    own grid error where measured, and its own wall time; where no 2D setting is within the
    accuracy once the slice counts, the choice climbs to it.

    A grid of a tier whose missing physics does not shrink with its grid (`floor_at_finest`:
    the potential tier) is credited with no less error than the tier's finest grid: where a
    coarse grid lands nearer the CFD, its discretisation error cancels the tier's missing
    physics, and nothing says it would elsewhere."""
    if not 0.0 < accuracy < 1.0:
        raise OptionError(
            f"--accuracy = {accuracy:g}; allowed: a fraction between 0 and 1 (0.02 for 2 %)"
        )
    names = list(dict.fromkeys(pareto["scene"].values.tolist()))
    own = scene.name in names and scene.plate.kind == "rigid"
    basis = scene.name if own else "worst case over " + ", ".join(names)
    runs = [
        j for j in range(pareto.sizes["run"]) if not own or pareto["scene"].values[j] == scene.name
    ]
    settings_of = {j: setting_of(pareto, j) for j in runs}

    def worst(name: str, keep) -> float:
        return float(np.nanmax([pareto[name].values[j] for j in runs if keep(settings_of[j])]))

    ref = pareto.attrs["reference"]
    floor = worst("change", lambda s: s.label == ref)
    if accuracy < floor:
        raise OptionError(
            f"--accuracy = {accuracy:g} is finer than the reference's own change from one fit "
            f"window to the next on {basis} ({ref}: {floor:.3g}), so errors that small are not "
            f"resolved; allowed: >= {floor:.3g}"
        )
    floors = {}
    for tier in tiers.ladder():
        grids = [s.cells_per_half_width for s in settings_of.values() if s.tier == tier.name]
        if tier.floor_at_finest and grids:
            finest = Setting(tier.name, max(grids))
            floors[tier.name] = worst("error", lambda s, finest=finest: s == finest)
    cut = max((sl.error for sl in slices), default=0.0)
    candidates = []
    for s in dict.fromkeys(settings_of.values()):
        if s.label == ref:
            continue
        error = worst("error", lambda other, s=s: other == s)
        error = max(error, floors.get(s.tier, 0.0)) + cut
        candidates.append((worst("wall_s", lambda other, s=s: other == s), error, s))
    top = flat_ladder()[-1].name
    for sl in slices:
        twin = (
            0.0
            if sl.flat == top
            else floors.get(sl.flat, worst("error", lambda s, t=sl.flat: s.tier == t))
        )
        candidates.append((sl.wall_s, twin + sl.grid_error, sl.solid))
    if slices:
        basis += (
            f"; the 2D slice's own error {cut:.3g} counted on every 2D setting ("
            + ", ".join(f"{sl.flat} against {sl.solid.tier}: {sl.error:.3g}" for sl in slices)
            + ")"
        )
    meeting = [c for c in candidates if c[1] <= accuracy]
    if not meeting:
        best = min(candidates, key=lambda c: c[1])
        raise OptionError(
            f"--accuracy = {accuracy:g}: no measured setting is within it on {basis} (the most "
            f"accurate, {best[2].label}, is off by {best[1]:.3g} against {ref}); allowed: "
            f">= {best[1]:.3g}"
        )
    wall, error, s = min(meeting, key=lambda c: (c[0], c[1]))
    return Choice(s, error, wall, basis, source, cut)

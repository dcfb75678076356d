"""Tiers `foam` and `foam3d`: OpenFOAM's pimpleFoam, laminar, dynamic mesh, Darcy porous bed
(docs/design.md, "The fidelity ladder", "The OpenFOAM case" and "Three dimensions"), run until
the bed pressure is periodic, then fitted
(`pipeline.foam.bedfit`): `foam` in the 2D slice (runs/<scene>/case), `foam3d` in the
quarter tank (runs/<scene>/case3d, symmetry at x = 0 and z = 0). `prepare` generates the
case and runs it; `compute` extracts.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import theory
from pipeline.archive import write_if_changed
from pipeline.bed import BedPressure
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder
from pipeline.scene import MESH_LEVELS, MESH_LEVELS_3D, TIME_SCHEMES, Mesh, Scene
from pipeline.tiers import (
    Described,
    FeedsBack,
    Grown,
    Measurement,
    Rung,
    RunsCase,
    Setting,
    register,
    water,
)
from pipeline.tiers.grown import bed_height, suction, surface_fit

# Steps per period the fidelity ladder measures at each level, each with every time scheme;
# the reference is the finest: the last level, backward, the most steps.
GRID = {"coarse": (40, 60, 120), "medium": (40, 60, 120), "fine": (60, 120)}
QUICK_GRID = {"coarse": (40, 60)}
# The quarter tank: its levels at the default time step (a fine 3D run takes minutes).
STEPS = Mesh().steps_per_period
GRID_3D = {level: (STEPS,) for level in MESH_LEVELS_3D}
QUICK_GRID_3D = {"coarse": (STEPS,)}
CASES = {2: "case", 3: "case3d"}  # the case folder under runs/<scene> of each geometry
GAP_KEPT = 0.85  # the largest share of H - A, the plate's lowest, a grown bed's CFD ran to


def ranks_for(ranks: int | None) -> int:
    """`ranks`, or serial when none are asked for: the study `scaling` measured every level of
    the quarter tank (7509 to 66348 cells) no faster on two ranks of this 2-core machine than
    on one, the slice's too (docs/results/speed.md, "How a finer grid costs")."""
    return 1 if ranks is None else ranks


def case_dir(folder: RunFolder, dims: int, *, grown: bool = False) -> Path:
    """The case folder of a geometry; `grown`: the heap's feedback's, on the grown bed (in
    the heap setting's folder: the bed it grows depends on the heap)."""
    return folder.heaps / f"{CASES[dims]}-grown" if grown else folder.root / CASES[dims]


# OpenFOAM's fileName::stripInvalid drops these from a case path, and its tools then fail.
UNSAFE_PATH = re.compile(r"[\s\"'\\;$]")


def check_case_path(where: Path) -> None:
    """Refuse a case path OpenFOAM's tools would mangle, before anything is written."""
    full = str(Path(where).resolve())
    if bad := UNSAFE_PATH.search(full):
        raise OptionError(
            f"--runs: the case path {full!r} holds {bad.group()!r}, which OpenFOAM strips from "
            "file names (its tools then fail); allowed: a runs folder whose full path has no "
            "spaces, quotes, backslashes, ';' or '$'"
        )


def _suffix(dims: int) -> str:
    return "" if dims == 2 else "3d"


def start_field(scene: Scene, dims: int) -> Any:
    """The velocity a run starts with (`[mesh] start`): rest (None), or the potential flow of
    the same geometry at t = 0 (`potential.start_velocity`, `potential3d.start_velocity`), a
    function of the cell centres."""
    from pipeline.tiers import potential, potential3d

    if scene.mesh.start == "rest":
        return None
    flow = potential.start_velocity if dims == 2 else potential3d.start_velocity
    return lambda centres: flow(scene, centres)


def generate(
    scene: Scene,
    folder: RunFolder,
    *,
    ranks: int | None = None,
    dims: int = 2,
    replace: bool = False,
) -> Path:
    """runs/<scene>/case (the slice) or case3d (the quarter tank): the case of `scene`,
    decomposed for `ranks` (default `ranks_for`; an unchanged case is left untouched),
    under the case's lock. A solved case of other inputs is refused, or with `replace` kept
    aside (`case.generate`)."""
    from pipeline.foam import case

    ranks = ranks_for(ranks)
    where = case_dir(folder, dims)
    check_case_path(where)
    start = time.perf_counter()
    path = case.generate(
        scene,
        where,
        n_subdomains=case.check_ranks(ranks),
        dims=dims,
        on_other="aside" if replace else "refuse",
        lock=folder.solving(where),  # never rewritten under a running solver
        water=water(),
    )
    cells = case.read_record(path)["cells"]
    entry = {"wall_s": time.perf_counter() - start, "cells": cells}
    folder.record(f"generate{_suffix(dims)}", entry)
    return path


def solve(
    scene: Scene,
    folder: RunFolder,
    *,
    ranks: int | None = None,
    progress: bool = True,
    dims: int = 2,
) -> dict[str, Any]:
    """Run the generated case until periodic (a periodic case returns at once), on `ranks`
    (default `ranks_for`)."""
    from pipeline.foam import case, runner

    ranks = ranks_for(ranks)
    where = case_dir(folder, dims)
    if not (where / case.CASE_JSON).is_file():
        tier = " --tier foam3d" if dims == 3 else ""
        raise OptionError(f"no case in {where}; run `heapfoam generate {scene.name}{tier}` first")
    with folder.solving(where):  # one process a case: a second `solve` is refused
        result = runner.solve(
            scene, where, ranks=ranks, progress=progress, initial=start_field(scene, dims)
        )
    return _record_solve(folder, f"solve{_suffix(dims)}", result, ranks)


def _record_solve(folder: RunFolder, name: str, result: Any, ranks: int) -> dict[str, Any]:
    """stages.json's entry `name` of a runner.solve result."""
    entry = {
        "periods": result.periods,
        "converged": result.converged,
        "change": result.change,
        "changes": list(result.changes),
        "cells": result.cells,
        "ranks": ranks,
    }
    if result.stage_seconds:  # a finished case returns at once: keep the times of the real run
        entry["stage_seconds"] = result.stage_seconds
    else:
        entry["stage_seconds"] = folder.recorded().get(name, {}).get("stage_seconds", {})
    folder.record(name, entry)
    return entry


def run_grown(
    scene: Scene, folder: RunFolder, bed_height: Any, *, dims: int, ranks: int | None = None
) -> BedPressure:
    """The bed pressure of the CFD on a grown bed (`bed_height` as `case.generate` takes it),
    in runs/<scene>/case-grown (case3d-grown): the case generated again on that bed and run
    until periodic. The mesh of a grown bed has the flat one's cells (`foam.bedmesh` moves
    only its points), so a run starts from the velocity the last one ended with, a whole
    period's phase, and settles in fewer periods than from rest."""
    from pipeline.foam import case, runner
    from pipeline.foam.foamcase import FoamCase

    ranks = ranks_for(ranks)
    where = case_dir(folder, dims, grown=True)
    with folder.solving(where):  # the scratch case of each update: regenerated, then run
        last = FoamCase(where).times() if (where / case.CASE_JSON).is_file() else []
        previous = runner.read_vectors((last[-1].path / "U").read_text()) if last else None
        case.generate(
            scene,
            where,
            n_subdomains=ranks,
            dims=dims,
            bed_height=bed_height,
            on_other="discard",
            water=water(),
        )
        same_cells = previous is not None and len(previous) == case.read_record(where)["cells"]
        start = (lambda centres: previous) if same_cells else start_field(scene, dims)
        result = runner.solve(scene, where, ranks=ranks, progress=False, initial=start)
    _record_solve(folder, f"solve{_suffix(dims)}-grown", result, ranks)  # the last one
    return (Foam() if dims == 2 else Foam3D()).read(scene, where)


class Foam(Rung, RunsCase, FeedsBack, Described):
    name = "foam"
    rung = 3
    twin = "foam3d"  # the same CFD in the quarter tank
    archive = "pressure.nc"
    samples_interior = True
    grid, quick_grid, levels = GRID, QUICK_GRID, MESH_LEVELS

    def setting(self, level: str, time_scheme: str, steps: int) -> Setting:
        return Setting(self.name, self.levels[level], level, time_scheme, steps)

    def settings(self, *, quick: bool = False) -> list[Setting]:
        grid = self.quick_grid if quick else self.grid
        schemes = ("backward",) if quick or self.dims == 3 else TIME_SCHEMES
        return [
            self.setting(lv, s, n) for lv, steps in grid.items() for s in schemes for n in steps
        ]

    def reference(self, *, quick: bool = False) -> Setting:
        grid = self.quick_grid if quick else self.grid
        level = list(grid)[-1]
        return self.setting(level, "backward", max(grid[level]))

    def default(self, scene: Scene) -> Setting:
        m = scene.mesh
        return self.setting(m.level, m.time_scheme, m.steps_per_period)

    def label(self, s: Setting) -> str:
        return f"{self.name} {s.level} {s.time_scheme} {s.steps_per_period}"

    def apply(self, scene: Scene, s: Setting) -> Scene:
        return scene.replace(
            "mesh", level=s.level, time_scheme=s.time_scheme, steps_per_period=s.steps_per_period
        )

    def generate(
        self, scene: Scene, folder: RunFolder, *, ranks: int | None = None, replace: bool = False
    ) -> Path:
        return generate(scene, folder, ranks=ranks, dims=self.dims, replace=replace)

    def solve(
        self, scene: Scene, folder: RunFolder, *, ranks: int | None = None, progress: bool = True
    ) -> dict[str, Any]:
        return solve(scene, folder, ranks=ranks, progress=progress, dims=self.dims)

    def on_grown_bed(
        self, scene: Scene, bed: BedPressure, like: Any, grid: tuple[Any, ...], folder: RunFolder
    ) -> Grown:
        """The case on the grown bed (`run_grown`: in the run folder, the flat mesh's points
        lifted onto the heap), at the scene's mesh level; its p_s fitted on the grown surface
        where it was read. Past GAP_KEPT of the plate's lowest position the last field holds
        (None): the moving mesh would close the gap."""
        W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
        lowest = (scene.gap.height - scene.forcing.amplitude) / W

        def grown(h: Any) -> Any:
            if float(np.max(h)) > GAP_KEPT * lowest:
                return None
            height = bed_height(grid, h, W)
            run = run_grown(scene, folder, height, dims=self.dims)
            # where p_s was read [m]: the surface line (x,), or the grid (x (1, n), z (m, 1))
            at = (run.x,) if run.z is None else (run.x[None, :], run.z[:, None])
            where = tuple(v / W for v in at)
            return surface_fit(like, where, height(*at) / W, suction(scene, run.p_s) / P0)

        return grown

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        """The bed pressure of the solved case in runs/<scene>/case (wall time: the CFD's),
        read under the case's shared lock: refused while a process writes the case."""
        solved = folder.recorded().get(f"solve{_suffix(self.dims)}", {})
        cfd = sum(solved.get("stage_seconds", {}).values()) or None
        where = case_dir(folder, self.dims)
        with folder.reading(where):
            return self.read(scene, where, cfd_wall_s=cfd)

    def read(self, scene: Scene, where: Path, *, cfd_wall_s: float | None = None) -> BedPressure:
        """The bed pressure of the solved case in `where`."""
        from pipeline.foam import bedfit

        ds = bedfit.extract(scene, where, cfd_wall_s=cfd_wall_s)
        return BedPressure.from_dataset(ds, tier=self.name)

    def measure(
        self, scene: Scene, setting: Setting, workdir: Any, *, x: Any, ranks: int, repeats: int
    ) -> Measurement:
        """One whole CFD run (mesh tools and solver); its result is kept in result.json
        beside the case, so an interrupted bench loses nothing it measured and a repeated one
        reruns only what changed."""
        from pipeline.foam import bedfit, case, runner

        folder = Path(workdir) / scene.name / self.label(setting).replace(" ", "-")
        scene = self.apply(scene, setting)
        where = case.generate(
            scene,
            folder / "case",
            n_subdomains=ranks,
            dims=self.dims,
            on_other="discard",
            water=water(),
        )
        record = (where / case.CASE_JSON).read_text()
        kept = folder / "result.json"
        result = json.loads(kept.read_text()) if kept.is_file() else {}
        if result.get("case") != record or result.get("ranks") != ranks:
            case.clean_outputs(where)  # time a whole run, not a resumed one
            solved = runner.solve(
                scene, where, ranks=ranks, progress=False, initial=start_field(scene, self.dims)
            )
            result = {
                "case": record,
                "ranks": ranks,
                "wall_s": sum(solved.stage_seconds.values()),
                "cells": solved.cells,
                "periods": solved.periods,
                "converged": solved.converged,
            }
            write_if_changed(kept, json.dumps(result))
        if "fit_periods" not in result:  # the profile, fitted as pressure.nc fits it
            ds = bedfit.extract(scene, where)
            result |= {
                "fit_periods": ds.attrs["fit_periods"],
                "change": ds.attrs["periodic_change"],
                "x": ds["x"].values.tolist(),
                "p_s": ds["p_s"].values.tolist(),
            }
            write_if_changed(kept, json.dumps(result))
        return Measurement(
            wall_s=result["wall_s"],
            x=result["x"],
            p_s=result["p_s"],
            cells=result["cells"],
            periods=result["periods"],
            converged=result["converged"],
            change=result["change"],
            fit_periods=result["fit_periods"],
        )

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        return [("OpenFOAM: viscosity, nonlinearity, Darcy bed", bed.attrs["projection_ratio"])]

    def notes(self, bed: BedPressure) -> list[str]:
        a = bed.attrs
        return [
            f"CFD{' (3D)' if self.dims == 3 else ''}: {a['cells']} cells, periodic change "
            f"{a['periodic_change']:.2e} (tolerance {a['periodic_tolerance']:.0e}: "
            f"{a['periodic']}), fitted over [{a['fit_t0_s']:.4f}, {a['fit_t1_s']:.4f}] s."
        ]


class Foam3D(Foam):
    """The quarter tank: the plate as it is, a box hole W x b x t_p (docs/design.md, "Three
    dimensions"). Run
    only when asked for (`--tier foam3d`, the bench): a run takes minutes on 2 cores."""

    name = "foam3d"
    rung = 4
    dims = 3
    twin = "foam"
    on_request = True
    archive = "pressure-foam3d.nc"
    samples_interior = False  # the plan-view heap reads the harmonic extension of p_s(x, z)
    grid, quick_grid, levels = GRID_3D, QUICK_GRID_3D, MESH_LEVELS_3D

    def read(self, scene: Scene, where: Path, *, cfd_wall_s: float | None = None) -> BedPressure:
        """p_s(z, x) on the bed-surface grid, fitted over the centreline's window; the
        centreline's time series, column and bed rows as in pressure.nc."""
        from pipeline.archive import cf
        from pipeline.foam import bedfit

        line = super().read(scene, where, cfd_wall_s=cfd_wall_s)
        grid = bedfit.surface_grid(
            scene,
            where,
            fit_t1=float(line.attrs["fit_t1_s"]),
            periods=int(line.attrs["fit_periods"]),
        )
        pa = "Pa"
        extra = line.extra.drop_vars(["p_mean", "residual"]).assign(
            p_mean=(("z", "x"), grid.fit.mean, cf(pa, "mean bed-surface pressure over the fit")),
            residual=(
                ("z", "x"),
                grid.fit.residual,
                cf(pa, "rms over the fit window of what the first harmonic leaves"),
            ),
        )
        attrs = {
            **line.attrs,
            "plate_half_span_m": float(0.5 * scene.plate.span),
            "title": f"bed pressure of {scene.name} (OpenFOAM, 3D quarter tank)",
        }
        return BedPressure(
            tier=self.name,
            x=grid.x,
            z=grid.z,
            p_s=grid.fit.p_s,
            p_c=grid.fit.p_c,
            p0=line.p0,
            half_width=line.half_width,
            length=line.length,
            bed_depth=line.bed_depth,
            breadth=scene.tank.half_span,
            interior=line.interior,
            attrs=attrs,
            extra=extra,
            variable_attrs=line.variable_attrs,
        )

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        return [
            (
                "OpenFOAM in the real 3D tank: viscosity, the Darcy bed, the plate's sides",
                bed.projection(),
            )
        ]


register(Foam())
register(Foam3D())

"""The `heapfoam` command line (docs/design.md, "Contracts and the command line").

Exit status: 0 success, 1 a failure at run time (a solver, I/O, a held lock), 2 bad usage or a
bad scene, 130 interrupted. An error prints one line; a solver's keeps its log tail's lines.
A registry's choices are read when an option is checked or shown (`Names`) and each handler
imports what it runs: `heapfoam --help` and `show` load no tier, no xarray and no matplotlib.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from pipeline import __version__
from pipeline.errors import HeapfoamError, OptionError
from pipeline.runfolder import DEFAULT_RUNS, RunFolder, bench_folder
from pipeline.scene import (
    GRAVITY,
    MESH_LEVELS,
    SECTIONS,
    Scene,
    builtin_names,
    load_scene,
    parse_overrides,
    with_overrides,
)

NP_DEFAULT = "default: serial, as tiers.foam.ranks_for"
ACCURACY_HELP = (
    "bed-pressure error allowed (0.02 = 2 %%): the cheapest tier and mesh that meets it in the "
    "measured Pareto data (make bench)"
)


def derived(scene: Scene) -> dict[str, Any]:
    """The numbers a scene implies, with their units in the key names."""
    from pipeline import theory

    fail = theory.failure(scene)
    tau = theory.tau(scene)
    onset = theory.repose_onset(scene.bed.repose_angle)
    f = scene.forcing.frequency
    return {
        "p0_pa": theory.pressure_amplitude(scene),
        "tau_s": tau,
        "epsilon": theory.epsilon(scene),
        "repose_onset_t": onset,
        "repose_onset_s": onset * tau,
        "repose_onset_cycles": onset * tau * f,
        "darcy_factor": theory.darcy_factor(scene),
        "forcing_to_resistance": 1.0 / (f * tau),
        "period_s": 1.0 / f,
        "gap_to_half_width": scene.gap.height / scene.plate.half_width,
        "amplitude_to_gap": scene.forcing.amplitude / scene.gap.height,
        "lid_parameter": scene.omega**2 * scene.tank.water_depth / GRAVITY,
        "stokes_layer_m": math.sqrt(2.0 * scene.fluid.kinematic_viscosity / scene.omega),
        "failure": {
            "fails": fail.fails,
            "weight_ratio": fail.weight_ratio,
            "half_extent_m": fail.half_extent,
            "depth_m": fail.depth,
            "phase_start": fail.phase_start,
            "phase_end": fail.phase_end,
        },
    }


def plate_water(scene: Scene, shapes: Any, **options: Any) -> Any:
    """The added mass of the plate FEM's water (`tiers.water()`), the tiers loaded only when
    a plate is solved: `show` of a plate its run folder keeps starts without them."""
    from pipeline import tiers

    wet = tiers.water()
    assert wet is not None, "a built-in tier wets the plate (potential3d)"
    return wet(scene, shapes, **options)


def show_data(scene: Scene, folder: RunFolder | None = None) -> dict[str, Any]:
    """What `show` prints; `folder`: the run folder that keeps the solved plate FEM."""
    out: dict[str, Any] = {"scene": scene.to_dict(), "derived": derived(scene)}
    if scene.plate.kind != "flexible":
        return out
    from pipeline import plate  # the FEM loads scipy: only a bending plate needs it

    shown = plate.shown(scene, plate_water, kept=None if folder is None else folder.plate_fem)
    f = scene.forcing.frequency
    out["drive"] = {
        "frequency_hz": f,
        "shape": "measured (deflection_x, deflection_w)"
        if scene.plate.measured
        else scene.plate.model,
        "shape_nodes_m": shown["shape_nodes_m"],
    }
    if scene.plate.has_material:
        out["plate_modes"] = [vars(m) for m in plate.paper_modes(scene)]
        beam = plate.Beam.of(scene)
        dry, wet = beam.frequencies(3, wet=False), beam.frequencies(3, wet=True)
        out["beam_modes"] = [
            {"mode": k + 1, "f_dry_hz": d, "f_wet_hz": w}
            for k, (d, w) in enumerate(zip(dry, wet, strict=True))
        ]
        out["drive"]["nearest_beam_mode"] = 1 + min(range(len(wet)), key=lambda k: abs(wet[k] - f))
        out["plate_fem_modes"] = shown["plate_fem_modes"]
        out["drive"]["plate_fem"] = shown["plate_fem_drive"]
    return out


# The unit `show` prints after a derived number, by its key: the suffix of the key's name,
# else this table (a scene value's unit is its field's, `scene_unit`). "-": dimensionless.
UNIT_SUFFIXES = {"_pa": "Pa", "_s": "s", "_m": "m", "_hz": "Hz", "_cycles": "plate cycles"}
UNITS = {
    "repose_onset_t": "tau",  # t~ = t / tau
    "phase_start": "period",  # a fraction of the plate's period
    "phase_end": "period",
    **dict.fromkeys(
        (
            "epsilon",
            "darcy_factor",
            "forcing_to_resistance",
            "gap_to_half_width",
            "amplitude_to_gap",
            "lid_parameter",
            "weight_ratio",
            "rod_to_amplitude",
            "mode",
            "nearest_beam_mode",
            "accuracy",
            "measured_error",
            "slice_error",
            "cells_per_half_width",
            "steps_per_period",
        ),
        "-",
    ),
}


def scene_unit(section: str, key: str) -> str:
    """A scene key's unit, from its field's metadata ("-" for a number without one)."""
    cls = SECTIONS.get(section)
    meta = {f.name: f.metadata for f in dataclasses.fields(cls)}.get(key, {}) if cls else {}
    unit = meta.get("unit", "")
    return "-" if unit == "1" else unit


def unit_of(path: tuple[str, ...], key: str) -> str:
    """The unit of the number at `path` + `key` in `show_data`'s tree ("" if none known)."""
    if path[:1] == ("scene",) and len(path) == 2:
        if path[1] == "overrides":  # "section.key" = value
            return scene_unit(*key.split(".", 1)) if "." in key else ""
        return scene_unit(path[1], key)
    if key in UNITS:
        return UNITS[key]
    return next((unit for end, unit in UNIT_SUFFIXES.items() if key.endswith(end)), "")


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _shown(path: tuple[str, ...], key: str, value: Any) -> str:
    """A value as `show` prints it: a number or a list of numbers with its unit in brackets,
    a table inline, anything else as it is."""
    if isinstance(value, dict):
        inner = ", ".join(f"{k} = {_shown((*path, key), k, v)}" for k, v in value.items())
        return f"{{{inner}}}"
    if isinstance(value, list):
        text = f"[{', '.join(_fmt(v) for v in value)}]"
        numbers = all(_is_number(v) for v in value)
    else:
        text, numbers = _fmt(value), _is_number(value)
    unit = unit_of(path, key) if numbers else ""
    return f"{text} [{unit}]" if unit else text


def _print_tree(data: dict[str, Any], path: tuple[str, ...] = ()) -> None:
    indent = "  " * len(path)
    for key, value in data.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            _print_tree(value, (*path, key))
        elif value and isinstance(value, list) and all(isinstance(v, dict) for v in value):
            print(f"{indent}{key}:")
            for item in value:
                fields = ", ".join(f"{k} = {_shown((*path, key), k, v)}" for k, v in item.items())
                print(f"{indent}  - {fields}")
        else:
            print(f"{indent}{key} = {_shown(path, key, value)}")


def cmd_scenes(args: argparse.Namespace) -> None:
    for name in builtin_names():
        print(f"{name:18s} {load_scene(name).description}")


def fidelity_data(choice: Any) -> dict[str, Any]:
    """A `fidelity.Choice` as --json shows it."""
    return {
        **{k: v for k, v in vars(choice.setting).items() if v not in ("", 0)},
        "setting": choice.setting.label,
        "measured_error": choice.error,
        "measured_wall_s": choice.wall_s,
        "basis": choice.basis,
        "slice_error": choice.slice_error,
        "source": choice.source,
    }


HEAP_ACCURACY_HELP = (
    "heap-answer error allowed (0.01 = 1 %%): the cheapest heap grid whose onset (and final "
    "shape, past the onset) is within it of the finest grid the study scaling measured"
)


def heap_grid(scene: Scene, accuracy: float, dims: int, runs: Path) -> tuple[Scene, Any]:
    """`scene` on the cheapest heap grid within `accuracy` (`fidelity.heap_grid`) for a bed
    pressure of `dims` dimensions, and that choice."""
    from pipeline import fidelity

    scaling, path = fidelity.load(bench_folder(runs), fidelity.SCALING)
    past = scene.heap.regime == "past-repose"
    grid = fidelity.heap_grid(accuracy, dims, past, scaling, source=str(path))
    key = "cells" if dims == 2 else "plan_cells"
    return scene.replace("heap", **{key: grid.cells}), grid


def grid_line(accuracy: float, grid: Any) -> str:
    return (
        f"--accuracy {accuracy:g}: {grid.stage} on {grid.cells} cells along x (measured "
        f"change {grid.error:.2%} from {grid.finest} cells, {grid.wall_s:.3g} s)"
    )


def choose(scene: Scene, accuracy: float, runs: Path) -> Any:
    """The cheapest setting within `accuracy`, the 2D slice's error on `scene` counted."""
    from pipeline import fidelity

    pareto, path = fidelity.load(bench_folder(runs))
    slices = fidelity.slice_errors(scene) + fidelity.cfd_3d_slices(scene, bench_folder(runs))
    return fidelity.choose(scene, accuracy, pareto, source=str(path), slices=slices)


def ranks(text: str) -> int:
    """--np: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: a whole number >= 1 (1: serial)")
    return value


def scene_of(args: argparse.Namespace) -> Scene:
    """The scene a command names, with its `--set` overrides."""
    return with_overrides(load_scene(args.scene), parse_overrides(args.set or []))


def folder_of(scene: Scene, args: argparse.Namespace) -> RunFolder:
    return RunFolder.of(scene, runs_of(args))


def runs_of(args: argparse.Namespace) -> Path:
    """--runs: a folder name; '' would write into the current folder unseen."""
    if not str(args.runs).strip():
        raise OptionError("--runs ''; allowed: a folder path (default: runs)")
    return Path(args.runs)


def json_text(data: Any) -> str:
    """`data` as strict JSON for --json: a NaN or infinite number (a value that does not
    exist, such as the failure phase of a bed that does not fail) is null."""

    def finite(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: finite(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [finite(v) for v in value]
        return value

    return json.dumps(finite(data), indent=2, sort_keys=True, allow_nan=False)


def figure_suffixes() -> list[str]:
    """The image suffixes matplotlib writes (its Agg canvas's file types)."""
    from matplotlib.figure import Figure

    return sorted(Figure().canvas.get_supported_filetypes())


def check_plate_figure(scene: Scene, path: str) -> None:
    """Refuse --plate-figure before any computation: a plate without the FEM's material, an
    image type matplotlib cannot write, or a folder that does not exist."""
    if scene.plate.kind != "flexible" or not scene.plate.has_material:
        raise OptionError(
            f"--plate-figure {path}: scene {scene.name!r} has a {scene.plate.kind} plate"
            + ("" if scene.plate.kind != "flexible" else " without its material")
            + "; the plate figure needs a flexible plate with youngs_modulus, poisson_ratio and "
            "density (e.g. flexible-60hz)"
        )
    suffix = Path(path).suffix.lower().removeprefix(".")
    allowed = figure_suffixes()
    if suffix not in allowed:
        raise OptionError(
            f"--plate-figure {path}: image type {suffix or '(no suffix)'!r} unknown; allowed "
            f"suffixes: {', '.join('.' + s for s in allowed)}"
        )
    folder = Path(path).parent
    if not folder.is_dir():
        raise OptionError(f"--plate-figure {path}: no folder {str(folder)!r} to write it in")


def cmd_show(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    if args.template:
        from pipeline.scene import template

        given = [
            k for k in ("json", "accuracy", "plate_figure") if getattr(args, k) not in (None, False)
        ]
        if given:
            other = "--" + given[0].replace("_", "-")
            raise OptionError(f"--template and {other} both given; allowed: one of them")
        print(template(scene), end="")
        return
    if args.plate_figure:
        check_plate_figure(scene, args.plate_figure)
    data = show_data(scene, folder_of(scene, args))
    from pipeline import theory  # derived() clips the depth at the bed: say whether it did

    data["derived"]["failure"]["depth_clipped_at_bed"] = theory.failure(scene).depth_clipped_at_bed
    if args.accuracy is not None:
        data["fidelity"] = {
            "accuracy": args.accuracy,
            **fidelity_data(choose(scene, args.accuracy, runs_of(args))),
        }
    if args.plate_figure:
        from pipeline import plate, plots

        shapes = plate.fem_shapes(scene, plate_water, kept=folder_of(scene, args).plate_fem)
        plots.save(plots.plate_shapes(shapes), args.plate_figure)
    if args.json:
        print(json_text(data))
    else:
        _print_tree(data)


def cmd_heap(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    changes = {
        key: value
        for key, value in (
            ("model", args.model),
            ("scheme", args.scheme),
            ("cells", args.cells),
            ("t_end", args.t_end),
            ("cfl", args.cfl),
            ("regime", "past-repose" if args.past_repose else None),
            ("feedback", "on" if args.feedback else None),
        )
        if value is not None
    }
    if changes:
        scene = scene.replace("heap", **changes)
    from pipeline import stages, tiers

    pressure = args.pressure or first_rung()
    if args.accuracy is not None:
        if args.cells is not None:
            raise OptionError("--cells and --accuracy both given; allowed: one of them")
        dims = tiers.TIERS.get(pressure).dims
        scene, grid = heap_grid(scene, args.accuracy, dims, runs_of(args))
        print(grid_line(args.accuracy, grid))

    ds = stages.heap(
        scene, folder_of(scene, args), pressure=pressure, field=args.field, out=args.out
    )
    print(
        f"{ds.attrs['model']} on {pressure} pressure ({ds.attrs['bed_field']}), "
        f"{ds.attrs['scheme']}: stopped at {ds.attrs['stop']} t~ = {ds.attrs['t_stop']:.5f} "
        f"({ds['time_s'].values[-1]:.1f} s, {ds['cycles'].values[-1]:.0f} cycles), "
        f"centre h/W = {float(ds['h'].values[-1].flat[0]):.5f}"
    )
    if ds.attrs.get("regime") == "past-repose":
        a = ds.attrs
        print(
            f"onset t~ = {a['t_onset']:.5f} ({a['t_onset_s']:.1f} s), centre h/W there "
            f"{a['h_centre_onset']:.5f}; final shape from t~ = {a['t_final']:.5f} "
            f"({a['t_final_s']:.1f} s), final/onset = {a['final_onset_ratio']:.4f}; moved by "
            f"avalanches {a['avalanche_volume']:.4g}, at rest off the failed bed "
            f"{a['volume_at_rest']:.4g} (in W units)\nwhat ended the growth: {a['growth_limit']}"
        )


def case_tier(name: str) -> Any:
    """The tier `name`, which runs an OpenFOAM case (`tiers.RunsCase`)."""
    from pipeline import tiers

    return tiers.requiring(name, tiers.RunsCase, "runs an OpenFOAM case")


def cmd_generate(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    if args.level is not None:  # another mesh is another scene, in a folder of its own
        scene = scene.replace("mesh", level=args.level)
    tier = case_tier(args.tier or cfd_tiers()[0])
    folder = folder_of(scene, args)
    print(tier.generate(scene, folder, ranks=args.np, replace=args.replace))


def cmd_solve(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    entry = case_tier(args.tier or cfd_tiers()[0]).solve(
        scene, folder_of(scene, args), ranks=args.np
    )
    if args.json:
        print(json_text(entry))
        return
    state = "periodic" if entry["converged"] else "NOT periodic"
    print(
        f"{entry['periods']} periods, {state} (change {entry['change']:.2e}), "
        f"{entry['cells']} cells"
    )


def cmd_extract(args: argparse.Namespace) -> None:
    from pipeline import archive, stages

    scene = scene_of(args)
    path = stages.extract(scene, folder_of(scene, args), tier=args.tier or top_tier())
    ds = archive.read(path)
    print(f"{path}: projection on (2.1)'s mode / P0 = {ds.attrs['projection_ratio']:.4f}")


def cmd_compare(args: argparse.Namespace) -> None:
    from pipeline import stages

    scene = scene_of(args)
    print(stages.compare(scene, folder_of(scene, args)).read_text())


def cmd_run(args: argparse.Namespace) -> None:
    from pipeline import stages

    scene = scene_of(args)
    setting, chosen = None, None
    if args.level is not None:
        if args.accuracy is not None:
            raise OptionError("--level and --accuracy both given; allowed: one of them")
        scene = scene.replace("mesh", level=args.level)
    if args.past_repose or args.feedback:
        regime = "past-repose" if args.past_repose else scene.heap.regime
        feedback = "on" if args.feedback else scene.heap.feedback
        scene = scene.replace("heap", regime=regime, feedback=feedback)
    if args.accuracy is not None:
        choice = choose(scene, args.accuracy, runs_of(args))
        setting = choice.setting
        chosen = {"accuracy": args.accuracy, **fidelity_data(choice)}
        grids = []
        for dims in (2, 3):  # the slice's heaps and the plan view's
            try:
                scene, grid = heap_grid(scene, args.accuracy, dims, runs_of(args))
            except OptionError as exc:  # a grid as fine as the finest measured: the scene's
                chosen[f"heap_grid_{dims}d"] = {"kept": str(exc)}
                grids.append(f"{exc}; the scene's heap grid is kept")
                continue
            chosen[f"heap_grid_{dims}d"] = vars(grid)
            grids.append(grid_line(args.accuracy, grid))
        if not args.json:
            print(
                f"--accuracy {args.accuracy:g}: {setting.label} (measured error "
                f"{choice.error:.2%} on {choice.basis}, {choice.wall_s:.3g} s)"
            )
            print("\n".join(grids))
    runs = runs_of(args)
    summary = stages.run(
        scene, runs, ranks=args.np, setting=setting, tier=args.tier, replace=args.replace
    )
    if args.json:
        folder = RunFolder.of(setting.apply(scene) if setting else scene, runs)
        data = {"scene": scene.name, "summary": str(summary), "stages": folder.recorded()}
        print(json_text(data | ({"fidelity": chosen} if chosen else {})))
    else:
        print(summary.read_text())


def cmd_bench(args: argparse.Namespace) -> None:
    from pipeline import studies  # matplotlib-heavy studies load only when asked for

    out = bench_folder(runs_of(args))
    path = studies.run(out, args.study, quick=args.quick, ranks=args.np, pages=args.pages)
    print(path.read_text())


def cmd_sweep(args: argparse.Namespace) -> None:
    from pipeline.sweep import workflow  # Snakemake's world loads only when asked for

    workflow.sweep(
        args.spec,
        runs=runs_of(args),
        cores=args.cores,
        profile=None if args.profile is None else Path(args.profile),
        dry_run=args.dry_run,
        retry=args.retry,
        quiet=args.quiet,
    )


def cmd_collect(args: argparse.Namespace) -> None:
    from pipeline.sweep import collect

    print(collect.collect_named(runs_of(args), args.name))


def with_set(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument(
        "--set",
        action="append",
        metavar="SECTION.KEY=VALUE",
        help="change a scene value, validated as the scene file is (repeatable); the scene "
        "is then named after its changes",
    )


class Names(Sequence[str]):
    """A registry's names as an option's `choices`, listed when first checked or shown (the
    option given, or --help): a command loads the tiers only once it needs them, so a bad
    scene is refused before they load. An option of `Names` has a metavar (argparse lists
    the choices of one without) and a default of None, its handler's to resolve."""

    def __init__(self, names: Callable[[], Iterable[str]]) -> None:
        self._names, self._listed = names, None

    def _list(self) -> list[str]:
        if self._listed is None:
            self._listed = list(self._names())
        return self._listed

    def __getitem__(self, i: Any) -> Any:
        return self._list()[i]

    def __len__(self) -> int:
        return len(self._list())


def with_json(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("--json", action="store_true", help="machine-readable output")


def show_options(show: argparse.ArgumentParser) -> None:
    show.add_argument("scene", help="built-in scene name or path to a scene TOML file")
    with_set(show)
    with_json(show)
    show.add_argument("--accuracy", type=float, help=ACCURACY_HELP)
    show.add_argument(
        "--template",
        action="store_true",
        help="print the scene as a scene file: every key with its value, and its meaning, "
        "unit, allowed values and default as comments (loadable as it is)",
    )
    show.add_argument(
        "--plate-figure",
        metavar="PATH",
        help="write the plate FEM's wet modes and forced shapes at 30, 60, 90 Hz (flexible)",
    )


def cfd_tiers() -> list[str]:
    from pipeline import tiers

    return [t.name for t in tiers.ladder() if isinstance(t, tiers.RunsCase)]


def ladder_names() -> list[str]:
    from pipeline import tiers

    return [t.name for t in tiers.ladder()]


def first_rung() -> str:
    """--pressure's default: the cheapest tier."""
    return ladder_names()[0]


def top_tier() -> str:
    """extract's default: the CFD of a plain run, not the 3D one asked for by name."""
    from pipeline import tiers

    return tiers.top().name


def with_cfd_tier(cmd: argparse.ArgumentParser, text: str) -> None:
    cmd.add_argument(
        "--tier", choices=Names(cfd_tiers), metavar="TIER", help=f"{text}: %(choices)s"
    )


def generate_options(generate: argparse.ArgumentParser) -> None:
    generate.add_argument("scene")
    with_set(generate)
    generate.add_argument("--level", choices=list(MESH_LEVELS), help="mesh level (default: scene)")
    with_cfd_tier(generate, "the slice or the 3D tank (default: the slice)")
    generate.add_argument("--np", type=ranks, help=f"MPI ranks to decompose for ({NP_DEFAULT})")
    with_replace(generate)


def with_replace(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument(
        "--replace",
        action="store_true",
        help="a solved case made from other inputs is moved aside (<case>.replaced-<digest>) "
        "instead of refused; nothing is deleted",
    )


def solve_options(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("scene")
    with_set(cmd)
    cmd.add_argument("--np", type=ranks, help=f"MPI ranks (1: serial; {NP_DEFAULT})")
    with_json(cmd)
    with_cfd_tier(cmd, "the case to run (default: the slice)")


def run_options(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument("scene")
    with_set(cmd)
    cmd.add_argument("--np", type=ranks, help=f"MPI ranks (1: serial; {NP_DEFAULT})")
    with_json(cmd)
    cmd.add_argument(
        "--accuracy", type=float, help=f"{ACCURACY_HELP}; the heap grids as `heap --accuracy`"
    )
    cmd.add_argument("--level", choices=list(MESH_LEVELS), help="CFD mesh level")
    cmd.add_argument(
        "--tier",
        choices=Names(ladder_names),
        metavar="TIER",
        help="the rung to climb to: %(choices)s (default: all but the 3D CFD)",
    )
    cmd.add_argument(
        "--past-repose", action="store_true", help="the heaps go on past the repose slope"
    )
    cmd.add_argument(
        "--feedback", action="store_true", help="the heaps' bed pressure on the grown bed"
    )
    with_replace(cmd)


def archived_names() -> list[str]:
    from pipeline import tiers

    return [t.name for t in tiers.archived()]


def extract_options(extract: argparse.ArgumentParser) -> None:
    extract.add_argument("scene")
    with_set(extract)
    extract.add_argument(
        "--tier",
        choices=Names(archived_names),
        metavar="TIER",
        help="%(choices)s (default: the 2D CFD)",
    )


def tier_names() -> list[str]:
    from pipeline import tiers

    return list(tiers.TIERS)


def field_names() -> list[str]:
    from pipeline.heap.problem import BED_FIELDS

    return list(BED_FIELDS)


def model_names() -> list[str]:
    from pipeline.heap.model import MODELS

    return list(MODELS)


def scheme_names() -> list[str]:
    from pipeline.heap.schemes import SCHEMES

    return list(SCHEMES)


def heap_options(heap: argparse.ArgumentParser) -> None:
    heap.add_argument("scene")
    with_set(heap)
    heap.add_argument(
        "--pressure",
        choices=Names(tier_names),
        metavar="TIER",
        help="the bed pressure's tier: %(choices)s (default: the first, the cheapest)",
    )
    heap.add_argument(
        "--field",
        choices=Names(field_names),
        metavar="FIELD",
        default="sampled",
        help="a tier that samples the bed: its sampled field or the harmonic extension: "
        "%(choices)s (default: %(default)s)",
    )
    heap.add_argument("--model", choices=Names(model_names), metavar="MODEL", help="%(choices)s")
    heap.add_argument("--scheme", choices=Names(scheme_names), metavar="SCHEME", help="%(choices)s")
    heap.add_argument("--cells", type=int)
    heap.add_argument("--accuracy", type=float, help=HEAP_ACCURACY_HELP)
    heap.add_argument("--t-end", type=float, help="end time t~ (default: stop at the repose slope)")
    heap.add_argument("--cfl", type=float, help="Courant number (default: the scheme's)")
    heap.add_argument(
        "--past-repose",
        action="store_true",
        help="go on past the repose slope with avalanches, to the steady shape or --t-end",
    )
    heap.add_argument(
        "--feedback",
        action="store_true",
        help="recompute the bed pressure on the grown bed (the potential tier in a slice)",
    )
    heap.add_argument(
        "--out",
        help="archive path (default runs/<scene>/heap-<pressure>.nc); nothing goes under runs/",
    )


def compare_options(compare: argparse.ArgumentParser) -> None:
    compare.add_argument("scene")
    with_set(compare)


def bench_options(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("--study", action="append", default=[], help="one study (default: all)")
    bench.add_argument("--quick", action="store_true", help="CI-sized studies")
    bench.add_argument("--np", type=ranks, default=2, help="MPI ranks of the CFD runs")
    bench.add_argument("--pages", metavar="DIR", help="rewrite the studies' blocks in DIR/*.md")


def sweep_options(sweep: argparse.ArgumentParser) -> None:
    sweep.add_argument("spec", help="built-in sweep name or path to a sweep TOML file")
    sweep.add_argument("--cores", type=int, help="local cores (default: all; with --profile: its)")
    sweep.add_argument("--profile", metavar="DIR", help="a Snakemake profile (e.g. for Slurm)")
    sweep.add_argument("--dry-run", action="store_true", help="list the jobs, run none")
    sweep.add_argument("--retry", action="store_true", help="rerun the points that failed")
    sweep.add_argument("--quiet", action="store_true", help="no line per finished point")


def collect_options(collect: argparse.ArgumentParser) -> None:
    collect.add_argument("name", help="the sweep's name")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="heapfoam", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"heapfoam {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--runs",
        default=str(DEFAULT_RUNS),
        metavar="DIR",
        help=f"the runs folder, runs/<scene> inside it (default: {DEFAULT_RUNS})",
    )
    sub = p.add_subparsers(dest="command", required=True)
    for name, options, func, text in (
        ("scenes", None, cmd_scenes, "list the built-in scenes"),
        ("show", show_options, cmd_show, "resolved scene and derived numbers"),
        ("generate", generate_options, cmd_generate, "write the OpenFOAM case runs/<scene>/case/"),
        ("solve", solve_options, cmd_solve, "run OpenFOAM until the flow is periodic (resumable)"),
        ("run", run_options, cmd_run, "every stage, from the scene to the comparison"),
        ("extract", extract_options, cmd_extract, "bed pressure archive runs/<scene>/pressure*.nc"),
        ("heap", heap_options, cmd_heap, "grow the heap on a bed pressure and archive it"),
        ("compare", compare_options, cmd_compare, "compare.png and summary.md from the archives"),
        ("bench", bench_options, cmd_bench, "the studies: runs/bench/ and the results pages"),
        ("sweep", sweep_options, cmd_sweep, "a parameter sweep through Snakemake: runs/sweeps/"),
        ("collect", collect_options, cmd_collect, "a sweep's points into runs/sweeps/<name>/"),
    ):
        cmd = sub.add_parser(name, parents=[common], help=text)
        if options is not None:
            options(cmd)
        cmd.set_defaults(func=func)
    return p


def main(argv: list[str] | None = None) -> int:
    from pipeline.foam.tools import sigterm_as_interrupt

    args = parser().parse_args(argv)  # bad usage: argparse exits with status 2
    try:
        with sigterm_as_interrupt():  # SIGTERM, SIGHUP: stop the tools, release the locks
            args.func(args)
    except HeapfoamError as exc:
        return fail(str(exc), exc.exit_status, keep_lines=exc.keeps_lines)
    except OSError as exc:  # I/O at run time: a folder that cannot be written, a full disk
        return fail(str(exc), 1)
    except KeyboardInterrupt:
        return fail("interrupted", 130)
    return 0


def fail(message: str, status: int, *, keep_lines: bool = False) -> int:
    """Print `message` as the CLI's error (on one line unless `keep_lines`); return `status`."""
    text = message.rstrip() if keep_lines else " ".join(message.split())
    print(f"heapfoam: error: {text}", file=sys.stderr)
    return status

"""The `heapfoam` command line (DESIGN section 8). Errors print one line and exit with status 2."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from pipeline import __version__, archive, fidelity, plate, stages, theory, tiers
from pipeline.errors import HeapfoamError, OptionError
from pipeline.heap.model import MODELS
from pipeline.heap.run import BED_FIELDS
from pipeline.heap.schemes import SCHEMES
from pipeline.runfolder import DEFAULT_RUNS, RunFolder, bench_folder
from pipeline.scene import (
    GRAVITY,
    MESH_LEVELS,
    Scene,
    builtin_names,
    load_scene,
    parse_overrides,
    with_overrides,
)
from pipeline.tiers import foam

ACCURACY_HELP = (
    "bed-pressure error allowed (0.02 = 2 %%): the cheapest tier and mesh that meets it in the "
    "measured Pareto data (make bench)"
)


def derived(scene: Scene) -> dict[str, Any]:
    """The numbers a scene implies, with their units in the key names."""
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


def show_data(scene: Scene) -> dict[str, Any]:
    out: dict[str, Any] = {"scene": scene.to_dict(), "derived": derived(scene)}
    if scene.plate.kind != "flexible":
        return out
    f = scene.forcing.frequency
    out["drive"] = {
        "frequency_hz": f,
        "shape": "measured (deflection_x, deflection_w)" if scene.plate.measured else "beam",
        "shape_nodes_m": plate.shape_nodes(scene),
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
    return out


def _print_tree(data: dict[str, Any], indent: str = "") -> None:
    for key, value in data.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            _print_tree(value, indent + "  ")
        elif isinstance(value, list) and all(isinstance(item, dict) for item in value):
            print(f"{indent}{key}:")
            for item in value:
                print(f"{indent}  - " + ", ".join(f"{k} = {_fmt(v)}" for k, v in item.items()))
        elif isinstance(value, list):
            print(f"{indent}{key} = [{', '.join(_fmt(v) for v in value)}]")
        else:
            print(f"{indent}{key} = {_fmt(value)}")


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def cmd_scenes(args: argparse.Namespace) -> None:
    for name in builtin_names():
        print(f"{name:18s} {load_scene(name).description}")


def fidelity_data(choice: fidelity.Choice) -> dict[str, Any]:
    return {
        **{k: v for k, v in vars(choice.setting).items() if v not in ("", 0)},
        "setting": choice.setting.label,
        "measured_error": choice.error,
        "measured_wall_s": choice.wall_s,
        "basis": choice.basis,
        "slice_error": choice.slice_error,
        "source": choice.source,
    }


def choose(scene: Scene, accuracy: float, runs: Path) -> fidelity.Choice:
    """The cheapest setting within `accuracy`, the 2D slice's error on `scene` counted."""
    pareto, path = fidelity.load(bench_folder(runs))
    slices = fidelity.slice_errors(scene)
    return fidelity.choose(scene, accuracy, pareto, source=str(path), slices=slices)


def scene_of(args: argparse.Namespace) -> Scene:
    """The scene a command names, with its `--set` overrides."""
    return with_overrides(load_scene(args.scene), parse_overrides(args.set or []))


def folder_of(scene: Scene, args: argparse.Namespace) -> RunFolder:
    return RunFolder.of(scene, Path(args.runs))


def cmd_show(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    data = show_data(scene)
    if args.accuracy is not None:
        data["fidelity"] = {
            "accuracy": args.accuracy,
            **fidelity_data(choose(scene, args.accuracy, Path(args.runs))),
        }
    if args.json:
        print(json.dumps(data, indent=2, sort_keys=True))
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
        )
        if value is not None
    }
    if changes:
        scene = scene.replace("heap", **changes)
    ds = stages.heap(
        scene, folder_of(scene, args), pressure=args.pressure, field=args.field, out=args.out
    )
    print(
        f"{ds.attrs['model']} on {args.pressure} pressure ({ds.attrs['bed_field']}), "
        f"{ds.attrs['scheme']}: stopped at {ds.attrs['stop']} t~ = {ds.attrs['t_stop']:.5f} "
        f"({ds['time_s'].values[-1]:.1f} s, {ds['cycles'].values[-1]:.0f} cycles), "
        f"centre h/W = {float(ds['h'].values[-1].flat[0]):.5f}"
    )


def cmd_generate(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    print(foam.generate(scene, folder_of(scene, args), level=args.level))


def cmd_solve(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    entry = foam.solve(scene, folder_of(scene, args), ranks=args.np)
    state = "periodic" if entry["converged"] else "NOT periodic"
    print(
        f"{entry['periods']} periods, {state} (change {entry['change']:.2e}), "
        f"{entry['cells']} cells"
    )


def cmd_extract(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    path = stages.extract(scene, folder_of(scene, args), tier=args.tier)
    ds = archive.read(path)
    print(f"{path}: projection on (2.1)'s mode / P0 = {ds.attrs['projection_ratio']:.4f}")


def cmd_compare(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    print(stages.compare(scene, folder_of(scene, args)).read_text())


def cmd_run(args: argparse.Namespace) -> None:
    scene = scene_of(args)
    setting = None
    if args.level is not None:
        if args.accuracy is not None:
            raise OptionError("--level and --accuracy both given; allowed: one of them")
        scene = scene.replace("mesh", level=args.level)
    if args.accuracy is not None:
        choice = choose(scene, args.accuracy, Path(args.runs))
        setting = choice.setting
        print(
            f"--accuracy {args.accuracy:g}: {setting.label} (measured error "
            f"{choice.error:.2%} on {choice.basis}, {choice.wall_s:.3g} s)"
        )
    summary = stages.run(scene, folder_of(scene, args), ranks=args.np, setting=setting)
    print(summary.read_text())


def cmd_bench(args: argparse.Namespace) -> None:
    from pipeline import bench  # matplotlib-heavy studies load only when asked for

    path = bench.run(bench_folder(Path(args.runs)), quick=args.quick, ranks=args.np)
    print(path.read_text())


def cmd_sweep(args: argparse.Namespace) -> None:
    from pipeline.sweep import workflow  # Snakemake's world loads only when asked for

    workflow.sweep(
        args.spec,
        runs=Path(args.runs),
        cores=args.cores,
        profile=None if args.profile is None else Path(args.profile),
        dry_run=args.dry_run,
        retry=args.retry,
        quiet=args.quiet,
    )


def cmd_collect(args: argparse.Namespace) -> None:
    from pipeline.sweep import collect

    print(collect.collect_named(Path(args.runs), args.name))


def with_set(cmd: argparse.ArgumentParser) -> None:
    cmd.add_argument(
        "--set",
        action="append",
        metavar="SECTION.KEY=VALUE",
        help="change a scene value, validated as the scene file is (repeatable); the scene "
        "is then named after its changes",
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="heapfoam", description=__doc__)
    p.add_argument("--version", action="version", version=f"heapfoam {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--runs",
        default=str(DEFAULT_RUNS),
        metavar="DIR",
        help=f"the runs folder, runs/<scene> inside it (default: {DEFAULT_RUNS})",
    )
    sub = p.add_subparsers(dest="command", required=True)

    def add(name: str, **kwargs: Any) -> argparse.ArgumentParser:
        return sub.add_parser(name, parents=[common], **kwargs)

    add("scenes", help="list the built-in scenes").set_defaults(func=cmd_scenes)
    show = add("show", help="resolved scene and derived numbers")
    show.add_argument("scene", help="built-in scene name or path to a scene TOML file")
    with_set(show)
    show.add_argument("--json", action="store_true", help="machine-readable output")
    show.add_argument("--accuracy", type=float, help=ACCURACY_HELP)
    show.set_defaults(func=cmd_show)
    generate = add("generate", help="write the OpenFOAM case runs/<scene>/case/")
    generate.add_argument("scene")
    with_set(generate)
    generate.add_argument("--level", choices=list(MESH_LEVELS), help="mesh level (default: scene)")
    generate.set_defaults(func=cmd_generate)
    for name, func, text in (
        ("solve", cmd_solve, "run OpenFOAM until the flow is periodic (resumable)"),
        ("run", cmd_run, "every stage, from the scene to the comparison"),
    ):
        cmd = add(name, help=text)
        cmd.add_argument("scene")
        with_set(cmd)
        cmd.add_argument("--np", type=int, default=2, help="MPI ranks (1: serial; default 2)")
        cmd.set_defaults(func=func)
        if name == "run":
            cmd.add_argument("--accuracy", type=float, help=ACCURACY_HELP)
            cmd.add_argument("--level", choices=list(MESH_LEVELS), help="CFD mesh level")
    extract = add("extract", help="bed pressure archive runs/<scene>/pressure*.nc")
    extract.add_argument("scene")
    with_set(extract)
    archived = [t.name for t in tiers.archived()]
    extract.add_argument("--tier", choices=archived, default=archived[-1])
    extract.set_defaults(func=cmd_extract)
    heap = add("heap", help="grow the heap on a bed pressure and archive it")
    heap.add_argument("scene")
    with_set(heap)
    heap.add_argument("--pressure", choices=list(tiers.TIERS), default=tiers.ladder()[0].name)
    heap.add_argument(
        "--field",
        choices=list(BED_FIELDS),
        default="sampled",
        help="a tier that samples the bed: its sampled field or the harmonic extension",
    )
    heap.add_argument("--model", choices=list(MODELS))
    heap.add_argument("--scheme", choices=list(SCHEMES))
    heap.add_argument("--cells", type=int)
    heap.add_argument("--t-end", type=float, help="end time t~ (default: stop at the repose slope)")
    heap.add_argument("--cfl", type=float, help="Courant number (default: the scheme's)")
    heap.add_argument(
        "--out",
        help="archive path (default runs/<scene>/heap-<pressure>.nc); nothing goes under runs/",
    )
    heap.set_defaults(func=cmd_heap)
    compare = add("compare", help="compare.png and summary.md from the archives")
    compare.add_argument("scene")
    with_set(compare)
    compare.set_defaults(func=cmd_compare)
    bench = add("bench", help="speed against error; writes runs/bench/")
    bench.add_argument("--quick", action="store_true", help="CI-sized studies")
    bench.add_argument("--np", type=int, default=2, help="MPI ranks of the CFD runs")
    bench.set_defaults(func=cmd_bench)
    sweep = add("sweep", help="a parameter sweep through Snakemake: runs/sweeps/<name>/")
    sweep.add_argument("spec", help="built-in sweep name or path to a sweep TOML file")
    sweep.add_argument("--cores", type=int, help="local cores (default: all; with --profile: its)")
    sweep.add_argument("--profile", metavar="DIR", help="a Snakemake profile (e.g. for Slurm)")
    sweep.add_argument("--dry-run", action="store_true", help="list the jobs, run none")
    sweep.add_argument("--retry", action="store_true", help="rerun the points that failed")
    sweep.add_argument("--quiet", action="store_true", help="no line per finished point")
    sweep.set_defaults(func=cmd_sweep)
    collect = add("collect", help="a sweep's points into runs/sweeps/<name>/sweep.nc")
    collect.add_argument("name", help="the sweep's name")
    collect.set_defaults(func=cmd_collect)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        args.func(args)
    except HeapfoamError as exc:
        message = " ".join(str(exc).split())  # one line, whatever the cause printed
        print(f"heapfoam: error: {message}", file=sys.stderr)
        return 2
    return 0

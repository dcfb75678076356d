"""Every result knows what it was made from (docs/design.md, "Records"): a run folder is the
scene's values, not its name; a stage of other inputs recomputes, or refuses what is costly,
naming what differs and the flag that overrides; nothing computed is deleted unasked; a
damaged record is one line naming it. Each test drives the CLI as a user would."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from pipeline import archive
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from tests.conftest import builtin_toml, heapfoam, in_process

SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
SQUARE = load_scene("square-15hz")


def run(*args: str, runs: Path) -> tuple[int, str, str]:
    out = in_process(*args, "--runs", str(runs))
    return out.returncode, out.stdout, out.stderr


def solved_case(runs: Path, *options: str) -> Path:
    """A generated case of square-15hz with what a run leaves (the committed sample's
    samples and log): a case that cost a CFD run."""
    rc, out, err = run("generate", "square-15hz", *options, runs=runs)
    assert rc == 0, err
    case = Path(out.strip())
    shutil.copytree(SAMPLE / "postProcessing", case / "postProcessing")
    shutil.copy(SAMPLE / "log.pimpleFoam", case / "log.pimpleFoam")
    return case


def entries(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_another_mesh_level_is_another_folder_and_the_solved_case_stays(tmp_path, reliability):
    runs = tmp_path / "runs"
    case = solved_case(runs)
    before = entries(case)
    rc, out, err = run("generate", "square-15hz", "--level", "medium", runs=runs)
    assert rc == 0, err
    assert Path(out.strip()) != case and Path(out.strip()).parent.name.startswith("square-15hz-")
    assert entries(case) == before
    assert json.loads((Path(out.strip()) / "case.json").read_text())["scene"]["mesh"]["level"] == (
        "medium"
    )
    reliability("`generate --level medium` beside a solved coarse case", 0, "the solved case")


def test_heap_variants_never_overwrite_each_other(tmp_path, reliability):
    runs = tmp_path / "runs"
    for options in ((), ("--model", "exner"), ("--cells", "64"), ("--t-end", "0.05")):
        rc, _, err = run("heap", "square-15hz", *options, runs=runs)
        assert rc == 0, err
    (flow,) = runs.iterdir()
    heaps = [archive.read(p).attrs for p in sorted(flow.glob("heap-*/heap-theory.nc"))]
    assert len(heaps) == 4 and len({a["inputs_sha256"] for a in heaps}) == 4
    assert {a["model"] for a in heaps} == {"paper", "exner"}
    reliability("four heap variants of one scene (--model, --cells, --t-end)", 0, "all four")


def test_a_scene_is_its_values_not_its_name(tmp_path, reliability):
    runs = tmp_path / "runs"
    rc, out, err = run("extract", "square-15hz", "--tier", "potential", runs=runs)
    assert rc == 0, err
    builtin = Path(out.split(":")[0])
    same = tmp_path / "same.toml"  # a file equal to the built-in: its folder
    same.write_text(builtin_toml("square-15hz").replace("frequency = 15.0", "frequency = 15"))
    edited = tmp_path / "edited.toml"  # named square-15hz, at 20 Hz: a folder of its own
    edited.write_text(builtin_toml("square-15hz").replace("frequency = 15.0", "frequency = 20.0"))
    assert "frequency = 20.0" in edited.read_text()
    rc, out, err = run("extract", str(same), "--tier", "potential", runs=runs)
    assert rc == 0 and Path(out.split(":")[0]) == builtin, err
    kept = builtin.read_bytes()
    rc, out, err = run("extract", str(edited), "--tier", "potential", runs=runs)
    assert rc == 0 and Path(out.split(":")[0]) != builtin, err
    assert builtin.read_bytes() == kept
    p0 = {json.loads(archive.read(p).attrs["scene"])["forcing"]["frequency"] for p in
          runs.glob("*/pressure-potential.nc")}  # fmt: skip
    assert p0 == {15.0, 20.0}
    reliability("a file named like a built-in but at 20 Hz, extracted beside it", 0, "both")
    # an edited file is a new scene: its heap asks for its own pressure, never the old one's
    edited.write_text(edited.read_text().replace("frequency = 20.0", "frequency = 25.0"))
    rc, _, err = run("heap", str(edited), "--pressure", "potential", runs=runs)
    assert rc == 2 and f"heapfoam extract {edited} --runs {runs} --tier potential" in err
    reliability("`heap` of an edited scene file, its pressure not extracted", 2, "every archive")


def test_one_scene_however_spelt_finds_one_folder(tmp_path, reliability):
    runs = tmp_path / "runs"
    paths = set()
    for spelt in ((), ("--set", "forcing.frequency=15"), ("--set", "forcing.frequency=15.0")):
        rc, out, err = run("extract", "square-15hz", "--tier", "potential", *spelt, runs=runs)
        assert rc == 0, err
        paths.add(out.split(":")[0])
    assert len(paths) == 1 and len(list(runs.iterdir())) == 1
    # the heap's grid is no input of the pressure: no new extract, a heap folder beside
    rc, _, err = run(
        "heap", "square-15hz", "--pressure", "potential", "--set", "heap.cells=50", runs=runs
    )
    assert rc == 0, err
    (flow,) = runs.iterdir()
    assert len(list(flow.glob("heap-*/heap-potential.nc"))) == 1
    reliability("`--set` equal to the scene's value, as 15 and 15.0", 0, "one folder, one run")


def test_a_solved_case_of_other_inputs_is_refused_then_kept_aside(tmp_path, reliability):
    runs = tmp_path / "runs"
    case = solved_case(runs)
    record = json.loads((case / "case.json").read_text())
    record["parameters"]["deltaT"] *= 2  # as an older version of the generator wrote it
    (case / "case.json").write_text(json.dumps(record))
    before, text = entries(case), (case / "case.json").read_text()
    rc, _, err = run("generate", "square-15hz", runs=runs)
    assert rc == 1 and "parameters.deltaT" in err and "--replace" in err, err
    assert len(err.strip().splitlines()) == 1
    assert entries(case) == before and (case / "case.json").read_text() == text
    reliability("`generate` over a solved case of other parameters", 1, "the solved case")
    rc, _, err = run("generate", "square-15hz", "--replace", runs=runs)
    assert rc == 0, err
    (aside,) = case.parent.glob("case.replaced-*")
    assert entries(aside) == before and not (case / "postProcessing").exists()
    reliability("`generate --replace` over it", 0, "the old case, moved aside")


def test_a_solved_case_whose_record_is_unreadable_is_never_cleaned(tmp_path, reliability):
    runs = tmp_path / "runs"
    case = solved_case(runs)
    (case / "case.json").write_bytes(b"\x00garbage")
    before = entries(case)
    for command in ("generate", "solve"):
        rc, _, err = run(command, "square-15hz", runs=runs)
        assert rc == 1 and "case.json" in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1
        assert entries(case) == before
        reliability(f"`{command}` over a solved case with an unreadable case.json", 1, "the case")


@pytest.mark.parametrize("damage", [b"", b"{not json", b"[1, 2]", b"\xff\xfe"])
def test_a_damaged_stages_json_is_one_line(tmp_path, reliability, damage, potential_run):
    runs = shutil.copytree(potential_run, tmp_path / "runs")
    (flow,) = runs.iterdir()
    (flow / "stages.json").write_bytes(damage)
    for command in (
        ["extract", "--tier", "potential"],
        ["compare"],
        ["run", "--tier", "potential"],
    ):
        rc, _, err = run(command[0], "square-15hz", *command[1:], runs=runs)
        assert rc == 1 and "stages.json is damaged" in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1
    assert (flow / "pressure-potential.nc").is_file() and list(flow.glob("heap-*/summary.md"))
    reliability(f"stages.json holding {damage!r}", 1, "every archive and the summary")


def test_a_damaged_archive_is_grown_again_or_named(tmp_path, reliability, potential_run):
    runs = shutil.copytree(potential_run, tmp_path / "runs")
    folder = RunFolder.of(SQUARE, runs)
    heap = folder.heap("theory")
    heap.write_bytes(heap.read_bytes()[:200])  # truncated
    rc, _, err = run("compare", "square-15hz", runs=runs)
    assert rc == 1 and f"{heap} is damaged" in err and "heapfoam heap square-15hz" in err, err
    reliability("`compare` with a truncated heap archive", 1, "the other archives")
    rc, _, err = run("heap", "square-15hz", runs=runs)
    assert rc == 0 and archive.read(heap).attrs["pressure"] == "theory", err
    reliability("`heap` over its own truncated archive", 0, "a new archive in its place")
    pressure = folder.pressure("pressure-potential.nc")
    pressure.write_bytes(b"")
    rc, _, err = run("heap", "square-15hz", "--pressure", "potential", runs=runs)
    assert rc == 1 and f"{pressure} is damaged" in err and "heapfoam extract" in err, err
    reliability("`heap` on an empty pressure archive", 1, "the heap archives")


def test_compare_never_summarises_a_heap_of_another_pressure(tmp_path, reliability, potential_run):
    runs = shutil.copytree(potential_run, tmp_path / "runs")
    folder = RunFolder.of(SQUARE, runs)
    summary = folder.summary.read_text()
    assert "| pressure-potential.nc |" in summary and "| heap-" in summary
    path = folder.pressure("pressure-potential.nc")
    ds = archive.read(path)
    ds["p_s"] = ds["p_s"] * 1.01  # extracted again from another run, say
    archive.write(ds, path)
    rc, _, err = run("compare", "square-15hz", runs=runs)
    assert rc == 1 and "grown from another potential pressure" in err, err
    assert folder.summary.read_text() == summary
    reliability("`compare` after the pressure changed under a heap", 1, "the old summary")


def test_hints_name_the_command_as_it_was_typed(tmp_path, reliability):
    runs = tmp_path / "my runs"
    rc, _, err = run(
        "heap", "square-15hz", "--pressure", "potential", "--set", "forcing.frequency=20", runs=runs
    )
    assert rc == 2, err
    want = f"heapfoam extract square-15hz --set forcing.frequency=20 --runs '{runs}' --tier"
    assert want in err
    reliability("`heap` with `--set` and `--runs` before `extract`", 2, "nothing to lose")


def test_runs_folders_and_names_are_checked_before_anything_is_written(tmp_path, reliability):
    out = heapfoam("heap", "square-15hz", "--runs", "", cwd=tmp_path)
    assert out.returncode == 2 and "--runs ''" in out.stderr and not list(tmp_path.iterdir())
    spaced = tmp_path / "a b"
    rc, _, err = run("generate", "square-15hz", runs=spaced)
    assert rc == 2 and "OpenFOAM strips" in err and not spaced.exists(), err
    reliability("`--runs` with a space for a CFD case", 2, "nothing written")
    bench = tmp_path / "bench.toml"
    bench.write_text(builtin_toml("square-15hz").replace('name = "square-15hz"', 'name = "bench"'))
    runs = tmp_path / "runs"
    (runs / "bench").mkdir(parents=True)
    (runs / "bench" / "kept").write_text("x")
    assert run("heap", str(bench), runs=runs)[0] == 0
    assert sorted(p.name for p in (runs / "bench").iterdir()) == ["kept"]
    long = tmp_path / "long.toml"
    long.write_text(
        builtin_toml("square-15hz").replace('name = "square-15hz"', f'name = "{"x" * 300}"')
    )
    rc, _, err = run("heap", str(long), runs=runs)
    assert rc == 2 and "at most 64" in err
    reliability("a scene named `bench`, and one of 300 characters", 2, "runs/bench untouched")

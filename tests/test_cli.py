import dataclasses
import json
import math
import re

import pytest

from pipeline import archive
from pipeline.runfolder import RunFolder
from pipeline.scene import builtin_names, load_scene
from tests.conftest import builtin_toml, in_process


def test_scenes_lists_every_builtin():
    out = in_process("scenes")
    assert out.returncode == 0
    assert [line.split()[0] for line in out.stdout.splitlines()] == builtin_names()


def test_show_json_has_the_contract_keys(tmp_path):
    data = json.loads(in_process("show", "square-15hz", "--json").stdout)
    assert {"p0_pa", "tau_s", "epsilon", "repose_onset_t"} <= set(data["derived"])
    assert "plate_modes" not in data
    first = in_process("show", "flexible-60hz", "--json", cwd=tmp_path)
    kept = RunFolder.of(load_scene("flexible-60hz"), tmp_path / "runs").plate_fem
    solved = kept.stat()
    again = in_process("show", "flexible-60hz", "--json", cwd=tmp_path)  # the plate FEM read back
    assert again.stdout == first.stdout
    assert (kept.stat().st_ino, kept.stat().st_mtime_ns) == (solved.st_ino, solved.st_mtime_ns)
    flexible = json.loads(first.stdout)
    modes = flexible["plate_modes"]
    assert [m["mode"] for m in modes] == [1, 2]
    assert all({"f_dry_hz", "f_wet_hz"} <= set(m) for m in modes)
    beam = flexible["beam_modes"]
    assert [round(m["f_wet_hz"]) for m in beam[:2]] == [41, 259]  # clamped-free, xi = 1.5
    assert flexible["drive"]["nearest_beam_mode"] == 1
    assert len(flexible["drive"]["shape_nodes_m"]) == 1


def test_show_prints_derived_numbers(tmp_path):
    out = in_process("show", "square-15hz").stdout
    assert "p0_pa = 352.98" in out and "repose_onset_t = 0.1934" in out
    flexible = in_process("show", "flexible-90hz", cwd=tmp_path)  # the plate FEM kept in its runs/
    assert flexible.returncode == 0, flexible.stderr
    assert "nearest_beam_mode = 1" in flexible.stdout
    assert "shape = fem" in flexible.stdout  # the scene's plate model: the plate FEM
    assert "shape_nodes_m = [0.0404" in flexible.stdout


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: None, r"no such file, and not a built-in scene"),
        (lambda t: t.replace("[plate]", "[plate"), r"not valid TOML"),
        (lambda t: t.replace("[plate]", "[plate]\ncolour = 1"), r"unknown key \[plate\] 'colour'"),
        (lambda t: t.replace("amplitude = 1.15e-3", "amplitude = 0.03"), r"must be below \[gap\]"),
        (lambda t: t.replace('"square-15hz"', '"a/b"'), r"name = 'a/b' may hold only"),
        (lambda t: t.replace('"square-15hz"', '"a#b"'), r"name = 'a#b' may hold only"),
    ],
)
@pytest.mark.parametrize("command", ["show", "heap"])
def test_bad_input_is_one_line_and_status_2(tmp_path, edit, message, command):
    path = tmp_path / "scene.toml"
    text = edit(builtin_toml("square-15hz"))
    if text is not None:
        path.write_text(text)
    out = in_process(command, str(path), cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.startswith("heapfoam: error: ")
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "Traceback" not in out.stderr
    assert re.search(message, out.stderr), out.stderr
    assert not (tmp_path / "runs").exists()


def test_heap_writes_archive_and_plot(tmp_path):
    out = in_process(
        "heap",
        "square-15hz",
        "--model",
        "exner",
        "--scheme",
        "muscl",
        "--cells",
        "64",
        "--out",
        str(tmp_path / "h.nc"),
    )
    assert out.returncode == 0, out.stderr
    ds = archive.read(tmp_path / "h.nc")
    assert (ds.attrs["model"], ds.attrs["scheme"], ds.attrs["cells"]) == ("exner", "muscl", 64)
    assert ds.attrs["stop"] == "repose"
    png = (tmp_path / "h.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 20000


def test_heap_default_archive_path_and_t_end(tmp_path):
    out = in_process("heap", "square-15hz", "--t-end", "0.05", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    scene = load_scene("square-15hz").replace("heap", t_end=0.05)
    ds = archive.read(RunFolder.of(scene, tmp_path / "runs").heap("theory"))
    assert ds.attrs["stop"] == "t_end" and ds["t"].values[-1] == pytest.approx(0.05)


def test_heap_past_repose_archives_both_regimes_and_figure_7a(tmp_path):
    """(2.1) with `exner` run on past the onset (`as-before`), 50 cells: the steady cone,
    h(0) = S (1 - dx/2) at the first cell centre; the archive, its figure and figure 7a in
    the run folder."""
    out = in_process(
        "heap", "square-15hz", "--model", "exner", "--cells", "50", "--past-repose",
        "--set", "heap.past_onset=as-before", cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert re.search(r"onset t~ = 0\.219\d\d \(111\.\d s\)", out.stdout), out.stdout
    scene = load_scene("square-15hz")
    scene = scene.replace(
        "heap", model="exner", cells=50, regime="past-repose", past_onset="as-before"
    )
    folder = RunFolder.of(scene, tmp_path / "runs").heaps
    ds = archive.read(folder / "heap-theory.nc")
    a = ds.attrs
    assert (a["regime"], a["stop"]) == ("past-repose", "steady")
    assert a["h_centre_final"] == pytest.approx(math.tan(math.radians(17)) * 0.98, abs=1e-6)
    assert a["t_final_s"] == pytest.approx(a["t_final"] * a["tau_s"])
    assert a["avalanche_volume"] == ds["avalanche_volume"].values[-1] > 0
    assert (folder / "regimes-theory.png").read_bytes().startswith(b"\x89PNG")


def test_run_past_repose_compares_the_heaps_past_the_repose_slope(tmp_path):
    out = in_process(
        "run", "square-15hz", "--tier", "potential", "--past-repose", "--set", "heap.model=exner",
        "--set", "heap.cells=50", cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    (flow,) = (tmp_path / "runs").iterdir()
    (folder,) = flow.glob("heap-*/")  # the one heap setting run
    assert (folder / "summary.md").is_file() and (folder / "regimes-potential.png").is_file()
    ds = archive.read(folder / "heap-potential.nc")
    assert ds.attrs["regime"] == "past-repose" and ds.attrs["model"] == "exner"
    # the failed layer, past the onset by default, is gathered before the heap reaches the plate
    assert ds.attrs["stop"] == "steady" and ds.attrs["past_onset"] == "failed-layer"
    summary = (folder / "summary.md").read_text()
    assert "| potential | failed-layer |" in summary and "the failed layer:" in summary


def test_bad_options_are_refused(tmp_path):
    out = in_process("heap", "square-15hz", "--out", str(tmp_path / "h.txt"))
    assert out.returncode == 2 and "must end in .nc" in out.stderr
    out = in_process("heap", "square-15hz", "--cells", "3", cwd=tmp_path)
    assert out.returncode == 2 and "cells = 3 is outside the allowed range" in out.stderr
    out = in_process("heap", "square-15hz", "--scheme", "spectral")
    assert out.returncode == 2 and "invalid choice: 'spectral'" in out.stderr
    out = in_process("run", "square-15hz", "--level", "fine", "--accuracy", "0.05", cwd=tmp_path)
    assert out.returncode == 2 and "--level and --accuracy both given" in out.stderr
    assert not (tmp_path / "runs").exists()


def test_show_a_filmed_plate_without_its_material(tmp_path):
    text = builtin_toml("flexible-90hz")
    head, tail = text.split("[plate]\n", 1)
    plate, rest = tail.split("\n[", 1)
    material = ("youngs_modulus", "poisson_ratio", "density")
    lines = [line for line in plate.splitlines() if not line.startswith(material)]
    table = ["deflection_x = [0.0, 0.03, 0.06, 0.075]", "deflection_w = [1.0, 0.2, -0.5, -1.5]"]
    kept = [head + "[plate]", *table, *lines, "[" + rest]
    (tmp_path / "filmed.toml").write_text("\n".join(kept) + "\n")
    out = in_process("show", "filmed.toml", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["drive"]["shape"] == "measured (deflection_x, deflection_w)"
    assert "beam_modes" not in data and len(data["drive"]["shape_nodes_m"]) == 1


def test_set_changes_the_scene_of_every_command_and_its_run_folder(tmp_path):
    done = in_process(
        "heap", "square-15hz", "--set", "forcing.frequency=20", "--set", "heap.cells=40",
        "--pressure", "theory", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("square-15hz-")
    (ds,) = [archive.read(p) for p in folder.glob("heap-*/heap-theory.nc")]
    scene = json.loads(ds.attrs["scene"])
    assert scene["forcing"]["frequency"] == 20.0 and ds.sizes["x"] == 40
    assert scene["overrides"] == {"forcing.frequency": 20, "heap.cells": 40}
    bad = in_process("show", "square-15hz", "--set", "forcing.frequency=2000", cwd=tmp_path)
    assert bad.returncode == 2 and "frequency = 2000 Hz is outside" in bad.stderr


def numbers_in(tree, path=()):
    """(path, key, value) of every number or list of numbers in `show`'s data tree."""
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from numbers_in(value, (*path, key))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for item in value:
                yield from numbers_in(item, (*path, key))
        elif isinstance(value, list) or (
            isinstance(value, int | float) and not isinstance(value, bool)
        ):
            yield path, key, value


@pytest.mark.parametrize("name", builtin_names())
def test_show_gives_every_number_its_unit(name, capsys):
    from pipeline.cli import main, show_data, unit_of
    from pipeline.scene import SECTIONS

    scene = load_scene(name)
    for path, key, _ in numbers_in(show_data(scene)):
        assert unit_of(path, key), f"{'.'.join(path)}.{key} has no unit"
    assert main(["show", name]) == 0
    out = capsys.readouterr().out
    for section, cls in SECTIONS.items():  # a scene value's unit is its field's, "1" as "-"
        for field in dataclasses.fields(cls):
            value = getattr(getattr(scene, section), field.name)
            if isinstance(value, bool | str | tuple) or math.isnan(value):
                continue  # not a number, or not given (not shown)
            unit = "-" if field.metadata["unit"] == "1" else field.metadata["unit"]
            line = rf"^    {field.name} = \S+ \[{re.escape(unit)}\]$"
            assert re.search(line, out, re.M), (section, field.name)
    assert re.search(r"^  p0_pa = [0-9.]+ \[Pa\]$", out, re.M)
    assert re.search(r"^  repose_onset_t = [0-9.]+ \[tau\]$", out, re.M)


def test_show_gives_units_to_overrides_and_fidelity(capsys):
    from pipeline.cli import main

    args = ["show", "square-15hz", "--set", "forcing.frequency=20", "--accuracy", "0.05"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert re.search(r"^    forcing\.frequency = 20 \[Hz\]$", out, re.M), out
    assert re.search(r"^  measured_wall_s = [0-9.]+ \[s\]$", out, re.M), out
    assert re.search(r"^  measured_error = [0-9.e-]+ \[-\]$", out, re.M), out


@pytest.mark.parametrize("name", builtin_names())
def test_a_template_loads_as_its_scene(name, tmp_path, capsys):
    from pipeline.cli import main

    assert main(["show", name, "--template"]) == 0
    path = tmp_path / "scene.toml"
    path.write_text(capsys.readouterr().out)
    assert load_scene(str(path)).to_dict() == load_scene(name).to_dict()


def test_a_template_of_a_changed_scene_keeps_its_changes(tmp_path):
    from pipeline.scene import with_overrides

    out = in_process("show", "square-15hz", "--set", "heap.cells=40", "--template")
    assert out.returncode == 0, out.stderr
    (tmp_path / "mine.toml").write_text(out.stdout)
    again = in_process("show", "mine.toml", "--json", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    changed = with_overrides(load_scene("square-15hz"), {"heap.cells": 40})
    assert json.loads(again.stdout)["scene"] == changed.to_dict()


def test_a_template_comments_every_key_as_the_readme_documents_it(capsys):
    """Above each key: its meaning, unit, allowed values and default, as the README's scene
    table (tests/test_docs.py holds it to the validation's metadata) gives them."""
    from pathlib import Path

    from pipeline.cli import main

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    rows = re.findall(r"^\| `\[(\w+)\] (\w+)` \| (.*?) \| (.*?) \| (.*?) \| (.*) \|$", readme, re.M)
    assert len(rows) > 40
    assert main(["show", "flexible-60hz", "--template"]) == 0
    lines = capsys.readouterr().out.splitlines()
    section = None
    where = {}
    for k, line in enumerate(lines):
        if line.startswith("["):
            section = line.strip("[]")
        found = re.match(r"^(?:# )?(\w+) =", line)
        if found and section:
            where[(section, found[1])] = lines[k - 1]
    for section, key, unit, allowed, default, meaning in rows:
        comment = where[(section, key)]
        plain = [t.replace("`", "").replace("\\|", "|") for t in (allowed, default, meaning)]
        assert comment.startswith(f"# {plain[2]};"), comment
        assert f"; allowed: {plain[0]};" in comment and comment.endswith(f"; default: {plain[1]}")
        assert (f"; unit {unit};" in comment) == bool(unit), comment

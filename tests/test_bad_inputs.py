"""Bad inputs and damaged runs through the real CLI: each is one line naming the input, the
value and what is allowed, exit status 2 for bad input and 1 for a run-time failure or
damaged data (DESIGN section 8); never a traceback."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import builtin_toml, in_process

SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
SMALL = ["--np", "1", "--set", "mesh.max_periods=2", "--set", "mesh.steps_per_period=24"]


def one_line(out, status: int) -> str:
    """The error line of a CLI run that failed with `status`."""
    assert out.returncode == status, (out.returncode, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("heapfoam: error: "), out.stderr
    return lines[0]


def strict_json(text: str):
    """json.loads refusing NaN and Infinity, which are not JSON."""

    def refuse(name: str):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


# --- scene files ---------------------------------------------------------------------------


def test_a_scene_file_not_in_utf8_is_one_line(tmp_path, reliability):
    text = builtin_toml("square-15hz")
    (tmp_path / "utf16.toml").write_bytes(text.encode("utf-16"))
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)))
    for name, says in (("utf16.toml", "UTF-16 byte-order mark"), ("binary.toml", "not UTF-8")):
        line = one_line(in_process("show", name, cwd=tmp_path), 2)
        assert name in line and says in line and "UTF-8" in line, line
    reliability(
        tried="A scene file in UTF-16 or of binary bytes.",
        status=2,
        kept="One line naming the file, its encoding or first bad byte, and UTF-8 as allowed.",
    )


def test_a_utf8_byte_order_mark_is_accepted(tmp_path, reliability):
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + builtin_toml("square-15hz").encode())
    out = in_process("show", "bom.toml", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    builtin = in_process("show", "square-15hz", "--json", cwd=tmp_path)
    assert strict_json(out.stdout) == strict_json(builtin.stdout)
    reliability(
        tried="A built-in scene saved with a UTF-8 byte-order mark.",
        status=0,
        kept="The mark is dropped and the scene loads equal to the built-in.",
    )


def test_an_array_nested_5000_deep_is_one_line(tmp_path, reliability):
    deep = "[" * 5000 + "]" * 5000
    (tmp_path / "deep.toml").write_text(builtin_toml("square-15hz") + f"\nx = {deep}\n")
    line = one_line(in_process("show", "deep.toml", cwd=tmp_path), 2)
    assert "deep.toml" in line and "nested too deeply" in line, line
    reliability(
        tried="A scene file holding an array nested 5000 deep (tomllib's RecursionError).",
        status=2,
        kept="One line naming the file and the nesting.",
    )


def test_an_overrides_table_is_validated_as_set_is(tmp_path, reliability):
    text = builtin_toml("square-15hz")
    (tmp_path / "key.toml").write_text(text + '\n[overrides]\n"forcing.nope" = 3\n')
    (tmp_path / "section.toml").write_text(text + "\n[overrides]\nfoo = 3\n")
    (tmp_path / "date.toml").write_text(text + '\n[overrides]\n"forcing.frequency" = 1979-05-27\n')
    for name, says in (
        ("key.toml", "no key 'nope' in [forcing]; allowed: amplitude, frequency"),
        ("section.toml", "no section [foo]; allowed"),
        ("date.toml", "TOML date; allowed: a number"),
    ):
        line = one_line(in_process("show", name, "--json", cwd=tmp_path), 2)
        assert name in line and "[overrides]" in line and says in line, line
    reliability(
        tried="A scene file whose [overrides] name an unknown key, section or a date.",
        status=2,
        kept="One line naming the file, the override and the keys allowed.",
    )


def test_a_toml_date_or_time_in_set_is_one_line(tmp_path, reliability):
    for value, kind in (("1979-05-27", "date"), ("07:32:00", "time")):
        out = in_process("show", "square-15hz", "--set", f"forcing.frequency={value}", cwd=tmp_path)
        line = one_line(out, 2)
        assert f"forcing.frequency={value}" in line and f"TOML {kind};" in line, line
        assert "allowed: a number, a boolean, a string or an array of numbers" in line
    reliability(
        tried="--set forcing.frequency=1979-05-27 and =07:32:00, TOML dates and times.",
        status=2,
        kept="One line naming the --set, the value's type and the types allowed.",
    )


# --- show ----------------------------------------------------------------------------------


def test_the_plate_figure_of_a_rigid_plate_is_refused(tmp_path, reliability):
    line = one_line(in_process("show", "square-15hz", "--plate-figure", "x.png", cwd=tmp_path), 2)
    assert "--plate-figure x.png" in line and "rigid plate" in line and "flexible" in line
    assert not (tmp_path / "x.png").exists()
    reliability(
        tried="show --plate-figure of a rigid plate (the FEM's factor is singular).",
        status=2,
        kept="Refused at once on one line: the figure needs a flexible plate.",
    )


def test_an_unknown_plate_figure_type_is_refused(tmp_path, reliability):
    out = in_process("show", "flexible-60hz", "--plate-figure", "x.xyz", cwd=tmp_path)
    line = one_line(out, 2)
    assert "x.xyz" in line and "'xyz'" in line and ".png" in line and ".pdf" in line, line
    assert not out.stdout and not list(tmp_path.iterdir())
    reliability(
        tried="show --plate-figure x.xyz, an image type matplotlib cannot write.",
        status=2,
        kept="Refused before the FEM runs, naming matplotlib's suffixes.",
    )


def test_json_prints_null_for_nan(tmp_path, reliability, potential_run):
    # a bed that does not fail has no failure phase (NaN)
    still = ["--set", "forcing.amplitude=1e-5"]
    out = in_process("show", "square-15hz", *still, "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    failure = strict_json(out.stdout)["derived"]["failure"]
    assert failure["fails"] is False and failure["phase_start"] is None
    # a run's record, from the session's potential run: only its change is made NaN here
    shutil.copytree(potential_run, tmp_path / "runs")
    runs = ["--runs", str(tmp_path / "runs"), "--tier", "potential"]
    (stages,) = (tmp_path / "runs").glob("*/stages.json")
    recorded = json.loads(stages.read_text())
    stages.write_text(json.dumps(recorded | {"solve": {"change": float("nan")}}))
    out = in_process("run", "square-15hz", *runs, "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert strict_json(out.stdout)["stages"]["solve"]["change"] is None
    reliability(
        tried="show --json and run --json of values that are NaN (no failure phase, a change).",
        status=0,
        kept="Strict JSON: null where the value does not exist.",
    )


def test_a_failure_depth_below_the_bed_is_clipped_there(tmp_path, reliability):
    out = in_process("show", "flexible-60hz", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    data = strict_json(out.stdout)
    bed = data["scene"]["tank"]["bed_depth"]
    assert data["derived"]["failure"]["depth_m"] == bed
    assert data["derived"]["failure"]["depth_clipped_at_bed"] is True
    square = strict_json(in_process("show", "square-15hz", "--json", cwd=tmp_path).stdout)
    assert 0 < square["derived"]["failure"]["depth_m"] < square["scene"]["tank"]["bed_depth"]
    assert square["derived"]["failure"]["depth_clipped_at_bed"] is False
    text = in_process("show", "flexible-60hz", cwd=tmp_path).stdout
    assert "depth_clipped_at_bed = True" in text
    reliability(
        tried="show flexible-60hz, whose failure depth is 15.6 cm in a 5 cm bed.",
        status=0,
        kept="The depth is clipped at the bed's and flagged depth_clipped_at_bed = True.",
    )


# --- the CFD -------------------------------------------------------------------------------


def test_a_missing_mpi_launcher_is_named(tmp_path, monkeypatch, reliability):
    from pipeline.errors import SolverError
    from pipeline.foam import tools

    monkeypatch.setenv(tools.MPIRUN_ENV, f"{tmp_path}/no-such-mpirun -np {{ranks}}")
    with pytest.raises(SolverError) as caught:
        tools.run_tool(tmp_path, ["pimpleFoam"], log="log.pimpleFoam", ranks=2)
    message = str(caught.value)
    assert message.startswith(f"{tmp_path}/no-such-mpirun: not found") and "pimpleFoam" in message
    assert tools.MPIRUN_ENV in message and "--np 1" in message
    assert caught.value.exit_status == 1 and "\n" not in message
    reliability(
        tried="HEAPFOAM_MPIRUN naming a launcher that does not exist, on 2 ranks.",
        status=1,
        kept="The launcher is named as not found, not pimpleFoam, with the ways round it.",
    )


def test_more_ranks_than_the_cells_allow_are_refused(tmp_path, reliability):
    runs = ["--runs", str(tmp_path / "runs")]
    line = one_line(in_process("generate", "square-15hz", *runs, "--np", "100000"), 2)
    assert "--np 100000" in line and "1668 cells" in line and "allowed: 1..39 ranks" in line
    assert not (tmp_path / "runs").exists()
    assert in_process("generate", "square-15hz", *runs, "--np", "39").returncode == 0
    line = one_line(in_process("solve", "square-15hz", *runs, "--np", "40"), 2)
    assert "--np 40" in line and "1668 cells" in line and "allowed: 1..39 ranks" in line
    reliability(
        tried="generate and solve --np 100000 (and 40) on the 1668-cell slice.",
        status=2,
        kept="One line naming the cell count and the ranks allowed, before any case is written.",
    )


def sample_case(tmp_path: Path) -> tuple[list[str], Path]:
    """The committed solved sample in a runs folder as square-15hz's case."""
    from pipeline.runfolder import RunFolder
    from pipeline.scene import load_scene

    case = RunFolder.of(load_scene("square-15hz"), tmp_path / "runs").case
    shutil.copytree(SAMPLE, case)
    return ["--runs", str(tmp_path / "runs"), "--tier", "foam"], case


def test_a_damaged_sampled_set_names_its_file(tmp_path, reliability):
    runs, case = sample_case(tmp_path)
    first = case / "postProcessing" / "bedSampling" / "0.071111111" / "bedSurface_p.xy"
    first.write_text("".join(first.read_text().splitlines(keepends=True)[:5]))
    line = one_line(in_process("extract", "square-15hz", *runs), 1)
    assert str(first) in line and "cut short" in line and "heapfoam solve" in line, line
    middle = case / "postProcessing" / "bedSampling" / "0.12" / "bedDepth_p.xy"
    shutil.copy(SAMPLE / first.relative_to(case), first)
    middle.write_text(middle.read_text()[:200])  # cut inside a row
    line = one_line(in_process("extract", "square-15hz", *runs), 1)
    assert str(middle) in line and "remove" in line and "heapfoam generate" in line, line
    reliability(
        tried="A solved case's sampled set file cut short before the last time.",
        status=1,
        kept="Damaged data: one line naming the file and how to make the samples again.",
    )


def probed_case(tmp_path: Path) -> tuple[list[str], Path, int]:
    """A generated slice with probes written as a run writes them: two runs' chunks (the
    second restarted after a period), 3 periods of a sine; (runs, case, steps per period)."""
    from pipeline.foam.foamcase import FoamCase
    from pipeline.foam.sampling import PROBE_DIR, probed_cells

    runs = ["--runs", str(tmp_path / "runs")]
    assert in_process("generate", "square-15hz", *runs, *SMALL).returncode == 0
    (case,) = (tmp_path / "runs").glob("*/case")
    params = FoamCase(case).parameters
    probes, steps = len(probed_cells(params)), int(params["stepsPerPeriod"])
    dt = float(params["deltaT"])
    head = "".join(f"# Probe {i} (0 0 0)\n" for i in range(probes)) + "#  Time\n"
    gain = 1.0 + 0.01 * np.arange(probes)
    for start, first, last in (("0", 1, steps), (f"{steps * dt:.8g}", steps + 1, 3 * steps)):
        rows = [
            f"{k * dt:.17g} "
            + " ".join(f"{v:.17g}" for v in np.sin(2 * np.pi * 15.0 * k * dt) * gain)
            + "\n"
            for k in range(first, last + 1)
        ]
        (case / PROBE_DIR / start).mkdir(parents=True)
        (case / PROBE_DIR / start / "p").write_text(head + "".join(rows))
    return [*runs, *SMALL[2:], "--tier", "foam"], case, steps


def test_a_cut_short_probe_chunk_names_its_file(tmp_path, reliability):
    from pipeline.foam.sampling import PROBE_DIR

    runs, case, _ = probed_case(tmp_path)
    assert in_process("extract", "square-15hz", *runs).returncode == 0
    chunk = case / PROBE_DIR / "0" / "p"
    text = chunk.read_text().splitlines(keepends=True)
    chunk.write_text("".join(line for line in text if line.startswith("#")) + text[-10])
    line = one_line(in_process("extract", "square-15hz", *runs), 1)
    assert str(chunk) in line and "steps missing" in line and "heapfoam solve" in line, line
    (case / PROBE_DIR / "0" / "p").unlink()
    line = one_line(in_process("extract", "square-15hz", *runs), 1)
    assert f"{chunk}: missing" in line and "heapfoam generate" in line, line
    reliability(
        tried="A solved case's first probe chunk cut to one row, then missing.",
        status=1,
        kept="Damaged data: one line naming the chunk and how to make the samples again.",
    )


def test_a_missing_parameters_file_is_named(tmp_path, reliability):
    runs, case, _ = probed_case(tmp_path)
    (case / "parameters").unlink()
    line = one_line(in_process("extract", "square-15hz", *runs), 1)
    assert f"{case / 'parameters'}: missing" in line and "heapfoam generate" in line, line
    generate = [a for a in runs if a not in ("--tier", "foam")]
    assert in_process("generate", "square-15hz", *generate, "--np", "1").returncode == 0
    assert in_process("extract", "square-15hz", *runs).returncode == 0  # as the line says
    reliability(
        tried="A solved case without its parameters file (KeyError: 'bedDepth').",
        status=1,
        kept="One line naming the file and that generate writes it again.",
    )

"""Sweeps: the spec's validation, the Snakemake workflow (one job a point, only missing
outputs rerun, a failed point recorded while the rest complete) and sweep.nc against single
runs of the same scenes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline import archive, stages, tiers
from pipeline.bed import BedPressure
from pipeline.cli import main
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene, with_overrides
from pipeline.sweep import collect, workflow
from pipeline.sweep.collect import sweep_folder
from pipeline.sweep.spec import SpecError, builtin_sweeps, load_spec, spec_from_dict

TIER = tiers.ladder()[1].name  # the cheapest archived grid tier (the 2D potential flow)
BASE = "square-15hz"
FREQUENCIES = [10.0, 15.0, 20.0]
GAPS = [0.018, 0.021]


def write_spec(path: Path, name: str, axes: str, extra: str = "") -> Path:
    path.write_text(
        f'name = "{name}"\nbase = "{BASE}"\ntiers = ["{TIER}"]\n{extra}\n'
        f'[set]\n"heap.cells" = 50\n[axes]\n{axes}\n'
    )
    return path


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The 3 x 2 sweep, run once through the CLI's route."""
    tmp = tmp_path_factory.mktemp("sweep")
    spec = write_spec(
        tmp / "f-gap.toml",
        "f-gap",
        f'"forcing.frequency" = {FREQUENCIES}\n"gap.height" = {{start = 0.018, stop = 0.021, '
        "num = 2}\n",
    )
    lines: list[str] = []
    workflow.sweep(str(spec), runs=tmp / "runs", cores=6, say=lines.append)
    return tmp, spec, lines


def test_collected_values_equal_single_runs(swept):
    tmp, _, lines = swept
    ds = archive.read(sweep_folder(tmp / "runs", "f-gap") / "sweep.nc")
    assert ds["status"].dims == ("forcing_frequency", "gap_height")
    np.testing.assert_array_equal(ds["forcing_frequency"].values, FREQUENCIES)
    np.testing.assert_allclose(ds["gap_height"].values, GAPS, rtol=0, atol=1e-15)
    assert (ds["status"].values == 0).all(), ds["reason"].values
    assert sum("ok in" in line for line in lines) == 6
    for i, f in enumerate(FREQUENCIES):
        for j, gap in enumerate(GAPS):
            overrides = {"heap.cells": 50, "forcing.frequency": f, "gap.height": gap}
            scene = with_overrides(load_scene(BASE), overrides)
            folder = RunFolder(tmp / "single", scene.name)
            path = stages.extract(scene, folder, tier=TIER)
            heap = stages.heap(scene, folder, pressure=TIER, progress=False)
            at = ds.isel(forcing_frequency=i, gap_height=j).sel(tier=TIER)
            assert str(at["scene_name"].values) == scene.name
            expected = {
                "projection_ratio": BedPressure.from_dataset(archive.read(path)).projection(),
                "onset_t": heap["t"].values[-1],
                "onset_s": heap["time_s"].values[-1],
                "onset_cycles": heap["cycles"].values[-1],
                "centre_height": heap["h"].values[-1, 0],
                "heap_count": heap.attrs["heap_count"],
            }
            assert heap.attrs["stop"] == "repose"
            for key, value in expected.items():
                assert abs(float(at[key]) - float(value)) <= 1e-12 * max(1.0, abs(value)), key
    # The onset in seconds follows 1/f^2 at one gap (tau ~ 1/p0 ~ 1/(A omega^2)): a physics check
    # that the frequencies reached the scenes.
    s = ds["onset_s"].sel(tier=TIER, gap_height=GAPS[0]).values
    np.testing.assert_allclose(s[0] / s[2], (20.0 / 10.0) ** 2, rtol=1e-6)


def test_every_variable_carries_cf_attributes(swept):
    tmp, _, _ = swept
    folder = sweep_folder(tmp / "runs", "f-gap")
    ds = archive.read(folder / "sweep.nc")
    assert ds.attrs["Conventions"] == "CF-1.10"
    for name in [*ds.data_vars, *ds.coords]:
        assert {"units", "long_name"} <= set(ds[name].attrs), name
    assert ds["forcing_frequency"].attrs["units"] == "Hz"
    assert (folder / "heap-count.png").is_file() and (folder / "onset.png").is_file()


def test_a_second_sweep_runs_nothing(swept):
    tmp, spec, _ = swept
    folder = sweep_folder(tmp / "runs", "f-gap")
    files = sorted(p for p in folder.rglob("*") if p.is_file() and ".snakemake" not in p.parts)
    files = [p for p in files if not p.name.startswith("snakemake")]
    before = {p: p.stat().st_mtime_ns for p in files}
    lines: list[str] = []
    outcome = workflow.sweep(str(spec), runs=tmp / "runs", cores=6, say=lines.append)
    assert outcome.nothing_to_do and outcome.finished == []
    assert "nothing to do" in lines[0]
    assert {p: p.stat().st_mtime_ns for p in files} == before


def test_a_sweep_past_the_repose_slope_with_feedback_collects_its_regime(tmp_path):
    """[set] heap.regime = "past-repose", heap.feedback = "on": each point's
    heap-<tier>-past-repose-feedback.nc is read, its regime attributes are columns, equal to
    a single run's archive of the same scene."""
    fixed = {
        "heap.cells": 50,
        "heap.model": "exner",
        "heap.regime": "past-repose",
        "heap.feedback": "on",
        "heap.t_end": 0.3,
    }
    lines = "\n".join(f'"{k}" = {v!r}'.replace("'", '"') for k, v in fixed.items())
    spec = tmp_path / "past.toml"
    spec.write_text(
        f'name = "past"\nbase = "{BASE}"\ntiers = ["{TIER}"]\n[set]\n{lines}\n'
        '[axes]\n"forcing.frequency" = [15.0, 20.0]\n'
    )
    workflow.sweep(str(spec), runs=tmp_path / "runs", cores=2, say=lambda _: None)
    ds = archive.read(sweep_folder(tmp_path / "runs", "past") / "sweep.nc")
    assert (ds["status"].values == 0).all(), ds["reason"].values
    for i, f in enumerate([15.0, 20.0]):
        scene = with_overrides(load_scene(BASE), {**fixed, "forcing.frequency": f})
        folder = RunFolder(tmp_path / "single", scene.name)
        stages.extract(scene, folder, tier=TIER)
        heap = stages.heap(scene, folder, pressure=TIER, progress=False)
        assert heap.attrs["regime"] == "past-repose" and heap.attrs["feedback_updates"] > 0
        at = ds.isel(forcing_frequency=i).sel(tier=TIER)
        onset = int(np.flatnonzero(heap["t"].values == heap.attrs["t_onset"])[0])
        expected = {
            "onset_t": heap.attrs["t_onset"],
            "onset_s": heap.attrs["t_onset_s"],
            "onset_cycles": heap["cycles"].values[onset],
            "centre_height": heap.attrs["h_centre_final"],
            **{key: heap.attrs[key] for key in collect.REGIME},
        }
        for key, value in expected.items():
            assert abs(float(at[key]) - float(value)) <= 1e-12 * max(1.0, abs(value)), key


def test_a_bad_point_fails_alone_and_the_sweep_exits_1(tmp_path, reliability):
    """t~ = 100 passes the scene's checks, but the heap would reach the plate first: that
    point fails when it runs, the other completes, sweep.nc is collected, then exit 1."""
    from tests.conftest import heapfoam

    write_spec(tmp_path / "bad.toml", "bad-t", '"heap.t_end" = [0.05, 100.0]')
    done = heapfoam("sweep", "bad.toml", "--cores", "2", cwd=tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "FAILED" in done.stdout and "1 of 2 failed" in done.stdout
    (line,) = done.stderr.splitlines()
    assert line.startswith("heapfoam: error: sweep bad-t: 1 of 2 points failed"), line
    assert "heap_t_end-100.0: t_end = 100: the heap would reach the plate" in line, line
    assert "rerun them: heapfoam sweep bad.toml --retry" in line, line
    ds = archive.read(sweep_folder(tmp_path / "runs", "bad-t") / "sweep.nc")
    assert ds["status"].values.tolist() == [0, 1]
    assert "would reach the plate" in str(ds["reason"].values[1])
    height = ds["centre_height"].sel(tier=TIER).values
    assert math.isfinite(height[0]) and math.isnan(height[1])
    reliability(
        tried="a sweep with one point whose heap would reach the plate before its t_end",
        status=done.returncode,
        kept="the other point's results, collected into sweep.nc; the failure's reason",
    )
    again = heapfoam("collect", "bad-t", cwd=tmp_path)
    assert again.returncode == 0, again.stderr


def test_dry_run_lists_the_jobs_and_runs_none(tmp_path, capsys):
    spec = write_spec(tmp_path / "dry.toml", "dry", '"forcing.frequency" = [10.0, 20.0]')
    assert main(["sweep", str(spec), "--runs", str(tmp_path / "runs"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.count("rule point:") == 2 and "rule collect:" in out
    assert "point=forcing_frequency-10.0" in out and "point=forcing_frequency-20.0" in out
    assert not list((tmp_path / "runs").rglob("status.json"))


def test_dry_run_through_the_slurm_profile_shows_the_resources(tmp_path, capsys):
    profile = Path(workflow.__file__).parents[1] / "sweeps" / "slurm-profile"
    spec = write_spec(tmp_path / "dry.toml", "dry", '"forcing.frequency" = [10.0]', "ranks = 4")
    args = ["sweep", str(spec), "--runs", str(tmp_path / "runs"), "--dry-run"]
    assert main([*args, "--profile", str(profile)]) == 0
    out = capsys.readouterr().out
    assert "Using profile" in out and "slurm_partition=compute" in out
    assert "ranks=4, tasks=4, cpus_per_task=1" in out


def test_collect_refuses_an_unknown_sweep(tmp_path, capsys):
    assert main(["collect", "nope", "--runs", str(tmp_path)]) == 2
    assert "no sweep" in capsys.readouterr().err


def test_ranges_and_zip():
    spec = spec_from_dict(
        {
            "name": "r",
            "base": BASE,
            "tiers": [TIER],
            "axes": {
                "forcing.frequency": {"start": 10.0, "stop": 20.0, "step": 2.5},
                "bed.permeability": {"start": 1e-12, "stop": 5e-12, "num": 5},
            },
            "zip": True,
        }
    )
    assert spec.axes[0].values == (10.0, 12.5, 15.0, 17.5, 20.0)
    assert spec.axes[1].values == (1e-12, 2e-12, 3e-12, 4e-12, 5e-12)
    assert spec.shape == (5,) and len(spec.points()) == 5
    product = spec_from_dict({**spec.to_dict(), "zip": False})
    assert product.shape == (5, 5) and len({p.name for p in product.points()}) == 25


def test_builtin_sweeps_load():
    assert {"flexible-frequency", "square-onset"} <= set(builtin_sweeps())
    for name in builtin_sweeps():
        assert load_spec(name).name == name


GOOD = {"name": "g", "base": BASE, "tiers": [TIER], "axes": {"forcing.frequency": [10.0]}}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"name": "a b"}, r"name = 'a b'; allowed: a string of letters"),
        ({"base": "nowhere"}, r"base = 'nowhere': no such file, and not a built-in scene"),
        ({"tiers": ["warp"]}, r"unknown tier 'warp'; allowed: theory"),
        ({"tiers": []}, r"tiers = \[\]; allowed: a list of"),
        ({"axes": {}}, r"\[axes\] is missing or empty"),
        ({"axes": {"forcing": [1.0]}}, r"key 'forcing'; allowed: \"section.key\""),
        ({"axes": {"warp.speed": [1.0]}}, r"key 'warp.speed'; allowed"),
        ({"axes": {"forcing.frequency": []}}, r"= \[\]; allowed: at least one value"),
        ({"axes": {"forcing.frequency": [1.0, [2.0]]}}, r"allowed: a finite number, string"),
        ({"axes": {"forcing.frequency": {"start": 1.0}}}, r"allowed: a list of values, \{start"),
        (
            {"axes": {"forcing.frequency": {"start": 1.0, "stop": 2.0, "num": 0}}},
            r"num = 0; allowed: an integer from 1 to 100000",
        ),
        (
            {"axes": {"forcing.frequency": {"start": 1.0, "stop": 2.0, "num": 100001}}},
            r"num = 100001; allowed: an integer from 1 to 100000",
        ),
        ({"name": "n" * 81}, r"name = 'nnnnn.*nnnn'; allowed: .* at most 80"),
        (
            {"axes": {"forcing.frequency": {"start": 1.0, "stop": 2.0, "step": -1.0}}},
            r"step = -1.0; allowed: a number > 0",
        ),
        (
            {"axes": {"forcing.frequency": {"start": 3.0, "stop": 2.0, "step": 1.0}}},
            r"stop = 2.0 < start = 3.0",
        ),
        (
            {"axes": {"forcing.frequency": {"start": "a", "stop": 2.0, "num": 2}}},
            r"start = 'a'; allowed: a finite number",
        ),
        ({"axes": {"forcing.frequency": [10.0, 10.0]}}, r"two points share a name"),
        (
            {"axes": {"forcing.frequency": [1.0, 2.0], "gap.height": [0.02]}, "zip": True},
            r"zip = true needs axes of equal length; given: forcing.frequency 2, gap.height 1",
        ),
        ({"zip": "yes"}, r"zip = 'yes'; allowed: true or false"),
        ({"ranks": 0}, r"ranks = 0; allowed: an integer from 1"),
        ({"set": {"forcing.frequency": 3.0}}, r"is both swept \(\[axes\]\) and set"),
        ({"set": {"heap.cells": math.inf}}, r"set: 'heap.cells' = inf; allowed: a finite"),
        ({"colour": "red"}, r"unknown key 'colour'; allowed: axes, base"),
    ],
)
def test_spec_validation_names_the_key_value_and_allowed(change, match):
    with pytest.raises(SpecError, match=match):
        spec_from_dict({**GOOD, **change})


def test_an_unknown_spec_is_refused_by_the_cli(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "no.toml"), "--runs", str(tmp_path)]) == 2
    assert "not a built-in sweep" in capsys.readouterr().err


def test_the_command_line_sweeps_into_the_default_relative_runs_folder(tmp_path):
    """As a user types it, from the folder that holds runs/ (Snakemake runs elsewhere)."""
    from tests.conftest import heapfoam

    write_spec(tmp_path / "one.toml", "one", '"forcing.frequency" = [12.0]\n')
    done = heapfoam("sweep", "one.toml", "--cores", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "runs" / "sweeps" / "one" / "sweep.nc").is_file()
    assert "1 points run, 0 of 1 failed" in done.stdout


def test_sweep_nc_passes_the_cf_checker(swept):
    from tests.test_compliance import cf_errors

    tmp, _, _ = swept
    assert cf_errors(sweep_folder(tmp / "runs", "f-gap") / "sweep.nc") == []

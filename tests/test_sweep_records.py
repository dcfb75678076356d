"""A sweep's records under faults, through the command line: a retry reruns exactly the failed
points and keeps their reasons until a new run replaces them; a failed point makes the sweep
exit 1 after the rest are collected, and is not drawn as a zero; every point is validated as a
scene before anything runs; point folder names stay short; a spec that cannot be read is one
line, exit status 2."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from pipeline import archive
from pipeline.sweep import figures
from pipeline.sweep.point import read_status
from pipeline.sweep.spec import spec_from_dict
from tests.conftest import in_process
from tests.test_sweep import BASE, TIER, write_spec

MAX_NAME = 80  # the longest point folder name


def one_line(done) -> str:
    """The CLI's error: exactly one line on stderr, no traceback."""
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("heapfoam: error: "), done.stderr
    return lines[0]


def test_retry_reruns_exactly_the_failed_points_and_keeps_their_reason(tmp_path, reliability):
    write_spec(tmp_path / "r.toml", "r", '"forcing.frequency" = [12.0, 15.0]')
    points = tmp_path / "runs" / "sweeps" / "r" / "points"
    bad, good = points / "forcing_frequency-15.0", points / "forcing_frequency-12.0"
    # a fault in the point's folder: its stages.json cannot be written
    (bad / "stages.json").mkdir(parents=True)
    first = in_process("sweep", "r.toml", "--cores", "2", cwd=tmp_path)
    assert first.returncode == 1, first.stdout + first.stderr
    reason = read_status(points.parent, bad.name)["reason"]
    assert reason.startswith("IsADirectoryError") and "stages.json" in reason
    good_mtime = (good / "status.json").stat().st_mtime_ns

    # the retried job dies before it writes its status (a full disk, a killed job)
    (bad / "stages.json").rmdir()
    (bad / "status.json.tmp").mkdir()
    second = in_process("sweep", "r.toml", "--cores", "2", "--retry", cwd=tmp_path)
    assert second.returncode == 1, second.stdout + second.stderr
    assert "snakemake failed" in second.stderr
    kept = read_status(points.parent, bad.name)
    assert kept["status"] == "failed" and kept["reason"] == reason
    reliability(
        tried="sweep --retry whose rerun of a failed point died before writing its status",
        status=second.returncode,
        kept="the point's old failure and reason, not 'not run'",
    )

    (bad / "status.json.tmp").rmdir()
    third = in_process("sweep", "r.toml", "--cores", "2", "--retry", cwd=tmp_path)
    assert third.returncode == 0, third.stdout + third.stderr
    assert "1 points run, 0 of 2 failed" in third.stdout
    assert read_status(points.parent, bad.name)["status"] == "ok"
    assert (good / "status.json").stat().st_mtime_ns == good_mtime  # the ok point not rerun
    ds = archive.read(points.parent / "sweep.nc")
    assert ds["status"].values.tolist() == [0, 0]  # sweep.nc collected again
    assert np.isfinite(ds["onset_t"].sel(tier=TIER).values).all()
    reliability(
        tried="sweep --retry after a point failed on an unwritable stages.json",
        status=third.returncode,
        kept="the ok point untouched; only the failed one rerun, sweep.nc re-collected",
    )


def test_failed_points_are_not_drawn_as_zeros():
    freq = np.array([10.0, 15.0, 20.0])
    onset = np.array([[3.0], [np.nan], [1.5]])
    ds = xr.Dataset(
        {
            "onset_cycles": (("forcing_frequency", "tier"), onset, {"long_name": "onset"}),
            "heap_count": (("forcing_frequency", "tier"), onset, {"long_name": "heaps"}),
            "status": ("forcing_frequency", np.array([0, 1, 0], dtype=np.int8)),
        },
        coords={"forcing_frequency": freq, "tier": ["potential"]},
    )
    fig = figures.along_axis(ds, "onset_cycles")
    (ax,) = fig.axes
    for line in ax.lines:
        if line.get_transform() != ax.transData:
            continue  # drawn in axes coordinates: no value
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        assert not np.isfinite(y[x == 15.0]).any(), line.get_label()


def test_every_point_is_validated_as_a_scene_before_anything_runs(tmp_path, reliability):
    write_spec(tmp_path / "k.toml", "k", '"forcing.frequencyy" = [10.0, 20.0]')
    done = in_process("sweep", "k.toml", "--dry-run", cwd=tmp_path)
    assert done.returncode == 2
    line = one_line(done)
    assert "point forcing_frequencyy-10.0" in line and "'frequencyy'" in line, line
    assert "allowed: amplitude, frequency" in line
    reliability(
        tried="sweep --dry-run of a spec sweeping the unknown key forcing.frequencyy",
        status=done.returncode,
        kept="nothing run; one line naming the point, the key and the allowed keys",
    )

    write_spec(tmp_path / "f.toml", "f", '"forcing.frequency" = [15.0, 5000.0]')
    for extra in (["--dry-run"], ["--cores", "1"]):
        done = in_process("sweep", "f.toml", *extra, cwd=tmp_path)
        assert done.returncode == 2
        line = one_line(done)
        assert "point forcing_frequency-5000.0" in line and "[0.1, 1000]" in line, line
    assert not (tmp_path / "runs").exists()
    reliability(
        tried="sweep (and --dry-run) with a point at 5000 Hz, outside the scene's range",
        status=done.returncode,
        kept="no job started, no folder written; the point, key and range on one line",
    )


def test_point_names_are_bounded_readable_and_distinct():
    axes = {f"forcing.x{i}": [1.0000000000000002, 2.0000000000000004] for i in range(12)}
    spec = spec_from_dict({"name": "n", "base": BASE, "tiers": [TIER], "axes": axes})
    names = [p.name for p in spec.points()]
    assert len(set(names)) == len(names) == 2**12
    for name in names:
        assert len(name.encode()) <= MAX_NAME
        assert name.startswith("forcing_x0-")
    short = spec_from_dict({**spec.to_dict(), "axes": {"forcing.frequency": [10.0]}})
    assert [p.name for p in short.points()] == ["forcing_frequency-10.0"]  # kept as it was


def test_a_point_of_a_long_name_runs(tmp_path, reliability):
    """Ten axes of one value each, one ulp past square-15hz's: a 390-byte name in full."""
    values = {
        "forcing.frequency": 15.0,
        "forcing.amplitude": 1.15e-3,
        "gap.height": 0.021,
        "bed.permeability": 5.0e-12,
        "bed.particle_density": 2700.0,
        "bed.concentration": 0.6,
        "bed.repose_angle": 17.0,
        "fluid.density": 1000.0,
        "fluid.kinematic_viscosity": 1.0e-6,
        "tank.water_depth": 0.045,
    }
    axes = "\n".join(f'"{k}" = [{math.nextafter(v, math.inf)!r}]' for k, v in values.items())
    write_spec(tmp_path / "long.toml", "long", axes)
    done = in_process("sweep", "long.toml", "--cores", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    (folder,) = (tmp_path / "runs" / "sweeps" / "long" / "points").iterdir()
    assert len(folder.name) <= MAX_NAME and folder.name.startswith("forcing_frequency-15.0")
    ds = archive.read(tmp_path / "runs" / "sweeps" / "long" / "sweep.nc")
    assert ds["status"].values.ravel().tolist() == [0]
    reliability(
        tried="a sweep whose one point's name would be 390 bytes (File name too long)",
        status=done.returncode,
        kept="the point ran in a folder of a readable prefix plus a digest of its name",
    )


GOOD_SPEC = (
    f'name = "u"\nbase = "{BASE}"\ntiers = ["{TIER}"]\n[axes]\n"forcing.frequency" = [10.0]\n'
)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (GOOD_SPEC.encode("utf-16"), "not UTF-8 text (a UTF-16 byte-order mark"),
        (bytes(range(256)) * 4, "not UTF-8 text"),
        (f"a = {'[' * 5000}{']' * 5000}\n".encode(), "nested too deeply"),
        (f"a = {'{b = ' * 5000}1{'}' * 5000}\n".encode(), "nested too deeply"),
        (f"ranks = {'1' * 5000}\n".encode(), "not valid TOML"),
    ],
    ids=["utf-16", "binary", "deep-array", "deep-table", "huge-integer"],
)
def test_a_spec_that_cannot_be_read_is_one_line(tmp_path, reliability, content, match):
    (tmp_path / "bad.toml").write_bytes(content)
    done = in_process("sweep", "bad.toml", "--dry-run", cwd=tmp_path)
    assert done.returncode == 2
    line = one_line(done)
    assert "bad.toml" in line and match in line, line
    reliability(
        tried=f"a sweep spec file that is {match.split('(')[0].strip()}",
        status=done.returncode,
        kept="nothing run; one line naming the file",
    )


def test_a_spec_with_a_utf8_byte_order_mark_is_read(tmp_path):
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + GOOD_SPEC.encode())
    done = in_process("sweep", "bom.toml", "--dry-run", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "point=forcing_frequency-10.0" in done.stdout


def test_a_base_scene_that_is_not_utf8_is_one_line(tmp_path, reliability):
    (tmp_path / "scene.toml").write_bytes("name = 'x'\n".encode("utf-16"))
    spec = GOOD_SPEC.replace(f'base = "{BASE}"', 'base = "scene.toml"')
    (tmp_path / "s.toml").write_text(spec)
    done = in_process("sweep", "s.toml", "--dry-run", cwd=tmp_path)
    assert done.returncode == 2
    line = one_line(done)
    assert "scene.toml" in line and "not UTF-8 text" in line, line
    reliability(
        tried="a sweep whose base scene file is UTF-16",
        status=done.returncode,
        kept="nothing run; one line naming the scene file",
    )

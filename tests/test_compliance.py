"""Every archive the pipeline writes passes the IOOS compliance checker's CF-1.10 test with no
error (`compliance-checker --test cf:1.10`): the bed pressure of every archived tier (the CFD's
from the committed sample case), the heaps on every tier in 1D and in plan view, the paper's
forms, the studies that need no OpenFOAM (quick) and the packaged data of the two that do. A
sweep's own archives are checked where they are made (tests/test_sweep.py).

What the checker still warns about (medium priority, not errors) is listed in the README's
"Archives" section, with why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline import archive
from tests.conftest import ARCHIVE_KINDS as KINDS


def cf_errors(path: Path) -> list[str]:
    """The messages of the checks `compliance-checker --test cf:1.10` fails at high priority
    (its errors) on the archive `path`."""
    from compliance_checker.runner import CheckSuite, ComplianceChecker

    CheckSuite.load_all_available_checkers()
    report = path.with_name(f".{path.name}.cf.json")
    ComplianceChecker.run_checker(
        str(path), ["cf:1.10"], 0, "normal", output_filename=str(report), output_format="json"
    )
    result = json.loads(report.read_text())["cf:1.10"]
    report.unlink()
    failed = [c for c in result["high_priorities"] if c["value"][0] < c["value"][1]]
    return [f"{c['name']}: {msg}" for c in failed for msg in c["msgs"]]


@pytest.mark.parametrize("kind", KINDS)
def test_every_archive_passes_the_cf_checker(written, kind):
    assert cf_errors(written[kind]) == []


def test_the_checker_sees_what_write_mends(tmp_path, written):
    """The heap archive written by plain xarray, as the pipeline wrote it before, fails the
    checker (_FillValue on the coordinates, t~ a time of units 1); through `archive.write` the
    same data passes."""
    ds = archive.read(written["heap theory"])
    ds["t"].attrs["standard_name"] = "time"
    for name in ds.variables:
        ds[name].attrs.pop("axis", None)
    ds.to_netcdf(tmp_path / "plain.nc")
    errors = "\n".join(cf_errors(tmp_path / "plain.nc"))
    assert "'t' must not have the _FillValue" in errors and "t does not have correct time" in errors
    assert cf_errors(archive.write(ds, tmp_path / "mended.nc")) == []


def test_cf_xarray_finds_the_axes(written):
    import cf_xarray  # noqa: F401  (the .cf accessor)

    pressure = archive.read(written["pressure foam"])
    assert {"X", "Z", "T"} <= set(pressure.cf.axes)
    assert pressure.cf["T"].name == "time_s" and pressure["time_s"].values[0] > 0  # seconds
    plan = archive.read(written["heap potential3d"])
    assert plan.cf.axes == {"X": ["x"], "Y": ["z"], "T": ["time_s"]}  # t~ is dimensionless
    assert "standard_name" not in plan["t"].attrs


def test_large_variables_are_compressed_and_history_names_the_command(written):
    import netCDF4

    with netCDF4.Dataset(written["pressure foam"]) as nc:
        assert nc["p_bed"].filters()["zlib"] and not nc["x"].filters()["zlib"]
        assert "_FillValue" not in nc["x"].ncattrs()
        # the command that wrote it: this process's (pytest, or a pytest-xdist worker's)
        assert nc.getncattr("history").endswith(archive.command_line())

"""Case generation: the numbers of `parameters`, golden files, incremental regeneration, and
OpenFOAM's own `foamDictionary` reading the generated dictionaries back.

Golden files live in tests/golden/. After an intended change of the generator (mesh layout,
MESH_LEVELS, template entries), regenerate them with

    HEAPFOAM_UPDATE_GOLDEN=1 .venv/bin/pytest tests/test_foam_case.py -k golden

and review the diff before committing it.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
from pathlib import Path

import pytest

from pipeline.errors import OptionError
from pipeline.foam.case import (
    CASE_JSON,
    PARAMETERS,
    case_parameters,
    cell_count,
    generate,
    graded_cells,
    smallest_cell,
)
from pipeline.foam.tools import foam_env
from pipeline.scene import MESH_LEVELS, Scene, scene_from_dict
from tests.conftest import require_openfoam

GOLDEN = Path(__file__).parent / "golden"
UPDATE = os.environ.get("HEAPFOAM_UPDATE_GOLDEN") == "1"

# A fixed scene (the square-plate experiment), kept here so that edits of the built-in scene
# files do not move the golden files.
SCENE = {
    "name": "golden-square",
    "description": "square plate, W = 3.75 cm, 15 Hz",
    "plate": {"kind": "rigid", "half_width": 0.0375, "thickness": 0.003, "span": 0.075},
    "gap": {"height": 0.021},
    "tank": {"half_width": 0.15, "water_depth": 0.045, "bed_depth": 0.05},
    "forcing": {"amplitude": 1.15e-3, "frequency": 15.0},
    "bed": {
        "permeability": 5.0e-12,
        "particle_density": 2700.0,
        "particle_diameter": 0.71e-3,
        "concentration": 0.6,
        "repose_angle": 17.0,
    },
    "fluid": {"density": 1000.0, "kinematic_viscosity": 1.0e-6},
}


def scene(**mesh: object) -> Scene:
    data = json.loads(json.dumps(SCENE))
    data["mesh"] = mesh
    return scene_from_dict(data)


def foam_dictionary(case: Path, file: str, entry: str) -> str:
    """An entry as OpenFOAM reads it (macros expanded), at 17 significant digits."""
    out = subprocess.run(
        ["foamDictionary", str(case / file), "-entry", entry, "-value", "-precision", "17"],
        capture_output=True,
        text=True,
        env=foam_env(),
        check=True,
    )
    return out.stdout.strip()


def files_of(case: Path) -> dict[str, tuple[bytes, int]]:
    return {
        p.relative_to(case).as_posix(): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(case.rglob("*"))
        if p.is_file()
    }


def test_time_step_and_writes_come_from_the_scene():
    p = case_parameters(scene(steps_per_period=120, max_periods=5))
    assert p["deltaT"] == 1.0 / (15.0 * 120)
    assert p["endTime"] == 5 / 15.0
    assert p["writeEverySteps"] == 30  # T/4: the extreme plate positions are written
    assert p["omega"] == pytest.approx(2 * math.pi * 15.0, rel=1e-15)
    assert p["darcyCoeff"] == pytest.approx(2e11, rel=1e-15)
    assert p["sampleXEnd"] == pytest.approx(0.15 - 1e-6, rel=1e-15)


def test_levels_refine_every_block():
    counts = {level: case_parameters(scene(), level) for level in MESH_LEVELS}
    keys = ("nxPlate", "nxOuter", "nyBed", "nyGap", "nyPlate", "nyAbove")
    levels = list(MESH_LEVELS)
    for coarse, fine in itertools.pairwise(levels):
        assert all(counts[fine][k] >= counts[coarse][k] for k in keys), (coarse, fine)
        assert cell_count(counts[fine]) > 3 * cell_count(counts[coarse])
    assert counts["coarse"]["nxPlate"] == MESH_LEVELS["coarse"]


def test_graded_blocks_hold_their_smallest_cell():
    # 10 cells growing 4x over 1 m: the first one is 1 (r - 1)/(r^10 - 1), r = 4^(1/9)
    r = 4.0 ** (1 / 9)
    assert smallest_cell(1.0, 10, 4.0) == pytest.approx((r - 1) / (r**10 - 1), rel=1e-14)
    n = graded_cells(1.0, 0.05, 4.0)
    assert smallest_cell(1.0, n, 4.0) <= 0.05 < smallest_cell(1.0, n - 1, 4.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"level": "huge"}, "mesh level 'huge'; allowed: coarse, medium, fine"),
        ({"cells_per_half_width": 1}, "cells_per_half_width = 1"),
        ({"n_subdomains": 0}, "n_subdomains = 0"),
    ],
)
def test_bad_options_are_refused(kwargs, match):
    with pytest.raises(OptionError, match=match):
        case_parameters(scene(), **kwargs)


def test_steps_per_period_must_hold_the_quarter_periods():
    with pytest.raises(OptionError, match="steps_per_period = 30 must be a multiple of 4"):
        case_parameters(scene(steps_per_period=30))


@pytest.mark.parametrize("name", [PARAMETERS, CASE_JSON])
def test_golden(tmp_path, name):
    case = generate(scene(), tmp_path / "case", level="coarse")
    text = (case / name).read_text()
    golden = GOLDEN / f"square-coarse.{name}"
    if UPDATE:
        golden.parent.mkdir(exist_ok=True)
        golden.write_text(text)
    assert text == golden.read_text(), f"regenerate with HEAPFOAM_UPDATE_GOLDEN=1 ({__doc__})"


def test_delta_t_is_written_at_full_precision(tmp_path):
    case = generate(scene(), tmp_path / "case")
    line = next(
        ln for ln in (case / PARAMETERS).read_text().splitlines() if ln.startswith("deltaT ")
    )
    value = line.split()[1].rstrip(";")
    assert float(value) == 1.0 / 900.0  # round trip: all 17 digits are there
    assert len(value.replace("0.", "", 1).lstrip("0")) >= 15


def test_regeneration_is_byte_identical_and_a_change_is_detected(tmp_path):
    case = generate(scene(), tmp_path / "case")
    first = files_of(case)
    # pretend a run happened
    (case / "0.1").mkdir()
    (case / "log.pimpleFoam").write_text("ran\n")
    generate(scene(), case)
    assert {k: v for k, v in files_of(case).items() if k in first} == first  # bytes and mtimes
    assert (case / "0.1").is_dir(), "same inputs: the run's results stay"

    generate(scene(steps_per_period=120), case)
    record = json.loads((case / CASE_JSON).read_text())
    assert record["scene"]["mesh"]["steps_per_period"] == 120
    assert record["parameters"]["deltaT"] == 1.0 / 1800.0
    assert not (case / "0.1").exists(), "a changed scene invalidates the earlier run"
    assert not (case / "log.pimpleFoam").exists()


def test_a_folder_that_is_not_a_case_is_not_overwritten(tmp_path):
    (tmp_path / "notes.txt").write_text("mine\n")
    with pytest.raises(OptionError, match=r"not empty and holds no case\.json"):
        generate(scene(), tmp_path)
    assert (tmp_path / "notes.txt").read_text() == "mine\n"


@pytest.mark.foam
def test_openfoam_reads_the_generated_dictionaries(tmp_path):
    require_openfoam()
    case = generate(scene(steps_per_period=60), tmp_path / "case", level="coarse")
    p = json.loads((case / CASE_JSON).read_text())["parameters"]
    assert float(foam_dictionary(case, "system/controlDict", "deltaT")) == 1.0 / 900.0
    assert float(foam_dictionary(case, "system/controlDict", "writeInterval")) == 15
    assert foam_dictionary(case, "system/fvSchemes", "ddtSchemes/default") == "backward"
    diffusivity = foam_dictionary(
        case, "constant/dynamicMeshDict", "displacementLaplacianCoeffs/diffusivity"
    ).split()
    assert diffusivity[0] == "exponential"
    assert float(diffusivity[1]) == pytest.approx(1 / 0.021, rel=1e-15)
    blocks = foam_dictionary(case, "system/blockMeshDict", "blocks")
    assert f"bed ( {p['nxPlate']} {p['nyBed']} 1 )" in blocks
    assert f"( {p['nxOuter']} {p['nyGap']} 1 )" in blocks
    assert "( ( 0.5 0.5 4 ) ( 0.5 0.5 0.25 ) )" in blocks
    amplitude = foam_dictionary(case, "0/pointDisplacement", "boundaryField/plate/amplitude")
    assert [float(v) for v in amplitude.strip("()").split()] == [0.0, 1.15e-3, 0.0]


@pytest.mark.foam
def test_blockmesh_builds_the_counted_cells(tmp_path):
    require_openfoam()
    case = generate(scene(), tmp_path / "case", cells_per_half_width=6)
    subprocess.run(
        ["blockMesh"], cwd=case, env=foam_env(), check=True, capture_output=True, timeout=60
    )
    owner = (case / "constant" / "polyMesh" / "owner").read_text()[:2000]
    p = json.loads((case / CASE_JSON).read_text())["parameters"]
    assert f"nCells:{cell_count(p)} " in owner

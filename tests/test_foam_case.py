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

import numpy as np
import pytest

from pipeline.errors import HeapfoamError, OptionError, RecordError, SolverError
from pipeline.foam.case import (
    CASE_JSON,
    PARAMETERS,
    case_parameters,
    cell_count,
    check_ranks,
    decompose_for,
    decomposition,
    generate,
    graded_cells,
    smallest_cell,
)
from pipeline.foam.foamcase import (
    END_MARK,
    RESTART_FILES,
    FoamCase,
    is_written_time,
    parse_time,
    read_points,
    time_name,
)
from pipeline.foam.logs import check_mesh_summary, cpu_seconds, last_time
from pipeline.foam.runner import cell_centres
from pipeline.foam.sampling import PROBE_DIR, PROBE_LOCATIONS, probe_locations, probed_cells
from pipeline.foam.tools import foam_env
from pipeline.scene import MESH_LEVELS, Scene, load_scene, scene_from_dict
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
        ({"dims": 4}, r"dims = 4; allowed: 2 \(the slice\) or 3"),
        ({"controls": {"pTolerance": 1e-6, "nope": 1}}, r"solver controls \['nope'\]"),
        ({"controls": {"nOuterCorrectors": 0}}, "nOuterCorrectors = 0 must be a whole number"),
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
    assert float(value) == 1.0 / 720.0  # 48 steps at 15 Hz, round trip: all 17 digits there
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

    # another scene's values: a case that ran is refused, naming what differs; nothing moves
    with pytest.raises(RecordError, match=r"mesh.steps_per_period: 48 -> 120.*--replace"):
        generate(scene(steps_per_period=120), case)
    assert (case / "0.1").is_dir()
    assert {k: v for k, v in files_of(case).items() if k in first} == first
    assert json.loads((case / CASE_JSON).read_text())["scene"]["mesh"]["steps_per_period"] == 48
    generate(scene(steps_per_period=120), case, on_other="aside")  # --replace
    record = json.loads((case / CASE_JSON).read_text())
    assert record["scene"]["mesh"]["steps_per_period"] == 120
    assert record["parameters"]["deltaT"] == 1.0 / 1800.0
    assert not (case / "0.1").exists() and not (case / "log.pimpleFoam").exists()
    (aside,) = tmp_path.glob("case.replaced-*")
    assert (aside / "0.1").is_dir() and (aside / "log.pimpleFoam").read_text() == "ran\n"
    (case / "0.2").mkdir()  # a scratch case (a grown bed's) is cleaned instead
    generate(scene(), case, on_other="discard")
    assert not (case / "0.2").exists() and len(list(tmp_path.glob("case.replaced-*"))) == 1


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
    # the default correctors (SOLVER_CONTROLS): PISO, the non-orthogonal correction explicit
    assert int(foam_dictionary(case, "system/fvSolution", "PIMPLE/nOuterCorrectors")) == 1
    assert int(foam_dictionary(case, "system/fvSolution", "PIMPLE/nNonOrthogonalCorrectors")) == 0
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
    assert FoamCase(case).cells == cell_count(p)


# --- the quarter tank, the decomposition, the files an OpenFOAM user opens -----------------------


@pytest.mark.parametrize(
    ("ranks", "dims", "split"),
    [
        (1, 2, (1, 1)),
        (2, 2, (2, 1)),
        (4, 2, (4, 1)),
        (1, 3, (1, 1)),
        (2, 3, (1, 2)),
        (4, 3, (2, 2)),
        (6, 3, (2, 3)),
        (8, 3, (2, 4)),
        (7, 3, (1, 7)),
    ],
)
def test_the_decomposition_follows_the_ranks(ranks, dims, split):
    d = decomposition(ranks, dims)
    assert d["nSubdomains"] == ranks and d["nSubdomainsX"] == split[0]
    assert d.get("nSubdomainsZ", 1) == split[1]
    assert d["nSubdomainsX"] * d.get("nSubdomainsZ", 1) == ranks


@pytest.mark.parametrize("ranks", [0, -1, True, 1.5, "2"])
def test_ranks_below_one_or_not_whole_are_refused(ranks):
    with pytest.raises(OptionError, match=r"--np = .*allowed: a whole number >= 1"):
        check_ranks(ranks)


def test_another_decomposition_keeps_what_the_case_ran(tmp_path):
    case = generate(scene(), tmp_path / "case", n_subdomains=2)
    (case / "0.1").mkdir()
    generate(scene(), case, n_subdomains=4)
    assert (case / "0.1").is_dir(), "only the split changed: the run stays"
    assert FoamCase(case).record["parameters"]["nSubdomainsX"] == 4
    decompose_for(case, 2)
    params = FoamCase(case).parameters
    assert (params["nSubdomains"], params["nSubdomainsX"]) == (2, 2)
    assert (case / "0.1").is_dir()


def test_the_quarter_tank_has_its_own_parameters_and_files(tmp_path):
    s = load_scene("square-15hz")
    case = generate(s, tmp_path / "case3d", level="coarse", dims=3)
    p = FoamCase(case).record["parameters"]
    assert FoamCase(case).record["template"] == "quarter-tank"
    assert "zThickness" not in p and p["tankHalfSpan"] == s.tank.half_span
    assert p["plateHalfSpan"] == 0.5 * s.plate.span
    assert (p["nxPlate"], p["nzPlate"]) == (6, 6)  # a square plate: the level's cells both ways
    assert cell_count(p) == 7509  # 15 blocks: 19 x 21 x 19 minus the 6 x 2 x 6 plate hole
    ny = p["nyBed"] + p["nyGap"] + p["nyPlate"] + p["nyAbove"]
    assert (p["nxPlate"] + p["nxOuter"], ny, p["nyPlate"]) == (19, 21, 2)
    probes = (case / PROBE_LOCATIONS).read_text()
    assert probes.count("\n    (") == len(probed_cells(p))
    # a long plate keeps near-cubic cells: at least half the level's cells across its span
    long = case_parameters(load_scene("rigid-long-30hz"), "coarse", dims=3)
    assert long["nzPlate"] == 3 and long["nxPlate"] == 15
    # another scene's grid: written once, and a regeneration leaves every file alone
    other = generate(load_scene("rigid-long-30hz"), tmp_path / "long3d", dims=3)
    first = files_of(other)
    generate(load_scene("rigid-long-30hz"), other, dims=3)
    assert files_of(other) == first


def test_every_case_opens_in_paraview_and_runs_and_cleans_by_hand(tmp_path):
    for dims in (2, 3):
        case = generate(scene(), tmp_path / f"case{dims}", dims=dims)
        assert (case / "case.foam").is_file()
        for script in ("Allrun", "Allclean"):
            assert os.access(case / script, os.X_OK)
        allrun = (case / "Allrun").read_text()
        assert "nSubdomains" in allrun and "topoSet" in allrun and "chunkControl" in allrun


@pytest.mark.foam
def test_allclean_leaves_the_generated_case(tmp_path):
    require_openfoam()
    case = generate(scene(), tmp_path / "case", cells_per_half_width=6)
    before = set(files_of(case))
    for name in ("0.1/U", "processor0/constant/x", "log.blockMesh", "system/chunkControl"):
        (case / name).parent.mkdir(parents=True, exist_ok=True)
        (case / name).write_text("ran\n")
    subprocess.run([str(case / "Allclean")], check=True, env=foam_env(), timeout=60)
    assert set(files_of(case)) == before


# --- FoamCase: the case on disk read back ------------------------------------------------------

SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
CLOSED = f"FoamFile\n{{\n    object x;\n}}\n(0 0 0)\n{END_MARK.decode()} * * * //\n"


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("golden", {"level": "coarse"}),
        ("square-15hz", {"level": "medium", "n_subdomains": 4}),
        ("flexible-90hz", {"cells_per_half_width": 6}),
    ],
)
def test_parameters_read_back_equal_what_was_written(tmp_path, name, options):
    s = scene() if name == "golden" else load_scene(name)
    if s.plate.kind == "flexible":  # the beam's table: no plate FEM to solve for a read-back
        s = s.replace("plate", model="beam")
    case = generate(s, tmp_path / "case", **options)
    written = case_parameters(s, options.get("level"), **_without(options, "level"))
    back = FoamCase(case).parameters
    assert back == written == FoamCase(case).record["parameters"]
    # floats round-trip exactly, counts stay whole numbers, words stay words
    assert back["deltaT"] == written["deltaT"] and isinstance(back["nxPlate"], int)
    assert {k: type(v) for k, v in back.items()} == {k: type(v) for k, v in written.items()}
    assert back["timeScheme"] == s.mesh.time_scheme


def _without(options: dict, key: str) -> dict:
    return {k: v for k, v in options.items() if k != key}


def test_a_case_without_parameters_or_record(tmp_path):
    case = FoamCase(tmp_path)
    assert case.parameters == {}
    assert case.cells is None
    with pytest.raises(OptionError, match=r"no case\.json; generate the case first"):
        _ = case.record
    (tmp_path / PARAMETERS).write_text("a 1;\nb { c 2;\n")
    with pytest.raises(HeapfoamError, match="parameters: not an OpenFOAM dictionary"):
        _ = case.parameters


def test_the_committed_sample_read_as_a_case():
    case = FoamCase(SAMPLE)
    p = case.parameters
    assert (p["nSampleX"], p["deltaT"], p["frequency"]) == (301, 0.00111111111111111, 15)
    assert p["gradeYGap"] == [[0.5, 0.5, 4], [0.5, 0.5, 0.25]]  # a list, not a string
    assert case.cells == 2440  # nCells of the owner header's note
    assert case.clock_time() == 8.0  # the last ClockTime of log.pimpleFoam
    assert case.log_tail("pimpleFoam", lines=1) == "7.90 s wall"
    surface = case.read_set("bedSurface")  # sampled by `sets`, before the probes
    times = surface.time.tolist()
    assert len(times) == 30 and times == sorted(times)
    assert times[0] == pytest.approx(1 / 15 + 4 / 900, rel=1e-7) and times[-1] == 0.2
    assert surface.p.shape == (30, 61) and surface.coord[0] == 1e-6
    assert case.times() == [] and not case.mesh_ready  # sampled sets only, no fields


def test_only_the_header_of_the_owner_file_is_read(tmp_path):
    owner = tmp_path / "constant" / "polyMesh" / "owner"
    owner.parent.mkdir(parents=True)
    header = (SAMPLE / "constant" / "polyMesh" / "owner").read_bytes()
    owner.write_bytes(header + b"9881\n(\n" + b"\xff{(;" * 100_000)  # no parser would take this
    assert FoamCase(tmp_path).cells == 2440
    owner.write_bytes(header.replace(b"nCells:2440", b"nZones:1"))
    assert FoamCase(tmp_path).cells is None


def _write_time(root: Path, name: str, *, cut: str | None = None) -> Path:
    """A written time folder: every restart file closed by OpenFOAM's banner, or `cut` not."""
    folder = root / name
    for rel in (*RESTART_FILES, "uniform/time"):
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(CLOSED if rel != cut else CLOSED[:20])
    return folder


def test_time_folders_in_order_and_the_broken_ones_dropped(tmp_path):
    for name in ("0.5", "0.25", "1e-3", "2", "0.75"):
        _write_time(tmp_path, name)
    _write_time(tmp_path, "1.5", cut="U")  # cut short by an interruption
    _write_time(tmp_path, "0.6", cut="phi")  # earlier than a complete one: kept
    for other in ("0", "constant", "system", "notes"):
        (tmp_path / other).mkdir()
    (tmp_path / "3").write_text("a file, not a folder")
    (tmp_path / "2" / "U").unlink()  # missing a restart file
    case = FoamCase(tmp_path)
    assert [t.time for t in case.times()] == [1e-3, 0.25, 0.5, 0.6, 0.75, 1.5, 2.0]
    assert [t.path.name for t in case.times()][:2] == ["1e-3", "0.25"]
    assert [t.complete() for t in case.times()] == [True] * 3 + [False, True, False, False]
    assert case.drop_broken_times() == 0.75
    assert [t.time for t in case.times()] == [1e-3, 0.25, 0.5, 0.6, 0.75]
    assert case.time_near(0.26, 0.02).path.name == "0.25"
    with pytest.raises(SolverError, match=r"no written time near t = 0\.4 s"):
        case.time_near(0.4, 0.02)


def test_processor_folders_are_cases_of_their_own(tmp_path):
    for rank in (1, 0):
        _write_time(tmp_path / f"processor{rank}", "0.5")
    (tmp_path / "processorX").mkdir()
    procs = FoamCase(tmp_path).processors()
    assert [p.path.name for p in procs] == ["processor0", "processor1"]
    assert all(p.times()[0].time == 0.5 and p.times()[0].complete() for p in procs)


def test_time_names_round_trip():
    for t in (0.0, 1 / 900, 0.2, 1e-9, 3.0):
        assert parse_time(time_name(t)) == t
    assert time_name(0.0) == "0" and parse_time("constant") is None
    assert [is_written_time(n) for n in ("0", "0.1", "1e-3", "system")] == [0, 1, 1, 0]


def _probe_file(root: Path, start: str, rows: list[str], probes: int = 2) -> None:
    folder = root / PROBE_DIR / start
    folder.mkdir(parents=True)
    head = "".join(f"# Probe {i} ({i} 0 0)\n" for i in range(probes)) + "#  Probe 0 1\n#  Time\n"
    (folder / "p").write_text(head + "".join(rows))


def test_probes_of_restarted_and_interrupted_runs(tmp_path):
    _probe_file(tmp_path, "0", ["0.1 1 2\n", "0.2 3 4\n", "0.3 5 6\n"])
    _probe_file(tmp_path, "0.2", ["0.3 7 8\n", "0.4 9 1"])  # restarted at 0.2, then cut short
    time, values = FoamCase(tmp_path).read_probes()
    assert time.tolist() == [0.1, 0.2, 0.3] and values.tolist() == [[1, 2], [3, 4], [7, 8]]
    time, _ = FoamCase(tmp_path).read_probes(since=0.2)
    assert time.tolist() == [0.2, 0.3]
    with pytest.raises(HeapfoamError, match="no bed probes"):
        FoamCase(tmp_path / "elsewhere").read_probes()


@pytest.mark.foam
@pytest.mark.parametrize("dims", [2, 3])
def test_the_probes_sit_on_the_meshs_cell_centres(tmp_path, dims):
    """Each probe is the centre of a cell of the bed or of the water's first row above it, so
    a probe's value is its cell's: the generator's graded layout is blockMesh's."""
    require_openfoam()
    case = generate(scene(), tmp_path / "case", cells_per_half_width=4, dims=dims)
    subprocess.run(
        ["blockMesh"], cwd=case, env=foam_env(), check=True, capture_output=True, timeout=60
    )
    centres = cell_centres(FoamCase(case), {})
    probes = probe_locations(FoamCase(case).parameters)
    nearest = np.array([np.min(np.linalg.norm(centres - q, axis=1)) for q in probes])
    assert nearest.max() < 1e-12  # [m]: round-off of 15 written digits; a cell is > 1e-4 m
    p = FoamCase(case).parameters
    assert np.all(probes[:, 1] < p["gapHeight"] / 2)
    assert np.unique(probes, axis=0).shape == probes.shape


@pytest.mark.foam
def test_binary_points_read_as_the_ascii_ones(tmp_path):
    """A case written with `writeFormat binary` (a user's choice): its mesh points read back
    as the ascii mesh's, to the 15 significant digits ascii writes (writePrecision)."""
    require_openfoam()
    meshes = []
    for fmt in ("ascii", "binary"):
        case = generate(scene(), tmp_path / fmt, cells_per_half_width=6)
        for cmd in (
            ["foamDictionary", "system/controlDict", "-entry", "writeFormat", "-set", fmt],
            ["blockMesh"],
        ):
            subprocess.run(cmd, cwd=case, env=foam_env(), check=True, capture_output=True)
        points = case / "constant" / "polyMesh" / "points"
        assert (b"binary" in points.read_bytes()[:1000]) == (fmt == "binary")
        meshes.append(read_points(points))
    assert meshes[0].shape == meshes[1].shape
    # half a unit in the 15th significant digit of each value
    assert np.all(np.abs(meshes[0] - meshes[1]) <= 5e-15 * np.abs(meshes[1]))


def test_points_files_are_read_with_and_without_a_header(tmp_path):
    points = [(0.0, 1.0, 2.0), (3.5, -4.0, 5e-7), (6.0, 7.0, 8.0)]
    body = "3\n(\n" + "\n".join(f"({x} {y} {z})" for x, y, z in points) + "\n)\n"
    banner = "// * * * * * //\n"
    header = 'FoamFile\n{\n    class vectorField;\n    note "n:3";\n    object points;\n}\n'
    (tmp_path / "points").write_text(f"/* C++ */\n{header}{banner}\n{body}\n{banner}")
    (tmp_path / "table").write_text(body)
    for name in ("points", "table"):
        assert read_points(tmp_path / name).tolist() == [list(p) for p in points]
    (tmp_path / "short").write_text(body.replace("(6.0 7.0 8.0)", ""))
    with pytest.raises(SolverError, match="2 points read, 3 announced"):
        read_points(tmp_path / "short")
    (tmp_path / "binary").write_text(header + "3\x00\x01")
    with pytest.raises(SolverError, match="not an ascii pointField"):
        read_points(tmp_path / "binary")


def test_default_ranks_are_serial_and_asked_for_ranks_win():
    """Serial when no ranks are asked for (the study `scaling`: no level of the quarter tank
    faster on two ranks); asked-for ranks win."""
    from pipeline.tiers.foam import ranks_for

    assert ranks_for(None) == 1
    assert ranks_for(3) == 3


def test_cpu_seconds_sum_every_process_of_a_log(tmp_path):
    """A log that holds two solver processes (a run per period appends to one log): each
    process's last ExecutionTime, summed; ClockTime is not CPU time."""
    log = tmp_path / "log.pimpleFoam"
    step = "Time = {t}\nExecutionTime = {e} s  ClockTime = {c} s\n"
    first = [step.format(t=t, e=e, c=c) for t, e, c in ((1, 0.5, 1), (2, 1.25, 2))]
    second = [step.format(t=t, e=e, c=c) for t, e, c in ((3, 0.25, 1), (4, 0.75, 1))]
    log.write_text("".join(first + second))
    assert cpu_seconds(log) == 1.25 + 0.75
    assert math.isnan(cpu_seconds(tmp_path / "none"))


def test_log_lines():
    assert last_time(b"Courant\nTime = 0.5\n\nsmooth\nTime = 0.75\nExecutionTime\n") == 0.75
    assert last_time(b"no time here\n") is None
    text = (
        "    Mesh non-orthogonality Max: 41.5 average: 9.1\n"
        " ***Max skewness = 4.25, 2 highly skew faces\n\nMesh OK.\n"
    )
    assert check_mesh_summary(text) == {
        "ok": True,
        "max_non_orthogonality": 41.5,
        "max_skewness": 4.25,
    }
    bad = check_mesh_summary("Failed 1 mesh checks.\n")
    assert not bad["ok"] and math.isnan(bad["max_skewness"])


def test_the_mpi_launcher_for_one_case_across_machines(monkeypatch):
    from pipeline.foam.tools import MPIRUN_ENV, launcher, tool_command

    monkeypatch.delenv(MPIRUN_ENV, raising=False)
    cores = os.cpu_count() or 1
    assert launcher(cores) == ["mpirun", "-np", str(cores)]
    assert launcher(cores + 1) == ["mpirun", "--oversubscribe", "-np", str(cores + 1)]
    monkeypatch.setenv(MPIRUN_ENV, "srun -n {ranks}")
    assert tool_command(["pimpleFoam"], ranks=64) == ["srun", "-n", "64", "pimpleFoam", "-parallel"]
    monkeypatch.setenv(MPIRUN_ENV, "mpirun --hostfile hosts -np {ranks}")
    assert launcher(8) == ["mpirun", "--hostfile", "hosts", "-np", "8"]
    assert tool_command(["pimpleFoam"], ranks=1) == ["pimpleFoam"]  # serial: no launcher


@pytest.mark.parametrize("dims", [2, 3])
def test_each_template_lists_the_probes_of_its_own_parameters(dims):
    """A template runs by itself on its prototype `parameters`: its `system/bedProbes` is the
    one the generator writes for them."""
    from pipeline.foam.case import TEMPLATES
    from pipeline.foam.foamcase import read_dictionary
    from pipeline.foam.sampling import probe_locations_text

    root = TEMPLATES[dims]
    own = probe_locations_text(read_dictionary(root / PARAMETERS))
    assert (root / PROBE_LOCATIONS).read_text() == own

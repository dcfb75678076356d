"""A bending plate in the CFD: the tabulated plate motion (timeVaryingMappedFixedValue on
`pointDisplacement`) moves the plate patch points by exactly w(x) sin(omega t), the bed stays
still and the mesh stays sound at the extreme positions; a rigid plate's case is untouched.

Tiny case: flexible-90hz (3 sign changes of w along the plate), 6 cells across W, 24 steps per
period, 2 periods, so the second period is a restart that reads the written fields back.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.foam.case import (
    BOUNDARY_DATA,
    TEMPLATE,
    expand_macros,
    generate,
    plate_motion_times,
    read_record,
)
from pipeline.foam.foamcase import FoamCase, read_points, time_folders
from pipeline.foam.runner import solve
from pipeline.plate import deflection
from pipeline.scene import Scene, load_scene, scene_from_dict
from tests.conftest import require_openfoam
from tests.meshcheck import bed_displacement, check_mesh_at_extremes

TINY_CELLS = 6
PERIODS = 2
STEPS = 24


def bending_scene() -> Scene:
    """The beam's shape: its 3 sign changes, and no plate FEM to solve for a mesh test."""
    return (
        load_scene("flexible-90hz")
        .replace("plate", model="beam")
        .replace("mesh", steps_per_period=STEPS, max_periods=PERIODS, periodic_tolerance=1e-8)
    )


def plate_points(case: Path) -> np.ndarray:
    """Indices of the plate patch points in constant/polyMesh/points (the rim of the hole)."""
    p = read_record(case)["parameters"]
    rest = read_points(case / "constant" / "polyMesh" / "points")
    eps = 1e-9 * p["plateHalfWidth"]
    x, y = rest[:, 0], rest[:, 1]
    on = (x <= p["plateHalfWidth"] + eps) & (y >= p["gapHeight"] - eps)
    return np.nonzero(on & (y <= p["yPlateTop"] + eps))[0]


def displacement_errors(case: Path, scene: Scene) -> dict[float, float]:
    """Largest |moved - rest - (0, w(x) sin(omega t), 0)| [m] on the plate, per written time."""
    p = read_record(case)["parameters"]
    rest = read_points(case / "constant" / "polyMesh" / "points")
    idx = plate_points(case)
    w = deflection(scene, rest[idx, 0])
    out = {}
    for folder, moved in FoamCase(case).moved_points():
        t = round(folder.time / p["deltaT"]) * p["deltaT"]
        want = np.zeros((idx.size, 3))
        want[:, 1] = w * math.sin(p["omega"] * t)
        got = moved[idx] - rest[idx]
        out[t] = float(np.max(np.abs(got - want)))
    return out


@pytest.fixture(scope="module")
def serial_case(tmp_path_factory: pytest.TempPathFactory) -> Path:
    require_openfoam()
    scene = bending_scene()
    case = generate(
        scene, tmp_path_factory.mktemp("flexible") / "case", cells_per_half_width=TINY_CELLS
    )
    solve(scene, case, ranks=1, progress=False)
    return case


@pytest.mark.foam
def test_the_table_points_are_the_plate_patch_points(serial_case):
    rest = read_points(serial_case / "constant" / "polyMesh" / "points")[plate_points(serial_case)]
    table = read_points_raw(serial_case / BOUNDARY_DATA / "points")
    assert len(table) == len(rest)
    gaps = np.min(np.linalg.norm(rest[:, None, :] - table[None, :, :], axis=2), axis=1)
    assert gaps.max() < 1e-15


@pytest.mark.foam
def test_the_plate_moves_by_the_tabulated_shape(serial_case):
    scene = bending_scene()
    errors = displacement_errors(serial_case, scene)
    T = 1.0 / scene.forcing.frequency
    times = [q * T for q in (0.25, 0.75, 1.25, 1.75)]  # +A, -A; the second period restarted
    for t in times:
        near = [e for s, e in errors.items() if abs(s - t) < 1e-9]
        assert near and near[0] < 1e-9, (t, errors)
    assert len(errors) == 4 * PERIODS
    # the shape bends: w changes sign along the plate, so this is not a rigid motion
    w = deflection(scene, np.linspace(0.0, scene.plate.half_width, 201))
    assert w.min() < -0.1 * scene.forcing.amplitude < 0.1 * scene.forcing.amplitude < w.max()


@pytest.mark.foam
def test_the_bed_stays_still_and_the_mesh_sound(serial_case):
    assert bed_displacement(serial_case) < 1e-9
    checks = check_mesh_at_extremes(serial_case)
    assert all(c["ok"] for c in checks.values()), checks


@pytest.mark.foam
def test_a_parallel_run_moves_the_plate_alike(tmp_path):
    require_openfoam()
    scene = bending_scene()
    case = generate(scene, tmp_path / "case", cells_per_half_width=TINY_CELLS, n_subdomains=2)
    solve(scene, case, ranks=2, progress=False)
    errors = displacement_errors(case, scene)
    assert len(errors) == 4 * PERIODS
    assert max(errors.values()) < 1e-9, errors


def read_points_raw(path: Path) -> np.ndarray:
    """A headerless OpenFOAM vector list (the boundaryData format) as an (n, 3) array."""
    text = path.read_text()
    n = int(text.split(maxsplit=1)[0])
    body = text[text.index("(") + 1 : text.rindex(")")]
    values = np.array(body.replace("(", " ").replace(")", " ").split(), dtype=float)
    assert values.size == 3 * n
    return values.reshape(n, 3)


def test_the_table_covers_every_time_step_to_the_end(tmp_path):
    scene = bending_scene()
    case = generate(scene, tmp_path / "case", cells_per_half_width=TINY_CELLS)
    p = read_record(case)["parameters"]
    table = time_folders(case / BOUNDARY_DATA, positive=False)
    folders, times = [f.path for f in table], [f.time for f in table]
    assert times == plate_motion_times(p)
    assert len(times) == PERIODS * STEPS + 1 and times[-1] == pytest.approx(p["endTime"], 1e-15)
    points = read_points_raw(case / BOUNDARY_DATA / "points")
    w = deflection(scene, points[:, 0])
    for folder, t in zip(folders[1:7], times[1:7], strict=True):
        values = read_points_raw(folder / "pointDisplacement")
        assert np.array_equal(values[:, 1], w * math.sin(p["omega"] * t))
        assert not values[:, [0, 2]].any()


def test_regeneration_leaves_the_table_alone_and_rigid_drops_it(tmp_path):
    scene = bending_scene()
    case = generate(scene, tmp_path / "case", cells_per_half_width=TINY_CELLS)
    files = sorted((case / BOUNDARY_DATA).rglob("*"))
    stamps = [f.stat().st_mtime_ns for f in files]
    generate(scene, case, cells_per_half_width=TINY_CELLS)
    assert [f.stat().st_mtime_ns for f in files] == stamps
    longer = scene.replace("mesh", max_periods=PERIODS + 1, steps_per_period=2 * STEPS)
    generate(longer, case, cells_per_half_width=TINY_CELLS)
    folders = [f for f in (case / BOUNDARY_DATA).iterdir() if f.is_dir()]
    assert len(folders) == (PERIODS + 1) * 2 * STEPS + 1  # the old table's times are gone
    rigid = load_scene("square-15hz")
    generate(rigid, case, cells_per_half_width=TINY_CELLS)
    assert not (case / "constant" / "boundaryData").exists()
    template = (TEMPLATE / "0" / "pointDisplacement").read_text()  # the rigid plate's again
    rigid_file = expand_macros(template, read_record(case)["parameters"])
    assert (case / "0" / "pointDisplacement").read_text() == rigid_file


@pytest.mark.foam
def test_a_measured_shape_moves_the_plate_in_the_cfd(tmp_path):
    """A filmed plate (a table of w at 9 points, in any unit, sign and scale) moves the patch
    points by A w(x)/max|w| sin(omega t), interpolated linearly between the table's points."""
    require_openfoam()
    data = bending_scene().to_dict()
    W = data["plate"]["half_width"]
    data["plate"] |= {
        "deflection_x": list(np.linspace(0.0, W, 9)),
        "deflection_w": [-2.0, -1.8, -1.1, -0.3, 0.4, 1.0, 1.6, 2.3, 3.0],
    }
    scene = scene_from_dict(data, source="filmed")
    case = generate(scene, tmp_path / "case", cells_per_half_width=TINY_CELLS)
    solve(scene, case, ranks=1, progress=False)
    errors = displacement_errors(case, scene)
    assert len(errors) == 4 * PERIODS and max(errors.values()) < 1e-9, errors
    tip = deflection(scene, np.array([W]))[0]
    assert tip == pytest.approx(scene.forcing.amplitude, rel=1e-12)  # max |w| is at the tip

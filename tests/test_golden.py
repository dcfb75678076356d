"""Every value of the built-in scenes as the code computed it before the restructuring of
issue 9 (tests/golden/values.json, written by the code of commit d46fbc7): the potential
tier's profiles and projections, the extraction of the committed OpenFOAM sample, every
heap the scenes grow, and the generated case files, byte for byte but the flexible plate's
motion table, by value within the bound of the beam's solve (`beam_tolerance`). The flexible
scenes are held to the half-plate beam they were recorded with (`recorded`): their default plate
FEM takes its added mass from iterative 3D solves, the same from run to run only to about
1e-9 (7e-10 of p_s measured), and is verified in tests/test_platefem.py instead."""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline import archive, stages, tiers
from pipeline.foam import case
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.plate import Beam
from pipeline.runfolder import RunFolder
from pipeline.scene import builtin_names, load_scene

HERE = Path(__file__).parent
GOLDEN = json.loads((HERE / "golden" / "values.json").read_text())["scenes"]
SAMPLE = HERE / "data" / "square-15hz-c1"
SAME = 1e-12  # relative: the same arithmetic, at most reordered


def recorded(name: str):
    """The built-in scene `name`, a flexible plate as the beam (the module docstring)."""
    built = load_scene(name)
    return built.replace("plate", model="beam") if built.plate.kind == "flexible" else built


def close(got, want) -> None:
    got, want = np.ravel(np.asarray(got, float)), np.ravel(np.asarray(want, float))
    assert got.shape == want.shape
    scale = max(float(np.max(np.abs(want))), 1e-300)
    assert float(np.max(np.abs(got - want))) <= SAME * scale


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """Each built-in scene's potential archive, and the CFD sample's for square-15hz."""
    root = tmp_path_factory.mktemp("runs")
    for name in builtin_names():
        folder = RunFolder.of(recorded(name), root)
        stages.extract(recorded(name), folder, tier="potential")
    square = RunFolder.of(load_scene("square-15hz"), root)
    shutil.copytree(SAMPLE, square.case)
    stages.extract(load_scene("square-15hz"), square, tier="foam")
    return root


@pytest.mark.parametrize("name", builtin_names())
def test_potential_tier_unchanged(runs, name):
    scene = recorded(name)
    want = GOLDEN[name]["potential"]
    ds = archive.read(RunFolder.of(scene, runs).pressure(tiers.get("potential").archive))
    for key in ("x", "p_s", "p_s_depth"):
        close(ds[key].values, want[key])
    for key in ("projection_ratio", "projection_ratio_periodic", "projection_ratio_periodic_exact"):
        close(ds.attrs[key], want[key])


def test_cfd_extraction_unchanged(runs):
    scene = load_scene("square-15hz")
    want = GOLDEN["square-15hz"]["foam_sample"]
    ds = archive.read(RunFolder.of(scene, runs).pressure(tiers.get("foam").archive))
    for key in ("p_s", "p_s_bed", "p_extension_depth"):
        close(ds[key].values, want[key])
    for key in ("projection_ratio", "projection_ratio_c", "phase_lag_rad", "harmonic_residual"):
        close(ds.attrs[key], want[key])
    for key in ("periodic_change", "fit_t0_s", "fit_t1_s"):
        close(ds.attrs[key], want[key])


HEAPS = [(n, t) for n in builtin_names() for t in GOLDEN[n]["heap"]]


@pytest.mark.parametrize(("name", "run"), HEAPS)
def test_heap_unchanged(runs, name, run):
    scene = recorded(name)
    pressure = run.removesuffix("-extension")  # foam-extension: foam on its extension
    field = "extension" if run != pressure else "sampled"
    ds = run_heap(
        HeapProblem.of(
            scene, stages.bed_pressure(scene, pressure, RunFolder.of(scene, runs)), field=field
        )
    )
    want = GOLDEN[name]["heap"][run]
    assert (ds.attrs["steps"], ds.attrs["heap_count"]) == (want["steps"], want["heap_count"])
    assert ds.attrs["bed_field"] == want["bed_field"]
    close(ds.attrs["t_stop"], want["t_stop"])
    close(ds["h"].values[-1], want["h_final"])


TABLES = "constant/boundaryData/plate/"  # the plate-motion table: points, <t>/pointDisplacement
N = 4  # unknowns of the beam's solve (Beam.forced_shape)
EPS = float(np.finfo(float).eps)
ULP_FN = 4  # allowed error of one float64 cos, sin, cosh, sinh (numpy's SVML or libm) [ulp]
ROW = re.compile(r"\((\S+) (\S+) (\S+)\)")


def is_table(relative: str) -> bool:
    """A file of the table computed by the beam (BLAS/LAPACK): compared by value, not bytes.
    The table's `points` are geometry (graded_positions, as system/bedProbes): bytes."""
    return relative.startswith(TABLES) and relative.endswith("/pointDisplacement")


def case_digest(folder: Path) -> tuple[int, str]:
    """The number of files OpenFOAM reads (case.json left out), and the SHA-256 over the
    digests of those that are not computed by the beam (`is_table`)."""
    rel = sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.is_file() and p.name != case.CASE_JSON
    )
    files = {k: hashlib.sha256((folder / k).read_bytes()).hexdigest() for k in rel}
    digest = "".join(f"{k} {v}\n" for k, v in sorted(files.items()) if not is_table(k))
    return len(files), hashlib.sha256(digest.encode()).hexdigest()


def read_table(path: Path) -> np.ndarray:
    """The rows (x, y, z) of an ascii vector list `N ( (x y z) ... )`, its layout checked."""
    lines = path.read_text().split("\n")
    count = int(lines[0])
    assert lines[1] == "(" and lines[count + 2 :] == [")", ""], path
    rows = [ROW.fullmatch(line) for line in lines[2 : count + 2]]
    assert all(rows), path
    return np.array([[float(v) for v in row.groups()] for row in rows])


def beam_tolerance(scene) -> float:
    """The bound on |w - w_golden| / max|w| of the beam's table between two CPUs (BLAS/LAPACK
    kernels, vectorised cos..sinh), w = A g(x) / g(peak), g = c . phi(x), rows c = e_1:

    the 4x4 LU solve is backward stable, |dA| <= gamma_3n |L||U| (Higham, Accuracy and
    Stability, Thm 9.4), so |dc| <= 3n cond(rows) eps |c|; the n-term sum c . phi and the
    ULP_FN ulp of each function add (n + ULP_FN) eps |c||phi|; each relative to max|g| is
    amplified by the cancellation S = max_x ||c|| ||phi(x)|| / max|g|, and counts twice (the shape
    and its peak); sin(omega t), the scaling by A and the product add 3 eps."""
    beam = Beam.of(scene)
    m = beam.mass + beam.added_mass
    b = (m * (2.0 * math.pi * scene.forcing.frequency) ** 2 / beam.rigidity) ** 0.25
    L = b * beam.length
    c, s, ch, sh = math.cos(L), math.sin(L), math.cosh(L), math.sinh(L)
    rows = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [-c, -s, ch, sh], [s, -c, sh, ch]], float)
    coef = np.linalg.solve(rows, [1.0, 0.0, 0.0, 0.0])
    bx = b * np.linspace(0.0, beam.length, 2001)
    phi = np.array([np.cos(bx), np.sin(bx), np.cosh(bx), np.sinh(bx)])
    cancel = np.linalg.norm(coef) * np.max(np.linalg.norm(phi, axis=0)) / np.max(np.abs(coef @ phi))
    kappa = np.linalg.cond(rows)
    return float((2.0 * (3 * N * kappa + N + ULP_FN) * cancel + 3.0) * EPS)


def check_plate_motion(scene, folder: Path, want: dict) -> None:
    """The table's time folders exactly, and at each t_n its pointDisplacement (0, y, 0)
    with y = w sin(omega t_n) for the golden amplitudes w within `beam_tolerance`."""
    root = folder / TABLES
    names = sorted((p.name for p in root.iterdir() if p.is_dir()), key=float)
    assert names == want["times"]
    w, omega = np.array(want["w"]), want["omega"]
    rtol = beam_tolerance(scene)  # (2 (3n cond + n + 4) S + 3) eps: 5.5e-13..1.7e-12 here
    assert rtol < 1e-10, f"{scene.name}: the beam's solve is ill-conditioned ({rtol:.1e})"
    bound = rtol * float(np.max(np.abs(w)))
    for name in names:
        got = read_table(root / name / "pointDisplacement")
        assert got.shape == (w.size, 3), name
        assert np.all(got[:, [0, 2]] == 0.0), name
        error = float(np.max(np.abs(got[:, 1] - w * math.sin(omega * float(name)))))
        assert error <= bound, f"t = {name}: |dy| = {error:.3e} m > {bound:.3e} m"


@pytest.mark.parametrize("name", builtin_names())
def test_generated_case_files_unchanged(tmp_path, name):
    """Every file OpenFOAM reads, byte for byte, but the flexible plate's motion table (its
    displacements differ in their last bits between CPUs: `check_plate_motion`); case.json
    (the resolved scene, which grows with the scene's keys) is left out: its parameters are
    `parameters`, compared here."""
    scene = recorded(name)
    folder = case.generate(scene, tmp_path / "case")
    want = GOLDEN[name]["case"]
    assert case_digest(folder) == (want["files"], want["sha256"])
    if "plate_motion" in want:
        check_plate_motion(scene, folder, want["plate_motion"])
    else:
        assert not (folder / TABLES).exists()


def test_plate_motion_check_catches_a_change(tmp_path):
    """The table's check fails on one displacement 1e-6 larger, relative."""
    scene = recorded("flexible-30hz")
    folder = case.generate(scene, tmp_path / "case")
    want = GOLDEN["flexible-30hz"]["case"]["plate_motion"]
    check_plate_motion(scene, folder, want)
    peak = max(want["times"], key=lambda t: abs(math.sin(want["omega"] * float(t))))
    path = folder / TABLES / peak / "pointDisplacement"
    y = read_table(path)[:, 1]
    i = int(np.argmax(np.abs(y)))
    lines = path.read_text().split("\n")
    lines[2 + i] = f"(0.0 {float(y[i]) * (1.0 + 1e-6)!r} 0.0)"
    path.write_text("\n".join(lines))
    with pytest.raises(AssertionError, match="t = "):
        check_plate_motion(scene, folder, want)

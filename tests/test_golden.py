"""Every value of the built-in scenes as the code computed it before the restructuring of
issue 9 (tests/golden/values.json, written by the code of commit d46fbc7): the potential
tier's profiles and projections, the extraction of the committed OpenFOAM sample, every
heap the scenes grow, and the generated case files, byte for byte."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline import archive, stages, tiers
from pipeline.foam import case
from pipeline.heap.run import bed_pressure, run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import builtin_names, load_scene

HERE = Path(__file__).parent
GOLDEN = json.loads((HERE / "golden" / "values.json").read_text())["scenes"]
SAMPLE = HERE / "data" / "square-15hz-c1"
SAME = 1e-12  # relative: the same arithmetic, at most reordered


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
        folder = RunFolder.of(load_scene(name), root)
        stages.extract(load_scene(name), folder, tier="potential")
    square = RunFolder.of(load_scene("square-15hz"), root)
    shutil.copytree(SAMPLE, square.case)
    stages.extract(load_scene("square-15hz"), square, tier="foam")
    return root


@pytest.mark.parametrize("name", builtin_names())
def test_potential_tier_unchanged(runs, name):
    scene = load_scene(name)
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
    scene = load_scene(name)
    pressure = run.removesuffix("-extension")  # foam-extension: foam on its extension
    field = "extension" if run != pressure else "sampled"
    ds = run_heap(scene, bed_pressure(scene, pressure, RunFolder.of(scene, runs)), field=field)
    want = GOLDEN[name]["heap"][run]
    assert (ds.attrs["steps"], ds.attrs["heap_count"]) == (want["steps"], want["heap_count"])
    assert ds.attrs["bed_field"] == want["bed_field"]
    close(ds.attrs["t_stop"], want["t_stop"])
    close(ds["h"].values[-1], want["h_final"])


@pytest.mark.parametrize("name", builtin_names())
def test_generated_case_files_unchanged(tmp_path, name):
    """Every file OpenFOAM reads, byte for byte; case.json (the resolved scene, which grows
    with the scene's keys) is left out: its parameters are `parameters`, compared here."""
    folder = case.generate(load_scene(name), tmp_path / "case")
    files = {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != case.CASE_JSON
    }
    digest = "".join(f"{k} {v}\n" for k, v in sorted(files.items()))
    want = GOLDEN[name]["case"]
    assert len(files) == want["files"]
    assert hashlib.sha256(digest.encode()).hexdigest() == want["sha256"]

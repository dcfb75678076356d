"""The CFD on a grown bed (issue 13, the heap's feedback): blockMesh's flat mesh with its
points lifted onto the heap (`pipeline.foam.bedmesh`), the probes in the lifted cells, and a
real run that feels the narrowed gap."""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pipeline import stages
from pipeline.bed import bilinear
from pipeline.errors import OptionError
from pipeline.foam import bedfit, bedmesh, case, runner, sampling
from pipeline.foam.foamcase import FoamCase
from pipeline.foam.tools import foam_env
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.tiers import foam
from tests.conftest import SAMPLE, require_openfoam

SCENE = load_scene("square-15hz")
W, H, A = SCENE.plate.half_width, SCENE.gap.height, SCENE.forcing.amplitude
SLOPE = math.tan(math.radians(SCENE.bed.repose_angle))


def cone(centre: float):
    """A heap h = c - S r of centre height c [W] (the slice: r = x; plan view: r = |(x, z)|)."""

    def height(x, z=0.0):
        return W * np.maximum(centre - SLOPE * np.hypot(x, z) / W, 0.0)

    return height


def meshed(path, *, dims, centre, cells=4):
    """A generated case on the cone, with blockMesh's points lifted onto it."""
    where = case.generate(
        SCENE, path, cells_per_half_width=cells, n_subdomains=1, dims=dims, bed_height=cone(centre)
    )
    subprocess.run(
        ["blockMesh"], cwd=where, env=foam_env(), check=True, capture_output=True, timeout=60
    )
    assert bedmesh.deform(FoamCase(where))
    return FoamCase(where)


@pytest.mark.foam
def test_a_bed_grown_by_nothing_is_the_flat_mesh_bitwise(tmp_path):
    require_openfoam()
    grown = meshed(tmp_path / "grown", dims=2, centre=0.0)
    flat = case.generate(SCENE, tmp_path / "flat", cells_per_half_width=4, n_subdomains=1)
    subprocess.run(["blockMesh"], cwd=flat, env=foam_env(), check=True, capture_output=True)
    np.testing.assert_array_equal(grown.points(), FoamCase(flat).points())
    probes = sampling.PROBE_LOCATIONS
    assert (grown.path / probes).read_text() == (flat / probes).read_text()


@pytest.mark.foam
@pytest.mark.parametrize("dims", [2, 3])
def test_the_lifted_mesh_lies_on_the_heap_and_each_probe_in_its_cell(tmp_path, dims):
    """The points of the bed's top row lie on the heap; each probe is nearer its own cell's
    centroid (OpenFOAM's) than half the way to the next centroid, so it lies in that cell
    and reads it; and checkMesh passes."""
    require_openfoam()
    grown = meshed(tmp_path / "case", dims=dims, centre=0.3)
    p = grown.parameters
    points = grown.points()
    x, z = sampling.node_axes(p)
    heights = sampling.node_heights(p)
    if dims == 2:
        column = np.interp(points[:, 0], x, heights[0])
    else:
        column = bilinear((z, x), heights, (points[:, 2], points[:, 0]))
    on_heap = np.abs(points[:, 1] - column) < 1e-12  # [m]: 15 written digits
    assert on_heap.sum() == x.size * z.size  # one point at every node column
    assert np.max(points[on_heap, 1]) == pytest.approx(0.3 * W, rel=1e-12)

    centres = runner.cell_centres(grown, {})
    probes = sampling.probe_locations(p)
    tree = cKDTree(centres)
    distance, cell = tree.query(probes)
    spacing = tree.query(centres[cell], k=2)[0][:, 1]
    assert np.unique(cell).size == len(probes)
    assert np.max(distance / spacing) < 0.5
    subprocess.run(["topoSet"], cwd=grown.path, env=foam_env(), check=True, capture_output=True)
    check = subprocess.run(
        ["checkMesh"], cwd=grown.path, env=foam_env(), check=True, capture_output=True, text=True
    )
    assert "Mesh OK." in check.stdout


def test_a_bed_at_the_plates_lowest_position_is_refused(tmp_path):
    reach = (H - A) / W
    with pytest.raises(OptionError, match=r"bed_height .* H - A"):
        case.generate(SCENE, tmp_path / "case", cells_per_half_width=4, bed_height=cone(reach))
    assert not (tmp_path / "case").exists()


@pytest.mark.foam
def test_the_cfd_on_a_grown_bed_feels_the_narrowed_gap(tmp_path):
    """A cone of 0.3 W under the plate, the scene's default mesh: the centre pressure rises
    (measured +17.7 %, the potential tier +20 %), less than a gap narrowed everywhere by 0.3 W
    would raise it (H / (H - 0.3 W), the thin-gap scaling of (2.1))."""
    require_openfoam()
    centre = {}
    for c in (0.0, 0.3):
        where = case.generate(SCENE, tmp_path / f"c{c}", n_subdomains=1, bed_height=cone(c))
        runner.solve(SCENE, where, ranks=1, progress=False)
        centre[c] = float(bedfit.extract(SCENE, where)["p_s"].values[0])
    ratio = centre[0.3] / centre[0.0]
    print(f"centre pressure on the cone / flat: {ratio:.4f}")
    assert 1.0 < ratio < H / (H - 0.3 * W)


@pytest.mark.foam
def test_a_heap_fed_back_on_the_cfd_grows_on_the_cfd_of_its_grown_bed(tmp_path):
    """`heap --pressure foam --feedback`: each time the heap has grown by feedback_change the
    CFD runs again on it (runs/<scene>/case-grown) and the heap steps on with that field;
    without feedback it grows on the flat bed's alone (both on the harmonic field)."""
    require_openfoam()
    scene = SCENE.replace("heap", feedback="on", feedback_change=0.05, t_end=0.12)
    folder = RunFolder(tmp_path, scene.name)
    # the flat bed's CFD: the committed sample of this scene's default case (the golden test
    # checks its extraction); the grown bed's are solved here, which is what this test is about
    shutil.copytree(SAMPLE, folder.case)
    stages.extract(scene, folder, tier="foam")
    fed = stages.heap(scene, folder, pressure="foam", progress=False)
    assert fed.attrs["bed_field"] == "extension" and fed.attrs["feedback_updates"] >= 1
    grown = FoamCase(foam.case_dir(folder, 2, grown=True))
    assert np.max(sampling.node_heights(grown.parameters)) >= 0.05 * W  # the first update's
    plain = run_heap(
        HeapProblem.of(
            scene.replace("heap", feedback="off"),
            stages.bed_pressure(scene, "foam", folder),
            field="extension",
        )
    )
    assert np.max(np.abs(fed["h"].values[-1] - plain["h"].values[-1])) > 0.0

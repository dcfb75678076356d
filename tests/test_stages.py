"""The stages after the CFD, on the committed OpenFOAM sample (no OpenFOAM needed)."""

import shutil
from pathlib import Path

import pytest

from pipeline import archive, stages, tiers
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene

SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
SQUARE = load_scene("square-15hz").replace("heap", cells=100)
# The rungs of a plain run: the 3D CFD has no committed sample (tests/test_foam3d.py runs it).
PLAIN = [t for t in tiers.ladder() if not t.on_request]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> RunFolder:
    runs = RunFolder.of(SQUARE, tmp_path_factory.mktemp("runs"))
    shutil.copytree(SAMPLE, runs.case)
    for tier in (t for t in PLAIN if t.archive):
        stages.extract(SQUARE, runs, tier=tier.name)
    for tier in PLAIN:
        stages.heap(SQUARE, runs, pressure=tier.name, progress=False)
    stages.heap(SQUARE, runs, pressure="foam", field="extension", progress=False)
    stages.compare(SQUARE, runs)
    return runs


def test_compare_writes_figures_and_a_summary_of_the_archives(runs):
    root = runs.root
    for name in ("compare.png", "centre-height.png", "heap-foam.png", "heap-theory.png"):
        assert (runs.heaps / name).read_bytes().startswith(b"\x89PNG"), name
    summary = runs.summary.read_text()
    foam = archive.read(root / "pressure.nc")
    potential = archive.read(root / "pressure-potential.nc")
    assert f"| foam | {foam.attrs['projection_ratio']:.4f} |" in summary
    assert f"| potential | {potential.attrs['projection_ratio']:.4f} |" in summary
    assert f"{foam.attrs['cells']} cells" in summary
    for tier in PLAIN:
        heap = archive.read(stages.heap_path(runs, tier.name))
        assert f"| {heap.attrs['t_stop']:.4f} |" in summary
    assert "| extract-foam |" in summary and "| heap-theory |" in summary


def test_potential_and_foam_projections_agree_within_3_percent(runs):
    root = runs.root
    foam = archive.read(root / "pressure.nc").attrs["projection_ratio"]
    potential = archive.read(root / "pressure-potential.nc").attrs["projection_ratio"]
    assert abs(potential / foam - 1) < 0.03
    assert foam > 2.0  # both far from (2.1)'s 1


def test_foam_heap_from_sampled_field_and_from_extension_agree(runs):
    """Stated tolerance: 2.5 % in stop time and 3 % in centre height (tests/test_foamfield)."""
    sampled = archive.read(stages.heap_path(runs, "foam"))
    extension = archive.read(stages.heap_path(runs, "foam", "extension"))
    assert (sampled.attrs["bed_field"], extension.attrs["bed_field"]) == ("sampled", "extension")
    assert extension.attrs["t_stop"] == pytest.approx(sampled.attrs["t_stop"], rel=0.025)
    assert extension["h"].values[-1, 0] == pytest.approx(sampled["h"].values[-1, 0], rel=0.03)


def test_heap_on_a_missing_pressure_archive_says_how_to_make_it(tmp_path):
    empty = RunFolder.of(SQUARE, tmp_path)
    with pytest.raises(OptionError, match=r"--pressure foam needs .*pressure.nc; make it with"):
        stages.heap(SQUARE, empty, pressure="foam", progress=False)
    with pytest.raises(
        OptionError, match=r"heapfoam extract square-15hz --runs \S+ --tier potential"
    ):
        stages.heap(SQUARE, empty, pressure="potential", progress=False)
    with pytest.raises(OptionError, match=r"compare needs a pressure archive .*heapfoam run"):
        stages.compare(SQUARE, empty)


def test_heap_out_writes_nothing_under_the_run_folder(tmp_path, runs):
    out = tmp_path / "elsewhere" / "mine.nc"
    before = runs.stages_file("heap").read_bytes()
    stages.heap(SQUARE, runs, pressure="theory", out=out, progress=False)
    assert out.is_file() and out.with_suffix(".png").is_file()
    assert runs.stages_file("heap").read_bytes() == before
    lone = RunFolder.of(SQUARE, tmp_path / "runs")
    stages.heap(SQUARE, lone, pressure="theory", out=tmp_path / "alone.nc", progress=False)
    assert not lone.runs.exists()


def test_a_heap_grown_from_the_same_inputs_is_kept_and_a_changed_one_regrown(tmp_path):
    folder = RunFolder.of(SQUARE, tmp_path)
    first = stages.heap(SQUARE, folder, pressure="theory", progress=False)
    path = stages.heap_path(folder, "theory")
    stamp = path.stat().st_mtime_ns
    again = stages.heap(SQUARE, folder, pressure="theory", progress=False)
    assert path.stat().st_mtime_ns == stamp
    assert again.attrs["inputs_sha256"] == first.attrs["inputs_sha256"]
    finer = SQUARE.replace("heap", cells=120)
    other = stages.heap(finer, folder, pressure="theory", progress=False)
    assert other.attrs["inputs_sha256"] != first.attrs["inputs_sha256"]
    assert other.sizes["x"] == 120 and path.stat().st_mtime_ns != stamp

"""`heapfoam run` end to end for a bending plate, as a user runs it: a scene TOML with a [mesh]
section, real OpenFOAM on the coarse level (669 cells, 24 steps per period, 3 periods), real
archives, the flexible-plate figure and the heap counts in the summary."""

import numpy as np
import pytest
from matplotlib.image import imread

from pipeline import archive
from pipeline.heap.peaks import heap_count, heap_peaks
from tests.conftest import heapfoam, require_openfoam, scene_file, the_run_folder

HEAPS = ("theory", "potential", "foam", "two-plates", "three-plates")


@pytest.mark.foam
def test_a_bending_plate_runs_end_to_end_and_counts_its_heaps(tmp_path):
    require_openfoam()
    mesh = 'level = "coarse"\nsteps_per_period = 24\nmax_periods = 3'
    scene_file(tmp_path, "flexible-60hz", "flexible-e2e", mesh)
    done = heapfoam("run", "scene.toml", "--np", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    folder = the_run_folder(tmp_path / "runs")
    root, heaps = folder.root, folder.heaps

    foam = archive.read(root / "pressure.nc")
    assert foam.attrs["tier"] == "foam" and foam.attrs["cells"] == 669
    summary = folder.summary.read_text()
    for tier in HEAPS:
        ds = archive.read(heaps / f"heap-{tier}.nc")
        assert ds.attrs["pressure"] == tier
        # the archived counts are those of the archived final profile
        peaks = heap_peaks(ds["x"].values, ds["h"].values[-1])
        assert ds.attrs["heap_peaks_x"] == " ".join(f"{p:.4f}" for p in peaks), tier
        assert ds.attrs["heap_count"] == heap_count(peaks), tier
        row = (
            f"| {ds.attrs['heap_count']} | {ds.attrs['heap_peaks_x']} | {ds.attrs['t_stop']:.4f} |"
        )
        assert row in summary, (tier, row)
    assert archive.read(heaps / "heap-foam.nc").attrs["bed_field"] == "rectified extension"
    # the paper's two-plate form grows two heaps, its three-plate form three
    assert archive.read(heaps / "heap-two-plates.nc").attrs["heap_count"] == 2
    assert archive.read(heaps / "heap-three-plates.nc").attrs["heap_count"] == 3
    assert "| paper, observed at 60 Hz | 2 | | |" in summary

    figure = heaps / "flexible.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pixels = imread(figure)
    assert pixels.shape[0] > pixels.shape[1] > 400  # three panels stacked, 7 x 9 in at 120 dpi
    assert np.ptp(pixels[..., :3]) > 0.5  # drawn on, not a blank page

"""The paper's flexible plate as two or three rigid plates, (4.1)-(4.4): the bed fields of the
two-plates and three-plates tiers, the closed forms at their repose onset, and the table that
`heapfoam compare` writes into summary.md for a flexible scene (no OpenFOAM needed)."""

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline import plots, report, theory, tiers
from pipeline.errors import OptionError
from pipeline.heap.peaks import heap_count, heap_peaks
from pipeline.heap.problem import HeapProblem
from pipeline.heap.run import run_heap
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.stages import bed_pressure

SCENE = load_scene("flexible-60hz")
NOWHERE = RunFolder.of(SCENE, Path("/nonexistent-runs"))  # the paper forms read no archive
DX = SCENE.tank.half_width / SCENE.plate.half_width / SCENE.heap.cells  # heap cell, in W


def form_field(name: str):
    form = tiers.get(name)
    return form.compute(SCENE, form.default(SCENE), NOWHERE).field


@pytest.fixture(scope="module")
def heaps():
    return {
        tier: run_heap(HeapProblem.of(SCENE, bed_pressure(SCENE, tier, NOWHERE)))
        for tier in ("theory", "two-plates", "three-plates")
    }


def test_the_form_fields_follow_the_printed_suction_beneath_the_plate():
    """The series leaves out the profile's mean over the tank (it drives no flow)."""
    W, P0 = SCENE.plate.half_width, theory.pressure_amplitude(SCENE)
    length = SCENE.tank.half_width / W
    x = np.linspace(0.1, 0.9, 181)  # away from the kinks at 0 (mirrored), 1/3 and 1
    under = np.linspace(0.0, 1.0, 20001)  # the profile is zero beyond the plate
    for form, pressure in (
        ("two-plates", theory.two_heap_pressure),
        ("three-plates", theory.three_heap_pressure),
    ):
        mean = np.trapezoid(-pressure(SCENE, under * W, 0.0 * under) / P0, under) / length
        want = -pressure(SCENE, x * W, np.zeros_like(x)) / P0 - mean
        g = form_field(form)(x, np.zeros_like(x))
        keep = np.abs(x - 1.0 / 3.0) > 0.1 if form == "three-plates" else slice(None)
        assert np.max(np.abs(g - want)[keep]) < 0.02, form  # measured 0.0080 and 0.0123


def test_the_heap_model_grows_two_and_three_heaps_where_the_forms_peak(heaps):
    two, three = heaps["two-plates"].attrs, heaps["three-plates"].attrs
    assert (two["heap_count"], three["heap_count"]) == (2, 3)
    (x2,) = map(float, two["heap_peaks_x"].split())
    assert abs(x2 - 0.5) < DX  # measured 0.5083
    centre, outer = map(float, three["heap_peaks_x"].split())
    assert centre == 0.0 and abs(outer - 2.0 / 3.0) < 2 * DX  # measured 0.6917
    assert two["bed_field"] == three["bed_field"] == "extension"
    assert heaps["theory"].attrs["heap_count"] == 1  # the theory tier is (2.1) for every plate


def test_the_closed_forms_reach_the_repose_slope_at_the_printed_onset():
    """(4.2) and (4.4) are (2.12) with x~ stretched 2 and 3 times and (4.4) scaled by 2/3: both
    have twice (2.12)'s steepest slope, (pi/2) sinh t~, so reach tan(17 deg) at
    asinh(tan(17 deg) / pi) = 0.0972 (the paper: 'the onset of local failure is t~ = 0.09')."""
    slope = math.tan(math.radians(SCENE.bed.repose_angle))
    onset = math.asinh(slope / math.pi)
    x = np.linspace(0.0, 1.0, 2001)
    for form, count, where in (("two-plates", 2, [0.5]), ("three-plates", 3, [0.0, 2.0 / 3.0])):
        t, x_on, h = tiers.get(form).onset(slope)
        assert t == pytest.approx(onset, rel=1e-4), form
        assert np.array_equal(x_on, x)
        peaks = heap_peaks(x, h)
        assert heap_count(peaks) == count
        assert peaks == pytest.approx(where, abs=x[1])


def test_the_summary_table_sets_each_count_beside_the_papers(heaps):
    table = report.paper_forms_table(SCENE, heaps)
    for tier, ds in heaps.items():
        a = ds.attrs
        row = f"| {plots.heap_label(tier)} | {a['heap_count']} | {a['heap_peaks_x']} |"
        assert row in table, tier
    assert "| (4.2), closed form at its repose onset | 2 | 0.5000 | 0.0972 |" in table
    assert "| (4.4), closed form at its repose onset | 3 | 0.0000 0.6665 | 0.0972 |" in table
    assert table.splitlines()[-1] == "| paper, observed at 60 Hz | 2 | | |"
    assert "potential flow" not in table  # no archive, no row
    other = SCENE.replace("forcing", frequency=45.0)
    assert report.paper_forms_table(other, {}).endswith(
        "| paper, observed at 45 Hz | not observed | | |"
    )


def test_an_unknown_tier_names_the_allowed_ones():
    with pytest.raises(
        OptionError, match=r"unknown pressure tier 'four-plates'; allowed: .*two-pl"
    ):
        tiers.get("four-plates")

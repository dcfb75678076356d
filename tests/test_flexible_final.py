"""The flexible plates' final heaps (pipeline/studies/flexible_final.py): its quick form, the
90 Hz plate FEM on the 3D potential tier in plan view past the repose slope, reaches a steady
shape whose heaps sit where the surface uplift peaks; the elongation it reports is that of a
heap's half-height contour."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.scene import load_scene
from pipeline.studies import flexible_final


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    return flexible_final.measure(tmp_path_factory.mktemp("flexible"), quick=True, ranks=1)


def test_the_quick_form_settles_with_its_heaps_where_the_uplift_peaks(quick):
    name, model, _, cells = flexible_final.QUICK
    assert list(quick["scene"].values) == [name] and list(quick["plate_model"].values) == [model]
    assert quick["stop"].values[0] == "steady"
    heaps = [float(p) for p in str(quick["peaks"].values[0]).split()]
    uplift = [float(p) for p in str(quick["uplift_peaks"].values[0]).split()]
    assert quick["heaps"].values[0] == sum(1 if p == 0 else 2 for p in heaps)
    # a heap's peak is a cell centre of the plan grid, and the heap's flanks move it: within
    # one cell of the uplift's maximum, a third of the way from it to the shape's node
    dx = load_scene(name).tank.half_width / load_scene(name).plate.half_width / cells
    node = float(quick["shape_nodes"].values[0])
    assert len(heaps) == len(uplift)
    for heap, peak in zip(heaps, uplift, strict=True):
        assert abs(heap - peak) <= dx < abs(peak - node)
    assert quick["tallest_ratio"].values[0] > 1.0  # it grew past the onset, then stopped


def test_the_table_shows_the_cases_the_runs_and_the_counts(quick):
    text = flexible_final.table(quick)
    assert text.count("| flexible-90hz | fem | 2.5 |") == 2
    count = int(quick["heaps"].values[0])
    assert f"- fem, rod 2.5 mm: {count} on 20 cells (observed 3)." in text


def test_the_elongation_is_that_of_the_half_height_contour():
    """A Gaussian heap exp(-(x/a)^2 - (z/b)^2) is at half height at x = a sqrt(ln 2) and
    z = b sqrt(ln 2): the ratio a/b. Linear interpolation between cells dx = 1e-3 apart puts
    the crossing off by about dx^2 |h''| / (8 |h'|), at most 8e-7 of the reach (b's)."""
    x, z = np.arange(0.0, 3.0, 1e-3), np.arange(0.0, 2.0, 1e-3)
    a, b = 0.9, 0.3
    h = np.exp(-((x[:, None] / a) ** 2) - (z[None, :] / b) ** 2)
    assert flexible_final.elongation(h, x, z) == pytest.approx(a / b, rel=2e-6)
    assert math.isnan(flexible_final.elongation(h[::-1], x, z))  # the centre is outside it
    # the top a tenth off the centre: the contour at half of it crosses the axes through the
    # centre at x = 0.1 + a sqrt(ln 2) and z = b sqrt(ln 2 - (0.1/a)^2)
    off = np.exp(-(((x[:, None] - 0.1) / a) ** 2) - (z[None, :] / b) ** 2)
    along, across = (
        0.1 + a * math.sqrt(math.log(2.0)),
        b * math.sqrt(math.log(2.0) - (0.1 / a) ** 2),
    )
    assert flexible_final.elongation(off, x, z) == pytest.approx(along / across, rel=2e-6)

"""What the figures say: every heap and pressure figure prints P0 and tau, the two scales it
is drawn in, from the archives; the comparison's heap panel draws every tier at the one t~ its
title names; the plan view's colour bar is named once, above it."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import archive, plots, theory, tiers
from pipeline.bed import BedPressure
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene

SQUARE = load_scene("square-15hz").replace("heap", cells=40, plan_cells=16)  # as `written`'s


@pytest.fixture(scope="module")
def figures(written, tmp_path_factory):
    """Every heap and pressure figure of square-15hz, from the session's archives."""
    pressures = {
        kind.removeprefix("pressure "): BedPressure.from_dataset(archive.read(path))
        for kind, path in written.items()
        if kind.startswith("pressure ")
    }
    heaps = {
        t.name: archive.read(written[f"heap {t.name}"])
        for t in tiers.ladder()
        if f"heap {t.name}" in written
    }
    slices = {k: ds for k, ds in heaps.items() if "z" not in ds["h"].dims}
    reference_tier = tiers.ladder()[0]
    folder = RunFolder.of(SQUARE, tmp_path_factory.mktemp("runs"))
    reference = reference_tier.compute(SQUARE, reference_tier.default(SQUARE), folder)
    return {
        "heap profiles": plots.heap_profiles(heaps["theory"]),
        "plan view": plots.plan_view(heaps["potential3d"]),
        "comparison": plots.comparison(reference, pressures, heaps, scene=SQUARE),
        "centre height": plots.centre_height(heaps),
        "regimes": plots.regimes(slices),
    }, heaps


@pytest.mark.parametrize(
    "name", ["heap profiles", "plan view", "comparison", "centre height", "regimes"]
)
def test_every_figure_prints_p0_and_tau(figures, name):
    made, heaps = figures
    a = heaps["theory"].attrs
    assert a["p0_pa"] == theory.pressure_amplitude(SQUARE) and a["tau_s"] == theory.tau(SQUARE)
    shown = made[name].get_suptitle()
    assert plots.scales(a["p0_pa"], a["tau_s"]) in shown, shown
    assert f"P0 = {a['p0_pa']:.4g} Pa" in shown and f"tau = {a['tau_s']:.4g} s" in shown


def test_the_comparison_draws_every_heap_at_the_t_its_title_names(figures):
    made, heaps = figures
    panel = made["comparison"].axes[2]
    t_common = plots.common_time(heaps)
    assert panel.get_title() == f"(c) heap profiles at t~ = {t_common:.4g}"
    assert all(t_common in ds["t"].values for ds in heaps.values())  # archived by each
    assert t_common < min(float(ds["t"].values[-1]) for ds in heaps.values())  # not a stop
    lines = [ln for ln in panel.get_lines() if ln.get_label().endswith(" pressure")]
    assert len(lines) == len(heaps)
    for line, ds in zip(lines, heaps.values(), strict=True):
        i = int(np.flatnonzero(ds["t"].values == t_common)[0])
        np.testing.assert_array_equal(line.get_ydata(), plots.along_x(ds)[i])


def test_the_plan_view_colour_bar_is_named_once_above_it(figures):
    made, _ = figures
    bar = made["plan view"].axes[-1]  # the colour bar's axes, added last
    assert bar.get_title() == "h / W" and bar.get_ylabel() == ""
    names = [ax.get_ylabel() for ax in made["plan view"].axes]
    assert names.count("h / W") == 2  # panels (b) and (c), not the bar beside (b)

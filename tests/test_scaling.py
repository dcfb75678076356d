"""The study scaling (pipeline/studies/scaling.py): its fitted exponent and its Amdahl
projection recover what they are built from, and its table reads the packaged CFD timings
as the packaged archives hold them."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from pipeline import archive
from pipeline.scene import load_scene
from pipeline.studies import by_run, scaling


def test_the_exponent_is_that_of_a_power_law():
    cells = np.array([100.0, 200.0, 400.0, 800.0])
    assert scaling.exponent(cells, 3e-4 * cells**1.7) == pytest.approx(1.7, rel=1e-12)
    assert np.isnan(scaling.exponent(cells[:1], cells[:1]))


def test_amdahl_recovers_the_parallel_share_and_projects_from_it():
    """t(n) = t(1) ((1 - p) + p / n): from t(1) and t(2) the share p, and the speed-ups."""
    share = 0.8
    one, two = 10.0, 10.0 * ((1 - share) + share / 2)
    p, speedup = scaling.amdahl(one, two)
    assert p == pytest.approx(share, rel=1e-12)
    assert speedup[4] == pytest.approx(1 / (0.2 + 0.8 / 4), rel=1e-12)
    assert scaling.amdahl(10.0, 12.0)[0] == 0.0  # slower on two: no parallel share


def test_the_packaged_cfd_rows_are_the_measured_step_nearest_the_default(tmp_path):
    rows = scaling.packaged_cfd_rows(tmp_path)  # no full bench there: the packaged archives
    pareto = archive.read(resources.files("pipeline") / "data" / "pareto.nc")
    slice_runs = (
        (pareto["scene"] == "square-15hz")
        & (pareto["tier"] == "foam")
        & (pareto["time_scheme"] == "backward")
    ).values
    default = load_scene("square-15hz").mesh.steps_per_period
    measured = sorted(set(pareto["steps_per_period"].values[slice_runs].tolist()))
    nearest = min(measured, key=lambda n: abs(n - default))
    coarse = [
        r for r in rows if r["stage"].startswith("CFD in a slice") and "coarse" in r["resolution"]
    ]
    (r,) = coarse
    assert r["resolution"] == f"level coarse, {nearest} steps a period"
    pick = slice_runs & (pareto["level"] == "coarse").values
    pick &= (pareto["steps_per_period"] == nearest).values
    assert r["wall_s"] == float(
        pareto["wall_s"].values[pick][0] / pareto["periods"].values[pick][0]
    )
    assert r["cells"] == int(pareto["cells"].values[pick][0])
    levels = [r["resolution"] for r in rows if r["stage"].startswith("CFD in 3D")]
    assert levels == ["level coarse", "level medium", "level fine"]


def test_the_table_names_each_stage_its_exponent_and_the_ranks():
    rows = [
        scaling.row("heap in a slice, to the onset", f"{n} cells", n, 1e-3 * n) for n in (100, 200)
    ]
    rows += [
        scaling.row(scaling.BY_RANKS, "coarse", 7509, t, ranks=r, repeats=1)
        for r, t in ((1, 6.0), (2, 4.0))
    ]
    text = scaling.table(by_run(rows, scaling.COLUMNS, ("stage", "resolution")))
    assert "- heap in a slice, to the onset: b = 1.00" in text
    assert "- coarse (7509 cells): 6 s a period on one rank, 4 s on two (speed-up 1.50)" in text
    assert "a parallel share of 0.67" in text


def test_the_table_says_what_heap_accuracy_takes_from_its_rows():
    """The block lists, for each heap stage with answers on two grids or more, the grid
    `fidelity.heap_grid` takes at each of a few accuracies, or the bound it refuses with."""
    answers = {"t_onset_s": 100.0, "h_onset": 0.2, "cells_x": 100}
    rows = [
        scaling.row("heap in a slice, to the onset", "100 cells", 100, 0.1, **answers),
        scaling.row(
            "heap in a slice, to the onset",
            "200 cells",
            200,
            0.2,
            **answers | {"cells_x": 200, "t_onset_s": 101.0},
        ),
    ]
    text = scaling.table(by_run(rows, scaling.COLUMNS, ("stage", "resolution")))
    taken = text.partition("The heap grid `heap --accuracy A` takes")[2]
    line = next(x for x in taken.splitlines() if x.startswith("| heap in a slice, to the onset |"))
    cells = [c.strip() for c in line.strip("|").split("|")][1:]
    accuracies = scaling.ACCURACIES
    for a, cell in zip(accuracies, cells, strict=True):  # 100 cells is off by 1/101
        assert cell.startswith("100 (0.99%") if a >= 1 / 101 else cell.startswith("refused"), (
            a,
            cell,
        )

"""The study since (pipeline/studies/since.py): e1271e8's tree checked out of the clone's
history runs as a user runs it, and gives the answers today's gives on the cases the study
times, at grids small enough for a test: the speed-ups it reports are at unchanged answers."""

from __future__ import annotations

import os
import subprocess

import pytest

from pipeline.studies import since


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    tree = since.checkout(tmp_path_factory.mktemp("since"))
    if tree is None:  # a clone without BASE in its history: a wheel's install, or shallow
        shallow = subprocess.run(
            ["git", "rev-parse", "--is-shallow-repository"],
            cwd=since.TODAY,
            capture_output=True,
            text=True,
        )
        assert shallow.stdout.strip() == "true" or os.environ.get("CI") != "true", (
            "CI runs from a full clone: its history holds BASE"
        )
        pytest.skip(f"{since.BASE} is not in this tree's git history")
    return tree


def answers(tree, args, name, work):
    runs = work / "runs"
    runs.mkdir(parents=True)
    since.run(tree, since.extract(args), runs)
    since.run(tree, (*args, "--out", str(work / "heap.nc")), runs)
    return float(since.archive.read(work / "heap.nc").attrs[name])


def test_the_plan_view_onset_is_e1271e8s(base, tmp_path):
    """To the onset on 20 x 20 plan cells: the same steps of the same schemes on the same bed
    field, read today from its tables, whose truncation is below the direct sum's rounding
    (pipeline/bed.py, `GridTable`): the same onset to round-off (measured: 8e-16)."""
    args = (*since.cases()[0].args[:4], "--set", "heap.plan_cells=20")
    then = answers(base, args, "t_stop", tmp_path / "base")
    now = answers(since.TODAY, args, "t_stop", tmp_path / "today")
    assert now == pytest.approx(then, rel=1e-12)


def test_past_the_onset_on_the_first_regimes_balance_is_e1271e8s(base, tmp_path):
    """The slice past the onset as e1271e8 ran it (`past_onset = "as-before"` today) on 50
    cells: it reaches the plate at the same t~, to the avalanche solve's residual, 1e-11 W a
    step (`avalanche.RESIDUAL`) over its hundreds of steps (measured: 4.4e-12 of t~)."""
    case = since.cases()[1]
    args = (*case.args, "--cells", "50")
    then = answers(base, args, "t_stop", tmp_path / "base")
    now = answers(since.TODAY, (*args, *case.as_base), "t_stop", tmp_path / "today")
    assert now == pytest.approx(then, rel=1e-9)

"""The registry of heap models: a new variant is one definition, registered with
`@MODELS.add(name)`, and its test. Here a toy variant, registered by the test and taken out
after it, goes through the scene loader, the CLI, the heap's feedback and the summary.

The toy is `paper-linear` on the field K g. Every term of `paper-linear` is linear in the field
(a0 = (2/pi) grad int^0 g dy, b0 = (2/pi) g_y at y = 0), so on any field the toy's heap is
`paper-linear`'s at K t~: on (2.1) it is (2.12) at K t~, and it reaches the repose slope at
t~ = repose_onset / K with the centre at (2.12)'s height at the onset.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline import archive, cli, stages, theory
from pipeline.errors import SceneError
from pipeline.heap.model import MODELS, PaperLinear
from pipeline.scene import load_scene, with_overrides
from tests.conftest import the_run_folder

K = 2.0
ONSET = theory.repose_onset(17.0)  # t~ at which (2.12) reaches the repose slope (17 degrees)
SQUARE = load_scene("square-15hz")


@pytest.fixture
def toy():
    """The toy variant `toy`, as a plug-in author writes it: one decorated function."""

    @MODELS.add("toy")
    def hastened(field):
        """`paper-linear` on the field K g: its heap is `paper-linear`'s at K t~."""
        return PaperLinear(lambda *at, **d: K * field(*at, **d))

    try:
        yield "toy"
    finally:
        MODELS.unregister("toy")
    assert "toy" not in MODELS
    with pytest.raises(SceneError, match=r"model = 'toy'; allowed: paper-linear, paper, exner$"):
        with_overrides(SQUARE, {"heap.model": "toy"})


def test_the_scene_loader_validates_the_model_against_the_registry(toy):
    assert MODELS.choices() == ("paper-linear", "paper", "exner", "toy")
    assert with_overrides(SQUARE, {"heap.model": toy}).heap.model == "toy"
    allowed = r"allowed: paper-linear, paper, exner, toy$"
    with pytest.raises(SceneError, match=r"model = 'nope'; " + allowed):
        with_overrides(SQUARE, {"heap.model": "nope"})


def test_the_cli_refuses_an_unknown_model_listing_the_toy(toy, tmp_path, capsys):
    runs = ["--runs", str(tmp_path / "runs")]
    assert cli.main(["show", "square-15hz", "--set", "heap.model=nope", *runs]) == 2
    err = capsys.readouterr().err
    assert "model = 'nope'; allowed: paper-linear, paper, exner, toy" in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("how", ["--model", "--set"])
def test_the_toy_heap_on_2_1_stops_at_the_onset_over_k(toy, how, tmp_path, capsys):
    """weno5, 200 cells: the stop within 1e-4 of repose_onset / K (the bound that
    `paper-linear` meets at the onset itself, test_heap.py), the centre within 1e-4 of
    (2.12) at the onset."""
    chosen = ["--model", toy] if how == "--model" else ["--set", f"heap.model={toy}"]
    out = tmp_path / "h.nc"
    argv = ["heap", "square-15hz", *chosen, "--pressure", "theory", "--out", str(out)]
    assert cli.main([*argv, "--runs", str(tmp_path / "runs")]) == 0
    assert capsys.readouterr().out.startswith("toy on theory pressure (analytic), weno5")
    ds = archive.read(out)
    assert (ds.attrs["model"], ds.attrs["stop"]) == ("toy", "repose")
    assert ds.attrs["t_stop"] == pytest.approx(ONSET / K, rel=1e-4)
    centre = float(ds["h"].values[-1][0])  # the first cell centre, dx/2 from x~ = 0
    assert centre == pytest.approx(float(theory.heap_linear(0.0, ONSET)), rel=1e-4)


def test_the_toy_runs_with_feedback_and_has_its_row_in_the_summary(toy, tmp_path, capsys):
    """`run --tier potential --feedback`: the potential tier's toy heap grows on its
    recomputed pressure, each recomputation after max|dh~| moved by feedback_change (0.02 W);
    (2.1)'s without. The summary has a row of the toy for each."""
    runs = tmp_path / "runs"
    argv = ["run", "square-15hz", "--tier", "potential", "--set", f"heap.model={toy}"]
    assert cli.main([*argv, "--feedback", "--runs", str(runs)]) == 0
    printed = capsys.readouterr().out
    folder = the_run_folder(runs)
    summary = folder.summary.read_text()
    assert printed.strip() == summary.strip()
    fed = archive.read(stages.heap_path(folder, "potential", "extension"))
    plain = archive.read(stages.heap_path(folder, "theory"))
    assert fed.attrs["model"] == plain.attrs["model"] == "toy"
    change = SQUARE.heap.feedback_change
    top = float(np.max(np.abs(fed["h"].values[-1])))
    assert 1 <= fed.attrs["feedback_updates"] <= top / change
    times = [float(t) for t in fed.attrs["feedback_times"].split()]
    assert times == sorted(times) and times[-1] < fed.attrs["t_stop"]
    assert "feedback_updates" not in plain.attrs
    assert plain.attrs["t_stop"] == pytest.approx(ONSET / K, rel=1e-4)
    rows = {line.split(" | ")[0]: line for line in summary.splitlines() if " | toy | " in line}
    assert set(rows) == {"| theory (analytic)", "| potential (extension)"}
    theory_row = rows["| theory (analytic)"].split(" | ")
    assert theory_row[1:5] == ["toy", "weno5", "repose", f"{ONSET / K:.4f}"]
    potential_row = rows["| potential (extension)"].split(" | ")
    assert potential_row[4] == f"{fed.attrs['t_stop']:.4f}"
    assert math.isfinite(float(potential_row[7]))

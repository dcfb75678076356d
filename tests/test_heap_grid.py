"""`--accuracy` for the heap's grid: the cheapest grid whose heap answers are within the
accuracy of the finest grid the study scaling measured (the packaged archive), through
`fidelity.heap_grid` and the real CLI."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import archive, fidelity
from pipeline.errors import OptionError
from tests.conftest import heapfoam

SCALING = archive.read(fidelity.DATA / fidelity.SCALING)  # the packaged archive
STAGES = [(dims, past) for dims in (2, 3) for past in (False, True)]


def changes(dims: int, past: bool) -> dict[int, tuple[float, float]]:
    """Each measured grid's (worst relative change of an answer from the finest grid's, wall
    time), by its cells along x, read from the archive afresh."""
    pick = SCALING["stage"].values == fidelity.heap_stage(dims, past)
    cells = SCALING["cells_x"].values[pick]
    finest = int(np.argmax(cells))
    out = {}
    for i in range(len(cells)):
        worst = 0.0
        for name in fidelity.HEAP_ANSWERS:
            a, ref = SCALING[name].values[pick][i], SCALING[name].values[pick][finest]
            if not np.isnan(ref):
                worst = max(worst, abs(a - ref) / abs(ref))
        out[int(cells[i])] = (worst, float(SCALING["wall_s"].values[pick][i]))
    return out


@pytest.mark.parametrize(("dims", "past"), STAGES)
def test_the_grid_is_the_cheapest_within_the_accuracy_and_never_the_finest(dims, past):
    measured = changes(dims, past)
    finest = max(measured)
    coarser = {n: v for n, v in measured.items() if n != finest}
    assert coarser, "the study measures the heap on at least two grids"
    for error, _ in coarser.values():  # just above each measured change: that grid qualifies
        accuracy = error * 1.01 if error > 0 else 1e-12
        grid = fidelity.heap_grid(accuracy, dims, past, SCALING)
        assert grid.cells != finest and grid.finest == finest
        assert grid.error == pytest.approx(measured[grid.cells][0], rel=1e-12)
        assert grid.error <= accuracy
        cheaper = [n for n, (e, wall) in coarser.items() if wall < grid.wall_s]
        assert all(coarser[n][0] > accuracy for n in cheaper), (grid, cheaper)


@pytest.mark.parametrize(("dims", "past"), STAGES)
def test_an_accuracy_below_every_coarser_grid_is_refused_with_the_bound(dims, past):
    best = min(e for n, (e, _) in changes(dims, past).items() if n != max(changes(dims, past)))
    with pytest.raises(OptionError, match=rf"allowed: >= {best:.3g}$"):
        fidelity.heap_grid(best * 0.99, dims, past, SCALING)


def test_heap_accuracy_grows_the_heap_on_the_chosen_grid(tmp_path):
    """Through the CLI: the slice's heap, at an accuracy that the coarsest measured grid
    meets, runs on that grid and says so (on (2.1)'s pressure: the grid's measured change
    is the heap scheme's, whichever 2D bed pressure drives it)."""
    measured = changes(2, False)
    coarsest = min(measured)
    accuracy = max(measured[coarsest][0] * 1.01, 1e-12)
    done = heapfoam(
        "heap",
        "square-15hz",
        "--pressure",
        "theory",
        "--accuracy",
        f"{accuracy:.6g}",
        "--out",
        "heap.nc",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert f"on {coarsest} cells along x" in done.stdout.splitlines()[0]
    assert archive.read(tmp_path / "heap.nc").sizes["x"] == coarsest


def test_heap_accuracy_below_the_measured_grids_is_one_line(tmp_path):
    done = heapfoam(
        "heap", "square-15hz", "--pressure", "theory", "--accuracy", "1e-9", cwd=tmp_path
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("heapfoam: error: --accuracy = 1e-09") and "allowed: >= " in line
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").rglob("heap*.nc"))


def test_cells_and_accuracy_together_are_refused(tmp_path):
    done = heapfoam("heap", "square-15hz", "--cells", "100", "--accuracy", "0.01", cwd=tmp_path)
    assert done.returncode == 2 and "--cells and --accuracy both given" in done.stderr

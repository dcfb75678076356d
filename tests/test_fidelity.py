"""The fidelity ladder: `heapfoam bench --quick` measures every tier on square-15hz with real
OpenFOAM runs; the Pareto front and the choice for a requested accuracy follow from those
numbers, and `run --accuracy` climbs the ladder only as far as the choice."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import archive, fidelity
from pipeline.errors import OptionError
from pipeline.scene import load_scene
from pipeline.studies.pareto import rigid_scenes
from tests.conftest import heapfoam, in_process, require_openfoam, the_run_folder

SQUARE = load_scene("square-15hz")
# The coarse CFD's projection is read off its surface to this much: its two second-order
# readings, the face value between the cells beside the surface (the probes) and `sets`'
# cellPoint interpolation, differ by 0.30 % on the coarse level, 0.057 % on the medium and
# 0.009 % on the fine (README, "Where the time step goes").
SURFACE_READING = 0.003


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The quick bench, run as a user runs it."""
    require_openfoam()
    cwd = tmp_path_factory.mktemp("bench")
    done = heapfoam("bench", "--quick", "--np", "1", cwd=cwd)  # stamped with the command typed
    assert done.returncode == 0, done.stderr
    return cwd / "runs" / "bench"


def rows(ds):
    return {fidelity.setting_of(ds, i).label: i for i in range(ds.sizes["run"])}


def settings(*, quick: bool = False) -> set[str]:
    """The labels of every setting of every 2D rung: what the Pareto study measures."""
    return {s.label for tier in fidelity.slice_ladder() for s in tier.settings(quick=quick)}


@pytest.mark.foam
def test_quick_bench_writes_its_archives_and_tables(quick):
    names = ("heap", "gap-to-width", "pareto")
    for name in [f"{n}.{ext}" for n in names for ext in ("nc", "png")]:
        assert (quick / name).stat().st_size > 1000, name
    text = (quick / "bench.md").read_text()
    assert "### square-15hz" in text and "| potential 64 |" in text and "| reference |" in text
    assert text.count("Not measured by the quick bench.") == 4  # cfd3d, cfd-speed, plate-fem, since
    ds = archive.read(quick / fidelity.FILE)
    assert set(rows(ds)) == settings(quick=True)
    assert ds.attrs["reference"] == "foam coarse backward 60"
    assert ds["error"].values[rows(ds)["foam coarse backward 60"]] == 0.0


@pytest.mark.foam
def test_the_gap_study_follows_s_over_sinh_s_and_the_tank_stays_above(quick):
    ds = archive.read(quick / "gap-to-width.nc")
    assert np.allclose(ds["periodic"], ds["periodic_exact"], rtol=2e-4)
    assert np.all(ds["tank"].values > 1.0) and np.all(ds["periodic"].values < 1.0)


@pytest.mark.foam
def test_the_tiers_measured_side_by_side(quick):
    """(2.1) projects on its own mode exactly; the potential tier is within 3 % of the CFD's
    projection (the issue's bar; the CFD's reading of its surface counted). What each costs is
    the bench's table (docs/results/speed.md), not a test's."""
    ds = archive.read(quick / fidelity.FILE)
    r = rows(ds)
    assert abs(ds["projection"].values[r["theory"]] - 1.0) < 1e-12
    pot, cfd = r["potential 64"], r["foam coarse backward 60"]
    assert abs(ds["projection"].values[pot] / ds["projection"].values[cfd] - 1.0) < (
        0.03 + SURFACE_READING
    )


def credited(ds, scene: str) -> dict[str, tuple[float, float]]:
    """label -> (wall, error) of a scene's settings but the reference, a potential grid's error
    raised to the finest potential grid's (the rule `choose` states)."""
    here = [i for i in range(ds.sizes["run"]) if ds["scene"].values[i] == scene]
    r = {fidelity.setting_of(ds, i).label: i for i in here}
    finest = max(
        (int(ds["cells_per_half_width"][i]), i) for i in here if ds["tier"].values[i] == "potential"
    )[1]
    out = {}
    for label, i in r.items():
        if label == ds.attrs["reference"]:
            continue
        error = float(ds["error"].values[i])
        if ds["tier"].values[i] == "potential":
            error = max(error, float(ds["error"].values[finest]))
        out[label] = (float(ds["wall_s"].values[i]), error)
    return out


@pytest.mark.foam
def test_the_choice_is_the_cheapest_setting_within_the_accuracy(quick):
    ds = archive.read(quick / fidelity.FILE)
    table = credited(ds, "square-15hz")
    for accuracy in (0.3, 0.02, 0.015, 0.01):
        meets = [wall for wall, error in table.values() if error <= accuracy]
        if not meets:
            with pytest.raises(OptionError, match=rf"--accuracy = {accuracy:g}: no measured"):
                fidelity.choose(SQUARE, accuracy, ds)
            continue
        choice = fidelity.choose(SQUARE, accuracy, ds)
        assert choice.error <= accuracy and choice.basis == "square-15hz"
        assert choice.wall_s == min(meets)


def reference_change(ds, scene: str) -> float:
    i = next(
        i
        for i in range(ds.sizes["run"])
        if ds["scene"].values[i] == scene
        and fidelity.setting_of(ds, i).label == ds.attrs["reference"]
    )
    return float(ds["change"].values[i])


def test_an_accuracy_finer_than_the_reference_resolves_is_refused():
    ds, _ = fidelity.load()
    floor = reference_change(ds, "square-15hz")
    with pytest.raises(OptionError, match=r"finer than the reference's own change"):
        fidelity.choose(SQUARE, 0.9 * floor, ds)
    assert fidelity.choose(SQUARE, 0.3, ds).error <= 0.3


def test_the_front_holds_exactly_the_undominated_points():
    wall = np.array([1.0, 2.0, 3.0, 4.0, 0.5, 2.5])
    error = np.array([0.5, 0.1, 0.2, 0.01, 0.9, 0.1])
    assert fidelity.front(wall, error).tolist() == [4, 0, 1, 3]


def test_packaged_pareto_data_is_the_full_bench():
    ds = archive.read(fidelity.PACKAGED)
    assert not ds.attrs["quick"]
    assert ds.attrs["reference"] == fidelity.slice_ladder()[-1].reference().label
    assert set(ds["scene"].values) == set(rigid_scenes())
    assert set(rows(ds)) == settings() and ds.sizes["run"] == len(settings()) * len(rigid_scenes())


@pytest.mark.parametrize("accuracy", [0.0, 1.5, -0.02])
def test_an_accuracy_outside_0_1_is_refused(accuracy):
    ds, _ = fidelity.load()
    with pytest.raises(OptionError, match=rf"--accuracy = {accuracy:g}; allowed: a fraction"):
        fidelity.choose(SQUARE, accuracy, ds)


def test_a_scene_not_benchmarked_gets_the_worst_case():
    ds, _ = fidelity.load()
    choice = fidelity.choose(load_scene("flexible-60hz"), 0.05, ds)
    assert choice.basis.startswith("worst case over")
    label = choice.setting.label
    worst = max(credited(ds, name)[label][1] for name in rigid_scenes())
    assert choice.error == worst <= 0.05


def test_show_names_the_setting_for_an_accuracy_with_the_slice_counted(tmp_path):
    done = in_process("show", "square-15hz", "--accuracy", "0.05", "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    chosen = json.loads(done.stdout)["fidelity"]
    ds, _ = fidelity.load()
    slices = fidelity.slice_errors(SQUARE) + fidelity.cfd_3d_slices(SQUARE, tmp_path / "none")
    want = fidelity.choose(SQUARE, 0.05, ds, slices=slices)
    assert chosen["setting"] == want.setting.label
    assert chosen["slice_error"] == pytest.approx(max(s.error for s in slices), rel=1e-9)
    assert chosen["measured_error"] <= 0.05 and chosen["source"].endswith(fidelity.FILE)
    # the square plate's 2D slice is off by half (README): the choice is a 3D tier
    assert chosen["slice_error"] > 0.05 and chosen["setting"].startswith("potential3d")
    assert "the 2D slice's own error" in chosen["basis"]


def test_run_with_an_accuracy_a_potential_tier_meets_runs_no_openfoam(tmp_path):
    """The 3D potential tier is credited with the error of its 2D twin against the CFD (the
    physics both leave out): an accuracy just above it runs no OpenFOAM."""
    ds, _ = fidelity.load()
    table = credited(ds, "square-15hz")
    best = min(error for label, (_, error) in table.items() if label.startswith("potential"))
    accuracy = max(best, reference_change(ds, "square-15hz")) * 1.01
    done = in_process("run", "square-15hz", "--accuracy", f"{accuracy:.6f}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "potential3d" in done.stdout.splitlines()[0]
    folder = the_run_folder(tmp_path / "runs")
    root = folder.root
    assert not (root / "case").exists() and not (root / "pressure.nc").exists()
    assert folder.heap("potential3d").is_file() and folder.summary.is_file()
    assert not folder.heap("foam").exists()
    summary = folder.summary.read_text()
    assert "Run with the setting `--accuracy` chose: potential3d" in summary


def test_the_slice_error_counts_and_the_choice_climbs_to_3d_where_it_must():
    """A 2D setting is credited with its error plus the slice's; with a slice error larger
    than the accuracy asked no 2D setting qualifies and the 3D tier, credited with its twin's
    error (the physics both leave out), is chosen. A negligible slice changes nothing."""
    from pipeline.tiers import Setting

    pareto, _ = fidelity.load()
    scene = load_scene("rigid-long-40hz")
    before = fidelity.choose(scene, 0.02, pareto)
    assert before.setting.tier == "potential" and before.slice_error == 0.0
    setting_3d = Setting("potential", 8)  # stands in for a 3D tier's: only its label shows
    tiny = fidelity.SliceError("potential", setting_3d, 1e-6, 1.0, (1.0, 1.0))
    same = fidelity.choose(scene, 0.02, pareto, slices=[tiny])
    assert same.setting == before.setting
    assert same.error == pytest.approx(before.error + 1e-6, abs=1e-15)
    large = fidelity.SliceError("potential", setting_3d, 0.05, 1.5, (1.0, 0.95))
    climbed = fidelity.choose(scene, 0.02, pareto, slices=[large])
    assert climbed.setting == setting_3d and climbed.wall_s == 1.5
    finest = [
        float(pareto["error"].values[i])
        for i in range(pareto.sizes["run"])
        if pareto["scene"].values[i] == scene.name
        and fidelity.setting_of(pareto, i) == Setting("potential", 128)
    ]
    assert climbed.error == finest[0]  # the twin's error: the 2D tier's finest grid
    assert "slice's own error 0.05 counted" in climbed.basis


@pytest.mark.foam
def test_the_bench_archives_pass_the_cf_checker(quick):
    from tests.test_compliance import cf_errors

    written = sorted(quick.glob("*.nc"))
    cheap = {
        "heap",
        "final-shape",
        "flexible-final",
        "scaling",
        "gap-to-width",
        "convergence3d",
        "slice-error",
        "cli-start",
    }
    assert {p.stem for p in written} == cheap | {"pareto"}  # the 3D CFD's: not in the quick
    for path in written:
        assert cf_errors(path) == [], path.name


def test_the_choice_climbs_to_the_3d_cfd_where_nothing_cheaper_is_within(tmp_path):
    """On square-15hz the slice is off by half, so only 3D tiers qualify: potential3d is
    credited with its twin's error against the CFD (the physics it leaves out), the 3D CFD
    (the packaged 3D study) with its grid error alone; an accuracy between the two climbs to
    the 3D CFD, at its measured wall time."""
    pareto, _ = fidelity.load()
    slices = fidelity.slice_errors(SQUARE) + fidelity.cfd_3d_slices(SQUARE, tmp_path)
    (cfd,) = [s for s in slices if s.setting_3d.tier == "foam3d"]
    assert cfd.grid_error > 0.0 and cfd.error > 0.5  # the slice's error, with the CFD too
    cheap = fidelity.choose(SQUARE, 0.05, pareto, slices=slices)
    assert cheap.setting.tier == "potential3d"
    accuracy = max(cfd.grid_error, reference_change(pareto, "square-15hz")) * 1.01
    assert accuracy < cheap.error  # the measured errors leave room between the two
    chosen = fidelity.choose(SQUARE, accuracy, pareto, slices=slices)
    assert chosen.setting == cfd.setting_3d
    assert (chosen.error, chosen.wall_s) == (cfd.grid_error, cfd.wall_s)
    assert fidelity.cfd_3d_slices(load_scene("flexible-60hz"), tmp_path) == []  # not measured

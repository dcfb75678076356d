"""The registry of pressure tiers: every consumer finds a tier through it, so a new tier is
its module and its test. Here toy tiers, registered by the tests and taken out after them,
go through the stages, the CLI, the heap's feedback and the summary."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from pipeline import archive, cli, plots, stages, theory, tiers
from pipeline.bed import BedPressure, projection_ratio
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene, load_scene
from pipeline.tiers import Described, FeedsBack, Grown, Rung, RunsCase, Setting

SQUARE = load_scene("square-15hz").replace("heap", cells=100)


class Uniform(Rung):
    """A toy tier: a suction uniform under the plate, tapering linearly to zero at 2W."""

    name = "uniform-test"
    rung = 1
    archive: ClassVar[str] = "pressure-uniform-test.nc"

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        W, L = scene.plate.half_width, scene.tank.half_width
        P0 = theory.pressure_amplitude(scene)
        x = np.linspace(0.0, L, 301)
        p = P0 * np.clip(2.0 - x / W, 0.0, 1.0)
        ratio = projection_ratio(x, p, W, P0)
        return BedPressure(
            self.name, x, p, P0, W, L, scene.tank.bed_depth, attrs={"projection_ratio": ratio}
        )


class Able(Uniform, RunsCase, FeedsBack, Described):
    """The toy with every ability a tier can declare: a 'case' (a file in the run folder),
    the flow on a grown bed (the same suction: the field holds, each call counted), and its
    step in the summary. Between (2.1) and the potential flow on the ladder, so that a `run`
    that climbs to it grows only (2.1)'s heap beside its own."""

    name = "able-test"
    rung = 0.5
    archive: ClassVar[str] = "pressure-able-test.nc"

    def __init__(self) -> None:
        self.calls: list[str] = []

    def generate(
        self, scene: Scene, folder: RunFolder, *, ranks: int | None = None, replace: bool = False
    ) -> Path:
        self.calls.append("generate")
        where = folder.root / "case-able-test"
        where.mkdir(parents=True, exist_ok=True)
        (where / "case.txt").write_text(scene.name)
        return where

    def solve(
        self, scene: Scene, folder: RunFolder, *, ranks: int | None = None, progress: bool = True
    ) -> dict[str, Any]:
        self.calls.append("solve")
        entry = {"periods": 1, "converged": True, "change": 0.0, "cells": 1}
        folder.record("solve-able-test", entry)
        return entry

    def on_grown_bed(
        self, scene: Scene, bed: BedPressure, like: Any, grid: tuple[Any, ...], folder: RunFolder
    ) -> Grown:
        def grown(h: Any) -> Any:
            self.calls.append("grown")
            return like

        return grown

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        return [("a toy's uniform suction", bed.attrs["projection_ratio"])]

    def notes(self, bed: BedPressure) -> list[str]:
        return ["The toy tier ran."]


@pytest.fixture
def uniform():
    tier = tiers.register(Uniform())
    try:
        yield tier
    finally:
        tiers.TIERS.unregister(tier.name)


@pytest.fixture
def able():
    tier = tiers.register(Able())
    try:
        yield tier
    finally:
        tiers.TIERS.unregister(tier.name)
    assert tier.name not in tiers.TIERS


def test_the_registered_tiers_and_their_places():
    ladder = ["theory", "potential", "potential3d", "foam", "foam3d"]
    assert [t.name for t in tiers.ladder()] == ladder
    assert [t.name for t in tiers.paper_forms()] == ["two-plates", "three-plates"]
    assert [t.name for t in tiers.archived()] == ["potential", "potential3d", "foam", "foam3d"]
    assert [t.name for t in tiers.TIERS.values() if t.dims == 3] == ["potential3d", "foam3d"]
    # a plain run climbs to the 2D CFD: the 3D one runs when asked for (minutes)
    assert tiers.top().name == "foam" and tiers.get("foam3d").on_request
    assert (tiers.cfd(2).name, tiers.cfd(3).name) == ("foam", "foam3d")
    assert cli.parser().parse_args(["extract", "square-15hz"]).tier is None  # the handler's:
    assert cli.top_tier() == "foam"
    for tier in tiers.TIERS.values():
        assert tier.dims in (2, 3)
    for tier in tiers.ladder():
        assert tier.settings(), tier.name
        for setting in tier.settings(quick=True):
            assert setting.label.startswith(tier.name)


def test_the_abilities_and_the_twins_are_asked_of_the_registry():
    names = {a: [t.name for t in tiers.having(a)] for a in (RunsCase, FeedsBack, tiers.Wets)}
    assert names[RunsCase] == ["foam", "foam3d"]
    assert names[FeedsBack] == ["potential", "potential3d", "foam", "foam3d"]
    assert names[tiers.Wets] == ["potential3d"]
    assert tiers.water() is tiers.get("potential3d").added_mass
    assert tiers.able("theory", FeedsBack) is None
    twins = {t.name: getattr(tiers.twin(t), "name", None) for t in tiers.ladder()}
    assert twins == {
        "theory": None,
        "potential": "potential3d",
        "potential3d": "potential",
        "foam": "foam3d",
        "foam3d": "foam",
    }
    with pytest.raises(OptionError, match=r"'theory': not one that runs.*allowed: foam, foam3d"):
        tiers.requiring("theory", RunsCase, "runs an OpenFOAM case")
    with pytest.raises(OptionError, match=r"unknown pressure tier 'nope'; allowed: theory"):
        tiers.get("nope")


def test_the_looks_are_the_figures_with_a_default_for_a_new_tier(uniform):
    assert plots.look("foam") == plots.Look("tab:red", "-", "o", plots.heap_label("foam"))
    assert plots.look(uniform.name) == plots.Look()
    assert plots.heap_label(uniform.name) == f"{uniform.name}: heap model"


def test_a_new_tier_runs_through_the_stages_and_the_cli(tmp_path, uniform):
    folder = RunFolder.of(SQUARE, tmp_path)
    path = stages.extract(SQUARE, folder, tier=uniform.name)
    assert path == folder.root / "pressure-uniform-test.nc"
    assert archive.read(path).attrs["tier"] == uniform.name
    ds = stages.heap(SQUARE, folder, pressure=uniform.name, progress=False)
    assert ds.attrs["pressure"] == uniform.name and ds.attrs["bed_field"] == "extension"
    assert ds.attrs["stop"] == "repose"
    # the CLI's choices come from the registry
    parser = cli.parser()
    args = parser.parse_args(["heap", "square-15hz", "--pressure", uniform.name])
    assert args.pressure == uniform.name
    args = parser.parse_args(["extract", "square-15hz", "--tier", uniform.name])
    assert args.tier == uniform.name
    # a tier without the grown-bed ability is grown without feedback, and refused with it
    assert (
        stages.heap_scene(SQUARE.replace("heap", feedback="on"), uniform.name).heap.feedback
        == "off"
    )


def test_a_tier_of_every_ability_runs_through_the_cli_feedback_and_the_summary(
    tmp_path, able, capsys
):
    """The toy's `generate` and `solve` are the CLI's; `run --feedback` prepares its case,
    extracts it, grows its heap on the grown bed it computes, and summarises it."""
    common = ["--set", "heap.cells=100", "--runs", str(tmp_path)]
    assert cli.main(["generate", "square-15hz", "--tier", able.name, *common]) == 0
    assert cli.main(["solve", "square-15hz", "--tier", able.name, *common]) == 0
    assert able.calls == ["generate", "solve"]
    assert "1 periods, periodic" in capsys.readouterr().out
    run = ["run", "square-15hz", "--tier", able.name, "--feedback", *common]
    assert cli.main(run) == 0
    assert able.calls[2:4] == ["generate", "solve"] and "grown" in able.calls
    scene = cli.scene_of(cli.parser().parse_args(run)).replace("heap", feedback="on")
    folder = RunFolder.of(scene, tmp_path)
    assert (folder.root / "case-able-test" / "case.txt").is_file()
    heap = archive.read(stages.heap_path(folder, able.name, "extension"))
    assert heap.attrs["feedback_updates"] == able.calls.count("grown") >= 1
    summary = folder.summary.read_text()
    assert "| a toy's uniform suction |" in summary and "The toy tier ran." in summary
    assert f"| {able.name} (extension) |" in summary
    # the rungs below it ran too, the ones above it did not
    assert (folder.root / "pressure-potential.nc").is_file()
    assert not (folder.root / "pressure.nc").exists()


def test_a_tier_without_a_case_is_refused_by_generate(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit:
        cli.main(["generate", "square-15hz", "--tier", "theory", "--runs", str(tmp_path)])
    assert exit.value.code == 2 and "invalid choice: 'theory'" in capsys.readouterr().err


def test_a_tier_that_keeps_no_archive_cannot_be_extracted(tmp_path):
    with pytest.raises(
        OptionError, match=r"'theory' keeps no archive.*potential, potential3d, foam"
    ):
        stages.extract(SQUARE, RunFolder.of(SQUARE, tmp_path), tier="theory")

"""The registry of pressure tiers: every consumer finds a tier through it, so a new tier is
one class and one `register` call; here a toy tier goes through the stages and the CLI."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest

from pipeline import archive, cli, stages, theory, tiers
from pipeline.bed import BedPressure
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene, load_scene
from pipeline.tiers import Setting, Tier

SQUARE = load_scene("square-15hz").replace("heap", cells=100)


class Uniform(Tier):
    """A toy tier: a suction uniform under the plate, tapering linearly to zero at 2W."""

    name = "uniform-test"
    rung = 1
    archive: ClassVar[str] = "pressure-uniform-test.nc"

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        W, L = scene.plate.half_width, scene.tank.half_width
        P0 = theory.pressure_amplitude(scene)
        x = np.linspace(0.0, L, 301)
        p = P0 * np.clip(2.0 - x / W, 0.0, 1.0)
        return BedPressure(
            self.name, x, p, P0, W, L, scene.tank.bed_depth, attrs={"projection_ratio": 0.0}
        )


@pytest.fixture
def uniform():
    tier = tiers.register(Uniform())
    try:
        yield tier
    finally:
        del tiers.TIERS[tier.name]


def test_the_registered_tiers_and_their_places():
    ladder = ["theory", "potential", "potential3d", "foam", "foam3d"]
    assert [t.name for t in tiers.ladder()] == ladder
    assert [t.name for t in tiers.paper_forms()] == ["two-plates", "three-plates"]
    assert [t.name for t in tiers.archived()] == ["potential", "potential3d", "foam", "foam3d"]
    assert [t.name for t in tiers.TIERS.values() if t.dims == 3] == ["potential3d", "foam3d"]
    # a plain run climbs to the 2D CFD: the 3D one runs when asked for (minutes)
    assert tiers.top().name == "foam" and tiers.get("foam3d").on_request
    assert (tiers.cfd(2).name, tiers.cfd(3).name) == ("foam", "foam3d")
    assert cli.parser().parse_args(["extract", "square-15hz"]).tier == "foam"
    for tier in tiers.TIERS.values():
        assert tier.dims in (2, 3)
        assert tier.settings(), tier.name
        for setting in tier.settings(quick=True):
            assert setting.label.startswith(tier.name)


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


def test_a_tier_that_keeps_no_archive_cannot_be_extracted(tmp_path):
    with pytest.raises(
        OptionError, match=r"'theory' keeps no archive.*potential, potential3d, foam"
    ):
        stages.extract(SQUARE, RunFolder.of(SQUARE, tmp_path), tier="theory")

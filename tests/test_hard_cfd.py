"""Hard cases for the CFD (README, hard-case matrix): each runs stably, its bed pressure within
10 % of the potential tier's, or is refused when the scene loads, before anything runs.

Runs: square-15hz with one value pushed to the edge of the matrix, 6 cells across W (24 for
the thin gap, which needs 2 cells across its narrowest opening), 24 steps per period, 2 periods,
serial. On this tiny mesh the default scene itself is 7 % above the potential tier; a run that
goes wrong lands far outside 10 % (A/H = 0.5: 21 % below at 6 cells, 55 % below at 12).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from pipeline.errors import SceneError
from pipeline.foam import bedfit
from pipeline.foam.case import generate
from pipeline.foam.runner import solve
from pipeline.scene import load_scene, scene_from_dict
from pipeline.tiers import potential
from tests.conftest import builtin_toml, heapfoam, require_openfoam
from tests.meshcheck import bed_displacement, check_mesh_at_extremes

pytestmark = pytest.mark.foam

BASE = load_scene("square-15hz").to_dict()
W, H = BASE["plate"]["half_width"], BASE["gap"]["height"]
TINY = {"steps_per_period": 24, "max_periods": 2, "periodic_tolerance": 1e-8}


def scene(changes: dict):
    data = copy.deepcopy(BASE)
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    data["mesh"] = {**TINY, **changes.get("mesh", {})}
    return scene_from_dict(data, source="hard case")


RUNS = {
    "A/H = 0.3": ({"forcing": {"amplitude": 0.3 * H}}, 6),
    "f = 120 Hz": ({"forcing": {"frequency": 120.0}}, 6),
    "kappa = 1e-14 m^2": ({"bed": {"permeability": 1e-14}}, 6),
    "kappa = 1e-9 m^2": ({"bed": {"permeability": 1e-9}}, 6),
    "H/W = 1.5": ({"gap": {"height": 1.5 * W}, "tank": {"water_depth": 0.1}}, 6),
    "H/W = 0.1": (
        {"gap": {"height": 0.1 * W}, "forcing": {"amplitude": 3e-4}, "mesh": {"level": "medium"}},
        24,
    ),
}


@pytest.mark.parametrize("name", list(RUNS))
def test_hard_case_runs_stably(name, tmp_path):
    require_openfoam()
    changes, cells = RUNS[name]
    s = scene(changes)
    case = generate(s, tmp_path / "case", cells_per_half_width=cells)
    solve(s, case, ranks=1, progress=False)
    ds = bedfit.extract(s, case)
    assert np.all(np.isfinite(ds["p_bed"].values))
    assert bed_displacement(case) < 1e-9  # [m]
    assert all(c["ok"] for c in check_mesh_at_extremes(case).values())
    foam = ds.attrs["projection_ratio"]
    linear = potential.bed_pressure(s).attrs["projection_ratio"]
    assert math.isfinite(foam) and abs(foam / linear - 1.0) < 0.10, (foam, linear)


REFUSED = {
    "A/H = 0.5": (
        {"forcing": {"amplitude": 0.5 * H}},
        r"A/H = 0.5 of the gap; allowed: A/H <= 0.3",
    ),
    "12 steps per period": (
        {"mesh": {"steps_per_period": 12}},
        r"steps_per_period = 12 is below 24: the run stays stable but its bed pressure is off",
    ),
    "H/W = 0.1 on the coarse mesh": (
        {"gap": {"height": 0.1 * W}, "forcing": {"amplitude": 3e-4}, "mesh": {"level": "coarse"}},
        r"too coarse for the narrowest gap .* choose a finer level",
    ),
}


@pytest.mark.parametrize("name", list(REFUSED))
def test_hard_case_is_refused_with_a_reason(name):
    changes, message = REFUSED[name]
    with pytest.raises(SceneError, match=message):
        scene(changes)


def test_a_refused_scene_runs_nothing(tmp_path):
    text = builtin_toml("square-15hz")
    path = tmp_path / "wide.toml"
    path.write_text(text.replace("amplitude = 1.15e-3", f"amplitude = {0.5 * H}"))
    done = heapfoam("run", str(path), cwd=tmp_path)
    assert done.returncode == 2
    assert "allowed: A/H <= 0.3" in done.stderr and "lower the amplitude" in done.stderr
    assert not (tmp_path / "runs").exists()

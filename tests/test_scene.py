import copy
import math
import tomllib

import pytest

from pipeline.errors import SceneError
from pipeline.scene import builtin_names, load_scene, scene_from_dict
from tests.conftest import builtin_toml

PAPER_SCENES = {
    "square-15hz",
    "rigid-long-30hz",
    "rigid-long-40hz",
    "rigid-long-50hz",
    "flexible-30hz",
    "flexible-60hz",
    "flexible-90hz",
}


def base() -> dict:
    text = builtin_toml("square-15hz")
    return tomllib.loads(text)


def test_every_paper_experiment_is_built_in():
    assert PAPER_SCENES <= set(builtin_names())


@pytest.mark.parametrize("name", sorted(PAPER_SCENES))
def test_builtin_scenes_load_and_mark_assumptions(name):
    scene = load_scene(name)
    assert scene.name == name
    assert scene.assumptions, "values the paper does not give must be marked"
    assert "tank.bed_depth" in scene.assumptions


def test_amplitude_in_particle_diameters_is_converted():
    scene = load_scene("flexible-60hz")
    assert scene.forcing.amplitude == pytest.approx(0.89 * 0.71e-3, rel=1e-12)


def test_scene_round_trips_through_its_dict():
    scene = load_scene("flexible-90hz")
    assert scene_from_dict(scene.to_dict()) == scene


def bad(path: str, value) -> dict:
    data = base()
    section, _, key = path.rpartition(".")
    target = data[section] if section else data
    if value is None:
        del target[key]
    else:
        target[key] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("plate.colour", "red", r"unknown key \[plate\] 'colour'; allowed: .*half_width"),
        ("gap.height", None, r"\[gap\] height is missing"),
        ("plate.half_width", math.nan, r"half_width = nan is not finite"),
        ("plate.half_width", -0.0375, r"half_width = -0.0375 m is outside the allowed range"),
        ("plate.half_width", 3.75, r"half_width = 3.75 m is outside .* SI units"),
        ("plate.thickness", "3 mm", r"thickness = '3 mm' is not a number"),
        ("plate.kind", "bendy", r"kind = 'bendy'; allowed: rigid, flexible"),
        ("forcing.amplitude", 0.021, r"amplitude = 0.021 m must be below \[gap\] height"),
        ("tank.half_width", 0.03, r"must exceed \[plate\] half_width"),
        (
            "tank.half_span",
            0.03,
            r"half_span = 0.03 m must exceed half the \[plate\] span = 0.0375",
        ),
        ("tank.half_span", math.inf, r"\[tank\] half_span = inf is not finite"),
        ("tank.half_span", 15.0, r"half_span = 15.0 m is outside the allowed range \[0.005, 5\]"),
        ("tank.water_depth", 0.024, r"water_depth = 0.024 m must exceed gap \+ plate thickness"),
        ("name", "a/b", r"name = 'a/b' may hold only letters, digits"),
        ("name", "a#b", r"name = 'a#b' may hold only letters, digits"),
        ("name", None, r"key 'name' is missing"),
        ("colour", "red", r"unknown key 'colour'"),
    ],
)
def test_validation_rules(path, value, message):
    with pytest.raises(SceneError, match=message):
        scene_from_dict(bad(path, value))


def test_missing_section():
    data = base()
    del data["bed"]
    with pytest.raises(SceneError, match=r"section \[bed\] is missing"):
        scene_from_dict(data)


def test_whole_numbers_and_choices_in_optional_sections():
    data = base()
    data["mesh"] = {"steps_per_period": 60.5}
    with pytest.raises(SceneError, match=r"steps_per_period = 60.5 must be a whole number"):
        scene_from_dict(data)
    data["mesh"] = {"level": "ultra"}
    with pytest.raises(SceneError, match=r"level = 'ultra'; allowed: coarse, medium, fine"):
        scene_from_dict(data)
    data["mesh"] = {"time_scheme": "CrankNicolson"}
    with pytest.raises(SceneError, match=r"time_scheme = 'CrankNicolson'; allowed: backward"):
        scene_from_dict(data)
    data["mesh"] = {}
    data["heap"] = {"scheme": "spectral"}
    with pytest.raises(SceneError, match=r"scheme = 'spectral'; allowed: upwind"):
        scene_from_dict(data)


def test_mesh_too_coarse_for_the_gap():
    data = base()
    data["plate"]["half_width"] = 0.3  # 16 cells across W: 19 mm cells in a 20 mm gap
    data["tank"]["half_width"] = 0.6
    with pytest.raises(SceneError, match=r"too coarse for the narrowest gap"):
        scene_from_dict(data)


def test_flexible_plate_needs_its_material():
    data = base()
    data["plate"]["kind"] = "flexible"
    with pytest.raises(SceneError, match=r"\[plate\] youngs_modulus is missing; a flexible"):
        scene_from_dict(data)


def test_amplitude_given_twice():
    data = base()
    data["forcing"]["amplitude_diameters"] = 1.0
    with pytest.raises(SceneError, match=r"gives both 'amplitude' and 'amplitude_diameters'"):
        scene_from_dict(data)


def test_assumptions_must_name_scene_keys():
    data = copy.deepcopy(base())
    data["assumptions"]["plate.colour"] = "guess"
    with pytest.raises(SceneError, match=r"assumptions names 'plate.colour'"):
        scene_from_dict(data)


def test_missing_file_and_broken_toml(tmp_path):
    with pytest.raises(SceneError, match=r"no such file, and not a built-in scene"):
        load_scene(tmp_path / "none.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n")
    with pytest.raises(SceneError, match=r"not valid TOML"):
        load_scene(broken)


def test_replace_validates_again():
    scene = load_scene("square-15hz")
    assert scene.replace("heap", cells=64).heap.cells == 64
    with pytest.raises(SceneError, match=r"cells = 2 is outside the allowed range \[8, 100000\];"):
        scene.replace("heap", cells=2)


def test_assumptions_must_be_reasons():
    data = base()
    data["assumptions"] = {"tank.bed_depth": 5}
    with pytest.raises(SceneError, match=r"\[assumptions\] must map 'section.key' to a reason"):
        scene_from_dict(data)


def test_amplitude_in_diameters_needs_numbers():
    data = base()
    del data["forcing"]["amplitude"]
    data["forcing"]["amplitude_diameters"] = "two"
    with pytest.raises(SceneError, match=r"amplitude_diameters = 'two' needs a number"):
        scene_from_dict(data)


def test_mesh_too_coarse_for_the_plate_thickness():
    data = base()
    data["plate"]["thickness"] = 2e-4  # millimetre cells of the coarse level hold no 0.2 mm plate
    data["mesh"] = {"level": "coarse"}
    with pytest.raises(SceneError, match=r"too coarse to hold a plate of thickness 0.0002 m"):
        scene_from_dict(data)


def test_tank_half_span_defaults_to_a_square_tank():
    data = base()
    del data["tank"]["half_span"]
    del data["assumptions"]["tank.half_span"]
    scene = scene_from_dict(data)
    assert scene.tank.half_span == scene.tank.half_width
    assert scene.to_dict()["tank"]["half_span"] == scene.tank.half_width


@pytest.mark.parametrize("name", sorted(PAPER_SCENES))
def test_builtin_scenes_state_the_tank_half_span(name):
    scene = load_scene(name)
    assert "tank.half_span" in scene.assumptions
    assert "half_span" in tomllib.loads(builtin_toml(name))["tank"]
    assert scene.tank.half_span > 0.5 * scene.plate.span


def test_overrides_change_a_scene_as_its_file_would_and_its_values_tell_it_apart():
    from pipeline.scene import parse_overrides, with_overrides

    base = load_scene("square-15hz")
    changes = parse_overrides(["forcing.frequency=20", "mesh.level=fine", "gap.height=1.8e-2"])
    assert changes == {"forcing.frequency": 20, "mesh.level": "fine", "gap.height": 0.018}
    scene = with_overrides(base, changes)
    assert (scene.forcing.frequency, scene.mesh.level, scene.gap.height) == (20.0, "fine", 0.018)
    assert scene.to_dict()["overrides"] == changes and "overrides" not in base.to_dict()
    other = with_overrides(base, {"forcing.frequency": 25})
    assert len({base.flow_sha256, scene.flow_sha256, other.flow_sha256}) == 3
    assert scene.name == base.name and scene == with_overrides(base, changes)
    assert with_overrides(base, {}) is base
    # given in particle diameters, as the scene files may give it
    dp = with_overrides(base, {"forcing.amplitude_diameters": 1.5})
    assert dp.forcing.amplitude == pytest.approx(1.5 * base.bed.particle_diameter, rel=1e-12)


@pytest.mark.parametrize(
    ("texts", "message"),
    [
        (["forcing.freq=20"], r"no key 'freq' in \[forcing\]; allowed: amplitude, frequency"),
        (["bogus.a=1"], r"no section \[bogus\]; allowed: plate, gap"),
        (["frequency"], r"need section.key=value"),
        (["forcing.frequency=2000"], r"frequency = 2000 Hz is outside the allowed range"),
        (["forcing.amplitude=0.03"], r"must be below \[gap\] height = 0.021 m"),  # A >= H
    ],
)
def test_bad_overrides_are_refused_as_a_bad_scene_file_is(texts, message):
    from pipeline.scene import parse_overrides, with_overrides

    with pytest.raises(SceneError, match=message):
        with_overrides(load_scene("square-15hz"), parse_overrides(texts))

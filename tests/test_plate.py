import numpy as np
import pytest

from pipeline import plate
from pipeline.errors import SceneError
from pipeline.scene import load_scene, scene_from_dict

FLEX = load_scene("flexible-90hz").replace("plate", model="beam")  # the beam's tests


def test_cantilever_roots():
    roots = plate.cantilever_roots(3)
    np.testing.assert_allclose(roots, [1.875104, 4.694091, 7.854757], atol=1e-6)


@pytest.mark.parametrize("wet", [False, True])
def test_forced_response_resonates_at_the_eigenfrequencies(wet):
    beam = plate.Beam.of(FLEX)
    x = np.linspace(0.0, beam.length, 201)
    for f in beam.frequencies(3, wet=wet):
        near = np.max(np.abs(beam.forced_shape(x, f * (1 + 1e-7), wet=wet)))
        off = np.max(np.abs(beam.forced_shape(x, f * 1.2, wet=wet)))
        assert near > 1e5 * off


def test_added_mass_lowers_the_frequencies_as_b5():
    beam = plate.Beam.of(FLEX)
    dry, wet = beam.frequencies(2, wet=False), beam.frequencies(2, wet=True)
    ratio = np.sqrt(beam.mass / (beam.mass + beam.added_mass))
    np.testing.assert_allclose(np.array(wet) / np.array(dry), ratio, rtol=1e-12)


def test_deflection_tends_to_the_rigid_motion_as_the_plate_stiffens():
    """Well below the first mode the bending part falls like (f / f_1)^2, i.e. like 1/E:
    measured 0.198 at E = 1e11 Pa (f_1 = 243 Hz) and 0.0211 at 1e12 Pa (f_1 = 767 Hz)."""
    spread = []
    for E in (1e11, 1e12):
        stiff = FLEX.replace("plate", youngs_modulus=E)
        w = plate.deflection(stiff, np.linspace(0.0, stiff.plate.half_width, 51))
        assert np.max(np.abs(w)) == pytest.approx(stiff.forcing.amplitude, rel=1e-12)
        spread.append(1.0 - np.min(w) / np.max(w))
    assert spread[-1] < 0.03
    assert spread[0] / spread[1] == pytest.approx(10.0, rel=0.1)


def test_rigid_plate_is_rigid():
    scene = load_scene("square-15hz")
    np.testing.assert_array_equal(plate.deflection(scene, [0.0, 0.01, 0.0375]), 1.15e-3)


def test_largest_displacement_is_the_amplitude():
    x = np.linspace(0.0, FLEX.plate.half_width, 2001)
    w = plate.deflection(FLEX, x)
    assert np.max(np.abs(w)) == pytest.approx(FLEX.forcing.amplitude, rel=1e-9)
    nodes = plate.shape_nodes(FLEX)
    assert len(nodes) == 1  # 90 Hz lies between the first (41 Hz) and second (259 Hz) modes
    assert np.interp(nodes[0], x, w) == pytest.approx(0.0, abs=1e-9)


def measured(x, w, **plate_changes):
    """flexible-90hz with a measured deflection table instead of its material."""
    data = FLEX.to_dict()
    for name in ("youngs_modulus", "poisson_ratio", "density"):
        del data["plate"][name]
    data["plate"] |= {"deflection_x": list(x), "deflection_w": list(w), **plate_changes}
    return scene_from_dict(data, source="filmed")


def test_a_measured_shape_replaces_the_beam():
    """The beam's own shape, tabulated at 41 points in another unit, drives the plate as the
    beam does, to the error of linear interpolation (measured 3.8e-4 of A)."""
    beam = FLEX
    W, A = beam.plate.half_width, beam.forcing.amplitude
    x = np.linspace(0.0, W, 41)
    filmed = measured(x, -7.3 * plate.deflection(beam, x) / A)
    fine = np.linspace(0.0, W, 1001)
    w = plate.deflection(filmed, fine)
    assert np.max(np.abs(w)) == pytest.approx(A, rel=1e-12)
    assert np.max(np.abs(w - plate.deflection(beam, fine))) < 5e-4 * A
    assert plate.deflection(filmed, x) == pytest.approx(plate.deflection(beam, x), abs=1e-15)
    assert plate.shape_nodes(filmed) == pytest.approx(plate.shape_nodes(beam), abs=1e-5)


@pytest.mark.parametrize(
    ("x", "w", "changes", "message"),
    [
        ([0.0, 0.1], [1.0, 0.5], {"kind": "rigid"}, "a rigid plate does not bend"),
        ([0.0, 0.04, 0.1], [1.0, 0.5], {}, "deflection_x has 3 values and deflection_w 2"),
        ([0.0, 0.05, 0.04, 0.1], [1, 1, 1, 1], {}, "must be strictly ascending"),
        ([0.0, 0.05], [1.0, 0.5], {}, r"covers \[0, 0.05\] m; allowed: from 0 .* half_width"),
        ([0.0, 0.1], [0.0, 0.0], {}, "zero everywhere"),
        ([0.0, 0.1], [1.0, "big"], {}, "allowed: a list of numbers"),
    ],
)
def test_a_bad_deflection_table_is_refused(x, w, changes, message):
    with pytest.raises(SceneError, match=message):
        measured(x, w, **changes)


def test_over_the_plate_the_beam_and_a_measured_shape_are_the_same_at_every_z():
    x = np.linspace(0.0, FLEX.plate.half_width, 31)
    z = np.linspace(0.0, 0.5 * FLEX.plate.span, 7)
    w = plate.deflection_xz(FLEX, x[:, None], z[None, :])
    assert w.shape == (31, 7)
    np.testing.assert_array_equal(w, np.repeat(plate.deflection(FLEX, x)[:, None], 7, axis=1))
    # a measured table wins over the plate FEM too (no FEM, no water is computed for it)
    filmed = measured(x, np.cos(x / 0.03), model="fem")
    np.testing.assert_array_equal(plate.deflection_xz(filmed, x, 0.01), plate.deflection(filmed, x))

"""The bed-pressure schema: archives round-trip, a 3D field has a centreline, and what a
profile implies (its projection on (2.1)'s mode, its harmonic extension) is computed once."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from pipeline import archive, theory
from pipeline.bed import BedPressure, ModalField, modes_for
from pipeline.errors import OptionError
from pipeline.foam import bedfit
from pipeline.scene import load_scene
from pipeline.tiers import potential

SQUARE = load_scene("square-15hz")
SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
W, L, D = SQUARE.plate.half_width, SQUARE.tank.half_width, SQUARE.tank.bed_depth
P0 = theory.pressure_amplitude(SQUARE)


def cosine(z: np.ndarray | None = None) -> BedPressure:
    """(2.1)'s profile on [0, L] with 0 and W as nodes; in 3D scaled by 1 + (z/W)^2."""
    x = np.linspace(0.0, L, 161)
    p = P0 * np.cos(0.5 * np.pi * x / W)
    if z is not None:
        p = p[None, :] * (1.0 + (z[:, None] / W) ** 2)
    return BedPressure("test", x, p, P0, W, L, D, z=z, attrs={"projection_ratio": 1.0})


@pytest.mark.parametrize("source", ["potential", "foam"])
def test_every_archive_reads_into_the_schema_and_back(tmp_path, source):
    if source == "potential":
        ds = potential.bed_pressure(SQUARE).to_dataset()
    else:
        ds = bedfit.extract(SQUARE, SAMPLE).assign_attrs(tier="foam")
    bed = BedPressure.from_dataset(ds)
    xr.testing.assert_identical(bed.to_dataset(), ds)
    again = BedPressure.from_dataset(archive.read(archive.write(ds, tmp_path / "p.nc")))
    xr.testing.assert_identical(again.to_dataset(), ds)
    assert bed.dims == 2 and bed.centreline() is bed
    assert bed.projection() == ds.attrs["projection_ratio"]
    assert (bed.interior is not None) == (source == "foam")


def test_a_3d_field_round_trips_and_its_centreline_is_the_slice_z_0(tmp_path):
    z = np.array([0.0, 0.25 * W, 0.5 * W])
    bed = cosine(z)
    ds = bed.to_dataset()
    assert ds["p_s"].dims == ("z", "x") and ds["z"].attrs["units"] == "m"
    back = BedPressure.from_dataset(archive.read(archive.write(ds, tmp_path / "p3.nc")))
    assert back.dims == 3
    np.testing.assert_array_equal(back.p_s, bed.p_s)
    line = back.centreline()
    assert line.dims == 2
    np.testing.assert_array_equal(line.p_s, bed.p_s[0])
    # (2.1) itself projects on its own mode to round-off when 0 and W are nodes
    assert back.projection() == pytest.approx(1.0, abs=1e-14)


def test_the_extension_of_a_single_mode_is_that_mode():
    """cos(pi x / L) is the first mode of the tank's series: the extension holds it alone, with
    the decay cosh(k (y + D)) / cosh(k D) to the impermeable floor."""
    x = np.linspace(0.0, L, 201)
    bed = BedPressure("test", x, P0 * np.cos(np.pi * x / L), P0, W, L, D)
    field = bed.extension(modes=modes_for(SQUARE))
    k = np.pi * W / L
    assert field.coefficients[0] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(field.coefficients[1:], 0.0, atol=1e-12)
    exact = ModalField(L / W, np.array([k]), np.array([1.0]), depth=D / W)
    y = -np.linspace(0.0, D / W, 7)
    np.testing.assert_allclose(field(0.3, y), exact(0.3, y), atol=1e-12)
    column = bed.extension_column(0.0, -y * W, modes=modes_for(SQUARE))
    want = P0 * np.cosh(k * (y + D / W)) / math.cosh(k * D / W)
    np.testing.assert_allclose(column, want, rtol=1e-12)


def test_a_bed_pressure_of_other_dimensions_is_refused():
    other = SQUARE.replace("tank", bed_depth=0.08)
    with pytest.raises(OptionError, match=r"bed_depth_m = 0\.05, scene 'square-15hz' has 0\.08"):
        cosine().check(other)


def test_an_archive_without_its_geometry_is_refused():
    ds = cosine().to_dataset()
    del ds.attrs["p0_pa"]
    with pytest.raises(OptionError, match="lacks the attribute 'p0_pa'"):
        BedPressure.from_dataset(ds)

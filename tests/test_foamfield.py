"""Bed fields from pressure.nc: the harmonic extension and the sampled porous-zone field.

Tolerances are relative to the largest magnitude of the reference over the heap domain, and
each is stated beside the value measured on the committed sample when it was written.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from pipeline import theory
from pipeline.bed import BedPressure, ModalField, modes_for
from pipeline.errors import OptionError
from pipeline.foam import bedfit
from pipeline.heap.field import BedField
from pipeline.heap.foamfield import SampledField
from pipeline.heap.grid import Grid
from pipeline.heap.model import MODELS, make_model
from pipeline.heap.problem import HeapProblem
from pipeline.heap.schemes import SCHEMES
from pipeline.heap.solve import evolve
from pipeline.scene import load_scene

SQUARE = load_scene("square-15hz")
SAMPLE = Path(__file__).parent / "data" / "square-15hz-c1"
W = SQUARE.plate.half_width
LENGTH = SQUARE.tank.half_width / W  # 4
DEPTH = SQUARE.tank.bed_depth / W  # 4/3
P0 = theory.pressure_amplitude(SQUARE)
REPOSE = math.tan(math.radians(17.0))
H_MAX = (SQUARE.gap.height - SQUARE.forcing.amplitude) / W
X = Grid.cells(LENGTH, 100).x
# A heap of the size the models reach: (2.12) at the repose onset (it erodes beyond x~ = 1).
HEAP = theory.heap_linear(X, theory.repose_onset(17.0))


def extension(ds: xr.Dataset, scene=SQUARE) -> ModalField:
    """The harmonic extension of an archive's surface profile, as the heap model builds it."""
    bed = BedPressure.from_dataset(ds, tier="foam")
    bed.check(scene)
    return bed.extension(modes=modes_for(scene))


def sampled(ds: xr.Dataset, scene=SQUARE) -> SampledField:
    """The archive's sampled bed, as the heap model builds it."""
    bed = BedPressure.from_dataset(ds, tier="foam")
    bed.check(scene)
    return SampledField.from_bed(bed, intervals=modes_for(scene))


@pytest.fixture(scope="module")
def sample() -> xr.Dataset:
    return bedfit.extract(SQUARE, SAMPLE)


@pytest.fixture(scope="module")
def fields(sample) -> dict[str, BedField]:
    return {
        "extension": extension(sample, SQUARE),
        "sampled": sampled(sample, SQUARE),
    }


def with_bed(sample: xr.Dataset, g: np.ndarray, surface: np.ndarray) -> xr.Dataset:
    """The sample's grid and attributes holding a synthetic field g = p / P0."""
    return sample.assign(
        p_s_bed=(("y_bed", "x_bed"), P0 * g, sample["p_s_bed"].attrs),
        p_s=("x", P0 * surface, sample["p_s"].attrs),
    )


def grid(sample: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    return np.meshgrid(sample["x_bed"].values / W, sample["y_bed"].values / W)


def coefficients(field: BedField) -> dict[str, dict[str, np.ndarray]]:
    """Every model's a, b (characteristic form) and F, S (conservation form) on HEAP."""
    out = {}
    for name in MODELS:
        model = make_model(name, field)
        a, b = model.rates(X, HEAP)
        out[name] = {"a": a, "b": b, "F": model.flux(0, (X,), HEAP), "S": model.source((X,), HEAP)}
    return out


def relative_differences(field: BedField, reference: BedField) -> dict[tuple[str, str], float]:
    mine, theirs = coefficients(field), coefficients(reference)
    out = {}
    for model, terms in theirs.items():
        for term, value in terms.items():
            scale = np.max(np.abs(value))
            if scale > 0:
                out[model, term] = float(np.max(np.abs(mine[model][term] - value)) / scale)
    return out


# --- the protocol ----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["extension", "sampled"])
def test_fields_answer_the_bed_field_protocol(fields, kind):
    field = fields[kind]
    assert field.length == pytest.approx(LENGTH, rel=1e-15)
    x, y = np.meshgrid(np.linspace(0, LENGTH, 7), np.linspace(-DEPTH, 0.2, 5))
    for dx in (0, 1, 2):
        for dy in (1, 0, -1, -2):
            value = field(x, y, dx=dx, dy=dy)
            assert value.shape == x.shape and np.all(np.isfinite(value)), (dx, dy)


@pytest.mark.parametrize("kind", ["extension", "sampled"])
def test_no_flux_through_the_ends_and_the_floor(fields, kind):
    field = fields[kind]
    y = np.linspace(-DEPTH, 0.2, 9)
    for end in (0.0, LENGTH):
        for dy in (1, 0, -1):
            assert np.max(np.abs(field(np.full_like(y, end), y, dx=1, dy=dy))) < 1e-11
    x = np.linspace(0, LENGTH, 9)
    assert np.max(np.abs(field(x, np.full_like(x, -DEPTH), dy=1))) < 1e-11
    assert np.max(np.abs(field(x, np.full_like(x, -DEPTH), dx=1, dy=-1))) < 1e-13


def test_sampled_field_is_even_about_both_ends(fields):
    """The heap schemes evaluate mirrored ghost cells outside [0, L~]."""
    field = fields["sampled"]
    x = np.linspace(0.01, 0.4, 9)
    y = np.linspace(-0.5, 0.15, 9)
    for dx in (0, 1, 2):
        sign = (-1) ** dx
        for end in (0.0, LENGTH):
            np.testing.assert_allclose(
                field(end - x, y, dx=dx), sign * field(end + x, y, dx=dx), rtol=1e-10, atol=1e-12
            )


def test_sampled_field_derivatives_and_integrals_are_consistent(fields):
    """d/dy of each antiderivative is the next function down; d/dx likewise; both sides of
    the surface row (below it the spline, above it the Laplace continuation)."""
    field = fields["sampled"]
    x = np.linspace(0.1, 3.9, 11)
    d = 1e-6
    for y0 in (-0.9, -0.2, 0.0, 0.12):
        y = np.full_like(x, y0)
        for dy, down in ((-2, -1), (-1, 0), (0, 1)):
            fd = (field(x, y + d, dy=dy) - field(x, y - d, dy=dy)) / (2 * d)
            np.testing.assert_allclose(fd, field(x, y, dy=down), atol=2e-7, err_msg=str(y0))
        for dx in (0, 1):
            fd = (field(x + d, y, dx=dx) - field(x - d, y, dx=dx)) / (2 * d)
            np.testing.assert_allclose(fd, field(x, y, dx=dx + 1), atol=5e-7, err_msg=str(y0))


def test_sampled_field_continues_smoothly_above_the_surface_row(fields):
    field = fields["sampled"]
    top = field.top
    x = np.linspace(0, LENGTH, 41)
    for dy in (1, 0, -1, -2):
        below = field(x, np.full_like(x, top - 1e-9), dy=dy)
        above = field(x, np.full_like(x, top + 1e-9), dy=dy)
        np.testing.assert_allclose(above, below, atol=1e-8)


@pytest.mark.parametrize("name", ["paper-linear", "paper", "exner"])
def test_conservation_and_characteristic_forms_agree_on_the_sampled_field(fields, name):
    """a = dF/dh and b = S - dF/dx|_h by finite differences, as tests/test_heap checks them
    on modal fields: the sampled field's x-derivatives and integrals fit together."""
    model = make_model(name, fields["sampled"])
    x = np.linspace(0.1, 3.9, 15)
    h = 0.1 * np.cos(x)
    d = 1e-6
    a, b = model.rates(x, h)
    np.testing.assert_allclose(
        a, (model.flux(0, (x,), h + d) - model.flux(0, (x,), h - d)) / (2 * d), atol=1e-7
    )
    flux_x = (model.flux(0, (x + d,), h) - model.flux(0, (x - d,), h)) / (2 * d)
    np.testing.assert_allclose(b, model.source((x,), h) - flux_x, atol=1e-7)


def test_sampled_field_is_nearly_harmonic(fields, sample):
    """Darcy flow makes the bed pressure harmonic; the sampled CFD rows are so only nearly:
    (2/pi) int_{-d}^{h} (g_xx + g_yy) dy, which exner's two forms would differ by had b been
    written with Laplace, is 3.7 % of max|b| on the CFD rows and 0.24 % on rows sampled from
    the extension (a harmonic field; what is left is interpolation)."""
    x = np.linspace(0.1, 3.9, 15)
    h = 0.1 * np.cos(x)
    gx, gy = grid(sample)
    harmonic_rows = with_bed(sample, fields["extension"](gx, gy), sample["p_s"].values / P0)
    floor = -np.ones_like(x)
    for field, bound in (
        (fields["sampled"], 0.05),
        (sampled(harmonic_rows, SQUARE), 0.006),
    ):
        _, b = make_model("exner", field).rates(x, h)
        laplacian = (
            2
            / np.pi
            * (
                field(x, h, dx=2, dy=-1)
                + field(x, h, dy=1)
                - field(x, floor, dx=2, dy=-1)
                - field(x, floor, dy=1)
            )
        )
        assert np.max(np.abs(laplacian)) < bound * np.max(np.abs(b))


# --- exact cases -----------------------------------------------------------------------------


def test_the_mode_of_2_1_in_the_finite_bed_is_reproduced(sample):
    """(2.1)'s mode in a bed of depth D on an impermeable floor,
    cos(pi x~/2) cosh(pi (y~ + D~)/2) / cosh(pi D~/2), sampled on the committed grid.

    The extension holds the mode exactly (round-off). The sampled field interpolates five rows
    in y: measured 5e-4 at the surface (paper-linear), 4e-3 at y = h (paper), 5.4e-3 for the
    exner source with its floor term at y~ = -1.
    """
    mode = ModalField(LENGTH, np.array([0.5 * np.pi]), np.array([1.0]), depth=DEPTH)
    gx, gy = grid(sample)
    xs = sample["x"].values / W
    data = with_bed(sample, mode(gx, gy), mode(xs, np.zeros_like(xs)))
    by_extension = relative_differences(extension(data, SQUARE), mode)
    assert max(by_extension.values()) < 1e-12
    by_spline = relative_differences(sampled(data, SQUARE), mode)
    assert max(v for (m, _), v in by_spline.items() if m == "paper-linear") < 1e-3
    assert max(by_spline.values()) < 8e-3


def test_printed_2_1_gives_the_coefficients_of_2_10(sample):
    """cos(pi x~/2) e^{pi y~/2} of (2.1) as printed (an unbounded bed).

    The extension of its surface into a deep bed (D = 20 W, e^{-pi D/2W} = 2e-14) has the
    coefficients of (2.10) to round-off. The sampled field on the committed grid (D = 4W/3)
    has (2.10)'s surface uplift b0 = cos(pi x~/2) and exner's speed -e^{pi h/2} sin(pi x~/2)
    (which do not see the floor) to 1e-3; its column integral sees the floor at -D~, so the
    advection a0 is (2.10)'s times 1 - e^{-pi D~/2} (measured 4.2e-3 off, the floor
    reflection smoothing the kink that (2.1)'s nonzero gradient makes there).
    """
    xs = sample["x"].values / W
    deep = SQUARE.replace("tank", bed_depth=20 * W)
    surface = with_bed(sample, np.zeros((5, xs.size)), np.cos(0.5 * np.pi * xs))
    surface.attrs["bed_depth_m"] = 20 * W
    continued = extension(surface, deep)
    a, b = make_model("paper-linear", continued).rates(X, HEAP)
    np.testing.assert_allclose(a, -2 / np.pi * np.sin(0.5 * np.pi * X), atol=1e-12)
    np.testing.assert_allclose(b, np.cos(0.5 * np.pi * X), atol=1e-12)

    gx, gy = grid(sample)
    printed = with_bed(
        sample, np.cos(0.5 * np.pi * gx) * np.exp(0.5 * np.pi * gy), np.cos(0.5 * np.pi * xs)
    )
    spline = sampled(printed, SQUARE)
    a, b = make_model("paper-linear", spline).rates(X, HEAP)
    np.testing.assert_allclose(b, np.cos(0.5 * np.pi * X), atol=1e-3)
    floor = 1.0 - math.exp(-0.5 * np.pi * DEPTH)
    np.testing.assert_allclose(a, -2 / np.pi * floor * np.sin(0.5 * np.pi * X), atol=6e-3)
    speed = make_model("exner", spline).speed(0, (X,), HEAP)
    grow = np.exp(0.5 * np.pi * HEAP)
    np.testing.assert_allclose(speed, -grow * np.sin(0.5 * np.pi * X), atol=1e-3)


def test_sampled_rows_of_the_extension_give_the_extension_back(sample, fields):
    """The interpolation alone: rows sampled from the extension, interpolated again.

    Measured: 4.0e-3 at most (exner's b, with its floor term), 2.3e-3 for paper-linear
    (its source, which holds G_xx at the surface). So the larger
    difference between the two fields on the CFD data (next test) is in the data, not in the
    interpolation.
    """
    gx, gy = grid(sample)
    extension = fields["extension"]
    rows = with_bed(sample, extension(gx, gy), sample["p_s"].values / P0)
    again = sampled(rows, SQUARE)
    differences = relative_differences(again, extension)
    assert max(v for (m, _), v in differences.items() if m == "paper-linear") < 3e-3
    assert max(differences.values()) < 5e-3


# --- the CFD sample --------------------------------------------------------------------------


def test_the_cfd_bed_is_a_darcy_field(sample, fields):
    """The extension of the surface profile reproduces the four sampled bed lines within
    0.3 % of p_s(0) (measured 2.7e-3), up to the mean, which drives no flow."""
    extension = fields["extension"]
    gx, gy = grid(sample)
    misfit = extension(gx, gy) - sample["p_s_bed"].values / P0
    misfit -= misfit.mean(axis=1, keepdims=True)
    assert np.max(np.abs(misfit)) < 3.5e-3 * sample["p_s"].values[0] / P0


# Largest relative difference of each coefficient between the two fields on the committed
# sample, with the value measured when this was written. The advection terms (a, F) integrate
# the field over the column and agree to ~1 %; the uplift terms (b, S) are its vertical
# gradient at the surface, where the CFD's first bed cell departs from the harmonic
# continuation (the sampled column's slope in its first millimetre is 0.87 P0/W against 1.31
# for the extension): ~3 %.
AGREEMENT = {
    "a": (0.015, 0.0118),
    "F": (0.015, 0.0105),
    "b": (0.035, 0.0279),
    "S": (0.045, 0.0365),
}


def test_the_two_fields_agree_on_the_cfd_sample(fields):
    differences = relative_differences(fields["sampled"], fields["extension"])
    assert len(differences) == 11  # exner has no source
    for (model, term), value in differences.items():
        tolerance, measured = AGREEMENT[term]
        assert value < tolerance, (model, term, value, measured)


@pytest.mark.parametrize("name", list(MODELS))
def test_heap_runs_on_the_two_fields_agree(fields, name):
    """WENO5 to the repose slope tan 17 deg on each field.

    Measured at 100 cells: stop time within 1.0 % (paper-linear), 1.8 % (paper), 1.1 %
    (exner); centre height within 1.7 %, 1.5 %, 2.4 %.
    """
    runs = {}
    for kind, field in fields.items():
        ev = evolve(
            HeapProblem(
                make_model(name, field),
                SCHEMES.get("weno5"),
                Grid.cells(field.length, 100),
                repose_slope=REPOSE,
                h_max=H_MAX,
            )
        )
        assert ev.stop == "repose"
        runs[kind] = (ev.t[-1], ev.h[-1][0])
    (t_ext, h_ext), (t_sam, h_sam) = runs["extension"], runs["sampled"]
    assert t_sam == pytest.approx(t_ext, rel=0.025)
    assert h_sam == pytest.approx(h_ext, rel=0.03)
    assert h_ext > 0.1  # a heap of the size the paper stops at, not a flat bed


# --- refusals --------------------------------------------------------------------------------


def test_an_archive_of_other_dimensions_is_refused(sample):
    other = SQUARE.replace("tank", bed_depth=0.08)
    with pytest.raises(OptionError, match=r"bed_depth_m = 0\.05, scene 'square-15hz' has 0\.08"):
        sampled(sample, other)
    with pytest.raises(OptionError, match="belongs to another scene"):
        extension(sample, other)


def test_bad_derivative_orders_are_refused(fields):
    with pytest.raises(OptionError, match="dy = 2: allowed 1, 0, -1, -2"):
        fields["sampled"](0.5, -0.1, dy=2)
    with pytest.raises(OptionError, match="dx = 3: allowed 0, 1, 2"):
        fields["sampled"](0.5, -0.1, dx=3)


def test_too_coarse_a_sampling_is_refused(sample):
    coarse = sample.isel(x_bed=slice(None, None, 4))
    with pytest.raises(OptionError, match="at least 30 points for 15 knot intervals"):
        sampled(coarse, SQUARE)


def test_resolution_follows_the_gap():
    assert modes_for(SQUARE) == math.ceil(2 * 0.15 / 0.021) == 15

"""The plate FEM: Leissa's square cantilever, the beam as its narrow (and its nu = 0) limit,
the rod-held plate's symmetries, its water from the 3D potential flow, and its forced shape."""

from __future__ import annotations

import math

import numpy as np
import pytest
from skfem import Basis, ElementTriArgyris, MeshTri

from pipeline import plate, platefem, plots, tiers
from pipeline.cli import show_data
from pipeline.errors import SceneError
from pipeline.runfolder import RunFolder
from pipeline.scene import load_scene
from pipeline.studies import plate_fem

FLEX = load_scene("flexible-90hz")
FEM = FLEX.replace("plate", model="fem")
WATER = tiers.water()  # the added mass of the tier that wets the plate (the 3D potential flow)
PMMA = platefem.Sheet(0.003, 2.9e9, 0.2, 1180.0)
# Leissa (1969, NASA SP-160; 1973, J. Sound Vib. 31, 257-293, 36-term Ritz), square cantilever,
# nu = 0.3: omega a^2 sqrt(rho h / D) of the first five modes (also Barton 1951 to 4 digits,
# the code_aster benchmark SDLS01).
LEISSA_SQUARE_CANTILEVER = (3.4917, 8.5246, 21.429, 27.331, 31.111)


def cantilever(length: float, width: float, sheet: platefem.Sheet, *, cells: int):
    """A plate of `length` along x and `width` along z, clamped along x = 0 (w = 0, dw/dx = 0
    along it), on a uniform mesh of `cells` squares along x, each halved."""
    across = max(1, round(cells * width / length))
    mesh = MeshTri.init_tensor(
        np.linspace(0.0, length, cells + 1), np.linspace(0.0, width, across + 1)
    )
    basis = Basis(mesh, ElementTriArgyris(), intorder=platefem.INTORDER)
    edge = mesh.facets_satisfying(lambda p: np.isclose(p[0], 0.0))
    # along the edge w, its tangential derivatives and the normal slope with its tangential
    # derivative vanish; w_xx stays free
    held = basis.get_dofs(edge).all(["u", "u_x", "u_y", "u_yy", "u_xy", "u_n"])
    return platefem.assemble(sheet, held, basis)


def frequency_parameters(cells: int) -> np.ndarray:
    """omega a^2 sqrt(rho h / D) of the unit square cantilever, nu = 0.3."""
    sheet = platefem.Sheet(0.01, 1.0, 0.3, 1.0)
    modes = platefem.modes(cantilever(1.0, 1.0, sheet, cells=cells), 5)
    return 2.0 * math.pi * modes.frequency_hz * math.sqrt(sheet.areal_mass / sheet.rigidity)


def test_square_cantilever_is_leissas_within_one_percent():
    """Argyris is conforming, so its eigenvalues are upper bounds that fall as the mesh is
    refined. They settle 0.2-0.7 % below Leissa's 36-term Ritz values (measured on 8 x 8:
    3.4715, 8.5081, 21.288, 27.199, 30.961); Ritz with beam functions is an upper bound too,
    and a loose one for the cantilever's free corners."""
    coarse, fine = frequency_parameters(2), frequency_parameters(4)
    leissa = np.array(LEISSA_SQUARE_CANTILEVER)
    assert np.all(np.abs(fine / leissa - 1.0) < 0.01)
    assert np.all(fine < coarse)


def bending(fe: platefem.PlateFE, length: float, width: float, count: int = 3) -> np.ndarray:
    """The cantilever's first `count` bending frequencies: modes whose free corners move
    alike (torsion moves them opposite)."""
    modes = platefem.modes(fe, 14)
    corners = fe.values(modes.vectors, np.array([length, length]), np.array([0.0, width]))
    alike = np.isclose(corners[:, 0], corners[:, 1], rtol=1e-3)
    return modes.frequency_hz[alike][:count]


def narrow_beam(length: float, width: float, sheet: platefem.Sheet) -> plate.Beam:
    """The clamped-free beam of the strip: EI = E w h^3 / 12 (a narrow beam's sides bend
    freely across, so no 1 - nu^2)."""
    rigidity = sheet.youngs_modulus * width * sheet.thickness**3 / 12.0
    return plate.Beam(length, rigidity, sheet.areal_mass * width, 0.0)


def test_at_nu_zero_the_cantilever_plate_is_the_beam():
    """With nu = 0 the beam's w(x) satisfies the plate's free-edge conditions exactly, so the
    plate is the beam at any width; the quintic elements reproduce it to 2e-8 (measured)."""
    L, w = 0.075, 0.015
    sheet = platefem.Sheet(0.003, 2.9e9, 0.0, 1180.0)
    fem = bending(cantilever(L, w, sheet, cells=8), L, w)
    beam = narrow_beam(L, w, sheet).frequencies(3, wet=False)
    np.testing.assert_allclose(fem, beam, rtol=1e-7)


def test_narrow_cantilever_tends_to_the_beam():
    """With nu = 0.2 the clamp holds the section flat across, stiffening a boundary layer as
    wide as the strip: the first frequency lies above the narrow beam's by 0.59 %, 0.33 %,
    0.20 % at L/w = 5, 10, 20 (measured): it falls with the width, toward the beam."""
    L = 0.075
    excess = []
    for aspect in (5, 10, 20):
        w = L / aspect
        fem = bending(cantilever(L, w, PMMA, cells=16), L, w)
        excess.append(fem / narrow_beam(L, w, PMMA).frequencies(3, wet=False) - 1.0)
    excess = np.array(excess)
    assert np.all(excess > 0.0)
    assert np.all(np.diff(excess, axis=0) < 0.0)
    assert np.all(excess[-1] < 0.0025)


@pytest.fixture(scope="module")
def held():
    fe = platefem.rod_held(FLEX.plate, cells=6)
    p = FLEX.plate
    return fe, platefem.modes(fe, 12, half=(p.half_width, 0.5 * p.span))


def test_the_rod_held_plate_moves_rigidly_without_strain_and_its_modes_are_symmetric(held):
    fe, modes = held
    r = fe.rigid
    assert np.abs(fe.stiffness @ r).max() <= 1e-12 * np.abs(fe.stiffness).max()
    held_dofs = np.setdiff1d(np.arange(fe.basis.N), fe.free)
    assert held_dofs.size > 0 and np.all(modes.vectors[held_dofs] == 0.0)
    # the mesh is its own mirror image: so is each mode, with its sign, to the eigensolver's
    # tolerance (measured 1e-7 of the mode's size; the first 8 are well apart in frequency)
    x, z = np.array([0.02, 0.05, 0.07]), np.array([0.004, 0.02, 0.011])
    w = fe.values(modes.vectors, x, z)
    for k, sym in enumerate(modes.symmetry[:8]):
        sx, sz = (1.0 if s == "S" else -1.0 for s in sym)
        tol = 1e-6 * np.abs(w[k]).max()
        np.testing.assert_allclose(fe.values(modes.vectors[:, k], -x, z)[0], sx * w[k], atol=tol)
        np.testing.assert_allclose(fe.values(modes.vectors[:, k], x, -z)[0], sz * w[k], atol=tol)
    # the rod drives the doubly symmetric bending; the paper's (B3) mode 2 (372 Hz) is a
    # twist, antisymmetric across: the rod at the centre does not drive it
    assert modes.symmetry[:4] == ("AS", "SS", "SA", "AA")


@pytest.fixture(scope="module")
def wet():
    return plate.WetPlate.of(FEM, WATER)


def test_the_water_is_symmetric_positive_and_lowers_every_frequency(wet):
    m = wet.added
    np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-12 * np.abs(m).max())
    assert np.linalg.eigvalsh(m).min() > 0.0
    f_wet, _ = wet.wet()
    assert np.all(f_wet < wet.dry.frequency_hz)
    # the rigid plate's added mass: 10.9 times its own (measured); a strip of width 2b in
    # unbounded water, rho pi b^2 per length, gives 11.1
    own = FEM.plate.density * FEM.plate.thickness * 2 * FEM.plate.half_width * FEM.plate.span
    assert 5.0 < m[0, 0] / own < 20.0


def test_the_forced_shape_resonates_at_the_wet_frequencies(wet):
    f_wet, _ = wet.wet()
    for f in f_wet[:2]:
        near = np.abs(wet.fe.nodal_values(wet.shape(f * (1 + 1e-7)))).max()
        off = np.abs(wet.fe.nodal_values(wet.shape(f * 1.2))).max()
        assert near > 1e5 * off


def test_the_forced_shape_moves_with_the_rod_and_scales_to_the_amplitude(wet):
    A, W, b = FEM.forcing.amplitude, FEM.plate.half_width, 0.5 * FEM.plate.span
    shape = wet.shape(90.0)
    assert wet.fe.values(shape, np.array([0.0]), np.array([0.0]))[0, 0] == pytest.approx(1.0)
    nodes = wet.fe.basis.mesh.p
    # evaluated at the nodes, the shape gives back its nodal values to the round-off of the
    # Argyris basis (3e-9, measured)
    assert np.abs(plate.deflection_xz(FEM, *nodes, water=WATER)).max() == pytest.approx(A, rel=1e-8)
    x, z = np.meshgrid(np.linspace(-W, W, 61), np.linspace(-b, b, 21))
    w = plate.deflection_xz(FEM, x, z, water=WATER)
    assert np.abs(w).max() <= A * (1 + 1e-8)
    np.testing.assert_allclose(w, w[:, ::-1], atol=1e-9 * A)
    line = np.linspace(0.0, W, 41)
    np.testing.assert_array_equal(
        plate.deflection(FEM, line, water=WATER),
        plate.deflection_xz(FEM, line, 0 * line, water=WATER),
    )


def test_show_lists_the_modes_and_the_drive_and_the_figure_draws(wet, tmp_path):
    data = show_data(FEM)
    modes = data["plate_fem_modes"]
    assert [m["mode"] for m in modes] == list(range(1, plate.FEM_MODES + 1))
    assert all(m["f_wet_hz"] < m["f_dry_hz"] for m in modes)
    drive = data["drive"]["plate_fem"]
    assert len(drive["nodal_lines"]["centreline_x_m"]) == 1  # between wet modes 1 and 2
    assert data["drive"]["shape"] == "fem"
    path = tmp_path / "plate.png"
    plots.save(plots.plate_shapes(plate.fem_shapes(FEM, WATER)), path)
    assert path.stat().st_size > 10_000


def test_the_solved_plate_is_kept_for_its_inputs(tmp_path, monkeypatch):
    """`WetPlate.of` with a path keeps the solved plate there, and reads it back for the same
    inputs: the plate is then found without the water (nothing solved: a solve needs it),
    equal to the solved one in every array and value. A kept plate of other inputs, or a
    damaged file, is not read: the plate is solved again and the file holds its digest."""
    path = RunFolder.of(FEM, tmp_path).plate_fem
    monkeypatch.setattr(plate, "_wet", {})  # the process's memo: each call below its own
    solved = plate.WetPlate.of(FEM, WATER, path)
    with np.load(path) as kept:
        assert str(kept["inputs_sha256"]) == plate.plate_inputs(FEM)
    monkeypatch.setattr(plate, "_wet", {})
    read = plate.WetPlate.of(FEM, None, path)
    np.testing.assert_array_equal(read.added, solved.added)
    np.testing.assert_array_equal(read.dry.vectors, solved.dry.vectors)
    np.testing.assert_array_equal(read.dry.frequency_hz, solved.dry.frequency_hz)
    assert read.dry.symmetry == solved.dry.symmetry
    assert (read.fe.mass != solved.fe.mass).nnz == 0 and np.all(read.fe.free == solved.fe.free)
    W, b = FEM.plate.half_width, 0.5 * FEM.plate.span
    x, z = np.linspace(-W, W, 7)[None, :], np.linspace(-b, b, 5)[:, None]
    shape = solved.shape(90.0)
    np.testing.assert_array_equal(read.fe.values(shape, x, z), solved.fe.values(shape, x, z))
    thicker = FEM.replace("plate", thickness=1.01 * FEM.plate.thickness)
    assert plate.plate_inputs(thicker) != plate.plate_inputs(FEM)
    monkeypatch.setattr(plate, "_wet", {})
    with pytest.raises(SceneError, match="needs the water's added mass"):
        plate.WetPlate.of(thicker, None, path)  # another plate's file: solved, not read
    path.write_bytes(path.read_bytes()[:1000])  # damaged
    monkeypatch.setattr(plate, "_wet", {})
    with pytest.raises(SceneError, match="needs the water's added mass"):
        plate.WetPlate.of(FEM, None, path)
    again = plate.WetPlate.of(FEM, WATER, path)  # solved again (ARPACK: not to the bit)
    with np.load(path) as kept:
        assert str(kept["inputs_sha256"]) == plate.plate_inputs(FEM)
    monkeypatch.setattr(plate, "_wet", {})
    np.testing.assert_array_equal(plate.WetPlate.of(FEM, None, path).added, again.added)


def test_a_second_show_reads_what_the_first_kept(tmp_path, monkeypatch):
    """`show` keeps its summary of the solved plate beside it: with the solved plate gone and
    the process's memo empty, a second `show` gives the same data without solving the plate
    (a solve would need the water and write the plate again). A summary of other inputs, or a
    damaged one, is made again from the plate."""
    folder = RunFolder.of(FEM, tmp_path)
    monkeypatch.setattr(plate, "_wet", {})
    first = show_data(FEM, folder)
    summary = folder.plate_fem.with_suffix(".json")
    assert summary.is_file()
    folder.plate_fem.unlink()
    monkeypatch.setattr(plate, "_wet", {})
    monkeypatch.setattr("pipeline.cli.plate_water", None)  # a solve would raise SceneError
    assert show_data(FEM, folder) == first
    assert not folder.plate_fem.exists()
    summary.write_text(summary.read_text()[:100])  # damaged: the plate is solved again
    with pytest.raises(SceneError, match="needs the water's added mass"):
        show_data(FEM, folder)
    other = FEM.replace("forcing", frequency=61.0)  # its own digest, though the same path
    with pytest.raises(SceneError, match="needs the water's added mass"):
        plate.shown(other, None, kept=folder.plate_fem)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"model": "shell"}, r"\[plate\] model = 'shell'; allowed: beam, fem"),
        ({"model": "fem", "rod_radius": 0.02}, r"rod_radius = 0.02 m; allowed: below half"),
        ({"rod_radius": 0.2}, r"rod_radius = 0.2 m is outside the allowed range"),
    ],
)
def test_bad_plate_model_keys_are_refused(changes, message):
    with pytest.raises(SceneError, match=message):
        FLEX.replace("plate", **changes)


def test_the_water_is_passed_in_not_registered():
    """The plate sits below the tiers: its FEM is told the water's added mass (the tier that
    `Wets`), and refuses to guess one."""
    with pytest.raises(SceneError, match=r"model = 'fem' needs the water's added mass"):
        plate.deflection(FEM, [0.0])
    assert not hasattr(plate, "register_water")


def test_a_rigid_plate_has_no_fem_model():
    with pytest.raises(SceneError, match=r"model = 'fem': a rigid plate does not bend"):
        load_scene("square-15hz").replace("plate", model="fem")


@pytest.mark.slow
def test_the_frequencies_converge_in_the_mesh_the_grid_and_the_modes():
    """The study plate-fem: the dry frequencies fall as the plate's mesh is
    refined (upper bounds); the wet ones rise as the potential grid is (the added mass of a
    coarse grid is too large: it resolves the escape past the plate's edges poorly); both
    by steps that shrink. Keeping 4, 6 or 8 modes moves the first wet frequency < 0.1 %."""
    rows = plate_fem.convergence(FEM, WATER)

    def series(name, key):
        return np.array([r[key] for r in rows if r["varied"] == plate_fem.NAMES[name]])

    for mode in (1, 2):
        dry = series("cells", f"f_dry_{mode}")
        assert np.all(np.diff(dry) < 0.0) and abs(dry[2] - dry[1]) < abs(dry[1] - dry[0])
        wet = series("grid", f"f_wet_{mode}")
        assert np.all(np.diff(wet) > 0.0) and abs(wet[2] - wet[1]) < abs(wet[1] - wet[0])
    first = series("count", "f_wet_1")
    assert np.ptp(first) < 1e-3 * first[-1]

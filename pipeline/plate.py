"""The plate's natural frequencies (paper Appendix B) and its shape at the drive.

The half plate is a cantilever of length W clamped at the drive rod. The paper takes the
coefficients lambda_k from a table for cantilever plates (Song 1986, a/W ~ 0.67) and the
added-mass coefficients xi_k from Yadykin et al. (2003). `[plate] model` chooses the shape a
flexible plate takes at the drive: "beam" (the half plate as a clamped-free beam, `Beam`) or
"fem" (the whole plate held by the rod, `pipeline.platefem`, in water: `WetPlate`); a measured
table (`deflection_x`, `deflection_w`) wins over both.
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline import __version__, archive
from pipeline.scene import Scene

if TYPE_CHECKING:  # the FEM loads scikit-fem and scipy: imported where it is used
    from pipeline import platefem

EPS = 2.0**-52  # float64's relative spacing
# The paper's coefficients, mode 1 and mode 2 (Appendix B).
PAPER_LAMBDA = (3.5, 9.5)
PAPER_XI = (1.5, 1.0)


@dataclass(frozen=True)
class PlateMode:
    mode: int
    f_dry_hz: float  # (B3)
    f_wet_hz: float  # (B6), with the added mass (B4)


def dry_frequency(scene: Scene, lam: float) -> float:
    """Eq. (B3): omega_k = lambda_k H_plate/(2 W^2) sqrt(E / (3 (1 - nu^2) rho)); returns f [Hz]."""
    p = scene.plate
    omega = (
        lam
        * p.thickness
        / (2.0 * p.half_width**2)
        * math.sqrt(p.youngs_modulus / (3.0 * (1.0 - p.poisson_ratio**2) * p.density))
    )
    return omega / (2.0 * math.pi)


def wet_frequency(scene: Scene, lam: float, xi: float) -> float:
    """Eq. (B6): (B3) with the added mass per unit area (xi/pi) rho_f W of (B4); f [Hz]."""
    p = scene.plate
    h = p.thickness
    areal_mass = p.density * h + xi / math.pi * scene.fluid.density * p.half_width
    omega = (
        lam
        * h
        / (2.0 * p.half_width**2)
        * math.sqrt(p.youngs_modulus * h / (3.0 * (1.0 - p.poisson_ratio**2) * areal_mass))
    )
    return omega / (2.0 * math.pi)


def paper_modes(scene: Scene) -> list[PlateMode]:
    """Modes 1 and 2 with the paper's lambda_k and xi_k."""
    return [
        PlateMode(k + 1, dry_frequency(scene, lam), wet_frequency(scene, lam, xi))
        for k, (lam, xi) in enumerate(zip(PAPER_LAMBDA, PAPER_XI, strict=True))
    ]


# --- the half plate as an Euler-Bernoulli cantilever (issue: flexible plates) -----------------


def cantilever_roots(count: int) -> list[float]:
    """The first roots lambda_k of cos(lambda) cosh(lambda) = -1 (clamped-free beam):
    1.8751, 4.6941, 7.8548, ...; omega_k = lambda_k^2 sqrt(EI / (m W^4)). Newton's method
    from (k + 1/2) pi, where cos vanishes (each root lies within 0.31 of it, f monotone
    between), to round-off: `show` then loads no scipy.optimize."""
    roots = []
    for k in range(count):
        lam = (k + 0.5) * math.pi
        for _ in range(50):
            f = math.cos(lam) * math.cosh(lam) + 1.0
            slope = math.cos(lam) * math.sinh(lam) - math.sin(lam) * math.cosh(lam)
            step = f / slope
            lam -= step
            if abs(step) <= 4 * EPS * lam:
                break
        roots.append(lam)
    return roots


@dataclass(frozen=True)
class Beam:
    """The half plate as a beam of length W clamped at the drive rod.

    EI = E a h^3 / (12 (1 - nu^2)) [N m^2], as (B2); mass per unit length m = rho a h [kg/m],
    plus the added mass m* = rho_f (xi/pi) W a of (B4) when wet.
    """

    length: float  # W [m]
    rigidity: float  # EI [N m^2]
    mass: float  # [kg/m]
    added_mass: float  # [kg/m]

    @classmethod
    def of(cls, scene: Scene, *, xi: float = PAPER_XI[0]) -> Beam:
        p = scene.plate
        rigidity = p.youngs_modulus * p.span * p.thickness**3 / (12.0 * (1.0 - p.poisson_ratio**2))
        added = scene.fluid.density * xi / math.pi * p.half_width * p.span
        return cls(p.half_width, rigidity, p.density * p.span * p.thickness, added)

    def frequencies(self, count: int = 3, *, wet: bool = True) -> list[float]:
        """Natural frequencies f_k [Hz] of the clamped-free beam."""
        m = self.mass + (self.added_mass if wet else 0.0)
        scale = math.sqrt(self.rigidity / (m * self.length**4)) / (2.0 * math.pi)
        return [lam**2 * scale for lam in cantilever_roots(count)]

    def forced_shape(self, x, frequency: float, *, wet: bool = True):
        """Steady deflection w(x) for a unit rod motion at the clamp, sin(2 pi f t) in phase.

        EI w'''' = m omega^2 w, w(0) = 1, w'(0) = 0, w''(W) = w'''(W) = 0 (free end), with
        w = c1 cos(bx) + c2 sin(bx) + c3 cosh(bx) + c4 sinh(bx), b^4 = m omega^2 / EI.
        Resonant where cos(bW) cosh(bW) = -1, the eigenvalues of `frequencies`.
        """
        import numpy as np

        m = self.mass + (self.added_mass if wet else 0.0)
        b = (m * (2.0 * math.pi * frequency) ** 2 / self.rigidity) ** 0.25
        L = b * self.length
        c, s, ch, sh = math.cos(L), math.sin(L), math.cosh(L), math.sinh(L)
        rows = np.array(
            [
                [1.0, 0.0, 1.0, 0.0],  # w(0) = 1
                [0.0, 1.0, 0.0, 1.0],  # w'(0) = 0 (divided by b)
                [-c, -s, ch, sh],  # w''(W) = 0 (divided by b^2)
                [s, -c, sh, ch],  # w'''(W) = 0 (divided by b^3)
            ]
        )
        coef = np.linalg.solve(rows, np.array([1.0, 0.0, 0.0, 0.0]))
        bx = b * np.asarray(x, float)
        return coef @ np.array([np.cos(bx), np.sin(bx), np.cosh(bx), np.sinh(bx)])


def deflection(
    scene: Scene,
    x,
    *,
    frequency: float | None = None,
    water: Water | None = None,
    kept: Path | None = None,
):
    """The plate's displacement amplitude along x [m]: rigid plates move as a whole (A), a
    flexible one takes its measured shape if the scene gives one, else its model's forced
    shape at the drive frequency (the beam's, or the plate FEM's on the centreline z = 0);
    scaled so that the largest displacement of the plate is A (the paper's definition of the
    amplitude). `water`: the added mass of the plate FEM (`WetPlate.build`); `kept`: where
    the solved plate FEM is kept (`WetPlate.of`)."""
    import numpy as np

    x = np.asarray(x, float)
    A = scene.forcing.amplitude
    if scene.plate.kind == "rigid":
        return np.full_like(x, A)
    if scene.plate.measured:  # a filmed plate: its shape at the drive frequency, as given
        w = np.asarray(scene.plate.deflection_w)
        return A * np.interp(np.abs(x), scene.plate.deflection_x, w) / w[np.argmax(np.abs(w))]
    f = scene.forcing.frequency if frequency is None else frequency
    if scene.plate.model == "fem":
        return WetPlate.of(scene, water, kept).deflection(x, np.zeros_like(x), f, A)
    beam = Beam.of(scene)
    dense = beam.forced_shape(np.linspace(0.0, beam.length, 2001), f)
    peak = dense[np.argmax(np.abs(dense))]
    return A * beam.forced_shape(x, f) / peak


def shape_nodes(
    scene: Scene, *, water: Water | None = None, kept: Path | None = None
) -> list[float]:
    """Positions x [m] along the half plate where the forced shape changes sign."""
    import numpy as np

    from pipeline.platefem import sign_changes

    x = np.linspace(0.0, scene.plate.half_width, 4001)
    return sign_changes(x, deflection(scene, x, water=water, kept=kept))


def deflection_xz(
    scene: Scene, x, z, *, frequency: float | None = None, water: Water | None = None
):
    """The plate's displacement amplitude [m] at the points (x, z) of the plate (broadcast
    together; x along the plate from its centre, z across it): the plate FEM's shape over
    the plate, else `deflection` along x, the same at every z. Points past an edge take the
    edge's value. Scaled as `deflection`."""
    import numpy as np

    x, z = np.asarray(x, float), np.asarray(z, float)
    p = scene.plate
    if p.kind == "flexible" and p.model == "fem" and not p.measured:
        f = scene.forcing.frequency if frequency is None else frequency
        return WetPlate.of(scene, water).deflection(x, z, f, scene.forcing.amplitude)
    # along x as `deflection` computes it (the same arithmetic on the same x), extruded
    w = deflection(scene, x.reshape(-1), frequency=frequency).reshape(x.shape)
    return np.broadcast_to(w, np.broadcast_shapes(x.shape, z.shape)).copy()


# --- the whole plate by finite elements, in water (docs/design.md, "The plate as a plate") ----

# The plate FEM's cells along the half-length W (across: the same spacing); docs/results/
# flexible.md measures the convergence. Here, not in platefem: `shown` names it unimported.
FEM_CELLS = 8
FEM_MODES = 6  # the plate's modes symmetric about x = 0 and z = 0 in the modal basis
# The water's added mass on plate shapes, (scene, shapes, **options) -> matrix [kg]: a flow
# solved in a layer above this one (the tier that `Wets`, `pipeline.tiers.water()`), so its
# callers pass it in.
Water = Callable[..., Any]
_wet: dict[tuple, WetPlate] = {}


@dataclass(frozen=True)
class WetPlate:
    """The plate FEM held by the rod (`platefem.rod_held`), its modes symmetric in x and z
    (the only ones a rod at the centre drives, and the ones the quarter tank holds) and the
    generalized added mass of the water over (rigid translation, mode 1, ..., mode n)."""

    fe: platefem.PlateFE
    dry: platefem.Modes
    added: Any  # [kg], (n + 1) x (n + 1)

    @classmethod
    def of(cls, scene: Scene, water: Water | None, kept: Path | None = None) -> WetPlate:
        """Cached per plate, gap, tank and water: the added mass costs n + 1 3D solves. With
        `kept` (the run folder's `RunFolder.plate_fem`) the plate is also kept on disk, solved
        once for its inputs (`kept_plate`)."""
        key = (scene.plate, scene.gap, scene.tank, scene.fluid, water, kept)
        if key not in _wet:
            _wet[key] = cls.build(scene, water) if kept is None else kept_plate(scene, water, kept)
        return _wet[key]

    @classmethod
    def build(
        cls,
        scene: Scene,
        water: Water | None,
        *,
        cells: int | None = None,
        count: int = FEM_MODES,
        options: dict[str, Any] | None = None,
    ) -> WetPlate:
        """The plate on `cells` along W (None: `platefem.DEFAULT_CELLS`) with `count` modes in
        `water` (its added mass); `options`: the added mass's (its grid,
        `cells_per_half_width`)."""
        import numpy as np

        from pipeline import platefem
        from pipeline.errors import SceneError

        if water is None:
            raise SceneError(
                f"scene {scene.name!r}: [plate] model = 'fem' needs the water's added mass of "
                "the 3D potential flow; pass `water` (`pipeline.tiers.water()`)"
            )
        p = scene.plate
        fe = platefem.rod_held(p, cells=cells or FEM_CELLS)
        every = platefem.modes(fe, 4 * count + 4, half=(p.half_width, 0.5 * p.span))
        both = np.array([s == "SS" for s in every.symmetry])
        dry = every.select(both & (np.cumsum(both) <= count))
        shapes = np.column_stack([fe.rigid, dry.vectors])

        def on_plate(x, z):
            """The shapes at the cells (x, z) over the plate, 0 past it (evaluated there only)."""
            x, z = np.broadcast_arrays(x, z)
            inside = (x <= p.half_width) & (z <= 0.5 * p.span)
            out = np.zeros((shapes.shape[1], *x.shape))
            out[:, inside] = fe.values(shapes, x[inside], z[inside])
            return out

        return cls(fe, dry, water(scene, on_plate, **(options or {})))

    def wet(self):
        """Wet frequencies [Hz] and shapes (dofs) of the held plate."""
        from pipeline import platefem

        return platefem.wet_modes(self.dry, self.added)

    def shape(self, frequency: float):
        """The forced shape (dofs) of a unit rod motion at `frequency` [Hz]."""
        from pipeline import platefem

        return platefem.forced_response(self.fe, self.dry, frequency, self.added)

    def deflection(self, x, z, frequency: float, amplitude: float):
        """The forced shape at (x, z) [m], its largest displacement `amplitude` [m]."""
        import numpy as np

        p = self.fe.basis.mesh.p
        W, b = p[0].max(), p[1].max()
        shape = self.shape(frequency)
        nodal = self.fe.nodal_values(shape)
        peak = nodal[np.argmax(np.abs(nodal))]
        x, z = np.broadcast_arrays(np.minimum(np.abs(x), W), np.minimum(np.abs(z), b))
        return amplitude * self.fe.values(shape, x, z)[0] / peak


# --- the solved plate kept in the run folder ---------------------------------------------
# A kept plate holds what a solve makes (the matrices, the dry modes, the water's added mass);
# its mesh is made again (it costs nothing), with a basis that only reads values.


def plate_inputs(scene: Scene) -> str:
    """What `WetPlate.of` solves the plate from, as one SHA-256: the scene's plate, gap, tank
    and fluid values, the FEM's defaults (its mesh and modes kept) and the package version
    (the code, the water's added mass included: the tier that `Wets`)."""

    data = scene.to_dict()
    parts = {name: data[name] for name in ("plate", "gap", "tank", "fluid")}
    parts |= {"cells": FEM_CELLS, "modes": FEM_MODES, "version": __version__}
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def kept_plate(scene: Scene, water: Water | None, path: Path) -> WetPlate:
    """The plate kept at `path` when it was solved from the inputs `plate_inputs` names;
    else (none there, another plate's, damaged) the plate solved again and kept there,
    written through a temporary file and a rename (a crash leaves the old file)."""
    import numpy as np

    digest = plate_inputs(scene)
    found = read_plate(scene, path, digest)
    if found is not None:
        return found
    solved = WetPlate.build(scene, water)
    arrays = {
        **solved.fe.arrays(),
        "frequency_hz": solved.dry.frequency_hz,
        "vectors": solved.dry.vectors,
        "symmetry": np.array(solved.dry.symmetry, dtype=str),
        "added": np.asarray(solved.added, float),
        "inputs_sha256": np.array(digest),
    }
    with archive.replacing(path) as tmp, open(tmp, "wb") as out:
        np.savez(out, **arrays)
    return solved


def read_plate(scene: Scene, path: Path, digest: str) -> WetPlate | None:
    """The plate kept at `path` if the file is sound and holds the plate of the inputs
    `digest`; None otherwise."""
    import numpy as np

    from pipeline import platefem

    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["inputs_sha256"]) != digest:
                return None
            arrays = {name: data[name] for name in data.files}
        fe = platefem.PlateFE.from_arrays(platefem.rod_mesh(scene.plate, cells=FEM_CELLS), arrays)
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    symmetry = tuple(str(s) for s in arrays["symmetry"])
    dry = platefem.Modes(arrays["frequency_hz"], arrays["vectors"], symmetry)
    return WetPlate(fe, dry, arrays["added"])


def fem_modes(
    scene: Scene, water: Water | None, *, kept: Path | None = None
) -> list[dict[str, Any]]:
    """The rod-driven modes (symmetric in x and z): dry and wet frequencies [Hz], and where
    the wet mode's nodal lines cross the quarter plate's sides (`platefem.nodal_lines`)."""
    from pipeline import platefem

    wet_plate = WetPlate.of(scene, water, kept)
    f_wet, shapes = wet_plate.wet()
    lines = platefem.nodal_lines(wet_plate.fe, shapes, scene.plate)
    return [
        {"mode": k + 1, "f_dry_hz": float(f_dry), "f_wet_hz": float(f_wet[k]), "nodal_lines": line}
        for k, (f_dry, line) in enumerate(zip(wet_plate.dry.frequency_hz, lines, strict=True))
    ]


def fem_drive(
    scene: Scene,
    water: Water | None,
    frequency: float | None = None,
    *,
    kept: Path | None = None,
) -> dict[str, Any]:
    """The forced shape at the drive: its nodal lines and the rod's motion against the
    largest displacement of the plate (the amplitude A) [-]."""
    import numpy as np

    from pipeline import platefem

    wet_plate = WetPlate.of(scene, water, kept)
    f = scene.forcing.frequency if frequency is None else frequency
    shape = wet_plate.shape(f)
    nodal = wet_plate.fe.nodal_values(shape)
    return {
        "frequency_hz": f,
        "rod_to_amplitude": float(1.0 / np.max(np.abs(nodal))),
        "nodal_lines": platefem.nodal_lines(wet_plate.fe, shape, scene.plate)[0],
    }


def shown(scene: Scene, water: Water | None, *, kept: Path | None = None) -> dict[str, Any]:
    """What `show` says of a flexible plate's solved shape: the forced shape's nodes along x,
    and for a plate with a material its FEM's wet modes and drive (`fem_modes`, `fem_drive`).
    With `kept` the summary is kept beside the solved plate (.json) for the inputs and the
    forcing it was made from: a second `show` reads it and imports no FEM (the FEM's import
    and its basis cost more than a second, measured in `show flexible-60hz`)."""
    inputs = {"plate": plate_inputs(scene), "forcing": scene.to_dict()["forcing"]}
    digest = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()
    path = None if kept is None else kept.with_suffix(".json")
    if path is not None:
        try:
            found = json.loads(path.read_text())
            if found["inputs_sha256"] == digest:
                return found["shown"]
        except (OSError, ValueError, KeyError, TypeError):
            pass  # none there, another plate's, damaged: made again below
    out: dict[str, Any] = {"shape_nodes_m": shape_nodes(scene, water=water, kept=kept)}
    if scene.plate.has_material:
        out["plate_fem_modes"] = fem_modes(scene, water, kept=kept)  # held by the rod, wet
        out["plate_fem_drive"] = fem_drive(scene, water, kept=kept)
    if path is not None:
        with archive.replacing(path) as tmp:
            tmp.write_text(json.dumps({"inputs_sha256": digest, "shown": out}))
    return out


def fem_shapes(
    scene: Scene,
    water: Water | None,
    frequencies: tuple[float, ...] = (30.0, 60.0, 90.0),
    *,
    count=3,
    kept: Path | None = None,
):
    """The figure's data (`plots.plate_shapes`): the first `count` wet rod-driven modes and
    the forced shapes at `frequencies` [Hz] over the whole plate, each scaled to a largest
    |w| of 1 [-]."""
    import numpy as np
    import xarray as xr

    from pipeline.archive import cf

    wet_plate = WetPlate.of(scene, water, kept)
    p = scene.plate
    x = np.linspace(-p.half_width, p.half_width, 121)
    z = np.linspace(-0.5 * p.span, 0.5 * p.span, 41)
    f_wet, modes = wet_plate.wet()
    forced = [wet_plate.shape(f) for f in frequencies]
    w = wet_plate.fe.values(np.column_stack([*modes[:, :count].T, *forced]), x[None, :], z[:, None])
    flat = w.reshape(len(w), -1)
    w = w / flat[np.arange(len(w)), np.abs(flat).argmax(axis=1)][:, None, None]
    return xr.Dataset(
        {
            "w_mode": (("mode", "z", "x"), w[:count], cf("1", "wet mode shape")),
            "w_forced": (
                ("frequency", "z", "x"),
                w[count:],
                cf("1", "forced shape of the rod's motion, largest |w| 1"),
            ),
            "f_wet_hz": ("mode", f_wet[:count], cf("Hz", "wet natural frequency")),
            "f_dry_hz": ("mode", wet_plate.dry.frequency_hz[:count], cf("Hz", "dry")),
        },
        coords={
            "mode": ("mode", np.arange(1, count + 1)),
            "frequency": ("frequency", np.asarray(frequencies, float), cf("Hz", "drive")),
            "x": ("x", x, cf("m", "along the plate from its centre")),
            "z": ("z", z, cf("m", "across the plate from its centre")),
        },
        attrs={"scene_name": scene.name, "rod_radius_m": p.rod_radius},
    )

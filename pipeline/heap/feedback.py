"""The heap's feedback on the bed pressure (DESIGN section 11): the pressure recomputed on the
grown bed, quasi-statically (the heap grows over hundreds of cycles, the flow settles in a few).

`Coupled` wraps a grid stepper (a slice's or the plan view's): before a step from h, if
max|h - h_ref| >= `change` [W] since the bed pressure was last computed (h_ref, first the flat
bed), it recomputes the model on the bed grown to h (`refresh`) and steps on with it. The
interval is thus set by the change in h, not by time; `updates` keeps the t~ of each
recomputation.

`surface_fit` is the field the heap model reads on a grown bed: the harmonic field with the
flat bed's modes (a slice's g = sum_n c_n cos(k_n x~) Y_n(y~), the plan view's
sum_q c_q cos(kx_q x~) cos(kz_q z~) Y_q(y~); Laplace's equation in the bed, no flux through
its floor) whose trace on the grown surface y~ = h~ is the new surface pressure, g = p_s/P0
there, by least squares; the mean (Y = 1) is fitted and left out, as on a flat bed, which it
reproduces exactly there.

`grown_field` solves the flow again on the grown bed, for the tiers that can: the potential
tiers (`potential.solve` with the cells below the heap taken out, `potential3d.solve` with its
cells shaved at the bed's height, both with `bed_height`; the eroded bed, h < 0, is held at
y = 0, where their grids start), and the CFD
on its flat mesh with the points lifted onto the grown bed, eroded parts too
(`tiers.foam.on_grown_bed`, `foam.bedmesh`), up to GAP_KEPT of the plate's lowest position.
(2.1) and the paper's forms are closed forms of a flat bed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from pipeline import theory
from pipeline.bed import BedPressure, ModalField, PlanField, bilinear, uniform_samples
from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.model import Balance
from pipeline.heap.stepper import StepByStep, Wrapped
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene
from pipeline.tiers import foam, potential, potential3d

Field = ModalField | PlanField


def _single_modes(like: Field) -> list[Field]:
    """Each of `like`'s modes alone, with coefficient 1."""
    one = np.ones(1)
    if isinstance(like, PlanField):
        return [
            replace(like, kx=like.kx[q : q + 1], kz=like.kz[q : q + 1], coefficients=one)
            for q in range(like.kx.size)
        ]
    return [
        replace(like, wavenumbers=like.wavenumbers[q : q + 1], coefficients=one)
        for q in range(like.wavenumbers.size)
    ]


def surface_fit(
    like: Field, where: tuple[ArrayLike, ...], height: ArrayLike, g: ArrayLike
) -> Field:
    """The field with `like`'s modes and depth whose values at (where, height~) fit g [-]:
    `where` is (x~,) for a slice's `ModalField`, (x~, z~) for a `PlanField` (a tensor grid
    (1, n) and (m, 1) is read fastest); they, height and g broadcast to g's shape."""
    where = tuple(np.asarray(v, float) for v in where)
    height, g = np.asarray(height, float), np.asarray(g, float)
    needed = 2 if isinstance(like, PlanField) else 1
    if len(where) != needed:
        raise OptionError(
            f"a {type(like).__name__} is read at {needed} coordinate(s) and the height"
        )
    if np.broadcast_shapes(*(v.shape for v in where), height.shape, g.shape) != g.shape:
        shapes = ", ".join(str(v.shape) for v in (*where, height, g))
        raise OptionError(f"coordinates, height, g: must broadcast to g's shape; got {shapes}")
    modes = [np.broadcast_to(m(*where, height), g.shape).ravel() for m in _single_modes(like)]
    basis = np.column_stack([np.ones(g.size), *modes])
    coef, *_ = np.linalg.lstsq(basis, g.ravel(), rcond=None)
    return replace(like, coefficients=coef[1:])


@dataclass
class Coupled(Wrapped):
    """The inner grid stepper with its model recomputed on the grown bed (module docstring)."""

    inner: StepByStep
    refresh: Callable[[Array], Balance | None]
    change: float  # [W]
    reference: Array | None = None
    updates: list[float] = field(default_factory=list)

    def advance(self, t: float, h: Array, dt: float) -> Array:
        if self.reference is None:
            self.reference = h
        elif float(np.max(np.abs(h - self.reference))) >= self.change:
            model = self.refresh(h)
            if model is not None:  # None: the last field holds (`_on_cfd`)
                self.inner.model = model
                self.reference = h
                self.updates.append(t)
        return self.inner.advance(t, h, dt)

    def _step(self, h: Array, dt: float) -> Array:
        return self.inner._step(h, dt)


# the heap's heights h~ -> the field on the bed grown to them (None: the last one holds)
Grown = Callable[[Array], Field | None]
GAP_KEPT = 0.85  # the largest share of H - A, the plate's lowest, a grown bed's CFD ran to


def _bed_height(grid: tuple[Array, ...], h: Array, W: float) -> Callable[..., Array]:
    """The heap's heights h~ on its cell centres `grid` [W] as a tier's `bed_height` [m]: x ->
    h in a slice (linear), (x, z) -> h in plan view (bilinear, h~ indexed [z, x])."""
    if len(grid) == 1:
        (x,) = grid
        return lambda xm: W * np.interp(xm / W, x, h)
    x, z = grid
    return lambda xm, zm: W * bilinear((z, x), h, (zm / W, xm / W))


def _on_slice(
    scene: Scene, bed: BedPressure, like: Field, grid: tuple[Array, ...], folder: RunFolder
) -> Grown:
    """The 2D potential tier on the grown bed, at its archive's resolution."""
    W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
    cells = int(bed.attrs["cells_per_half_width"])

    def grown(h: Array) -> Field:
        height = _bed_height(grid, np.maximum(h, 0.0), W)
        sol = potential.solve(scene, cells_per_half_width=cells, bed_height=height)
        return surface_fit(like, (sol.x / W,), sol.floor / W, _suction(scene, sol.p_s) / P0)

    return grown


def _on_plan(
    scene: Scene, bed: BedPressure, like: Field, grid: tuple[Array, ...], folder: RunFolder
) -> Grown:
    """The 3D potential tier on the grown bed h~[z, x], at its archive's resolution; its
    graded surface samples resampled linearly on the uniform grid of SAMPLES_PER_MODE
    samples per mode before the fit, as a flat bed's extension is (`BedPressure.extension`),
    and fitted at the bed's own height there (the resampled p_s is the bed's pressure at
    the sample, where the bed's height is known, not interpolated)."""
    assert isinstance(like, PlanField) and bed.breadth is not None
    W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
    cells = int(bed.attrs["cells_per_half_width"])
    modes = round(float(np.max(like.kx)) * like.length / np.pi)
    modes_z = round(float(np.max(like.kz)) * like.breadth / np.pi)
    xu, zu = uniform_samples(bed.length, modes), uniform_samples(bed.breadth, modes_z)

    def grown(h: Array) -> Field:
        height = _bed_height(grid, np.maximum(h, 0.0), W)
        sol = potential3d.solve(scene, cells_per_half_width=cells, bed_height=height)
        on = (zu[:, None], xu[None, :])
        g = bilinear((sol.z, sol.x), _suction(scene, sol.p_s), on) / P0
        floor = height(xu[None, :], zu[:, None]) / W
        return surface_fit(like, (xu[None, :] / W, zu[:, None] / W), floor, g)

    return grown


def _on_cfd(
    scene: Scene, bed: BedPressure, like: Field, grid: tuple[Array, ...], folder: RunFolder
) -> Grown:
    """The CFD of `bed`'s tier on the grown bed (`tiers.foam.on_grown_bed`: its case in the
    run folder, the flat mesh's points lifted onto the heap), at the scene's mesh level; its
    p_s fitted on the grown surface where it was read. Past GAP_KEPT of the plate's lowest
    position the last field holds (None): the moving mesh would close the gap."""
    W, P0 = scene.plate.half_width, theory.pressure_amplitude(scene)
    lowest = (scene.gap.height - scene.forcing.amplitude) / W

    def grown(h: Array) -> Field | None:
        if float(np.max(h)) > GAP_KEPT * lowest:
            return None
        height = _bed_height(grid, h, W)
        run = foam.on_grown_bed(scene, folder, height, dims=bed.dims)
        # where p_s was read [m]: the surface line (x,), or the grid (x (1, n), z (m, 1))
        at = (run.x,) if run.z is None else (run.x[None, :], run.z[:, None])
        where = tuple(v / W for v in at)
        return surface_fit(like, where, height(*at) / W, _suction(scene, run.p_s) / P0)

    return grown


def _suction(scene: Scene, p_s: Array) -> Array:
    """The surface pressure the heap's field fits: |p_s| under a bending plate, whose bed
    fails in each part under its own suction (as `heap.run.bed_field` rectifies it)."""
    return np.abs(p_s) if scene.plate.kind == "flexible" else p_s


# The tiers whose flow is solved again on the grown bed: name -> (dimensions, builder); a
# builder takes (scene, bed, like, grid, run folder), the folder the CFD keeps its case in.
FED_BACK: dict[str, tuple[int, Callable[..., Grown]]] = {
    potential.Potential.name: (2, _on_slice),
    potential3d.Potential3D.name: (3, _on_plan),
    foam.Foam.name: (2, _on_cfd),
    foam.Foam3D.name: (3, _on_cfd),
}


def grown_field(
    scene: Scene,
    bed: BedPressure,
    like: Field,
    grid: tuple[Array, ...],
    folder: RunFolder | None = None,
) -> Grown:
    """h~ -> the field on the bed grown to h~ (module docstring); `like` is the flat bed's
    field, `grid` the heap's cell centres (x~,) or (x~, z~) [W], `folder` the run folder the
    CFD keeps its grown case in (the scene's under ./runs if None)."""
    folder = RunFolder.of(scene) if folder is None else folder
    dims, build = FED_BACK.get(bed.tier, (0, None))
    if build is None or dims != bed.dims or not isinstance(like, ModalField | PlanField):
        allowed = ", ".join(FED_BACK)
        raise OptionError(
            f"[heap] feedback = 'on' with the bed pressure of {bed.tier!r} ({bed.dims}D): "
            f"allowed tiers: {allowed}, the flows solved again on the grown bed ((2.1) and "
            "the paper's forms are a flat bed's closed forms)"
        )
    return build(scene, bed, like, grid, folder)

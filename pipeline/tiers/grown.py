"""What the tiers that solve their flow again on a grown bed share (`FeedsBack`, docs/design.md,
"Past the repose slope"): the heap's heights as a tier's `bed_height`, the suction the heap's
field fits, and `surface_fit`, the field the heap model reads on a grown bed.

`surface_fit`: the harmonic field with the flat bed's modes (a slice's g = sum_n c_n
cos(k_n x~) Y_n(y~), the plan view's sum_q c_q cos(kx_q x~) cos(kz_q z~) Y_q(y~); Laplace's
equation in the bed, no flux through its floor) whose trace on the grown surface y~ = h~ is
the new surface pressure, g = p_s/P0 there, by least squares; the mean (Y = 1) is fitted and
left out, as on a flat bed, which it reproduces exactly there.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from pipeline.bed import Array, ModalField, PlanField, bilinear
from pipeline.errors import OptionError
from pipeline.scene import Scene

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


def bed_height(grid: tuple[Array, ...], h: Array, W: float) -> Callable[..., Array]:
    """The heap's heights h~ on its cell centres `grid` [W] as a tier's `bed_height` [m]: x ->
    h in a slice (linear), (x, z) -> h in plan view (bilinear, h~ indexed [z, x])."""
    if len(grid) == 1:
        (x,) = grid
        return lambda xm: W * np.interp(xm / W, x, h)
    x, z = grid
    return lambda xm, zm: W * bilinear((z, x), h, (zm / W, xm / W))


def suction(scene: Scene, p_s: Array) -> Array:
    """The surface pressure the heap's field fits: |p_s| under a bending plate, whose bed
    fails in each part under its own suction (as `heap.problem` rectifies its bed field)."""
    return np.abs(p_s) if scene.plate.kind == "flexible" else p_s

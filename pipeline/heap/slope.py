"""The slope of the discrete heap surface: one measure for the repose rule, the archive's
`slope_max` and the avalanche step, in a slice and in plan view.

Heights h are cell-centred (a slice: h[x]; plan view: h[z, x]), spacings d_a along each axis
a. At each interior face normal to a the surface gradient is g = (g_n, g_t): g_n = (h_R -
h_L)/d_a across the face, g_t the mean of the two cells' central differences along the other
axis (none in a slice; mirrored walls). The slope is |g| at the steepest face.

Why the face and not the cell centre: the face gradient is what the avalanche flux acts on and
holds at tan(repose) (`avalanche.py`), so the slope the run reports is the slope it controls.
Cell-centred differences are no other measure of the same thing: inside they average the two
faces beside a cell (in a slice never steeper than the face measure), but at a wall they are
one-sided extrapolations, and where the surface has a kink (the cone's tip at the symmetry
corner) they read what no face carries (measured on square-15hz in plan view: 1.34 S at the
corner cell while every face stayed within S (1 + 5.3e-6)). Both are second-order in a
smooth region, so the first regime's onset moves by O(dx^2) between them.
"""

from __future__ import annotations

import numpy as np

from pipeline.heap.field import Array


def _cut(axis: int, start: int | None, stop: int | None, ndim: int) -> tuple[slice, ...]:
    index = [slice(None)] * ndim
    index[axis] = slice(start, stop)
    return tuple(index)


def _central(h: Array, axis: int, d: float) -> Array:
    """Central differences along `axis`, mirrored walls (one-sided half-differences there)."""
    ghost = np.concatenate([np.take(h, [0], axis), h, np.take(h, [-1], axis)], axis=axis)
    return (ghost[_cut(axis, 2, None, h.ndim)] - ghost[_cut(axis, None, -2, h.ndim)]) / (2 * d)


def face_gradients(h: Array, spacing: tuple[float, ...]) -> list[tuple[Array, Array]]:
    """For each axis a of h: (g_n, g_t) at its interior faces; g_t is zero in a slice."""
    out = []
    for axis, d in enumerate(spacing):
        normal = np.diff(h, axis=axis) / d
        tangent = np.zeros_like(normal)
        for other, e in enumerate(spacing):
            if other != axis:
                c = _central(h, other, e)
                tangent = 0.5 * (c[_cut(axis, 1, None, h.ndim)] + c[_cut(axis, None, -1, h.ndim)])
        out.append((normal, tangent))
    return out


def steepest_face_slope(h: Array, spacing: tuple[float, ...]) -> float:
    """max |g| over the interior faces [-] (h and the spacings in W)."""
    return max(float(np.max(np.hypot(n, t))) for n, t in face_gradients(h, spacing))

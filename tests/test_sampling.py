"""The bed sets from the probed cells (pipeline.foam.sampling), on a field known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.foam.case import case_parameters
from pipeline.foam.sampling import (
    COLUMN,
    GRID,
    LINES,
    SURFACE,
    cell_axes,
    grid_axes,
    linear_weights,
    probe_locations,
    sampled_sets,
)
from pipeline.scene import load_scene


def _bed_field(p):
    """cos(kx x) cos(kz z) cosh(k (y + D)) / cosh(k D), k^2 = kx^2 + kz^2: harmonic, even about
    x = 0, L, z = 0, Z and the floor y = -D, as the bed's pressure is; |f| <= 1 in the bed."""
    L, D = p["tankHalfWidth"], p["bedDepth"]
    kx = math.pi / L
    kz = math.pi / p["tankHalfSpan"] if "tankHalfSpan" in p else 0.0
    k = math.hypot(kx, kz)

    def f(x, y, z):
        return np.cos(kx * x) * np.cos(kz * z) * np.cosh(k * (y + D)) / math.cosh(k * D)

    return f, kx, kz, k


def _bounds(p, kx, kz, k):
    """Bounds of the interpolation error on the surface (and the grid) and down the bed.
    Linear between nodes y0 < y1, |e| <= (y - y0)(y1 - y)/2 max|f''| <= h^2/8 max|f''|: across
    the surface (the bed's top centre to the water's first, |f_yy| <= k^2 e^{k h} there), down
    the bed over its widest interval (the mirrored one at the floor included) plus the
    surface's error at its end, and along x and z over theirs (mirrored ones included), with
    |f_xx| <= kx^2 and |f_zz| <= kz^2. The weights are positive and sum to one, so the errors
    of successive directions add."""
    axes = cell_axes(p)
    D = p["bedDepth"]
    below, above = -axes.y[-2], axes.y[-1]
    along = 0.0
    for nodes, end, kk in ((axes.x, p["tankHalfWidth"], kx), (axes.z, p.get("tankHalfSpan"), kz)):
        if nodes.size > 1:
            h = np.max(np.diff(np.concatenate([[-nodes[0]], nodes, [2 * end - nodes[-1]]])))
            along += (kk * h) ** 2 / 8
    surface = below * above / 2 * k**2 * math.exp(k * above) + along
    y = np.concatenate([[-2 * D - axes.y[0]], axes.y[:-1], [0.0]])
    down = np.max(np.diff(y)) ** 2 / 8 * k**2 + surface + along
    return surface, down


@pytest.mark.parametrize("dims", [2, 3])
def test_the_sets_carry_a_smooth_bed_field_to_their_points(dims):
    p = case_parameters(load_scene("square-15hz"), "coarse", dims=dims)
    f, kx, kz, k = _bed_field(p)
    q = probe_locations(p)
    sets = sampled_sets(p, np.array([0.0]), f(*q.T)[None])
    z0 = p["sampleZ"] if dims == 3 else p["zMid"]
    x = np.linspace(p["sampleXStart"], p["sampleXEnd"], p["nSampleX"])
    expected = {SURFACE: f(x, 0.0, z0), COLUMN: f(p["sampleXStart"], sets[COLUMN].coord, z0)}
    for n, name in enumerate(LINES, start=1):
        expected[name] = f(x, p[f"bedLineY{n}"], z0)
    if dims == 3:
        gx, gz = grid_axes(p)
        expected[GRID] = f(gx[None, :], 0.0, gz[:, None]).ravel()
    surface, down = _bounds(p, kx, kz, k)
    for name, values in expected.items():
        error = np.max(np.abs(sets[name].p[0] - values))
        assert error < (surface if name in (SURFACE, GRID) else down), name


def test_interpolation_is_exact_for_lines_and_even_about_a_mirror():
    nodes = np.array([0.1, 0.3, 0.7, 1.2, 1.4])
    targets = np.array([0.2, 0.5, 1.3])
    line = linear_weights(nodes, targets) @ (3 * nodes - 1)
    assert np.allclose(line, 3 * targets - 1, rtol=0, atol=1e-12)
    ends = linear_weights(nodes, [0.0, 0.05, 1.45, 1.5], mirror=(0.0, 1.5)) @ nodes
    assert ends.tolist() == [0.1, 0.1, 1.4, 1.4]  # the end nodes' values hold to the mirrors
    assert np.allclose(linear_weights(nodes, targets).sum(axis=1), 1.0, rtol=0, atol=1e-15)

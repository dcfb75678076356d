"""Counting heaps: the local maxima of a heap profile on the half domain 0 <= x~ <= L~."""

from __future__ import annotations

import numpy as np

from pipeline.heap.field import Array

PROMINENCE = 0.1  # a heap rises at least this fraction of the tallest above its surroundings


def _walk(h: Array, i: int, step: int) -> tuple[float | None, bool]:
    """The lowest h walking from peak i in direction `step` until a higher point or the end,
    and whether the walk reached the end (a wall)."""
    lowest = None
    k = i + step
    while 0 <= k < h.size and h[k] <= h[i]:
        lowest = h[k] if lowest is None else min(lowest, h[k])
        k += step
    return lowest, not 0 <= k < h.size


def heap_peaks(x: Array, h: Array) -> list[float]:
    """Positions x~ of the heaps (0 for a heap on the centre line).

    A heap is a local maximum above zero whose prominence, its height above the higher of the
    lowest points on either side before a higher point, is at least PROMINENCE of the tallest.
    The symmetry plane mirrors the profile: a maximum off the centre that nothing higher
    separates from its mirror image, across a dip shallower than PROMINENCE, is one heap on
    the centre line (a flat-topped heap, not two).
    """
    h = np.asarray(h, float)
    tallest = float(np.max(h))
    if tallest <= 0:
        return []
    threshold = PROMINENCE * tallest
    padded = np.concatenate([[h[1]], h, [h[-2]]])  # mirror: no-flux walls at both ends
    is_peak = (padded[1:-1] > padded[:-2]) & (padded[1:-1] >= padded[2:])
    peaks: list[float] = []
    for i in np.nonzero(is_peak)[0]:
        (left, to_centre), (right, _) = _walk(h, i, -1), _walk(h, i, +1)
        if h[i] <= 0:
            continue
        if i == 0 or (to_centre and h[i] - left < threshold):
            base = right if right is not None else float(np.min(h))
            if h[i] - base >= threshold and 0.0 not in peaks:
                peaks.append(0.0)
            continue
        bases = [b for b in (left, right) if b is not None]
        if bases and h[i] - max(bases) >= threshold:
            peaks.append(float(x[i]))
    return peaks


def heap_count(peaks: list[float], *, under: float = 1.0) -> int:
    """Heaps beneath the whole plate (|x~| <= under, the plate's half-width in W), as the
    experiments count them: one on the centre line once, every other one twice (mirror)."""
    return sum(1 if p == 0.0 else 2 for p in peaks if p <= under)

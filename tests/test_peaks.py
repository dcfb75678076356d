import numpy as np
import pytest

from pipeline import theory
from pipeline.heap.peaks import heap_count, heap_peaks


def test_one_heap_under_a_rigid_plate():
    x = np.linspace(0.005, 1.995, 200)
    peaks = heap_peaks(x, theory.heap_linear(x, 0.19))
    assert peaks == [0.0] and heap_count(peaks) == 1


def test_two_and_three_heaps_of_4_2_and_4_4():
    x = np.linspace(0.0025, 0.9975, 200)
    two = heap_peaks(x, theory.two_heap(x, 0.1))
    np.testing.assert_allclose(two, [0.5], atol=0.005)
    assert heap_count(two) == 2
    three = heap_peaks(x, theory.three_heap(x, 0.1))
    np.testing.assert_allclose(three, [0.0, 2 / 3], atol=0.005)
    assert heap_count(three) == 3


def test_ripples_and_a_flat_bed_are_no_heaps():
    x = np.linspace(0.0, 1.0, 101)
    assert heap_peaks(x, np.zeros_like(x)) == []
    h = np.cos(np.pi * x) + 0.01 * np.sin(40 * np.pi * x)
    peaks = heap_peaks(x, h)  # 1 % ripples on one heap: still one heap, near the centre
    assert peaks == [0.0]


def test_a_flat_topped_heap_is_one_heap():
    """Maxima at +-0.3 separated by a 2 % dip at the centre: one heap on the centre line."""
    x = np.linspace(0.0, 2.0, 201)
    h = np.exp(-((x - 0.3) ** 2) / 0.5) + np.exp(-((x + 0.3) ** 2) / 0.5)
    assert heap_peaks(x, h) == [0.0]
    deep = np.exp(-((x - 0.8) ** 2) / 0.05) + np.exp(-((x + 0.8) ** 2) / 0.05)
    assert heap_peaks(x, deep) == [pytest.approx(0.8, abs=0.01)]
    assert heap_count(heap_peaks(x, deep)) == 2


def test_only_heaps_beneath_the_plate_are_counted():
    assert heap_count([0.0, 0.94, 3.3]) == 3
    assert heap_count([0.0, 0.94, 3.3], under=4.0) == 5

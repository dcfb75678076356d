"""Tiers `two-plates` and `three-plates`: the paper's suction under a flexible plate regarded
as two or three rigid plates, eqs. (4.1) and (4.3), beside their closed-form heaps (4.2) and
(4.4) (paper section 4.2). Forms beside the fidelity ladder, not rungs of it (no `Rung`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from pipeline import theory
from pipeline.bed import Array, BedPressure, ModalField, modes_for
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene
from pipeline.tiers import Setting, Tier, register

SAMPLES = 2001  # surface samples over the tank for the cosine series
ONSET_POINTS = 2001  # x~ samples of a closed form beneath the plate


@dataclass(frozen=True)
class PaperForm(Tier):
    """One of the paper's forms: its suction p'(x, y) and its closed-form heap h~(x~, t~)."""

    name: str
    solution: str  # its closed-form heap's equation number
    suction: Callable[..., Array]
    heap: Callable[..., Array]

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        """The bed field g = -p'/P0 at y = 0 beneath the plate (x <= W), zero beyond it,
        extended harmonically into the bed as the CFD tiers' profiles are.

        Both forms vanish at the plate edge, so the profile is continuous there. On 0 <= x <=
        W both are suction everywhere (g >= 0): (4.3)'s second branch is -cos(3 pi x/2W), so
        the pair is |cos(3 pi x/2W)|, the rectified field the CFD tiers get. The decay into
        the bed is Laplace's, cosh(k (y~ + D~)) for each mode, not the exp(pi y/2W) that
        (4.1) and (4.3) print, which is not harmonic with their wavenumbers pi/W and 3 pi/2W.

        Resolution: the forms are kinked (at x = 0 mirrored, W/3 and W), and an analytic
        profile carries no sampling noise, so the series goes down to four heap cells
        (`heap.cells` // 4 modes) rather than to the gap H of `modes_for`: at H the series
        rings and (4.3) gives six heaps instead of three (measured, flexible-90hz, 200 heap
        cells). The counts, 2 and 3, hold from 50 to 200 modes; the stop time does not
        converge with them, the kinks' uplift growing with every mode (for (4.1): t~ =
        0.0154, 0.0095, 0.0075, 0.0025 at 24, 50, 100, 200 modes).
        """
        W, L, D = scene.plate.half_width, scene.tank.half_width, scene.tank.bed_depth
        P0 = theory.pressure_amplitude(scene)
        x = np.linspace(0.0, L, SAMPLES)
        g = -self.suction(scene, x, np.zeros_like(x)) / P0
        g = np.where(x <= W, g, 0.0)
        modes = max(modes_for(scene), scene.heap.cells // 4)
        field = ModalField.from_profile(x / W, g, length=L / W, depth=D / W, modes=modes)
        return BedPressure(
            tier=self.name,
            x=x,
            p_s=P0 * g,
            p0=P0,
            half_width=W,
            length=L,
            bed_depth=D,
            field=field,
            field_name="extension",
        )

    def onset(self, repose_slope: float) -> tuple[float, Array, Array]:
        """The closed form beneath the plate, 0 <= x~ <= 1, at its repose onset: the t~ at
        which its steepest slope reaches `repose_slope`. Returns (t~, x~, h~)."""
        x = np.linspace(0.0, 1.0, ONSET_POINTS)

        def excess(t: float) -> float:
            return float(np.max(np.abs(np.gradient(self.heap(x, t), x)))) - repose_slope

        t = brentq(excess, 1e-9, 10.0, xtol=1e-10)
        return t, x, self.heap(x, t)


register(PaperForm("two-plates", "(4.2)", theory.two_heap_pressure, theory.two_heap))
register(PaperForm("three-plates", "(4.4)", theory.three_heap_pressure, theory.three_heap))

"""Tier `theory`: eq. (2.1), the lowest Fourier mode of squeeze flow under a periodic plate
array, p_s = P0 e^{pi y/2W} cos(pi x/2W) on 0 <= x <= 2W (docs/design.md, "The fidelity
ladder"). Instant."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline import theory
from pipeline.bed import BedPressure, ModalField
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene
from pipeline.tiers import Described, Measurement, Rung, Setting, median_time, register

POINTS = 201  # samples of the profile over the plate array's period [0, 2W]


class Theory(Rung, Described):
    name = "theory"
    rung = 0
    cheap = True

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        W = scene.plate.half_width
        x = np.linspace(0.0, 2.0 * W, POINTS)
        return BedPressure(
            tier=self.name,
            x=x,
            p_s=theory.in_phase(scene, x),
            p_c=np.zeros_like(x),
            p0=theory.pressure_amplitude(scene),
            half_width=W,
            length=2.0 * W,
            bed_depth=scene.tank.bed_depth,
            field=ModalField.theory(),
            field_name="analytic",
            attrs={"projection_ratio": 1.0, "phase_lag_rad": 0.0, "harmonic_residual": 0.0},
        )

    def measure(
        self, scene: Scene, setting: Setting, workdir: Any, *, x: Any, ranks: int, repeats: int
    ) -> Measurement:
        wall, p = median_time(lambda: theory.in_phase(scene, x), repeats)
        return Measurement(wall, x, p, repeats=repeats)

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        return [("(2.1): thin gap, periodic plate array, lowest mode", 1.0)]


register(Theory())

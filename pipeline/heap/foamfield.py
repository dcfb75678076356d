"""Bed fields from a pressure.nc archive (placeholder while developing)."""
from __future__ import annotations
import numpy as np
import xarray as xr
from pipeline import theory
from pipeline.heap.field import ModalField
from pipeline.scene import Scene
EXTENSION_MODES = 24

def harmonic_extension(ds: xr.Dataset, scene: Scene, *, modes: int = EXTENSION_MODES) -> ModalField:
    W = scene.plate.half_width
    P0 = theory.pressure_amplitude(scene)
    return ModalField.from_profile(ds["x"].values / W, ds["p_s"].values / P0, length=scene.tank.half_width / W, depth=scene.tank.bed_depth / W, modes=modes)

"""The paper's closed forms, each citing its equation.

Coordinates: x from the plate centre, y upward from the undisturbed bed surface (y <= 0 in the
bed), t in seconds. Tilded quantities are made dimensionless with W (lengths), A f (velocities),
tau of (2.11) (time) and P0 (pressure). Appendix B's natural frequencies are in `plate.py`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.scene import GRAVITY, Scene

Array = NDArray[np.float64]


def pressure_amplitude(scene: Scene) -> float:
    """P0 = (64/pi) rho_f A W f^2 W/H, the amplitude of (2.1) [Pa]."""
    s = scene
    W, H = s.plate.half_width, s.gap.height
    return (
        64.0 / math.pi * s.fluid.density * s.forcing.amplitude * W * s.forcing.frequency**2 * W / H
    )


def pressure(scene: Scene, x: ArrayLike, y: ArrayLike, t: ArrayLike) -> Array:
    """Eq. (2.1): p' = P0 exp(pi y / 2W) cos(pi x / 2W) sin(2 pi f t) [Pa]."""
    W = scene.plate.half_width
    x, y, t = np.asarray(x, float), np.asarray(y, float), np.asarray(t, float)
    shape = np.exp(0.5 * np.pi * y / W) * np.cos(0.5 * np.pi * x / W)
    return pressure_amplitude(scene) * shape * np.sin(scene.omega * t)


def in_phase(scene: Scene, x: ArrayLike, y: ArrayLike = 0.0) -> Array:
    """(2.1)'s coefficient of sin(2 pi f t), P0 exp(pi y / 2W) cos(pi x / 2W) [Pa]: its value
    a quarter period in, where the sine is 1 (the in-phase amplitude every tier reports)."""
    return pressure(scene, x, y, 0.25 / scene.forcing.frequency)


def suction_pressure(scene: Scene, x: ArrayLike, y: ArrayLike) -> Array:
    """Eq. (2.2): the largest negative value of (2.1), -P0 exp(pi y/2W) cos(pi x/2W) [Pa]."""
    return pressure(scene, x, y, 0.75 / scene.forcing.frequency)


def darcy_factor(scene: Scene) -> float:
    """32 (kappa/nu_f) f W/H, the prefactor of (2.4)-(2.5) [-]; also W/(A f tau)."""
    s = scene
    return (
        32.0
        * s.bed.permeability
        / s.fluid.kinematic_viscosity
        * s.forcing.frequency
        * (s.plate.half_width / s.gap.height)
    )


def velocities(scene: Scene, x: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
    """Eqs. (2.4)-(2.5): the dimensionless Darcy velocities (U~, V~) under the suction (2.2).

    x, y are dimensionless (x~, y~); U~ = U/(A f).
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    k = darcy_factor(scene) * np.exp(0.5 * np.pi * y)
    return -k * np.sin(0.5 * np.pi * x), k * np.cos(0.5 * np.pi * x)


def tau(scene: Scene) -> float:
    """Eq. (2.11): tau = H nu_f / (32 kappa f^2 A), the heap growth time [s]."""
    s = scene
    return (
        s.gap.height
        * s.fluid.kinematic_viscosity
        / (32.0 * s.bed.permeability * s.forcing.frequency**2 * s.forcing.amplitude)
    )


def heap_linear(x: ArrayLike, t: ArrayLike, *, modes: float = 1.0) -> Array:
    """Eq. (2.12): the heap of (2.10) with exp(pi h~/2) = 1, at x~ and t~ (broadcast).

    h~ = ln[2 e^t / (1 + e^{2t} + (1 - e^{2t}) cos(pi x/2))]. `modes` scales the argument of
    the cosine, cos(modes pi x / 2), as the multi-heap forms (4.2) and (4.4) do.
    """
    x, t = np.asarray(x, float), np.asarray(t, float)
    e2 = np.exp(2.0 * t)
    c = np.cos(0.5 * np.pi * modes * x)
    return t + math.log(2.0) - np.log(1.0 + e2 + (1.0 - e2) * c)


def two_heap_pressure(scene: Scene, x: ArrayLike, y: ArrayLike) -> Array:
    """Eq. (4.1): the suction for two heaps, -P0 exp(pi y/2W) cos(pi x/W - pi/2) [Pa]."""
    W = scene.plate.half_width
    x, y = np.asarray(x, float), np.asarray(y, float)
    shape = np.exp(0.5 * np.pi * y / W) * np.cos(np.pi * x / W - 0.5 * np.pi)
    return -pressure_amplitude(scene) * shape


def two_heap(x: ArrayLike, t: ArrayLike) -> Array:
    """Eq. (4.2): h~ = ln[2e^t / (1 + e^{2t} + (1 - e^{2t}) cos(pi x - pi/2))]."""
    return heap_linear(np.asarray(x, float) - 0.5, t, modes=2.0)


def three_heap_pressure(scene: Scene, x: ArrayLike, y: ArrayLike) -> Array:
    """Eq. (4.3): the suction for three heaps [Pa], cos(3 pi x/2W) for x <= W/3 and
    cos(3 pi (x/W + 2/3)/2) beyond.

    (4.3) prints the second argument as (3 pi x/2)(x/W + 2/3), which is not dimensionless;
    the form used here is the one its solution (4.4) carries, continuous at x = W/3 with a
    kink there.
    """
    W = scene.plate.half_width
    x, y = np.asarray(x, float) / W, np.asarray(y, float) / W
    shape = np.where(x <= 1.0 / 3.0, np.cos(1.5 * np.pi * x), np.cos(1.5 * np.pi * (x + 2.0 / 3.0)))
    return -pressure_amplitude(scene) * np.exp(0.5 * np.pi * y) * shape


def three_heap(x: ArrayLike, t: ArrayLike) -> Array:
    """Eq. (4.4): (2/3) ln[...cos(3 pi x/2)] for x~ <= 1/3, (2/3) ln[...cos(3 pi (x~ + 2/3)/2)]."""
    x = np.asarray(x, float)
    inner = heap_linear(x, t, modes=3.0)
    outer = heap_linear(x + 2.0 / 3.0, t, modes=3.0)
    return 2.0 / 3.0 * np.where(x <= 1.0 / 3.0, inner, outer)


def epsilon(scene: Scene) -> float:
    """Eq. (A11): eps = sigma kappa g^ / (W f nu_f), sigma = rho_p/rho_f, g^ = (1 - 1/sigma) g."""
    s = scene
    sigma = s.bed.particle_density / s.fluid.density
    g_hat = (1.0 - 1.0 / sigma) * GRAVITY
    return (
        sigma
        * s.bed.permeability
        * g_hat
        / (s.plate.half_width * s.forcing.frequency * s.fluid.kinematic_viscosity)
    )


@dataclass(frozen=True)
class Failure:
    """Where, when in the cycle and how deep the bed fails under (2.1).

    The bed fails where the upward pressure gradient -dp'/dy exceeds the buoyant weight of
    the bed, c (rho_p - rho_f) g. Under (2.1) the gradient is largest at the surface, at the
    centre, at the plate's lowest point, where it is (pi/2W) P0.
    """

    weight_ratio: float  # Gamma = c (rho_p - rho_f) g / ((pi/2W) P0) [-]; fails if < 1
    half_extent: float  # x_f: the bed fails for |x| < x_f [m]
    depth: float  # depth of the failed region at the centre [m]
    phase_start: float  # failure window at the centre, as a fraction of the period
    phase_end: float
    depth_clipped_at_bed: bool = False  # (2W/pi) ln(1/Gamma) reaches below the bed's floor

    @property
    def fails(self) -> bool:
        return self.weight_ratio < 1.0


def failure(scene: Scene) -> Failure:
    """Failure criterion: -dp'/dy >= c (rho_p - rho_f) g, with p' of (2.1).

    -dp'/dy = (pi/2W) P0 e^{pi y/2W} cos(pi x/2W) (-sin 2 pi f t), so with
    Gamma = c (rho_p - rho_f) g 2W / (pi P0): the failed region is cos(pi x/2W) > Gamma
    at the surface, reaches the depth (2W/pi) ln(1/Gamma) at the centre, and lasts while
    -sin(2 pi f t) > Gamma, i.e. f t in [1/2 + asin(Gamma)/2pi, 1 - asin(Gamma)/2pi].
    The bed ends at its depth D: a deeper failure is clipped there (`depth_clipped_at_bed`),
    the whole bed failing at the centre.
    """
    s = scene
    W = s.plate.half_width
    weight = s.bed.concentration * (s.bed.particle_density - s.fluid.density) * GRAVITY
    gamma = weight * 2.0 * W / (math.pi * pressure_amplitude(s))
    if gamma >= 1.0:
        return Failure(gamma, 0.0, 0.0, math.nan, math.nan)
    half = math.asin(gamma) / (2.0 * math.pi)
    depth = 2.0 * W / math.pi * math.log(1.0 / gamma)
    return Failure(
        weight_ratio=gamma,
        half_extent=2.0 * W / math.pi * math.acos(gamma),
        depth=min(depth, s.tank.bed_depth),
        phase_start=0.5 + half,
        phase_end=1.0 - half,
        depth_clipped_at_bed=depth > s.tank.bed_depth,
    )


def repose_onset(repose_angle_deg: float) -> float:
    """The first t~ at which the steepest slope of (2.12) reaches tan(repose angle).

    From (2.12), |dh~/dx~| = (pi/2)(e^{2t}-1) sin s / (1 + e^{2t} - (e^{2t}-1) cos s) with
    s = pi x~/2; its largest value over s, at cos s = tanh t, is (pi/2) sinh t~. So the onset
    is t~ = asinh(2 tan(angle) / pi).
    """
    return math.asinh(2.0 * math.tan(math.radians(repose_angle_deg)) / math.pi)

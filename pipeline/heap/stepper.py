"""Steppers of the heap time loop: they advance h~(x~, t~) from a flat bed; stopping is apart
(`stop.py`), the loop that joins them is `solve.integrate`. `GridStepper` takes the SSP-RK
steps of a grid scheme on one or two axes; `CharacteristicStepper` computes any t~ directly
from the flat bed (the method of characteristics, one axis).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.optimize import brentq

from pipeline.errors import OptionError
from pipeline.heap.characteristics import characteristics
from pipeline.heap.field import Array
from pipeline.heap.grid import Grid
from pipeline.heap.model import Balance
from pipeline.heap.schemes import Scheme, step

XTOL = 1e-14  # brentq tolerances in t~ for a crossing: round-off


class Stepper(Protocol):
    name: str  # the scheme's name, for messages
    grid: Grid  # the cells [W]
    direct: bool  # computes any t~ directly (no steps, archive recomputed)
    steps: int  # time steps taken, or ODE solves

    def step_size(self, t: float, h: Array) -> float: ...

    def advance(self, t: float, h: Array, dt: float) -> Array: ...

    def land(
        self, t: float, h: Array, dt: float, excess: Callable[[Array], float]
    ) -> tuple[float, Array | None]: ...

    def archive(self, times: list[float], profiles: list[Array]) -> tuple[Array, Array]: ...


class StepByStep:
    """What every stepper that takes whole time steps shares: counting the steps, landing on
    a crossing inside one, archiving the profiles. A subclass gives `_step(h, dt)` and a
    `steps` counter."""

    steps: int
    direct = False

    def _step(self, h: Array, dt: float) -> Array:
        raise NotImplementedError

    def advance(self, t: float, h: Array, dt: float) -> Array:
        self.steps += 1
        return self._step(h, dt)

    def land(
        self, t: float, h: Array, dt: float, excess: Callable[[Array], float]
    ) -> tuple[float, Array]:
        """The partial step s in [0, dt] at which excess(h(s)) = 0, by brentq on s."""

        def along(s: float) -> float:
            return excess(self._step(h, s))

        s = brentq(along, 0.0, dt, xtol=XTOL, rtol=XTOL) if along(0.0) < 0 else 0.0
        return t + s, self._step(h, s)

    def archive(self, times: list[float], profiles: list[Array]) -> tuple[Array, Array]:
        return np.array(times), np.array(profiles)


class Wrapped(StepByStep):
    """A stepper that does something around each step of an inner one (the avalanche step,
    the feedback on the bed pressure): the inner stepper's grid, name, step count, stable
    step and archive; a subclass gives `advance` and `_step` in terms of the inner ones."""

    inner: StepByStep

    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def grid(self) -> Grid:
        return self.inner.grid

    @property
    def steps(self) -> int:
        return self.inner.steps

    def step_size(self, t: float, h: Array) -> float:
        return self.inner.step_size(t, h)


@dataclass
class GridStepper(StepByStep):
    """One SSP-RK step of a grid scheme per call; counts the steps it takes (not the trial
    steps of `land`). `fallback` [tau] is the step when the speed vanishes everywhere."""

    model: Balance
    scheme: Scheme
    grid: Grid
    cfl: float
    fallback: float
    steps: int = 0

    @property
    def name(self) -> str:
        return self.scheme.name

    def step_size(self, t: float, h: Array) -> float:
        """dt = cfl / sum_i max|a_i| / dx_i (the summed Courant number is cfl), and
        cfl / (2 sum_i max D_i / dx_i^2) if the flux takes the slope."""
        at, speeds, spreads = self.grid.at_centres(), [], []
        for axis, d in enumerate(self.grid.spacing):
            slope = np.gradient(h, d, axis=h.ndim - 1 - axis) if self.model.uses_slope else None
            speeds.append(float(np.max(np.abs(self.model.speed(axis, at, h, slope)))))
            spreads.append(float(np.max(self.model.diffusivity(axis, at, h, slope))))
        if len(speeds) == 1:  # the same bound, rounded as the slice's always was (golden)
            (d,), (speed,), (spread,) = self.grid.spacing, speeds, spreads
            dt = self.cfl * d / speed if speed > 0 else self.fallback
            return min(dt, self.cfl * d**2 / (2.0 * spread)) if spread > 0 else dt
        rate = sum(a / d for a, d in zip(speeds, self.grid.spacing, strict=True))
        spread = sum(D / d**2 for D, d in zip(spreads, self.grid.spacing, strict=True))
        dt = self.cfl / rate if rate > 0 else self.fallback
        if spread > 0:
            # explicit diffusion: the Laplacian's stability bound, halved by cfl
            dt = min(dt, self.cfl / (2.0 * spread))
        return dt

    def _step(self, h: Array, dt: float) -> Array:
        return step(self.scheme, self.model, self.grid, h, dt)


@dataclass
class CharacteristicStepper:
    """h~(t~) from the flat bed by the method of characteristics; counts its ODE solves.
    `output_interval` [tau] spaces both the probes for the watching rules and the archived
    times, which end at the stop time."""

    model: Balance
    grid: Grid
    output_interval: float
    name: str = "characteristics"
    direct: bool = True
    steps: int = 0

    def __post_init__(self) -> None:
        if self.grid.ndim != 1:
            raise OptionError(
                f"scheme {self.name!r} follows characteristics along one axis; the plan view "
                "needs a grid scheme"
            )
        if self.model.uses_slope:
            raise OptionError(
                f"scheme {self.name!r} cannot run {type(self.model).__name__}: its flux depends "
                "on the slope h_x and has no characteristic form; choose a grid scheme"
            )

    def profile(self, t: float) -> Array:
        self.steps += 1
        return characteristics(self.model, self.grid.x, np.array([t]))[0]

    def step_size(self, t: float, h: Array) -> float:
        return self.output_interval

    def advance(self, t: float, h: Array, dt: float) -> Array:
        return self.profile(t + dt)

    def land(
        self, t: float, h: Array, dt: float, excess: Callable[[Array], float]
    ) -> tuple[float, None]:
        """The t~ in [t, t + dt] at which excess(h(t~)) = 0, by brentq on t~ itself."""
        found = brentq(lambda s: excess(self.profile(s)), t, t + dt, xtol=XTOL, rtol=XTOL)
        return found, None

    def archive(self, times: list[float], profiles: list[Array]) -> tuple[Array, Array]:
        """Every output time up to the stop time times[-1], and that time, in one solve."""
        t_end = times[-1]
        count = math.floor(t_end / self.output_interval * (1 + 1e-12))
        out = np.arange(count + 1) * self.output_interval
        if t_end - out[-1] > 1e-12 * t_end:
            out = np.append(out, t_end)
        self.steps += 1
        return out, characteristics(self.model, self.grid.x, out)


def make_stepper(
    model: Balance,
    scheme: Scheme,
    grid: Grid,
    *,
    cfl: float | None = None,
    output_interval: float = 0.01,
) -> GridStepper | CharacteristicStepper:
    """The stepper of a registered scheme; cfl None: the scheme's default Courant number.

    output_interval [tau] is the grid stepper's step where the speed vanishes and the method
    of characteristics' probe spacing and archive spacing.
    """
    if scheme.faces is None:
        return CharacteristicStepper(model, grid, output_interval)
    return GridStepper(model, scheme, grid, scheme.cfl if cfl is None else cfl, output_interval)

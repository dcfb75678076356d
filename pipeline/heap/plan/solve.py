"""The plan-view heap's time loop: the slice's loop (`pipeline.heap.solve.integrate`) and stop
rules (`pipeline.heap.stop`) driven by a plan-view stepper.

`PlanStepper` takes one SSP-RK step of a plan scheme per call, dt = cfl / (max|a_x|/dx +
max|a_z|/dz) from the characteristic speeds at the cell centres, and lands on a crossing inside
a step by brentq on the step's length, as the slice's `GridStepper` does. The repose stop is
`AtRepose` measuring max|grad h~| (`steepest_gradient`); `AtTime` stops at a given t~.

`evolve_plan` composes them as the slice's `evolve` does; the result is a `PlanEvolution`
with h[t, j, i] = h~(t~, z~_j, x~_i).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.avalanche import Relaxation
from pipeline.heap.field import Array
from pipeline.heap.plan.model import AXES, PlanBalance
from pipeline.heap.plan.schemes import PlanGrid, PlanScheme, step
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.solve import PastRepose, check_end_time, grow, integrate, progress_bar
from pipeline.heap.stepper import StepByStep
from pipeline.heap.stop import AtRepose, AtTime, StopRule

MIN_CELLS = 8


def steepest_gradient(h: Array, dx: float, dz: float) -> float:
    """max |grad h~| over the cell faces of h[z, x] [W]: the face gradient the avalanche step
    holds, the slice's measure in two directions (`slope.py` says why the face)."""
    return steepest_face_slope(h, (dz, dx))


@dataclass(frozen=True)
class PlanEvolution:
    x: Array  # cell centres along the plate, x~
    z: Array  # cell centres across it, z~
    t: Array  # archived times, t~
    h: Array  # h~(t, z, x)
    stop: str  # the rule that ended the run: "repose", "t_end" or "steady"
    steps: int  # time steps
    wall_s: float
    onset: float = math.nan  # past the repose slope: t~ of the first repose slope
    moved: Array | None = None  # past it: the volume avalanches moved up to each t~ [W^3]


@dataclass
class PlanStepper(StepByStep):
    """One SSP-RK step of a plan scheme per call; counts the steps it takes (not the trial
    steps of `land`). `fallback` [tau] is the step when the speed vanishes everywhere."""

    model: PlanBalance
    scheme: PlanScheme
    grid: PlanGrid
    cfl: float
    fallback: float
    direct: bool = False
    steps: int = 0

    @property
    def name(self) -> str:
        return self.scheme.name

    @property
    def x(self) -> Array:
        return self.grid.x

    @property
    def dx(self) -> float:
        return self.grid.dx

    def step_size(self, t: float, h: Array) -> float:
        """dt = cfl / (max|a_x|/dx + max|a_z|/dz): the summed Courant number is cfl."""
        x, z = self.grid.centres()
        rate = sum(
            float(np.max(np.abs(self.model.speed(axis, x, z, h)))) / self.grid.line(axis)[1]
            for axis in AXES
        )
        return self.cfl / rate if rate > 0 else self.fallback

    def _step(self, h: Array, dt: float) -> Array:
        return step(self.scheme, self.model, self.grid, h, dt)


def _validate(
    scheme: PlanScheme,
    *,
    length: float,
    breadth: float,
    cells_x: int,
    cells_z: int,
    t_end: float | None,
    cfl: float | None,
) -> None:
    for name, value in (("length", length), ("breadth", breadth)):
        if not (math.isfinite(value) and value > 0):
            raise OptionError(f"{name} = {value!r}: must be a positive length [W]")
    for name, cells in (("cells_x", cells_x), ("cells_z", cells_z)):
        if cells < MIN_CELLS:
            raise OptionError(f"{name} = {cells}: need at least {MIN_CELLS}")
    check_end_time(t_end)
    if cfl is not None and not 0 < cfl <= scheme.cfl_max:
        raise OptionError(
            f"cfl = {cfl:g} is past the stability limit of plan-view scheme {scheme.name!r} "
            f"(0 < cfl <= {scheme.cfl_max:g}: dt <= cfl / (max|a_x|/dx + max|a_z|/dz)); "
            "choose a smaller cfl"
        )


def evolve_plan(
    model: PlanBalance,
    scheme: PlanScheme,
    *,
    length: float,
    breadth: float,
    cells_x: int,
    cells_z: int,
    repose_slope: float,
    t_end: float | None = None,
    output_interval: float = 0.01,
    h_max: float = math.inf,
    cfl: float | None = None,
    progress: bool = False,
    past_repose: PastRepose | None = None,
    coupling: Callable[[StepByStep], StepByStep] | None = None,
) -> PlanEvolution:
    """Grow the heap from a flat bed on 0 <= x~ <= length, 0 <= z~ <= breadth [W] to the repose
    slope max|grad h~| = repose_slope, or to t~ = t_end when one is given; with `past_repose`
    through both regimes (the slice's `grow`, the avalanche step on h[z, x]). `coupling`
    wraps the stepper (the bed pressure's feedback, `feedback.Coupled`), as in the slice.

    h_max = (H - A)/W is the height at which the heap would touch the plate: a step reaching it
    raises StabilityError, as in the slice (the slice's advance check by characteristics has no
    plan-view twin: the run is stopped when it gets there).
    """
    _validate(
        scheme,
        length=length,
        breadth=breadth,
        cells_x=cells_x,
        cells_z=cells_z,
        t_end=t_end,
        cfl=cfl,
    )
    start = time.perf_counter()
    grid = PlanGrid.cells(length, breadth, cells_x, cells_z)
    stepper: StepByStep = PlanStepper(
        model, scheme, grid, scheme.cfl if cfl is None else cfl, output_interval
    )
    stepper = stepper if coupling is None else coupling(stepper)

    def steepness(h: Array) -> float:
        return steepest_gradient(h, grid.dx, grid.dz)

    repose = AtRepose(repose_slope, steepness=steepness)
    rules: list[StopRule] = [repose if t_end is None else AtTime(t_end)]
    common = {"output_interval": output_interval, "h_max": h_max, "flat": grid.shape}
    with progress_bar(f"plan heap {scheme.name}", t_end, progress=progress) as bar:
        if past_repose is None:
            ev = integrate(stepper, rules, bar=bar, **common)
        else:
            relaxation = Relaxation(repose_slope, (grid.dz, grid.dx))
            ev = grow(stepper, repose, relaxation, past_repose, t_end=t_end, bar=bar, **common)
    wall = time.perf_counter() - start
    return PlanEvolution(grid.x, grid.z, ev.t, ev.h, ev.stop, ev.steps, wall, ev.onset, ev.moved)

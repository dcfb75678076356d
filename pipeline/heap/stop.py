"""Stopping rules of the heap time loop, apart from the stepping (`stepper.py`).

The loop (`solve.integrate`) takes a step from (t, h) to (t + dt, h') and shows it to each rule
as a `Trial`; a rule answers None (go on) or a `Stop`, the state at which the run ends. A rule
names the latest time it lets the run reach (`horizon`, inf for none), whether it looks at the
profiles (`watches`; a rule that does not lets a direct stepper jump straight to the horizon),
and the reason it gives when the run is given up before it fires (`unmet`). The rules:
`AtTime`, `AtRepose` and `AtHeight` (crossings the stepper lands on), `SteadyShape`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import OptionError
from pipeline.heap.field import Array
from pipeline.heap.grid import Grid
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.stepper import Stepper

T_GIVE_UP = 50.0  # t~ past which a heap that never meets its stop rules is reported


@dataclass(frozen=True)
class Trial:
    """A step just taken from (t, h) over dt to (t_new, new); `stepper` can redo part of it.
    new is None when the stepper computes any time directly and no rule watches the profiles."""

    t: float
    h: Array
    dt: float
    t_new: float
    new: Array | None
    stepper: Stepper


@dataclass(frozen=True)
class Stop:
    """Where a run ends: the rule's name, t~ and h~ (None: the stepper recomputes it)."""

    rule: str
    t: float
    h: Array | None


class StopRule:
    """What every rule answers (module docstring); a subclass gives `check` and `unmet`."""

    name: str  # the run's `stop` when this rule ends it
    horizon: float = math.inf  # the latest t~ the run may reach (inf: no bound)
    watches: bool = True  # whether `check` looks at the profiles

    def start(self, t: float, h: Array) -> None:
        """The run begins (or goes on) from (t, h)."""

    def check(self, trial: Trial) -> Stop | None:
        raise NotImplementedError

    def unmet(self, t: float, h: Array | None, grid: Grid) -> str:
        raise NotImplementedError


@dataclass(frozen=True)
class AtTime(StopRule):
    """Stop at t~ = t_end [tau]; the loop shortens the last step to land on it exactly."""

    t_end: float
    name = "t_end"
    watches = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_end) and self.t_end > 0):
            raise OptionError(f"t_end = {self.t_end!r}: must be a positive number")

    @property
    def horizon(self) -> float:
        return self.t_end

    def check(self, trial: Trial) -> Stop | None:
        if trial.t_new >= self.t_end:
            return Stop(self.name, trial.t_new, trial.new)
        return None

    def unmet(self, t: float, h: Array | None, grid: Grid) -> str:
        return f"the run did not reach t~ = {self.t_end:g} by t~ = {t:g}"


class _Crossing(StopRule):
    """A rule that stops where a measure of h~ first reaches a level: the stepper lands on the
    crossing (brentq on the step). A subclass gives its `name` and `excess` (measure - level)."""

    def excess(self, h: Array, grid: Grid) -> float:
        raise NotImplementedError

    def check(self, trial: Trial) -> Stop | None:
        grid = trial.stepper.grid
        if trial.new is None or self.excess(trial.new, grid) < 0:
            return None
        t, h = trial.stepper.land(trial.t, trial.h, trial.dt, lambda h: self.excess(h, grid))
        return Stop(self.name, t, h)


@dataclass(frozen=True)
class AtRepose(_Crossing):
    """Stop where the steepest face slope first reaches `slope` = tan(repose angle).

    The slope after a partial step is monotone in its length, so the stepper lands on the
    crossing by brentq to 1e-14 in t~; the slope there equals `slope` to round-off.
    """

    slope: float
    name = "repose"

    def excess(self, h: Array, grid: Grid) -> float:
        return steepest_face_slope(h, grid.array_spacing) - self.slope

    def unmet(self, t: float, h: Array | None, grid: Grid) -> str:
        slope = None if h is None else steepest_face_slope(h, grid.array_spacing)
        seen = "" if slope is None else f" (steepest slope {slope:.3g})"
        return (
            f"the heap never reached the repose slope {self.slope:.3g} by t~ = {t:g}{seen}; "
            "give an end time"
        )


@dataclass(frozen=True)
class SteadyShape(StopRule):
    """Stop once the shape has settled: max|h~(t~) - h~(t~ - interval)| < tolerance [W].

    h~(t~ - interval) is the latest profile the run accepted at or before that time, so the
    change is judged over at least `interval` [tau]; nothing is judged before t~ = interval.
    The rule keeps the profiles of the last `interval` of its run (`start` clears them).
    """

    tolerance: float
    interval: float
    _past: list[tuple[float, Array]] = field(default_factory=list, repr=False, compare=False)
    _change: list[float] = field(default_factory=list, repr=False, compare=False)
    name = "steady"

    def __post_init__(self) -> None:
        if not (self.tolerance > 0 and self.interval > 0):
            raise OptionError(
                f"steady shape: tolerance = {self.tolerance!r}, interval = {self.interval!r}: "
                "both must be positive"
            )

    def start(self, t: float, h: Array) -> None:
        self._past[:] = [(t, h)]
        self._change[:] = []

    def check(self, trial: Trial) -> Stop | None:
        new, t_new = trial.new, trial.t_new
        assert new is not None  # a watching rule always sees the profile
        back = t_new - self.interval + 1e-12 * max(1.0, t_new)  # output times to round-off
        older = [i for i, (t, _) in enumerate(self._past) if t <= back]
        self._past.append((t_new, new))
        if not older:
            return None
        del self._past[: older[-1]]  # keep the reference and what follows it
        change = float(np.max(np.abs(new - self._past[0][1])))
        self._change[:] = [change]
        return Stop(self.name, t_new, new) if change < self.tolerance else None

    def unmet(self, t: float, h: Array | None, grid: Grid) -> str:
        seen = f" (last change {self._change[0]:.3g})" if self._change else ""
        return (
            f"the heap did not settle to max|dh~| < {self.tolerance:.3g} over t~ = "
            f"{self.interval:g} by t~ = {t:g}{seen}; give an end time"
        )


@dataclass(frozen=True)
class AtHeight(_Crossing):
    """Stop where the highest point max h~ first reaches `height` [W]: past the repose slope,
    the heap that fills the gap, (H - A)/W, before it settles. Located as `AtRepose` is."""

    height: float
    name = "plate"

    def excess(self, h: Array, grid: Grid) -> float:
        return float(np.max(h)) - self.height

    def unmet(self, t: float, h: Array | None, grid: Grid) -> str:
        return f"the heap did not reach h~ = {self.height:.3g} by t~ = {t:g}"

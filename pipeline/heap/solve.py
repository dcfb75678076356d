"""The heap model's time loop: a stepper advances h~, stop rules end the run (PyClaw's
controller apart from its solver; Dedalus's stop_sim_time and `proceed`).

`integrate(stepper, rules)` is the loop: a grid stepper's steps are shortened to land on every
output time and on the rules' horizons; a direct stepper (the method of characteristics)
probes for the rules that watch the profiles and computes its output times at the end. After
each step the rules are asked in order; the first `Stop` ends the run. A run whose rules set no
horizon is given up at T_GIVE_UP with the reason of its first rule.

`evolve` composes the two for a `HeapProblem` (`problem.py`): from a flat bed to the repose
slope (`AtRepose`), or to a given t~ (`AtTime`); with its `past_repose` rule, through both
regimes of the paper's figure 7a (`grow`): to the first point at the repose slope, then on
with the stepper wrapped in `Avalanching` (`avalanche.py`), the slope held at the repose
slope, to a steady final shape (`SteadyShape`: max|h(t~) - h(t~ - interval)| < tolerance) or
to t_end. The slice and the plan view are the same loop on a grid of one or two axes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from pipeline.errors import OptionError, StabilityError
from pipeline.heap.avalanche import Avalanching, Relaxation
from pipeline.heap.characteristics import reach_time
from pipeline.heap.feedback import Coupled
from pipeline.heap.field import Array
from pipeline.heap.grid import Grid
from pipeline.heap.model import Balance, Field
from pipeline.heap.problem import HeapProblem
from pipeline.heap.stepper import StepByStep, Stepper, make_stepper
from pipeline.heap.stop import T_GIVE_UP, AtHeight, AtRepose, AtTime, Stop, StopRule, Trial


@dataclass(frozen=True)
class Evolution:
    grid: Grid  # the cells, x~ (and z~)
    t: Array  # archived times, t~
    h: Array  # h~(t, x) or h~(t, z, x)
    stop: str  # the rule that ended the run: "repose", "t_end", "steady" or "plate"
    steps: int  # time steps (grid schemes) or ODE solves (characteristics)
    wall_s: float
    onset: float = math.nan  # past the repose slope: t~ of the first repose slope
    moved: Array | None = None  # past it: the volume avalanches moved up to each archived t~
    feedback_times: tuple[float, ...] = ()  # with feedback: t~ of each recomputation
    balance: Balance | None = None  # past the onset: the balance stepped last, on its field

    @property
    def x(self) -> Array:
        return self.grid.centres[0]

    @property
    def z(self) -> Array:
        return self.grid.centres[1]


def _check(h: Array, t: float, name: str, h_max: float) -> None:
    if not np.all(np.isfinite(h)):
        raise StabilityError(
            f"heap scheme {name!r} produced non-finite heights at t~ = {t:.4g}; "
            "nothing was archived (try more cells or another scheme)"
        )
    if np.max(h) >= h_max:
        raise StabilityError(
            f"the heap reaches the plate (h~ = {np.max(h):.3g} >= (H - A)/W = {h_max:.3g}) at "
            f"t~ = {t:.4g}: the model is outside its range; give an earlier end time"
        )


@dataclass(frozen=True)
class _Rules:
    """What the rules ask of the loop: the horizon `limit` (bounded: a rule's; else the
    give-up time), whether any rule looks at the profiles."""

    rules: Sequence[StopRule]
    limit: float
    bounded: bool
    watched: bool

    @classmethod
    def of(cls, rules: Sequence[StopRule], give_up: float) -> _Rules:
        if not rules:
            raise OptionError("the heap time loop needs at least one stop rule")
        horizon = min(rule.horizon for rule in rules)
        bounded = math.isfinite(horizon)
        watched = any(rule.watches for rule in rules)
        return cls(rules, horizon if bounded else give_up, bounded, watched)

    def give_up(self, h: Array | None, grid: Grid) -> StabilityError:
        return StabilityError(self.rules[0].unmet(self.limit, h, grid))

    def first_stop(self, trial: Trial) -> Stop | None:
        return next((s for rule in self.rules if (s := rule.check(trial)) is not None), None)


def _next_step(
    stepper: Stepper, ruleset: _Rules, t: float, h: Array, next_out: float
) -> tuple[float, float]:
    """(dt, t + dt): a grid step shortened to the next output time and the horizon; a
    direct probe, or a jump to the horizon when no rule watches the profiles."""
    dt = stepper.step_size(t, h)
    if not stepper.direct:
        dt = min(dt, next_out - t, ruleset.limit - t)
        return dt, t + dt
    if ruleset.watched and t + dt <= ruleset.limit:
        return dt, t + dt
    if not ruleset.bounded:
        raise ruleset.give_up(None, stepper.grid)
    return ruleset.limit - t, ruleset.limit


def integrate(
    stepper: Stepper,
    rules: Sequence[StopRule],
    *,
    output_interval: float,
    h_max: float = math.inf,
    give_up: float = T_GIVE_UP,
    bar: tqdm | None = None,
    start: tuple[float, Array] | None = None,
) -> Evolution:
    """Grow h~ from a flat bed with `stepper` until one of `rules` stops it.

    Profiles are archived every output_interval [tau] and at the stop. h_max [W] is the height
    at which the heap would touch the plate: a grid step reaching it (or a direct stepper's
    last profile) raises StabilityError, as do non-finite heights. `start` (t~, h~)
    continues a run from that state instead of a flat bed at t~ = 0 (the regime past the
    repose slope from its onset); its output times stay on the same lattice.
    """
    began = time.perf_counter()
    ruleset = _Rules.of(rules, give_up)
    if start is None:
        t, h = 0.0, np.zeros(stepper.grid.shape)
        next_out = output_interval
    else:
        t, h = start
        next_out = (math.floor(t / output_interval * (1 + 1e-12)) + 1) * output_interval
    for rule in rules:
        rule.start(t, h)
    times, profiles = [t], [h]
    while True:
        dt, t_new = _next_step(stepper, ruleset, t, h, next_out)
        # a direct stepper needs no profile between the start and a horizon nobody watches
        new = stepper.advance(t, h, dt) if ruleset.watched or not stepper.direct else None
        if not stepper.direct:
            _check(new, t_new, stepper.name, h_max)
        stop = ruleset.first_stop(Trial(t, h, dt, t_new, new, stepper))
        if stop is not None:
            if bar is not None:
                bar.update(stop.t - t)
            t_out, h_out = stepper.archive([*times, stop.t], [*profiles, stop.h])
            if stepper.direct:
                _check(h_out[-1], float(t_out[-1]), stepper.name, h_max)
            wall = time.perf_counter() - began
            return Evolution(stepper.grid, t_out, h_out, stop.rule, stepper.steps, wall)
        if not stepper.direct and not ruleset.bounded and t_new >= ruleset.limit:
            raise ruleset.give_up(new, stepper.grid)
        t, h = t_new, new
        if bar is not None:
            bar.update(dt)
        if not stepper.direct and t >= next_out - 1e-12 * max(1.0, t):
            times.append(t)
            profiles.append(h)
            next_out = (round(t / output_interval) + 1) * output_interval


def progress_bar(desc: str, t_end: float | None, *, progress: bool) -> tqdm:
    """The t~ a heap run has reached (against t_end when one is given; a run to the repose
    slope, whose end nobody knows, shows the t~ alone, not an empty bar); on a terminal only,
    so that a log holds no carriage returns."""
    towards = "{l_bar}{bar}| {n:.3f}/{total_fmt} t~ [{elapsed}<{remaining}]"
    return tqdm(
        total=t_end,
        disable=None if progress else True,
        unit="t~",
        desc=desc,
        bar_format=towards if t_end is not None else "{desc}: t~ = {n:.3f} [{elapsed}]",
    )


def evolve(problem: HeapProblem, *, progress: bool = False) -> Evolution:
    """Grow the heap of `problem` from a flat bed (module docstring).

    A run that reaches h_max, the plate, has left the model's range and stops with a
    StabilityError (with exp(pi h/2) kept, `paper` and `exner` grow without bound in finite
    time at the centre); on one axis, with a flux that does not take the slope, a run to
    t_end that would get there is refused before it starts. Past the repose slope the
    avalanches slow the growth, so that is found when it happens, not in advance.
    """
    p = problem
    if p.past_repose is None:
        _refuse_reaching_the_plate(p)
    stepper = make_stepper(p.model, p.scheme, p.grid, cfl=p.cfl, output_interval=p.output_interval)
    coupled = None
    if p.feedback is not None:  # a grid stepper: HeapProblem refuses the characteristics
        stepper = coupled = Coupled(stepper, p.feedback)
    with progress_bar(f"heap {p.scheme.name}", p.t_end, progress=progress) as bar:
        if p.past_repose is not None:
            ev = grow(stepper, p, bar)
        else:
            rules = [AtRepose(p.repose_slope) if p.t_end is None else AtTime(p.t_end)]
            ev = integrate(
                stepper, rules, output_interval=p.output_interval, h_max=p.h_max, bar=bar
            )
    return ev if coupled is None else replace(ev, feedback_times=tuple(coupled.updates))


def _refuse_reaching_the_plate(p: HeapProblem) -> None:
    """Refuse a run to t_end that would reach the plate, where the characteristics tell it:
    on one axis, for a flux that does not take the slope (two axes are stopped there)."""
    if p.t_end is None or not math.isfinite(p.h_max) or p.grid.ndim != 1 or p.model.uses_slope:
        return
    reach = reach_time(p.model, length=p.grid.lengths[0], h_max=p.h_max, t_end=p.t_end)
    if reach is not None:
        raise StabilityError(
            f"t_end = {p.t_end:g}: the heap would reach the plate (h~ = (H - A)/W = "
            f"{p.h_max:.3g}) at t~ = {reach:.4g}, where the model leaves its range; "
            "choose an earlier end time (or paper-linear, whose growth stays bounded)"
        )


def _change_balance(stepper: StepByStep, make: Callable[[Field], Balance]) -> None:
    """From now on `stepper` (and its feedback, on every field to come) steps the balance
    `make` on its bed field: the model past the onset (`HeapProblem.past_onset`)."""
    if isinstance(stepper, Coupled):
        stepper.feedback = replace(stepper.feedback, make=make)
        stepper = stepper.inner
    stepper.model = make(stepper.model.field)


def grow(stepper: StepByStep, problem: HeapProblem, bar: tqdm | None) -> Evolution:
    """Both regimes: from a flat bed to the onset (the repose slope, or t_end before it), then
    past it with the avalanche step to the steady shape (`past_repose`) or to t_end (module
    docstring). The result carries the onset (nan: never reached) and the volume moved by
    avalanches."""
    p = problem
    relaxation = Relaxation(p.repose_slope, p.grid.array_spacing)
    # the heap that fills the gap ends the run there, archived (stop "plate"), not refused
    common = {"output_interval": p.output_interval, "bar": bar}
    plate: list[StopRule] = [AtHeight(p.h_max)] if math.isfinite(p.h_max) else []
    end: list[StopRule] = [] if p.t_end is None else [AtTime(p.t_end)]
    first = integrate(stepper, [AtRepose(p.repose_slope), *plate, *end], **common)
    if first.stop != "repose":
        return replace(first, moved=np.zeros(first.t.size))
    onset, h_onset = float(first.t[-1]), first.h[-1]
    if p.past_onset is not None:
        _change_balance(stepper, p.past_onset)
    after = Avalanching(stepper, relaxation, [(onset, 0.0)])
    settle: list[StopRule] = [p.past_repose] if p.t_end is None else []
    second = integrate(after, [*settle, *plate, *end], start=(onset, h_onset), **common)
    innermost = stepper.inner if isinstance(stepper, Coupled) else stepper
    at, volume = np.array(after.moved).T
    return replace(
        second,
        t=np.concatenate([first.t, second.t[1:]]),
        h=np.concatenate([first.h, second.h[1:]]),
        wall_s=first.wall_s + second.wall_s,
        onset=onset,
        moved=np.concatenate([np.zeros(first.t.size), np.interp(second.t[1:], at, volume)]),
        balance=innermost.model,
    )

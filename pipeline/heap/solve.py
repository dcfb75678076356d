"""The heap model's time loop: from a flat bed to the repose slope (or to a given t~).

Grid schemes step with dt = cfl dx / max|a| from the current characteristic speed, shortened to
land on every output time; the method of characteristics computes the output times directly.
Unless an end time is given, the run stops when the steepest slope max|dh~/dx~| first reaches
tan(repose angle); the crossing is located to round-off (bisection on the step length).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq
from tqdm import tqdm

from pipeline.errors import OptionError, StabilityError
from pipeline.heap.characteristics import characteristics, reach_time
from pipeline.heap.field import Array
from pipeline.heap.model import Balance
from pipeline.heap.schemes import Scheme, step

T_GIVE_UP = 50.0  # t~ past which a heap that never reaches the repose slope is reported


@dataclass(frozen=True)
class Evolution:
    x: Array  # cell centres, x~
    t: Array  # archived times, t~
    h: Array  # h~(t, x)
    stop: str  # "repose" or "t_end"
    steps: int  # time steps (grid schemes) or ODE solves (characteristics)
    wall_s: float


def cell_centres(length: float, cells: int) -> tuple[Array, float]:
    dx = length / cells
    return (np.arange(cells) + 0.5) * dx, dx


def steepest_slope(h: Array, dx: float) -> float:
    """max |dh/dx| by second-order differences."""
    return float(np.max(np.abs(np.gradient(h, dx, edge_order=2))))


def _check(h: Array, t: float, scheme: Scheme, h_max: float) -> None:
    if not np.all(np.isfinite(h)):
        raise StabilityError(
            f"heap scheme {scheme.name!r} produced non-finite heights at t~ = {t:.4g}; "
            "nothing was archived (try more cells or another scheme)"
        )
    if np.max(h) >= h_max:
        raise StabilityError(
            f"the heap reaches the plate (h~ = {np.max(h):.3g} >= (H - A)/W = {h_max:.3g}) at "
            f"t~ = {t:.4g}: the model is outside its range; give an earlier end time"
        )


def evolve(
    model: Balance,
    scheme: Scheme,
    *,
    length: float,
    cells: int,
    repose_slope: float,
    t_end: float | None = None,
    output_interval: float = 0.01,
    h_max: float = math.inf,
    cfl: float | None = None,
    progress: bool = False,
) -> Evolution:
    """Grow the heap from a flat bed; see the module docstring.

    h_max is the height at which the heap would touch the plate, (H - A)/W: a run that gets
    there has left the model's range and stops with a StabilityError (with exp(pi h/2) kept,
    `paper` and `exner` grow without bound in finite time at the centre).
    """
    if cells < 8:
        raise OptionError(f"cells = {cells}: need at least 8")
    if t_end is not None and not (math.isfinite(t_end) and t_end > 0):
        raise OptionError(f"t_end = {t_end!r}: must be a positive number")
    if cfl is not None and not 0 < cfl <= scheme.cfl_max:
        raise OptionError(
            f"cfl = {cfl:g} is past the stability limit of scheme {scheme.name!r} "
            f"(0 < cfl <= {scheme.cfl_max:g}: dt <= cfl dx / max|a|); choose a smaller cfl"
        )
    if t_end is not None and math.isfinite(h_max):
        reach = reach_time(model, length=length, h_max=h_max, t_end=t_end)
        if reach is not None:
            raise StabilityError(
                f"t_end = {t_end:g}: the heap would reach the plate (h~ = (H - A)/W = "
                f"{h_max:.3g}) at t~ = {reach:.4g}, where the model leaves its range; "
                "choose an earlier end time (or paper-linear, whose growth stays bounded)"
            )
    x, dx = cell_centres(length, cells)
    start = time.perf_counter()
    bar = tqdm(
        total=t_end,
        disable=not progress,
        unit="t~",
        desc=f"heap {scheme.name}",
        bar_format="{l_bar}{bar}| {n:.3f}/{total_fmt} t~ [{elapsed}<{remaining}]",
    )
    try:
        if scheme.operator is None:
            t, h, stop, steps = _by_characteristics(
                model, x, dx, repose_slope, t_end, output_interval, bar
            )
            _check(h[-1], float(t[-1]), scheme, h_max)
        else:
            t, h, stop, steps = _by_steps(
                model,
                scheme,
                x,
                dx,
                repose_slope,
                t_end,
                output_interval,
                scheme.cfl if cfl is None else cfl,
                h_max,
                bar,
            )
    finally:
        bar.close()
    return Evolution(x, t, h, stop, steps, time.perf_counter() - start)


def _by_steps(
    model: Balance,
    scheme: Scheme,
    x: Array,
    dx: float,
    repose_slope: float,
    t_end: float | None,
    output_interval: float,
    cfl: float,
    h_max: float,
    bar: tqdm,
) -> tuple[Array, Array, str, int]:
    limit = T_GIVE_UP if t_end is None else t_end
    h = np.zeros_like(x)
    t, steps = 0.0, 0
    times, profiles = [0.0], [h]
    next_out = output_interval

    def advance(h0: Array, dt: float) -> Array:
        return step(scheme, model, x, h0, dx, dt)

    while True:
        speed = float(np.max(np.abs(model.speed(x, h))))
        dt = cfl * dx / speed if speed > 0 else output_interval
        dt = min(dt, next_out - t, limit - t)
        new = advance(h, dt)
        steps += 1
        _check(new, t + dt, scheme, h_max)
        if t_end is None and steepest_slope(new, dx) >= repose_slope:
            # Land on the crossing: the slope after a partial step is monotone in its length.
            def excess(s: float, h0: Array = h) -> float:
                return steepest_slope(advance(h0, s), dx) - repose_slope

            dt = brentq(excess, 0.0, dt, xtol=1e-14, rtol=1e-14) if excess(0.0) < 0 else 0.0
            new = advance(h, dt)
            times.append(t + dt)
            profiles.append(new)
            bar.update(dt)
            return np.array(times), np.array(profiles), "repose", steps
        t += dt
        h = new
        bar.update(dt)
        if t >= next_out - 1e-12 * max(1.0, t) or t >= limit:
            times.append(t)
            profiles.append(h)
            next_out = (round(t / output_interval) + 1) * output_interval
        if t >= limit:
            if t_end is None:
                raise StabilityError(
                    f"the heap never reached the repose slope {repose_slope:.3g} by t~ = "
                    f"{limit:g} (steepest slope {steepest_slope(h, dx):.3g}); give an end time"
                )
            return np.array(times), np.array(profiles), "t_end", steps


def _by_characteristics(
    model: Balance,
    x: Array,
    dx: float,
    repose_slope: float,
    t_end: float | None,
    output_interval: float,
    bar: tqdm,
) -> tuple[Array, Array, str, int]:
    solves = 0

    def profile(t: float) -> Array:
        nonlocal solves
        solves += 1
        return characteristics(model, x, np.array([t]))[0]

    stop = "t_end"
    if t_end is None:
        stop = "repose"
        lo, hi = 0.0, output_interval
        while steepest_slope(profile(hi), dx) < repose_slope:
            bar.update(hi - lo)
            lo, hi = hi, hi + output_interval
            if hi > T_GIVE_UP:
                raise StabilityError(
                    f"the heap never reached the repose slope {repose_slope:.3g} by t~ = "
                    f"{T_GIVE_UP:g}; give an end time"
                )
        t_end = brentq(
            lambda s: steepest_slope(profile(s), dx) - repose_slope, lo, hi, xtol=1e-14, rtol=1e-14
        )
    count = math.floor(t_end / output_interval * (1 + 1e-12))
    times = np.arange(count + 1) * output_interval
    if t_end - times[-1] > 1e-12 * t_end:
        times = np.append(times, t_end)
    h = characteristics(model, x, times)
    solves += 1
    bar.update(bar.total - bar.n if bar.total else 0)
    return times, h, stop, solves

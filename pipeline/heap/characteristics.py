"""The method of characteristics for the heap model, exact at the nodes up to an ODE tolerance.

Along dx/dt = a(x, h), dh/dt = b(x, h) from a flat bed (h = 0 at t = 0). For each output time
t_k and node x_j, the foot x0 with X(t_k; x0) = x_j is found by Newton's method on the forward
map (secant updates of dX/dx0); all (t_k, x_j) pairs are integrated as one system in the
rescaled time s = t / t_k, so a single DOP853 solve per iteration serves every output time.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from pipeline.errors import StabilityError
from pipeline.heap.field import Array
from pipeline.heap.model import Balance

RTOL = 1e-12
ATOL = 1e-14
NEWTON_TOL = 1e-13
NEWTON_ITERATIONS = 12


def _endpoints(model: Balance, feet: Array, times: Array) -> tuple[Array, Array]:
    """Positions and heights at s = 1 of characteristics from (feet, 0), each scaled to its time."""
    shape = feet.shape
    scale = np.broadcast_to(times[:, None], shape).ravel()
    n = feet.size

    def rhs(_s: float, state: Array) -> Array:
        a, b = model.rates(state[:n], state[n:])
        return np.concatenate([scale * a, scale * b])

    start = np.concatenate([feet.ravel(), np.zeros(n)])
    sol = solve_ivp(rhs, (0.0, 1.0), start, method="DOP853", rtol=RTOL, atol=ATOL)
    if not sol.success:
        raise StabilityError(f"method of characteristics: the ODE solver failed: {sol.message}")
    end = sol.y[:, -1]
    return end[:n].reshape(shape), end[n:].reshape(shape)


def characteristics(model: Balance, x: Array, times: Array) -> Array:
    """h(t_k, x_j) for a bed flat at t = 0; returns an array of shape (len(times), len(x))."""
    times = np.asarray(times, float)
    out = np.zeros((times.size, x.size))
    live = times > 0
    if not live.any():
        return out
    t = times[live]
    # First guess: the forward map from the nodes themselves, inverted by interpolation.
    pos, _ = _endpoints(model, np.broadcast_to(x, (t.size, x.size)).copy(), t)
    feet = np.stack([np.interp(x, p, x) for p in pos])
    stretch = np.stack([np.interp(f, x, np.gradient(p, x)) for f, p in zip(feet, pos, strict=True)])
    previous = None
    for _ in range(NEWTON_ITERATIONS):
        pos, height = _endpoints(model, feet, t)
        miss = pos - x
        if np.max(np.abs(miss)) < NEWTON_TOL:
            break
        if previous is not None:  # secant update of dX/dx0 where the foot moved measurably
            moved = np.abs(feet - previous[0]) > 1e-12
            stretch = np.where(
                moved, (pos - previous[1]) / np.where(moved, feet - previous[0], 1), stretch
            )
        previous = (feet, pos)
        feet = feet - miss / stretch
    else:
        raise StabilityError(
            "method of characteristics: the feet did not converge "
            f"(miss {np.max(np.abs(miss)):.2e})"
        )
    out[live] = height
    return out


def reach_time(model: Balance, *, length: float, h_max: float, t_end: float) -> float | None:
    """The first t~ <= t_end at which a characteristic from a flat bed reaches h_max, or None.

    A cheap forward sweep (the characteristics are the exact solution, on moving points), run
    before a long request so that one past the model's range is refused before it starts.
    """
    x0 = np.linspace(0.0, length, 65)
    n = x0.size

    def rhs(_t: float, state: Array) -> Array:
        a, b = model.rates(state[:n], state[n:])
        return np.concatenate([a, b])

    def touches(_t: float, state: Array) -> float:
        return h_max - np.max(state[n:])

    touches.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(
        rhs,
        (0.0, t_end),
        np.concatenate([x0, np.zeros(n)]),
        method="DOP853",
        rtol=1e-8,
        atol=1e-10,
        events=touches,
    )
    return float(sol.t_events[0][0]) if sol.t_events[0].size else None

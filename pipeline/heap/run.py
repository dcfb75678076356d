"""From a heap problem to its archive, heap*.nc (docs/design.md, "Contracts and the command
line"): `run_heap` grows it (`solve.evolve`), `heap_dataset` writes what grew."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from pipeline import theory
from pipeline.archive import cf
from pipeline.heap.peaks import heap_count, heap_peaks
from pipeline.heap.problem import HeapProblem, Origin
from pipeline.heap.slope import steepest_face_slope
from pipeline.heap.solve import Evolution, evolve


def run_heap(problem: HeapProblem, *, progress: bool = False) -> xr.Dataset:
    """Grow the heap of `problem`, resolved from a scene (`HeapProblem.of`); return its
    archive, with what the feedback and the regime past the repose slope add to it."""
    ev = evolve(problem, progress=progress)
    ds = heap_dataset(problem, ev)
    if problem.feedback is not None:  # its interval and the t~ of each recomputation
        ds.attrs.update(
            feedback="on",
            feedback_change=float(problem.feedback.change),
            feedback_updates=len(ev.feedback_times),
            feedback_times=" ".join(f"{t:.5f}" for t in ev.feedback_times),
        )
    return ds if problem.past_repose is None else _past_repose_attrs(ds, problem, ev)


# What ended the growth past the onset, by the stop rule and the balance past the onset
# (docs/design.md, "The final shape")
GROWTH_LIMITS = {
    ("steady", True): "the failed layer: only the failed bed moves and its volume is kept; the "
    "heap gathered it, and what avalanched onto bed that holds stays there",
    ("steady", False): "the shape settled under the first regime's balance",
    ("plate", True): "none: the heap reached the plate before the failed layer was gathered",
    ("plate", False): "none: the balance lifts the surface for as long as it runs, the heap "
    "filled the gap to the plate",
    ("t_end", True): "not reached by t_end",
    ("t_end", False): "not reached by t_end",
}


def _past_repose_attrs(ds: xr.Dataset, problem: HeapProblem, ev: Evolution) -> xr.Dataset:
    """What the regime past the repose slope adds to an archive: the regime, the onset, the
    final shape (its centre height, the time it was reached, its ratio to the onset's), the
    bed's volume budget, the volume moved by avalanches and the volume at rest on bed that
    does not fail, and what ended the growth."""
    o = problem.origin
    plan = "z" in ds["h"].dims
    per = f"/W^{3 if plan else 2}"
    cell = math.prod(ev.grid.spacing)
    ds["avalanche_volume"] = (
        "t",
        ev.moved,
        cf("1", f"volume moved by avalanches since the onset, {per}"),
    )
    volume = ev.h.reshape(ev.t.size, -1).sum(axis=1) * cell
    ds["bed_volume"] = ("t", volume, cf("1", f"bed volume above the flat bed, sum of h~ dA, {per}"))
    centre = ds["h"].values[:, 0, 0] if plan else ds["h"].values[:, 0]
    reached = not math.isnan(ev.onset)
    onset_index = int(np.searchsorted(ev.t, ev.onset)) if reached else -1
    final = _reached(ev.t, centre) if ev.stop == "steady" else float(ev.t[-1])
    failed = getattr(ev.balance, "failed", None)
    at_rest = 0.0
    if failed is not None:  # the heap's share on bed that holds: it left the failed region
        h = ev.h[-1]
        rest = h <= failed(ev.grid.at_centres(), h.shape)
        at_rest = float(np.sum(np.maximum(h, 0.0)[rest]) * cell)
    ds.attrs.update(
        regime="past-repose" if reached else "linear",
        past_onset="failed-layer" if failed is not None else "as-before",
        t_onset=float(ev.onset),
        t_onset_s=float(ev.onset * o.tau),
        h_centre_onset=float(centre[onset_index]) if reached else math.nan,
        h_centre_final=float(centre[-1]),
        final_onset_ratio=float(centre[-1] / centre[onset_index]) if reached else math.nan,
        t_final=final,
        t_final_s=final * o.tau,
        cycles_final=final * o.tau * o.frequency,
        avalanche_volume=float(ev.moved[-1]),
        avalanche_volume_m=float(ev.moved[-1] * o.half_width ** (3 if plan else 2)),
        volume_at_rest=at_rest,
        growth_limit=GROWTH_LIMITS[(ev.stop, failed is not None)] if reached else "",
        steady_tolerance=float(problem.past_repose.tolerance),
        steady_cycles=float(o.steady_cycles),
    )
    return ds


# The final shape counts as reached once the centre height stays within this share of its final
# value: when it was reached is then a property of the heap, not of the steady rule's
# tolerance, which follows the grid (a measured height is known to a few percent; the slow
# creep that follows the end of growth shrinks with the grid, docs/results/heap.md)
REACHED = 0.02


def _reached(t: np.ndarray, centre: np.ndarray) -> float:
    """The t~ from which the centre height stays within REACHED of its final value, linear
    between the archived times around it."""
    off = np.abs(centre / centre[-1] - 1.0)
    later = np.maximum.accumulate(off[::-1])[::-1]  # the largest departure from then on
    i = int(np.argmax(later <= REACHED))
    if i == 0:
        return float(t[0])
    return float(np.interp(REACHED, [off[i], off[i - 1]], [t[i], t[i - 1]]))


def _in_seconds(o: Origin, t: np.ndarray) -> dict[str, tuple]:
    """t~ as physical time t~ tau [s] and as plate cycles [-]."""
    return {
        "time_s": ("t", t * o.tau, cf("s", "physical time t~ tau")),
        "cycles": ("t", t * o.tau * o.frequency, cf("1", "plate oscillation cycles")),
    }


def heap_dataset(problem: HeapProblem, ev: Evolution) -> xr.Dataset:
    """The heap archive of a problem resolved from a scene (its `origin`): h~ over (t, x) in a
    slice, with the heap of (2.12) beside it, and over (t, x, z) in plan view."""
    o = problem.origin
    plan = ev.grid.ndim == 2
    slopes = np.array([steepest_face_slope(row, ev.grid.array_spacing) for row in ev.h])
    height = cf("1", "bed height above the flat bed, h/W")
    data = (
        {"h": (("t", "x", "z"), np.transpose(ev.h, (0, 2, 1)), height)}
        if plan
        else {
            "h": (("t", "x"), ev.h, height),
            "h_2_12": (
                ("t", "x"),
                theory.heap_linear(ev.x[None, :], ev.t[:, None]),
                cf("1", "heap of eq. (2.12) (paper-linear under eq. 2.1), h/W"),
            ),
        }
    )
    steepest = f"steepest face slope max|{'grad h' if plan else 'dh/dx'}| (heap/slope.py)"
    coords = {
        "t": ("t", ev.t, {**cf("1", "dimensionless time t/tau"), "standard_name": "time"}),
        "x": ("x", ev.x, cf("1", "distance from the plate centre along the plate, x/W")),
    }
    if plan:
        coords["z"] = ("z", ev.z, cf("1", "distance from the centreline across the plate, z/W"))
    ds = xr.Dataset(
        {
            **data,
            "slope_max": ("t", np.array(slopes), cf("1", steepest)),
        },
        coords=coords | _in_seconds(o, ev.t),  # h.set_xindex("time_s").sel(time_s=...)
    )
    ds.attrs = {**o.attrs, "wall_time_s": float(ev.wall_s)}
    # the attributes every heap archive carries (docs/design.md, "Contracts and the command line")
    ds.attrs.update(
        model=o.model,
        pressure=o.pressure,
        bed_field=o.bed_field,
        scheme=problem.scheme.name,
        cells=int(ev.x.size),
        tau_s=float(o.tau),
        p0_pa=float(o.p0),
        stop=ev.stop,
        t_stop=float(ev.t[-1]),
        repose_slope=float(problem.repose_slope),
        steps=int(ev.steps),
    )
    if plan:
        ds.attrs.update(cells_z=int(ev.z.size), plate_half_span_w=float(o.half_span))
    # the peaks along the centre line z~ = 0 (row 0 in plan view); x~ = 0 is the plate's centre
    peaks = heap_peaks(ev.x, ev.h[-1].reshape(-1, ev.x.size)[0])
    ds.attrs["heap_peaks_x"] = " ".join(f"{p:.4f}" for p in peaks)
    ds.attrs["heap_count"] = heap_count(peaks)  # beneath the plate, |x~| <= 1
    return ds

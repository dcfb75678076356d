"""Bed pressure of a finished OpenFOAM run, the archive pressure.nc of the CFD tier
(docs/design.md, "Bed pressure analysis" and "Contracts and the command line"; the tier,
`pipeline.tiers.foam`, names it and writes it).

The case probes the kinematic pressure in the bed at every time step, read as six lines in
the bed (`pipeline.foam.sampling`). Over the last whole period(s) each sampled point is fitted
as

    p(t) = p_mean + p_s sin(2 pi f t) + p_c cos(2 pi f t) + residual,

with p = rho_f * (kinematic p) [Pa]. p_s is in phase with the plate displacement A sin(2 pi f t)
(the largest suction is -p_s, at the plate's lowest point) and is what the heap model uses; eq.
(2.1) has p_s = P0 e^{pi y/2W} cos(pi x/2W), p_c = 0, P0 = (64/pi) rho_f A W f^2 W/H.

The headline number is the projection of p_s on the mode of (2.1),

    Pi = (2/W) int_0^W p_s(x) cos(pi x / 2W) dx / P0        [-],

which is 1 for (2.1) itself (`pipeline.bed.projection_ratio`).

Layout of the archive (every variable and coordinate has `units` and `long_name`):
  coords   time [s], x [m] (bed-surface points), depth [m] (down the column at x = x[0]),
           y_bed [m] and x_bed [m] (the sampled rows in the porous zone)
  p_bed(time, x)                       rho * kinematic p on the bed surface [Pa]
  p_mean, p_s, p_c, residual (x)       the first-harmonic fit on the surface [Pa]
  p_theory(x)                          (2.1) at y = 0, coefficient of sin(2 pi f t) [Pa]
  p_s_depth, p_theory_depth,
  p_extension_depth (depth)            sampled, (2.1) and harmonic-extension decay [Pa]
  p_s_bed(y_bed, x_bed)                p_s on the surface and the four bed lines [Pa]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from pipeline import archive, theory
from pipeline.archive import cf
from pipeline.bed import BedPressure, modes_for, projection_ratio
from pipeline.errors import HeapfoamError, OptionError
from pipeline.foam.foamcase import FoamCase
from pipeline.foam.sampling import (
    BED_LINE_FRACTIONS,
    COLUMN,
    GRID,
    LINES,
    SAMPLE_OFFSET,
    SURFACE,
    SampledSet,
    grid_axes,
)
from pipeline.harmonic import Harmonic, first_harmonic
from pipeline.scene import Scene

Array = NDArray[np.float64]

UNSETTLED_FIT_PERIODS = 2  # a run that is not periodic is fitted over this many periods
# Scene values a case's `parameters` must repeat; a mismatch means the case is another scene's.
CHECKED_PARAMETERS = {
    "plateHalfWidth": lambda s: s.plate.half_width,
    "tankHalfWidth": lambda s: s.tank.half_width,
    "bedDepth": lambda s: s.tank.bed_depth,
    "gapHeight": lambda s: s.gap.height,
    "amplitude": lambda s: s.forcing.amplitude,
    "frequency": lambda s: s.forcing.frequency,
}


@dataclass(frozen=True)
class FitWindow:
    """The fitted samples: the last `periods` whole periods, (t1 - periods T, t1]."""

    start: float  # t0 [s], excluded
    end: float  # t1 [s], included
    periods: int
    keep: NDArray[np.bool_]  # which sampled times fall in the window


def fit_window(time: Array, frequency: float, *, periods: int = 1, back: int = 0) -> FitWindow:
    """The window of the last `periods` whole periods, shifted `back` periods earlier.

    Membership allows half a sampling interval: OpenFOAM names its time folders with 8
    significant digits, so the sample that opens a window (t = t0, the same phase as t1) can
    land either side of t0 by ~1e-9 s, and it must not be fitted twice.
    """
    if periods < 1:
        raise OptionError(f"periods = {periods}: need 1 or more")
    t = np.asarray(time, float)
    if t.size < 4:
        raise HeapfoamError(f"{t.size} sampled times; the harmonic fit needs a whole period")
    period = 1.0 / frequency
    step = float(np.median(np.diff(t)))
    t1 = float(t[-1]) - back * period
    t0 = t1 - periods * period
    # A whole period is held if its first sample is one interval after t0 (at most).
    if t[0] > t0 + 1.5 * step:
        raise HeapfoamError(
            f"the samples span {(t[-1] - t[0] + step) / period:.3g} periods of {period:.6g} s; "
            f"fitting {periods} period(s), {back} back from the end, needs "
            f"{periods + back}: run the case longer"
        )
    keep = (t > t0 + 0.5 * step) & (t <= t1 + 0.5 * step)
    return FitWindow(t0, t1, periods, keep)


def fit(time: Array, p: Array, frequency: float, window: FitWindow) -> Harmonic:
    """First harmonic (pipeline.harmonic) of p[time, ...] over `window`."""
    keep = window.keep
    return first_harmonic(
        np.asarray(time, float)[keep],
        np.asarray(p, float)[keep],
        frequency,
        periods=window.periods,
    )


def numeric_parameters(parameters: Mapping[str, Any]) -> dict[str, float]:
    """The numbers among a case's `parameters` (FoamCase.parameters), as floats; words and
    lists are left out."""
    return {
        name: float(value)
        for name, value in parameters.items()
        if isinstance(value, int | float) and not isinstance(value, bool)
    }


def check_case_matches(scene: Scene, parameters: dict[str, float], case_dir: Path) -> None:
    """Refuse a case whose `parameters` describe another scene (relative mismatch > 1e-6)."""
    for key, value_of in CHECKED_PARAMETERS.items():
        if key not in parameters:
            continue
        want, got = value_of(scene), parameters[key]
        if not math.isclose(want, got, rel_tol=1e-6):
            raise HeapfoamError(
                f"{case_dir}: parameters has {key} = {got:.6g}, but scene {scene.name!r} "
                f"needs {want:.6g}: the case was made for another scene"
            )


# --- reading the sets ------------------------------------------------------------------------


@dataclass(frozen=True)
class BedSamples:
    """The six bed sets at the times they all hold, as pressures rho * (kinematic p) [Pa]."""

    times: Array  # [s]
    x: Array  # points of the surface line [m]
    depth: Array  # points of the column, depth below the surface (-y) [m]
    x_bed: Array  # points of the bed lines [m]
    surface: Array  # (time, x) [Pa]
    column: Array  # (time, depth) [Pa]
    lines: tuple[Array, ...]  # bedLine1..4, each (time, x_bed) [Pa]


def _common_times(sets: list[SampledSet]) -> Array:
    """Times every set holds (an interrupted step can lack some sets)."""
    common = sets[0].time
    for s in sets[1:]:
        common = np.intersect1d(common, s.time)
    return common


def _on(s: SampledSet, times: Array) -> Array:
    return s.p[np.isin(s.time, times)]


def read_bed(case: FoamCase, density: float) -> BedSamples:
    """The bed sampling of a case (pipeline.foam.sampling) in pascals, rho = `density` [kg/m^3]."""
    sets = case.read_sets()
    surface, column = sets[SURFACE], sets[COLUMN]
    lines = [sets[name] for name in LINES]
    for line in lines:
        if not np.allclose(line.coord, lines[0].coord, rtol=0, atol=1e-9):
            raise HeapfoamError(f"{case.path}: the bed lines are not sampled at the same x")
    times = _common_times([surface, column, *lines])
    return BedSamples(
        times=times,
        x=surface.coord,
        depth=-column.coord,
        x_bed=lines[0].coord,
        surface=density * _on(surface, times),
        column=density * _on(column, times),
        lines=tuple(density * _on(line, times) for line in lines),
    )


# --- choosing the window and fitting ---------------------------------------------------------


@dataclass(frozen=True)
class BedFit:
    """The first harmonic of every sampled bed point over one window, and its periodicity."""

    window: FitWindow
    surface: Harmonic
    column: Harmonic
    lines: tuple[Harmonic, ...]
    change: float  # max|p_s - p_s(window before)| / max|p_s| on the surface [-]; NaN: unknown
    periodic: str  # "yes" (change <= tolerance), "no", "unknown" (no window before)


def periodic_change(bed: BedSamples, frequency: float, top: Harmonic, periods: int) -> float:
    """The surface p_s of `top` against the same fit one window earlier [-]; NaN when the
    samples hold no earlier window."""
    try:
        earlier = fit_window(bed.times, frequency, periods=periods, back=periods)
        before = fit(bed.times, bed.surface, frequency, earlier)
        return float(np.max(np.abs(top.p_s - before.p_s)) / np.max(np.abs(top.p_s)))
    except HeapfoamError:
        return math.nan


def fit_bed(bed: BedSamples, frequency: float, *, periods: int, tolerance: float) -> BedFit:
    """Every set fitted over the last `periods` whole periods; periodic if the change from
    the window before is at most `tolerance` [-]."""
    window = fit_window(bed.times, frequency, periods=periods)
    top = fit(bed.times, bed.surface, frequency, window)
    column = fit(bed.times, bed.column, frequency, window)
    lines = tuple(fit(bed.times, line, frequency, window) for line in bed.lines)
    change = periodic_change(bed, frequency, top, periods)
    periodic = "unknown" if math.isnan(change) else ("yes" if change <= tolerance else "no")
    return BedFit(window, top, column, lines, change, periodic)


def choose_fit(
    bed: BedSamples, frequency: float, *, tolerance: float, periods: int | None = None
) -> BedFit:
    """The fit over `periods` periods; by default over the last one, or over the last
    UNSETTLED_FIT_PERIODS if that one is not periodic, unless the run is too short to compare
    the longer window with the one before it (then the one-period fit stays)."""
    if periods is not None:
        return fit_bed(bed, frequency, periods=periods, tolerance=tolerance)
    last = fit_bed(bed, frequency, periods=1, tolerance=tolerance)
    if last.periodic != "no":
        return last
    longer = fit_bed(bed, frequency, periods=UNSETTLED_FIT_PERIODS, tolerance=tolerance)
    return last if longer.periodic == "unknown" else longer


# --- assembling pressure.nc ------------------------------------------------------------------


def _line_heights(scene: Scene, parameters: dict[str, float]) -> list[float]:
    """y of the surface line and bedLine1..4 [m], from `parameters` where it has them."""
    D = scene.tank.bed_depth
    ys = [parameters.get("sampleYSurface", -SAMPLE_OFFSET)]
    for i, frac in enumerate(BED_LINE_FRACTIONS, start=1):
        ys.append(parameters.get(f"bedLineY{i}", -frac * D))
    return ys


def bed_dataset(
    scene: Scene, bed: BedSamples, fitted: BedFit, *, x_column: float, heights: list[float]
) -> xr.Dataset:
    """The variables and coordinates of pressure.nc (module docstring), without attributes.

    `heights` are y [m] of the surface line and the bed lines, `x_column` [m] the column's x.
    """
    f = scene.forcing.frequency
    top, x, depth = fitted.surface, bed.x, bed.depth
    quarter = 0.25 / f  # sin(2 pi f t) = 1, cos = 0: (2.1) gives its in-phase amplitude
    # Surface and lines share x in the template; the surface row is moved onto the line points
    # (a no-op there) so that p_s_bed is one rectangular grid.
    bed_rows = [np.interp(bed.x_bed, x, top.p_s)] + [r.p_s for r in fitted.lines]
    order = np.argsort(heights)
    pa = "Pa"
    ds = xr.Dataset(
        {
            "p_bed": (
                ("time_s", "x"),
                bed.surface,
                cf(pa, "dynamic pressure at the bed surface (rho_f times OpenFOAM's p)"),
            ),
            "p_mean": ("x", top.mean, cf(pa, "mean bed-surface pressure over the fit")),
            "p_s": (
                "x",
                top.p_s,
                cf(pa, "bed-surface pressure in phase with the plate, coefficient of sin"),
            ),
            "p_c": (
                "x",
                top.p_c,
                cf(pa, "bed-surface pressure in quadrature with the plate, coefficient of cos"),
            ),
            "residual": (
                "x",
                top.residual,
                cf(pa, "rms over the fit window of what the first harmonic leaves"),
            ),
            "p_theory": (
                "x",
                theory.pressure(scene, x, 0.0, quarter),
                cf(pa, "eq. (2.1) at y = 0, coefficient of sin: P0 cos(pi x/2W)"),
            ),
            "p_s_depth": (
                "depth",
                fitted.column.p_s,
                cf(pa, "in-phase pressure down the bed column at x = x_column"),
            ),
            "p_theory_depth": (
                "depth",
                theory.pressure(scene, x_column, -depth, quarter),
                cf(pa, "eq. (2.1) at x = x_column: P0 exp(-pi depth/2W) cos(pi x/2W)"),
            ),
            "p_s_bed": (
                ("y_bed", "x_bed"),
                np.asarray(bed_rows)[order],
                cf(pa, "in-phase pressure sampled in the porous bed (surface and bed lines)"),
            ),
        },
        coords={
            "time_s": ("time_s", bed.times, cf("s", "time since the plate started")),
            "x": ("x", x, cf("m", "distance from the plate centre along the bed surface")),
            "depth": (
                "depth",
                depth,
                {**cf("m", "depth below the bed surface, -y"), "positive": "down"},
            ),
            "y_bed": (
                "y_bed",
                np.asarray(heights)[order],
                {
                    **cf("m", "height of a sampled bed row (y = 0: surface)"),
                    "positive": "up",
                },
            ),
            "x_bed": ("x_bed", bed.x_bed, cf("m", "distance from the plate centre")),
        },
    )
    surface = BedPressure(
        tier="",
        x=x,
        p_s=top.p_s,
        p0=theory.pressure_amplitude(scene),
        half_width=scene.plate.half_width,
        length=scene.tank.half_width,
        bed_depth=scene.tank.bed_depth,
    )
    ds["p_extension_depth"] = (
        "depth",
        surface.extension_column(x_column, depth, modes=modes_for(scene)),
        cf(pa, "harmonic extension of p_s into a bed of depth D, at x = x_column"),
    )
    return ds


def fit_attributes(
    scene: Scene, bed: BedSamples, fitted: BedFit, *, x_column: float
) -> dict[str, object]:
    """The global attributes of pressure.nc that describe the fit (docs/design.md,
    "Contracts and the command line")."""
    W, L, D = scene.plate.half_width, scene.tank.half_width, scene.tank.bed_depth
    f = scene.forcing.frequency
    P0 = theory.pressure_amplitude(scene)
    top, x, times = fitted.surface, bed.x, bed.times
    proj_s = projection_ratio(x, top.p_s, W, P0)
    proj_c = projection_ratio(x, top.p_c, W, P0)
    amplitude = np.hypot(top.p_s, top.p_c)
    rel_residual = float(np.sqrt(np.sum(top.residual**2) / np.sum(0.5 * amplitude**2)))
    return {
        "p0_pa": float(P0),
        "projection_ratio": proj_s,
        "projection_ratio_c": proj_c,
        "phase_lag_rad": float(math.atan2(-proj_c, proj_s)),
        "phase_lag_centre_rad": float(math.atan2(-top.p_c[0], top.p_s[0])),
        "phase_lag_convention": (
            "p = R sin(2 pi f t - lag); phase_lag_rad from the projections of p_s and p_c on "
            "cos(pi x/2W) over [0, W], phase_lag_centre_rad at x = x[0]; > 0: pressure lags"
        ),
        "harmonic_residual": rel_residual,
        "fit_t0_s": fitted.window.start,
        "fit_t1_s": fitted.window.end,
        "fit_periods": int(fitted.window.periods),
        "sampled_periods": float((times[-1] - times[0] + np.median(np.diff(times))) * f),
        "periodic_change": fitted.change,
        "periodic_tolerance": float(scene.mesh.periodic_tolerance),
        "periodic": fitted.periodic,
        "x_column_m": x_column,
        "tank_half_width_m": float(L),
        "bed_depth_m": float(D),
        "plate_half_width_m": float(W),
    }


def extract(
    scene: Scene,
    case_dir: Path,
    *,
    cfd_wall_s: float | None = None,
    cells: int | None = None,
    periods: int | None = None,
) -> xr.Dataset:
    """Build pressure.nc (docs/design.md, "Bed pressure analysis" and "Contracts and the
    command line") from the bed sampling of a finished case.

    The first harmonic is fitted over the last `periods` whole periods; by default the last
    one, or the last UNSETTLED_FIT_PERIODS if the run never became periodic, so that its
    period-to-period scatter averages out (a run too short to compare that window with the one
    before keeps the one-period fit; `choose_fit`). Periodicity is measured, not assumed: the
    same fit one window earlier gives `periodic_change` = max|p_s - p_s(window before)| /
    max|p_s| on the surface, compared with the scene's mesh.periodic_tolerance (attribute
    `periodic` = "yes", "no", or "unknown" when the run holds too few periods). `cells` and
    `cfd_wall_s` default to what the case records (constant/polyMesh/owner, log.pimpleFoam);
    -1 and NaN when it records nothing.
    """
    case = FoamCase(case_dir)
    parameters = numeric_parameters(case.parameters)
    check_case_matches(scene, parameters, case.path)
    bed = read_bed(case, scene.fluid.density)
    fitted = choose_fit(
        bed, scene.forcing.frequency, tolerance=scene.mesh.periodic_tolerance, periods=periods
    )
    x_column = float(parameters.get("sampleXStart", bed.x[0]))
    ds = bed_dataset(
        scene, bed, fitted, x_column=x_column, heights=_line_heights(scene, parameters)
    )
    wall = float(case.clock_time() if cfd_wall_s is None else cfd_wall_s)
    recorded_cells = case.cells if cells is None else cells
    # The archive's wall time is the CFD's: extracting takes a fraction of a second.
    ds.attrs = archive.provenance(
        scene, wall_time_s=wall, title=f"bed pressure of {scene.name} (OpenFOAM)"
    )
    ds.attrs.update(
        case=str(case.path),
        **fit_attributes(scene, bed, fitted, x_column=x_column),
        cells=int(-1 if recorded_cells is None else recorded_cells),
        cfd_wall_s=wall,
    )
    return ds


# --- the 3D case's bed-surface grid ----------------------------------------------------------


@dataclass(frozen=True)
class SurfaceGrid:
    """The first harmonic of the bed-surface pressure over (x, z), fitted over the window of
    the centreline's fit: each variable (z, x) [Pa]."""

    x: Array  # [m]
    z: Array  # [m]
    fit: Harmonic


def surface_grid(scene: Scene, case_dir: Path, *, fit_t1: float, periods: int) -> SurfaceGrid:
    """The `bedGrid` set of a 3D case (pipeline.foam.sampling), fitted over the `periods`
    whole periods ending at `fit_t1` [s] (the centreline fit's window, `extract`)."""
    case = FoamCase(case_dir)
    params = case.required_parameters()
    nx, nz = int(params["nSampleX"]), int(params["nSampleZ"])
    s = case.read_set(GRID)
    if s.coord.size != nx * nz:
        raise HeapfoamError(
            f"{case.path}: set {GRID} holds {s.coord.size} points, the grid {nz} x {nx}"
        )
    f = scene.forcing.frequency
    keep = s.time <= fit_t1 + 0.25 / (f * float(params["stepsPerPeriod"]))
    window = fit_window(s.time[keep], f, periods=periods)
    p = scene.fluid.density * s.p[keep].reshape(-1, nz, nx)
    harmonic = fit(s.time[keep], p, f, window)
    return SurfaceGrid(*grid_axes(params), harmonic)

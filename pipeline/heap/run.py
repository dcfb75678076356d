"""From a scene and a pressure tier to a heap archive (DESIGN section 8, heap*.nc)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import xarray as xr

from pipeline import archive, theory
from pipeline.archive import cf
from pipeline.errors import OptionError, SceneError
from pipeline.heap.field import BedField, ModalField
from pipeline.heap.foamfield import SampledField, harmonic_extension, modes_for
from pipeline.heap.model import make_model
from pipeline.heap.peaks import heap_count, heap_peaks
from pipeline.heap.schemes import get_scheme
from pipeline.heap.solve import Evolution, evolve, steepest_slope
from pipeline.scene import Scene

BED_FIELDS = ("sampled", "extension")


def pressure_archive(scene: Scene, tier: str, runs: Path) -> Path:
    """Where a tier's bed-pressure archive lives."""
    name = {"foam": "pressure.nc", "potential": "pressure-potential.nc"}[tier]
    return runs / scene.name / name


def _archived(scene: Scene, tier: str, runs: Path, bed_field: str) -> BedField:
    path = pressure_archive(scene, tier, runs)
    if not path.is_file():
        flag = " --tier potential" if tier == "potential" else ""
        raise OptionError(
            f"--pressure {tier} needs {path}; make it with `heapfoam extract {scene.name}{flag}`"
        )
    ds = archive.read(path)
    if scene.plate.kind == "flexible":
        # Where a bending plate makes p_s change sign, that part of the bed is sucked in the
        # other half of the cycle: each part fails under its own suction, so the mobile-phase
        # field is |p_s| (the construction behind (4.1) and (4.3)), extended harmonically.
        return harmonic_extension(ds.assign(p_s=abs(ds["p_s"])), scene)
    if bed_field == "sampled" and "p_s_bed" in ds:
        return SampledField.from_dataset(ds, scene)
    return harmonic_extension(ds, scene)


# The paper's suction for a flexible plate regarded as two or three rigid plates (section 4.2).
PAPER_FORMS: dict[str, Callable[..., np.ndarray]] = {
    "two-plates": theory.two_heap_pressure,  # (4.1)
    "three-plates": theory.three_heap_pressure,  # (4.3)
}
FORM_SAMPLES = 2001  # surface samples over the tank for the cosine series


def paper_form_field(scene: Scene, form: str) -> ModalField:
    """The bed field g = -p'/P0 of (4.1) or (4.3) at y = 0 beneath the plate (x <= W), zero
    beyond it, extended harmonically into the bed as the CFD tiers' profiles are.

    Both forms vanish at the plate edge, so the profile is continuous there. On 0 <= x <= W
    both are suction everywhere (g >= 0): (4.3)'s second branch is -cos(3 pi x/2W), so the
    pair is |cos(3 pi x/2W)|, the rectified field the CFD tiers get. The decay into the bed is
    Laplace's, cosh(k (y~ + D~)) for each mode, not the exp(pi y/2W) that (4.1) and (4.3)
    print, which is not harmonic with their wavenumbers pi/W and 3 pi/2W.

    Resolution: the forms are kinked (at x = 0 mirrored, W/3 and W), and an analytic profile
    carries no sampling noise, so the series goes down to four heap cells (`heap.cells` // 4
    modes) rather than to the gap H of `modes_for`: at H the series rings and (4.3) gives six
    heaps instead of three (measured, flexible-90hz, 200 heap cells). The counts, 2 and 3,
    hold from 50 to 200 modes; the stop time does not converge with them, the kinks' uplift
    growing with every mode (for (4.1): t~ = 0.0154, 0.0095, 0.0075, 0.0025 at 24, 50, 100,
    200 modes).
    """
    if form not in PAPER_FORMS:
        raise OptionError(f"unknown paper form {form!r}; allowed: {', '.join(PAPER_FORMS)}")
    W, L, D = scene.plate.half_width, scene.tank.half_width, scene.tank.bed_depth
    x = np.linspace(0.0, L, FORM_SAMPLES)
    g = -PAPER_FORMS[form](scene, x, np.zeros_like(x)) / theory.pressure_amplitude(scene)
    g = np.where(x <= W, g, 0.0)
    modes = max(modes_for(scene), scene.heap.cells // 4)
    return ModalField.from_profile(x / W, g, length=L / W, depth=D / W, modes=modes)


# Each pressure tier turns a scene into a dimensionless bed field g = p_s / P0.
TIERS: dict[str, Callable[[Scene, Path, str], BedField]] = {
    "theory": lambda scene, runs, bed_field: ModalField.theory(),
    "potential": lambda scene, runs, bed_field: _archived(scene, "potential", runs, "extension"),
    "foam": lambda scene, runs, bed_field: _archived(scene, "foam", runs, bed_field),
    "two-plates": lambda scene, runs, bed_field: paper_form_field(scene, "two-plates"),
    "three-plates": lambda scene, runs, bed_field: paper_form_field(scene, "three-plates"),
}


def bed_field(scene: Scene, pressure: str, runs: Path, field: str = "sampled") -> BedField:
    """The bed field of a tier; `field` picks the CFD's sampled porous zone or the harmonic
    extension of its surface profile (the potential tier has only the latter)."""
    if pressure not in TIERS:
        raise OptionError(f"unknown pressure tier {pressure!r}; allowed: {', '.join(TIERS)}")
    if field not in BED_FIELDS:
        raise OptionError(f"unknown bed field {field!r}; allowed: {', '.join(BED_FIELDS)}")
    return TIERS[pressure](scene, runs, field)


def mobile_depth(scene: Scene) -> float:
    """The depth of the moving layer d~ = d/W for `exner`."""
    W = scene.plate.half_width
    choice = scene.heap.mobile_depth
    if choice == "half-width":
        return 1.0
    if choice == "bed":
        return scene.tank.bed_depth / W
    fail = theory.failure(scene)
    if not fail.fails:
        raise SceneError(
            f"[heap] mobile_depth = 'failure', but the bed of {scene.name!r} does not fail "
            f"(weight/suction gradient = {fail.weight_ratio:.3g} >= 1); use 'half-width' or 'bed'"
        )
    return fail.depth / W


def run_heap(
    scene: Scene,
    *,
    pressure: str = "theory",
    field: str = "sampled",
    runs: Path = Path("runs"),
    progress: bool = False,
) -> xr.Dataset:
    """Grow the heap of `scene` on the bed field of a pressure tier; return its archive."""
    h = scene.heap
    bed = bed_field(scene, pressure, runs, field)
    model = make_model(h.model, bed, mobile_depth=mobile_depth(scene))
    scheme = get_scheme(h.scheme)
    repose = math.tan(math.radians(scene.bed.repose_angle))
    W = scene.plate.half_width
    ev = evolve(
        model,
        scheme,
        length=bed.length,
        cells=h.cells,
        repose_slope=repose,
        t_end=None if math.isnan(h.t_end) else h.t_end,
        output_interval=h.output_interval,
        h_max=(scene.gap.height - scene.forcing.amplitude) / W,
        cfl=None if math.isnan(h.cfl) else h.cfl,
        progress=progress,
    )
    used = {"theory": "analytic", "potential": "extension"}.get(pressure, field)
    if pressure in PAPER_FORMS:
        used = "extension"
    elif pressure != "theory" and scene.plate.kind == "flexible":
        used = "rectified extension"
    return heap_dataset(scene, ev, pressure=pressure, bed_field=used, repose_slope=repose)


def heap_dataset(
    scene: Scene, ev: Evolution, *, pressure: str, bed_field: str, repose_slope: float
) -> xr.Dataset:
    tau = theory.tau(scene)
    dx = ev.x[1] - ev.x[0]
    slopes = np.array([steepest_slope(row, dx) for row in ev.h])
    ds = xr.Dataset(
        {
            "h": (
                ("t", "x"),
                ev.h,
                cf("1", "bed height above the flat bed, h/W"),
            ),
            "h_2_12": (
                ("t", "x"),
                theory.heap_linear(ev.x[None, :], ev.t[:, None]),
                cf("1", "heap of eq. (2.12) (paper-linear under eq. 2.1), h/W"),
            ),
            "slope_max": ("t", slopes, cf("1", "steepest slope max|dh/dx|")),
            "time_s": ("t", ev.t * tau, cf("s", "physical time t~ tau")),
            "cycles": (
                "t",
                ev.t * tau * scene.forcing.frequency,
                cf("1", "plate oscillation cycles"),
            ),
        },
        coords={
            "t": (
                "t",
                ev.t,
                {**cf("1", "dimensionless time t/tau"), "standard_name": "time"},
            ),
            "x": ("x", ev.x, cf("1", "distance from the plate centre x/W")),
        },
    )
    ds.attrs = archive.provenance(scene, wall_time_s=ev.wall_s, title=f"heap of {scene.name}")
    ds.attrs.update(
        model=scene.heap.model,
        pressure=pressure,
        bed_field=bed_field,
        scheme=scene.heap.scheme,
        cells=int(scene.heap.cells),
        tau_s=float(tau),
        p0_pa=float(theory.pressure_amplitude(scene)),
        stop=ev.stop,
        t_stop=float(ev.t[-1]),
        repose_slope=float(repose_slope),
        steps=int(ev.steps),
    )
    peaks = heap_peaks(ev.x, ev.h[-1])
    ds.attrs["heap_peaks_x"] = " ".join(f"{p:.4f}" for p in peaks)  # x~, 0: on the centre line
    ds.attrs["heap_count"] = heap_count(peaks)  # beneath the plate, |x~| <= 1
    return ds

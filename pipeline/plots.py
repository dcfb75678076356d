"""Figures. Each takes archives (heap Datasets, the bed pressures read from pressure*.nc) and
returns a Figure; none recomputes physics. Tier styles are the table `LOOKS`, by tier name.

Figures are matplotlib's `Figure` objects, not pyplot's: saving one needs no global backend,
so importing this module leaves a notebook's backend alone."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr
from matplotlib import colormaps
from matplotlib.figure import Figure

from pipeline import theory
from pipeline.bed import BedPressure

PROFILES = 8  # profiles drawn in figure 2


def _equal_intervals(t: np.ndarray, count: int) -> np.ndarray:
    """Indices of archived times nearest to `count` equal intervals up to the last time; never
    the initial flat bed (a run that stops before its first output has only t = 0 and t_stop)."""
    wanted = np.linspace(0.0, t[-1], count + 1)[1:]
    picks = np.unique([int(np.argmin(np.abs(t - w))) for w in wanted])
    return picks[t[picks] > t[0]] if t.size > 1 else picks


def heap_profiles(ds: xr.Dataset) -> Figure:
    """The paper's figure 2: (a) h~ against x~ at equal t~ intervals, (2.12) dashed;
    (b) the same divided by the centre height."""
    fig, (ax_a, ax_b) = subplots(1, 2, figsize=(11, 4.2))
    t = ds["t"].values
    picks = _equal_intervals(t, PROFILES)
    colours = colormaps["viridis"](np.linspace(0.0, 0.9, picks.size))
    x = ds["x"].values
    for colour, i in zip(colours, picks, strict=True):
        h, ref = ds["h"].values[i], ds["h_2_12"].values[i]
        label = f"t~ = {t[i]:.3f}"
        ax_a.plot(x, h, color=colour, label=label)
        ax_a.plot(x, ref, color=colour, ls="--", lw=0.9)
        ax_b.plot(x, h / h[0], color=colour, label=label)
        ax_b.plot(x, ref / ref[0], color=colour, ls="--", lw=0.9)
    ax_a.set(xlabel="x / W", ylabel="h / W", title="(a) heap profiles (dashed: eq. 2.12)")
    ax_b.set(xlabel="x / W", ylabel="h / h(0)", title="(b) divided by the centre height")
    a = ds.attrs
    return _heap_finish(fig, (ax_a, ax_b), a, f"{a['cells']} cells, {_stop(a)}")


def _stop(a: dict) -> str:
    return f"stop at {a['stop']} (t~ = {a['t_stop']:.4f})"


def scales(p0_pa: float, tau_s: float) -> str:
    """The two scales every heap and pressure figure is drawn in: p / P0 and t~ = t / tau."""
    return f"P0 = {p0_pa:.4g} Pa, tau = {tau_s:.4g} s"


def _heap_scales(a: dict) -> str:
    """`scales` of a heap archive's attributes."""
    return scales(a["p0_pa"], a["tau_s"])


def _heap_finish(fig: Figure, axes: tuple[Any, ...], a: dict, detail: str) -> Figure:
    """A heap run's figure finished: each panel's zero line and grid, the first one's legend,
    the title naming its scene, model, pressure and scheme, then `detail` and the scales."""
    for ax in axes:
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle(
        f"{a['scene_name']}: model {a['model']}, pressure {a['pressure']}, scheme {a['scheme']}, "
        f"{detail}; {_heap_scales(a)}",
        fontsize=9,
    )
    return fig


def subplots(rows: int, cols: int, *, figsize: tuple[float, float]) -> tuple[Figure, Any]:
    """pyplot's subplots without pyplot: a constrained-layout Figure and its axes."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(rows, cols)


def save(fig: Figure, path) -> None:
    """Write `fig` (PNG by the path's suffix, through Agg: no display needed)."""
    fig.savefig(path, dpi=120)
    if fig.canvas.manager is not None:  # a pyplot figure (bench's): let pyplot forget it
        import matplotlib.pyplot as plt

        plt.close(fig)


@dataclass(frozen=True)
class Look:
    """How a tier is drawn and named in the figures and the summary's tables."""

    colour: str = "tab:green"
    ls: str = ":"  # line style
    marker: str = "x"  # in the Pareto figures
    heap_label: str = ""  # the flexible plate's heap table ("" : "<tier>: heap model")


# The tiers' looks by name; a tier not in the table (a new one, a test's) is drawn dotted green.
LOOKS: dict[str, Look] = {
    "theory": Look("k", "--", "s", "(2.1), one rigid plate: heap model"),
    "potential": Look("tab:blue", "-.", "^", "potential flow, bending beam: heap model"),
    "potential3d": Look(
        "tab:purple",
        "--",
        "D",
        "3D potential flow, the scene's plate shape (`[plate] model`): heap model",
    ),
    "foam": Look("tab:red", "-", "o", "OpenFOAM, bending beam: heap model"),
    "foam3d": Look("tab:brown", "-", "s", "OpenFOAM in 3D: heap model"),
    "two-plates": Look(heap_label="(4.1), two rigid plates: heap model"),
    "three-plates": Look(heap_label="(4.3), three rigid plates: heap model"),
}


def look(tier: str) -> Look:
    """A tier's look (`LOOKS`), the default for a tier the table does not know."""
    return LOOKS.get(tier, Look())


def marker(tier: str) -> str:
    return look(tier).marker


def heap_label(tier: str) -> str:
    return look(tier).heap_label or f"{tier}: heap model"


def _style(tier: str) -> dict[str, str]:
    """A tier's colour and line style (`look`)."""
    known = look(tier)
    return {"color": known.colour, "ls": known.ls}


def _pressure_panel(
    ax, reference: BedPressure, pressures: dict[str, BedPressure], half_width: float, p0: float
) -> None:
    """p_s / P0 against x / W for (2.1) and each tier's bed pressure along its centreline;
    the quadrature part where a tier has one, the periodic array where a tier solved it."""
    for tier, bed in {reference.tier: reference, **pressures}.items():
        line = bed.centreline()
        label = f"{tier}, projection {bed.attrs['projection_ratio']:.4f}"
        if bed is reference:
            label = f"{tier} (2.1), projection 1"
        ax.plot(line.x / half_width, line.p_s / p0, label=label, **_style(tier))
        if "p_s_periodic" in bed.extra:
            ax.plot(
                bed.extra["x_gap"].values / half_width,
                bed.extra["p_s_periodic"].values / p0,
                color="tab:cyan",
                ls=":",
                label=f"{tier}, periodic array (p = 0 at x = W)",
            )
        if line.p_c is not None and np.any(line.p_c != 0.0):
            ax.plot(
                line.x / half_width,
                line.p_c / p0,
                color=_style(tier)["color"],
                ls=":",
                lw=0.9,
                label=f"{tier}, quadrature p_c",
            )
    ax.axvline(1.0, color="0.6", lw=0.6)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel="x / W", ylabel="p_s / P0", title="(a) in-phase bed-surface pressure")


def _decay_panel(
    ax, reference: BedPressure, pressures: dict[str, BedPressure], half_width: float
) -> None:
    """The decay of p_s into the bed below the plate centre: each tier's column (sampled, or
    the harmonic extension of its surface), and (2.1)'s exp(pi y / 2W)."""
    depth = None
    for tier, bed in pressures.items():
        if "p_s_depth" not in bed.extra:
            continue
        depth = bed.extra["depth"].values / half_width
        p = bed.extra["p_s_depth"].values
        label = f"{tier}, {'sampled' if bed.interior is not None else 'harmonic extension'}"
        ax.plot(p / p[0], -depth, label=label, **_style(tier))
        if "p_extension_depth" in bed.extra:
            e = bed.extra["p_extension_depth"].values
            ax.plot(
                e / p[0],
                -depth,
                color="tab:orange",
                ls="-.",
                label=f"{tier}, harmonic extension of its surface",
            )
    if depth is not None:
        decay = reference.field(np.zeros_like(depth), -depth)
        label = f"{reference.tier} (2.1): exp(pi y / 2W)"
        ax.plot(decay / decay[0], -depth, label=label, **_style(reference.tier))
    ax.set(xlabel="p_s(y) / p_s(0) at x = 0", ylabel="y / W", title="(b) decay into the bed")


def along_x(ds: xr.Dataset) -> np.ndarray:
    """h~(t~, x~) of a heap archive: a plan view's centreline z = 0, a 1D heap as it is."""
    h = ds["h"]
    return (h.isel(z=0) if "z" in h.dims else h).transpose("t", "x").values


def common_time(heaps: dict[str, xr.Dataset]) -> float:
    """The latest t~ every heap archived (their outputs fall on the same multiples of the
    output interval), else the earliest stop."""
    times = [ds["t"].values for ds in heaps.values()]
    shared = times[0]
    for t in times[1:]:
        shared = np.intersect1d(shared, t)
    shared = shared[shared > 0.0]
    return float(shared[-1]) if shared.size else min(float(t[-1]) for t in times)


def _heap_panel(ax, heaps: dict[str, xr.Dataset]) -> None:
    """Heap profiles driven by each pressure tier at one t~ (`common_time`), named in the
    title; a heap that did not archive it is drawn at its nearest time, named in its label."""
    t_common = common_time(heaps)
    for tier, ds in heaps.items():
        i = int(np.argmin(np.abs(ds["t"].values - t_common)))
        t_i = float(ds["t"].values[i])
        label = f"{tier} pressure" + ("" if t_i == t_common else f", t~ = {t_i:.4g}")
        ax.plot(ds["x"].values, along_x(ds)[i], label=label, **_style(tier))
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel="x / W", ylabel="h / W", title=f"(c) heap profiles at t~ = {t_common:.4g}")


def comparison(
    reference: BedPressure,
    pressures: dict[str, BedPressure],
    heaps: dict[str, xr.Dataset],
    *,
    scene,
) -> Figure:
    """compare.png: bed pressure, its decay, heap profiles, centre height, tier by tier, with
    (2.1) (`reference`) drawn in every panel that has it."""
    fig, axes = subplots(2, 2, figsize=(12, 8.5))
    W = scene.plate.half_width
    _pressure_panel(axes[0, 0], reference, pressures, W, reference.p0)
    _decay_panel(axes[0, 1], reference, pressures, W)
    _heap_panel(axes[1, 0], heaps)
    ax = axes[1, 1]
    for tier, ds in heaps.items():
        ax.plot(ds["t"].values, along_x(ds)[:, 0], label=tier, **_style(tier))
    ax.set(xlabel="t~ = t / tau", ylabel="h(0) / W", title="(d) centre height")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        f"{scene.name}: bed pressure and heaps by tier; {scales(reference.p0, theory.tau(scene))}",
        fontsize=10,
    )
    return fig


def centre_height(heaps: dict[str, xr.Dataset]) -> Figure:
    """Centre height against t~, physical time and plate cycles."""
    fig, axes = subplots(1, 3, figsize=(13, 4))
    for tier, ds in heaps.items():
        h0 = along_x(ds)[:, 0]
        for ax, key in zip(axes, ("t", "time_s", "cycles"), strict=True):
            ax.plot(ds[key].values, h0, label=tier, **_style(tier))
    for ax, label in zip(axes, ("t~ = t / tau", "time [s]", "plate cycles"), strict=True):
        ax.set(xlabel=label, ylabel="h(0) / W")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    a = next(iter(heaps.values())).attrs  # one scene's heaps: one P0, one tau
    fig.suptitle(f"{a['scene_name']}: centre height of the heap; {_heap_scales(a)}", fontsize=10)
    return fig


def flexible_plate(pressures: dict[str, BedPressure], heap: xr.Dataset, *, scene) -> Figure:
    """In the manner of the paper's figures 5, 6 and 8: the plate's deflection (from the first
    bed pressure that records it), the bed pressure along the whole plate, and the heap
    profiles in time (mirrored about x = 0)."""
    fig, (ax_w, ax_p, ax_h) = subplots(3, 1, figsize=(7, 9))
    W = scene.plate.half_width
    shaped = next(bed for bed in pressures.values() if "w_plate" in bed.extra)
    x = shaped.extra["x_plate"].values / W
    w = shaped.extra["w_plate"].values / scene.forcing.amplitude
    ax_w.plot(np.concatenate([-x[::-1], x]), np.concatenate([w[::-1], w]), "k")
    ax_w.set(ylabel="w / A", title=f"(a) plate deflection at {scene.forcing.frequency:g} Hz")
    p0 = shaped.p0
    for tier, bed in pressures.items():
        line = bed.centreline()
        xs = line.x / W
        keep = xs <= 1.5
        ps = line.p_s[keep] / p0
        ax_p.plot(
            np.concatenate([-xs[keep][::-1], xs[keep]]),
            np.concatenate([ps[::-1], ps]),
            label=tier,
            **_style(tier),
        )
    ax_p.set(ylabel="p_s / P0", title="(b) in-phase bed pressure (suction where it peaks)")
    t = heap["t"].values
    xh = heap["x"].values
    keep = xh <= 1.5
    picks = _equal_intervals(t, PROFILES)
    colours = colormaps["viridis"](np.linspace(0.0, 0.9, picks.size))
    for colour, i in zip(colours, picks, strict=True):
        h = along_x(heap)[i][keep]
        ax_h.plot(
            np.concatenate([-xh[keep][::-1], xh[keep]]),
            np.concatenate([h[::-1], h]),
            color=colour,
            label=f"t~ = {t[i]:.3f}",
        )
    ax_h.set(
        xlabel="x / W",
        ylabel="h / W",
        title=f"(c) heaps driven by {heap.attrs['pressure']} pressure: "
        f"{heap.attrs['heap_count']} beneath the plate",
    )
    for ax in (ax_w, ax_p, ax_h):
        ax.axvline(-1.0, color="0.6", lw=0.6)
        ax.axvline(1.0, color="0.6", lw=0.6)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
    ax_p.legend(fontsize=8)
    ax_h.legend(fontsize=7, ncol=2)
    fig.suptitle(f"{scene.name}; {scales(p0, theory.tau(scene))}", fontsize=9)
    return fig


def plate_shapes(ds: xr.Dataset) -> Figure:
    """The plate FEM in water (`plate.fem_shapes`): its rod-driven wet modes (top row) and
    its forced shapes at the drive frequencies (bottom row) over the whole plate, nodal lines
    in black."""
    rows = (("mode", "w_mode"), ("frequency", "w_forced"))
    cols = max(ds.sizes["mode"], ds.sizes["frequency"])
    fig, axes = subplots(2, cols, figsize=(4.2 * cols, 3.4))
    x, z = ds["x"].values * 100.0, ds["z"].values * 100.0
    for row, (dim, name) in zip(axes, rows, strict=True):
        for ax, value in zip(row, ds[dim].values, strict=False):
            w = ds[name].sel({dim: value}).values
            image = ax.contourf(x, z, w, levels=np.linspace(-1, 1, 21), cmap="RdBu_r")
            ax.contour(x, z, w, levels=[0.0], colors="k", linewidths=1.2)
            if dim == "mode":
                wet, dry = (ds[k].sel(mode=value).item() for k in ("f_wet_hz", "f_dry_hz"))
                title = f"wet mode {value}: {wet:.1f} Hz (dry {dry:.0f})"
            else:
                title = f"forced shape at {value:g} Hz"
            ax.set(title=title, xlabel="x [cm]", ylabel="z [cm]", aspect="equal")
    fig.colorbar(image, ax=axes, shrink=0.8, label="w / max |w|")
    return fig


def plan_view(ds: xr.Dataset) -> Figure:
    """A heap in plan view, h~(t~, x~, z~) on the quarter domain: (a) contours of the last
    profile with the plate's outline; (b) profiles along x~ at z~ = 0 and (c) along z~ at
    x~ = 0, at equal t~ intervals."""
    fig, (ax_c, ax_x, ax_z) = subplots(1, 3, figsize=(15, 4.4))
    x, z, t = ds["x"].values, ds["z"].values, ds["t"].values
    h = ds["h"].transpose("t", "x", "z").values
    filled = ax_c.contourf(x, z, h[-1].T, levels=16, cmap="viridis")
    # the bar's name on top: at its side it ran into panel (b)'s axis label ("h / W h / W")
    fig.colorbar(filled, ax=ax_c).ax.set_title("h / W", fontsize=8)
    half_span = float(ds.attrs["plate_half_span_w"])
    ax_c.plot([0.0, 1.0, 1.0], [half_span, half_span, 0.0], "w--", lw=1.2, label="plate")
    ax_c.set(xlabel="x / W", ylabel="z / W", aspect="equal", title=f"(a) h at t~ = {t[-1]:.4f}")
    ax_c.legend(fontsize=7, loc="upper right")
    picks = _equal_intervals(t, PROFILES)
    colours = colormaps["viridis"](np.linspace(0.0, 0.9, picks.size))
    for colour, i in zip(colours, picks, strict=True):
        ax_x.plot(x, h[i, :, 0], color=colour, label=f"t~ = {t[i]:.3f}")
        ax_z.plot(z, h[i, 0, :], color=colour)
    ax_x.set(xlabel="x / W", ylabel="h / W", title="(b) along the plate, z = 0")
    ax_z.set(xlabel="z / W", ylabel="h / W", title="(c) across the plate, x = 0")
    ax_x.axvline(1.0, color="0.6", lw=0.6)
    ax_z.axvline(half_span, color="0.6", lw=0.6)
    return _heap_finish(fig, (ax_x, ax_z), ds.attrs, f"{_stop(ds.attrs)}, plan view")


# What the paper's experiments show past the onset (sections 4.1 and 5, figure 7a): the first
# regime reaches about 60 % of the final height, the final shape comes within about two minutes
PAPER_ONSET_SHARE = 0.6
PAPER_FINAL_S = 120.0


def regimes(heaps: dict[str, xr.Dataset]) -> Figure:
    """The paper's figure 7a: the centre height h(0)/W against t~ (a) and seconds (b) through
    both regimes, the first (to the onset of avalanches) shaded; one line per archive (with
    and without feedback), the onset (o) and the final shape (s) marked, beside what section
    5 reports: the onset at about 60 % of the final height, the final shape within about
    two minutes."""
    fig, axes = subplots(1, 2, figsize=(11, 4.2))
    onsets = []
    for label, ds in heaps.items():
        h0 = along_x(ds)[:, 0]
        a = ds.attrs
        onset, final = a.get("t_onset", np.nan), a.get("t_final", np.nan)
        scale = float(ds["time_s"].values[-1] / ds["t"].values[-1])  # tau [s]
        for ax, factor in zip(axes, (1.0, scale), strict=True):
            (line,) = ax.plot(ds["t"].values * factor, h0, label=label)
            for at, mark in ((onset, "o"), (final, "s")):
                if np.isfinite(at):
                    height = np.interp(at, ds["t"].values, h0)
                    ax.plot(at * factor, height, mark, color=line.get_color(), ms=4)
            if np.isfinite(onset):  # the final height the paper's 60 % implies
                implied = a["h_centre_onset"] / PAPER_ONSET_SHARE
                ax.axhline(implied, color=line.get_color(), ls="--", lw=0.7)
        onsets.append((onset, scale))
    first = min((o for o in onsets if np.isfinite(o[0])), default=None)
    axes[1].axvline(PAPER_FINAL_S, color="0.4", ls=":", lw=0.8)
    for ax, key, unit in zip(axes, ("t~ = t / tau", "t [s]"), (0, 1), strict=True):
        if first is not None:
            ax.axvspan(0.0, first[0] * (first[1] if unit else 1.0), color="0.9", zorder=0)
        ax.set(xlabel=key, ylabel="h(0) / W")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title(
        "(a) centre height (shaded: before the first avalanche; o: onset, s: final shape;\n"
        "dashed: the final height if the onset were at 60 % of it, as in section 5)",
        fontsize=8,
    )
    axes[1].set_title(
        "(b) the same in seconds (dotted: about two minutes, section 4.1)", fontsize=8
    )
    a = next(iter(heaps.values())).attrs
    fig.suptitle(
        f"{a['scene_name']}: model {a['model']}, pressure {a['pressure']}; {_heap_scales(a)}",
        fontsize=9,
    )
    return fig

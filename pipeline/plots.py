"""Figures. Each takes archives (xarray Datasets) and returns a Figure; none recomputes physics."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.figure import Figure

PROFILES = 8  # profiles drawn in figure 2


def _equal_intervals(t: np.ndarray, count: int) -> np.ndarray:
    """Indices of archived times nearest to `count` equal intervals up to the last time."""
    wanted = np.linspace(0.0, t[-1], count + 1)[1:]
    return np.unique([int(np.argmin(np.abs(t - w))) for w in wanted])


def heap_profiles(ds: xr.Dataset) -> Figure:
    """The paper's figure 2: (a) h~ against x~ at equal t~ intervals, (2.12) dashed;
    (b) the same divided by the centre height."""
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    t = ds["t"].values
    picks = _equal_intervals(t, PROFILES)
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, picks.size))
    x = ds["x"].values
    for colour, i in zip(colours, picks, strict=True):
        h, ref = ds["h"].values[i], ds["h_2_12"].values[i]
        label = f"t~ = {t[i]:.3f}"
        ax_a.plot(x, h, color=colour, label=label)
        ax_a.plot(x, ref, color=colour, ls="--", lw=0.9)
        ax_b.plot(x, h / h[0], color=colour, label=label)
        ax_b.plot(x, ref / ref[0], color=colour, ls="--", lw=0.9)
    ax_a.set(xlabel="x/W", ylabel="h/W", title="(a) heap profiles (dashed: eq. 2.12)")
    ax_b.set(xlabel="x/W", ylabel="h / h(0)", title="(b) divided by the centre height")
    for ax in (ax_a, ax_b):
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
    ax_a.legend(fontsize=7, ncol=2)
    a = ds.attrs
    fig.suptitle(
        f"{a['scene_name']}: model {a['model']}, pressure {a['pressure']}, scheme {a['scheme']}, "
        f"{a['cells']} cells, stop at {a['stop']} (t~ = {a['t_stop']:.4f})",
        fontsize=9,
    )
    return fig


def save(fig: Figure, path) -> None:
    fig.savefig(path, dpi=120)
    plt.close(fig)


TIER_STYLE = {"theory": ("k", "--"), "potential": ("tab:blue", "-."), "foam": ("tab:red", "-")}


def bed_pressure(pressures: dict[str, xr.Dataset], *, half_width: float, p0: float) -> Figure:
    """p_s / P0 against x / W for each tier's pressure archive, and (2.1)."""
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    first = next(iter(pressures.values()))
    x = first["x"].values / half_width
    ax.plot(
        x, first["p_theory"].values / p0, color="k", ls="--", label="theory (2.1), projection 1"
    )
    for tier, ds in pressures.items():
        colour, style = TIER_STYLE.get(tier, ("tab:green", ":"))
        label = f"{tier}, projection {ds.attrs['projection_ratio']:.4f}"
        ax.plot(
            ds["x"].values / half_width, ds["p_s"].values / p0, color=colour, ls=style, label=label
        )
        if "p_c" in ds and tier == "foam":
            ax.plot(
                ds["x"].values / half_width,
                ds["p_c"].values / p0,
                color=colour,
                ls=":",
                lw=0.9,
                label="foam, quadrature p_c",
            )
    ax.axvline(1.0, color="0.6", lw=0.6)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel="x / W", ylabel="p_s / P0", title="in-phase bed-surface pressure")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def bed_decay(ds: xr.Dataset, *, half_width: float) -> Figure:
    """The decay of p_s into the bed below the plate centre: sampled, (2.1), harmonic extension."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2), constrained_layout=True)
    depth = ds["depth"].values / half_width
    surface = ds["p_s_depth"].values[0]
    ax.plot(ds["p_s_depth"].values / surface, -depth, "tab:red", label="foam, sampled")
    if "p_extension_depth" in ds:
        ax.plot(
            ds["p_extension_depth"].values / surface,
            -depth,
            "tab:orange",
            ls="-.",
            label="harmonic extension of the surface",
        )
    theory = ds["p_theory_depth"].values
    ax.plot(theory / theory[0], -depth, "k--", label="(2.1): exp(pi y / 2W)")
    ax.set(xlabel="p_s(y) / p_s(0) at x = 0", ylabel="y / W", title="decay into the bed")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def heap_comparison(heaps: dict[str, xr.Dataset]) -> Figure:
    """Heap profiles driven by each pressure tier at the same t~ (the earliest stop time)."""
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    t_common = min(float(ds["t"].values[-1]) for ds in heaps.values())
    for tier, ds in heaps.items():
        colour, style = TIER_STYLE.get(tier, ("tab:green", ":"))
        row = ds["h"].sel(t=t_common, method="nearest")
        ax.plot(
            ds["x"].values,
            row.values,
            color=colour,
            ls=style,
            label=f"{tier} pressure (t~ = {float(row['t']):.4f})",
        )
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel="x / W", ylabel="h / W", title="heap profiles at the same t~")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def centre_height(heaps: dict[str, xr.Dataset]) -> Figure:
    """Centre height against t~, physical time and plate cycles."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    for tier, ds in heaps.items():
        colour, style = TIER_STYLE.get(tier, ("tab:green", ":"))
        h0 = ds["h"].values[:, 0]
        for ax, key in zip(axes, ("t", "time_s", "cycles"), strict=True):
            ax.plot(ds[key].values, h0, color=colour, ls=style, label=tier)
    for ax, label in zip(axes, ("t~ = t / tau", "time [s]", "plate cycles"), strict=True):
        ax.set(xlabel=label, ylabel="h(0) / W")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("centre height of the heap", fontsize=10)
    return fig

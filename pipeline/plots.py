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

"""From (2.1) to the tank, over H/W: the square plate with its gap varied (A = H/20, the water
above the plate kept), the projection of the potential bed pressure on (2.1)'s mode in the
periodic setting of (2.1), numerical and exact (s/sinh s), and in the real tank, on grids of
at least ACROSS_GAP cells across the gap."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from pipeline import fidelity, plots, theory
from pipeline.bed import projection_ratio
from pipeline.scene import load_scene
from pipeline.studies import SQUARE, by_run
from pipeline.tiers import potential

TITLE = "Bed pressure over H/W: from (2.1) to the tank"
GAPS, QUICK_GAPS = (0.05, 0.1, 0.2, 0.28, 0.4, 0.56, 0.8, 1.1, 1.5), (0.1, 0.28, 0.56)  # H/W
ACROSS_GAP = {"periodic": 16, "tank": 8}
MODE = "projection on cos(pi x/2W) / P0"
COLUMNS = {
    "gap_to_width": ("1", "H/W", "g"),
    "periodic": ("1", f"periodic array, numerical: {MODE}", ".4f"),
    "periodic_exact": ("1", "periodic array, s/sinh s", ".4f"),
    "tank": ("1", f"the real tank: {MODE}", ".4f"),
}


def measure(out: Any, *, quick: bool, ranks: int) -> xr.Dataset:
    base = load_scene(SQUARE)
    above, W = base.tank.water_depth - base.gap.height, base.plate.half_width
    rows = []
    for r in QUICK_GAPS if quick else GAPS:
        scene = base.replace("mesh", level="fine").replace("forcing", amplitude=r * W / 20)
        scene = scene.replace("tank", water_depth=r * W + above).replace("gap", height=r * W)
        P0, s = theory.pressure_amplitude(scene), 0.5 * np.pi * r
        rows.append({"gap_to_width": r, "periodic_exact": s / np.sinh(s)})
        for setting, across in ACROSS_GAP.items():
            n = max(64, math.ceil(across / r))
            sol = potential.solve(scene, cells_per_half_width=n, setting=setting)
            p = np.interp(fidelity.XW, sol.x / W, sol.p_s) / P0
            rows[-1][setting] = projection_ratio(fidelity.XW, p, 1.0, 1.0)
    return by_run(rows, COLUMNS, ("gap_to_width",))


def figure(ds: xr.Dataset) -> Any:
    fig, ax = plots.subplots(1, 1, figsize=(6, 4.2))
    r = ds["gap_to_width"].values
    ax.axhline(1.0, color="k", lw=0.8, label="(2.1)")
    ax.plot(r, ds["periodic_exact"], "-", color="C0", label="periodic array, s / sinh s")
    ax.plot(r, ds["periodic"], "o", color="C0", label="periodic array, numerical")
    ax.plot(r, ds["tank"], "s-", color="C1", label="real tank (potential)")
    ax.set(xlabel="H / W", ylabel=MODE)
    ax.set_title("square plate, gap varied: (2.1) is the thin-gap limit of the periodic array")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig

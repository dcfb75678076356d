"""A sweep's figures from its dataset (sweep.nc): phase diagrams over two axes, lines over one.
Each takes the Dataset and returns a Figure; nothing is recomputed."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

# The figure's file name (beside sweep.nc) -> the variable it shows.
PHASE = {"heap-count": "heap_count", "onset": "onset_cycles"}


def _axes(ds: xr.Dataset) -> list[str]:
    return [d for d in ds["status"].dims]


def _shown(ds: xr.Dataset, field: xr.DataArray) -> xr.DataArray:
    """`field` with the failed points' cells NaN: a failure has no value to draw."""
    return field.where(ds["status"] == 0)


def _label(ds: xr.Dataset, name: str) -> str:
    a = ds[name].attrs
    return f"{a.get('scene_key', name)} [{a.get('units', '1')}]"


def phase_diagram(ds: xr.Dataset, variable: str, *, tier: str | None = None) -> Figure:
    """`variable` over the sweep's two axes (the first across, the second up), one panel per
    tier; each cell carries its value, a failed point an x."""
    x_dim, y_dim = _axes(ds)
    names = list(ds["tier"].values) if tier is None else [tier]
    fig = Figure(figsize=(5.2 * len(names), 4.2), layout="constrained")  # no pyplot: no backend
    axes = fig.subplots(1, len(names), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        field = _shown(ds, ds[variable].sel(tier=name)).transpose(y_dim, x_dim)
        xs, ys = np.arange(ds.sizes[x_dim]), np.arange(ds.sizes[y_dim])
        counts = variable == "heap_count"
        mesh = ax.pcolormesh(
            xs, ys, field.values, shading="nearest", cmap="viridis" if counts else "magma_r"
        )
        fig.colorbar(mesh, ax=ax, label=f"{ds[variable].attrs['long_name']}")
        for i in ys:
            for j in xs:
                value = field.values[i, j]
                failed = int(ds["status"].transpose(y_dim, x_dim).values[i, j]) != 0
                text = "x" if failed else ("-" if np.isnan(value) else f"{value:.3g}")
                ax.text(j, i, text, ha="center", va="center", color="w", fontsize=8)
        ax.set_xticks(xs, [f"{v:.4g}" for v in ds[x_dim].values], rotation=45)
        ax.set_yticks(ys, [f"{v:.4g}" for v in ds[y_dim].values])
        ax.set_xlabel(_label(ds, x_dim))
        ax.set_ylabel(_label(ds, y_dim))
        ax.set_title(f"{ds.attrs.get('sweep_name', '')}: {variable} ({name})", fontsize=9)
    return fig


def along_axis(ds: xr.Dataset, variable: str) -> Figure:
    """`variable` against the sweep's one axis, a line per tier; a failed point has no value
    on it, a dotted red line across the axes where it is."""
    (dim,) = _axes(ds)
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    for name in ds["tier"].values:
        values = _shown(ds, ds[variable].sel(tier=name)).values
        ax.plot(ds[dim].values, values, "o-", label=str(name))
    failed = ds["status"].values != 0
    for i, x in enumerate(ds[dim].values[failed]):
        ax.axvline(x, color="r", ls=":", label="failed" if i == 0 else None)
    ax.set_xlabel(_label(ds, dim))
    ax.set_ylabel(ds[variable].attrs["long_name"])
    ax.set_title(f"{ds.attrs.get('sweep_name', '')}: {variable}", fontsize=9)
    ax.legend()
    return fig


def all_figures(ds: xr.Dataset) -> dict[str, Figure]:
    """The figures a sweep's shape allows: over two axes phase diagrams, over one lines; a
    zipped sweep or one of more axes gets none (select two axes from sweep.nc)."""
    dims = _axes(ds)
    if len(dims) == 2:
        return {name: phase_diagram(ds, var) for name, var in PHASE.items()}
    if len(dims) == 1 and dims[0] != "point":
        return {name: along_axis(ds, var) for name, var in PHASE.items()}
    return {}

"""Parameter sweeps (docs/design.md, "Sweeps and scale-out"): a spec (`spec`), its Snakemake
workflow (`workflow`) whose jobs run one point each (`point`), the points stacked into sweep.nc
(`collect`) and its phase diagrams (`figures`)."""

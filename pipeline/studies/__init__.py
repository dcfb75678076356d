"""The studies (docs/design.md, "The studies"): the pipeline measured, a study a module of this
package, registered in STUDIES by its name (`gap_to_width`: `gap-to-width`). A study has a
TITLE, COLUMNS (each variable's units, long name and table format; None: archived only),
`measure(out, *, quick, ranks)` (its dataset; None: not measured by the quick bench; a costly
run keeps its cases under `out`), optionally `table(ds)` (default: its COLUMNS) and `figure`.

`run` (`heapfoam bench`) writes each study's archive and figure into runs/bench/, stamped
with the commit, the machine and the command, and its block into runs/bench/bench.md and
into the results pages, between `<!-- begin: study NAME -->` and `<!-- end: study NAME
sha256:DIGEST -->`, DIGEST that of the text between: a block edited by hand no longer matches.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import platform
import re
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import xarray as xr

from pipeline import __version__, archive, fidelity, plots
from pipeline.archive import cf
from pipeline.errors import OptionError
from pipeline.registry import Registry
from pipeline.scene import load_scene

STUDIES: Registry[ModuleType] = Registry("study")
SQUARE = "square-15hz"  # the scene most studies measure on
BLOCK = re.compile(
    r"<!-- begin: study (?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- end: study (?P=name)"
    r"(?: sha256:(?P<digest>[0-9a-f]+))? -->",
    re.S,
)
Columns = dict[str, tuple[str, str, str | None]]  # name: units, long name, table format


def by_run(rows: list[dict[str, Any]], columns: Columns, labels: tuple[str, ...]) -> xr.Dataset:
    """The `columns` that `rows` hold as variables along `run` (a profile under the plate,
    p / P0 on x/W = fidelity.XW, along `x_over_w` too), the `labels` coordinates."""
    values = {k: np.asarray([r[k] for r in rows]) for k in columns if k in rows[0]}
    made = {k: (("run", "x_over_w")[: v.ndim], v, cf(*columns[k][:2])) for k, v in values.items()}
    data = xr.Dataset({k: v for k, v in made.items() if k not in labels})
    if any(v.ndim == 2 for v in values.values()):
        data = data.assign_coords(x_over_w=("x_over_w", fidelity.XW, cf("1", "x / W")))
    return data.assign_coords({k: made[k] for k in labels})


def markdown(ds: xr.Dataset, columns: Columns, dim: str = "run") -> str:
    """A Markdown table of `ds`, a row an index of `dim`: the `columns` with a format, headed
    by their long names and units in `ds`; numbers right-aligned, NaN an empty cell."""
    shown = {k: c[2] for k, c in columns.items() if c[2] is not None}
    heads = [f"{ds[k].long_name} [{ds[k].units}]".removesuffix(" [1]") for k in shown]
    rule = ["---:" if ds[k].dtype.kind in "iuf" else "---" for k in shown]
    cells = [
        ["" if v != v else format(v, f) for k, f in shown.items() for v in [ds[k].values[i]]]  # NaN
        for i in range(ds.sizes[dim])
    ]
    return "\n".join("| " + " | ".join(row) + " |" for row in [heads, rule, *cells])


def front(ax: Any, labels: Sequence[str], wall: Any, error: Any) -> None:
    """Speed against error on `ax`: a marker a tier (a label's first word), the Pareto front
    (`fidelity.front`), every point labelled; on the log axis a reference's 0 is at 1e-4."""
    error, tier = np.maximum(error, 1e-4), np.array([label.split()[0] for label in labels])
    for t in dict.fromkeys(tier):
        ax.loglog(wall[tier == t], error[tier == t], plots.marker(t), ls="none", label=t)
    edge = fidelity.front(wall, error)
    ax.loglog(wall[edge], error[edge], "k-", lw=0.8, label="Pareto front")
    for label, w, e in zip(labels, wall, error, strict=True):
        ax.annotate(label, (w, e), fontsize=5, xytext=(2, 2), textcoords="offset points")
    ax.set(xlabel="wall time [s]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)


def commit() -> str:
    """The package tree's git commit (and whether it has local changes), or its version."""
    root = Path(__file__).resolve().parents[2]
    try:
        head, status = (
            subprocess.run(["git", *a], cwd=root, capture_output=True, text=True, check=True)
            for a in (("rev-parse", "--short=12", "HEAD"), ("status", "--porcelain"))
        )
    except (OSError, subprocess.CalledProcessError):
        return f"heapfoam {__version__} (not in git)"
    return f"commit {head.stdout.strip()}" + (" with local changes" if status.stdout else "")


def machine() -> str:
    """What bounds the timings, not the host's name: CPU, cores, their 1-minute load."""
    try:
        info = Path("/proc/cpuinfo").read_text().splitlines()
        cpu = next(line.split(":", 1)[1].strip() for line in info if "model name" in line)
    except (OSError, StopIteration):
        cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores (load {os.getloadavg()[0]:.1f} at the start)"


def block(name: str, ds: xr.Dataset) -> str:
    """The study's block: who measured it where, then its tables."""
    a = ds.attrs
    body = f"Measured by `{a['command']}` at {a['commit']} on {a['machine']}.\n\n"
    study = STUDIES.get(name)  # a study without `table` shows its COLUMNS
    body += getattr(study, "table", lambda ds: markdown(ds, study.COLUMNS))(ds).rstrip() + "\n"
    digest = hashlib.sha256(body.encode()).hexdigest()[:16]
    return f"<!-- begin: study {name} -->\n{body}<!-- end: study {name} sha256:{digest} -->"


def run(
    out: Path, names: Sequence[str] = (), *, quick: bool = False, ranks: int = 2, pages: Any = None
) -> Path:
    """The studies `names` (default: all) into `out`; returns `out`/bench.md. With `pages` (a
    folder), each study's block in the one page there that holds it is rewritten once measured:
    a full run only, a page holds no quick measurement."""
    chosen = {n: STUDIES.get(n) for n in (names or STUDIES.choices())}
    found = None if pages is None else sorted(Path(pages).glob("*.md"))
    where = {n: [p for p in found or () if f"study {n} -->" in p.read_text()] for n in chosen}
    if found is not None and (quick or any(len(p) != 1 for p in where.values())):
        held = ", ".join(f"{n} {len(p)}" for n, p in where.items())
        raise OptionError(f"--pages {pages}: pages a block ({held}); allowed: 1 each, no --quick")
    stamp = {"commit": commit(), "machine": machine(), "command": archive.command_line()}
    out.mkdir(parents=True, exist_ok=True)
    text = ["# heapfoam benchmarks"]
    for name, study in chosen.items():
        start = time.perf_counter()
        ds = study.measure(out, quick=quick, ranks=ranks)
        text += ["", f"## {study.TITLE}", ""]
        if ds is None:
            text.append("Not measured by the quick bench.")
            continue
        scene, wall = load_scene(ds.attrs.pop("scene_name", SQUARE)), time.perf_counter() - start
        ds.attrs = archive.provenance(scene, wall_time_s=wall, title=study.TITLE) | ds.attrs | stamp
        archive.write(ds, out / f"{name}.nc")
        if hasattr(study, "figure"):
            plots.save(study.figure(ds), out / f"{name}.png")
        text.append(new := block(name, ds))
        for page in where.get(name, []):
            page.write_text(
                BLOCK.sub(lambda m, n=name: new if m["name"] == n else m[0], page.read_text())
            )
    (out / "bench.md").write_text("\n".join(text) + "\n")
    return out / "bench.md"


# The registrations, in the order `run` runs them (cfd3d reads pareto's archive).
MODULES = (
    "heap gap_to_width convergence3d slice_error pareto cfd3d cfd_speed cli_start plate_fem "
    "final_shape flexible_final scaling since"
)
for _module in MODULES.split():
    STUDIES.register(_module.replace("_", "-"), importlib.import_module(f"{__name__}.{_module}"))

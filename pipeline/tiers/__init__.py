"""The registry of bed-pressure tiers (docs/design.md, "The fidelity ladder").

A tier is one object: its name, its place on the ladder, its dimensions, the resolutions it
offers (as `Setting`s), a check of a scene, and `compute`, which returns the `BedPressure` of
a scene at a resolution. Every consumer (the CLI's choices, the stages, the fidelity ladder,
the plots and the summary) iterates this registry; adding a tier is one module in this
package that calls `register`, and one import line at the end of this file.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from pipeline.bed import BedPressure
from pipeline.errors import OptionError
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene


@dataclass(frozen=True)
class Setting:
    """A tier at one resolution. The fields are the union of what the tiers resolve by (the
    columns of the Pareto archive); a tier reads the ones it needs and leaves the rest 0/""."""

    tier: str
    cells_per_half_width: int = 0  # a grid's cells across W (foam: its level's)
    level: str = ""  # foam mesh level
    time_scheme: str = ""  # foam ddt scheme
    steps_per_period: int = 0  # foam time steps per period

    @property
    def label(self) -> str:
        return get(self.tier).label(self)

    def apply(self, scene: Scene) -> Scene:
        """The scene with this setting's options written into it (the CFD's mesh section)."""
        return get(self.tier).apply(scene, self)


@dataclass(frozen=True)
class Measurement:
    """One setting measured on one scene: its wall time and its profile under the plate."""

    wall_s: float  # median over `repeats` [s]
    x: Any  # [m]
    p_s: Any  # [Pa]
    cells: int = 0
    repeats: int = 1
    periods: int = 0  # the CFD's periods run
    converged: bool = True
    change: float = float("nan")  # the CFD's fit-window-to-window change
    fit_periods: int = 0


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """The median wall time of `repeats` calls [s], and the last call's result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


class Tier:
    """The base of every tier; a subclass sets the class attributes and `compute`."""

    name: ClassVar[str]
    rung: ClassVar[int]  # place on the fidelity ladder, cheapest first
    dims: ClassVar[int] = 2  # 2: a slice along the plate; 3: the plate as it is
    family: ClassVar[str] = ""  # the physics: a 2D and a 3D tier of one family are twins
    ladder: ClassVar[bool] = True  # False: a paper form beside the ladder, not a rung
    archive: ClassVar[str | None] = None  # file under runs/<scene>; None: computed when asked
    cheap: ClassVar[bool] = False  # computed on every run for the comparison
    on_request: ClassVar[bool] = False  # run only when asked for: `run` climbs to it if named
    runs_case: ClassVar[bool] = False  # an OpenFOAM case: `generate` and `solve` take it
    style: ClassVar[tuple[str, str]] = ("tab:green", ":")  # colour, line style in figures
    marker: ClassVar[str] = "x"  # in the Pareto figure
    # A grid whose error against the reference can only be credited as low as the finest grid
    # of the tier: its missing physics does not shrink with the grid (fidelity.choose).
    floor_at_finest: ClassVar[bool] = False
    heap_label: ClassVar[str] = ""  # the flexible plate's heap table
    samples_interior: ClassVar[bool] = False  # its archive holds the field inside the bed

    def settings(self, *, quick: bool = False) -> list[Setting]:
        """The resolutions the fidelity ladder measures, coarsest first."""
        return [Setting(self.name)]

    def reference(self, *, quick: bool = False) -> Setting:
        """The finest setting: the reference of the whole ladder when this is its top rung."""
        return self.settings(quick=quick)[-1]

    def default(self, scene: Scene) -> Setting:
        """The resolution a run uses unless told otherwise."""
        return Setting(self.name)

    def label(self, setting: Setting) -> str:
        return self.name

    def apply(self, scene: Scene, setting: Setting) -> Scene:
        return scene

    def check(self, scene: Scene) -> None:
        """Raise OptionError if this tier cannot compute `scene`; most can."""

    def prepare(
        self,
        scene: Scene,
        setting: Setting,
        folder: RunFolder,
        *,
        ranks: int | None,
        progress: bool,
        replace: bool = False,
    ) -> None:
        """Work that leaves files for `compute` to read (the CFD's case and run, on `ranks`,
        None: the tier's default; `replace`: a solved case of other inputs kept aside, not
        refused); none here."""

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        raise NotImplementedError

    def measure(
        self, scene: Scene, setting: Setting, workdir: Any, *, x: Any, ranks: int, repeats: int
    ) -> Measurement:
        """Time `setting` on `scene` (the median of `repeats`), with its profile at `x` [m] or
        on its own grid; `workdir` keeps what a costly run leaves."""
        raise NotImplementedError

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        """Steps from (2.1) to this tier: (what the step adds, projection / P0)."""
        return []

    def decomposition_notes(self, bed: BedPressure) -> list[str]:
        """Sentences under the decomposition table (an exact value to compare a step with)."""
        return []

    def notes(self, bed: BedPressure) -> list[str]:
        """Sentences for the summary about this tier's run (its mesh, its periodicity)."""
        return []


class GridTier(Tier):
    """A tier resolved by its grid alone: `cells_per_half_width` cells across W."""

    grids: ClassVar[tuple[int, ...]]  # what the fidelity ladder measures, coarsest first
    quick_grids: ClassVar[tuple[int, ...]]
    default_cells: ClassVar[int]  # a run's grid

    def settings(self, *, quick: bool = False) -> list[Setting]:
        return [Setting(self.name, n) for n in (self.quick_grids if quick else self.grids)]

    def default(self, scene: Scene) -> Setting:
        return Setting(self.name, self.default_cells)

    def label(self, setting: Setting) -> str:
        return f"{self.name} {setting.cells_per_half_width}"


TIERS: dict[str, Tier] = {}


def register(tier: Tier) -> Tier:
    TIERS[tier.name] = tier
    return tier


def get(name: str) -> Tier:
    if name not in TIERS:
        raise OptionError(f"unknown pressure tier {name!r}; allowed: {', '.join(TIERS)}")
    return TIERS[name]


def ladder() -> list[Tier]:
    """The rungs of the fidelity ladder, cheapest first."""
    return sorted((t for t in TIERS.values() if t.ladder), key=lambda t: t.rung)


def cfd(dims: int) -> Tier:
    """The tier that runs an OpenFOAM case in `dims` dimensions (the slice, the quarter tank)."""
    return next(t for t in ladder() if t.runs_case and t.dims == dims)


def top() -> Tier:
    """The rung a plain `run` climbs to: the highest not run only on request."""
    return [t for t in ladder() if not t.on_request][-1]


def archived() -> list[Tier]:
    """The tiers whose bed pressure is extracted into an archive, cheapest first."""
    return [t for t in ladder() if t.archive is not None]


def paper_forms() -> list[Tier]:
    return [t for t in TIERS.values() if not t.ladder]


# The registrations: one line per tier module.
from pipeline.tiers import theory, potential, potential3d, foam, forms  # noqa: E402, F401, I001

"""The registry of bed-pressure tiers (docs/design.md, "The fidelity ladder").

A tier is lean: its name, its dimensions, where it keeps its archive, and one required method,
`compute`, which returns the `BedPressure` of a scene at a resolution (a `Setting`). All else
is an ability the tier declares by deriving from it, and that its consumers ask for through
this registry (`able`, `having`), never by importing a tier's module:

    Rung       on the fidelity ladder: its place, its resolutions, its timing (`measure`)
    RunsCase   runs an OpenFOAM case: `generate`, `solve`, and `prepare` (both) for a run
    FeedsBack  recomputes its flow on a grown bed (`on_grown_bed`, the heap's feedback)
    Described  describes its step from (2.1) in the summary (`decomposition`, `notes`)
    Wets       gives the plate FEM its water: the added mass on plate shapes

A 2D tier and its 3D twin (the same physics, in the slice and in the tank) name each other by
`twin`, resolved here (`twin`). Colours, markers and labels are the figures' and the
summary's (`pipeline.plots`), not a tier's. Adding a tier is one module in this package that
calls `register`, one import line at the end of this file, and its test.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from pipeline.bed import BedPressure, ModalField, PlanField
from pipeline.errors import OptionError
from pipeline.registry import Registry
from pipeline.runfolder import RunFolder
from pipeline.scene import Scene

A = TypeVar("A")
# the heap's heights h~ -> the field on the bed grown to them (None: the last one holds)
Grown = Callable[[Any], ModalField | PlanField | None]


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
    """The base of every tier: a subclass sets `name` and `compute`; the rest has defaults."""

    name: ClassVar[str]
    dims: ClassVar[int] = 2  # 2: a slice along the plate; 3: the plate as it is
    twin: ClassVar[str | None] = None  # the tier of its physics in the other dims (`twin`)
    archive: ClassVar[str | None] = None  # file under runs/<scene>; None: computed when asked
    samples_interior: ClassVar[bool] = False  # its archive holds the field inside the bed

    def compute(self, scene: Scene, setting: Setting, folder: RunFolder) -> BedPressure:
        raise NotImplementedError

    def default(self, scene: Scene) -> Setting:
        """The resolution a run uses unless told otherwise."""
        return Setting(self.name)

    def label(self, setting: Setting) -> str:
        return self.name

    def apply(self, scene: Scene, setting: Setting) -> Scene:
        return scene

    def check(self, scene: Scene) -> None:
        """Raise OptionError if this tier cannot compute `scene`; most can."""


class Rung(Tier):
    """Ability: a rung of the fidelity ladder, measured at its resolutions (`pipeline.fidelity`)."""

    rung: ClassVar[int]  # place on the fidelity ladder, cheapest first
    cheap: ClassVar[bool] = False  # computed on every run for the comparison
    on_request: ClassVar[bool] = False  # run only when asked for: `run` climbs to it if named
    # A grid whose error against the reference can only be credited as low as the finest grid
    # of the tier: its missing physics does not shrink with the grid (fidelity.choose).
    floor_at_finest: ClassVar[bool] = False

    def settings(self, *, quick: bool = False) -> list[Setting]:
        """The resolutions the fidelity ladder measures, coarsest first."""
        return [Setting(self.name)]

    def reference(self, *, quick: bool = False) -> Setting:
        """The finest setting: the reference of the whole ladder when this is its top rung."""
        return self.settings(quick=quick)[-1]

    def measure(
        self, scene: Scene, setting: Setting, workdir: Any, *, x: Any, ranks: int, repeats: int
    ) -> Measurement:
        """Time `setting` on `scene` (the median of `repeats`), with its profile at `x` [m] or
        on its own grid; `workdir` keeps what a costly run leaves."""
        raise NotImplementedError


class RunsCase(Tier):
    """Ability: an OpenFOAM case in the run folder, which `generate` and `solve` take and
    `compute` reads."""

    def generate(
        self, scene: Scene, folder: RunFolder, *, ranks: int | None = None, replace: bool = False
    ) -> Path:
        """The case, decomposed for `ranks` (None: the tier's default); `replace`: a solved
        case of other inputs kept aside, not refused. Returns its folder."""
        raise NotImplementedError

    def solve(
        self, scene: Scene, folder: RunFolder, *, ranks: int | None = None, progress: bool = True
    ) -> dict[str, Any]:
        """Run the case until periodic; returns what the run folder records of the run."""
        raise NotImplementedError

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
        """The files `compute` reads: the case generated, then run."""
        self.generate(scene, folder, ranks=ranks, replace=replace)
        self.solve(scene, folder, ranks=ranks, progress=progress)


class FeedsBack(Tier):
    """Ability: the flow solved again on a grown bed (`pipeline.heap.feedback`)."""

    def on_grown_bed(
        self, scene: Scene, bed: BedPressure, like: Any, grid: tuple[Any, ...], folder: RunFolder
    ) -> Grown:
        """h~ -> the field with `like`'s modes on the bed grown to h~ (None: the last field
        holds); `bed` is this tier's flat-bed pressure, `grid` the heap's cell centres (x~,)
        or (x~, z~) [W], `folder` the run folder a costly recomputation keeps its files in."""
        raise NotImplementedError


class Described(Tier):
    """Ability: its step from (2.1) in the summary, and sentences about its run."""

    def decomposition(self, bed: BedPressure) -> list[tuple[str, float]]:
        """Steps from (2.1) to this tier: (what the step adds, projection / P0)."""
        return []

    def decomposition_notes(self, bed: BedPressure) -> list[str]:
        """Sentences under the decomposition table (an exact value to compare a step with)."""
        return []

    def notes(self, bed: BedPressure) -> list[str]:
        """Sentences for the summary about this tier's run (its mesh, its periodicity)."""
        return []


class Wets(Tier):
    """Ability: the water's added mass on plate shapes, for the plate FEM (`pipeline.plate`)."""

    def added_mass(self, scene: Scene, shapes: Any, **options: Any) -> Any:
        """The generalized added mass [kg] of the shapes (x, z) -> (n, ...) over the plate."""
        raise NotImplementedError


class GridTier(Rung):
    """A rung resolved by its grid alone: `cells_per_half_width` cells across W."""

    grids: ClassVar[tuple[int, ...]]  # what the fidelity ladder measures, coarsest first
    quick_grids: ClassVar[tuple[int, ...]]
    default_cells: ClassVar[int]  # a run's grid

    def settings(self, *, quick: bool = False) -> list[Setting]:
        return [Setting(self.name, n) for n in (self.quick_grids if quick else self.grids)]

    def default(self, scene: Scene) -> Setting:
        return Setting(self.name, self.default_cells)

    def label(self, setting: Setting) -> str:
        return f"{self.name} {setting.cells_per_half_width}"


TIERS: Registry[Tier] = Registry("pressure tier")


def register(tier: Tier) -> Tier:
    return TIERS.register(tier.name, tier)


def get(name: str) -> Tier:
    return TIERS.get(name)


def able(tier: Tier | str, ability: type[A]) -> A | None:
    """`tier` (or the tier of that name) if it has `ability` (a class above), else None."""
    t = get(tier) if isinstance(tier, str) else tier
    return t if isinstance(t, ability) else None


def having(ability: type[A]) -> list[A]:
    """The registered tiers with `ability`, in the order they were registered."""
    return [t for t in TIERS.values() if isinstance(t, ability)]


def requiring(name: str, ability: type[A], what: str) -> A:
    """The tier `name` if it has `ability`; else an OptionError naming the ones that do
    (`what` says the ability: "runs an OpenFOAM case")."""
    t = able(name, ability)
    if t is None:
        allowed = ", ".join(u.name for u in having(ability))  # type: ignore[attr-defined]
        raise OptionError(f"tier {name!r}: not one that {what}; allowed: {allowed}")
    return t


def twin(tier: Tier | str) -> Tier | None:
    """The registered tier of `tier`'s physics in the other dimensions: the one it names as
    its `twin`, or the one that names it; None if there is none."""
    t = get(tier) if isinstance(tier, str) else tier
    if t.twin is not None and t.twin in TIERS:
        return get(t.twin)
    return next((u for u in TIERS.values() if u.twin == t.name and u.dims != t.dims), None)


def water() -> Callable[..., Any] | None:
    """The added mass of the plate FEM's water (`pipeline.plate.WetPlate`): the first tier
    that `Wets`; None if none does."""
    wet = having(Wets)
    return wet[0].added_mass if wet else None


def ladder() -> list[Rung]:
    """The rungs of the fidelity ladder, cheapest first."""
    return sorted(having(Rung), key=lambda t: t.rung)


def cfd(dims: int) -> Tier:
    """The tier that runs an OpenFOAM case in `dims` dimensions (the slice, the quarter tank)."""
    return next(t for t in ladder() if isinstance(t, RunsCase) and t.dims == dims)


def grid(dims: int) -> GridTier:
    """The cheapest rung resolved by a grid in `dims` dimensions: the potential flow."""
    return next(t for t in ladder() if isinstance(t, GridTier) and t.dims == dims)


def top() -> Rung:
    """The rung a plain `run` climbs to: the highest not run only on request."""
    return [t for t in ladder() if not t.on_request][-1]


def archived() -> list[Rung]:
    """The rungs whose bed pressure is extracted into an archive, cheapest first."""
    return [t for t in ladder() if t.archive is not None]


def paper_forms() -> list[Tier]:
    """The tiers beside the ladder (the paper's forms)."""
    return [t for t in TIERS.values() if not isinstance(t, Rung)]


# The registrations: one line per tier module.
from pipeline.tiers import theory, potential, potential3d, foam, forms  # noqa: E402, F401, I001

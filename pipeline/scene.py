"""Scenes: one TOML file in SI units, loaded into frozen dataclasses and validated once.

A scene is everything a run needs: the plate, the gap, the tank, the bed, the fluid, the
forcing, the CFD mesh and the heap model. Every number carries its unit in its field's
metadata; the loader refuses unknown and missing keys, non-finite values, values outside a
physically plausible range (which catches unit slips such as a plate of 3.75 m) and
inconsistent combinations (A >= H, a mesh too coarse to hold the plate).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from pipeline.errors import SceneError
from pipeline.registry import HEAP_MODELS, HEAP_SCHEMES

GRAVITY = 9.81  # [m/s^2]
NAME_PATTERN = re.compile(r"^[A-Za-z0-9_-]+$")
# Cells across the plate half-width W for each CFD mesh level.
MESH_LEVELS = {"coarse": 12, "medium": 24, "fine": 48}
# The 3D quarter tank at the same level names: cells across W (a 3D case of n cells across W
# holds about 40 n^3 cells; docs/results/three-d.md measures the levels).
MESH_LEVELS_3D = {"coarse": 6, "medium": 9, "fine": 12}
TIME_SCHEMES = ("backward", "Euler")  # OpenFOAM ddtSchemes: 2nd and 1st order implicit
CFD_STARTS = ("rest", "potential-flow")  # the CFD's initial field: still water, or potential flow
MOBILE_DEPTHS = ("half-width", "failure", "bed")
HEAP_REGIMES = ("linear", "past-repose")
# Past the onset: exner on the failed layer (the bed moves only where it fails, its volume
# kept), or the first regime's model on (docs/design.md, "The final shape")
PAST_ONSET = ("failed-layer", "as-before")
PLATE_KINDS = ("rigid", "flexible")
PLATE_MODELS = ("beam", "fem")  # a flexible plate's shape: the half-plate beam or the plate FEM
# Limits of the CFD, measured on the square plate (docs/results/hard-cases.md,
# tests/test_hard_cases.py).
# Above A/H = 0.3 the moving mesh shears the cells beside the plate edge: non-orthogonality 50-58
# degrees at A/H = 0.5, where the bed pressure changes by half between 6 and 12 cells across W;
# checkMesh fails at 0.55 and pimpleFoam dies of a floating-point exception at 0.6.
MAX_AMPLITUDE_TO_GAP = 0.3
# The implicit time schemes stay stable with few steps, but the bed pressure does not: +11 % at
# 12 steps and +27 % at 8 against 24 (6 cells across W); 60, the default, is within 1 % of 120.
MIN_STEPS_PER_PERIOD = 24


def _num(unit: str, lo: float, hi: float, doc: str, default: Any = dataclasses.MISSING) -> Any:
    """A numeric field allowed in [lo, hi] (a plausibility range in SI units)."""
    return field(default=default, metadata={"unit": unit, "range": (lo, hi), "doc": doc})


def _choice(choices: Iterable[str], doc: str, default: Any = dataclasses.MISSING) -> Any:
    return field(default=default, metadata={"choices": choices, "doc": doc})


def _table(unit: str, doc: str) -> Any:
    """An optional list of finite numbers (empty: not given)."""
    return field(default=(), metadata={"table": True, "unit": unit, "doc": doc})


@dataclass(frozen=True)
class Plate:
    """The oscillated plate; the CFD slice runs along its length 2W."""

    kind: str = _choice(PLATE_KINDS, "rigid or flexible")
    half_width: float = _num("m", 5e-3, 0.5, "W, half the plate length [m]")
    thickness: float = _num("m", 1e-4, 0.05, "plate thickness H_plate [m]")
    span: float = _num("m", 5e-3, 1.0, "plate width across the slice, a [m]")
    youngs_modulus: float = _num("Pa", 1e6, 1e12, "Young's modulus E [Pa]", math.nan)
    poisson_ratio: float = _num("1", 0.0, 0.5, "Poisson's ratio nu [-]", math.nan)
    density: float = _num("kg/m^3", 100.0, 25000.0, "plate material density [kg/m^3]", math.nan)
    model: str = _choice(PLATE_MODELS, "flexible plate: half-plate beam or plate FEM", "beam")
    rod_radius: float = _num("m", 1e-4, 0.05, "drive rod radius, held plate disc [m]", 0.0025)
    # A measured deflection shape (a filmed plate) replaces the beam model: w at x, scaled so
    # that the largest |w| is the forcing amplitude A.
    deflection_x: tuple[float, ...] = _table("m", "measured shape: x from the centre, 0..W [m]")
    deflection_w: tuple[float, ...] = _table("1", "measured shape: w at deflection_x, any unit")

    @property
    def measured(self) -> bool:
        return bool(self.deflection_x)

    @property
    def has_material(self) -> bool:
        return not any(
            math.isnan(v) for v in (self.youngs_modulus, self.poisson_ratio, self.density)
        )


@dataclass(frozen=True)
class Gap:
    height: float = _num("m", 1e-3, 0.5, "H, bed surface to plate underside at rest [m]")


@dataclass(frozen=True)
class Tank:
    """The tank, a quarter of it by symmetry: x along the plate to the end wall at L, z across
    it to the side wall at half_span (a 2D slice has no side walls and ignores half_span)."""

    half_width: float = _num("m", 5e-3, 5.0, "L, tank centre to end wall, along the plate [m]")
    water_depth: float = _num("m", 2e-3, 5.0, "H_water, bed surface to free surface [m]")
    bed_depth: float = _num("m", 1e-3, 5.0, "D, bed surface to tank floor [m]")
    # Optional: absent (NaN) it is resolved to half_width by the loader (a square tank).
    half_span: float = _num(
        "m", 5e-3, 5.0, "tank centreline to side wall, across the plate [m]", math.nan
    )


@dataclass(frozen=True)
class Bed:
    permeability: float = _num("m^2", 1e-16, 1e-6, "kappa [m^2]")
    particle_density: float = _num("kg/m^3", 1000.0, 25000.0, "rho_p [kg/m^3]")
    particle_diameter: float = _num("m", 1e-6, 0.05, "d_p [m]")
    concentration: float = _num("1", 0.05, 0.74, "solid volume fraction c [-]")
    repose_angle: float = _num("deg", 1.0, 60.0, "angle of repose [degrees]")


@dataclass(frozen=True)
class Fluid:
    density: float = _num("kg/m^3", 500.0, 2000.0, "rho_f [kg/m^3]")
    kinematic_viscosity: float = _num("m^2/s", 1e-7, 1e-3, "nu_f [m^2/s]")


@dataclass(frozen=True)
class Forcing:
    """Plate displacement A sin(2 pi f t); A is the largest displacement along the plate."""

    amplitude: float = _num("m", 1e-6, 0.1, "A [m]")
    frequency: float = _num("Hz", 0.1, 1000.0, "f [Hz]")


@dataclass(frozen=True)
class Mesh:
    level: str = _choice(tuple(MESH_LEVELS), "CFD mesh level", "coarse")
    # the cheapest that keeps the slice's projection within 0.5 % (docs/results/cfd.md, "What
    # the time step and the correctors buy")
    steps_per_period: int = _num("1", 8, 4000, "CFD time steps per plate period", 48)
    time_scheme: str = _choice(TIME_SCHEMES, "CFD time scheme (ddtSchemes)", "backward")
    max_periods: int = _num("1", 2, 200, "most periods the CFD runs before giving up", 8)
    periodic_tolerance: float = _num(
        "1", 1e-8, 0.1, "cycle-to-cycle change of p_s that counts as periodic", 1e-3
    )
    # rest, or the potential flow at t = 0; measured: the start does not shorten the run
    # (docs/results/cfd.md, "What the time step and the correctors buy")
    start: str = _choice(CFD_STARTS, "the CFD's initial velocity field", "rest")

    @property
    def cells_per_half_width(self) -> int:
        return MESH_LEVELS[self.level]


@dataclass(frozen=True)
class Heap:
    model: str = _choice(HEAP_MODELS, "heap-model variant", "paper")
    scheme: str = _choice(HEAP_SCHEMES, "numerical scheme", "weno5")
    cells: int = _num("1", 8, 100000, "cells across the heap domain", 200)
    plan_cells: int = _num("1", 8, 2000, "cells along x of a plan-view heap (across: alike)", 100)
    t_end: float = _num("1", 1e-6, 100.0, "end time t~ (NaN: stop at the repose slope)", math.nan)
    output_interval: float = _num("1", 1e-5, 10.0, "t~ between archived profiles", 0.01)
    mobile_depth: str = _choice(
        MOBILE_DEPTHS, "moving layer of exner: W deep, the bed, or the failed layer", "half-width"
    )
    cfl: float = _num("1", 1e-3, 10.0, "Courant number (NaN: the scheme's default)", math.nan)
    # Past the repose slope (docs/design.md, "Past the repose slope"): the avalanche regime to a
    # steady shape; the default keeps the first regime only.
    regime: str = _choice(HEAP_REGIMES, "stop at the repose slope, or go past it", "linear")
    past_onset: str = _choice(PAST_ONSET, "past repose: the balance past the onset", "failed-layer")
    steady_tolerance: float = _num(
        "1",
        1e-8,
        0.1,
        "past repose: steady when max|dh~| over steady_cycles is below [W] "
        "(NaN: a tenth of one cell's rise at the repose slope)",
        math.nan,
    )
    steady_cycles: float = _num(
        "1", 1.0, 1e7, "past repose: plate cycles over which the shape is judged", 1000.0
    )
    # The bed pressure recomputed on the grown bed whenever max|dh~| reaches feedback_change.
    feedback: str = _choice(("off", "on"), "bed pressure recomputed on the grown bed", "off")
    feedback_change: float = _num(
        "1", 1e-4, 1.0, "feedback: max|dh~| between two recomputations [W]", 0.02
    )


SECTIONS: dict[str, type] = {
    "plate": Plate,
    "gap": Gap,
    "tank": Tank,
    "bed": Bed,
    "fluid": Fluid,
    "forcing": Forcing,
    "mesh": Mesh,
    "heap": Heap,
}
OPTIONAL_SECTIONS = ("mesh", "heap")
# What the flow, and so every bed pressure and CFD case, is made from: all but the heap model,
# whose settings never invalidate a pressure (docs/design.md, "Records").
FLOW_SECTIONS = tuple(s for s in SECTIONS if s != "heap")
NAME_MAX = 64  # a scene name becomes a folder name, with a digest beside it


@dataclass(frozen=True)
class Scene:
    """A validated scene. Build it with `load_scene` or `scene_from_dict`."""

    name: str
    description: str
    plate: Plate
    gap: Gap
    tank: Tank
    bed: Bed
    fluid: Fluid
    forcing: Forcing
    mesh: Mesh
    heap: Heap
    assumptions: dict[str, str]
    overrides: dict[str, Any] = field(default_factory=dict)  # "section.key" -> value (`--set`)
    origin: str = field(default="", compare=False)  # the name or file it came from (`again`)

    @property
    def omega(self) -> float:
        """Angular frequency 2 pi f [rad/s]."""
        return 2.0 * math.pi * self.forcing.frequency

    def to_dict(self) -> dict[str, Any]:
        """The resolved scene as plain data (options not given, NaN or empty, are left out)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for section in SECTIONS:
            values = dataclasses.asdict(getattr(self, section))
            out[section] = {
                k: list(v) if isinstance(v, tuple) else v
                for k, v in values.items()
                if not (isinstance(v, float) and math.isnan(v)) and v != ()
            }
        out["assumptions"] = dict(self.assumptions)
        if self.overrides:  # a scene as its file gives it records none
            out["overrides"] = dict(self.overrides)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @property
    def flow_sha256(self) -> str:
        """The digest of the values the flow is made from (FLOW_SECTIONS), however spelt:
        15 and 15.0, a `--set` equal to the base, a file equal to a built-in."""
        return values_sha256(self.to_dict(), FLOW_SECTIONS)

    @property
    def heap_sha256(self) -> str:
        """The digest of the heap model's values ([heap])."""
        return values_sha256(self.to_dict(), ("heap",))

    def replace(self, section: str, **changes: Any) -> Scene:
        """A copy with some values of one section changed, validated again."""
        data = self.to_dict()
        data[section] = {**data[section], **changes}
        changed = scene_from_dict(data, source=f"{self.name} with {section} {changes}")
        return dataclasses.replace(changed, origin=self.origin)

    def again(self, command: str, *options: str, runs: Path | None = None) -> str:
        """The command line that names this scene again, as a hint in a message: its file or
        built-in name, its `--set` overrides and the runs folder (`runs`, unless the default)."""
        import shlex

        words = ["heapfoam", command, self.origin or self.name]
        for key, value in self.overrides.items():
            words += ["--set", f"{key}={json.dumps(value)}"]
        if runs is not None and Path(runs) != Path("runs"):
            words += ["--runs", str(runs)]
        return " ".join(shlex.quote(w) for w in [*words, *options])

    def turned(self) -> Scene:
        """The rigid scene seen across the plate (named `<name>-across`): the plate's half-width
        and half-span swapped, and the tank's, so that a 2D slice of it is the slice across
        the plate at its centre. A bending plate bends along its length: refused."""
        if self.plate.kind != "rigid":
            raise SceneError(
                f"scene {self.name!r}: plate.kind = {self.plate.kind!r}; only a rigid plate can "
                "be turned (a bending plate bends along its length)"
            )
        data = self.to_dict()
        data["name"] = f"{self.name}-across"
        data["plate"] |= {"half_width": 0.5 * self.plate.span, "span": 2 * self.plate.half_width}
        data["tank"] |= {"half_width": self.tank.half_span, "half_span": self.tank.half_width}
        return scene_from_dict(data, source=f"{self.name} turned across the plate")


def values_sha256(data: dict[str, Any], sections: tuple[str, ...]) -> str:
    """SHA-256 of the canonical JSON of `sections` of a resolved scene's `to_dict()` (names,
    descriptions, assumptions and the record of overrides are labels, not values)."""
    values = {s: data.get(s, {}) for s in sections}
    return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()


def parse_overrides(texts: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """`section.key=value` texts (`--set`) as {"section.key": value}; a value is read as a
    TOML value (20, 1e-3, true, "fine"), else kept as the text (fine)."""
    out: dict[str, Any] = {}
    for text in texts:
        key, sep, raw = text.partition("=")
        if not sep or "." not in key or not raw.strip():
            raise SceneError(f"--set {text!r}: need section.key=value, e.g. forcing.frequency=20")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        except RecursionError:
            raise SceneError(f"--set {key}=...: the value is nested too deeply") from None
        if not _plain_value(value):
            raise SceneError(
                f"--set {text!r}: a TOML {_toml_kind(value)}; allowed: a number, a boolean, a "
                "string or an array of numbers (as the key's type allows)"
            )
        out[key.strip()] = value
    return out


def _plain_value(value: Any) -> bool:
    """A value a scene key can take: a number, a boolean, a string or an array of numbers."""
    if isinstance(value, list):
        return all(_is_number(v) for v in value)
    return isinstance(value, bool | int | float | str)


def _toml_kind(value: Any) -> str:
    """What a TOML value is, as the error messages name it."""
    if isinstance(value, dict):
        return "table"
    if isinstance(value, list):
        return "array holding other than numbers"
    return {"datetime": "date-time", "date": "date", "time": "time"}.get(
        type(value).__name__, type(value).__name__
    )


def override_key(where: str, key: str) -> tuple[str, str]:
    """The (section, key) of an override's "section.key"; a SceneError starting `where` if
    the scene has no such key."""
    section, _, name = key.partition(".")
    if section not in SECTIONS:
        raise SceneError(f"{where}: no section [{section}]; allowed: {', '.join(SECTIONS)}")
    names = [f.name for f in dataclasses.fields(SECTIONS[section])]
    if section == "forcing":
        names.append("amplitude_diameters")
    if name not in names:
        raise SceneError(f"{where}: no key {name!r} in [{section}]; allowed: {', '.join(names)}")
    return section, name


def with_overrides(scene: Scene, overrides: dict[str, Any]) -> Scene:
    """`scene` with values changed ("section.key" -> value), validated exactly as a scene
    file is. The result keeps the scene's name and records its overrides; its run folder
    follows from its values (`RunFolder.of`), so an override equal to the base changes
    nothing; no overrides: the scene itself."""
    if not overrides:
        return scene
    data = scene.to_dict()
    for key, value in overrides.items():
        section, name = override_key(f"--set {key}={value!r}", key)
        if key == "forcing.amplitude_diameters":
            data["forcing"].pop("amplitude", None)  # the amplitude follows from it
        data[section][name] = value
    data["overrides"] = {**scene.overrides, **overrides}
    changed = scene_from_dict(data, source=f"{scene.name} with --set {overrides}")
    return dataclasses.replace(changed, origin=scene.origin)


def packaged_names(folder: str) -> list[str]:
    """The names of the TOML files the package ships in `folder` (scenes, sweeps)."""
    files = resources.files("pipeline") / folder
    return sorted(p.name.removesuffix(".toml") for p in files.iterdir() if p.name.endswith(".toml"))


def read_packaged(
    spec: str, folder: str, what: str, error: type[Exception], shown: str
) -> tuple[bytes, str, Path | None]:
    """The TOML of the built-in `what` named `spec` (in `folder`), or of the file at that path:
    its bytes, its source for messages and the file's folder (None: built in). `shown` is
    `spec` as a message shows it; what cannot be found or read is an `error`."""
    if spec in packaged_names(folder):
        raw = (resources.files("pipeline") / folder / f"{spec}.toml").read_bytes()
        return raw, f"built-in {what} {spec!r}", None
    path = Path(spec)
    if not path.is_file():
        raise error(
            f"{what} {shown}: no such file, and not a built-in {what} "
            f"(built-in: {', '.join(packaged_names(folder))})"
        )
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return raw, str(path), path.resolve().parent


def builtin_names() -> list[str]:
    return packaged_names("scenes")


def load_scene(spec: str | Path) -> Scene:
    """Load a built-in scene by name, or a scene file by path."""
    spec = str(spec)
    raw, source, _ = read_packaged(spec, "scenes", "scene", SceneError, repr(spec))
    data = parse_toml(raw, source)
    _check_file_overrides(source, data.get("overrides"))
    return dataclasses.replace(scene_from_dict(data, source=source), origin=spec)


def parse_toml(raw: bytes, source: str, error: type[Exception] = SceneError) -> dict[str, Any]:
    """TOML from the bytes of a file (a scene, a sweep spec): UTF-8, a leading byte-order mark
    dropped (editors on Windows write one); whatever else the bytes hold is `error` with one
    line naming `source`."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise error(f"{source}: not UTF-8 text (a UTF-16 byte-order mark); allowed: UTF-8")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(
            f"{source}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
            "allowed: a TOML file in UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise error(f"{source}: not valid TOML: arrays or tables nested too deeply") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer of more digits than Python takes
        raise error(f"{source}: not valid TOML: {exc}") from None


def _check_file_overrides(source: str, overrides: Any) -> None:
    """A scene file's [overrides] (what `show --json` records of `--set`): keys and values
    as `--set` allows them; the values themselves are checked where the scene holds them."""
    if overrides is None:
        return
    if not isinstance(overrides, dict):
        raise SceneError(f"{source}: 'overrides' must map 'section.key' to a value")
    for key, value in overrides.items():
        override_key(f"{source}: [overrides] {key!r}", key)
        if not _plain_value(value):
            raise SceneError(
                f"{source}: [overrides] {key} = {value!r} is a TOML {_toml_kind(value)}; "
                "allowed: a number, a boolean, a string or an array of numbers"
            )


def scene_from_dict(data: dict[str, Any], *, source: str = "scene") -> Scene:
    """Validate plain data (as parsed from TOML) into a Scene."""
    allowed = {"name", "description", "assumptions", "overrides", *SECTIONS}
    _refuse_unknown(source, "", data, allowed)
    name = data.get("name")
    if not isinstance(name, str):
        raise SceneError(f"{source}: key 'name' is missing or not a string")
    if not NAME_PATTERN.match(name) or len(name) > NAME_MAX:
        raise SceneError(
            f"{source}: name = {name[:80]!r} may hold only letters, digits, '_' and '-', at "
            f"most {NAME_MAX} (it becomes a folder and reaches OpenFOAM dictionaries)"
        )
    data = dict(data)
    data.setdefault("description", "")
    forcing = data.get("forcing")
    if isinstance(forcing, dict) and "amplitude_diameters" in forcing:
        data["forcing"] = _amplitude_from_diameters(source, forcing, data.get("bed"))
    sections = {}
    for key, cls in SECTIONS.items():
        raw = data.get(key, {} if key in OPTIONAL_SECTIONS else None)
        if not isinstance(raw, dict):
            raise SceneError(f"{source}: section [{key}] is missing")
        sections[key] = _load_section(source, key, cls, raw)
    assumptions = data.get("assumptions", {})
    if not isinstance(assumptions, dict) or not all(
        isinstance(v, str) for v in assumptions.values()
    ):
        raise SceneError(f"{source}: [assumptions] must map 'section.key' to a reason string")
    for key in assumptions:
        section, _, name_ = key.partition(".")
        known = SECTIONS.get(section)
        if known is None or name_ not in {f.name for f in dataclasses.fields(known)}:
            raise SceneError(f"{source}: assumptions names {key!r}, which is not a scene key")
    sections["tank"] = _square_by_default(sections["tank"])
    overrides = data.get("overrides", {})
    if not isinstance(overrides, dict):
        raise SceneError(f"{source}: 'overrides' must map 'section.key' to a value")
    scene = Scene(
        name=name,
        description=str(data["description"]),
        assumptions=dict(assumptions),
        overrides=dict(overrides),
        **sections,
    )
    _check_consistency(source, scene)
    return scene


def _square_by_default(tank: Tank) -> Tank:
    """A tank whose half_span is not given is square: half_span = half_width."""
    if math.isnan(tank.half_span):
        return dataclasses.replace(tank, half_span=tank.half_width)
    return tank


def _refuse_unknown(source: str, where: str, data: dict, allowed: set[str]) -> None:
    unknown = sorted(set(data) - allowed)
    if unknown:
        place = f"[{where}] " if where else ""
        raise SceneError(
            f"{source}: unknown key {place}{unknown[0]!r}; allowed: {', '.join(sorted(allowed))}"
        )


def _amplitude_from_diameters(source: str, forcing: dict, bed: Any) -> dict:
    """The paper gives amplitudes in particle diameters; A = n d_p."""
    if "amplitude" in forcing:
        raise SceneError(
            f"{source}: [forcing] gives both 'amplitude' and 'amplitude_diameters'; give one"
        )
    n = forcing["amplitude_diameters"]
    d_p = bed.get("particle_diameter") if isinstance(bed, dict) else None
    if not _is_number(n) or not _is_number(d_p):
        raise SceneError(
            f"{source}: [forcing] amplitude_diameters = {n!r} needs a number and "
            "[bed] particle_diameter"
        )
    rest = {k: v for k, v in forcing.items() if k != "amplitude_diameters"}
    return {**rest, "amplitude": float(n) * float(d_p)}


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _load_section(source: str, key: str, cls: type, raw: dict) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    _refuse_unknown(source, key, raw, set(fields))
    values = {}
    for name, spec in fields.items():
        where = f"{source}: [{key}] {name}"
        if name not in raw:
            if spec.default is dataclasses.MISSING:
                raise SceneError(f"{where} is missing ({spec.metadata['doc']})")
            continue
        value = raw[name]
        if spec.metadata.get("table"):
            values[name] = _check_table(where, value)
            continue
        if "choices" in spec.metadata:
            choices = spec.metadata["choices"]
            if value not in choices:
                raise SceneError(f"{where} = {value!r}; allowed: {', '.join(choices)}")
        else:
            values[name] = _check_number(where, value, spec)
            continue
        values[name] = value
    return cls(**values)


def _check_table(where: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or not all(_is_number(v) for v in value):
        raise SceneError(f"{where} = {value!r}; allowed: a list of numbers")
    if not all(math.isfinite(v) for v in value):
        raise SceneError(f"{where} = {value!r} holds a value that is not finite")
    return tuple(float(v) for v in value)


def _check_number(where: str, value: Any, spec: dataclasses.Field) -> float | int:
    unit = spec.metadata["unit"]
    shown = "" if unit == "1" else f" {unit}"
    lo, hi = spec.metadata["range"]
    if not _is_number(value):
        raise SceneError(f"{where} = {value!r} is not a number (expected {unit})")
    if spec.type == "int":
        if not isinstance(value, int):
            raise SceneError(f"{where} = {value!r} must be a whole number")
    elif not math.isfinite(value):
        raise SceneError(f"{where} = {value!r} is not finite")
    if not lo <= value <= hi:
        raise SceneError(
            f"{where} = {value!r}{shown} is outside the allowed range [{lo:g}, {hi:g}]{shown}; "
            "scene values are SI units (metres, seconds, kilograms)"
        )
    return value if spec.type == "int" else float(value)


def _check_deflection(fail: Any, p: Plate) -> None:
    x, w = p.deflection_x, p.deflection_w
    if p.kind != "flexible":
        fail("[plate] deflection_x, deflection_w: a rigid plate does not bend; use kind = flexible")
    if len(x) != len(w) or len(x) < 2:
        fail(
            f"[plate] deflection_x has {len(x)} values and deflection_w {len(w)}; allowed: two "
            "lists of one length, at least 2"
        )
    if any(b <= a for a, b in itertools.pairwise(x)):
        fail(f"[plate] deflection_x = {list(x)} must be strictly ascending")
    if x[0] > 0.0 or x[-1] < p.half_width:
        fail(
            f"[plate] deflection_x covers [{x[0]:g}, {x[-1]:g}] m; allowed: from 0 (the centre) "
            f"to at least half_width = {p.half_width:g} m"
        )
    if max(abs(v) for v in w) == 0.0:
        fail("[plate] deflection_w is zero everywhere; the plate would not move")


def _check_consistency(source: str, scene: Scene) -> None:
    """Rules that tie several values together."""
    p, g, t, f = scene.plate, scene.gap, scene.tank, scene.forcing

    def fail(message: str) -> None:
        raise SceneError(f"{source}: {message}")

    if f.amplitude >= g.height:
        fail(
            f"[forcing] amplitude = {f.amplitude:g} m must be below [gap] height = "
            f"{g.height:g} m (the plate would reach the bed)"
        )
    if f.amplitude > MAX_AMPLITUDE_TO_GAP * g.height:
        fail(
            f"[forcing] amplitude = {f.amplitude:g} m is A/H = {f.amplitude / g.height:.3g} of the "
            f"gap; allowed: A/H <= {MAX_AMPLITUDE_TO_GAP} (beyond it the moving mesh shears the "
            "cells at the plate edge until the bed pressure no longer converges and the solver "
            "fails); lower the amplitude or widen the gap"
        )
    if scene.mesh.steps_per_period < MIN_STEPS_PER_PERIOD:
        fail(
            f"[mesh] steps_per_period = {scene.mesh.steps_per_period} is below "
            f"{MIN_STEPS_PER_PERIOD}: the run stays stable but its bed pressure is off by more "
            f"than 10 %; allowed: {MIN_STEPS_PER_PERIOD} or more (48 is the default)"
        )
    if t.half_width <= p.half_width:
        fail(
            f"[tank] half_width = {t.half_width:g} m must exceed [plate] half_width = "
            f"{p.half_width:g} m (the plate must fit in the tank)"
        )
    if t.half_span <= 0.5 * p.span:
        fail(
            f"[tank] half_span = {t.half_span:g} m must exceed half the [plate] span = "
            f"{0.5 * p.span:g} m (the plate must fit in the tank across it too)"
        )
    top = g.height + p.thickness + f.amplitude
    if t.water_depth <= top:
        fail(
            f"[tank] water_depth = {t.water_depth:g} m must exceed gap + plate thickness + "
            f"amplitude = {top:g} m (the plate must stay submerged)"
        )
    if p.kind == "flexible" and not p.measured:
        for name in ("youngs_modulus", "poisson_ratio", "density"):
            if math.isnan(getattr(p, name)):
                fail(
                    f"[plate] {name} is missing; a flexible plate needs it (or a measured "
                    "deflection_x, deflection_w)"
                )
    if p.deflection_x or p.deflection_w:
        _check_deflection(fail, p)
    if p.model == "fem" and p.kind != "flexible":
        fail("[plate] model = 'fem': a rigid plate does not bend; use kind = flexible")
    if p.model == "fem" and p.rod_radius >= 0.5 * min(p.half_width, 0.5 * p.span):
        fail(
            f"[plate] rod_radius = {p.rod_radius:g} m; allowed: below half the smaller of "
            f"half_width and span/2 = {0.5 * min(p.half_width, 0.5 * p.span):g} m (the rod "
            "holds the plate at its centre, not across it)"
        )
    dx = p.half_width / scene.mesh.cells_per_half_width
    narrowest = g.height - f.amplitude
    if narrowest < 2.0 * dx:
        fail(
            f"[mesh] level = {scene.mesh.level!r} gives cells of {dx:.3g} m, too coarse for the "
            f"narrowest gap H - A = {narrowest:.3g} m (needs 2 cells); choose a finer level"
        )
    if p.thickness < 0.25 * dx:
        fail(
            f"[mesh] level = {scene.mesh.level!r} gives cells of {dx:.3g} m, too coarse to hold a "
            f"plate of thickness {p.thickness:g} m; choose a finer level"
        )


# --- the scene format as a table (README "Scenes", checked by tests/test_docs.py) -------

# What a field left out means where its default is "not given" (NaN or an empty list).
_NOT_GIVEN = {
    "plate.youngs_modulus": "not given (a flexible plate needs it)",
    "plate.poisson_ratio": "not given (a flexible plate needs it)",
    "plate.density": "not given (a flexible plate needs it)",
    "plate.deflection_x": "not given (the plate model's shape)",
    "plate.deflection_w": "not given (the plate model's shape)",
    "tank.half_span": "= half_width (a square tank)",
    "heap.t_end": "not given (stop at the repose slope)",
    "heap.cfl": "not given (the scheme's own)",
}
_REQUIRED_OR = {"forcing.amplitude": " (or `amplitude_diameters`)"}
# Keys outside the sections' dataclasses, as scene_from_dict reads them.
_OTHER_KEYS = (
    ("`name`", "", "letters, digits, `_`, `-`; at most 64", "required", "the scene's name"),
    ("`description`", "", "text", '`""`', "one line about the scene"),
    (
        "`[assumptions]`",
        "",
        '`"section.key" = "reason"`',
        "none",
        "values the paper does not give, each with its reason (labels, not values)",
    ),
    (
        "`[overrides]`",
        "",
        '`"section.key" = value`',
        "none",
        "the `--set` changes a scene records (written by `show --json`)",
    ),
)


def _shown(value: float) -> str:
    """A number as the table shows it: 1e6 rather than 1e+06."""
    text = f"{value:g}"
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + m[1].replace("+", "") + m[2], text)


@dataclass(frozen=True)
class KeyReference:
    """One scene key as the reference shows it (markdown: `code` in backticks)."""

    section: str
    name: str
    unit: str  # "-": dimensionless; "": not a number
    allowed: str
    default: str
    meaning: str


_AMPLITUDE_DIAMETERS = KeyReference(
    "forcing",
    "amplitude_diameters",
    "d_p",
    "a number",
    "not given",
    "A in particle diameters, A = n d_p (instead of `amplitude`)",
)


def key_references() -> list[KeyReference]:
    """Every key of the sections, from its field's metadata (the validation's own), and
    [forcing] amplitude_diameters: the one source of `reference_table` and `template`."""
    out = []
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            meta = f.metadata
            unit = meta.get("unit", "")
            unit = "-" if unit == "1" else unit
            if "choices" in meta:
                allowed = ", ".join(f"`{c}`" for c in meta["choices"])
            elif meta.get("table"):
                allowed = "a list of numbers"
            else:
                lo, hi = meta["range"]
                allowed = f"{_shown(lo)} .. {_shown(hi)}" + (" (whole)" if f.type == "int" else "")
            if f.default is dataclasses.MISSING:
                default = "required" + _REQUIRED_OR.get(f"{section}.{f.name}", "")
            elif f.default == () or (isinstance(f.default, float) and math.isnan(f.default)):
                default = _NOT_GIVEN.get(f"{section}.{f.name}", "not given")
            elif isinstance(f.default, str):
                default = f"`{f.default}`"
            else:
                default = _shown(f.default)
            doc = re.sub(r"\s*\[(m|Pa|Hz|m\^2|kg/m\^3|m\^2/s|-|degrees)\]$", "", meta["doc"])
            out.append(KeyReference(section, f.name, unit, allowed, default, doc))
        if section == "forcing":  # read by scene_from_dict, not a field
            out.append(_AMPLITUDE_DIAMETERS)
    return out


def reference_table() -> str:
    """The scene format as a markdown table, from the sections' field metadata: every key,
    its unit, the values allowed, its default and what it means. README.md holds this table
    between its scene-reference markers; tests/test_docs.py fails when the two differ."""
    rows = ["| key | unit | allowed | default | meaning |", "|---|---|---|---|---|"]
    rows += [f"| {' | '.join(row)} |" for row in _OTHER_KEYS[:2]]
    for key in key_references():
        meaning = key.meaning.replace("|", "\\|")  # a bar would end the markdown cell
        rows.append(
            f"| `[{key.section}] {key.name}` | {key.unit} | {key.allowed} | {key.default} | "
            f"{meaning} |"
        )
    rows += [f"| {' | '.join(row)} |" for row in _OTHER_KEYS[2:]]
    return "\n".join(rows) + "\n"


# --- a scene as a commented TOML file (`heapfoam show SCENE --template`) -------------------


def _toml(value: Any) -> str:
    """A scene value as TOML: a finite float exactly (repr), a string JSON-escaped (a TOML
    basic string), a list of numbers."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    return "[" + ", ".join(_toml(v) for v in value) + "]"


def _comment(*parts: str) -> str:
    return "# " + "; ".join(p.replace("`", "") for p in parts if p)


def template(scene: Scene) -> str:
    """`scene` as a scene file listing every key: its value, and above it as a comment its
    meaning, unit, allowed values and default (`key_references`, the validation's metadata).
    A key the scene does not give (no value: NaN or an empty list) is written commented out.
    Loaded as it is, it gives `scene` again."""
    data = scene.to_dict()
    lines = [
        f"# Scene {scene.name}: every key with its meaning, unit, allowed values and default;",
        "# SI units. Written by `heapfoam show --template`; load it as it is, or edit it (a key",
        "# left out takes its default; a required one must stay).",
    ]
    for (_, _, allowed, default, meaning), key in zip(
        _OTHER_KEYS[:2], ("name", "description"), strict=True
    ):
        lines += [_comment(meaning, f"allowed: {allowed}", f"default: {default}")]
        lines += [f"{key} = {_toml(data[key])}"]
    section = None
    for key in key_references():
        if key.section != section:
            section = key.section
            lines += ["", f"[{section}]"]
        unit = f"unit {key.unit}" if key.unit else ""
        lines.append(
            _comment(key.meaning, unit, f"allowed: {key.allowed}", f"default: {key.default}")
        )
        value = data[section].get(key.name)
        lines.append(f"# {key.name} =" if value is None else f"{key.name} = {_toml(value)}")
    for table, (_, _, allowed, _, meaning) in zip(
        ("assumptions", "overrides"), _OTHER_KEYS[2:], strict=True
    ):
        lines += ["", _comment(meaning, f"allowed: {allowed}"), f"[{table}]"]
        lines += [f"{_toml(k)} = {_toml(v)}" for k, v in data.get(table, {}).items()]
    return "\n".join(lines) + "\n"

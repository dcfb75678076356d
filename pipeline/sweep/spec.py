"""A sweep spec: one TOML file naming a base scene, the tiers to run and the axes to sweep.

    name = "square-f-gap"            # the folder runs/sweeps/<name>
    base = "square-15hz"             # a built-in scene or a scene file (relative to the spec)
    tiers = ["potential"]            # bed-pressure tiers, each grown into a heap
    compare = false                  # also write each point's compare.png and summary.md
    zip = false                      # true: the axes vary together (equal lengths)
    ranks = 1                        # OpenFOAM ranks per job (a tier that runs the CFD)
    [axes]                           # any scene key "section.key"
    "forcing.frequency" = [10.0, 15.0, 20.0]                 # a list of values
    "gap.height" = {start = 0.018, stop = 0.021, num = 2}    # num values, both ends included
    "forcing.amplitude" = {start = 5e-4, stop = 2e-3, step = 5e-4}   # stop included
    [set]                            # overrides every point shares ("heap.cells" = 50)

The points are the full product of the axes (the first axis slowest), or with `zip = true`
the i-th values of every axis together. Each point is the base scene with its overrides
(`scene.with_overrides`), and `load_spec` validates every point's scene (keys and ranges)
before anything runs, naming the point. A point is named after its swept values
(`forcing_frequency-10.0__gap_height-0.018`); a name past MAX_NAME bytes is cut to a readable
prefix and a digest of the whole, so no folder name reaches the filesystem's limit.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import reprlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import tiers
from pipeline.errors import OptionError, SceneError
from pipeline.scene import (
    NAME_PATTERN,
    SECTIONS,
    Scene,
    builtin_names,
    load_scene,
    packaged_names,
    parse_toml,
    read_packaged,
    with_overrides,
)

KEYS = {"name", "base", "tiers", "axes", "set", "zip", "compare", "ranks", "description"}
RANGE_KEYS = ({"start", "stop", "num"}, {"start", "stop", "step"})
MAX_POINTS = 100000
VALUE_TEXT = re.compile(r"[^A-Za-z0-9_.+-]")
MAX_NAME = 80  # bytes of a point's (and the sweep's) folder name; the filesystem allows 255
DIGEST = 12  # hex digits of the digest that ends a shortened point name

# A value as an error message shows it: short, however long or deep the value.
_SHOW = reprlib.Repr()
_SHOW.maxlevel, _SHOW.maxstring, _SHOW.maxother, _SHOW.maxlist, _SHOW.maxdict = 3, 60, 60, 6, 4


def show(value: Any) -> str:
    return _SHOW.repr(value)


class SpecError(OptionError):
    """A sweep spec that cannot be run: the key, the value and what is allowed."""


@dataclass(frozen=True)
class Axis:
    key: str  # "section.key"
    values: tuple[Any, ...]

    @property
    def dim(self) -> str:
        """The dimension's name in sweep.nc: the key with dots as underscores."""
        return self.key.replace(".", "_")


@dataclass(frozen=True)
class Point:
    name: str  # its folder under points/
    index: tuple[int, ...]  # its position on the axes (zip: the one shared index)
    overrides: dict[str, Any]  # the spec's [set] and this point's axis values


@dataclass(frozen=True)
class SweepSpec:
    name: str
    base: str  # a built-in scene name or an absolute path to a scene file
    tiers: tuple[str, ...]
    axes: tuple[Axis, ...]
    fixed: dict[str, Any]  # [set]
    zip: bool = False
    compare: bool = False
    ranks: int = 1
    description: str = ""

    @property
    def shape(self) -> tuple[int, ...]:
        return (len(self.axes[0].values),) if self.zip else tuple(len(a.values) for a in self.axes)

    def points(self) -> list[Point]:
        if self.zip:
            combos = [((i,), [a.values[i] for a in self.axes]) for i in range(self.shape[0])]
        else:
            ranges = [range(len(a.values)) for a in self.axes]
            combos = [
                (idx, [a.values[i] for a, i in zip(self.axes, idx, strict=True)])
                for idx in itertools.product(*ranges)
            ]
        out = []
        for idx, values in combos:
            swept = {a.key: v for a, v in zip(self.axes, values, strict=True)}
            name = "__".join(f"{k.replace('.', '_')}-{value_text(v)}" for k, v in swept.items())
            out.append(Point(point_name(name), idx, {**self.fixed, **swept}))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "base": self.base,
            "tiers": list(self.tiers),
            "axes": {a.key: list(a.values) for a in self.axes},
            "set": dict(self.fixed),
            "zip": self.zip,
            "compare": self.compare,
            "ranks": self.ranks,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)


def value_text(value: Any) -> str:
    """A value as it appears in a point's name: exact (repr of a float), path-safe."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return VALUE_TEXT.sub("_", str(value))


def point_name(full: str) -> str:
    """`full` if it fits in MAX_NAME bytes, else its readable start, '-' and a digest of all
    of it (distinct points keep distinct names)."""
    raw = full.encode()
    if len(raw) <= MAX_NAME:
        return full
    digest = hashlib.sha256(raw).hexdigest()[:DIGEST]
    prefix = raw[: MAX_NAME - DIGEST - 1].decode(errors="ignore").rstrip("_-.")
    return f"{prefix}-{digest}"


def builtin_sweeps() -> list[str]:
    return packaged_names("sweeps")


def load_spec(spec: str | Path) -> SweepSpec:
    """A built-in sweep by name, or a spec file by path, validated: the spec, then every
    point's scene (`check_points`)."""
    text_spec = str(spec)
    raw, source, here = read_packaged(text_spec, "sweeps", "sweep", SpecError, show(text_spec))
    spec = spec_from_dict(parse_toml(raw, source, SpecError), source=source, here=here)
    check_points(spec, source)
    return spec


def base_scene(spec: SweepSpec, source: str) -> Scene:
    """The spec's base scene; one that cannot be loaded is a SpecError naming it."""
    try:
        return load_scene(spec.base)
    except SceneError as exc:
        raise SpecError(f"{source}: base {spec.base}: {exc}") from None


def check_points(spec: SweepSpec, source: str) -> None:
    """Every point's scene (the base with its overrides) validated as a scene file is; the
    first that is not is a SpecError naming the point, the key and what is allowed."""
    base = base_scene(spec, source)
    for point in spec.points():
        try:
            with_overrides(base, point.overrides)
        except SceneError as exc:
            # with_overrides names the scene and every override; the point's name says it
            text = str(exc).removeprefix(f"{base.name} with --set {point.overrides}: ")
            raise SpecError(f"{source}: point {point.name}: {text}") from None


def spec_from_dict(
    data: dict[str, Any], *, source: str = "sweep", here: Path | None = None
) -> SweepSpec:
    """Validate plain data (as parsed from TOML) into a SweepSpec; a relative `base` path is
    taken from `here` (the spec file's folder)."""
    unknown = sorted(set(data) - KEYS)
    if unknown:
        raise SpecError(
            f"{source}: unknown key {show(unknown[0])}; allowed: {', '.join(sorted(KEYS))}"
        )
    name = data.get("name")
    if not isinstance(name, str) or not NAME_PATTERN.match(name) or len(name) > MAX_NAME:
        raise SpecError(
            f"{source}: name = {show(name)}; allowed: a string of letters, digits, '_' and '-', "
            f"at most {MAX_NAME} (it becomes the folder runs/sweeps/<name>)"
        )
    base = data.get("base")
    if not isinstance(base, str) or not base:
        raise SpecError(f"{source}: base = {show(base)}; allowed: a built-in scene or a scene file")
    if base not in builtin_names():
        path = Path(base) if here is None else here / base
        if not path.is_file():
            raise SpecError(
                f"{source}: base = {show(base)}: no such file, and not a built-in scene "
                f"(built-in: {', '.join(builtin_names())})"
            )
        base = str(path.resolve())
    names = data.get("tiers")
    if not isinstance(names, list) or not names or not all(isinstance(t, str) for t in names):
        raise SpecError(
            f"{source}: tiers = {show(names)}; allowed: a list of {', '.join(tiers.TIERS)}"
        )
    for t in names:
        if t not in tiers.TIERS:
            raise SpecError(
                f"{source}: tiers: unknown tier {show(t)}; allowed: {', '.join(tiers.TIERS)}"
            )
    if len(set(names)) != len(names):
        raise SpecError(f"{source}: tiers = {show(names)} names a tier twice")
    raw_axes = data.get("axes")
    if not isinstance(raw_axes, dict) or not raw_axes:
        raise SpecError(
            f'{source}: [axes] is missing or empty; allowed: "section.key" = [values] or '
            "{start, stop, num} or {start, stop, step}"
        )
    axes = tuple(_axis(source, key, value) for key, value in raw_axes.items())
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise SpecError(f'{source}: set = {show(fixed)}; allowed: a table of "section.key" = value')
    for key, value in fixed.items():
        _check_key(source, "set", key)
        _check_value(source, f"set: {show(key)}", value)
        if key in raw_axes:
            raise SpecError(
                f"{source}: {show(key)} is both swept ([axes]) and set ([set]); allowed: one"
            )
    flags = {}
    for flag in ("zip", "compare"):
        value = data.get(flag, False)
        if not isinstance(value, bool):
            raise SpecError(f"{source}: {flag} = {show(value)}; allowed: true or false")
        flags[flag] = value
    ranks = data.get("ranks", 1)
    if isinstance(ranks, bool) or not isinstance(ranks, int) or not 1 <= ranks <= 4096:
        raise SpecError(f"{source}: ranks = {show(ranks)}; allowed: an integer from 1 to 4096")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SpecError(f"{source}: description = {show(description)}; allowed: a string")
    spec = SweepSpec(
        name=name,
        base=base,
        tiers=tuple(names),
        axes=axes,
        fixed=dict(fixed),
        ranks=ranks,
        description=description,
        **flags,
    )
    if spec.zip and len({len(a.values) for a in axes}) > 1:
        lengths = ", ".join(f"{a.key} {len(a.values)}" for a in axes)
        raise SpecError(f"{source}: zip = true needs axes of equal length; given: {lengths}")
    if math.prod(spec.shape) > MAX_POINTS:
        raise SpecError(f"{source}: {math.prod(spec.shape)} points; allowed: at most {MAX_POINTS}")
    names_seen = [p.name for p in spec.points()]
    if len(set(names_seen)) != len(names_seen):
        raise SpecError(f"{source}: two points share a name: an axis repeats a value")
    return spec


def _check_key(source: str, where: str, key: Any) -> None:
    section, _, name = str(key).partition(".")
    if section not in SECTIONS or not name:
        raise SpecError(
            f'{source}: {where}: key {show(key)}; allowed: "section.key" with section one of '
            f"{', '.join(SECTIONS)}"
        )


def _check_value(source: str, where: str, value: Any) -> None:
    ok = isinstance(value, str | bool | int | float) and not (
        isinstance(value, float) and not math.isfinite(value)
    )
    if not ok:
        raise SpecError(
            f"{source}: {where} = {show(value)}; allowed: a finite number, string or bool"
        )


def _axis(source: str, key: str, raw: Any) -> Axis:
    _check_key(source, "axes", key)
    where = f"axes: {show(key)}"
    if isinstance(raw, list):
        if not raw:
            raise SpecError(f"{source}: {where} = []; allowed: at least one value")
        for value in raw:
            _check_value(source, where, value)
        return Axis(key, tuple(raw))
    if not isinstance(raw, dict) or set(raw) not in RANGE_KEYS:
        raise SpecError(
            f"{source}: {where} = {show(raw)}; allowed: a list of values, {{start, stop, num}} or "
            "{start, stop, step}"
        )
    for part in ("start", "stop"):
        value = raw[part]
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise SpecError(f"{source}: {where}: {part} = {show(value)}; allowed: a finite number")
    start, stop = float(raw["start"]), float(raw["stop"])
    if "num" in raw:
        num = raw["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= MAX_POINTS:
            raise SpecError(
                f"{source}: {where}: num = {show(num)}; allowed: an integer from 1 to {MAX_POINTS}"
            )
        if num == 1:
            return Axis(key, (start,))
        values = (start + (stop - start) * i / (num - 1) for i in range(num))
        return Axis(key, tuple(float(f"{v:.12g}") for v in values))
    step = raw["step"]
    if isinstance(step, bool) or not isinstance(step, int | float) or not step > 0:
        raise SpecError(f"{source}: {where}: step = {show(step)}; allowed: a number > 0")
    if stop < start:
        raise SpecError(
            f"{source}: {where}: stop = {show(stop)} < start = {show(start)}; "
            "allowed: stop >= start"
        )
    count = math.floor((stop - start) / step * (1 + 1e-12) + 1e-9) + 1
    if count > MAX_POINTS:
        raise SpecError(f"{source}: {where}: {count} values; allowed: at most {MAX_POINTS}")
    return Axis(key, tuple(float(f"{start + i * step:.12g}") for i in range(count)))

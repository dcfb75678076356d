"""The package's structure: imports flow one way, and tiers are named only where they live.

Layers, lowest first: the scene and what only reads it; the OpenFOAM case on disk; the
tiers; the heap model; the stages and what renders or measures them; the CLI. A module may
import its own layer and the ones below, never a consumer above it; and no two modules may
import each other, directly or round a cycle.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from pipeline import tiers

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"
LAYERS: list[tuple[str, ...]] = [
    ("errors", "registry", "scene", "archive", "locks", "harmonic", "theory"),
    ("plate", "platefem", "runfolder"),
    ("bed",),
    ("foam",),
    ("tiers",),
    ("heap",),
    ("plots", "report", "stages", "fidelity", "studies", "sweep"),
    ("cli", "__main__", "__init__"),
]


def modules() -> dict[str, Path]:
    """Every module of the package by its dotted name under `pipeline`."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" and len(parts) > 1 else parts)
        found[name] = path
    return found


def imports(path: Path, known: set[str]) -> set[str]:
    """The package's modules that `path` imports (at any depth in the file)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            if name.startswith("pipeline."):
                inner = name.removeprefix("pipeline.")
                while inner and inner not in known:
                    inner = inner.rpartition(".")[0]
                if inner:
                    out.add(inner)
    return out


def layer(name: str) -> int:
    top = name.split(".")[0]
    for i, members in enumerate(LAYERS):
        if top in members:
            return i
    raise AssertionError(f"pipeline.{name} is in no layer of tests/test_architecture.py")


GRAPH = {name: imports(path, set(modules())) - {name} for name, path in modules().items()}


def test_every_module_has_a_layer():
    for name in GRAPH:
        layer(name)


@pytest.mark.parametrize("name", sorted(GRAPH))
def test_no_module_imports_a_layer_above_its_own(name):
    above = sorted(m for m in GRAPH[name] if layer(m) > layer(name))
    assert not above, f"pipeline.{name} imports its consumers {above}"


def test_no_import_cycles():
    """Within a layer too: depth-first search for a back edge. A package's __init__ may import
    its own modules (the registry imports the tiers it registers), which import it back."""

    def edges(name: str) -> set[str]:
        return {m for m in GRAPH[name] if not (name.startswith(f"{m}.") and m in GRAPH)}

    state: dict[str, int] = {}

    def visit(name: str, trail: list[str]) -> None:
        state[name] = 1
        for m in sorted(edges(name)):
            if state.get(m) == 1:
                cycle = [*trail[trail.index(m) :], m] if m in trail else [name, m]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if m not in state:
                visit(m, [*trail, m])
        state[name] = 2

    for name in sorted(GRAPH):
        if name not in state:
            visit(name, [name])


def test_the_cycle_finder_finds_a_cycle(monkeypatch):
    """The search above can fail: a planted cycle makes it raise."""
    monkeypatch.setitem(GRAPH, "scene", GRAPH["scene"] | {"theory"})
    with pytest.raises(AssertionError, match="import cycle"):
        test_no_import_cycles()


def test_only_the_command_line_imports_the_studies():
    """The studies measure the pipeline; the pipeline never runs them itself."""
    users = {n for n, found in GRAPH.items() if "studies" in found and not n.startswith("studies")}
    assert users <= {"cli"}, f"the studies are imported by {sorted(users)}"


def test_tier_names_appear_only_in_the_registry_and_their_own_modules():
    """A tier's name as a string literal (its registration, an archive's attribute) belongs
    in its own module; every other module reaches tiers through the registry. The figures'
    table of looks (`plots.LOOKS`: colours, markers, labels) is keyed by name, with a default
    for a tier it does not know."""
    own = {path.stem: path for path in (PACKAGE / "tiers").glob("*.py") if path.stem != "__init__"}
    for name, path in modules().items():
        text = path.read_text()
        literals = {
            node.value
            for node in ast.walk(ast.parse(text))
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
        }
        for tier in tiers.TIERS:
            home = tiers.get(tier).__class__.__module__.removeprefix("pipeline.")
            if name in (home, "tiers", "plots"):
                continue
            hits = [s for s in literals if re.fullmatch(rf"{re.escape(tier)}", s)]
            assert not hits, f"pipeline.{name} names tier {tier!r}; use the registry"
    assert own  # the tier modules were found

"""One shape for every plug-in point (tiers, heap models, heap schemes): a named registry with
register (or the decorator `add`), get, choices and the one error that lists them, so that a
name is never accepted in one place and refused in another (the scene's allowed names read the
registry too).

A registry may name the modules that fill it (as entry points do): they are imported the
first time a name is looked up, so that a low layer (the scene) can validate names against
plug-ins living in a higher one (the heap model) without importing it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar

from pipeline.errors import OptionError

T = TypeVar("T")
P = TypeVar("P")  # what `add` decorates: a plug-in's class or function, returned as it is


class Registry(Generic[T]):
    """Plug-ins of one kind by name, in the order they were registered."""

    def __init__(self, kind: str, *modules: str) -> None:
        self.kind = kind  # what a plug-in is, for the error: "pressure tier", "heap scheme"
        self._items: dict[str, T] = {}
        self._modules = modules  # imported on the first lookup: they register the plug-ins

    def _load(self) -> dict[str, T]:
        modules, self._modules = self._modules, ()
        for module in modules:
            importlib.import_module(module)
        return self._items

    def register(self, name: str, item: T) -> T:
        if name in self._items:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._items[name] = item
        return item

    def add(self, name: str) -> Callable[[P], P]:
        """`@registry.add(name)` on a plug-in's class or function: registers it as `name`, so
        that a plug-in is its definition alone; the definition is left as it is."""

        def decorate(item: P) -> P:
            self.register(name, item)  # type: ignore[arg-type]  # a P is a T, as the caller says
            return item

        return decorate

    def unregister(self, name: str) -> T:
        """Take `name` out again (a test's plug-in, after the test); returns it."""
        self.get(name)  # the error that lists the choices
        return self._items.pop(name)

    def get(self, name: str) -> T:
        try:
            return self._load()[name]
        except KeyError:
            raise OptionError(
                f"unknown {self.kind} {name!r}; allowed: {', '.join(self._items)}"
            ) from None

    def choices(self) -> tuple[str, ...]:
        return tuple(self._load())

    def values(self) -> list[T]:
        return list(self._load().values())

    def __contains__(self, name: object) -> bool:
        return name in self._load()

    def __iter__(self) -> Iterator[str]:
        return iter(self.choices())

    def __len__(self) -> int:
        return len(self._load())


# The heap's plug-in points; the scene validates [heap] model and scheme against them.
HEAP_MODELS: Registry[Any] = Registry("heap model", "pipeline.heap.model")
HEAP_SCHEMES: Registry[Any] = Registry("heap scheme", "pipeline.heap.schemes")

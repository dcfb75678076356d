"""One shape for every plug-in point (tiers, heap models, heap schemes): a named registry with
register, get, choices and the one error that lists them, so that a name is never accepted in
one place and refused in another (the scene's allowed names read `choices()` too)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Generic, TypeVar

from pipeline.errors import OptionError

T = TypeVar("T")


class Registry(Generic[T]):
    """Plug-ins of one kind by name, in the order they were registered."""

    def __init__(self, kind: str) -> None:
        self.kind = kind  # what a plug-in is, for the error: "pressure tier", "heap scheme"
        self._items: dict[str, T] = {}

    def register(self, name: str, item: T) -> T:
        if name in self._items:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._items[name] = item
        return item

    def unregister(self, name: str) -> T:
        """Take `name` out again (a test's plug-in, after the test); returns it."""
        self.get(name)  # the error that lists the choices
        return self._items.pop(name)

    def get(self, name: str) -> T:
        try:
            return self._items[name]
        except KeyError:
            raise OptionError(
                f"unknown {self.kind} {name!r}; allowed: {', '.join(self._items)}"
            ) from None

    def choices(self) -> tuple[str, ...]:
        return tuple(self._items)

    def values(self) -> list[T]:
        return list(self._items.values())

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

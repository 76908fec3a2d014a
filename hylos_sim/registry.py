"""One registry shape for every extension point: terrain kinds, path kinds, sensors, metrics and
controllers (docs/extending.md).

A :class:`Registry` maps names to what they name, in the order they were registered (the order a
report lists them in). Registering is ``@REG.register("name")`` on a definition, or
``REG.register("name", obj)``; a name registered twice is a :class:`ValueError` (a bug in the code
that registers it); a name looked up from a file that no one registered is a one-line
:class:`ConfigError` naming the file and key and listing the known names (:meth:`Registry.lookup`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any, Generic, TypeVar

from .errors import ConfigError

T = TypeVar("T")
_NOTHING: Any = object()


class Registry(Mapping[str, T], Generic[T]):
    """Named entries of one extension point (``what``: "terrain kind", "sensor", ...), in
    registration order; read as a mapping (``REG[name]``, ``name in REG``, ``REG.items()``).

    ``on_register(name, obj)``, when given, checks an entry and wires it where else it is read
    (a sensor's config table, say) before it is added; what it raises refuses the entry.
    """

    def __init__(self, what: str, on_register: Callable[[str, T], None] | None = None):
        self.what = what
        self._on_register = on_register
        self._entries: dict[str, T] = {}

    def register(self, name: str, obj: T = _NOTHING) -> Any:
        """``register(name, obj)`` adds ``obj`` and returns it; ``register(name)`` is a decorator
        that adds what it decorates and returns it unchanged. A name registered twice raises
        :class:`ValueError` (registering the very same object again is a no-op: a module run twice)."""
        if obj is _NOTHING:
            def decorate(target: T) -> T:
                return self.register(name, target)
            return decorate
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.what} needs a non-empty name (got {name!r})")
        if name in self._entries:
            if self._entries[name] is obj:
                return obj
            raise ValueError(f"{self.what} {name!r} is registered twice{_labels(self._entries[name], obj)}")
        if self._on_register is not None:
            self._on_register(name, obj)
        self._entries[name] = obj
        return obj

    def unregister(self, name: str) -> None:
        """Remove an entry (tests that register an example take it out again)."""
        del self._entries[name]

    __delitem__ = unregister

    def lookup(self, name: Any, source: str, key: str) -> T:
        """The entry ``name`` read from a file: a one-line :class:`ConfigError` naming ``source``
        and ``key`` and listing the known names when there is none."""
        if not isinstance(name, str) or name not in self._entries:
            raise ConfigError(source, key, f"must be one of {', '.join(map(repr, self._entries))} (got {name!r})")
        return self._entries[name]

    def names(self) -> list[str]:
        """The registered names, in registration order."""
        return list(self._entries)

    def __getitem__(self, name: str) -> T:
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self._entries)})"


def _labels(first: Any, second: Any) -> str:
    """`` (First, Second)``: the two classes or functions given one name; nothing for other objects."""
    names = [getattr(x, "__qualname__", None) for x in (first, second)]
    return f" ({names[0]}, {names[1]})" if all(isinstance(n, str) for n in names) else ""

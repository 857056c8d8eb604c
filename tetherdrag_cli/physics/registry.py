"""A registry: the entries of one extension point by their case-file name, open to new ones.

Each extension point (quadrature rules, split rules, ...) keeps one :class:`Registry`; its
entries carry what the rest of the code asks of them, so that code asks the entry, never the
name. A registry is a read-only mapping (``name in REGISTRY``, ``REGISTRY[name]``, iteration in
the order of registration) with :meth:`Registry.register` and :meth:`Registry.unregister`.

:meth:`Registry.names_where` and :meth:`Registry.attribute` give live views (a set of names, a
mapping name -> one attribute of the entry) that follow later registrations.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Set
from typing import Any, Generic, TypeVar

Entry = TypeVar("Entry")


class Registry(Mapping[str, Entry], Generic[Entry]):
    """Entries by name, in the order of registration.

    Parameters
    ----------
    what : str
        What an entry is, in words, for messages (``"quadrature rule"``).
    entries : mapping of str to entry, optional
        The built-in entries.

    Examples
    --------
    >>> colours = Registry("colour", {"red": 1})
    >>> colours.register("blue", 2)
    >>> list(colours), colours["blue"]
    (['red', 'blue'], 2)
    >>> colours.unregister("blue"); "blue" in colours
    False
    """

    def __init__(self, what: str, entries: Mapping[str, Entry] | None = None) -> None:
        self.what = what
        self._entries: dict[str, Entry] = dict(entries or {})

    def __getitem__(self, name: str) -> Entry:
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}, {list(self._entries)})"

    def register(self, name: str, entry: Entry, replace: bool = False) -> None:
        """Add ``entry`` under ``name``; a name already taken is refused unless ``replace``."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.what} needs a non-empty name, got {name!r}")
        if name in self._entries and not replace:
            raise ValueError(f"the {self.what} {name!r} is already registered")
        self._entries[name] = entry

    def unregister(self, name: str) -> None:
        """Remove the entry ``name`` (``KeyError`` if there is none)."""
        del self._entries[name]

    def known(self, name: str) -> Entry:
        """The entry ``name``; ``ValueError`` naming the known ones if there is none."""
        if name not in self._entries:
            raise ValueError(f"unknown {self.what} {name!r}; known: {', '.join(self._entries)}")
        return self._entries[name]

    def names_where(self, predicate: Callable[[Entry], bool]) -> Set[str]:
        """A live set of the names whose entry satisfies ``predicate``."""
        return _NamesWhere(self, predicate)

    def attribute(self, name: str) -> Mapping[str, Any]:
        """A live mapping: entry name -> the entry's attribute ``name``."""
        return _Attribute(self, name)


class _NamesWhere(Set[str]):
    def __init__(self, registry: Registry[Any], predicate: Callable[[Any], bool]) -> None:
        self._registry, self._predicate = registry, predicate

    def _names(self) -> list[str]:
        return [name for name, entry in self._registry.items() if self._predicate(entry)]

    def __contains__(self, name: object) -> bool:
        return name in self._registry and self._predicate(self._registry[name])  # type: ignore[index]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    def __repr__(self) -> str:
        return f"{{{', '.join(map(repr, self._names()))}}}"


class _Attribute(Mapping[str, Any]):
    def __init__(self, registry: Registry[Any], name: str) -> None:
        self._registry, self._name = registry, name

    def __getitem__(self, key: str) -> Any:
        return getattr(self._registry[key], self._name)

    def __iter__(self) -> Iterator[str]:
        return iter(self._registry)

    def __len__(self) -> int:
        return len(self._registry)

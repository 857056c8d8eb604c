"""Registries of the extension points, and what a case-file reader may ask.

Every extension point has one :class:`Registry`, a read-only mapping from a case-file name to
an entry, in the order of registration, with :meth:`Registry.register` and
:meth:`Registry.unregister` for extensions. The rules of the models keep theirs with them
(``quadrature.QUADRATURES`` of ``QuadratureEntry``, ``split.SPLIT_RULES`` of ``SplitEntry``); each
extension point of the environment (wind profiles, air models, drag-coefficient correlations,
drag laws) keeps one of :class:`Entry`: the model's class, the function that reads it from its
case-file table, and the keys that only it takes. The registries live with their models (``environment.WIND_PROFILES``,
``environment.AIR_MODELS``, ``drag_coefficient.CORRELATIONS``, ``laws.DRAG_LAWS``); the case
reader (:mod:`tetherdrag_cli.io.case`), ``tetherdrag cd`` and the validity warnings look names up
there when they run, so that an entry registered from outside the package works everywhere::

    from tetherdrag_cli.physics.environment import WIND_PROFILES
    from tetherdrag_cli.physics.registry import Entry

    WIND_PROFILES.register("shear", Entry(ShearWind, read_shear, keys=("speed", "rate")))

(``tests/physics/test_extension_registries.py`` does so for a wind profile and a correlation).

The physics questions (kinks, singularities, the CasADi form, the compiled kernel's numbers)
are answered by the model objects themselves, through the methods of their protocol
(``environment.WindProfile``, ...): code asks the model, not ``isinstance``.

A reader is a function ``read(table) -> model`` of a :class:`CaseTable`: the case-file table
(``[wind]``, ``[air]`` or ``[drag]``) being validated, implemented by ``io/case.py``. It reads the
keys it takes; every key no reader reads is then an error ("unknown key", with a suggestion).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence, Set
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar


class CaseTable(Protocol):
    """What a reader may ask of the case-file table it reads (``io.case._Table``).

    Every method raises :class:`~tetherdrag_cli.errors.InputError` naming the file and the key
    on a bad value; a value outside the physical range ``io.case.RANGES`` gives for its key is
    refused too.
    """

    @property
    def source(self) -> str:
        """The case file's name."""
        ...

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        ...

    def number(
        self,
        key: str,
        default: float | None = None,
        check: Callable[[float], bool] | None = None,
        expect: str = "",
    ) -> float:
        """A finite number; required without ``default``; ``check`` failing is ``must be {expect}``."""
        ...

    def string(self, key: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        """A string, one of ``choices`` if given."""
        ...

    def vector(self, key: str, default: tuple[float, float, float] | None = None) -> tuple[float, ...]:
        """A vector of 3 finite numbers."""
        ...

    def numbers(self, key: str, min_length: int = 2) -> list[float]:
        """A required list of at least ``min_length`` finite numbers."""
        ...

    def rows(self, key: str, width: int, what: str, min_length: int = 2) -> list[tuple[float, ...]]:
        """A required list of at least ``min_length`` lists of ``width`` finite numbers."""
        ...

    def check_entries(self, key: str, rows: Sequence[float | tuple[float, ...]]) -> None:
        """The range check of every entry of a list read by :meth:`numbers` or :meth:`rows`."""
        ...

    def increasing(self, key: str, values: list[float], unit: str) -> None:
        """Raise unless ``values`` are strictly increasing."""
        ...

    def reject(self, key: str, why: str) -> None:
        """Raise if ``key`` is present: it is not used in this configuration."""
        ...

    def error(self, key: str, message: str) -> Exception:
        """The error to raise for ``key``."""
        ...

    def wind_csv(self, key: str) -> tuple[list[float], list[tuple[float, ...]], bool]:
        """The wind-profile CSV file named by ``key`` (relative to the case file): heights [m],
        rows (a speed [m/s], or a wind vector [m/s]) and whether the rows are vectors. The file
        becomes one of the case's input files."""
        ...


@dataclass(frozen=True)
class Entry:
    """A registry entry: how a case file names and gives a model.

    Parameters
    ----------
    model : type
        The model's class.
    read : callable
        ``read(table: CaseTable) -> model``: the model from its case-file table.
    keys : tuple of str
        The keys only this entry takes (another entry's reader refuses them, see
        :meth:`Registry.keys_of_others`).
    """

    model: type
    read: Callable[[CaseTable], Any]
    keys: tuple[str, ...] = ()


E = TypeVar("E")


class Registry(Mapping[str, E], Generic[E]):
    """Entries of one extension point by their case-file name, in the order registered.

    A read-only mapping, plus :meth:`register` and :meth:`unregister` for extensions.

    Parameters
    ----------
    what : str
        What an entry is, for messages (``"wind profile"``).
    entries : dict
        The built-in entries.

    Examples
    --------
    >>> registry = Registry("thing", {"a": Entry(int, lambda table: 1)})
    >>> registry.register("b", Entry(float, lambda table: 2.0))
    >>> list(registry), registry["b"].model.__name__
    (['a', 'b'], 'float')
    >>> registry.unregister("b"); tuple(registry)
    ('a',)
    """

    def __init__(self, what: str, entries: Mapping[str, E] | None = None) -> None:
        self.what = what
        self._entries: dict[str, E] = dict(entries or {})

    def __getitem__(self, name: str) -> E:
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._entries))

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}, {list(self._entries)})"

    def register(self, name: str, entry: E, replace: bool = False) -> None:
        """Add ``entry`` under the case-file ``name``; an existing name needs ``replace=True``."""
        if not name or not isinstance(name, str):
            raise ValueError(f"a {self.what} needs a non-empty name, got {name!r}")
        if name in self._entries and not replace:
            raise ValueError(f"the {self.what} {name!r} is already registered (pass replace=True)")
        self._entries[name] = entry

    def unregister(self, name: str) -> None:
        """Remove the entry ``name`` (a :class:`KeyError` if there is none)."""
        del self._entries[name]

    def known(self, name: str) -> E:
        """The entry ``name``; ``ValueError`` naming the known ones if there is none."""
        if name not in self._entries:
            raise ValueError(f"unknown {self.what} {name!r}; known: {', '.join(self._entries)}")
        return self._entries[name]

    def names_where(self, predicate: Callable[[E], bool]) -> Set[str]:
        """A live set of the names whose entry satisfies ``predicate``."""
        return _NamesWhere(self, predicate)

    def attribute(self, name: str) -> Mapping[str, Any]:
        """A live mapping: entry name -> the entry's attribute ``name``."""
        return _Attribute(self, name)

    def keys_of_others(self, name: str) -> list[tuple[str, str]]:
        """``(key, owner)`` for every key another entry than ``name`` alone takes."""
        own: tuple[str, ...] = getattr(self._entries[name], "keys", ())
        return [
            (key, other)
            for other, e in self._entries.items()
            for key in getattr(e, "keys", ())
            if key not in own
        ]

    def read(self, table: CaseTable, key: str, default: str | None = None, refuse_others: bool = True) -> Any:
        """The model a case-file ``table`` names by ``key`` (one of this registry's names).

        With ``refuse_others``, a key another entry alone takes is an error (``used only with
        {key} = '{other}'``) before the entry's reader runs; without, the readers refuse what
        they do not take themselves.
        """
        name = table.string(key, default, choices=tuple(self))
        if refuse_others:
            for other_key, owner in self.keys_of_others(name):
                table.reject(other_key, f"used only with {key} = '{owner}'")
        entry: Any = self[name]
        return entry.read(table)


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


def positive(x: float) -> bool:
    """``x > 0``: a reader's ``check``."""
    return x > 0.0


def non_negative(x: float) -> bool:
    """``x >= 0``: a reader's ``check``."""
    return x >= 0.0

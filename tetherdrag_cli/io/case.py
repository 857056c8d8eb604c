"""Case files (TOML): reading and validating them into :class:`Case` objects.

Every key, unit, default and range is documented in ``docs/case-format.md``. Validation is
strict: an unknown key, a missing key, a wrong type, a vector that is not three finite numbers,
a value out of range, or a TOML syntax error raises :class:`~tetherdrag_cli.errors.InputError`
naming the file and the key.

The models' own keys are read by the readers their registries give (``WIND_PROFILES``,
``AIR_MODELS``, ``CORRELATIONS``, ``DRAG_LAWS`` in :mod:`tetherdrag_cli.physics`), looked up
when a case is read: :class:`_Table` is the :class:`~tetherdrag_cli.physics.registry.CaseTable`
they read from, and this module only dispatches.
"""

from __future__ import annotations

import csv
import math
import re
import tomllib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError, did_you_mean, excerpt
from ..physics.drag_coefficient import read_drag_coefficient
from ..physics.environment import (
    AIR_MODELS,
    MAX_ISA_HEIGHT,  # noqa: F401  (named here too: docs/case-format.md, tests)
    WIND_PROFILES,
    AirModel,
    Environment,
    WindProfile,
)
from ..physics.laws import DRAG_LAWS
from ..physics.quadrature import DEFAULT_QUADRATURE, QUADRATURES
from ..physics.registry import non_negative, positive
from ..physics.segment import SegmentStates
from ..physics.split import DEFAULT_RULE, SPLIT_RULES
from ..physics.tether import TetherSpec, frame_rotation, read_tether
from .inputs import MAX_CASE_BYTES, read_input_text
from .toml_limits import MAX_TOML_DEPTH, check_document, check_toml_text

#: Default number of elements of 'multi' when ``[models] elements`` is absent.
DEFAULT_ELEMENTS = 10
#: Largest ``N_E`` accepted (memory: a state takes 24 bytes per element and array).
MAX_ELEMENTS = 1_000_000
#: Default smooth-norm parameter, as awebox.
DEFAULT_EPSILON = 1e-6
#: Most points accepted in a wind table or a C_D table (inline or in a file).
MAX_TABLE_POINTS = 100_000
#: Longest case ``name`` accepted [characters]: a label for tables, titles and file names. Any
#: character is taken; what is not printable is shown escaped wherever the name is shown.
MAX_NAME_CHARS = 200


@dataclass(frozen=True)
class Range:
    """The physical range of a case-file number: ``low <= x <= high`` [unit].

    The ranges keep every formula finite (no overflow of ``|u_a|^2``, no ISA temperature at or
    below zero) and every input physical; ``docs/case-format.md`` lists them.
    """

    low: float
    high: float
    unit: str = ""

    def __contains__(self, x: float) -> bool:
        return self.low <= x <= self.high

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"between {self.low:g} and {self.high:g}{unit}"


#: Largest absolute coordinate of a node [m]: 100 km.
MAX_COORDINATE = 1e5
#: Largest absolute velocity component (nodes, wind) [m/s].
MAX_SPEED = 1e3
#: Shortest segment accepted [m].
MIN_SEGMENT_LENGTH = 1e-3

#: The hard range of every number of a case file, by its key as error messages name it (a value
#: outside is an error). Vectors: each component; ``[drag] points``: (Re, C_D) by column.
RANGES: dict[str, Range | tuple[Range, ...]] = {
    "[segment] diameter": Range(
        1e-5, 100.0, "m"
    ),  # up to 100 m: 5 m (millimetres as metres) must run, with a warning
    "[segment.upper] position": Range(-MAX_COORDINATE, MAX_COORDINATE, "m"),
    "[segment.lower] position": Range(-MAX_COORDINATE, MAX_COORDINATE, "m"),
    "[segment.upper] velocity": Range(-MAX_SPEED, MAX_SPEED, "m/s"),
    "[segment.lower] velocity": Range(-MAX_SPEED, MAX_SPEED, "m/s"),
    "[wind] speed": Range(0.0, MAX_SPEED, "m/s"),
    "[wind] reference_height": Range(1e-3, MAX_COORDINATE, "m"),
    "[wind] roughness": Range(1e-6, 100.0, "m"),
    "[wind] direction": Range(-1e6, 1e6),
    "[wind] heights": Range(-MAX_COORDINATE, MAX_COORDINATE, "m"),
    "[wind] speeds": Range(0.0, MAX_SPEED, "m/s"),
    "[wind] velocities": Range(-MAX_SPEED, MAX_SPEED, "m/s"),
    "[air] density": Range(1e-6, 1e4, "kg/m^3"),
    "[air] viscosity": Range(1e-7, 1.0, "Pa s"),
    "[drag] cd": Range(1e-3, 1e3),
    "[drag] smoothing": Range(1e-6, 10.0, "(log10 Re)"),
    "[drag] points": (Range(1e-6, 1e12, "(Re)"), Range(1e-3, 1e3, "(C_D)")),
    "[drag] epsilon": Range(0.0, 1.0, "m/s"),
    "[drag] ct": Range(0.0, 10.0),
    "[tether] mass_per_length": Range(0.0, 1e3, "kg/m"),
    "[tether] density": Range(0.0, 1e5, "kg/m^3"),
    "[tether] tension": Range(0.0, 1e9, "N"),
    "[tether] length": Range(0.0, 4e5, "m"),  # longer than any chord of two nodes in range
    "[tether] angular_velocity": Range(-1e3, 1e3, "rad/s"),
    "[tether] gravity": Range(0.0, 1e3, "m/s^2"),
}
#: The columns of a wind CSV file, by header name.
CSV_RANGES: dict[str, Range] = {
    "height": Range(-MAX_COORDINATE, MAX_COORDINATE, "m"),
    "speed": Range(0.0, MAX_SPEED, "m/s"),
    "wind_x": Range(-MAX_SPEED, MAX_SPEED, "m/s"),
    "wind_y": Range(-MAX_SPEED, MAX_SPEED, "m/s"),
    "wind_z": Range(-MAX_SPEED, MAX_SPEED, "m/s"),
}


@dataclass(frozen=True)
class Case:
    """A validated case.

    Parameters
    ----------
    name : str
        The case's name (``name`` key, default the file's stem).
    description : str
        Free text.
    path : str
        The file it came from.
    states : SegmentStates or None
        The single segment state of ``[segment]``; ``None`` for a template without it.
    environment : Environment
        Wind, air and drag-coefficient models.
    n_elements : int
        ``N_E`` of 'multi' (``[models] elements``).
    epsilon : float
        Smooth-norm parameter (``[drag] epsilon``) [m/s, m].
    rule : str
        Split rule of 'single' and 'multi' (``[models] rule``).
    extra : dict
        Tables other commands read (``[validate]``), passed through as parsed.
    diameter : float or None
        ``[segment] diameter`` [m]; a batch template may give it without the nodes (then
        ``states`` is ``None``). ``None`` without ``[segment]``.
    quadrature : str
        Quadrature rule of 'multi' (``[models] quadrature``, a key of ``QUADRATURES``;
        default the note's midpoint rule).
    files : tuple of str
        The other files the case was read from (a ``[wind] file`` table), so that a command
        can refuse to write over them as it refuses to write over the case itself.
    tether : TetherSpec or None
        The flexible tether of ``[tether]`` (:mod:`~tetherdrag_cli.physics.tether`); ``None``
        without the table.

    Examples
    --------
    >>> case = load_case("cases/crosswind-main-tether.toml")
    >>> case.n_elements, case.rule, round(float(case.states.length[0]), 3)
    (5, 'equivalent', 156.224)
    """

    name: str
    description: str
    path: str
    states: SegmentStates | None
    environment: Environment
    n_elements: int
    epsilon: float
    rule: str = DEFAULT_RULE
    extra: dict[str, Any] = field(default_factory=dict)
    diameter: float | None = None
    quadrature: str = DEFAULT_QUADRATURE
    files: tuple[str, ...] = ()
    tether: TetherSpec | None = None


class _Table:
    """A TOML table being validated: reads keys, remembers them, rejects the rest."""

    def __init__(self, source: str, name: str, data: Any) -> None:
        self.source = source
        self.name = name
        if not isinstance(data, dict):
            raise InputError(source, self._key(""), f"must be a table, got {_describe(data)}")
        self.data = data
        self.seen: set[str] = set()
        self.files: list[str] = []  # other files read for this table (a wind CSV)

    def _key(self, key: str) -> str:
        if not self.name:
            return key
        return f"[{self.name}] {key}" if key else f"[{self.name}]"

    def error(self, key: str, message: str) -> InputError:
        return InputError(self.source, self._key(key), message)

    def _label(self, key: str) -> str:
        """``[name] key`` for a key, ``[name.key]`` for a table."""
        if isinstance(self.data.get(key), dict):
            return f"[{self.name}.{key}]" if self.name else f"[{key}]"
        return self._key(key)

    def _unknown(self, key: str, suggestion: str) -> InputError:
        kind = "table" if isinstance(self.data.get(key), dict) else "key"
        return InputError(self.source, self._label(key), f"unknown {kind}{suggestion}")

    def missing(self, key: str, what: str = "key") -> InputError:
        """The error for a required ``key`` that is absent.

        An unknown key (or table) of this table that is close to ``key`` (difflib) is reported
        first, as the misspelling it probably is: ``[segment] diamter: unknown key; did you
        mean 'diameter'?`` rather than ``[segment] diameter: missing``.
        """
        for other in sorted(set(self.data) - self.seen - {key}):
            if did_you_mean(other, [key]):
                return self._unknown(other, did_you_mean(other, [key]))
        if what == "table":
            name = f"{self.name}.{key}" if self.name else key
            return InputError(self.source, f"[{name}]", "missing (a required table)")
        return self.error(key, "missing (a required key)")

    def check_range(self, key: str, values: list[float], entry: int | None = None) -> None:
        """Raise if a value lies outside ``RANGES`` of ``key`` (per column for a tuple)."""
        ranges = RANGES.get(self._key(key))
        if ranges is None:
            return
        for k, v in enumerate(values):
            r = ranges[k % len(ranges)] if isinstance(ranges, tuple) else ranges
            if v not in r:
                where = f"entry {entry}: " if entry is not None else ""
                part = f"component {k + 1} " if len(values) > 1 and not isinstance(ranges, tuple) else ""
                raise self.error(key, f"{where}{part}must be {r.text()}, got {v:g}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        self.seen.add(key)
        return self.data.get(key, default)

    def table(self, key: str, required: bool = True) -> _Table | None:
        self.seen.add(key)
        name = f"{self.name}.{key}" if self.name else key
        if key not in self.data:
            if required:
                raise self.missing(key, "table")
            return None
        return _Table(self.source, name, self.data[key])

    def number(
        self,
        key: str,
        default: float | None = None,
        check: Callable[[float], bool] | None = None,
        expect: str = "",
    ) -> float:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                raise self.missing(key)
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value}")
        if check is not None and not check(value):
            raise self.error(key, f"must be {expect}, got {value:g}")
        self.check_range(key, [value])
        return value

    def integer(self, key: str, default: int, low: int, high: int) -> int:
        self.seen.add(key)
        if key not in self.data:
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {_describe(value)}")
        if not low <= value <= high:
            raise self.error(key, f"must be between {low} and {high}, got {value}")
        return value

    def string(self, key: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                raise self.missing(key)
            return default
        value = self.data[key]
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_describe(value)}")
        if choices and value not in choices:
            raise self.error(
                key,
                f"unknown value {excerpt(value)}; expected one of {', '.join(choices)}"
                + did_you_mean(value[:100], choices),
            )
        return value

    def vector(self, key: str, default: tuple[float, float, float] | None = None) -> tuple[float, ...]:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                raise self.missing(key)
            return default
        value = self.data[key]
        if (
            not isinstance(value, list)
            or len(value) != 3
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
        ):
            raise self.error(key, f"must be a vector of 3 numbers, got {_describe(value)}")
        if not all(math.isfinite(v) for v in value):
            raise self.error(key, f"must be 3 finite numbers, got {value}")
        self.check_range(key, [float(v) for v in value])
        return tuple(float(v) for v in value)

    def numbers(self, key: str, min_length: int = 2) -> list[float]:
        """A required list of at least ``min_length`` finite numbers."""
        self.seen.add(key)
        if key not in self.data:
            raise self.missing(key)
        value = self.data[key]
        if not isinstance(value, list) or any(
            isinstance(v, bool) or not isinstance(v, int | float) for v in value
        ):
            raise self.error(key, f"must be a list of numbers, got {_describe(value)}")
        _check_list(self, key, value, min_length)
        return [float(v) for v in value]

    def rows(self, key: str, width: int, what: str, min_length: int = 2) -> list[tuple[float, ...]]:
        """A required list of at least ``min_length`` lists of ``width`` finite numbers."""
        self.seen.add(key)
        if key not in self.data:
            raise self.missing(key)
        value = self.data[key]
        if not isinstance(value, list):
            raise self.error(key, f"must be a list of {what}, got {_describe(value)}")
        for k, row in enumerate(value):
            if (
                not isinstance(row, list)
                or len(row) != width
                or any(isinstance(v, bool) or not isinstance(v, int | float) for v in row)
            ):
                raise self.error(key, f"entry {k + 1}: must be {what}, got {_describe(row)}")
            if not all(math.isfinite(v) for v in row):
                raise self.error(key, f"entry {k + 1}: must be finite numbers, got {row}")
        _check_list(self, key, value, min_length)
        return [tuple(float(v) for v in row) for row in value]

    def check_entries(self, key: str, rows: Sequence[float | tuple[float, ...]]) -> None:
        """:meth:`check_range` on every entry of a list read by :meth:`numbers` or :meth:`rows`."""
        for k, row in enumerate(rows):
            values = [float(v) for v in row] if isinstance(row, tuple) else [float(row)]
            self.check_range(key, values, k + 1)

    def increasing(self, key: str, values: list[float], unit: str) -> None:
        """Raise unless ``values`` (of ``key``, in ``unit``) are strictly increasing."""
        for k in range(1, len(values)):
            if not values[k] > values[k - 1]:
                raise self.error(
                    key,
                    f"must be strictly increasing: entry {k + 1} ({values[k]:g} {unit}) "
                    f"follows {values[k - 1]:g} {unit}",
                )

    def wind_csv(self, key: str) -> tuple[list[float], list[tuple[float, ...]], bool]:
        """The wind CSV file named by ``key``, relative to the case file (:func:`read_wind_csv`);
        the file is remembered as one of the case's inputs."""
        name = self.string(key)
        base = Path(self.source).parent
        self.files.append(str(base / name))
        return read_wind_csv(base / name, self)

    def reject(self, key: str, why: str) -> None:
        """Raise if ``key`` is present: it is not used in this configuration."""
        if key in self.data:
            raise self.error(key, why)

    def misspelt_first(self, known: tuple[str, ...]) -> None:
        """Raise at once on an unknown key (or table) close to one of ``known``: a misspelt table
        is reported before any error its absence would cause elsewhere."""
        for key in sorted(set(self.data) - set(known)):
            hint = did_you_mean(key, known)
            if hint:
                raise self._unknown(key, hint)

    def finish(self) -> None:
        """Raise on the first key never read: an unknown key (or table), with a suggestion when
        it is close to a key this table takes (those with a suggestion first)."""
        unknown = sorted(set(self.data) - self.seen)
        hints = {k: did_you_mean(k, sorted(self.seen)) for k in unknown}
        for key in sorted(unknown, key=lambda k: not hints[k]):
            raise self._unknown(key, hints[key])


def _describe(value: Any) -> str:
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{type(value).__name__} {text}"


def _check_list(table: _Table, key: str, value: list[Any], min_length: int) -> None:
    if len(value) < min_length:
        raise table.error(key, f"must have at least {min_length} entries, got {len(value)}")
    if len(value) > MAX_TABLE_POINTS:
        raise table.error(key, f"must have at most {MAX_TABLE_POINTS} entries, got {len(value)}")
    if all(isinstance(v, int | float) for v in value):
        bad = [k for k, v in enumerate(value) if not math.isfinite(v)]
        if bad:
            raise table.error(key, f"entry {bad[0] + 1}: must be finite, got {value[bad[0]]}")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into an :class:`InputError`."""
    source = str(path)
    text = read_input_text(path, "a case file", MAX_CASE_BYTES)
    if not text.strip():
        raise InputError(source, "", "file is empty")
    return parse_toml(text, source)


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML ``text`` from ``source``, its size bounded first
    (:func:`~tetherdrag_cli.io.toml_limits.check_toml_text`); every failure an :class:`InputError`."""
    check_toml_text(text, source)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, "", f"invalid TOML: {exc}") from None
    except ValueError as exc:  # Python's limit on the digits of an integer (4300 by default)
        raise InputError(
            source, "", f"an integer too long to read ({str(exc).split(':')[0].lower()}), "
            "far beyond the range of a number"
        ) from None  # fmt: skip
    except RecursionError:  # pragma: no cover - the nesting is bounded before
        raise InputError(source, "", f"nested too deeply (at most {MAX_TOML_DEPTH} levels)") from None


def _node(table: _Table, key: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    node = table.table(key)
    assert node is not None
    position = node.vector("position")
    velocity = node.vector("velocity", (0.0, 0.0, 0.0))
    node.finish()
    return position, velocity


def _segment(top: _Table, require_nodes: bool) -> tuple[SegmentStates | None, float | None]:
    """The segment state and its diameter [m]; a template (``require_nodes`` false) may give the
    diameter alone, without ``upper`` and ``lower``."""
    seg = top.table("segment", required=False)
    if seg is None:
        return None, None
    diameter = seg.number("diameter", check=positive, expect="> 0 (metres)")
    if not require_nodes and not seg.has("upper") and not seg.has("lower"):
        seg.seen.update(("upper", "lower"))  # absent, but what a misspelt key may have meant
        seg.finish()
        return None, diameter
    qu, vu = _node(seg, "upper")
    ql, vl = _node(seg, "lower")
    seg.finish()
    length = math.dist(qu, ql)
    if length == 0.0:
        raise seg.error("upper", "zero-length segment: upper and lower positions coincide")
    if length < MIN_SEGMENT_LENGTH:
        raise seg.error(
            "upper", f"segment of length {length:g} m: must be at least {MIN_SEGMENT_LENGTH:g} m long"
        )
    return SegmentStates.from_arrays(qu, ql, vu, vl, diameter), diameter


#: Column headers of a wind-profile CSV file, by what they give.
CSV_SPEED_HEADER = ("height", "speed")
CSV_VECTOR_HEADER = ("height", "wind_x", "wind_y", "wind_z")


def read_wind_csv(path: Path, wind: _Table) -> tuple[list[float], list[tuple[float, ...]], bool]:
    """Heights [m] and rows of a wind-profile CSV file, and whether the rows are vectors.

    The first line that is neither blank nor a comment (``#``) is the header, ``height,speed``
    (speeds along ``[wind] direction``) or ``height,wind_x,wind_y,wind_z`` (wind vectors); every
    following such line holds one height's numbers. Errors raise :class:`InputError` on
    ``[wind] file`` naming the CSV file and its row (the line number in the file, from 1).
    """

    def fail(message: str) -> InputError:
        return wind.error("file", f"{path}: {message}")

    try:
        text = read_input_text(path, "a CSV file", MAX_CASE_BYTES)
    except InputError as exc:
        raise fail(exc.message) from None
    header: tuple[str, ...] | None = None
    heights: list[float] = []
    rows: list[tuple[float, ...]] = []
    for number, cells in _csv_rows(text, fail):
        if header is None:
            header = tuple(c.lower() for c in cells)
            if header not in (CSV_SPEED_HEADER, CSV_VECTOR_HEADER):
                raise fail(
                    f"row {number}: header must be '{','.join(CSV_SPEED_HEADER)}' or "
                    f"'{','.join(CSV_VECTOR_HEADER)}', {_header_found(cells)}"
                )
            continue
        if len(cells) != len(header):
            raise fail(f"row {number}: expected {len(header)} values ({','.join(header)}), got {len(cells)}")
        values = []
        for name, cell in zip(header, cells, strict=True):
            try:
                value = float(cell)
            except ValueError:
                raise fail(f"row {number}: {name}: must be a number, got {excerpt(cell)}") from None
            if not math.isfinite(value):
                raise fail(f"row {number}: {name}: must be finite, got {excerpt(cell)}")
            values.append(value)
        if heights and not values[0] > heights[-1]:
            raise fail(
                f"row {number}: heights must be strictly increasing: {values[0]:g} m follows {heights[-1]:g} m"
            )
        if header == CSV_SPEED_HEADER and values[1] < 0.0:
            raise fail(f"row {number}: speed: must be >= 0 (m/s), got {values[1]:g}")
        for name, value in zip(header, values, strict=True):
            if value not in CSV_RANGES[name]:
                raise fail(f"row {number}: {name}: must be {CSV_RANGES[name].text()}, got {value:g}")
        heights.append(values[0])
        rows.append(tuple(values[1:]))
        if len(heights) > MAX_TABLE_POINTS:
            raise fail(f"more than {MAX_TABLE_POINTS} rows")
    if header is None:
        raise fail("no header line (and no data)")
    if len(heights) < 2:
        raise fail(f"needs at least 2 rows of data, got {len(heights)}")
    return heights, rows, header == CSV_VECTOR_HEADER


def _csv_rows(text: str, fail: Callable[[str], InputError]) -> Iterator[tuple[int, list[str]]]:
    """``(line number, stripped cells)`` of every line of a CSV text that is neither blank nor
    a comment (``#``); a line the ``csv`` module cannot read (a field over its limit of
    131072 characters) raises ``fail`` naming its line."""
    reader = csv.reader(text.splitlines())
    while True:
        try:
            fields = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise fail(f"row {reader.line_num}: not a CSV row ({exc})") from None
        cells = [c.strip() for c in fields]
        if any(cells) and not cells[0].startswith("#"):
            yield reader.line_num, cells


#: A column name of a CSV header, as a message may quote it: a short word.
_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_ ]{0,31}")


def _header_found(cells: list[str]) -> str:
    """What a wrong header line holds, as its message says it: the column names when the line
    is a table's header (2 to 8 short words), else only its number of fields. The first line
    of a file that is not a table (``/etc/passwd``, a key file) is never quoted."""
    if 2 <= len(cells) <= 8 and all(_COLUMN_NAME.fullmatch(c) for c in cells):
        return f"got '{','.join(cells)}'"
    return f"got a line that is not a header of column names ({len(cells)} field(s)): not a wind table"


def _wind(top: _Table) -> WindProfile:
    wind = top.table("wind")
    assert wind is not None
    model: WindProfile = WIND_PROFILES.read(wind, "profile", refuse_others=False)
    wind.finish()
    top.files.extend(wind.files)
    return model


def _air(top: _Table) -> AirModel:
    air = top.table("air", required=False) or _Table(top.source, "air", {})
    result: AirModel = AIR_MODELS.read(air, "model", "uniform", refuse_others=False)
    air.finish()
    return result


#: The keys and tables of a case file's top level.
TOP_LEVEL = ("name", "description", "segment", "drag", "air", "wind", "models", "tether", "validate")


def case_from_dict(data: dict[str, Any], source: str, require_segment: bool = True) -> Case:
    """Validate parsed TOML ``data`` from ``source`` into a :class:`Case`.

    Parameters
    ----------
    data : dict
        The parsed TOML document.
    source : str
        The file name, used in error messages and for the default name.
    require_segment : bool
        Whether ``[segment]`` must be present (templates of batch commands may omit it).

    Raises
    ------
    InputError
        On the first problem found, naming ``source`` and the key.
    """
    check_document(data, source)
    top = _Table(source, "", data)
    top.misspelt_first(TOP_LEVEL)
    name = top.string("name", Path(source).stem)
    if top.has("name") and len(name) > MAX_NAME_CHARS:
        raise top.error("name", f"must be at most {MAX_NAME_CHARS} characters (a label), got {len(name)}")
    description = top.string("description", "")
    states, diameter = _segment(top, require_segment)
    if states is None and require_segment:
        raise top.missing("segment", "table")
    drag = top.table("drag", required=False) or _Table(source, "drag", {})
    drag_coefficient = read_drag_coefficient(drag)
    law = DRAG_LAWS.read(drag, "law", "note")
    epsilon = drag.number("epsilon", DEFAULT_EPSILON, non_negative, ">= 0")
    drag.finish()
    air = _air(top)
    wind = _wind(top)
    models = top.table("models", required=False) or _Table(source, "models", {})
    n_elements = models.integer("elements", DEFAULT_ELEMENTS, 1, MAX_ELEMENTS)
    rule = models.string("rule", DEFAULT_RULE, choices=tuple(SPLIT_RULES))
    quadrature = models.string("quadrature", DEFAULT_QUADRATURE, choices=tuple(QUADRATURES))
    models.finish()
    tether = _tether(top, states)
    extra = {}
    if top.has("validate"):
        extra["validate"] = top.raw("validate")
    top.finish()
    limit = getattr(air, "height_limit", None)  # (highest node [m], what represents no more above)
    if limit is not None and states is not None:
        for node, z in (("upper", states.upper_position[0, 2]), ("lower", states.lower_position[0, 2])):
            if z > limit[0]:
                raise InputError(
                    source,
                    f"[segment.{node}] position",
                    f"height {z:g} m is above {limit[0]:g} m, the highest {limit[1]}",
                )
    environment = Environment(wind=wind, air=air, drag_coefficient=drag_coefficient, law=law)
    return Case(
        name,
        description,
        source,
        states,
        environment,
        n_elements,
        epsilon,
        rule,
        extra,
        diameter=diameter,
        quadrature=quadrature,
        files=tuple(top.files),
        tether=tether,
    )


def _tether(top: _Table, states: SegmentStates | None) -> TetherSpec | None:
    """The ``[tether]`` table, checked against the segment when there is one: a length at least
    the chord, an ``angular_velocity`` that agrees with the node velocities."""
    table = top.table("tether", required=False)
    if table is None:
        return None
    spec = read_tether(table)
    table.finish()
    if states is None:
        return spec
    chord = float(states.length[0])
    if spec.length is not None and spec.length < chord:
        raise table.error(
            "length", f"must be at least the chord |q_u - q_l| = {chord:.9g} m, got {spec.length:g}"
        )
    if spec.density is not None and not math.isfinite(float(spec.mass(states.diameter)[0])):
        raise table.error("density", "gives no finite mass per length with this diameter")
    try:
        frame_rotation(states, spec)
    except ValueError as exc:
        raise table.error("angular_velocity", str(exc)) from None
    return spec


def load_case(source: str | Path | Mapping[str, Any], require_segment: bool = True) -> Case:
    """Read and validate a case: a file, a TOML string, or a dict of the same tables.

    Parameters
    ----------
    source : str, Path or dict
        A path to a case file; or TOML text (a ``str`` holding a newline or an ``=``, that is
        not the name of an existing file); or a dict as parsed TOML would give. Error messages
        name the file, or ``<string>`` and ``<dict>``; a wind-table ``file`` of a string or a
        dict is relative to the working directory.
    require_segment : bool
        Whether ``[segment]`` must be present (a batch or trajectory template may omit it).

    Raises
    ------
    InputError
        On the first problem found, naming the source and the key.

    Examples
    --------
    >>> case = load_case("cases/note-worked-example.toml")
    >>> case.name, case.n_elements
    ('note-worked-example', 4)
    >>> text = '''
    ... name = "from-text"
    ... [segment]
    ... diameter = 0.005
    ... upper = { position = [0.0, 0.0, 100.0] }
    ... lower = { position = [0.0, 0.0, 0.0] }
    ... [wind]
    ... profile = "uniform"
    ... speed = 10.0
    ... '''
    >>> load_case(text).name
    'from-text'
    >>> data = {"segment": {"diameter": 0.005, "upper": {"position": [0, 0, 100]},
    ...                     "lower": {"position": [0, 0, 0]}},
    ...         "wind": {"profile": "uniform", "speed": 10.0}}
    >>> case = load_case(data)
    >>> case.path, round(float(case.states.length[0]), 1)
    ('<dict>', 100.0)
    """
    if isinstance(source, Mapping):
        return case_from_dict(dict(source), "<dict>", require_segment)
    if isinstance(source, str) and _is_toml_text(source):
        return case_from_dict(parse_toml(source, "<string>"), "<string>", require_segment)
    return load_case_file(source, require_segment)


def load_case_file(path: str | Path, require_segment: bool = True) -> Case:
    """Read and validate the case file ``path``: always a file name, never TOML text (a command's
    argument ``a=b.toml`` that does not exist is ``file not found``, not a TOML error).

    Raises
    ------
    InputError
        On the first problem found, naming the file and the key.

    Examples
    --------
    >>> load_case_file("cases/note-worked-example.toml").n_elements
    4
    >>> try:
    ...     load_case_file("no = such.toml")
    ... except InputError as exc:
    ...     print(exc)
    no = such.toml: file not found
    """
    return case_from_dict(read_toml(path), str(path), require_segment)


def _is_toml_text(text: str) -> bool:
    """Whether a string given as a case is TOML text rather than a file name."""
    if "\n" not in text and "=" not in text:
        return False
    try:
        return not Path(text).is_file()
    except OSError:  # e.g. a name too long for the file system: text
        return True


def load_cases(paths: Sequence[str | Path], require_segment: bool = True) -> list[Case]:
    """Read and validate every case file (:func:`load_case_file`: names of files, never TOML
    text) before any is computed; raise on the first bad one.

    Examples
    --------
    >>> [c.name for c in load_cases(["cases/note-worked-example.toml", "cases/near-parallel-tether.toml"])]
    ['note-worked-example', 'near-parallel-tether']
    """
    return [load_case_file(p, require_segment) for p in paths]

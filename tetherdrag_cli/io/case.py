"""Case files (TOML): reading and validating them into :class:`Case` objects.

Every key, unit, default and range is documented in ``docs/case-format.md``. Validation is
strict: an unknown key, a missing key, a wrong type, a vector that is not three finite numbers,
a value out of range, or a TOML syntax error raises :class:`~tetherdrag_cli.errors.InputError`
naming the file and the key.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..physics.drag_coefficient import (
    CORRELATIONS,
    AweboxPiecewise,
    ConstantDragCoefficient,
    DragCoefficientModel,
    TableCorrelation,
    White,
)
from ..physics.environment import (
    AIR_MODELS,
    WIND_PROFILES,
    AirModel,
    DragLaw,
    Environment,
    IsaAir,
    LogWind,
    PowerWind,
    TableWind,
    UniformAir,
    UniformWind,
    WindProfile,
)
from ..physics.laws import DRAG_LAWS, CrossflowLaw, NormalLaw, NoteLaw
from ..physics.quadrature import DEFAULT_QUADRATURE, QUADRATURES
from ..physics.segment import SegmentStates
from ..physics.split import DEFAULT_RULE, SPLIT_RULES

#: Default number of elements of 'multi' when ``[models] elements`` is absent.
DEFAULT_ELEMENTS = 10
#: Largest ``N_E`` accepted (memory: a state takes 24 bytes per element and array).
MAX_ELEMENTS = 1_000_000
#: Default smooth-norm parameter, as awebox.
DEFAULT_EPSILON = 1e-6
#: Most points accepted in a wind table or a C_D table (inline or in a file).
MAX_TABLE_POINTS = 100_000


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
    quadrature : str
        Quadrature rule of 'multi' (``[models] quadrature``, a key of ``QUADRATURES``;
        default the note's midpoint rule).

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
    quadrature: str = DEFAULT_QUADRATURE


class _Table:
    """A TOML table being validated: reads keys, remembers them, rejects the rest."""

    def __init__(self, source: str, name: str, data: Any) -> None:
        self.source = source
        self.name = name
        if not isinstance(data, dict):
            raise InputError(source, self._key(""), f"must be a table, got {_describe(data)}")
        self.data = data
        self.seen: set[str] = set()

    def _key(self, key: str) -> str:
        if not self.name:
            return key
        return f"[{self.name}] {key}" if key else f"[{self.name}]"

    def error(self, key: str, message: str) -> InputError:
        return InputError(self.source, self._key(key), message)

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
                raise InputError(self.source, f"[{name}]", "missing (a required table)")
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
                raise self.error(key, "missing (a required key)")
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value}")
        if check is not None and not check(value):
            raise self.error(key, f"must be {expect}, got {value:g}")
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
                raise self.error(key, "missing (a required key)")
            return default
        value = self.data[key]
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_describe(value)}")
        if choices and value not in choices:
            raise self.error(key, f"unknown value {value!r}; expected one of {', '.join(choices)}")
        return value

    def vector(self, key: str, default: tuple[float, float, float] | None = None) -> tuple[float, ...]:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                raise self.error(key, "missing (a required key)")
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
        return tuple(float(v) for v in value)

    def numbers(self, key: str, min_length: int = 2) -> list[float]:
        """A required list of at least ``min_length`` finite numbers."""
        self.seen.add(key)
        if key not in self.data:
            raise self.error(key, "missing (a required key)")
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
            raise self.error(key, "missing (a required key)")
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

    def reject(self, key: str, why: str) -> None:
        """Raise if ``key`` is present: it is not used in this configuration."""
        if key in self.data:
            raise self.error(key, why)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            raise self.error(unknown[0], "unknown key")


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


def _increasing(table: _Table, key: str, values: list[float], unit: str) -> None:
    for k in range(1, len(values)):
        if not values[k] > values[k - 1]:
            raise table.error(
                key,
                f"must be strictly increasing: entry {k + 1} ({values[k]:g} {unit}) "
                f"follows {values[k - 1]:g} {unit}",
            )


def _positive(x: float) -> bool:
    return x > 0.0


def _non_negative(x: float) -> bool:
    return x >= 0.0


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into an :class:`InputError`."""
    source = str(path)
    p = Path(path)
    if not p.exists():
        raise InputError(source, "", "file not found")
    if p.is_dir():
        raise InputError(source, "", "is a directory, not a case file")
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(source, "", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise InputError(source, "", f"cannot read ({exc.strerror})") from None
    if not text.strip():
        raise InputError(source, "", "file is empty")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, "", f"invalid TOML: {exc}") from None


def _node(table: _Table, key: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    node = table.table(key)
    assert node is not None
    position = node.vector("position")
    velocity = node.vector("velocity", (0.0, 0.0, 0.0))
    node.finish()
    return position, velocity


def _segment(top: _Table) -> SegmentStates | None:
    seg = top.table("segment", required=False)
    if seg is None:
        return None
    diameter = seg.number("diameter", check=_positive, expect="> 0 (metres)")
    qu, vu = _node(seg, "upper")
    ql, vl = _node(seg, "lower")
    seg.finish()
    if math.dist(qu, ql) == 0.0:
        raise seg.error("upper", "zero-length segment: upper and lower positions coincide")
    return SegmentStates.from_arrays(qu, ql, vu, vl, diameter)


#: Keys of the parametric profiles (uniform, power, log); not used by the table profile.
_PARAMETRIC_WIND_KEYS = ("speed", "reference_height", "roughness", "exponent")
#: Keys of the table profile; not used by the others.
_TABLE_WIND_KEYS = ("heights", "speeds", "velocities", "file")


def _direction(wind: _Table) -> tuple[float, float, float]:
    direction = wind.vector("direction", (1.0, 0.0, 0.0))
    norm = math.hypot(*direction)
    if norm == 0.0:
        raise wind.error("direction", "must not be the zero vector")
    if abs(direction[2]) > 1e-12 * norm:
        raise wind.error("direction", f"must be horizontal (z component 0), got {list(direction)}")
    return (direction[0] / norm, direction[1] / norm, 0.0)


def _parametric_wind(wind: _Table, profile: str) -> WindProfile:
    for key in _TABLE_WIND_KEYS:
        wind.reject(key, "used only with profile = 'table'")
    speed = wind.number("speed", check=_non_negative, expect=">= 0 (m/s)")
    z_ref = wind.number("reference_height", 10.0, _positive, "> 0 (metres)")
    roughness = wind.number("roughness", 0.1, _positive, "> 0 (metres)")
    exponent = wind.number("exponent", 0.15, lambda a: 0.0 <= a < 1.0, "in [0, 1)")
    unit = _direction(wind)
    if profile == "uniform":
        return UniformWind(speed, unit)
    if profile == "power":
        return PowerWind(speed, z_ref, exponent, unit)
    if roughness >= z_ref:
        raise wind.error(
            "roughness",
            f"must be below reference_height ({z_ref:g} m) for the log profile, got {roughness:g}",
        )
    return LogWind(speed, z_ref, roughness, unit)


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

    if not path.exists():
        raise fail("file not found")
    if path.is_dir():
        raise fail("is a directory, not a CSV file")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise fail(f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise fail(f"cannot read ({exc.strerror})") from None
    header: tuple[str, ...] | None = None
    heights: list[float] = []
    rows: list[tuple[float, ...]] = []
    for number, fields in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in fields]
        if not any(cells) or cells[0].startswith("#"):
            continue
        if header is None:
            header = tuple(c.lower() for c in cells)
            if header not in (CSV_SPEED_HEADER, CSV_VECTOR_HEADER):
                raise fail(
                    f"row {number}: header must be '{','.join(CSV_SPEED_HEADER)}' or "
                    f"'{','.join(CSV_VECTOR_HEADER)}', got '{','.join(cells)}'"
                )
            continue
        if len(cells) != len(header):
            raise fail(f"row {number}: expected {len(header)} values ({','.join(header)}), got {len(cells)}")
        values = []
        for name, cell in zip(header, cells, strict=True):
            try:
                value = float(cell)
            except ValueError:
                raise fail(f"row {number}: {name}: must be a number, got {cell!r}") from None
            if not math.isfinite(value):
                raise fail(f"row {number}: {name}: must be finite, got {cell!r}")
            values.append(value)
        if heights and not values[0] > heights[-1]:
            raise fail(
                f"row {number}: heights must be strictly increasing: {values[0]:g} m follows {heights[-1]:g} m"
            )
        if header == CSV_SPEED_HEADER and values[1] < 0.0:
            raise fail(f"row {number}: speed: must be >= 0 (m/s), got {values[1]:g}")
        heights.append(values[0])
        rows.append(tuple(values[1:]))
        if len(heights) > MAX_TABLE_POINTS:
            raise fail(f"more than {MAX_TABLE_POINTS} rows")
    if header is None:
        raise fail("no header line (and no data)")
    if len(heights) < 2:
        raise fail(f"needs at least 2 rows of data, got {len(heights)}")
    return heights, rows, header == CSV_VECTOR_HEADER


def _table_wind(wind: _Table) -> WindProfile:
    for key in _PARAMETRIC_WIND_KEYS:
        wind.reject(key, "not used by the table profile (give heights and speeds or velocities)")
    given = [key for key in ("speeds", "velocities", "file") if wind.has(key)]
    if len(given) != 1:
        raise wind.error(
            "profile",
            "the table profile needs exactly one of speeds, velocities or file"
            + (f", got {' and '.join(given)}" if given else ""),
        )
    unit = _direction(wind)
    if given == ["file"]:
        wind.reject("heights", "not used with file (the file gives the heights)")
        name = wind.string("file")
        base = Path(wind.source).parent
        heights, rows, vectors = read_wind_csv(base / name, wind)
        if vectors:
            wind.reject("direction", "not used with a file of wind vectors (wind_x, wind_y, wind_z)")
            return TableWind(tuple(heights), tuple(rows))
        return TableWind.from_speeds(heights, [r[0] for r in rows], unit)
    heights = wind.numbers("heights")
    _increasing(wind, "heights", heights, "m")
    if given == ["speeds"]:
        speeds = wind.numbers("speeds")
        negative = [k for k, v in enumerate(speeds) if v < 0.0]
        if negative:
            raise wind.error(
                "speeds", f"entry {negative[0] + 1}: must be >= 0 (m/s), got {speeds[negative[0]]:g}"
            )
        if len(speeds) != len(heights):
            raise wind.error(
                "speeds", f"must have one entry per height: {len(heights)} heights, {len(speeds)} speeds"
            )
        return TableWind.from_speeds(heights, speeds, unit)
    wind.reject("direction", "not used with velocities (each is a full wind vector)")
    velocities = wind.rows("velocities", 3, "a vector of 3 numbers")
    if len(velocities) != len(heights):
        raise wind.error(
            "velocities",
            f"must have one vector per height: {len(heights)} heights, {len(velocities)} vectors",
        )
    return TableWind(tuple(heights), tuple(velocities))


#: How each ``[wind] profile`` is read.
_WIND_READERS: dict[str, Callable[[_Table, str], WindProfile]] = {
    "uniform": _parametric_wind,
    "power": _parametric_wind,
    "log": _parametric_wind,
    "table": lambda wind, profile: _table_wind(wind),
}


def _wind(top: _Table) -> WindProfile:
    wind = top.table("wind")
    assert wind is not None
    profile = wind.string("profile", choices=tuple(WIND_PROFILES))
    model = _WIND_READERS[profile](wind, profile)
    wind.finish()
    return model


def _uniform_air(air: _Table) -> AirModel:
    density = air.number("density", 1.225, _positive, "> 0 (kg/m^3)")
    viscosity = air.number("viscosity", 1.789e-5, _positive, "> 0 (Pa s)")
    return UniformAir(density, viscosity)


def _isa_air(air: _Table) -> AirModel:
    for key in ("density", "viscosity"):
        air.reject(key, "not used by the isa model (its sea-level values are 1.225 kg/m^3 and 1.789e-5 Pa s)")
    return IsaAir()


#: How each ``[air] model`` is read.
_AIR_READERS: dict[str, Callable[[_Table], AirModel]] = {"uniform": _uniform_air, "isa": _isa_air}


def _air(top: _Table) -> AirModel:
    air = top.table("air", required=False) or _Table(top.source, "air", {})
    model = air.string("model", "uniform", choices=tuple(AIR_MODELS))
    result = _AIR_READERS[model](air)
    air.finish()
    return result


def _awebox_correlation(drag: _Table) -> DragCoefficientModel:
    return AweboxPiecewise(drag.number("smoothing", 0.1, _positive, "> 0 (width in log10 Re)"))


def _white_correlation(drag: _Table) -> DragCoefficientModel:
    return White()


def _table_correlation(drag: _Table) -> DragCoefficientModel:
    points = drag.rows("points", 2, "a pair [Re, C_D] of numbers")
    reynolds = [p[0] for p in points]
    cd = [p[1] for p in points]
    for k, (re, c) in enumerate(points):
        if re <= 0.0 or c <= 0.0:
            raise drag.error("points", f"entry {k + 1}: Re and C_D must be > 0, got [{re:g}, {c:g}]")
    _increasing(drag, "points", reynolds, "(Re)")
    return TableCorrelation(tuple(reynolds), tuple(cd))


#: How each ``[drag] correlation`` is read, and the keys only it takes.
_CORRELATION_READERS: dict[str, tuple[Callable[[_Table], DragCoefficientModel], tuple[str, ...]]] = {
    "awebox-piecewise": (_awebox_correlation, ("smoothing",)),
    "white": (_white_correlation, ()),
    "table": (_table_correlation, ("points",)),
}
assert set(_CORRELATION_READERS) == set(CORRELATIONS)


def _constant_cd(drag: _Table) -> DragCoefficientModel:
    for key in ("correlation", "smoothing", "points"):
        drag.reject(key, "used only with model = 'reynolds'")
    return ConstantDragCoefficient(drag.number("cd", 1.0, _positive, "> 0"))


def _reynolds_cd(drag: _Table) -> DragCoefficientModel:
    drag.reject("cd", "not used with model = 'reynolds' (the correlation gives C_D)")
    name = drag.string("correlation", choices=tuple(CORRELATIONS))
    reader, own = _CORRELATION_READERS[name]
    for other, (_, keys) in _CORRELATION_READERS.items():
        for key in keys:
            if key not in own:
                drag.reject(key, f"used only with correlation = '{other}'")
    return reader(drag)


#: How each ``[drag] model`` is read.
_DRAG_READERS: dict[str, Callable[[_Table], DragCoefficientModel]] = {
    "constant": _constant_cd,
    "reynolds": _reynolds_cd,
}


def _law(drag: _Table) -> DragLaw:
    name = drag.string("law", "note", choices=tuple(DRAG_LAWS))
    if name == "crossflow":
        return CrossflowLaw(drag.number("ct", 0.0, _non_negative, ">= 0"))
    drag.reject("ct", "used only with law = 'crossflow'")
    return NormalLaw() if name == "normal" else NoteLaw()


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
    top = _Table(source, "", data)
    name = top.string("name", Path(source).stem)
    description = top.string("description", "")
    states = _segment(top)
    if states is None and require_segment:
        raise InputError(source, "[segment]", "missing (a required table)")
    drag = top.table("drag", required=False) or _Table(source, "drag", {})
    cd_model = drag.string("model", "constant", choices=tuple(_DRAG_READERS))
    drag_coefficient = _DRAG_READERS[cd_model](drag)
    law = _law(drag)
    epsilon = drag.number("epsilon", DEFAULT_EPSILON, _non_negative, ">= 0")
    drag.finish()
    air = _air(top)
    wind = _wind(top)
    models = top.table("models", required=False) or _Table(source, "models", {})
    n_elements = models.integer("elements", DEFAULT_ELEMENTS, 1, MAX_ELEMENTS)
    rule = models.string("rule", DEFAULT_RULE, choices=tuple(SPLIT_RULES))
    quadrature = models.string("quadrature", DEFAULT_QUADRATURE, choices=tuple(QUADRATURES))
    models.finish()
    extra = {}
    if top.has("validate"):
        extra["validate"] = top.raw("validate")
    top.finish()
    environment = Environment(wind=wind, air=air, drag_coefficient=drag_coefficient, law=law)
    return Case(name, description, source, states, environment, n_elements, epsilon, rule, extra, quadrature)


def load_case(path: str | Path, require_segment: bool = True) -> Case:
    """Read and validate a case file.

    Examples
    --------
    >>> case = load_case("cases/note-worked-example.toml")
    >>> case.name, case.n_elements
    ('note-worked-example', 4)
    """
    return case_from_dict(read_toml(path), str(path), require_segment)


def load_cases(paths: list[str], require_segment: bool = True) -> list[Case]:
    """Read and validate every case before any is computed; raise on the first bad one.

    Examples
    --------
    >>> [c.name for c in load_cases(["cases/note-worked-example.toml", "cases/near-parallel-tether.toml"])]
    ['note-worked-example', 'near-parallel-tether']
    """
    return [load_case(p, require_segment) for p in paths]

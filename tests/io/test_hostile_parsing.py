"""Hostile numbers and structures in case files and awebox CSV exports (issue 26), read by io.

Each class ends in one ``InputError`` naming the file and the key (or the column and row),
never a traceback, a hang or a value taken that is not there. The case-file texts are written
here; the awebox exports with ``tests/input_files.write_export`` (csv, not the code under test).
"""

from __future__ import annotations

import time
import tomllib
from pathlib import Path

import pytest
from conftest import CASES, DRAG_CASE, write
from input_files import write_export

from tetherdrag_cli.errors import InputError, printable
from tetherdrag_cli.io.awebox_csv import MAX_CELL_CHARS, read_awebox_csv
from tetherdrag_cli.io.case import load_case, load_case_file, load_cases
from tetherdrag_cli.io.toml_limits import MAX_TOML_DEPTH, MAX_TOML_ENTRIES, MAX_TOML_ITEMS, check_toml_text
from tetherdrag_cli.physics.plausibility import MAX_REPRESENTABLE
from tetherdrag_cli.studies.validation import validate_tolerances

HUGE = "1" * 400  # an integer TOML reads, beyond any float (about 1.8e308)


def refused(path: str, match: str) -> str:
    with pytest.raises(InputError) as info:
        load_case_file(path)
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    assert message.startswith(f"{path}: "), message
    assert match in message, message
    return message


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (DRAG_CASE.replace("diameter = 0.005", f"diameter = {HUGE}"), "[segment] diameter"),
        (DRAG_CASE.replace("speed = 5.0", f"speed = -{HUGE}"), "[wind] speed"),
        (DRAG_CASE.replace("[0.0, 0.0, 0.0]", f"[0.0, {HUGE}, 0.0]"), "[segment.lower] position: entry 2"),
        (DRAG_CASE + f"cd = {HUGE}\n", "[drag] cd"),
        (DRAG_CASE + f"epsilon = {HUGE}\n", "[drag] epsilon"),
        (DRAG_CASE + f"[models]\nelements = {HUGE}\n", "[models] elements"),
        (DRAG_CASE + f"[validate]\nmulti = {HUGE}\n", "[validate] multi"),
        (
            DRAG_CASE.replace(
                'profile = "uniform"\nspeed = 5.0',
                f'profile = "table"\nheights = [0, {HUGE}]\nspeeds = [1, 2]',
            ),
            "[wind] heights: entry 2",
        ),
    ],
)
def test_class_integer_beyond_float_range_is_refused_by_key(tmp_path: Path, text: str, key: str) -> None:
    """'a 400-digit integer as a diameter' (traceback): every numeric key of a case file, one line
    naming the file and the key."""
    path = write(tmp_path, text)
    refused(path, f"{key}: an integer of 400 digits is beyond the range of a number")


def test_class_integer_beyond_python_digit_limit_is_refused(tmp_path: Path) -> None:
    """'a 400-digit integer as a diameter': one of more than Python's 4300 digits, which the TOML
    parser itself cannot convert (a ValueError in tomllib before)."""
    path = write(tmp_path, DRAG_CASE.replace("diameter = 0.005", "diameter = " + "7" * 5000))
    refused(path, "an integer too long to read")


def test_class_integer_beyond_float_range_from_a_dict_or_text() -> None:
    """'a 400-digit integer as a diameter': the API's dict and TOML text are checked alike."""
    case = tomllib.loads(DRAG_CASE)
    case["segment"]["diameter"] = 10**400
    with pytest.raises(InputError, match=r"^<dict>: \[segment\] diameter: an integer of 401 digits"):
        load_case(case)
    with pytest.raises(InputError, match=r"^<string>: \[segment\] diameter: an integer of 400 digits"):
        load_case(DRAG_CASE.replace("diameter = 0.005", f"diameter = {HUGE}"))


@pytest.mark.parametrize("notation", ["0x10", "0o20", "0b10000", "1_6", "+16", "16"])
def test_class_toml_integer_notations_are_the_numbers_toml_says(tmp_path: Path, notation: str) -> None:
    """'a diameter given as hex integer 0x10 or 1_0 is taken (TOML allows both: then document, or
    refuse as implausible)': documented (docs/case-format.md) and taken as TOML says: 0x10 is 16,
    range-checked (and warned about: a 16 m tether) as 16 is."""
    case = load_case_file(write(tmp_path, DRAG_CASE.replace("[0.0, 0.0, 0.0]", f"[0.0, 0.0, {notation}]")))
    assert case.states is not None and float(case.states.lower_position[0, 2]) == 16.0
    path = write(tmp_path, DRAG_CASE.replace("speed = 5.0", "speed = 0x7FF"))
    refused(path, "[wind] speed: must be between 0 and 1000 m/s, got 2047")


@pytest.mark.parametrize(
    ("text", "key", "problem"),
    [
        (DRAG_CASE.replace("diameter = 0.005", "diameter = true"), "[segment] diameter", "must be a number"),
        (
            DRAG_CASE.replace("[0.0, 0.0, 0.0]", "[0.0, false, 0.0]"),
            "[segment.lower] position",
            "must be a vector of 3",
        ),
        (DRAG_CASE + "[models]\nelements = true\n", "[models] elements", "must be an integer"),
        (DRAG_CASE + "cd = 1.5e400\n", "[drag] cd", "must be finite"),
        (DRAG_CASE + "cd = nan\n", "[drag] cd", "must be finite"),
    ],
)
def test_class_bool_or_non_finite_where_a_number_is_expected(
    tmp_path: Path, text: str, key: str, problem: str
) -> None:
    """'every numeric key of a case file (... bool where number expected ...)': one line, the key."""
    refused(write(tmp_path, text), f"{key}: {problem}")


def test_class_bool_where_a_validate_tolerance_is_expected(tmp_path: Path) -> None:
    """'bool where number expected': the [validate] table, read by validate, alike."""
    case = load_case_file(write(tmp_path, DRAG_CASE + "[validate]\nmulti = true\n"))
    with pytest.raises(InputError, match=r"\[validate\] multi: must be a number, got bool True$"):
        validate_tolerances(case)


@pytest.mark.parametrize(
    "text",
    [
        "a." + ".".join(["b"] * 20_000) + " = 1\n",  # 44-58 s in tomllib, 40,000 parts: out of memory
        "[a." + ".".join(["b"] * 20_000) + "]\n",
        "[[a." + ".".join(["b"] * 20_000) + "]]\n",
        "x = {a." + ".".join(["b"] * 20_000) + " = 1}\n",
    ],
    ids=["dotted-key", "table-header", "array-of-tables", "inline-table-key"],
)
def test_class_dotted_key_of_many_parts_is_refused_before_parsing(tmp_path: Path, text: str) -> None:
    """'A 40 KB case with a 20,000-part dotted key takes 44-58 s to parse (the standard TOML parser
    is quadratic there ...): bound key depth/parts before parsing.'"""
    path = write(tmp_path, DRAG_CASE + text)
    began = time.perf_counter()
    refused(path, f"nested too deeply (at most {MAX_TOML_DEPTH} levels): a key of more than")
    assert time.perf_counter() - began < 2.0


@pytest.mark.parametrize(
    "value",
    ["[" * 5000 + "]" * 5000, "{a = " * 3000 + "1" + "}" * 3000, "[{a = " * 2000 + "1" + "}]" * 2000],
    ids=["arrays", "inline-tables", "both"],
)
def test_class_deep_nesting_is_refused_before_parsing(tmp_path: Path, value: str) -> None:
    """'other quadratic/deep TOML structures (deeply nested inline tables/arrays [[[[...]]]] ->
    RecursionError?)': refused by the scan, at the line, before the recursive parser runs."""
    path = write(tmp_path, DRAG_CASE + f"x = {value}\n")
    refused(path, f"nested too deeply (at most {MAX_TOML_DEPTH} levels) at line 10")


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (
            "x = [" + "0," * (MAX_TOML_ENTRIES + 1) + "]\n",
            f"more than {MAX_TOML_ENTRIES:,} keys, tables and array",
        ),
        ("k=1\n" * (MAX_TOML_ITEMS + 1), f"more than {MAX_TOML_ITEMS:,} keys, tables, arrays, strings"),
        (
            "x = [" + '"",' * (MAX_TOML_ITEMS + 1) + "]\n",
            f"more than {MAX_TOML_ITEMS:,} keys, tables, arrays, strings",
        ),
        ("#\n" * (MAX_TOML_ITEMS + 1), f"more than {MAX_TOML_ITEMS:,} keys, tables, arrays, strings"),
    ],
    ids=["long-array", "many-keys", "many-strings", "many-comments"],
)
def test_class_too_many_entries_are_refused_before_parsing(tmp_path: Path, text: str, problem: str) -> None:
    """'very long arrays: bound before parsing, one line': more entries than any case holds
    (its largest tables take about 600,000 elements and 200,000 arrays) would take the parser
    seconds each under the 10 MiB cap."""
    path = write(tmp_path, text)
    began = time.perf_counter()
    assert problem in refused(path, "too many ")
    assert time.perf_counter() - began < 8.0


TRICKY_TOML = [
    'a = "[[[[" # ]]]]\n[b]\nc = ["]", \'[\', """\n]]]\n""", \'\'\'\n[[[\n\'\'\']\n',
    '["a.b.c.d"]\nx = 1\n[[arr]]\ny = {z = [1, {w = 2}], v = "}"}\n',
    "s = \"\"\"a\"\"\"\"\"\nt = '''b'''''\nu = [\n  1, # comment ]\n  2,\n]\n",
    '3.14 = 1\n"a.b".c = 2\na . b . c = 3\n',
    'x = "\\\\"\ny = ["\\\\", "\\""]\nz = """\\""""\n',
    "d = 1979-05-27T07:32:00.999Z\nf = [1.5e3, -0.0, inf, nan]\n",
    "x = [" + "[" * (MAX_TOML_DEPTH - 1) + "]" * (MAX_TOML_DEPTH - 1) + "]\n",
    ".".join(["a"] * MAX_TOML_DEPTH) + " = 1\n",
]


@pytest.mark.parametrize("text", TRICKY_TOML)
def test_the_scan_accepts_what_the_parser_reads_within_the_bounds(text: str) -> None:
    """The bound before parsing follows strings, comments, headers and quoted keys: nothing
    inside a string counts, and TOML up to the bounds is not refused."""
    tomllib.loads(text)
    check_toml_text(text, "ok.toml")


def test_the_scan_accepts_every_shipped_case() -> None:
    for path in sorted(CASES.glob("**/*.toml")):
        check_toml_text(path.read_text(), str(path))


@pytest.mark.parametrize("name", ["no=such.toml", "a = 1", "no\nsuch.toml", "x\n[segment]"])
def test_class_missing_path_is_not_read_as_toml(tmp_path: Path, name: str) -> None:
    """'A missing path containing = or a newline is reported as "<string>: invalid TOML"': a case
    file named on the command line is a file name, never TOML text."""
    path = str(tmp_path / name)
    for load in (load_case_file, lambda p: load_cases([p])[0]):
        with pytest.raises(InputError) as info:
            load(path)
        assert str(info.value) == f"{printable(path)}: file not found"  # one line, escaped
        assert "\n" not in str(info.value)


# ---------------------------------------------------------------- awebox CSV exports


def single_kite(rows: int = 3) -> dict[str, list[str]]:
    """Node 1 (the kite) on a 100 m main tether from the ground node 0, at rest."""
    cols: dict[str, list[str]] = {"time": [str(float(i)) for i in range(rows)]}
    for k, q in enumerate((60.0, 0.0, 80.0)):
        cols[f"x_q10_{k}"] = [str(q)] * rows
        cols[f"x_dq10_{k}"] = ["0.0"] * rows
    cols["theta_diam_t_0"] = ["0.004"]
    return cols


def read(tmp_path: Path, cols: dict[str, list[str]]) -> str:
    path = tmp_path / "export.csv"
    write_export(path, cols)
    with pytest.raises(InputError) as info:
        read_awebox_csv(path)
    message = str(info.value)
    assert len(message.splitlines()) == 1 and message.startswith(f"{path}: "), message
    return message


@pytest.mark.parametrize("column", ["nodes", "parent", "kites"])
@pytest.mark.parametrize("cell", ["inf", "nan", "1e400", "-1", "2.5", "1e300", "one", "1" * 150])
def test_class_node_number_columns_take_only_node_numbers(tmp_path: Path, column: str, cell: str) -> None:
    """'awebox CSV columns nodes/kites of inf' (traceback): int columns given as inf/nan/1e400/-1/2.5
    -> one line naming the file, line and column."""
    cols = single_kite()
    cols["nodes"], cols["parent"], cols["kites"] = ["1"], ["0"], ["1"]
    cols[column] = [cell]
    message = read(tmp_path, cols)
    assert f"column {column}, row 2: " in message
    assert "must be a node number" in message or "a cell of 150 characters" in message


@pytest.mark.parametrize("twice", ["time", "x_q10_0", "theta_diam_t_0"])
def test_class_awebox_column_named_twice_is_refused(tmp_path: Path, twice: str) -> None:
    """Data that is not there (the integrator's hostile round): a header naming a column twice
    took the first silently, exit 0; which column holds the data is not known, so it is refused
    in one line naming the column."""
    cols = single_kite()
    names = list(cols)
    rows = [",".join(names + [twice])]
    for i in range(3):
        rows.append(",".join([(cols[n][i] if i < len(cols[n]) else "") for n in names] + ["9.0"]))
    path = tmp_path / "export.csv"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError) as info:
        read_awebox_csv(path)
    assert str(info.value) == f"{path}: column '{twice}': appears twice in the header"


@pytest.mark.parametrize(
    ("column", "row", "cell"),
    [
        ("x_q10_0", 1, "1e150"),
        ("x_dq10_1", 2, "-1e50"),
        ("x_q10_2", 0, f"{MAX_REPRESENTABLE * 1.01:g}"),
        ("time", 2, "1e300"),
        ("theta_diam_t_0", 0, "1e200"),
    ],
)
def test_class_awebox_number_beyond_representable_is_refused(
    tmp_path: Path, column: str, row: int, cell: str
) -> None:
    """'coordinate and speed 1e150: forces overflow to inf inside, the command exits 0': every
    number of an export beyond what the models compute in float64, refused at its cell."""
    cols = single_kite()
    cols[column][row] = cell
    message = read(tmp_path, cols)
    assert f"column {column}, row {row + 2}: " in message
    assert f"is beyond {MAX_REPRESENTABLE:g} in magnitude" in message


def test_class_awebox_cell_longer_than_a_number_is_refused(tmp_path: Path) -> None:
    """'a CSV cell of 200,000 characters': bounded cell length, one line naming column and row;
    beyond the csv module's own limit, the line."""
    cols = single_kite()
    cols["x_q10_1"][1] = "1" * (MAX_CELL_CHARS + 1)
    assert f"column x_q10_1, row 3: a cell of {MAX_CELL_CHARS + 1} characters" in read(tmp_path, cols)
    cols["x_q10_1"][1] = "1" * 200_000
    assert "line 3: not a readable CSV file (field larger than field limit" in read(tmp_path, cols)

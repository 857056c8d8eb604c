"""Hostile numbers on the command line, in states and in results (issue 26).

Every refusal is one line on stderr naming the file and the key (or the option), exit code 2,
no traceback, no Python warning; a number that is undefined (an error relative to a drag of
zero) is shown as such, never as ``nan``; a state whose intermediates would overflow float64 is
refused before it is computed, and one at the bound computes without an overflow.
"""

from __future__ import annotations

import csv
import itertools
import json
import re
import warnings
from pathlib import Path

import click
import numpy as np
import pytest
from conftest import CASES, ROOT, run, write
from input_files import read_results, write_export, write_states

from tetherdrag_cli.cli import cli
from tetherdrag_cli.commands.group import COMMANDS
from tetherdrag_cli.commands.options import REYNOLDS_RANGE, SMOOTHING_RANGE
from tetherdrag_cli.io.case import RANGES
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient, White
from tetherdrag_cli.physics.environment import Environment, IsaAir, PowerWind, UniformAir, UniformWind
from tetherdrag_cli.physics.finite import require_finite_evaluation
from tetherdrag_cli.physics.laws import CrossflowLaw, NoteLaw
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.plausibility import MAX_REPRESENTABLE, find_unrepresentable
from tetherdrag_cli.physics.segment import SegmentStates

DATA = ROOT / "tests" / "data"
CASE = str(CASES / "note-worked-example.toml")
#: A number as text in a table or CSV: what must never stand for an undefined one.
NON_FINITE = re.compile(r"(?<![A-Za-z_])(nan|inf|-inf|NaN|Infinity)(?![A-Za-z_])")


def one_line_error(result: object, *parts: str) -> str:
    """The result is exit code 2 with one line on stderr holding every part, no traceback."""
    stderr = result.stderr  # type: ignore[attr-defined]
    assert result.exit_code == 2, (result.exit_code, stderr)  # type: ignore[attr-defined]
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in result.output  # type: ignore[attr-defined]
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------- undefined numbers in tables

ZERO_DRAG = """
[segment]
diameter = 0.005
upper = { position = [100.0, 0.0, 150.0] }
lower = { position = [0.0, 0.0, 0.0] }
[wind]
profile = "uniform"
speed = 0.0
"""
PARALLEL = """
[segment]
diameter = 0.005
upper = { position = [100.0, 0.0, 0.0] }
lower = { position = [0.0, 0.0, 0.0] }
[wind]
profile = "uniform"
speed = 10.0
"""


@pytest.mark.parametrize("text", [ZERO_DRAG, PARALLEL], ids=["no-wind", "parallel"])
def test_class_zero_reference_drag_prints_no_nan(tmp_path: Path, text: str) -> None:
    """'convergence on a case whose reference drag is 0 (no wind, nodes at rest) or whose apparent
    wind is parallel to the tether prints nan in the floor column, exit 0': every table cell
    and CSV cell of every command says 'undefined' (with a note) instead, and the JSON is null."""
    case = write(tmp_path, text)
    csv_path = tmp_path / "sweep.csv"
    for args in (
        ["evaluate", case],
        ["check", case],
        ["convergence", case, "-s", "1..16", "--csv", str(csv_path)],
        ["convergence", case, "-s", "1..8", "-q", "midpoint,gauss"],
        ["validate", case, "--junit", str(tmp_path / "junit.xml")],
    ):
        result = run(*args)
        assert result.exit_code in (0, 1), (args, result.stderr)
        assert not NON_FINITE.search(result.stdout), (args, result.stdout)
        json_result = run(*args, "--json") if args[0] != "validate" else None
        if json_result is not None:
            json.loads(json_result.stdout)  # strict JSON: null where undefined
    table = run("convergence", case, "-s", "1..16").stdout
    assert "the reference drag is zero (|D_ref| = 0)" in table
    assert not NON_FINITE.search(csv_path.read_text())


def drag_free_export(path: Path) -> Path:
    """A kite at rest at (60, 0, 80) m for 4 instants: in still air, no drag at any instant."""
    cols: dict[str, list[str]] = {"time": [str(float(i)) for i in range(4)]}
    for k, q in enumerate((60.0, 0.0, 80.0)):
        cols[f"x_q10_{k}"] = [str(q)] * 4
        cols[f"x_dq10_{k}"] = ["0.0"] * 4
    cols["theta_diam_t_0"] = ["0.004"]
    write_export(path, cols)
    return path


@pytest.mark.filterwarnings("error")
def test_class_drag_free_orbit_prints_no_nan(tmp_path: Path) -> None:
    """'convergence on a case whose reference drag is 0 ... prints nan': the trajectory's tables
    alike; with --sweep it ended in numpy's 'All-NaN slice' warnings and a ValueError."""
    export = drag_free_export(tmp_path / "rest.csv")
    still = write(tmp_path, '[wind]\nprofile = "uniform"\nspeed = 0.0\n', "still.toml")
    for extra in ([], ["-s", "1..4"], ["-s", "1..4", "-q", "midpoint,gauss"]):
        result = run("trajectory", str(export), "--case", still, *extra)
        assert result.exit_code == 0, result.stderr
        assert not NON_FINITE.search(result.stdout), result.stdout
        json.loads(run("trajectory", str(export), "--case", still, *extra, "--json").stdout)
    assert "the errors are undefined (|D_ref| = 0 at every instant)" in result.stdout


# ------------------------------------------------------------- overflow inside the models


def extreme_states(path: Path, value: float, what: str) -> Path:
    m = 4
    states = SegmentStates.from_arrays(
        np.tile([value if what == "position" else 100.0, 0.0, 150.0], (m, 1)),
        np.zeros((m, 3)),
        np.tile([0.0, value if what == "velocity" else 30.0, 0.0], (m, 1)),
        np.zeros((m, 3)),
        value if what == "diameter" else 0.005,
    )
    return write_states(path, states)


@pytest.mark.parametrize(
    ("what", "value", "dataset"),
    [("position", 1e150, "q_upper"), ("position", 1e50, "q_upper"), ("velocity", 1e50, "dq_upper"),
     ("velocity", -1e20, "dq_upper"), ("diameter", 1e300, "diameter")],
)  # fmt: skip
def test_class_intermediate_overflow_is_refused_before_computing(
    tmp_path: Path, what: str, value: float, dataset: str
) -> None:
    """'coordinate and speed 1e150: forces overflow to inf inside, the command exits 0 (check every
    intermediate, not only inputs and results)': at 1e50 the results were finite but every
    moment error NaN (|tau|^2 overflowed), exit 0. Refused by dataset and row, no output."""
    states = extreme_states(tmp_path / "s.h5", value, what)
    out = tmp_path / "r.h5"
    for extra in ([], ["--reference"]):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            result = run("batch", str(states), "--case", CASE, "--out", str(out), "-q", *extra)
        one_line_error(result, f"{states}: /states/{dataset} row 0: ", f"beyond {MAX_REPRESENTABLE:g}")
        assert not out.exists() and not list(tmp_path.glob("*.part"))


def test_class_intermediate_overflow_in_a_trajectory_is_refused(tmp_path: Path) -> None:
    """'coordinate and speed 1e150 ...' and 'trajectory prints numpy RuntimeWarnings with source
    lines before its one-line error': an export's number beyond the bound, or a node above the
    ISA model's 40 km, is refused at its column and row before anything is computed."""
    rows = list(csv.reader((DATA / "awebox-single-kite.csv").open()))
    header = rows[0]
    template = str(CASES / "awebox-single-kite.toml")  # ISA air
    for column, row, cell, problem in (
        ("x_q10_0", 1, "1e150", f"beyond {MAX_REPRESENTABLE:g}"),
        ("x_dq10_1", 3, "1e50", f"beyond {MAX_REPRESENTABLE:g}"),
        ("x_q10_2", 5, "50000", "a height above 40000 m, the highest the ISA troposphere model"),
    ):
        edited = [list(r) for r in rows]
        edited[row][header.index(column)] = cell
        export = tmp_path / "export.csv"
        with export.open("w", newline="") as fh:
            csv.writer(fh).writerows(edited)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            result = run("trajectory", str(export), "--case", template)
        one_line_error(result, f"{export}: column {column}, row {row + 1}: ", problem)


def corner_states(bound: float, diameter: float) -> SegmentStates:
    """Every sign combination of coordinates and velocities at ``bound``."""
    rows = []
    for su, sl, sz in itertools.product([1.0, -1.0], repeat=3):
        qu, ql = np.array([su, -su, sz]) * bound, np.array([-sl, sl, -sz]) * bound
        rows.append(
            (qu, ql, np.array([1.0, -1.0, 1.0]) * su * bound, np.array([-1.0, 1.0, -1.0]) * sl * bound)
        )
    qu, ql, vu, vl = (np.array(a) for a in zip(*rows, strict=True))
    return SegmentStates.from_arrays(qu, ql, vu, vl, diameter)


@pytest.mark.parametrize(
    "environment",
    [
        Environment(
            PowerWind(1e3, 1e-3, 0.999), UniformAir(1e4, 1e-7), ConstantDragCoefficient(1e3), NoteLaw()
        ),
        Environment(UniformWind(1e3), IsaAir(), White(), CrossflowLaw(10.0)),
    ],
    ids=["power-dense-cd1000", "isa-white-crossflow"],
)
def test_states_at_the_representable_bound_compute_without_overflow(
    monkeypatch: pytest.MonkeyPatch, environment: Environment
) -> None:
    """The bound of the refusal above is derived, not guessed: states with every coordinate,
    velocity and the diameter at MAX_REPRESENTABLE (the ISA case kept below its 40 km, its
    density at -1e12 m about 1e31 kg/m^3), in the strongest wind and densest air a case may
    give, evaluate (numpy path, every overflow raised) to finite forces and finite errors
    wherever the reference drag is not zero."""
    monkeypatch.setenv("TETHERDRAG_NO_NUMBA", "1")
    states = corner_states(MAX_REPRESENTABLE, MAX_REPRESENTABLE)
    if find_unrepresentable(states, environment) is not None:
        up, low = states.upper_position.copy(), states.lower_position.copy()
        up[:, 2], low[:, 2] = np.minimum(up[:, 2], 4e4), np.minimum(low[:, 2], 4e4)
        states = SegmentStates.from_arrays(
            up, low, states.upper_velocity, states.lower_velocity, states.diameter
        )
    assert find_unrepresentable(states, environment) is None
    with np.errstate(over="raise"):
        ev = evaluate_states(states, environment, 3, rtol=1e-6)
    require_finite_evaluation(ev, "corners")
    drag = np.linalg.norm(ev.reference_forces.total, axis=-1)
    for result in ev.models.values():
        for errors in (result.error or {}).values():
            assert np.isfinite(errors[drag > 0.0]).all()


# ------------------------------------------------------------- options


#: A valid invocation of each command, to which a hostile option value is added.
BASE = {
    "evaluate": ["evaluate", CASE],
    "check": ["check", CASE],
    "convergence": ["convergence", CASE, "-s", "1..4"],
    "validate": ["validate", CASE],
    "cd": ["cd"],
    "batch": ["batch", "STATES", "--case", CASE, "--out", "OUT"],
    "trajectory": [
        "trajectory",
        str(DATA / "awebox-single-kite.csv"),
        "--case",
        str(CASES / "awebox-single-kite.toml"),
    ],
    "export": ["export", CASE, "--out", "OUT"],
    "shape": ["shape", str(CASES / "flexible-main-tether.toml"), "--tension", "300..1e4", "--points", "3"],
}
#: Options typed as text but parsed as numbers by the command.
NUMERIC_TEXT = {("convergence", "--sweep"), ("convergence", "--tolerance"), ("trajectory", "--sweep"),
                ("trajectory", "--tolerance"), ("convergence", "--elements"), ("shape", "--tension"),
                ("shape", "--tolerance")}  # fmt: skip
HOSTILE = ["nan", "inf", "-inf", "0", "-1", "9" * 400, "1e400", "", "0x10"]


def numeric_options() -> list[tuple[str, str, int]]:
    """Every int or float option of every command (name, flag, values it takes)."""
    out = []
    for name in COMMANDS:
        command = cli.get_command(click.Context(cli), name)
        assert command is not None
        for p in command.params:
            if not isinstance(p, click.Option):
                continue
            types = p.type.types if isinstance(p.type, click.Tuple) else [p.type]
            numeric = all(isinstance(t, click.types._NumberParamTypeBase) for t in types)
            if numeric or (name, p.opts[0]) in NUMERIC_TEXT:
                out.append((name, p.opts[0], p.nargs))
    return out


def test_every_numeric_option_is_covered() -> None:
    options = numeric_options()
    assert {name for name, _, _ in options} <= set(BASE)
    assert ("convergence", "--plot-width", 1) in options and ("cd", "--range", 2) in options


@pytest.mark.parametrize(("command", "option", "nargs"), numeric_options())
def test_class_numeric_option_refuses_hostile_values(
    tmp_path: Path, command: str, option: str, nargs: int
) -> None:
    """'--plot-width nan' (traceback): every float/int option of every command with nan, inf,
    -inf, 0, negative, huge: one line naming the option, exit 2."""
    base = [
        str(tmp_path / "s.h5") if a == "STATES" else str(tmp_path / "o") if a == "OUT" else a
        for a in BASE[command]
    ]
    if command == "batch":
        extreme_states(tmp_path / "s.h5", 100.0, "position")
    for value in HOSTILE:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            result = run(*base, option, *[value] * nargs)
        line = one_line_error(result)
        assert option in line or option.lstrip("-").upper() in line or "'-" in line, line
        assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["--range", "1e-300", "1e300"],
        ["--range", "1e300", "1e308"],
        ["--range", "1e-320", "1"],
        ["--smoothing", "1e-320"],
    ],
)
def test_class_cd_numbers_beyond_what_a_case_takes_are_refused(tmp_path: Path, args: list[str]) -> None:
    """'every float/int option of every command with ... 1e308, huge': cd's --range overflowed in
    matplotlib (a traceback with --plot, 'inf' in the table) and --smoothing 1e-320 in numpy."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        one_line_error(run("cd", *args, "--plot", str(tmp_path / "cd.png")), args[0])
    assert not (tmp_path / "cd.png").exists()


def test_option_ranges_agree_with_the_case_file_ranges() -> None:
    """cd's --range and --smoothing take what a case file's [drag] points and smoothing take."""
    re_range, _ = RANGES["[drag] points"]  # type: ignore[misc]
    assert REYNOLDS_RANGE == (re_range.low, re_range.high)
    smoothing = RANGES["[drag] smoothing"]
    assert SMOOTHING_RANGE == (smoothing.low, smoothing.high)  # type: ignore[union-attr]


@pytest.mark.filterwarnings("error")
def test_class_plot_width_lays_out_without_a_warning() -> None:
    """'no command prints a Python warning (... matplotlib warnings)': at --plot-width 2.5 and 4
    matplotlib warned that the constrained layout collapsed (and --plot-width nan was a
    traceback); every accepted width lays out, with one case or several panels."""
    import io

    from tetherdrag_cli.figures.convergence import convergence_figure
    from tetherdrag_cli.io.case import load_case_file
    from tetherdrag_cli.studies.convergence import convergence_case

    studies = [
        (name, convergence_case(load_case_file(CASES / f"{name}.toml"), elements=[1, 2, 4], tolerances=[0.1]))
        for name in ("note-worked-example", "crosswind-main-tether")
    ]
    for width, shown in ((4.0, studies[:1]), (7.0, studies)):  # both warned before
        convergence_figure(shown, width=width).savefig(io.BytesIO(), format="png", dpi=40)


# ------------------------------------------------------------- paths and warnings


@pytest.mark.parametrize("name", ["no=such.toml", "a = 1.toml"])
def test_class_missing_case_path_is_file_not_found_in_every_command(tmp_path: Path, name: str) -> None:
    """'A missing path containing = or a newline is reported as "<string>: invalid TOML"': every
    command that reads a case file says 'file not found', naming it."""
    missing = str(tmp_path / name)
    states = extreme_states(tmp_path / "s.h5", 100.0, "position")
    export = str(DATA / "awebox-single-kite.csv")
    for args in (
        ["evaluate", missing], ["check", missing], ["convergence", missing], ["cd", "--case", missing],
        ["export", missing, "--out", str(tmp_path / "x.casadi")],
        ["batch", str(states), "--case", missing, "--out", str(tmp_path / "r.h5")],
        ["trajectory", export, "--case", missing],
    ):  # fmt: skip
        one_line_error(run(*args), f"{missing}: file not found")
    result = run("validate", missing, "--json")
    assert f"{missing}: file not found" in result.stdout and "<string>" not in result.stdout


HOSTILE_CASES = {
    "extremes": """
[segment]
diameter = 100.0
upper = { position = [1e5, -1e5, 1e5], velocity = [1e3, -1e3, 1e3] }
lower = { position = [-1e5, 1e5, -1e5], velocity = [-1e3, 1e3, -1e3] }
[wind]
profile = "power"
speed = 1e3
reference_height = 0.001
exponent = 0.999
[drag]
cd = 1e3
epsilon = 0.0
[air]
density = 1e4
viscosity = 1e-7
""",
    "isa-top": """
[segment]
diameter = 1e-5
upper = { position = [0.0, 0.0, 40000.0], velocity = [0.0, 1e3, 0.0] }
lower = { position = [0.0, 0.0, -1e5] }
[wind]
profile = "log"
speed = 1e3
reference_height = 0.001
roughness = 0.000001
[drag]
model = "reynolds"
correlation = "white"
epsilon = 0.0
[air]
model = "isa"
""",
}


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("name", sorted(HOSTILE_CASES))
def test_class_no_command_prints_a_python_warning(tmp_path: Path, name: str) -> None:
    """'trajectory prints numpy RuntimeWarnings with source lines before its one-line error.'
    Class: every command on the most extreme numbers a case may hold, warnings turned into
    errors: a result or a one-line refusal, never a warning (nor the traceback it becomes)."""
    case = write(tmp_path, HOSTILE_CASES[name])
    for args in (
        ["evaluate", case], ["evaluate", case, "-q", "gauss", "-n", "40"], ["check", case],
        ["convergence", case, "-s", "1..16"], ["validate", case], ["cd", "--case", case],
        ["export", case, "--out", str(tmp_path / "x.casadi")],
    ):  # fmt: skip
        result = run(*args)
        assert result.exception is None or isinstance(result.exception, SystemExit), (args, result.exception)
        assert result.exit_code in (0, 1, 2), (args, result.stderr)
        assert "Warning" not in result.stderr, (args, result.stderr)
    states = tmp_path / "s.h5"
    write_states(states, corner_states(MAX_REPRESENTABLE, 0.005))
    result = run("batch", str(states), "--case", case, "--out", str(tmp_path / "r.h5"), "-q", "--reference")
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    if result.exit_code == 0:
        assert all(
            np.isfinite(v).all() for k, v in read_results(tmp_path / "r.h5").items() if "/error/" not in k
        )

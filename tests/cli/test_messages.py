"""Telling the user what to fix (issue 13): misspellings answered with a suggestion, usage
errors on one line, implausible input warned about (never changed), --strict for CI."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import CASES, ROOT, run, write

from tetherdrag_cli.errors import InputError, did_you_mean
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient, TableCorrelation
from tetherdrag_cli.physics.environment import Environment, UniformAir, UniformWind
from tetherdrag_cli.physics.plausibility import (
    PLAUSIBLE,
    find_implausible,
    merge_findings,
    plausibility_warnings,
    with_total,
)
from tetherdrag_cli.physics.segment import SegmentStates

GOOD = """
name = "good"
[segment]
diameter = 0.005
upper = { position = [100.0, 10.0, 150.0], velocity = [0.0, 30.0, 0.0] }
lower = { position = [0.0, 0.0, 0.0], velocity = [0.0, 0.0, 0.0] }
[drag]
cd = 1.0
[air]
density = 1.225
[wind]
profile = "power"
speed = 10.0
[models]
elements = 8
"""
REYNOLDS = GOOD.replace("cd = 1.0", 'model = "reynolds"\ncorrelation = "white"')
EXPORT = ROOT / "tests" / "data" / "awebox-single-kite.csv"
TEMPLATE = CASES / "awebox-single-kite.toml"


def one_error_line(result) -> str:
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "Traceback" not in result.stderr
    return lines[0]


def warnings_of(result) -> list[str]:
    return [line for line in result.stderr.splitlines() if line.startswith("warning:")]


# -- misspellings in case files -----------------------------------------------------------------

MISSPELT = {
    # The three examples: reported before "missing" / instead of "unknown key" alone.
    "diamter": (
        GOOD.replace("diameter =", "diamter ="),
        "[segment] diamter: unknown key; did you mean 'diameter'?",
    ),
    "segmnt": (GOOD.replace("[segment]", "[segmnt]"), "[segmnt]: unknown table; did you mean 'segment'?"),
    "cdd": (GOOD.replace("cd = 1.0", "cdd = 1.2"), "[drag] cdd: unknown key; did you mean 'cd'?"),
    "uper": (
        GOOD.replace("upper = {", "uper = {"),
        "[segment.uper]: unknown table; did you mean 'upper'?",
    ),
    "sped (required)": (
        GOOD.replace("speed = 10.0", "sped = 10.0"),
        "[wind] sped: unknown key; did you mean 'speed'?",
    ),
    "optional table": (
        GOOD.replace("[models]", "[modles]"),
        "[modles]: unknown table; did you mean 'models'?",
    ),
    "profile": (GOOD.replace('"power"', '"powr"'), "[wind] profile: unknown value 'powr'; expected one of"),
    "law": (GOOD.replace("cd = 1.0", 'cd = 1.0\nlaw = "crosflow"'), "did you mean 'crossflow'?"),
    "correlation": (
        GOOD.replace("cd = 1.0", 'model = "reynolds"\ncorrelation = "whte"'),
        "[drag] correlation: unknown value 'whte'; expected one of",
    ),
    "drag model": (GOOD.replace("cd = 1.0", 'model = "reynold"'), "did you mean 'reynolds'?"),
    "air model": (GOOD.replace("density = 1.225", 'model = "iso"'), "did you mean 'isa'?"),
    "rule": (GOOD.replace("elements = 8", 'elements = 8\nrule = "levr"'), "did you mean 'lever'?"),
    "far from any key": (GOOD.replace("cd = 1.0", "cd = 1.0\nzzz = 1"), "[drag] zzz: unknown key"),
}


@pytest.mark.parametrize("label", sorted(MISSPELT))
def test_misspelling_is_one_line_with_a_suggestion(tmp_path: Path, label: str) -> None:
    text, message = MISSPELT[label]
    path = write(tmp_path, text)
    line = one_error_line(run("evaluate", path))
    assert path in line and message in line, line


def test_suggestions_name_the_closest_value(tmp_path: Path) -> None:
    line = one_error_line(run("evaluate", write(tmp_path, MISSPELT["profile"][0])))
    assert line.endswith("did you mean 'power'?")
    line = one_error_line(run("evaluate", write(tmp_path, MISSPELT["correlation"][0])))
    assert line.endswith("did you mean 'white'?")
    # Nothing close: no suggestion rather than a wrong one.
    line = one_error_line(run("evaluate", write(tmp_path, MISSPELT["far from any key"][0])))
    assert "did you mean" not in line


def test_did_you_mean_is_generic() -> None:
    # Any enumerated key (a later [models] quadrature too) calls the same helper.
    assert did_you_mean("gaus", ["midpoint", "gauss", "simpson"]) == "; did you mean 'gauss'?"
    assert did_you_mean("gauss", []) == ""


def test_misspelt_validate_key(tmp_path: Path) -> None:
    text = GOOD + "[validate]\nmutli = 0.1\n"
    result = run("validate", write(tmp_path, text), "--json")
    message = json.loads(result.stdout)["results"][0]["tests"][0]["message"]
    assert "[validate] mutli: unknown key; did you mean 'multi'?" in message


# -- misspellings and misuse on the command line ------------------------------------------------


def test_misspelt_command() -> None:
    line = one_error_line(run("evalute", "x.toml"))
    assert "no such command 'evalute'; did you mean 'evaluate'?" in line
    assert "--help" in line


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["cd", "-c", "whit"],
            "'whit' is not one of 'awebox-piecewise', 'white', 'table'; did you mean 'white'?",
        ),
        (["batch", "--compression", "gzp", "s.h5"], "did you mean 'gzip'?"),
        (["evaluate", "x.toml", "--rule", "levr"], "--rule: unknown split rule 'levr'"),
        (["evaluate", "--elemnts", "3", "x.toml"], "Did you mean '--elements'?"),
        (["evaluate"], "Missing argument 'CASES...'"),
        (["evaluate", "x.toml", "-n", "0"], "0 is not in the range 1<=x<=1000000"),
        (["--bogus"], "No such option '--bogus'"),
    ],
)
def test_usage_errors_are_one_line(args: list[str], message: str) -> None:
    line = one_error_line(run(*args))
    assert line.startswith("Error: ") and message in line, line


def test_usage_error_points_to_the_commands_help() -> None:
    # CliRunner names the group after its function, 'cli'; the console script says 'tetherdrag'
    # (test_real_console_script_usage_error_is_one_line).
    line = one_error_line(run("evaluate", "--elemnts", "3", "x.toml"))
    assert line.endswith("(see 'cli evaluate --help')")


def test_rule_suggestion() -> None:
    line = one_error_line(run("evaluate", str(CASES / "note-worked-example.toml"), "--rule", "levr"))
    assert line.endswith("did you mean 'lever'?")


def test_bare_group_still_shows_the_help() -> None:
    result = run()
    assert "Commands:" in result.output


def test_sweep_out_of_range_quotes_what_was_typed() -> None:
    # 1..100000000 doubles 1, 2, 4, ... and first leaves the range at 2**20 = 1048576.
    line = one_error_line(
        run("convergence", str(CASES / "note-worked-example.toml"), "--elements", "1..100000000")
    )
    assert "1..100000000" in line and "1048576" not in line


# -- plausibility: the library ---------------------------------------------------------------------


def _env(density: float = 1.225, cd: float = 1.0) -> Environment:
    return Environment(UniformWind(10.0), UniformAir(density), ConstantDragCoefficient(cd))


def _segment(qu=(0.0, 0.0, 100.0), ql=(0.0, 0.0, 0.0), vu=(0.0, 0.0, 0.0), vl=(0.0, 0.0, 0.0), d=0.005):
    return SegmentStates.from_arrays(qu, ql, vu, vl, d)


def test_plausible_input_gives_no_finding() -> None:
    assert find_implausible(_segment(), _env()) == []


@pytest.mark.parametrize(
    ("quantity", "states", "env", "low", "high"),
    [
        # Each value just beyond its limit; the values reported are the inputs themselves.
        ("diameter", _segment(d=5.0), _env(), 5.0, 5.0),
        ("height", _segment(ql=(0.0, 0.0, -2.0)), _env(), -2.0, -2.0),
        # L = |(6000, 8000, 100) - (0, 0, 100)| = 10000.000 ... a 3-4-5 triangle: 10 km exactly is
        # plausible, 10.01 km is not.
        ("length", _segment(qu=(6006.0, 8008.0, 100.0), ql=(0.0, 0.0, 100.0)), _env(), 10010.0, 10010.0),
        ("speed", _segment(vu=(0.0, 300.0, 40.0)), _env(), np.hypot(300.0, 40.0), np.hypot(300.0, 40.0)),
        ("density", _segment(), _env(density=0.2), 0.2, 0.2),
        ("density", _segment(), _env(density=1.6), 1.6, 1.6),
        ("cd", _segment(), _env(cd=12.0), 12.0, 12.0),
        ("cd", _segment(), _env(cd=0.1), 0.1, 0.1),
    ],
)
def test_each_rule(quantity: str, states: SegmentStates, env: Environment, low: float, high: float) -> None:
    (finding,) = find_implausible(states, env)
    assert finding.quantity == quantity and finding.count == 1 and finding.n_states == 1
    np.testing.assert_allclose([finding.low, finding.high], [low, high], rtol=1e-12)


def test_limits_are_inclusive() -> None:
    # 0.1 m, 10 km (a 3-4-5 triangle), 300 m/s, 0.3 and 1.5 kg/m^3, C_D 0.3 and 3: all plausible.
    states = _segment(qu=(6000.0, 8000.0, 0.0), ql=(0.0, 0.0, 0.0), vu=(0.0, 300.0, 0.0), d=0.1)
    for density, cd in ((0.3, 0.3), (1.5, 3.0)):
        assert find_implausible(states, _env(density, cd)) == []


def test_messages_say_value_limit_and_states() -> None:
    assert plausibility_warnings(_segment(d=5.0), _env()) == [
        "diameter 5 m is above 0.1 m (millimetres given as metres?)"
    ]
    (line,) = plausibility_warnings(_segment(), _env(density=0.2))
    assert line.startswith("air density 0.2 kg/m^3 is below 0.3 kg/m^3")
    rng = np.random.default_rng(1)
    d = rng.uniform(0.001, 0.01, 50)
    d[[3, 7]] = [0.5, 2.0]
    states = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], d)
    (line,) = plausibility_warnings(states, _env())
    assert line == "diameter from 0.5 to 2 m is above 0.1 m in 2 of 50 states (millimetres given as metres?)"


def test_cd_table_points_are_checked_and_correlations_are_not() -> None:
    table = TableCorrelation((1e3, 1e4, 1e5), (1.2, 1.0, 0.1))
    env = Environment(UniformWind(10.0), UniformAir(), table)
    (finding,) = find_implausible(_segment(), env)
    assert finding.quantity == "cd" and finding.low == finding.high == 0.1


def test_chunks_merge_to_the_whole() -> None:
    rng = np.random.default_rng(2)
    m = 1000
    qu = rng.uniform(-100, 100, (m, 3))
    qu[:, 2] = rng.uniform(-20, 200, m)
    vu = rng.uniform(-350, 350, (m, 3))
    d = rng.uniform(0.001, 0.15, m)
    states = SegmentStates.from_arrays(qu, np.zeros(3), vu, np.zeros(3), d)
    whole = find_implausible(states, _env())
    parts = [find_implausible(states.take(slice(a, a + 137)), _env()) for a in range(0, m, 137)]
    assert with_total(merge_findings(*parts), m) == whole
    assert {f.quantity for f in whole} == {"diameter", "height", "speed"}
    # Counted by hand from the arrays.
    by = {f.quantity: f for f in whole}
    assert by["diameter"].count == int((d > 0.1).sum())
    assert by["height"].count == int((qu[:, 2] < 0).sum())
    assert by["speed"].count == int((np.linalg.norm(vu, axis=1) > 300).sum())


def test_every_rule_is_documented() -> None:
    text = (ROOT / "docs" / "case-format.md").read_text()
    assert "## Warnings" in text
    for quantity, (*_, label, _hint) in PLAUSIBLE.items():
        assert label in text, quantity


# -- plausibility: through the commands -----------------------------------------------------------

BIG = GOOD.replace("diameter = 0.005", "diameter = 5.0")


def test_evaluate_warns_and_changes_no_number(tmp_path: Path) -> None:
    small = run("evaluate", write(tmp_path, GOOD, "small.toml"), "--json")
    big = run("evaluate", write(tmp_path, BIG, "big.toml"), "--json")
    assert small.exit_code == 0 and big.exit_code == 0
    assert json.loads(small.stdout)["warnings"] == [] and warnings_of(small) == []
    data = json.loads(big.stdout)
    assert data["warnings"] == ["diameter 5 m is above 0.1 m (millimetres given as metres?)"]
    (line,) = warnings_of(big)
    assert line.endswith("big.toml: diameter 5 m is above 0.1 m (millimetres given as metres?)")
    # With a constant C_D the drag is linear in d (eq. 10): 1000 times the 5 mm drag, exactly as
    # computed, not clamped.
    small_total = json.loads(small.stdout)["models"]["multi"]["total"]
    np.testing.assert_allclose(data["models"]["multi"]["total"], 1000.0 * np.array(small_total), rtol=1e-12)


def test_strict_turns_warnings_into_exit_2(tmp_path: Path) -> None:
    path = write(tmp_path, BIG)
    result = run("evaluate", path, "--strict", "--json")
    assert result.exit_code == 2
    assert json.loads(result.stdout)["warnings"]  # the output is complete
    assert "--strict" in result.stderr.splitlines()[-1]
    assert run("evaluate", write(tmp_path, GOOD, "g.toml"), "--strict").exit_code == 0


def test_check_convergence_validate_warn_alike(tmp_path: Path) -> None:
    path = write(tmp_path, BIG)
    expected = "diameter 5 m is above 0.1 m (millimetres given as metres?)"
    check = run("check", path, "--json")
    assert check.exit_code == 0 and json.loads(check.stdout)["warnings"] == [expected]
    assert run("check", path, "--strict").exit_code == 2
    conv = run("convergence", path, "--sweep", "1,2,4", "--json")
    assert conv.exit_code == 0 and json.loads(conv.stdout)["warnings"] == [expected]
    assert run("convergence", path, "--sweep", "1,2,4", "--strict").exit_code == 2
    val = run("validate", path, "--json")
    assert val.exit_code == 0 and json.loads(val.stdout)["results"][0]["warnings"] == [expected]
    assert run("validate", path, "--strict").exit_code == 2
    for result in (check, conv, val):
        assert [w.split(": ", 2)[2] for w in warnings_of(result)] == [expected]


def test_reynolds_range_reported_by_every_command(tmp_path: Path) -> None:
    # White's correlation is valid up to Re = 1e5; a 0.2 m tether at 30 m/s has Re ~ 4e5.
    text = REYNOLDS.replace("diameter = 0.005", "diameter = 0.2")
    path = write(tmp_path, text)
    expect = "Re outside the range of 'white'"
    ev = run("evaluate", path, "--json")
    assert any(expect in w for w in json.loads(ev.stdout)["warnings"])
    assert any("'quarter' (estimate)" in w for w in json.loads(ev.stdout)["warnings"])
    for args in (["check", path, "--json"], ["convergence", path, "--sweep", "1,2", "--json"]):
        result = run(*args)
        assert any(expect in w for w in json.loads(result.stdout)["warnings"]), args
    val = run("validate", path, "--json")
    assert any(expect in w for w in json.loads(val.stdout)["results"][0]["warnings"])


def _states_file(path: Path, m: int = 40) -> None:
    rng = np.random.default_rng(3)
    qu = rng.uniform(50, 150, (m, 3))
    qu[:4, 2] = -1.0  # four states with the upper node below the ground
    vu = rng.uniform(-30, 30, (m, 3))
    with h5py.File(path, "w") as f:
        f["states/q_upper"] = qu
        f["states/q_lower"] = np.zeros((m, 3))
        f["states/dq_upper"] = vu
        f["states/dq_lower"] = np.zeros((m, 3))


def test_batch_warns_and_strict(tmp_path: Path) -> None:
    states = tmp_path / "s.h5"
    _states_file(states)
    template = write(tmp_path, '[segment]\ndiameter = 0.005\n[wind]\nprofile = "power"\nspeed = 10.0\n')
    result = run("batch", str(states), "--case", template, "--out", str(tmp_path / "r.h5"), "-q")
    assert result.exit_code == 0, result.output
    (line,) = warnings_of(result)
    assert "node height -1 m is below the ground (z < 0) in 4 of 40 states" in line
    strict = run("batch", str(states), "--case", template, "--out", str(tmp_path / "r2.h5"), "-q", "--strict")
    assert strict.exit_code == 2 and (tmp_path / "r2.h5").exists()  # complete output, exit 2


def test_batch_template_with_diameter_only(tmp_path: Path) -> None:
    # The promise of the batch issue: [segment] may hold the diameter alone.
    states = tmp_path / "s.h5"
    _states_file(states)
    only = write(tmp_path, '[segment]\ndiameter = 0.005\n[wind]\nprofile = "power"\nspeed = 10.0\n', "t.toml")
    full = write(
        tmp_path,
        GOOD.replace("[drag]\ncd = 1.0\n[air]\ndensity = 1.225\n", "").replace(
            "[models]\nelements = 8\n", ""
        ),
        "f.toml",
    )
    a = run("batch", str(states), "--case", only, "--out", str(tmp_path / "a.h5"), "-q")
    b = run("batch", str(states), "--case", full, "--out", str(tmp_path / "b.h5"), "-q")
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(tmp_path / "b.h5") as fb:
        # The same diameter from either template: the same numbers.
        np.testing.assert_array_equal(fa["results/multi/total"][:], fb["results/multi/total"][:])
    assert load_case(only, require_segment=False).diameter == 0.005
    with pytest.raises(InputError, match=r"\[segment.upper\]: missing"):
        load_case(only)  # evaluate still needs the nodes


def test_trajectory_warnings_and_strict(tmp_path: Path) -> None:
    good = run("trajectory", str(EXPORT), "--case", str(TEMPLATE), "--json")
    assert good.exit_code == 0 and json.loads(good.stdout)["warnings"] == []
    text = TEMPLATE.read_text().replace("cd = 1.0", "cd = 12.0")
    bad = write(tmp_path, text)
    result = run("trajectory", str(EXPORT), "--case", bad, "--json")
    assert result.exit_code == 0
    warnings = json.loads(result.stdout)["warnings"]
    assert warnings and all("C_D 12 is above 3" in w and w.startswith("segment ") for w in warnings)
    assert run("trajectory", str(EXPORT), "--case", bad, "--strict").exit_code == 2


# -- validate ---------------------------------------------------------------------------------------


def test_validate_says_only_built_in_checks_ran(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD)
    result = run("validate", path)
    assert f"note: {path}: no [validate] table: ran only the built-in checks" in result.stdout
    data = json.loads(run("validate", path, "--json").stdout)["results"][0]
    assert data["validate_table"] is False and "only the built-in checks" in data["note"]
    with_table = run("validate", str(CASES / "crosswind-main-tether.toml"), "--json")
    assert json.loads(with_table.stdout)["results"][0]["note"] is None


def test_junit_classnames_are_distinct_for_one_name(tmp_path: Path) -> None:
    a = write(tmp_path, GOOD, "a.toml")
    b = write(tmp_path, GOOD.replace("elements = 8", "elements = 4"), "b.toml")
    junit = tmp_path / "r.xml"
    assert run("validate", a, b, "--junit", str(junit)).exit_code == 0
    suites = ET.parse(junit).getroot().findall("testsuite")
    classnames = [{t.get("classname") for t in s.findall("testcase")} for s in suites]
    assert classnames == [{a}, {b}]


# -- the Python API -----------------------------------------------------------------------------------


def test_load_case_from_path_string_and_dict() -> None:
    import tomllib

    path = CASES / "crosswind-main-tether.toml"
    text = path.read_text()
    from_file, from_text = load_case(path), load_case(text)
    from_dict = load_case(tomllib.loads(text))
    for case in (from_text, from_dict):
        assert case.name == from_file.name and case.n_elements == from_file.n_elements
        np.testing.assert_array_equal(case.states.upper_position, from_file.states.upper_position)
    assert from_text.path == "<string>" and from_dict.path == "<dict>"
    with pytest.raises(
        InputError, match=r"^<string>: \[segment\] diamter: unknown key; did you mean 'diameter'\?"
    ):
        load_case(GOOD.replace("diameter =", "diamter ="))
    with pytest.raises(InputError, match="invalid TOML"):
        load_case("a = = 1")
    with pytest.raises(InputError, match="file not found"):
        load_case("no-such-case.toml")


def test_api_page_is_a_working_session(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # docs/api.md shows a session with its outputs; they are what the code prints today. It runs
    # in a folder of its own (its cases/ the repository's), so that its out/api/ is not shared.
    import doctest

    monkeypatch.chdir(tmp_path)
    (tmp_path / "cases").symlink_to(ROOT / "cases")
    (tmp_path / "out" / "api").mkdir(parents=True)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    failed, tried = doctest.testfile(str(ROOT / "docs" / "api.md"), module_relative=False, optionflags=flags)
    assert tried > 15 and failed == 0


def test_readme_links_the_api_page() -> None:
    assert "docs/api.md" in (ROOT / "README.md").read_text()


def test_tutorial_misspelt_case() -> None:
    line = one_error_line(run("evaluate", str(ROOT / "tests" / "data" / "misspelt.toml")))
    assert line.endswith("[segment] diamter: unknown key; did you mean 'diameter'?")


def test_misspelt_table_is_reported_before_other_errors(tmp_path: Path) -> None:
    # [modles] holds the rule; the wind error would come first in reading order.
    text = GOOD.replace("[models]", "[modles]").replace("speed = 10.0", "speed = -1.0")
    line = one_error_line(run("evaluate", write(tmp_path, text)))
    assert "[modles]: unknown table; did you mean 'models'?" in line


def test_top_level_keys_are_those_read() -> None:
    # TOP_LEVEL, which finds misspelt tables first, names every table a case file may hold.
    from tetherdrag_cli.io.case import TOP_LEVEL

    text = (ROOT / "docs" / "case-format.md").read_text()
    for key in TOP_LEVEL[2:]:
        assert f"## `[{key}]`" in text, key


def test_template_misspelt_node(tmp_path: Path) -> None:
    text = '[segment]\ndiameter = 0.005\nuper = { position = [0.0, 0.0, 1.0] }\n[wind]\nprofile = "uniform"\nspeed = 1.0\n'
    with pytest.raises(InputError, match=r"\[segment.uper\]: unknown table; did you mean 'upper'\?"):
        load_case(write(tmp_path, text), require_segment=False)


def test_real_console_script_usage_error_is_one_line() -> None:
    import subprocess
    import sys

    script = Path(sys.executable).parent / "tetherdrag"
    proc = subprocess.run(
        [str(script), "evaluate", "--elemnts", "3", "x.toml"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [
        "Error: No such option '--elemnts'. Did you mean '--elements'? (see 'tetherdrag evaluate --help')"
    ]


def test_batch_reports_reynolds_like_evaluate(tmp_path: Path) -> None:
    # The same template through evaluate (its one segment) and batch (a file holding that segment
    # twice): the same Reynolds-range lines, batch's with "in 2 of 2 states".
    text = REYNOLDS.replace("diameter = 0.005", "diameter = 0.2")
    template = write(tmp_path, text)
    case = load_case(template)
    with h5py.File(tmp_path / "s.h5", "w") as f:
        for key, value in (
            ("q_upper", case.states.upper_position),
            ("q_lower", case.states.lower_position),
            ("dq_upper", case.states.upper_velocity),
            ("dq_lower", case.states.lower_velocity),
        ):
            f[f"states/{key}"] = np.repeat(value, 2, axis=0)
    ev = json.loads(run("evaluate", template, "--json").stdout)["warnings"]
    result = run(
        "batch",
        str(tmp_path / "s.h5"),
        "--case",
        template,
        "--out",
        str(tmp_path / "r.h5"),
        "-q",
        "--reference",
    )
    assert result.exit_code == 0, result.output
    lines = [w.split(": ", 2)[2] for w in warnings_of(result)]
    # evaluate says "... (1 of 8 elements, Re = ...)"; batch the same with " in 2 of 2 states"
    # before the parenthesis. Not the 'quarter' estimate: batch does not compute it.
    expected = [
        re.sub(r" \((\d+ of \d+ (elements?|sampled))", r" in 2 of 2 states (\1", w, count=1)
        for w in ev
        if "(estimate)" not in w and not w.startswith("diameter")
    ]
    assert len(expected) == 4  # split, single, multi, the reference
    assert lines == [
        "diameter 0.2 m is above 0.1 m in 2 of 2 states (millimetres given as metres?)",
        *expected,
    ]


def test_published_correlation_is_not_a_cd_warning() -> None:
    # White's C_D is 11 at Re = 1 (its formula, 1 + 10 / Re^(2/3)): physical at low Re, and the
    # Reynolds-range check speaks for it; the C_D rule is for numbers the user wrote.
    from tetherdrag_cli.physics.drag_coefficient import White

    assert float(White()(1.0)) == pytest.approx(11.0, rel=1e-12)
    env = Environment(UniformWind(1e-4), UniformAir(), White())
    assert find_implausible(_segment(), env) == []

"""The command line: output, JSON contract, and every class of bad input (exit 2, one line)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from conftest import CASES, ROOT, run, run_process, write

from tetherdrag_cli.commands.options import rule_names
from tetherdrag_cli.physics.split import SPLIT_RULES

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


def test_rule_names_match_the_registry() -> None:
    # The command line keeps no list of its own: --rule's choices are the registry's.
    assert rule_names() == tuple(SPLIT_RULES)
    assert set(rule_names()) == {"equivalent", "document", "lever", "half", "awebox-equivalent"}


def test_evaluate_table() -> None:
    result = run("evaluate", str(CASES / "note-worked-example.toml"))
    assert result.exit_code == 0, result.output
    out = result.stdout
    for word in ("reference", "split", "single", "multi", "total drag D [N]", "moment tau [N m]"):
        assert word in out
    # The note's numbers appear in the table: 16, 21 and 64/3 = 21.33333.
    assert "1.600000e+01" in out and "2.100000e+01" in out and "2.133333e+01" in out


def _check_vector(v) -> None:
    assert isinstance(v, list) and len(v) == 3 and all(isinstance(x, float) for x in v)


def test_evaluate_json_contract() -> None:
    result = run("evaluate", str(CASES / "crosswind-main-tether.toml"), "--json")
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    assert data["case"] == "crosswind-main-tether"
    # |q_u - q_l| of the case's positions (awebox's own tether-length state x_l_t_0 differs by
    # 7e-7 m, its constraint tolerance, so the length is recomputed here)
    expected = math.hypot(141.57723464027796, -32.64927298393345, 57.409477714194125)
    assert data["length"] == pytest.approx(expected, rel=1e-14)
    assert set(data["models"]) == {"split", "single", "multi"}
    assert data["models"]["split"]["n_elements"] == 1
    assert data["models"]["single"]["n_elements"] == 1
    assert data["models"]["multi"]["n_elements"] == 5
    for model in data["models"].values():
        for key in ("total", "moment", "upper", "lower"):
            _check_vector(model[key])
        assert set(model["error"]) == {"total", "upper", "lower", "moment"}
        assert all(isinstance(e, float) and e >= 0 for e in model["error"].values())
    ref = data["reference"]
    for key in ("total", "moment", "upper", "lower"):
        _check_vector(ref[key])
    assert ref["error_estimate"] < 1e-12 and ref["converged"] is True
    # errors in the JSON are the normalised differences of its own vectors
    multi = data["models"]["multi"]
    d = math.dist(multi["upper"], ref["upper"]) / math.hypot(*ref["total"])
    assert multi["error"]["upper"] == pytest.approx(d, rel=1e-9)


def test_evaluate_several_cases_and_elements_override() -> None:
    paths = [str(p) for p in sorted(CASES.glob("*.toml"))]
    result = run("evaluate", *paths, "--json", "--elements", "16")
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    assert isinstance(data, list) and len(data) == len(paths) >= 4
    assert all(d["models"]["multi"]["n_elements"] == 16 for d in data)


def test_multi_converges_with_elements() -> None:
    # Midpoint rule: the error of 'multi' falls about 4x per doubling of N_E on a smooth case.
    path = str(CASES / "dual-kite-secondary-tether.toml")
    errs = [
        json.loads(run("evaluate", path, "--json", "-n", str(n)).stdout)["models"]["multi"]["error"]["total"]
        for n in (8, 16, 32, 64)
    ]
    ratios = [errs[i] / errs[i + 1] for i in range(3)]
    assert all(3.5 < r < 4.5 for r in ratios), ratios


def test_python_dash_m() -> None:
    proc = run_process("evaluate", CASES / "note-worked-example.toml", "--json", cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["case"] == "note-worked-example"


def test_version() -> None:
    from tetherdrag_cli import __version__

    result = run("--version")
    assert result.exit_code == 0 and __version__ in result.output


BAD = {
    "unknown key": (GOOD.replace("cd = 1.0", "cd = 1.0\ncdd = 2"), "[drag] cdd: unknown key"),
    "unknown top-level key": ("colour = 1\n" + GOOD, "colour: unknown key"),
    "missing table": (GOOD.replace('[wind]\nprofile = "power"\nspeed = 10.0\n', ""), "[wind]: missing"),
    "missing key": (GOOD.replace("diameter = 0.005\n", ""), "[segment] diameter: missing"),
    "missing position": (
        GOOD.replace("position = [0.0, 0.0, 0.0], ", ""),
        "[segment.lower] position: missing",
    ),
    "wrong type": (GOOD.replace("speed = 10.0", 'speed = "fast"'), "[wind] speed: must be a number"),
    "short vector": (
        GOOD.replace("[100.0, 10.0, 150.0]", "[100.0, 10.0]"),
        "[segment.upper] position: must be a vector",
    ),
    "string vector": (
        GOOD.replace("[0.0, 30.0, 0.0]", '["a", 30.0, 0.0]'),
        "[segment.upper] velocity: must be a vector",
    ),
    "nan": (GOOD.replace("density = 1.225", "density = nan"), "[air] density: must be finite"),
    "inf in vector": (
        GOOD.replace("[0.0, 30.0, 0.0]", "[inf, 30.0, 0.0]"),
        "[segment.upper] velocity: must be 3 finite",
    ),
    "diameter": (GOOD.replace("diameter = 0.005", "diameter = 0.0"), "[segment] diameter: must be > 0"),
    "density": (GOOD.replace("density = 1.225", "density = -1.0"), "[air] density: must be > 0"),
    "elements": (GOOD.replace("elements = 8", "elements = 0"), "[models] elements: must be between 1"),
    "elements type": (
        GOOD.replace("elements = 8", "elements = 2.5"),
        "[models] elements: must be an integer",
    ),
    "speed": (GOOD.replace("speed = 10.0", "speed = -3.0"), "[wind] speed: must be >= 0"),
    "roughness": (
        GOOD.replace("speed = 10.0", "speed = 10.0\nroughness = 0.0"),
        "[wind] roughness: must be > 0",
    ),
    "roughness above z_ref": (
        GOOD.replace('"power"', '"log"').replace("speed = 10.0", "speed = 10.0\nroughness = 20.0"),
        "[wind] roughness: must be below reference_height",
    ),
    "zero length": (GOOD.replace("[100.0, 10.0, 150.0]", "[0.0, 0.0, 0.0]"), "zero-length segment"),
    "unknown profile": (GOOD.replace('"power"', '"cubic"'), "[wind] profile: unknown value 'cubic'"),
    "vertical wind": (
        GOOD.replace("speed = 10.0", "speed = 10.0\ndirection = [1.0, 0.0, 0.5]"),
        "must be horizontal",
    ),
    "unknown rule": (
        GOOD.replace("elements = 8", 'elements = 8\nrule = "magic"'),
        "[models] rule: unknown value",
    ),
    "toml syntax": (GOOD.replace("cd = 1.0", "cd = = 1.0"), "invalid TOML"),
    "empty file": ("   \n", "file is empty"),
}


@pytest.mark.parametrize("label", sorted(BAD))
def test_bad_input(tmp_path: Path, label: str) -> None:
    text, message = BAD[label]
    path = write(tmp_path, text)
    result = run("evaluate", path, "--json")
    assert result.exit_code == 2, (label, result.output)
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert path in lines[0] and message in lines[0], lines[0]
    assert "Traceback" not in result.stderr


def test_toml_syntax_error_names_the_line(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace("cd = 1.0", "cd = = 1.0"))
    result = run("evaluate", path)
    line = GOOD.splitlines().index("cd = 1.0") + 1
    assert f"line {line}" in result.stderr


def test_missing_file(tmp_path: Path) -> None:
    result = run("evaluate", str(tmp_path / "nope.toml"))
    assert result.exit_code == 2 and "nope.toml: file not found" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_all_cases_validated_before_any_is_computed(tmp_path: Path) -> None:
    good = write(tmp_path, GOOD, "a.toml")
    bad = write(tmp_path, GOOD.replace("cd = 1.0", "cd = -1.0"), "b.toml")
    result = run("evaluate", good, bad)
    assert result.exit_code == 2 and result.stdout == ""
    assert "b.toml: [drag] cd: must be > 0" in result.stderr


def test_good_case_evaluates(tmp_path: Path) -> None:
    result = run("evaluate", write(tmp_path, GOOD), "--json")
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["case"] == "good"

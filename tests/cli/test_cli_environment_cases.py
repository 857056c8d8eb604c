"""``tetherdrag evaluate`` on the environment's case keys: the one-line messages for bad wind
tables, CSV wind files and [air] keys (exit code 2, nothing on stdout), and the warning of a
segment that leaves its wind table, on stderr and in the JSON.

Moved from tests/physics/test_environment.py (issue 21: the CLI tested for the CLI); the models'
numbers and the case reader's values are asked through the library there.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import write as _write

from tetherdrag_cli.cli import cli
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.environment import IsaAir

BASE = """
[segment]
diameter = 0.005
upper = { position = [100.0, 0.0, 150.0], velocity = [0.0, 30.0, 0.0] }
lower = { position = [0.0, 0.0, 0.0] }
"""


def _fails(tmp_path: Path, text: str, message: str) -> None:
    path = _write(tmp_path, text)
    result = CliRunner().invoke(cli, ["evaluate", str(path), "--json"])
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and message in lines[0], lines


CSV_BAD = {
    "missing": (None, "nope.csv: file not found"),
    "header": ("h,u\n0,0\n1,1\n", "row 1: header must be 'height,speed'"),
    "columns": ("height,speed\n0,0\n1,1,2\n", "row 3: expected 2 values"),
    "number": ("# c\nheight,speed\n0,0\n1,abc\n", "row 4: speed: must be a number, got 'abc'"),
    "finite": ("height,speed\n0,0\n1,nan\n", "row 3: speed: must be finite"),
    "monotone": ("height,speed\n0,0\n10,1\n5,2\n", "row 4: heights must be strictly increasing"),
    "negative": ("height,speed\n0,0\n10,-1\n", "row 3: speed: must be >= 0"),
    "short": ("height,speed\n0,0\n", "needs at least 2 rows"),
    "empty": ("# only a comment\n", "no header line"),
}


@pytest.mark.parametrize("label", sorted(CSV_BAD))
def test_csv_errors_name_the_file_and_row(tmp_path: Path, label: str) -> None:
    content, message = CSV_BAD[label]
    name = "nope.csv" if content is None else "w.csv"
    if content is not None:
        (tmp_path / name).write_text(content)
    text = BASE + f'[wind]\nprofile = "table"\nfile = "{name}"\n'
    _fails(tmp_path, text, f"[wind] file: {tmp_path / name}: " if content is None else f"{tmp_path / name}: ")
    _fails(tmp_path, text, message)


WIND_BAD = {
    "not increasing": (
        "heights = [0.0, 10.0, 10.0]\nspeeds = [0.0, 1.0, 2.0]",
        "[wind] heights: must be strictly increasing: entry 3",
    ),
    "lengths": (
        "heights = [0.0, 10.0]\nspeeds = [0.0, 1.0, 2.0]",
        "[wind] speeds: must have one entry per height",
    ),
    "vector lengths": (
        "heights = [0.0, 10.0]\nvelocities = [[0.0, 1.0, 0.0]]",
        "[wind] velocities: must have at least 2",
    ),
    "vector shape": (
        "heights = [0.0, 10.0]\nvelocities = [[0.0, 1.0], [1.0, 1.0]]",
        "[wind] velocities: entry 1: must be a vector of 3",
    ),
    "inf": ("heights = [0.0, inf]\nspeeds = [0.0, 1.0]", "[wind] heights: entry 2: must be finite"),
    "nan speed": ("heights = [0.0, 1.0]\nspeeds = [0.0, nan]", "[wind] speeds: entry 2: must be finite"),
    "negative speed": ("heights = [0.0, 1.0]\nspeeds = [0.0, -1.0]", "[wind] speeds: entry 2: must be >= 0"),
    "one point": ("heights = [0.0]\nspeeds = [1.0]", "[wind] heights: must have at least 2 entries"),
    "strings": ('heights = ["a", "b"]\nspeeds = [0.0, 1.0]', "[wind] heights: must be a list of numbers"),
    "two sources": (
        'heights = [0.0, 1.0]\nspeeds = [0.0, 1.0]\nfile = "x.csv"',
        "exactly one of speeds, velocities or file, got speeds and file",
    ),
    "no source": ("heights = [0.0, 1.0]", "exactly one of speeds, velocities or file"),
    "speed key": (
        "heights = [0.0, 1.0]\nspeeds = [0.0, 1.0]\nspeed = 3.0",
        "[wind] speed: not used by the table profile",
    ),
    "direction with vectors": (
        "heights = [0.0, 1.0]\nvelocities = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]\ndirection = [1.0, 0.0, 0.0]",
        "[wind] direction: not used with velocities",
    ),
}


@pytest.mark.parametrize("label", sorted(WIND_BAD))
def test_bad_table_wind(tmp_path: Path, label: str) -> None:
    keys, message = WIND_BAD[label]
    _fails(tmp_path, BASE + f'[wind]\nprofile = "table"\n{keys}\n', message)


def test_table_keys_rejected_for_parametric_profiles(tmp_path: Path) -> None:
    _fails(
        tmp_path,
        BASE + '[wind]\nprofile = "power"\nspeed = 5.0\nheights = [0.0, 1.0]\n',
        "[wind] heights: used only with profile = 'table'",
    )


def test_isa_case_and_its_errors(tmp_path: Path) -> None:
    case = load_case(
        _write(tmp_path, BASE + '[air]\nmodel = "isa"\n[wind]\nprofile = "uniform"\nspeed = 5.0\n')
    )
    assert isinstance(case.environment.air, IsaAir)
    _fails(
        tmp_path,
        BASE + '[air]\nmodel = "isa"\ndensity = 1.0\n[wind]\nprofile = "uniform"\nspeed = 5.0\n',
        "[air] density: not used by the isa model",
    )
    _fails(
        tmp_path,
        BASE + '[air]\nmodel = "moon"\n[wind]\nprofile = "uniform"\nspeed = 5.0\n',
        "[air] model: unknown value 'moon'",
    )
    _fails(
        tmp_path,
        BASE + '[air]\nviscosity = 0.0\n[wind]\nprofile = "uniform"\nspeed = 5.0\n',
        "[air] viscosity: must be > 0",
    )


def test_evaluate_prints_the_table_warning(tmp_path: Path) -> None:
    # The segment reaches 150 m, the table ends at 100 m: one warning line on stderr, the same
    # text in the JSON's "warnings", and the results all the same.
    text = BASE + '[wind]\nprofile = "table"\nheights = [0.0, 100.0]\nspeeds = [0.0, 10.0]\n'
    path = _write(tmp_path, text)
    result = CliRunner().invoke(cli, ["evaluate", str(path), "--json"])
    assert result.exit_code == 0, result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"warning: {path}: the segment leaves the wind table (0 to 100 m)")
    import json

    data = json.loads(result.stdout)
    assert len(data["warnings"]) == 1 and "above 100 m" in data["warnings"][0]

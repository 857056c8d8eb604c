"""``tetherdrag evaluate`` and ``tetherdrag cd`` on drag-coefficient correlations: the warnings,
JSON and table of out-of-range Reynolds numbers, the messages for bad [drag] keys, and the ``cd``
command's table, JSON document, plot and usage errors.

Moved from tests/physics/test_drag_coefficient.py (issue 21: the CLI tested for the CLI); the
correlations' numbers are asked through the library there.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CASES
from conftest import DRAG_CASE as BASE
from numpy.testing import assert_allclose

from tetherdrag_cli.cli import cli
from tetherdrag_cli.physics.drag_coefficient import AweboxPiecewise


def test_out_of_range_warnings_and_json(tmp_path: Path) -> None:
    text = """
[segment]
diameter = 0.05
upper = { position = [0.0, 0.0, 100.0], velocity = [-100.0, 0.0, 0.0] }
lower = { position = [0.0, 0.0, 0.0] }
[drag]
model = "reynolds"
correlation = "white"
epsilon = 0.0
[wind]
profile = "uniform"
speed = 0.0
[models]
elements = 10
"""
    path = tmp_path / "fast.toml"
    path.write_text(text)
    result = CliRunner().invoke(cli, ["evaluate", str(path), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    block = data["reynolds"]
    assert block["correlation"] == "white" and block["valid"] == [1.0, 2e5]
    assert block["models"]["multi"]["out_of_range"] == 4 and block["models"]["multi"]["points"] == 10
    assert (
        block["models"]["split"]["out_of_range"] == 0 and block["models"]["split"]["out_of_range_min"] is None
    )
    lines = result.stderr.strip().splitlines()
    assert any("'multi': Re outside the range of 'white' (1 to 200000) (4 of 10 elements" in x for x in lines)
    assert any("'quarter' (estimate)" in x for x in lines)
    assert any(x.startswith(f"warning: {path}: the reference: Re leaves") for x in lines)
    assert data["warnings"] == [x.split(": ", 2)[2] for x in lines]
    table = CliRunner().invoke(cli, ["evaluate", str(path)])
    assert "Re ('white', valid 1 to 200000)" in table.stdout and "4 outside" in table.stdout


# --- bad [drag] keys ----------------------------------------------------------------------------


def _case(tmp_path: Path, drag: str):
    path = tmp_path / "c.toml"
    path.write_text(BASE + drag)
    return path


DRAG_BAD = {
    "unknown model": ('model = "magic"', "[drag] model: unknown value 'magic'"),
    "no correlation": ('model = "reynolds"', "[drag] correlation: missing"),
    "unknown correlation": ('model = "reynolds"\ncorrelation = "x"', "[drag] correlation: unknown value 'x'"),
    "cd with reynolds": (
        'model = "reynolds"\ncorrelation = "white"\ncd = 1.2',
        "[drag] cd: not used with model = 'reynolds'",
    ),
    "correlation with constant": (
        'correlation = "white"',
        "[drag] correlation: used only with model = 'reynolds'",
    ),
    "smoothing with white": (
        'model = "reynolds"\ncorrelation = "white"\nsmoothing = 0.1',
        "[drag] smoothing: used only with correlation = 'awebox-piecewise'",
    ),
    "smoothing zero": (
        'model = "reynolds"\ncorrelation = "awebox-piecewise"\nsmoothing = 0.0',
        "[drag] smoothing: must be > 0",
    ),
    "points missing": ('model = "reynolds"\ncorrelation = "table"', "[drag] points: missing"),
    "points short": (
        'model = "reynolds"\ncorrelation = "table"\npoints = [[1e3, 1.0]]',
        "[drag] points: must have at least 2 entries",
    ),
    "points shape": (
        'model = "reynolds"\ncorrelation = "table"\npoints = [[1e3, 1.0], [1e4]]',
        "[drag] points: entry 2: must be a pair [Re, C_D]",
    ),
    "points order": (
        'model = "reynolds"\ncorrelation = "table"\npoints = [[1e4, 1.0], [1e3, 1.1]]',
        "[drag] points: must be strictly increasing",
    ),
    "points positive": (
        'model = "reynolds"\ncorrelation = "table"\npoints = [[0.0, 1.0], [1e3, 1.1]]',
        "[drag] points: entry 1: Re and C_D must be > 0",
    ),
    "points finite": (
        'model = "reynolds"\ncorrelation = "table"\npoints = [[1e3, nan], [1e4, 1.1]]',
        "[drag] points: entry 1: must be finite",
    ),
    "points with white": (
        'model = "reynolds"\ncorrelation = "white"\npoints = [[1e3, 1.0], [1e4, 1.1]]',
        "[drag] points: used only with correlation = 'table'",
    ),
}


@pytest.mark.parametrize("label", sorted(DRAG_BAD))
def test_bad_drag_keys(tmp_path: Path, label: str) -> None:
    keys, message = DRAG_BAD[label]
    path = _case(tmp_path, keys + "\n")
    result = CliRunner().invoke(cli, ["evaluate", str(path), "--json"])
    assert result.exit_code == 2 and result.stdout == ""
    (line,) = result.stderr.strip().splitlines()
    assert str(path) in line and message in line, line


# --- tetherdrag cd -----------------------------------------------------------------------------


def test_cd_table_output() -> None:
    result = CliRunner().invoke(cli, ["cd"])
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "awebox-piecewise (w = 0.1)" in out and "white" in out
    # White at Re = 1e3 is exactly 1.1; at 1e6 it is out of range and marked
    assert "1.1 " in out or "1.1\n" in out or " 1.1 │" in out
    assert "1.001 *" in out
    assert "valid 1 <= Re <= 200000" in out and "Roshko (1961)" in out


def test_cd_json() -> None:
    result = CliRunner().invoke(cli, ["cd", "-c", "white", "--range", "10", "1e6", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    re = data["reynolds"]
    assert_allclose(re, 10 ** (np.arange(2, 13) / 2))
    (white,) = data["correlations"]  # its C_D, range, flags: tests/physics/test_drag_coefficient.py
    assert data["data"] == {}  # White's source gives no points we can cite


def test_cd_json_names_achenbach_for_awebox() -> None:
    data = json.loads(
        CliRunner().invoke(cli, ["cd", "-c", "awebox-piecewise", "--smoothing", "0.02", "--json"]).stdout
    )
    assert data["correlations"][0]["data"] == ["achenbach-1968"]
    assert "Achenbach" in data["data"]["achenbach-1968"]["citation"]
    assert_allclose(data["correlations"][0]["cd"][6], float(AweboxPiecewise(0.02)(1e3)), rtol=1e-15)


def test_cd_plot_and_case(tmp_path: Path) -> None:
    png = tmp_path / "cd.png"
    result = CliRunner().invoke(
        cli, ["cd", "--case", str(CASES / "cd-table-main-tether.toml"), "--plot", str(png)]
    )
    assert result.exit_code == 0, result.output
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "cd-table-main-tether: table" in result.stdout
    assert f"wrote {png}" in result.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-c", "table"], "has no built-in points"),
        (["--range", "100", "10"], "LOW must be below HIGH"),
        (["-c", "nope"], "Invalid value"),
        (["--smoothing", "0"], "--smoothing: 0.0 is not in the range"),  # one line (issue 12)
    ],
)
def test_cd_bad_usage(args: list[str], message: str) -> None:
    result = CliRunner().invoke(cli, ["cd", *args])
    assert result.exit_code == 2 and message in result.output


def test_cd_bad_case_is_one_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["cd", "--case", str(tmp_path / "missing.toml")])
    assert result.exit_code == 2 and "missing.toml: file not found" in result.stderr

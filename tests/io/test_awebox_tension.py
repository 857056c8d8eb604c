"""awebox's tether tension from its multiplier: the convention, checked on the shipped export.

awebox (awebox/awebox) constrains each segment by ``c = 1/2 (|q_u - q_l|^2 - l^2)``
(``mdl/lagr_dyn_dir/holonomics.py``), with ``L = T - V - lambda c`` (``mdl/lagr_dyn_dir/lagr_dyn.py``),
and writes ``tension = lambda * seg_length`` with ``seg_length = |q_node - q_parent|``
(``mdl/dynamics.py``, ``tether_stress_inequality``; ``mdl/aero/tether_dir/tether_aero.py``,
``get_tether_segment_properties``) to its output ``local_performance tether_force{node}{parent}``.
The export holds both the multiplier ``z_lambda10_0`` and that output, computed by awebox itself,
so the convention is checked against awebox's own numbers, read here with the csv module.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run, write

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io.awebox_csv import read_awebox_csv

EXPORT = ROOT / "tests" / "data" / "awebox-single-kite.csv"


def _table(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def _column(header: list[str], body: list[list[str]], name: str) -> list[float]:
    j = header.index(name)
    return [float(row[j]) for row in body]


def test_awebox_tension_is_lambda_times_the_chord_on_the_shipped_export() -> None:
    header, body = _table(EXPORT)
    lam = _column(header, body, "z_lambda10_0")
    q = list(zip(*(_column(header, body, f"x_q10_{k}") for k in range(3)), strict=True))
    l_t = _column(header, body, "x_l_t_0")
    force = _column(header, body, "outputs_local_performance_tether_force10_0")
    chord = [math.sqrt(sum(c * c for c in p)) for p in q]
    expected = [a * b for a, b in zip(lam, chord, strict=True)]
    # awebox's own output against lambda |q|, every row: round-off (measured 3.9e-16).
    worst = max(abs(e - f) / f for e, f in zip(expected, force, strict=True))
    assert worst <= 1e-13
    # The other reading, lambda l_t, is off by up to 5.9e-6 on this export (|q| - l_t up to
    # 0.9 mm where the Baumgarte-stabilised constraint is not met exactly): the check tells them apart.
    other = max(abs(a * b - f) / f for a, b, f in zip(lam, l_t, force, strict=True))
    assert other > 1e-6
    # The exported multiplier is in SI (not scaled): the tension is kN-sized, awebox's stress
    # output agrees (stress * pi d^2 / 4), and lambda > 0 at every row (a taut tether).
    diameter = float(body[0][header.index("theta_diam_t_0")])
    stress = _column(header, body, "outputs_local_performance_tether_stress10_0")
    assert (
        max(abs(s * math.pi * diameter**2 / 4 - f) / f for s, f in zip(stress, force, strict=True)) <= 1e-13
    )
    assert 800.0 < min(force) and max(force) < 7500.0 and min(lam) > 0.0

    # The reader gives the same tension, and the multiplier and reel-out speed as exported.
    traj = read_awebox_csv(EXPORT)
    np.testing.assert_allclose(traj.tensions[1], force, rtol=1e-13, atol=0)
    np.testing.assert_array_equal(traj.multipliers[1], lam)
    assert traj.reel_speed is not None
    np.testing.assert_array_equal(traj.reel_speed, _column(header, body, "x_dl_t_0"))


def _edited(tmp_path: Path, column: str, row: int | None, value: str | None) -> Path:
    """The shipped export with ``column`` set to ``value`` in data row ``row`` (``row`` None:
    the column removed)."""
    header, body = _table(EXPORT)
    j = header.index(column)
    if row is None:
        header = header[:j] + header[j + 1 :]
        body = [r[:j] + r[j + 1 :] for r in body]
    else:
        body[row][j] = str(value)
    path = tmp_path / "export.csv"
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([header, *body])
    return path


@pytest.mark.parametrize(
    ("value", "problem"),
    [("abc", "not a number: 'abc'"), ("", "empty cell"), ("nan", "not finite"), ("1e400", "not finite")],
)
def test_a_malformed_multiplier_is_refused_naming_column_and_row(
    tmp_path: Path, value: str, problem: str
) -> None:
    path = _edited(tmp_path, "z_lambda10_0", 7, value)
    with pytest.raises(InputError) as info:
        read_awebox_csv(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "column z_lambda10_0, row 9" in message and problem in message


def test_a_malformed_multiplier_is_one_line_and_exit_2(tmp_path: Path) -> None:
    path = _edited(tmp_path, "z_lambda10_0", 0, "1.2.3")
    result = run("trajectory", str(path), "--case", str(ROOT / "cases" / "awebox-single-kite.toml"))
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "column z_lambda10_0, row 2" in lines[0] and str(path) in lines[0]
    assert result.stdout == ""


def test_an_export_without_multiplier_reads_without_tension(tmp_path: Path) -> None:
    path = _edited(tmp_path, "z_lambda10_0", None, None)
    traj = read_awebox_csv(path)
    assert traj.tensions == {} and traj.multipliers == {}
    # Without [tether] the trajectory command does not need it.
    result = run("trajectory", str(path), "--case", str(ROOT / "cases" / "awebox-single-kite.toml"), "--json")
    assert result.exit_code == 0, result.stderr


def test_a_slack_tether_is_refused_with_tether(tmp_path: Path) -> None:
    path = _edited(tmp_path, "z_lambda10_0", 30, "-0.5")
    template = (
        ROOT / "cases" / "awebox-single-kite.toml"
    ).read_text() + "\n[tether]\ndensity = 970.0\ntension = 1000.0\n"
    case = write(tmp_path, template)
    result = run("trajectory", str(path), "--case", case)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "column z_lambda10_0, row 32" in lines[0] and "slack" in lines[0]

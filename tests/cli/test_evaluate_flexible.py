"""``evaluate`` on a case with ``[tether]``: the flexible block in the table and in the JSON, a
shape that does not converge (a warning, nulls, ``--strict``), and nothing changed without it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import CASES, run, write
from flexible_standin import not_converged

import tetherdrag_cli.api as api
from tetherdrag_cli.io.case import load_case

CASE = CASES / "flexible-main-tether.toml"
#: The chord of the shipped case: from the ground station to the kite, 300 m at 30 degrees.
CHORD = np.array([259.8076211353316, 0.0, 150.0]) / 300.0
#: The keys of the issue's ``flexible`` block (the issue's "What a user can do").
KEYS = {
    "upper", "lower", "upper_perp", "lower_perp", "tension_upper", "tension_lower", "length", "sag",
    "straight_error", "estimate", "converged",
}  # fmt: skip


def _without_tether(tmp_path: Path) -> str:
    text = CASE.read_text()
    assert "[tether]" in text
    return write(tmp_path, text[: text.index("[tether]")], "flexible-main-tether.toml")


def test_json_flexible_block_keys_units_and_directions() -> None:
    result = run("evaluate", str(CASE), "--json")
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    block = out["flexible"]
    assert set(block) == KEYS and block["converged"] is True
    shape = api.flexible_shape(load_case(str(CASE)))
    for key in ("upper", "lower", "upper_perp", "lower_perp"):  # N, 3-vectors: the library's numbers
        assert len(block[key]) == 3
        np.testing.assert_allclose(block[key], getattr(shape, key)[0], rtol=0, atol=0)
    for node in ("upper", "lower"):
        force, normal = np.array(block[node]), np.array(block[f"{node}_perp"])
        assert abs(normal @ CHORD) < 1e-9 * np.linalg.norm(force)  # normal to the chord
        along = force - normal  # the rest is along the chord: the straight model's free tension
        assert np.linalg.norm(np.cross(along, CHORD)) < 1e-9 * np.linalg.norm(force)
    assert block["tension_upper"] == pytest.approx(3000.0, rel=1e-9)  # [tether] tension, N
    assert block["length"] >= 300.0  # m, at least the chord
    assert 0.0 < block["sag"] < 0.1 * block["length"]  # m, a taut tether's belly
    assert set(block["straight_error"]) == {"upper", "lower"}
    assert block["straight_error"]["upper"] == pytest.approx(float(shape.straight_error_upper[0]), rel=1e-15)
    assert 0.0 < block["straight_error"]["upper"] < 0.1 and 0.0 <= block["estimate"] < 1e-6
    assert out["warnings"] == []


def test_table_shows_the_block_after_the_models() -> None:
    result = run("evaluate", str(CASE))
    assert result.exit_code == 0, result.stderr
    text = result.stdout
    title = "flexible-main-tether: flexible tether (quasi-static, inextensible)"
    assert text.index("total drag D [N]") < text.index(title)  # after the models' table
    block = text[text.index(title) :]
    shape = api.flexible_shape(load_case(str(CASE)))
    assert "force [N]" in block
    for label, field in (
        ("F_u", "upper"),
        ("P F_u", "upper_perp"),
        ("F_l", "lower"),
        ("P F_l", "lower_perp"),
    ):
        row = re.search(r"│ " + re.escape(label) + r"\s*│(.*)", block)
        assert row is not None, block
        numbers = [float(x) for x in row.group(1).replace("│", " ").split()]
        values = getattr(shape, field)[0]
        np.testing.assert_allclose(numbers[:3], values, rtol=6e-6)  # x, y, z to six digits (5 decimals)
        assert numbers[3] == pytest.approx(np.linalg.norm(values), rel=6e-6)
    for label in (
        "tension at the upper node: 3000 N",
        "length L_t:",
        "sag (largest distance from the chord):",
    ):
        assert label in block
    upper = float(shape.straight_error_upper[0])
    assert f"straight-segment error, upper node: {upper:.2e}" in block


def test_nothing_changes_without_a_tether(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plain = _without_tether(tmp_path)
    with_tether = run("evaluate", str(CASE))
    reference = json.loads(run("evaluate", str(CASE), "--json").stdout)
    monkeypatch.setattr(api, "solve_shapes", lambda *a, **k: pytest.fail("solved without [tether]"))
    without = run("evaluate", plain)
    assert without.exit_code == 0 and without.stderr == ""
    tables = {"with": with_tether.stdout, "without": without.stdout}
    # The models' table is the same bytes; the tether adds its block after it, nothing else.
    assert tables["with"].startswith(tables["without"]) and "flexible tether" not in tables["without"]
    added = tables["with"][len(tables["without"]) :]
    assert added.startswith("flexible-main-tether: flexible tether")
    as_json = json.loads(run("evaluate", plain, "--json").stdout)
    assert "flexible" not in as_json
    del reference["flexible"]
    assert {**reference, "path": plain} == as_json


def test_shape_not_converged_warns_gives_nulls_and_fails_strict(monkeypatch: pytest.MonkeyPatch) -> None:
    solve = api.solve_shapes
    reason = "the shooting did not close after 60 iterations"
    monkeypatch.setattr(api, "solve_shapes", lambda *a, **k: not_converged(solve(*a, **k), reason))
    result = run("evaluate", str(CASE), "--json")
    assert result.exit_code == 0
    warning = f"warning: {CASE}: the flexible tether's shape did not converge ({reason}): it gives no results"
    assert result.stderr.strip().splitlines() == [warning]
    out = json.loads(result.stdout)
    block = out["flexible"]
    assert block["converged"] is False and block["reason"] == reason
    assert block["upper"] == block["lower"] == block["upper_perp"] == [None, None, None]
    assert block["tension_upper"] is block["sag"] is block["estimate"] is None
    assert block["straight_error"] == {"upper": None, "lower": None}
    assert any(reason in w for w in out["warnings"])
    table = run("evaluate", str(CASE))
    block_text = table.stdout[table.stdout.index("flexible tether (quasi-static") :]
    assert "did not converge" in block_text and reason in " ".join(block_text.split())
    assert not re.search(r"\d\.\d{6}e[+-]\d\d", block_text)  # no numbers: they are not results
    assert "tension at the upper node" not in block_text
    strict = run("evaluate", str(CASE), "--strict")
    assert strict.exit_code == 2 and "--strict: 1 warning(s)" in strict.stderr

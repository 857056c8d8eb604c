"""``tetherdrag evaluate`` on the drag laws: the quarter estimate in the JSON and the table, and
the messages for bad [drag] law keys.

Moved from tests/physics/test_laws.py (issue 21: the CLI tested for the CLI); the estimate's
numbers are asked through the library there (``test_quarter_of_the_worked_example``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import CASES
from conftest import DRAG_CASE as BASE

from tetherdrag_cli.cli import cli


def test_quarter_in_the_json_and_table() -> None:
    path = str(CASES / "note-worked-example.toml")
    data = json.loads(CliRunner().invoke(cli, ["evaluate", path, "--json"]).stdout)
    q = data["estimates"]["quarter"]
    assert q["kind"] == "estimate" and "/ 4" in q["formula"]
    # its forces and errors, the models and the law: tests/physics/test_laws.py
    out = CliRunner().invoke(cli, ["evaluate", path]).stdout
    assert "quarter (est.)" in out and "is an estimate, not a model of the note" in out


# --- case keys ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("keys", "message"),
    [
        ('law = "magic"', "[drag] law: unknown value 'magic'"),
        ("ct = 0.1", "[drag] ct: used only with law = 'crossflow'"),
        ('law = "crossflow"\nct = -0.1', "[drag] ct: must be >= 0"),
        ('law = "crossflow"\nct = "a"', "[drag] ct: must be a number"),
    ],
)
def test_bad_law_keys(tmp_path: Path, keys: str, message: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(BASE + keys + "\n")
    result = CliRunner().invoke(cli, ["evaluate", str(path), "--json"])
    assert result.exit_code == 2 and result.stdout == ""
    (line,) = result.stderr.strip().splitlines()
    assert str(path) in line and message in line, line

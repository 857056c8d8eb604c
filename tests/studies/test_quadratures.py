"""The comparison of quadrature rules: convergence --quadrature A,B,... and trajectory --quadrature.

Oracles: the note's worked example in closed form (f = 64 phi^2: the midpoint rule's largest
error is the upper node's 3/(8 N^2), so 1e-2 needs N = 7; Gauss with 2 nodes is exact), and
the rows of the comparison itself for the consistency of 'cheapest'.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CASES

from tetherdrag_cli.cli import cli
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.studies.quadratures import compare_quadratures


def test_worked_example_closed_form() -> None:
    case = load_case(CASES / "note-worked-example.toml")
    c = compare_quadratures(
        case.states,
        case.environment,
        ("midpoint", "trapezoid", "gauss"),
        range(1, 12),
        epsilon=0.0,
        tolerances=[1e-2, 1e-3],
    )
    n = c.studies["midpoint"].sweep.n_elements
    # midpoint: D = 64/3 - 16/(3 N^2), M1 = 16 - 8/N^2 (sums of phi_e^2 and phi_e^3), so the
    # errors / (64/3) are 1/(4N^2) (total, moment), 3/(8N^2) (upper), 1/(8N^2) (lower)
    np.testing.assert_allclose(c.worst_error("midpoint"), 3 / (8 * n**2), rtol=1e-12)
    assert c.needed("midpoint", 1e-2).n_elements == 7  # 3/(8 N^2) <= 1e-2  <=>  N >= 6.12
    assert (c.cheapest[0].quadrature, c.cheapest[0].n_elements, c.cheapest[0].evaluations) == ("gauss", 2, 2)
    # trapezoid: N + 1 evaluations; D = 64/3 + 32/(3 N^2): twice the midpoint's error of the total
    np.testing.assert_allclose(c.studies["trapezoid"].sweep.error["total"], 1 / (2 * n**2), rtol=1e-12)
    np.testing.assert_array_equal(c.evaluations("trapezoid"), n + 1)


def test_convergence_command_compares_rules(tmp_path) -> None:
    plot = tmp_path / "q.png"
    args = [
        "convergence",
        str(CASES / "crosswind-main-tether.toml"),
        "-q",
        "midpoint,trapezoid,gauss,graded",
        "-t",
        "1e-3,1e-5",
        "-n",
        "1,2,3,4,6,8,12,16,32,64",
        "--json",
        "--plot",
        str(plot),
    ]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert set(out["quadratures"]) == {"midpoint", "trapezoid", "gauss", "graded"}
    for name, entry in out["quadratures"].items():
        assert {"rows", "observed_order", "elements_needed"} <= set(entry)
        assert entry["quadrature"] == name
        for row in entry["rows"]:
            assert row["evaluations"] == row["n_elements"] + (name == "trapezoid")
    for key, cheap in out["cheapest"].items():
        tol = float(key)
        # the named rule meets the tolerance there, and no row of any rule with fewer
        # evaluations does (every quantity's error, as 'elements needed')
        rows = {q: e["rows"] for q, e in out["quadratures"].items()}
        worst = {q: [max(r["error"].values()) for r in rs] for q, rs in rows.items()}
        pick = rows[cheap["quadrature"]]
        i = [r["n_elements"] for r in pick].index(cheap["n_elements"])
        assert worst[cheap["quadrature"]][i] <= tol
        for q in rows:
            for r, w in zip(rows[q], worst[q], strict=True):
                if r["evaluations"] < cheap["evaluations"]:
                    assert w > tol, (key, q, r["n_elements"])
        assert "midpoint" in cheap
    # graded beats the midpoint by more than an order of magnitude in evaluations at 1e-5
    assert out["cheapest"]["1e-5"]["evaluations"] * 10 < out["cheapest"]["1e-5"]["midpoint"]["evaluations"]
    assert plot.stat().st_size > 10_000


def test_convergence_with_one_rule_is_the_ordinary_study() -> None:
    result = CliRunner().invoke(
        cli, ["convergence", str(CASES / "note-worked-example.toml"), "-q", "gauss", "-n", "1,2,4", "--json"]
    )
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["quadrature"] == "gauss"
    assert out["rows"][1]["error"]["total"] < 1e-14  # two Gauss nodes integrate 64 phi^2 exactly


@pytest.mark.parametrize("bad", ["midpoint,simpson", "gauss,gauss", ""])
def test_bad_quadrature_lists(bad: str) -> None:
    result = CliRunner().invoke(cli, ["convergence", str(CASES / "note-worked-example.toml"), "-q", bad])
    assert result.exit_code == 2 and "--quadrature" in result.output


def test_trajectory_cheapest_fixed_rule() -> None:
    args = [
        "trajectory",
        "tests/data/awebox-single-kite.csv",
        "--case",
        str(CASES / "awebox-single-kite.toml"),
        "-q",
        "midpoint,gauss,graded",
        "--tolerance",
        "1e-2,1e-4",
        "--sweep",
        "1,2,3,4,6,8,16",
        "--json",
    ]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    (segment,) = out["quadratures"].values()
    ns = segment["n_elements"]
    for key, cheap in segment["cheapest"].items():
        tol = float(key)
        rule = segment["rules"][cheap["quadrature"]]
        i = ns.index(cheap["n_elements"])
        assert max(rule["max_error"][q][i] for q in ("upper", "lower", "total")) <= tol
        assert cheap["evaluations"] <= (cheap["midpoint"]["n_elements"] or 10**9)

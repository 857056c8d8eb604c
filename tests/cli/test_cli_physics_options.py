"""The quadrature rule through the command line: the case key ``[models] quadrature`` and the
option ``-q/--quadrature`` of ``evaluate``, ``check``, ``validate`` and ``batch``, and the
messages for a rule that does not exist.

Moved from tests/physics/test_quadrature.py (issue 21: the CLI tested for the CLI); the rules'
numbers are asked through the library there.
"""

from __future__ import annotations

import numpy as np
from click.testing import CliRunner
from conftest import CASES

from tetherdrag_cli.cli import cli
from tetherdrag_cli.commands.cd import correlation_names
from tetherdrag_cli.commands.options import quadrature_names
from tetherdrag_cli.physics.drag_coefficient import CORRELATIONS
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.quadrature import QUADRATURES
from tetherdrag_cli.physics.segment import SegmentStates


def test_case_key_and_option(tmp_path) -> None:
    text = (
        (CASES / "crosswind-main-tether.toml")
        .read_text()
        .replace("elements = 5", 'elements = 8\nquadrature = "graded"')
    )
    path = tmp_path / "graded.toml"
    path.write_text(text)
    import json

    result = CliRunner().invoke(cli, ["evaluate", str(path), "--json"])
    assert result.exit_code == 0, result.output
    multi = json.loads(result.stdout)["models"]["multi"]
    assert multi["quadrature"] == "graded" and multi["evaluations"] == 8
    result = CliRunner().invoke(cli, ["evaluate", str(path), "--json", "-q", "trapezoid"])
    multi = json.loads(result.stdout)["models"]["multi"]
    assert multi["quadrature"] == "trapezoid" and multi["evaluations"] == 9
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('"graded"', '"simpson"'))
    result = CliRunner().invoke(cli, ["evaluate", str(bad)])
    assert result.exit_code == 2 and "quadrature" in result.output and "simpson" in result.output
    result = CliRunner().invoke(cli, ["evaluate", str(path), "-q", "simpson"])
    assert result.exit_code == 2 and "--quadrature" in result.output
    for command in (["check", str(path), "-q", "gauss"], ["validate", str(path), "-q", "gauss"]):
        result = CliRunner().invoke(cli, command)
        assert result.exit_code in (0, 1), result.output


def test_batch_and_check_take_the_rule(tmp_path) -> None:
    # batch --quadrature: the file says which rule, and its forces are evaluate_states' with it
    import h5py

    from tetherdrag_cli.io.case import load_case

    states = tmp_path / "s.h5"
    assert (
        CliRunner().invoke(cli, ["batch", "--example", str(states), "--states", "200", "-q"]).exit_code == 0
    )
    out = tmp_path / "r.h5"
    case = CASES / "crosswind-main-tether.toml"
    args = [
        "batch",
        str(states),
        "--case",
        str(case),
        "--out",
        str(out),
        "--quadrature",
        "graded",
        "-n",
        "8",
        "-q",
    ]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    template = load_case(case)
    with h5py.File(out) as f:
        assert f.attrs["quadrature"] == "graded"
        assert f["results/multi"].attrs["quadrature"] == "graded"
        assert f["results/multi"].attrs["evaluations"] == 8
        upper = f["results/multi/upper"][:]
    with h5py.File(states) as f:
        g = f["states"]
        diameter = g["diameter"][:] if "diameter" in g else template.states.diameter[0]
        s = SegmentStates.from_arrays(
            g["q_upper"][:], g["q_lower"][:], g["dq_upper"][:], g["dq_lower"][:], diameter
        )
    ev = evaluate_states(
        s,
        template.environment,
        8,
        template.epsilon,
        template.rule,
        models=["multi"],
        reference=False,
        estimates=(),
        quadrature="graded",
    )
    np.testing.assert_allclose(upper, ev.models["multi"].forces.upper, rtol=1e-13, atol=1e-12)
    # check: graded's node forces against its distributed drag, from first principles
    result = CliRunner().invoke(cli, ["check", str(case), "-q", "graded", "-n", "8", "--json"])
    assert result.exit_code == 0, result.output
    import json

    assert json.loads(result.stdout)["quadrature"] == "graded"


def test_names_match_the_registry() -> None:
    # The command line keeps no list of its own: --quadrature's choices are the registry's.
    assert quadrature_names() == tuple(QUADRATURES) == ("midpoint", "trapezoid", "gauss", "graded")


def test_names_of_the_help_are_the_registry() -> None:
    assert set(correlation_names()) == set(CORRELATIONS)

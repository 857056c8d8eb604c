"""``tetherdrag export --format casadi``: the exported function against ``evaluate``.

Oracles: the numpy model (``evaluate_states``, itself checked against the note and the literal
loop) on random states, for every quadrature and split rule, to 1e-12 of |D|; CasADi's
automatic Jacobian against central differences of the numpy model (step 1e-4 of the scale of
each input; truncation error O(h^2), so 1e-6 relative).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CASES

from tetherdrag_cli.cli import cli
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.quadrature import QUADRATURES
from tetherdrag_cli.physics.segment import SegmentStates

RULES = ("equivalent", "lever", "half")


def _numpy_forces(case, q, n, rule, qu, ql, vu, vl):
    s = SegmentStates.from_arrays(qu, ql, vu, vl, float(case.states.diameter[0]))
    ev = evaluate_states(
        s,
        case.environment,
        n,
        case.epsilon,
        rule,
        models=["multi"],
        reference=False,
        estimates=(),
        quadrature=q,
    )
    f = ev.models["multi"].forces
    return f.upper[0], f.lower[0], float(np.linalg.norm(f.total[0]))


def _main_tether_states(rng, count):
    """Kites above the roughness length, lower node on the ground at rest (the case's structure)."""
    for _ in range(count):
        qu = np.array([rng.uniform(50, 300), rng.uniform(-80, 80), rng.uniform(20, 250)])
        yield qu, np.zeros(3), rng.normal(size=3) * 25, np.zeros(3)


def _airborne_states(rng, count):
    for _ in range(count):
        ql = rng.uniform(30, 120, 3)
        qu = ql + np.array([rng.uniform(20, 150), rng.uniform(-60, 60), rng.uniform(10, 150)])
        yield qu, ql, rng.normal(size=3) * 25, rng.normal(size=3) * 5


def _near(case):
    s = case.states

    def states(rng, count):
        for _ in range(count):
            qu = s.upper_position[0] + rng.uniform(-1.0, 1.0, 3)
            yield qu, s.lower_position[0], s.upper_velocity[0] + rng.normal(size=3), s.lower_velocity[0]

    return states


def _assert_same_layout(case, qu, ql, vu, vl) -> None:
    from tetherdrag_cli.physics.quadrature import graded_layout

    a = graded_layout(7, case.states, case.environment)
    b = graded_layout(7, SegmentStates.from_arrays(qu, ql, vu, vl, 0.01), case.environment)
    assert np.array_equal(a.counts, b.counts) and np.array_equal(a.grade_low, b.grade_low)
    assert np.array_equal(np.isnan(a.cut_heights), np.isnan(b.cut_heights))


@pytest.mark.parametrize("quadrature", list(QUADRATURES))
@pytest.mark.parametrize("rule", RULES)
def test_exported_function_equals_evaluate(tmp_path, rng, quadrature: str, rule: str) -> None:
    casadi = pytest.importorskip("casadi")
    normal = tmp_path / "normal-law.toml"  # the crosswind case with SymbolicAWEModel's law
    normal.write_text(
        (CASES / "crosswind-main-tether.toml").read_text().replace("[drag]\n", '[drag]\nlaw = "normal"\n')
    )
    for name, states in (
        (str(normal), _main_tether_states),
        ("crossflow-near-parallel-tether.toml", _main_tether_states),  # crossflow law with ct
        ("note-worked-example.toml", _main_tether_states),  # epsilon = 0
        ("crosswind-main-tether.toml", _main_tether_states),  # log wind, ground node at rest
        ("dual-kite-secondary-tether.toml", _airborne_states),
        ("table-wind-main-tether.toml", _main_tether_states),  # White's C_D(Re)
        ("cd-table-main-tether.toml", _main_tether_states),  # a C_D(Re) table
        ("isa-reynolds-main-tether.toml", _main_tether_states),
    ):
        out = tmp_path / f"{Path(name).name}.{quadrature}.{rule}.casadi"
        result = CliRunner().invoke(
            cli, ["export", str(CASES / name), "--out", str(out), "-q", quadrature, "-n", "7", "--rule", rule]
        )
        assert result.exit_code == 0, result.output
        f = casadi.Function.load(str(out))
        assert f.name_in() == ["q_upper", "q_lower", "dq_upper", "dq_lower"]
        assert f.name_out() == ["F_upper", "F_lower"]
        case = load_case(CASES / name)
        if quadrature == "graded":
            # graded keeps the panel structure of the case's [segment]: states near it (the
            # table wind's heights the segment crosses and the node counts stay the same)
            states = _near(case)
        for qu, ql, vu, vl in states(rng, 5):
            if quadrature == "graded":
                _assert_same_layout(case, qu, ql, vu, vl)
            up, low = (np.array(x).ravel() for x in f(qu, ql, vu, vl))
            ref_up, ref_low, scale = _numpy_forces(case, quadrature, 7, rule, qu, ql, vu, vl)
            assert np.linalg.norm(up - ref_up) <= 1e-12 * scale, (name, quadrature, rule)
            assert np.linalg.norm(low - ref_low) <= 1e-12 * scale, (name, quadrature, rule)


@pytest.mark.parametrize("quadrature", list(QUADRATURES))
def test_jacobian_matches_central_differences(tmp_path, rng, quadrature: str) -> None:
    casadi = pytest.importorskip("casadi")
    name = "crosswind-main-tether.toml"
    out = tmp_path / "drag.casadi"
    result = CliRunner().invoke(
        cli, ["export", str(CASES / name), "--out", str(out), "-q", quadrature, "-n", "6"]
    )
    assert result.exit_code == 0, result.output
    f = casadi.Function.load(str(out))
    x = casadi.SX.sym("x", 12)
    jac = casadi.Function(
        "drag_jacobian", [x], [casadi.jacobian(casadi.vertcat(*f(x[0:3], x[3:6], x[6:9], x[9:12])), x)]
    )
    case = load_case(CASES / name)
    for qu, ql, vu, vl in _main_tether_states(rng, 3):
        point = np.concatenate([qu, ql, vu, vl])
        exact = np.array(jac(point))
        # central differences of the numpy model; the lower node stays at rest on the ground
        # (positions 3..5, velocities 9..11 of the lower node are left out: graded's layout
        # assumes it, and a finite step there would change the layout)
        for j in list(range(3)) + list(range(6, 9)):
            h = 1e-4 * max(1.0, abs(point[j]))
            plus, minus = point.copy(), point.copy()
            plus[j] += h
            minus[j] -= h
            fp = np.concatenate(_numpy_forces(case, quadrature, 6, case.rule, *np.split(plus, 4))[:2])
            fm = np.concatenate(_numpy_forces(case, quadrature, 6, case.rule, *np.split(minus, 4))[:2])
            difference = (fp - fm) / (2 * h)
            scale = np.abs(exact).max()
            np.testing.assert_allclose(exact[:, j], difference, rtol=0, atol=1e-6 * scale)


def test_export_without_casadi_says_how_to_install(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "casadi", None)  # import casadi raises ImportError
    out = tmp_path / "drag.casadi"
    result = CliRunner().invoke(cli, ["export", str(CASES / "crosswind-main-tether.toml"), "--out", str(out)])
    assert result.exit_code == 2
    assert "pip install 'tetherdrag[casadi]'" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not out.exists()


def test_export_bad_input(tmp_path) -> None:
    pytest.importorskip("casadi")
    case = str(CASES / "crosswind-main-tether.toml")
    # (a missing directory of --out is created, as for every output: tests/test_outputs.py)
    for args, words in (
        (["--out", str(tmp_path / "f.casadi"), "--rule", "document"], "document"),
        (["--out", str(tmp_path / "f.casadi"), "--format", "onnx"], "--format"),
        (["--out", str(tmp_path / "f.casadi"), "-q", "simpson"], "--quadrature"),
    ):
        result = CliRunner().invoke(cli, ["export", case, *args])
        assert result.exit_code == 2, result.output
        assert words in result.output and "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


def test_the_file_is_what_casadi_saves(tmp_path) -> None:
    # The oracle: casadi.Function.save itself; export writes the same bytes, made in memory so
    # that a failed write (a full disk) is seen, which CasADi's own writer does not report.
    casadi = pytest.importorskip("casadi")
    from tetherdrag_cli.physics.symbolic import casadi_segment_function
    from tetherdrag_cli.studies.export import casadi_file_bytes

    case = load_case(CASES / "crosswind-main-tether.toml")
    function = casadi_segment_function(
        case.environment,
        float(case.states.diameter[0]),
        case.epsilon,
        "midpoint",
        5,
        "equivalent",
        case.states,
    )
    function.save(str(tmp_path / "saved.casadi"))
    assert casadi_file_bytes(function) == (tmp_path / "saved.casadi").read_bytes()
    out = tmp_path / "exported.casadi"
    result = CliRunner().invoke(cli, ["export", str(CASES / "crosswind-main-tether.toml"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == (tmp_path / "saved.casadi").read_bytes()
    assert casadi.Function.load(str(out)).name() == function.name()

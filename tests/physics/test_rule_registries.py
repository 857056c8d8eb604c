"""A quadrature rule and a split rule defined in this file alone, registered through the public
registries (``QUADRATURES.register``, ``SPLIT_RULES.register``), and asked for by name like the
built-in ones; each fixture unregisters its rule when its test ends.

Oracles: Simpson's composite rule integrates cubics exactly (``int_0^1 phi^p = 1/(p + 1)``,
``p <= 3``) and its error on a smooth integrand is ``-(h^4 / 180) int f''''`` + O(h^6) with
``h = 1/N`` (Euler-Maclaurin), so the error against the adaptive reference falls as ``N^-4``;
the copy of the lever rule must give the built-in 'lever' rule's numbers.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import CASES, run
from numpy.testing import assert_allclose, assert_array_equal

from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics import fast
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.elements import SegmentLoad
from tetherdrag_cli.physics.environment import Environment, PowerWind, UniformAir
from tetherdrag_cli.physics.models import ModelOptions, evaluate_states
from tetherdrag_cli.physics.quadrature import QUADRATURES, QuadratureEntry, QuadratureRule, evaluations
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.physics.split import SPLIT_RULES, SplitEntry
from tetherdrag_cli.studies.checks import check_states

#: A power-law wind, uniform air and a constant C_D: an environment the compiled loop covers.
ENV = Environment(PowerWind(10.0, 10.0, 0.15), UniformAir(1.225), ConstantDragCoefficient(1.0))


def smooth_states() -> SegmentStates:
    """Segments well above the ground, where the power law is analytic, with an apparent
    velocity that never vanishes nor lies along the tether: a smooth drag density."""
    return SegmentStates.from_arrays(
        [[30.0, 0.0, 150.0], [0.0, 40.0, 250.0], [-20.0, 10.0, 120.0]],
        [[0.0, 0.0, 50.0], [0.0, 0.0, 100.0], [10.0, -5.0, 60.0]],
        [[0.0, 20.0, 0.0], [-5.0, 0.0, 10.0], [0.0, -15.0, 3.0]],
        [[0.0, 0.0, 0.0], [0.0, 2.0, 0.0], [1.0, 0.0, 0.0]],
        0.005,
    )


def simpson_rule(n_elements: int) -> QuadratureRule:
    """Simpson's composite rule on ``N`` panels: ``2N + 1`` nodes ``i / (2N)``, weights
    ``h/6 (1, 4, 2, 4, ..., 2, 4, 1)`` with ``h = 1/N``."""
    nodes = np.arange(2 * n_elements + 1) / (2 * n_elements)
    weights = np.full(2 * n_elements + 1, 2.0 / (6 * n_elements))
    weights[1::2] = 4.0 / (6 * n_elements)
    weights[[0, -1]] = 1.0 / (6 * n_elements)
    return QuadratureRule("simpson", n_elements, nodes, weights)


def lever_copy(load: SegmentLoad, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lever rule written again: ``F_u = M1``, ``F_l = D - M1`` [N]."""
    return load.first_moment.copy(), load.total - load.first_moment


@pytest.fixture
def simpson():
    QUADRATURES.register("simpson", QuadratureEntry(simpson_rule, lambda n: 2 * n + 1))
    try:
        yield "simpson"
    finally:
        QUADRATURES.unregister("simpson")
    assert "simpson" not in QUADRATURES


@pytest.fixture
def copied_lever():
    SPLIT_RULES.register("lever-copy", SplitEntry(lever_copy, frozenset({"force", "moment"})))
    try:
        yield "lever-copy"
    finally:
        SPLIT_RULES.unregister("lever-copy")
    assert "lever-copy" not in SPLIT_RULES


def test_a_taken_name_is_refused(simpson: str, copied_lever: str) -> None:
    with pytest.raises(ValueError, match="already registered"):
        QUADRATURES.register("midpoint", QuadratureEntry(simpson_rule))
    with pytest.raises(ValueError, match="already registered"):
        SPLIT_RULES.register("lever", SplitEntry(lever_copy, frozenset({"force"})))
    with pytest.raises(ValueError, match="promises force, moment or axial"):
        SplitEntry(lever_copy, frozenset({"energy"}))
    assert list(QUADRATURES)[-1] == "simpson" and list(SPLIT_RULES)[-1] == "lever-copy"


def test_simpson_integrates_cubics(simpson: str) -> None:
    for n in (1, 2, 5):
        rule = QUADRATURES[simpson](n)
        assert rule.evaluations == evaluations(simpson, n) == 2 * n + 1
        for p in range(4):  # int_0^1 phi^p dphi = 1 / (p + 1), exact up to cubics
            assert rule.weights @ rule.nodes**p == pytest.approx(1.0 / (p + 1), abs=1e-15)


def test_simpson_converges_at_fourth_order(simpson: str) -> None:
    # epsilon = 0: the elements use the reference's exact-norm density, so the error is the
    # rule's alone; the reference at rtol 1e-14 is far below the errors (2e-9 to 3e-8 at N = 16).
    # Observed when written: orders 3.8 to 4.1 from N = 2 to 8, 3.99 to 4.005 from 8 to 16
    states = smooth_states()
    ns = np.array([2, 4, 8, 16])
    errors = []
    for n in ns:
        ev = evaluate_states(
            states, ENV, int(n), 0.0, models=["multi"], estimates=(), rtol=1e-14, quadrature=simpson
        )
        multi = ev.models["multi"]
        assert multi.quadrature == "simpson" and multi.evaluations == 2 * n + 1
        errors.append(multi.error["total"])
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))  # (3 halvings, 3 states)
    assert_allclose(order[-1], 4.0, atol=0.15)
    assert np.all(order > 3.5)


def test_simpson_runs_on_the_numpy_path_and_the_compiled_loop(simpson: str) -> None:
    # The same rule by name through model_forces (compiled loop where numba is there), the
    # numpy path and evaluate_states: the numpy path and evaluate_states are the same code, bit
    # for bit; the compiled loop sums in another order (round-off, as tests/test_fast.py)
    states = smooth_states()
    options = ModelOptions(6, 1e-6, quadrature=simpson)
    ev = evaluate_states(states, ENV, 6, 1e-6, reference=False, estimates=(), quadrature=simpson)
    plain = fast.numpy_forces(states, ENV, options)
    status: list[int] = []
    compiled = fast.model_forces(states, ENV, 6, 1e-6, quadrature=simpson, status=status)
    if fast.kernel_name(ENV) == "numba":
        assert status == [0]  # counted by the compiled loop: it ran
    for name in ("split", "single", "multi"):
        for q in ("total", "moment", "upper", "lower"):
            expected = ev.models[name].forces.get(q)
            assert_array_equal(plain[name].get(q), expected)
            scale = np.abs(ev.models[name].forces.total).max()
            assert_allclose(compiled[name].get(q), expected, rtol=1e-13, atol=1e-13 * scale)
    # the 'multi' of Simpson is not the midpoint rule's with the same N
    midpoint = evaluate_states(states, ENV, 6, 1e-6, reference=False, estimates=())
    assert not np.allclose(midpoint.models["multi"].forces.total, ev.models["multi"].forces.total, rtol=1e-9)


def test_simpson_is_exported_to_casadi(simpson: str) -> None:
    # A rule with fixed nodes needs nothing more to be exported: the CasADi function of one
    # segment gives evaluate_states' 'multi' to round-off
    pytest.importorskip("casadi")
    from tetherdrag_cli.physics.symbolic import casadi_segment_function

    states = smooth_states().take([0])
    function = casadi_segment_function(ENV, 0.005, 1e-6, simpson, 6)
    upper, lower = function(
        states.upper_position[0], states.lower_position[0], states.upper_velocity[0], states.lower_velocity[0]
    )
    ev = evaluate_states(
        states, ENV, 6, 1e-6, models=["multi"], reference=False, estimates=(), quadrature=simpson
    )
    forces = ev.models["multi"].forces
    scale = np.abs(forces.total).max()
    assert_allclose(upper.full().ravel(), forces.upper[0], rtol=1e-13, atol=1e-13 * scale)
    assert_allclose(lower.full().ravel(), forces.lower[0], rtol=1e-13, atol=1e-13 * scale)


def test_a_copy_of_the_lever_rule_gives_the_lever_numbers(copied_lever: str) -> None:
    # Through evaluate_states the copy is the lever rule's code applied to the same D and M1:
    # the same numbers, bit for bit, and the node forces add up to D (to an ulp)
    states = smooth_states()
    copy = evaluate_states(states, ENV, 10, 1e-6, rule=copied_lever, estimates=())
    lever = evaluate_states(states, ENV, 10, 1e-6, rule="lever", estimates=())
    assert copy.rule == copied_lever and copy.models["multi"].rule == copied_lever
    for name in ("single", "multi"):
        for q in ("total", "moment", "upper", "lower"):
            assert_array_equal(copy.models[name].forces.get(q), lever.models[name].forces.get(q))
        forces = copy.models[name].forces
        scale = np.abs(forces.total).max()
        assert_allclose(forces.upper + forces.lower, forces.total, rtol=0, atol=4e-16 * scale)
    assert_array_equal(copy.reference_forces.upper, lever.reference_forces.upper)


def test_a_copy_of_the_lever_rule_in_the_compiled_loop_and_the_checks(copied_lever: str) -> None:
    # It has no fused code: the compiled loop returns D and M1 and the entry is applied to them
    # (status -1: not counted by the loop); the built-in lever is applied by the loop itself
    states = smooth_states()
    status: list[int] = []
    copy = fast.model_forces(states, ENV, 10, 1e-6, rule=copied_lever, status=status)
    lever = fast.model_forces(states, ENV, 10, 1e-6, rule="lever")
    assert status == [-1]
    for name in ("single", "multi"):
        scale = np.abs(lever[name].total).max()
        assert_allclose(copy[name].upper, lever[name].upper, rtol=0, atol=1e-14 * scale)
        assert_allclose(copy[name].lower, lever[name].lower, rtol=0, atol=1e-14 * scale)
    # the check command checks every registered rule by default, against what it promises
    result = check_states(states, ENV, 10, 1e-6)
    assert list(result.rules)[-1] == copied_lever
    check = result.rules[copied_lever]
    assert check.promises == frozenset({"force", "moment"})
    assert [check.status(i) for i in range(len(states))] == ["pass"] * len(states)
    assert_array_equal(check.moment_residual, result.rules["lever"].moment_residual)


def test_the_old_names_are_live_views_of_the_entries(simpson: str, copied_lever: str) -> None:
    # RULE_PROMISES, FRAME_RULES, EXPORT_RULES, POWER_MATCH and STATE_DEPENDENT are read from
    # the entries on every use: a registered rule appears in them with what its entry says
    from tetherdrag_cli.physics.quadrature import STATE_DEPENDENT
    from tetherdrag_cli.physics.split import FRAME_RULES, RULE_PROMISES
    from tetherdrag_cli.physics.symbolic import EXPORT_RULES, UnsupportedExport, casadi_segment_function
    from tetherdrag_cli.studies.checks import POWER_MATCH

    assert RULE_PROMISES[copied_lever] == frozenset({"force", "moment"}) and len(RULE_PROMISES) == 6
    assert POWER_MATCH[copied_lever] == "not stated"
    assert copied_lever not in FRAME_RULES and set(FRAME_RULES) == {"document", "awebox-equivalent"}
    assert list(EXPORT_RULES) == ["equivalent", "lever", "half"] and len(EXPORT_RULES) == 3
    assert list(STATE_DEPENDENT) == ["graded"] and simpson not in STATE_DEPENDENT
    assert repr(FRAME_RULES) == "{'document', 'awebox-equivalent'}" and "simpson" in repr(QUADRATURES)
    assert QUADRATURES[simpson].exportable and not SPLIT_RULES[copied_lever].exportable
    pytest.importorskip("casadi")
    with pytest.raises(
        UnsupportedExport, match="'lever-copy' is not exported; one of equivalent, lever, half$"
    ):
        casadi_segment_function(ENV, 0.005, 1e-6, simpson, 4, rule=copied_lever)
    with pytest.raises(ValueError, match="unknown split rule 'lever-cpy'; known: .*, lever-copy"):
        ModelOptions(4, rule="lever-cpy")


def test_registered_rules_are_command_line_choices(simpson: str, copied_lever: str) -> None:
    # --quadrature and --rule look their names up in the registries: a rule registered after
    # import is accepted, named in the help, and gives the numbers evaluate_states gives.
    case = str(CASES / "crosswind-main-tether.toml")
    result = run(
        "evaluate", case, "--quadrature", simpson, "--rule", copied_lever, "--elements", "4", "--json"
    )
    assert result.exit_code == 0, result.output
    multi = json.loads(result.stdout)["models"]["multi"]
    loaded = load_case(case)
    expected = (
        evaluate_states(
            loaded.states,
            loaded.environment,
            4,
            loaded.epsilon,
            copied_lever,
            quadrature=simpson,
            reference=False,
        )
        .models["multi"]
        .forces
    )
    assert_allclose(multi["upper"], expected.upper[0], rtol=1e-12)
    assert_allclose(multi["lower"], expected.lower[0], rtol=1e-12)
    help_text = run("evaluate", "--help").stdout
    assert simpson in help_text and copied_lever in help_text
    wrong = run("evaluate", case, "--quadrature", "simpsom")
    assert wrong.exit_code == 2 and "simpson" in wrong.stderr

"""Quadrature rules: nodes and weights, the midpoint path bit for bit, exactness, and grading.

Oracles: polynomial moments ``int_0^1 phi^p = 1/(p + 1)``; the trapezoid and midpoint error
constants of a quadratic (``+1/(6 N^2)`` and ``-1/(12 N^2)`` of its second-derivative scale);
closed forms of the drag of a vertical tether at rest in power-law and log winds; the literal
loop of ``tests/independent.py`` for the note's midpoint elements.
The case key and the ``-q`` option of the commands: tests/cli/test_cli_physics_options.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, make_env, random_states
from independent import literal_elements

from tetherdrag_cli.physics.elements import drag_density, element_drag, element_load
from tetherdrag_cli.physics.environment import LogWind, PowerWind, TableWind, UniformWind
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.quadrature import (
    QUADRATURES,
    gauss_rule,
    graded_rule,
    midpoint_rule,
    quadrature_rule,
    trapezoid_rule,
)
from tetherdrag_cli.physics.segment import SegmentStates


@pytest.mark.parametrize("n", [1, 2, 3, 7, 10, 33])
def test_fixed_rules_integrate_polynomials(n: int) -> None:
    for rule, degree in ((midpoint_rule(n), 1), (trapezoid_rule(n), 1), (gauss_rule(n), 2 * n - 1)):
        assert rule.weights.sum() == pytest.approx(1.0, abs=1e-15)
        assert np.all(np.diff(rule.nodes) > 0) and rule.nodes[0] >= 0 and rule.nodes[-1] <= 1
        for p in range(degree + 1):
            # int_0^1 phi^p dphi = 1 / (p + 1), exact for these degrees
            assert rule.weights @ rule.nodes**p == pytest.approx(1.0 / (p + 1), abs=1e-14), (rule.name, p)
    assert trapezoid_rule(n).evaluations == n + 1


def test_error_constants_of_a_quadratic() -> None:
    # int phi^2 = 1/3; midpoint: 1/3 - 1/(12 N^2); trapezoid: 1/3 + 1/(6 N^2) (Euler-Maclaurin)
    for n in (1, 2, 5):
        mid, trap = midpoint_rule(n), trapezoid_rule(n)
        assert mid.weights @ mid.nodes**2 == pytest.approx(1 / 3 - 1 / (12 * n * n), abs=1e-15)
        assert trap.weights @ trap.nodes**2 == pytest.approx(1 / 3 + 1 / (6 * n * n), abs=1e-15)


def test_midpoint_path_is_bit_identical(rng) -> None:
    # The generalised path with the midpoint rule against the note's formula written out:
    # D_e = f_eps(phi_e) / N_E with the length smoothing N_E eps (eq. 9 scaled to the segment).
    s = random_states(rng, 50)
    for wind in (UniformWind(8.0), PowerWind(10.0, 10.0, 0.2), LogWind(6.0, 10.0, 0.1)):
        env = make_env(wind)
        for n in (1, 3, 10, 17):
            phi = (np.arange(n) + 0.5) / n
            expected = drag_density(s, phi, env, 1e-6, n * 1e-6) / n
            got = element_drag(s, env, n, 1e-6, midpoint_rule(n))
            assert np.array_equal(got, expected)
            assert np.array_equal(element_drag(s, env, n, 1e-6), expected)
            a, b = element_load(s, env, n, 1e-6), element_load(s, env, n, 1e-6, midpoint_rule(n))
            assert np.array_equal(a.total, b.total) and np.array_equal(a.first_moment, b.first_moment)


def test_midpoint_matches_the_literal_loop() -> None:
    # tests/independent.py: eqs. (1)-(10) one element at a time, no shared code
    qu, ql, vu, vl = [40.0, 5.0, 90.0], [0.0, 0.0, 0.0], [3.0, 25.0, -4.0], [0.0, 0.0, 0.0]
    env = make_env(UniformWind(9.0))
    s = SegmentStates.from_arrays(qu, ql, vu, vl, 0.006)
    _, total, _ = literal_elements(qu, ql, vu, vl, 0.006, 6, lambda z: [9.0, 0.0, 0.0], 1.225, 1.0, 1e-6)
    load = element_load(s, env, 6, 1e-6, quadrature_rule("midpoint", 6))
    np.testing.assert_allclose(load.total[0], total, rtol=1e-13)


def _worked_example() -> tuple[SegmentStates, object]:
    # The note's worked example: f(phi) = 64 phi^2 in units of C_D (rho/2) d L with rho = 2, d = L = 1
    env = make_env(UniformWind(0.0), density=2.0)
    return SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0), env


@pytest.mark.parametrize("n", [1, 2, 4])
def test_rules_on_the_worked_example(n: int) -> None:
    s, env = _worked_example()
    # midpoint 64 (1/3 - 1/(12 N^2)): 16, 20, 21 (the note); trapezoid 64 (1/3 + 1/(6 N^2));
    # Gauss with N >= 2 integrates the quadratic exactly, 64/3; M1 = int 64 phi^3 = 16
    expected = {
        "midpoint": 64 * (1 / 3 - 1 / (12 * n * n)),
        "trapezoid": 64 * (1 / 3 + 1 / (6 * n * n)),
        "gauss": 64 / 3 if n >= 2 else 16.0,
    }
    for name, value in expected.items():
        load = element_load(s, env, n, 0.0, quadrature_rule(name, n, s, env))
        assert load.total[0, 0] == pytest.approx(value, rel=1e-14), name
    load = element_load(s, env, n, 0.0, gauss_rule(n))
    if n >= 2:
        assert load.first_moment[0, 0] == pytest.approx(16.0, rel=1e-14)


def _vertical(length: float) -> SegmentStates:
    return SegmentStates.from_arrays([0, 0, length], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)


@pytest.mark.parametrize("alpha", [0.1, 0.15, 0.3])
def test_graded_is_exact_for_the_power_law_singularity(alpha: float) -> None:
    # Vertical tether at rest from the ground, power-law wind across it:
    # f = C_D (rho/2) d L u_ref^2 (L phi / z_ref)^(2 alpha), D = scale / (1 + 2 alpha),
    # M1 = scale / (2 + 2 alpha). With phi = s^k, k = 2/(1 + 2 alpha), k s^(k-1) f(s^k) is linear
    # in s, so ONE graded node gives D to round-off; plain Gauss is far off at 8.
    length, u = 200.0, 10.0
    env = make_env(PowerWind(u, 10.0, alpha))
    s = _vertical(length)
    scale = 1.0 * 0.5 * 1.225 * 0.01 * length * u * u * (length / 10.0) ** (2 * alpha)
    d_exact, m1_exact = scale / (1 + 2 * alpha), scale / (2 + 2 * alpha)
    one = element_load(s, env, 1, 0.0, graded_rule(1, s, env))
    assert one.total[0, 0] == pytest.approx(d_exact, rel=1e-13)
    # M1's integrand becomes k s^(1 + k) (a non-integer power): not exact, but small at 8 nodes
    # (measured 1.0e-7 relative at alpha = 0.1, smaller for larger alpha)
    eight = element_load(s, env, 8, 0.0, graded_rule(8, s, env))
    assert eight.first_moment[0, 0] == pytest.approx(m1_exact, rel=3e-7)
    plain = element_load(s, env, 8, 0.0, gauss_rule(8))
    assert abs(plain.total[0, 0] / d_exact - 1) > 1e-5


def test_graded_splits_at_the_log_roughness_length() -> None:
    # Log wind, vertical tether at rest from the ground: no drag below z0, and
    # D = C_D (rho/2) d (u_ref / ln(z_ref/z0))^2 int_{z0}^{L} ln(z/z0)^2 dz with
    # int ln(x)^2 dx = x (ln^2 x - 2 ln x + 2).
    length, u, z0 = 150.0, 6.0, 0.1
    env = make_env(LogWind(u, 10.0, z0))
    s = _vertical(length)
    x = length / z0
    integral = z0 * (x * (np.log(x) ** 2 - 2 * np.log(x) + 2) - 2.0)
    d_exact = 0.5 * 1.225 * 0.01 * (u / np.log(10.0 / z0)) ** 2 * integral
    rule = graded_rule(8, s, env)
    assert rule.nodes[0, 0] < z0 / length < rule.nodes[0, 1]  # one node below z0, seven above
    graded = element_load(s, env, 8, 0.0, rule).total[0, 0]
    gauss = element_load(s, env, 8, 0.0, gauss_rule(8)).total[0, 0]
    # measured 6.7e-7 (k = 3 towards z0; plain Gauss 4e-4): the log's branch point at z = 0
    # lies z0 below the panel, so no fixed grading makes this exact
    assert abs(graded / d_exact - 1) < 2e-6
    assert abs(graded / d_exact - 1) < abs(gauss / d_exact - 1) / 100


def test_graded_per_state_nodes_and_table_panels(rng) -> None:
    s = random_states(rng, 20)
    env = make_env(TableWind.from_speeds((0.0, 60.0, 150.0, 400.0), (0.0, 8.0, 10.0, 14.0)))
    rule = graded_rule(12, s, env)
    assert rule.nodes.shape == (20, 12)
    np.testing.assert_allclose(rule.weights.sum(axis=1), 1.0, rtol=1e-14)
    assert np.all(np.diff(rule.nodes, axis=1) > 0)
    # a table is linear between heights: Gauss panels between the crossings integrate each
    # smooth piece; against the adaptive reference at 12 evaluations
    ev = evaluate_states(s, env, 12, 0.0, models=["multi"], estimates=(), quadrature="graded")
    plain = evaluate_states(s, env, 12, 0.0, models=["multi"], estimates=(), quadrature="gauss")
    assert np.median(ev.models["multi"].error["total"]) < np.median(plain.models["multi"].error["total"]) / 10
    # without kinks, graded is plain Gauss
    flat = graded_rule(5, s, make_env(UniformWind(7.0)))
    np.testing.assert_array_equal(flat.nodes, np.broadcast_to(gauss_rule(5).nodes, (20, 5)))


def test_length_smoothing_is_eps_over_weight() -> None:
    assert midpoint_rule(7).length_smoothing(1e-6) == 7e-6
    np.testing.assert_allclose(trapezoid_rule(4).length_smoothing(1e-6), [8e-6, 4e-6, 4e-6, 4e-6, 8e-6])


def test_every_rule_converges(rng) -> None:
    # The error against the reference falls with N for every rule (smooth states, above ground)
    s = random_states(rng, 10)
    env = make_env(PowerWind(10.0, 10.0, 0.15))
    for name in QUADRATURES:
        e = [
            np.max(
                evaluate_states(s, env, n, 0.0, models=["multi"], estimates=(), quadrature=name)
                .models["multi"]
                .error["upper"]
            )
            for n in (2, 8)
        ]
        assert e[1] < e[0] / 10, name


def test_batch_kernel_takes_a_rule(rng, kernel_path: str) -> None:
    # fast.model_forces with a rule other than the midpoint runs the numpy path: the same
    # numbers as evaluate_states with that rule (the midpoint through the compiled loop, whose
    # summation order differs: round-off)
    from tetherdrag_cli.physics.fast import model_forces

    s = random_states(rng, 30, above_ground=False)
    env = make_env(PowerWind(10.0, 10.0, 0.15))
    for name in QUADRATURES:
        rule = quadrature_rule(name, 6, s, env)
        got = model_forces(s, env, 6, 1e-6, models=["multi"], quadrature=rule)["multi"]
        ev = evaluate_states(
            s, env, 6, 1e-6, models=["multi"], reference=False, estimates=(), quadrature=rule
        )
        np.testing.assert_allclose(got.upper, ev.models["multi"].forces.upper, rtol=1e-12, atol=1e-12)


def test_graded_goal_on_varied_states() -> None:
    # The goal of issue 15 on the 32 varied states of benchmarks/quadrature_states.py (main
    # tethers from the ground in power, log and uniform winds, secondary tethers, a reeling
    # ground node, near-parallel tethers): at 8 drag evaluations, graded's upper-node error
    # against the adaptive reference (rtol 1e-14, pinned to mpmath in test_reference.py) has a
    # median <= 1e-7 and is <= 1e-5 on >= 80 % of the states. Measured: 4.3e-8 and 94 %; the
    # midpoint rule's median is 4.1e-3.
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from quadrature_states import SEED, varied_states

    errors = {"midpoint": [], "graded": []}
    for _, s, env in varied_states(np.random.default_rng(SEED)):
        for name in errors:
            ev = evaluate_states(s, env, 8, 1e-6, models=["multi"], rtol=1e-14, estimates=(), quadrature=name)
            errors[name].append(float(ev.models["multi"].error["upper"][0]))
    graded = np.array(errors["graded"])
    assert len(graded) >= 29
    assert np.median(graded) <= 1e-7
    assert np.mean(graded <= 1e-5) >= 0.8
    assert np.median(errors["midpoint"]) > 1e3 * np.median(graded)

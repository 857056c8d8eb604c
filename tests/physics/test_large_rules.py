"""Quadrature rules at the largest N_E the tool accepts: bounded time and memory, exact numbers.

Issue 26, "Hangs": "``evaluate -q gauss -n 20000`` (and ``-n 6000``: a dense eigenproblem) runs
for minutes and ignores Ctrl-C for 18 s; ``-n 1e6`` gauss/graded and ``convergence`` gauss sweeps
to 16384 end in tracebacks (3.2 GB matrices). Bound the rule's cost (Golub-Welsch is O(n^3): use
an O(n) method ...)". The oracles: numpy's ``leggauss`` (Golub-Welsch) where it is accurate
(n <= 100), mpmath's Legendre recurrence in 30 digits at chosen nodes (an independent
evaluation of ``P_n``), monomials integrated exactly, and the one-at-a-time loop the graded
rule's node counts came from.
"""

from __future__ import annotations

import time
import tracemalloc

import mpmath
import numpy as np
import pytest
from conftest import make_env
from scipy.special import jn_zeros

from tetherdrag_cli.physics.environment import LogWind, PowerWind
from tetherdrag_cli.physics.legendre import (
    BESSEL_ZEROS,
    LEGGAUSS_LARGEST,
    central_binomial_ratio,
    gauss_legendre,
    newton_rule,
)
from tetherdrag_cli.physics.quadrature import QUADRATURES, TWO_NODE_PANELS, _panel_counts
from tetherdrag_cli.physics.segment import SegmentStates


def _leggauss01(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def _mp_node(n: int, phi: float) -> tuple[mpmath.mpf, mpmath.mpf]:
    """The node near ``phi`` on [0, 1] and its weight, by Newton on the three-term recurrence
    of ``P_n`` in 30 digits (independent of the method under test)."""

    def legendre(x: mpmath.mpf) -> tuple[mpmath.mpf, mpmath.mpf]:
        p0, p1 = mpmath.mpf(1), x
        for k in range(1, n):
            p0, p1 = p1, ((2 * k + 1) * x * p1 - k * p0) / (k + 1)
        return p1, n * (x * p1 - p0) / (x * x - 1)

    with mpmath.workdps(30):
        x = 2 * mpmath.mpf(phi) - 1
        for _ in range(3):
            p, dp = legendre(x)
            x -= p / dp
        _, dp = legendre(x)
        return (x + 1) / 2, 1 / ((1 - x * x) * dp * dp)


def test_class_gauss_rule_up_to_100_nodes_is_numpys_bit_for_bit() -> None:
    """Issue 26: results unchanged for the n the tests use: up to 100 nodes the Gauss rule is
    numpy's ``leggauss`` mapped to [0, 1], as before, bit for bit."""
    for n in (1, 2, 3, 7, 16, 33, 64, LEGGAUSS_LARGEST):
        nodes, weights = QUADRATURES["gauss"](n).nodes, QUADRATURES["gauss"](n).weights
        old_nodes, old_weights = _leggauss01(n)
        np.testing.assert_array_equal(nodes, old_nodes)
        np.testing.assert_array_equal(weights, old_weights)


def test_class_newton_rule_agrees_with_golub_welsch_where_that_is_accurate() -> None:
    """Issue 26: "use an O(n) method such as Newton on the Legendre recurrence": the method,
    run at every n from 1 to 100, agrees with numpy's ``leggauss`` to 1e-14 (absolute, on
    [0, 1]); above, with the old path as far as that path is accurate (its end weights lose
    digits: 8e-12 relative at n = 100, 8e-9 at 1000)."""
    for n in range(1, LEGGAUSS_LARGEST + 1):
        nodes, weights = newton_rule(n)
        old_nodes, old_weights = _leggauss01(n)
        np.testing.assert_allclose(nodes, old_nodes, rtol=0, atol=1e-14)
        np.testing.assert_allclose(weights, old_weights, rtol=0, atol=1e-14)
    for n, weight_error in ((101, 1e-14), (257, 1e-14), (600, 2e-14)):
        nodes, weights = gauss_legendre(n)
        old_nodes, old_weights = _leggauss01(n)
        np.testing.assert_allclose(nodes, old_nodes, rtol=0, atol=1e-15)
        # the old end weights lose digits with n: at n = 1000 (3.7e-6) they are 3.1e-14 off, 8e-9
        # relative, where the new ones are 1e-16 (mpmath, test below)
        np.testing.assert_allclose(weights, old_weights, rtol=0, atol=weight_error)


@pytest.mark.parametrize("n", [101, 1000, 2049])
def test_class_large_gauss_rule_is_accurate_to_round_off(n: int) -> None:
    """Issue 26: the O(n) rule is not an approximation: its nodes and weights at the ends, at
    the switch between its two evaluations of ``P_n`` (about the 8th node) and in the middle
    agree with a 30-digit Newton iteration on the recurrence to a few ulp (relative)."""
    nodes, weights = gauss_legendre(n)
    for i in (0, 1, 7, 8, 9, n // 3, n // 2, n - 1):
        node, weight = _mp_node(n, float(nodes[i]))
        assert abs(float(nodes[i] / node - 1)) < 1e-15, i
        assert abs(float(weights[i] / weight - 1)) < 3e-15, i


@pytest.mark.parametrize("n", [150, 1001, 20000])
def test_class_large_gauss_rule_is_exact_to_degree_2n_minus_1(n: int) -> None:
    """Issue 26: weights sum to 1 on [0, 1] (2 on [-1, 1]); ``sum w x^d = 1/(d + 1)`` for
    degrees up to ``2n - 1``; the nodes increase inside (0, 1), symmetric about 1/2."""
    nodes, weights = gauss_legendre(n)
    assert abs(weights.sum() - 1.0) < 4e-16
    assert np.all(np.diff(nodes) > 0) and nodes[0] > 0 and nodes[-1] < 1
    np.testing.assert_allclose(nodes + nodes[::-1], 1.0, rtol=0, atol=2e-16)
    np.testing.assert_array_equal(weights, weights[::-1])
    for degree in (1, 2, 7, n, 2 * n - 2, 2 * n - 1):
        assert weights @ nodes**degree == pytest.approx(1.0 / (degree + 1), rel=2e-14)


def test_class_gauss_rule_of_a_million_nodes_is_fast_and_small() -> None:
    """Issue 26: "``-n 1e6`` gauss/graded ... end in tracebacks (3.2 GB matrices)": the rule of
    a million nodes (the largest N_E) takes about a second and under 200 MB (O(n): 16 MB are
    the nodes and weights), 20,000 nodes a fraction of a second."""
    for n, seconds in ((20_000, 5.0), (1_000_000, 20.0), (999_999, 20.0)):
        tracemalloc.start()
        start = time.process_time()
        nodes, weights = newton_rule(n)
        spent = time.process_time() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert spent < seconds and peak < 200 * 2**20, (n, spent, peak)
        assert len(nodes) == n and abs(weights.sum() - 1.0) < 1e-15
        assert weights @ nodes**3 == pytest.approx(0.25, rel=1e-14)


def test_class_rule_constants_are_the_published_ones() -> None:
    """Issue 26: the tables the O(n) rule starts from: the zeros of ``J_0`` (scipy's), and the
    ratios ``g_k = (2k)! / (4^k k!^2)`` of its cosine series, exact below 64 and from the
    Stirling series above (mpmath to 30 digits)."""
    np.testing.assert_allclose(BESSEL_ZEROS, jn_zeros(0, len(BESSEL_ZEROS)), rtol=1e-16)
    k = np.array([0, 1, 2, 10, 63, 64, 65, 100, 1000, 54_321, 999_999, 1_000_000])
    got = central_binomial_ratio(k)
    with mpmath.workdps(30):
        want = [mpmath.gamma(j + 0.5) / (mpmath.sqrt(mpmath.pi) * mpmath.gamma(j + 1)) for j in k]
    for j, g, w in zip(k, got, want, strict=True):
        assert abs(float(g / w - 1)) < 4e-16, j


def _one_at_a_time(lengths: np.ndarray, n: int) -> np.ndarray:
    """The graded rule's node counts as they were computed: one spare node after another to
    the panel with the largest length per node (the oracle of the direct computation)."""
    m = lengths.shape[0]
    present = lengths > 0.0
    least = np.where((n >= TWO_NODE_PANELS) & (2 * present.sum(axis=1) <= n), 2, 1)[:, None]
    count = np.where(present, least, 0).astype(np.int64)
    spare = n - count.sum(axis=1)
    while (spare > 0).any():
        pick = np.argmax(np.where(present, lengths / count.clip(1), -1.0), axis=1)
        give = spare > 0
        count[np.arange(m)[give], pick[give]] += 1
        spare = spare - give
    return count


def test_class_graded_node_counts_are_the_loops_without_n_steps(rng: np.random.Generator) -> None:
    """Issue 26: "``-n 1e6`` gauss/graded ... end in tracebacks": the graded rule spent 13 s
    handing out a million nodes one by one before it failed. The counts come now in a bounded
    number of array steps, equal to the loop's (ties to the lower panel included)."""
    for _ in range(150):
        m, p = int(rng.integers(1, 5)), int(rng.integers(1, 7))
        cuts = rng.random((m, p - 1)) if rng.random() < 0.5 else rng.integers(0, 9, (m, p - 1)) / 8.0
        edges = np.concatenate([np.zeros((m, 1)), np.sort(cuts, axis=1), np.ones((m, 1))], axis=1)
        lengths = np.diff(edges, axis=1)
        lengths[:, 0] = np.where(lengths.sum(axis=1) > 0, lengths[:, 0], 1.0)
        n = int(rng.choice([1, 2, 5, 7, 15, 16, 17, 64, 101, 400]))
        np.testing.assert_array_equal(_panel_counts(lengths, n), _one_at_a_time(lengths, n))
    start = time.process_time()
    counts = _panel_counts(np.array([[0.3, 0.7, 0.0], [1e-9, 0.5, 0.5 - 1e-9]]), 1_000_000)
    assert time.process_time() - start < 2.0
    assert counts.sum(axis=1).tolist() == [1_000_000, 1_000_000]


@pytest.mark.parametrize("wind", [PowerWind(10.0, 10.0, 0.15), LogWind(10.0, 10.0, 0.05)])
def test_class_graded_rule_of_a_million_nodes_is_built_in_bounded_time(wind: object) -> None:
    """Issue 26: every registered rule builds for the largest N_E in bounded time and memory:
    the graded rule of a million nodes on states from the ground (split and graded panels)."""
    states = SegmentStates.from_arrays(
        [[0, 0, 300.0], [0, 0, 100.0]],
        [[0, 0, 0.0], [0, 0, 0.0]],
        [[1, 0, 0.0], [0, 0, 0.0]],
        [0, 0, 0.0],
        0.01,
    )
    start = time.process_time()
    rule = QUADRATURES["graded"](1_000_000, states, make_env(wind))
    assert time.process_time() - start < 20.0
    assert rule.nodes.shape == (2, 1_000_000)
    # non-decreasing: with s^3 grading above z0 the first nodes of that panel, z0 + (s_i)^3 L,
    # s_i ~ 1e-12, are z0 itself in floating point (weights ~1e-35 > 0: harmless)
    assert np.all(np.diff(rule.nodes, axis=1) >= 0) and np.all(rule.weights > 0)
    np.testing.assert_allclose(rule.weights.sum(axis=1), 1.0, rtol=2e-3)

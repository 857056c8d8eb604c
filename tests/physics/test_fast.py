"""The fused kernel (tetherdrag_cli.physics.fast) against the generic path it must reproduce.

The expected values are those of ``models.evaluate_states`` (``elements.element_load`` followed
by the split rules of ``split.SPLIT_RULES``), itself tested against a literal implementation of
the note's equations (test_elements.py) and the note's worked example. A test taking the
``kernel_path`` fixture (conftest.py) runs twice, on the numpy and on the compiled path.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import WINDS, make_env, random_states
from numpy.testing import assert_allclose, assert_array_equal

from tetherdrag_cli.physics import fast
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.environment import Environment, UniformAir, UniformWind
from tetherdrag_cli.physics.models import MODEL_NAMES, QUANTITIES, evaluate_states
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.physics.split import SPLIT_RULES

try:
    import numba  # noqa: F401

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency
    HAVE_NUMBA = False

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")

# Round-off: the kernel does the generic path's arithmetic in the same order, except for sums
# the numpy path may associate differently (einsum) and libm's pow/log against numpy's SIMD
# versions (<= 1 ulp each). Measured worst case 6e-16 relative to |D| (|D| L for the moment);
# 1e-14 leaves room for other machines without hiding a wrong term (which shows at >= 1e-8).
RTOL = 1e-14


def _relative_difference(got: dict, expected, states: SegmentStates) -> float:
    worst = 0.0
    length = states.length[:, None]
    for name, forces in got.items():
        ref = expected.models[name].forces
        scale = np.linalg.norm(ref.total, axis=-1)[:, None]
        for q in QUANTITIES:
            s = scale * length if q == "moment" else scale
            worst = max(worst, float(np.max(np.abs(forces.get(q) - ref.get(q)) / s)))
    return worst


@needs_numba
@pytest.mark.parametrize("wind", sorted(WINDS))
@pytest.mark.parametrize("rule", sorted(SPLIT_RULES))
@pytest.mark.parametrize("n", [1, 3, 10])
def test_compiled_loop_equals_generic_path(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch, wind: str, rule: str, n: int
) -> None:
    monkeypatch.delenv(fast.NO_NUMBA_VARIABLE, raising=False)
    # Below-ground states too: the power law's z <= 0 branch and the log law's clamp at z0.
    states = random_states(rng, 400, above_ground=False)
    env = make_env(WINDS[wind], density=1.1, cd=1.2)
    assert fast.kernel_name(env) == "numba"
    for eps in (1e-6, 1e-3):  # 1e-3: large enough that a wrong smoothing term would show
        got = fast.model_forces(states, env, n, eps, rule)
        expected = evaluate_states(states, env, n, eps, rule, reference=False)
        assert set(got) == set(MODEL_NAMES)
        assert _relative_difference(got, expected, states) <= RTOL


@needs_numba
def test_compiled_loop_many_elements(rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch) -> None:
    # 500 elements: the sums are longer, the order of the additions is still the generic path's
    # (measured 1e-15); 1e-13 allows sqrt(N_E) growth of round-off if numpy associates otherwise.
    monkeypatch.delenv(fast.NO_NUMBA_VARIABLE, raising=False)
    states = random_states(rng, 20)
    env = make_env(WINDS["power"])
    got = fast.model_forces(states, env, 500, 1e-6, "equivalent", ("multi",))
    expected = evaluate_states(states, env, 500, 1e-6, "equivalent", ("multi",), reference=False)
    assert _relative_difference(got, expected, states) <= 1e-13


@pytest.mark.parametrize("rule", sorted(SPLIT_RULES))
def test_numpy_fallback_is_the_generic_path(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch, rule: str
) -> None:
    # With numba disabled, model_forces is evaluate_states in runs of states: bit-identical,
    # including across the runs' boundaries (more states than one run holds).
    monkeypatch.setenv(fast.NO_NUMBA_VARIABLE, "1")
    env = make_env(WINDS["log"])
    assert fast.kernel_name(env) == "numpy"
    n = 10
    states = random_states(rng, 3 * fast.NUMPY_ELEMENT_BUDGET // (n + 1) + 17, above_ground=False)
    got = fast.model_forces(states, env, n, 1e-6, rule, ("multi", "split"))
    expected = evaluate_states(states, env, n, 1e-6, rule, ("multi", "split"), reference=False)
    for name in ("multi", "split"):
        for q in QUANTITIES:
            assert_array_equal(got[name].get(q), expected.models[name].forces.get(q))


@dataclass(frozen=True)
class ShearWind:
    """A wind model the kernel does not know: linear shear."""

    rate: float = 0.05
    kink_heights: tuple[float, ...] = ()

    def velocity(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([self.rate * z, np.zeros_like(z), np.zeros_like(z)], axis=-1)


@dataclass(frozen=True)
class SubclassedWind(UniformWind):
    """A subclass of a known model may behave differently: not covered either."""


def _unsupported_environments() -> dict[str, object]:
    base = make_env(WINDS["power"])
    out: dict[str, object] = {
        "unknown wind": dataclasses.replace(base, wind=ShearWind()),
        "subclassed wind": dataclasses.replace(base, wind=SubclassedWind(8.0)),
    }
    # The environment models the compiled kernel does not cover: ISA air, the crossflow law, C_D(Re).
    from tetherdrag_cli.physics import drag_coefficient, environment, laws

    out["isa air"] = dataclasses.replace(base, air=environment.IsaAir())
    out["crossflow law"] = dataclasses.replace(base, law=laws.CrossflowLaw())
    out["reynolds cd"] = dataclasses.replace(base, drag_coefficient=drag_coefficient.White())
    return out


@pytest.mark.parametrize("label", sorted(_unsupported_environments()))
def test_unsupported_environment_falls_back(rng: np.random.Generator, label: str, kernel_path: str) -> None:
    env = _unsupported_environments()[label]
    assert fast.kernel_parameters(env) is None
    assert fast.kernel_name(env) == "numpy"
    states = random_states(rng, 50)
    got = fast.model_forces(states, env, 4)
    expected = evaluate_states(states, env, 4, reference=False)
    for name in MODEL_NAMES:
        for q in QUANTITIES:
            assert_array_equal(got[name].get(q), expected.models[name].forces.get(q))


def test_zero_apparent_velocity(kernel_path: str) -> None:
    # Everything moves with a uniform wind and eps = 0: u_a = 0, so D = 0 exactly, and no NaN
    # (the generic path's convention, test_elements.py).
    states = SegmentStates.from_arrays([0, 0, 50], [0, 0, 0], [10, 0, 0], [10, 0, 0], 0.01)
    forces = fast.model_forces(states, make_env(UniformWind(10.0)), 5, epsilon=0.0)
    for f in forces.values():
        for q in QUANTITIES:
            assert np.all(f.get(q) == 0.0)


def test_no_numba_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(fast.NO_NUMBA_VARIABLE, "1")
    assert not fast.numba_enabled() and fast.compiled_loop() is None
    monkeypatch.setenv(fast.NO_NUMBA_VARIABLE, "0")
    assert fast.numba_enabled()


def test_bad_arguments(kernel_path: str) -> None:
    states = SegmentStates.from_arrays([0, 0, 50], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)
    env = make_env()
    with pytest.raises(ValueError, match="unknown split rule"):
        fast.model_forces(states, env, 3, rule="magic")
    with pytest.raises(ValueError, match="unknown model"):
        fast.model_forces(states, env, 3, models=("multi", "double"))
    with pytest.raises(ValueError, match="n_elements"):
        fast.model_forces(states, env, 0)


# ---- quadrature rules: the kernel takes nodes and weights ------------------------------------


def _gauss_rule(k: int):
    """Gauss-Legendre on [0, 1] (numpy's leggauss mapped): non-uniform nodes and weights."""
    from tetherdrag_cli.physics.quadrature import QuadratureRule

    x, w = np.polynomial.legendre.leggauss(k)
    return QuadratureRule("gauss", k, (x + 1.0) / 2.0, w / 2.0)


def _graded_rule():
    """An uneven rule (nodes crowded towards the lower node, weights not symmetric)."""
    from tetherdrag_cli.physics.quadrature import QuadratureRule

    nodes = np.array([0.01, 0.05, 0.2, 0.5, 0.9])
    weights = np.array([0.03, 0.07, 0.25, 0.4, 0.25])
    return QuadratureRule("graded", 5, nodes, weights)


@needs_numba
@pytest.mark.parametrize("wind", sorted(WINDS))
@pytest.mark.parametrize("rule", sorted(SPLIT_RULES))
@pytest.mark.parametrize("shape", ["midpoint", "gauss", "graded"])
def test_compiled_and_numpy_paths_agree_for_every_rule_shape(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch, wind: str, rule: str, shape: str
) -> None:
    from tetherdrag_cli.physics.quadrature import midpoint_rule

    quadrature = {"midpoint": midpoint_rule(7), "gauss": _gauss_rule(6), "graded": _graded_rule()}[shape]
    states = random_states(rng, 130, above_ground=False)  # 130: two full blocks and a partial one
    env = make_env(WINDS[wind], density=1.1, cd=1.2)
    for eps in (1e-6, 1e-3):
        monkeypatch.delenv(fast.NO_NUMBA_VARIABLE, raising=False)
        got = fast.model_forces(states, env, 7, eps, rule, quadrature=quadrature)
        monkeypatch.setenv(fast.NO_NUMBA_VARIABLE, "1")
        expected = fast.model_forces(states, env, 7, eps, rule, quadrature=quadrature)
        worst = 0.0
        for name in MODEL_NAMES:
            scale = np.linalg.norm(expected[name].total, axis=-1)[:, None]
            for q in QUANTITIES:
                s = scale * states.length[:, None] if q == "moment" else scale
                worst = max(worst, float(np.max(np.abs(got[name].get(q) - expected[name].get(q)) / s)))
        # round-off, as RTOL above (measured <= 1.2e-15)
        assert worst <= RTOL, (shape, eps, worst)


def test_midpoint_quadrature_is_the_n_elements_path(rng: np.random.Generator, kernel_path: str) -> None:
    # quadrature=None means midpoint_rule(n_elements): the same arrays, bit for bit, on either path.
    from tetherdrag_cli.physics.quadrature import midpoint_rule

    states = random_states(rng, 70)
    env = make_env(WINDS["power"])
    a = fast.model_forces(states, env, 9)
    b = fast.model_forces(states, env, 9, quadrature=midpoint_rule(9))
    for name in MODEL_NAMES:
        for q in QUANTITIES:
            assert_array_equal(a[name].get(q), b[name].get(q))


def test_length_smoothing_is_eps_over_weight(kernel_path: str) -> None:
    # A vertical tether at rest in a vertical uniform wind: t parallel to u_a, so t x u_a = 0 and
    # node i's |u_a|_eps l_perp,i = sqrt(L^2 eps^2 + (eps / w_i)^2 (u^2 + eps^2)) (eqs. 8-9, its
    # length smoothed by eps / w_i). Closed form: D = C_D (rho/2) d u sum_i w_i sqrt(...).
    rule = _graded_rule()
    u, length, d, rho, cd, eps = 7.0, 40.0, 0.01, 1.2, 1.1, 0.05
    env = make_env(UniformWind(u, (0.0, 0.0, 1.0)), density=rho, cd=cd)
    states = SegmentStates.from_arrays([0, 0, 10 + length], [0, 0, 10], [0, 0, 0], [0, 0, 0], d)
    got = fast.model_forces(states, env, 5, eps, "equivalent", ("multi",), quadrature=rule)["multi"]
    w = rule.weights
    expected = (
        cd * rho / 2 * d * u * np.sum(w * np.sqrt(length**2 * eps**2 + (eps / w) ** 2 * (u**2 + eps**2)))
    )
    assert_allclose(got.total[0], [0.0, 0.0, expected], rtol=1e-14, atol=1e-14 * expected)


def test_bad_quadrature_rules(kernel_path: str) -> None:
    from tetherdrag_cli.physics.quadrature import QuadratureRule

    states = SegmentStates.from_arrays([0, 0, 50], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)
    env = make_env()
    bad = {
        "weights must be positive": QuadratureRule("z", 2, np.array([0.2, 0.8]), np.array([1.0, 0.0])),
        "nodes must lie in": QuadratureRule("o", 2, np.array([0.2, 1.5]), np.array([0.5, 0.5])),
        "one length": QuadratureRule("l", 2, np.array([0.2, 0.8]), np.array([1.0])),
    }
    for message, rule in bad.items():
        with pytest.raises(ValueError, match=message):
            fast.model_forces(states, env, 2, quadrature=rule)


def test_vectorised_log_and_exp_match_numpy() -> None:
    # The kernel's own log and exp (written so that they vectorise) against numpy's, over the
    # range of the wind profiles' arguments and beyond: within 2 ulp (measured 1 ulp).
    kernel = pytest.importorskip("tetherdrag_cli.physics.fast_kernel")
    rng = np.random.default_rng(3)
    x = np.concatenate([10.0 ** rng.uniform(-300, 300, 5000), rng.uniform(0.5, 2.0, 5000), [1.0, 2.0, 0.5]])
    out, a, b = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    kernel._log_block(x, out, a, b)
    assert np.max(np.abs(out - np.log(x)) / np.maximum(np.abs(np.log(x)), 1e-300)) <= 4.5e-16
    assert out[-3] == 0.0
    y = rng.uniform(-700, 700, 10000)
    kernel._exp_block(y, out[: y.size], a[: y.size])
    assert np.max(np.abs(out[: y.size] / np.exp(y) - 1.0)) <= 4.5e-16


def test_compiled_loop_counts_the_values_that_are_not_finite(monkeypatch: pytest.MonkeyPatch) -> None:
    # Oracle: numpy's isfinite over the returned arrays. A speed of 1e160 m/s squares to inf
    # (the drag of such a state is not a double); the count decides whether batch checks again.
    env = Environment(UniformWind(10.0), UniformAir(1.225), ConstantDragCoefficient(1.0))
    rng = np.random.default_rng(11)
    m = 130
    upper = rng.normal(size=(m, 3)) + [0.0, 0.0, 100.0]
    velocity = rng.normal(size=(m, 3))
    velocity[[3, 77]] = 1e160
    states = SegmentStates.from_arrays(upper, np.zeros((m, 3)), velocity, np.zeros((m, 3)), 0.003)
    status: list[int] = []
    forces = fast.model_forces(states, env, 5, status=status)
    expected = sum(int(np.count_nonzero(~np.isfinite(f.get(q)))) for f in forces.values() for q in QUANTITIES)
    assert expected > 0 and status == [expected]
    status = []
    fast.model_forces(fast.state_rows(states, 4, 70), env, 5, status=status)
    assert status == [0]
    status = []
    fast.model_forces(states, env, 5, rule="document", status=status)  # a rule applied afterwards
    assert status == [-1]
    monkeypatch.setenv("TETHERDRAG_NO_NUMBA", "1")
    status = []
    fast.model_forces(states, env, 5, status=status)
    assert status == [-1]

"""The predicted orders of convergence (issue 14), checked against the independent integration,
and the N_E answers of ``convergence`` checked against brute force.

Each class of feature of the drag density has its own asymptotic behaviour (derived in
docs/convergence.md). Here the tool's midpoint sums (``element_load``, exact norms) are compared
with the 30-digit integral of tests/independent.py, which shares no code with the package, and
the local slopes of the error are held against the prediction.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from conftest import CASES
from independent import mp_reference
from scipy.optimize import brentq

from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.elements import element_load
from tetherdrag_cli.physics.environment import Environment, TableWind, UniformAir
from tetherdrag_cli.physics.fast import model_forces
from tetherdrag_cli.physics.models import QUANTITIES, node_forces, normalised_errors
from tetherdrag_cli.physics.reference import reference_load
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.studies.asymptotics import predict_order
from tetherdrag_cli.studies.convergence import convergence_case, oscillation_count


def _vec(a: np.ndarray) -> list[float]:
    return [float(x) for x in a]


def _independent_errors(
    states: SegmentStates, env: Environment, speed, direction, ns, points=(), rho=1.225, cd=1.0
) -> np.ndarray:
    """Signed errors ``(D_N - D*) / |D*|`` of the tool's sums against the 30-digit integral, (K, 3)."""
    total, _ = mp_reference(
        _vec(states.upper_position[0]),
        _vec(states.lower_position[0]),
        _vec(states.upper_velocity[0]),
        _vec(states.lower_velocity[0]),
        float(states.diameter[0]),
        speed,
        direction,
        rho,
        cd,
        points,
    )
    ref = np.array(total)
    sums = np.array([element_load(states, env, int(n), 0.0).total[0] for n in ns])
    return (sums - ref) / np.linalg.norm(ref)


def _slope(n1: float, e1: float, n2: float, e2: float) -> float:
    return -math.log(e2 / e1) / math.log(n2 / n1)


def _singular_slope(errors: np.ndarray, n: float) -> float:
    """The order of the singular term: ``g(N) = 4 E(2N) - E(N)`` removes the ``N^-2`` term of the
    signed errors ``E`` at ``N, 2N, 4N`` (rows 0..2), leaving ``C2 N^-p (4 2^-p - 1)``."""
    g1 = np.linalg.norm(4 * errors[1] - errors[0])
    g2 = np.linalg.norm(4 * errors[2] - errors[1])
    return _slope(n, g1, 2 * n, g2)


def _power(alpha: float, u_ref: float = 10.0, z_ref: float = 10.0):
    return lambda z: u_ref * (z / z_ref) ** alpha if z > 0 else mpmath.mpf(0)


def _log(u_ref: float, z_ref: float, z0: float):
    return lambda z: (
        u_ref * mpmath.log(z / z0) / mpmath.log(mpmath.mpf(z_ref) / z0) if z > z0 else mpmath.mpf(0)
    )


# --- the predicted order, class by class -----------------------------------------------------


def test_ground_power_law_at_rest_has_order_one_plus_two_alpha() -> None:
    # The case: f ~ phi^(2 alpha) at the ground node, so the error is
    # C1 N^-2 + C2 N^-(1 + 2 alpha) (Hurwitz zeta, docs/convergence.md).
    case = load_case(str(CASES / "ground-power-main-tether.toml"))
    p = predict_order(case.states, case.environment, case.rule)
    assert p.singular == pytest.approx(1.28) and "ground-power-rest" in p.features
    # The drag at the ground node has a component along the tether (the kite flies across the
    # wind): every quantity sees the singular term.
    assert p.value == dict.fromkeys(QUANTITIES, pytest.approx(1.28))
    e = _independent_errors(case.states, case.environment, _power(0.14), (1, 0, 0), [8, 16, 512, 1024, 2048])
    # With the N^-2 term removed the slope is the singular term's; the next term, N^-(2+alpha),
    # is N^-0.86 smaller relatively (0.3 % at N = 1000), hence 0.02.
    assert _singular_slope(e[2:], 512) == pytest.approx(1.28, abs=0.02)
    # Without the elimination the local slope drifts, from about 2 at N = 8 (C1 >> C2) towards
    # 1.28: no single power law fits the sweep (the complaint).
    assert _slope(8, np.linalg.norm(e[0]), 16, np.linalg.norm(e[1])) > 1.85


def test_ground_power_law_moving_node_has_order_one_plus_alpha() -> None:
    # A ground node that moves (a rail or carousel ground station): u_a(0) = -v_l != 0, so
    # f ~ f0 + c phi^alpha and the singular term is N^-(1 + alpha).
    case = load_case(str(CASES / "ground-power-main-tether.toml"))
    s = case.states
    states = SegmentStates.from_arrays(
        s.upper_position[0], s.lower_position[0], s.upper_velocity[0], [0.0, 4.0, 0.0], float(s.diameter[0])
    )
    p = predict_order(states, case.environment, case.rule)
    assert p.singular == pytest.approx(1.14) and "ground-power-moving" in p.features
    assert p.terms == pytest.approx((1.14, 1.28, 1.42, 1.56, 1.70, 1.84, 1.98))
    e = _independent_errors(
        states, case.environment, _power(0.14), (1, 0, 0), [64, 128, 256, 2048, 4096, 8192]
    )
    # The density expands in powers of u ~ phi^alpha: f0 + c1 phi^alpha + c2 phi^(2 alpha) + ...,
    # so the singular terms N^-(1 + k alpha) are only N^-0.14 apart: with N^-2 removed the slope
    # lies between 1 + alpha and 1 + 2 alpha and falls towards 1 + alpha as N grows.
    coarse, fine = _singular_slope(e[:3], 64), _singular_slope(e[3:], 2048)
    assert 1.14 < fine < coarse < 1.28 + 0.02, (coarse, fine)


def test_upper_node_does_not_see_a_perpendicular_ground_singularity() -> None:
    # Vertical tether at rest: the drag at the ground node is perpendicular to the tether, and
    # the equivalent split's F_u = D_axial/2 + M1_perp has no weight there (docs/convergence.md):
    # the upper node keeps order 2, the others 1 + 2 alpha (cf. test_convergence's Hurwitz test).
    case = load_case(str(CASES / "ground-power-main-tether.toml"))
    states = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    p = predict_order(states, case.environment, "equivalent")
    assert p.value["upper"] == 2.0 and p.value["total"] == p.value["lower"] == pytest.approx(1.28)
    # The lever rule gives F_u = M1: also order 2; 'half' gives F_u = D/2: the singular order.
    assert predict_order(states, case.environment, "lever").value["upper"] == 2.0
    assert predict_order(states, case.environment, "half").value["upper"] == pytest.approx(1.28)


def test_log_wind_node_at_z0_is_order_two_only_beyond_dz_over_z0() -> None:
    # ln(z/z0) is linear near z0 on the height scale z0, i.e. on the scale z0/dz = 1e-3 of phi:
    # coarser elements see ln^2(phi) (local slope near 1), finer ones a smooth one-sided
    # density (order 2).
    case = load_case(str(CASES / "log-node-at-z0.toml"))
    p = predict_order(case.states, case.environment, case.rule)
    assert p.value["total"] == 2.0 and p.preasymptotic and p.asymptotic_from == pytest.approx(1000.0)
    ns = [4, 8, 16384, 32768]
    e = np.linalg.norm(
        _independent_errors(
            case.states, case.environment, _log(5.0, 10.0, 0.1), (1, 0, 0), ns, (1e-4, 1e-3, 1e-2)
        ),
        axis=1,
    )
    assert 0.8 < _slope(4, e[0], 8, e[1]) < 1.6  # pre-asymptotic
    # 16 times dz/z0: the slope has climbed to within 0.06 of 2 (it still carries ln corrections
    # of the elements nearest z0).
    assert 1.94 < _slope(16384, e[2], 32768, e[3]) < 2.05


def _envelope_ratio(errors, ns_a, ns_b) -> float:
    """max N^2 e over window b / max over window a: about 1 for an order-2 envelope."""
    a = max(float(n) ** 2 * e for n, e in zip(ns_a, errors[: len(ns_a)], strict=True))
    b = max(float(n) ** 2 * e for n, e in zip(ns_b, errors[len(ns_a) :], strict=True))
    return b / a


def test_log_wind_z0_inside_is_order_two_with_a_kink() -> None:
    # The wind is zero below z0 and the tether moves there: a kink of f at phi0 = 0.5/99.5,
    # order 2 from N_E >> dz/z0 = 100 on, with an oscillating part.
    case = load_case(str(CASES / "log-node-below-z0.toml"))
    p = predict_order(case.states, case.environment, case.rule)
    assert p.value["total"] == 2.0 and p.oscillating and "log-z0-inside" in p.features
    phi0 = 0.5 / 99.5
    a, b = list(range(1000, 1016)), list(range(4000, 4016))
    e = np.linalg.norm(
        _independent_errors(case.states, case.environment, _log(6.0, 10.0, 1.0), (1, 0, 0), a + b, (phi0,)),
        axis=1,
    )
    # N^2 e is bounded (order 2): its largest value over 16 consecutive N moves by < 20 % when
    # N grows 4x (a lower order would multiply it by 4^(2-p)).
    assert 0.8 < _envelope_ratio(e, a, b) < 1.2
    # (The kink is weak here: the apparent wind at z0 is the tether's own 0.13 m/s, so N^2 e
    # varies by only 0.2 % over those N; the near-parallel case below shows a strong kink.)


def _table_case() -> tuple[SegmentStates, Environment, TableWind]:
    crosswind = load_case(str(CASES / "crosswind-main-tether.toml"))
    wind = TableWind.from_speeds((0.0, 5.0, 12.0, 25.0, 40.0, 80.0), (0.0, 3.0, 5.0, 6.0, 6.5, 7.5))
    env = Environment(wind, UniformAir(1.225), ConstantDragCoefficient(1.0))
    return crosswind.states, env, wind


def test_table_wind_heights_are_kinks_of_order_two() -> None:
    states, env, wind = _table_case()
    p = predict_order(states, env, "equivalent")
    assert p.value["total"] == 2.0 and p.oscillating and "table-height" in p.features
    top = float(states.upper_position[0, 2])
    points = tuple(h / top for h in wind.heights if 0.0 < h < top)

    def speed(z):
        return _interp(z, wind)

    a, b = list(range(500, 516)), list(range(2000, 2016))
    e = np.linalg.norm(_independent_errors(states, env, speed, (1, 0, 0), a + b, points), axis=1)
    assert 0.8 < _envelope_ratio(e, a, b) < 1.2


def _interp(z, wind: TableWind):
    """Piecewise-linear table speed in mpmath (constant beyond the ends), along x."""
    h = [mpmath.mpf(x) for x in wind.heights]
    u = [mpmath.mpf(v[0]) for v in wind.velocities]
    if z <= h[0]:
        return u[0]
    for k in range(len(h) - 1):
        if z <= h[k + 1]:
            return u[k] + (u[k + 1] - u[k]) * (z - h[k]) / (h[k + 1] - h[k])
    return u[-1]


def test_vanishing_apparent_wind_keeps_order_two() -> None:
    # u_a = (10 - 15 phi) e_x: |u_a| u_a has a jump of f'' at phi = 2/3, the element holding it
    # adds only N^-3: one clean power law of order 2, no oscillation.
    case = load_case(str(CASES / "vanishing-apparent-wind.toml"))
    p = predict_order(case.states, case.environment, case.rule)
    assert p.value["total"] == 2.0 and not p.oscillating and "zero-apparent-wind" in p.features
    ns = [256, 512, 1024]
    e = np.linalg.norm(
        _independent_errors(case.states, case.environment, lambda z: mpmath.mpf(10), (1, 0, 0), ns, (2 / 3,)),
        axis=1,
    )
    assert _slope(256, e[0], 512, e[1]) == pytest.approx(2.0, abs=0.03)
    assert _slope(512, e[1], 1024, e[2]) == pytest.approx(2.0, abs=0.03)


def test_parallel_kink_is_order_two_and_oscillates() -> None:
    case = load_case(str(CASES / "near-parallel-tether.toml"))
    p = predict_order(case.states, case.environment, case.rule)
    assert p.value["total"] == 2.0 and p.oscillating and "parallel" in p.features
    s = case.states
    t = s.upper_position[0] - s.lower_position[0]

    def cross_y(phi: float) -> float:  # t x u_a along y: zero where they are parallel
        z = s.lower_position[0, 2] + phi * t[2]
        u = case.environment.wind.velocity(np.array([z]))[0] - phi * s.upper_velocity[0]
        return float(t[2] * u[0] - t[0] * u[2])

    phi_k = brentq(cross_y, 1e-6, 1 - 1e-6)
    a, b = list(range(300, 316)), list(range(1200, 1216))
    e = np.linalg.norm(
        _independent_errors(s, case.environment, _power(0.15, 8.0, 10.0), (1, 0, 0), a + b, (phi_k,)), axis=1
    )
    assert 0.7 < _envelope_ratio(e, a, b) < 1.4
    scaled = np.array(a, dtype=float) ** 2 * e[:16]
    assert scaled.max() / scaled.min() > 2.0  # the kink's place in its element: large swings
    c = convergence_case(case)
    assert c.is_oscillating and max(c.oscillating.values()) >= 2


def test_smooth_drift_is_not_called_oscillating() -> None:
    # The issue: the ground case's local slopes drift from 2 to 1.28; that is not an oscillation.
    c = convergence_case(load_case(str(CASES / "ground-power-main-tether.toml")))
    assert not c.is_oscillating and "not an oscillation" in c.fit.reason
    n = c.sweep.n_elements
    assert oscillation_count(n, c.sweep.error["total"], np.ones(len(n), bool)) == 0


# --- the N_E answers against brute force -----------------------------------------------------


def _brute_errors(case, n_max: int) -> dict[str, np.ndarray]:
    """Errors of 'multi' for every N = 1..n_max against the tool's reference (the numba kernel)."""
    s, env = case.states, case.environment
    ref = node_forces(reference_load(s, env, rtol=1e-14).load, s, case.rule)
    out = {q: np.empty(n_max) for q in (*QUANTITIES, "all")}
    for n in range(1, n_max + 1):
        e = normalised_errors(
            model_forces(s, env, n, case.epsilon, case.rule, ["multi"])["multi"], ref, s.length
        )
        for q in QUANTITIES:
            out[q][n - 1] = float(e[q][0])
        out["all"][n - 1] = max(out[q][n - 1] for q in QUANTITIES)
    return out


SINGULAR_CASES = [
    "ground-power-main-tether",
    "ground-log-main-tether",
    "log-node-below-z0",
    "log-node-at-z0",
    "table-wind-main-tether",
    "vanishing-apparent-wind",
    "near-parallel-tether",
]


@pytest.mark.parametrize("name", SINGULAR_CASES)
def test_answers_are_the_brute_force_smallest_n(name: str) -> None:
    # Brute force: the error at every N from 1 on, against the tool's reference; the answer is
    # the first N whose error is below the tolerance, and 'exceeded again' the first N after it
    # that is above.
    case = load_case(str(CASES / f"{name}.toml"))
    tolerances = [1e-2, 1e-3, 1e-5]
    c = convergence_case(case, tolerances=tolerances)
    n_max = max(e.n_elements or 0 for e in c.needed) + 2
    brute = _brute_errors(case, n_max)
    for e in c.needed:
        assert e.exact and e.n_elements is not None, e
        below = np.flatnonzero(brute["all"] <= e.tolerance)
        assert e.n_elements == int(below[0]) + 1, (e.tolerance, e.n_elements, below[:3] + 1)
        after = np.flatnonzero(brute["all"][e.n_elements :] > e.tolerance)
        if e.exceeded_again_at is not None:
            assert e.exceeded_again_at == int(after[0]) + e.n_elements + 1
        elif after.size:  # checked up to the next sweep point only
            nxt = int(c.sweep.n_elements[np.searchsorted(c.sweep.n_elements, e.n_elements)])
            assert int(after[0]) + e.n_elements + 1 > 2 * nxt


def test_quantity_upper_answers_one_percent_at_the_kite_node() -> None:
    case = load_case(str(CASES / "ground-power-main-tether.toml"))
    (e,) = convergence_case(case, tolerances=[1e-2], quantity="upper").needed
    brute = _brute_errors(case, 12)
    assert e.quantity == "upper" and e.n_elements == int(np.flatnonzero(brute["upper"] <= 1e-2)[0]) + 1
    # the worst of the four needs 6 (the issue: the sweep's 8 was not the smallest)
    (w,) = convergence_case(case, tolerances=[1e-2]).needed
    assert w.n_elements == int(np.flatnonzero(brute["all"] <= 1e-2)[0]) + 1 == 6


@pytest.mark.parametrize("name", ["ground-power-main-tether", "ground-log-main-tether"])
def test_extrapolated_n_is_within_30_percent_on_the_ground_cases(name: str) -> None:
    # A sweep to 256 only: 1e-6 and 1e-7 lie beyond it and are predicted by the error model
    # (C1 N^-2 + C2 N^-(1+2 alpha) for the power law; the finest local slope for the log wind,
    # not yet asymptotic). Brute force over a bracket: every N from 0.7 x the answer to it.
    case = load_case(str(CASES / f"{name}.toml"))
    c = convergence_case(case, [2**k for k in range(9)], tolerances=[1e-6, 1e-7])
    s, env = case.states, case.environment
    ref = node_forces(reference_load(s, env, rtol=1e-14).load, s, case.rule)

    def worst(n: int) -> float:
        e = normalised_errors(
            model_forces(s, env, n, case.epsilon, case.rule, ["multi"])["multi"], ref, s.length
        )
        return max(float(e[q][0]) for q in QUANTITIES)

    for e in c.needed:
        assert e.extrapolated and e.exact and e.predicted is not None and e.predicted_range is not None
        true = e.n_elements
        assert true is not None and worst(true) <= e.tolerance
        step = max(1, (true - int(0.7 * true)) // 400)  # every N for the smaller brackets
        for n in range(int(0.7 * true), true, step):
            assert worst(n) > e.tolerance, (e.tolerance, n)
        assert abs(e.predicted - true) <= 0.3 * true, (e.tolerance, e.predicted, true)
        lo, hi = e.predicted_range
        assert lo <= e.predicted <= hi


def test_model_is_a_parameter() -> None:
    # Another element model plugs in (issue 15's quadrature rules): here 'multi' with twice the
    # elements, whose answers are half (rounded up) of the plain one's.
    case = load_case(str(CASES / "note-worked-example.toml"))

    def doubled(states, environment, n, epsilon):
        return element_load(states, environment, 2 * n, epsilon)

    plain = convergence_case(case, tolerances=[1e-3])
    fine = convergence_case(case, tolerances=[1e-3], model=doubled)
    assert fine.needed[0].n_elements == math.ceil(plain.needed[0].n_elements / 2)


def test_option_quantity_names_agree_with_the_study() -> None:
    # commands/options.py repeats the names so that --help needs no numpy.
    from tetherdrag_cli.commands.options import QUANTITY_NAMES
    from tetherdrag_cli.studies.convergence import NEEDED_QUANTITIES

    assert QUANTITY_NAMES == NEEDED_QUANTITIES

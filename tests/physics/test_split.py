"""Split rules: residuals computed from first principles, never through the rule's own matrix.

For node forces F_u, F_l of a segment with drag D and moment tau (physical, about qbar):
force residual |F_u + F_l - D|, moment residual |P((q_u - qbar) x F_u + (q_l - qbar) x F_l - tau)|
with P the projection perpendicular to the tether, axial residual |F_u . e - F_l . e|.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import WINDS, make_env, random_states
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from tetherdrag_cli.errors import FrameUndefinedError
from tetherdrag_cli.physics.elements import SegmentLoad, element_load
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.physics.split import SPLIT_RULES, document_split, equivalent_split, note_frame


def residuals(states: SegmentStates, load: SegmentLoad, upper: np.ndarray, lower: np.ndarray):
    t = states.axis
    e = t / np.linalg.norm(t, axis=-1, keepdims=True)
    qbar = states.midpoint
    scale = np.linalg.norm(load.total, axis=-1)
    force = np.linalg.norm(upper + lower - load.total, axis=-1) / scale
    node_moment = np.cross(states.upper_position - qbar, upper) + np.cross(
        states.lower_position - qbar, lower
    )
    tau = np.cross(t, load.first_moment - 0.5 * load.total)  # sum (phi_e - 1/2) t x D_e
    diff = node_moment - tau
    diff -= np.sum(diff * e, axis=-1, keepdims=True) * e
    moment = np.linalg.norm(diff, axis=-1) / (scale * states.length)
    axial = np.abs(np.sum(upper * e, -1) - np.sum(lower * e, -1)) / scale
    return force, moment, axial


def _load(rng: np.random.Generator, m: int = 50, n: int = 12) -> tuple[SegmentStates, SegmentLoad]:
    states = random_states(rng, m)
    return states, element_load(states, make_env(WINDS["power"]), n, 1e-6)


def test_moment_identity_against_element_sum(rng: np.random.Generator) -> None:
    # tau = t x (M1 - D/2) is the same as sum (qbar_e - qbar) x D_e: checked element by element.
    from tetherdrag_cli.physics.elements import element_drag, element_midpoints

    states = random_states(rng, 10)
    env = make_env(WINDS["log"])
    de = element_drag(states, env, 7, 1e-6)
    qbar_e = states.lower_position[:, None, :] + element_midpoints(7)[None, :, None] * states.axis[:, None, :]
    direct = np.cross(qbar_e - states.midpoint[:, None, :], de).sum(axis=1)
    load = element_load(states, env, 7, 1e-6)
    assert_allclose(load.moment(states.axis), direct, rtol=1e-12, atol=1e-12 * np.abs(direct).max())


def test_equivalent_split_at_round_off(rng: np.random.Generator) -> None:
    states, load = _load(rng)
    force, moment, axial = residuals(states, load, *equivalent_split(load, states.axis))
    assert force.max() < 1e-14 and moment.max() < 1e-14 and axial.max() < 1e-14


def test_equivalent_split_is_the_unique_solution(rng: np.random.Generator) -> None:
    # Solve the six conditions (3 force, 2 perpendicular moment, 1 axial share) as a dense
    # linear system in the earth frame, independently of the closed form.
    states, load = _load(rng, m=5)
    up, low = equivalent_split(load, states.axis)
    for i in range(len(states)):
        t = states.axis[i]
        e = t / np.linalg.norm(t)
        a = np.cross(e, [1.0, 0.0, 0.0] if abs(e[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(e, a)
        ru, rl = 0.5 * t, -0.5 * t

        def skew(r: np.ndarray) -> np.ndarray:
            return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])

        rows = np.zeros((6, 6))
        rows[0:3, 0:3] = rows[0:3, 3:6] = np.eye(3)
        rows[3, :3], rows[3, 3:] = a @ skew(ru), a @ skew(rl)
        rows[4, :3], rows[4, 3:] = b @ skew(ru), b @ skew(rl)
        rows[5, :3], rows[5, 3:] = e, -e
        tau = load.moment(states.axis)[i]
        rhs = np.concatenate([load.total[i], [a @ tau, b @ tau, 0.0]])
        sol = np.linalg.solve(rows, rhs)
        assert_allclose(np.concatenate([up[i], low[i]]), sol, atol=1e-12 * np.abs(sol).max())


def test_lever_fails_only_the_axial_share(rng: np.random.Generator) -> None:
    states, load = _load(rng)
    force, moment, axial = residuals(states, load, *SPLIT_RULES["lever"](load, states.axis))
    assert force.max() < 1e-14 and moment.max() < 1e-14
    assert axial.min() > 1e-6  # generic states: the lever rule does not share the axial force


def test_half_fails_the_moment_when_several_elements(rng: np.random.Generator) -> None:
    states, load = _load(rng)
    force, moment, axial = residuals(states, load, *SPLIT_RULES["half"](load, states.axis))
    assert force.max() < 1e-14 and axial.max() < 1e-14
    assert moment.min() > 1e-4


def test_document_rule_does_not_reproduce_the_moment(rng: np.random.Generator) -> None:
    # The physics notes: eq. (14) as printed leaves a moment residual of order |tau_perp|.
    states, load = _load(rng)
    force, moment, axial = residuals(states, load, *document_split(load, states.axis))
    assert force.max() < 1e-14 and axial.max() < 1e-14
    assert np.median(moment) > 1e-2


def test_note_frame_is_orthonormal_and_right_handed(rng: np.random.Generator) -> None:
    states = random_states(rng, 20)
    frame = note_frame(states.axis)
    assert_allclose(
        np.einsum("mki,mkj->mij", frame, frame), np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-14
    )
    assert_allclose(np.linalg.det(frame), 1.0, rtol=1e-14)
    # e_z points from the upper node to the lower; e_x is perpendicular to y.
    assert_allclose(frame[:, :, 2], -states.axis / states.length[:, None], atol=1e-15)
    assert_allclose(frame[:, 1, 0], 0.0, atol=1e-15)


def test_tether_parallel_to_y() -> None:
    # The note's frame is undefined; the vector form of the equivalent split is not.
    states = SegmentStates.from_arrays([0, 100, 50], [0, 0, 50], [0, 0, 0], [0, 0, 0], 0.005)
    env = make_env(WINDS["power"])
    ev = evaluate_states(states, env, 10)
    load = element_load(states, env, 10)
    force, moment, axial = residuals(
        states, load, ev.models["multi"].forces.upper, ev.models["multi"].forces.lower
    )
    assert force.max() < 1e-14 and moment.max() < 1e-14 and axial.max() < 1e-14
    # Wind along x, tether along y: perpendicular, so the reference is C_D rho/2 d L u^2 times
    # the mean of (z/z_ref)^(2 alpha) at the constant height 50 m.
    expected = 1.225 / 2 * 0.005 * 100 * (10.0 * 5.0**0.15) ** 2
    assert_allclose(ev.reference_forces.total[0], [expected, 0, 0], rtol=1e-13, atol=1e-12)
    with pytest.raises(FrameUndefinedError, match="parallel to y"):
        document_split(load, states.axis)


def test_split_equals_single(rng: np.random.Generator) -> None:
    # 'single' goes through the equivalent split with a zero moment arm: it must equal 'split'.
    states = random_states(rng, 100)
    for wind in WINDS.values():
        ev = evaluate_states(states, make_env(wind), 10, reference=False)
        for q in ("total", "upper", "lower"):
            a, b = ev.models["split"].forces.get(q), ev.models["single"].forces.get(q)
            assert_allclose(a, b, rtol=0, atol=1e-14 * np.abs(ev.models["split"].forces.total).max())


finite = st.floats(-300, 300, allow_nan=False)
vec = st.tuples(finite, finite, finite)


@settings(max_examples=200, deadline=None)
@given(qu=vec, ql=vec, vu=vec, vl=vec, n=st.integers(1, 50))
def test_invariants_hypothesis(qu, ql, vu, vl, n) -> None:
    t = np.subtract(qu, ql)
    assume(np.linalg.norm(t) >= 1e-3)
    states = SegmentStates.from_arrays(qu, ql, vu, vl, 0.004)
    load = element_load(states, make_env(WINDS["uniform"]), n, 1e-6)
    scale = np.linalg.norm(load.total)
    assume(scale >= 1e-9)
    for name, rule in SPLIT_RULES.items():
        if name == "document":
            continue
        try:
            up, low = rule(load, states.axis)
        except FrameUndefinedError:  # awebox's frame, tether parallel to y
            assert name == "awebox-equivalent" and np.hypot(t[0], t[2]) < 1e-9 * np.linalg.norm(t)
            continue
        force, moment, axial = residuals(states, load, up, low)
        assert force[0] < 1e-12
        if name in ("equivalent", "lever"):
            assert moment[0] < 1e-12
        if name in ("equivalent", "half", "awebox-equivalent"):
            assert axial[0] < 1e-12

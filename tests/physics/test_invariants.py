"""Symmetries every model and the reference must respect (no expected numbers: the
transformed case's results must be the transformed results)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_env, random_states
from numpy.testing import assert_allclose

from tetherdrag_cli.physics.environment import LogWind, PowerWind, UniformWind
from tetherdrag_cli.physics.models import QUANTITIES, evaluate_states
from tetherdrag_cli.physics.segment import SegmentStates


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("profile", ["uniform", "power", "log"])
@pytest.mark.parametrize("rule", ["equivalent", "lever", "half"])
def test_rotation_about_z(rng: np.random.Generator, profile: str, rule: str) -> None:
    # Rotating the whole case about the vertical (positions, velocities, wind direction)
    # rotates every force and moment by the same rotation.
    states = random_states(rng, 8, above_ground=False)
    r = _rot_z(0.7)
    direction = np.array([0.6, 0.8, 0.0])
    winds = {
        "uniform": lambda d: UniformWind(7.0, tuple(d)),
        "power": lambda d: PowerWind(10.0, 10.0, 0.2, tuple(d)),
        "log": lambda d: LogWind(6.0, 10.0, 0.1, tuple(d)),
    }
    rotated = SegmentStates(
        *(
            a @ r.T
            for a in (
                states.upper_position,
                states.lower_position,
                states.upper_velocity,
                states.lower_velocity,
            )
        ),
        states.diameter,
    )
    a = evaluate_states(states, make_env(winds[profile](direction)), 9, rule=rule)
    b = evaluate_states(rotated, make_env(winds[profile](r @ direction)), 9, rule=rule)
    for name in a.models:
        for q in QUANTITIES:
            x, y = a.models[name].forces.get(q), b.models[name].forces.get(q)
            assert_allclose(y, x @ r.T, rtol=1e-10, atol=1e-11 * np.abs(x).max())
    for q in QUANTITIES:
        x, y = a.reference_forces.get(q), b.reference_forces.get(q)
        assert_allclose(y, x @ r.T, rtol=1e-10, atol=1e-11 * np.abs(x).max())


def test_reversing_velocities_without_wind_reverses_forces(rng: np.random.Generator) -> None:
    # With no wind, u_a = -dq: reversing every velocity reverses u_a and keeps |u_a| and l_perp,
    # so every force and moment changes sign.
    states = random_states(rng, 8)
    reversed_ = SegmentStates(
        states.upper_position,
        states.lower_position,
        -states.upper_velocity,
        -states.lower_velocity,
        states.diameter,
    )
    env = make_env(UniformWind(0.0))
    a = evaluate_states(states, env, 7)
    b = evaluate_states(reversed_, env, 7)
    for name in a.models:
        for q in QUANTITIES:
            assert_allclose(
                b.models[name].forces.get(q), -a.models[name].forces.get(q), rtol=1e-14, atol=1e-14
            )
    for q in QUANTITIES:
        x = a.reference_forces.get(q)
        assert_allclose(b.reference_forces.get(q), -x, rtol=1e-12, atol=1e-13 * np.abs(x).max())


def test_swapping_nodes_swaps_node_forces(rng: np.random.Generator) -> None:
    # Renaming the upper node as the lower (and vice versa) maps phi -> 1 - phi: the total is the
    # same, the node forces swap, and the moment about the midpoint is unchanged.
    states = random_states(rng, 6)
    swapped = SegmentStates(
        states.lower_position,
        states.upper_position,
        states.lower_velocity,
        states.upper_velocity,
        states.diameter,
    )
    env = make_env(PowerWind(10.0, 10.0, 0.15))
    a = evaluate_states(states, env, 8)
    b = evaluate_states(swapped, env, 8)
    for name, res in a.models.items():
        f, g = res.forces, b.models[name].forces
        s = np.abs(f.total).max()
        assert_allclose(g.total, f.total, rtol=1e-12, atol=1e-13 * s)
        assert_allclose(g.upper, f.lower, rtol=1e-12, atol=1e-13 * s)
        assert_allclose(g.lower, f.upper, rtol=1e-12, atol=1e-13 * s)
        assert_allclose(g.moment, f.moment, rtol=1e-12, atol=1e-13 * s * states.length.max())

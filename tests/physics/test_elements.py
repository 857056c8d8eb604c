"""The element model (note eqs. 1-11) against the note's worked example and a literal
element-by-element implementation (tests/independent.py)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import WINDS, make_env, random_states
from independent import literal_elements
from numpy.testing import assert_allclose

from tetherdrag_cli.physics.elements import element_drag, element_load
from tetherdrag_cli.physics.environment import UniformWind
from tetherdrag_cli.physics.segment import SegmentStates

# Note, section 3: u_a linear from 0 (lower) to 8 m/s (upper), perpendicular to the tether;
# C_D (rho/2) d L = 1, so the total drag in N is the mean of u_a^2 over the elements.
WORKED = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
WORKED_ENV = make_env(UniformWind(0.0), density=2.0)


@pytest.mark.parametrize(("n", "expected"), [(1, 16.0), (2, 20.0), (4, 21.0)])
def test_worked_example_totals(n: int, expected: float) -> None:
    # The note's numbers: 16, 20 and 21 m^2/s^2 for N_E = 1, 2, 4 (exact with epsilon = 0).
    load = element_load(WORKED, WORKED_ENV, n, epsilon=0.0)
    assert_allclose(load.total[0], [expected, 0.0, 0.0], rtol=0, atol=1e-13)


@pytest.mark.parametrize("n", [1, 2, 4, 8, 64])
def test_worked_example_is_a_midpoint_rule(n: int) -> None:
    # Midpoint rule of int_0^1 64 phi^2: error exactly 64 / (12 N^2) = 16/3, 4/3, 1/3, ...
    # (physics notes: "the worked example gives exactly 16/3, 4/3, 1/3 times the scale").
    load = element_load(WORKED, WORKED_ENV, n, epsilon=0.0)
    assert_allclose(64 / 3 - load.total[0, 0], 64 / (12 * n * n), rtol=1e-12)


@pytest.mark.parametrize("wind", sorted(WINDS))
@pytest.mark.parametrize("n", [1, 3, 10])
def test_against_literal_equations(rng: np.random.Generator, wind: str, n: int) -> None:
    # Independent: the note's eqs. (1)-(11) one element at a time in plain Python.
    states = random_states(rng, 5)
    env = make_env(WINDS[wind], density=1.1, cd=1.2)
    eps = 1e-3  # large enough that a wrong smoothing term would show

    def wind_at(z: float) -> list[float]:
        return list(env.wind.velocity(np.array([z]))[0])

    drag = element_drag(states, env, n, eps)
    load = element_load(states, env, n, eps)
    moment = load.moment(states.axis)
    for i in range(len(states)):
        de, total, tau = literal_elements(
            states.upper_position[i],
            states.lower_position[i],
            states.upper_velocity[i],
            states.lower_velocity[i],
            float(states.diameter[i]),
            n,
            wind_at,
            1.1,
            1.2,
            eps,
        )
        assert_allclose(drag[i], de, rtol=1e-12, atol=1e-12 * np.abs(total).max())
        assert_allclose(load.total[i], total, rtol=1e-12, atol=1e-13 * np.abs(total).max())
        scale = np.abs(total).max() * float(states.length[i])
        assert_allclose(moment[i], tau, rtol=1e-11, atol=1e-12 * scale)


def test_zero_apparent_velocity_gives_zero_drag() -> None:
    # Everything moves with a uniform wind: u_a = 0, so D_e = 0 even with epsilon = 0.
    states = SegmentStates.from_arrays([0, 0, 50], [0, 0, 0], [10, 0, 0], [10, 0, 0], 0.01)
    load = element_load(states, make_env(UniformWind(10.0)), 5, epsilon=0.0)
    assert np.all(load.total == 0.0)
    assert np.all(np.isfinite(load.first_moment))

"""The oracles of test_elements.py applied to ``fast.model_forces`` on both of its paths.

test_elements.py holds ``element_load`` (numpy) to the note's worked example and to the literal
loop of tests/independent.py; here the same expected values and tolerances hold the node forces
of 'multi' and 'single', once on the numpy path and once on the compiled path (the
``kernel_path`` fixture of conftest.py, as pvlib's ``NumpySpaTest``/``NumbaSpaTest``).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import WINDS, make_env, random_states
from independent import literal_elements
from numpy.testing import assert_allclose

from tetherdrag_cli.physics import fast
from tetherdrag_cli.physics.environment import UniformWind
from tetherdrag_cli.physics.segment import SegmentStates

# Note, section 3: u_a linear from 0 (lower) to 8 m/s (upper), perpendicular to the tether;
# C_D (rho/2) d L = 1, so the total drag in N is the mean of u_a^2 over the elements.
WORKED = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
WORKED_ENV = make_env(UniformWind(0.0), density=2.0)


def test_the_fixture_chooses_the_path(kernel_path: str) -> None:
    # The environment is one the compiled loop covers, so the path is the fixture's.
    assert fast.kernel_name(WORKED_ENV) == kernel_path


@pytest.mark.parametrize(("n", "expected"), [(1, 16.0), (2, 20.0), (4, 21.0)])
def test_worked_example_totals(n: int, expected: float, kernel_path: str) -> None:
    # The note's numbers: 16, 20 and 21 m^2/s^2 for N_E = 1, 2, 4 (exact with epsilon = 0);
    # 'single' is one element, the note's 16 whatever N_E.
    forces = fast.model_forces(WORKED, WORKED_ENV, n, epsilon=0.0, models=("multi", "single"))
    assert_allclose(forces["multi"].total[0], [expected, 0.0, 0.0], rtol=0, atol=1e-13)
    assert_allclose(forces["single"].total[0], [16.0, 0.0, 0.0], rtol=0, atol=1e-13)


@pytest.mark.parametrize("wind", sorted(WINDS))
@pytest.mark.parametrize("n", [1, 3, 10])
def test_against_literal_equations(rng: np.random.Generator, wind: str, n: int, kernel_path: str) -> None:
    # Independent: the note's eqs. (1)-(11) one element at a time in plain Python; tolerances
    # those of test_elements.py's test of the same name.
    states = random_states(rng, 5)
    env = make_env(WINDS[wind], density=1.1, cd=1.2)
    eps = 1e-3  # large enough that a wrong smoothing term would show

    def wind_at(z: float) -> list[float]:
        return list(env.wind.velocity(np.array([z]))[0])

    multi = fast.model_forces(states, env, n, eps, models=("multi",))["multi"]
    for i in range(len(states)):
        node_positions = (states.upper_position[i], states.lower_position[i])
        node_velocities = (states.upper_velocity[i], states.lower_velocity[i])
        diameter = float(states.diameter[i])
        _, total, tau = literal_elements(
            *node_positions, *node_velocities, diameter, n, wind_at, 1.1, 1.2, eps
        )
        assert_allclose(multi.total[i], total, rtol=1e-12, atol=1e-13 * np.abs(total).max())
        scale = np.abs(total).max() * float(states.length[i])
        assert_allclose(multi.moment[i], tau, rtol=1e-11, atol=1e-12 * scale)

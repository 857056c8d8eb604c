"""The reference quadrature against closed forms and a 30-digit independent integration."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from conftest import WINDS, make_env, random_states
from independent import mp_reference
from numpy.testing import assert_allclose

from tetherdrag_cli.physics.elements import element_load
from tetherdrag_cli.physics.environment import LogWind, PowerWind, UniformWind
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.reference import GAUSS_WEIGHTS, KRONROD_NODES, KRONROD_WEIGHTS, reference_load
from tetherdrag_cli.physics.segment import SegmentStates

SCALE = 1.0 * 1.225 / 2 * 0.005  # C_D rho/2 d of the closed-form cases [kg/m^3 m]


def test_gauss_kronrod_degrees_of_exactness() -> None:
    # K21 integrates polynomials of degree <= 31 exactly, G10 those of degree <= 19; G10 fails
    # at degree 20 (the closed form int_-1^1 x^k = 2/(k+1) for even k).
    for k in range(32):
        exact = (1 - (-1) ** (k + 1)) / (k + 1)
        assert abs(KRONROD_WEIGHTS @ KRONROD_NODES**k - exact) < 1e-14
        if k < 20:
            assert abs(GAUSS_WEIGHTS @ KRONROD_NODES**k - exact) < 1e-14
    assert abs(GAUSS_WEIGHTS @ KRONROD_NODES**20 - 2 / 21) > 1e-7


def test_worked_example() -> None:
    # Note, section 3: int_0^1 (8 phi)^2 dphi = 64/3; first moment int phi (8 phi)^2 = 16, so the
    # node forces are 16 (upper) and 64/3 - 16 = 16/3 (lower), the moment t x (16 - 32/3) x = 16/3 y.
    states = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    ev = evaluate_states(states, make_env(UniformWind(0.0), density=2.0), 4, epsilon=0.0)
    ref = ev.reference_forces
    assert_allclose(ref.total[0], [64 / 3, 0, 0], rtol=1e-15, atol=1e-15)
    assert_allclose(ref.upper[0], [16, 0, 0], rtol=1e-15, atol=1e-15)
    assert_allclose(ref.lower[0], [16 / 3, 0, 0], rtol=1e-14, atol=1e-15)
    assert_allclose(ref.moment[0], [0, 16 / 3, 0], rtol=1e-14, atol=1e-15)
    # and the errors of the models are exactly (64/3 - m_N) / (64/3) with m_1 = 16, m_4 = 21
    assert ev.models["split"].error["total"][0] == pytest.approx(1 / 4, rel=1e-14)
    assert ev.models["multi"].error["total"][0] == pytest.approx(1 / 64, rel=1e-13)


@pytest.mark.parametrize("angle", [90.0, 30.0, 1.0])
def test_uniform_wind_inclined_tether(angle: float) -> None:
    # Closed form: tether at rest at angle theta to a uniform wind U: l_perp = L sin(theta), so
    # D = C_D rho/2 d L sin(theta) U^2 along the wind, and M1 = D/2.
    th = math.radians(angle)
    length, u = 120.0, 9.0
    states = SegmentStates.from_arrays(
        [length * math.cos(th), 0, 40 + length * math.sin(th)], [0, 0, 40], [0, 0, 0], [0, 0, 0], 0.005
    )
    ref = reference_load(states, make_env(UniformWind(u)))
    expected = SCALE * length * math.sin(th) * u * u
    assert_allclose(ref.load.total[0], [expected, 0, 0], rtol=1e-14, atol=1e-14 * expected)
    assert_allclose(ref.load.first_moment[0], [expected / 2, 0, 0], rtol=1e-14, atol=1e-14 * expected)


@pytest.mark.parametrize("alpha", [0.1, 0.15, 0.4])
def test_power_law_vertical_tether_from_the_ground(alpha: float) -> None:
    # Closed form: vertical tether at rest from z = 0 to H in u = U (z/z_ref)^alpha:
    # D = C_D rho/2 d U^2 H^(2 alpha + 1) / ((2 alpha + 1) z_ref^(2 alpha)), and
    # M1 = same with 1/(2 alpha + 2): the integrand ~ phi^(2 alpha) is singular at the ground.
    h, u, zref = 200.0, 10.0, 10.0
    states = SegmentStates.from_arrays([0, 0, h], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    ref = reference_load(states, make_env(PowerWind(u, zref, alpha)))
    base = SCALE * u * u * h * (h / zref) ** (2 * alpha)
    assert ref.converged[0]
    assert_allclose(ref.load.total[0, 0], base / (2 * alpha + 1), rtol=1e-12)
    assert_allclose(ref.load.first_moment[0, 0], base / (2 * alpha + 2), rtol=1e-12)
    assert ref.error_estimate[0] < 1e-12


def test_log_law_vertical_tether_from_the_ground() -> None:
    # Closed form: int_z0^H ln^2(z/z0) dz = H (l^2 - 2 l + 2) - 2 z0 with l = ln(H/z0); the wind
    # is zero below z0 (clamped), which puts a kink at z0 that the reference must split at.
    h, u, zref, z0 = 150.0, 5.0, 10.0, 0.1
    states = SegmentStates.from_arrays([0, 0, h], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    ref = reference_load(states, make_env(LogWind(u, zref, z0)))
    log_ratio = math.log(h / z0)
    integral = h * (log_ratio**2 - 2 * log_ratio + 2) - 2 * z0
    expected = SCALE * u * u * integral / math.log(zref / z0) ** 2
    assert_allclose(ref.load.total[0, 0], expected, rtol=1e-12)


def test_upper_node_moving_with_the_wind() -> None:
    # Uniform wind U, upper node moving with it, lower at rest: u_a = (1 - phi) U, so
    # D = C_D rho/2 d L U^2 / 3 and M1 = U^2 C_D rho/2 d L / 12; the N_E-element model is the
    # midpoint rule of (1 - phi)^2: 1/3 - 1/(12 N^2).
    u, length = 12.0, 80.0
    states = SegmentStates.from_arrays([0, 0, 100 + length], [0, 0, 100], [u, 0, 0], [0, 0, 0], 0.005)
    env = make_env(UniformWind(u))
    ref = reference_load(states, env)
    unit = SCALE * length * u * u
    assert_allclose(ref.load.total[0], [unit / 3, 0, 0], rtol=1e-14, atol=1e-14 * unit)
    assert_allclose(ref.load.first_moment[0], [unit / 12, 0, 0], rtol=1e-14, atol=1e-14 * unit)
    for n in (1, 2, 5, 10):
        load = element_load(states, env, n, epsilon=0.0)
        assert_allclose(load.total[0, 0], unit * (1 / 3 - 1 / (12 * n * n)), rtol=1e-13)


def _mp_check(states: SegmentStates, env, wind_speed, points=(), rtol=1e-12) -> None:
    ref = reference_load(states, env)
    assert ref.converged.all()
    for i in range(len(states)):
        total, first = mp_reference(
            states.upper_position[i],
            states.lower_position[i],
            states.upper_velocity[i],
            states.lower_velocity[i],
            float(states.diameter[i]),
            wind_speed,
            env.wind.velocity(np.array([1e3]))[0] / np.linalg.norm(env.wind.velocity(np.array([1e3]))[0]),
            1.225,
            1.0,
            points,
        )
        scale = np.linalg.norm(total)
        assert_allclose(ref.load.total[i], total, rtol=0, atol=rtol * scale)
        assert_allclose(ref.load.first_moment[i], first, rtol=0, atol=rtol * scale)
        assert ref.error_estimate[i] <= 1e-12


def test_random_smooth_states_against_mpmath(rng: np.random.Generator) -> None:
    # 30-digit tanh-sinh integration of an independent scalar integrand (tests/independent.py).
    states = random_states(rng, 3)
    wind = WINDS["power"]  # above ground: smooth
    _mp_check(states, make_env(wind), lambda z: 10 * (z / 10) ** mpmath.mpf("0.15"))


def test_power_law_inclined_from_ground_against_mpmath() -> None:
    states = SegmentStates.from_arrays([350, 120, 300], [0, 0, 0], [-10, 55, 12], [0, 0, 0], 0.006)
    _mp_check(states, make_env(WINDS["power"]), lambda z: 10 * (z / 10) ** mpmath.mpf("0.15") if z > 0 else 0)


def test_near_parallel_against_mpmath() -> None:
    # The apparent wind turns through the tether direction mid-way: l_perp has a kink there.
    # The independent integration is told where (found by root finding on the y component of
    # u_a x t); the package's reference must find it by itself.
    qu, ql, vu = [300.0, 0.0, 30.0], [0.0, 0.0, 5.0], [0.0, 0.0, -2.0]
    wind = PowerWind(8.0, 10.0, 0.15)
    states = SegmentStates.from_arrays(qu, ql, vu, [0, 0, 0], 0.004)

    def cross_y(phi):
        z = ql[2] + phi * (qu[2] - ql[2])
        ux = 8 * (z / 10) ** mpmath.mpf("0.15")
        uz = 2 * phi
        return uz * (qu[0] - ql[0]) - ux * (qu[2] - ql[2])

    kink = float(mpmath.findroot(cross_y, 0.5))
    assert 0.05 < kink < 0.95
    _mp_check(states, make_env(wind), lambda z: 8 * (z / 10) ** mpmath.mpf("0.15"), points=[kink])


def test_non_convergence_is_reported() -> None:
    # With a budget of 3 intervals the singular power-law integrand cannot meet 1e-13: the
    # result must say so rather than pass a poor value off as the reference.
    states = SegmentStates.from_arrays([0, 0, 200], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    ref = reference_load(states, make_env(PowerWind(10.0, 10.0, 0.15)), max_intervals=3)
    assert not ref.converged[0]
    assert ref.error_estimate[0] > 1e-13


def test_zero_drag_state() -> None:
    # Everything moving with a uniform wind: the integrand vanishes; the reference is exactly 0,
    # converged, and the models' normalised errors are undefined (NaN), not a division crash.
    states = SegmentStates.from_arrays([0, 0, 50], [0, 0, 0], [10, 0, 0], [10, 0, 0], 0.01)
    ev = evaluate_states(states, make_env(UniformWind(10.0)), 5, epsilon=0.0)
    assert np.all(ev.reference.load.total == 0) and ev.reference.converged[0]
    assert np.isnan(ev.models["multi"].error["total"][0])


def test_vectorised_matches_one_by_one(rng: np.random.Generator) -> None:
    # States refine independently: a batch gives the same numbers as each state alone.
    states = random_states(rng, 6, above_ground=False)
    env = make_env(WINDS["log"])
    batch = reference_load(states, env)
    for i in range(len(states)):
        one = reference_load(states.take([i]), env)
        assert_allclose(batch.load.total[i], one.load.total[0], rtol=1e-15, atol=0)

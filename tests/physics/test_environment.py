"""Environment models: ISA troposphere against the U.S. Standard Atmosphere 1976 table, tabulated
wind against the power law, the warnings, and the case keys read (their messages through the
command line: tests/cli/test_cli_environment_cases.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import CASES
from numpy.testing import assert_allclose

from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.environment import (
    Environment,
    IsaAir,
    PowerWind,
    TableWind,
    UniformAir,
    environment_warnings,
)
from tetherdrag_cli.physics.reference import INITIAL_INTERVALS, reference_load
from tetherdrag_cli.physics.segment import SegmentStates

# U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562, Washington, 1976), Table I (geometric
# altitude, SI units): density [kg/m^3] and dynamic viscosity [Pa s], as printed (5 digits).
USSA76 = {
    0.0: (1.2250, 1.7894e-5),
    1000.0: (1.1117, 1.7579e-5),
    2000.0: (1.0066, 1.7260e-5),
    3000.0: (0.90925, 1.6938e-5),
    5000.0: (0.73643, 1.6282e-5),
    10000.0: (0.41351, 1.4577e-5),
}
# USSA76's constants: g0, R* / M0, Earth radius for geopotential height, Sutherland's beta and S.
G0, R_USSA, R_EARTH, BETA, S_USSA = 9.80665, 8314.32 / 28.9644, 6356766.0, 1.458e-6, 110.4


def _half_unit_in_last_digit(value: float) -> float:
    """Half a unit in the 5th significant digit of a printed table value, relative."""
    exponent = math.floor(math.log10(abs(value)))
    return 0.5 * 10.0 ** (exponent - 4) / abs(value)


def _geopotential(z: float) -> float:
    return R_EARTH * z / (R_EARTH + z)


@pytest.mark.parametrize("z", sorted(USSA76))
def test_isa_with_ussa76_constants_reproduces_the_table(z: float) -> None:
    # Our IsaAir formulas with USSA76's constants (g0, R, Sutherland beta/S, evaluated at the
    # geopotential height) must reproduce the printed table to its rounding: this checks the
    # formulas and the transcription of the table at once.
    mu0 = BETA * 288.15**1.5 / (288.15 + S_USSA)  # Sutherland's law written as in IsaAir
    air = IsaAir(gravity=G0, gas_constant=R_USSA, sea_level_viscosity=mu0, sutherland_constant=S_USSA)
    rho, mu = USSA76[z]
    h = _geopotential(z)
    assert_allclose(air.density(h), rho, rtol=_half_unit_in_last_digit(rho) * 1.01)
    assert_allclose(air.viscosity(h), mu, rtol=_half_unit_in_last_digit(mu) * 1.01)


@pytest.mark.parametrize("z", sorted(USSA76))
def test_isa_with_the_physics_notes_constants_against_the_table(z: float) -> None:
    # The default IsaAir uses the physics notes' constants (awebox's): g = 9.81 instead of
    # 9.80665, R = 287.053, z used as geopotential height, Sutherland C = 120 K, mu0 = 1.789e-5.
    # Tolerance derived from those differences (first order in each, plus the table's rounding):
    #   density:   |d n| |ln(T/T0)| + (n + 1) gamma (z - H) / T     with n = g/(gamma R) - 1,
    #   viscosity: |ln((T0 + C)(T + S) / ((T + C)(T0 + S)))| + |ln(mu0 / mu0,USSA)|
    #              + (3/2 + T/(T + S)) gamma (z - H) / T,
    # times 1.1 for the neglected second-order terms. At 5 km the density bound is 8.1e-4
    # (measured 6.4e-4), at 10 km 3.2e-3 (measured 2.4e-3).
    air = IsaAir()
    rho, mu = USSA76[z]
    gamma, t0 = 6.5e-3, 288.15
    t = t0 - gamma * z
    n_ours = 9.81 / (gamma * 287.053) - 1
    n_ussa = G0 / (gamma * R_USSA) - 1
    dz = z - _geopotential(z)
    rho_tol = abs(n_ours - n_ussa) * abs(math.log(t / t0)) + (n_ussa + 1) * gamma * dz / t
    mu0_ussa = BETA * t0**1.5 / (t0 + S_USSA)
    mu_tol = (
        abs(math.log((t0 + 120.0) * (t + S_USSA) / ((t + 120.0) * (t0 + S_USSA))))
        + abs(math.log(1.789e-5 / mu0_ussa))
        + (1.5 + t / (t + S_USSA)) * gamma * dz / t
    )
    assert_allclose(air.density(z), rho, rtol=1.1 * rho_tol + _half_unit_in_last_digit(rho))
    assert_allclose(air.viscosity(z), mu, rtol=1.1 * mu_tol + _half_unit_in_last_digit(mu))


def test_isa_sea_level_is_exact() -> None:
    # The physics notes' sea-level values, exactly.
    air = IsaAir()
    assert float(air.density(0.0)) == 1.225 and float(air.viscosity(0.0)) == 1.789e-5


def test_table_wind_sampled_finely_is_the_power_law() -> None:
    # Linear interpolation of a smooth profile sampled every h metres errs by at most
    # h^2 max|u''| / 8. Power law u = U (z/z_ref)^a: |u''| = U a (1 - a) z^(a-2) / z_ref^a, largest at
    # the lowest height checked (z = 20 m): with U = 10, a = 0.15, h = 0.05 m the bound is 6.7e-6 m/s.
    power = PowerWind(10.0, 10.0, 0.15, (0.6, 0.8, 0.0))
    heights = np.arange(0.0, 400.0 + 1e-9, 0.05)
    table = TableWind(tuple(heights), tuple(tuple(v) for v in power.velocity(heights)))
    z = np.linspace(20.0, 400.0, 3001)
    bound = 0.05**2 * 10.0 * 0.15 * 0.85 * 20.0 ** (0.15 - 2) / 10.0**0.15 / 8
    assert np.max(np.abs(table.velocity(z) - power.velocity(z))) <= bound
    # and at the table heights themselves the values are the power law's, to round-off
    assert_allclose(table.velocity(heights[::97]), power.velocity(heights[::97]), rtol=1e-15, atol=1e-15)


def test_table_wind_reference_equals_power_law_reference() -> None:
    # Vertical tether at rest from 10 m to 210 m, table of the power law every h = 0.5 m. The
    # chord of a concave u(z) lies below it by (z - z_k)(z_k+1 - z) |u''| / 2, on average
    # h^2 |u''| / 12 over an interval, so int u^2 dz is low by, relatively (u'' = -a (1 - a) u / z^2),
    #     h^2 a (1 - a) / 6 * int z^(2a - 2) dz / int z^(2a) dz = 1.693e-6,
    # against the closed form U^2 int (z/z_ref)^(2a) dz. The reference must find exactly that bias
    # (to 1 %: the next term is O(h^4)).
    power = PowerWind(10.0, 10.0, 0.15)
    h, a, z1, z2 = 0.5, 0.15, 10.0, 210.0
    heights = np.arange(0.0, 300.0 + 1e-9, h)
    table = TableWind.from_speeds(heights, power.speed_at(heights), (1.0, 0.0, 0.0))
    states = SegmentStates.from_arrays([0, 0, z2], [0, 0, z1], [0, 0, 0], [0, 0, 0], 0.005)
    env = Environment(table, UniformAir(1.225), ConstantDragCoefficient(1.0))
    ref = reference_load(states, env, max_intervals=8000)
    closed = (
        0.5 * 1.225 * 0.005 * 100.0 * (z2 ** (2 * a + 1) - z1 ** (2 * a + 1)) / ((2 * a + 1) * z1 ** (2 * a))
    )
    weight = ((z1 ** (2 * a - 1) - z2 ** (2 * a - 1)) / (1 - 2 * a)) / (
        (z2 ** (2 * a + 1) - z1 ** (2 * a + 1)) / (2 * a + 1)
    )
    predicted = h**2 * a * (1 - a) / 6 * weight
    assert ref.converged[0]
    assert_allclose((closed - ref.load.total[0, 0]) / closed, predicted, rtol=0.01)
    assert abs(predicted - 1.693e-6) < 1e-9


def test_table_wind_closed_form_and_kinks() -> None:
    # Vertical tether at rest from 0 to 30 m in the table (0 m: 0, 10 m: 10, 30 m: 10 m/s along x):
    # int u^2 dz = int_0^10 z^2 dz + 20 * 100 = 1000/3 + 2000; first moment int (z/30) u^2 dz
    # = (1/30)(10^4/4 + 100 (30^2 - 10^2)/2) = (2500 + 40000)/30. The reference must split at 10 m.
    table = TableWind.from_speeds((0.0, 10.0, 30.0), (0.0, 10.0, 10.0))
    assert table.kink_heights == (0.0, 10.0, 30.0)
    states = SegmentStates.from_arrays([0, 0, 30], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)
    env = Environment(table, UniformAir(2.0), ConstantDragCoefficient(1.0))
    ref = reference_load(states, env)
    scale = 0.5 * 2.0 * 0.01  # C_D rho/2 d, per metre of height (phi = z / 30, dz = 30 dphi)
    assert_allclose(ref.load.total[0], [scale * (1000 / 3 + 2000), 0, 0], rtol=1e-14, atol=1e-14)
    assert_allclose(ref.load.first_moment[0, 0], scale * (2500 + 40000) / 30, rtol=1e-14)
    # exact on each linear piece: no bisection needed beyond the INITIAL_INTERVALS equal intervals
    # split at the two table heights inside the segment (10 m = phi 1/3 falls between them)
    assert ref.n_intervals[0] <= INITIAL_INTERVALS + 2


def test_table_wind_holds_the_ends() -> None:
    table = TableWind.from_speeds((10.0, 20.0), (4.0, 6.0), (0.0, 1.0, 0.0))
    assert_allclose(table.velocity([-5.0, 10.0, 15.0, 20.0, 99.0])[:, 1], [4, 4, 5, 6, 6])


@pytest.mark.parametrize(
    ("heights", "velocities", "message"),
    [
        ((0.0,), ((1.0, 0, 0),), "at least two"),
        ((0.0, 0.0), ((1.0, 0, 0), (1.0, 0, 0)), "strictly increasing"),
        ((0.0, 1.0), ((1.0, 0, 0),), "one 3-vector per height"),
        ((0.0, math.nan), ((1.0, 0, 0), (1.0, 0, 0)), "finite"),
    ],
)
def test_table_wind_rejects_bad_tables(heights, velocities, message) -> None:
    with pytest.raises(ValueError, match=message):
        TableWind(heights, velocities)


def test_warnings_when_the_segment_leaves_the_table() -> None:
    table = TableWind.from_speeds((10.0, 100.0), (5.0, 8.0))
    env = Environment(table, UniformAir(), ConstantDragCoefficient())
    inside = SegmentStates.from_arrays([0, 0, 90], [0, 0, 20], [0, 0, 0], [0, 0, 0], 0.01)
    assert environment_warnings(inside, env) == []
    both = SegmentStates.from_arrays(
        [[0, 0, 150], [0, 0, 50]], [[0, 0, 0], [0, 0, 20]], [0, 0, 0], [0, 0, 0], 0.01
    )
    (message,) = environment_warnings(both, env)
    assert "leaves the wind table (10 to 100 m)" in message
    assert "below 10 m in 1 of 2 states (down to 0 m)" in message
    assert "above 100 m in 1 of 2 states (up to 150 m)" in message
    assert "held constant" in message


def test_warnings_above_the_troposphere() -> None:
    env = Environment(PowerWind(10.0), IsaAir(), ConstantDragCoefficient())
    low = SegmentStates.from_arrays([0, 0, 500], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)
    high = SegmentStates.from_arrays([0, 0, 12000], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)
    assert environment_warnings(low, env) == []
    (message,) = environment_warnings(high, env)
    assert "ISA troposphere" in message and "12000" in message


# --- case files --------------------------------------------------------------------------------

BASE = """
[segment]
diameter = 0.005
upper = { position = [100.0, 0.0, 150.0], velocity = [0.0, 30.0, 0.0] }
lower = { position = [0.0, 0.0, 0.0] }
"""


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_inline_table_wind_case(tmp_path: Path) -> None:
    text = (
        BASE
        + '[wind]\nprofile = "table"\nheights = [0.0, 200.0]\nspeeds = [0.0, 10.0]\ndirection = [0.0, 1.0, 0.0]\n'
    )
    case = load_case(_write(tmp_path, text))
    assert_allclose(case.environment.wind.velocity(100.0), [0.0, 5.0, 0.0])


def test_inline_wind_vectors_case(tmp_path: Path) -> None:
    text = (
        BASE
        + '[wind]\nprofile = "table"\nheights = [0.0, 200.0]\nvelocities = [[0.0, 0.0, 0.0], [8.0, 6.0, 1.0]]\n'
    )
    case = load_case(_write(tmp_path, text))
    assert_allclose(case.environment.wind.velocity(100.0), [4.0, 3.0, 0.5])


def test_csv_table_wind_relative_to_the_case(tmp_path: Path) -> None:
    sub = tmp_path / "profiles"
    sub.mkdir()
    (sub / "w.csv").write_text("# measured\nheight,speed\n0,0\n100,5\n\n200, 10\n")
    (sub / "v.csv").write_text("height,wind_x,wind_y,wind_z\n0,0,0,0\n100,3,4,0\n")
    case = load_case(_write(tmp_path, BASE + '[wind]\nprofile = "table"\nfile = "profiles/w.csv"\n'))
    assert_allclose(case.environment.wind.velocity(150.0), [7.5, 0.0, 0.0])
    case = load_case(_write(tmp_path, BASE + '[wind]\nprofile = "table"\nfile = "profiles/v.csv"\n'))
    assert_allclose(case.environment.wind.velocity(50.0), [1.5, 2.0, 0.0])


def test_shipped_csv_case_is_the_log_law_at_its_heights() -> None:
    # cases/profiles/log-law-5ms-z0-0.1.csv: u = 5 ln(z/0.1)/ln(100), rounded to 1e-4 m/s.
    case = load_case(CASES / "table-wind-main-tether.toml")
    z = np.array([0.2, 1.0, 10.0, 50.0, 100.0])
    assert_allclose(case.environment.wind.velocity(z)[:, 0], 5 * np.log(z / 0.1) / np.log(100.0), atol=5e-5)

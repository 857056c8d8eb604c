"""The screen of ``find_implausible`` (issue 16, run E): whole-array reductions that say "every
value is plausible" before any rule is evaluated value by value.

The oracle is ``implausible_by_rules``, the rules of ``PLAUSIBLE`` applied to every value (the
definition the messages tests check by hand): the screened findings must equal it exactly
(counts, states, lowest and highest value) on every input, including NaN, infinities, values
on a limit and one ulp beyond it, and implausible values in the first or last row of a chunk.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states

from tetherdrag_cli.io.synthetic import CrosswindOrbit, orbit_states, sample_times
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient, TableCorrelation, White
from tetherdrag_cli.physics.environment import Environment, IsaAir, PowerWind, UniformAir
from tetherdrag_cli.physics.plausibility import (
    PLAUSIBLE,
    SCREEN_MARGIN,
    _surely_plausible,
    find_implausible,
    implausible_by_rules,
    merge_findings,
    with_total,
)
from tetherdrag_cli.physics.segment import SegmentStates

WIND = PowerWind(10.0, 10.0, 0.15, (1.0, 0.0, 0.0))
ENVIRONMENTS = {
    "uniform air, constant C_D": Environment(WIND, UniformAir(1.225), ConstantDragCoefficient(1.0)),
    "ISA, C_D table": Environment(WIND, IsaAir(), TableCorrelation((1e3, 1e4, 1e5), (1.2, 1.0, 0.8))),
    "ISA, White": Environment(WIND, IsaAir(), White()),
}
# The oracle's ISA density is NaN (with numpy's warning) at the heights beyond the troposphere
# planted below; the screened function looks at the same values without the warning.
pytestmark = pytest.mark.filterwarnings("ignore:invalid value encountered in power:RuntimeWarning")
#: Arrays of a state and the column a value is planted in (None: a diameter).
ARRAYS = ("upper_position", "lower_position", "upper_velocity", "lower_velocity", "diameter")


def _copy(s: SegmentStates) -> SegmentStates:
    return SegmentStates(*(np.array(getattr(s, name)) for name in ARRAYS))


def _orbit(m: int) -> SegmentStates:
    orbit = CrosswindOrbit()
    return orbit_states(orbit, sample_times(orbit, m))


def _plant(s: SegmentStates, name: str, row: int, column: int | None, value: float) -> SegmentStates:
    out = _copy(s)
    target = getattr(out, name)
    if column is None:
        target[row] = value
    else:
        target[row, column] = value
    return out


def _same(states: SegmentStates, env: Environment) -> list:
    screened = find_implausible(states, env)
    assert screened == implausible_by_rules(states, env)
    return screened


@pytest.mark.parametrize("env_name", sorted(ENVIRONMENTS))
def test_plausible_states_pass_every_screen(env_name: str) -> None:
    # The point of the screen: on the example orbit (plausible throughout) no rule is
    # evaluated value by value. A screen that always said "look" would be exact but slow.
    env = ENVIRONMENTS[env_name]
    states = _orbit(5000)
    assert all(_surely_plausible(q, states, env) for q in PLAUSIBLE)
    assert _same(states, env) == []


# Planted values: (array, column, value, quantity expected to be found or None). Heights of
# 50 km leave the ISA troposphere: its temperature is negative there and the density NaN, which
# no rule reports (a NaN is neither below nor above a limit), exactly as before the screen.
PLANTS = [
    ("diameter", None, 0.5, "diameter"),
    ("diameter", None, -1e-3, "diameter"),
    ("diameter", None, np.nan, None),
    ("diameter", None, np.inf, "diameter"),
    ("upper_position", 2, -3.0, "height"),
    ("lower_position", 2, -np.inf, "height"),
    ("upper_position", 2, np.inf, "length"),
    ("upper_position", 0, 2.0e4, "length"),
    ("lower_position", 1, -1.5e4, "length"),
    ("upper_position", 0, np.nan, None),
    ("upper_velocity", 1, 350.0, "speed"),
    ("lower_velocity", 0, -301.0, "speed"),
    ("upper_velocity", 2, 1e160, "speed"),  # its square overflows: inf, implausible
    ("lower_velocity", 2, -np.inf, "speed"),
    ("upper_velocity", 0, np.nan, None),
    ("upper_position", 2, 5.0e4, "length"),
]


@pytest.mark.parametrize("env_name", sorted(ENVIRONMENTS))
@pytest.mark.parametrize("plant", PLANTS, ids=[f"{p[0]}[{p[1]}]={p[2]:g}" for p in PLANTS])
@pytest.mark.parametrize("row", [0, 1, 63, 64])
def test_planted_values_at_chunk_boundaries(env_name: str, plant: tuple, row: int) -> None:
    # A chunk of 64 orbit states with one value planted in its first, second or last row or in
    # the first row of a second chunk; whole, by chunks, and merged, every finding as the rules'.
    env = ENVIRONMENTS[env_name]
    name, column, value, quantity = plant
    states = _plant(_orbit(128), name, row, column, value)
    whole = _same(states, env)
    if quantity is not None:
        assert quantity in {f.quantity for f in whole}
    parts = [_same(states.take(slice(a, a + 64)), env) for a in (0, 64)]
    assert with_total(merge_findings(*parts), len(states)) == whole


@pytest.mark.parametrize("env_name", sorted(ENVIRONMENTS))
def test_random_chunks_with_many_implausible_values(env_name: str, rng: np.random.Generator) -> None:
    # Generic 3D segments (some crossing the ground) with a few per cent of every array replaced
    # by implausible, NaN and infinite values, in chunks of random sizes.
    env = ENVIRONMENTS[env_name]
    for trial in range(20):
        m = int(rng.integers(1, 400))
        states = _copy(random_states(rng, m, above_ground=bool(trial % 2)))
        for name in ARRAYS:
            a = getattr(states, name)
            n = int(rng.integers(0, 1 + m // 20))
            rows = rng.integers(0, m, n)
            choices = np.array([np.nan, np.inf, -np.inf, 1e5, -1e5, 0.2, 400.0, -0.5])
            if a.ndim == 1:
                a[rows] = rng.choice(choices, n)
            else:
                a[rows, rng.integers(0, 3, n)] = rng.choice(choices, n)
        _same(states, env)
        cut = int(rng.integers(0, m + 1))
        parts = [_same(states.take(slice(0, cut)), env), _same(states.take(slice(cut, m)), env)]
        assert with_total(merge_findings(*parts), m) == find_implausible(states, env)


def test_values_on_a_limit_and_one_ulp_beyond() -> None:
    # Limits are inclusive: on a limit is plausible, the next double beyond is not. The norms
    # near their limits fail the screen (within SCREEN_MARGIN of the squared limit) and are
    # judged by the rule, so both sides come out as the rules say.
    env = ENVIRONMENTS["uniform air, constant C_D"]
    base = _orbit(8)
    up = np.nextafter
    cases = [
        ("diameter", None, 0.1, []),
        ("diameter", None, up(0.1, 1.0), ["diameter"]),
        ("upper_velocity", 1, 300.0, []),
        ("upper_velocity", 1, up(300.0, 400.0), ["speed"]),
        ("upper_position", 2, -0.0, []),
        ("upper_position", 2, -5e-324, ["height"]),
    ]
    for name, column, value, expected in cases:
        states = _plant(base, name, 3, column, value)
        if name == "upper_velocity":  # the other components zero: |v| is the value itself
            states.upper_velocity[3] = [0.0, value, 0.0]
        found = _same(states, env)
        assert [f.quantity for f in found] == expected, (name, value)
    # A segment of exactly 10 km along x (plausible), then one ulp longer (not).
    for length, expected in ((1e4, []), (up(1e4, 2e4), ["length"])):
        states = _copy(base)
        states.lower_position[5] = [0.0, 0.0, 100.0]
        states.upper_position[5] = [length, 0.0, 100.0]
        assert [f.quantity for f in _same(states, env)] == expected
    # Every component below its limit, the norm above it: |(200, 200, 200)| = 346 m/s and
    # |(6000, 6000, 6000)| = 10.4 km (the first screens bound the norm by sqrt(3) max |v_k|).
    states = _copy(base)
    states.upper_velocity[4] = [200.0, 200.0, -200.0]
    states.lower_position[6] = [0.0, 0.0, 100.0]
    states.upper_position[6] = [6000.0, -6000.0, 6100.0]
    assert [f.quantity for f in _same(states, env)] == ["length", "speed"]
    # Squared norms inside the margin of the squared limit go to the rule: 300 (1 - 1e-13) m/s.
    states = _copy(base)
    states.lower_velocity[2] = [0.0, 0.0, 300.0 * (1.0 - SCREEN_MARGIN / 10)]
    assert not _surely_plausible("speed", states, env)
    assert _same(states, env) == []


def test_density_screen_of_the_isa_troposphere() -> None:
    # The ISA density falls with height: a state file spanning 0 to 12 km is plausible
    # (1.225 to 0.31 kg/m^3), one node at 13 km is not (0.27 kg/m^3 < 0.3); the screen looks at
    # the lowest and the highest node only, the rule at every node.
    env = ENVIRONMENTS["ISA, C_D table"]
    states = _orbit(50)
    states.upper_position[10] = [0.0, 0.0, 12_000.0]  # a 10 m segment 12 km up
    states.lower_position[10] = [0.0, 0.0, 11_990.0]
    assert _surely_plausible("density", states, env)
    assert _same(states, env) == []
    states.upper_position[20] = [0.0, 0.0, 13_000.0]
    states.lower_position[20] = [0.0, 0.0, 12_995.0]
    assert not _surely_plausible("density", states, env)
    (finding,) = _same(states, env)
    assert (finding.quantity, finding.count) == ("density", 1)
    # Both nodes of that state are below 0.3 kg/m^3: the lowest value is the upper node's.
    np.testing.assert_allclose(finding.low, IsaAir().density(13_000.0), rtol=0)
    np.testing.assert_allclose(finding.high, IsaAir().density(12_995.0), rtol=0)


def test_constant_cd_out_of_range_in_every_state() -> None:
    # C_D is the user's constant: implausible in every state of the chunk, as the rules say.
    env = Environment(WIND, UniformAir(1.225), ConstantDragCoefficient(5.0))
    (finding,) = _same(_orbit(100), env)
    assert (finding.quantity, finding.count, finding.low, finding.high) == ("cd", 100, 5.0, 5.0)

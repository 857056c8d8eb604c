"""The flexible tether of issue 22 (tetherdrag_cli.physics.flexible) against closed forms and an
independent solver.

Expected values come from:

- the closed-form catenary (no wind, no motion: weight only), in both modes
  (tests/physics/flexible_oracle.py, ``catenary``; checked against its own definition in
  test_flexible_oracle.py);
- the oracle (flexible_oracle.py, ``solve``): single shooting with scipy's DOP853 from the lower
  node, closed by MINPACK's hybrd, written from the issue's equations without the package's solver
  or its loads; its own error (two integration tolerances) is below 2e-9 of |D_ref| on every state
  here, a thousand times below the issue's 1e-6;
- the oracle's straight reference (the chord's loads by QUADPACK, split by the equivalent rule);
- symmetry (a rotation of the whole case about the vertical) and the taut limit (the flexible
  node forces tend to the straight ones like 1/T).
"""

from __future__ import annotations

import copy
import functools
import math
from typing import Any

import numpy as np
import pytest
from conftest import CASES
from flexible_oracle import (
    Shape,
    Straight,
    Tether,
    catenary,
    read_case,
    rotated_case,
    solve,
    straight,
    straight_error,
)

from tetherdrag_cli import load_case
from tetherdrag_cli.api import flexible_shape
from tetherdrag_cli.physics.flexible import FlexibleResult, solve_shapes
from tetherdrag_cli.physics.segment import SegmentStates

SHIPPED = read_case(CASES / "flexible-main-tether.toml")
#: The issue's contract on general states: node forces to 1e-6 of |D_ref|.
FORCE_TOLERANCE = 1e-6
MU = 0.019  # kg/m
G = 9.81  # m/s^2, the default gravity
KITE = [259.8076211353316, 0.0, 150.0]  # m, 300 m at 30 degrees, the shipped case's upper node


def variant(tether: dict[str, Any], **tables: dict[str, Any]) -> dict[str, Any]:
    """The shipped case with its ``[tether]`` (the density kept) and some tables replaced."""
    case = copy.deepcopy(SHIPPED)
    case["tether"] = {"density": 970.0, **tether}
    for name, table in tables.items():
        case[name] = {**case.get(name, {}), **table}
    return case


def rig(tether: dict[str, Any], **tables: dict[str, Any]) -> dict[str, Any]:
    """A rig turning at 0.3 rad/s about the vertical through the ground station: the upper node at
    (100, 0, 100) m moves with omega x q_u = (0, 30, 0) m/s; omega has a part along the chord."""
    segment = {"upper": {"position": [100.0, 0.0, 100.0], "velocity": [0.0, 30.0, 0.0]}}
    return variant({"angular_velocity": [0.0, 0.0, 0.3], **tether}, segment=segment, **tables)


#: General states with wind, weight and motion, in tension mode. ``issue-8ms``: the shipped case
#: in a wind of 8 m/s (test_the_issues_figures). ``reel-in``: the kite moves 4 m/s towards the
#: ground station and 5 m/s crosswind. ``secondary``: 17 m, 3 mm, both nodes airborne and moving.
#: ``uniform-oblique-exact``: a uniform wind at an angle, both nodes moving, exact norms
#: (epsilon = 0), C_D, air density, mass and gravity of its own. ``rig-omega``: a user's omega with a
#: part along the chord. ``rig-still-air``: no wind, no weight (drag from the rotation and the
#: centrifugal load only).
STATES: dict[str, dict[str, Any]] = {
    "main-3kN": variant({"tension": 3000.0}),
    "main-800N": variant({"tension": 800.0}),
    "issue-8ms-3kN": variant({"tension": 3000.0}, wind={"speed": 8.0}),
    "issue-8ms-800N": variant({"tension": 800.0}, wind={"speed": 8.0}),
    "reel-in-150N": variant(
        {"tension": 150.0},
        segment={"upper": {"position": KITE, "velocity": [-3.4641016151377544, 5.0, -2.0]}},
    ),
    "log-wind-2kN": variant(
        {"tension": 2000.0},
        wind={"profile": "log", "speed": 10.0, "reference_height": 10.0, "roughness": 0.1},
    ),
    "secondary-200N": variant(
        {"tension": 200.0},
        segment={
            "diameter": 0.003,
            "upper": {"position": [215.0, 12.0, 128.0], "velocity": [1.0, 41.0, -1.0]},
            "lower": {"position": [200.0, 10.0, 120.0], "velocity": [2.0, 35.0, 1.0]},
        },
    ),
    "uniform-oblique-exact-1500N": {
        "segment": {
            "diameter": 0.004,
            "upper": {"position": [180.0, 120.0, 200.0], "velocity": [-20.0, 25.0, 5.0]},
            "lower": {"position": [5.0, -3.0, 2.0], "velocity": [0.5, -0.3, 0.1]},
        },
        "drag": {"cd": 1.2, "epsilon": 0.0},
        "air": {"density": 1.1},
        "wind": {"profile": "uniform", "speed": 8.0, "direction": [0.6, 0.8, 0.0]},
        "tether": {"mass_per_length": 0.03, "tension": 1500.0, "gravity": 9.80665},
    },
    "rig-omega-1kN": rig({"tension": 1000.0}),
    "rig-still-air-300N": rig({"tension": 300.0, "gravity": 0.0}, wind={"profile": "uniform", "speed": 0.0}),
}
#: Length mode: the length the oracle found at a tension; the package must give the tension back.
LENGTH_STATES = {"main-3kN-length": "main-3kN", "reel-in-150N-length": "reel-in-150N"}


@functools.cache
def oracle(name: str) -> tuple[Shape, Straight]:
    """The oracle's shape of a state in tension mode, and its straight reference (cached)."""
    case = STATES[name]
    tether = Tether.from_case(case)
    shape = solve(tether, tension=case["tether"]["tension"])
    return shape, straight(tether, shape.length)


def case_of(name: str) -> dict[str, Any]:
    """The case of a state of STATES or LENGTH_STATES (a length state: the oracle's length)."""
    if name in STATES:
        return STATES[name]
    base = copy.deepcopy(STATES[LENGTH_STATES[name]])
    tether = {key: value for key, value in base["tether"].items() if key != "tension"}
    base["tether"] = {**tether, "length": oracle(LENGTH_STATES[name])[0].length}
    return base


@functools.cache
def package(name: str) -> FlexibleResult:
    """The package's shape of a state (cached)."""
    return flexible_shape(load_case(case_of(name)))


def force_differences(result: FlexibleResult, shape: Shape, scale: float) -> tuple[float, float]:
    """``|F_package - F_oracle| / scale`` at the upper and the lower node."""
    return (
        float(np.linalg.norm(result.upper[0] - shape.upper)) / scale,
        float(np.linalg.norm(result.lower[0] - shape.lower)) / scale,
    )


# --- the catenary: no wind, no motion -------------------------------------------------------

#: Chords above the ground (the deepest catenary stays above it) [m].
CHORDS = {
    "level": ((0.0, 0.0, 100.0), (100.0, 0.0, 100.0)),
    "main": ((0.0, 0.0, 200.0), (259.8076211353316, 30.0, 350.0)),
    "falling": ((10.0, -5.0, 160.0), (60.0, 40.0, 130.0)),
}


def still_case(name: str, **tether: float) -> dict[str, Any]:
    ql, qu = CHORDS[name]
    return {
        "segment": {"diameter": 0.005, "upper": {"position": list(qu)}, "lower": {"position": list(ql)}},
        "wind": {"profile": "uniform", "speed": 0.0},
        "tether": {"mass_per_length": MU, **tether},
    }


def assert_catenary(result: FlexibleResult, expected: Any) -> None:
    """End forces to 1e-8 of the end force's magnitude, the length to 1e-8."""
    assert result.converged.tolist() == [True]
    scale = max(np.linalg.norm(expected.upper), np.linalg.norm(expected.lower))
    np.testing.assert_allclose(result.upper[0], expected.upper, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(result.lower[0], expected.lower, rtol=0, atol=1e-8 * scale)
    assert result.length[0] == pytest.approx(expected.length, rel=1e-8)
    assert result.tension_upper[0] == pytest.approx(np.linalg.norm(expected.upper), rel=1e-8)
    assert result.tension_lower[0] == pytest.approx(np.linalg.norm(expected.lower), rel=1e-8)


@pytest.mark.parametrize("name", sorted(CHORDS))
@pytest.mark.parametrize("stretch", [1.001, 1.05, 1.5])
def test_catenary_given_the_length(name: str, stretch: float) -> None:
    """Length mode: 0.1 % to 50 % longer than the chord (a sag of 2 % to half the span)."""
    ql, qu = CHORDS[name]
    length = stretch * math.dist(ql, qu)
    expected = catenary(ql, qu, MU * G, length=length)
    assert_catenary(flexible_shape(load_case(still_case(name, length=length))), expected)


@pytest.mark.parametrize("name", sorted(CHORDS))
@pytest.mark.parametrize("stretch", [1.001, 1.05, 1.15])
def test_catenary_given_the_tension(name: str, stretch: float) -> None:
    """Tension mode: the tension of a catenary 0.1 % to 15 % longer than the chord (all on the taut
    branch: a longer tether would have a lower tension), the sag up to a quarter of the span."""
    ql, qu = CHORDS[name]
    tension = catenary(ql, qu, MU * G, length=stretch * math.dist(ql, qu)).tension
    expected = catenary(ql, qu, MU * G, tension=tension)
    assert expected.length == pytest.approx(stretch * math.dist(ql, qu), rel=1e-9)  # the taut branch
    assert_catenary(flexible_shape(load_case(still_case(name, tension=tension))), expected)


# --- the taut limit -----------------------------------------------------------------------


def test_taut_limit_tends_to_the_straight_reference() -> None:
    """The shipped state at 1 kN to 10 MN in one call: the normal parts of the flexible node forces
    tend to the straight reference's like 1/T (the oracle: T * error -> 21.07 N upper, 14.79 N lower
    on this state), and the straight forces are the oracle's straight reference."""
    case = load_case(STATES["main-3kN"])
    assert case.states is not None and case.tether is not None
    tensions = np.array([1e3, 1e4, 1e5, 1e6, 1e7])
    states = SegmentStates.from_arrays(
        *(np.repeat(getattr(case.states, key), len(tensions), axis=0) for key in STATE_KEYS),
        np.repeat(case.states.diameter, len(tensions)),
    )
    result = solve_shapes(states, case.environment, case.tether, case.epsilon, tension=tensions)
    assert result.converged.all()
    np.testing.assert_allclose(result.tension_upper, tensions, rtol=1e-12)
    for errors in (result.straight_error_upper, result.straight_error_lower):
        assert np.all(np.diff(errors) < 0)
        products = tensions * errors
        assert products[-1] == pytest.approx(products[-2], rel=2e-3)  # 1/T, the constant reached
        gaps = np.abs(products[:-1] / products[-1] - 1.0)
        assert np.all(np.diff(gaps) < 0) and gaps[1] < 0.05  # approached steadily, within 5 % from 10 kN on
    assert result.straight_error[-1] < 3e-6
    tether = Tether.from_case(STATES["main-3kN"])
    scale = float(np.linalg.norm(straight(tether, tether.chord_length).drag))
    np.testing.assert_allclose(result.drag_scale, scale, rtol=1e-10)
    for i, length in enumerate(result.length):
        ref = straight(tether, float(length))
        np.testing.assert_allclose(result.straight_upper[i], ref.upper, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(result.straight_lower[i], ref.lower, rtol=0, atol=1e-10 * scale)
    # The oracle at 10 MN: the package's normal parts against it, to the issue's tolerance.
    big = solve(tether, tension=1e7)
    for mine, theirs in ((result.upper_perp[-1], big.upper), (result.lower_perp[-1], big.lower)):
        np.testing.assert_allclose(mine, tether.normal_part(theirs), rtol=0, atol=FORCE_TOLERANCE * scale)


STATE_KEYS = ("upper_position", "lower_position", "upper_velocity", "lower_velocity")


# --- general states against the oracle -----------------------------------------------------


@pytest.mark.parametrize("name", [*STATES, *LENGTH_STATES])
def test_node_forces_match_the_oracle(name: str) -> None:
    """Node forces to 1e-6 of |D_ref| (the issue's contract), tensions and length likewise; the
    straight reference and its error are the oracle's; the estimate is honest and within the
    tolerance of a converged shape."""
    shape, ref = oracle(LENGTH_STATES.get(name, name))
    result = package(name)
    tether = shape.tether
    scale = float(np.linalg.norm(ref.drag))
    assert shape.error < 2e-9 * scale  # the oracle's own error, far below the tolerance
    assert result.converged.tolist() == [True] and result.reason == ("",)
    assert result.drag_scale[0] == pytest.approx(scale, rel=1e-10)
    differences = force_differences(result, shape, scale)
    assert max(differences) < FORCE_TOLERANCE, differences
    assert result.tension_upper[0] == pytest.approx(shape.tension, abs=FORCE_TOLERANCE * scale)
    assert result.tension_lower[0] == pytest.approx(np.linalg.norm(shape.lower), abs=FORCE_TOLERANCE * scale)
    assert result.length[0] == pytest.approx(shape.length, rel=FORCE_TOLERANCE)
    np.testing.assert_allclose(result.upper_perp[0], tether.normal_part(result.upper[0]), atol=1e-12 * scale)
    np.testing.assert_allclose(result.lower_perp[0], tether.normal_part(result.lower[0]), atol=1e-12 * scale)
    np.testing.assert_allclose(result.straight_upper[0], ref.upper, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(result.straight_lower[0], ref.lower, rtol=0, atol=1e-9 * scale)
    upper, lower = straight_error(shape, ref)
    assert result.straight_error_upper[0] == pytest.approx(upper, abs=2 * FORCE_TOLERANCE)
    assert result.straight_error_lower[0] == pytest.approx(lower, abs=2 * FORCE_TOLERANCE)
    # The estimate: an upper bound of the error wherever the oracle's own error is well below it,
    # and within the requested tolerance, since the shape says it converged.
    estimate = float(result.estimate[0])
    if shape.error / scale < 0.1 * max(differences):
        assert estimate >= max(differences)
    assert estimate <= result.tolerance


@pytest.mark.parametrize("name", ["main-3kN", "reel-in-150N", "rig-still-air-300N"])
def test_shape_matches_the_oracle(name: str) -> None:
    """The sampled shape: every sample point on the oracle's curve at its arc length."""
    shape, _ = oracle(name)
    result = package(name)
    path = shape.path()
    for s, point in zip(result.arc[0], result.positions[0], strict=True):
        piece = next(p for p in path.pieces if p.t[0] <= s <= p.t[-1] * (1 + 1e-12))
        expected = piece.sol(min(s, piece.t[-1]))[:3] + np.asarray(shape.tether.q_lower)
        np.testing.assert_allclose(point, expected, rtol=0, atol=1e-6 * shape.tether.chord_length)
    assert result.arc[0][0] == 0.0 and result.arc[0][-1] == pytest.approx(shape.length, rel=1e-9)
    np.testing.assert_allclose(
        result.positions[0][[0, -1]], [shape.tether.q_lower, shape.tether.q_upper], atol=1e-6
    )


def test_rotating_rig_in_still_air_without_weight() -> None:
    """The rig turning about the vertical, no wind, no weight: the loads are the drag of the
    rotation and the centrifugal load, both horizontal (omega is vertical, so are neither velocity
    nor r - q_l's whirl), so the node forces' vertical parts cancel; the drag holds the tether back
    against its motion (+y); and the forces are the oracle's independent integration (also in
    test_node_forces_match_the_oracle)."""
    shape, ref = oracle("rig-still-air-300N")
    result = package("rig-still-air-300N")
    scale = float(np.linalg.norm(ref.drag))
    total = result.upper[0] + result.lower[0]
    assert abs(total[2]) < 1e-9 * scale
    assert total[1] < -0.9 * scale
    assert max(force_differences(result, shape, scale)) < FORCE_TOLERANCE


@pytest.mark.parametrize("stretch", [1.05, 1.5])
def test_sag_of_the_catenary(stretch: float) -> None:
    """The sag, the largest distance of the shape from the chord, to 1e-9 of itself: the closed form's
    (maximised over the catenary's own curve)."""
    ql, qu = CHORDS["main"]
    length = stretch * math.dist(ql, qu)
    expected = catenary(ql, qu, MU * G, length=length).sag
    assert flexible_shape(load_case(still_case("main", length=length))).sag[0] == pytest.approx(
        expected, rel=1e-9
    )


@pytest.mark.parametrize("name", ["main-3kN", "reel-in-150N", "rig-still-air-300N"])
def test_sag_matches_the_oracle(name: str) -> None:
    """The sag to 1e-8 of itself: the oracle's (the largest distance over its dense output, refined by
    Brent's method)."""
    shape, _ = oracle(name)
    assert package(name).sag[0] == pytest.approx(shape.sag(), rel=1e-8)


def test_sag_to_the_display() -> None:
    """The sag at least to the 1e-4 of itself that a table shows (closed form, oracle)."""
    ql, qu = CHORDS["main"]
    length = 1.5 * math.dist(ql, qu)
    expected = catenary(ql, qu, MU * G, length=length).sag
    assert flexible_shape(load_case(still_case("main", length=length))).sag[0] == pytest.approx(
        expected, rel=1e-4
    )
    for name in ("main-3kN", "reel-in-150N", "rig-still-air-300N"):
        assert package(name).sag[0] == pytest.approx(oracle(name)[0].sag(), rel=1e-4)


# --- symmetry ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["main-3kN", "rig-omega-1kN"])
def test_rotating_the_whole_case_about_the_vertical_rotates_the_forces(name: str) -> None:
    """Positions, velocities, the wind's direction and omega turned by 0.7 rad about z: the node
    forces turn with them, lengths, tensions, sag and errors stay, to 1e-10."""
    angle = 0.7
    turn = np.array(
        [[math.cos(angle), -math.sin(angle), 0.0], [math.sin(angle), math.cos(angle), 0.0], [0, 0, 1]]
    )
    base, turned = package(name), flexible_shape(load_case(rotated_case(case_of(name), angle)))
    assert turned.converged.tolist() == [True]
    scale = float(max(np.linalg.norm(base.upper[0]), np.linalg.norm(base.lower[0])))
    for key in ("upper", "lower", "upper_perp", "lower_perp", "straight_upper", "straight_lower"):
        np.testing.assert_allclose(
            getattr(turned, key)[0], turn @ getattr(base, key)[0], rtol=0, atol=1e-10 * scale
        )
    for key in ("tension_upper", "tension_lower", "length", "sag", "drag_scale"):
        assert getattr(turned, key)[0] == pytest.approx(getattr(base, key)[0], rel=1e-10), key
    for key in ("straight_error_upper", "straight_error_lower"):
        assert getattr(turned, key)[0] == pytest.approx(
            getattr(base, key)[0], abs=1e-10 * scale / base.drag_scale[0]
        )


# --- the issue's figures -------------------------------------------------------------------


def test_the_issues_figures() -> None:
    """The issue's figures (an independent solver's, rounded): at 3 kN a sag of about 6 m and a
    straight-segment error of about 0.6 %, at 800 N about 2.4 %.

    The issue leaves part of its state open; the shipped case fills it in with a wind of 10 m/s at
    10 m, where the oracle gives a sag of 6.3 m but errors of 0.69 % and 2.83 %. With 8 m/s (the
    ``issue-8ms`` states) the oracle gives 6.1 m, 0.59 % and 2.43 %: the issue's figures to their
    rounding, which the package must meet there (and the oracle's values everywhere,
    test_node_forces_match_the_oracle)."""
    assert 5.5 <= package("main-3kN").sag[0] < 6.5
    at_3kn, at_800n = package("issue-8ms-3kN"), package("issue-8ms-800N")
    assert 5.5 <= at_3kn.sag[0] < 6.5
    assert 0.0055 <= at_3kn.straight_error[0] < 0.0065
    assert 0.0235 <= at_800n.straight_error[0] < 0.0245
    for name in ("issue-8ms-3kN", "issue-8ms-800N", "main-3kN", "main-800N"):
        shape, ref = oracle(name)
        expected = max(straight_error(shape, ref))
        assert package(name).straight_error[0] == pytest.approx(expected, abs=2 * FORCE_TOLERANCE)


# --- shapes that cannot be solved ----------------------------------------------------------


def assert_reported(result: FlexibleResult, state: int = 0) -> None:
    """Not converged, a reason, and NaN in place of every result."""
    assert not result.converged[state]
    assert result.reason[state].strip()
    for key in (
        "upper",
        "lower",
        "upper_perp",
        "lower_perp",
        "tension_upper",
        "tension_lower",
        "length",
        "sag",
    ):
        assert np.all(np.isnan(getattr(result, key)[state])), key


def test_a_length_equal_to_the_chord_under_transverse_loads_is_reported() -> None:
    """A tether no longer than its chord cannot carry the drag and weight across it (the tension
    would be infinite)."""
    case = load_case(STATES["main-3kN"])
    assert case.states is not None and case.tether is not None
    result = solve_shapes(case.states, case.environment, case.tether, case.epsilon, length=case.states.length)
    assert_reported(result)


def test_a_tension_below_every_shape_is_reported_beside_a_good_state() -> None:
    """The reel-in state at 40 N: no shape has an upper tension below about 61.3 N (the oracle in
    length mode: 80 N at 311.3 m, 61.75 N at 328 m, 61.30 N at 335 m, 62.5 N at 345 m); in one call
    with the same state at 150 N, which is solved as alone."""
    case = load_case(STATES["reel-in-150N"])
    assert case.states is not None and case.tether is not None
    two = SegmentStates.from_arrays(
        *(np.repeat(getattr(case.states, key), 2, axis=0) for key in STATE_KEYS),
        np.repeat(case.states.diameter, 2),
    )
    result = solve_shapes(two, case.environment, case.tether, case.epsilon, tension=np.array([150.0, 40.0]))
    assert result.converged.tolist() == [True, False]
    assert result.reason[0] == ""
    assert_reported(result, 1)
    shape, ref = oracle("reel-in-150N")
    scale = float(np.linalg.norm(ref.drag))
    assert float(np.linalg.norm(result.upper[0] - shape.upper)) < FORCE_TOLERANCE * scale


def test_a_shape_through_the_ground_is_reported() -> None:
    """The reel-in state with 360 m of tether: the oracle's shape (wind zero below the ground, no
    ground contact in the model) dips 1.7 m below the ground station; not a shape to print."""
    case = copy.deepcopy(STATES["reel-in-150N"])
    case["tether"] = {"density": 970.0, "length": 360.0}
    tether = Tether.from_case(case)
    shape = solve(tether, length=360.0)
    _, points = shape.path().positions(tether, 400)
    assert points[:, 2].min() < -1.0  # the oracle: -1.70 m
    assert_reported(flexible_shape(load_case(case)))

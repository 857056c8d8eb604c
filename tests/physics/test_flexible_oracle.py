"""The oracle of the flexible tether (tests/physics/flexible_oracle.py) checked on its own.

Before it judges the package's solver (test_flexible_shape.py), the oracle must meet closed forms
and itself by another method: the catenary's closed form against its own definition (through both
points, of its length, with its tension), the shooting against the catenary in both modes (the
drag off: no wind, no motion), the explicit DOP853 against the implicit Radau on the shipped case
(the drag singular at the ground node), and the straight reference against its closed form in a
uniform wind.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import CASES
from flexible_oracle import (
    Tether,
    Wind,
    catenary,
    chord_drag,
    integrate,
    read_case,
    solve,
    straight,
)

MU = 0.019  # kg/m, the shipped case's Dyneema tether
G = 9.81

#: Chords of the catenary checks [m]: level, the shipped main tether's, falling, nearly vertical.
CHORDS = {
    "level": ((0.0, 0.0, 0.0), (100.0, 0.0, 0.0)),
    "main": ((0.0, 0.0, 0.0), (259.8076211353316, 30.0, 150.0)),
    "falling": ((10.0, -5.0, 20.0), (60.0, 40.0, -10.0)),
    "steep": ((0.0, 0.0, 0.0), (8.0, 0.0, 200.0)),
}
#: Lengths over the chord: taut, sagging, deep (a third of the span hangs below the chord).
STRETCHES = (1.001, 1.05, 1.5)


def still(q_lower: tuple[float, float, float], q_upper: tuple[float, float, float]) -> Tether:
    """A tether of weight only: no wind, nodes at rest."""
    return Tether(q_lower, q_upper, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.005, MU, Wind("uniform", 0.0))


@pytest.mark.parametrize("name", sorted(CHORDS))
@pytest.mark.parametrize("stretch", STRETCHES)
def test_catenary_closed_form_meets_its_definition(name: str, stretch: float) -> None:
    """z = a cosh((x - x0)/a) + C through both points, of the given length; the tension at the upper
    point gives back the same catenary (taut branch); the node forces carry the whole weight."""
    ql, qu = CHORDS[name]
    length = stretch * math.dist(ql, qu)
    cat = catenary(ql, qu, MU * G, length=length)
    h = math.hypot(qu[0] - ql[0], qu[1] - ql[1])
    rise = cat.a * (math.cosh((h - cat.x0) / cat.a) - math.cosh(cat.x0 / cat.a))
    assert rise == pytest.approx(qu[2] - ql[2], abs=1e-10 * length)
    assert cat.length == pytest.approx(length, rel=1e-13)
    total = cat.upper + cat.lower  # the tether's weight, carried by the two nodes
    np.testing.assert_allclose(total, [0.0, 0.0, -MU * G * length], atol=1e-11 * cat.tension)
    again = catenary(ql, qu, MU * G, tension=cat.tension)
    # One tension, two catenaries: the taut one (a longer tether has a lower upper tension) is
    # the one catenary(tension=) gives; of a slack one it gives the shorter, taut twin.
    taut = catenary(ql, qu, MU * G, length=length * (1 + 1e-6)).tension < cat.tension
    if taut:
        assert again.length == pytest.approx(length, rel=1e-10)
    else:
        assert again.length < length * (1 - 1e-6)
        assert again.tension == pytest.approx(cat.tension, rel=1e-12)
    assert taut or stretch > 1.001  # the nearly straight ones are all taut


@pytest.mark.parametrize("name", sorted(CHORDS))
@pytest.mark.parametrize("stretch", STRETCHES)
def test_oracle_meets_catenary_in_both_modes(name: str, stretch: float) -> None:
    """Shooting with no drag is the catenary: end forces to 1e-11 of the end force, both modes."""
    ql, qu = CHORDS[name]
    tether = still(ql, qu)
    cat = catenary(ql, qu, MU * G, length=stretch * tether.chord_length)
    scale = max(np.linalg.norm(cat.upper), np.linalg.norm(cat.lower))
    by_length = solve(tether, length=cat.length)
    np.testing.assert_allclose(by_length.upper, cat.upper, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(by_length.lower, cat.lower, rtol=0, atol=1e-11 * scale)
    assert by_length.error < 1e-10 * scale
    taut = catenary(ql, qu, MU * G, tension=cat.tension)
    by_tension = solve(tether, tension=cat.tension)
    assert by_tension.length == pytest.approx(taut.length, rel=1e-11)
    np.testing.assert_allclose(by_tension.upper, taut.upper, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(by_tension.lower, taut.lower, rtol=0, atol=1e-11 * scale)


def test_oracle_sag_is_the_catenarys() -> None:
    """The largest distance from the chord, from the dense output, against the closed form's."""
    ql, qu = CHORDS["main"]
    tether = still(ql, qu)
    cat = catenary(ql, qu, MU * G, length=1.05 * tether.chord_length)
    assert solve(tether, length=cat.length).sag() == pytest.approx(cat.sag, rel=1e-8)


def test_explicit_and_implicit_integrations_agree_at_a_singular_ground_node() -> None:
    """The shipped case (ground node in a power-law wind: drag ~ s^0.28 there) integrated from the
    oracle's T(0) by DOP853 and by Radau (implicit, order 5): the same end, to Radau's tolerance."""
    tether = Tether.from_case(read_case(CASES / "flexible-main-tether.toml"))
    shape = solve(tether, tension=3000.0)
    scale = float(np.linalg.norm(straight(tether, shape.length).drag))
    assert shape.error < 1e-9 * scale  # its own estimate: the two tolerances agree
    radau = integrate(tether, shape.tension_lower, shape.length, 1e-11, method="Radau").end
    np.testing.assert_allclose(radau[:3], tether.chord, rtol=0, atol=1e-11 * 300 * 10)
    np.testing.assert_allclose(-radau[3:], shape.upper, rtol=0, atol=1e-10 * scale)


def test_straight_reference_closed_form_in_uniform_wind() -> None:
    """Nodes at rest in a uniform wind: the apparent velocity is the wind everywhere, so
    D = C_D rho/2 d L |c x u| u, the moment is zero, and the weight mu L_t g is split in halves."""
    wind = Wind("uniform", 8.0, direction=(0.8, 0.6, 0.0))
    tether = Tether((0.0, 0.0, 10.0), (120.0, -40.0, 90.0), (0.0,) * 3, (0.0,) * 3, 0.004, MU, wind)
    u = 8.0 * np.array([0.8, 0.6, 0.0])
    c = tether.axis
    drag = 1.0 * 1.225 / 2 * 0.004 * tether.chord_length * np.linalg.norm(np.cross(c, u)) * u
    ref = straight(tether, 160.0)
    np.testing.assert_allclose(ref.drag, drag, rtol=1e-13)
    half = (drag + np.array([0.0, 0.0, -MU * G * 160.0])) / 2
    np.testing.assert_allclose(ref.upper, half, rtol=1e-13)
    np.testing.assert_allclose(ref.lower, half, rtol=1e-13)


def test_loads_of_the_ode_are_the_straight_references_on_the_chord() -> None:
    """The oracle's two load implementations, the ODE's (plain floats, the material velocity
    v_l + omega x (r - q_l) + (s/L_t)((v_u - v_l).c) c) and the straight reference's (numpy, the
    velocity v_l + phi (v_u - v_l)), agree on the chord of a straight tether (L_t = L, T along c,
    eps = 0) in the shipped case's wind and motion; weight and centrifugal load on top."""
    tether = replace(Tether.from_case(read_case(CASES / "flexible-main-tether.toml")), epsilon=0.0)
    big_l = tether.chord_length
    rhs, drag_only = tether.loads(big_l), replace(tether, mass_per_length=0.0).loads(big_l)
    for phi in (0.01, 0.3, 0.77, 1.0):
        y = np.concatenate([phi * tether.chord, 1000.0 * tether.axis])
        drag = -np.asarray(drag_only(phi * big_l, y)[3:])
        np.testing.assert_allclose(
            drag, chord_drag(tether, phi) / big_l, rtol=1e-14, atol=1e-14 * np.linalg.norm(drag)
        )
        whirl = np.cross(tether.omega, np.cross(tether.omega, phi * tether.chord))
        rest = -tether.mass_per_length * (np.array([0.0, 0.0, G]) + whirl)
        np.testing.assert_allclose(-np.asarray(rhs(phi * big_l, y)[3:]) - drag, rest, rtol=1e-13, atol=1e-13)


def test_oracle_modes_agree() -> None:
    """The oracle in length mode, given the length it found at 3 kN on the shipped case, gives the
    3 kN back (from its own taut-string guess, not the tension-mode solution)."""
    tether = Tether.from_case(read_case(CASES / "flexible-main-tether.toml"))
    by_tension = solve(tether, tension=3000.0)
    by_length = solve(tether, length=by_tension.length)
    scale = float(np.linalg.norm(straight(tether, by_tension.length).drag))
    assert by_length.tension == pytest.approx(3000.0, abs=1e-9 * scale)
    np.testing.assert_allclose(by_length.upper, by_tension.upper, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(by_length.lower, by_tension.lower, rtol=0, atol=1e-9 * scale)

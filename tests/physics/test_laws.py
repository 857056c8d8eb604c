"""The drag laws ('note' and 'crossflow'), their references against closed forms and an
independent 30-digit integration, and the classic quarter estimate (through the library; the
command line's JSON, table and messages: tests/cli/test_cli_laws.py)."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from conftest import CASES, random_states
from independent_env import (
    awebox_cd,
    axial_roots,
    isa_density,
    isa_viscosity,
    literal_element_drag,
    make_integrand,
    mp_integrate,
    table_wind,
    white_cd,
)
from numpy.testing import assert_allclose

from tetherdrag_cli.api import evaluate_case, evaluation_warnings
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.drag_coefficient import AweboxPiecewise, ConstantDragCoefficient, White
from tetherdrag_cli.physics.elements import drag_density, element_drag
from tetherdrag_cli.physics.environment import (
    Environment,
    IsaAir,
    PowerWind,
    TableWind,
    UniformAir,
    UniformWind,
)
from tetherdrag_cli.physics.laws import CrossflowLaw, NoteLaw
from tetherdrag_cli.physics.models import QUANTITIES, evaluate_states, quarter_estimate
from tetherdrag_cli.physics.reference import reference_load
from tetherdrag_cli.physics.segment import SegmentStates


def _env(wind=None, law=None, air=None, cd=None) -> Environment:
    return Environment(
        wind or PowerWind(10.0, 10.0, 0.15, (0.8, 0.6, 0.0)),
        air or UniformAir(1.225),
        cd or ConstantDragCoefficient(1.0),
        law or NoteLaw(),
    )


def _axial_removed(f: np.ndarray, axis: np.ndarray) -> np.ndarray:
    e = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    e = e.reshape(e.shape[0], *([1] * (f.ndim - 2)), 3)
    return f - np.sum(f * e, axis=-1, keepdims=True) * e


def test_default_law_is_the_note() -> None:
    env = Environment(UniformWind(1.0), UniformAir(), ConstantDragCoefficient())
    assert env.law == NoteLaw() and env.law.name == "note"


def test_laws_agree_when_the_apparent_wind_is_perpendicular() -> None:
    # Tether along z at rest, uniform wind along x: u_a is perpendicular to the tether, sin(theta)
    # = 1, u_perp = u_a: both laws give C_D (rho/2) d L U^2 along x, exactly (note's worked scale).
    states = SegmentStates.from_arrays([0, 0, 150], [0, 0, 50], [0, 0, 0], [0, 0, 0], 0.004)
    expected = 1.0 * 1.225 / 2 * 0.004 * 100.0 * 12.0**2
    for law in (NoteLaw(), CrossflowLaw()):
        ref = reference_load(states, _env(UniformWind(12.0), law))
        assert_allclose(ref.load.total[0], [expected, 0, 0], rtol=1e-14, atol=1e-14 * expected)
        d = element_drag(states, _env(UniformWind(12.0), law), 7, epsilon=0.0).sum(axis=1)
        assert_allclose(d[0], [expected, 0, 0], rtol=1e-14, atol=1e-14 * expected)


def test_crossflow_is_the_note_without_its_axial_part(rng: np.random.Generator) -> None:
    # Derivation: with exact norms, the note's density is f_n = C (rho/2) d l_perp |u_a| u_a with
    # l_perp |u_a| = L |u_a| sin(theta) = L |u_perp|, so f_n = C (rho/2) d L |u_perp| u_a, while the
    # cross-flow law gives f_c = C (rho/2) d L |u_perp| u_perp. Hence f_c = f_n - (f_n . e) e:
    # |f_c| = sin(theta) |f_n|, the expected factor, and f_c is perpendicular to the tether.
    # The identity holds pointwise, so for the element models with eps = 0 and for the reference
    # (e is constant along a segment), whatever the wind, air and C_D(Re).
    states = random_states(rng, 6, above_ground=False)
    for extra in ({}, {"air": IsaAir(), "cd": AweboxPiecewise()}):
        note, cross = _env(law=NoteLaw(), **extra), _env(law=CrossflowLaw(), **extra)
        phi = rng.uniform(0, 1, (6, 9))
        fn = drag_density(states, phi, note)
        fc = drag_density(states, phi, cross)
        scale = np.abs(fn).max()
        assert_allclose(fc, _axial_removed(fn, states.axis), rtol=0, atol=1e-13 * scale)
        # the factor sin(theta) on the magnitude
        ua = fn / np.linalg.norm(fn, axis=-1, keepdims=True)
        e = states.axis / states.length[:, None]
        sin_theta = np.sqrt(1 - np.einsum("mpk,mk->mp", ua, e) ** 2)
        assert_allclose(np.linalg.norm(fc, axis=-1), sin_theta * np.linalg.norm(fn, axis=-1), rtol=1e-10)
        # element models (eps = 0) and the reference
        dn = element_drag(states, note, 5, epsilon=0.0)
        dc = element_drag(states, cross, 5, epsilon=0.0)
        assert_allclose(dc, _axial_removed(dn, states.axis), rtol=0, atol=1e-13 * np.abs(dn).max())
        rn, rc = reference_load(states, note), reference_load(states, cross)
        assert rn.converged.all() and rc.converged.all()
        for a, b in ((rn.load.total, rc.load.total), (rn.load.first_moment, rc.load.first_moment)):
            assert_allclose(b, _axial_removed(a, states.axis), rtol=0, atol=1e-12 * np.abs(a).max())


@pytest.mark.parametrize("angle", [90.0, 60.0, 30.0, 5.0, 0.0])
def test_crossflow_closed_form_with_tangential_drag(angle: float) -> None:
    # Tether at rest at angle theta to a uniform wind U along x, in the x-z plane:
    # D = C_D (rho/2) d L U^2 sin^2(theta) n + ct pi (rho/2) d L U^2 cos^2(theta) e, n the unit of
    # u_perp = U (x - cos(theta) e) (MoorDyn's convention: ct on the surface area pi d L).
    # M1 = D/2 (uniform along the segment). The note's law gives C_D (rho/2) d L U^2 sin(theta) x.
    th, u, length, d, ct = math.radians(angle), 9.0, 120.0, 0.005, 0.05
    e = np.array([math.cos(th), 0.0, math.sin(th)])
    states = SegmentStates.from_arrays(
        40 * np.array([0, 0, 1]) + length * e, [0, 0, 40], [0, 0, 0], [0, 0, 0], d
    )
    half = 1.225 / 2 * d * length * u * u
    perp = np.array([1.0, 0, 0]) - math.cos(th) * e
    expected = half * math.sin(th) * perp + ct * math.pi * half * math.cos(th) ** 2 * e  # |perp| = sin(theta)
    env = _env(UniformWind(u), CrossflowLaw(ct))
    ref = reference_load(states, env)
    assert_allclose(ref.load.total[0], expected, rtol=1e-13, atol=1e-14 * half)
    assert_allclose(ref.load.first_moment[0], expected / 2, rtol=1e-13, atol=1e-14 * half)
    elements = element_drag(states, env, 4, epsilon=0.0).sum(axis=1)[0]
    assert_allclose(elements, expected, rtol=1e-13, atol=1e-14 * half)
    note = reference_load(states, _env(UniformWind(u), NoteLaw())).load.total[0]
    assert_allclose(note, [half * math.sin(th), 0, 0], rtol=1e-13, atol=1e-14 * half)


def test_crossflow_smoothing_at_parallel_flow() -> None:
    # Tether parallel to the wind: u_perp = 0. The element model's smooth norm gives
    # C_D (rho/2) d L eps * u_perp = 0 (no 0/0), plus the tangential term with |u_par|_eps.
    states = SegmentStates.from_arrays([100, 0, 50], [0, 0, 50], [0, 0, 0], [0, 0, 0], 0.004)
    d = element_drag(states, _env(UniformWind(10.0), CrossflowLaw(0.02)), 3, epsilon=1e-6).sum(axis=1)[0]
    expected = 0.02 * math.pi * 1.225 / 2 * 0.004 * 100 * math.sqrt(100 + 1e-12) * 10.0
    assert np.all(np.isfinite(d))
    assert_allclose(d, [expected, 0, 0], rtol=1e-12, atol=1e-15)


def _mp_wind(wind) -> object:
    if isinstance(wind, TableWind):
        return table_wind(wind.heights, wind.velocities)
    assert isinstance(wind, PowerWind)
    unit = np.asarray(wind.direction) / np.linalg.norm(wind.direction)

    def power(z):
        s = wind.speed * (z / wind.reference_height) ** mpmath.mpf(wind.exponent) if z > 0 else mpmath.mpf(0)
        return [s * float(c) for c in unit]

    return power


CONFIGS = {
    "note, ISA, White, table wind": (NoteLaw(), "white", True),
    "crossflow, ISA, awebox, table wind": (CrossflowLaw(), "awebox", True),
    "crossflow ct, uniform air, White, power": (CrossflowLaw(0.05), "white", False),
    "note, uniform air, awebox, power": (NoteLaw(), "awebox", False),
}


def _config(label: str):
    law, cd_name, table = CONFIGS[label]
    if table:
        heights = (0.0, 20.0, 60.0, 150.0, 400.0)
        velocities = ((0.0, 0.0, 0.0), (6.0, 1.0, 0.0), (8.0, 2.5, 0.2), (10.0, 3.0, 0.0), (12.0, 1.0, 0.0))
        wind = TableWind(heights, velocities)
        air = IsaAir()
        rho, mu = isa_density, isa_viscosity
    else:
        wind = PowerWind(10.0, 10.0, 0.15, (0.6, 0.8, 0.0))
        air = UniformAir(1.225, 1.789e-5)
        rho, mu = (lambda z: mpmath.mpf(1.225)), (lambda z: mpmath.mpf(1.789e-5))
    cd = White() if cd_name == "white" else AweboxPiecewise(0.1)
    cd_mp = white_cd if cd_name == "white" else (lambda re: awebox_cd(re, 0.1))
    env = Environment(wind, air, cd, law)
    ct = law.ct if isinstance(law, CrossflowLaw) else 0.0
    return env, rho, mu, cd_mp, ("note" if isinstance(law, NoteLaw) else "crossflow"), ct


def _breakpoints(states: SegmentStates, i: int, heights) -> list[float]:
    zl, zu = states.lower_position[i, 2], states.upper_position[i, 2]
    return [float((h - zl) / (zu - zl)) for h in heights if zu != zl and 0 < (h - zl) / (zu - zl) < 1]


@pytest.mark.parametrize("label", sorted(CONFIGS))
def test_reference_against_independent_integration(rng: np.random.Generator, label: str) -> None:
    # 20-digit tanh-sinh integration of the independent scalar integrand (tests/independent_env.py:
    # its own ISA, table interpolation, correlations and laws), split at the table heights and, for
    # ct > 0, where the axial apparent velocity changes sign (found by root finding there; the
    # package's reference must find that kink by bisection). Random generic 3D states above ground.
    env, rho, mu, cd_mp, law, ct = _config(label)
    states = random_states(rng, 2)
    ref = reference_load(states, env)
    assert ref.converged.all()
    heights = env.wind.kink_heights if isinstance(env.wind, TableWind) else ()
    for i in range(len(states)):
        f = make_integrand(
            states.upper_position[i], states.lower_position[i], states.upper_velocity[i],
            states.lower_velocity[i], float(states.diameter[i]), _mp_wind(env.wind), rho, mu, cd_mp, law, ct=ct,
        )  # fmt: skip
        points = _breakpoints(states, i, heights)
        if ct > 0.0:  # |u_par| u_par is only C1 where u_par changes sign: tell tanh-sinh where
            points += axial_roots(
                states.upper_position[i], states.lower_position[i], states.upper_velocity[i],
                states.lower_velocity[i], _mp_wind(env.wind),
            )  # fmt: skip
        total, first = mp_integrate(f, points, dps=20)  # 20 digits: 8 orders below the tolerance
        scale = np.linalg.norm(total)
        assert_allclose(ref.load.total[i], total, rtol=0, atol=1e-12 * scale)
        assert_allclose(ref.load.first_moment[i], first, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("label", sorted(CONFIGS))
@pytest.mark.parametrize("n", [1, 4])
def test_elements_against_literal_implementation(rng: np.random.Generator, label: str, n: int) -> None:
    # The element model, element by element, from the independent integrand evaluated at each
    # midpoint with the smooth norm (eps = 1e-3, large enough that a misplaced smoothing shows), the
    # length smoothing N eps of eq. (9), and C_D at the element's Reynolds number rho |u_a|_eps d / mu.
    env, rho, mu, cd_mp, law, ct = _config(label)
    states = random_states(rng, 3)
    eps = 1e-3
    drag = element_drag(states, env, n, epsilon=eps)
    for i in range(len(states)):
        f = make_integrand(
            states.upper_position[i], states.lower_position[i], states.upper_velocity[i],
            states.lower_velocity[i], float(states.diameter[i]), _mp_wind(env.wind), rho, mu, cd_mp, law, ct=ct,
        )  # fmt: skip
        with mpmath.workdps(30):
            expected = literal_element_drag(f, n, eps)
        assert_allclose(drag[i], expected, rtol=1e-11, atol=1e-13 * np.abs(expected).max())


# --- the classic quarter estimate ----------------------------------------------------------------


@pytest.mark.parametrize("elevation", [90.0, 30.0])
@pytest.mark.parametrize("law", [NoteLaw(), CrossflowLaw()])
def test_quarter_rule_case(elevation: float, law) -> None:
    # Segment pinned at the ground (lower node at rest at the origin), no wind, the upper node
    # moving at v perpendicular to the tether: the apparent speed is linear in height, phi v, and
    # perpendicular to the tether (both laws agree). In units of C_D (rho/2) d L v^2:
    #   D* = int phi^2 = 1/3,  M1* = int phi^3 = 1/4,  so the moment-consistent pair (equivalent
    #   split, all perpendicular) is F_u = M1* = 1/4 and F_l = D* - M1* = 1/12.
    # The quarter estimate: F_u = |u_a,u| u_a,u / 4 = 1/4 exactly, F_l = 0. Its errors (normalised
    # by |D*| = 1/3): total 1/12 / (1/3) = 1/4, upper 0, lower 1/4; moment: the estimate's
    # (t/2) x F_u = L/8 against t x (M1* - D*/2) = L/12, error (1/24) / (1/3) = 1/8.
    b = math.radians(elevation)
    length, v, d, rho = 80.0, 30.0, 0.004, 1.2
    e = np.array([math.cos(b), 0.0, math.sin(b)])
    normal = np.array([-math.sin(b), 0.0, math.cos(b)])
    states = SegmentStates.from_arrays(length * e, [0, 0, 0], v * normal, [0, 0, 0], d)
    env = Environment(UniformWind(0.0), UniformAir(rho), ConstantDragCoefficient(1.1), law)
    unit = 1.1 * rho / 2 * d * length * v * v
    ev = evaluate_states(states, env, n_elements=10, epsilon=0.0)
    ref = ev.reference_forces
    # u_a = -phi v normal, so every force points along -normal
    assert_allclose(ref.upper[0], -unit / 4 * normal, rtol=1e-14, atol=1e-14 * unit)
    assert_allclose(ref.lower[0], -unit / 12 * normal, rtol=1e-13, atol=1e-14 * unit)
    quarter = ev.estimates["quarter"]
    assert_allclose(quarter.forces.upper[0], -unit / 4 * normal, rtol=1e-14, atol=1e-14 * unit)
    assert np.all(quarter.forces.lower[0] == 0.0)
    assert_allclose(quarter.forces.total[0], quarter.forces.upper[0], rtol=0, atol=0)
    err = quarter.error
    assert_allclose(
        [err["total"][0], err["upper"][0], err["lower"][0], err["moment"][0]],
        [1 / 4, 0, 1 / 4, 1 / 8],
        atol=1e-13,
    )


def test_quarter_uses_the_upper_node_environment() -> None:
    # ISA density and White's C_D at the upper node's height and Reynolds number: F_u =
    # C_D(Re_u) rho(z_u)/2 d L |u_a,u| u_a,u / 4, with the full length L (not l_perp).
    states = SegmentStates.from_arrays([100, 0, 500], [0, 0, 0], [0, 20, 0], [0, 0, 0], 0.006)
    wind = PowerWind(10.0, 10.0, 0.2)
    env = Environment(wind, IsaAir(), White())
    ua = wind.velocity(500.0) - np.array([0, 20, 0])
    speed = np.linalg.norm(ua)
    rho = float(IsaAir().density(500.0))
    re = rho * speed * 0.006 / float(IsaAir().viscosity(500.0))
    length = math.hypot(100, 500)
    expected = (1 + 10 * re ** (-2 / 3)) * rho / 2 * 0.006 * length * speed * ua / 4
    assert_allclose(quarter_estimate(states, env).upper[0], expected, rtol=1e-14)


def test_quarter_of_the_worked_example() -> None:
    # What `evaluate --json` shows of the estimate (its "kind" and the table: tests/cli/test_cli_laws.py).
    ev = evaluate_case(load_case(CASES / "note-worked-example.toml"))
    q = ev.estimates["quarter"]
    # worked example: F_u = 64/4 = 16 = the reference's upper node (1/4 in units of 64);
    # errors 1/4 (total), 0 (upper), 1/4 (lower), 1/8 (moment)
    assert q.forces.upper[0].tolist() == [16.0, 0.0, 0.0] and q.forces.lower[0].tolist() == [0.0, 0.0, 0.0]
    assert {k: float(q.error[k][0]) for k in QUANTITIES} == pytest.approx(
        {"total": 0.25, "upper": 0.0, "lower": 0.25, "moment": 0.125}, abs=1e-14
    )
    assert set(ev.models) == {"split", "single", "multi"}  # the estimate is not a model
    assert ev.law == "note"


# --- shipped cases -------------------------------------------------------------------------------


def test_crossflow_case_against_the_note_case() -> None:
    # cases/crossflow-near-parallel-tether.toml is near-parallel-tether.toml with the cross-flow law
    # and ct = 0.05: its reference equals the note's reference without the axial part, plus the
    # tangential term (checked here with ct = 0 through the identity, and the ct term separately).
    cross = load_case(CASES / "crossflow-near-parallel-tether.toml")
    note = load_case(CASES / "near-parallel-tether.toml")
    assert (
        cross.environment.law == CrossflowLaw(0.05) and cross.states is not None and note.states is not None
    )
    assert_allclose(cross.states.axis, note.states.axis)
    no_ct = Environment(
        cross.environment.wind, cross.environment.air, cross.environment.drag_coefficient, CrossflowLaw()
    )
    rc, rn = reference_load(cross.states, no_ct), reference_load(note.states, note.environment)
    assert_allclose(
        rc.load.total,
        _axial_removed(rn.load.total, note.states.axis),
        atol=1e-12 * np.abs(rn.load.total).max(),
    )
    ev = evaluate_case(cross)  # what `evaluate --json` shows: "law", "reference"."converged", "warnings"
    assert (
        ev.law == "crossflow"
        and bool(ev.reference.converged[0]) is True
        and evaluation_warnings(cross, ev, 0) == []
    )


@pytest.mark.parametrize(
    "name",
    [
        "isa-reynolds-main-tether",
        "table-wind-main-tether",
        "crossflow-near-parallel-tether",
        "cd-table-main-tether",
    ],
)
def test_new_cases_evaluate(name: str) -> None:
    ev = evaluate_case(load_case(CASES / f"{name}.toml"))  # raises where `evaluate` would exit non-zero
    assert bool(ev.reference.converged[0]) is True
    assert ev.models["multi"].error["total"][0] < 0.02


def test_angle_figure_numbers_are_the_closed_forms() -> None:
    # docs/figures/drag-law-angle.png, in units of C_D (rho/2) d L |u_a|^2: note along u_a
    # sin(theta), nothing across; crossflow along sin^3(theta), across sin^2(theta) cos(theta)
    # (|D| = sin^2(theta)); with ct the axial pi ct cos^2(theta) adds cos(theta) of it along u_a and
    # -sin(theta) of it across (the axial unit is cos(theta) u_a-hat - sin(theta) n-hat).
    from tetherdrag_cli.figures.drag_coefficient import law_angle_dependence

    angles = np.linspace(0.0, 90.0, 19)
    th = np.radians(angles)
    curves = law_angle_dependence(angles, ct=0.05)
    along, across = curves["note (eq. 10)"]
    assert_allclose(along, np.sin(th), atol=1e-15)
    assert_allclose(across, 0.0, atol=1e-15)
    along, across = curves["crossflow"]
    assert_allclose(along, np.sin(th) ** 3, atol=1e-15)
    assert_allclose(across, np.sin(th) ** 2 * np.cos(th), atol=1e-15)
    along, across = curves["crossflow, ct = 0.05"]
    axial = 0.05 * np.pi * np.cos(th) ** 2
    assert_allclose(along, np.sin(th) ** 3 + axial * np.cos(th), atol=1e-15)
    assert_allclose(across, np.abs(np.sin(th) ** 2 * np.cos(th) - axial * np.sin(th)), atol=1e-15)

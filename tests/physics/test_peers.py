"""The tool configured like each peer reproduces that peer's own formula (tests/peers.py).

Oracle: each peer's discretisation written from its public source, particle by particle, with
the particle forces lumped to the two end nodes by linear interpolation. Tolerance 1e-14
relative to |D| (the two sides sum the same terms in different orders; measured <= 2.7e-15 on
20 states, N = 1, 3, 10), with the tool's smoothing epsilon = 0 (the peers use exact norms).
"""

from __future__ import annotations

import numpy as np
import pytest
from peers import kps4, lump, makani, moordyn, power_wind, symbolic_awe_model

from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.environment import Environment, PowerWind, UniformAir
from tetherdrag_cli.physics.laws import CrossflowLaw, NormalLaw, NoteLaw
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.segment import SegmentStates

RHO, CD, U_REF, ALPHA = 1.2, 1.1, 9.0, 0.14
DIRECTION = (0.8, 0.6, 0.0)


def _states(rng: np.random.Generator, count: int = 8) -> list[tuple[list[float], ...]]:
    """Main tethers from the ground at rest and airborne segments, kites moving crosswind."""
    out = []
    for k in range(count):
        ql = [0.0, 0.0, 0.0] if k % 2 == 0 else list(rng.uniform(20, 150, 3))
        qu = [ql[0] + rng.uniform(50, 300), ql[1] + rng.uniform(-100, 100), ql[2] + rng.uniform(30, 300)]
        vl = [0.0, 0.0, 0.0] if k % 2 == 0 else list(rng.normal(size=3) * 4)
        vu = list(rng.normal(size=3) * 25)
        out.append((qu, ql, vu, vl))
    return out


def _tool(qu, ql, vu, vl, d, n, law, quadrature, rule="lever"):
    env = Environment(
        PowerWind(U_REF, 10.0, ALPHA, DIRECTION), UniformAir(RHO), ConstantDragCoefficient(CD), law
    )
    s = SegmentStates.from_arrays(qu, ql, vu, vl, d)
    ev = evaluate_states(
        s, env, n, 0.0, rule, models=["split", "multi"], reference=False, estimates=(), quadrature=quadrature
    )
    return ev


def _close(got: np.ndarray, expected: list[float], scale: float) -> None:
    assert np.linalg.norm(got - np.array(expected)) <= 1e-14 * scale


WIND = power_wind(U_REF, ALPHA, direction=DIRECTION)


@pytest.mark.parametrize("n", [1, 3, 10])
def test_kps4_is_crossflow_midpoint_lever(rng, n: int) -> None:
    # KPS4 with its 6 m clamp off: the cross-flow law at each segment's midpoint, half to each
    # particle; lumped by lever, the tool's crossflow + midpoint + lever with N_E = n
    for qu, ql, vu, vl in _states(rng):
        up, low = lump(*kps4(qu, ql, vu, vl, 0.01, n, WIND, RHO, CD))
        m = _tool(qu, ql, vu, vl, 0.01, n, CrossflowLaw(), "midpoint").models["multi"].forces
        scale = float(np.linalg.norm(m.total[0]))
        _close(m.upper[0], up, scale)
        _close(m.lower[0], low, scale)


def test_kps4_single_segment_is_split(rng) -> None:
    # one KPS4 segment: half of the midpoint drag to each particle, the note's 'split'
    for qu, ql, vu, vl in _states(rng, 4):
        up, low = kps4(qu, ql, vu, vl, 0.01, 1, WIND, RHO, CD)[1]
        split = _tool(qu, ql, vu, vl, 0.01, 1, CrossflowLaw(), "midpoint").models["split"].forces
        scale = float(np.linalg.norm(split.total[0]))
        _close(split.lower[0], up, scale)  # particle 0 is the lower end
        _close(split.upper[0], low, scale)


def test_kps4_clamp_and_kps3_single_wind_are_not_modelled() -> None:
    # The conventions the tool does not model (docs/environment.md): the wind clamped at 6 m,
    # and KPS3's one wind for the whole tether, change a tether from the ground by O(1e-2)
    qu, ql, vu, vl = [150.0, 0.0, 40.0], [0.0, 0.0, 0.0], [0.0, 20.0, 0.0], [0.0, 0.0, 0.0]
    tool = _tool(qu, ql, vu, vl, 0.01, 20, CrossflowLaw(), "midpoint").models["multi"].forces
    scale = float(np.linalg.norm(tool.total[0]))
    clamped = lump(*kps4(qu, ql, vu, vl, 0.01, 20, WIND, RHO, CD, clamp=6.0))
    kps3 = lump(*kps4(qu, ql, vu, vl, 0.01, 20, WIND, RHO, CD, single_wind=WIND(20.0)))
    assert np.linalg.norm(tool.lower[0] - clamped[1]) > 1e-3 * scale
    assert np.linalg.norm(tool.upper[0] - kps3[0]) > 1e-2 * scale


@pytest.mark.parametrize("n", [1, 4, 12])
def test_symbolic_awe_model_is_normal_midpoint_lever(rng, n: int) -> None:
    for qu, ql, vu, vl in _states(rng):
        up, low = lump(*symbolic_awe_model(qu, ql, vu, vl, 0.004, n, WIND, RHO, CD))
        m = _tool(qu, ql, vu, vl, 0.004, n, NormalLaw(), "midpoint").models["multi"].forces
        scale = float(np.linalg.norm(m.total[0]))
        _close(m.upper[0], up, scale)
        _close(m.lower[0], low, scale)


@pytest.mark.parametrize(("n", "cdt"), [(1, 0.0), (4, 0.05), (9, 0.01)])
def test_moordyn_is_crossflow_trapezoid_lever(rng, n: int, cdt: float) -> None:
    # MoorDyn: normal drag Cdn on d l, tangential Cdt on pi d l, at the n + 1 nodes, end nodes
    # with half a segment: the tool's crossflow law with ct = Cdt, trapezoid rule, lever
    for qu, ql, vu, vl in _states(rng):
        up, low = lump(*moordyn(qu, ql, vu, vl, 0.02, n, WIND, RHO, CD, cdt))
        m = _tool(qu, ql, vu, vl, 0.02, n, CrossflowLaw(cdt), "trapezoid").models["multi"].forces
        scale = float(np.linalg.norm(m.total[0]))
        _close(m.upper[0], up, scale)
        _close(m.lower[0], low, scale)


@pytest.mark.parametrize("n", [1, 5, 16])
def test_makani_is_crossflow_midpoint_lever(rng, n: int) -> None:
    for qu, ql, vu, vl in _states(rng):
        up, low = lump(*makani(qu, ql, vu, vl, 0.03, n, WIND, RHO, CD))
        m = _tool(qu, ql, vu, vl, 0.03, n, CrossflowLaw(), "midpoint").models["multi"].forces
        scale = float(np.linalg.norm(m.total[0]))
        _close(m.upper[0], up, scale)
        _close(m.lower[0], low, scale)


def test_moordyn_one_segment_differs_from_the_midpoint() -> None:
    # the trapezoid at N = 1 differs from the midpoint by O(1): the worked example's 64 phi^2
    # gives 32 (ends 0 and 64, half each) against 16 and the exact 64/3
    qu, ql, vu, vl = [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-8.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    still = power_wind(0.0, ALPHA)
    up, low = lump(*moordyn(qu, ql, vu, vl, 1.0, 1, still, 2.0, 1.0, 0.0))
    assert up[0] + low[0] == pytest.approx(32.0, rel=1e-15)
    env = Environment(
        PowerWind(0.0, 10.0, ALPHA), UniformAir(2.0), ConstantDragCoefficient(1.0), CrossflowLaw()
    )
    s = SegmentStates.from_arrays(qu, ql, vu, vl, 1.0)
    ev = evaluate_states(s, env, 1, 0.0, models=["multi"], estimates=(), quadrature="trapezoid")
    assert ev.models["multi"].forces.total[0, 0] == pytest.approx(32.0, rel=1e-15)
    assert ev.reference_forces.total[0, 0] == pytest.approx(64 / 3, rel=1e-12)


def test_normal_law_identities(rng) -> None:
    # |f_normal| = |f_note| and f_normal = f_cross |u_a| / |u_perp| (exact norms), pointwise
    from conftest import random_states

    from tetherdrag_cli.physics.elements import drag_density

    s = random_states(rng, 40)
    base = dict(
        wind=PowerWind(U_REF, 10.0, ALPHA, DIRECTION),
        air=UniformAir(RHO),
        drag_coefficient=ConstantDragCoefficient(CD),
    )
    phi = np.linspace(0.0, 1.0, 7)
    note = drag_density(s, phi, Environment(**base, law=NoteLaw()))
    cross = drag_density(s, phi, Environment(**base, law=CrossflowLaw()))
    normal = drag_density(s, phi, Environment(**base, law=NormalLaw()))
    np.testing.assert_allclose(np.linalg.norm(normal, axis=-1), np.linalg.norm(note, axis=-1), rtol=1e-12)
    e = s.axis / s.length[:, None]
    assert np.abs(np.einsum("mpk,mk->mp", normal, e)).max() <= 1e-12 * np.abs(normal).max()
    ratio = np.linalg.norm(note, axis=-1) / np.linalg.norm(cross, axis=-1)  # 1 / sin(theta)
    np.testing.assert_allclose(normal, cross * ratio[..., None], rtol=1e-11, atol=1e-12)


def test_normal_law_reference_and_case_file(tmp_path) -> None:
    # perpendicular apparent wind: the three laws coincide; the worked example's 64/3 (what
    # `evaluate --json` shows as "law", "reference"."total" and "models"."multi"."total")
    from tetherdrag_cli.api import evaluate_case
    from tetherdrag_cli.io.case import load_case

    text = """
[segment]
diameter = 1.0
upper = { position = [0.0, 0.0, 1.0], velocity = [-8.0, 0.0, 0.0] }
lower = { position = [0.0, 0.0, 0.0] }
[drag]
law = "normal"
epsilon = 0.0
[air]
density = 2.0
[wind]
profile = "uniform"
speed = 0.0
[models]
elements = 4
"""
    path = tmp_path / "normal.toml"
    path.write_text(text)
    ev = evaluate_case(load_case(path))  # raises where `evaluate` would exit non-zero
    assert ev.law == "normal"
    assert float(ev.reference_forces.total[0, 0]) == pytest.approx(64 / 3, rel=1e-12)
    multi = float(ev.models["multi"].forces.total[0, 0])
    assert multi == pytest.approx(21.0, rel=1e-14)  # the note's N_E = 4

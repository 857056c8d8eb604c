"""The element model as a CasADi function: the validated model, where the optimiser is.

:func:`casadi_segment_function` builds ``F(q_upper, q_lower, dq_upper, dq_lower) -> (F_upper,
F_lower)`` [m, m/s -> N] for one straight segment, with everything else baked in: the wind
profile, the air, the drag coefficient, the drag law, the smooth norm with the case's
``epsilon``, the tether diameter, the quadrature rule and the split rule. It evaluates the same
formulas as :mod:`tetherdrag_cli.physics.elements` and :mod:`tetherdrag_cli.physics.laws`, in
CasADi's symbolic scalars (``SX``), so that CasADi's automatic differentiation gives exact
Jacobians and Hessians to an NLP solver.

What it covers: winds uniform, power, log and table; air uniform and ISA; the drag
coefficients constant, ``white``, ``table`` and ``awebox-piecewise`` (from the node's
Reynolds number); the laws ``note``, ``crossflow`` and ``normal``; every quadrature rule; the split
rules ``equivalent``, ``lever`` and ``half``. Not covered (an :class:`UnsupportedExport` says
so): the ``document`` rule (the note's eq. 14
verbatim, kept to show that it fails the moment check).

The ``graded`` rule's nodes depend on the state; the function keeps the panel structure of the
``layout_states`` it was built for (which kinks of the wind the segment crosses, how many nodes
each panel gets, which end is graded) and moves the panel ends with the state: exact while the
segment keeps that structure (e.g. a main tether whose lower node stays on the ground at rest).

CasADi is optional (``pip install 'tetherdrag[casadi]'``); it is imported when a function is built.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import TetherDragError
from .drag_coefficient import AWEBOX_PIECES, AweboxPiecewise, ConstantDragCoefficient, TableCorrelation, White
from .environment import Environment, IsaAir, LogWind, PowerWind, TableWind, UniformAir, UniformWind
from .laws import CrossflowLaw, NormalLaw, NoteLaw
from .quadrature import QUADRATURES
from .segment import SegmentStates
from .split import SPLIT_RULES

#: The split rules the export offers: those whose entry has a ``symbolic`` form (a live view).
EXPORT_RULES = SPLIT_RULES.names_where(lambda entry: entry.exportable)
#: Names of the function's inputs and outputs, in order.
INPUTS = ("q_upper", "q_lower", "dq_upper", "dq_lower")
OUTPUTS = ("F_upper", "F_lower")


class UnsupportedExport(TetherDragError):
    """The case asks for something the symbolic model does not cover."""


def _casadi() -> Any:
    import casadi

    return casadi


def _unit(direction: Any) -> np.ndarray:
    d = np.asarray(direction, dtype=float).reshape(3)
    return d / np.linalg.norm(d)


def _wind(ca: Any, wind: Any, z: Any) -> Any:
    """The wind velocity [m/s] at height ``z`` (a scalar SX), a 3-vector SX."""
    if isinstance(wind, UniformWind):
        return float(wind.speed) * ca.DM(_unit(wind.direction))
    if isinstance(wind, PowerWind):
        positive = ca.fmax(z, 1e-300)  # the other branch of if_else must stay finite
        u = ca.if_else(z > 0.0, wind.speed * (positive / wind.reference_height) ** wind.exponent, 0.0)
        return u * ca.DM(_unit(wind.direction))
    if isinstance(wind, LogWind):
        z0 = float(wind.roughness)
        u = wind.speed * ca.log(ca.fmax(z, z0) / z0) / np.log(wind.reference_height / z0)
        return u * ca.DM(_unit(wind.direction))
    if isinstance(wind, TableWind):
        h = np.asarray(wind.heights, dtype=float)
        v = np.asarray(wind.velocities, dtype=float)
        out = ca.DM(v[0])
        for k in range(len(h) - 1):  # np.interp: linear between heights, constant beyond the ends
            slope = (v[k + 1] - v[k]) / (h[k + 1] - h[k])
            out = out + ca.DM(slope) * (ca.fmin(ca.fmax(z, h[k]), h[k + 1]) - h[k])
        return out
    raise UnsupportedExport(f"the wind profile {type(wind).__name__} is not exported")


def _density(ca: Any, air: Any, z: Any) -> Any:
    if isinstance(air, UniformAir):
        return float(air.density_value)
    if isinstance(air, IsaAir):
        exponent = air.gravity / (air.lapse_rate * air.gas_constant) - 1.0
        ratio = (air.sea_level_temperature - air.lapse_rate * z) / air.sea_level_temperature
        return air.sea_level_density * ratio**exponent
    raise UnsupportedExport(f"the air model {type(air).__name__} is not exported")


def _viscosity(ca: Any, air: Any, z: Any) -> Any:
    if isinstance(air, UniformAir):
        return float(air.viscosity_value)
    if isinstance(air, IsaAir):
        t = air.sea_level_temperature - air.lapse_rate * z
        t0, c = air.sea_level_temperature, air.sutherland_constant
        return air.sea_level_viscosity * (t0 + c) / (t + c) * (t / t0) ** 1.5
    raise UnsupportedExport(f"the air model {type(air).__name__} is not exported")


def _drag_coefficient(ca: Any, model: Any, environment: Environment, z: Any, speed: Any, d: float) -> Any:
    """``C_D`` at one node: constant, White's fit or a table in log10(Re) (``local_coefficients``)."""
    if isinstance(model, ConstantDragCoefficient):
        return float(model.cd)
    if not isinstance(model, (White, TableCorrelation, AweboxPiecewise)):
        raise UnsupportedExport(
            f"the drag coefficient {getattr(model, 'name', type(model).__name__)!r} is not exported"
        )
    reynolds = _density(ca, environment.air, z) * speed * d / _viscosity(ca, environment.air, z)
    re = ca.if_else(reynolds > 0.0, reynolds, 1.0)  # no drag where |u_a| = 0, whatever C_D
    if isinstance(model, White):
        return 1.0 + 10.0 * re ** (-2.0 / 3.0)
    if isinstance(model, AweboxPiecewise):  # awebox's arctan-blended pieces in log10(Re)
        lg10 = ca.log10(re)
        total: Any = 0.0
        for start, end, slope, offset in AWEBOX_PIECES:
            piece = offset / re if slope is None else slope * re + offset
            step_in = ca.atan((lg10 - start) / model.smoothing) / np.pi + 0.5
            step_out = ca.atan((lg10 - end) / model.smoothing) / np.pi + 0.5
            total = total + (step_in - step_out) * piece
        return total
    x = np.log10(np.asarray(model.reynolds, dtype=float))
    y = np.asarray(model.cd, dtype=float)
    lg = ca.log10(re)
    out: Any = float(y[0])
    for k in range(len(x) - 1):  # linear in log10(Re) between points, held beyond the ends
        out = out + (y[k + 1] - y[k]) / (x[k + 1] - x[k]) * (ca.fmin(ca.fmax(lg, x[k]), x[k + 1]) - x[k])
    return out


def _density_force(
    ca: Any, law: Any, ua: Any, t: Any, cd: Any, rho: Any, d: float, epsilon: float, smoothing: Any
) -> Any:
    """The drag density ``f`` [N] of the law at one node: the formulas of physics/laws.py."""
    length_sq = ca.dot(t, t)
    normal = ca.cross(ua, t)
    speed_sq = ca.dot(ua, ua) + epsilon * epsilon
    if isinstance(law, NoteLaw):
        numerator = ca.dot(normal, normal) + length_sq * (epsilon * epsilon)
        if epsilon > 0.0:
            perp_sq = numerator / speed_sq
        else:
            perp_sq = ca.if_else(speed_sq > 0.0, numerator / ca.fmax(speed_sq, 1e-300), length_sq)
        l_perp = ca.sqrt(perp_sq + smoothing * smoothing)
        return (cd * 0.5 * rho * ca.sqrt(speed_sq) * d * l_perp) * ua
    perpendicular = ca.cross(t, normal) / length_sq
    if isinstance(law, NormalLaw):
        return (cd * 0.5 * rho * d * ca.sqrt(length_sq) * ca.sqrt(speed_sq)) * perpendicular
    if isinstance(law, CrossflowLaw):
        half = 0.5 * rho * d
        length = ca.sqrt(length_sq)
        perp_speed = ca.sqrt(ca.dot(normal, normal) / length_sq + epsilon * epsilon)
        f = (cd * half * length * perp_speed) * perpendicular
        if law.ct != 0.0:
            axial = ca.dot(ua, t) / length
            axial_speed = ca.sqrt(axial * axial + epsilon * epsilon)
            f = f + (law.ct * np.pi * half * axial_speed * axial) * t
        return f
    raise UnsupportedExport(f"the drag law {getattr(law, 'name', type(law).__name__)!r} is not exported")


def _nodes_and_weights(
    quadrature: str,
    n: int,
    layout_states: SegmentStates | None,
    environment: Environment,
    zl: Any,
    zu: Any,
) -> tuple[list[Any], list[Any], bool]:
    """Nodes ``phi_i`` and weights ``w_i`` (floats, or SX for a state-dependent rule), and
    whether they are the note's equal elements (its entry's ``equal_elements``)."""
    entry = QUADRATURES[quadrature]
    if not entry.state_dependent:
        rule = entry(n)
        return [float(x) for x in rule.nodes], [float(w) for w in rule.weights], entry.equal_elements
    if entry.symbolic_nodes is None:
        raise UnsupportedExport(f"the {quadrature} rule's nodes depend on the state; it is not exported")
    if layout_states is None:
        raise UnsupportedExport(f"the {quadrature} rule needs the state it is laid out for ([segment])")
    nodes, weights = entry.symbolic_nodes(n, layout_states, environment, zl, zu)
    return nodes, weights, False


def casadi_segment_function(
    environment: Environment,
    diameter: float,
    epsilon: float,
    quadrature: str = "midpoint",
    n_elements: int = 10,
    rule: str = "equivalent",
    layout_states: SegmentStates | None = None,
    name: str = "tether_drag",
) -> Any:
    """A ``casadi.Function`` of the node forces of one segment.

    Parameters
    ----------
    environment : Environment
        Wind, air, drag coefficient (constant) and drag law.
    diameter : float
        Tether diameter ``d`` [m].
    epsilon : float
        Smooth-norm parameter ``eps`` [m/s, m] of eqs. (8) and (9).
    quadrature : str
        Quadrature rule of 'multi' (a key of ``QUADRATURES``).
    n_elements : int
        Its ``N``.
    rule : str
        Split rule, one of ``EXPORT_RULES``.
    layout_states : SegmentStates, optional
        For 'graded': the state whose panel structure the function keeps (its first row).
    name : str
        The function's name.

    Returns
    -------
    casadi.Function
        Inputs ``q_upper``, ``q_lower`` [m], ``dq_upper``, ``dq_lower`` [m/s] (3-vectors);
        outputs ``F_upper``, ``F_lower`` [N] (3-vectors), the same as
        ``evaluate_states(...).models["multi"].forces`` to round-off.
    """
    ca = _casadi()
    if quadrature not in QUADRATURES:
        raise UnsupportedExport(f"unknown quadrature rule {quadrature!r}")
    split = SPLIT_RULES.get(rule)
    if split is None or split.symbolic is None:
        reason = f" ({split.unexported_reason})" if split is not None and split.unexported_reason else ""
        raise UnsupportedExport(
            f"the split rule {rule!r} is not exported; one of {', '.join(EXPORT_RULES)}{reason}"
        )
    cd_model = environment.drag_coefficient
    qu, ql, vu, vl = (ca.SX.sym(s, 3) for s in INPUTS)
    t = qu - ql
    dv = vu - vl
    nodes, weights, midpoint = _nodes_and_weights(
        quadrature, n_elements, layout_states, environment, ql[2], qu[2]
    )
    total = ca.SX.zeros(3)
    first = ca.SX.zeros(3)
    for phi, w in zip(nodes, weights, strict=True):
        position = ql + phi * t
        velocity = vl + phi * dv
        z = position[2]
        ua = _wind(ca, environment.wind, z) - velocity
        smoothing = n_elements * epsilon if midpoint else epsilon / w
        speed = ca.sqrt(ca.dot(ua, ua) + epsilon * epsilon)
        cd = _drag_coefficient(ca, cd_model, environment, z, speed, diameter)
        rho = _density(ca, environment.air, z)
        f = _density_force(ca, environment.law, ua, t, cd, rho, diameter, epsilon, smoothing)
        drag = f / n_elements if midpoint else f * w
        total = total + drag
        first = first + phi * drag
    upper, lower = split.symbolic(ca, total, first, t)
    return ca.Function(name, [qu, ql, vu, vl], [upper, lower], list(INPUTS), list(OUTPUTS))

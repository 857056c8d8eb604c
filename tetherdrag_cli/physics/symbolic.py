"""The element model as a CasADi function: the validated model, where the optimiser is.

:func:`casadi_segment_function` builds ``F(q_upper, q_lower, dq_upper, dq_lower) -> (F_upper,
F_lower)`` [m, m/s -> N] for one straight segment, with everything else baked in: the wind
profile, the air, the drag coefficient, the drag law, the smooth norm with the case's
``epsilon``, the tether diameter, the quadrature rule and the split rule. It evaluates the same
formulas as :mod:`tetherdrag_cli.physics.elements` and :mod:`tetherdrag_cli.physics.laws`, in
CasADi's symbolic scalars (``SX``), so that CasADi's automatic differentiation gives exact
Jacobians and Hessians to an NLP solver.

What it covers: every model that gives its CasADi form, asked of the model itself (its
``symbolic(ca, z)`` for a wind, ``symbolic_density`` and ``symbolic_viscosity`` for an air model,
``symbolic(ca, re)`` for a drag coefficient, ``symbolic_force`` for a drag law): the winds
uniform, power, log and table; air uniform and ISA; the drag coefficients constant, ``white``,
``table`` and ``awebox-piecewise`` (from the node's Reynolds number); the laws ``note``,
``crossflow`` and ``normal``; every quadrature rule; the split rules ``equivalent``, ``lever``
and ``half``. Not covered (an :class:`UnsupportedExport` says so): a model without its form, and
the ``document`` rule (the note's eq. 14 verbatim, kept to show that it fails the moment check).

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
from .environment import Environment
from .quadrature import QUADRATURES, graded_layout, panel_rule, quadrature_rule
from .segment import SegmentStates

#: The split rules the export offers.
EXPORT_RULES = ("equivalent", "lever", "half")
#: Names of the function's inputs and outputs, in order.
INPUTS = ("q_upper", "q_lower", "dq_upper", "dq_lower")
OUTPUTS = ("F_upper", "F_lower")


class UnsupportedExport(TetherDragError):
    """The case asks for something the symbolic model does not cover."""


def _casadi() -> Any:
    import casadi

    return casadi


def _form(model: Any, method: str, what: str) -> Any:
    """The model's CasADi form ``method``, or :class:`UnsupportedExport` naming it."""
    form = getattr(model, method, None)
    if form is None:
        raise UnsupportedExport(
            f"the {what} {getattr(model, 'name', type(model).__name__)!r} is not exported"
        )
    return form


def _wind(ca: Any, wind: Any, z: Any) -> Any:
    """The wind velocity [m/s] at height ``z`` (a scalar SX), a 3-vector SX."""
    if getattr(wind, "symbolic", None) is None:
        raise UnsupportedExport(f"the wind profile {type(wind).__name__} is not exported")
    return wind.symbolic(ca, z)


def _density(ca: Any, air: Any, z: Any) -> Any:
    if getattr(air, "symbolic_density", None) is None:
        raise UnsupportedExport(f"the air model {type(air).__name__} is not exported")
    return air.symbolic_density(ca, z)


def _viscosity(ca: Any, air: Any, z: Any) -> Any:
    if getattr(air, "symbolic_viscosity", None) is None:
        raise UnsupportedExport(f"the air model {type(air).__name__} is not exported")
    return air.symbolic_viscosity(ca, z)


def _drag_coefficient(ca: Any, model: Any, environment: Environment, z: Any, speed: Any, d: float) -> Any:
    """``C_D`` at one node (``local_coefficients``): the model's form, of the node's Reynolds number."""
    form = _form(model, "symbolic", "drag coefficient")
    if not model.needs_reynolds:
        return form(ca, None)
    reynolds = _density(ca, environment.air, z) * speed * d / _viscosity(ca, environment.air, z)
    re = ca.if_else(reynolds > 0.0, reynolds, 1.0)  # no drag where |u_a| = 0, whatever C_D
    return form(ca, re)


def _density_force(
    ca: Any, law: Any, ua: Any, t: Any, cd: Any, rho: Any, d: float, epsilon: float, smoothing: Any
) -> Any:
    """The drag density ``f`` [N] of the law at one node: the law's form (physics/laws.py)."""
    return _form(law, "symbolic_force", "drag law")(ca, ua, t, cd, rho, d, epsilon, smoothing)


def _nodes_and_weights(
    ca: Any,
    quadrature: str,
    n: int,
    layout_states: SegmentStates | None,
    environment: Environment,
    zl: Any,
    zu: Any,
) -> tuple[list[Any], list[Any], bool]:
    """Nodes ``phi_i`` and weights ``w_i`` (floats, or SX for 'graded'), and whether midpoint."""
    if quadrature != "graded":
        rule = quadrature_rule(quadrature, n)
        return [float(x) for x in rule.nodes], [float(w) for w in rule.weights], quadrature == "midpoint"
    if layout_states is None:
        raise UnsupportedExport("the graded rule needs the state it is laid out for ([segment])")
    layout = graded_layout(n, layout_states.take([0]), environment)
    dz = zu - zl
    # the panel ends: 0, the kinks the layout state crosses (moving with the state), 1
    edges: list[Any] = [0.0]
    for h in layout.cut_heights[0]:
        if np.isfinite(h):
            edges.append((float(h) - zl) / dz)
    edges.append(1.0)
    nodes: list[Any] = []
    weights: list[Any] = []
    present = [j for j in range(layout.counts.shape[1]) if layout.counts[0, j] > 0]
    for panel, j in enumerate(present):
        g, wg = panel_rule(int(layout.counts[0, j]), layout.grade_low[0, j], layout.grade_high[0, j])
        a, b = edges[panel], edges[panel + 1]
        width = b - a
        nodes += [a + width * float(x) for x in np.ravel(g)]
        weights += [width * float(w) for w in np.ravel(wg)]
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
    if rule not in EXPORT_RULES:
        raise UnsupportedExport(
            f"the split rule {rule!r} is not exported; one of {', '.join(EXPORT_RULES)}"
            + (" (the note's eq. 14 verbatim fails the moment check)" if rule == "document" else "")
        )
    cd_model = environment.drag_coefficient
    qu, ql, vu, vl = (ca.SX.sym(s, 3) for s in INPUTS)
    t = qu - ql
    dv = vu - vl
    nodes, weights, midpoint = _nodes_and_weights(
        ca, quadrature, n_elements, layout_states, environment, ql[2], qu[2]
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
    if rule == "lever":
        upper, lower = first, total - first
    elif rule == "half":
        upper, lower = 0.5 * total, 0.5 * total
    else:  # equivalent: F = D/2 +- (tau x e)/L, tau = t x (M1 - D/2)
        length = ca.sqrt(ca.dot(t, t))
        tau = ca.cross(t, first - 0.5 * total)
        offset = ca.cross(tau, t / length) / length
        upper, lower = 0.5 * total + offset, 0.5 * total - offset
    return ca.Function(name, [qu, ql, vu, vl], [upper, lower], list(INPUTS), list(OUTPUTS))

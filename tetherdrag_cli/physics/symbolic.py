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

from collections.abc import Callable
from typing import Any

from ..errors import TetherDragError
from .environment import Environment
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
    on_element: Callable[[], None] | None = None,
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
    on_element : callable, optional
        Called after each node's drag is added: where a command looks for a stop signal
        (CasADi swallows an exception raised by a signal handler inside its own calls).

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
        if on_element is not None:
            on_element()
    upper, lower = split.symbolic(ca, total, first, t)
    return ca.Function(name, [qu, ql, vu, vl], [upper, lower], list(INPUTS), list(OUTPUTS))

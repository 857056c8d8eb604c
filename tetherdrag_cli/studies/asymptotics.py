"""The asymptotic order of the element models, predicted from the case.

The element models are midpoint rules on the drag density ``f(phi)`` (``docs/theory.md``). Their
error is ``C N_E^-2`` where ``f`` is smooth, and the order changes where it is not. Each class of
feature of ``f`` has its own behaviour (derived in ``docs/convergence.md``):

==========================================  =====================  ==========================
feature                                     local behaviour of f   order of the error
==========================================  =====================  ==========================
none (smooth)                               analytic               2
node on the ground, power law, node at rest  ``phi^(2 alpha)``      ``1 + 2 alpha``
node on the ground, power law, node moving   ``f0 + c phi^alpha``   ``1 + alpha``
log wind, a node at ``z0``                   ~ ``ln^2 phi`` for     2 from ``N_E >> dz / z0``
                                             ``phi >> z0 / dz``     on; about 1 below
log wind, ``z0`` inside the segment          kink (jump of f')      2, oscillating, from
                                                                    ``N_E >> dz / z0`` on
table wind, a table height inside            kink (jump of f')      2, oscillating
apparent wind through zero inside            jump of f''            2
tether parallel to the apparent wind inside  kink of ``l_perp``     2, oscillating
==========================================  =====================  ==========================

A singular term at ``phi_s`` enters a node force or the moment with that quantity's weight
there (1 for ``D``; ``phi_s`` and ``1 - phi_s`` mixed by the split rule for the node forces;
``phi_s - 1/2`` for the moment). Where the weight of a quantity vanishes (e.g. the upper node
force of the equivalent split when the drag at the ground node is perpendicular to the tether),
its singular term is one order higher, so that quantity keeps order ``min(2, p + 1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..physics.drag_coefficient import ConstantDragCoefficient
from ..physics.elements import SegmentLoad, drag_density
from ..physics.environment import Environment, LogWind, PowerWind, TableWind
from ..physics.models import QUANTITIES
from ..physics.segment import SegmentStates
from ..physics.split import SPLIT_RULES

#: Points sampled along the segment to find a vanishing apparent wind or a parallel tether.
SAMPLES = 4097
#: Below this relative size a sampled minimum counts as zero (after refinement) [-].
ZERO = 1e-7
#: A node within this distance of a height (relative to the segment length) is at that height.
AT_HEIGHT = 1e-9
#: A quantity whose weight of the singular term is below this (relative) does not see it [-].
NO_WEIGHT = 1e-9


@dataclass(frozen=True)
class PredictedOrder:
    """The asymptotic order of the error of 'multi', predicted from the case.

    Parameters
    ----------
    value : dict of str to float
        Predicted order of each quantity [-].
    cause : str
        Why, in words: the features of the drag density along the segment.
    singular : float or None
        Exponent ``p`` of the singular term ``C2 N^-p`` (``p < 2``), when there is one; the
        error model is then ``C1 N^-2 + C2 N^-p``.
    oscillating : bool
        Whether a kink of the density is expected to make the error oscillate with ``N_E``.
    preasymptotic : bool
        Whether the order holds only from ``asymptotic_from`` on (a log wind's ``z0`` at a node
        or inside the segment); below, the local slope is lower.
    asymptotic_from : float or None
        ``N_E`` from which the predicted order holds, where the density varies on a short scale
        (a log wind's ``z0`` just inside the segment) [-].
    terms : tuple of float
        Every exponent ``p < 2`` of the singular expansion, ``singular`` first: ``(1 + 2 alpha,)``
        for a ground node at rest; ``(1 + alpha, 1 + 2 alpha, ...)`` for a moving one, whose
        density expands in powers of ``u ~ phi^alpha``.
    features : tuple of str
        Short tags of the features found: ``ground-power-rest``, ``ground-power-moving``,
        ``log-z0-node``, ``log-z0-inside``, ``table-height``, ``zero-apparent-wind``,
        ``parallel``, ``measured`` (the exponent was measured from the density).
    """

    value: dict[str, float]
    cause: str
    singular: float | None = None
    oscillating: bool = False
    preasymptotic: bool = False
    asymptotic_from: float | None = None
    features: tuple[str, ...] = ()
    terms: tuple[float, ...] = ()


def _apparent(
    states: SegmentStates, environment: Environment, phi: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Apparent velocity ``u_inf(z) - v(phi)`` at positions ``phi`` of the one state, shape (P, 3)."""
    ql, qu = states.lower_position[0], states.upper_position[0]
    vl, vu = states.lower_velocity[0], states.upper_velocity[0]
    z = ql[2] + phi * (qu[2] - ql[2])
    return environment.wind.velocity(z) - (vl[None, :] + phi[:, None] * (vu - vl)[None, :])


def _refine_minimum(
    func: object, phi: NDArray[np.float64], values: NDArray[np.float64]
) -> tuple[float, float]:
    """Refine a sampled interior minimum of ``func`` by bounded scalar minimisation: (phi, value)."""
    from scipy.optimize import minimize_scalar

    i = int(np.argmin(values))
    a, b = phi[max(i - 1, 0)], phi[min(i + 1, len(phi) - 1)]
    res = minimize_scalar(func, bounds=(float(a), float(b)), method="bounded", options={"xatol": 1e-14})
    x, v = float(res.x), float(res.fun)
    if v > values[i]:
        x, v = float(phi[i]), float(values[i])
    return x, v


def _weights(states: SegmentStates, rule: str, phi_s: float, c: NDArray[np.float64]) -> dict[str, float]:
    """Relative weight of a singular term ``c delta(phi - phi_s)`` in each quantity [-]."""
    load = SegmentLoad(c[None, :], phi_s * c[None, :])
    axis = states.axis
    size = float(np.linalg.norm(c))
    try:
        upper, lower = SPLIT_RULES[rule](load, axis)
    except Exception:  # a frame-based rule undefined here: assume every node force sees it
        return {q: 1.0 for q in QUANTITIES}
    moment = load.moment(axis)[0] / float(states.length[0])
    return {
        "total": 1.0,
        "upper": float(np.linalg.norm(upper[0])) / size,
        "lower": float(np.linalg.norm(lower[0])) / size,
        "moment": float(np.linalg.norm(moment)) / size,
    }


def _measured_exponent(
    states: SegmentStates, environment: Environment, phi_s: float
) -> tuple[float, NDArray[np.float64]]:
    """Exponent ``beta`` of ``f(phi) - f(phi_s) ~ c |phi - phi_s|^beta`` and the direction ``c``.

    Measured from the exact density (``epsilon = 0``) at distances 1e-9 and 1e-8 from ``phi_s``,
    on the side inside the segment (above the ground for an interior crossing).
    """
    side = 1.0 if phi_s < 1.0 else -1.0
    zl, zu = states.lower_position[0, 2], states.upper_position[0, 2]
    if 0.0 < phi_s < 1.0 and (zu - zl) * side < 0.0:
        side = -side  # towards the wind
    d1, d2 = 1e-9, 1e-8
    phi = np.array([phi_s, phi_s + side * d1, phi_s + side * d2])
    f = drag_density(states, phi, environment, 0.0, 0.0)[0]
    g1, g2 = np.linalg.norm(f[1] - f[0]), np.linalg.norm(f[2] - f[0])
    if g1 <= 0.0 or g2 <= 0.0:
        return math.nan, f[2] - f[0]
    return float(math.log(g2 / g1) / math.log(d2 / d1)), f[2] - f[0]


def predict_order(states: SegmentStates, environment: Environment, rule: str) -> PredictedOrder:
    """The predicted asymptotic order of the error of 'multi' on one segment state.

    Parameters
    ----------
    states : SegmentStates
        One segment state (``M = 1``).
    environment : Environment
        Wind, air, drag coefficient.
    rule : str
        Split rule of the node forces (decides which node sees a singular term at a node).

    Returns
    -------
    PredictedOrder

    Examples
    --------
    A vertical tether at rest from the ground in a power-law wind, alpha = 0.15:

    >>> from tetherdrag_cli.physics.environment import UniformAir
    >>> env = Environment(PowerWind(10.0, 10.0, 0.15), UniformAir(1.2), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    >>> p = predict_order(s, env, "equivalent")
    >>> {q: round(v, 3) for q, v in p.value.items()}, p.singular
    ({'total': 1.3, 'upper': 2.0, 'lower': 1.3, 'moment': 1.3}, 1.3)
    """
    if len(states) != 1:
        raise ValueError(f"predict_order takes one segment state, got {len(states)}")
    value = dict.fromkeys(QUANTITIES, 2.0)
    causes: list[str] = []
    features: list[str] = []
    singular: float | None = None
    terms: tuple[float, ...] = ()
    oscillating = preasymptotic = False
    asymptotic_from: float | None = None
    length = float(states.length[0])
    ql, qu = states.lower_position[0], states.upper_position[0]
    vl, vu = states.lower_velocity[0], states.upper_velocity[0]
    zl, zu = float(ql[2]), float(qu[2])
    dz = zu - zl
    wind = environment.wind
    scale = AT_HEIGHT * max(length, 1.0)

    def crossing(height: float) -> float | None:
        """``phi`` where the segment is at ``height``, nodes included; None if it is not."""
        if abs(zl - height) <= scale:
            return 0.0
        if abs(zu - height) <= scale:
            return 1.0
        if dz != 0.0 and 0.0 < (height - zl) / dz < 1.0:
            return (height - zl) / dz
        return None

    def speed_at(phi: float) -> float:
        return float(np.linalg.norm(vl + phi * (vu - vl)))

    def apply(phi_s: float, p: float) -> None:
        _, c = _measured_exponent(states, environment, phi_s)
        w = _weights(states, rule, phi_s, c) if np.linalg.norm(c) > 0 else dict.fromkeys(QUANTITIES, 1.0)
        for q in QUANTITIES:
            value[q] = min(value[q], p if w[q] > NO_WEIGHT else min(2.0, p + 1.0))

    where = {0.0: "the lower node", 1.0: "the upper node"}
    if isinstance(wind, PowerWind) and wind.exponent > 0.0:
        phi_s = crossing(0.0)
        # Wind only on one side of the ground crossing, and a segment that is not flat on it.
        if phi_s is not None and dz != 0.0:
            alpha = float(wind.exponent)
            at_rest = speed_at(phi_s) <= 1e-12 * max(1.0, wind.speed)
            beta = 2.0 * alpha if at_rest else alpha
            tag = "ground-power-rest" if at_rest else "ground-power-moving"
            text = (
                f"{where.get(phi_s, f'phi = {phi_s:.4g}')} is on the ground in a power-law wind "
                f"(alpha = {alpha:g})"
            )
            if at_rest:
                text += f", at rest: f ~ phi^(2 alpha), order 1 + 2 alpha = {1 + beta:.3g}"
            else:
                text += f", moving: f ~ f0 + c phi^alpha, order 1 + alpha = {1 + beta:.3g}"
            if not isinstance(environment.drag_coefficient, ConstantDragCoefficient):
                measured, _ = _measured_exponent(states, environment, phi_s)
                if math.isfinite(measured):
                    beta = measured
                    text += f"; with C_D(Re) the exponent measured from the density is {beta:.3g}"
                    features.append("measured")
            if beta < 1.0:
                singular = 1.0 + beta
                apply(phi_s, singular)
                # At rest |u_a| u_a ~ c phi^(2 alpha) + c' phi^(1 + alpha) + ...: one singular term
                # below order 2. Moving, f = g(u_w) with g smooth at u_a(0) = -v_l != 0 expands in
                # powers of u_w ~ phi^alpha: f0 + c1 phi^alpha + c2 phi^(2 alpha) + ..., every
                # N^-(1 + k alpha) below N^-2.
                if at_rest or "measured" in features:
                    terms = (singular,)
                else:
                    terms = tuple(1.0 + k * alpha for k in range(1, 64) if 1.0 + k * alpha < 2.0 - 1e-9)
            causes.append(text)
            features.append(tag)
    if isinstance(wind, LogWind):
        z0 = float(wind.roughness)
        phi_s = crossing(z0)
        if phi_s is not None and dz != 0.0:
            # ln(z / z0) is linear near z0, on the height scale z0: the density varies on the
            # scale z0 / |dz| of phi. Beyond N_E ~ |dz| / z0 the elements resolve it (order 2);
            # below, the density looks like ln^2(phi) to them: a local slope near 1.
            preasymptotic = True
            asymptotic_from = abs(dz) / z0
            if phi_s in (0.0, 1.0):
                text = (
                    f"{where[phi_s]} is at the log wind's z0 = {z0:g} m: one-sided, order 2, but only for "
                    f"N_E >> dz / z0 = {asymptotic_from:.3g}; below, the elements see f ~ ln^2(phi) and "
                    "the local slope is near 1"
                )
                features.append("log-z0-node")
            else:
                kink = speed_at(phi_s) > 1e-12
                oscillating = oscillating or kink
                text = (
                    f"the log wind's z0 = {z0:g} m is inside the segment (phi = {phi_s:.3g}; the wind is "
                    "zero below): "
                    + (
                        "a kink of f (the apparent wind is not zero there), order 2 with an oscillating part"
                        if kink
                        else "a jump of f'' there (at rest), order 2"
                    )
                    + f", reached for N_E >> dz / z0 = {asymptotic_from:.3g}; below, the local slope can "
                    "be less than 2 (f ~ ln^2 seen from the elements), by as much as the drag near z0 weighs"
                )
                features.append("log-z0-inside")
            causes.append(text)
    if isinstance(wind, TableWind):
        inside = [h for h in wind.kink_heights if (p := crossing(h)) is not None and 0.0 < p < 1.0]
        if inside:
            oscillating = True
            causes.append(
                f"{len(inside)} height(s) of the wind table inside the segment: kinks of f, where the "
                "midpoint rule's error depends on where the kink falls in its element: order 2, oscillating"
            )
            features.append("table-height")
    # The apparent wind passing through zero, and the tether parallel to it, inside the segment.
    phi = np.linspace(0.0, 1.0, SAMPLES)
    ua = _apparent(states, environment, phi)
    speed = np.linalg.norm(ua, axis=-1)
    top = float(speed.max())
    if top > 0.0:

        def rel_speed(x: float) -> float:
            return float(np.linalg.norm(_apparent(states, environment, np.array([x]))[0])) / top

        x, v = _refine_minimum(rel_speed, phi, speed / top)
        if v <= ZERO and 1e-6 < x < 1.0 - 1e-6:
            causes.append(
                f"the apparent wind passes through zero at phi = {x:.4g}: |u_a| u_a has a jump of its "
                "second derivative there, order 2 (the element containing it adds only N^-3)"
            )
            features.append("zero-apparent-wind")
        t = qu - ql

        def sine(x: float) -> float:
            u = _apparent(states, environment, np.array([x]))[0]
            n = float(np.linalg.norm(u))
            return float(np.linalg.norm(np.cross(t, u))) / (length * n) if n > 0 else 1.0

        with np.errstate(invalid="ignore", divide="ignore"):
            sines = np.linalg.norm(np.cross(t[None, :], ua), axis=-1) / (
                length * np.where(speed > 0, speed, np.nan)
            )
        sines = np.where(np.isfinite(sines), sines, 1.0)
        x, v = _refine_minimum(sine, phi, sines)
        if v <= ZERO and 1e-6 < x < 1.0 - 1e-6:
            oscillating = True
            causes.append(
                f"the tether is parallel to the apparent wind at phi = {x:.4g}: a kink of l_perp, "
                "order 2 with an error that oscillates with N_E (the kink's place in its element)"
            )
            features.append("parallel")
    if not causes:
        causes.append("the drag density is smooth along the segment: order 2 (midpoint rule)")
    return PredictedOrder(
        value,
        "; ".join(causes),
        singular,
        oscillating,
        preasymptotic,
        asymptotic_from,
        tuple(features),
        terms,
    )


__all__ = ["PredictedOrder", "predict_order"]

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

The features come from the wind profile as data (``WindProfile.features``: a power law's ground,
a log law's ``z0``, a table's heights), each kind handled by its own function
(``FEATURE_ORDERS``); the apparent wind and the tether's direction are looked at directly.

A singular term at ``phi_s`` enters a node force or the moment with that quantity's weight
there (1 for ``D``; ``phi_s`` and ``1 - phi_s`` mixed by the split rule for the node forces;
``phi_s - 1/2`` for the moment). Where the weight of a quantity vanishes (e.g. the upper node
force of the equivalent split when the drag at the ground node is perpendicular to the tether),
its singular term is one order higher, so that quantity keeps order ``min(2, p + 1)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..physics.elements import SegmentLoad, drag_density
from ..physics.environment import Environment
from ..physics.models import QUANTITIES
from ..physics.segment import SegmentStates
from ..physics.split import SPLIT_RULES
from ..physics.wind_features import KinkHeights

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


@dataclass
class _Prediction:
    """What :func:`predict_order` finds on one segment state, as it finds it."""

    states: SegmentStates
    environment: Environment
    rule: str
    value: dict[str, float] = field(default_factory=lambda: dict.fromkeys(QUANTITIES, 2.0))
    causes: list[str] = field(default_factory=list)
    features: list[str] = field(default_factory=list)
    singular: float | None = None
    terms: tuple[float, ...] = ()
    oscillating: bool = False
    preasymptotic: bool = False
    asymptotic_from: float | None = None

    @property
    def dz(self) -> float:
        """``z_u - z_l`` [m]."""
        return float(self.states.upper_position[0, 2] - self.states.lower_position[0, 2])

    def crossing(self, height: float) -> float | None:
        """``phi`` where the segment is at ``height`` [m], nodes included; None if it is not."""
        zl, zu, dz = float(self.states.lower_position[0, 2]), float(self.states.upper_position[0, 2]), self.dz
        scale = AT_HEIGHT * max(float(self.states.length[0]), 1.0)
        if abs(zl - height) <= scale:
            return 0.0
        if abs(zu - height) <= scale:
            return 1.0
        if dz != 0.0 and 0.0 < (height - zl) / dz < 1.0:
            return (height - zl) / dz
        return None

    def speed_at(self, phi: float) -> float:
        """The segment's speed [m/s] at ``phi``."""
        vl, vu = self.states.lower_velocity[0], self.states.upper_velocity[0]
        return float(np.linalg.norm(vl + phi * (vu - vl)))

    def apply(self, phi_s: float, p: float) -> None:
        """A singular term of order ``p`` at ``phi_s``, in every quantity that weighs it."""
        _, c = _measured_exponent(self.states, self.environment, phi_s)
        if np.linalg.norm(c) > 0:
            w = _weights(self.states, self.rule, phi_s, c)
        else:
            w = dict.fromkeys(QUANTITIES, 1.0)
        for q in QUANTITIES:
            self.value[q] = min(self.value[q], p if w[q] > NO_WEIGHT else min(2.0, p + 1.0))


_WHERE = {0.0: "the lower node", 1.0: "the upper node"}


def _power_law_ground(found: _Prediction, feature: Any) -> None:
    """A power law's ground touched by the segment: ``f ~ phi^(2 alpha)`` or ``f0 + c phi^alpha``."""
    phi_s = found.crossing(float(feature.height))
    # Wind only on one side of the ground crossing, and a segment that is not flat on it.
    if feature.exponent <= 0.0 or phi_s is None or found.dz == 0.0:
        return
    alpha = float(feature.exponent)
    at_rest = found.speed_at(phi_s) <= 1e-12 * max(1.0, feature.speed)
    beta = 2.0 * alpha if at_rest else alpha
    tag = "ground-power-rest" if at_rest else "ground-power-moving"
    text = (
        f"{_WHERE.get(phi_s, f'phi = {phi_s:.4g}')} is on the ground in a power-law wind (alpha = {alpha:g})"
    )
    if at_rest:
        text += f", at rest: f ~ phi^(2 alpha), order 1 + 2 alpha = {1 + beta:.3g}"
    else:
        text += f", moving: f ~ f0 + c phi^alpha, order 1 + alpha = {1 + beta:.3g}"
    if found.environment.drag_coefficient.needs_reynolds:
        measured, _ = _measured_exponent(found.states, found.environment, phi_s)
        if math.isfinite(measured):
            beta = measured
            text += f"; with C_D(Re) the exponent measured from the density is {beta:.3g}"
            found.features.append("measured")
    if beta < 1.0:
        found.singular = singular = 1.0 + beta
        found.apply(phi_s, singular)
        # At rest |u_a| u_a ~ c phi^(2 alpha) + c' phi^(1 + alpha) + ...: one singular term
        # below order 2. Moving, f = g(u_w) with g smooth at u_a(0) = -v_l != 0 expands in
        # powers of u_w ~ phi^alpha: f0 + c1 phi^alpha + c2 phi^(2 alpha) + ..., every
        # N^-(1 + k alpha) below N^-2.
        if at_rest or "measured" in found.features:
            found.terms = (singular,)
        else:
            found.terms = tuple(1.0 + k * alpha for k in range(1, 64) if 1.0 + k * alpha < 2.0 - 1e-9)
    found.causes.append(text)
    found.features.append(tag)


def _roughness_length(found: _Prediction, feature: Any) -> None:
    """A log law's ``z0`` at a node or inside: order 2 only once the elements resolve ``z0``."""
    z0 = float(feature.height)
    phi_s = found.crossing(z0)
    if phi_s is None or found.dz == 0.0:
        return
    # ln(z / z0) is linear near z0, on the height scale z0: the density varies on the
    # scale z0 / |dz| of phi. Beyond N_E ~ |dz| / z0 the elements resolve it (order 2);
    # below, the density looks like ln^2(phi) to them: a local slope near 1.
    found.preasymptotic = True
    found.asymptotic_from = asymptotic_from = abs(found.dz) / z0
    if phi_s in (0.0, 1.0):
        text = (
            f"{_WHERE[phi_s]} is at the log wind's z0 = {z0:g} m: one-sided, order 2, but only for "
            f"N_E >> dz / z0 = {asymptotic_from:.3g}; below, the elements see f ~ ln^2(phi) and "
            "the local slope is near 1"
        )
        found.features.append("log-z0-node")
    else:
        kink = found.speed_at(phi_s) > 1e-12
        found.oscillating = found.oscillating or kink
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
        found.features.append("log-z0-inside")
    found.causes.append(text)


def _kink_heights(found: _Prediction, feature: Any) -> None:
    """Kinks of the wind inside the segment: order 2, oscillating."""
    inside = [h for h in feature.heights if (p := found.crossing(h)) is not None and 0.0 < p < 1.0]
    if inside:
        found.oscillating = True
        found.causes.append(
            f"{len(inside)} height(s) of {feature.what} inside the segment: kinks of f, where the "
            "midpoint rule's error depends on where the kink falls in its element: order 2, oscillating"
        )
        found.features.append(feature.tag)


#: How each kind of wind feature (``WindProfile.features``) changes the predicted order.
FEATURE_ORDERS: dict[str, Callable[[_Prediction, Any], None]] = {
    "power-law-ground": _power_law_ground,
    "roughness-length": _roughness_length,
    "kink-heights": _kink_heights,
}


def _wind_features(wind: Any) -> tuple[Any, ...]:
    """The profile's features; for a profile that does not give them, its kinks."""
    features = getattr(wind, "features", None)
    if features is not None:
        return tuple(features)
    kinks = tuple(float(h) for h in getattr(wind, "kink_heights", ()))
    return (KinkHeights(kinks, "the wind profile's kinks", "wind-kink"),) if kinks else ()


def _apparent_wind_features(found: _Prediction) -> None:
    """The apparent wind passing through zero, and the tether parallel to it, inside the segment."""
    states, environment = found.states, found.environment
    phi = np.linspace(0.0, 1.0, SAMPLES)
    ua = _apparent(states, environment, phi)
    speed = np.linalg.norm(ua, axis=-1)
    top = float(speed.max())
    if top <= 0.0:
        return

    def rel_speed(x: float) -> float:
        return float(np.linalg.norm(_apparent(states, environment, np.array([x]))[0])) / top

    x, v = _refine_minimum(rel_speed, phi, speed / top)
    if v <= ZERO and 1e-6 < x < 1.0 - 1e-6:
        found.causes.append(
            f"the apparent wind passes through zero at phi = {x:.4g}: |u_a| u_a has a jump of its "
            "second derivative there, order 2 (the element containing it adds only N^-3)"
        )
        found.features.append("zero-apparent-wind")
    t = states.upper_position[0] - states.lower_position[0]
    length = float(states.length[0])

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
        found.oscillating = True
        found.causes.append(
            f"the tether is parallel to the apparent wind at phi = {x:.4g}: a kink of l_perp, "
            "order 2 with an error that oscillates with N_E (the kink's place in its element)"
        )
        found.features.append("parallel")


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

    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> from tetherdrag_cli.physics.environment import PowerWind, UniformAir
    >>> env = Environment(PowerWind(10.0, 10.0, 0.15), UniformAir(1.2), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    >>> p = predict_order(s, env, "equivalent")
    >>> {q: round(v, 3) for q, v in p.value.items()}, p.singular
    ({'total': 1.3, 'upper': 2.0, 'lower': 1.3, 'moment': 1.3}, 1.3)
    """
    if len(states) != 1:
        raise ValueError(f"predict_order takes one segment state, got {len(states)}")
    found = _Prediction(states, environment, rule)
    for feature in _wind_features(environment.wind):
        handler = FEATURE_ORDERS.get(feature.kind)
        if handler is not None:
            handler(found, feature)
    _apparent_wind_features(found)
    if not found.causes:
        found.causes.append("the drag density is smooth along the segment: order 2 (midpoint rule)")
    return PredictedOrder(
        found.value,
        "; ".join(found.causes),
        found.singular,
        found.oscillating,
        found.preasymptotic,
        found.asymptotic_from,
        tuple(found.features),
        found.terms,
    )


__all__ = ["PredictedOrder", "predict_order"]

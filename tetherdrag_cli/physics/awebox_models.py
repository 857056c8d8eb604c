"""The tether-drag models of the public awebox toolbox, as it codes them (commit 03adf95).

An awebox export (``trial.write_to_csv``) holds the node forces of every tether-drag model
awebox has, evaluated along the orbit, ``outputs_tether_aero_{model}_{upper,lower}{node}``. This
module writes each of them as a pure function of the segment's states (and, for 'kite_only',
of the kite's aerodynamics outputs), so that an export can be reproduced and judged
(:mod:`tetherdrag_cli.studies.audit`):

- ``split``: one element, half to each node (the note's 'split');
- ``multi``: ``N_E`` elements, lever rule (:func:`~tetherdrag_cli.physics.split.lever_split`);
- ``equivalent``: ``N_E`` elements through awebox's inverse matrix
  (:func:`~tetherdrag_cli.physics.split.awebox_equivalent_split`), which reverses one component
  of the moment;
- ``trivial`` (:func:`trivial_forces`): on segments whose upper node is a kite, the drag of the
  whole segment at its average state with the full length ``L``, half to each node; zero
  elsewhere;
- ``kite_only`` (:func:`kite_only_forces`): on kite segments, a quarter of the drag at the
  kite's own dynamic pressure, all of it at the kite; zero elsewhere;
- ``homotopy``: the model in use (one of the others; an export says which by equalling it).

``split``, ``multi`` and ``equivalent`` use the element model of
:mod:`tetherdrag_cli.physics.elements` (the note's law, eqs. 1-10); 'trivial' and 'kite_only'
are their own formulas, whatever ``[drag] law`` says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .elements import element_load, local_coefficients
from .environment import Environment
from .segment import SegmentStates
from .split import awebox_equivalent_split, half_split, lever_split

Forces = tuple[NDArray[np.float64], NDArray[np.float64]]

#: The tether-drag models an awebox export may hold, in the order they are reported.
AWEBOX_MODEL_NAMES = ("split", "multi", "equivalent", "trivial", "kite_only", "homotopy")

#: What each model is, in words (tables, JSON).
AWEBOX_MODEL_FORMULAS = {
    "split": "N_E = 1, half of the drag to each node",
    "multi": "N_E elements, lever rule F_u = sum phi_e D_e, F_l = sum (1 - phi_e) D_e",
    "equivalent": "N_E elements, F_u,l = D/2 +- (M_y e_x + M_x e_y)/L with M = sum (qbar - qbar_e) x D_e",
    "trivial": "kite segments only: C_D (rho/2) |u_a|_eps u_a d L at the segment average, half to each node",
    "kite_only": "kite segments only: F_u = C_D q_kite d L d_hat / 4, F_l = 0",
    "homotopy": "the model in use",
}


@dataclass(frozen=True)
class KiteAerodynamics:
    """A kite's aerodynamics outputs of an awebox export, at ``M`` instants.

    Parameters
    ----------
    dynamic_pressure : ndarray, shape (M,)
        ``q = rho |u_a|^2 / 2`` at the kite (``outputs_aerodynamics_dyn_pressure``) [Pa].
    alpha : ndarray, shape (M,)
        Angle of attack [rad].
    ehat_chord, ehat_span : ndarray, shape (M, 3)
        The kite's chord and span unit vectors in the earth frame [-].
    airspeed : ndarray, shape (M,)
        ``|u_a|`` at the kite [m/s].
    """

    dynamic_pressure: NDArray[np.float64]
    alpha: NDArray[np.float64]
    ehat_chord: NDArray[np.float64]
    ehat_span: NDArray[np.float64]
    airspeed: NDArray[np.float64]


def trivial_forces(states: SegmentStates, environment: Environment, epsilon: float = 1e-6) -> Forces:
    """awebox's 'trivial' model on a segment [N]: ``F_u = F_l = D/2``.

    ``D = C_D (rho/2) |u_a|_eps u_a d L`` with the segment-average state: ``u_a = u_inf(zbar) -
    (dq_u + dq_l)/2`` [m/s] at the midpoint height ``zbar`` [m], ``rho`` and ``C_D`` there
    (``C_D`` at ``Re = rho |u_a|_eps d / mu``), and the FULL length ``L`` [m]: no projection
    perpendicular to the apparent wind. It is one element of the note's model with ``l_perp``
    replaced by ``L``, so it overstates the drag by ``L / l_perp = 1 / sin(theta)``.

    awebox applies it on segments whose upper node is a kite only; this function applies it to
    every state it is given.

    Examples
    --------
    A 10 m tether along z at rest in a 4 m/s wind along x, ``rho = 2``, ``d = 1``, ``C_D = 1``:
    ``D = 1 * 1 * 4 * 4 * 1 * 10 = 160 N``, also when the wind runs along the tether.

    >>> from tetherdrag_cli.physics.environment import UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(4.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 10], [0, 0, 0], [0, 0, 0], [0, 0, 0], 1.0)
    >>> up, low = trivial_forces(s, env, epsilon=0.0)
    >>> up.tolist(), low.tolist()
    ([[80.0, 0.0, 0.0]], [[80.0, 0.0, 0.0]])
    """
    z = states.midpoint[:, 2]
    apparent = environment.wind.velocity(z) - 0.5 * (states.upper_velocity + states.lower_velocity)
    speed = np.sqrt(np.einsum("mk,mk->m", apparent, apparent) + epsilon * epsilon)
    density, _, cd = local_coefficients(environment, z, speed, states.diameter)
    drag = (cd * 0.5 * density * speed * states.diameter * states.length)[:, None] * apparent
    half = 0.5 * drag
    return half, half.copy()


def kite_direction(
    alpha: NDArray[np.float64], ehat_chord: NDArray[np.float64], ehat_span: NDArray[np.float64]
) -> NDArray[np.float64]:
    """awebox's drag direction of 'kite_only', ``d_hat = cos(alpha) e_chord + sin(alpha) e_span``.

    Parameters
    ----------
    alpha : ndarray, shape (M,)
        Angle of attack [rad].
    ehat_chord, ehat_span : ndarray, shape (M, 3)
        Chord and span unit vectors [-].

    Notes
    -----
    It lies along the kite's apparent velocity only where ``alpha = 0``: awebox's 3-DOF kite
    aligns its chord axis with the apparent velocity, so that holds on a 3-DOF export. With a
    6-DOF kite and ``alpha != 0`` the direction tilts towards the span (not the up axis).
    """
    return np.cos(alpha)[:, None] * ehat_chord + np.sin(alpha)[:, None] * ehat_span


def kite_only_forces(states: SegmentStates, environment: Environment, kite: KiteAerodynamics) -> Forces:
    """awebox's 'kite_only' model on a kite segment [N]: ``F_u = C_D q d L d_hat / 4``, ``F_l = 0``.

    ``q`` is the kite's dynamic pressure [Pa] and ``d_hat`` :func:`kite_direction`, both from
    the export's kite aerodynamics; ``d`` and ``L`` the segment's diameter and length [m];
    ``C_D`` at the Reynolds number of the kite's airspeed in the air at the segment midpoint.
    It is the classic quarter estimate
    (:func:`~tetherdrag_cli.physics.models.quarter_estimate`) with the kite's own airspeed.
    """
    z = states.midpoint[:, 2]
    _, _, cd = local_coefficients(environment, z, kite.airspeed, states.diameter)
    direction = kite_direction(kite.alpha, kite.ehat_chord, kite.ehat_span)
    upper = (0.25 * cd * kite.dynamic_pressure * states.diameter * states.length)[:, None] * direction
    return upper, np.zeros_like(upper)


def element_model_forces(
    model: str, states: SegmentStates, environment: Environment, n_elements: int, epsilon: float = 1e-6
) -> Forces:
    """Node forces of awebox's element models 'split', 'multi' and 'equivalent' [N].

    Parameters
    ----------
    model : str
        'split' (``N_E = 1``, half), 'multi' (``N_E``, lever) or 'equivalent' (``N_E``,
        :func:`~tetherdrag_cli.physics.split.awebox_equivalent_split`).
    states, environment, n_elements, epsilon
        As :func:`~tetherdrag_cli.physics.elements.element_load`.

    Raises
    ------
    FrameUndefinedError
        'equivalent' on a tether parallel to y.
    """
    if model == "split":
        return half_split(element_load(states, environment, 1, epsilon), states.axis)
    rules = {"multi": lever_split, "equivalent": awebox_equivalent_split}
    if model not in rules:
        raise ValueError(f"{model!r} is not one of awebox's element models (split, multi, equivalent)")
    return rules[model](element_load(states, environment, n_elements, epsilon), states.axis)


__all__ = [
    "AWEBOX_MODEL_FORMULAS",
    "AWEBOX_MODEL_NAMES",
    "KiteAerodynamics",
    "element_model_forces",
    "kite_direction",
    "kite_only_forces",
    "trivial_forces",
]

"""The element model of the note (section 2.2, eqs. 1-11), vectorised over states and elements.

The drag of a segment is carried by two vectors, the total drag and its first moment along the
segment,

    D  = sum_e D_e                         [N]
    M1 = sum_e phi_e D_e                   [N]

with ``phi_e = (e + 1/2) / N_E`` the element midpoints. Everything the tool reports follows from
the pair: the physical moment about the segment midpoint (the note's eq. 11 with the sign
corrected, see ``docs/theory.md``)

    tau = sum_e (qbar_e - qbar) x D_e = sum_e (phi_e - 1/2) t x D_e = t x (M1 - D/2)   [N m]

and the node forces of every split rule (:mod:`tetherdrag_cli.physics.split`). The reference
(:mod:`tetherdrag_cli.physics.reference`) computes the same pair as integrals.

Because positions and velocities are linear in ``phi``, the element averages of eqs. (1)-(4)
are the values at ``phi_e``, and the element drag of eq. (10) is

    D_e = f_eps(phi_e) / N_E,

with the drag density (force per unit ``phi``) of :func:`drag_density`. The element models are
therefore midpoint rules for the integral of ``f_0``, the exact-norm density.

How the density follows from the apparent velocity is the environment's drag law
(``Environment.law``), one of :data:`~tetherdrag_cli.physics.laws.DRAG_LAWS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .environment import Environment
from .laws import LocalFlow
from .quadrature import QuadratureRule, midpoint_rule
from .segment import SegmentStates


@dataclass(frozen=True)
class SegmentLoad:
    """Total drag and its first moment along the segment, for ``M`` states.

    Parameters
    ----------
    total : ndarray, shape (M, 3)
        ``D``, the total drag on the segment [N].
    first_moment : ndarray, shape (M, 3)
        ``M1``, the drag weighted by the position ``phi`` along the segment, 0 at the lower
        node and 1 at the upper [N].

    Examples
    --------
    >>> load = SegmentLoad(np.array([[2.0, 0.0, 0.0]]), np.array([[1.5, 0.0, 0.0]]))
    >>> load.moment(np.array([[0.0, 0.0, 10.0]])).tolist()  # t x (M1 - D/2)
    [[0.0, 5.0, 0.0]]
    """

    total: NDArray[np.float64]
    first_moment: NDArray[np.float64]

    def moment(self, axis: NDArray[np.float64]) -> NDArray[np.float64]:
        """Physical moment about the segment midpoint ``tau = t x (M1 - D/2)`` [N m].

        Parameters
        ----------
        axis : ndarray, shape (M, 3)
            Segment vector ``t = q_u - q_l`` [m].
        """
        return np.cross(axis, self.first_moment - 0.5 * self.total)


def _local_flow(
    states: SegmentStates, phi: NDArray[np.float64], environment: Environment, epsilon: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Height ``z`` [m] (M, P), apparent velocity ``u_a`` [m/s] (M, P, 3), ``|u_a|_eps^2`` (M, P)."""
    phi = np.broadcast_to(phi, (len(states), np.shape(phi)[-1]))
    t = states.axis
    position = states.lower_position[:, None, :] + phi[..., None] * t[:, None, :]
    dv = states.upper_velocity - states.lower_velocity
    velocity = states.lower_velocity[:, None, :] + phi[..., None] * dv[:, None, :]
    z = position[..., 2]
    apparent = environment.wind.velocity(z) - velocity
    speed_sq = np.einsum("mpk,mpk->mp", apparent, apparent) + epsilon * epsilon
    return z, apparent, speed_sq


def local_coefficients(
    environment: Environment,
    z: NDArray[np.float64],
    speed: NDArray[np.float64],
    diameter: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Density, Reynolds number and drag coefficient where the tether is at height ``z``.

    Parameters
    ----------
    environment : Environment
        Air and drag-coefficient models.
    z : ndarray
        Heights [m].
    speed : ndarray, same shape
        Apparent speed ``|u_a|`` (smoothed or not) [m/s].
    diameter : ndarray, broadcastable
        Tether diameter ``d`` [m].

    Returns
    -------
    density : ndarray
        ``rho(z)`` [kg/m^3].
    reynolds : ndarray
        ``Re = rho |u_a| d / mu(z)`` [-]; NaN when the drag coefficient does not need it.
    cd : ndarray
        ``C_D`` [-]. Where ``|u_a| = 0`` (``Re = 0``, where a correlation may be infinite), the
        correlation is evaluated at ``Re = 1`` instead: the drag is zero there whatever ``C_D``.
    """
    density = environment.air.density(z)
    model = environment.drag_coefficient
    if not model.needs_reynolds:
        return density, np.full(np.shape(z), np.nan), model(speed)
    reynolds = density * speed * diameter / environment.air.viscosity(z)
    cd = model(np.where(reynolds > 0.0, reynolds, 1.0))
    return density, reynolds, cd


def reynolds_numbers(
    states: SegmentStates, phi: NDArray[np.float64], environment: Environment, epsilon: float = 0.0
) -> NDArray[np.float64]:
    """Reynolds numbers ``Re = rho |u_a|_eps d / mu`` [-] at positions ``phi``, shape (M, P).

    The Reynolds numbers :func:`drag_density` uses (with the same ``epsilon``), for reporting
    the elements outside a correlation's range of validity.
    """
    z, _, speed_sq = _local_flow(states, np.asarray(phi, dtype=float), environment, epsilon)
    density = environment.air.density(z)
    return np.asarray(density * np.sqrt(speed_sq) * states.diameter[:, None] / environment.air.viscosity(z))


def drag_density(
    states: SegmentStates,
    phi: NDArray[np.float64],
    environment: Environment,
    epsilon: float = 0.0,
    length_smoothing: float | NDArray[np.float64] = 0.0,
) -> NDArray[np.float64]:
    """Drag per unit ``phi`` along the segment, ``f(phi)`` [N].

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    phi : ndarray, shape (M, P) or (P,)
        Positions along each segment, 0 at the lower node, 1 at the upper [-].
    environment : Environment
        Wind, air, drag-coefficient models and drag law.
    epsilon : float
        Smoothing ``eps`` of the smooth norm ``|v|_eps = sqrt(v.v + eps^2)`` applied to the
        apparent velocity (eq. 8) [m/s]. 0 gives the exact norm.
    length_smoothing : float or ndarray, broadcastable to (M, P)
        Smoothing of the perpendicular length, ``N_E eps`` for an element model (eq. 9 scaled
        to the whole segment), ``eps / w_i`` at node ``i`` of a quadrature rule [m]. 0 for the
        exact reference.

    Returns
    -------
    ndarray, shape (M, P, 3)
        With the default law (``note``), ``f = C_D (rho / 2) |u_a|_eps u_a d l_perp`` [N], with
        the apparent velocity ``u_a = u_inf(z) - dq(phi)`` (eq. 7) and the perpendicular length
        of the whole segment ``l_perp = sqrt(L^2 - (t . u_a / |u_a|_eps)^2 + length_smoothing^2)``
        [m] (eq. 9), computed as ``sqrt((|t x u_a|^2 + L^2 eps^2) / |u_a|_eps^2 +
        length_smoothing^2)``, the same value without cancellation for a tether nearly parallel
        to ``u_a``. Other laws: see ``Environment.law``.

    Notes
    -----
    The drag of element ``e`` of ``N_E`` (eq. 10) is ``f(phi_e) / N_E`` with
    ``epsilon = eps`` and ``length_smoothing = N_E eps``: eq. (9) with ``t_e = t / N_E`` gives
    ``l_perp,e = l_perp / N_E``. ``rho`` and ``C_D`` are evaluated at ``phi``: the element's
    midpoint height and Reynolds number ``rho |u_a|_eps d / mu`` for an element model, pointwise
    for the reference. Where ``u_a = 0`` exactly and ``epsilon = 0``, ``f = 0``.

    Examples
    --------
    Uniform wind of 10 m/s across a 100 m vertical tether at rest, 1 cm thick, rho = 1.2 kg/m^3:
    ``f = C_D (rho/2) |u|^2 d L = 0.6 * 100 * 0.01 * 100 = 60 N`` everywhere:

    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(10.0), UniformAir(1.2), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 150], [0, 0, 50], [0, 0, 0], [0, 0, 0], 0.01)
    >>> drag_density(s, np.array([0.0, 0.5, 1.0]), env)[0, :, 0].round(12).tolist()
    [60.0, 60.0, 60.0]
    """
    z, apparent, speed_sq = _local_flow(states, phi, environment, epsilon)
    diameter = states.diameter[:, None]
    density, _, cd = local_coefficients(environment, z, np.sqrt(speed_sq), diameter)
    flow = LocalFlow(apparent, speed_sq, states.axis, cd, density, diameter, epsilon, length_smoothing)
    return environment.law.force_density(flow)


def element_midpoints(n_elements: int) -> NDArray[np.float64]:
    """Element midpoints ``phi_e = (e + 1/2) / N_E`` [-], shape (N_E,): the midpoint rule's nodes."""
    return midpoint_rule(n_elements).nodes


def _rule(n_elements: int, quadrature: QuadratureRule | None) -> QuadratureRule:
    return midpoint_rule(n_elements) if quadrature is None else quadrature


def element_drag(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float = 1e-6,
    quadrature: QuadratureRule | None = None,
) -> NDArray[np.float64]:
    """Drag ``D_e`` of each of ``N_E`` equal elements (eqs. 1-10) [N], shape (M, N_E, 3).

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    environment : Environment
        Wind, air and drag-coefficient models, and the drag law.
    n_elements : int
        Number of elements ``N_E`` >= 1 (of the midpoint rule, when ``quadrature`` is None).
    epsilon : float
        Smooth-norm parameter ``eps`` of eqs. (8) and (9) [m/s, m]; awebox uses 1e-6.
    quadrature : QuadratureRule, optional
        Another rule (:mod:`tetherdrag_cli.physics.quadrature`): the drag carried by each of
        its ``K`` nodes, ``w_i f(phi_i)`` with the length smoothing ``eps / w_i``, shape
        (M, K, 3). Default: the midpoint rule of ``n_elements``, the note's elements.

    Examples
    --------
    The note's worked example: apparent speed 0 at the lower node, 8 m/s at the upper, one
    element gives ``C_D (rho/2) d L (4 m/s)^2``:

    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    >>> float(element_drag(s, env, 1, epsilon=0.0)[0, 0, 0])
    16.0
    """
    rule = _rule(n_elements, quadrature)
    f = drag_density(states, rule.nodes, environment, epsilon, rule.length_smoothing(epsilon))
    if rule.equal_elements:
        return f / rule.n_elements  # the note's D_e = f(phi_e) / N_E, bit for bit
    return f * np.broadcast_to(rule.weights, f.shape[:2])[..., None]


def element_load(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float = 1e-6,
    quadrature: QuadratureRule | None = None,
) -> SegmentLoad:
    """Total drag and first moment of the ``N_E``-element model (eqs. 1-11, 17, 19).

    Parameters and units as :func:`element_drag`; with a ``quadrature`` rule,
    ``D = sum_i w_i f(phi_i)`` and ``M1 = sum_i w_i phi_i f(phi_i)``. The moment about the
    midpoint follows as ``SegmentLoad.moment(states.axis)``.

    Examples
    --------
    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    >>> load = element_load(s, env, 2, epsilon=0.0)
    >>> load.total.tolist(), load.moment(s.axis).tolist()
    ([[20.0, 0.0, 0.0]], [[0.0, 4.0, 0.0]])

    Two Gauss nodes integrate the worked example's ``64 phi^2`` exactly, ``64/3``:

    >>> from tetherdrag_cli.physics.quadrature import gauss_rule
    >>> round(float(element_load(s, env, 2, 0.0, gauss_rule(2)).total[0, 0]) * 3, 12)
    64.0
    """
    rule = _rule(n_elements, quadrature)
    drag = element_drag(states, environment, n_elements, epsilon, rule)
    if rule.per_state:
        first = np.einsum("mn,mnk->mk", rule.nodes, drag)
    else:
        first = np.einsum("n,mnk->mk", rule.nodes, drag)
    return SegmentLoad(total=drag.sum(axis=1), first_moment=first)

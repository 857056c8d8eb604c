"""The drag laws: how the drag per unit length follows from the apparent velocity.

A law turns the local apparent velocity into a drag density (force per unit ``phi``); the element
model (:mod:`tetherdrag_cli.physics.elements`) and the reference evaluate it. ``DRAG_LAWS``:

- ``note`` (:class:`NoteLaw`, the default): the note's eq. (10), the force along the full
  apparent velocity with the perpendicular length, ``|f| = C_D (rho/2) d L |u_a|^2 sin(theta)``;
- ``crossflow`` (:class:`CrossflowLaw`): the independence (cross-flow) principle of
  KiteModels.jl KPS4 and KPS3, MoorDyn and Makani, the force along the apparent velocity's component
  perpendicular to the element, ``|f| = C_D (rho/2) d L |u_a|^2 sin^2(theta)``, plus MoorDyn's
  optional tangential term on the axial component;
- ``normal`` (:class:`NormalLaw`): KiteModels.jl's SymbolicAWEModel, the note's magnitude
  directed along the perpendicular component, ``f = C_D (rho/2) d L |u_a| u_perp``,
  ``|f| = C_D (rho/2) d L |u_a|^2 sin(theta)``,

with ``theta`` the angle between the tether and the apparent wind. ``docs/environment.md``
compares them.

``DRAG_LAWS`` is a :class:`~tetherdrag_cli.physics.registry.Registry`: the class, its case-file
reader and the keys only it takes (``ct``); ``DRAG_LAWS.register(name, Entry(...))`` adds a law.
A law has a ``name``, ``force_density(flow: LocalFlow)`` (numpy) and, optionally,
``symbolic_force(ca, ua, t, cd, rho, d, epsilon, smoothing)``, its CasADi form for ``export``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .registry import CaseTable, Entry, Registry, non_negative
from .vectors import cross


def _symbolic_parts(ca: Any, ua: Any, t: Any, epsilon: float) -> tuple[Any, Any, Any]:
    """``t . t``, ``u_a x t`` and ``|u_a|_eps^2`` as CasADi expressions."""
    return ca.dot(t, t), ca.cross(ua, t), ca.dot(ua, ua) + epsilon * epsilon


@dataclass(frozen=True)
class LocalFlow:
    """What a drag law's ``force_density`` is given: the flow at ``P`` points of ``M`` segments.

    Parameters
    ----------
    apparent : ndarray, shape (M, P, 3)
        Apparent velocity ``u_a`` [m/s].
    speed_squared : ndarray, shape (M, P)
        ``|u_a|_eps^2 = u_a . u_a + eps^2`` [m^2/s^2].
    axis : ndarray, shape (M, 3)
        Segment vector ``t`` [m].
    cd : ndarray, shape (M, P)
        Drag coefficient ``C_D`` [-].
    density : ndarray, shape (M, P)
        Air density ``rho`` [kg/m^3].
    diameter : ndarray, shape (M, 1)
        Tether diameter ``d`` [m].
    epsilon : float
        Smooth-norm parameter [m/s].
    length_smoothing : float or ndarray, broadcastable to (M, P)
        Smoothing ``s`` of the perpendicular length [m].
    """

    apparent: NDArray[np.float64]
    speed_squared: NDArray[np.float64]
    axis: NDArray[np.float64]
    cd: NDArray[np.float64]
    density: NDArray[np.float64]
    diameter: NDArray[np.float64]
    epsilon: float
    length_smoothing: float | NDArray[np.float64]


@dataclass(frozen=True)
class NoteLaw:
    """The note's drag law, eq. (10): force along the apparent velocity, projected length.

    ``f = C_D (rho/2) d |u_a|_eps l_perp u_a`` [N] per unit ``phi``, with the perpendicular
    length of the whole segment ``l_perp = sqrt(L^2 - (t . u_a/|u_a|_eps)^2 + s^2)`` [m] (eq. 9;
    ``s`` the length smoothing, ``N_E eps`` for an element model). Its magnitude is
    ``C_D (rho/2) d L |u_a|^2 sin(theta)`` (exact norms), ``theta`` the angle between the tether
    and ``u_a``.
    """

    name: str = field(default="note", init=False, repr=False)

    def force_density(self, flow: LocalFlow) -> NDArray[np.float64]:
        """Drag per unit ``phi`` [N], shape (M, P, 3), of the :class:`LocalFlow` ``flow``."""
        apparent, t, epsilon = flow.apparent, flow.axis, flow.epsilon
        speed_sq = flow.speed_squared
        speed = np.sqrt(speed_sq)
        # t.t - (t.e_ua)^2 with e_ua = u_a/|u_a|_eps, written as (|t x u_a|^2 + L^2 eps^2)/|u_a|_eps^2:
        # the same value without the cancellation of the difference when t is nearly parallel to u_a.
        normal = cross(apparent, t[:, None, :])
        length_sq = np.einsum("mk,mk->m", t, t)[:, None]
        numerator = np.einsum("mpk,mpk->mp", normal, normal) + length_sq * (epsilon * epsilon)
        safe = np.where(speed_sq > 0.0, speed_sq, 1.0)
        perp_sq = np.where(speed_sq > 0.0, numerator / safe, length_sq)
        l_perp = np.sqrt(perp_sq + flow.length_smoothing**2)
        cd, density, diameter = flow.cd, flow.density, flow.diameter
        scale = cd * 0.5 * density * speed * diameter * l_perp  # the core's expression, in its order
        return scale[..., None] * apparent

    def symbolic_force(
        self, ca: Any, ua: Any, t: Any, cd: Any, rho: Any, d: float, epsilon: float, smoothing: Any
    ) -> Any:
        """The drag density ``f`` [N] at one node as a CasADi 3-vector: ``u_a``, ``t`` [m/s, m]
        3-vectors, ``C_D``, ``rho``, ``d``, ``eps`` and the length smoothing as :meth:`force_density`."""
        length_sq, normal, speed_sq = _symbolic_parts(ca, ua, t, epsilon)
        numerator = ca.dot(normal, normal) + length_sq * (epsilon * epsilon)
        if epsilon > 0.0:
            perp_sq = numerator / speed_sq
        else:
            perp_sq = ca.if_else(speed_sq > 0.0, numerator / ca.fmax(speed_sq, 1e-300), length_sq)
        l_perp = ca.sqrt(perp_sq + smoothing * smoothing)
        return (cd * 0.5 * rho * ca.sqrt(speed_sq) * d * l_perp) * ua


@dataclass(frozen=True)
class CrossflowLaw:
    """The cross-flow (independence) principle, with MoorDyn's optional tangential drag.

    Parameters
    ----------
    ct : float
        Tangential (skin-friction) drag coefficient [-] on the axial component of the apparent
        velocity, referred to the surface area ``pi d L`` as MoorDyn's ``Cdt``/``CdAx``;
        0 (the default) for KiteModels.jl KPS4's and Makani's law.

    Notes
    -----
    Per unit ``phi``,

        f = C_D (rho/2) d L |u_perp|_eps u_perp + ct (rho/2) pi d L |u_par|_eps u_par     [N],

    with ``u_perp = u_a - (u_a . e) e`` and ``u_par = (u_a . e) e``, computed as
    ``u_perp = t x (u_a x t) / L^2`` and ``|u_perp|^2 = |u_a x t|^2 / L^2`` (the cross-product
    form, without the cancellation of ``|u_a|^2 - (u_a . e)^2`` for a tether nearly parallel to
    ``u_a``). Exact norms: ``|f| = C_D (rho/2) d L |u_a|^2 sin^2(theta)`` for ``ct = 0``, that is
    ``sin(theta)`` times the note's law, and perpendicular to the tether. The element of ``N_E``
    carries ``f(phi_e) / N_E`` (length ``L / N_E``); no length smoothing is needed.
    """

    ct: float = 0.0
    name: str = field(default="crossflow", init=False, repr=False)

    def force_density(self, flow: LocalFlow) -> NDArray[np.float64]:
        """Drag per unit ``phi`` [N], shape (M, P, 3), of the :class:`LocalFlow` ``flow``
        (``speed_squared`` and ``length_smoothing`` are unused: this law smooths the norms of the
        perpendicular and axial components by ``epsilon`` itself)."""
        apparent, axis, epsilon, cd = flow.apparent, flow.axis, flow.epsilon, flow.cd
        half = 0.5 * flow.density * flow.diameter  # rho d / 2 [kg/m^2]
        t = axis[:, None, :]
        length_sq = np.einsum("mk,mk->m", axis, axis)[:, None]
        length = np.sqrt(length_sq)
        normal = cross(apparent, t)  # u_a x t, |u_a x t| = |u_perp| L
        perpendicular = cross(t, normal) / length_sq[..., None]  # t x (u_a x t) / L^2 = u_perp
        perp_speed = np.sqrt(np.einsum("mpk,mpk->mp", normal, normal) / length_sq + epsilon * epsilon)
        f = (cd * half * length * perp_speed)[..., None] * perpendicular
        if self.ct != 0.0:
            axial = np.einsum("mpk,mpk->mp", apparent, np.broadcast_to(t, apparent.shape)) / length
            axial_speed = np.sqrt(axial * axial + epsilon * epsilon)
            # ct (rho d / 2) pi L |u_par| u_par with u_par = axial t / L
            f = f + (self.ct * np.pi * half * axial_speed * axial)[..., None] * t
        return f

    def symbolic_force(
        self, ca: Any, ua: Any, t: Any, cd: Any, rho: Any, d: float, epsilon: float, smoothing: Any
    ) -> Any:
        """The drag density ``f`` [N] at one node for CasADi; as :meth:`NoteLaw.symbolic_force`."""
        length_sq, normal, _ = _symbolic_parts(ca, ua, t, epsilon)
        perpendicular = ca.cross(t, normal) / length_sq
        half = 0.5 * rho * d
        length = ca.sqrt(length_sq)
        perp_speed = ca.sqrt(ca.dot(normal, normal) / length_sq + epsilon * epsilon)
        f = (cd * half * length * perp_speed) * perpendicular
        if self.ct != 0.0:
            axial = ca.dot(ua, t) / length
            axial_speed = ca.sqrt(axial * axial + epsilon * epsilon)
            f = f + (self.ct * np.pi * half * axial_speed * axial) * t
        return f


@dataclass(frozen=True)
class NormalLaw:
    """KiteModels.jl SymbolicAWEModel's law: the note's magnitude along the perpendicular component.

    Notes
    -----
    Per unit ``phi``,

        f = C_D (rho/2) d L |u_a|_eps u_perp     [N],

    with ``u_perp = t x (u_a x t) / L^2`` (the apparent velocity's component perpendicular to the
    tether, without the cancellation of ``u_a - (u_a . e) e``). Exact norms:
    ``|f| = C_D (rho/2) d L |u_a|^2 sin(theta)``, the note's magnitude (``l_perp |u_a| = L |u_perp|``),
    along the cross-flow law's direction: ``f = f_cross / sin(theta)`` and ``|f| = |f_note|``. The
    function is smooth in ``u_a`` wherever ``|u_a|_eps`` is; no length smoothing is needed.

    References
    ----------
    KiteModels.jl, ``src/mtk_model.jl`` (``force_eqs!``): ``drag_force = 0.5 rho cd_tether
    |va| (len d) app_perp_vel``, half to each point, with ``va`` at the segment's mean height
    and velocity.
    """

    name: str = field(default="normal", init=False, repr=False)

    def force_density(self, flow: LocalFlow) -> NDArray[np.float64]:
        """Drag per unit ``phi`` [N], shape (M, P, 3), of the :class:`LocalFlow` ``flow``
        (``length_smoothing`` is unused)."""
        axis = flow.axis
        t = axis[:, None, :]
        length_sq = np.einsum("mk,mk->m", axis, axis)[:, None]
        normal = cross(flow.apparent, t)  # u_a x t
        perpendicular = cross(t, normal) / length_sq[..., None]  # u_perp
        cd, density, diameter = flow.cd, flow.density, flow.diameter
        scale = cd * 0.5 * density * diameter * np.sqrt(length_sq) * np.sqrt(flow.speed_squared)
        return scale[..., None] * perpendicular

    def symbolic_force(
        self, ca: Any, ua: Any, t: Any, cd: Any, rho: Any, d: float, epsilon: float, smoothing: Any
    ) -> Any:
        """The drag density ``f`` [N] at one node for CasADi; as :meth:`NoteLaw.symbolic_force`."""
        length_sq, normal, speed_sq = _symbolic_parts(ca, ua, t, epsilon)
        perpendicular = ca.cross(t, normal) / length_sq
        return (cd * 0.5 * rho * d * ca.sqrt(length_sq) * ca.sqrt(speed_sq)) * perpendicular


def _crossflow(drag: CaseTable) -> CrossflowLaw:
    return CrossflowLaw(drag.number("ct", 0.0, non_negative, ">= 0"))


#: Drag laws by their case-file name (``[drag] law``): the class, its reader and the keys only it
#: takes (refused with the other laws: ``used only with law = 'crossflow'``).
DRAG_LAWS: Registry[Entry] = Registry(
    "drag law",
    {
        "note": Entry(NoteLaw, lambda drag: NoteLaw()),
        "crossflow": Entry(CrossflowLaw, _crossflow, ("ct",)),
        "normal": Entry(NormalLaw, lambda drag: NormalLaw()),
    },
)

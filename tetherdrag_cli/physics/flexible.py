"""The flexible tether: the quasi-static shape between the two nodes, and the straight comparison.

A quasi-static, inextensible, perfectly flexible tether of length ``L_t`` (docs/theory.md, "The
flexible tether"): with arc length ``s`` from the lower node, tension vector ``T(s) = |T| t``,

    dr/ds = t = T/|T|,     dT/ds = -f(r, t, s),     r(0) = q_l,   r(L_t) = q_u,

``f`` the loads per unit length of :class:`~tetherdrag_cli.physics.tether.TetherLoad` (drag,
weight, centrifugal). Given the tension at the upper node, ``L_t`` follows (and the reverse). The
tether pulls the upper node with ``-T(L_t)`` and the lower node with ``T(0)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .environment import Environment
from .segment import SegmentStates
from .tether import TetherSpec

#: Default relative tolerance of the shape's node forces, on ``|D_ref|`` [-].
DEFAULT_SHAPE_RTOL = 1e-8


@dataclass(frozen=True)
class FlexibleResult:
    """The flexible tether of ``M`` states, and its straight comparison.

    Parameters
    ----------
    upper, lower : ndarray, shape (M, 3)
        Forces of the tether on the upper node (``-T(L_t)``) and on the lower node (``T(0)``) [N].
    upper_perp, lower_perp : ndarray, shape (M, 3)
        Their parts normal to the chord ``c = (q_u - q_l)/|q_u - q_l|`` [N].
    tension_upper, tension_lower : ndarray, shape (M,)
        ``|T(L_t)|`` and ``|T(0)|`` [N].
    length : ndarray, shape (M,)
        ``L_t`` [m].
    sag : ndarray, shape (M,)
        Largest distance of the shape from the chord [m].
    straight_upper, straight_lower : ndarray, shape (M, 3)
        Node forces of the straight segment under the same loads: the reference drag of the
        chord plus the tether's weight and centrifugal load (its mass ``mu L_t`` spread along the
        chord), split by the equivalent rule [N].
    straight_error_upper, straight_error_lower : ndarray, shape (M,)
        ``|P (F_flexible - F_straight)| / |D_ref|`` per node, ``P`` the projection normal to the
        chord, ``D_ref`` the reference drag of the straight segment [-]; NaN where ``D_ref = 0``.
    drag_scale : ndarray, shape (M,)
        ``|D_ref|`` [N].
    estimate : ndarray, shape (M,)
        Estimated error of the flexible node forces (either node, the whole vector), divided by
        ``|D_ref|`` [-]; NaN where ``D_ref = 0``.
    converged : ndarray of bool, shape (M,)
        Whether the shape was solved to its tolerance; a state that was not has NaN results.
    reason : tuple of str
        Why a state did not converge; ``""`` where it did.
    arc : ndarray, shape (M, S)
        Arc length ``s`` of the shape's sample points [m].
    positions : ndarray, shape (M, S, 3)
        ``r(s)`` at those points [m].
    tensions : ndarray, shape (M, S)
        ``|T(s)|`` there [N].
    tolerance : float
        The requested relative tolerance [-].
    """

    upper: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper_perp: NDArray[np.float64]
    lower_perp: NDArray[np.float64]
    tension_upper: NDArray[np.float64]
    tension_lower: NDArray[np.float64]
    length: NDArray[np.float64]
    sag: NDArray[np.float64]
    straight_upper: NDArray[np.float64]
    straight_lower: NDArray[np.float64]
    straight_error_upper: NDArray[np.float64]
    straight_error_lower: NDArray[np.float64]
    drag_scale: NDArray[np.float64]
    estimate: NDArray[np.float64]
    converged: NDArray[np.bool_]
    reason: tuple[str, ...]
    arc: NDArray[np.float64]
    positions: NDArray[np.float64]
    tensions: NDArray[np.float64]
    tolerance: float

    @property
    def straight_error(self) -> NDArray[np.float64]:
        """The larger of the two nodes' straight-segment errors [-], shape (M,)."""
        return np.fmax(self.straight_error_upper, self.straight_error_lower)


def solve_shapes(
    states: SegmentStates,
    environment: Environment,
    spec: TetherSpec,
    epsilon: float = 0.0,
    *,
    tension: ArrayLike | None = None,
    length: ArrayLike | None = None,
    rtol: float = DEFAULT_SHAPE_RTOL,
) -> FlexibleResult:
    """The flexible tether of ``M`` states (see the module's docstring).

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states (the nodes, their velocities, the diameter).
    environment : Environment
        Wind, air, C_D and drag law.
    spec : TetherSpec
        The ``[tether]`` table: mass, gravity, rotation, and the tension or length.
    epsilon : float
        Smooth-norm parameter of the drag law [m/s].
    tension, length : array_like, shape (M,) or scalar, optional
        The tension at the upper node [N] or the length [m] of each state, in place of the spec's
        (a tension sweep, a trajectory's tension at every instant); at most one of the two.
    rtol : float
        Relative tolerance of the node forces on ``|D_ref|`` [-].
    """
    raise NotImplementedError

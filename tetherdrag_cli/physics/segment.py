"""The state of straight tether segments, vectorised over ``M`` states.

Conventions (``shared/notes/physics.md``): earth frame with x along the dominant wind, z up;
segment vector ``t = q_u - q_l`` from the lower to the upper node, length ``L = |t|``, unit axis
``e = t / L``. A point of the segment is labelled by ``phi`` in [0, 1], 0 at the lower node:
``q(phi) = q_l + phi t`` and ``dq(phi) = dq_l + phi (dq_u - dq_l)`` (note, eqs. 1-4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _as_vectors(x: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"expected shape (M, 3) or (3,), got {a.shape}")
    return a


@dataclass(frozen=True)
class SegmentStates:
    """Positions [m], velocities [m/s] and diameters [m] of ``M`` straight segments.

    Parameters
    ----------
    upper_position, lower_position : array_like, shape (M, 3) or (3,)
        Node positions ``q_u``, ``q_l`` in the earth frame [m].
    upper_velocity, lower_velocity : array_like, shape (M, 3) or (3,)
        Node velocities ``dq_u``, ``dq_l`` in the earth frame [m/s].
    diameter : array_like, shape (M,) or scalar
        Tether diameter ``d`` [m].

    Examples
    --------
    >>> s = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)
    >>> s.length
    array([100.])
    """

    upper_position: NDArray[np.float64]
    lower_position: NDArray[np.float64]
    upper_velocity: NDArray[np.float64]
    lower_velocity: NDArray[np.float64]
    diameter: NDArray[np.float64]

    @classmethod
    def from_arrays(
        cls,
        upper_position: ArrayLike,
        lower_position: ArrayLike,
        upper_velocity: ArrayLike,
        lower_velocity: ArrayLike,
        diameter: ArrayLike,
    ) -> SegmentStates:
        """Build from array-likes, broadcasting single vectors and a scalar diameter."""
        qu, ql = _as_vectors(upper_position), _as_vectors(lower_position)
        vu, vl = _as_vectors(upper_velocity), _as_vectors(lower_velocity)
        m = max(len(qu), len(ql), len(vu), len(vl), np.size(diameter))
        qu, ql, vu, vl = (np.broadcast_to(a, (m, 3)).copy() for a in (qu, ql, vu, vl))
        d = np.broadcast_to(np.asarray(diameter, dtype=float).reshape(-1), (m,)).copy()
        return cls(qu, ql, vu, vl, d)

    def __len__(self) -> int:
        return len(self.upper_position)

    @property
    def axis(self) -> NDArray[np.float64]:
        """Segment vector ``t = q_u - q_l`` [m], shape (M, 3)."""
        return self.upper_position - self.lower_position

    @property
    def length(self) -> NDArray[np.float64]:
        """Segment length ``L = |t|`` [m], shape (M,)."""
        return np.linalg.norm(self.axis, axis=-1)

    @property
    def midpoint(self) -> NDArray[np.float64]:
        """Segment midpoint ``qbar = (q_u + q_l) / 2`` [m], shape (M, 3)."""
        return 0.5 * (self.upper_position + self.lower_position)

    def take(self, index: ArrayLike) -> SegmentStates:
        """The states at ``index`` (an integer array or a slice)."""
        i = np.asarray(index) if not isinstance(index, slice) else index
        return SegmentStates(
            self.upper_position[i],
            self.lower_position[i],
            self.upper_velocity[i],
            self.lower_velocity[i],
            self.diameter[i],
        )

"""The data of an ``N_E`` sweep and the floor under which an error stops measuring it.

:class:`Sweep` holds the errors of the 'multi' model per ``N_E`` (with their floors and the
status of each row), :func:`local_slopes` the local orders between neighbouring points, and
:func:`normalised` / :func:`normalised_difference` normalise differences like the errors (by
``|D_ref|``, and ``L`` for the moment, as :func:`tetherdrag_cli.physics.models.normalised_errors`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..physics.elements import SegmentLoad
from ..physics.environment import Environment
from ..physics.models import QUANTITIES, NodeForces
from ..physics.segment import SegmentStates

#: Round-off of the kernels, normalised like the errors [-]: two evaluations of the same model
#: that differ only in rounding (``epsilon`` and exact norms at ``N_E = 1`` on the shipped cases)
#: differ by up to 1e-15; this allows ten times that.
ROUNDOFF = 1e-14
#: A point whose error is below this many times its floor is "near the floor": the floor makes up
#: more than 1% of the error, enough to bend the local slopes by a few hundredths, so the point
#: is excluded from the fit.
NEAR_FLOOR = 100.0
#: A point whose error is below this many times its floor is "at the floor": the floor is at
#: least half the error, which no longer measures the discretisation.
AT_FLOOR = 2.0

#: An element model: ``(states, environment, N_E, epsilon) -> SegmentLoad``; 'multi' is
#: :func:`tetherdrag_cli.physics.elements.element_load`, other quadrature rules plug in here.
ElementModel = Callable[[SegmentStates, Environment, int, float], SegmentLoad]


@dataclass(frozen=True)
class Sweep:
    """Errors of the 'multi' model for ``K`` values of ``N_E``, in increasing order.

    Parameters
    ----------
    n_elements : ndarray of int, shape (K,)
        ``N_E`` of each row; the row ``N_E = 1`` is also 'split' and 'single', which equal
        'multi' with one element (the moment arm is zero).
    values : dict of str to ndarray, shape (K, 3)
        The model's total drag, node forces [N] and moment about the midpoint [N m].
    error : dict of str to ndarray, shape (K,)
        Normalised errors of 'total', 'upper', 'lower', 'moment' against the reference [-]:
        ``|x - x_ref| / |D_ref|``, ``|tau - tau_ref| / (|D_ref| L)``. NaN where undefined.
    smoothing_bias : dict of str to ndarray, shape (K,)
        The part of the model due to ``epsilon``: the model with ``epsilon`` against the same
        model with exact norms, normalised like the errors [-].
    floor : dict of str to ndarray, shape (K,)
        ``smoothing_bias + reference error estimate + ROUNDOFF`` [-].
    status : ndarray of str, shape (K,)
        'fit' (inside the fit range), 'outside fit', 'near floor' (some error below
        ``NEAR_FLOOR`` times its floor, excluded from the fit), 'at floor' (some error below
        ``AT_FLOOR`` times its floor) or 'undefined' (the errors are not defined).
    deviation : dict of str to ndarray, shape (K, 3)
        The signed errors ``x - x_ref``, normalised like ``error`` (whose rows are their norms).
    """

    n_elements: NDArray[np.int64]
    values: dict[str, NDArray[np.float64]]
    error: dict[str, NDArray[np.float64]]
    smoothing_bias: dict[str, NDArray[np.float64]]
    floor: dict[str, NDArray[np.float64]]
    status: NDArray[np.str_]
    deviation: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    def local_slopes(self, quantity: str) -> NDArray[np.float64]:
        """Local orders ``-log(e_{i+1}/e_i) / log(N_{i+1}/N_i)`` between neighbours, shape (K-1,)."""
        return local_slopes(self.n_elements, self.error[quantity])


def local_slopes(n_elements: NDArray[np.int64], error: NDArray[np.float64]) -> NDArray[np.float64]:
    """Local orders between neighbouring sweep points [-], shape (K-1,).

    ``s_i = -log(e_{i+1} / e_i) / log(N_{i+1} / N_i)``: 2 for a midpoint rule on a smooth case.
    NaN where an error is zero or undefined.

    Examples
    --------
    >>> local_slopes(np.array([1, 2, 4]), np.array([1.0, 0.25, 0.0625])).tolist()
    [2.0, 2.0]
    """
    n = np.asarray(n_elements, dtype=float)
    e = np.asarray(error, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -np.diff(np.log(np.where(e > 0.0, e, np.nan))) / np.diff(np.log(n))
    return np.where(np.isfinite(s), s, np.nan)


def normalised(diff: dict[str, float], scale: float, length: float) -> dict[str, float]:
    """Differences [N], [N m] normalised as
    :func:`~tetherdrag_cli.physics.models.normalised_errors`: by ``|D_ref|`` (and ``L``)."""
    if scale == 0.0:
        return {q: math.nan for q in QUANTITIES}
    return {q: diff[q] / (scale * length if q == "moment" else scale) for q in QUANTITIES}


def normalised_difference(a: NodeForces, b: NodeForces, scale: float, length: float) -> dict[str, float]:
    """Normalised difference of two one-state results."""
    return normalised(
        {q: float(np.linalg.norm(a.get(q)[0] - b.get(q)[0])) for q in QUANTITIES}, scale, length
    )


__all__ = [
    "AT_FLOOR",
    "NEAR_FLOOR",
    "ROUNDOFF",
    "ElementModel",
    "Sweep",
    "local_slopes",
    "normalised",
    "normalised_difference",
    "worst_defined",
]


def worst_defined(errors: NDArray[np.float64]) -> float:
    """The largest of ``errors`` where it is defined (finite: ``|D_ref| > 0``); NaN when it is
    defined nowhere (no drag at any instant), without numpy's warning on an all-NaN slice.

    Examples
    --------
    >>> worst_defined(np.array([0.1, np.nan, 0.3])), worst_defined(np.array([np.nan]))
    (0.3, nan)
    """
    defined = errors[np.isfinite(errors)]
    return float(defined.max()) if defined.size else math.nan

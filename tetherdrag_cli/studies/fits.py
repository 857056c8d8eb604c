"""Observed orders of convergence, read from a sweep: fit ranges, fits, oscillations, Richardson.

:func:`choose_fit_range` finds the asymptotic range of a sweep (the points above the floor whose
local slopes agree), :func:`order_fit` fits ``error ~ C N_E^-p`` over it,
:func:`oscillation_count` tells an oscillating error from one whose slopes drift one way
(:func:`describe_drift` says which in the fit's reason), and :func:`richardson_extrapolation`
extrapolates from the two finest points of a stable range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..physics.models import QUANTITIES, NodeForces
from .sweep import Sweep, local_slopes, normalised

#: Largest spread (max - min) of the local slopes of every quantity inside the fit range [-].
SLOPE_SPREAD = 0.1
#: Fewest points of a fit range whose local slopes are called stable (two slopes to compare).
MIN_FIT_POINTS = 3
#: A change of the local slope between neighbours smaller than this is noise, not a trend [-].
OSCILLATION = 0.05


@dataclass(frozen=True)
class OrderFit:
    """Observed orders of convergence ``error ~ C N_E^-p``.

    Parameters
    ----------
    order : dict of str to float
        ``p`` of each quantity [-]; NaN when it could not be fitted.
    coefficient : dict of str to float
        ``C`` of each quantity [-]; NaN when not fitted.
    fit_range : tuple of int or None
        ``(N_min, N_max)``, the first and last ``N_E`` of the fit; ``None`` without a fit.
    stable : bool
        Whether the local slopes in the range are stable (spread at most ``SLOPE_SPREAD``).
    slope_spread : dict of str to float
        max - min of each quantity's local slopes inside the range [-].
    reason : str
        Which range was used and why, in one sentence.
    quantities : tuple of str
        The quantities with enough points above the floor to take part in the fit.
    """

    order: dict[str, float]
    coefficient: dict[str, float]
    fit_range: tuple[int, int] | None
    stable: bool
    slope_spread: dict[str, float]
    reason: str
    quantities: tuple[str, ...] = ()


@dataclass(frozen=True)
class Richardson:
    """Richardson extrapolation from the two finest points of the fit range.

    ``x_R = x_2 + (x_2 - x_1) / ((N_2 / N_1)^p - 1)`` per quantity, with its observed order ``p``.

    Parameters
    ----------
    n_elements : tuple of int
        ``(N_1, N_2)`` used.
    values : dict of str to ndarray, shape (3,)
        Extrapolated total drag, node forces [N] and moment [N m].
    difference : dict of str to float
        Normalised difference from the reference, like the errors [-]. Much smaller than the
        error at ``N_2``: the extrapolation confirms the reference to that level.
    """

    n_elements: tuple[int, int]
    values: dict[str, NDArray[np.float64]]
    difference: dict[str, float]


def choose_fit_range(
    n_elements: NDArray[np.int64], error: dict[str, NDArray[np.float64]], clean: dict[str, NDArray[np.bool_]]
) -> tuple[int, int, bool, list[str], str]:
    """The asymptotic range of the sweep: indices ``(a, b)`` into ``n_elements``, inclusive.

    Rule: only points above the floor (``clean``) count, and only quantities with at least
    ``MIN_FIT_POINTS`` such points. Starting from the finest point that is clean for all of
    them, the range extends towards fewer elements as long as the points stay clean and every
    quantity's local slopes in the range differ by at most ``SLOPE_SPREAD``: the largest ``N_E``
    range in which the error behaves as one power law. The range must end at the finest clean
    point: a range further down, chosen because its few slopes happen to agree, would pass an
    oscillating error off as a stable one. If the range has fewer than ``MIN_FIT_POINTS`` points
    (the error oscillates, e.g. at kinks of the integrand), the longest run of clean points is
    used and the fit is marked unstable.

    Returns
    -------
    a, b : int
        First and last index of the range; ``(-1, -1)`` when there is none.
    stable : bool
        Whether the local slopes in the range are stable.
    quantities : list of str
        The quantities that took part.
    reason : str
        The rule's outcome in words.
    """
    n = np.asarray(n_elements)
    quantities = [q for q in QUANTITIES if int(np.count_nonzero(clean[q])) >= MIN_FIT_POINTS]
    if not quantities:
        return -1, -1, False, [], "no quantity has 3 points above the floor: no order can be fitted"
    ok = np.logical_and.reduce([clean[q] for q in quantities])
    slopes = {q: local_slopes(n, error[q]) for q in quantities}

    def spread_ok(a: int, b: int) -> bool:
        for q in quantities:
            s = slopes[q][a:b]
            if not np.all(np.isfinite(s)) or float(s.max() - s.min()) > SLOPE_SPREAD:
                return False
        return True

    clean_points = np.flatnonzero(ok)
    if clean_points.size:
        b = int(clean_points[-1])
        a = b
        while a > 0 and ok[a - 1] and spread_ok(a - 1, b):
            a -= 1
        if b - a + 1 >= MIN_FIT_POINTS:
            reason = (
                f"N_E {n[a]}..{n[b]}: the largest range, ending at the finest point above the floor, "
                f"in which the local slopes of every quantity vary by at most {SLOPE_SPREAD:g}"
            )
            if b < len(n) - 1:
                reason += "; finer points are near the floor"
            return a, b, True, quantities, reason
    # No stable range: the longest run of clean points (the highest on a tie).
    best = (-1, -1)
    start = None
    for i in range(len(n) + 1):
        inside = i < len(n) and bool(ok[i])
        if inside and start is None:
            start = i
        if not inside and start is not None:
            if (i - 1 - start) >= (best[1] - best[0]) or best[0] < 0:
                best = (start, i - 1)
            start = None
    a, b = best
    if a < 0 or b - a + 1 < 2:
        return -1, -1, False, quantities, "fewer than 2 consecutive points above the floor: no order fitted"
    return (
        a,
        b,
        False,
        quantities,
        f"N_E {n[a]}..{n[b]}: below the finest point above the floor the local slopes do not "
        f"settle within {SLOPE_SPREAD:g} over {MIN_FIT_POINTS} points; least-squares slope over the "
        "longest run of points above the floor, uncertain",
    )


def _fit(n: NDArray[np.int64], error: NDArray[np.float64], a: int, b: int) -> tuple[float, float, float]:
    """Least-squares ``log e = log C - p log N`` over ``a..b``: ``(p, C, spread of local slopes)``."""
    x = np.log(n[a : b + 1].astype(float))
    y = np.log(error[a : b + 1])
    slope, intercept = np.polyfit(x, y, 1)
    s = local_slopes(n[a : b + 1], error[a : b + 1])
    return float(-slope), float(math.exp(intercept)), float(np.nanmax(s) - np.nanmin(s)) if s.size else 0.0


def _errors(values: dict[str, NDArray[np.float64]], reference: NodeForces, length: float) -> dict[str, float]:
    """Normalised errors of single vectors (3,) against the reference."""
    diff = {q: float(np.linalg.norm(values[q] - reference.get(q)[0])) for q in QUANTITIES}
    return normalised(diff, float(np.linalg.norm(reference.total[0])), length)


def order_fit(
    n: NDArray[np.int64],
    error: dict[str, NDArray[np.float64]],
    clean: dict[str, NDArray[np.bool_]],
    defined: NDArray[np.bool_],
) -> OrderFit:
    """The orders ``p`` and coefficients ``C`` fitted over the range :func:`choose_fit_range`
    picks from the points above the floor (``clean``); NaN where no order can be fitted."""
    nan = {q: math.nan for q in QUANTITIES}
    if not defined.any():
        return OrderFit(nan, nan, None, False, nan, "the errors are undefined (|D_ref| = 0): no order")
    a, b, stable, quantities, reason = choose_fit_range(n, error, clean)
    if a < 0:
        return OrderFit(nan, nan.copy(), None, False, nan.copy(), reason, tuple(quantities))
    order, coefficient, spread = dict(nan), dict(nan), dict(nan)
    for q in quantities:
        order[q], coefficient[q], spread[q] = _fit(n, error[q], a, b)
    missing = [q for q in QUANTITIES if q not in quantities]
    if missing:
        reason += f"; {', '.join(missing)}: at the floor at (almost) every N_E, no order"
    return OrderFit(order, coefficient, (int(n[a]), int(n[b])), stable, spread, reason, tuple(quantities))


def richardson_extrapolation(
    sweep: Sweep, fit: OrderFit, reference: NodeForces, length: float
) -> Richardson | None:
    """:class:`Richardson` from the two finest points of a stable fit range (each quantity with
    its observed order), against the ``reference``; ``None`` without a stable range."""
    if fit.fit_range is None or not fit.stable:
        return None
    n = sweep.n_elements
    b = int(np.searchsorted(n, fit.fit_range[1]))
    a = b - 1
    ratio = float(n[b]) / float(n[a])
    values = {}
    for q in QUANTITIES:
        p = fit.order[q]
        x1, x2 = sweep.values[q][a], sweep.values[q][b]
        # A quantity without an order (at the floor) is already converged: keep the finest value.
        values[q] = x2 + (x2 - x1) / (ratio**p - 1.0) if math.isfinite(p) and p > 0.0 else x2.copy()
    return Richardson((int(n[a]), int(n[b])), values, _errors(values, reference, length))


def oscillation_count(
    n_elements: NDArray[np.int64], error: NDArray[np.float64], clean: NDArray[np.bool_]
) -> int:
    """Sign changes of the trend of the local slopes, over consecutive points above the floor.

    The local slopes of a sum of power laws drift one way (e.g. from 2 towards ``1 + 2 alpha``);
    an error that oscillates with ``N_E`` makes them go up and down. Changes of a slope smaller
    than ``OSCILLATION`` are not counted. 2 or more sign changes: the error oscillates.

    Examples
    --------
    >>> n = np.array([1, 2, 4, 8, 16, 32])
    >>> oscillation_count(n, 1.0 / n**2.0, np.ones(6, bool))
    0
    >>> oscillation_count(n, np.array([1, 0.2, 0.1, 0.01, 0.008, 5e-4]), np.ones(6, bool))
    3
    """
    idx = np.flatnonzero(clean & np.isfinite(error) & (error > 0.0))
    if idx.size < 4:
        return 0
    # Only runs of consecutive clean points count.
    slopes = []
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        slopes.append(
            -math.log(error[b] / error[a]) / math.log(n_elements[b] / n_elements[a])
            if b == a + 1
            else math.nan
        )
    trend = np.diff(np.array(slopes))
    signs = [int(np.sign(d)) for d in trend if math.isfinite(d) and abs(d) > OSCILLATION]
    return sum(1 for a, b in zip(signs[:-1], signs[1:], strict=True) if a != b)


def describe_drift(
    fit: OrderFit,
    n: NDArray[np.int64],
    error: dict[str, NDArray[np.float64]],
    clean: dict[str, NDArray[np.bool_]],
    oscillating: dict[str, int],
) -> OrderFit:
    """Say in the fit's reason whether unstable local slopes oscillate or drift."""
    if fit.stable or fit.fit_range is None:
        return fit
    moving = [q for q in fit.quantities if oscillating[q] >= 2]
    if moving:
        what = (
            f"the local slopes of {', '.join(moving)} oscillate (their trend changes sign "
            f"{max(oscillating[q] for q in moving)} times): the error oscillates with N_E, as at kinks "
            "of the density; the extrapolation uses the envelope of N^p e"
        )
    else:
        spans = []
        for q in fit.quantities:
            s = local_slopes(n, error[q])
            ok = clean[q][:-1] & clean[q][1:] & np.isfinite(s)
            if ok.any():
                spans.append(f"{q} {s[ok][0]:.2f} -> {s[ok][-1]:.2f}")
        what = (
            "the local slopes drift one way ("
            + ", ".join(spans)
            + "), as a sum of power laws does: not an oscillation; the extrapolation uses the "
            "predicted terms"
        )
    return OrderFit(
        fit.order,
        fit.coefficient,
        fit.fit_range,
        fit.stable,
        fit.slope_spread,
        f"{fit.reason}; {what}",
        fit.quantities,
    )


__all__ = [
    "MIN_FIT_POINTS",
    "OSCILLATION",
    "SLOPE_SPREAD",
    "OrderFit",
    "Richardson",
    "choose_fit_range",
    "describe_drift",
    "order_fit",
    "oscillation_count",
    "richardson_extrapolation",
]

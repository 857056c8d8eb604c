"""Convergence of the 'multi' model in the number of elements ``N_E``.

How many elements does a case need? :func:`convergence_study` sweeps ``N_E``, measures the
normalised errors of the total drag, the two node forces and the moment against the reference
(the same normalisation as :func:`tetherdrag_cli.physics.models.normalised_errors`), and reads from the
data

- the **floor** under which an error no longer measures the discretisation: the smoothing bias
  of ``epsilon`` at that ``N_E`` (computed exactly, as the difference between the model with
  ``epsilon`` and the same model with exact norms), plus the reference's own error estimate,
  plus the round-off of the kernels;
- the **observed order** ``p`` of each quantity, ``error ~ C N_E^-p``, a least-squares fit in
  log-log over an asymptotic range chosen from the data (:func:`choose_fit_range`);
- **Richardson-extrapolated** values from the two finest points of that range, a second opinion
  on the reference;
- the **elements needed** for each tolerance: the smallest ``N_E`` of the sweep with every error
  below it, else from the fitted power law (marked as extrapolated).

The element models are midpoint rules (``docs/theory.md``): order 2 on smooth cases, lower where
the integrand is singular (about ``1 + 2 alpha`` for a power-law wind from the ground), and an
error that oscillates with ``N_E`` where it has a kink (the tether parallel to the apparent
wind). The order is therefore measured, never assumed.

The reference tightens itself: while the smallest error of the sweep is less than
``NEAR_FLOOR`` times its estimate, it is recomputed with a tolerance a hundred times smaller,
down to ``MIN_RTOL``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..io.case import MAX_ELEMENTS, Case
from ..physics.elements import SegmentLoad, element_load
from ..physics.environment import Environment
from ..physics.models import QUANTITIES, NodeForces, node_forces, normalised_errors
from ..physics.quadrature import DEFAULT_QUADRATURE, quadrature_rule
from ..physics.reference import DEFAULT_RTOL, ReferenceResult, reference_load
from ..physics.segment import SegmentStates
from ..physics.split import DEFAULT_RULE, SPLIT_RULES

#: Default sweep: powers of two from 1 to 1024.
DEFAULT_ELEMENTS: tuple[int, ...] = tuple(2**k for k in range(11))
#: Default tolerances of "elements needed" [-].
DEFAULT_TOLERANCES: tuple[float, ...] = (1e-2, 1e-3, 1e-4)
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
#: Largest spread (max - min) of the local slopes of every quantity inside the fit range [-].
SLOPE_SPREAD = 0.1
#: Fewest points of a fit range whose local slopes are called stable (two slopes to compare).
MIN_FIT_POINTS = 3
#: Tightest tolerance the reference is asked for; below about 1e-14 round-off dominates.
MIN_RTOL = 1e-15

Progress = Callable[[int, int], None]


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
    """

    n_elements: NDArray[np.int64]
    values: dict[str, NDArray[np.float64]]
    error: dict[str, NDArray[np.float64]]
    smoothing_bias: dict[str, NDArray[np.float64]]
    floor: dict[str, NDArray[np.float64]]
    status: NDArray[np.str_]

    def local_slopes(self, quantity: str) -> NDArray[np.float64]:
        """Local orders ``-log(e_{i+1}/e_i) / log(N_{i+1}/N_i)`` between neighbours, shape (K-1,)."""
        return local_slopes(self.n_elements, self.error[quantity])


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


@dataclass(frozen=True)
class ElementsNeeded:
    """The smallest ``N_E`` with every error below a tolerance.

    Parameters
    ----------
    tolerance : float
        The tolerance on every normalised error [-].
    n_elements : int or None
        The answer; ``None`` when it cannot be given (see ``note``).
    extrapolated : bool
        ``False``: reached in the sweep. ``True``: from the fitted power laws,
        ``max_q ceil((C_q / tol)^(1 / p_q))``.
    exceeded_again_at : int or None
        A larger ``N_E`` of the sweep, above the floor, where some error exceeds the tolerance
        again (an oscillating error); ``None`` when none does.
    note : str
        How the answer was obtained, or why there is none.
    """

    tolerance: float
    n_elements: int | None
    extrapolated: bool
    exceeded_again_at: int | None
    note: str


@dataclass(frozen=True)
class ReferenceSummary:
    """The reference the errors were measured against.

    Parameters
    ----------
    values : dict of str to ndarray, shape (3,)
        Reference total drag, node forces [N] and moment [N m].
    error_estimate : float
        Its error estimate, normalised like the errors [-] (bounds every reported error's share).
    tolerance : float
        The relative tolerance it was computed with [-].
    converged : bool
        Whether the estimate met the tolerance.
    n_intervals : int
        Quadrature intervals used.
    tightened : bool
        Whether the tolerance was tightened below the default because the sweep's errors came
        close to the estimate.
    """

    values: dict[str, NDArray[np.float64]]
    error_estimate: float
    tolerance: float
    converged: bool
    n_intervals: int
    tightened: bool


@dataclass(frozen=True)
class Convergence:
    """Everything :func:`convergence_study` measured on one segment state.

    Parameters
    ----------
    sweep : Sweep
        The errors per ``N_E``.
    fit : OrderFit
        Observed orders and the fit range.
    richardson : Richardson or None
        Extrapolated values; ``None`` without a stable fit.
    needed : tuple of ElementsNeeded
        One per tolerance, in the order given.
    reference : ReferenceSummary
        The reference used.
    rule : str
        Split rule of 'single' and 'multi'.
    epsilon : float
        Smooth-norm parameter of the element models [m/s, m].
    length : float
        Segment length ``L`` [m].
    quadrature : str
        Quadrature rule of 'multi' (a key of ``QUADRATURES``); the rows' ``N_E`` is its ``N``.
    """

    sweep: Sweep
    fit: OrderFit
    richardson: Richardson | None
    needed: tuple[ElementsNeeded, ...]
    reference: ReferenceSummary
    rule: str
    epsilon: float
    length: float
    quadrature: str = DEFAULT_QUADRATURE


def tolerance_key(tolerance: float) -> str:
    """The tolerance as a short key: ``1e-3``, ``2.5e-4``, ``5e-1``.

    Examples
    --------
    >>> tolerance_key(1e-3), tolerance_key(0.00025), tolerance_key(0.5)
    ('1e-3', '2.5e-4', '5e-1')
    """
    mantissa, exponent = f"{tolerance:.12e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(exponent)}"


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
        f"settle within {SLOPE_SPREAD:g} over {MIN_FIT_POINTS} points (the error oscillates, e.g. at "
        "kinks of the integrand); least-squares slope over the longest run of points above the "
        "floor, uncertain",
    )


def _fit(n: NDArray[np.int64], error: NDArray[np.float64], a: int, b: int) -> tuple[float, float, float]:
    """Least-squares ``log e = log C - p log N`` over ``a..b``: ``(p, C, spread of local slopes)``."""
    x = np.log(n[a : b + 1].astype(float))
    y = np.log(error[a : b + 1])
    slope, intercept = np.polyfit(x, y, 1)
    s = local_slopes(n[a : b + 1], error[a : b + 1])
    return float(-slope), float(math.exp(intercept)), float(np.nanmax(s) - np.nanmin(s)) if s.size else 0.0


def _forces_dict(forces: NodeForces) -> dict[str, NDArray[np.float64]]:
    return {q: forces.get(q)[0].copy() for q in QUANTITIES}


def _normalised(diff: dict[str, float], scale: float, length: float) -> dict[str, float]:
    """Differences [N], [N m] normalised as :func:`normalised_errors`: by ``|D_ref|`` (and ``L``)."""
    if scale == 0.0:
        return {q: math.nan for q in QUANTITIES}
    return {q: diff[q] / (scale * length if q == "moment" else scale) for q in QUANTITIES}


def _normalised_difference(a: NodeForces, b: NodeForces, scale: float, length: float) -> dict[str, float]:
    """Normalised difference of two one-state results."""
    return _normalised(
        {q: float(np.linalg.norm(a.get(q)[0] - b.get(q)[0])) for q in QUANTITIES}, scale, length
    )


def _errors(values: dict[str, NDArray[np.float64]], reference: NodeForces, length: float) -> dict[str, float]:
    """Normalised errors of single vectors (3,) against the reference."""
    diff = {q: float(np.linalg.norm(values[q] - reference.get(q)[0])) for q in QUANTITIES}
    return _normalised(diff, float(np.linalg.norm(reference.total[0])), length)


def _stack_errors(
    forces: list[NodeForces], reference: NodeForces, states: SegmentStates
) -> dict[str, NDArray[np.float64]]:
    per_row = [normalised_errors(f, reference, states.length) for f in forces]
    return {q: np.array([float(e[q][0]) for e in per_row]) for q in QUANTITIES}


def convergence_study(
    states: SegmentStates,
    environment: Environment,
    n_elements: Sequence[int] = DEFAULT_ELEMENTS,
    epsilon: float = 1e-6,
    rule: str = DEFAULT_RULE,
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    rtol: float = DEFAULT_RTOL,
    progress: Progress | None = None,
    quadrature: str = DEFAULT_QUADRATURE,
) -> Convergence:
    """Sweep ``N_E`` for 'multi' on one segment state and analyse the convergence.

    Parameters
    ----------
    states : SegmentStates
        One segment state (``M = 1``).
    environment : Environment
        Wind, air and drag-coefficient models.
    n_elements : sequence of int
        ``N_E`` values to sweep, each in 1..``MAX_ELEMENTS``; sorted and deduplicated, and
        ``N_E = 1`` (the row of 'split' and 'single') is always included.
    epsilon : float
        Smooth-norm parameter of the element models [m/s, m].
    rule : str
        Split rule of 'single' and 'multi' (a key of ``SPLIT_RULES``); the reference uses the
        same rule.
    tolerances : sequence of float
        Tolerances on every normalised error for "elements needed" [-], each > 0.
    rtol : float
        Initial relative tolerance of the reference [-]; tightened as needed (module docstring).
    progress : callable, optional
        Called as ``progress(done, total)`` after each ``N_E`` of the sweep.
    quadrature : str
        Quadrature rule of 'multi' (a key of ``QUADRATURES``), built for each ``N`` of the sweep;
        default the midpoint rule, the note's elements.

    Returns
    -------
    Convergence

    Examples
    --------
    The note's worked example (``epsilon = 0``): the errors of the total are
    ``(64/3 - m_N) / (64/3)`` with ``m_1 = 16``, ``m_2 = 20``, ``m_4 = 21``, i.e. ``1/(4 N_E^2)``:

    >>> from tetherdrag_cli.io.case import load_case
    >>> case = load_case("cases/note-worked-example.toml")
    >>> c = convergence_study(case.states, case.environment, [1, 2, 4, 8], epsilon=case.epsilon)
    >>> [round(float(e), 12) for e in c.sweep.error["total"]]
    [0.25, 0.0625, 0.015625, 0.00390625]
    >>> round(c.fit.order["total"], 9), c.fit.fit_range
    (2.0, (1, 8))
    >>> [(n.tolerance, n.n_elements, n.extrapolated) for n in c.needed]
    [(0.01, 8, False), (0.001, 20, True), (0.0001, 62, True)]
    """
    if len(states) != 1:
        raise ValueError(f"convergence_study takes one segment state, got {len(states)}")
    if rule not in SPLIT_RULES:
        raise ValueError(f"unknown split rule {rule!r}; known: {', '.join(SPLIT_RULES)}")
    ns = sorted({1, *(int(n) for n in n_elements)})
    if ns[0] < 1 or ns[-1] > MAX_ELEMENTS:
        raise ValueError(f"N_E must be between 1 and {MAX_ELEMENTS}, got {ns[0] if ns[0] < 1 else ns[-1]}")
    tols = [float(t) for t in tolerances]
    if any(not (t > 0.0 and math.isfinite(t)) for t in tols):
        raise ValueError(f"tolerances must be finite and > 0, got {tols}")
    n = np.array(ns, dtype=np.int64)
    length = float(states.length[0])

    # The sweep: the model with epsilon, and (for the smoothing bias) with exact norms.
    forces: list[NodeForces] = []
    exact: list[NodeForces] = []
    for k, ne in enumerate(ns):
        load = _rule_load(states, environment, ne, epsilon, quadrature)
        forces.append(node_forces(load, states, rule))
        if epsilon != 0.0:
            exact.append(node_forces(_rule_load(states, environment, ne, 0.0, quadrature), states, rule))
        if progress is not None:
            progress(k + 1, len(ns))
    values = {q: np.array([f.get(q)[0] for f in forces]) for q in QUANTITIES}

    # The reference, tightened until it is well below the smallest error of the sweep.
    tol = float(rtol)
    ref = reference_load(states, environment, rtol=tol)
    tightened = False
    while True:
        ref_forces = node_forces(ref.load, states, rule)
        error = _stack_errors(forces, ref_forces, states)
        estimate = float(ref.error_estimate[0])
        smallest = _smallest_resolvable(error)
        if smallest is None or estimate * NEAR_FLOOR <= smallest or tol <= MIN_RTOL:
            break
        tol = max(MIN_RTOL, min(tol / 100.0, smallest / (10.0 * NEAR_FLOOR)))
        ref = reference_load(states, environment, rtol=tol)
        tightened = True

    # The smoothing bias: the model with epsilon against itself with exact norms, normalised
    # by |D_ref| (and L for the moment) like the errors.
    scale = float(np.linalg.norm(ref_forces.total[0]))
    if exact:
        per_row = [_normalised_difference(f, g, scale, length) for f, g in zip(forces, exact, strict=True)]
        bias = {q: np.array([d[q] for d in per_row]) for q in QUANTITIES}
    else:
        bias = {q: np.zeros(len(ns)) for q in QUANTITIES}
    floor = {q: bias[q] + estimate + ROUNDOFF for q in QUANTITIES}
    defined = np.asarray(np.isfinite(np.stack([error[q] for q in QUANTITIES])).all(axis=0), dtype=bool)
    clean = {q: np.isfinite(error[q]) & (error[q] > NEAR_FLOOR * floor[q]) for q in QUANTITIES}
    fit = _order_fit(n, error, clean, defined)
    # Row status from the quantities that took part in the fit (all four when none did): a
    # quantity at the floor everywhere (an exact one) does not mark every row.
    judged = fit.quantities or QUANTITIES
    near = ~np.logical_and.reduce([clean[q] for q in judged])
    at = np.logical_or.reduce([error[q] <= AT_FLOOR * floor[q] for q in judged])
    status = np.where(
        ~defined,
        "undefined",
        np.where(at, "at floor", np.where(near, "near floor", "outside fit")),
    ).astype("<U11")
    if fit.fit_range is not None:
        a, b = (int(np.searchsorted(n, x)) for x in fit.fit_range)
        inside = np.zeros(len(n), dtype=bool)
        inside[a : b + 1] = True
        status = np.where(inside & (status == "outside fit"), "fit", status)
    sweep = Sweep(n, values, error, bias, floor, status)

    reference = ReferenceSummary(
        values=_forces_dict(ref_forces),
        error_estimate=estimate,
        tolerance=tol,
        converged=bool(ref.converged[0]),
        n_intervals=int(ref.n_intervals[0]),
        tightened=tightened,
    )
    richardson = _richardson(sweep, fit, ref_forces, length)
    needed = tuple(
        _elements_needed(t, sweep, fit, states, environment, epsilon, rule, ref, ref_forces, quadrature)
        for t in tols
    )
    return Convergence(sweep, fit, richardson, needed, reference, rule, epsilon, length, quadrature)


def _rule_load(
    states: SegmentStates, environment: Environment, n: int, epsilon: float, quadrature: str
) -> SegmentLoad:
    """D and M1 of the rule ``quadrature`` built for ``N = n`` (the note's elements for 'midpoint')."""
    if quadrature == DEFAULT_QUADRATURE:
        return element_load(states, environment, n, epsilon)
    return element_load(states, environment, n, epsilon, quadrature_rule(quadrature, n, states, environment))


def _smallest_resolvable(error: dict[str, NDArray[np.float64]]) -> float | None:
    """Smallest error of the sweep above round-off, or ``None``: what the reference must resolve."""
    e = np.concatenate([error[q] for q in QUANTITIES])
    e = e[np.isfinite(e) & (e > NEAR_FLOOR * ROUNDOFF)]
    return float(e.min()) if e.size else None


def _order_fit(
    n: NDArray[np.int64],
    error: dict[str, NDArray[np.float64]],
    clean: dict[str, NDArray[np.bool_]],
    defined: NDArray[np.bool_],
) -> OrderFit:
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


def _richardson(sweep: Sweep, fit: OrderFit, reference: NodeForces, length: float) -> Richardson | None:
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


def _elements_needed(
    tol: float,
    sweep: Sweep,
    fit: OrderFit,
    states: SegmentStates,
    environment: Environment,
    epsilon: float,
    rule: str,
    ref: ReferenceResult,
    ref_forces: NodeForces,
    quadrature: str = DEFAULT_QUADRATURE,
) -> ElementsNeeded:
    n = sweep.n_elements
    err = np.stack([sweep.error[q] for q in QUANTITIES])  # (4, K)
    worst = np.where(np.isfinite(err).all(axis=0), err.max(axis=0), np.nan)
    below = worst <= tol
    if below.any():
        i = int(np.argmax(below))
        usable = sweep.status != "near floor"
        usable &= sweep.status != "at floor"
        again = np.flatnonzero((np.arange(len(n)) > i) & usable & (worst > tol))
        exceeded = int(n[again[0]]) if again.size else None
        note = f"reached in the sweep (largest error {worst[i]:.2e})"
        if sweep.status[i] in ("near floor", "at floor"):
            note += f"; {sweep.status[i]} there: the smoothing bias or the reference is part of this error"
        if exceeded is not None:
            note += f"; exceeded again at N_E = {exceeded} (the error oscillates)"
        return ElementsNeeded(tol, int(n[i]), False, exceeded, note)
    estimate = float(ref.error_estimate[0])
    if tol <= NEAR_FLOOR * (estimate + ROUNDOFF):
        return ElementsNeeded(
            tol,
            None,
            False,
            None,
            f"below what the reference can verify ({NEAR_FLOOR:g} x its estimate + round-off)",
        )
    orders = [(fit.order[q], fit.coefficient[q]) for q in QUANTITIES if math.isfinite(fit.order[q])]
    if fit.fit_range is None or not orders:
        return ElementsNeeded(tol, None, False, None, "not reached in the sweep, and no order was fitted")
    if any(p <= 0.0 for p, _ in orders):
        return ElementsNeeded(
            tol, None, False, None, "not reached in the sweep, and an error does not fall with N_E"
        )
    need = max(math.ceil((c / tol) ** (1.0 / p) * (1.0 - 1e-12)) for p, c in orders)
    if need <= int(n[-1]):
        # The power law says the sweep should have reached it: the floor stopped it there.
        j = int(np.searchsorted(n, need))
        floor = max(float(sweep.floor[q][j]) for q in QUANTITIES)
        return ElementsNeeded(
            tol,
            None,
            False,
            None,
            f"not reached: the fitted power law gives N_E = {need}, but there the errors are at the "
            f"floor (floor {floor:.1e} at N_E = {int(n[j])})",
        )
    note = "extrapolated by the fitted power law"
    if not fit.stable:
        note += "; the order is uncertain (oscillating error)"
    if need > MAX_ELEMENTS:
        return ElementsNeeded(
            tol, need, True, None, note + f"; beyond {MAX_ELEMENTS} elements, floor not checked"
        )
    # The smoothing bias at the extrapolated N_E, computed directly: if it alone exceeds the
    # tolerance, no N_E reaches it with this epsilon.
    if epsilon != 0.0:
        with_eps = node_forces(_rule_load(states, environment, need, epsilon, quadrature), states, rule)
        without = node_forces(_rule_load(states, environment, need, 0.0, quadrature), states, rule)
        scale = float(np.linalg.norm(ref_forces.total[0]))
        bias = max(_normalised_difference(with_eps, without, scale, float(states.length[0])).values())
        if bias + estimate + ROUNDOFF >= tol:
            return ElementsNeeded(
                tol,
                None,
                True,
                None,
                f"below the floor: at the extrapolated N_E = {need} the smoothing bias of epsilon alone is {bias:.1e}",
            )
    return ElementsNeeded(tol, need, True, None, note)


def convergence_case(
    case: Case,
    elements: Sequence[int] = DEFAULT_ELEMENTS,
    rule: str | None = None,
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    progress: Progress | None = None,
    quadrature: str | None = None,
) -> Convergence:
    """:func:`convergence_study` on a case's segment, with its epsilon and (unless given) its rule
    and quadrature.

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> c = convergence_case(load_case("cases/note-worked-example.toml"))
    >>> c.fit.fit_range, round(c.fit.order["moment"], 6)
    ((1, 1024), 2.0)
    """
    if case.states is None:
        raise ValueError(f"{case.path}: the case has no [segment]")
    return convergence_study(
        case.states,
        case.environment,
        elements,
        epsilon=case.epsilon,
        rule=rule if rule is not None else case.rule,
        tolerances=tolerances,
        progress=progress,
        quadrature=quadrature if quadrature is not None else case.quadrature,
    )


__all__ = [
    "Convergence",
    "ElementsNeeded",
    "OrderFit",
    "ReferenceSummary",
    "Richardson",
    "Sweep",
    "choose_fit_range",
    "convergence_case",
    "convergence_study",
    "local_slopes",
    "tolerance_key",
]

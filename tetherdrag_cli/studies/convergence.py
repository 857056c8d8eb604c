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

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import FrameUndefinedError
from ..io.case import MAX_ELEMENTS, Case
from ..physics.elements import SegmentLoad, element_load
from ..physics.environment import Environment
from ..physics.finite import require_finite
from ..physics.models import QUANTITIES, NodeForces, node_forces, normalised_errors
from ..physics.quadrature import DEFAULT_QUADRATURE, quadrature_rule
from ..physics.reference import DEFAULT_RTOL, reference_load
from ..physics.segment import SegmentStates
from ..physics.split import DEFAULT_RULE, SPLIT_RULES
from .asymptotics import PredictedOrder, predict_order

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

#: Quantities a tolerance can apply to: each of the four, or 'all' (the largest of them).
NEEDED_QUANTITIES: tuple[str, ...] = (*QUANTITIES, "all")
#: A change of the local slope between neighbours smaller than this is noise, not a trend [-].
OSCILLATION = 0.05
#: Bracket searches evaluate every N when (bracket width x its largest N) is at most this many
#: element evaluations (a fraction of a second), else bisect / sample.
BRUTE_FORCE_WORK = 4e6
#: Points sampled when checking that an error stays below its tolerance over a wide interval.
CHECK_POINTS = 64
#: An extrapolated answer is evaluated (and searched exactly) up to this N_E.
VERIFY_LIMIT = 2**18

Progress = Callable[[int, int], None]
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
class ErrorModel:
    """The model of one quantity's error behind an extrapolated ``N_E``.

    Parameters
    ----------
    quantity : str
        'total', 'upper', 'lower' or 'moment'.
    kind : str
        'two-term' (``|C1 N^-2 + C2 N^-p|``, vector coefficients, a singular term predicted),
        'power' (``|C N^-p|`` with the predicted ``p``, a smooth density), 'envelope'
        (``C N^-p`` through the largest ``e N^p`` of the fit points: an oscillating error),
        'local-slope' (``e_K (N / N_K)^-s`` with the finest local slope ``s``: the predicted
        order is not reached yet, or holds only up to logarithms) or 'none'.
    exponents : tuple of float
        The powers of ``N^-1`` in the model [-].
    fit_range : tuple of int or None
        First and last ``N_E`` of the points fitted.
    note : str
        What the fit did, in words.
    """

    quantity: str
    kind: str
    exponents: tuple[float, ...]
    fit_range: tuple[int, int] | None
    note: str


@dataclass(frozen=True)
class ElementsNeeded:
    """The smallest ``N_E`` whose error (of ``quantity``) is below a tolerance.

    Parameters
    ----------
    tolerance : float
        The tolerance on the normalised error [-].
    quantity : str
        'total', 'upper', 'lower', 'moment', or 'all' (the largest of the four).
    n_elements : int or None
        The answer; ``None`` when it cannot be given (see ``note``).
    exact : bool
        Whether the model was evaluated at ``n_elements`` and its neighbour below, so that it is
        the smallest ``N_E`` of its bracket (every ``N`` of the bracket, or bisection in it).
    extrapolated : bool
        Whether the answer lies beyond the sweep (found from the error model, then evaluated
        there when ``exact``).
    predicted : int or None
        The error model's ``N_E`` for the tolerance, when the sweep does not reach it.
    predicted_range : tuple of int or None
        Its uncertainty: the answers of the same model fitted over different windows of the sweep.
    error : float or None
        The error at ``n_elements`` where evaluated [-].
    exceeded_again_at : int or None
        The first larger ``N_E`` checked (up to the next sweep point, and the sweep points above
        the floor beyond) whose error is above the tolerance again; ``None`` when none is.
    stays_below_from : int or None
        When it comes back above: the smallest checked ``N_E`` from which the error stays below
        the tolerance through every checked ``N_E``.
    checked : str
        How the answer was checked (every N of the bracket, bisection, sampled points).
    note : str
        How the answer was obtained, or why there is none.
    """

    tolerance: float
    quantity: str
    n_elements: int | None
    exact: bool
    extrapolated: bool
    predicted: int | None = None
    predicted_range: tuple[int, int] | None = None
    error: float | None = None
    exceeded_again_at: int | None = None
    stays_below_from: int | None = None
    checked: str = ""
    note: str = ""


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
        One per tolerance, in the order given, for ``quantity``.
    reference : ReferenceSummary
        The reference used.
    rule : str
        Split rule of 'single' and 'multi'.
    epsilon : float
        Smooth-norm parameter of the element models [m/s, m].
    length : float
        Segment length ``L`` [m].
    predicted : PredictedOrder
        The asymptotic order predicted from the case, with its cause.
    models : dict of str to ErrorModel
        The error model of each quantity behind extrapolated answers.
    oscillating : dict of str to int
        Sign changes of the trend of each quantity's local slopes (above the floor, changes
        larger than ``OSCILLATION``): 2 or more is an oscillating error.
    quantity : str
        The quantity of ``needed``.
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
    predicted: PredictedOrder
    models: dict[str, ErrorModel]
    oscillating: dict[str, int]
    quantity: str = "all"
    quadrature: str = DEFAULT_QUADRATURE

    @property
    def is_oscillating(self) -> bool:
        """Whether some quantity's error oscillates (its local slopes' trend changes sign twice)."""
        return any(v >= 2 for v in self.oscillating.values())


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
    quantity: str = "all",
    model: ElementModel = element_load,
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
        Tolerances for "elements needed" [-], each > 0, on the error of ``quantity``.
    rtol : float
        Initial relative tolerance of the reference [-]; tightened as needed (module docstring).
    progress : callable, optional
        Called as ``progress(done, total)`` after each ``N_E`` of the sweep.
    quantity : str
        The quantity the tolerances apply to: 'total', 'upper', 'lower', 'moment' or 'all'
        (the largest of the four errors).
    model : callable
        The element model, ``(states, environment, N_E, epsilon) -> SegmentLoad``
        (:data:`ElementModel`); 'multi' by default.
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
    >>> [(n.tolerance, n.n_elements, n.exact, n.extrapolated) for n in c.needed]
    [(0.01, 7, True, False), (0.001, 20, True, True), (0.0001, 62, True, True)]
    """
    if len(states) != 1:
        raise ValueError(f"convergence_study takes one segment state, got {len(states)}")
    if rule not in SPLIT_RULES:
        raise ValueError(f"unknown split rule {rule!r}; known: {', '.join(SPLIT_RULES)}")
    ns = sorted({1, *(int(n) for n in n_elements)})
    if ns[0] < 1 or ns[-1] > MAX_ELEMENTS:
        raise ValueError(f"N_E must be between 1 and {MAX_ELEMENTS}, got {ns[0] if ns[0] < 1 else ns[-1]}")
    if quantity not in NEEDED_QUANTITIES:
        raise ValueError(f"unknown quantity {quantity!r}; known: {', '.join(NEEDED_QUANTITIES)}")
    tols = [float(t) for t in tolerances]
    if any(not (t > 0.0 and math.isfinite(t)) for t in tols):
        raise ValueError(f"tolerances must be finite and > 0, got {tols}")
    if quadrature != DEFAULT_QUADRATURE:  # another rule on the same N: the model is that rule
        model = functools.partial(_rule_load, quadrature=quadrature)
    n = np.array(ns, dtype=np.int64)
    length = float(states.length[0])

    # The sweep: the model with epsilon, and (for the smoothing bias) with exact norms.
    forces: list[NodeForces] = []
    exact: list[NodeForces] = []
    for k, ne in enumerate(ns):
        load = model(states, environment, ne, epsilon)
        forces.append(node_forces(load, states, rule))
        if epsilon != 0.0:
            exact.append(node_forces(model(states, environment, ne, 0.0), states, rule))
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
    deviation = {
        q: np.array([(values[q][i] - ref_forces.get(q)[0]) for i in range(len(ns))])
        / (scale * (length if q == "moment" else 1.0) if scale > 0.0 else math.nan)
        for q in QUANTITIES
    }
    sweep = Sweep(n, values, error, bias, floor, status, deviation)
    predicted = predict_order(states, environment, rule)
    oscillating = {q: oscillation_count(n, error[q], clean[q]) for q in QUANTITIES}
    fit = _describe_drift(fit, n, error, clean, oscillating)

    reference = ReferenceSummary(
        values=_forces_dict(ref_forces),
        error_estimate=estimate,
        tolerance=tol,
        converged=bool(ref.converged[0]),
        n_intervals=int(ref.n_intervals[0]),
        tightened=tightened,
    )
    richardson = _richardson(sweep, fit, ref_forces, length)
    models = {
        q: fit_error_model(n, deviation[q], clean[q], predicted, q, oscillating[q] >= 2, bias[q])
        for q in QUANTITIES
    }
    evaluator = _Evaluator(states, environment, epsilon, rule, ref_forces, model, length, estimate)
    for ne, f in zip(ns, forces, strict=True):
        evaluator.seed(ne, f)
    needed = tuple(_elements_needed(t, quantity, sweep, models, evaluator, estimate) for t in tols)
    return Convergence(
        sweep,
        fit,
        richardson,
        needed,
        reference,
        rule,
        epsilon,
        length,
        predicted,
        models,
        oscillating,
        quantity,
        quadrature,
    )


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


def _describe_drift(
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


class _ModelSolver:
    """An error model's coefficients, fitted over several windows; ``solve(tol)`` gives N_E."""

    def __init__(
        self,
        model: ErrorModel,
        candidates: list[Callable[[float], float]],
        best: int,
        bias: Callable[[float], float] | None = None,
    ) -> None:
        self.model = model
        self.candidates = candidates
        self.best = best
        self.bias = bias

    def solve(self, tol: float, start: int) -> tuple[int | None, tuple[int, int] | None]:
        """The best window's N_E and the range over every window (None where it never gets there)."""
        if not self.candidates:
            return None, None
        answers = [_smallest_n(e, tol, start) for e in self.candidates]
        best = answers[self.best] if self.best < len(answers) else None
        if self.bias is not None:
            # The smoothing bias grows like N^2 and adds to (or takes from) the discretisation
            # error: both ends of its effect on the best model widen the range.
            e, b = self.candidates[self.best], self.bias
            answers.append(_smallest_n(lambda x: e(x) + b(x), tol, start))
            answers.append(_smallest_n(lambda x: max(e(x) - b(x), 0.0), tol, start))
        found = [a for a in answers if a is not None]
        if best is None and found:
            best = max(found)
        return best, ((min(found), max(found)) if found else None)


def _smallest_n(err: Callable[[float], float], tol: float, start: int, limit: float = 1e12) -> int | None:
    """Smallest integer N > start with ``err(N) <= tol``, assuming one crossing (geometric scan +
    integer bisection)."""
    lo = start
    hi = max(start + 1, 1)
    while err(hi) > tol:
        lo = hi
        hi *= 2
        if hi > limit:
            return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if err(mid) <= tol:
            hi = mid
        else:
            lo = mid
    return int(hi)


def fit_error_model(
    n: NDArray[np.int64],
    deviation: NDArray[np.float64],
    clean: NDArray[np.bool_],
    predicted: PredictedOrder,
    quantity: str,
    oscillating: bool,
    bias: NDArray[np.float64] | None = None,
) -> ErrorModel:
    """The error model of one quantity, chosen from the predicted order and the data.

    Parameters
    ----------
    n : ndarray of int, shape (K,)
        ``N_E`` of the sweep.
    deviation : ndarray, shape (K, 3)
        Signed normalised errors (``Sweep.deviation[quantity]``).
    clean : ndarray of bool, shape (K,)
        Points above the floor.
    predicted : PredictedOrder
        The prediction from the case.
    quantity : str
        Which quantity.
    oscillating : bool
        Whether the observed error oscillates (:func:`oscillation_count` >= 2).
    bias : ndarray, shape (K,), optional
        The smoothing bias at the sweep points (``Sweep.smoothing_bias[quantity]``); its growth
        ``~ N^2`` from the finest point widens the range of an answer beyond the sweep.

    Returns
    -------
    ErrorModel
        With ``_solver`` attached for :func:`_elements_needed` (not part of the public fields).
    """
    model, solver = _fit_model(n, deviation, clean, predicted, quantity, oscillating)
    if bias is not None and len(bias) and bias[-1] > 0.0 and solver.candidates:
        b_last, n_last = float(bias[-1]), float(n[-1])
        solver.bias = lambda x: b_last * (x / n_last) ** 2
    object.__setattr__(model, "_solver", solver)
    return model


def _fit_model(
    n: NDArray[np.int64],
    deviation: NDArray[np.float64],
    clean: NDArray[np.bool_],
    predicted: PredictedOrder,
    quantity: str,
    oscillating: bool,
) -> tuple[ErrorModel, _ModelSolver]:
    norm = np.linalg.norm(deviation, axis=-1) if deviation.size else np.zeros(len(n))
    idx = np.flatnonzero(clean & np.isfinite(norm) & (norm > 0.0))
    none = ErrorModel(quantity, "none", (), None, "fewer than 2 points above the floor: no error model")
    if idx.size < 2:
        return none, _ModelSolver(none, [], 0)
    nf = n.astype(float)
    p = float(predicted.value[quantity])
    last = int(idx[-1])

    if oscillating or (predicted.oscillating and _jumps(norm[idx])):
        # Envelope of N^p e over the finer half of the clean points (at least 3).
        part = idx[-max(3, idx.size // 2) :]
        c = norm[part] * nf[part] ** p
        hi, lo = float(c.max()), float(c.min())
        rng = (int(n[part[0]]), int(n[part[-1]]))
        m = ErrorModel(
            quantity,
            "envelope",
            (p,),
            rng,
            f"the error oscillates: C N^-{p:g} with C the largest N^{p:g} e over N_E {rng[0]}..{rng[1]} "
            f"(the smallest gives the other end of the range); C = {hi:.3g}..{lo:.3g}",
        )
        return m, _ModelSolver(m, [_power_law(hi, p), _power_law(lo, p)], 0)

    if predicted.preasymptotic and (predicted.asymptotic_from or 0.0) * 10.0 > nf[last]:
        # The predicted order holds only up to logarithms or beyond the sweep: the finest local
        # slope (conservative while the slope climbs) and the predicted order bound the answer.
        pairs = [(a, b) for a, b in zip(idx[:-1], idx[1:], strict=True) if b == a + 1]
        local = [-math.log(norm[b] / norm[a]) / math.log(nf[b] / nf[a]) for a, b in pairs[-2:]]
        s = local[-1] if local else p
        e_last, n_last = float(norm[last]), float(nf[last])
        # The best: the finest slope; the range: the slope before it and the predicted order.
        slopes = [s, *sorted({*local[:-1], max(p, s)} - {s})] if s > 0 else [p]
        m = ErrorModel(
            quantity,
            "local-slope",
            tuple(slopes),
            (int(n[last]) if not pairs else int(n[pairs[-1][0]]), int(n[last])),
            f"e_K (N / N_K)^-s from the finest point, s = the finest local slope {s:.3g} (the predicted "
            f"order {p:g} holds only for N_E >> {predicted.asymptotic_from or 0.0:.3g}); the predicted "
            "order gives the other end of the range",
        )
        cands: list[Callable[[float], float]] = [_power_law(e_last * n_last**k, k) for k in slopes if k > 0]
        return m, _ModelSolver(m, cands, 0)

    # The singular terms of the expansion (at most three: more would need more points than a
    # sweep has above the floor).
    singular_terms = tuple(t for t in predicted.terms if t >= p - 1e-9)[:3] or (p,)
    exps: tuple[float, ...] = (2.0, *singular_terms) if p < 2.0 - 1e-9 else (p,)
    kind = "two-term" if len(exps) == 2 else ("power" if len(exps) == 1 else f"{len(exps)}-term")
    k_min = len(exps) + (1 if len(exps) >= 2 else 0)
    if idx.size < k_min:
        exps, kind, k_min = (p,), "power", 1
    # Windows: the finest k clean points, k = k_min .. k_min + 3; the best is k_min + 1 (or the
    # largest available), the others give the range.
    windows = [idx[-k:] for k in range(k_min, min(idx.size, k_min + 3) + 1)]

    def fitted(w: NDArray[np.int64], powers: tuple[float, ...]) -> Callable[[float], float]:
        basis = np.stack([nf[w] ** -x for x in powers], axis=1)  # (k, m)
        weight = 1.0 / norm[w]
        coef, *_ = np.linalg.lstsq(basis * weight[:, None], deviation[w] * weight[:, None], rcond=None)

        def err(x: float) -> float:
            return float(np.linalg.norm(sum(coef[j] * x ** -powers[j] for j in range(len(powers)))))

        return err

    cands = [fitted(w, exps) for w in windows]
    # The range also holds the model with the next term of the expansion, N^-(p+1), where
    # enough points allow it: how much the neglected terms could move the answer.
    if len(exps) >= 2:
        cands += [fitted(idx[-k:], (*exps, p + 1.0)) for k in (k_min + 2, k_min + 3) if idx.size >= k]
    best = min(1, len(windows) - 1)
    w = windows[best]
    terms = " + ".join(f"C{j + 1} N^-{x:.3g}" for j, x in enumerate(exps))
    m = ErrorModel(
        quantity,
        kind,
        exps,
        (int(n[w[0]]), int(n[w[-1]])),
        f"|{terms}| (vector coefficients, weighted least squares) over the finest {len(w)} points above "
        f"the floor, N_E {int(n[w[0]])}..{int(n[w[-1]])}; range: the same model over the finest "
        f"{len(windows[0])} to {len(windows[-1])} points"
        + (", and with a third term N^-(p+1)" if len(cands) > len(windows) else ""),
    )
    return m, _ModelSolver(m, cands, best)


def _power_law(c: float, p: float) -> Callable[[float], float]:
    """``N -> c N^-p``."""

    def err(x: float) -> float:
        return float(c * x**-p)

    return err


def _jumps(e: NDArray[np.float64]) -> bool:
    """Whether consecutive errors of an expected-oscillating case do not fall monotonically."""
    return bool(np.any(np.diff(e) >= 0.0))


class _Evaluator:
    """The errors of the element model at any ``N_E`` against the reference, cached."""

    def __init__(
        self,
        states: SegmentStates,
        environment: Environment,
        epsilon: float,
        rule: str,
        reference: NodeForces,
        model: ElementModel,
        length: float,
        estimate: float,
    ) -> None:
        self.states, self.environment, self.epsilon, self.rule = states, environment, epsilon, rule
        self.reference, self.model, self.length, self.estimate = reference, model, length, estimate
        self.scale = float(np.linalg.norm(reference.total[0]))
        self.cache: dict[int, dict[str, float]] = {}
        self.forces: dict[int, NodeForces] = {}

    def seed(self, n: int, forces: NodeForces) -> None:
        self.forces[n] = forces

    def errors(self, n: int) -> dict[str, float]:
        if n not in self.cache:
            f = self.forces.get(n)
            if f is None:
                f = node_forces(
                    self.model(self.states, self.environment, n, self.epsilon), self.states, self.rule
                )
            e = normalised_errors(f, self.reference, self.states.length)
            out = {q: float(e[q][0]) for q in QUANTITIES}
            out["all"] = max(out.values())
            self.cache[n] = out
        return self.cache[n]

    def floor(self, n: int) -> float:
        """Smoothing bias (largest of the quantities) + reference estimate + round-off at ``n``."""
        if self.epsilon == 0.0:
            return self.estimate + ROUNDOFF
        a = node_forces(self.model(self.states, self.environment, n, self.epsilon), self.states, self.rule)
        b = node_forces(self.model(self.states, self.environment, n, 0.0), self.states, self.rule)
        return max(_normalised_difference(a, b, self.scale, self.length).values()) + self.estimate + ROUNDOFF


def first_below(
    error_at: Callable[[int], float], low: int, high: int, tol: float, work: float = BRUTE_FORCE_WORK
) -> tuple[int, str]:
    """Smallest N in ``(low, high]`` with ``error_at(N) <= tol``, given ``error_at(high) <= tol``.

    Every N of the bracket is evaluated when that costs at most ``work`` element evaluations
    (width x ``high``; then the answer is exact whatever the error does in between), and every N
    from 1 when even that is affordable (``high^2 / 2``), so that an oscillating error that dips
    below ``tol`` before the bracket is found too; otherwise bisection, which assumes the error
    falls monotonically in the bracket.

    Returns
    -------
    n : int
        The answer.
    how : str
        'every N from A to B' or 'bisection between A and B'.

    Examples
    --------
    >>> first_below(lambda n: 1.0 / n**2, 4, 16, 0.01)
    (10, 'every N from 1 to 16')
    >>> first_below(lambda n: 1.0 / n**2, 4, 16, 0.01, work=100)
    (10, 'bisection between 4 and 16')
    """
    if high * high / 2.0 <= work:  # every N from 1: also a dip below tol before the bracket
        low = 0
    if (high - low) * high <= work:
        how = f"every N from {max(low + 1, 1)} to {high}"
        for k in range(max(low + 1, 1), high + 1):
            if error_at(k) <= tol:
                return k, how
        return high, how
    lo, hi = low, high
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if error_at(mid) <= tol:
            hi = mid
        else:
            lo = mid
    return hi, f"bisection between {low} and {high}"


def check_below(
    error_at: Callable[[int], float], start: int, end: int, tol: float, work: float = BRUTE_FORCE_WORK
) -> tuple[int | None, int | None, str]:
    """Check that the error stays below ``tol`` on ``(start, end]``.

    Every N when that costs at most ``work`` element evaluations, else ``CHECK_POINTS`` evenly
    spaced N.

    Returns
    -------
    first_above : int or None
        The first N checked whose error exceeds ``tol``.
    last_above : int or None
        The last such N.
    how : str
        'every N' or 'N points'.
    """
    if end <= start:
        return None, None, "nothing to check"
    if (end - start) * end <= work:
        points = list(range(start + 1, end + 1))
        how = f"every N up to {end}"
    else:
        points = sorted({int(round(x)) for x in np.linspace(start + 1, end, CHECK_POINTS)})
        how = f"{len(points)} evenly spaced N up to {end}"
    above = [k for k in points if error_at(k) > tol]
    return (above[0], above[-1], how) if above else (None, None, how)


def _elements_needed(
    tol: float,
    quantity: str,
    sweep: Sweep,
    models: dict[str, ErrorModel],
    ev: _Evaluator,
    estimate: float,
) -> ElementsNeeded:
    n = sweep.n_elements
    qs = QUANTITIES if quantity == "all" else (quantity,)
    err = np.stack([sweep.error[q] for q in qs])
    worst = np.where(np.isfinite(err).all(axis=0), err.max(axis=0), np.nan)

    def error_at(k: int) -> float:
        return ev.errors(k)[quantity]

    if not np.isfinite(worst).any():
        return ElementsNeeded(
            tol, quantity, None, False, False, note="the errors are undefined (|D_ref| = 0)"
        )
    usable = (sweep.status != "near floor") & (sweep.status != "at floor")
    below = worst <= tol
    if below.any():
        i = int(np.argmax(below))
        low = int(n[i - 1]) if i > 0 else 0
        answer, how = first_below(error_at, low, int(n[i]), tol)
        end = int(n[i + 1]) if i + 1 < len(n) else int(n[i])
        first, last, how_check = check_below(error_at, answer, end, tol)
        # Sweep points beyond, above the floor.
        beyond = [int(n[j]) for j in range(i + 2, len(n)) if usable[j] and worst[j] > tol]
        if first is None and beyond:
            first = beyond[0]
        if beyond:
            last = beyond[-1]
        note = f"evaluated: {how}"
        stays = None
        if first is not None and last is not None:
            if last < end:
                stays = last + 1
            else:
                later = [int(k) for j, k in enumerate(n) if k > last and worst[j] <= tol]
                stays = later[0] if later else None
            note += f"; exceeded again at N_E = {first} (the error oscillates)"
        if sweep.status[i] in ("near floor", "at floor"):
            note += f"; {sweep.status[i]} at N_E = {int(n[i])}: the smoothing bias or the reference is part of the error"
        return ElementsNeeded(
            tol,
            quantity,
            answer,
            True,
            False,
            error=error_at(answer),
            exceeded_again_at=first,
            stays_below_from=stays,
            checked=f"{how}; stays below up to the next sweep point: checked {how_check}",
            note=note,
        )
    if tol <= NEAR_FLOOR * (estimate + ROUNDOFF):
        return ElementsNeeded(
            tol,
            quantity,
            None,
            False,
            True,
            note=f"below what the reference can verify ({NEAR_FLOOR:g} x its estimate + round-off)",
        )
    start = int(n[-1])
    predicted: int | None = None
    lo_hi: list[tuple[int, int]] = []
    fitted: list[str] = []
    for q in qs:
        solver: _ModelSolver | None = getattr(models[q], "_solver", None)
        if solver is None or not solver.candidates:
            continue
        best, rng = solver.solve(tol, start)
        if best is None:
            continue
        predicted = best if predicted is None else max(predicted, best)
        if rng is not None:
            lo_hi.append(rng)
        fitted.append(q)
    if predicted is None:
        return ElementsNeeded(
            tol,
            quantity,
            None,
            False,
            True,
            note="not reached in the sweep, and no error model could be fitted",
        )
    prange = (max(r[0] for r in lo_hi), max(r[1] for r in lo_hi)) if lo_hi else None
    kinds = sorted({models[q].kind for q in fitted})
    if len(kinds) == 1:
        note = f"beyond the sweep: {kinds[0]} error model"
    else:
        note = "beyond the sweep: error models " + ", ".join(f"{q} {models[q].kind}" for q in fitted)
    if prange is not None and prange[0] > predicted:
        prange = (predicted, prange[1])
    if prange is not None and prange[1] < predicted:
        prange = (prange[0], predicted)
    # Evaluate: search the exact answer beyond the sweep, up to VERIFY_LIMIT; first the floor at
    # the predicted N_E (two evaluations): where it alone reaches the tolerance, no N_E will.
    hi = max(predicted, prange[1] if prange else predicted, start + 1)
    # (The smoothing bias grows like N^2: beyond MAX_ELEMENTS its value there is a lower bound.)
    probe = min(predicted, MAX_ELEMENTS)
    if ev.floor(probe) * 2.0 >= tol:
        return ElementsNeeded(
            tol,
            quantity,
            None,
            False,
            True,
            predicted,
            prange,
            note=note + f"; below the floor: at N_E = {probe} the floor (smoothing bias of "
            f"epsilon + reference) is {ev.floor(probe):.1e}",
        )
    if hi <= VERIFY_LIMIT:
        while error_at(hi) > tol and hi < VERIFY_LIMIT:
            hi = min(2 * hi, VERIFY_LIMIT)
        if error_at(hi) <= tol:
            answer, how = first_below(error_at, start, hi, tol)
            floor = ev.floor(answer)
            first, last, how_check = check_below(error_at, answer, hi, tol)
            if floor >= tol:
                return ElementsNeeded(
                    tol,
                    quantity,
                    None,
                    False,
                    True,
                    predicted,
                    prange,
                    note=note + f"; below the floor: at N_E = {answer} the floor alone is {floor:.1e}",
                )
            if floor * NEAR_FLOOR > tol:
                note += f"; the floor ({floor:.1e} at N_E = {answer}) is part of this error"
            if first is not None:
                note += f"; exceeded again at N_E = {first}"
            return ElementsNeeded(
                tol,
                quantity,
                answer,
                True,
                True,
                predicted,
                prange,
                error=error_at(answer),
                exceeded_again_at=first,
                stays_below_from=(last + 1) if last is not None else None,
                checked=f"evaluated beyond the sweep: {how}; stays below: checked {how_check}",
                note=note + f", then evaluated ({how})",
            )
        floor = ev.floor(min(predicted, VERIFY_LIMIT))
        if floor * 2.0 >= tol:
            note += (
                f"; below the floor: evaluated up to N_E = {VERIFY_LIMIT} without reaching it, and at "
                f"N_E = {min(predicted, VERIFY_LIMIT)} the floor (smoothing bias of epsilon + reference) is {floor:.1e}"
            )
        else:
            note += f"; not reached when evaluated up to N_E = {VERIFY_LIMIT}"
        return ElementsNeeded(tol, quantity, None, False, True, predicted, prange, note=note)
    else:
        note += f"; beyond {VERIFY_LIMIT} elements: not evaluated"
    return ElementsNeeded(tol, quantity, predicted, False, True, predicted, prange, note=note)


def convergence_case(
    case: Case,
    elements: Sequence[int] = DEFAULT_ELEMENTS,
    rule: str | None = None,
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    progress: Progress | None = None,
    quantity: str = "all",
    model: ElementModel = element_load,
    quadrature: str | None = None,
) -> Convergence:
    """:func:`convergence_study` on a case's segment, with its epsilon and (unless given) its rule
    and quadrature.

    ``quantity`` and ``model`` as in :func:`convergence_study`.

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> c = convergence_case(load_case("cases/note-worked-example.toml"))
    >>> c.fit.fit_range, round(c.fit.order["moment"], 6)
    ((1, 1024), 2.0)
    """
    if case.states is None:
        raise ValueError(f"{case.path}: the case has no [segment]")
    try:
        result = convergence_study(
            case.states,
            case.environment,
            elements,
            epsilon=case.epsilon,
            rule=rule if rule is not None else case.rule,
            tolerances=tolerances,
            progress=progress,
            quantity=quantity,
            model=model,
            quadrature=quadrature if quadrature is not None else case.quadrature,
        )
    except FrameUndefinedError as exc:  # the 'document' rule on a tether parallel to y
        raise FrameUndefinedError(f"{case.path}: {exc}") from None
    arrays = {f"reference {q}": v[None] for q, v in result.reference.values.items()}
    arrays.update({f"{q} of the N_E sweep": v for q, v in result.sweep.values.items()})
    require_finite(case.path, arrays, unit="sweep entry")
    return result


__all__ = [
    "NEEDED_QUANTITIES",
    "Convergence",
    "ElementModel",
    "ElementsNeeded",
    "ErrorModel",
    "PredictedOrder",
    "check_below",
    "first_below",
    "fit_error_model",
    "oscillation_count",
    "predict_order",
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

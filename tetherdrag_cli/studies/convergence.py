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

This module runs the study; its parts live beside it (their names that other modules use are
importable from here too): :mod:`~tetherdrag_cli.studies.sweep` (the sweep's data, floors, local
slopes), :mod:`~tetherdrag_cli.studies.fits` (fit ranges, observed orders, oscillations,
Richardson), :mod:`~tetherdrag_cli.studies.error_model` (the error model behind an extrapolated
``N_E``) and :mod:`~tetherdrag_cli.studies.elements_needed` (the search for ``N_E``, evaluated).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import FrameUndefinedError
from ..io.case import MAX_ELEMENTS, Case
from ..physics.elements import SegmentLoad, element_load
from ..physics.environment import Environment
from ..physics.finite import require_finite
from ..physics.flexible import FlexibleResult, solve_shapes
from ..physics.models import QUANTITIES, NodeForces, node_forces, normalised_errors
from ..physics.quadrature import DEFAULT_QUADRATURE, quadrature_rule
from ..physics.reference import DEFAULT_RTOL, reference_load
from ..physics.segment import SegmentStates
from ..physics.split import DEFAULT_RULE, SPLIT_RULES
from .asymptotics import PredictedOrder, predict_order
from .elements_needed import (
    BRUTE_FORCE_WORK,
    ElementsNeeded,
    ErrorEvaluator,
    check_below,
    find_elements_needed,
    first_below,
)
from .error_model import ErrorModel, fit_error_model
from .fits import (
    SLOPE_SPREAD,
    OrderFit,
    Richardson,
    choose_fit_range,
    describe_drift,
    order_fit,
    oscillation_count,
    richardson_extrapolation,
)
from .straight_floor import StraightFloor, straight_floor_study
from .sweep import AT_FLOOR, NEAR_FLOOR, ROUNDOFF, ElementModel, Sweep, local_slopes, normalised_difference

#: Default sweep: powers of two from 1 to 1024.
DEFAULT_ELEMENTS: tuple[int, ...] = tuple(2**k for k in range(11))
#: Default tolerances of "elements needed" [-].
DEFAULT_TOLERANCES: tuple[float, ...] = (1e-2, 1e-3, 1e-4)
#: Tightest tolerance the reference is asked for; below about 1e-14 round-off dominates.
MIN_RTOL = 1e-15

#: Quantities a tolerance can apply to: each of the four, or 'all' (the largest of them).
NEEDED_QUANTITIES: tuple[str, ...] = (*QUANTITIES, "all")

Progress = Callable[[int, int], None]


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
    straight : StraightFloor or None
        With a flexible tether (``[tether]``): the straight segment's floor of each quantity and
        the elements useful (:mod:`~tetherdrag_cli.studies.straight_floor`); ``None`` without.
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
    straight: StraightFloor | None = None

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


def _forces_dict(forces: NodeForces) -> dict[str, NDArray[np.float64]]:
    return {q: forces.get(q)[0].copy() for q in QUANTITIES}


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
    shape: FlexibleResult | None = None,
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
    shape : FlexibleResult, optional
        The flexible tether of the state: the floors and elements useful of ``Convergence.straight``.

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
    ns, tols = _checked_arguments(states, n_elements, rule, quantity, tolerances)
    if quadrature != DEFAULT_QUADRATURE:  # another rule on the same N: the model is that rule
        model = functools.partial(_rule_load, quadrature=quadrature)
    length = float(states.length[0])
    forces, exact = _sweep_forces(states, environment, ns, epsilon, rule, model, progress)
    ref_forces, error, reference = _tightened_reference(states, environment, rule, forces, rtol)
    estimate = reference.error_estimate
    sweep, fit, clean, oscillating = _analysed_sweep(ns, forces, exact, error, ref_forces, estimate, length)
    predicted = predict_order(states, environment, rule)
    richardson = richardson_extrapolation(sweep, fit, ref_forces, length)
    models = _error_models(sweep, clean, predicted, oscillating)
    evaluator = ErrorEvaluator(states, environment, epsilon, rule, ref_forces, model, length, estimate)
    for ne, f in zip(ns, forces, strict=True):
        evaluator.seed(ne, f)
    needed = tuple(find_elements_needed(t, quantity, sweep, models, evaluator, estimate) for t in tols)
    straight = straight_floor_study(shape, states, sweep, models, evaluator, estimate)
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
        straight,
    )


def _checked_arguments(
    states: SegmentStates, n_elements: Sequence[int], rule: str, quantity: str, tolerances: Sequence[float]
) -> tuple[list[int], list[float]]:
    """The arguments of :func:`convergence_study` checked: the sweep's ``N_E`` (sorted, with 1)
    and the tolerances as floats; ``ValueError`` names the first bad one."""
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
    return ns, tols


def _sweep_forces(
    states: SegmentStates,
    environment: Environment,
    ns: list[int],
    epsilon: float,
    rule: str,
    model: ElementModel,
    progress: Progress | None,
) -> tuple[list[NodeForces], list[NodeForces]]:
    """The sweep: the node forces of ``model`` at each ``N_E`` with ``epsilon``, and (for the
    smoothing bias, empty when ``epsilon = 0``) with exact norms."""
    forces: list[NodeForces] = []
    exact: list[NodeForces] = []
    for k, ne in enumerate(ns):
        load = model(states, environment, ne, epsilon)
        forces.append(node_forces(load, states, rule))
        if epsilon != 0.0:
            exact.append(node_forces(model(states, environment, ne, 0.0), states, rule))
        if progress is not None:
            progress(k + 1, len(ns))
    return forces, exact


def _tightened_reference(
    states: SegmentStates, environment: Environment, rule: str, forces: list[NodeForces], rtol: float
) -> tuple[NodeForces, dict[str, NDArray[np.float64]], ReferenceSummary]:
    """The reference, tightened until it is well below the smallest error of the sweep: its node
    forces, the sweep's errors against it (per quantity, shape (K,)) and its summary."""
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
    reference = ReferenceSummary(
        values=_forces_dict(ref_forces),
        error_estimate=estimate,
        tolerance=tol,
        converged=bool(ref.converged[0]),
        n_intervals=int(ref.n_intervals[0]),
        tightened=tightened,
    )
    return ref_forces, error, reference


def _analysed_sweep(
    ns: list[int],
    forces: list[NodeForces],
    exact: list[NodeForces],
    error: dict[str, NDArray[np.float64]],
    ref_forces: NodeForces,
    estimate: float,
    length: float,
) -> tuple[Sweep, OrderFit, dict[str, NDArray[np.bool_]], dict[str, int]]:
    """The sweep against the reference: its :class:`Sweep` (floors, row status, deviations), the
    order fit, the points above the floor (``clean``) and the oscillation count per quantity."""
    n = np.array(ns, dtype=np.int64)
    values = {q: np.array([f.get(q)[0] for f in forces]) for q in QUANTITIES}
    scale = float(np.linalg.norm(ref_forces.total[0]))
    bias = _smoothing_bias(forces, exact, scale, length, len(ns))
    floor = {q: bias[q] + estimate + ROUNDOFF for q in QUANTITIES}
    defined = np.asarray(np.isfinite(np.stack([error[q] for q in QUANTITIES])).all(axis=0), dtype=bool)
    clean = {q: np.isfinite(error[q]) & (error[q] > NEAR_FLOOR * floor[q]) for q in QUANTITIES}
    fit = order_fit(n, error, clean, defined)
    status = _row_status(n, error, floor, clean, defined, fit)
    deviation = {
        q: np.array([(values[q][i] - ref_forces.get(q)[0]) for i in range(len(ns))])
        / (scale * (length if q == "moment" else 1.0) if scale > 0.0 else math.nan)
        for q in QUANTITIES
    }
    sweep = Sweep(n, values, error, bias, floor, status, deviation)
    oscillating = {q: oscillation_count(n, error[q], clean[q]) for q in QUANTITIES}
    fit = describe_drift(fit, n, error, clean, oscillating)
    return sweep, fit, clean, oscillating


def _smoothing_bias(
    forces: list[NodeForces], exact: list[NodeForces], scale: float, length: float, k: int
) -> dict[str, NDArray[np.float64]]:
    """The smoothing bias: the model with epsilon against itself with exact norms, normalised
    by |D_ref| (and L for the moment) like the errors; zeros (shape (k,)) without ``exact``."""
    if exact:
        per_row = [normalised_difference(f, g, scale, length) for f, g in zip(forces, exact, strict=True)]
        return {q: np.array([d[q] for d in per_row]) for q in QUANTITIES}
    return {q: np.zeros(k) for q in QUANTITIES}


def _row_status(
    n: NDArray[np.int64],
    error: dict[str, NDArray[np.float64]],
    floor: dict[str, NDArray[np.float64]],
    clean: dict[str, NDArray[np.bool_]],
    defined: NDArray[np.bool_],
    fit: OrderFit,
) -> NDArray[np.str_]:
    """``Sweep.status`` of each row."""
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
    return status


def _error_models(
    sweep: Sweep, clean: dict[str, NDArray[np.bool_]], predicted: PredictedOrder, oscillating: dict[str, int]
) -> dict[str, ErrorModel]:
    """The error model of each quantity (:func:`~tetherdrag_cli.studies.error_model.fit_error_model`)."""
    n, deviation, bias = sweep.n_elements, sweep.deviation, sweep.smoothing_bias
    return {
        q: fit_error_model(n, deviation[q], clean[q], predicted, q, oscillating[q] >= 2, bias[q])
        for q in QUANTITIES
    }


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
    and quadrature; with a ``[tether]``, the flexible tether's shape too (its straight-segment
    errors are the floors of ``Convergence.straight``).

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
    shape = None
    if case.tether is not None:
        shape = solve_shapes(case.states, case.environment, case.tether, case.epsilon)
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
            shape=shape,
        )
    except FrameUndefinedError as exc:  # the 'document' rule on a tether parallel to y
        raise FrameUndefinedError(f"{case.path}: {exc}") from None
    arrays = {f"reference {q}": v[None] for q, v in result.reference.values.items()}
    arrays.update({f"{q} of the N_E sweep": v for q, v in result.sweep.values.items()})
    require_finite(case.path, arrays, unit="sweep entry")
    return result


__all__ = [
    "AT_FLOOR",
    "BRUTE_FORCE_WORK",
    "DEFAULT_ELEMENTS",
    "DEFAULT_TOLERANCES",
    "NEAR_FLOOR",
    "NEEDED_QUANTITIES",
    "ROUNDOFF",
    "SLOPE_SPREAD",
    "Convergence",
    "StraightFloor",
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

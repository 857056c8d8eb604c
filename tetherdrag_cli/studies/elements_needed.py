"""The elements needed for a tolerance: found in the sweep, or beyond it, and evaluated.

:func:`find_elements_needed` answers one tolerance: the smallest ``N_E`` of the sweep's bracket
whose error is below it (:func:`first_below`, then :func:`check_below` that it stays below), or
beyond the sweep from the error models (:mod:`~tetherdrag_cli.studies.error_model`), searched
and evaluated there (:class:`ErrorEvaluator`) up to ``VERIFY_LIMIT``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..io.case import MAX_ELEMENTS
from ..physics.environment import Environment
from ..physics.models import QUANTITIES, NodeForces, node_forces, normalised_errors
from ..physics.segment import SegmentStates
from .error_model import ErrorModel, ModelSolver
from .sweep import NEAR_FLOOR, ROUNDOFF, ElementModel, Sweep, normalised_difference

#: Bracket searches evaluate every N when (bracket width x its largest N) is at most this many
#: element evaluations (a fraction of a second), else bisect / sample.
BRUTE_FORCE_WORK = 4e6
#: Points sampled when checking that an error stays below its tolerance over a wide interval.
CHECK_POINTS = 64
#: An extrapolated answer is evaluated (and searched exactly) up to this N_E.
VERIFY_LIMIT = 2**18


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


class ErrorEvaluator:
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
        """Give the node forces already computed at ``n`` (a sweep point)."""
        self.forces[n] = forces

    def errors(self, n: int) -> dict[str, float]:
        """Normalised errors at ``n`` [-], per quantity and 'all' (the largest)."""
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
        return max(normalised_difference(a, b, self.scale, self.length).values()) + self.estimate + ROUNDOFF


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


def find_elements_needed(
    tol: float,
    quantity: str,
    sweep: Sweep,
    models: dict[str, ErrorModel],
    ev: ErrorEvaluator,
    estimate: float,
) -> ElementsNeeded:
    """The smallest ``N_E`` whose error of ``quantity`` ('all': the largest of the four) is below
    ``tol``: from the sweep's bracket when a sweep point is below it, else beyond the sweep from
    the error ``models``, evaluated by ``ev``; ``estimate`` is the reference's estimate [-]."""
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
    below = worst <= tol
    if below.any():
        return _needed_in_sweep(tol, quantity, sweep, worst, below, error_at)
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
    predicted, prange, note = _predicted_beyond(tol, qs, models, start)
    if predicted is None:
        return ElementsNeeded(
            tol,
            quantity,
            None,
            False,
            True,
            note="not reached in the sweep, and no error model could be fitted",
        )
    return _needed_beyond_sweep(tol, quantity, ev, error_at, start, predicted, prange, note)


def _needed_in_sweep(
    tol: float,
    quantity: str,
    sweep: Sweep,
    worst: NDArray[np.float64],
    below: NDArray[np.bool_],
    error_at: Callable[[int], float],
) -> ElementsNeeded:
    """The answer in the bracket of the first sweep point whose ``worst`` error is below ``tol``,
    checked up to the next sweep point (and at the sweep points above the floor beyond)."""
    n = sweep.n_elements
    usable = (sweep.status != "near floor") & (sweep.status != "at floor")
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


def _predicted_beyond(
    tol: float, qs: tuple[str, ...], models: dict[str, ErrorModel], start: int
) -> tuple[int | None, tuple[int, int] | None, str]:
    """The error models' ``N_E`` beyond the sweep's last point ``start`` (the largest over the
    quantities ``qs``), its range and a note naming the models; ``None`` when none gives one."""
    predicted: int | None = None
    lo_hi: list[tuple[int, int]] = []
    fitted: list[str] = []
    for q in qs:
        solver: ModelSolver | None = getattr(models[q], "_solver", None)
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
        return None, None, ""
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
    return predicted, prange, note


def _needed_beyond_sweep(
    tol: float,
    quantity: str,
    ev: ErrorEvaluator,
    error_at: Callable[[int], float],
    start: int,
    predicted: int,
    prange: tuple[int, int] | None,
    note: str,
) -> ElementsNeeded:
    """The predicted answer evaluated: searched exactly beyond the sweep up to ``VERIFY_LIMIT``,
    unless the floor alone reaches the tolerance there."""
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


__all__ = [
    "BRUTE_FORCE_WORK",
    "CHECK_POINTS",
    "VERIFY_LIMIT",
    "ElementsNeeded",
    "ErrorEvaluator",
    "check_below",
    "find_elements_needed",
    "first_below",
]

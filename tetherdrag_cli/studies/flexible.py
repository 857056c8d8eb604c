"""The shape study: is the straight segment itself right? (``tetherdrag shape``).

:func:`shape_study` solves the flexible tether of a case (:mod:`tetherdrag_cli.physics.flexible`:
the quasi-static, inextensible shape between the two nodes under drag, weight and the
centrifugal load) and, over a sweep of the tension at the upper node, the straight-segment error
``|P (F_flexible - F_straight)| / |D_ref|`` of both nodes (``P`` the projection normal to the
chord) against the tension: one vectorised call of :func:`~tetherdrag_cli.physics.flexible.solve_shapes`
over every tension of the sweep.

For each tolerance, :func:`find_thresholds` answers "the straight segment is within ``tol``
above ``T*``": ``T*`` is the tension above which the error (the larger of the two nodes') stays
within the tolerance over the rest of the sweep. It is bracketed between two sweep tensions and
narrowed by bisection in ``log T`` (every tolerance's bracket in one call of the solver a step)
until the bracket's ends are :data:`TENSION_PRECISION` apart; ``T*`` is the upper end, where the
error is within the tolerance, and just below it, at the lower end, the error exceeds it. A tension
whose shape did not converge is never used: neither as a sweep point nor as a bracket's end.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..io.case import Case
from ..physics import flexible
from ..physics.flexible import DEFAULT_SHAPE_RTOL, FlexibleResult
from ..physics.segment import SegmentStates

#: Tolerances of the threshold answers when none are given [-].
DEFAULT_TOLERANCES: tuple[float, ...] = (1e-2, 1e-3)
#: Tensions of a sweep when no number is given (log-spaced over the range).
DEFAULT_POINTS = 25
#: How far apart, relative, the ends of a threshold's bracket are when it is refined [-].
TENSION_PRECISION = 0.01
#: Bisection steps at most (each halves the bracket's ``log T``; 2 decades to 1 % take 9).
MAX_BISECTIONS = 60

#: The statuses of a threshold.
ABOVE, WHOLE_RANGE, NOWHERE, UNRESOLVED = "above", "whole range", "nowhere", "unresolved"


@dataclass(frozen=True)
class Threshold:
    """The tension above which the straight segment is within a tolerance.

    Parameters
    ----------
    tolerance : float
        The tolerance on the straight-segment error (the larger node's) [-].
    status : str
        ``"above"``: within the tolerance above ``tension`` (exceeding it just below);
        ``"whole range"``: within it at every converged tension of the sweep; ``"nowhere"``:
        exceeding it at the sweep's highest converged tension; ``"unresolved"``: no tension of
        the sweep converged.
    tension : float
        ``T*`` [N]: the upper end of ``bracket`` (``"above"``), else NaN.
    bracket : tuple of float
        ``(low, high)`` [N]: the error exceeds the tolerance at ``low`` and is within it at
        ``high``; NaN unless ``"above"``.
    errors : tuple of float
        The errors at ``low`` and ``high`` [-].
    refined : bool
        Whether the bracket was narrowed to :data:`TENSION_PRECISION` (``False`` when a shape
        inside it did not converge: the bracket is then the last one whose ends converged).
    crossings : int
        How often the error crosses the tolerance between neighbouring converged tensions of
        the sweep: 1 when it falls through it once, as in the taut limit.
    """

    tolerance: float
    status: str
    tension: float = math.nan
    bracket: tuple[float, float] = (math.nan, math.nan)
    errors: tuple[float, float] = (math.nan, math.nan)
    refined: bool = False
    crossings: int = 0


@dataclass(frozen=True)
class TensionSweep:
    """The straight-segment error against the tension at the upper node.

    Parameters
    ----------
    tensions : ndarray, shape (P,)
        The tensions, increasing [N].
    result : FlexibleResult
        The shapes of the sweep (``P`` states: the case's state at each tension).
    thresholds : tuple of Threshold
        One per tolerance, in the order given.
    solver_calls : int
        Calls of the solver spent refining the thresholds.
    """

    tensions: NDArray[np.float64]
    result: FlexibleResult
    thresholds: tuple[Threshold, ...]
    solver_calls: int

    @property
    def error_upper(self) -> NDArray[np.float64]:
        """Straight-segment error of the upper node [-], NaN where the shape did not converge."""
        return np.where(self.result.converged, self.result.straight_error_upper, np.nan)

    @property
    def error_lower(self) -> NDArray[np.float64]:
        """Straight-segment error of the lower node [-], NaN where the shape did not converge."""
        return np.where(self.result.converged, self.result.straight_error_lower, np.nan)

    @property
    def converged(self) -> NDArray[np.bool_]:
        """Whether each tension's shape converged."""
        return np.asarray(self.result.converged, dtype=bool)


@dataclass(frozen=True)
class ShapeStudy:
    """A case's flexible tether and, optionally, its tension sweep.

    Parameters
    ----------
    states : SegmentStates
        The case's segment (one state).
    shape : FlexibleResult
        Its flexible tether at the case's tension or length (or at ``tension``).
    tension : float or None
        The tension [N] the shape was solved at in place of the case's ``[tether]``, if any.
    sweep : TensionSweep or None
        The tension sweep, when asked for.
    """

    states: SegmentStates
    shape: FlexibleResult
    tension: float | None
    sweep: TensionSweep | None


def _solve(
    case: Case, states: SegmentStates, tension: float | NDArray[np.float64] | None, rtol: float
) -> FlexibleResult:
    assert case.tether is not None
    return flexible.solve_shapes(
        states, case.environment, case.tether, case.epsilon, tension=tension, rtol=rtol
    )


def _repeated(states: SegmentStates, n: int) -> SegmentStates:
    return states.take(np.zeros(n, dtype=int))


def _errors(result: FlexibleResult) -> NDArray[np.float64]:
    """The larger node's straight-segment error [-]; NaN where the shape did not converge (or
    the drag is zero)."""
    return np.where(result.converged, result.straight_error, np.nan)


def shape_study(
    case: Case,
    tension: float | None = None,
    sweep: tuple[float, float] | None = None,
    points: int = DEFAULT_POINTS,
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    rtol: float = DEFAULT_SHAPE_RTOL,
) -> ShapeStudy:
    """The flexible tether of ``case`` and, with ``sweep``, the straight-segment error over a
    tension sweep with the thresholds of ``tolerances`` (see the module's docstring).

    Parameters
    ----------
    case : Case
        A case with ``[segment]`` and ``[tether]``.
    tension : float, optional
        The tension at the upper node [N] of the shape, in place of the case's tension or length.
    sweep : tuple of float, optional
        ``(low, high)`` [N], ``0 < low < high``: the range of the sweep.
    points : int
        Tensions of the sweep, log-spaced from ``low`` to ``high`` (at least 2).
    tolerances : sequence of float
        Tolerances of the thresholds [-].
    rtol : float
        Relative tolerance of the shapes' node forces on ``|D_ref|`` [-].

    Raises
    ------
    InputError
        When the case has no ``[segment]`` or no ``[tether]``.
    """
    if case.states is None:
        raise InputError(case.path, "[segment]", "missing (the shape command needs the segment's nodes)")
    if case.tether is None:
        raise InputError(
            case.path,
            "[tether]",
            "missing: the shape command needs the flexible tether's table "
            "(its mass and its tension or length; docs/case-format.md)",
        )
    states = case.states.take(np.array([0]))
    shape = _solve(case, states, tension, rtol)
    study_sweep = None
    if sweep is not None:
        low, high = sweep
        if not (0.0 < low < high and math.isfinite(high)) or points < 2:
            raise ValueError(f"a sweep needs 0 < low < high and 2 points or more, got {sweep}, {points}")
        tensions = np.geomspace(low, high, points)
        result = _solve(case, _repeated(states, points), tensions, rtol)
        thresholds, calls = find_thresholds(
            tensions,
            _errors(result),
            tolerances,
            lambda t: _errors(_solve(case, _repeated(states, len(t)), t, rtol)),
        )
        study_sweep = TensionSweep(tensions, result, thresholds, calls)
    return ShapeStudy(states, shape, tension, study_sweep)


@dataclass
class _Bracket:
    """A threshold being refined: the error exceeds the tolerance at ``low`` [N] (``e_low``) and is
    within it at ``high`` (``e_high``)."""

    tolerance: float
    low: float
    high: float
    e_low: float
    e_high: float
    crossings: int
    refined: bool = True

    def wide(self, precision: float) -> bool:
        return self.high / self.low > 1.0 + precision


def find_thresholds(
    tensions: NDArray[np.float64],
    errors: NDArray[np.float64],
    tolerances: Sequence[float],
    evaluate: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    precision: float = TENSION_PRECISION,
) -> tuple[tuple[Threshold, ...], int]:
    """The threshold of each tolerance over a sweep, refined by bisection in ``log T``.

    Parameters
    ----------
    tensions : ndarray, shape (P,)
        Increasing tensions [N].
    errors : ndarray, shape (P,)
        The straight-segment error at each [-]; NaN where the shape did not converge.
    tolerances : sequence of float
        The tolerances [-].
    evaluate : callable
        ``evaluate(tensions) -> errors`` for an array of tensions (NaN where not converged).
    precision : float
        The relative width ``high / low - 1`` at which a bracket is refined enough [-].

    Returns
    -------
    tuple
        The thresholds (in the order of ``tolerances``) and the number of calls of ``evaluate``.

    Examples
    --------
    An error ``26 / T`` is within 1e-2 above 2.6 kN:

    >>> t = np.geomspace(100.0, 1e4, 5)
    >>> (th,), calls = find_thresholds(t, 26.0 / t, [1e-2], lambda x: 26.0 / x)
    >>> th.status, th.bracket[0] < 2600.0 <= th.bracket[1], th.bracket[1] / th.bracket[0] <= 1.01
    ('above', True, True)
    """
    ok = np.isfinite(errors)
    t, e = tensions[ok], errors[ok]
    out: dict[int, Threshold] = {}
    brackets: dict[int, _Bracket] = {}
    for k, tol in enumerate(tolerances):
        if t.size == 0:
            out[k] = Threshold(tol, UNRESOLVED)
            continue
        exceeds = e > tol
        crossings = int(np.count_nonzero(exceeds[1:] != exceeds[:-1]))
        if not exceeds.any():
            out[k] = Threshold(tol, WHOLE_RANGE, crossings=crossings)
        elif exceeds[-1]:
            out[k] = Threshold(tol, NOWHERE, crossings=crossings)
        else:
            j = int(np.flatnonzero(exceeds)[-1])
            brackets[k] = _Bracket(tol, float(t[j]), float(t[j + 1]), float(e[j]), float(e[j + 1]), crossings)
    calls = _bisect(list(brackets.values()), evaluate, precision)
    for k, b in brackets.items():
        out[k] = Threshold(
            b.tolerance, ABOVE, b.high, (b.low, b.high), (b.e_low, b.e_high), b.refined, b.crossings
        )
    return tuple(out[k] for k in range(len(tolerances))), calls


def _bisect(
    brackets: list[_Bracket],
    evaluate: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    precision: float,
) -> int:
    """Narrow every bracket in place, all of them in one call of ``evaluate`` a step, until
    ``high / low <= 1 + precision``; a bracket whose midpoint does not converge stops there
    (``refined`` false). The number of calls."""
    active = [b for b in brackets if b.wide(precision)]
    calls = 0
    while active and calls < MAX_BISECTIONS:
        middles = np.array([math.sqrt(b.low * b.high) for b in active])
        values = np.asarray(evaluate(middles), dtype=float)
        calls += 1
        for b, middle, value in zip(active, middles, values, strict=True):
            if not math.isfinite(value):
                b.refined = False
            elif value > b.tolerance:
                b.low, b.e_low = float(middle), float(value)
            else:
                b.high, b.e_high = float(middle), float(value)
        active = [b for b in active if b.refined and b.wide(precision)]
    for b in active:
        b.refined = False
    return calls


def tension_text(tension: float) -> str:
    """A tension for a sentence or a label: ``"812 N"``, ``"1.23 kN"``, ``"3 kN"``.

    Examples
    --------
    >>> tension_text(812.4), tension_text(1234.0), tension_text(3000.0)
    ('812 N', '1.23 kN', '3 kN')
    """
    if not math.isfinite(tension):
        return "undefined"
    if abs(tension) >= 1000.0:
        return f"{tension / 1000.0:.3g} kN"
    return f"{tension:.3g} N"


def tolerance_text(tolerance: float) -> str:
    """A tolerance as the options take it: ``"1e-2"``, ``"5e-3"``, ``"2.5e-4"``.

    Examples
    --------
    >>> tolerance_text(0.01), tolerance_text(0.0025), tolerance_text(0.5)
    ('1e-2', '2.5e-3', '5e-1')
    """
    mantissa, exponent = f"{tolerance:.3e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def chord_plane(states: SegmentStates, result: FlexibleResult, i: int = 0) -> dict[str, NDArray[np.float64]]:
    """The shape of state ``i`` in the chord's plane: coordinates and the plane's axes.

    Returns
    -------
    dict
        ``along`` (S,) [m]: ``(r - q_l) . c`` along the chord ``c`` from the lower node;
        ``normal`` (S,) [m]: ``(r - q_l) . n``, ``n`` the unit normal to the chord towards the
        point of largest distance from it (the largest sag); ``out`` (S,) [m]: the part normal to
        the plane, ``(r - q_l) . (c x n)``; ``c``, ``n``, ``b`` (3,): the axes.
    """
    lower = states.lower_position[i]
    c = states.axis[i] / states.length[i]
    relative = result.positions[i] - lower
    along = relative @ c
    perp = relative - along[:, None] * c
    distance = np.linalg.norm(perp, axis=-1)
    k = int(np.argmax(distance))
    if distance[k] > 0.0:
        n = perp[k] / distance[k]
    else:  # a straight shape: any normal; the one closest to -z (the weight's side)
        n = np.array([0.0, 0.0, -1.0]) - c * (-c[2])
        n = n / np.linalg.norm(n) if np.linalg.norm(n) > 1e-12 else np.cross(c, [1.0, 0.0, 0.0])
        n = n / np.linalg.norm(n)
    b = np.cross(c, n)
    return {"along": along, "normal": relative @ n, "out": relative @ b, "c": c, "n": n, "b": b}

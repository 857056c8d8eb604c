"""Trajectories: every segment at every instant, errors along the orbit, drag power, N_E needed.

The API behind ``tetherdrag trajectory``: pure computation on a
:class:`~tetherdrag_cli.io.awebox_csv.Trajectory` and a template :class:`~tetherdrag_cli.io.case.Case`
(wind, air, drag, models). No printing, no files.

With ``[tether]`` in the template, :func:`analyse_flexible` solves the flexible main tether (the
segment from the ground station) at every instant, pulled at its upper node with the tension of
the export (awebox's multiplier, ``lambda |q_u - q_l|``), and reports its straight-segment error
along the cycle (:class:`FlexibleOrbit`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import FrameUndefinedError, InputError
from ..io.awebox_csv import MULTIPLIER_COLUMN, REEL_SPEED_COLUMN, Segment, Trajectory
from ..io.case import Case
from ..physics.finite import require_finite_evaluation
from ..physics.flexible import DEFAULT_SHAPE_RTOL, FlexibleResult, solve_shapes
from ..physics.models import (
    MODEL_NAMES,
    QUANTITIES,
    Evaluation,
    ModelOptions,
    NodeForces,
    normalised_errors,
)
from ..physics.plausibility import find_unrepresentable
from ..physics.reference import DEFAULT_RTOL
from ..physics.segment import SegmentStates
from ..physics.tether import OMEGA_TOLERANCE, omega_mismatch
from .asymptotics import predict_order
from .convergence import BRUTE_FORCE_WORK as BRUTE_WORK
from .convergence import NEEDED_QUANTITIES, check_below, first_below
from .memory import evaluate_in_chunks, model_forces_in_chunks
from .sweep import worst_defined

#: Quantities whose error along the orbit is reported.
ORBIT_QUANTITIES = ("upper", "lower", "total")
#: Default tolerances of the N_E question.
DEFAULT_TOLERANCES = (1e-2, 1e-3, 1e-4)
#: How awebox's exported models map to the tool's: (model, split rule, N_E source).
AWEBOX_MODELS = {"split": ("split", "half"), "multi": ("multi", "lever")}


@dataclass(frozen=True)
class OrbitError:
    """One model's error along the orbit for one quantity.

    Parameters
    ----------
    max : float
        Largest normalised error over the instants [-].
    time_of_max : float
        Instant of the largest error [s].
    mean : float
        Cycle mean (time-weighted, trapezoidal) of the normalised error [-].
    """

    max: float
    time_of_max: float
    mean: float


@dataclass(frozen=True)
class SweepAnswer:
    """The N_E a segment needs for one tolerance and quantity, at the worst instant of the orbit.

    Parameters
    ----------
    n_elements : int or None
        Smallest N_E whose worst-instant error is below the tolerance; ``None`` if it cannot be
        told. Found as in ``convergence`` (:func:`tetherdrag_cli.studies.convergence.first_below`):
        every N of the bracket between the last failing and the first passing sweep point, or
        bisection where that would cost too much.
    extrapolated : bool
        True when the answer lies beyond the sweep (predicted by the error model, then
        evaluated when ``exact``).
    exact : bool
        Whether the answer was evaluated (and its bracket searched).
    predicted : int or None
        The error model's answer beyond the sweep.
    exceeded_again_at : int or None
        The first larger N_E checked (up to the next sweep point) whose error is above again.
    note : str
        How it was found.
    """

    n_elements: int | None
    extrapolated: bool
    exact: bool = False
    predicted: int | None = None
    exceeded_again_at: int | None = None
    note: str = ""


@dataclass(frozen=True)
class SegmentAnalysis:
    """Everything ``tetherdrag trajectory`` reports for one segment.

    Parameters
    ----------
    segment : Segment
        The segment.
    evaluation : Evaluation
        Models and reference at every instant (arrays of shape (T, 3)).
    errors : dict
        ``errors[model][quantity]``: :class:`OrbitError`.
    drag_power : dict of str to ndarray, shape (T,)
        Power dissipated by the tether drag, ``-(F_u . v_u + F_l . v_l)`` [W], per model and
        for the reference.
    drag_energy : dict of str to float
        ``drag_power`` integrated over the trajectory (trapezoidal) [J].
    awebox_deviation : dict
        ``{awebox model: {"upper": d, "lower": d}}``: largest ``|F_tool - F_awebox| / |D_ref|``
        over the instants, the tool evaluated like awebox (see ``AWEBOX_MODELS``) [-].
    sweep : dict
        ``{"n_elements": [...], "max_error": {quantity: [...]}, "predicted_order": {...}}``: the
        worst-instant error of 'multi' for each N_E of the sweep and each quantity ('total',
        'upper', 'lower', 'moment', and 'all', the largest of the four), and the order
        predicted at the worst instant of the finest point (``value`` per quantity, ``cause``).
    needed : dict
        ``needed[tolerance][quantity]``: :class:`SweepAnswer`.
    """

    segment: Segment
    evaluation: Evaluation
    errors: dict[str, dict[str, OrbitError]]
    drag_power: dict[str, NDArray[np.float64]]
    drag_energy: dict[str, float]
    awebox_deviation: dict[str, dict[str, float]] = field(default_factory=dict)
    sweep: dict[str, object] = field(default_factory=dict)
    needed: dict[float, dict[str, SweepAnswer]] = field(default_factory=dict)


def cycle_mean(values: NDArray[np.float64], time: NDArray[np.float64]) -> float:
    """Time-weighted mean over the trajectory (trapezoidal rule) [unit of ``values``]."""
    if len(time) < 2:
        return float(values[0])
    return float(np.trapezoid(values, time) / (time[-1] - time[0]))


def drag_power(forces: NodeForces, states: SegmentStates) -> NDArray[np.float64]:
    """Power dissipated by the drag, ``-(F_u . v_u + F_l . v_l)`` [W], shape (T,)."""
    return -(
        np.einsum("tk,tk->t", forces.upper, states.upper_velocity)
        + np.einsum("tk,tk->t", forces.lower, states.lower_velocity)
    )


def _orbit_errors(error: dict[str, NDArray[np.float64]], time: NDArray[np.float64]) -> dict[str, OrbitError]:
    out = {}
    for q in ORBIT_QUANTITIES:
        e = error[q]
        i = int(np.nanargmax(e)) if np.any(np.isfinite(e)) else 0
        out[q] = OrbitError(float(e[i]), float(time[i]), cycle_mean(e, time))
    return out


def elements_needed(
    n_elements: Sequence[int],
    max_error: Sequence[float],
    tolerance: float,
    order: float = math.nan,
    singular: float | None = None,
) -> SweepAnswer:
    """Smallest N_E of a sweep whose error is below ``tolerance``, else the error model's estimate.

    Beyond the sweep the model is ``C N^-p`` through the finest point with the predicted order
    ``order`` (else the order of the last two points), or ``a N^-2 + b N^-singular`` fitted to the
    finest three points when a singular term is predicted; the answer is marked as extrapolated,
    ``None`` when the errors do not fall.

    Examples
    --------
    >>> elements_needed([1, 2, 4], [0.16, 0.04, 0.01], 1e-2)
    SweepAnswer(n_elements=4, extrapolated=False, exact=False, predicted=None, exceeded_again_at=None, note='')
    >>> elements_needed([1, 2, 4], [0.16, 0.04, 0.01], 1e-4).n_elements
    40
    """
    ns = np.asarray(n_elements, dtype=float)
    errs = np.asarray(max_error, dtype=float)
    if not np.isfinite(errs).any():
        return SweepAnswer(None, False, note="the errors are undefined (|D_ref| = 0 at every instant)")
    ok = np.flatnonzero(errs <= tolerance)
    if ok.size:
        return SweepAnswer(int(ns[ok[0]]), False)
    if len(ns) < 2 or not (errs[-1] < errs[-2]) or errs[-1] <= 0.0:
        return SweepAnswer(None, True, note="not reached in the sweep, and the errors do not fall")
    if singular is not None and len(ns) >= 3 and singular < 2.0:
        x, y = ns[-3:], errs[-3:]
        basis = np.stack([x**-2.0, x**-singular], axis=1) / y[:, None]
        (a, b), *_ = np.linalg.lstsq(basis, np.ones(3), rcond=None)
        n = ns[-1]
        while a * n**-2.0 + b * n**-singular > tolerance and n < 1e12:
            n *= 1.01
        return SweepAnswer(
            int(np.ceil(n)), True, predicted=int(np.ceil(n)), note=f"a N^-2 + b N^-{singular:.3g}"
        )
    p = order if math.isfinite(order) else float(np.log(errs[-2] / errs[-1]) / np.log(ns[-1] / ns[-2]))
    n = ns[-1] * (errs[-1] / tolerance) ** (1.0 / p)
    m = int(np.ceil(n - 1e-9))
    return SweepAnswer(m, True, predicted=m, note=f"C N^-{p:.3g}")


#: An answer beyond the sweep is evaluated while (instants x N_E) stays below this.
SEARCH_WORK = 5e7


def _sweep(
    states: SegmentStates,
    case: Case,
    rule: str,
    reference: NodeForces,
    sweep: Sequence[int],
    tolerances: Sequence[float],
    quantities: Sequence[str],
) -> tuple[dict[str, object], dict[float, dict[str, SweepAnswer]]]:
    """The worst-instant errors over the sweep, and the N_E needed per tolerance and quantity."""
    cache: dict[int, dict[str, float]] = {}
    count = len(states)

    def worst(k: int) -> dict[str, float]:
        if k not in cache:
            forces = model_forces_in_chunks(
                states, case.environment, ModelOptions(k, case.epsilon, rule, ("multi",), case.quadrature)
            )["multi"]
            err = normalised_errors(forces, reference, states.length)
            out = {q: worst_defined(err[q]) for q in QUANTITIES}
            out["all"] = worst_defined(np.stack([err[q] for q in QUANTITIES]).max(axis=0))
            cache[k] = out
        return cache[k]

    ns = sorted({int(k) for k in sweep})
    max_error = {q: [worst(k)[q] for k in ns] for q in NEEDED_QUANTITIES}
    # The order predicted at the worst instant of the finest point.
    forces = model_forces_in_chunks(
        states, case.environment, ModelOptions(ns[-1], case.epsilon, rule, ("multi",), case.quadrature)
    )["multi"]
    err = normalised_errors(forces, reference, states.length)
    largest = np.stack([err[q] for q in QUANTITIES]).max(axis=0)
    at = int(np.nanargmax(largest)) if np.isfinite(largest).any() else 0
    predicted = predict_order(states.take([at]), case.environment, rule)
    out: dict[str, object] = {
        "n_elements": ns,
        "max_error": max_error,
        "predicted_order": {"value": dict(predicted.value), "cause": predicted.cause, "instant": at},
    }
    needed: dict[float, dict[str, SweepAnswer]] = {}
    work = BRUTE_WORK / max(count, 1)
    for tol in tolerances:
        needed[tol] = {}
        for q in quantities:
            p = predicted.value["total" if q == "all" else q]
            singular = predicted.singular if p < 2.0 else None
            answer = elements_needed(ns, max_error[q], tol, p, singular)
            if answer.n_elements is None:
                needed[tol][q] = answer
                continue

            def error_at(k: int, q: str = q) -> float:
                return worst(k)[q]

            if not answer.extrapolated:
                i = ns.index(answer.n_elements)
                low = ns[i - 1] if i > 0 else 0
                n, how = first_below(error_at, low, ns[i], tol, work)
                end = ns[i + 1] if i + 1 < len(ns) else ns[i]
                first, _, _ = check_below(error_at, n, end, tol, work)
                note = f"evaluated: {how}"
                if first is not None:
                    note += f"; exceeded again at N_E = {first}"
                needed[tol][q] = SweepAnswer(n, False, True, None, first, note)
                continue
            # Beyond the sweep: evaluate from the prediction on, while affordable.
            hi = max(answer.n_elements, ns[-1] + 1)
            while error_at(hi) > tol and hi * count * 2 <= SEARCH_WORK:
                hi *= 2
            if hi * count <= SEARCH_WORK and error_at(hi) <= tol:
                n, how = first_below(error_at, ns[-1], hi, tol, work)
                needed[tol][q] = SweepAnswer(
                    n,
                    True,
                    True,
                    answer.predicted,
                    None,
                    f"predicted {answer.predicted} ({answer.note}); {how}",
                )
            else:
                needed[tol][q] = SweepAnswer(
                    answer.n_elements, True, False, answer.predicted, None, f"{answer.note}; not evaluated"
                )
    return out, needed


def _refuse_unrepresentable(
    trajectory: Trajectory, segment: Segment, states: SegmentStates, case: Case
) -> None:
    """Refuse, naming the export's column and row, an instant the models cannot compute
    (:func:`~tetherdrag_cli.physics.plausibility.find_unrepresentable`: a node above the air
    model's height limit, a number beyond what float64 holds through the formulas)."""
    found = find_unrepresentable(states, case.environment)
    if found is None:
        return
    node = segment.node if found.quantity.startswith("upper") else segment.parent
    names = {s.node: s.name for s in trajectory.segments}
    if found.quantity == "diameter":
        column, row = ("theta_diam_s_0" if segment.kind == "secondary" else "theta_diam_t_0"), 2
    else:
        kind = "x_dq" if "velocity" in found.quantity else "x_q"
        column, row = f"{kind}{names.get(node, node)}_{found.component}", found.state + 2
    raise InputError(trajectory.path, f"column {column}, row {row}", found.describe(component=False))


def analyse_segment(
    trajectory: Trajectory,
    segment: Segment,
    case: Case,
    elements: int | None = None,
    rule: str | None = None,
    sweep: Sequence[int] = (),
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    rtol: float = DEFAULT_RTOL,
    quantities: Sequence[str] = NEEDED_QUANTITIES,
) -> SegmentAnalysis:
    """Evaluate one segment of a trajectory at every instant (see :class:`SegmentAnalysis`)."""
    states = trajectory.states(segment)
    _refuse_unrepresentable(trajectory, segment, states, case)
    n = elements if elements is not None else case.n_elements
    used_rule = rule if rule is not None else case.rule
    where = f"{trajectory.path} (segment {segment.name})"
    try:
        # In chunks of instants that fit the memory budget: N_E = 10^6 over 400 instants in one
        # call would need about 95 GiB of temporaries.
        ev = evaluate_in_chunks(
            states,
            case.environment,
            ModelOptions(n, case.epsilon, used_rule, quadrature=case.quadrature),
            rtol,
        )
    except FrameUndefinedError as exc:  # the 'document' rule on a tether parallel to y
        raise FrameUndefinedError(f"{where}: {exc}") from None
    require_finite_evaluation(ev, where, unit="instant")
    assert ev.reference_forces is not None
    time = trajectory.time
    errors = {name: _orbit_errors(res.error or {}, time) for name, res in ev.models.items()}
    power = {name: drag_power(res.forces, states) for name, res in ev.models.items()}
    power["reference"] = drag_power(ev.reference_forces, states)
    energy = {k: float(np.trapezoid(v, time)) for k, v in power.items()}

    deviation: dict[str, dict[str, float]] = {}
    scale = np.linalg.norm(ev.reference_forces.total, axis=-1)
    for awebox_model, (model, awebox_rule) in AWEBOX_MODELS.items():
        exported = trajectory.awebox_forces.get((awebox_model, segment.node))
        if exported is None:
            continue
        if awebox_rule == "half" or (model == "multi" and used_rule == awebox_rule):
            forces = ev.models[model].forces
        else:
            forces = model_forces_in_chunks(
                states, case.environment, ModelOptions(n, case.epsilon, awebox_rule, (model,))
            )[model]
        deviation[awebox_model] = {
            side: float(np.max(np.linalg.norm(forces.get(side) - exported[side], axis=-1) / scale))
            for side in ("upper", "lower")
        }

    sweep_out: dict[str, object] = {}
    needed: dict[float, dict[str, SweepAnswer]] = {}
    if sweep:
        sweep_out, needed = _sweep(
            states, case, used_rule, ev.reference_forces, sweep, tolerances, quantities
        )
    return SegmentAnalysis(segment, ev, errors, power, energy, deviation, sweep_out, needed)


def analyse_trajectory(
    trajectory: Trajectory,
    case: Case,
    elements: int | None = None,
    rule: str | None = None,
    sweep: Sequence[int] = (),
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    rtol: float = DEFAULT_RTOL,
    quantities: Sequence[str] = NEEDED_QUANTITIES,
) -> list[SegmentAnalysis]:
    """:func:`analyse_segment` for every segment of the trajectory, in node order.

    Examples
    --------
    >>> from tetherdrag_cli.io.awebox_csv import read_awebox_csv
    >>> from tetherdrag_cli.io.case import load_case
    >>> traj = read_awebox_csv("tests/data/awebox-single-kite.csv", "tests/data/awebox-single-kite-tether-drag.csv")
    >>> (a,) = analyse_trajectory(traj, load_case("cases/awebox-single-kite.toml"))
    >>> a.segment.name, bool(max(a.awebox_deviation["multi"].values()) < 1e-9)
    ('10', True)

    Raises
    ------
    InputError
        When the export holds a single instant: the cycle's energies and mean powers integrate
        over time.
    """
    if len(trajectory.time) < 2:
        raise InputError(
            trajectory.path,
            "column time",
            f"a single instant: a trajectory needs at least 2 (got {len(trajectory.time)}), since the "
            "energies and mean powers integrate over time; evaluate one state with 'tetherdrag evaluate'",
        )
    return [
        analyse_segment(trajectory, seg, case, elements, rule, sweep, tolerances, rtol, quantities)
        for seg in trajectory.segments
    ]


#: Reel-out speeds within this of zero are a turning point of the cycle, not a phase [m/s].
PHASE_DEAD_BAND = 1e-6
#: The straight-segment errors of :class:`FlexibleOrbit` (``max``: the larger of the two nodes').
FLEXIBLE_QUANTITIES = ("upper", "lower", "max")


def reel_phase(speed: float) -> str:
    """``"reel-out"`` (``dl_t > 0``), ``"reel-in"`` (``dl_t < 0``) or ``"turning"`` (within
    :data:`PHASE_DEAD_BAND` of zero) for a reel-out speed [m/s]."""
    if speed > PHASE_DEAD_BAND:
        return "reel-out"
    if speed < -PHASE_DEAD_BAND:
        return "reel-in"
    return "turning"


@dataclass(frozen=True)
class FlexibleExtreme:
    """The largest straight-segment error along the cycle, over the converged instants.

    Parameters
    ----------
    max : float
        Largest error [-]; NaN when no instant gives one.
    time_of_max : float
        Its instant [s] (NaN without one).
    phase : str
        :func:`reel_phase` there ('' without one).
    mean : float
        Time-weighted mean over the converged instants (trapezoidal weights of the whole grid,
        renormalised over them) [-].
    """

    max: float
    time_of_max: float
    phase: str
    mean: float


@dataclass(frozen=True)
class FlexibleOrbit:
    """The flexible main tether at every instant of a trajectory, against its straight segment.

    Parameters
    ----------
    segment : Segment
        The main tether (lower node the ground station).
    column : str
        The export's multiplier column the tension comes from (``z_lambda10_0``).
    tension : ndarray, shape (T,)
        Tension at the upper node given to the solver, ``lambda |q_u - q_l|`` [N].
    reel_speed : ndarray, shape (T,)
        ``dl_t`` [m/s] (the export's ``x_dl_t_0``, else the chord's stretching rate
        ``(dq_u - dq_l) . c``).
    reel_speed_source : str
        Which of the two.
    result : FlexibleResult
        The shapes, from one vectorised :func:`~tetherdrag_cli.physics.flexible.solve_shapes`.
    extremes : dict of str to FlexibleExtreme
        Per :data:`FLEXIBLE_QUANTITIES`.
    lumped_share : ndarray, shape (T,)
        ``|F_straight,u . c| / T``: the chord component of the upper node's share of the loads,
        relative to the tension; how far awebox's tension (which leaves that share on the node)
        may be from the tension at the tether's upper end [-].
    template_value : str
        The template's own ``tension``/``length``, which the export's tension replaces.
    phase_max : dict of str to float
        The largest straight-segment error of either node over the converged instants of each
        phase ('reel-out', 'reel-in'; NaN where the phase has none) [-].
    """

    segment: Segment
    column: str
    tension: NDArray[np.float64]
    reel_speed: NDArray[np.float64]
    reel_speed_source: str
    result: FlexibleResult
    extremes: dict[str, FlexibleExtreme]
    lumped_share: NDArray[np.float64]
    template_value: str
    phase_max: dict[str, float] = field(default_factory=dict)

    @property
    def converged(self) -> NDArray[np.bool_]:
        """Whether each instant's shape converged, shape (T,)."""
        return self.result.converged

    def errors(self, quantity: str) -> NDArray[np.float64]:
        """The straight-segment error of ``quantity`` ('upper', 'lower', 'max') per instant [-]."""
        return straight_errors(self.result)[quantity]


def straight_errors(result: FlexibleResult) -> dict[str, NDArray[np.float64]]:
    """The straight-segment errors of :data:`FLEXIBLE_QUANTITIES` per state [-]."""
    return {
        "upper": result.straight_error_upper,
        "lower": result.straight_error_lower,
        "max": result.straight_error,
    }


def main_tether(trajectory: Trajectory) -> Segment:
    """The segment whose lower node is the ground station (awebox's node 1, parent 0).

    Raises
    ------
    InputError
        When the export has none, or more than one.
    """
    found = [s for s in trajectory.segments if s.parent == 0]
    if len(found) != 1:
        raise InputError(
            trajectory.path,
            "column x_q{node}0_0",
            f"{len(found)} segments start at the ground station; the flexible main tether needs exactly one",
        )
    return found[0]


def require_tension(trajectory: Trajectory, case: Case) -> Segment | None:
    """The main tether when the template has ``[tether]`` and the export its multiplier.

    Refuses, in one line naming the export's column, an export without the multiplier of the
    main tether or with a tension that is not positive at some instant (a slack tether); returns
    ``None`` without ``[tether]``.
    """
    if case.tether is None:
        return None
    segment = main_tether(trajectory)
    column = MULTIPLIER_COLUMN.format(name=segment.name)
    if segment.node not in trajectory.tensions:
        raise InputError(
            trajectory.path,
            f"column {column}",
            f"missing: the template {case.path} has [tether], and the tension at the upper node is this "
            "multiplier times |q_u - q_l| (awebox's convention)",
        )
    tension = trajectory.tensions[segment.node]
    slack = np.flatnonzero(~(tension > 0.0))
    if slack.size:
        i = int(slack[0])
        raise InputError(
            trajectory.path,
            f"column {column}, row {i + 2}",
            f"the tether is slack there (tension lambda |q_u - q_l| = {tension[i]:g} N): "
            "the flexible tether needs a positive tension",
        )
    omega = case.tether.angular_velocity
    if omega is not None:
        states = trajectory.states(segment)
        mismatch = omega_mismatch(states, np.broadcast_to(np.asarray(omega, dtype=float), (len(states), 3)))
        bad = np.flatnonzero(mismatch > OMEGA_TOLERANCE)
        if bad.size:
            raise InputError(
                case.path,
                "[tether] angular_velocity",
                f"its part normal to the chord differs from the chord's rotation by {mismatch[bad[0]]:.3g} "
                f"at row {int(bad[0]) + 2} of {trajectory.path} (a trajectory's chord turns; leave it out "
                "to use the chord's own rotation at every instant)",
            )
    return segment


def _extreme(
    values: NDArray[np.float64],
    converged: NDArray[np.bool_],
    time: NDArray[np.float64],
    reel_speed: NDArray[np.float64],
) -> FlexibleExtreme:
    """Largest value and mean over the converged instants with a finite value."""
    usable = converged & np.isfinite(values)
    if not usable.any():
        return FlexibleExtreme(math.nan, math.nan, "", math.nan)
    i = int(np.argmax(np.where(usable, values, -np.inf)))
    weights = np.zeros(len(time))
    if len(time) > 1:
        steps = np.diff(time)
        weights[:-1] += steps / 2.0
        weights[1:] += steps / 2.0
    else:
        weights[:] = 1.0
    w = np.where(usable, weights, 0.0)
    mean = float(np.sum(w * np.where(usable, values, 0.0)) / np.sum(w)) if np.sum(w) > 0 else math.nan
    return FlexibleExtreme(float(values[i]), float(time[i]), reel_phase(float(reel_speed[i])), mean)


def analyse_flexible(
    trajectory: Trajectory, case: Case, rtol: float = DEFAULT_SHAPE_RTOL
) -> FlexibleOrbit | None:
    """The flexible main tether at every instant (:class:`FlexibleOrbit`); ``None`` without
    ``[tether]`` in the template.

    The tension at the upper node is the export's (:func:`require_tension`); the template's
    ``tension`` or ``length`` is not used. All instants are solved in one vectorised call of
    :func:`~tetherdrag_cli.physics.flexible.solve_shapes`; instants whose shape did not converge
    are left out of the largest and mean errors.
    """
    segment = require_tension(trajectory, case)
    if segment is None or case.tether is None:
        return None
    spec = case.tether
    states = trajectory.states(segment)
    tension = trajectory.tensions[segment.node]
    result = solve_shapes(states, case.environment, spec, case.epsilon, tension=tension, rtol=rtol)
    if trajectory.reel_speed is not None:
        reel, source = trajectory.reel_speed, REEL_SPEED_COLUMN
    else:
        chord = states.axis / states.length[:, None]
        dv = states.upper_velocity - states.lower_velocity
        reel, source = np.einsum("tk,tk->t", dv, chord), "(dq_u - dq_l) . c"
    extremes = {
        q: _extreme(values, result.converged, trajectory.time, reel)
        for q, values in straight_errors(result).items()
    }
    chord = states.axis / states.length[:, None]
    share = np.abs(np.einsum("tk,tk->t", result.straight_upper, chord)) / tension
    given = f"tension = {spec.tension:g} N" if spec.tension is not None else f"length = {spec.length:g} m"
    phases = np.array([reel_phase(float(v)) for v in reel])
    phase_max = {
        phase: _extreme(
            result.straight_error, result.converged & (phases == phase), trajectory.time, reel
        ).max
        for phase in ("reel-out", "reel-in")
    }
    return FlexibleOrbit(
        segment,
        MULTIPLIER_COLUMN.format(name=segment.name),
        tension,
        np.asarray(reel, dtype=float),
        source,
        result,
        extremes,
        share,
        given,
        phase_max,
    )


__all__ = [
    "FLEXIBLE_QUANTITIES",
    "FlexibleExtreme",
    "FlexibleOrbit",
    "MODEL_NAMES",
    "OrbitError",
    "SegmentAnalysis",
    "SweepAnswer",
    "analyse_flexible",
    "analyse_segment",
    "analyse_trajectory",
    "main_tether",
    "reel_phase",
    "require_tension",
    "straight_errors",
    "cycle_mean",
    "drag_power",
    "elements_needed",
]

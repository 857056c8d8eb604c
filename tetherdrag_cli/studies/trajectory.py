"""Trajectories: every segment at every instant, errors along the orbit, drag power, N_E needed.

The API behind ``tetherdrag trajectory``: pure computation on a
:class:`~tetherdrag_cli.io.awebox_csv.Trajectory` and a template :class:`~tetherdrag_cli.io.case.Case`
(wind, air, drag, models). No printing, no files.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..io.awebox_csv import Segment, Trajectory
from ..io.case import Case
from ..physics.fast import model_forces
from ..physics.models import MODEL_NAMES, Evaluation, NodeForces, evaluate_states, normalised_errors
from ..physics.quadrature import quadrature_rule
from ..physics.reference import DEFAULT_RTOL
from ..physics.segment import SegmentStates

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
    """The N_E a segment needs for one tolerance and quantity.

    Parameters
    ----------
    n_elements : int or None
        Smallest N_E meeting the tolerance at the worst instant; ``None`` if it cannot be told.
        When the sweep reaches the tolerance, the N_E between the last failing and the first
        passing sweep point are searched by bisection, so the answer is the smallest integer.
    extrapolated : bool
        True when the answer comes from the power law fitted to the sweep, not the sweep itself.
    """

    n_elements: int | None
    extrapolated: bool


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
        ``{"n_elements": [...], "max_error": {quantity: [...]}}``: the worst-instant error of
        'multi' for each N_E of the sweep.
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


def elements_needed(n_elements: Sequence[int], max_error: Sequence[float], tolerance: float) -> SweepAnswer:
    """Smallest N_E of a sweep whose error is below ``tolerance``, else a power-law estimate.

    The estimate fits ``error = C N^-p`` through the last two points of the sweep (the most
    asymptotic ones) and is marked as extrapolated; ``None`` when the errors do not fall.

    Examples
    --------
    >>> elements_needed([1, 2, 4], [0.16, 0.04, 0.01], 1e-2)
    SweepAnswer(n_elements=4, extrapolated=False)
    >>> elements_needed([1, 2, 4], [0.16, 0.04, 0.01], 1e-4)
    SweepAnswer(n_elements=40, extrapolated=True)
    """
    ns = np.asarray(n_elements, dtype=float)
    errs = np.asarray(max_error, dtype=float)
    ok = np.flatnonzero(errs <= tolerance)
    if ok.size:
        return SweepAnswer(int(ns[ok[0]]), False)
    if len(ns) < 2 or not (errs[-1] < errs[-2]) or errs[-1] <= 0.0:
        return SweepAnswer(None, True)
    order = np.log(errs[-2] / errs[-1]) / np.log(ns[-1] / ns[-2])
    n = ns[-1] * (errs[-1] / tolerance) ** (1.0 / order)
    return SweepAnswer(int(np.ceil(n - 1e-9)), True)


def _bisect(
    worst: Callable[[int], dict[str, float]], quantity: str, tolerance: float, ns: list[int], hit: int
) -> int:
    """Smallest N_E in (previous sweep point, hit] meeting the tolerance, by bisection.

    Assumes the worst-instant error falls monotonically with N_E between the two sweep points
    (it does for the midpoint rule away from its round-off floor).
    """
    i = ns.index(hit)
    low = ns[i - 1] if i > 0 else 0  # fails (or 0: nothing below the sweep is tried)
    high = hit
    while high - low > 1:
        mid = (low + high) // 2
        if worst(mid)[quantity] <= tolerance:
            high = mid
        else:
            low = mid
    return high


def analyse_segment(
    trajectory: Trajectory,
    segment: Segment,
    case: Case,
    elements: int | None = None,
    rule: str | None = None,
    sweep: Sequence[int] = (),
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    rtol: float = DEFAULT_RTOL,
) -> SegmentAnalysis:
    """Evaluate one segment of a trajectory at every instant (see :class:`SegmentAnalysis`)."""
    states = trajectory.states(segment)
    n = elements if elements is not None else case.n_elements
    used_rule = rule if rule is not None else case.rule
    ev = evaluate_states(
        states, case.environment, n, case.epsilon, used_rule, rtol=rtol, quadrature=case.quadrature
    )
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
            forces = model_forces(states, case.environment, n, case.epsilon, awebox_rule, [model])[model]
        deviation[awebox_model] = {
            side: float(np.max(np.linalg.norm(forces.get(side) - exported[side], axis=-1) / scale))
            for side in ("upper", "lower")
        }

    sweep_out: dict[str, object] = {}
    needed: dict[float, dict[str, SweepAnswer]] = {}
    if sweep:
        cache: dict[int, dict[str, float]] = {}
        reference_forces = ev.reference_forces

        def worst(k: int) -> dict[str, float]:
            if k not in cache:
                quad = quadrature_rule(case.quadrature, k, states, case.environment)
                forces = model_forces(states, case.environment, k, case.epsilon, used_rule, ["multi"], quad)[
                    "multi"
                ]
                err = normalised_errors(forces, reference_forces, states.length)
                cache[k] = {q: float(np.nanmax(err[q])) for q in ORBIT_QUANTITIES}
            return cache[k]

        ns = sorted({int(k) for k in sweep})
        max_error = {q: [worst(k)[q] for k in ns] for q in ORBIT_QUANTITIES}
        sweep_out = {"n_elements": ns, "max_error": max_error}
        for tol in tolerances:
            needed[tol] = {}
            for q in ORBIT_QUANTITIES:
                answer = elements_needed(ns, max_error[q], tol)
                if not answer.extrapolated and answer.n_elements is not None:
                    answer = SweepAnswer(_bisect(worst, q, tol, ns, answer.n_elements), False)
                needed[tol][q] = answer
    return SegmentAnalysis(segment, ev, errors, power, energy, deviation, sweep_out, needed)


def analyse_trajectory(
    trajectory: Trajectory,
    case: Case,
    elements: int | None = None,
    rule: str | None = None,
    sweep: Sequence[int] = (),
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    rtol: float = DEFAULT_RTOL,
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
    """
    return [
        analyse_segment(trajectory, seg, case, elements, rule, sweep, tolerances, rtol)
        for seg in trajectory.segments
    ]


__all__ = [
    "MODEL_NAMES",
    "OrbitError",
    "SegmentAnalysis",
    "SweepAnswer",
    "analyse_segment",
    "analyse_trajectory",
    "cycle_mean",
    "drag_power",
    "elements_needed",
]

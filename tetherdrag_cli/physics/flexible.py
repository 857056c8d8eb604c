"""The flexible tether: the quasi-static shape between the two nodes, and the straight comparison.

A quasi-static, inextensible, perfectly flexible tether of length ``L_t`` (docs/theory.md, "The
flexible tether"): with arc length ``s`` from the lower node, tension vector ``T(s) = |T| t``,

    dr/ds = t = T/|T|,     dT/ds = -f(r, t, s),     r(0) = q_l,   r(L_t) = q_u,

``f`` the loads per unit length of :class:`~tetherdrag_cli.physics.tether.TetherLoad` (drag,
weight, centrifugal). Given the tension at the upper node, ``L_t`` follows (and the reverse). The
tether pulls the upper node with ``-T(L_t)`` and the lower node with ``T(0)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .elements import SegmentLoad
from .environment import Environment
from .reference import ReferenceResult, reference_load
from .segment import SegmentStates
from .shape_kinks import align_kinks, boundary_samples, largest_distance
from .shooting import LEVELS, Iterate, Jacobian, Problem, panel_edges, solve_level
from .split import equivalent_split
from .tether import TetherLoad, TetherSpec

#: Default relative tolerance of the shape's node forces, on ``|D_ref|`` [-].
DEFAULT_SHAPE_RTOL = 1e-8


@dataclass(frozen=True)
class FlexibleResult:
    """The flexible tether of ``M`` states, and its straight comparison.

    Parameters
    ----------
    upper, lower : ndarray, shape (M, 3)
        Forces of the tether on the upper node (``-T(L_t)``) and on the lower node (``T(0)``) [N].
    upper_perp, lower_perp : ndarray, shape (M, 3)
        Their parts normal to the chord ``c = (q_u - q_l)/|q_u - q_l|`` [N].
    tension_upper, tension_lower : ndarray, shape (M,)
        ``|T(L_t)|`` and ``|T(0)|`` [N].
    length : ndarray, shape (M,)
        ``L_t`` [m].
    sag : ndarray, shape (M,)
        Largest distance of the shape from the chord [m].
    straight_upper, straight_lower : ndarray, shape (M, 3)
        Node forces of the straight segment under the same loads: the reference drag of the
        chord plus the tether's weight and centrifugal load (its mass ``mu L_t`` spread along the
        chord), split by the equivalent rule [N].
    straight_error_upper, straight_error_lower : ndarray, shape (M,)
        ``|P (F_flexible - F_straight)| / |D_ref|`` per node, ``P`` the projection normal to the
        chord, ``D_ref`` the reference drag of the straight segment [-]; NaN where ``D_ref = 0``.
    drag_scale : ndarray, shape (M,)
        ``|D_ref|`` [N].
    estimate : ndarray, shape (M,)
        Estimated error of the flexible node forces (either node, the whole vector), divided by
        ``|D_ref|`` [-]; NaN where ``D_ref = 0``.
    converged : ndarray of bool, shape (M,)
        Whether the shape was solved to its tolerance; a state that was not has NaN results.
    reason : tuple of str
        Why a state did not converge; ``""`` where it did.
    arc : ndarray, shape (M, S)
        Arc length ``s`` of the shape's sample points [m].
    positions : ndarray, shape (M, S, 3)
        ``r(s)`` at those points [m].
    tensions : ndarray, shape (M, S)
        ``|T(s)|`` there [N].
    tolerance : float
        The requested relative tolerance [-].
    """

    upper: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper_perp: NDArray[np.float64]
    lower_perp: NDArray[np.float64]
    tension_upper: NDArray[np.float64]
    tension_lower: NDArray[np.float64]
    length: NDArray[np.float64]
    sag: NDArray[np.float64]
    straight_upper: NDArray[np.float64]
    straight_lower: NDArray[np.float64]
    straight_error_upper: NDArray[np.float64]
    straight_error_lower: NDArray[np.float64]
    drag_scale: NDArray[np.float64]
    estimate: NDArray[np.float64]
    converged: NDArray[np.bool_]
    reason: tuple[str, ...]
    arc: NDArray[np.float64]
    positions: NDArray[np.float64]
    tensions: NDArray[np.float64]
    tolerance: float

    @property
    def straight_error(self) -> NDArray[np.float64]:
        """The larger of the two nodes' straight-segment errors [-], shape (M,)."""
        return np.fmax(self.straight_error_upper, self.straight_error_lower)


def normal_to_chord(vectors: ArrayLike, axis: ArrayLike) -> NDArray[np.float64]:
    """The part of ``vectors`` (..., 3) normal to the chords ``axis = q_u - q_l`` (..., 3): ``P v``
    with ``P = I - c c^T``, ``c`` the chord's unit vector [the unit of ``vectors``].

    Examples
    --------
    >>> normal_to_chord([3.0, 4.0, 5.0], [0.0, 0.0, 2.0]).tolist()
    [3.0, 4.0, 0.0]
    """
    v = np.asarray(vectors, dtype=float)
    chord = np.asarray(axis, dtype=float)
    unit = chord / np.linalg.norm(chord, axis=-1, keepdims=True)
    return np.asarray(v - np.sum(v * unit, axis=-1, keepdims=True) * unit)


def solve_shapes(
    states: SegmentStates,
    environment: Environment,
    spec: TetherSpec,
    epsilon: float = 0.0,
    *,
    tension: ArrayLike | None = None,
    length: ArrayLike | None = None,
    rtol: float = DEFAULT_SHAPE_RTOL,
) -> FlexibleResult:
    """The flexible tether of ``M`` states (see the module's docstring).

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states (the nodes, their velocities, the diameter).
    environment : Environment
        Wind, air, C_D and drag law.
    spec : TetherSpec
        The ``[tether]`` table: mass, gravity, rotation, and the tension or length.
    epsilon : float
        Smooth-norm parameter of the drag law [m/s].
    tension, length : array_like, shape (M,) or scalar, optional
        The tension at the upper node [N] or the length [m] of each state, in place of the spec's
        (a tension sweep, a trajectory's tension at every instant); at most one of the two.
    rtol : float
        Relative tolerance of the node forces on ``|D_ref|`` [-] (on ``1e-3`` of the upper
        tension where the drag is smaller still, as where there is none).

    Returns
    -------
    FlexibleResult

    Notes
    -----
    Multiple shooting (:mod:`~tetherdrag_cli.physics.shooting`) at 1, 2, 4, ... Runge-Kutta
    steps per panel until two successive resolutions agree to ``rtol``; the finer is returned
    and their difference is the estimate. A state whose Newton iteration fails, whose estimate
    stays above the tolerance, whose shape goes below the ground or whose length is shorter
    than the chord is returned with ``converged = False``, a ``reason`` and NaN results.

    Examples
    --------
    A catenary: 100 m between two points at the same height, no wind, 0.01 kg/m, 50 N at the
    ends. The horizontal tension ``H`` solves ``H cosh(50 mu g / H) = 50 N`` (its taut root,
    49.758044 N), the length is ``2 H/(mu g) sinh(50 mu g / H) = 100.162036 m`` and the sag
    ``H/(mu g) (cosh(50 mu g / H) - 1) = 2.466422 m``:

    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(1.2), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([100, 0, 50], [0, 0, 50], [0, 0, 0], [0, 0, 0], 0.004)
    >>> shape = solve_shapes(s, env, TetherSpec(mass_per_length=0.01, tension=50.0))
    >>> round(float(shape.length[0]), 9), round(float(shape.sag[0]), 6), bool(shape.converged[0])
    (100.162035876, 2.466422, True)
    """
    with np.errstate(all="ignore"):  # a trial shape may be non-physical; Newton's checks reject it
        return _solve(states, environment, spec, epsilon, tension, length, rtol)


def _solve(
    states: SegmentStates,
    environment: Environment,
    spec: TetherSpec,
    epsilon: float,
    tension: ArrayLike | None,
    length: ArrayLike | None,
    rtol: float,
) -> FlexibleResult:
    """:func:`solve_shapes` with floating-point warnings off."""
    m = len(states)
    load = TetherLoad.of(states, environment, spec, epsilon)
    tension_mode, target = _targets(spec, tension, length, m)
    reasons = [""] * m
    reference = reference_load(states, environment)
    drag_scale = np.linalg.norm(reference.load.total, axis=-1)
    problem, start = initial_problem(states, load, tension_mode, target)
    force_scale = np.maximum(drag_scale, 1e-3 * problem.tension_scale)
    valid = np.isfinite(target) & (target > 0.0)
    if not tension_mode:
        short = target < states.length
        for i in np.flatnonzero(short):
            reasons[i] = f"the length {target[i]:.9g} m is shorter than the chord {states.length[i]:.9g} m"
        valid &= ~short
    solved = _solve_levels(problem, start, np.flatnonzero(valid), rtol * force_scale, reasons)
    return _result(states, environment, load, problem, solved, reference, reasons, rtol)


def _targets(
    spec: TetherSpec, tension: ArrayLike | None, length: ArrayLike | None, m: int
) -> tuple[bool, NDArray[np.float64]]:
    """Whether the tension is given (else the length), and its value per state."""
    if tension is not None and length is not None:
        raise ValueError("give tension or length, not both")
    if tension is None and length is None:
        tension, length = spec.tension, spec.length
    given = tension if tension is not None else length
    if given is None:
        raise ValueError("the tether has neither a tension nor a length")
    values = np.broadcast_to(np.asarray(given, dtype=float), (m,)).copy()
    return tension is not None, values


def initial_problem(
    states: SegmentStates, load: TetherLoad, tension_mode: bool, target: NDArray[np.float64]
) -> tuple[Problem, Iterate]:
    """The problem on the default mesh and Newton's start (:func:`straight_start`)."""
    edges = np.repeat(panel_edges()[None, :], len(states), axis=0)
    upper = states.upper_position
    start, tension = straight_start(load, edges, upper, tension_mode, target)
    problem = Problem(load, edges, upper, target, tension_mode, states.length.copy(), tension)
    return problem, start


def straight_start(
    load: TetherLoad,
    edges: NDArray[np.float64],
    upper: NDArray[np.float64],
    tension_mode: bool,
    target: NDArray[np.float64],
) -> tuple[Iterate, NDArray[np.float64]]:
    """Newton's start and the tension at the upper node it assumes [N]: the loads of the straight
    chord integrated from the upper node's tension (in length mode a tension from the taut-string
    relation ``L_t - c = w^2 c^3 / (24 H^2)``, ``w`` the load normal to the chord per unit length),
    the shape that tension gives, its end moved onto ``q_u`` along the chord."""
    lower = load.lower_position
    chord_vector = upper - lower
    chord = np.linalg.norm(chord_vector, axis=-1)
    unit = chord_vector / chord[:, None]
    sigma = edges
    line = lower[:, None, :] + sigma[..., None] * chord_vector[:, None, :]
    f = load.total(line, np.broadcast_to(unit[:, None, :], line.shape), sigma)
    pieces = 0.5 * (f[:, 1:] + f[:, :-1]) * np.diff(edges, axis=1)[..., None]
    above = np.concatenate([np.cumsum(pieces[:, ::-1], axis=1)[:, ::-1], np.zeros_like(f[:, :1])], axis=1)
    if tension_mode:
        tension, length = target, chord
    else:
        length = target
        total = above[:, 0]
        w = np.linalg.norm(total - np.einsum("mk,mk->m", total, unit)[:, None] * unit, axis=-1)
        extra = np.maximum(length - chord, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            taut = np.where(extra > 0.0, w * chord**1.5 / np.sqrt(24.0 * extra), 1e3 * w * chord)
        tension = np.maximum(np.nan_to_num(taut, nan=1.0, posinf=1e9), 1e-3 * w * chord + 1e-6)
    tensions = tension[:, None, None] * unit[:, None, :] + length[:, None, None] * above
    with np.errstate(invalid="ignore", divide="ignore"):
        t = tensions / np.linalg.norm(tensions, axis=-1, keepdims=True)
    t = np.where(np.isfinite(t), t, unit[:, None, :])
    steps = 0.5 * (t[:, 1:] + t[:, :-1]) * np.diff(edges, axis=1)[..., None]
    walked = np.concatenate([np.zeros_like(t[:, :1]), np.cumsum(steps, axis=1)], 1)
    r = lower[:, None, :] + length[:, None, None] * walked
    r += sigma[..., None] * (upper - r[:, -1])[:, None, :]
    if tension_mode:
        length = np.maximum(np.linalg.norm(np.diff(r, axis=1), axis=-1).sum(axis=1), chord)
    starts = np.concatenate([r[:, :-1], tensions[:, :-1]], axis=-1)
    starts[:, 0, :3] = lower
    return Iterate(starts, np.asarray(length, dtype=float).copy()), np.asarray(tension, dtype=float).copy()


@dataclass
class _Solved:
    """The shapes as solved: the iterate, the final steps per panel, forces, estimate, status."""

    iterate: Iterate
    steps: NDArray[np.int64]
    upper: NDArray[np.float64]
    lower: NDArray[np.float64]
    estimate: NDArray[np.float64]
    converged: NDArray[np.bool_]
    end: NDArray[np.float64]

    def boundaries(self, problem: Problem) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``sigma`` (M, P + 1) and ``Y`` (M, P + 1, 6) at the panel boundaries of the solution
        (the panels' starts and the end ``(r(1), T(1))`` of the last level)."""
        return problem.edges, np.concatenate([self.iterate.starts, self.end[:, None, :]], axis=1)


def _solve_levels(
    problem: Problem,
    start: Iterate,
    active: NDArray[np.intp],
    tolerance: NDArray[np.float64],
    reasons: list[str],
) -> _Solved:
    """Newton at each level of :data:`LEVELS` for the states still open; an estimate from two."""
    m = start.starts.shape[0]
    nan3 = np.full((m, 3), np.nan)
    solved = _Solved(
        start,
        np.zeros(m, dtype=np.int64),
        nan3.copy(),
        nan3.copy(),
        np.full(m, np.inf),
        np.zeros(m, dtype=bool),
        np.full((m, 6), np.nan),
    )
    store = Jacobian.empty(m, problem.edges.shape[1] - 1)
    for level, steps in enumerate(LEVELS):
        if active.size == 0:
            break
        sub = start.take(active)
        sub, ok, ends, jacobian = solve_level(problem.take(active), sub, steps, jacobian=store.take(active))
        if level == 0 and not ok.all():
            retry = np.flatnonzero(~ok)
            reach = _continuation if problem.tension_mode else _length_through_tension
            again, ok_again, ends_again, reached = reach(problem.take(active[retry]), sub.take(retry))
            sub.put(retry, again)
            ok[retry], ends[retry] = ok_again, ends_again
            jacobian.valid[retry] = False
            for i, last in zip(active[retry][~ok_again], reached[~ok_again], strict=True):
                reasons[i] = _not_reached(problem, i, last)
        if level == 0:
            _align(problem, active, (sub, ok, ends, jacobian), steps)
            _refuse_below_ground(problem.take(active), (sub, ends), ok, reasons, active)
        start.put(active, sub)
        store.put(active, jacobian)
        upper, lower = -ends[:, -1, 3:], sub.starts[:, 0, 3:].copy()
        if level > 0:
            change = np.fmax(
                np.linalg.norm(upper - solved.upper[active], axis=-1),
                np.linalg.norm(lower - solved.lower[active], axis=-1),
            )
            # at least the round-off (one rounding of |T| per step along the chain of panels)
            # and what Newton's residual leaves (10 times the residual reached, on the tension
            # scale), amplified in length mode by how taut the tether
            # is: there T ~ (L_t - c)^(-1/2), so a position error dr moves T by T dr / (2 (L_t - c))
            chain = (problem.edges.shape[1] - 1) * steps * np.finfo(float).eps
            left = 10.0 * sub.residual * _amplification(problem.take(active))
            rounding = np.fmax(chain, left) * np.fmax(
                np.linalg.norm(upper, axis=-1), np.linalg.norm(lower, axis=-1)
            )
            solved.estimate[active] = np.where(ok, np.fmax(change, rounding), np.inf)
        solved.upper[active], solved.lower[active], solved.steps[active] = upper, lower, steps
        solved.end[active] = ends[:, -1]
        finished = ok & (solved.estimate[active] <= tolerance[active])
        solved.converged[active[finished]] = True
        for i in active[~ok]:
            reasons[i] = reasons[i] or f"Newton's method did not converge at {steps} steps per panel"
        active = active[ok & ~finished]
    for i in active:
        reasons[i] = (
            f"the estimate {solved.estimate[i]:.2e} N stays above the tolerance {tolerance[i]:.2e} N"
            f" at {LEVELS[-1]} steps per panel"
        )
    return solved


#: First step of the continuation, as a fraction of the way from the taut shape [-]; a step
#: that fails is cut by 4, one that succeeds grows by half; it gives up below :data:`SMALLEST_STEP`.
FIRST_STEP = 0.125
SMALLEST_STEP = 1e-3
#: Tries of the continuation per state, and Newton iterations per try (from the last shape,
#: Newton converges in a few or the step is too long).
MAX_TRIES = 40
CONTINUATION_NEWTON = 8


def _continuation(
    problem: Problem, start: Iterate
) -> tuple[Iterate, NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Shapes of given tension Newton did not reach from the straight start, reached through
    taut ones: from ``T_safe = max(T_u, 4 |F_straight|)`` (``F_straight`` the straight chord's
    total load) down to ``T_u`` geometrically, each shape from the last solved, at one step per
    panel, the step adapted (:data:`FIRST_STEP`). (Length mode: :func:`_length_through_tension`.)
    Returns the shapes, whether each was reached, the panels' ends, and the last target solved
    on the way (NaN if none).
    """
    m = start.starts.shape[0]
    target = problem.target.copy()
    load = np.linalg.norm(start.starts[:, 0, 3:] - start.starts[:, -1, 3:], axis=-1)
    safe = np.maximum(target, 4.0 * load + 1e-9 * target)

    def along(i: NDArray[np.intp], fraction: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(safe[i] * (target[i] / safe[i]) ** fraction)

    reached = np.full(m, np.nan)
    done, step = np.full(m, -1.0), np.full(m, FIRST_STEP)  # -1: the safe shape not solved yet
    shapes, _ = straight_start(problem.load, problem.edges, problem.upper, True, safe)
    ends = np.zeros_like(start.starts)
    alive = np.arange(m)
    for _ in range(MAX_TRIES):
        if alive.size == 0:
            break
        trying = np.where(done[alive] < 0.0, 0.0, np.minimum(done[alive] + step[alive], 1.0))
        sub = problem.take(alive)
        sub.target = along(alive, trying)
        trial, good, trial_ends, _ = solve_level(sub, shapes.take(alive), LEVELS[0], CONTINUATION_NEWTON)
        won = alive[good]
        shapes.put(won, trial.take(np.flatnonzero(good)))
        ends[won] = trial_ends[good]
        done[won], reached[won] = trying[good], sub.target[good]
        step[won] *= 1.5
        step[alive[~good]] *= 0.25
        alive = alive[(done[alive] < 1.0) & (step[alive] >= SMALLEST_STEP)]
    ok = done >= 1.0
    return shapes, ok, ends, reached


#: Secant steps of a length-mode shape found through shapes of given tension.
LENGTH_SECANTS = 40


def _length_through_tension(
    problem: Problem, start: Iterate
) -> tuple[Iterate, NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Length-mode shapes Newton did not reach from the straight start (a taut tether: the
    tension hangs on millimetres of slack), found through shapes of given tension.

    The tension at the upper node is adjusted by the secant method on ``log T`` against
    ``log(L_t - c)`` (a taut tether's excess goes like ``T^-2``, the first step's slope), each
    shape of given tension from the last (:func:`_continuation` where Newton does not reach the
    first), until the excess is the one asked for to 1e-12 of itself; then length-mode Newton
    from that shape. Returns as :func:`_continuation` does (``reached``: the length of the last
    shape solved).
    """
    m = start.starts.shape[0]
    chord, wanted = problem.position_scale, np.log(problem.target - problem.position_scale)
    given = Problem(
        problem.load,
        problem.edges,
        problem.upper,
        problem.tension_scale.copy(),
        True,
        chord,
        problem.tension_scale.copy(),
    )
    shapes, _ = straight_start(given.load, given.edges, given.upper, True, given.target)
    shapes, ok, _, _ = solve_level(given, shapes, LEVELS[0])
    if not ok.all():
        retry = np.flatnonzero(~ok)
        again, ok[retry], _, _ = _continuation(given.take(retry), shapes.take(retry))
        shapes.put(retry, again)
    reached = np.where(ok, shapes.length, np.nan)
    log_t, log_e = np.log(given.target), np.log(np.maximum(shapes.length - chord, 1e-300))
    slope = np.full(m, -2.0)
    alive = np.flatnonzero(ok)
    for _ in range(LENGTH_SECANTS):
        alive = alive[np.abs(log_e[alive] - wanted[alive]) > 1e-12]
        if alive.size == 0:
            break
        step = np.clip(-(log_e[alive] - wanted[alive]) / slope[alive], -np.log(4.0), np.log(4.0))
        trial = given.take(alive)
        trial.target = np.exp(log_t[alive] + step)
        moved, good, _, _ = solve_level(trial, shapes.take(alive), LEVELS[0])
        new_e = np.log(np.maximum(moved.length - chord[alive], 1e-300))
        with np.errstate(all="ignore"):
            secant = (new_e - log_e[alive]) / step
        won = alive[good]
        slope[won] = np.where(np.isfinite(secant[good]) & (secant[good] < -0.05), secant[good], slope[won])
        shapes.put(won, moved.take(np.flatnonzero(good)))
        log_t[won], log_e[won], reached[won] = np.log(trial.target[good]), new_e[good], moved.length[good]
        alive = won
    close = np.flatnonzero(ok & (np.abs(log_e - wanted) <= 1e-9))
    final, done, ends, _ = solve_level(problem.take(close), shapes.take(close), LEVELS[0])
    result_ok = np.zeros(m, dtype=bool)
    result_ok[close] = done
    all_ends = np.zeros_like(start.starts)
    all_ends[close] = ends
    shapes.put(close, final)
    return shapes, result_ok, all_ends, reached


#: Passes of kink alignment (each: find the kinks on the shape, move boundaries, solve again).
ALIGN_PASSES = 3


def _align(
    problem: Problem,
    active: NDArray[np.intp],
    level: tuple[Iterate, NDArray[np.bool_], NDArray[np.float64], Jacobian],
    steps: int,
) -> None:
    """Panel boundaries moved onto the kinks of the shapes solved (``level``: the shapes, whether
    solved, their panels' ends and Jacobians, of the states ``active``, all updated in place, as
    ``problem.edges``), and the shapes solved again; :data:`ALIGN_PASSES` times or until no
    boundary moves. The Jacobians are kept (a chord method) while Newton converges fast."""
    solved, ok, ends, jacobian = level
    for _ in range(ALIGN_PASSES):
        good = np.flatnonzero(ok)
        if good.size == 0:
            return
        sub_problem, sub_it = problem.take(active[good]), solved.take(good)
        moved = align_kinks(sub_problem, sub_it, boundary_samples(sub_problem, sub_it, ends[good]))
        if moved.size == 0:
            return
        problem.edges[active[good]] = sub_problem.edges
        again, ok_again, ends_again, jac_again = solve_level(
            sub_problem.take(moved), sub_it.take(moved), steps, jacobian=jacobian.take(good[moved])
        )
        jacobian.put(good[moved], jac_again)
        solved.put(good[moved], again)
        ok[good[moved]] = ok_again
        ends[good[moved]] = ends_again


def _amplification(problem: Problem) -> NDArray[np.float64]:
    """How much a relative position error moves the tension, relative (M,) [-]: 1 when the
    tension is given; ``max(1, c / (2 (L_t - c)))`` when the length is (``T ~ (L_t - c)^(-1/2)``)."""
    if problem.tension_mode:
        return np.ones(problem.target.shape)
    chord = problem.position_scale
    excess = np.maximum(problem.target - chord, 1e-300)
    return np.asarray(np.maximum(1.0, chord / (2.0 * excess)))


def _ground_message(lowest: float) -> str:
    return (
        f"the shape goes below the ground (to z = {lowest:.3g} m): the tether would lie on it,"
        " where no quasi-static shape in the air holds"
    )


def _lowest(problem: Problem, it: Iterate, ends: NDArray[np.float64]) -> NDArray[np.float64]:
    """The lowest height of each shape [m] (M,) at its panel boundaries (the result's own samples
    are checked again, finer)."""
    _, y = boundary_samples(problem, it, ends)
    return np.asarray(y[..., 2].min(axis=1))


def _ground(problem: Problem) -> NDArray[np.float64]:
    """The height a shape must stay above [m] (M,): ``min(0, z_l, z_u)`` less ``1e-9`` of the chord."""
    lower, upper = problem.load.lower_position[:, 2], problem.upper[:, 2]
    return np.asarray(np.minimum(0.0, np.minimum(lower, upper)) - 1e-9 * problem.position_scale)


def _refuse_below_ground(
    problem: Problem,
    solved: tuple[Iterate, NDArray[np.float64]],
    ok: NDArray[np.bool_],
    reasons: list[str],
    states: NDArray[np.intp],
) -> None:
    """Mark (in ``ok`` and ``reasons``) the solved shapes (and their panels' ends) that go below
    the ground."""
    lowest = _lowest(problem, *solved)
    below = ok & (lowest < _ground(problem))
    for j in np.flatnonzero(below):
        reasons[states[j]] = _ground_message(float(lowest[j]))
    ok &= ~below


def _not_reached(problem: Problem, i: int, last: float) -> str:
    """Why state ``i`` has no shape: the target, and how near the continuation came."""
    if problem.tension_mode:
        near = "" if np.isnan(last) else f"; the lowest tension solved on the way was {last:.4g} N"
        return (
            f"no shape found with {problem.target[i]:.4g} N at the upper node (below some tension no"
            f" shape holds: the drag grows as the tether bellies){near}"
        )
    excess = problem.target[i] - problem.position_scale[i]
    near = "" if np.isnan(last) else f"; the longest solved on the way was {last:.9g} m"
    return (
        f"no shape found with the length {problem.target[i]:.12g} m ({excess:.3g} m more than the"
        f" chord: a tether this taut or this slack may hold no shape){near}"
    )


def _straight(
    states: SegmentStates, load: TetherLoad, reference: ReferenceResult, length: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The straight segment's node forces [N]: the reference drag of the chord plus the weight
    and centrifugal load of the mass ``mu L_t`` spread along it, split by the equivalent rule."""
    axis = states.axis
    mass = load.mass * length
    weight = np.zeros_like(axis)
    weight[:, 2] = -mass * load.gravity
    spin = -mass[:, None] * np.cross(load.omega, np.cross(load.omega, axis))  # times int sigma^k
    total = reference.load.total + weight + 0.5 * spin
    first = reference.load.first_moment + 0.5 * weight + spin / 3.0
    upper, lower = equivalent_split(SegmentLoad(total, first), axis)
    return np.asarray(upper), np.asarray(lower)


def _result(
    states: SegmentStates,
    environment: Environment,
    load: TetherLoad,
    problem: Problem,
    solved: _Solved,
    reference: ReferenceResult,
    reasons: list[str],
    rtol: float,
) -> FlexibleResult:
    """The :class:`FlexibleResult` of the solved shapes: samples, sag, the straight comparison."""
    m = len(states)
    it = solved.iterate
    raw = solved.boundaries(problem)
    sag = largest_distance(problem, it, raw)
    arc = raw[0] * it.length[:, None]
    positions, tensions = raw[1][..., :3], np.linalg.norm(raw[1][..., 3:], axis=-1)
    lowest = np.where(solved.converged, positions[..., 2].min(axis=1), np.inf)
    below = lowest < _ground(problem)
    for i in np.flatnonzero(below):
        reasons[i] = _ground_message(float(lowest[i]))
    converged = solved.converged & ~below
    drag_scale = np.linalg.norm(reference.load.total, axis=-1)
    length = np.where(converged, solved.iterate.length, np.nan)
    straight_upper, straight_lower = _straight(states, load, reference, length)

    def masked(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.where(converged.reshape((m,) + (1,) * (x.ndim - 1)), x, np.nan)

    upper, lower = masked(solved.upper), masked(solved.lower)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative_to_drag = np.where(drag_scale > 0.0, 1.0 / drag_scale, np.nan)
    return FlexibleResult(
        upper=upper,
        lower=lower,
        upper_perp=normal_to_chord(upper, states.axis),
        lower_perp=normal_to_chord(lower, states.axis),
        tension_upper=np.linalg.norm(upper, axis=-1),
        tension_lower=np.linalg.norm(lower, axis=-1),
        length=length,
        sag=masked(sag),
        straight_upper=straight_upper,
        straight_lower=straight_lower,
        straight_error_upper=np.linalg.norm(normal_to_chord(upper - straight_upper, states.axis), axis=-1)
        * relative_to_drag,
        straight_error_lower=np.linalg.norm(normal_to_chord(lower - straight_lower, states.axis), axis=-1)
        * relative_to_drag,
        drag_scale=drag_scale,
        estimate=masked(solved.estimate * relative_to_drag),
        converged=converged,
        reason=tuple(reasons),
        arc=masked(arc),
        positions=masked(positions),
        tensions=masked(tensions),
        tolerance=rtol,
    )

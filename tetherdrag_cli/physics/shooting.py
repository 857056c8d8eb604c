"""Multiple shooting for the flexible tether's boundary-value problem, vectorised over states.

The unknowns of a state are the tension vector at the lower node ``T(0)``, the states
``Y_i = (r, T)`` at the starts of panels ``1..P-1`` and, when the tension at the upper node is
given, the length ``L_t``. With ``sigma = s / L_t`` in [0, 1] the equations are

    dY/dsigma = L_t (t, -f(r, t, sigma)),   t = T / |T|,

integrated across each panel by explicit Runge-Kutta steps (Dormand and Prince's 8th-order
method, the coefficients of ``scipy.integrate.DOP853``), all panels of all states in one call of
the loads per stage. Newton's method closes each panel's end onto the next panel's start,
``r(1) = q_u`` and, in tension mode, ``|T(1)| = T_u``; its Jacobian comes from forward
differences of each panel's end (the 6 + 1 perturbed starts integrated in the same call), and
the block-bidiagonal system is condensed onto ``(T(0), L_t)`` panel by panel.

Panels: geometric towards the lower node (ratio :data:`GRADING`, from :data:`SMALLEST` of the
length), where a power-law wind at the ground makes the load go like ``s^(2 alpha)``, then equal
panels. A finer resolution takes more steps in the same panels, so a solved level is the next
level's starting point (one or two Newton iterations).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .tether import TetherLoad

#: Equal panels of the mesh (besides the geometric ones at the lower node).
UNIFORM_PANELS = 24
#: Ratio of neighbouring panels of the geometric part; its panels are ``(GRADING - 1) sigma`` long.
GRADING = 1.3
#: The smallest panel, at the lower node, as a fraction of the length.
SMALLEST = 1e-9
#: Steps per panel of the successive resolutions.
LEVELS = (1, 2, 4, 8, 16)
#: Newton iterations allowed per level.
MAX_NEWTON = 15
#: Scaled residual at which Newton stops (positions on the chord, tensions on the tension scale).
RESIDUAL_TOLERANCE = 1e-13
#: In length mode the tension moves by ``T dr / (2 (L_t - c))`` with a position error ``dr``: a
#: taut tether needs positions closed to round-off, so Newton goes on until it stalls there.
LENGTH_RESIDUAL_TOLERANCE = 1e-15
#: A residual below which a step that does not reduce it is taken as round-off (Newton stops).
ROUND_OFF_RESIDUAL = 1e-12
#: Newton may stall at round-off above RESIDUAL_TOLERANCE (a very taut tether in length mode);
#: a residual it cannot reduce is accepted up to this, and the estimate includes what it leaves.
STALL_TOLERANCE = 1e-10
#: Relative forward-difference step of the Jacobian.
DIFFERENCE_STEP = 1e-7
#: Below this many points per load evaluation (states x panels x 8) a fresh Jacobian costs
#: about what the nominal ends alone do (numpy's cost per call, not per point): then every
#: iteration is a full Newton step, and the Jacobian is kept only for larger batches.
FRESH_POINTS = 20_000
#: Halvings of a Newton step before it is taken as it is.
MAX_HALVINGS = 8


def panel_edges(
    uniform: int | None = None, grading: float | None = None, smallest: float | None = None
) -> NDArray[np.float64]:
    """Panel boundaries in ``sigma`` [-]: 0, then geometric from ``smallest`` while a panel is
    shorter than ``1/uniform``, then about ``uniform`` equal panels to 1 (defaults
    :data:`UNIFORM_PANELS`, :data:`GRADING`, :data:`SMALLEST`).

    Examples
    --------
    >>> edges = panel_edges(4, 2.0, 1e-3)
    >>> float(edges[0]), float(edges[-1]), bool(np.all(np.diff(edges) > 0))
    (0.0, 1.0, True)
    """
    uniform = UNIFORM_PANELS if uniform is None else uniform
    grading = GRADING if grading is None else grading
    width = 1.0 / uniform
    edges = [0.0, SMALLEST if smallest is None else smallest]
    while (grading - 1.0) * edges[-1] < width:
        edges.append(edges[-1] * grading)
    start = edges[-1]
    count = max(1, int(np.ceil((1.0 - start) / width)))
    tail = start + (1.0 - start) * np.arange(1, count + 1) / count
    return np.concatenate([np.asarray(edges), tail])


def _tableau() -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Dormand and Prince's 8th-order coefficients ``A``, ``B``, ``C`` (12 stages)."""
    from scipy.integrate import DOP853

    stages = DOP853.n_stages
    return (
        np.asarray(DOP853.A[:stages, :stages], dtype=float),
        np.asarray(DOP853.B, dtype=float),
        np.asarray(DOP853.C[:stages], dtype=float),
    )


@dataclass
class Problem:
    """The boundary-value problem of ``M`` states on one mesh.

    Parameters
    ----------
    load : TetherLoad
        The loads per unit length.
    edges : ndarray, shape (M, P + 1)
        Panel boundaries in ``sigma`` of each state [-] (the same count for all).
    upper : ndarray, shape (M, 3)
        ``q_u`` [m].
    target : ndarray, shape (M,)
        The tension at the upper node [N] (tension mode) or the length [m] (length mode).
    tension_mode : bool
        Whether ``L_t`` is an unknown.
    position_scale, tension_scale : ndarray, shape (M,)
        Scales of the residuals [m], [N].
    """

    load: TetherLoad
    edges: NDArray[np.float64]
    upper: NDArray[np.float64]
    target: NDArray[np.float64]
    tension_mode: bool
    position_scale: NDArray[np.float64]
    tension_scale: NDArray[np.float64]
    tableau: tuple[NDArray[np.float64], ...] = field(default_factory=_tableau)

    def take(self, index: NDArray[np.intp]) -> Problem:
        """The problem of the states ``index``."""
        return Problem(
            self.load.take(index),
            self.edges[index],
            self.upper[index],
            self.target[index],
            self.tension_mode,
            self.position_scale[index],
            self.tension_scale[index],
            self.tableau,
        )

    def rhs(
        self, sigma: NDArray[np.float64], y: NDArray[np.float64], length: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``dY/dsigma`` for ``y`` (M, P, B, 6) at ``sigma`` (M, P) with lengths (M, B) [m]."""
        m, p, b, _ = y.shape
        tension = y[..., 3:]
        magnitude = np.sqrt(np.einsum("...k,...k->...", tension, tension))
        t = tension / magnitude[..., None]  # |T| = 0 gives NaN, and Newton fails there
        s = np.broadcast_to(sigma[:, :, None], (m, p, b)).reshape(m, p * b)
        f = self.load.total(y[..., :3].reshape(m, p * b, 3), t.reshape(m, p * b, 3), s).reshape(m, p, b, 3)
        scale = length[:, None, :, None]
        return np.concatenate([scale * t, -scale * f], axis=-1)

    def step(
        self,
        y: NDArray[np.float64],
        length: NDArray[np.float64],
        sigma: NDArray[np.float64],
        h: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """One Runge-Kutta step of widths ``h`` (M, P) from ``sigma`` (M, P) for ``y`` (M, P, B, 6)."""
        a, b, c = self.tableau
        hb = h[:, :, None, None]
        k: list[NDArray[np.float64]] = []
        for j in range(len(b)):
            stage = y
            for i, k_i in enumerate(k):
                if a[j, i] != 0.0:
                    stage = stage + (hb * a[j, i]) * k_i
            k.append(self.rhs(sigma + c[j] * h, stage, length))
        increment = sum(b[j] * k[j] for j in range(len(b)) if b[j] != 0.0)
        return np.asarray(y + hb * increment)

    def ends(self, y0: NDArray[np.float64], length: NDArray[np.float64], steps: int) -> NDArray[np.float64]:
        """Each panel's end from its start ``y0`` (M, P, B, 6), lengths (M, B) [m], ``steps`` steps."""
        starts, widths = self.edges[:, :-1], np.diff(self.edges, axis=1)
        h = widths / steps
        y = y0
        for k in range(steps):
            y = self.step(y, length, starts + k * h, h)
        return y

    def residuals(
        self, starts: NDArray[np.float64], length: NDArray[np.float64], ends: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The scaled residuals (M, 6 (P - 1) + 4): continuity of every panel, ``r(1) - q_u`` and
        (tension mode) ``|T(1)| - T_u`` (zero in length mode)."""
        m = starts.shape[0]
        scale = np.concatenate(
            [np.repeat(self.position_scale[:, None], 3, 1), np.repeat(self.tension_scale[:, None], 3, 1)], 1
        )
        gaps = (ends[:, :-1] - starts[:, 1:]) / scale[:, None, :]
        end_r = (ends[:, -1, :3] - self.upper) / self.position_scale[:, None]
        if self.tension_mode:
            end_t = (np.linalg.norm(ends[:, -1, 3:], axis=-1) - self.target) / self.tension_scale
        else:
            end_t = np.zeros(m)
        return np.concatenate([gaps.reshape(m, 6 * gaps.shape[1]), end_r, end_t[:, None]], axis=1)


@dataclass
class Iterate:
    """Newton's unknowns: panel starts ``Y_i`` (M, P, 6), ``Y_0 = (q_l, T(0))``, lengths (M,) [m],
    and the largest scaled residual each state last had (M,) [-] (infinite before a solve)."""

    starts: NDArray[np.float64]
    length: NDArray[np.float64]
    residual: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        if self.residual.shape != self.length.shape:
            self.residual = np.full(self.length.shape, np.inf)

    def take(self, index: NDArray[np.intp]) -> Iterate:
        return Iterate(self.starts[index].copy(), self.length[index].copy(), self.residual[index].copy())

    def put(self, index: NDArray[np.intp], other: Iterate) -> None:
        self.starts[index] = other.starts
        self.length[index] = other.length
        self.residual[index] = other.residual


def _perturbed(
    problem: Problem, it: Iterate
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Starts (M, P, B, 6) and lengths (M, B) of the nominal and perturbed members, and the
    perturbations (M, 7): 6 components of ``Y`` and the length."""
    m, p, _ = it.starts.shape
    delta = DIFFERENCE_STEP * np.concatenate(
        [
            np.repeat(problem.position_scale[:, None], 3, 1),
            np.repeat(problem.tension_scale[:, None], 3, 1),
            problem.position_scale[:, None],
        ],
        axis=1,
    )
    members = 8 if problem.tension_mode else 7
    y = np.repeat(it.starts[:, :, None, :], members, axis=2)
    for k in range(6):
        y[:, :, k + 1, k] += delta[:, None, k]
    length = np.repeat(it.length[:, None], members, axis=1)
    if problem.tension_mode:
        length[:, 7] += delta[:, 6]
    return y, length, delta


@dataclass
class Jacobian:
    """Each panel's end differentiated by its start (M, P, 6, 6) and by the length (M, P, 6),
    kept between Newton iterations and levels (a chord method while the residual falls fast);
    ``valid`` (M,) where they are set."""

    start: NDArray[np.float64]
    length: NDArray[np.float64]
    valid: NDArray[np.bool_]

    @classmethod
    def empty(cls, m: int, p: int) -> Jacobian:
        return cls(np.zeros((m, p, 6, 6)), np.zeros((m, p, 6)), np.zeros(m, dtype=bool))

    def take(self, index: NDArray[np.intp]) -> Jacobian:
        return Jacobian(self.start[index], self.length[index], self.valid[index])

    def put(self, index: NDArray[np.intp], other: Jacobian) -> None:
        self.start[index], self.length[index], self.valid[index] = other.start, other.length, other.valid


def _differences(
    problem: Problem, all_ends: NDArray[np.float64], delta: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The Jacobian's blocks from the members' ends (M, P, B, 6) by forward differences."""
    ends = all_ends[:, :, 0]
    jac = np.swapaxes((all_ends[:, :, 1:7] - ends[:, :, None]) / delta[:, None, :6, None], -1, -2)
    by_length = (
        (all_ends[:, :, 7] - ends) / delta[:, None, 6:7] if problem.tension_mode else np.zeros_like(ends)
    )
    return np.asarray(jac), np.asarray(by_length)


def _newton_step(
    problem: Problem,
    it: Iterate,
    ends: NDArray[np.float64],
    jac: NDArray[np.float64],
    by_length: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Newton's step of the starts (M, P, 6) and the lengths (M,) from the panels' ends
    (M, P, 6) and the Jacobian's blocks, condensed onto ``(T(0), L_t)``."""
    m, p, _ = ends.shape
    a = np.zeros((m, 6, 3))
    a[:, 3:, :] = np.eye(3)
    b = np.zeros((m, 6))
    c = np.zeros((m, 6))
    history = []
    for i in range(p):
        history.append((a, b, c))
        g = jac[:, i]
        gap = ends[:, i] - (it.starts[:, i + 1] if i + 1 < p else 0.0)
        a = g @ a
        b = np.einsum("mij,mj->mi", g, b) + by_length[:, i]
        c = np.einsum("mij,mj->mi", g, c) + gap
    # the end: r(1) = q_u (3 rows) and, in tension mode, n . T(1) = T_u + n . T_e - |T_e|
    size = 4 if problem.tension_mode else 3
    matrix = np.zeros((m, size, size))
    rhs = np.zeros((m, size))
    matrix[:, :3, :3] = a[:, :3, :]
    rhs[:, :3] = problem.upper - c[:, :3]
    if problem.tension_mode:
        t_end = ends[:, -1, 3:]
        norm = np.linalg.norm(t_end, axis=-1)
        n = t_end / norm[:, None]
        matrix[:, :3, 3] = b[:, :3]
        matrix[:, 3, :3] = np.einsum("mk,mkj->mj", n, a[:, 3:, :])
        matrix[:, 3, 3] = np.einsum("mk,mk->m", n, b[:, 3:])
        rhs[:, 3] = problem.target - norm - np.einsum("mk,mk->m", n, c[:, 3:] - t_end)
    solution = _solve_each(matrix, rhs)
    d_t0 = solution[:, :3]
    d_length = solution[:, 3] if problem.tension_mode else np.zeros(m)
    steps = np.stack(
        [np.einsum("mij,mj->mi", ai, d_t0) + bi * d_length[:, None] + ci for ai, bi, ci in history], axis=1
    )
    return np.asarray(steps, dtype=float), np.asarray(d_length, dtype=float)


def _solve_each(matrix: NDArray[np.float64], rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """``matrix x = rhs`` for every state; NaN for a state whose matrix is singular (one singular
    matrix makes numpy's batched solve fail for all)."""
    try:
        return np.asarray(np.linalg.solve(matrix, rhs[..., None])[..., 0])
    except np.linalg.LinAlgError:
        solution = np.full(rhs.shape, np.nan)
        for i in range(rhs.shape[0]):
            try:
                solution[i] = np.linalg.solve(matrix[i], rhs[i])
            except np.linalg.LinAlgError:
                pass
        return solution


def solve_level(
    problem: Problem,
    it: Iterate,
    steps: int,
    iterations: int = MAX_NEWTON,
    jacobian: Jacobian | None = None,
) -> tuple[Iterate, NDArray[np.bool_], NDArray[np.float64], Jacobian]:
    """Newton's method at ``steps`` steps per panel from ``it``: the solution, whether each state
    met :data:`RESIDUAL_TOLERANCE` within ``iterations`` Newton steps (halvings besides), the
    panels' ends (M, P, 6) at the solution, and the last Jacobian.

    An iteration integrates the nominal starts (their ends give the residual of the step just
    taken) and, where a fresh Jacobian is needed, the 6 + 1 perturbed starts with them in one
    call. A Jacobian is kept (``jacobian``, from an earlier level or iteration) while each step
    cuts the residual's norm tenfold. A step that does not reduce the norm is halved (back along
    it), at most :data:`MAX_HALVINGS` times; then Newton has failed for that state.
    """
    m, p, _ = it.starts.shape
    converged = np.zeros(m, dtype=bool)
    ends = np.zeros_like(it.starts)
    kept = Jacobian.empty(m, p) if jacobian is None else jacobian
    before = np.full(m, np.inf)
    factor = np.ones(m)
    last = (np.zeros_like(it.starts), np.zeros(m))
    live = np.arange(m)
    it.residual[:] = np.inf
    tolerance = RESIDUAL_TOLERANCE if problem.tension_mode else LENGTH_RESIDUAL_TOLERANCE
    for _ in range(iterations + MAX_HALVINGS):
        if live.size == 0:
            break
        _integrate_live(problem, it, steps, live, kept, ends)
        res = problem.take(live).residuals(it.starts[live], it.length[live], ends[live])
        norm = np.linalg.norm(res, axis=1)
        worst = np.max(np.abs(res), axis=1)
        finished = worst <= tolerance
        converged[live[finished]] = True
        worse = ~finished & ~(np.isfinite(norm) & (norm < (1.0 - 1e-4 * factor[live]) * before[live]))
        it.residual[live[~worse]] = worst[~worse]  # a worse point is stepped back from: not kept
        back = live[worse]
        factor[back] *= 0.5
        it.starts[back] -= factor[back, None, None] * last[0][back]
        it.length[back] -= factor[back] * last[1][back]
        kept.valid[back] = False
        # a step that does not help from a residual already near round-off: round-off, stop there
        stuck = worse & ((factor[live] < 0.5**MAX_HALVINGS) | (it.residual[live] <= ROUND_OFF_RESIDUAL))
        ahead = live[~finished & ~worse]
        if ahead.size:
            slow = norm[~finished & ~worse] > 0.1 * before[ahead]
            d_starts, d_length = _newton_step(
                problem.take(ahead), it.take(ahead), ends[ahead], kept.start[ahead], kept.length[ahead]
            )
            kept.valid[ahead[slow]] = False
            before[ahead], factor[ahead] = norm[~finished & ~worse], 1.0
            last[0][ahead], last[1][ahead] = d_starts, d_length
            it.starts[ahead] += d_starts
            it.length[ahead] += d_length
        live = live[~finished & ~stuck]
    # Newton stalled at round-off (a very taut tether in length mode: the residual no step
    # reduces, far below what matters): taken, its residual kept for the estimate
    converged |= it.residual <= STALL_TOLERANCE
    return it, converged, ends, kept


def _integrate_live(
    problem: Problem,
    it: Iterate,
    steps: int,
    live: NDArray[np.intp],
    kept: Jacobian,
    ends: NDArray[np.float64],
) -> None:
    """The panels' ends of the states ``live`` into ``ends``, and a fresh Jacobian into ``kept``
    for those whose Jacobian is not valid (one call with the perturbed starts)."""
    small = live.size * it.starts.shape[1] * 8 <= FRESH_POINTS
    fresh = live if small else live[~kept.valid[live]]
    if fresh.size:
        sub, current = problem.take(fresh), it.take(fresh)
        y, length, delta = _perturbed(sub, current)
        all_ends = sub.ends(y, length, steps)
        ends[fresh] = all_ends[:, :, 0]
        kept.start[fresh], kept.length[fresh] = _differences(sub, all_ends, delta)
        kept.valid[fresh] = True
    reuse = live[~np.isin(live, fresh)]
    if reuse.size:
        sub = problem.take(reuse)
        ends[reuse] = sub.ends(it.starts[reuse][:, :, None, :], it.length[reuse][:, None], steps)[:, :, 0]

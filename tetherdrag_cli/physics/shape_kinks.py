"""Where the loads along a flexible tether are not smooth, and the panel boundaries moved there.

Explicit Runge-Kutta steps lose their order across a point where the loads have a kink, and
two resolutions then agree by chance as often as by accuracy. The loads of
:class:`~tetherdrag_cli.physics.tether.TetherLoad` have kinks where

- the shape crosses a height where the wind has one (``kink_heights``: a power law's ground, a
  log law's roughness length, the heights of a table);
- the Reynolds number crosses a feature of ``C_D(Re)`` (``feature_reynolds``: a table's points,
  a blend's step centres), when ``C_D`` depends on it;
- the tangent turns through the apparent velocity (``t x u_a`` passes through zero, the kink of
  ``|t x u_a|``; found as a sign change of its component along its largest value's direction).

:func:`align_kinks` finds them on a solved shape (sign changes between the Runge-Kutta samples,
refined by cutting the bracket into parts, each value one Runge-Kutta step from the bracket's
left end) and moves the nearest panel boundary of the state onto each; the panel starts there
are the shape's values. The shape is then solved again on the new panels, and the kinks found
again, so that they lie on boundaries to the accuracy of the shape.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .shooting import Iterate, Problem
from .vectors import cross

#: Passes that cut the bracket of a zero along the shape, and the parts of each cut: the bracket
#: shrinks to ``SUBDIVISIONS^-REFINEMENTS`` of a sample interval before the last secant.
REFINEMENTS = 3
SUBDIVISIONS = 16
#: The same for the sag: two cuts in 32, then the distance's rise to the zero of its slope (the
#: slope falls about linearly over a 1024th of a sample interval: 1e-12 of the sag).
SAG_CUTS = (2, 32)
#: The component of ``t x u_a`` along the reference direction must be at least this part of its
#: magnitude on both sides of a sign change for it to be a kink (not a turn of the cross product
#: out of the plane, where ``|t x u_a|`` stays smooth).
PLANAR = 0.5


def _values(
    problem: Problem, sigma: NDArray[np.float64], y: NDArray[np.float64], direction: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The kink functions (M, S, F) at ``sigma`` (M, S), ``y`` (M, S, 6), whose zeros are kinks,
    and where each may be used (the parallel one only where ``t x u_a`` lies along ``direction``)."""
    load = problem.load
    r = y[..., :3]
    tension = y[..., 3:]
    t = tension / np.linalg.norm(tension, axis=-1, keepdims=True)
    columns = [r[..., 2] - h for h in load.environment.wind.kink_heights]
    usable = [np.ones(sigma.shape, dtype=bool)] * len(columns)
    model = load.environment.drag_coefficient
    features = tuple(getattr(model, "feature_reynolds", ())) if model.needs_reynolds else ()
    if features:
        reynolds = load.reynolds(r, sigma)
        columns += [reynolds - f for f in features]
        usable += [np.ones(sigma.shape, dtype=bool)] * len(features)
    normal = cross(t, load.apparent(r, sigma))
    along = np.einsum("msk,mk->ms", normal, direction)
    columns.append(along)
    usable.append(np.abs(along) >= PLANAR * np.linalg.norm(normal, axis=-1))
    return np.stack(columns, axis=-1), np.stack(usable, axis=-1)


def _direction(problem: Problem, sigma: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per state, the unit direction of ``t x u_a`` where it is largest along the shape."""
    t = y[..., 3:] / np.linalg.norm(y[..., 3:], axis=-1, keepdims=True)
    normal = cross(t, problem.load.apparent(y[..., :3], sigma))
    size = np.linalg.norm(normal, axis=-1)
    best = normal[np.arange(len(size)), np.argmax(np.nan_to_num(size), axis=1)]
    norm = np.linalg.norm(best, axis=-1, keepdims=True)
    return np.where(norm > 0.0, best / np.where(norm > 0.0, norm, 1.0), 0.0)


def _advance(
    problem: Problem,
    states: NDArray[np.intp],
    sigma: NDArray[np.float64],
    y: NDArray[np.float64],
    length: NDArray[np.float64],
    width: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``Y`` (K, 6) one Runge-Kutta step of ``width`` (K,) from ``(sigma, y)`` of states ``states``."""
    sub = problem.take(states)
    end = sub.step(y[:, None, None, :], length[:, None], sigma[:, None], width[:, None])
    return np.asarray(end[:, 0, 0])


def refine_roots(
    problem: Problem,
    it: Iterate,
    samples: tuple[NDArray[np.float64], NDArray[np.float64]],
    brackets: tuple[NDArray[np.intp], NDArray[np.intp]],
    function: Callable[
        [Problem, NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]
    ],
    cuts: tuple[int, int] = (REFINEMENTS, SUBDIVISIONS),
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Zeros of ``function`` along the shapes, each bracketed by two neighbouring samples.

    ``samples`` are ``(sigma (M, S), Y (M, S, 6))``, ``brackets`` the states and the samples
    ``k`` (the zero lies between ``k`` and ``k + 1``); ``function(sub, zeros, sigma, y)`` gives the
    values at ``sigma`` (N,) and ``Y`` (N, 6) for the zeros ``zeros`` (N,) (indices into the
    brackets; ``sub`` the problem of their states).
    ``cuts = (passes, parts)`` (default :data:`REFINEMENTS`, :data:`SUBDIVISIONS`): each pass
    cuts each bracket into ``parts`` (every point one
    Runge-Kutta step from the bracket's left end, all points of all brackets in one call) and
    keep the part where the sign changes; the zero is then the secant's between its ends.
    Returns ``sigma`` (K,) of the zeros, and the last bracket's left end: ``sigma`` (K,) and
    ``Y`` (K, 6) there.
    """
    sigma, y = samples
    state, sample = brackets
    left, right = sigma[state, sample], sigma[state, sample + 1]
    y_left, length = y[state, sample], it.length[state]
    every = np.arange(state.size)
    g_left = function(problem.take(state), every, left, y_left)
    g_right = function(problem.take(state), every, right, y[state, sample + 1])
    passes, count = cuts
    parts = np.arange(1, count) / count
    rows = np.repeat(state, parts.size)
    zeros = np.repeat(every, parts.size)
    sub = problem.take(rows)
    for _ in range(passes):
        width = right - left
        at = (left[:, None] + width[:, None] * parts[None, :]).reshape(-1)
        start = np.repeat(left, parts.size)
        values = _advance(
            problem,
            rows,
            start,
            np.repeat(y_left, parts.size, axis=0),
            np.repeat(length, parts.size),
            at - start,
        )
        g = function(sub, zeros, at, values).reshape(-1, parts.size)
        points = at.reshape(-1, parts.size)
        ys = values.reshape(-1, parts.size, 6)
        # the last sub-point on the left's side of the sign change, and the first past it
        same = g * g_left[:, None] > 0.0
        count = same.sum(axis=1)  # same-sign points before the change (the values are in order)
        k = np.arange(left.size)
        moved = count > 0
        new_left = np.where(moved, points[k, np.maximum(count - 1, 0)], left)
        new_g_left = np.where(moved, g[k, np.maximum(count - 1, 0)], g_left)
        new_y_left = np.where(moved[:, None], ys[k, np.maximum(count - 1, 0)], y_left)
        has_right = count < parts.size
        new_right = np.where(has_right, points[k, np.minimum(count, parts.size - 1)], right)
        new_g_right = np.where(has_right, g[k, np.minimum(count, parts.size - 1)], g_right)
        left, g_left, y_left, right, g_right = new_left, new_g_left, new_y_left, new_right, new_g_right
    with np.errstate(all="ignore"):
        point = np.where(g_right != g_left, left - g_left * (right - left) / (g_right - g_left), left)
    return np.asarray(np.clip(point, left, right)), left, y_left


Samples = tuple[NDArray[np.float64], NDArray[np.float64]]


def boundary_samples(problem: Problem, it: Iterate, ends: NDArray[np.float64]) -> Samples:
    """``sigma`` (M, P + 1) and ``Y`` (M, P + 1, 6) at the panel boundaries of the shapes ``it``
    whose panels end at ``ends`` (M, P, 6), without integrating again."""
    return problem.edges, np.concatenate([it.starts, ends[:, -1:]], axis=1)


def find_kinks(
    problem: Problem, it: Iterate, samples: Samples
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The kinks of the solved shapes ``it`` between their ``samples``: their states (K,) and
    positions ``sigma`` (K,)."""
    sigma, y = samples
    direction = _direction(problem, sigma, y)
    values, usable = _values(problem, sigma, y, direction)
    change = (values[:, :-1] * values[:, 1:] < 0.0) & usable[:, :-1] & usable[:, 1:]
    state, sample, column = np.nonzero(change)
    if state.size == 0:
        return state, np.zeros(0)

    def kink(
        sub: Problem, zeros: NDArray[np.intp], at: NDArray[np.float64], y_at: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        found = _values(sub, at[:, None], y_at[:, None, :], direction[state[zeros]])[0][:, 0]
        return np.asarray(np.take_along_axis(found, column[zeros][:, None], axis=1)[:, 0])

    return state, refine_roots(problem, it, (sigma, y), (state, sample), kink)[0]


def align_kinks(problem: Problem, it: Iterate, samples: Samples) -> NDArray[np.intp]:
    """Move, in every state of ``problem`` (in place), the interior panel boundary nearest each
    kink onto it, with the shape's value as that panel's start (``it``, in place); ``samples``
    of the shapes as :func:`boundary_samples` gives them. Returns the states whose panels moved."""
    state, kinks = find_kinks(problem, it, samples)
    moved_states: list[int] = []
    targets: list[tuple[int, int, float]] = []
    for i in np.unique(state):
        edges = problem.edges[i]
        taken: set[int] = set()
        for k in np.sort(kinks[state == i]):
            order = np.argsort(np.abs(edges[1:-1] - k)) + 1
            for j in order[:2]:
                if j in taken:
                    continue
                if abs(edges[j] - k) <= 1e-13:
                    taken.add(int(j))
                    break
                if edges[j - 1] < k < edges[j + 1]:
                    taken.add(int(j))
                    targets.append((int(i), int(j), float(k)))
                    break
        if any(t[0] == i for t in targets):
            moved_states.append(int(i))
    if not targets:
        return np.zeros(0, dtype=np.intp)
    rows = np.array([t[0] for t in targets], dtype=np.intp)
    columns = np.array([t[1] for t in targets], dtype=np.intp)
    where = np.array([t[2] for t in targets])
    sigma, y = samples
    below = np.array(
        [np.searchsorted(sigma[i], w, side="right") - 1 for i, w in zip(rows, where, strict=True)]
    )
    values = _advance(
        problem, rows, sigma[rows, below], y[rows, below], it.length[rows], where - sigma[rows, below]
    )
    problem.edges[rows, columns] = where
    it.starts[rows, columns] = values
    return np.asarray(moved_states, dtype=np.intp)


def largest_distance(
    problem: Problem, it: Iterate, samples: tuple[NDArray[np.float64], NDArray[np.float64]]
) -> NDArray[np.float64]:
    """The sag [m], shape (M,): the largest distance of each shape from its chord, where
    ``d . t = 0`` (``d`` the point's offset normal to the chord, ``t`` the tangent) next to the
    largest sampled distance (:func:`refine_roots`); the largest sample where there is no such
    zero (a shape leaving its chord at an end). ``samples`` are :func:`boundary_samples`'s."""
    sigma, y = samples
    lower = problem.load.lower_position
    chord = problem.upper - lower
    unit = chord / np.linalg.norm(chord, axis=-1, keepdims=True)

    def offset(rows: NDArray[np.intp], r: NDArray[np.float64]) -> NDArray[np.float64]:
        shape = (-1,) + (1,) * (r.ndim - 2) + (3,)
        relative = r - lower[rows].reshape(shape)
        c = unit[rows].reshape(shape)
        return np.asarray(relative - np.sum(relative * c, axis=-1, keepdims=True) * c)

    def slope(rows: NDArray[np.intp], y_at: NDArray[np.float64]) -> NDArray[np.float64]:
        """``d . T`` (the sign of ``d . t``) at ``Y`` (K, 6) of the states ``rows``."""
        return np.asarray(np.sum(offset(rows, y_at[:, :3]) * y_at[:, 3:], axis=-1))

    everyone = np.arange(sigma.shape[0])
    distance = np.linalg.norm(offset(everyone, y[..., :3]), axis=-1)
    best = np.nan_to_num(distance, nan=-np.inf).argmax(axis=1)
    result = distance[everyone, best]
    for k in (best - 1, best):
        rows = everyone[(k >= 0) & (k + 1 < sigma.shape[1])]
        left = slope(rows, y[rows, k[rows]])
        right = slope(rows, y[rows, k[rows] + 1])
        rows = rows[left * right < 0.0]
        if rows.size == 0:
            continue

        def at_zeros(
            sub: Problem,
            zeros: NDArray[np.intp],
            at: NDArray[np.float64],
            y_at: NDArray[np.float64],
            rows: NDArray[np.intp] = rows,
        ) -> NDArray[np.float64]:
            return slope(rows[zeros], y_at)

        at, left_end, y_left = refine_roots(problem, it, (sigma, y), (rows, k[rows]), at_zeros, SAG_CUTS)
        # from the last bracket's left end to the zero, the distance grows by half its slope
        # there (d . t / |d| per unit length) times the arc between: the slope falls to 0 linearly
        d_left = offset(rows, y_left[:, :3])
        size = np.linalg.norm(d_left, axis=-1)
        t_left = y_left[:, 3:] / np.linalg.norm(y_left[:, 3:], axis=-1, keepdims=True)
        with np.errstate(all="ignore"):
            rise = 0.5 * np.sum(d_left * t_left, axis=-1) / size * (at - left_end) * it.length[rows]
        result[rows] = np.fmax(result[rows], size + np.nan_to_num(rise))
    return np.asarray(result)

"""Quadrature rules on the segment: the nodes ``phi_i`` and weights ``w_i`` of a drag model.

Every element model is a quadrature rule on the drag density ``f(phi)``: the total drag
``D = sum_i w_i f(phi_i)`` and its first moment ``M1 = sum_i w_i phi_i f(phi_i)`` [N], from which
the moment and every split rule follow (:mod:`tetherdrag_cli.physics.split`). A rule built for
``N`` (``[models] elements``) costs :attr:`QuadratureRule.evaluations` drag evaluations per segment.
``QUADRATURES``, by their case-file name (``[models] quadrature``):

- ``midpoint``: the note's 'multi' with ``N_E`` elements, ``phi_e = (e + 1/2) / N_E``,
  ``w_e = 1 / N_E`` (``N`` evaluations);
- ``trapezoid``: the nodes ``phi_i = i / N``, ``i = 0..N``, weights ``1 / N`` inside and
  ``1 / (2N)`` at the ends (``N + 1`` evaluations): MoorDyn's node-based drag;
- ``gauss``: Gauss-Legendre on ``[0, 1]`` (``N`` evaluations, exact for polynomials of degree
  ``2N - 1``), built in O(N) time and memory (:mod:`~tetherdrag_cli.physics.legendre`: a
  second and 90 MB at the largest ``N``, 10^6);
- ``graded``: Gauss-Legendre panels split at the heights where the case's wind profile has a
  kink, graded towards a ground node in a power-law wind (``N`` evaluations; plain Gauss where
  the segment meets no kink). Its nodes depend on each state: see :func:`graded_rule`.

The length smoothing of node ``i`` (the perpendicular length's smoothing of the note's eq. 9,
scaled to the whole segment) is ``eps / w_i``: ``N_E eps`` for the midpoint rule, as the note.

Each rule is a :class:`QuadratureEntry` of the registry ``QUADRATURES``: its builder and what
the rest of the code asks of it (evaluations per ``N``, whether its nodes depend on the state,
whether it is the note's equal elements, its nodes for the CasADi export). A new rule is a
function ``N -> QuadratureRule`` and one ``QUADRATURES.register(name, QuadratureEntry(...))``:
case files, the numpy path, the compiled loop, the checks and the export then take it by name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .registry import Registry
from .segment import SegmentStates

#: Velocity [m/s] below which the point of a segment at the ground counts as at rest in
#: :func:`graded_rule` (then the drag density vanishes like ``z^(2 alpha)``, not ``z^alpha``).
AT_REST_SPEED = 1e-9
#: Grading exponent towards the roughness length of a log-law wind (panel above ``z0``).
#: ``u = u_ref ln(z/z0) / ln(z_ref/z0)`` varies on the scale ``z0`` just above ``z0`` (its
#: derivative is ``1/z0`` there, its branch point at ``z = 0`` only ``z0`` away): a boundary
#: layer at the panel's end. Measured at 8 evaluations on the log-law states of
#: ``benchmarks/quadrature_states.py`` (upper-node error): 6e-6 to 7e-5 without grading
#: (``k = 1``), 1.5e-7 to 2.5e-6 with ``k = 2``, 8e-8 to 1.3e-6 with ``k = 3``; on
#: ``int ln(z/z0)^2 dz`` over [z0, 1500 z0] with 7 nodes: 7e-4, 2.7e-5, 6.7e-7 (``k = 4``: 3.3e-6).
LOG_GRADING = 3.0
#: Fewest nodes for which :func:`graded_rule` splits the segment at a kink: every panel costs at
#: least one node, and with few nodes that node is better spent on the whole segment. Measured
#: on ``cases/crosswind-main-tether.toml`` (log wind, ground node at rest; largest error, split
#: against plain Gauss): N = 2: 0.40 / 1.3e-3, 4: 8.7e-3 / 1.6e-4, 6: 8.3e-5 / 2.1e-5,
#: 7: 1.5e-5 / 1.8e-5, 8: 4.6e-6 / 2.3e-5.
MIN_SPLIT_NODES = 7
#: From this many nodes on, every panel of :func:`graded_rule` gets at least two. A short
#: panel below a log wind's ``z0`` carries a drag density that is smooth there (quadratic in
#: ``phi`` for a ground node at rest), which one node gets wrong by ~``cut^3`` and two nodes
#: integrate exactly: on ``cases/crosswind-main-tether.toml`` the error stayed at 1.55e-9 from
#: N = 32 to 512 with one node there (the same with ``epsilon = 0``), 1e-13 with two.
TWO_NODE_PANELS = 16


@dataclass(frozen=True)
class QuadratureRule:
    """Nodes and weights of a rule on ``phi in [0, 1]``.

    Parameters
    ----------
    name : str
        The rule's name (a key of ``QUADRATURES``).
    n_elements : int
        The ``N`` the rule was built for (``elements`` of a case).
    nodes : ndarray, shape (K,) or (M, K)
        ``phi_i`` in [0, 1] [-], increasing; one row per state for a rule that depends on the
        state (``graded``).
    weights : ndarray, same shape as ``nodes``
        ``w_i`` [-], summing to 1 (per state; for ``graded`` with a non-integer grading
        exponent, to the rule's accuracy: see :func:`graded_rule`).

    Examples
    --------
    >>> rule = midpoint_rule(4)
    >>> rule.nodes.tolist(), rule.weights.tolist(), rule.evaluations
    ([0.125, 0.375, 0.625, 0.875], [0.25, 0.25, 0.25, 0.25], 4)
    """

    name: str
    n_elements: int
    nodes: NDArray[np.float64]
    weights: NDArray[np.float64]

    @property
    def evaluations(self) -> int:
        """Drag evaluations per segment (``K``, the number of nodes)."""
        return int(self.nodes.shape[-1])

    @property
    def per_state(self) -> bool:
        """Whether the nodes are given per state (shape (M, K))."""
        return bool(self.nodes.ndim == 2)

    def length_smoothing(self, epsilon: float) -> float | NDArray[np.float64]:
        """Smoothing of the perpendicular length at each node, ``eps / w_i`` [m].

        ``N_E eps`` (a float, computed as such) for the midpoint rule (:attr:`equal_elements`), as
        the note's eq. (9) scaled to the whole segment: the element of length ``w_i L`` carries
        ``sqrt((w_i l_perp)^2 + eps^2) = w_i sqrt(l_perp^2 + (eps / w_i)^2)``.
        """
        if self.equal_elements:
            return self.n_elements * epsilon
        return epsilon / self.weights

    @property
    def equal_elements(self) -> bool:
        """Whether the rule is the note's equal elements (its entry's ``equal_elements``), the
        same for all states: their drag is computed as the note's ``f(phi_e) / N_E``."""
        entry = QUADRATURES.get(self.name)
        return entry is not None and entry.equal_elements and not self.per_state

    def take(self, index: Any) -> QuadratureRule:
        """The rule for the states ``index`` (itself for a rule that is the same for all)."""
        if not self.per_state:
            return self
        return QuadratureRule(self.name, self.n_elements, self.nodes[index], self.weights[index])


def midpoint_rule(
    n_elements: int, states: SegmentStates | None = None, environment: Any = None
) -> QuadratureRule:
    """The note's 'multi': ``N_E`` equal elements, each evaluated at its midpoint (eqs. 1-10)."""
    if n_elements < 1:
        raise ValueError(f"the midpoint rule needs N_E >= 1, got {n_elements}")
    nodes = (np.arange(n_elements) + 0.5) / n_elements
    return QuadratureRule("midpoint", n_elements, nodes, np.full(n_elements, 1.0 / n_elements))


def trapezoid_rule(
    n_elements: int, states: SegmentStates | None = None, environment: Any = None
) -> QuadratureRule:
    """The trapezoid rule on ``N`` intervals: ``N + 1`` nodes ``i / N``, end weights ``1 / (2N)``.

    MoorDyn's convention: the drag is evaluated at the nodes with each node's own velocity, and
    each node carries half of each adjacent segment.

    Examples
    --------
    >>> rule = trapezoid_rule(2)
    >>> rule.nodes.tolist(), rule.weights.tolist(), rule.evaluations
    ([0.0, 0.5, 1.0], [0.25, 0.5, 0.25], 3)
    """
    if n_elements < 1:
        raise ValueError(f"the trapezoid rule needs N >= 1, got {n_elements}")
    nodes = np.arange(n_elements + 1) / n_elements
    weights = np.full(n_elements + 1, 1.0 / n_elements)
    weights[[0, -1]] = 0.5 / n_elements
    return QuadratureRule("trapezoid", n_elements, nodes, weights)


def _legendre(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Legendre nodes and weights on [0, 1]: O(n) time and memory
    (:func:`~tetherdrag_cli.physics.legendre.gauss_legendre`; numpy's ``leggauss`` up to 100)."""
    from .legendre import gauss_legendre  # on use: 5 ms of start-up a midpoint run need not pay

    return gauss_legendre(n)


def gauss_rule(
    n_elements: int, states: SegmentStates | None = None, environment: Any = None
) -> QuadratureRule:
    """Gauss-Legendre on ``[0, 1]`` with ``N`` nodes (exact for polynomials of degree ``2N - 1``).

    Examples
    --------
    >>> rule = gauss_rule(2)
    >>> (rule.nodes * 6.0 - 3.0).round(12).tolist()  # (1 -+ 1/sqrt(3)) / 2
    [-1.732050807569, 1.732050807569]
    """
    if n_elements < 1:
        raise ValueError(f"the Gauss rule needs N >= 1, got {n_elements}")
    nodes, weights = _legendre(n_elements)
    return QuadratureRule("gauss", n_elements, nodes, weights)


def grading_exponent(alpha: float, at_rest: bool) -> float:
    """Exponent ``k`` of the change of variable ``phi = s^k`` at a ground node in a power-law wind.

    Near a point of the segment on the ground the wind is ``u ~ z^alpha``. Where that point is
    at rest the drag density vanishes like ``phi^(2 alpha)`` (it is quadratic in ``u_a``), and
    ``k = 2 / (1 + 2 alpha)`` turns ``f(phi) dphi`` into ``k s f(s^k) ds ~ s^1 ds``, a smooth
    leading term. Where the point moves, ``f`` is a smooth function of ``u`` that does not
    vanish, ``f ~ c0 + c1 phi^alpha + ...``; ``k = 2`` keeps ``c0`` smooth (``2 s c0``) and
    pushes the first singular term to ``s^(1 + 2 alpha)``.

    Examples
    --------
    >>> round(grading_exponent(0.15, True), 6), grading_exponent(0.15, False)
    (1.538462, 2.0)
    """
    return 2.0 / (1.0 + 2.0 * alpha) if at_rest else 2.0


def _power_law_grading(feature: Any, rest: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Grading exponents towards a power law's ground: :func:`grading_exponent` by rest."""
    return np.where(rest, grading_exponent(feature.exponent, True), grading_exponent(feature.exponent, False))


def _roughness_grading(feature: Any, rest: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Grading exponents towards a log law's ``z0``: ``LOG_GRADING`` (ramped with the nodes)."""
    return np.full(rest.shape, LOG_GRADING)


#: The kinds of wind feature (``WindProfile.features``) the graded rule grades towards: the
#: grading exponent at the panel ends, from the feature and whether each end is at rest, and
#: whether it grows with the panel's nodes (a boundary layer that few nodes cannot resolve).
_GRADED_FEATURES: dict[str, tuple[Callable[[Any, NDArray[np.bool_]], NDArray[np.float64]], bool]] = {
    "power-law-ground": (_power_law_grading, False),
    "roughness-length": (_roughness_grading, True),
}


def _singular_feature(wind: Any) -> Any:
    """The wind's feature towards whose height :func:`graded_rule` grades, or ``None`` (none)."""
    for feature in getattr(wind, "features", ()):
        if feature.kind in _GRADED_FEATURES:
            return feature
    return None


def _panel_counts(lengths: NDArray[np.float64], n: int) -> NDArray[np.int64]:
    """Nodes per panel (M, P): proportional to the panel's length, summing to ``n``; at least 1,
    or 2 from ``n >= TWO_NODE_PANELS`` on (where every panel can have 2)."""
    m, p = lengths.shape
    present = lengths > 0.0
    least = np.where((n >= TWO_NODE_PANELS) & (2 * present.sum(axis=1) <= n), 2, 1)[:, None]
    count = np.where(present, least, 0).astype(np.int64)
    count = _awarded_above(lengths, count, n)
    spare = n - count.sum(axis=1)
    # hand out the spare nodes one at a time to the panel with the largest length per node
    for _ in range(int(spare.max(initial=0))):
        share = np.where(present, lengths / count.clip(1), -1.0)
        pick = np.argmax(share, axis=1)
        give = spare > 0
        count[np.arange(m)[give], pick[give]] += 1
        spare = spare - give
    return count


def _nodes_above(lengths: NDArray[np.float64], threshold: NDArray[np.float64]) -> NDArray[np.int64]:
    """The largest ``c >= 0`` with ``lengths / c > threshold`` as floating-point division, (M, P)."""
    t = threshold[:, None]
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        c = np.floor(np.minimum(lengths / t, 2.0**53)).astype(np.int64)
        for _ in range(3):  # the estimate is off by one at most; each pass moves it by one
            c = np.where(lengths / (c + 1) > t, c + 1, c)
            c = np.where((c >= 1) & (lengths / c.clip(1) <= t), c - 1, c)
    return c


def _awarded_above(lengths: NDArray[np.float64], count: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """The node counts once every priority ``length / c`` above a threshold is handed out.

    The loop of :func:`_panel_counts` hands out the spare nodes in decreasing order of the
    priority ``length / count`` (Adams' method), one by one: ``N`` steps for ``N`` nodes. The
    state in which it has handed out exactly the priorities above a threshold ``t`` is on its
    way, and is found directly: panel ``j`` then has ``max(count_j, c_j + 1)`` nodes, ``c_j`` the
    largest ``c`` with ``length_j / c > t``. ``t`` is bisected (per state) to the smallest for
    which that is at most ``n`` nodes; the loop then hands out the few that are left (ties and
    the last priorities), so that the counts are those of the loop alone, bit for bit.
    """
    present = lengths > 0.0
    if not present.any():
        return count
    high = np.max(np.where(present, lengths / count.clip(1), 0.0), axis=1)  # nothing handed out
    low = np.min(np.where(present, lengths, np.inf), axis=1) / (n + 1.0)  # more than n handed out
    low = np.where(np.isfinite(low), low, high)
    for _ in range(64):
        middle = np.sqrt(low * high)
        total = np.where(present, np.maximum(count, _nodes_above(lengths, middle) + 1), 0).sum(axis=1)
        fits = total <= n
        high = np.where(fits, middle, high)
        low = np.where(fits, low, middle)
    return np.where(present, np.maximum(count, _nodes_above(lengths, high) + 1), 0).astype(np.int64)


def graded_rule(
    n_elements: int, states: SegmentStates | None = None, environment: Any = None
) -> QuadratureRule:
    """Gauss-Legendre split at the wind profile's kinks, graded towards a ground node [-].

    Per state (nodes of shape (M, K), ``K = N``):

    1. the segment is split into panels at the positions ``phi`` where it crosses a kink height
       of the wind (``environment.wind.kink_heights``: the ground for a power law, ``z0`` for
       the log law, the heights of a table), a kink that lies on a node included;
    2. the ``N`` nodes are shared among the panels in proportion to their length, at least one
       each (plain Gauss-Legendre, one panel, where the segment meets no kink, where there are
       more panels than nodes, or where ``N < MIN_SPLIT_NODES``);
    3. on a panel of a power-law wind that starts (or ends) on the ground and lies above it,
       Gauss-Legendre runs in ``s`` with ``phi = a + (b - a) s^k`` graded towards the ground
       end, ``k`` from :func:`grading_exponent` (``2 / (1 + 2 alpha)`` where the point on the
       ground is at rest, 2 where it moves); on a panel of a log-law wind that starts at ``z0``
       and lies above it, the same with ``k = LOG_GRADING`` (the profile is analytic above
       ``z0`` but varies on the scale ``z0`` there). Below ``z0`` or the ground, and on the
       panels of a table (linear between its heights), the density is smooth: plain Gauss.

    Without states or environment the rule is plain Gauss-Legendre.

    Examples
    --------
    A 100 m tether from the ground at rest, power-law wind: the nodes crowd towards ``phi = 0``:

    >>> from tetherdrag_cli.physics.environment import Environment, PowerWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(PowerWind(10.0, 10.0, 0.15), UniformAir(1.2), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.01)
    >>> rule = graded_rule(4, s, env)
    >>> rule.nodes.shape, bool(rule.nodes[0, 0] < gauss_rule(4).nodes[0])
    ((1, 4), True)

    Its weights integrate ``k s^(k-1)``, not a polynomial for ``k = 2/(1 + 2 alpha)``: they sum
    to 1 only to the rule's accuracy (here 1.0015), which is harmless where it is used, since
    the drag density vanishes at a ground node at rest (``f ~ phi^(2 alpha)``, for which the
    rule is exact).

    >>> round(float(rule.weights.sum()), 4)
    1.0015
    """
    if n_elements < 1:
        raise ValueError(f"the graded rule needs N >= 1, got {n_elements}")
    if states is None or environment is None:
        plain = gauss_rule(n_elements)
        return QuadratureRule("graded", n_elements, plain.nodes, plain.weights)
    layout = graded_layout(n_elements, states, environment)
    m, n = len(states), n_elements
    nodes = np.empty((m, n))
    weights = np.empty((m, n))
    # states sharing the node counts and grading exponents of every panel share g(s) and g'(s) w
    for rows in _groups(layout):
        first = rows[0]
        col = 0
        for j, c in enumerate(layout.counts[first]):
            if c == 0:
                continue
            g, wg = panel_rule(int(c), float(layout.grade_low[first, j]), float(layout.grade_high[first, j]))
            a = layout.edges[rows, j][:, None]
            width = layout.lengths[rows, j][:, None]
            nodes[rows, col : col + c] = a + width * g[None, :]
            weights[rows, col : col + c] = width * wg[None, :]
            col += int(c)
    return QuadratureRule("graded", n_elements, nodes, weights)


def _groups(layout: GradedLayout) -> list[NDArray[np.int64]]:
    """Row indices of the states with the same counts and grading exponents in every panel."""
    counts, low, high = layout.counts, layout.grade_low, layout.grade_high
    values, code = np.unique(np.concatenate([low, high], axis=1), return_inverse=True)
    code = np.asarray(code).reshape(low.shape[0], -1)
    p = counts.shape[1]
    base_c, base_g = int(counts.max(initial=0)) + 1, len(values)
    if p * (np.log2(base_c) + 2 * np.log2(max(base_g, 2))) < 62:  # one integer key per row
        key = np.zeros(counts.shape[0], dtype=np.int64)
        for j in range(p):
            key = ((key * base_c + counts[:, j]) * base_g + code[:, j]) * base_g + code[:, p + j]
    else:  # many panels (a long wind table): rows as keys
        _, key = np.unique(np.concatenate([counts, code], axis=1), axis=0, return_inverse=True)
        key = np.asarray(key).reshape(-1)
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    return np.split(order, bounds)


@dataclass(frozen=True)
class GradedLayout:
    """The panels of :func:`graded_rule` for ``M`` states, ``P`` panel slots each.

    Parameters
    ----------
    edges : ndarray, shape (M, P + 1)
        Panel ends in ``phi`` [-], increasing; absent panels have zero length at the end.
    lengths : ndarray, shape (M, P)
        Panel lengths [-].
    counts : ndarray of int, shape (M, P)
        Nodes per panel (0 for an absent panel), summing to ``N``.
    grade_low, grade_high : ndarray, shape (M, P)
        Grading exponent towards the panel's lower (upper) end, 1 for none.
    cut_heights : ndarray, shape (M, P - 1)
        The wind's kink height [m] at each interior edge, NaN where the edge is no kink.
    """

    edges: NDArray[np.float64]
    lengths: NDArray[np.float64]
    counts: NDArray[np.int64]
    grade_low: NDArray[np.float64]
    grade_high: NDArray[np.float64]
    cut_heights: NDArray[np.float64]


def panel_rule(
    count: int, grade_low: Any = 1.0, grade_high: Any = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Nodes ``g(s_i)`` and weights ``g'(s_i) w_i`` of a graded Gauss-Legendre rule on [0, 1].

    ``g(s) = s^kl`` (graded towards 0) where ``grade_low = kl != 1``, else
    ``g(s) = 1 - (1 - s)^kh`` (towards 1) where ``grade_high = kh != 1``, else ``g(s) = s``;
    ``s_i``, ``w_i`` the ``count``-point Gauss-Legendre rule on [0, 1]. The exponents broadcast
    against the nodes (shape (..., 1) for one exponent per row).
    """
    s, ws = _legendre(count)
    kl = np.asarray(grade_low, dtype=float)
    kh = np.asarray(grade_high, dtype=float)
    high = np.where(kh != 1.0, 1.0 - (1.0 - s) ** kh, s)
    g = np.where(kl != 1.0, s**kl, high)
    d_high = np.where(kh != 1.0, kh * (1.0 - s) ** (kh - 1.0), 1.0)
    dg = np.where(kl != 1.0, kl * s ** (kl - 1.0), d_high)
    return g, dg * ws


def graded_layout(n_elements: int, states: SegmentStates, environment: Any) -> GradedLayout:
    """The panels, node counts and grading of :func:`graded_rule` for each state."""
    wind = environment.wind
    m, n = len(states), n_elements
    zl = states.lower_position[:, 2]
    dz = states.upper_position[:, 2] - zl
    heights = np.asarray(getattr(wind, "kink_heights", ()), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        cuts = (heights[None, :] - zl[:, None]) / dz[:, None]  # (M, H)
    inside = np.isfinite(cuts) & (cuts > 0.0) & (cuts < 1.0)
    cuts = np.where(inside, cuts, np.nan)
    order = np.argsort(cuts, axis=1)  # NaNs last
    cuts = np.take_along_axis(cuts, order, axis=1)
    cut_heights = np.where(
        np.isnan(cuts), np.nan, np.broadcast_to(heights, cuts.shape)[np.arange(m)[:, None], order]
    )
    edges = np.concatenate([np.zeros((m, 1)), np.where(np.isnan(cuts), 1.0, cuts), np.ones((m, 1))], axis=1)
    lengths = np.diff(edges, axis=1)  # (M, H + 1), zero for absent panels
    panels = (lengths > 0.0).sum(axis=1)
    crowded = ((panels > n) | ((panels > 1) & (n < MIN_SPLIT_NODES)))[:, None]
    lengths = np.where(crowded, np.eye(1, lengths.shape[1], 0, dtype=float), lengths)
    edges = np.where(crowded, np.concatenate([[0.0], np.ones(lengths.shape[1])])[None, :], edges)
    cut_heights = np.where(crowded, np.nan, cut_heights)
    counts = _panel_counts(lengths, n)
    # grading towards the end of a panel that lies on the profile's singular height, above it
    grade_low = np.ones_like(lengths)
    grade_high = np.ones_like(lengths)
    feature = _singular_feature(wind)
    if feature is not None:
        singular = float(feature.height)
        grading, ramped = _GRADED_FEATURES[feature.kind]
        z_edges = zl[:, None] + edges * dz[:, None]
        dv = states.upper_velocity - states.lower_velocity
        v_edges = states.lower_velocity[:, None, :] + edges[..., None] * dv[:, None, :]
        rest = np.linalg.norm(v_edges, axis=-1) <= AT_REST_SPEED
        k_edges = grading(feature, rest)
        scale = (np.abs(zl) + np.abs(dz) + abs(singular))[:, None]
        on = np.abs(z_edges - singular) <= 1e-12 * scale
        low = on[:, :-1] & (z_edges[:, 1:] > singular) & (lengths > 0.0)
        high = on[:, 1:] & (z_edges[:, :-1] > singular) & (lengths > 0.0) & ~low
        grade_low = np.where(low, k_edges[:, :-1], 1.0)
        grade_high = np.where(high, k_edges[:, 1:], 1.0)
        if ramped:
            # the log law's grading resolves a boundary layer: with few nodes it only starves
            # the rest of the panel, so it grows with the nodes, 1 + (c - 1)/2 up to LOG_GRADING
            ramp = np.minimum(LOG_GRADING, 1.0 + (counts - 1) / 2.0)
            grade_low = np.where(grade_low != 1.0, ramp, 1.0)
            grade_high = np.where(grade_high != 1.0, ramp, 1.0)
    return GradedLayout(edges, lengths, counts, grade_low, grade_high, cut_heights)


def _one_per_element(n_elements: int) -> int:
    return n_elements


def _one_more(n_elements: int) -> int:
    return n_elements + 1


@dataclass(frozen=True)
class QuadratureEntry:
    """What the code asks of a quadrature rule (an entry of :data:`QUADRATURES`).

    Parameters
    ----------
    build : callable
        ``build(N, states=None, environment=None) -> QuadratureRule``: the rule for ``N``
        (``[models] elements``); ``states`` and ``environment`` are given only to a
        ``state_dependent`` rule (``None`` then asks for a rule that is the same for all states).
    evaluations : callable, optional
        ``evaluations(N) -> int``: the drag evaluations per segment of the rule built for ``N``,
        its number of nodes (default ``N``), known without building it.
    state_dependent : bool
        Whether the nodes depend on the state and the environment (shape (M, K)); such a rule
        runs on the numpy path, and the CasADi export needs its ``symbolic_nodes``.
    equal_elements : bool
        Whether the rule is the note's ``N`` equal elements at their midpoints: their drag is
        then computed as the note writes it, ``f(phi_e) / N`` with the length smoothing
        ``N eps`` (bit for bit the note's 'multi'), rather than ``w_i f(phi_i)`` with ``eps / w_i``.
    symbolic_nodes : callable, optional
        For a ``state_dependent`` rule, ``symbolic_nodes(N, layout_states, environment, z_lower,
        z_upper) -> (nodes, weights)``: lists of floats or CasADi expressions of the node
        heights [m], for :mod:`~tetherdrag_cli.physics.symbolic`. A rule the same for all states
        needs none (its nodes are numbers).
    """

    build: Callable[..., QuadratureRule]
    evaluations: Callable[[int], int] = _one_per_element
    state_dependent: bool = False
    equal_elements: bool = False
    symbolic_nodes: Callable[..., tuple[list[Any], list[Any]]] | None = None

    @property
    def exportable(self) -> bool:
        """Whether the CasADi export covers the rule (fixed nodes, or moving ones it can build)."""
        return not self.state_dependent or self.symbolic_nodes is not None

    def __call__(
        self, n_elements: int, states: SegmentStates | None = None, environment: Any = None
    ) -> QuadratureRule:
        """The rule for ``N = n_elements`` (and, if it is state dependent, these states)."""
        if self.state_dependent:
            return self.build(n_elements, states, environment)
        return self.build(n_elements)


def graded_symbolic_nodes(
    n_elements: int, layout_states: SegmentStates, environment: Any, z_lower: Any, z_upper: Any
) -> tuple[list[Any], list[Any]]:
    """The graded rule's nodes and weights with panel ends that move with the heights [m].

    The panel structure (which kinks of the wind the segment crosses, the node count of each
    panel, which end is graded) is that of the first state of ``layout_states``; the panel ends
    are the kink heights' positions ``(h - z_lower) / (z_upper - z_lower)``, so that the nodes
    follow the state as long as it keeps that structure. ``z_lower``, ``z_upper`` may be
    numbers or symbolic expressions (CasADi's ``SX``).
    """
    layout = graded_layout(n_elements, layout_states.take([0]), environment)
    dz = z_upper - z_lower
    # the panel ends: 0, the kinks the layout state crosses (moving with the state), 1
    edges: list[Any] = [0.0]
    for h in layout.cut_heights[0]:
        if np.isfinite(h):
            edges.append((float(h) - z_lower) / dz)
    edges.append(1.0)
    nodes: list[Any] = []
    weights: list[Any] = []
    present = [j for j in range(layout.counts.shape[1]) if layout.counts[0, j] > 0]
    for panel, j in enumerate(present):
        g, wg = panel_rule(int(layout.counts[0, j]), layout.grade_low[0, j], layout.grade_high[0, j])
        a, b = edges[panel], edges[panel + 1]
        width = b - a
        nodes += [a + width * float(x) for x in np.ravel(g)]
        weights += [width * float(w) for w in np.ravel(wg)]
    return nodes, weights


#: Quadrature rules by their case-file name (``[models] quadrature``), each a
#: :class:`QuadratureEntry`; ``QUADRATURES.register(name, QuadratureEntry(...))`` adds one.
QUADRATURES: Registry[QuadratureEntry] = Registry(
    "quadrature",
    {
        "midpoint": QuadratureEntry(midpoint_rule, equal_elements=True),
        "trapezoid": QuadratureEntry(trapezoid_rule, _one_more),
        "gauss": QuadratureEntry(gauss_rule),
        "graded": QuadratureEntry(graded_rule, state_dependent=True, symbolic_nodes=graded_symbolic_nodes),
    },
)
#: The rules whose nodes depend on the state and the environment (a live view of the entries).
STATE_DEPENDENT = QUADRATURES.names_where(lambda entry: entry.state_dependent)
DEFAULT_QUADRATURE = "midpoint"


def quadrature_rule(
    name: str, n_elements: int, states: SegmentStates | None = None, environment: Any = None
) -> QuadratureRule:
    """The rule ``name`` built for ``N = n_elements`` (and, for ``graded``, these states).

    Examples
    --------
    >>> [quadrature_rule(q, 4).evaluations for q in ("midpoint", "trapezoid", "gauss")]
    [4, 5, 4]
    """
    return QUADRATURES.known(name)(n_elements, states, environment)


def evaluations(name: str, n_elements: int) -> int:
    """Drag evaluations per segment of the rule ``name`` built for ``N``: ``N + 1`` for the trapezoid."""
    return QUADRATURES.known(name).evaluations(n_elements)

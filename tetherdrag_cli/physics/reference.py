"""The reference: the continuous drag integral by adaptive Gauss-Kronrod quadrature.

The "true" segment drag of the note (section 3) is the integral of the exact-norm drag density
``f_0`` of :func:`~tetherdrag_cli.physics.elements.drag_density`,

    D*  = integral_0^1 f_0(phi) dphi,     M1* = integral_0^1 phi f_0(phi) dphi      [N],

from which the moment ``tau* = t x (M1* - D*/2)`` and the node forces of any split rule follow
as for the element models.

Method: globally adaptive 21-point Gauss-Kronrod quadrature (the rule pair of QUADPACK's
``dqk21``), vectorised across states: every state keeps its own list of intervals, and all
intervals of all states are evaluated together in one call of the integrand. The integral
starts from ``INITIAL_INTERVALS`` equal intervals, split at every feature the case defines: the
heights where the wind profile has a kink (power law at the ground, log law at the roughness
length, the heights of a table), and the positions where the Reynolds number meets a feature of
the drag coefficient (its ``feature_reynolds``: a table's points, a blend's step centres), found
per state by :func:`reynolds_feature_positions`. Kinks the geometry causes (the tether parallel
to the apparent velocity; its passing through zero unless C_D depends on Re) are found by the
adaptive bisection.

Error estimate: per interval ``|K21 - G10|`` for ``D`` plus the same for ``M1`` (Euclidean
norms), summed over the intervals of a state, divided by ``|D*|``. It estimates the error of
the 10-point Gauss rule, so it is pessimistic for the 21-point result that is returned. It
bounds the normalised errors the tool reports for the total, the node forces (every split rule
is a combination of ``D`` and ``M1`` with coefficients at most 1) and the moment. A state
whose estimate exceeds the tolerance when the limits are reached is returned with
``converged = False``; the commands say so. The estimate is honest only where no feature lies
inside an interval: a Gauss-Kronrod pair does not see a feature between its nodes (both rules
miss it and ``|K21 - G10|`` stays at round-off), which is why the case's features are split at
first (``docs/convergence.md``, "Features the reference splits at").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .elements import SegmentLoad, drag_density, reynolds_numbers
from .environment import Environment
from .segment import SegmentStates

# QUADPACK dqk21 (Piessens, de Doncker, Ueberhuber and Kahaner, QUADPACK, Springer 1983):
# Kronrod abscissae on [0, 1) in decreasing order (odd positions are the 10-point Gauss nodes),
# Kronrod weights, and the weights of the 5 positive Gauss nodes.
_XGK = np.array(
    [
        0.995657163025808080735527280689003,
        0.973906528517171720077964012084452,
        0.930157491355708226001207180059508,
        0.865063366688984510732096688423493,
        0.780817726586416897063717578345042,
        0.679409568299024406234327365114874,
        0.562757134668604683339000099272694,
        0.433395394129247190799265943165784,
        0.294392862701460198131126603103866,
        0.148874338981631210884826001129720,
        0.0,
    ]
)
_WGK = np.array(
    [
        0.011694638867371874278064396062192,
        0.032558162307964727478818972459390,
        0.054755896574351996031381300244580,
        0.075039674810919952767043140916190,
        0.093125454583697605535065465083366,
        0.109387158802297641899210590325805,
        0.123491976262065851077208015292646,
        0.134709217311473325928054001771707,
        0.142775938577060080797094273138717,
        0.147739104901338491374841515972068,
        0.149445554002916905664936468389821,
    ]
)
_WG = np.array(
    [
        0.066671344308688137593568809893332,
        0.149451349150580593145776339657697,
        0.219086362515982043995534934228163,
        0.269266719309996355091226921569469,
        0.295524224714752870173892994651338,
    ]
)

#: The 21 Kronrod nodes on [-1, 1], their weights, and the 10-point Gauss weights on the same
#: nodes (zero at the Kronrod-only nodes).
KRONROD_NODES = np.concatenate([-_XGK[:-1], _XGK[::-1]])
KRONROD_WEIGHTS = np.concatenate([_WGK[:-1], _WGK[::-1]])
_g = np.zeros(11)
_g[1::2] = _WG
GAUSS_WEIGHTS = np.concatenate([_g[:-1], _g[::-1]])

#: Default relative tolerance of the reference on ``|D*|``.
DEFAULT_RTOL = 1e-13
#: Equal intervals the quadrature starts from, before the features are added (docs/convergence.md,
#: "Features the reference splits at", says how this was measured).
INITIAL_INTERVALS = 4
#: Equal intervals on which the Reynolds number is sampled to find its extrema along a segment.
REYNOLDS_SAMPLES = 128
#: Bisection (and golden-section) steps: enough to bring a bracket of width 1 below 1e-16.
_ROOT_STEPS = 56


@dataclass(frozen=True)
class ReferenceResult:
    """The reference drag of ``M`` states.

    Parameters
    ----------
    load : SegmentLoad
        ``D*`` and ``M1*`` [N], shape (M, 3) each.
    error_estimate : ndarray, shape (M,)
        Estimated error of ``D*`` plus that of ``M1*``, divided by ``|D*|`` [-].
    converged : ndarray of bool, shape (M,)
        Whether the estimate met the requested tolerance.
    n_intervals : ndarray of int, shape (M,)
        Number of quadrature intervals used per state.
    tolerance : float
        The requested relative tolerance [-].
    """

    load: SegmentLoad
    error_estimate: NDArray[np.float64]
    converged: NDArray[np.bool_]
    n_intervals: NDArray[np.int64]
    tolerance: float


def kink_positions(states: SegmentStates, environment: Environment) -> NDArray[np.float64]:
    """Positions ``phi`` where each segment crosses a kink height of the wind [-].

    Returns an array of shape (M, H), one column per kink height, NaN where the segment does
    not cross that height strictly inside (0, 1).
    """
    zl = states.lower_position[:, 2]
    dz = states.upper_position[:, 2] - zl
    heights = np.asarray(environment.wind.kink_heights, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = (heights[None, :] - zl[:, None]) / dz[:, None]
    return np.where((p > 0.0) & (p < 1.0), p, np.nan)


def _flat_reynolds(
    states: SegmentStates, environment: Environment, sid: NDArray[np.int64], phi: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Exact-norm Reynolds numbers [-] of states ``sid`` at positions ``phi`` (both shape (K,))."""
    return reynolds_numbers(states.take(sid), phi[:, None], environment, 0.0)[:, 0]


def _golden_extrema(
    states: SegmentStates,
    environment: Environment,
    sid: NDArray[np.int64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    sign: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Positions of the extremum of ``Re`` in each bracket ``[lo, hi]`` by golden section [-].

    ``sign`` is +1 for a maximum, -1 for a minimum; vectorised over the brackets.
    """
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    sub = states.take(sid)  # once: the loop evaluates row k of sub at its bracket k
    both = np.empty((len(sid), 2))
    for _ in range(80):
        c = b - ratio * (b - a)
        d = a + ratio * (b - a)
        both[:, 0], both[:, 1] = c, d
        values = sign[:, None] * reynolds_numbers(sub, both, environment, 0.0)
        fc, fd = values[:, 0], values[:, 1]
        left = fc > fd  # the extremum lies in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        if np.all(b - a < 1e-15):
            break
    return 0.5 * (a + b)


def reynolds_feature_positions(
    states: SegmentStates, environment: Environment, breakpoints: NDArray[np.float64] | None = None
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Positions ``phi`` where the Reynolds number of each segment meets a feature of ``C_D(Re)``.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    environment : Environment
        Its drag coefficient's ``feature_reynolds`` [-] (a table's points, a blend's step
        centres) are the features; a model without them (or that needs no ``Re``) has none.
    breakpoints : ndarray, shape (M, H), optional
        Positions already known to be kinks of the wind (NaN where absent) [-].

    Returns
    -------
    sid : ndarray of int, shape (K,)
        The state of each position.
    phi : ndarray, shape (K,)
        Positions in (0, 1) [-]: every crossing of a feature Reynolds number, and every interior
        extremum of ``Re(phi)`` (where ``|u_a|`` has a minimum, a kink where ``u_a = 0``).

    Notes
    -----
    ``Re = rho |u_a| d / mu`` is monotone between its extrema. They are found per state from
    ``REYNOLDS_SAMPLES`` equal intervals plus the wind's kinks (a sign change of the sampled
    differences) and refined by golden section; each crossing of a feature ``Re_k`` is then
    bracketed between consecutive points of that grid (with the extrema added) and found by
    bisection to round-off, all states and crossings at once. An extremum is missed only when
    two lie within two sample intervals of each other.
    """
    model = environment.drag_coefficient
    features = np.unique(np.asarray(getattr(model, "feature_reynolds", ()), dtype=float))
    features = features[np.isfinite(features) & (features > 0.0)]
    m = len(states)
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0))
    if m == 0 or len(features) == 0 or not model.needs_reynolds:
        return empty
    # the samples, flat (state, phi), sorted per state: equal intervals plus the wind's kinks
    base = np.linspace(0.0, 1.0, REYNOLDS_SAMPLES + 1)
    gsid = np.repeat(np.arange(m, dtype=np.int64), len(base))
    gphi = np.tile(base, m)
    if breakpoints is not None and breakpoints.size:
        ki, kj = np.nonzero(~np.isnan(breakpoints))
        gsid = np.concatenate([gsid, ki.astype(np.int64)])
        gphi = np.concatenate([gphi, breakpoints[ki, kj]])
        order = np.lexsort((gphi, gsid))
        gsid, gphi = gsid[order], gphi[order]
    re = _flat_reynolds(states, environment, gsid, gphi)
    # extrema of the samples: the sampled differences change sign at a point (within a state)
    same = gsid[1:] == gsid[:-1]
    diff = np.where(same, np.diff(re), 0.0)
    turn = np.flatnonzero((diff[:-1] * diff[1:] < 0.0) & same[:-1] & same[1:])
    esid = gsid[turn + 1]
    extrema = _golden_extrema(states, environment, esid, gphi[turn], gphi[turn + 2], np.sign(diff[turn]))
    # the samples with the extrema added
    sid_all = np.concatenate([gsid, esid])
    phi_all = np.concatenate([gphi, extrema])
    re_all = np.concatenate([re, _flat_reynolds(states, environment, esid, extrema)])
    order = np.lexsort((phi_all, sid_all))
    sid_all, phi_all, re_all = sid_all[order], phi_all[order], re_all[order]
    same = sid_all[1:] == sid_all[:-1]
    lo_phi, hi_phi = phi_all[:-1][same], phi_all[1:][same]
    lo_re, hi_re = re_all[:-1][same], re_all[1:][same]
    psid = sid_all[:-1][same]
    # features strictly between the end values of each monotone piece
    small, large = np.minimum(lo_re, hi_re), np.maximum(lo_re, hi_re)
    first = np.searchsorted(features, small, side="right")
    stop = np.searchsorted(features, large, side="left")
    count = np.maximum(stop - first, 0)
    piece = np.repeat(np.arange(len(psid)), count)
    offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    target = features[first[piece] + offset]
    a, b = lo_phi[piece], hi_phi[piece]
    rising = hi_re[piece] > lo_re[piece]
    csid = psid[piece]
    sub = states.take(csid)  # once: the loop evaluates row k of sub at its bracket k
    for _ in range(_ROOT_STEPS):
        mid = 0.5 * (a + b)
        below = reynolds_numbers(sub, mid[:, None], environment, 0.0)[:, 0] < target
        left = below != rising  # the crossing lies in [a, mid]
        b = np.where(left, mid, b)
        a = np.where(left, a, mid)
    crossings = 0.5 * (a + b)
    # features met exactly at a sample point
    hit = np.isin(re_all, features) & (phi_all > 0.0) & (phi_all < 1.0)
    sid_out = np.concatenate([esid, csid, sid_all[hit]])
    phi_out = np.concatenate([extrema, crossings, phi_all[hit]])
    inside = (phi_out > 0.0) & (phi_out < 1.0)
    return sid_out[inside], phi_out[inside]


def _gauss_kronrod(
    states: SegmentStates,
    environment: Environment,
    sid: NDArray[np.int64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """K21 values of ``(D, M1)`` (K, 6), their error ``|K21 - G10|`` (K,), and ``int |f|`` (K,)."""
    centre = 0.5 * (a + b)
    half = 0.5 * (b - a)
    phi = centre[:, None] + half[:, None] * KRONROD_NODES[None, :]
    f = drag_density(states.take(sid), phi, environment)
    g = np.concatenate([f, phi[..., None] * f], axis=-1)
    kronrod = np.einsum("p,kpc->kc", KRONROD_WEIGHTS, g) * half[:, None]
    gauss = np.einsum("p,kpc->kc", GAUSS_WEIGHTS, g) * half[:, None]
    diff = kronrod - gauss
    err = np.linalg.norm(diff[:, :3], axis=-1) + np.linalg.norm(diff[:, 3:], axis=-1)
    absolute = np.einsum("p,kp->k", KRONROD_WEIGHTS, np.linalg.norm(f, axis=-1)) * half
    return kronrod, err, absolute


def _initial_intervals(
    states: SegmentStates, environment: Environment
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """The intervals :func:`reference_load` starts from: state ``sid`` (K,), ends ``a``, ``b`` (K,) [-].

    ``INITIAL_INTERVALS`` equal intervals per state, split at every feature the case defines
    (the wind's kinks, and where Re meets a feature of C_D), built without a loop over states.
    """
    m = len(states)
    kinks = kink_positions(states, environment)
    fsid, fphi = reynolds_feature_positions(states, environment, kinks)
    ksid, kphi = np.nonzero(~np.isnan(kinks))
    equal = np.linspace(0.0, 1.0, INITIAL_INTERVALS + 1)
    points_sid = np.concatenate([np.repeat(np.arange(m), len(equal)), ksid.astype(np.int64), fsid]).astype(
        np.int64
    )
    points = np.concatenate([np.tile(equal, m), kinks[ksid, kphi], fphi])
    order = np.lexsort((points, points_sid))
    points_sid, points = points_sid[order], points[order]
    pair = (points_sid[1:] == points_sid[:-1]) & (points[1:] > points[:-1])
    return points_sid[:-1][pair], points[:-1][pair], points[1:][pair]


def _bisect(
    states: SegmentStates,
    environment: Environment,
    refine: NDArray[np.bool_],
    intervals: tuple[NDArray[Any], ...],
) -> tuple[NDArray[Any], ...]:
    """The intervals ``(sid, a, b, value, err, absolute)`` with each ``refine`` one halved and
    its halves evaluated (:func:`_gauss_kronrod`); the others kept, first."""
    sid, a, b, value, err, absolute = intervals
    mid = 0.5 * (a[refine] + b[refine])
    psid = sid[refine]
    csid = np.concatenate([psid, psid])
    ca = np.concatenate([a[refine], mid])
    cb = np.concatenate([mid, b[refine]])
    cvalue, cerr, cabs = _gauss_kronrod(states, environment, csid, ca, cb)
    keep = ~refine
    return (
        np.concatenate([sid[keep], csid]),
        np.concatenate([a[keep], ca]),
        np.concatenate([b[keep], cb]),
        np.concatenate([value[keep], cvalue]),
        np.concatenate([err[keep], cerr]),
        np.concatenate([absolute[keep], cabs]),
    )


def reference_load(
    states: SegmentStates,
    environment: Environment,
    rtol: float = DEFAULT_RTOL,
    max_intervals: int = 4000,
    max_iterations: int = 200,
) -> ReferenceResult:
    """Reference drag ``D*`` and first moment ``M1*`` of ``M`` segments by adaptive quadrature.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    environment : Environment
        Wind, air and drag-coefficient models.
    rtol : float
        Relative tolerance on ``|D*|`` of the summed error estimate of ``D*`` and ``M1*`` [-].
        Below about 1e-14 round-off dominates and the estimate may not reach it.
    max_intervals : int
        Largest number of intervals per state before it gives up (and says so).
    max_iterations : int
        Largest number of refinement passes.

    Returns
    -------
    ReferenceResult

    Notes
    -----
    Each pass bisects, in every state not yet converged, each interval whose error exceeds the
    state's tolerance divided by its number of intervals (at least one interval does, while the
    sum exceeds the tolerance). The tolerance of a state is ``rtol max(|D*|, 1e-6 int |f_0|)``,
    the floor keeping it finite where the drag along the segment cancels out.

    Examples
    --------
    The note's worked example, ``int_0^1 (8 phi)^2 dphi = 64/3`` in units of ``C_D rho/2 d L``:

    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    >>> ref = reference_load(s, env)
    >>> round(float(ref.load.total[0, 0]) * 3, 12), bool(ref.converged[0])
    (64.0, True)
    """
    m = len(states)
    sid, a, b = _initial_intervals(states, environment)
    value, err, absolute = _gauss_kronrod(states, environment, sid, a, b)

    done_value = np.zeros((m, 6))
    done_err = np.zeros(m)
    done_count = np.zeros(m, dtype=np.int64)
    converged = np.zeros(m, dtype=bool)
    finished = np.zeros(m, dtype=bool)
    min_width = 64 * np.finfo(float).eps

    for iteration in range(max_iterations + 1):
        total = np.stack([np.bincount(sid, value[:, c], minlength=m) for c in range(6)], axis=-1)
        total_err = np.bincount(sid, err, minlength=m)
        total_abs = np.bincount(sid, absolute, minlength=m)
        count = np.bincount(sid, minlength=m)
        live = count > 0
        tol = rtol * np.maximum(np.linalg.norm(total[:, :3], axis=-1), 1e-6 * total_abs)
        ok = live & (total_err <= tol)
        refine = (err > tol[sid] / np.maximum(count[sid], 1)) & ~ok[sid] & ((b - a) > min_width)
        stuck = live & ~ok & (np.bincount(sid, refine, minlength=m) == 0)
        full = live & (count >= max_intervals)
        last = iteration == max_iterations
        close = ok | stuck | full | (live & last)
        if close.any():
            done_value[close] = total[close]
            done_err[close] = total_err[close]
            done_count[close] = count[close]
            converged[close] = ok[close]
            finished |= close
            keep = ~close[sid]
            sid, a, b, value, err, absolute = (x[keep] for x in (sid, a, b, value, err, absolute))
            refine = refine[keep]
        if not refine.any():
            break
        sid, a, b, value, err, absolute = _bisect(
            states, environment, refine, (sid, a, b, value, err, absolute)
        )

    scale = np.linalg.norm(done_value[:, :3], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        estimate = np.where(scale > 0.0, done_err / scale, np.where(done_err > 0.0, np.inf, 0.0))
    load = SegmentLoad(total=done_value[:, :3].copy(), first_moment=done_value[:, 3:].copy())
    return ReferenceResult(load, estimate, converged, done_count, rtol)

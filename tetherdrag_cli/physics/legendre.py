"""Gauss-Legendre nodes and weights in O(n) time and memory, for any ``n``.

numpy's ``leggauss`` (Golub-Welsch: the eigenvalues of a dense ``n x n`` companion matrix, then
one Newton step) takes O(n^2) memory and O(n^3) time: 17 s and 600 MB at ``n = 6000``, 3.2 GB
at 20,000, an allocation of 7 TiB at a million. :func:`gauss_legendre` keeps ``leggauss`` up to
:data:`LEGGAUSS_LARGEST` nodes (the numbers every rule had before, bit for bit) and above it
finds each node by Newton's method in ``theta`` (``x = cos theta``) on an O(1) evaluation of
``P_n(cos theta)``, as Hale and Townsend (2013) do and chebfun's ``legpts`` does for large ``n``:

- away from the ends of [-1, 1] (``(n + 1/2) sin theta >= INTERIOR_START``), Stieltjes'
  expansion (Szego 1975, eq. 8.21.11; Hale & Townsend 2013, eq. 3.2), convergent for
  ``pi/6 < theta < 5 pi/6`` and an asymptotic series, summed to below the round-off, beyond:

  ``P_n(cos theta) = C_n sum_m h_m cos(alpha_m) / (2 sin theta)^(m + 1/2)``,
  ``alpha_m = (n + m + 1/2) theta - (m + 1/2) pi/2``,
  ``h_m = h_(m-1) (m - 1/2)^2 / (m (n + m + 1/2))``, ``h_0 = 1``,
  ``C_n = (4/pi) prod_(j=1..n) j / (j + 1/2)``;
- at the few nodes near the ends (about eight at each), the exact cosine series
  ``P_n(cos theta) = sum_(k=0..n) g_k g_(n-k) cos((n - 2k) theta)``, ``g_k = (2k)! / (4^k k!^2)``
  (Szego 1975, eq. 4.9.19), all of whose coefficients are positive and sum to 1: O(n) each.

Newton starts from the Bessel-zero approximation ``theta_k = psi + (psi cot psi - 1) / (8 psi
rho^2)``, ``psi = j_(0,k) / rho``, ``rho = n + 1/2`` (Olver 1974; Hale & Townsend eq. 3.9),
accurate to O(n^-4), and converges in two or three steps. The weights are
``w_k = 2 / (dP_n/dtheta)^2`` at the nodes. Only the half ``theta <= pi/2`` is computed; the rule
is symmetric. A million nodes take about a second and some 50 MB.

References
----------
N. Hale and A. Townsend, "Fast and accurate computation of Gauss-Legendre and Gauss-Jacobi
quadrature nodes and weights", SIAM J. Sci. Comput. 35 (2013) A652-A674.
G. Szego, *Orthogonal Polynomials*, 4th ed., AMS, 1975.
F. W. J. Olver, *Asymptotics and Special Functions*, Academic Press, 1974.
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

#: Up to this many nodes numpy's ``leggauss`` is used, as before (O(n^3): 2 ms at 100 nodes); it
#: is also the threshold above which Bogaert (2014) and chebfun use asymptotic formulas.
LEGGAUSS_LARGEST = 100
#: Nodes with ``(n + 1/2) sin theta`` at least this use Stieltjes' expansion: its terms shrink
#: by about ``m / (2 (n + 1/2) sin theta)`` each, so the smallest term there is ``~e^-50``.
INTERIOR_START = 25.0
#: Most terms of Stieltjes' expansion summed (enough at ``INTERIOR_START``).
MOST_TERMS = 60
#: A term of the expansion below this fraction of the first ends the sum at a node.
TERM_TOLERANCE = 1e-18
#: Newton steps at most; two or three reach the round-off from the Bessel-zero start.
NEWTON_STEPS = 8
#: Indices ``k`` of the cosine series' ``g_k`` computed exactly (as ``C(2k, k) / 4^k``); above,
#: from the asymptotic series of ``Gamma(k + 1/2) / Gamma(k + 1)``.
EXACT_COEFFICIENTS = 64
#: Terms of the cosine series summed at once (memory: a few arrays of this length per node).
SERIES_BLOCK = 1 << 18

#: The first zeros ``j_(0,k)`` of the Bessel function ``J_0`` (Abramowitz & Stegun, table 9.5;
#: scipy's ``jn_zeros(0, 10)``, a test checks them): the start of Newton's method at the nodes
#: nearest the ends.
BESSEL_ZEROS = (
    2.4048255576957724,
    5.520078110286311,
    8.653727912911013,
    11.791534439014281,
    14.930917708487787,
    18.071063967910924,
    21.21163662987926,
    24.352471530749302,
    27.493479132040253,
    30.634606468431976,
)
#: Nodes kept of the rules built last (a graded rule asks for the same panel sizes state after
#: state): 16 MB at most.
CACHED_NODES = 1 << 20
_RULES: OrderedDict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = OrderedDict()

# Bernoulli numbers B_2 .. B_16.
_BERNOULLI = {
    2: Fraction(1, 6),
    4: Fraction(-1, 30),
    6: Fraction(1, 42),
    8: Fraction(-1, 30),
    10: Fraction(5, 66),
    12: Fraction(-691, 2730),
    14: Fraction(7, 6),
    16: Fraction(-3617, 510),
}
#: ``ln(Gamma(x + 1/2) / Gamma(x + 1)) + ln(x) / 2 = sum_j d_j x^-j`` (j odd), from the Stirling
#: series ``ln Gamma(x + a) ~ (x + a - 1/2) ln x - x + ln(2 pi)/2 + sum_j (-1)^(j+1) B_(j+1)(a)
#: / (j (j+1) x^j)`` with ``B_(j+1)(1/2) = (2^-j - 1) B_(j+1)`` and ``B_(j+1)(1) = B_(j+1)``:
#: ``-1/8, 1/192, -1/640, 17/14336, ...``.
_RATIO_SERIES = tuple(
    (j, float((Fraction(1, 2**j) - 2) * _BERNOULLI[j + 1] / (j * (j + 1)))) for j in range(1, 16, 2)
)


def central_binomial_ratio(k: NDArray[np.int64]) -> NDArray[np.float64]:
    """``g_k = (2k)! / (4^k k!^2) = Gamma(k + 1/2) / (sqrt(pi) Gamma(k + 1))`` [-], to ~2 ulp.

    Exact (correctly rounded) for ``k < EXACT_COEFFICIENTS``; above, ``(pi k)^-1/2 exp(sum_j
    d_j k^-j)`` from the Stirling series (its terms fall below 1e-30 there).

    Examples
    --------
    >>> central_binomial_ratio(np.array([0, 1, 2])).tolist()
    [1.0, 0.5, 0.375]
    """
    k = np.asarray(k, dtype=np.int64)
    out = np.empty(k.shape)
    small = k < EXACT_COEFFICIENTS
    out[small] = [math.comb(2 * int(j), int(j)) / 4 ** int(j) for j in k[small]]
    x = k[~small].astype(float)
    inverse = 1.0 / x
    square = inverse * inverse
    series = np.zeros_like(x)
    for _, d in reversed(_RATIO_SERIES):  # odd powers: inverse * (d_1 + square * (d_3 + ...))
        series = d + square * series
    series *= inverse
    out[~small] = np.exp(series) / np.sqrt(np.pi * x)
    return out


def bessel_zero_guess(n: int, count: int) -> NDArray[np.float64]:
    """``theta_k``, ``k = 1..count``, of the zeros of ``P_n(cos theta)`` to O(n^-4) [rad].

    ``psi + (psi cot psi - 1) / (8 psi rho^2)``, ``psi = j_(0,k) / rho``, ``rho = n + 1/2``; the
    zeros ``j_(0,k)`` of ``J_0`` from :data:`BESSEL_ZEROS`, McMahon's expansion above (to 1e-10).
    """
    k = np.arange(1, count + 1, dtype=float)
    beta = (k - 0.25) * np.pi
    zeros = beta + 1.0 / (8.0 * beta) - 31.0 / (384.0 * beta**3) + 3779.0 / (15360.0 * beta**5)
    first = min(count, len(BESSEL_ZEROS))
    zeros[:first] = BESSEL_ZEROS[:first]
    rho = n + 0.5
    psi = zeros / rho
    return psi + (psi / np.tan(psi) - 1.0) / (8.0 * psi * rho**2)


def stieltjes(n: int, theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``P_n(cos theta) / C_n`` and its derivative in ``theta`` by Stieltjes' expansion.

    ``theta`` increasing and ``(n + 1/2) sin theta >= INTERIOR_START``; each node sums the terms
    until they fall below ``TERM_TOLERANCE`` of the first (the nodes nearest the end need the
    most, so the terms are summed over a shrinking leading part of the array).
    """
    sin, cos = np.sin(theta), np.cos(theta)
    cot = cos / sin
    ratio = 1.0 / (2.0 * sin)  # decreasing along theta
    first = np.sqrt(ratio)  # (2 sin theta)^-1/2
    alpha = (n + 0.5) * theta - 0.25 * np.pi
    c, s = np.cos(alpha), np.sin(alpha)
    value = first * c
    slope = first * (-(n + 0.5) * s - 0.5 * cot * c)
    size = first.copy()  # (2 sin theta)^-(m + 1/2) on the nodes still summing
    h = 1.0
    for m in range(1, MOST_TERMS):
        h *= (m - 0.5) ** 2 / (m * (n + m + 0.5))
        live = len(size)
        size = size * ratio[:live]
        # nodes whose term (relative to the first) is still above the tolerance: a leading part
        live = int(np.count_nonzero(h * size / first[:live] >= TERM_TOLERANCE))
        if live == 0:
            break
        size = size[:live]
        # alpha_m = alpha_(m-1) + theta - pi/2: (cos, sin) rotated by theta, then by -pi/2
        sin_l, cos_l = sin[:live], cos[:live]
        c, s = s[:live] * cos_l + c[:live] * sin_l, -(c[:live] * cos_l - s[:live] * sin_l)
        term = h * size
        value[:live] += term * c
        slope[:live] += term * (-(n + m + 0.5) * s - (m + 0.5) * cot[:live] * c)
    return value, slope


@dataclass(frozen=True)
class CosineSeries:
    """The cosine series of ``P_n(cos theta)``, folded: ``sum_k c_k cos(f_k theta)`` over
    ``k <= n/2``, ``f_k = n - 2k``, ``c_k = 2 g_k g_(n-k)`` (``g_(n/2)^2`` for ``k = n/2``).

    Parameters
    ----------
    n : int
        The degree.
    coefficient, frequency : ndarray, shape (n // 2 + 1,)
        ``c_k`` and ``f_k`` [-].
    """

    n: int
    coefficient: NDArray[np.float64]
    frequency: NDArray[np.float64]

    @classmethod
    def of(cls, n: int) -> CosineSeries:
        """The series of ``P_n``: O(n) numbers."""
        k = np.arange(n // 2 + 1)
        coefficient = 2.0 * central_binomial_ratio(k) * central_binomial_ratio(n - k)
        if n % 2 == 0:
            coefficient[-1] *= 0.5
        return cls(n, coefficient, (n - 2 * k).astype(float))

    def __call__(self, theta: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``P_n(cos theta)`` and ``dP_n/dtheta`` at each ``theta`` (O(n) each, in blocks)."""
        value = np.zeros(theta.shape)
        slope = np.zeros(theta.shape)
        for start in range(0, len(self.coefficient), SERIES_BLOCK):
            c = self.coefficient[start : start + SERIES_BLOCK]
            f = self.frequency[start : start + SERIES_BLOCK]
            cf = c * f
            for i, t in enumerate(theta):
                angle = f * t
                value[i] += c @ np.cos(angle)
                slope[i] -= cf @ np.sin(angle)
        return value, slope


def _newton(
    evaluate: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]],
    n: int,
    theta: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Newton's method on ``evaluate(theta) -> (f, df/dtheta)``, ``f`` a multiple of
    ``P_n(cos theta)``: the zeros and ``df/dtheta`` there.

    The slope at the last point is carried to the zero by the Legendre equation
    ``f'' = -cot(theta) f' - n (n + 1) f`` (to second order in the last step, far below the
    round-off), so that the last step costs no evaluation.
    """
    for _ in range(NEWTON_STEPS):
        value, slope = evaluate(theta)
        step = value / slope
        curvature = -slope / np.tan(theta) - n * (n + 1.0) * value
        theta = theta - step
        slope = slope - step * curvature
        if np.all(np.abs(step) <= 4.0 * np.spacing(theta)):
            break
    return theta, slope


def gauss_legendre(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Legendre nodes and weights on [0, 1], ``n`` nodes, increasing.

    Exact for polynomials of degree ``2n - 1``; the weights sum to 1. numpy's ``leggauss``
    mapped to [0, 1] for ``n <= LEGGAUSS_LARGEST``, O(n) time and memory above (module text).
    The arrays are read-only: the last rules built are kept (``CACHED_NODES``) and shared.

    Examples
    --------
    >>> nodes, weights = gauss_legendre(1000)
    >>> round(float(weights.sum()), 14), round(float(weights @ nodes**1999 * 2000), 12)
    (1.0, 1.0)
    """
    if n < 1:
        raise ValueError(f"Gauss-Legendre needs n >= 1, got {n}")
    n = int(n)
    if n in _RULES:
        _RULES.move_to_end(n)
        return _RULES[n]
    if n <= LEGGAUSS_LARGEST:
        x, w = np.polynomial.legendre.leggauss(n)
        rule = 0.5 * (x + 1.0), 0.5 * w
    else:
        rule = newton_rule(n)
    for array in rule:
        array.flags.writeable = False  # shared by every caller through the cache
    _RULES[n] = rule
    while sum(len(nodes) for nodes, _ in _RULES.values()) > CACHED_NODES:
        _RULES.popitem(last=False)
    return rule


def newton_rule(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ``n``-node Gauss-Legendre rule on [0, 1] by Newton's method (module text), any ``n >= 1``.

    :func:`gauss_legendre` uses it above ``LEGGAUSS_LARGEST`` nodes; below, it is the check of
    the method against ``leggauss``.
    """
    half = n // 2
    theta = bessel_zero_guess(n, half)
    rho = n + 0.5
    ends = int(np.searchsorted(rho * np.sin(theta), INTERIOR_START))
    series = CosineSeries.of(n)  # the first node of every rule is near the end
    theta[:ends], end_slope = _newton(series, n, theta[:ends])
    theta[ends:], interior_slope = _newton(functools.partial(stieltjes, n), n, theta[ends:])
    # C_n = (4/pi) prod j/(j + 1/2) = 2 / (pi (n + 1/2) g_n)
    c_n = 2.0 / (np.pi * rho * float(central_binomial_ratio(np.array([n]))[0]))
    slope = np.concatenate([end_slope, c_n * interior_slope])
    weight = 1.0 / slope**2  # 2 / (dP/dtheta)^2 on [-1, 1], halved on [0, 1]
    low = np.sin(0.5 * theta) ** 2  # (1 - cos theta) / 2: the nodes below 1/2, in full precision
    middle_node, middle_weight = np.empty(0), np.empty(0)
    if n % 2:  # theta = pi/2, x = 0
        centre = np.array([0.5 * np.pi])
        c_slope = c_n * stieltjes(n, centre)[1] if rho >= INTERIOR_START else series(centre)[1]
        middle_node, middle_weight = np.array([0.5]), 1.0 / c_slope**2
    nodes = np.concatenate([low, middle_node, 1.0 - low[::-1]])
    weights = np.concatenate([weight, middle_weight, weight[::-1]])
    return nodes, weights


__all__ = ["LEGGAUSS_LARGEST", "gauss_legendre"]

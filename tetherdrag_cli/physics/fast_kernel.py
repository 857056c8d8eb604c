"""The compiled loop of :mod:`tetherdrag_cli.physics.fast` (imports numba; loaded only on use).

The states are taken in blocks of :data:`BLOCK` (the last one padded with a copy of its first
state), and every loop inside a block runs over the block's states with a fixed trip count, so
that LLVM vectorises it and every state goes through exactly the same instructions wherever it
sits: the results do not depend on how the states are chunked. Per quadrature node ``phi_i``
(weight ``w_i``) and state:

- the wind speed ``u(z)``, with the power law's ``(z/z_ref)^alpha`` as ``exp(alpha log(z/z_ref))``
  and the log law's ``ln(z/z0)`` by :func:`_log_block` and :func:`_exp_block`, written with
  arithmetic and bit operations only, so that they vectorise too (numba would call libm's
  scalar ``pow`` and ``log``); both are accurate to about 2 ulp;
- the note's element drag (eqs. 5-10) with one square root and no division:
  ``|u_a|_eps l_perp,i = sqrt(|t x u_a|^2 + L^2 eps^2 + (eps / w_i)^2 |u_a|_eps^2)`` [m^2/s], the
  product of eq. (8) and of eq. (9) for the whole segment smoothed by ``eps / w_i`` (``N_E eps``
  for the midpoint rule, as :func:`~tetherdrag_cli.physics.elements.element_drag`), so
  ``f_i = C_D (rho/2) d w_i |u_a|_eps l_perp,i u_a`` [N];
- the sums ``D = sum f_i`` and ``M1 = sum phi_i f_i`` [N], in the order of the nodes.

Then the moment ``tau = t x (M1 - D/2)`` [N m] and the node forces of the split rule, per state.
The compiler may not reorder floating-point operations (no ``reassoc``, no ``contract``): the
numbers are IEEE arithmetic in the order written, the same in every lane of a vector.
"""

from __future__ import annotations

import numba
import numpy as np

#: States per block (a multiple of any vector width).
BLOCK = 64
#: Rows of the loop's scratch array: 25 per-state quantities of a block and its 4 x 3 results.
SCRATCH_ROWS = 37
#: Floating-point liberties of the loop: the sign of a zero may differ, and a product followed
#: by a sum may be fused into one rounding (FMA), which the vector units do in one instruction.
FASTMATH = {"nsz", "contract"}
#: The heights along the segment without FMA: ``z = z_l + phi t_z`` cancels near the ground, so
#: a different rounding there would show in the power law's ``z^alpha``; computed as numpy does.
FASTMATH_EXACT = {"nsz"}

# ln 2 split in a part with trailing zeros (k ln2_hi is exact for |k| < 2^20) and the rest
# (fdlibm's e_log.c and e_exp.c).
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
LOG2_E = 1.44269504088896338700e00
#: Bits of sqrt(2) as a float64: mantissas above it are halved so that m is in [sqrt(1/2), sqrt(2)).
SQRT2_BITS = 0x3FF6A09E667F3BCD
MANTISSA_MASK = (1 << 52) - 1
EXPONENT_ONE = 1023 << 52
#: Smallest and largest arguments of :func:`_log_block` (normal floats), and the exponents
#: :func:`_exp_block` clamps to (its result stays a normal float).
LOG_MIN = 2.2250738585072014e-308
LOG_MAX = 1.7976931348623157e308
EXP_MIN = -708.0
EXP_MAX = 709.0


#: Coefficients of the series of :func:`_log_block`, highest first: ``1/23, 1/21, ..., 1/3``
#: (``atanh(s)/s - 1 = sum s^(2k) / (2k + 1)`` in ``z = s^2``).
LOG_SERIES = tuple(1.0 / k for k in range(23, 2, -2))
#: Coefficients of the series of :func:`_exp_block` after its leading ``1 + r``, highest first:
#: ``1/13!, 1/12!, ..., 1/2!, 1`` (``exp(r) = 1 + r (1 + r/2! + ... + r^12/13!)``).
EXP_SERIES = (
    1.0 / 6227020800.0, 1.0 / 479001600.0, 1.0 / 39916800.0, 1.0 / 3628800.0, 1.0 / 362880.0,
    1.0 / 40320.0, 1.0 / 5040.0, 1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0,
)  # fmt: skip


@numba.njit(inline="always", nogil=True, fastmath=FASTMATH, error_model="numpy")
def _horner(x, coefficients):  # pragma: no cover - compiled
    """``c_0 x^n + ... + c_n`` by Horner's rule, ``p = c_k + x p`` from ``p = c_0``: the same
    operations in the same order as written out (a tuple of constants: the loop unrolls)."""
    p = coefficients[0]
    for k in range(1, len(coefficients)):
        p = coefficients[k] + x * p
    return p


@numba.njit(cache=True, nogil=True, fastmath=FASTMATH_EXACT, error_model="numpy")
def _heights(z_low, t2, phi, out):  # pragma: no cover - compiled
    """``out[j] = z_low[j] + phi t2[j]`` [m], rounded twice as numpy rounds it."""
    for j in range(out.shape[0]):
        out[j] = z_low[j] + phi * t2[j]


@numba.njit(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy")
def _log_block(x, out, mantissa, exponent):  # pragma: no cover - compiled
    """``out[j] = ln(x[j])`` for ``x[j]`` in [LOG_MIN, LOG_MAX]; ``mantissa`` and ``exponent``
    are scratch arrays of the same length.

    ``x = 2^k m`` with ``m`` in [sqrt(1/2), sqrt(2)); ``ln m = 2 atanh(s)``, ``s = (m-1)/(m+1)``,
    ``|s| <= 0.172``, by its series to ``s^23`` (truncation below 1e-18 relative).
    """
    n = x.shape[0]
    bits = x.view(np.int64)
    mbits = mantissa.view(np.int64)
    for j in range(n):
        b = bits[j]
        k = (b >> 52) - 1023
        mb = (b & MANTISSA_MASK) | EXPONENT_ONE
        big = mb > SQRT2_BITS
        mb = mb - (np.int64(big) << 52)
        mbits[j] = mb
        exponent[j] = np.float64(k + np.int64(big))
    for j in range(n):
        f = mantissa[j] - 1.0  # exact (Sterbenz)
        s = f / (2.0 + f)
        z = s * s
        p = _horner(z, LOG_SERIES)
        two_s = s + s
        k = exponent[j]
        out[j] = k * LN2_HI + (two_s + (two_s * z * p + k * LN2_LO))


@numba.njit(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy")
def _exp_block(y, out, scale):  # pragma: no cover - compiled
    """``out[j] = exp(y[j])`` for ``y[j]`` clamped to [EXP_MIN, EXP_MAX]; ``scale`` is scratch.

    ``y = n ln 2 + r``, ``|r| <= 0.347`` (Cody and Waite's reduction), ``exp(r)`` by its Taylor
    series to ``r^13`` (truncation below 1e-17 relative), times ``2^n`` built from its bits.
    """
    n = y.shape[0]
    sbits = scale.view(np.int64)
    for j in range(n):
        v = y[j]
        v = EXP_MIN if v < EXP_MIN else v
        v = EXP_MAX if v > EXP_MAX else v
        k = np.floor(v * LOG2_E + 0.5)
        r = (v - k * LN2_HI) - k * LN2_LO
        p = _horner(r, EXP_SERIES)
        out[j] = 1.0 + r * p
        sbits[j] = (np.int64(k) + 1023) << 52
    for j in range(n):
        out[j] = out[j] * scale[j]


@numba.njit(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy")
def fused_loop(
    qu,
    ql,
    vu,
    vl,
    diameter,
    wind_code,
    wind,
    direction,
    density,
    cd,
    nodes,
    weights,
    epsilon,
    rule_code,
    want,
    out,
    first,
    one_rule,
    scratch,
    status,
):  # pragma: no cover - compiled; tested through fast.model_forces
    """The three models' loads and node forces of ``M`` states; see ``fast.fused_forces``.

    ``out[target, quantity, i]`` (targets split, single, multi; quantities total, moment,
    upper, lower) and ``first[model, i]`` (``M1`` of the one-element model and of the rule).
    ``one_rule`` is ``[[0.5], [1.0]]``, the node and weight of the one-element models, and
    ``scratch`` has shape (:data:`SCRATCH_ROWS`, :data:`BLOCK`): the loop allocates nothing, so
    its machine code needs no runtime (:mod:`~tetherdrag_cli.system.compiled`). ``status[0]``
    is set to the number of values written to ``out`` that are not finite (NaN or infinite).
    """
    m = qu.shape[0]
    nb = BLOCK
    eps2 = epsilon * epsilon
    u_ref = wind[0]
    z_ref = wind[1]
    shape = wind[2]
    log_ref = wind[3]
    w0 = direction[0]
    w1 = direction[1]
    w2 = direction[2]
    half_density = 0.5 * density
    one_nodes = one_rule[0]
    one_weights = one_rule[1]
    # Per-state data of a block, structure of arrays (rows of the scratch array).
    t0 = scratch[0]
    t1 = scratch[1]
    t2 = scratch[2]
    z_low = scratch[3]
    v0 = scratch[4]
    v1 = scratch[5]
    v2 = scratch[6]
    d0 = scratch[7]
    d1 = scratch[8]
    d2 = scratch[9]
    lsq = scratch[10]
    leps = scratch[11]
    dscale = scratch[12]
    s0 = scratch[13]
    s1 = scratch[14]
    s2 = scratch[15]
    p0 = scratch[16]
    p1 = scratch[17]
    p2 = scratch[18]
    speed = scratch[19]
    height = scratch[20]
    arg = scratch[21]
    res = scratch[22]
    scratch_a = scratch[23]
    scratch_b = scratch[24]
    if wind_code == 1:
        inv_ref = 1.0 / z_ref
    else:
        inv_ref = 1.0 / shape
    log_scale = u_ref / log_ref
    nonfinite = 0
    for b in range(0, m, nb):
        valid = min(nb, m - b)
        for j in range(nb):
            i = b + j if j < valid else b
            t0[j] = qu[i, 0] - ql[i, 0]
            t1[j] = qu[i, 1] - ql[i, 1]
            t2[j] = qu[i, 2] - ql[i, 2]
            z_low[j] = ql[i, 2]
            v0[j] = vl[i, 0]
            v1[j] = vl[i, 1]
            v2[j] = vl[i, 2]
            d0[j] = vu[i, 0] - vl[i, 0]
            d1[j] = vu[i, 1] - vl[i, 1]
            d2[j] = vu[i, 2] - vl[i, 2]
            dscale[j] = cd * (half_density * diameter[i])
        for j in range(nb):
            lsq[j] = t0[j] * t0[j] + t1[j] * t1[j] + t2[j] * t2[j]
            leps[j] = lsq[j] * eps2
        for model in range(2):  # 0: the one element of 'split'/'single'; 1: the rule of 'multi'
            if model == 0 and want[0] == 0 and want[1] == 0:
                continue
            if model == 1 and want[2] == 0:
                continue
            phis = one_nodes if model == 0 else nodes
            ws = one_weights if model == 0 else weights
            for j in range(nb):
                s0[j] = 0.0
                s1[j] = 0.0
                s2[j] = 0.0
                p0[j] = 0.0
                p1[j] = 0.0
                p2[j] = 0.0
            for k in range(phis.shape[0]):
                phi = phis[k]
                w = ws[k]
                smooth = (epsilon / w) * (epsilon / w)
                if wind_code == 0:
                    for j in range(nb):
                        speed[j] = u_ref
                elif wind_code == 1:  # u_ref (z / z_ref)^alpha above the ground, 0 at and below
                    _heights(z_low, t2, phi, height)
                    for j in range(nb):
                        x = height[j] * inv_ref
                        x = LOG_MIN if x < LOG_MIN else x
                        arg[j] = LOG_MAX if x > LOG_MAX else x
                    _log_block(arg, res, scratch_a, scratch_b)
                    for j in range(nb):
                        res[j] = shape * res[j]
                    _exp_block(res, arg, scratch_a)
                    for j in range(nb):
                        speed[j] = u_ref * arg[j] if height[j] > 0.0 else 0.0
                else:  # u_ref ln(max(z, z0) / z0) / ln(z_ref / z0)
                    _heights(z_low, t2, phi, height)
                    for j in range(nb):
                        z = height[j]
                        zc = z if z > shape else shape
                        x = zc * inv_ref
                        arg[j] = LOG_MAX if x > LOG_MAX else x
                    _log_block(arg, res, scratch_a, scratch_b)
                    for j in range(nb):
                        speed[j] = log_scale * res[j]
                for j in range(nb):
                    u = speed[j]
                    a0 = u * w0 - (v0[j] + phi * d0[j])
                    a1 = u * w1 - (v1[j] + phi * d1[j])
                    a2 = u * w2 - (v2[j] + phi * d2[j])
                    speed_sq = a0 * a0 + a1 * a1 + a2 * a2 + eps2
                    c0 = a1 * t2[j] - a2 * t1[j]
                    c1 = a2 * t0[j] - a0 * t2[j]
                    c2 = a0 * t1[j] - a1 * t0[j]
                    # |u_a|_eps l_perp: eq. (8) times eq. (9), one square root, no division
                    g = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2 + leps[j] + smooth * speed_sq)
                    scale = dscale[j] * w * g
                    f0 = scale * a0
                    f1 = scale * a1
                    f2 = scale * a2
                    s0[j] += f0
                    s1[j] += f1
                    s2[j] += f2
                    p0[j] += phi * f0
                    p1[j] += phi * f1
                    p2[j] += phi * f2
            for target in range(3):
                if want[target] == 0 or (model == 0) != (target < 2):
                    continue
                code = 2 if target == 0 else rule_code
                for j in range(nb):
                    # tau = t x (M1 - D/2), the physical moment about the midpoint
                    r0 = p0[j] - 0.5 * s0[j]
                    r1 = p1[j] - 0.5 * s1[j]
                    r2 = p2[j] - 0.5 * s2[j]
                    m0 = t1[j] * r2 - t2[j] * r1
                    m1 = t2[j] * r0 - t0[j] * r2
                    m2 = t0[j] * r1 - t1[j] * r0
                    h0 = 0.5 * s0[j]
                    h1 = 0.5 * s1[j]
                    h2 = 0.5 * s2[j]
                    scratch[25, j] = s0[j]
                    scratch[26, j] = s1[j]
                    scratch[27, j] = s2[j]
                    scratch[28, j] = m0
                    scratch[29, j] = m1
                    scratch[30, j] = m2
                    if code == 0:  # equivalent: D/2 +- (tau x t) / L^2
                        inv = 1.0 / lsq[j]
                        o0 = (m1 * t2[j] - m2 * t1[j]) * inv
                        o1 = (m2 * t0[j] - m0 * t2[j]) * inv
                        o2 = (m0 * t1[j] - m1 * t0[j]) * inv
                        scratch[31, j] = h0 + o0
                        scratch[32, j] = h1 + o1
                        scratch[33, j] = h2 + o2
                        scratch[34, j] = h0 - o0
                        scratch[35, j] = h1 - o1
                        scratch[36, j] = h2 - o2
                    elif code == 1:  # lever: M1 and D - M1
                        scratch[31, j] = p0[j]
                        scratch[32, j] = p1[j]
                        scratch[33, j] = p2[j]
                        scratch[34, j] = s0[j] - p0[j]
                        scratch[35, j] = s1[j] - p1[j]
                        scratch[36, j] = s2[j] - p2[j]
                    else:  # half (and rules applied afterwards, which overwrite these)
                        scratch[31, j] = h0
                        scratch[32, j] = h1
                        scratch[33, j] = h2
                        scratch[34, j] = h0
                        scratch[35, j] = h1
                        scratch[36, j] = h2
                for j in range(valid):
                    for q in range(4):
                        for c in range(3):
                            v = scratch[25 + 3 * q + c, j]
                            out[target, q, b + j, c] = v
                            if v - v != 0.0:  # NaN for NaN and infinities, 0 for every finite v
                                nonfinite += 1
            for j in range(valid):
                first[model, b + j, 0] = p0[j]
                first[model, b + j, 1] = p1[j]
                first[model, b + j, 2] = p2[j]
    status[0] = nonfinite


def build_entry():  # type: ignore[no-untyped-def]
    """:func:`fused_loop` as a C function (a numba ``cfunc``) of pointers and numbers, compiled
    now; :mod:`~tetherdrag_cli.system.compiled` keeps its machine code. Arguments in the order of
    :data:`~tetherdrag_cli.physics.fast.ENTRY_ARGUMENTS`: ``M``, the four (M, 3) and the (M,)
    state arrays, the wind code, wind (4,), direction (3,), density, C_D, ``K``, nodes (K,),
    weights (K,), eps, the rule code, want (3,) as int64, out (3, 4, M, 3), first (2, M, 3),
    one_rule (2, 1), scratch (:data:`SCRATCH_ROWS`, :data:`BLOCK`) and status (1,) as int64,
    all C-contiguous."""
    from numba import carray, types

    f64 = types.CPointer(types.float64)
    i64 = types.CPointer(types.int64)
    signature = types.void(
        types.int64, f64, f64, f64, f64, f64, types.int64, f64, f64, types.float64, types.float64,
        types.int64, f64, f64, types.float64, types.int64, i64, f64, f64, f64, f64, i64,
    )  # fmt: skip

    def entry(m, qu, ql, vu, vl, d, wind_code, wind, direction, density, cd, k, nodes, weights,
              epsilon, rule_code, want, out, first, one_rule, scratch, status):  # fmt: skip  # pragma: no cover
        fused_loop(
            carray(qu, (m, 3)),
            carray(ql, (m, 3)),
            carray(vu, (m, 3)),
            carray(vl, (m, 3)),
            carray(d, (m,)),
            wind_code,
            carray(wind, (4,)),
            carray(direction, (3,)),
            density,
            cd,
            carray(nodes, (k,)),
            carray(weights, (k,)),
            epsilon,
            rule_code,
            carray(want, (3,)),
            carray(out, (3, 4, m, 3)),
            carray(first, (2, m, 3)),
            carray(one_rule, (2, 1)),
            carray(scratch, (SCRATCH_ROWS, BLOCK)),
            carray(status, (1,)),
        )

    return numba.cfunc(signature, nopython=True, fastmath=FASTMATH, error_model="numpy")(entry)

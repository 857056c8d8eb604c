"""Each peer's own tether-drag formula, written from its public source, for the tests only.

Plain Python, one particle (node) at a time, in each peer's own variables, sharing nothing with
the package. A straight tether from ``ql`` to ``qu`` (velocities ``vl``, ``vu``, linear along it)
is discretised the way each peer discretises it; every function returns the positions ``phi``
of the peer's particles along the tether (0 at the lower end, 1 at the upper) and the drag
force on each particle [N], in the physical sign (KPS4 stores the opposite sign; Makani computes
``Vg - wind`` and negates). :func:`lump` turns particle forces into the two end-node forces by
linear interpolation, which is what a straight segment's shape functions do.

Sources (read with the search tool; quoted in the docstrings):
- KiteModels.jl ``src/KPS4.jl``, ``calc_drag_forces``: per segment, ``v_apparent = v_wind_tether
  - 0.5 (vel1 + vel2)``, ``v_app_perp = v_apparent - (v_apparent . unit_vector) unit_vector``,
  ``half_drag_force = 0.25 rho cd_tether |v_app_perp| (norm1 d_tether) v_app_perp`` on each of
  the two particles; ``v_wind_tether`` at the segment's mean height, which KPS4 clamps to at
  least 6 m (``clamp``). KPS3: one ``v_wind_tether`` for the whole tether.
- KiteModels.jl ``src/mtk_model.jl`` (SymbolicAWEModel), ``force_eqs!``: ``height = max(0,
  mean z)``, ``segment_vel = 0.5 (vel[p1] + vel[p2])``, ``va = wind_vel - segment_vel``,
  ``area = len d``, ``app_perp_vel = va - (va . unit_vec) unit_vec``, ``drag_force = 0.5 rho
  cd_tether |va| area app_perp_vel``, half to each point (``F .+= 0.5 drag_force``).
- MoorDyn ``source/Line.cpp``, ``getStateDeriv``: at node ``i`` of ``0..N``, ``vi = U[i] -
  rd[i]``, ``vq = (vi . q[i]) q[i]``, ``vp = vi - vq``, ``Dp[i] = 0.25 |vp| rho Cdn d (l[i] +
  l[i-1]) vp`` and ``Dq[i] = 0.25 |vq| rho Cdt pi d (l[i] + l[i-1]) vq``, the end nodes with
  one segment's length only; ``l`` the unstretched segment lengths (here equal to the stretched).
- Makani ``sim/models/tether.cc``, ``CalcAeroForceNode``/``CalcAeroForceSeg``: nodes at the
  element midpoints (``GetEndIndex``: the last node half a segment from the end); node ``i``
  spans from the centre of the segment before it (or the start) to the centre of the one after
  it (or the end); ``Vg_app_normal = (Vg - wind) - ((Vg - wind) . hat) hat``, ``F = -0.5 rho
  section_drag_coeff outer_diameter |span| |Vg_app_normal| Vg_app_normal``; the end points
  carry no aerodynamic force. (Its dropping of the first node when the first segment is shorter
  than ``stiff_len_lim`` is not reproduced: the tether here is fully paid out.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

Vec = Sequence[float]
Wind = Callable[[float], list[float]]


def _lin(a: Vec, b: Vec, s: float) -> list[float]:
    return [a[k] + s * (b[k] - a[k]) for k in range(3)]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm(a: Vec) -> float:
    return math.sqrt(_dot(a, a))


def _perp(v: Vec, unit: Vec) -> list[float]:
    c = _dot(v, unit)
    return [v[k] - c * unit[k] for k in range(3)]


def power_wind(u_ref: float, alpha: float, z_ref: float = 10.0, direction: Vec = (1.0, 0.0, 0.0)) -> Wind:
    """``u_ref (z / z_ref)^alpha`` along ``direction`` (unit), zero at and below the ground."""

    def wind(z: float) -> list[float]:
        u = u_ref * (z / z_ref) ** alpha if z > 0.0 else 0.0
        return [u * direction[k] for k in range(3)]

    return wind


def kps4(
    qu: Vec,
    ql: Vec,
    vu: Vec,
    vl: Vec,
    d: float,
    n: int,
    wind: Wind,
    rho: float,
    cd: float,
    clamp: float | None = None,
    single_wind: list[float] | None = None,
) -> tuple[list[float], list[list[float]]]:
    """KPS4's tether: ``n`` segments, ``n + 1`` particles; ``clamp`` the minimum height of the
    wind (6 m in KPS4), ``single_wind`` one wind vector for every segment (KPS3)."""
    phis = [i / n for i in range(n + 1)]
    pos = [_lin(ql, qu, p) for p in phis]
    vel = [_lin(vl, vu, p) for p in phis]
    forces = [[0.0, 0.0, 0.0] for _ in phis]
    for i in range(n):
        segment = [pos[i + 1][k] - pos[i][k] for k in range(3)]
        norm1 = _norm(segment)
        unit_vector = [x / norm1 for x in segment]
        height = 0.5 * (pos[i][2] + pos[i + 1][2])
        if clamp is not None:
            height = max(height, clamp)
        v_wind_tether = single_wind if single_wind is not None else wind(height)
        v_apparent = [v_wind_tether[k] - 0.5 * (vel[i][k] + vel[i + 1][k]) for k in range(3)]
        v_app_perp = _perp(v_apparent, unit_vector)
        area = norm1 * d
        half_drag_force = [0.25 * rho * cd * _norm(v_app_perp) * area * x for x in v_app_perp]
        for j in (i, i + 1):
            forces[j] = [forces[j][k] + half_drag_force[k] for k in range(3)]
    return phis, forces


def symbolic_awe_model(
    qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, n: int, wind: Wind, rho: float, cd: float
) -> tuple[list[float], list[list[float]]]:
    """SymbolicAWEModel's tether: ``n`` segments, the segment drag half to each point."""
    phis = [i / n for i in range(n + 1)]
    pos = [_lin(ql, qu, p) for p in phis]
    vel = [_lin(vl, vu, p) for p in phis]
    forces = [[0.0, 0.0, 0.0] for _ in phis]
    for i in range(n):
        segment_vec = [pos[i + 1][k] - pos[i][k] for k in range(3)]
        length = _norm(segment_vec)
        unit_vec = [x / length for x in segment_vec]
        height = max(0.0, 0.5 * (pos[i][2] + pos[i + 1][2]))
        segment_vel = [0.5 * (vel[i][k] + vel[i + 1][k]) for k in range(3)]
        wind_vel = wind(height)
        va = [wind_vel[k] - segment_vel[k] for k in range(3)]
        area = length * d
        app_perp_vel = _perp(va, unit_vec)
        drag_force = [0.5 * rho * cd * _norm(va) * area * x for x in app_perp_vel]
        for j in (i, i + 1):
            forces[j] = [forces[j][k] + 0.5 * drag_force[k] for k in range(3)]
    return phis, forces


def moordyn(
    qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, n: int, wind: Wind, rho: float, cdn: float, cdt: float
) -> tuple[list[float], list[list[float]]]:
    """MoorDyn's line: ``n`` segments of unstretched length ``l = L / n``, drag at the ``n + 1`` nodes."""
    phis = [i / n for i in range(n + 1)]
    r = [_lin(ql, qu, p) for p in phis]
    rd = [_lin(vl, vu, p) for p in phis]
    axis = [qu[k] - ql[k] for k in range(3)]
    length = _norm(axis)
    q = [x / length for x in axis]  # the node tangent of a straight line
    seg = [length / n] * n
    forces = []
    for i in range(n + 1):
        u = wind(r[i][2])
        vi = [u[k] - rd[i][k] for k in range(3)]
        vql = _dot(vi, q)
        vq = [vql * x for x in q]
        vp = [vi[k] - vq[k] for k in range(3)]
        lengths = (seg[i] if i < n else 0.0) + (seg[i - 1] if i > 0 else 0.0)
        dp = [0.25 * _norm(vp) * rho * cdn * d * lengths * x for x in vp]
        dq = [0.25 * _norm(vq) * rho * cdt * math.pi * d * lengths * x for x in vq]
        forces.append([dp[k] + dq[k] for k in range(3)])
    return phis, forces


def makani(
    qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, num_nodes: int, wind: Wind, rho: float, cd: float
) -> tuple[list[float], list[list[float]]]:
    """Makani's tether: ``num_nodes`` nodes at the element midpoints, none at the ends."""
    phis = [(i + 0.5) / num_nodes for i in range(num_nodes)]
    xg = [_lin(ql, qu, p) for p in phis]
    vg = [_lin(vl, vu, p) for p in phis]
    forces = []
    for i in range(num_nodes):
        cent_i = _lin(xg[i - 1], xg[i], 0.5) if i > 0 else list(ql)
        cent_f = _lin(xg[i], xg[i + 1], 0.5) if i < num_nodes - 1 else list(qu)
        span = [cent_f[k] - cent_i[k] for k in range(3)]
        span_norm = _norm(span)
        hat = [x / span_norm for x in span]
        wind_g = wind(xg[i][2])
        vg_app = [vg[i][k] - wind_g[k] for k in range(3)]
        normal = _perp(vg_app, hat)
        forces.append([-0.5 * rho * cd * d * span_norm * _norm(normal) * x for x in normal])
    return phis, forces


def lump(phis: Sequence[float], forces: Sequence[Vec]) -> tuple[list[float], list[float]]:
    """End-node forces ``(F_u, F_l)`` of particle forces by linear interpolation along the tether."""
    upper = [sum(p * f[k] for p, f in zip(phis, forces, strict=True)) for k in range(3)]
    lower = [sum((1.0 - p) * f[k] for p, f in zip(phis, forces, strict=True)) for k in range(3)]
    return upper, lower

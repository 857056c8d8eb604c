"""awebox's tether-drag models written again, and a generator of awebox-style exports, for the tests.

Written from the formulas of issue 17 and the physics notes, without the package's code: plain
Python floats and the ``math`` module, one state and one element at a time. It imports nothing
from ``tetherdrag_cli``. The functions reproduce what an awebox export holds in its
``outputs_tether_aero_{model}_{upper,lower}{node}_{0,1,2}`` columns:

- split: one element, half to each node;
- multi: ``N_E`` elements, ``F_u = sum phi_e D_e``, ``F_l = sum (1 - phi_e) D_e``;
- equivalent: ``N_E`` elements, moment ``M = sum (qbar - qbar_e) x D_e``, frame
  ``e_x = normalise(y x t)``, ``e_z = t / L``, ``e_y = normalise(e_z x e_x)``, ``M`` with its
  z component zeroed, ``F_u = D/2 + (M_y e_x + M_x e_y)/L``, ``F_l = D/2 - (M_y e_x + M_x e_y)/L``;
- trivial (kite segments only): ``C_D (rho/2) |u_a|_eps u_a d L`` at the segment-average
  state, half to each node;
- kite_only (kite segments only): ``F_u = (1/4) C_D q_kite d L d_hat``, ``F_l = 0``,
  ``d_hat = cos(alpha) e_chord + sin(alpha) e_span``.

The element drag is eq. (10) of the note: ``D_e = C_D (rho(z_e)/2) |u_a|_eps u_a d l_perp,e``
with ``l_perp,e = sqrt(|t_e|^2 - (t_e . u_a/|u_a|_eps)^2 + eps^2)``, ``t_e = t / N_E`` (eq. 9).

:func:`dual_kite_export` writes a consistent export of a dual-kite tree (main tether 10 from
the ground to a junction node 1, secondary tethers 21 and 31 to kites 2 and 3): node positions
given in closed form, velocities their exact time derivatives, kite aerodynamics outputs
(apparent velocity, density, dynamic pressure, a body frame at a non-zero angle of attack) from
the same wind and air, and awebox's tether outputs from the functions here.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from pathlib import Path

Vec = Sequence[float]

# Physics notes, "Environment models": ISA troposphere; log wind with z_ref = 10 m, z0 = 0.1 m.
T0, GAMMA, R_AIR, G, RHO0 = 288.15, 6.5e-3, 287.053, 9.81, 1.225


def isa_density(z: float) -> float:
    return RHO0 * ((T0 - GAMMA * z) / T0) ** (G / (GAMMA * R_AIR) - 1.0)


def log_wind(u_ref: float = 5.0, z_ref: float = 10.0, z0: float = 0.1) -> Callable[[float], list[float]]:
    """Along x, ``u_ref ln(z/z0) / ln(z_ref/z0)`` above z0, zero at and below it."""

    def wind(z: float) -> list[float]:
        return [u_ref * math.log(z / z0) / math.log(z_ref / z0) if z > z0 else 0.0, 0.0, 0.0]

    return wind


def _sub(a: Vec, b: Vec) -> list[float]:
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _add(a: Vec, b: Vec) -> list[float]:
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def _mul(s: float, a: Vec) -> list[float]:
    return [s * a[0], s * a[1], s * a[2]]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _unit(a: Vec) -> list[float]:
    return _mul(1.0 / math.sqrt(_dot(a, a)), a)


class Air:
    """Wind, density, C_D and eps of the models (constant C_D, as the shipped awebox run)."""

    def __init__(
        self,
        wind: Callable[[float], list[float]],
        density: Callable[[float], float] = isa_density,
        cd: float = 1.0,
        eps: float = 1e-6,
    ) -> None:
        self.wind, self.density, self.cd, self.eps = wind, density, cd, eps


def elements(
    qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, n: int, air: Air
) -> list[tuple[float, list[float], list[float]]]:
    """``(phi_e, q_e, D_e)`` of the ``n`` elements of a segment."""
    t = _sub(qu, ql)
    te = _mul(1.0 / n, t)
    out = []
    for e in range(n):
        phi = (e + 0.5) / n
        q = _add(ql, _mul(phi, t))
        v = _add(vl, _mul(phi, _sub(vu, vl)))
        ua = _sub(air.wind(q[2]), v)
        speed = math.sqrt(_dot(ua, ua) + air.eps**2)
        along = _dot(te, ua) / speed
        lperp = math.sqrt(_dot(te, te) - along * along + air.eps**2)
        out.append((phi, q, _mul(air.cd * 0.5 * air.density(q[2]) * speed * d * lperp, ua)))
    return out


def multi(qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, n: int, air: Air) -> tuple[list[float], list[float]]:
    up, low = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for phi, _, de in elements(qu, ql, vu, vl, d, n, air):
        up = _add(up, _mul(phi, de))
        low = _add(low, _mul(1.0 - phi, de))
    return up, low


def split(qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, air: Air) -> tuple[list[float], list[float]]:
    ((_, _, de),) = elements(qu, ql, vu, vl, d, 1, air)
    return _mul(0.5, de), _mul(0.5, de)


def equivalent(
    qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, n: int, air: Air
) -> tuple[list[float], list[float]]:
    qbar = _mul(0.5, _add(qu, ql))
    total, moment = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for _, q, de in elements(qu, ql, vu, vl, d, n, air):
        total = _add(total, de)
        moment = _add(moment, _cross(_sub(qbar, q), de))
    t = _sub(qu, ql)
    length = math.sqrt(_dot(t, t))
    ex = _unit(_cross([0.0, 1.0, 0.0], t))
    ez = _mul(1.0 / length, t)
    ey = _unit(_cross(ez, ex))
    mx, my = _dot(moment, ex), _dot(moment, ey)  # the z component is dropped
    offset = _mul(1.0 / length, _add(_mul(my, ex), _mul(mx, ey)))
    return _add(_mul(0.5, total), offset), _sub(_mul(0.5, total), offset)


def trivial(qu: Vec, ql: Vec, vu: Vec, vl: Vec, d: float, air: Air) -> tuple[list[float], list[float]]:
    qbar = _mul(0.5, _add(qu, ql))
    ua = _sub(air.wind(qbar[2]), _mul(0.5, _add(vu, vl)))
    speed = math.sqrt(_dot(ua, ua) + air.eps**2)
    t = _sub(qu, ql)
    drag = _mul(air.cd * 0.5 * air.density(qbar[2]) * speed * d * math.sqrt(_dot(t, t)), ua)
    return _mul(0.5, drag), _mul(0.5, drag)


def kite_only(
    qu: Vec, ql: Vec, d: float, q_kite: float, alpha: float, chord: Vec, span: Vec, air: Air
) -> tuple[list[float], list[float]]:
    t = _sub(qu, ql)
    dhat = _add(_mul(math.cos(alpha), chord), _mul(math.sin(alpha), span))
    return _mul(0.25 * air.cd * q_kite * d * math.sqrt(_dot(t, t)), dhat), [0.0, 0.0, 0.0]


def kite_frame(ua: Vec, tether: Vec, alpha: float) -> tuple[list[float], list[float], list[float]]:
    """A body frame (chord, span, up) with ``u_a / |u_a| = cos(alpha) e_chord + sin(alpha) e_up``."""
    uhat = _unit(ua)
    up0 = _unit(_sub(tether, _mul(_dot(tether, uhat), uhat)))
    chord = _sub(_mul(math.cos(alpha), uhat), _mul(math.sin(alpha), up0))
    up = _add(_mul(math.sin(alpha), uhat), _mul(math.cos(alpha), up0))
    return chord, _cross(up, chord), up


def _orbit(t: float, period: float) -> dict[int, tuple[list[float], list[float]]]:
    """Positions and their exact time derivatives of nodes 1 (junction), 2, 3 (kites)."""
    w = 2.0 * math.pi / period
    el, c = math.radians(30.0), 0.0
    n0 = [math.cos(el), c, math.sin(el)]  # main-tether direction
    a = [-math.sin(el), 0.0, math.cos(el)]  # two unit vectors perpendicular to it
    b = [0.0, 1.0, 0.0]
    length, dlength = 300.0 + 6.0 * math.sin(w * t), 6.0 * w * math.cos(w * t)  # reeling
    r1 = 5.0  # the junction circles a little
    q1 = _add(_mul(length, n0), _add(_mul(r1 * math.cos(w * t), a), _mul(r1 * math.sin(w * t), b)))
    v1 = _add(_mul(dlength, n0), _add(_mul(-r1 * w * math.sin(w * t), a), _mul(r1 * w * math.cos(w * t), b)))
    out = {1: (q1, v1)}
    rk, hk = 45.0, 20.0  # kite circle radius and height above the junction along n0
    for node, phase in ((2, 0.0), (3, math.pi)):
        s, co = math.sin(w * t + phase), math.cos(w * t + phase)
        q = _add(q1, _add(_mul(hk, n0), _add(_mul(rk * co, a), _mul(rk * s, b))))
        v = _add(v1, _add(_mul(-rk * w * s, a), _mul(rk * w * co, b)))
        out[node] = (q, v)
    return out


def dual_kite_export(
    path: Path,
    air: Air,
    n_elements: int = 5,
    in_use: str = "equivalent",
    instants: int = 41,
    period: float = 8.0,
    diameters: tuple[float, float] = (0.006, 0.003),
    models: Sequence[str] = ("split", "multi", "equivalent", "trivial", "kite_only", "homotopy"),
    kite_aerodynamics: bool = True,
) -> dict[str, list[float]]:
    """Write a dual-kite awebox-style export to ``path``; return its columns.

    ``in_use`` is the model 'homotopy' equals, or 'blend' for the mean of 'split' and 'multi'
    (awebox's homotopy half way, ``tau = 1/2``); ``models`` the tether outputs written;
    ``kite_aerodynamics`` whether the kites' aerodynamics outputs are written.
    """
    parents = {1: 0, 2: 1, 3: 1}
    kites = (2, 3)
    cols: dict[str, list[float]] = {}

    def put(name: str, value: float) -> None:
        cols.setdefault(name, []).append(value)

    for i in range(instants):
        time = period * i / (instants - 1)
        put("time", time)
        nodes = _orbit(time, period)
        nodes[0] = ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        aero = {}
        for node, parent in parents.items():
            q, v = nodes[node]
            for k in range(3):
                put(f"x_q{node}{parent}_{k}", q[k])
                put(f"x_dq{node}{parent}_{k}", v[k])
        for kite in kites:
            q, v = nodes[kite]
            ua = _sub(air.wind(q[2]), v)
            rho = air.density(q[2])
            alpha = 0.08 + 0.03 * math.sin(2.0 * math.pi * time / period + kite)
            chord, span, up = kite_frame(ua, _sub(q, nodes[parents[kite]][0]), alpha)
            aero[kite] = (0.5 * rho * _dot(ua, ua), alpha, chord, span)
            if kite_aerodynamics:
                prefix = "outputs_aerodynamics_"
                for k in range(3):
                    put(f"{prefix}air_velocity{kite}_{k}", ua[k])
                    put(f"{prefix}ehat_chord{kite}_{k}", chord[k])
                    put(f"{prefix}ehat_span{kite}_{k}", span[k])
                    put(f"{prefix}ehat_up{kite}_{k}", up[k])
                put(f"{prefix}airspeed{kite}_0", math.sqrt(_dot(ua, ua)))
                put(f"{prefix}air_density{kite}_0", rho)
                put(f"{prefix}dyn_pressure{kite}_0", 0.5 * rho * _dot(ua, ua))
                put(f"{prefix}alpha{kite}_0", alpha)
        for node, parent in parents.items():
            (qu, vu), (ql, vl) = nodes[node], nodes[parent]
            d = diameters[1] if node in kites else diameters[0]
            zero = ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
            forces = {
                "split": split(qu, ql, vu, vl, d, air),
                "multi": multi(qu, ql, vu, vl, d, n_elements, air),
                "equivalent": equivalent(qu, ql, vu, vl, d, n_elements, air),
                "trivial": trivial(qu, ql, vu, vl, d, air) if node in kites else zero,
                "kite_only": kite_only(qu, ql, d, *aero[node], air) if node in kites else zero,
            }
            if in_use == "blend":
                forces["homotopy"] = tuple(
                    _mul(0.5, _add(a, b)) for a, b in zip(forces["split"], forces["multi"], strict=True)
                )
            else:
                forces["homotopy"] = forces[in_use]
            for model in models:
                for side, f in zip(("upper", "lower"), forces[model], strict=True):
                    for k in range(3):
                        put(f"outputs_tether_aero_{model}_{side}{node}_{k}", f[k])
    header = list(cols)
    extra = {
        "theta_diam_t_0": [diameters[0]],
        "theta_diam_s_0": [diameters[1]],
        "nodes": [1, 2, 3],
        "parent": [0, 1, 1],
        "kites": list(kites),
    }
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header + list(extra))
        for i in range(instants):
            row = [repr(float(cols[c][i])) for c in header]
            row += [repr(v[i]) if i < len(v) else "" for v in extra.values()]
            writer.writerow(row)
    return cols

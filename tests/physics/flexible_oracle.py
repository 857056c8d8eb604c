"""An independent solver of the flexible tether of issue 22, for the tests only.

Written from the issue's equations, without the package's solver or its loads (no import of
``tetherdrag_cli``): a quasi-static, inextensible, perfectly flexible tether of length ``L_t``
between the two nodes, arc length ``s`` from the lower node, tension vector ``T(s)``,

    dr/ds = T/|T|,     dT/ds = -f(r, T/|T|, s),     r(0) = q_l,   r(L_t) = q_u,

with the loads per unit length ``f`` written here once more, in plain Python floats:

- drag, the note's law with the local unit tangent ``t`` and the apparent velocity
  ``u_a = u(z) - v(s)``: ``C_D rho/2 d |u_a|_eps sqrt(|t x u_a|^2 + eps^2)/|u_a|_eps u_a``;
- weight ``-mu g e_z``;
- centrifugal ``-mu omega x (omega x (r - q_l))``;

and the material velocity ``v(s) = v_l + omega x (r - q_l) + (s/L_t) ((v_u - v_l).c) c``, ``omega``
by default the chord's rotation ``(q_u - q_l) x (v_u - v_l) / |q_u - q_l|^2``.

Method: single shooting from the lower node with ``scipy.integrate.solve_ivp`` (DOP853, an
explicit Runge-Kutta of order 8 with its own step control), restarted at every height where the
wind profile has a kink (power law: z = 0, log law: z = z0) so that no step straddles one; the
unknowns ``T(0)`` (and ``L_t`` when the tension is given) closed by ``scipy.optimize.root``
(MINPACK's hybrd) on ``r(L_t) = q_u`` (and ``|T(L_t)| =`` the tension). Every solution is solved
twice, at two integration tolerances, and reports the difference of its node forces as its own
error (:attr:`Shape.error`). A ground node in a power-law wind (drag ``~ s^(2 alpha)`` at the
node) is handled by the step control from a small first step.

Also here: the closed-form catenary through two points (no wind, no motion: weight only) in both
modes, and the straight reference of the issue (the same loads on the chord, the drag integrated
with exact norms by ``scipy.integrate.quad_vec``, split by the equivalent rule
``F_u = D/2 + (tau x e)/L``, ``F_l = D/2 - (tau x e)/L``).

The package (tetherdrag_cli.physics.flexible) shoots on panels with a Runge-Kutta of its own,
vectorised over states; this module shares none of its code, shape or tricks.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq, minimize_scalar, root

Vec = tuple[float, float, float]

#: The integration tolerances of the two solutions of every shape [-]: the second one's node
#: forces are the result, the difference between the two its error estimate.
COARSE_RTOL = 1e-11
FINE_RTOL = 1e-13


def _vec(values: Any) -> Vec:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _cross(a: Any, b: Any) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: Any, b: Any) -> float:
    return float(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])


@dataclass(frozen=True)
class Wind:
    """The wind of a case: ``uniform``, ``power`` or ``log`` (docs/case-format.md, ``[wind]``).

    ``power``: ``u_ref (z/z_ref)^alpha`` for ``z > 0``, 0 below; ``log``:
    ``u_ref ln(z/z0)/ln(z_ref/z0)`` for ``z > z0``, 0 below; along the horizontal ``direction``.
    """

    profile: str
    speed: float
    reference_height: float = 10.0
    roughness: float = 0.1
    exponent: float = 0.15
    direction: Vec = (1.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        norm = math.sqrt(_dot(self.direction, self.direction))
        object.__setattr__(self, "direction", _vec(np.asarray(self.direction) / norm))

    def magnitude(self, z: float) -> float:
        """The wind speed at height ``z`` [m/s]."""
        if self.profile == "uniform":
            return self.speed
        if self.profile == "power":
            return self.speed * (z / self.reference_height) ** self.exponent if z > 0.0 else 0.0
        if self.profile == "log":
            if z <= self.roughness:
                return 0.0
            return (
                self.speed * math.log(z / self.roughness) / math.log(self.reference_height / self.roughness)
            )
        raise ValueError(f"unknown wind profile {self.profile!r}")

    @property
    def kinks(self) -> tuple[float, ...]:
        """Heights where the profile is not smooth [m]."""
        return {"uniform": (), "power": (0.0,), "log": (self.roughness,)}[self.profile]


@dataclass(frozen=True)
class Tether:
    """One state of the flexible tether: the nodes, the tether, the environment (SI units)."""

    q_lower: Vec
    q_upper: Vec
    v_lower: Vec
    v_upper: Vec
    diameter: float
    mass_per_length: float
    wind: Wind
    cd: float = 1.0
    air_density: float = 1.225
    epsilon: float = 1e-6
    gravity: float = 9.81
    angular_velocity: Vec | None = None

    @property
    def chord(self) -> NDArray[np.float64]:
        return np.subtract(self.q_upper, self.q_lower)

    @property
    def chord_length(self) -> float:
        return float(np.linalg.norm(self.chord))

    @property
    def axis(self) -> NDArray[np.float64]:
        return self.chord / self.chord_length

    @property
    def omega(self) -> Vec:
        """The frame's rotation [rad/s]: the user's, or the chord's own."""
        if self.angular_velocity is not None:
            return self.angular_velocity
        dv = np.subtract(self.v_upper, self.v_lower)
        return _vec(np.array(_cross(self.chord, dv)) / self.chord_length**2)

    def normal_part(self, force: Any) -> NDArray[np.float64]:
        """``P force``, the part normal to the chord."""
        force = np.asarray(force, dtype=float)
        return force - np.dot(force, self.axis) * self.axis

    def loads(self, length: float) -> Callable[[float, NDArray[np.float64]], list[float]]:
        """The right-hand side ``(dr/ds, dT/ds)`` of a tether of ``length``, on ``y = (r - q_l, T)``."""
        k = self.cd * self.air_density / 2.0 * self.diameter
        eps2 = self.epsilon**2
        wx, wy, wz = self.wind.direction
        ox, oy, oz = self.omega
        vlx, vly, vlz = self.v_lower
        c = self.axis
        axial = _dot(np.subtract(self.v_upper, self.v_lower), c) / length
        ax, ay, az = axial * c[0], axial * c[1], axial * c[2]
        mu, weight, z_lower = self.mass_per_length, self.mass_per_length * self.gravity, self.q_lower[2]
        magnitude = self.wind.magnitude

        def rhs(s: float, y: NDArray[np.float64]) -> list[float]:
            rx, ry, rz, tx, ty, tz = (float(v) for v in y)
            tn = math.sqrt(tx * tx + ty * ty + tz * tz)
            tx, ty, tz = tx / tn, ty / tn, tz / tn
            # omega x (r - q_l), and omega x (omega x (r - q_l))
            cx, cy, cz = oy * rz - oz * ry, oz * rx - ox * rz, ox * ry - oy * rx
            ccx, ccy, ccz = oy * cz - oz * cy, oz * cx - ox * cz, ox * cy - oy * cx
            u = magnitude(z_lower + rz)
            uax = u * wx - (vlx + cx + s * ax)
            uay = u * wy - (vly + cy + s * ay)
            uaz = u * wz - (vlz + cz + s * az)
            px, py, pz = ty * uaz - tz * uay, tz * uax - tx * uaz, tx * uay - ty * uax
            ua_eps = math.sqrt(uax * uax + uay * uay + uaz * uaz + eps2)
            drag = k * ua_eps * math.sqrt(px * px + py * py + pz * pz + eps2) / ua_eps
            fx = drag * uax - mu * ccx
            fy = drag * uay - mu * ccy
            fz = drag * uaz - mu * ccz - weight
            return [tx, ty, tz, -fx, -fy, -fz]

        return rhs

    @classmethod
    def from_case(cls, case: Mapping[str, Any]) -> Tether:
        """The state of a case dict (the TOML tables of docs/case-format.md; constant C_D, the note's
        law, uniform air and the uniform, power and log winds only)."""
        segment, tether = case["segment"], case["tether"]
        drag, air, wind = case.get("drag", {}), case.get("air", {}), case["wind"]
        if drag.get("model", "constant") != "constant" or drag.get("law", "note") != "note":
            raise ValueError("the oracle has a constant C_D and the note's law only")
        if air.get("model", "uniform") != "uniform":
            raise ValueError("the oracle has uniform air only")
        d = float(segment["diameter"])
        mu = tether.get("mass_per_length")
        mu = float(tether["density"]) * math.pi * d * d / 4.0 if mu is None else float(mu)
        omega = tether.get("angular_velocity")
        return cls(
            q_lower=_vec(segment["lower"]["position"]),
            q_upper=_vec(segment["upper"]["position"]),
            v_lower=_vec(segment["lower"].get("velocity", (0.0, 0.0, 0.0))),
            v_upper=_vec(segment["upper"].get("velocity", (0.0, 0.0, 0.0))),
            diameter=d,
            mass_per_length=mu,
            wind=Wind(
                profile=wind["profile"],
                speed=float(wind["speed"]),
                reference_height=float(wind.get("reference_height", 10.0)),
                roughness=float(wind.get("roughness", 0.1)),
                exponent=float(wind.get("exponent", 0.15)),
                direction=_vec(wind.get("direction", (1.0, 0.0, 0.0))),
            ),
            cd=float(drag.get("cd", 1.0)),
            air_density=float(air.get("density", 1.225)),
            epsilon=float(drag.get("epsilon", 1e-6)),
            gravity=float(tether.get("gravity", 9.81)),
            angular_velocity=None if omega is None else _vec(omega),
        )


def read_case(path: str | Path) -> dict[str, Any]:
    """A case file's tables as a dict."""
    return tomllib.loads(Path(path).read_text(encoding="utf-8"))


class _Crossing:
    """The event ``z(s) = height`` of solve_ivp: terminal, in the given direction (0: both)."""

    terminal = True

    def __init__(self, z_lower: float, height: float, direction: float) -> None:
        self.z_lower, self.height, self.direction = z_lower, height, direction

    def __call__(self, s: float, y: NDArray[np.float64]) -> float:
        return float(self.z_lower + y[2] - self.height)


@dataclass(frozen=True)
class Integration:
    """One integration of the tether from the lower node: the end state and the pieces."""

    end: NDArray[np.float64]
    pieces: tuple[Any, ...]
    steps: int

    def positions(
        self, tether: Tether, samples: int = 4001
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Arc lengths and ``r(s)`` at ``samples`` points per piece (dense output)."""
        arcs, points = [], []
        for piece in self.pieces:
            s = np.linspace(piece.t[0], piece.t[-1], samples)
            arcs.append(s)
            points.append(piece.sol(s)[:3].T + np.asarray(tether.q_lower))
        return np.concatenate(arcs), np.concatenate(points)


def integrate(
    tether: Tether,
    tension_lower: Any,
    length: float,
    rtol: float,
    dense: bool = False,
    method: str = "DOP853",
) -> Integration:
    """Integrate ``(r - q_l, T)`` from ``s = 0`` (``T(0) = tension_lower``) to ``length``.

    The integration stops at every crossing of a height where the wind has a kink and restarts
    there, so that the Runge-Kutta steps never straddle a kink; a leg starting on such a height
    watches only for the crossing back. ``method``: solve_ivp's (``"Radau"``, implicit, of order 5,
    checks the explicit DOP853).
    """
    rhs = tether.loads(length)
    scale_t = float(np.linalg.norm(tension_lower))
    atol = np.array([tether.chord_length] * 3 + [scale_t] * 3) * rtol * 1e-2
    y = np.concatenate([np.zeros(3), np.asarray(tension_lower, dtype=float)])
    s, pieces, steps = 0.0, [], 0
    z_lower = tether.q_lower[2]
    while s < length:
        events = []
        slope = float(rhs(s, y)[2])
        for height in tether.wind.kinks:
            on_it = abs(z_lower + y[2] - height) <= 1e-12 * max(1.0, abs(height), tether.chord_length)
            events.append(_Crossing(z_lower, height, -math.copysign(1.0, slope) if on_it else 0.0))
        sol = solve_ivp(
            rhs,
            (s, length),
            y,
            method=method,
            rtol=rtol,
            atol=atol,
            events=events or None,
            first_step=1e-6 * (length - s),
            dense_output=dense,
        )
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp: {sol.message}")
        pieces.append(sol)
        steps += len(sol.t) - 1
        if sol.status == 1:
            hit = next(i for i, t in enumerate(sol.t_events) if len(t))
            s, y = float(sol.t_events[hit][0]), np.asarray(sol.y_events[hit][0], dtype=float)
            if length - s <= 1e-14 * length:
                s = length
        else:
            s, y = length, sol.y[:, -1]
    return Integration(end=y, pieces=tuple(pieces), steps=steps)


@dataclass(frozen=True)
class Shape:
    """A solved flexible tether.

    ``upper = -T(L_t)`` and ``lower = T(0)`` are the forces of the tether on the nodes [N];
    ``error`` the largest difference of either node force between the solutions at
    :data:`COARSE_RTOL` and :data:`FINE_RTOL` [N] (an estimate of the coarse one's error, an upper
    bound of the fine one's, which is the result); ``residual`` the largest miss of the end
    conditions, relative to the chord and the tension scale [-].
    """

    tether: Tether
    length: float
    tension_lower: NDArray[np.float64]
    tension_upper: NDArray[np.float64]
    residual: float
    error: float
    steps: int

    @property
    def upper(self) -> NDArray[np.float64]:
        return -self.tension_upper

    @property
    def lower(self) -> NDArray[np.float64]:
        return self.tension_lower

    @property
    def tension(self) -> float:
        """``|T(L_t)|`` [N]."""
        return float(np.linalg.norm(self.tension_upper))

    def path(self) -> Integration:
        return integrate(self.tether, self.tension_lower, self.length, FINE_RTOL, dense=True)

    def sag(self) -> float:
        """The largest distance of the shape from the chord [m] (dense output, refined)."""
        path = self.path()
        tether = self.tether

        def distance(points: NDArray[np.float64]) -> NDArray[np.float64]:
            rel = points - np.asarray(tether.q_lower)
            return np.linalg.norm(rel - np.outer(rel @ tether.axis, tether.axis), axis=-1)

        arcs, points = path.positions(tether)
        best = int(np.argmax(distance(points)))
        piece = next(p for p in path.pieces if p.t[0] <= arcs[best] <= p.t[-1])
        step = (piece.t[-1] - piece.t[0]) / 4000
        lo, hi = max(piece.t[0], arcs[best] - step), min(piece.t[-1], arcs[best] + step)
        found = minimize_scalar(
            lambda s: -distance(piece.sol(s)[:3][None, :] + np.asarray(tether.q_lower))[0],
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-10 * tether.chord_length},
        )
        return float(-found.fun)


def _residual(
    x: NDArray[np.float64],
    tether: Tether,
    scale_t: float,
    tension: float | None,
    length: float | None,
    rtol: float,
) -> NDArray[np.float64]:
    tension_lower = x[:3] * scale_t
    length_now = x[3] * tether.chord_length if length is None else length
    if not np.all(np.isfinite(x)) or length_now <= 0.0 or np.linalg.norm(tension_lower) == 0.0:
        return np.full(x.shape, 1e3)
    end = integrate(tether, tension_lower, length_now, rtol).end
    miss = (end[:3] - tether.chord) / tether.chord_length
    if tension is None:
        return miss
    return np.append(miss, (np.linalg.norm(end[3:]) - tension) / scale_t)


class OracleFailure(RuntimeError):
    """The oracle found no shape (the shooting did not close its end conditions)."""


def _shoot(
    tether: Tether,
    x0: NDArray[np.float64],
    scale_t: float,
    tension: float | None,
    length: float | None,
    rtol: float,
) -> tuple[NDArray[np.float64], float]:
    """Close the end conditions from ``x0`` (``T(0)/scale_t`` and ``L_t/chord``): the root and
    its largest residual."""
    found = root(
        _residual, x0, args=(tether, scale_t, tension, length, rtol), method="hybr", options={"xtol": 1e-14}
    )
    miss = float(np.max(np.abs(_residual(found.x, tether, scale_t, tension, length, rtol))))
    if miss > 1e-10:
        raise OracleFailure(f"the shooting did not close: residual {miss:.3g} ({found.message})")
    return found.x, miss


def solve(
    tether: Tether,
    *,
    tension: float | None = None,
    length: float | None = None,
    guess: tuple[Any, float] | None = None,
) -> Shape:
    """The flexible tether of ``tether`` at the ``tension`` of the upper node [N] or of ``length`` [m].

    ``guess``, ``(T(0), L_t)``, replaces the straight chord's as the start of the shooting (a
    neighbouring solution, for a continuation).

    Raises
    ------
    OracleFailure
        When the shooting does not close its end conditions to 1e-10.
    """
    if (tension is None) == (length is None):
        raise ValueError("give exactly one of tension and length")
    start_t, start_l = guess if guess is not None else initial_guess(tether, tension=tension, length=length)
    scale_t = float(tension) if tension is not None else float(np.linalg.norm(start_t))
    x0 = np.asarray(start_t, dtype=float) / scale_t
    if length is None:
        x0 = np.append(x0, start_l / tether.chord_length)
    solutions = []
    for rtol in (COARSE_RTOL, FINE_RTOL):
        x0, miss = _shoot(tether, x0, scale_t, tension, length, rtol)
        solutions.append((x0, miss))
    shapes = []
    for x, miss in solutions:
        length_x = x[3] * tether.chord_length if length is None else float(length)
        end = integrate(tether, x[:3] * scale_t, length_x, FINE_RTOL)
        shapes.append((length_x, x[:3] * scale_t, end.end[3:], miss, end.steps))
    (_, lower_c, upper_c, _, _), (length_f, lower_f, upper_f, miss_f, steps) = shapes
    error = max(float(np.linalg.norm(lower_c - lower_f)), float(np.linalg.norm(upper_c - upper_f)))
    return Shape(tether, length_f, lower_f, upper_f, miss_f, error, steps)


def solve_by_continuation(tether: Tether, tension: float, start: float, steps: int = 8) -> Shape:
    """The shape at ``tension``, reached from the one at ``start`` [N] in ``steps`` geometric steps
    (each solution the guess of the next): for low tensions, where the straight guess is far off."""
    shape = solve(tether, tension=start)
    for value in np.geomspace(start, tension, steps + 1)[1:]:
        shape = solve(tether, tension=float(value), guess=(shape.tension_lower, shape.length))
    return shape


@dataclass(frozen=True)
class Straight:
    """The straight reference of the issue: the loads on the chord, split by the equivalent rule.

    ``drag`` is the reference drag ``D_ref`` (exact norms) [N]; ``upper`` and ``lower`` the node
    forces of drag, weight and centrifugal load (the tether's mass ``mu L_t`` spread along the
    chord) [N].
    """

    drag: NDArray[np.float64]
    upper: NDArray[np.float64]
    lower: NDArray[np.float64]


def chord_drag(tether: Tether, phi: float) -> NDArray[np.float64]:
    """The straight segment's drag per unit ``phi`` at ``r = q_l + phi (q_u - q_l)``, velocity
    ``v = v_l + phi (v_u - v_l)``, exact norms: ``C_D rho/2 d L |c x u_a| u_a`` [N]."""
    chord, big_l = tether.chord, tether.chord_length
    point = np.asarray(tether.q_lower) + phi * chord
    velocity = np.asarray(tether.v_lower) + phi * np.subtract(tether.v_upper, tether.v_lower)
    ua = tether.wind.magnitude(float(point[2])) * np.asarray(tether.wind.direction) - velocity
    k = tether.cd * tether.air_density / 2.0 * tether.diameter * big_l
    return np.asarray(k * np.linalg.norm(np.cross(chord / big_l, ua)) * ua)


def straight(tether: Tether, length: float, quick: bool = False) -> Straight:
    """The straight reference of a tether of ``length`` [m] on the chord (``quick``: a 40-point
    Gauss-Legendre rule instead of the adaptive quadrature, for a first guess).

    The drag per unit ``phi`` (``r = q_l + phi (q_u - q_l)``, ``v = v_l + phi (v_u - v_l)``) is
    ``C_D rho/2 d L |c x u_a| u_a``; its moment about the midpoint ``(phi - 1/2) (q_u - q_l) x f``;
    the quadrature splits at the heights where the wind has a kink.
    """
    chord, big_l = tether.chord, tether.chord_length
    c = chord / big_l
    dv = np.subtract(tether.v_upper, tether.v_lower)

    def integrand(phi: float) -> NDArray[np.float64]:
        f = chord_drag(tether, phi)
        return np.concatenate([f, (phi - 0.5) * np.cross(chord, f)])

    if quick:
        nodes, weights = np.polynomial.legendre.leggauss(40)
        result = sum(w / 2 * integrand(float((x + 1) / 2)) for x, w in zip(nodes, weights, strict=True))
    else:
        points = [
            (h - tether.q_lower[2]) / chord[2]
            for h in tether.wind.kinks
            if chord[2] != 0.0 and 0.0 < (h - tether.q_lower[2]) / chord[2] < 1.0
        ]
        k = tether.cd * tether.air_density / 2.0 * tether.diameter * big_l
        scale = k * (np.linalg.norm(dv) + tether.wind.speed + 1.0) ** 2 * big_l
        result = np.array(
            [
                quad(
                    lambda phi, i=i: float(integrand(phi)[i]),
                    0.0,
                    1.0,
                    epsabs=1e-14 * scale * (1.0 if i < 3 else big_l),
                    epsrel=1e-13,
                    limit=400,
                    points=points or None,
                )[0]
                for i in range(6)
            ]
        )
    drag, tau = result[:3], result[3:]
    mass = tether.mass_per_length * length
    omega = np.asarray(tether.omega)
    whirl = np.cross(omega, np.cross(omega, chord))
    total = drag + np.array([0.0, 0.0, -mass * tether.gravity]) - mass * whirl / 2.0
    tau = tau - mass / 12.0 * np.cross(chord, whirl)
    shift = np.cross(tau, c) / big_l
    return Straight(drag=drag, upper=total / 2 + shift, lower=total / 2 - shift)


def initial_guess(
    tether: Tether, *, tension: float | None = None, length: float | None = None
) -> tuple[NDArray[np.float64], float]:
    """``(T(0), L_t)`` of the straight chord: ``T(L_t) = -F_u``, ``T(0) = T(L_t) + F``, with the
    straight reference's node forces and the axial part making up the tension; ``L_t`` (or the
    tension, given ``L_t``) from a taut string under the same normal load,
    ``L_t - L = q^2 L^3 / (24 T^2)``."""
    big_l = tether.chord_length
    ref = straight(tether, big_l if length is None else length, quick=True)
    c = tether.axis
    q = float(np.linalg.norm(tether.normal_part(ref.upper + ref.lower))) / big_l
    if tension is None:
        assert length is not None
        tension = q * big_l**1.5 / math.sqrt(24.0 * max(length - big_l, 1e-9 * big_l)) + 1e-9
        start_l = float(length)
    else:
        start_l = big_l + min(q * q * big_l**3 / (24.0 * tension**2), 0.5 * big_l)
    normal = tether.normal_part(ref.upper)
    axial = math.sqrt(max(tension**2 - _dot(normal, normal), (0.3 * tension) ** 2))
    upper_tension = axial * c - normal
    return upper_tension + ref.upper + ref.lower, start_l


def straight_error(shape: Shape, reference: Straight) -> tuple[float, float]:
    """``|P (F_flexible - F_straight)| / |D_ref|`` at the upper and the lower node [-]."""
    scale = float(np.linalg.norm(reference.drag))
    tether = shape.tether
    return (
        float(np.linalg.norm(tether.normal_part(shape.upper - reference.upper))) / scale,
        float(np.linalg.norm(tether.normal_part(shape.lower - reference.lower))) / scale,
    )


@dataclass(frozen=True)
class Catenary:
    """The closed-form catenary through two points: ``z = a cosh((x - x0)/a) + C`` in the vertical
    plane of the chord, ``x`` horizontal from the lower node, ``a = H/(mu g)``.

    ``upper = -T(L_t)`` and ``lower = T(0)`` [N], ``T = H (e_h + sinh((x - x0)/a) e_z)``.
    """

    length: float
    horizontal_tension: float
    a: float
    x0: float
    upper: NDArray[np.float64]
    lower: NDArray[np.float64]
    sag: float

    @property
    def tension(self) -> float:
        """``|T(L_t)|`` [N]."""
        return float(np.linalg.norm(self.upper))


def _sinhc_minus_one(u: float) -> float:
    """``sinh(u)/u - 1`` without the cancellation at small ``u``."""
    if u < 0.05:
        u2 = u * u
        return u2 / 6.0 * (1.0 + u2 / 20.0 * (1.0 + u2 / 42.0 * (1.0 + u2 / 72.0 * (1.0 + u2 / 110.0))))
    return math.sinh(u) / u - 1.0


def catenary(
    q_lower: Any,
    q_upper: Any,
    weight: float,
    *,
    length: float | None = None,
    tension: float | None = None,
) -> Catenary:
    """The catenary of ``weight = mu g`` [N/m] between two points, given its ``length`` [m] or the
    ``tension`` at the upper point [N] (the taut branch: the shorter of the two catenaries with
    that tension).

    With the horizontal span ``h``, the rise ``v`` and ``u = h/(2a)``: the length follows from
    ``sqrt(L^2 - v^2) = 2 a sinh(u)``, the vertex from ``x0 = h/2 - a asinh(v/sqrt(L^2 - v^2))``,
    the upper tension ``H cosh((h - x0)/a)``.
    """
    ql, qu = np.asarray(q_lower, dtype=float), np.asarray(q_upper, dtype=float)
    chord = qu - ql
    h, v = math.hypot(chord[0], chord[1]), float(chord[2])
    e_h = np.array([chord[0] / h, chord[1] / h, 0.0])
    big_l = float(np.linalg.norm(chord))

    def stretch(u: float) -> float:  # sqrt(L^2 - v^2)/h - 1 of the catenary with h/(2a) = u
        return _sinhc_minus_one(u)

    def upper_tension(u: float) -> float:
        a = h / (2.0 * u)
        return weight * a * math.cosh(u + math.asinh(v / (h * (1.0 + stretch(u)))))

    if length is not None:
        if length <= big_l:
            raise ValueError("the length must exceed the chord")
        goal = (length - big_l) * (length + big_l) / (h * (math.sqrt(length**2 - v**2) + h))
        hi = 1.0
        while stretch(hi) < goal:
            hi *= 2.0
        u = brentq(lambda u: stretch(u) - goal, 0.0 + 1e-300, hi, xtol=1e-300, rtol=8.9e-16, maxiter=500)
    else:
        assert tension is not None
        lowest = minimize_scalar(
            upper_tension, bounds=(1e-6, 50.0), method="bounded", options={"xatol": 1e-12}
        )
        if tension < lowest.fun:
            raise ValueError(f"no catenary has an upper tension below {lowest.fun:.6g} N")
        lo = lowest.x
        while upper_tension(lo) < tension:
            lo /= 2.0
        u = brentq(lambda u: upper_tension(u) - tension, lo, lowest.x, xtol=1e-300, rtol=8.9e-16, maxiter=500)
    a = h / (2.0 * u)
    root_l2v2 = h * (1.0 + stretch(u))
    x0 = h / 2.0 - a * math.asinh(v / root_l2v2)
    big_h = weight * a
    lower = big_h * (e_h + math.sinh(-x0 / a) * np.array([0.0, 0.0, 1.0]))
    upper = -big_h * (e_h + math.sinh((h - x0) / a) * np.array([0.0, 0.0, 1.0]))
    arc = a * (math.sinh((h - x0) / a) + math.sinh(x0 / a))

    def distance(x: float) -> float:  # from the chord, of the point at horizontal distance x
        point = x * e_h + np.array([0.0, 0.0, a * (math.cosh((x - x0) / a) - math.cosh(x0 / a))])
        return float(np.linalg.norm(point - np.dot(point, chord) / big_l**2 * chord))

    sag = -minimize_scalar(
        lambda x: -distance(x), bounds=(0.0, h), method="bounded", options={"xatol": 1e-9}
    ).fun
    return Catenary(arc, big_h, a, x0, upper, lower, float(sag))


def rotated_case(case: Mapping[str, Any], angle: float) -> dict[str, Any]:
    """A deep copy of a case dict turned by ``angle`` [rad] about the vertical: positions,
    velocities, the wind's direction and the angular velocity."""
    cos, sin = math.cos(angle), math.sin(angle)

    def turn(vector: Any) -> list[float]:
        x, y, z = (float(v) for v in vector)
        return [cos * x - sin * y, sin * x + cos * y, z]

    out = {key: (dict(value) if isinstance(value, Mapping) else value) for key, value in case.items()}
    segment = out["segment"] = dict(case["segment"])
    for node in ("upper", "lower"):
        segment[node] = {key: turn(value) for key, value in case["segment"][node].items()}
    out["wind"] = dict(case["wind"], direction=turn(case["wind"].get("direction", (1.0, 0.0, 0.0))))
    if "angular_velocity" in case["tether"]:
        out["tether"] = dict(case["tether"], angular_velocity=turn(case["tether"]["angular_velocity"]))
    return out


__all__ = [
    "COARSE_RTOL",
    "FINE_RTOL",
    "Catenary",
    "OracleFailure",
    "Shape",
    "Straight",
    "Tether",
    "Wind",
    "catenary",
    "chord_drag",
    "initial_guess",
    "integrate",
    "read_case",
    "rotated_case",
    "solve",
    "solve_by_continuation",
    "straight",
    "straight_error",
]

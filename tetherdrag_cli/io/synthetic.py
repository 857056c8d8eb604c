"""A synthetic batch of states: the main tether of a pumping kite flying crosswind loops.

Used by ``tetherdrag batch --example`` so that a new user has a realistic state file at once.
Pure functions of time, no I/O.

The kite flies circles on a cone around a downwind axis elevated by ``beta`` while the tether
reels out at a constant speed, the reel-out phase of a pumping cycle (the situation of the
shipped case ``cases/crosswind-main-tether.toml``, an instant of an awebox-optimised cycle with
the kite at 46 m/s on 156 m of tether). One straight segment per instant, from the ground
station at the origin (lower node, at rest) to the kite (upper node):

    q_u(t) = L(t) u(psi(t)),   L(t) = L0 + v_r t,   psi(t) = omega t,
    u(psi) = cos(gamma) c + sin(gamma) (cos(psi) a + sin(psi) b),
    dq_u(t) = v_r u + L omega sin(gamma) (-sin(psi) a + cos(psi) b),

with the cone axis ``c = (cos beta, 0, sin beta)``, ``a = (-sin beta, 0, cos beta)`` and
``b = (0, 1, 0)``: unit vectors, x downwind, z up.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from ..physics.segment import SegmentStates


@dataclass(frozen=True)
class CrosswindOrbit:
    """Parameters of the synthetic orbit (defaults: a small pumping kite, AP2-like).

    Parameters
    ----------
    elevation : float
        Elevation ``beta`` of the cone axis [rad].
    cone_angle : float
        Half-opening angle ``gamma`` of the cone [rad].
    initial_length : float
        Tether length ``L0`` at ``t = 0`` [m].
    reel_out_speed : float
        ``v_r`` [m/s].
    loop_speed : float
        Crosswind speed of the kite at ``t = 0``, ``L0 omega sin(gamma)`` [m/s].
    loops : float
        Number of loops sampled [-].
    diameter : float
        Tether diameter [m].
    """

    elevation: float = math.radians(30.0)
    cone_angle: float = math.radians(15.0)
    initial_length: float = 200.0
    reel_out_speed: float = 3.0
    loop_speed: float = 45.0
    loops: float = 5.0
    diameter: float = 0.0044

    @property
    def angular_speed(self) -> float:
        """``omega`` [rad/s]."""
        return self.loop_speed / (self.initial_length * math.sin(self.cone_angle))

    @property
    def duration(self) -> float:
        """Time span sampled [s]."""
        return 2.0 * math.pi * self.loops / self.angular_speed

    def as_attributes(self) -> dict[str, float]:
        """The parameters, for the attributes of a state file (angles in radians)."""
        out = {f"orbit_{k}": float(v) for k, v in asdict(self).items()}
        out["orbit_angular_speed"] = self.angular_speed
        out["orbit_duration"] = self.duration
        return out


def sample_times(
    orbit: CrosswindOrbit, n_states: int, start: int = 0, stop: int | None = None
) -> NDArray[np.float64]:
    """Instants ``t_i = i T / M`` [s] of rows ``start:stop`` of ``M = n_states`` samples."""
    stop = n_states if stop is None else stop
    return np.arange(start, stop, dtype=float) * (orbit.duration / n_states)


def orbit_states(orbit: CrosswindOrbit, time: NDArray[np.float64]) -> SegmentStates:
    """The tether segment at instants ``time`` [s]: positions [m], velocities [m/s], diameter [m]."""
    beta, gamma = orbit.elevation, orbit.cone_angle
    c = np.array([math.cos(beta), 0.0, math.sin(beta)])
    a = np.array([-math.sin(beta), 0.0, math.cos(beta)])
    b = np.array([0.0, 1.0, 0.0])
    psi = orbit.angular_speed * time
    cos_psi, sin_psi = np.cos(psi)[:, None], np.sin(psi)[:, None]
    direction = math.cos(gamma) * c + math.sin(gamma) * (cos_psi * a + sin_psi * b)
    length = (orbit.initial_length + orbit.reel_out_speed * time)[:, None]
    tangent = math.sin(gamma) * (-sin_psi * a + cos_psi * b)
    upper = length * direction
    upper_velocity = orbit.reel_out_speed * direction + length * orbit.angular_speed * tangent
    zeros = np.zeros_like(upper)
    return SegmentStates(upper, zeros, upper_velocity, zeros.copy(), np.full(len(time), orbit.diameter))

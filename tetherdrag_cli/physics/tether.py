"""The flexible tether of a case (``[tether]``): its mass, what fixes its length, and its loads.

A quasi-static, inextensible, perfectly flexible tether of length ``L_t`` hangs between the two
nodes of a segment. This module holds what the shape solver (:mod:`.flexible`) asks of the case:

- :class:`TetherSpec`, the ``[tether]`` table (``mass_per_length`` or ``density``; exactly one of
  ``tension`` at the upper node and ``length``; ``angular_velocity``; ``gravity``) and its reader
  :func:`read_tether`;
- :func:`chord_rotation`, the chord's own angular velocity
  ``omega_c = (q_u - q_l) x (dq_u - dq_l) / |q_u - q_l|^2`` [rad/s], and :func:`frame_rotation`,
  the rotation of the frame in which the shape is steady (a user's ``angular_velocity``, checked
  against the node velocities, or ``omega_c``);
- :func:`tether_loads`, the load per unit length ``f`` [N/m] at points of the shape: drag (the
  case's law, wind, air, ``C_D(Re)`` and ``epsilon`` at the local point with the local unit
  tangent), weight ``mu g (-z)`` and the centrifugal load ``-mu omega x (omega x (r - q_l))``.

``docs/theory.md`` ("The flexible tether") gives the equations and the assumptions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .elements import local_coefficients
from .environment import Environment
from .laws import LocalFlow
from .registry import CaseTable
from .segment import SegmentStates
from .vectors import cross

#: Standard gravity [m/s^2], the default of ``[tether] gravity``.
STANDARD_GRAVITY = 9.81
#: How far a user's ``angular_velocity`` may differ from the chord's rotation in the part normal
#: to the chord, relative to ``max(1 rad/s, |omega|)`` [-] (the issue's "to 1e-9").
OMEGA_TOLERANCE = 1e-9


@dataclass(frozen=True)
class TetherSpec:
    """The ``[tether]`` table of a case.

    Parameters
    ----------
    mass_per_length : float or None
        ``mu`` [kg/m]; ``None`` when ``density`` gives it.
    density : float or None
        Material density [kg/m^3]: ``mu = density pi d^2 / 4`` with the segment's diameter.
    tension : float or None
        Tension magnitude at the upper node [N]; the length follows.
    length : float or None
        Tether length ``L_t`` [m], at least the chord; the tension follows.
    angular_velocity : tuple of 3 floats or None
        Rotation ``omega`` [rad/s] of the frame in which the shape is steady; default the
        chord's own rotation.
    gravity : float
        ``g`` [m/s^2], along ``-z``.
    """

    mass_per_length: float | None = None
    density: float | None = None
    tension: float | None = None
    length: float | None = None
    angular_velocity: tuple[float, float, float] | None = None
    gravity: float = STANDARD_GRAVITY

    @property
    def mode(self) -> str:
        """``"tension"`` (the tension at the upper node given) or ``"length"``."""
        return "tension" if self.tension is not None else "length"

    def mass(self, diameter: float | NDArray[np.float64]) -> NDArray[np.float64]:
        """``mu`` [kg/m] of a tether of ``diameter`` [m] (``mass_per_length`` when given)."""
        if self.mass_per_length is not None:
            return np.broadcast_to(np.float64(self.mass_per_length), np.shape(diameter)).astype(float)
        assert self.density is not None
        return np.asarray(self.density * math.pi * np.asarray(diameter, dtype=float) ** 2 / 4.0)


def read_tether(table: CaseTable) -> TetherSpec:
    """Read a ``[tether]`` table (keys in ``docs/case-format.md``).

    Raises
    ------
    InputError
        Naming the file and the key: neither or both of ``mass_per_length`` and ``density``, or of
        ``tension`` and ``length``; a mass, density, tension or length that is not positive.
    """
    mass = _one_of(table, "mass_per_length", "density", "the tether's mass")
    given = _one_of(table, "tension", "length", "what fixes the shape")
    positive_check = (lambda x: x > 0.0, "> 0")
    values = {key: table.number(key, None, *positive_check) for key in (mass, given)}
    omega = table.vector("angular_velocity") if table.has("angular_velocity") else None
    gravity = table.number("gravity", STANDARD_GRAVITY, lambda g: g >= 0.0, ">= 0")
    return TetherSpec(
        mass_per_length=values.get("mass_per_length"),
        density=values.get("density"),
        tension=values.get("tension"),
        length=values.get("length"),
        angular_velocity=None if omega is None else (float(omega[0]), float(omega[1]), float(omega[2])),
        gravity=gravity,
    )


def _one_of(table: CaseTable, first: str, second: str, what: str) -> str:
    """The one of two keys present; an error naming them when neither or both are."""
    if table.has(first) and table.has(second):
        raise table.error(second, f"give {first} or {second} ({what}), not both")
    if not table.has(first) and not table.has(second):
        raise table.error(first, f"missing: give {first} or {second} ({what})")
    return first if table.has(first) else second


def chord_rotation(states: SegmentStates) -> NDArray[np.float64]:
    """The chord's angular velocity ``(q_u - q_l) x (dq_u - dq_l) / |q_u - q_l|^2`` [rad/s], (M, 3).

    Examples
    --------
    A chord of 100 m along z whose upper node moves at 10 m/s along x turns at 0.1 rad/s about y:

    >>> s = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [10, 0, 0], [0, 0, 0], 0.005)
    >>> chord_rotation(s).tolist()
    [[0.0, 0.1, 0.0]]
    """
    axis = states.axis
    dv = states.upper_velocity - states.lower_velocity
    return np.cross(axis, dv) / np.einsum("mk,mk->m", axis, axis)[:, None]


def omega_mismatch(states: SegmentStates, omega: NDArray[np.float64]) -> NDArray[np.float64]:
    """How far ``omega``'s part normal to the chord is from the chord's rotation, relative to
    ``max(1 rad/s, |omega|)`` [-], shape (M,): 0 when ``omega x (q_u - q_l) = (dq_u - dq_l)``
    normal to the chord, as the node velocities require."""
    c = states.axis / states.length[:, None]
    normal = omega - np.einsum("mk,mk->m", omega, c)[:, None] * c
    scale = np.maximum(1.0, np.linalg.norm(omega, axis=-1))
    return np.asarray(np.linalg.norm(normal - chord_rotation(states), axis=-1) / scale)


def frame_rotation(states: SegmentStates, spec: TetherSpec) -> NDArray[np.float64]:
    """``omega`` [rad/s], shape (M, 3): the user's ``angular_velocity``, or the chord's rotation.

    Raises
    ------
    ValueError
        When the user's ``omega`` disagrees with the node velocities (:func:`omega_mismatch`
        above :data:`OMEGA_TOLERANCE`); the case reader turns it into an ``InputError``.
    """
    if spec.angular_velocity is None:
        return chord_rotation(states)
    omega = np.broadcast_to(np.asarray(spec.angular_velocity, dtype=float), (len(states), 3)).copy()
    mismatch = omega_mismatch(states, omega)
    if np.any(mismatch > OMEGA_TOLERANCE):
        worst = float(mismatch.max())
        raise ValueError(
            f"its part normal to the chord must equal the chord's rotation (q_u - q_l) x (dq_u - dq_l)"
            f" / |q_u - q_l|^2 = {np.array2string(chord_rotation(states)[int(mismatch.argmax())], precision=6)}"
            f" rad/s to {OMEGA_TOLERANCE:g}, differs by {worst:.3g}"
        )
    return omega


@dataclass(frozen=True)
class TetherLoad:
    """What the loads of :func:`tether_loads` need, per state: the case's environment and the
    tether's motion. Arrays have shape (M, ...) and broadcast against the points.

    Parameters
    ----------
    environment : Environment
        Wind, air, C_D and drag law.
    epsilon : float
        Smooth-norm parameter of the drag law [m/s].
    diameter : ndarray, shape (M,)
        ``d`` [m].
    mass : ndarray, shape (M,)
        ``mu`` [kg/m].
    gravity : float
        ``g`` [m/s^2].
    lower_position, lower_velocity : ndarray, shape (M, 3)
        ``q_l`` [m], ``dq_l`` [m/s].
    omega : ndarray, shape (M, 3)
        Frame rotation [rad/s].
    axial : ndarray, shape (M, 3)
        ``((dq_u - dq_l) . c) c`` [m/s], the chord's stretching rate at the upper node.
    """

    environment: Environment
    epsilon: float
    diameter: NDArray[np.float64]
    mass: NDArray[np.float64]
    gravity: float
    lower_position: NDArray[np.float64]
    lower_velocity: NDArray[np.float64]
    omega: NDArray[np.float64]
    axial: NDArray[np.float64]

    @classmethod
    def of(
        cls, states: SegmentStates, environment: Environment, spec: TetherSpec, epsilon: float
    ) -> TetherLoad:
        """The loads of ``M`` states of a case with ``[tether]`` ``spec``."""
        c = states.axis / states.length[:, None]
        dv = states.upper_velocity - states.lower_velocity
        return cls(
            environment,
            float(epsilon),
            np.asarray(states.diameter, dtype=float),
            spec.mass(states.diameter),
            float(spec.gravity),
            states.lower_position,
            states.lower_velocity,
            frame_rotation(states, spec),
            np.einsum("mk,mk->m", dv, c)[:, None] * c,
        )

    def take(self, index: NDArray[np.intp]) -> TetherLoad:
        """The loads of the states ``index``."""
        return replace(
            self,
            diameter=self.diameter[index],
            mass=self.mass[index],
            lower_position=self.lower_position[index],
            lower_velocity=self.lower_velocity[index],
            omega=self.omega[index],
            axial=self.axial[index],
        )

    def velocity(self, r: NDArray[np.float64], sigma: NDArray[np.float64]) -> NDArray[np.float64]:
        """Material velocity ``v = dq_l + omega x (r - q_l) + sigma ((dq_u - dq_l) . c) c`` [m/s]
        at points ``r`` (M, P, 3) [m] and arc-length fractions ``sigma = s / L_t`` (M, P) [-]."""
        relative = r - self.lower_position[:, None, :]
        return (
            self.lower_velocity[:, None, :]
            + cross(self.omega[:, None, :], relative)
            + sigma[..., None] * self.axial[:, None, :]
        )

    def apparent(self, r: NDArray[np.float64], sigma: NDArray[np.float64]) -> NDArray[np.float64]:
        """Apparent velocity ``u_inf(z) - v`` [m/s] at points ``r`` (M, P, 3) [m], ``sigma`` (M, P)."""
        return np.asarray(self.environment.wind.velocity(r[..., 2]) - self.velocity(r, sigma))

    def reynolds(self, r: NDArray[np.float64], sigma: NDArray[np.float64]) -> NDArray[np.float64]:
        """``Re = rho |u_a|_eps d / mu`` [-] at points ``r`` (M, P, 3) [m], ``sigma`` (M, P), as
        the drag uses it (:func:`~tetherdrag_cli.physics.elements.local_coefficients`; NaN where
        ``C_D`` does not depend on it)."""
        apparent = self.apparent(r, sigma)
        speed = np.sqrt(np.einsum("mpk,mpk->mp", apparent, apparent) + self.epsilon * self.epsilon)
        _, reynolds, _ = local_coefficients(self.environment, r[..., 2], speed, self.diameter[:, None])
        return np.asarray(reynolds)

    def inertial(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weight and centrifugal load per unit length [N/m] at points ``r`` (M, P, 3) [m]:
        ``mu g (-z) - mu omega x (omega x (r - q_l))``."""
        relative = r - self.lower_position[:, None, :]
        omega = self.omega[:, None, :]
        load = -self.mass[:, None, None] * cross(omega, cross(omega, relative))
        load[..., 2] -= self.mass[:, None] * self.gravity
        return load

    def drag(
        self, r: NDArray[np.float64], tangent: NDArray[np.float64], sigma: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Drag per unit length [N/m] at points ``r`` (M, P, 3) [m] with unit tangents ``tangent``
        (M, P, 3) [-]: the case's law with the local apparent velocity ``u_inf(z) - v``, ``C_D``
        and density at the point, ``epsilon`` and no length smoothing."""
        shape = r.shape[:-1]
        flat_r = r.reshape(-1, 3)
        apparent = self.apparent(r, sigma).reshape(-1, 3)
        speed_sq = np.einsum("pk,pk->p", apparent, apparent) + self.epsilon * self.epsilon
        diameter = np.broadcast_to(self.diameter[:, None], shape).reshape(-1, 1)
        density, _, cd = local_coefficients(self.environment, flat_r[:, 2], np.sqrt(speed_sq), diameter[:, 0])
        # Each point is a segment of unit length along its tangent: the law's density per unit phi
        # is then per unit length.
        flow = LocalFlow(
            apparent[:, None, :],
            speed_sq[:, None],
            tangent.reshape(-1, 3),
            cd[:, None],
            density[:, None],
            diameter,
            self.epsilon,
            0.0,
        )
        return np.asarray(self.environment.law.force_density(flow)).reshape(*shape, 3)

    def total(
        self, r: NDArray[np.float64], tangent: NDArray[np.float64], sigma: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Every load per unit length [N/m]: :meth:`drag` plus :meth:`inertial`."""
        return self.drag(r, tangent, sigma) + self.inertial(r)

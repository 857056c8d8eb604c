"""Environment models: wind profiles and air properties as functions of height.

Every model is a small frozen dataclass with vectorised methods of the height ``z`` [m]
(any shape). Wind models return the wind velocity vector, shape ``z.shape + (3,)`` [m/s];
air models return the density [kg/m^3] and the dynamic viscosity [Pa s] with the shape of ``z``.

Each wind model also lists its ``kink_heights`` [m]: heights where the profile is not smooth
(the power law at the ground, the clamped log law at the roughness length, the points of a
table). The reference quadrature splits its integral there.

Models that are only meant for a range of heights (a table of measured wind, the troposphere)
say so through a ``height_warnings(z_low, z_high)`` method; :func:`environment_warnings` collects
those messages for a set of segments, and the commands print them on stderr.

The registries ``WIND_PROFILES`` and ``AIR_MODELS`` map the case-file names to the classes; new
models are added there without touching the kernels.

References
----------
Definitions and default values follow the public awebox toolbox (``z_ref = 10 m``,
``z0 = 0.1 m``, ``alpha = 0.15``), see ``shared/notes/physics.md``. Unlike awebox, which smooths
``|z|``, the profiles here are exactly zero at and below ``z = 0`` (power) and ``z = z0`` (log),
so the reference integral is well defined down to the ground. The ISA troposphere uses the
constants of the physics notes (awebox's); U.S. Standard Atmosphere, 1976 (NOAA/NASA/USAF,
NOAA-S/T 76-1562) uses g0 = 9.80665 m/s^2, R = 287.053 J/(kg K), geopotential height and
Sutherland's law with S = 110.4 K, see ``tests/test_environment.py`` for the difference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drag_coefficient import DragCoefficientModel
from .laws import NoteLaw

if TYPE_CHECKING:
    from .segment import SegmentStates

#: Dynamic viscosity of air at sea level in the ISA [Pa s], the default of uniform air.
SEA_LEVEL_VISCOSITY = 1.789e-5


def _unit_direction(direction: ArrayLike) -> NDArray[np.float64]:
    d = np.asarray(direction, dtype=float).reshape(3)
    return d / np.linalg.norm(d)


class WindProfile(Protocol):
    """What the kernels need of a wind model."""

    @property
    def kink_heights(self) -> tuple[float, ...]:
        """Heights [m] where the profile is not smooth."""
        ...

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``, at heights ``z`` [m]."""
        ...


class AirModel(Protocol):
    """What the kernels need of an air model."""

    def density(self, z: ArrayLike) -> NDArray[np.float64]:
        """Air density [kg/m^3] at heights ``z`` [m]."""
        ...

    def viscosity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Dynamic viscosity [Pa s] at heights ``z`` [m]."""
        ...


class DragLaw(Protocol):
    """What the kernels need of a drag law (:mod:`tetherdrag_cli.physics.elements` defines them)."""

    @property
    def name(self) -> str:
        """The case-file name (``[drag] law``)."""
        ...

    def force_density(
        self,
        apparent: NDArray[np.float64],
        speed_squared: NDArray[np.float64],
        axis: NDArray[np.float64],
        cd: NDArray[np.float64],
        density: NDArray[np.float64],
        diameter: NDArray[np.float64],
        epsilon: float,
        length_smoothing: float | NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Drag per unit ``phi`` [N], shape (M, P, 3); see ``laws.NoteLaw``."""
        ...


@dataclass(frozen=True)
class UniformWind:
    """The same wind at every height.

    Parameters
    ----------
    speed : float
        Wind speed [m/s].
    direction : array_like, shape (3,)
        Horizontal direction of the wind, normalised on construction [-].

    Examples
    --------
    >>> UniformWind(8.0, (0.0, 1.0, 0.0)).velocity([10.0, 200.0]).tolist()
    [[0.0, 8.0, 0.0], [0.0, 8.0, 0.0]]
    """

    speed: float
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    kink_heights: tuple[float, ...] = field(default=(), init=False)

    def speed_at(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind speed [m/s] at heights ``z`` [m]."""
        return np.full(np.shape(z), float(self.speed))

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``."""
        return self.speed_at(z)[..., None] * _unit_direction(self.direction)


@dataclass(frozen=True)
class PowerWind:
    """Power-law wind profile.

    Parameters
    ----------
    speed : float
        Wind speed at the reference height [m/s].
    reference_height : float
        Reference height ``z_ref`` [m].
    exponent : float
        Power-law exponent ``alpha`` [-] (0.1 smooth ground to 0.4 city).
    direction : array_like, shape (3,)
        Horizontal direction of the wind [-].

    Notes
    -----
    ``u(z) = u_ref (z / z_ref)^alpha`` for ``z > 0`` and ``u = 0`` for ``z <= 0``. The derivative
    is infinite at the ground, which lowers the convergence order of the element models to about
    ``1 + 2 alpha`` for a tether anchored there.

    Examples
    --------
    >>> PowerWind(10.0, 10.0, 0.15).speed_at([-1.0, 0.0, 10.0, 100.0]).round(6).tolist()
    [0.0, 0.0, 10.0, 14.125375]
    """

    speed: float
    reference_height: float = 10.0
    exponent: float = 0.15
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    @property
    def kink_heights(self) -> tuple[float, ...]:
        return (0.0,)

    def speed_at(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind speed [m/s] at heights ``z`` [m]."""
        z = np.asarray(z, dtype=float)
        zpos = np.maximum(z, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.speed * (zpos / self.reference_height) ** self.exponent
        return np.where(z > 0.0, u, 0.0)

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``."""
        return self.speed_at(z)[..., None] * _unit_direction(self.direction)


@dataclass(frozen=True)
class LogWind:
    """Logarithmic wind profile, clamped to zero below the roughness length.

    Parameters
    ----------
    speed : float
        Wind speed at the reference height [m/s].
    reference_height : float
        Reference height ``z_ref`` [m]; must exceed ``roughness``.
    roughness : float
        Roughness length ``z0`` [m].
    direction : array_like, shape (3,)
        Horizontal direction of the wind [-].

    Notes
    -----
    ``u(z) = u_ref ln(z / z0) / ln(z_ref / z0)`` for ``z > z0`` and ``u = 0`` for ``z <= z0``.

    Examples
    --------
    >>> LogWind(5.0, 10.0, 0.1).speed_at([0.05, 0.1, 10.0, 100.0]).round(6).tolist()
    [0.0, 0.0, 5.0, 7.5]
    """

    speed: float
    reference_height: float = 10.0
    roughness: float = 0.1
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    @property
    def kink_heights(self) -> tuple[float, ...]:
        return (float(self.roughness),)

    def speed_at(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind speed [m/s] at heights ``z`` [m]."""
        z = np.asarray(z, dtype=float)
        zc = np.maximum(z, self.roughness)
        return self.speed * np.log(zc / self.roughness) / np.log(self.reference_height / self.roughness)

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``."""
        return self.speed_at(z)[..., None] * _unit_direction(self.direction)


@dataclass(frozen=True)
class UniformAir:
    """Air of the same density and viscosity at every height.

    Parameters
    ----------
    density : float
        Air density [kg/m^3].
    viscosity : float
        Dynamic viscosity [Pa s]; only Reynolds-number drag laws use it.

    Examples
    --------
    >>> UniformAir(1.225).density([0.0, 500.0]).tolist()
    [1.225, 1.225]
    """

    density_value: float = 1.225
    viscosity_value: float = SEA_LEVEL_VISCOSITY

    def density(self, z: ArrayLike) -> NDArray[np.float64]:
        """Air density [kg/m^3] at heights ``z`` [m]."""
        return np.full(np.shape(z), float(self.density_value))

    def viscosity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Dynamic viscosity [Pa s] at heights ``z`` [m]."""
        return np.full(np.shape(z), float(self.viscosity_value))


def _in_states(count: int, total: int) -> str:
    return "" if total == 1 else f" in {count} of {total} states"


@dataclass(frozen=True)
class TableWind:
    """Wind tabulated at heights, piecewise linear between them, constant beyond the ends.

    Parameters
    ----------
    heights : tuple of float
        Heights ``z_k`` [m], strictly increasing, at least two.
    velocities : tuple of 3-tuples of float
        Wind velocity vectors at those heights [m/s], in the earth frame.

    Notes
    -----
    Each component is interpolated linearly in ``z``; below ``z_0`` and above ``z_n`` the wind
    is that of the nearest end (:meth:`height_warnings` says when a segment goes there). The
    profile has kinks at every table height, so ``kink_heights`` are the table's heights.

    Examples
    --------
    >>> wind = TableWind.from_speeds((0.0, 100.0), (0.0, 10.0), (1.0, 0.0, 0.0))
    >>> wind.velocity([50.0, 150.0]).tolist()
    [[5.0, 0.0, 0.0], [10.0, 0.0, 0.0]]
    """

    heights: tuple[float, ...]
    velocities: tuple[tuple[float, ...], ...]
    _h: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _v: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        h = np.asarray(self.heights, dtype=float)
        v = np.asarray(self.velocities, dtype=float)
        if h.ndim != 1 or len(h) < 2:
            raise ValueError("a wind table needs at least two heights")
        if v.shape != (len(h), 3):
            raise ValueError(f"need one 3-vector per height: {len(h)} heights, velocities of shape {v.shape}")
        if not (np.all(np.isfinite(h)) and np.all(np.isfinite(v))):
            raise ValueError("heights and velocities must be finite")
        if np.any(np.diff(h) <= 0.0):
            raise ValueError("heights must be strictly increasing")
        object.__setattr__(self, "_h", h)
        object.__setattr__(self, "_v", v)

    @classmethod
    def from_speeds(
        cls, heights: ArrayLike, speeds: ArrayLike, direction: ArrayLike = (1.0, 0.0, 0.0)
    ) -> TableWind:
        """A table of wind speeds [m/s] along one ``direction`` (normalised) at ``heights`` [m]."""
        unit = _unit_direction(direction)
        s = np.asarray(speeds, dtype=float).reshape(-1)
        vel = tuple(tuple(float(c) for c in x * unit) for x in s)
        return cls(tuple(float(h) for h in np.asarray(heights, dtype=float).reshape(-1)), vel)

    @property
    def kink_heights(self) -> tuple[float, ...]:
        return tuple(float(h) for h in self.heights)

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``."""
        z = np.asarray(z, dtype=float)
        return np.stack([np.interp(z, self._h, self._v[:, k]) for k in range(3)], axis=-1)

    def speed_at(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind speed ``|u_inf|`` [m/s] at heights ``z`` [m]."""
        return np.asarray(np.linalg.norm(self.velocity(z), axis=-1), dtype=float)

    def height_warnings(self, z_low: NDArray[np.float64], z_high: NDArray[np.float64]) -> list[str]:
        """Messages for segments spanning ``[z_low, z_high]`` [m] that leave the table."""
        low, high = float(self._h[0]), float(self._h[-1])
        below, above = z_low < low, z_high > high
        if not (below.any() or above.any()):
            return []
        parts = []
        if below.any():
            parts.append(
                f"below {low:g} m{_in_states(int(below.sum()), len(z_low))} (down to {z_low.min():g} m)"
            )
        if above.any():
            parts.append(
                f"above {high:g} m{_in_states(int(above.sum()), len(z_high))} (up to {z_high.max():g} m)"
            )
        return [
            f"the segment leaves the wind table ({low:g} to {high:g} m): {' and '.join(parts)}; "
            "the wind is held constant beyond the table's ends"
        ]


@dataclass(frozen=True)
class IsaAir:
    """The troposphere of the International Standard Atmosphere, by height.

    Parameters
    ----------
    sea_level_density : float
        ``rho0`` [kg/m^3] at ``z = 0``.
    sea_level_temperature : float
        ``T0`` [K] at ``z = 0``.
    lapse_rate : float
        ``gamma`` [K/m], the temperature decrease with height.
    gas_constant : float
        Specific gas constant of air ``R`` [J/(kg K)].
    gravity : float
        ``g`` [m/s^2].
    sea_level_viscosity : float
        ``mu0`` [Pa s] at ``T0``.
    sutherland_constant : float
        Sutherland's temperature ``C`` [K].

    Notes
    -----
    ``T = T0 - gamma z``, ``rho = rho0 (T/T0)^(g/(gamma R) - 1)`` and Sutherland's law
    ``mu = mu0 (T0 + C)/(T + C) (T/T0)^(3/2)``, with the constants of the physics notes (awebox's
    defaults): 288.15 K, 6.5e-3 K/m, 287.053 J/(kg K), 9.81 m/s^2, 1.225 kg/m^3, 1.789e-5 Pa s,
    120 K. ``z`` is used as the height above mean sea level; the troposphere ends at 11 km
    (``valid_heights``), beyond which :meth:`height_warnings` warns.

    References
    ----------
    ISO 2533:1975, *Standard Atmosphere*; U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562),
    whose constants (g0 = 9.80665 m/s^2, geopotential height, S = 110.4 K) differ slightly; the
    difference is bounded in ``tests/test_environment.py``.

    Examples
    --------
    >>> air = IsaAir()
    >>> float(air.density(0.0)), round(float(air.density(1000.0)), 4)
    (1.225, 1.1116)
    """

    sea_level_density: float = 1.225
    sea_level_temperature: float = 288.15
    lapse_rate: float = 6.5e-3
    gas_constant: float = 287.053
    gravity: float = 9.81
    sea_level_viscosity: float = SEA_LEVEL_VISCOSITY
    sutherland_constant: float = 120.0
    valid_heights: tuple[float, float] = field(default=(-5000.0, 11000.0), init=False, repr=False)

    def temperature(self, z: ArrayLike) -> NDArray[np.float64]:
        """Temperature ``T = T0 - gamma z`` [K] at heights ``z`` [m]."""
        return np.asarray(self.sea_level_temperature - self.lapse_rate * np.asarray(z, dtype=float))

    def density(self, z: ArrayLike) -> NDArray[np.float64]:
        """Air density ``rho0 (T/T0)^(g/(gamma R) - 1)`` [kg/m^3] at heights ``z`` [m]."""
        exponent = self.gravity / (self.lapse_rate * self.gas_constant) - 1.0
        ratio = self.temperature(z) / self.sea_level_temperature
        return np.asarray(self.sea_level_density * ratio**exponent)

    def viscosity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Dynamic viscosity by Sutherland's law [Pa s] at heights ``z`` [m]."""
        t = self.temperature(z)
        t0, c = self.sea_level_temperature, self.sutherland_constant
        return np.asarray(self.sea_level_viscosity * (t0 + c) / (t + c) * (t / t0) ** 1.5)

    def height_warnings(self, z_low: NDArray[np.float64], z_high: NDArray[np.float64]) -> list[str]:
        """Messages for segments spanning ``[z_low, z_high]`` [m] outside the troposphere model."""
        low, high = self.valid_heights
        out = (z_low < low) | (z_high > high)
        if not out.any():
            return []
        return [
            f"the segment reaches outside the ISA troposphere model ({low:g} to {high:g} m)"
            f"{_in_states(int(out.sum()), len(z_low))} (z from {z_low.min():g} to {z_high.max():g} m); "
            "its formulas are extrapolated there"
        ]


#: Wind profiles by their case-file name (``[wind] profile``).
WIND_PROFILES: dict[str, type] = {
    "uniform": UniformWind,
    "power": PowerWind,
    "log": LogWind,
    "table": TableWind,
}

#: Air models by their case-file name (``[air] model``).
AIR_MODELS: dict[str, type] = {"uniform": UniformAir, "isa": IsaAir}


@dataclass(frozen=True)
class Environment:
    """Everything the kernels need besides the segment's state.

    Parameters
    ----------
    wind : WindProfile
        Wind velocity as a function of height.
    air : AirModel
        Air density and viscosity as functions of height.
    drag_coefficient : DragCoefficientModel
        Drag coefficient of an element as a function of its Reynolds number.
    law : DragLaw
        How the drag follows from the apparent velocity: the note's eq. (10) (``NoteLaw``, the
        default) or the cross-flow principle (``CrossflowLaw``), see
        :mod:`tetherdrag_cli.physics.laws`.

    Examples
    --------
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(LogWind(5.0), UniformAir(1.225), ConstantDragCoefficient(1.0))
    >>> env.wind.kink_heights
    (0.1,)
    """

    wind: WindProfile
    air: AirModel
    drag_coefficient: DragCoefficientModel
    law: DragLaw = field(default_factory=NoteLaw)


def environment_warnings(states: SegmentStates, environment: Environment) -> list[str]:
    """What the environment models say about the heights the segments reach.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    environment : Environment
        The models; those with a ``height_warnings(z_low, z_high)`` method are asked.

    Returns
    -------
    list of str
        One line per problem (a segment leaving a wind table, or the troposphere), aggregated
        over the states; empty when there is none.
    """
    zl = states.lower_position[:, 2]
    zu = states.upper_position[:, 2]
    z_low, z_high = np.minimum(zl, zu), np.maximum(zl, zu)
    messages: list[str] = []
    for model in (environment.wind, environment.air):
        check: Any = getattr(model, "height_warnings", None)
        if check is not None:
            messages.extend(check(z_low, z_high))
    return messages

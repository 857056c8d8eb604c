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

The registries ``WIND_PROFILES`` and ``AIR_MODELS`` (:class:`~tetherdrag_cli.physics.registry.Registry`)
map the case-file names (``[wind] profile``, ``[air] model``) to entries: the class, its case-file
reader and the keys it takes. Everything else is asked of the model itself (the methods of
:class:`WindProfile` and :class:`AirModel`): a profile's kinks, its non-smooth features as data
(:class:`PowerLawGround`, :class:`RoughnessLength`, :class:`KinkHeights`) for the graded rule and
the predicted order, its CasADi form, its compiled-kernel numbers. A profile or an air model
registered from outside the package works everywhere (without the optional facts: no grading,
order 2 predicted from its kinks alone, no export, the numpy path).

References
----------
Definitions and default values follow the public awebox toolbox (``z_ref = 10 m``,
``z0 = 0.1 m``, ``alpha = 0.15``), see ``shared/notes/physics.md``. Unlike awebox, which smooths
``|z|``, the profiles here are exactly zero at and below ``z = 0`` (power) and ``z = z0`` (log),
so the reference integral is well defined down to the ground. The ISA troposphere uses the
constants of the physics notes (awebox's); U.S. Standard Atmosphere, 1976 (NOAA/NASA/USAF,
NOAA-S/T 76-1562) uses g0 = 9.80665 m/s^2, R = 287.053 J/(kg K), geopotential height and
Sutherland's law with S = 110.4 K, see ``tests/physics/test_environment.py`` for the difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drag_coefficient import DragCoefficientModel
from .laws import LocalFlow, NoteLaw
from .registry import CaseTable, Entry, Registry, non_negative, positive
from .wind_features import KernelWind, KinkHeights, PowerLawGround, RoughnessLength, WindFeature

if TYPE_CHECKING:
    from .segment import SegmentStates

#: Dynamic viscosity of air at sea level in the ISA [Pa s], the default of uniform air.
SEA_LEVEL_VISCOSITY = 1.789e-5
#: Highest node with ``[air] model = "isa"`` [m]: the troposphere's temperature falls to 28 K at
#: 40 km and to zero at 44.3 km, where its density and viscosity stop being numbers.
MAX_ISA_HEIGHT = 4e4


def _unit_direction(direction: ArrayLike) -> NDArray[np.float64]:
    d = np.asarray(direction, dtype=float).reshape(3)
    return d / np.linalg.norm(d)


class WindProfile(Protocol):
    """What the kernels need of a wind model.

    ``kink_heights`` and ``velocity`` are required. Optional (asked with ``getattr``, absent
    means "none"): ``features`` (tuple of :data:`WindFeature`, the non-smooth features as data;
    absent: only the kinks are known), ``symbolic(ca, z)`` (the velocity as a CasADi 3-vector at
    the SX height ``z``, for ``export``), ``kernel_wind()`` (:data:`KernelWind`, for the compiled
    loop, which trusts it only from the class that defines it, not a subclass) and
    ``height_warnings(z_low, z_high)`` (messages on heights outside the model's range).
    """

    @property
    def kink_heights(self) -> tuple[float, ...]:
        """Heights [m] where the profile is not smooth."""
        ...

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``, at heights ``z`` [m]."""
        ...


class AirModel(Protocol):
    """What the kernels need of an air model.

    Optional (asked with ``getattr``): ``symbolic_density(ca, z)`` and
    ``symbolic_viscosity(ca, z)`` (CasADi forms, for ``export``), ``kernel_density()`` (a density
    the same at every height, for the compiled loop), ``height_limit`` (``(z_max, what)``: the
    highest node a case may have, and what represents no more above it), ``density_profile``
    (``"constant"`` or ``"monotonic"`` in height, for the plausibility screen), ``height_warnings``.
    """

    def density(self, z: ArrayLike) -> NDArray[np.float64]:
        """Air density [kg/m^3] at heights ``z`` [m]."""
        ...

    def viscosity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Dynamic viscosity [Pa s] at heights ``z`` [m]."""
        ...


class DragLaw(Protocol):
    """What the kernels need of a drag law (:mod:`tetherdrag_cli.physics.laws` defines them).

    Optional: ``symbolic_force(ca, ua, t, cd, rho, d, epsilon, smoothing)``, its CasADi form.
    """

    @property
    def name(self) -> str:
        """The case-file name (``[drag] law``)."""
        ...

    def force_density(self, flow: LocalFlow) -> NDArray[np.float64]:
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

    @property
    def features(self) -> tuple[WindFeature, ...]:
        """None: the profile is smooth."""
        return ()

    def symbolic(self, ca: Any, z: Any) -> Any:
        """The velocity [m/s] as a CasADi 3-vector at the SX height ``z`` [m]."""
        return float(self.speed) * ca.DM(_unit_direction(self.direction))

    def kernel_wind(self) -> KernelWind:
        """The compiled loop's code 0 and ``[u_ref, 0, 0, 0]``."""
        return 0, (float(self.speed), 0.0, 0.0, 0.0), _unit_direction(self.direction)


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

    @property
    def features(self) -> tuple[WindFeature, ...]:
        """The ground, where ``u ~ z^alpha``."""
        return (PowerLawGround(0.0, float(self.exponent), float(self.speed)),)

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

    def symbolic(self, ca: Any, z: Any) -> Any:
        """The velocity [m/s] as a CasADi 3-vector at the SX height ``z`` [m]."""
        positive = ca.fmax(z, 1e-300)  # the other branch of if_else must stay finite
        u = ca.if_else(z > 0.0, self.speed * (positive / self.reference_height) ** self.exponent, 0.0)
        return u * ca.DM(_unit_direction(self.direction))

    def kernel_wind(self) -> KernelWind:
        """The compiled loop's code 1 and ``[u_ref, z_ref, alpha, 0]``."""
        numbers = (float(self.speed), float(self.reference_height), float(self.exponent), 0.0)
        return 1, numbers, _unit_direction(self.direction)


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

    @property
    def features(self) -> tuple[WindFeature, ...]:
        """The roughness length ``z0``."""
        return (RoughnessLength(float(self.roughness)),)

    def speed_at(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind speed [m/s] at heights ``z`` [m]."""
        z = np.asarray(z, dtype=float)
        zc = np.maximum(z, self.roughness)
        return self.speed * np.log(zc / self.roughness) / np.log(self.reference_height / self.roughness)

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``."""
        return self.speed_at(z)[..., None] * _unit_direction(self.direction)

    def symbolic(self, ca: Any, z: Any) -> Any:
        """The velocity [m/s] as a CasADi 3-vector at the SX height ``z`` [m]."""
        z0 = float(self.roughness)
        u = self.speed * ca.log(ca.fmax(z, z0) / z0) / np.log(self.reference_height / z0)
        return u * ca.DM(_unit_direction(self.direction))

    def kernel_wind(self) -> KernelWind:
        """The compiled loop's code 2 and ``[u_ref, z_ref, z0, ln(z_ref / z0)]``."""
        # ln(z_ref / z0): the same expression, on the same numbers, as speed_at
        log_ratio = float(np.log(self.reference_height / self.roughness))
        numbers = (float(self.speed), float(self.reference_height), float(self.roughness), log_ratio)
        return 2, numbers, _unit_direction(self.direction)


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
    density_profile: ClassVar[str] = "constant"

    def density(self, z: ArrayLike) -> NDArray[np.float64]:
        """Air density [kg/m^3] at heights ``z`` [m]."""
        return np.full(np.shape(z), float(self.density_value))

    def viscosity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Dynamic viscosity [Pa s] at heights ``z`` [m]."""
        return np.full(np.shape(z), float(self.viscosity_value))

    def symbolic_density(self, ca: Any, z: Any) -> Any:
        """The density [kg/m^3] at the SX height ``z`` [m], for CasADi."""
        return float(self.density_value)

    def symbolic_viscosity(self, ca: Any, z: Any) -> Any:
        """The viscosity [Pa s] at the SX height ``z`` [m], for CasADi."""
        return float(self.viscosity_value)

    def kernel_density(self) -> float:
        """The density [kg/m^3] of the compiled loop: the same at every height."""
        return float(self.density_value)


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

    @property
    def features(self) -> tuple[WindFeature, ...]:
        """The table's heights, where ``du/dz`` jumps."""
        return (KinkHeights(self.kink_heights),)

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        """Wind velocity [m/s], shape ``z.shape + (3,)``."""
        z = np.asarray(z, dtype=float)
        return np.stack([np.interp(z, self._h, self._v[:, k]) for k in range(3)], axis=-1)

    def symbolic(self, ca: Any, z: Any) -> Any:
        """The velocity [m/s] as a CasADi 3-vector at the SX height ``z`` [m]."""
        h, v = self._h, self._v
        out = ca.DM(v[0])
        for k in range(len(h) - 1):  # np.interp: linear between heights, constant beyond the ends
            slope = (v[k + 1] - v[k]) / (h[k + 1] - h[k])
            out = out + ca.DM(slope) * (ca.fmin(ca.fmax(z, h[k]), h[k + 1]) - h[k])
        return out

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
    difference is bounded in ``tests/physics/test_environment.py``.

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
    density_profile: ClassVar[str] = "monotonic"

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

    def symbolic_density(self, ca: Any, z: Any) -> Any:
        """The density [kg/m^3] at the SX height ``z`` [m], for CasADi."""
        exponent = self.gravity / (self.lapse_rate * self.gas_constant) - 1.0
        ratio = (self.sea_level_temperature - self.lapse_rate * z) / self.sea_level_temperature
        return self.sea_level_density * ratio**exponent

    def symbolic_viscosity(self, ca: Any, z: Any) -> Any:
        """The viscosity [Pa s] at the SX height ``z`` [m], for CasADi."""
        t = self.sea_level_temperature - self.lapse_rate * z
        t0, c = self.sea_level_temperature, self.sutherland_constant
        return self.sea_level_viscosity * (t0 + c) / (t + c) * (t / t0) ** 1.5

    @property
    def height_limit(self) -> tuple[float, str]:
        """The highest node [m] a case may have, and what represents no more above it."""
        return MAX_ISA_HEIGHT, (
            "the ISA troposphere model ([air] model = 'isa') represents "
            "(its temperature reaches zero at 44.3 km)"
        )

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


#: Keys of the parametric profiles (uniform, power, log); not used by the table profile.
_PARAMETRIC_WIND_KEYS = ("speed", "reference_height", "roughness", "exponent")
#: Keys of the table profile; not used by the others.
_TABLE_WIND_KEYS = ("heights", "speeds", "velocities", "file")


def read_direction(wind: CaseTable) -> tuple[float, float, float]:
    """``[wind] direction``: a horizontal vector, normalised [-] (default ``+x``)."""
    direction = wind.vector("direction", (1.0, 0.0, 0.0))
    norm = math.hypot(*direction)
    if norm == 0.0:
        raise wind.error("direction", "must not be the zero vector")
    if abs(direction[2]) > 1e-12 * norm:
        raise wind.error("direction", f"must be horizontal (z component 0), got {list(direction)}")
    return (direction[0] / norm, direction[1] / norm, 0.0)


def _parametric_wind(wind: CaseTable, profile: str) -> WindProfile:
    """``[wind]`` of the uniform, power and log profiles (each reads the keys of all three)."""
    for key in _TABLE_WIND_KEYS:
        wind.reject(key, "used only with profile = 'table'")
    speed = wind.number("speed", check=non_negative, expect=">= 0 (m/s)")
    z_ref = wind.number("reference_height", 10.0, positive, "> 0 (metres)")
    roughness = wind.number("roughness", 0.1, positive, "> 0 (metres)")
    exponent = wind.number("exponent", 0.15, lambda a: 0.0 <= a < 1.0, "in [0, 1)")
    unit = read_direction(wind)
    if profile == "uniform":
        return UniformWind(speed, unit)
    if profile == "power":
        return PowerWind(speed, z_ref, exponent, unit)
    if roughness >= z_ref:
        raise wind.error(
            "roughness",
            f"must be below reference_height ({z_ref:g} m) for the log profile, got {roughness:g}",
        )
    return LogWind(speed, z_ref, roughness, unit)


def _table_wind(wind: CaseTable) -> WindProfile:
    """``[wind]`` of the table profile: heights with speeds or velocities, or a CSV file."""
    for key in _PARAMETRIC_WIND_KEYS:
        wind.reject(key, "not used by the table profile (give heights and speeds or velocities)")
    given = [key for key in ("speeds", "velocities", "file") if wind.has(key)]
    if len(given) != 1:
        raise wind.error(
            "profile",
            "the table profile needs exactly one of speeds, velocities or file"
            + (f", got {' and '.join(given)}" if given else ""),
        )
    unit = read_direction(wind)
    if given == ["file"]:
        wind.reject("heights", "not used with file (the file gives the heights)")
        heights, rows, vectors = wind.wind_csv("file")
        if vectors:
            wind.reject("direction", "not used with a file of wind vectors (wind_x, wind_y, wind_z)")
            return TableWind(tuple(heights), tuple(rows))
        return TableWind.from_speeds(heights, [r[0] for r in rows], unit)
    heights = wind.numbers("heights")
    wind.increasing("heights", heights, "m")
    if given == ["speeds"]:
        speeds = wind.numbers("speeds")
        negative = [k for k, v in enumerate(speeds) if v < 0.0]
        if negative:
            raise wind.error(
                "speeds", f"entry {negative[0] + 1}: must be >= 0 (m/s), got {speeds[negative[0]]:g}"
            )
        if len(speeds) != len(heights):
            raise wind.error(
                "speeds", f"must have one entry per height: {len(heights)} heights, {len(speeds)} speeds"
            )
        wind.check_entries("heights", heights)
        wind.check_entries("speeds", speeds)
        return TableWind.from_speeds(heights, speeds, unit)
    wind.reject("direction", "not used with velocities (each is a full wind vector)")
    velocities = wind.rows("velocities", 3, "a vector of 3 numbers")
    if len(velocities) != len(heights):
        raise wind.error(
            "velocities",
            f"must have one vector per height: {len(heights)} heights, {len(velocities)} vectors",
        )
    wind.check_entries("heights", heights)
    wind.check_entries("velocities", velocities)
    return TableWind(tuple(heights), tuple(velocities))


def _uniform_air(air: CaseTable) -> AirModel:
    density = air.number("density", 1.225, positive, "> 0 (kg/m^3)")
    viscosity = air.number("viscosity", SEA_LEVEL_VISCOSITY, positive, "> 0 (Pa s)")
    return UniformAir(density, viscosity)


def _isa_air(air: CaseTable) -> AirModel:
    for key in ("density", "viscosity"):
        air.reject(key, "not used by the isa model (its sea-level values are 1.225 kg/m^3 and 1.789e-5 Pa s)")
    return IsaAir()


#: Wind profiles by their case-file name (``[wind] profile``): the class, its reader
#: (``read(table: CaseTable) -> profile``) and the keys it takes. ``WIND_PROFILES.register(name,
#: Entry(...))`` adds one; the readers refuse the keys they do not take themselves.
WIND_PROFILES: Registry[Entry] = Registry(
    "wind profile",
    {
        "uniform": Entry(UniformWind, lambda t: _parametric_wind(t, "uniform"), ("speed", "direction")),
        "power": Entry(
            PowerWind, lambda t: _parametric_wind(t, "power"), ("speed", "reference_height", "exponent")
        ),
        "log": Entry(
            LogWind, lambda t: _parametric_wind(t, "log"), ("speed", "reference_height", "roughness")
        ),
        "table": Entry(TableWind, _table_wind, _TABLE_WIND_KEYS),
    },
)

#: Air models by their case-file name (``[air] model``), as :data:`WIND_PROFILES`.
AIR_MODELS: Registry[Entry] = Registry(
    "air model",
    {"uniform": Entry(UniformAir, _uniform_air, ("density", "viscosity")), "isa": Entry(IsaAir, _isa_air)},
)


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

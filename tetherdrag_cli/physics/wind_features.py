"""The non-smooth features of a wind profile, as data (``WindProfile.features``).

A wind profile lists what about it is not smooth, so that the code that cares asks it rather
than its class: the graded quadrature rule grades its nodes towards a
:class:`PowerLawGround` or a :class:`RoughnessLength` (``physics/quadrature.py``), and the
predicted order of convergence handles each kind (``studies/asymptotics.py``,
``FEATURE_ORDERS``). Each kind has a ``kind`` name by which the code dispatches. A new profile
describes itself with these kinds; a new kind needs its handler there.

``KernelWind`` is what a profile tells the compiled loop (``kernel_wind()``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

#: What a wind profile tells the compiled loop (``physics/fast_kernel.py``): its code there
#: (0 uniform, 1 power law, 2 log law), ``[u_ref, z_ref, alpha or z0, ln(z_ref / z0)]``
#: [m/s, m, - or m, -] (unused entries 0) and the unit direction [-].
KernelWind = tuple[int, tuple[float, float, float, float], NDArray[np.float64]]


@dataclass(frozen=True)
class PowerLawGround:
    """A feature of a wind profile: ``u ~ (z - height)^exponent`` just above ``height``, 0 below.

    The power law's ground. The graded rule grades towards it, and the element models converge
    with order ``1 + 2 alpha`` (a point there at rest) or ``1 + alpha`` (moving) where a segment
    touches it (``studies/asymptotics.py``).

    Parameters
    ----------
    height : float
        Where the profile is singular [m].
    exponent : float
        ``alpha`` [-].
    speed : float
        The profile's reference speed [m/s]: the scale below which a point counts as at rest.
    """

    kind: ClassVar[str] = "power-law-ground"
    height: float
    exponent: float
    speed: float


@dataclass(frozen=True)
class RoughnessLength:
    """A feature of a wind profile: zero at and below ``height``, ``ln(z / height)`` above (the
    log law's ``z0``), varying on the scale ``height`` just above it.

    Parameters
    ----------
    height : float
        ``z0`` [m].
    """

    kind: ClassVar[str] = "roughness-length"
    height: float


@dataclass(frozen=True)
class KinkHeights:
    """A feature of a wind profile: jumps of ``du/dz`` at ``heights`` (a table's heights).

    Parameters
    ----------
    heights : tuple of float
        The heights [m].
    what : str
        What they are, in the predicted order's cause (``"N height(s) of {what}"``).
    tag : str
        The predicted order's tag for them.
    """

    kind: ClassVar[str] = "kink-heights"
    heights: tuple[float, ...]
    what: str = "the wind table"
    tag: str = "table-height"


#: The kinds of non-smooth features a wind profile may have (``WindProfile.features``).
WindFeature = PowerLawGround | RoughnessLength | KinkHeights

"""Drag-coefficient models of a tether element in cross-flow.

A model is a frozen dataclass called with the element's Reynolds number ``Re`` [-] (any shape)
that returns ``C_D`` [-] of the same shape. ``needs_reynolds`` tells the kernels whether they
must compute ``Re = rho |u_a| d / mu`` at all (the constant model does not).

Reynolds-number correlations (``[drag] model = "reynolds"``) also carry their ``name``, their
``source`` and their range of validity ``valid_reynolds = (Re_min, Re_max)``. They are evaluated
outside that range too (by their own formula, or held constant beyond the ends of a table), and
never clamped silently: :func:`outside_validity` tells which inputs are out of range, and the
commands report how many elements are and over which Reynolds numbers.

``CORRELATIONS`` (a :class:`~tetherdrag_cli.physics.registry.Registry` of
:class:`CorrelationEntry`) maps ``[drag] correlation`` to the correlations: the class, its
case-file reader and the keys only it takes, the example ``tetherdrag cd`` shows and the
measured points its source gives (keys of ``EXPERIMENTAL_DATA``, for plots). The rest is asked of
the model: ``name``, ``source``, ``valid_reynolds``, ``feature_reynolds`` and ``symbolic(ca, re)``
(its CasADi form, for ``export``). :func:`read_drag_coefficient` reads ``[drag] model`` (constant
or reynolds) and the correlation; a correlation registered from outside the package works there,
in ``tetherdrag cd`` and in the validity warnings.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .registry import CaseTable, Entry, Registry, positive


class DragCoefficientModel(Protocol):
    """What the kernels need of a drag-coefficient model.

    Optional (asked with ``getattr``): ``symbolic(ca, re)`` (its CasADi form at the SX Reynolds
    number, ``None`` for a model without ``needs_reynolds``), ``kernel_cd()`` (a constant for the
    compiled loop, trusted only from the class that defines it), ``points`` (the ``(Re, C_D)``
    points a plot marks).
    """

    @property
    def needs_reynolds(self) -> bool:
        """Whether the model needs the Reynolds number at all."""
        ...

    def __call__(self, reynolds: ArrayLike) -> NDArray[np.float64]:
        """Drag coefficient [-] at Reynolds numbers ``reynolds`` [-]."""
        ...


class Correlation(DragCoefficientModel, Protocol):
    """A drag coefficient as a function of the Reynolds number, with its source and range."""

    @property
    def name(self) -> str:
        """The case-file name (``[drag] correlation``)."""
        ...

    @property
    def source(self) -> str:
        """Where the correlation comes from."""
        ...

    @property
    def valid_reynolds(self) -> tuple[float, float]:
        """``(Re_min, Re_max)`` [-]: the range the correlation is meant for."""
        ...

    @property
    def feature_reynolds(self) -> tuple[float, ...]:
        """Reynolds numbers [-] where ``C_D(Re)`` is not smooth or changes over a narrow range
        (a table's points, a blend's step centres); the reference splits its integral there."""
        ...


@dataclass(frozen=True)
class ConstantDragCoefficient:
    """The same drag coefficient for every element (awebox's default, ``C_D = 1``).

    Parameters
    ----------
    cd : float
        Drag coefficient of the tether in cross-flow [-].

    Examples
    --------
    >>> ConstantDragCoefficient(1.2)([1e3, 1e4]).tolist()
    [1.2, 1.2]
    """

    cd: float = 1.0
    needs_reynolds: bool = False
    feature_reynolds: tuple[float, ...] = field(default=(), init=False, repr=False)

    def __call__(self, reynolds: ArrayLike) -> NDArray[np.float64]:
        return np.full(np.shape(reynolds), float(self.cd))

    def symbolic(self, ca: Any, reynolds: Any) -> Any:
        """``C_D`` for CasADi (the Reynolds number is not used)."""
        return float(self.cd)

    def kernel_cd(self) -> float:
        """``C_D`` [-] of the compiled loop."""
        return float(self.cd)


def _unit_step(x: NDArray[np.float64], width: float) -> NDArray[np.float64]:
    """awebox's smoothed Heaviside step ``arctan(x / width) / pi + 1/2`` [-]."""
    return np.arctan(x / width) / np.pi + 0.5


#: The pieces of awebox's 'piecewise' model: ``(log10 Re from, log10 Re to, slope, offset)`` of
#: ``C_D = slope Re + offset``; the first piece is ``100 / Re`` (slope ``None``). Transcribed
#: from ``get_roshko_unitstep`` (awebox, ``awebox/mdl/aero/tether_dir/coefficients.py``, commit
#: e99339e1c16913f755aecc4708a9280632476b08), with its comments' names for the regimes.
AWEBOX_PIECES: tuple[tuple[float, float, float | None, float], ...] = (
    (0.0, 2.0, None, 100.0),  # 'stokes': 100 / Re, from scienceworld.wolfram.com CylinderDrag
    (2.0, 4.0, 0.0, 1.0),  # 'laminar'
    (4.0, 4.3, 1.02198077356237e-5, 1.01141242),  # 'lamsep', R^2 = 0.99
    (4.3, 5.26, -1.03659206648679e-7, 1.2046901692),  # 'level', R^2 = 0.55
    (5.26, 5.74, -3.28441892597317e-6, 1.8415437577),  # 'transition', R^2 = 0.94
    (5.74, 7.0, 7.10799367510221e-8, 0.2824178662),  # 'turbsep', R^2 = 0.84
    (7.0, 10.0, 0.0, 0.8),  # 'final', no fit performed
)


@dataclass(frozen=True)
class AweboxPiecewise:
    """The 'piecewise' tether drag coefficient of the public awebox toolbox.

    Parameters
    ----------
    smoothing : float
        Width ``w`` of the smoothed steps in ``log10(Re)`` [-]; awebox's default
        ``model.tether.reynolds_smoothing = 0.1``.

    Notes
    -----
    Seven fits ``C_k(Re)`` on intervals ``[a_k, b_k]`` of ``x = log10(Re)`` (``AWEBOX_PIECES``),
    blended as awebox does,

        C_D(Re) = sum_k [H(x - a_k) - H(x - b_k)] C_k(Re),    H(s) = arctan(s / w) / pi + 1/2,

    with every fit evaluated at every ``Re`` (so a fit leaks a little into its neighbours'
    intervals: at ``w = 0.1``, ``C_D(1e3) = 0.967`` rather than the laminar piece's 1). The
    fits above ``Re = 1e4`` are awebox's linear fits of Roshko's (1961) measurements with
    Wieselsberger's and Delany & Sorensen's data; below, ``100/Re`` and 1 follow
    scienceworld.wolfram.com "Cylinder Drag". Valid (the range the pieces were fitted to or
    taken from) for ``1 <= Re <= 1e7``; above, awebox continues with a constant 0.8 ("no fit
    performed"), and below ``Re = 1`` the blend falls to 0.

    Later awebox revisions add a penalty ``1e3 [1 - H(x)] + 1e3 H(x - 10)`` outside
    ``1 < Re < 1e10`` (its arctan tails add about 14 to ``C_D`` at ``Re = 1e4`` with
    ``w = 0.1``), and the newest replaces the fits by Zdravkovich's regimes; neither is
    reproduced here.

    References
    ----------
    awebox, ``get_roshko_unitstep`` in ``awebox/mdl/aero/tether_dir/coefficients.py`` (commit
    e99339e), and ``vect_op.unitstep``/``step_in_out`` in ``awebox/tools/vector_operations.py``.
    A. Roshko, "Experiments on the flow past a circular cylinder at very high Reynolds number",
    J. Fluid Mech. 10(3), 345-356, 1961, doi:10.1017/S0022112061000950.

    Examples
    --------
    >>> round(float(AweboxPiecewise(1e-12)(1e3)), 12)  # the laminar piece, steps sharp
    1.0
    >>> round(float(AweboxPiecewise()(1e5)), 4)  # awebox's default smoothing 0.1
    1.1768
    """

    smoothing: float = 0.1
    needs_reynolds: bool = field(default=True, init=False, repr=False)
    name: str = field(default="awebox-piecewise", init=False, repr=False)
    source: str = field(
        default="awebox toolbox 'piecewise' model (get_roshko_unitstep, commit e99339e): fits of "
        "Roshko (1961), Wieselsberger and Delany & Sorensen data, blended by arctan steps in log10(Re)",
        init=False,
        repr=False,
    )
    valid_reynolds: tuple[float, float] = field(default=(1.0, 1e7), init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.smoothing) and self.smoothing > 0.0):
            raise ValueError(f"smoothing must be a finite number > 0, got {self.smoothing}")

    @property
    def feature_reynolds(self) -> tuple[float, ...]:
        """The centres ``10^a_k``, ``10^b_k`` of the blend's steps [-] (1, 100, 1e4, ..., 1e10)."""
        ends = sorted({p[0] for p in AWEBOX_PIECES} | {p[1] for p in AWEBOX_PIECES})
        return tuple(10.0**x for x in ends)

    def __call__(self, reynolds: ArrayLike) -> NDArray[np.float64]:
        """``C_D`` [-] at Reynolds numbers ``reynolds`` [-] > 0."""
        re = np.asarray(reynolds, dtype=float)
        x = np.log10(re)
        cd = np.zeros(re.shape)
        for start, end, slope, offset in AWEBOX_PIECES:
            piece = offset / re if slope is None else slope * re + offset
            weight = _unit_step(x - start, self.smoothing) - _unit_step(x - end, self.smoothing)
            cd = cd + weight * piece
        return cd

    def symbolic(self, ca: Any, reynolds: Any) -> Any:
        """``C_D`` at the SX Reynolds number ``reynolds`` (> 0) for CasADi."""
        lg10 = ca.log10(reynolds)
        total: Any = 0.0
        for start, end, slope, offset in AWEBOX_PIECES:
            piece = offset / reynolds if slope is None else slope * reynolds + offset
            step_in = ca.atan((lg10 - start) / self.smoothing) / np.pi + 0.5
            step_out = ca.atan((lg10 - end) / self.smoothing) / np.pi + 0.5
            total = total + (step_in - step_out) * piece
        return total


@dataclass(frozen=True)
class White:
    """White's curve fit for a smooth circular cylinder in cross-flow, ``1 + 10 Re^(-2/3)``.

    Notes
    -----
    ``C_D = 1 + 10 Re^(-2/3)``, for ``1 <= Re <= 2e5`` (subcritical: below the drag crisis).
    It follows the laminar rise at low ``Re`` and tends to 1 above ``Re = 1e4``, where measured
    values reach 1.2 to 1.27: it lies 4 to 21 % below Achenbach's (1968) four points with
    ``Re < 1.5e5`` in ``EXPERIMENTAL_DATA``, and above his two points at the onset of the drag
    crisis (``1.8e5``, ``1.9e5``: +10 %, +34 %), see ``tests/physics/test_drag_coefficient.py``.

    References
    ----------
    F. M. White, *Viscous Fluid Flow*, McGraw-Hill: curve fit of the smooth-cylinder drag data,
    valid 1 <= Re <= 2e5. (The book was not at hand when this was written: the formula and range
    are as widely quoted; ``docs/environment.md`` says what was checked.)

    Examples
    --------
    >>> float(White()(1000.0))
    1.1
    """

    needs_reynolds: bool = field(default=True, init=False, repr=False)
    name: str = field(default="white", init=False, repr=False)
    source: str = field(
        default="F. M. White, Viscous Fluid Flow (McGraw-Hill): C_D = 1 + 10 Re^(-2/3), 1 <= Re <= 2e5",
        init=False,
        repr=False,
    )
    valid_reynolds: tuple[float, float] = field(default=(1.0, 2e5), init=False, repr=False)
    feature_reynolds: tuple[float, ...] = field(default=(), init=False, repr=False)  # smooth

    def __call__(self, reynolds: ArrayLike) -> NDArray[np.float64]:
        """``C_D`` [-] at Reynolds numbers ``reynolds`` [-] > 0."""
        re = np.asarray(reynolds, dtype=float)
        return np.asarray(1.0 + 10.0 * re ** (-2.0 / 3.0), dtype=float)

    def symbolic(self, ca: Any, reynolds: Any) -> Any:
        """``C_D`` at the SX Reynolds number ``reynolds`` (> 0) for CasADi."""
        return 1.0 + 10.0 * reynolds ** (-2.0 / 3.0)


@dataclass(frozen=True)
class TableCorrelation:
    """User-given ``(Re, C_D)`` points, interpolated linearly in ``log10(Re)``.

    Parameters
    ----------
    reynolds : tuple of float
        Reynolds numbers [-], strictly increasing, > 0, at least two.
    cd : tuple of float
        Drag coefficients [-] at those Reynolds numbers, > 0.

    Notes
    -----
    Between points, ``C_D`` is linear in ``log10(Re)``; beyond the ends it is held at the end
    values, and :func:`outside_validity` flags those inputs (the range of validity is the
    table's range).

    Examples
    --------
    >>> table = TableCorrelation((1e3, 1e5), (1.0, 1.2))
    >>> round(float(table(1e4)), 12), table.valid_reynolds
    (1.1, (1000.0, 100000.0))
    """

    reynolds: tuple[float, ...]
    cd: tuple[float, ...]
    needs_reynolds: bool = field(default=True, init=False, repr=False)
    name: str = field(default="table", init=False, repr=False)
    source: str = field(default="user-given (Re, C_D) points, linear in log10(Re)", init=False, repr=False)

    def __post_init__(self) -> None:
        re = np.asarray(self.reynolds, dtype=float)
        cd = np.asarray(self.cd, dtype=float)
        if re.ndim != 1 or re.shape != cd.shape or len(re) < 2:
            raise ValueError("need at least two (Re, C_D) points of matching lengths")
        if not (np.all(np.isfinite(re)) and np.all(np.isfinite(cd))):
            raise ValueError("Reynolds numbers and drag coefficients must be finite")
        if np.any(re <= 0.0) or np.any(cd <= 0.0):
            raise ValueError("Reynolds numbers and drag coefficients must be > 0")
        if np.any(np.diff(re) <= 0.0):
            raise ValueError("Reynolds numbers must be strictly increasing")

    @property
    def valid_reynolds(self) -> tuple[float, float]:
        """The table's range ``(Re_min, Re_max)`` [-]."""
        return (float(self.reynolds[0]), float(self.reynolds[-1]))

    @property
    def feature_reynolds(self) -> tuple[float, ...]:
        """The table's points [-]: ``C_D`` has a kink at each."""
        return tuple(float(r) for r in self.reynolds)

    def __call__(self, reynolds: ArrayLike) -> NDArray[np.float64]:
        """``C_D`` [-] at Reynolds numbers ``reynolds`` [-] > 0."""
        x = np.log10(np.asarray(reynolds, dtype=float))
        return np.asarray(np.interp(x, np.log10(self.reynolds), self.cd), dtype=float)

    @property
    def points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The table's ``(Re, C_D)`` points [-], which a plot marks."""
        return np.asarray(self.reynolds, dtype=float), np.asarray(self.cd, dtype=float)

    def symbolic(self, ca: Any, reynolds: Any) -> Any:
        """``C_D`` at the SX Reynolds number ``reynolds`` (> 0) for CasADi."""
        x = np.log10(np.asarray(self.reynolds, dtype=float))
        y = np.asarray(self.cd, dtype=float)
        lg = ca.log10(reynolds)
        out: Any = float(y[0])
        for k in range(len(x) - 1):  # linear in log10(Re) between points, held beyond the ends
            out = out + (y[k + 1] - y[k]) / (x[k + 1] - x[k]) * (ca.fmin(ca.fmax(lg, x[k]), x[k + 1]) - x[k])
        return out


def outside_validity(correlation: object, reynolds: ArrayLike) -> NDArray[np.bool_]:
    """Which Reynolds numbers lie outside a model's range of validity.

    Parameters
    ----------
    correlation : object
        A drag-coefficient model; one without ``valid_reynolds`` (the constant model) is valid
        everywhere.
    reynolds : array_like
        Reynolds numbers [-].

    Returns
    -------
    ndarray of bool
        ``True`` where ``Re < Re_min`` or ``Re > Re_max`` (or ``Re`` is NaN).

    Examples
    --------
    >>> outside_validity(White(), [0.5, 10.0, 3e5]).tolist()
    [True, False, True]
    """
    re = np.asarray(reynolds, dtype=float)
    valid = getattr(correlation, "valid_reynolds", None)
    if valid is None:
        return np.zeros(re.shape, dtype=bool)
    low, high = valid
    return np.asarray(~((re >= low) & (re <= high)))


@dataclass(frozen=True)
class ExperimentalData:
    """Measured ``(Re, C_D)`` points, with where they come from.

    Parameters
    ----------
    label : str
        Short label for a legend.
    citation : str
        The publication and how the numbers were obtained.
    reynolds, cd : tuple of float
        The points [-].
    """

    label: str
    citation: str
    reynolds: tuple[float, ...]
    cd: tuple[float, ...]


#: Achenbach (1968), fig. 9, as digitized by Mikko Folkersma (TU Delft, 2017) and listed by
#: awebox's ``get_achenbach_datapoints`` (``coefficients.py``, commit e99339e), the source of
#: the 'awebox-piecewise' correlation. Values as listed there.
# fmt: off
ACHENBACH_1968 = ExperimentalData(
    label="Achenbach (1968), fig. 9",
    citation=(
        "E. Achenbach, Distribution of local pressure and skin friction around a circular cylinder "
        "in cross-flow up to Re = 5e6, J. Fluid Mech. 34(4), 625-639, 1968, fig. 9 (p. 635); "
        "digitized by M. Folkersma (TU Delft, 2017), as listed in awebox's coefficients.py"
    ),
    reynolds=(
        39376.9444845985, 59180.3220925593, 98042.1284988708, 130950.661845122,
        177279.465034671, 189171.336716672, 208523.702821741, 219382.685340574,
        250474.492764236, 251176.102207476, 272662.507546918, 293391.667767627,
        297121.039888131, 329418.920869394, 356054.506766152, 430668.007087765,
        442913.779559282, 474051.811029239, 563061.279073674, 639260.260850478,
        744111.718331051, 856111.913874845, 975544.366401701, 1284502.83554852,
        1521822.48808959, 1545281.10611444, 1808117.79265064, 2165145.64882329,
        2946433.47747528, 3600828.01647156, 4815676.41745568,
    ),
    cd=(
        1.2699208416, 1.2699208416, 1.1926111128, 1.0424288576, 0.9132048434, 0.7512979227,
        0.8889507915, 0.7822542222, 0.6378155003, 0.7597718936, 0.6822150289, 0.6003319778,
        0.4136881663, 0.540261156, 0.6003319778, 0.5318440363, 0.6030313516, 0.7280702551,
        0.6566890304, 0.6003319778, 0.6776394186, 0.6335376772, 0.6307017467, 0.5976446873,
        0.6992581883, 0.581771682, 0.6112025174, 0.7597718936, 0.7805014403, 0.7614781229,
        0.7346324652,
    ),
)
# fmt: on

#: Measured points by name (``CorrelationEntry.data`` says which of them a correlation's source
#: gives: only those are drawn next to it).
EXPERIMENTAL_DATA: dict[str, ExperimentalData] = {"achenbach-1968": ACHENBACH_1968}


@dataclass(frozen=True)
class CorrelationEntry(Entry):
    """A ``[drag] correlation``: an :class:`~tetherdrag_cli.physics.registry.Entry` and what
    ``tetherdrag cd`` asks of it.

    Parameters
    ----------
    model, read, keys
        The class, ``read(table) -> correlation`` and the keys only it takes (refused with the
        other correlations, and with ``model = 'constant'``).
    example : callable or None
        ``example(options) -> (label, correlation)``: the correlation ``tetherdrag cd`` shows
        without a case, from that command's options by name (``smoothing``); ``None`` for one
        that needs the user's data. Those with an example are shown when none is named.
    user_data : str
        What the user must give for one without an example (``"points"``), for the message.
    data : tuple of str
        Keys of ``EXPERIMENTAL_DATA`` that the correlation's source gives.
    """

    example: Callable[[Mapping[str, float]], tuple[str, DragCoefficientModel]] | None = None
    user_data: str = ""
    data: tuple[str, ...] = ()


def _awebox_correlation(drag: CaseTable) -> DragCoefficientModel:
    return AweboxPiecewise(drag.number("smoothing", 0.1, positive, "> 0 (width in log10 Re)"))


def _table_correlation(drag: CaseTable) -> DragCoefficientModel:
    points = drag.rows("points", 2, "a pair [Re, C_D] of numbers")
    reynolds = [p[0] for p in points]
    cd = [p[1] for p in points]
    for k, (re, c) in enumerate(points):
        if re <= 0.0 or c <= 0.0:
            raise drag.error("points", f"entry {k + 1}: Re and C_D must be > 0, got [{re:g}, {c:g}]")
    drag.increasing("points", reynolds, "(Re)")
    drag.check_entries("points", points)
    return TableCorrelation(tuple(reynolds), tuple(cd))


def _awebox_example(options: Mapping[str, float]) -> tuple[str, DragCoefficientModel]:
    smoothing = float(options.get("smoothing", 0.1))
    return f"awebox-piecewise (w = {smoothing:g})", AweboxPiecewise(smoothing)


#: Reynolds-number correlations by their case-file name (``[drag] correlation``).
#: ``CORRELATIONS.register(name, CorrelationEntry(...))`` adds one. White's book gives a figure,
#: not a table, so no measured points are drawn for 'white'.
CORRELATIONS: Registry[CorrelationEntry] = Registry(
    "correlation",
    {
        "awebox-piecewise": CorrelationEntry(
            AweboxPiecewise, _awebox_correlation, ("smoothing",), _awebox_example, data=("achenbach-1968",)
        ),
        "white": CorrelationEntry(White, lambda drag: White(), (), lambda options: ("white", White())),
        "table": CorrelationEntry(TableCorrelation, _table_correlation, ("points",), user_data="points"),
    },
)


def _constant_cd(drag: CaseTable) -> DragCoefficientModel:
    for key in ("correlation", *(key for entry in CORRELATIONS.values() for key in entry.keys)):
        drag.reject(key, "used only with model = 'reynolds'")
    return ConstantDragCoefficient(drag.number("cd", 1.0, positive, "> 0"))


def _reynolds_cd(drag: CaseTable) -> DragCoefficientModel:
    drag.reject("cd", "not used with model = 'reynolds' (the correlation gives C_D)")
    model: DragCoefficientModel = CORRELATIONS.read(drag, "correlation")
    return model


#: How each ``[drag] model`` is read: a constant ``cd``, or one of ``CORRELATIONS``.
_DRAG_MODEL_READERS: dict[str, Callable[[CaseTable], DragCoefficientModel]] = {
    "constant": _constant_cd,
    "reynolds": _reynolds_cd,
}


def read_drag_coefficient(drag: CaseTable) -> DragCoefficientModel:
    """The drag-coefficient model of a case's ``[drag]`` table (``model`` and its keys)."""
    name = drag.string("model", "constant", choices=tuple(_DRAG_MODEL_READERS))
    return _DRAG_MODEL_READERS[name](drag)


@dataclass(frozen=True)
class CorrelationCurve:
    """A drag-coefficient model tabulated against the Reynolds number, for tables and plots.

    Parameters
    ----------
    label : str
        How to call it in a legend or a column.
    source : str
        Where it comes from.
    valid : tuple of float or None
        Its range of validity ``(Re_min, Re_max)`` [-]; ``None`` for the constant model.
    reynolds : ndarray
        Reynolds numbers [-].
    cd : ndarray
        ``C_D`` [-] there.
    in_range : ndarray of bool
        Whether each Reynolds number lies in the range of validity.
    data : tuple of str
        Keys of ``EXPERIMENTAL_DATA`` that its source gives.
    nodes : tuple of two ndarrays, or None
        The ``(Re, C_D)`` points of a table correlation [-]; ``None`` for the others.
    """

    label: str
    source: str
    valid: tuple[float, float] | None
    reynolds: NDArray[np.float64]
    cd: NDArray[np.float64]
    in_range: NDArray[np.bool_]
    data: tuple[str, ...]
    nodes: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None


def correlation_curve(label: str, model: DragCoefficientModel, reynolds: ArrayLike) -> CorrelationCurve:
    """Tabulate ``model`` at Reynolds numbers ``reynolds`` [-] (> 0).

    Examples
    --------
    >>> curve = correlation_curve("white", White(), [1.0, 1e6])
    >>> curve.cd.tolist(), curve.in_range.tolist()
    ([11.0, 1.001], [True, False])
    """
    re = np.asarray(reynolds, dtype=float)
    entry = CORRELATIONS.get(getattr(model, "name", "constant"))
    source = getattr(model, "source", None) or f"constant C_D = {getattr(model, 'cd', float('nan')):g}"
    return CorrelationCurve(
        label=label,
        source=source,
        valid=getattr(model, "valid_reynolds", None),
        reynolds=re,
        cd=np.asarray(model(re), dtype=float),
        in_range=~outside_validity(model, re),
        data=entry.data if entry is not None else (),
        nodes=getattr(model, "points", None),
    )

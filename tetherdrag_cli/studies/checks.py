"""Moment-equivalence checks of the split rules, computed from first principles.

Every split rule of :mod:`tetherdrag_cli.physics.split` is applied to the same ``N_E``-element drag,
and its node forces ``F_u``, ``F_l`` [N] are checked against the distributed drag without using
the formula (or matrix) that produced them. The distributed side is computed element by element
from the element drags ``D_e`` of :func:`~tetherdrag_cli.physics.elements.element_drag` and the element
midpoints ``qbar_e = q_l + phi_e t`` [m], ``v_e = dq_l + phi_e (dq_u - dq_l)`` [m/s]:

    D     = sum_e D_e                                     [N]
    tau   = sum_e (qbar_e - qbar) x D_e                   [N m]  (physical sign, about qbar)
    P     = sum_e D_e . v_e                               [W]

and the node side from the node positions and velocities:

    force residual    |F_u + F_l - D| / |D|
    moment residual   |P_perp((q_u - qbar) x F_u + (q_l - qbar) x F_l - tau)| / (|D| L)
    axial residual    |F_u . e - F_l . e| / |D|
    power residual    |F_u . dq_u + F_l . dq_l - P| / (|D| |v|max)

with ``P_perp`` the projection perpendicular to the tether, ``e = t / L`` the unit axis and
``|v|max = max(|dq_u|, |dq_l|)`` the largest speed along the segment (the velocity is linear in
``phi``, so its norm is largest at a node). All residuals are dimensionless.

Which criteria a rule is meant to satisfy is part of its definition
(the ``promises`` of its entry of :data:`~tetherdrag_cli.physics.split.SPLIT_RULES`): a rule passes
when each criterion it promises is
within its tolerance. No rule promises the power; it is reported, and :data:`POWER_MATCH` says
when each rule matches it.

Why the lever rule matches the power exactly: for any rule with ``F_u + F_l = D``,

    F_u . dq_u + F_l . dq_l - P = (F_u - M1) . (dq_u - dq_l),

because ``P = sum_e D_e . (dq_l + phi_e (dq_u - dq_l)) = D . dq_l + M1 . (dq_u - dq_l)`` with
``M1 = sum_e phi_e D_e`` (velocities are linear in ``phi``). The lever rule sets ``F_u = M1``:
its node forces are the consistent nodal loads of the linear interpolation the element model
itself uses, so they do the same work as the distributed drag for every motion of the nodes.
The equivalent split has ``F_u - M1 = -((M1 - D/2) . e) e``, so it misses the power by
``-((M1 - D/2) . e) (e . (dq_u - dq_l))``: only when the segment's length changes (reeling,
``e . (dq_u - dq_l) = dL/dt``). Half-half misses it by ``-(M1 - D/2) . (dq_u - dq_l)``.

Examples
--------
The note's worked example (``cases/note-worked-example.toml``, ``N_E = 4``): the corrected
split passes, eq. (14) as printed does not reproduce the moment it promises, and half-half
misses the moment, which it does not promise:

>>> from tetherdrag_cli.io.case import load_case
>>> result = check_case(load_case("cases/note-worked-example.toml"))
>>> [(name, r.status(0)) for name, r in result.rules.items()]
[('equivalent', 'pass'), ('document', 'fail'), ('lever', 'pass'), ('half', 'pass'), ('awebox-equivalent', 'fail')]
>>> result.rules["document"].failed(0), bool(result.rules["half"].within("moment")[0])
(['moment'], False)
>>> round(float(result.rules["half"].moment_residual[0]), 12)  # |M1 - D/2| / |D| = 5 / 21
0.238095238095
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import FrameUndefinedError
from ..io.case import Case
from ..physics.elements import SegmentLoad, element_drag
from ..physics.environment import Environment
from ..physics.finite import require_finite
from ..physics.quadrature import DEFAULT_QUADRATURE, quadrature_rule
from ..physics.segment import SegmentStates
from ..physics.split import SPLIT_RULES

#: The criteria a split rule may promise, in the order they are reported.
CRITERIA = ("force", "moment", "axial")

#: Default tolerance of every residual [-]. Round-off of the checks is about 1e-15 for
#: hundreds of elements; the failures they are meant to catch are of order 1e-3 to 1.
DEFAULT_TOLERANCE = 1e-9

#: When the node forces of each rule do the same work as the distributed drag (module docstring):
#: a live view of the split rules' ``power_match``.
POWER_MATCH: Mapping[str, str] = SPLIT_RULES.attribute("power_match")


@dataclass(frozen=True)
class Tolerances:
    """Largest accepted residual of each criterion [-].

    Parameters
    ----------
    force, moment, axial : float
        Tolerances of the force, moment and axial-share residuals [-], > 0.
    power : float
        Tolerance used to say whether a rule matches the power [-], > 0. Not part of pass/fail.
    """

    force: float = DEFAULT_TOLERANCE
    moment: float = DEFAULT_TOLERANCE
    axial: float = DEFAULT_TOLERANCE
    power: float = DEFAULT_TOLERANCE

    def __post_init__(self) -> None:
        for name in ("force", "moment", "axial", "power"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"the {name} tolerance must be a finite number > 0, got {value!r}")

    def get(self, criterion: str) -> float:
        """The tolerance of ``criterion`` ('force', 'moment', 'axial' or 'power') [-]."""
        return float(getattr(self, criterion))


@dataclass(frozen=True)
class DistributedLoad:
    """The ``N_E``-element drag of ``M`` segments, summed element by element.

    Parameters
    ----------
    n_elements : int
        ``N_E``.
    total : ndarray, shape (M, 3)
        ``D = sum_e D_e`` [N].
    moment : ndarray, shape (M, 3)
        ``tau = sum_e (qbar_e - qbar) x D_e``, about the segment midpoint, physical sign [N m].
    power : ndarray, shape (M,)
        ``P = sum_e D_e . v_e``, the power of the element drags at the element midpoints [W].
    load : SegmentLoad
        ``D`` and ``M1 = sum_e phi_e D_e`` [N], what the split rules receive.
    quadrature : str
        The quadrature rule whose nodes are the "elements" (``midpoint``: the note's).
    """

    n_elements: int
    total: NDArray[np.float64]
    moment: NDArray[np.float64]
    power: NDArray[np.float64]
    load: SegmentLoad
    quadrature: str = DEFAULT_QUADRATURE


def distributed_load(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float = 1e-6,
    quadrature: str = DEFAULT_QUADRATURE,
) -> DistributedLoad:
    """Drag, moment and power of the ``N_E``-element model, element by element.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    environment : Environment
        Wind, air and drag-coefficient models.
    n_elements : int
        Number of elements ``N_E`` >= 1.
    epsilon : float
        Smooth-norm parameter of eqs. (8) and (9) [m/s, m].
    quadrature : str
        Quadrature rule (a key of ``QUADRATURES``): the "elements" are then its nodes, each
        carrying ``w_i f(phi_i)`` at ``phi_i``.

    Returns
    -------
    DistributedLoad
        The moment and the power are sums over the elements of ``(qbar_e - qbar) x D_e`` and
        ``D_e . v_e``, not the identities ``t x (M1 - D/2)`` and ``D . dq_l + M1 . (dq_u - dq_l)``
        (which the tests compare them with).
    """
    rule = quadrature_rule(quadrature, n_elements, states, environment)
    drag = element_drag(states, environment, n_elements, epsilon, rule)
    phi = np.broadcast_to(rule.nodes, drag.shape[:2])
    t = states.axis
    arm = states.lower_position[:, None, :] + phi[..., None] * t[:, None, :]
    arm = arm - states.midpoint[:, None, :]
    dv = states.upper_velocity - states.lower_velocity
    velocity = states.lower_velocity[:, None, :] + phi[..., None] * dv[:, None, :]
    total = drag.sum(axis=1)
    moment = np.cross(arm, drag).sum(axis=1)
    power = np.einsum("mnk,mnk->m", drag, velocity)
    load = SegmentLoad(total=total, first_moment=np.einsum("mn,mnk->mk", phi, drag))
    return DistributedLoad(n_elements, total, moment, power, load, quadrature)


@dataclass(frozen=True)
class RuleCheck:
    """The residuals of one split rule for ``M`` states.

    Parameters
    ----------
    rule : str
        The rule's name (a key of ``SPLIT_RULES``).
    promises : frozenset of str
        The criteria the rule is meant to satisfy (its entry's ``promises``).
    upper, lower : ndarray, shape (M, 3)
        Node forces ``F_u``, ``F_l`` [N]; NaN where the rule is undefined.
    force_residual, moment_residual, axial_residual, power_residual : ndarray, shape (M,)
        The residuals of the module docstring [-]; NaN where undefined.
    node_power : ndarray, shape (M,)
        ``F_u . dq_u + F_l . dq_l`` [W]; NaN where undefined.
    defined : ndarray of bool, shape (M,)
        False where the rule cannot be applied (the note's frame for a tether parallel to y).
    message : str
        Why the rule is undefined where it is; empty otherwise.
    tolerances : Tolerances
        The tolerances of pass/fail [-].
    """

    rule: str
    promises: frozenset[str]
    upper: NDArray[np.float64]
    lower: NDArray[np.float64]
    force_residual: NDArray[np.float64]
    moment_residual: NDArray[np.float64]
    axial_residual: NDArray[np.float64]
    power_residual: NDArray[np.float64]
    node_power: NDArray[np.float64]
    defined: NDArray[np.bool_]
    message: str = ""
    tolerances: Tolerances = field(default_factory=Tolerances)

    def residual(self, criterion: str) -> NDArray[np.float64]:
        """The residual of ``criterion`` ('force', 'moment', 'axial' or 'power') [-]."""
        return getattr(self, f"{criterion}_residual")  # type: ignore[no-any-return]

    def within(self, criterion: str) -> NDArray[np.bool_]:
        """Whether the residual of ``criterion`` is within its tolerance (False where NaN)."""
        return self.residual(criterion) <= self.tolerances.get(criterion)

    @property
    def passed(self) -> NDArray[np.bool_]:
        """Whether every promised criterion is within its tolerance, per state."""
        ok = self.defined.copy()
        for criterion in self.promises:
            ok &= self.within(criterion)
        return ok

    @property
    def power_matched(self) -> NDArray[np.bool_]:
        """Whether the node forces do the work of the distributed drag, per state."""
        return self.within("power")

    def failed(self, i: int = 0) -> list[str]:
        """The promised criteria state ``i`` misses (residual above tolerance or undefined)."""
        return [c for c in CRITERIA if c in self.promises and not self.within(c)[i]]

    def status(self, i: int = 0) -> str:
        """'pass', 'fail', or 'undefined' (rule not applicable, or ``|D| = 0``) for state ``i``."""
        if not self.defined[i] or any(math.isnan(float(self.residual(c)[i])) for c in self.promises):
            return "undefined"
        return "pass" if self.passed[i] else "fail"

    def reason(self, i: int = 0) -> str:
        """Why state ``i`` is undefined; empty when it is not."""
        if not self.defined[i]:
            return self.message
        if self.status(i) == "undefined":
            return "|D| = 0: the drag vanishes, so the normalised residuals are undefined"
        return ""


@dataclass(frozen=True)
class CheckResult:
    """The checks of several split rules on the same ``N_E``-element drag of ``M`` states.

    Parameters
    ----------
    states : SegmentStates
        The states checked.
    epsilon : float
        Smooth-norm parameter used [m/s, m].
    distributed : DistributedLoad
        The element drag, its moment and its power.
    rules : dict of str to RuleCheck
        The checks, by rule name, in the order of ``SPLIT_RULES``.
    tolerances : Tolerances
        The tolerances used [-].
    """

    states: SegmentStates
    epsilon: float
    distributed: DistributedLoad
    rules: dict[str, RuleCheck]
    tolerances: Tolerances

    @property
    def n_elements(self) -> int:
        """``N_E`` of the drag the rules were applied to."""
        return self.distributed.n_elements


def _apply(
    rule: str, load: SegmentLoad, axis: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], str]:
    """Node forces of ``rule``, NaN where it is undefined, with the mask and the reason."""
    function = SPLIT_RULES[rule]
    m = len(axis)
    try:
        upper, lower = function(load, axis)
        return upper, lower, np.ones(m, dtype=bool), ""
    except FrameUndefinedError:
        pass
    # Some state has no note frame: apply the rule state by state (only on this error path).
    upper = np.full((m, 3), np.nan)
    lower = np.full((m, 3), np.nan)
    defined = np.ones(m, dtype=bool)
    message = ""
    for i in range(m):
        one = SegmentLoad(load.total[i : i + 1], load.first_moment[i : i + 1])
        try:
            u, low = function(one, axis[i : i + 1])
        except FrameUndefinedError as exc:
            defined[i] = False
            message = message or str(exc)
            continue
        upper[i], lower[i] = u[0], low[0]
    count = int((~defined).sum())
    if m > 1:
        message += f" ({count} of {m} states)"
    return upper, lower, defined, message


def node_residuals(
    states: SegmentStates,
    upper: NDArray[np.float64],
    lower: NDArray[np.float64],
    total: NDArray[np.float64],
    moment: NDArray[np.float64],
    power: NDArray[np.float64],
) -> dict[str, NDArray[np.float64]]:
    """Residuals of node forces against a distributed drag, from first principles [-].

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    upper, lower : ndarray, shape (M, 3)
        Node forces ``F_u``, ``F_l`` [N].
    total, moment : ndarray, shape (M, 3)
        The distributed drag ``D`` [N] and its moment ``tau`` about the midpoint, physical
        sign [N m].
    power : ndarray, shape (M,)
        The power of the distributed drag ``P`` [W].

    Returns
    -------
    dict of str to ndarray, shape (M,)
        'force', 'moment', 'axial', 'power' as in the module docstring (NaN where ``|D| = 0``;
        power 0 where both nodes are at rest), and 'node_power' ``F_u . dq_u + F_l . dq_l`` [W].
    """
    t = states.axis
    length = states.length
    unit = t / length[:, None]
    qbar = states.midpoint
    scale = np.linalg.norm(total, axis=-1)
    scale = np.where(scale > 0.0, scale, np.nan)  # |D| = 0: residuals undefined

    force = np.linalg.norm(upper + lower - total, axis=-1) / scale
    node_moment = np.cross(states.upper_position - qbar, upper) + np.cross(
        states.lower_position - qbar, lower
    )
    diff = node_moment - moment
    diff = diff - np.einsum("mk,mk->m", diff, unit)[:, None] * unit
    moment_residual = np.linalg.norm(diff, axis=-1) / (scale * length)
    axial = np.abs(np.einsum("mk,mk->m", upper, unit) - np.einsum("mk,mk->m", lower, unit)) / scale

    node_power = np.einsum("mk,mk->m", upper, states.upper_velocity) + np.einsum(
        "mk,mk->m", lower, states.lower_velocity
    )
    speed = np.maximum(
        np.linalg.norm(states.upper_velocity, axis=-1), np.linalg.norm(states.lower_velocity, axis=-1)
    )
    power_diff = np.abs(node_power - power)
    # Both nodes at rest: both powers are exactly zero (every v_e = 0), so the residual is 0.
    with np.errstate(invalid="ignore", divide="ignore"):
        power_residual = np.where(speed > 0.0, power_diff / (scale * np.where(speed > 0.0, speed, 1.0)), 0.0)
    power_residual = np.where(np.isnan(scale), np.nan, power_residual)
    return {
        "force": force,
        "moment": moment_residual,
        "axial": axial,
        "power": power_residual,
        "node_power": node_power,
    }


def check_rule(
    rule: str, states: SegmentStates, distributed: DistributedLoad, tolerances: Tolerances | None = None
) -> RuleCheck:
    """Apply ``rule`` to ``distributed.load`` and compute its residuals from first principles.

    Parameters
    ----------
    rule : str
        A key of ``SPLIT_RULES``.
    states : SegmentStates
        The ``M`` states ``distributed`` was computed for.
    distributed : DistributedLoad
        The element drag (:func:`distributed_load`).
    tolerances : Tolerances, optional
        Pass/fail tolerances [-]; default 1e-9 each.

    Returns
    -------
    RuleCheck
    """
    entry = SPLIT_RULES.known(rule)
    tolerances = tolerances or Tolerances()
    upper, lower, defined, message = _apply(rule, distributed.load, states.axis)
    residuals = node_residuals(states, upper, lower, distributed.total, distributed.moment, distributed.power)
    force, moment, axial, node_power = (residuals[k] for k in ("force", "moment", "axial", "node_power"))
    power = np.where(defined, residuals["power"], np.nan)
    return RuleCheck(
        rule=rule,
        promises=entry.promises,
        upper=upper,
        lower=lower,
        force_residual=force,
        moment_residual=moment,
        axial_residual=axial,
        power_residual=power,
        node_power=node_power,
        defined=defined,
        message=message,
        tolerances=tolerances,
    )


def check_states(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float = 1e-6,
    tolerances: Tolerances | None = None,
    rules: Sequence[str] | None = None,
    quadrature: str = DEFAULT_QUADRATURE,
) -> CheckResult:
    """Check every split rule on the same ``N_E``-element drag of ``M`` states.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    environment : Environment
        Wind, air and drag-coefficient models.
    n_elements : int
        ``N_E`` >= 1.
    epsilon : float
        Smooth-norm parameter [m/s, m].
    tolerances : Tolerances, optional
        Pass/fail tolerances [-]; default 1e-9 each.
    rules : sequence of str, optional
        The rules to check (keys of ``SPLIT_RULES``); default all, registered ones included.
    quadrature : str
        Quadrature rule of the drag (a key of ``QUADRATURES``); default the midpoint rule.

    Returns
    -------
    CheckResult
    """
    tolerances = tolerances or Tolerances()
    distributed = distributed_load(states, environment, n_elements, epsilon, quadrature)
    names = tuple(SPLIT_RULES) if rules is None else rules
    checks = {name: check_rule(name, states, distributed, tolerances) for name in names}
    return CheckResult(states, epsilon, distributed, checks, tolerances)


def check_case(
    case: Case,
    elements: int | None = None,
    tolerances: Tolerances | None = None,
    quadrature: str | None = None,
) -> CheckResult:
    """Check every split rule on a case's segment.

    Parameters
    ----------
    case : Case
        A case with a ``[segment]``.
    elements : int, optional
        ``N_E``; default the case's ``[models] elements``.
    tolerances : Tolerances, optional
        Pass/fail tolerances [-]; default 1e-9 each.
    quadrature : str, optional
        Quadrature rule; default the case's ``[models] quadrature``.

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> result = check_case(load_case("cases/crosswind-main-tether.toml"))
    >>> bool(result.rules["equivalent"].moment_residual[0] < 1e-12), bool(result.rules["document"].moment_residual[0] > 0.1)
    (True, True)
    """
    if case.states is None:
        raise ValueError(f"{case.path}: the case has no [segment] to check")
    n = elements if elements is not None else case.n_elements
    quad = quadrature if quadrature is not None else case.quadrature
    result = check_states(case.states, case.environment, n, case.epsilon, tolerances, quadrature=quad)
    d = result.distributed
    require_finite(case.path, {"drag total": d.total, "drag moment": d.moment, "drag power": d.power})
    return result

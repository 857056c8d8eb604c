"""Audit of an awebox export: every tether-drag model it holds, reproduced and judged.

An awebox export (``trial.write_to_csv``) holds the node forces of each of awebox's
tether-drag models along the orbit (:mod:`tetherdrag_cli.physics.awebox_models`). For every
segment and every model present, the audit reports

- ``upper``, ``lower``: how closely the tool reproduces the exported node forces from the
  states, ``max_t |F_tool - F_awebox| / |D_ref|`` [-];
- ``residuals``: how the exported forces fare against the truth, the reference (the
  continuous integral, :mod:`tetherdrag_cli.physics.reference`): force, moment and power
  residuals of :func:`~tetherdrag_cli.studies.checks.node_residuals`, the largest over the orbit;
- ``own``: the same force and moment residuals against the model's own element drag, what the
  model promises (``N_E`` from the template; 1 for 'split' and 'trivial').

'homotopy', the model in use, is identified as the model it equals (to
:data:`IDENTICAL_TOLERANCE`) on every segment. Models absent from an export are listed, not
errors. Normalisation as in ``check``: forces by ``|D|``, moments by ``|D| L``, power by
``|D| |v|max`` (``D`` the reference's or the own drag).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..errors import FrameUndefinedError
from ..io.awebox_csv import Segment, Trajectory
from ..io.case import Case
from ..physics.awebox_models import (
    AWEBOX_MODEL_NAMES,
    element_model_forces,
    kite_only_forces,
    trivial_forces,
)
from ..physics.elements import SegmentLoad
from ..physics.reference import DEFAULT_RTOL, reference_load
from ..physics.segment import SegmentStates
from .checks import DistributedLoad, distributed_load, node_residuals

#: The tool reproduces an exported model when its forces are within this of |D_ref| [-].
REPRODUCED_TOLERANCE = 1e-9
#: A residual at or below this is "conserved" [-] (as ``check``'s default tolerance).
CONSERVED_TOLERANCE = 1e-9
#: 'homotopy' equals a model when their forces differ by at most this, relative to |D_ref| [-]:
#: awebox evaluates the model in use with the same expression, so they are equal to the bit.
IDENTICAL_TOLERANCE = 1e-12
Forces = tuple[NDArray[np.float64], NDArray[np.float64]]

#: Models with an own element drag of one element, whatever the template says.
ONE_ELEMENT = ("split", "trivial")


@dataclass(frozen=True)
class ModelAudit:
    """One awebox model on one segment, the largest values over the orbit.

    Parameters
    ----------
    model : str
        The model's name (``AWEBOX_MODEL_NAMES``).
    n_elements : int
        ``N_E`` of its own element drag (the template's, 1 for 'split' and 'trivial').
    upper, lower : float or None
        Reproduction error ``max |F_tool - F_awebox| / |D_ref|`` [-]; ``None`` when the tool
        cannot reproduce it (``note`` says why).
    residuals : dict of str to float or None
        'force', 'moment', 'power' of the exported forces against the reference [-].
    own : dict of str to float or None
        'force', 'moment' of the exported forces against the model's own element drag [-].
    note : str
        Why it is not reproduced, or for 'homotopy' which model it equals.
    equals : str or None
        For 'homotopy': the model it equals.
    """

    model: str
    n_elements: int
    upper: float | None
    lower: float | None
    residuals: dict[str, float | None]
    own: dict[str, float | None]
    note: str = ""
    equals: str | None = None

    @property
    def reproduced(self) -> bool:
        """Whether the tool reproduces the exported forces to ``REPRODUCED_TOLERANCE``."""
        return (
            self.upper is not None
            and self.lower is not None
            and max(self.upper, self.lower) <= REPRODUCED_TOLERANCE
        )

    @property
    def conserves(self) -> tuple[str, ...]:
        """Which of 'force', 'moment' of its own element drag the model conserves."""
        return tuple(
            c for c in ("force", "moment") if (v := self.own.get(c)) is not None and v <= CONSERVED_TOLERANCE
        )


@dataclass(frozen=True)
class SegmentAudit:
    """Every awebox model exported for one segment.

    Parameters
    ----------
    segment : Segment
        The segment.
    models : dict of str to ModelAudit
        The models present, in the order of ``AWEBOX_MODEL_NAMES``.
    absent : tuple of str
        The models of ``AWEBOX_MODEL_NAMES`` the export does not hold for this segment.
    """

    segment: Segment
    models: dict[str, ModelAudit]
    absent: tuple[str, ...]


@dataclass(frozen=True)
class TrajectoryAudit:
    """The audit of a whole export.

    Parameters
    ----------
    segments : list of SegmentAudit
        One per segment, in node order.
    in_use : str or None
        The model 'homotopy' equals on every segment; ``None`` if it equals none (or is absent).
    homotopy_deviation : dict of str to float
        ``max |F_homotopy - F_model| / |D_ref|`` over segments, instants and nodes, per model [-].
    n_elements : int
        The template's ``N_E`` (awebox's ``aero_elements``).
    """

    segments: list[SegmentAudit]
    in_use: str | None
    homotopy_deviation: dict[str, float]
    n_elements: int

    @property
    def absent(self) -> tuple[str, ...]:
        """The models absent from every segment of the export."""
        return tuple(m for m in AWEBOX_MODEL_NAMES if all(m in s.absent for s in self.segments))


def _largest(values: NDArray[np.float64]) -> float | None:
    return float(np.nanmax(values)) if np.any(np.isfinite(values)) else None


def _reference_power(load: SegmentLoad, states: SegmentStates) -> NDArray[np.float64]:
    """``P* = integral f . v dphi = D* . dq_l + M1* . (dq_u - dq_l)`` (velocity linear in phi) [W]."""
    dv = states.upper_velocity - states.lower_velocity
    return np.einsum("mk,mk->m", load.total, states.lower_velocity) + np.einsum(
        "mk,mk->m", load.first_moment, dv
    )


def _tool_forces(
    model: str, trajectory: Trajectory, segment: Segment, states: SegmentStates, case: Case
) -> tuple[Forces | None, str]:
    """The tool's version of an awebox model on a segment, or ``None`` and why not."""
    env, eps, n = case.environment, case.epsilon, case.n_elements
    zero = np.zeros_like(states.axis)
    if model in ("split", "multi", "equivalent"):
        try:
            return element_model_forces(model, states, env, n, eps), ""
        except FrameUndefinedError as exc:
            return None, str(exc)
    if not segment.kite:
        return (zero, zero.copy()), ""  # both awebox models are zero below the kites
    if model == "trivial":
        return trivial_forces(states, env, eps), ""
    kite = trajectory.kite_aerodynamics.get(segment.node)
    if kite is None:
        return None, f"the export lacks the aerodynamics outputs of kite {segment.node}"
    return kite_only_forces(states, env, kite), ""


@dataclass
class _Segment:
    """What every model of one segment is judged against (internal)."""

    segment: Segment
    states: SegmentStates
    reference: SegmentLoad
    reference_moment: NDArray[np.float64]
    reference_power: NDArray[np.float64]
    scale: NDArray[np.float64]  # |D_ref|, NaN where 0
    exported: dict[str, dict[str, NDArray[np.float64]]]
    own_loads: dict[int, DistributedLoad]


def _judge(model: str, own_n: int, ctx: _Segment, case: Case, tool: Forces | None, note: str) -> ModelAudit:
    upper, lower = ctx.exported[model]["upper"], ctx.exported[model]["lower"]
    if tool is not None:
        rep_upper = _largest(np.linalg.norm(tool[0] - upper, axis=-1) / ctx.scale)
        rep_lower = _largest(np.linalg.norm(tool[1] - lower, axis=-1) / ctx.scale)
    else:
        rep_upper = rep_lower = None
    if own_n not in ctx.own_loads:
        ctx.own_loads[own_n] = distributed_load(ctx.states, case.environment, own_n, case.epsilon)
    own = ctx.own_loads[own_n]
    truth = node_residuals(
        ctx.states, upper, lower, ctx.reference.total, ctx.reference_moment, ctx.reference_power
    )
    mine = node_residuals(ctx.states, upper, lower, own.total, own.moment, own.power)
    return ModelAudit(
        model=model,
        n_elements=own_n,
        upper=rep_upper,
        lower=rep_lower,
        residuals={q: _largest(truth[q]) for q in ("force", "moment", "power")},
        own={q: _largest(mine[q]) for q in ("force", "moment")},
        note=note,
    )


def audit_trajectory(
    trajectory: Trajectory,
    case: Case,
    references: Sequence[SegmentLoad] | None = None,
    rtol: float = DEFAULT_RTOL,
) -> TrajectoryAudit:
    """Audit every awebox model an export holds, on every segment (see the module docstring).

    Parameters
    ----------
    trajectory : Trajectory
        The export, with awebox's outputs (``trajectory.awebox_forces``).
    case : Case
        The template: wind, air, drag coefficient, ``epsilon`` and ``N_E`` of the awebox run.
    references : sequence of SegmentLoad, optional
        The reference load of each segment (in ``trajectory.segments`` order), if already
        computed; otherwise computed here with ``rtol``.
    rtol : float
        Relative tolerance of the reference [-].

    Returns
    -------
    TrajectoryAudit

    Examples
    --------
    >>> from tetherdrag_cli.io.awebox_csv import read_awebox_csv
    >>> from tetherdrag_cli.io.case import load_case
    >>> audit = audit_trajectory(read_awebox_csv("tests/data/awebox-single-kite.csv"),
    ...                          load_case("cases/awebox-single-kite.toml"))
    >>> audit.in_use, [m.reproduced for m in audit.segments[0].models.values()]
    ('multi', [True, True, True, True, True, True])
    >>> [(m.model, m.conserves) for m in audit.segments[0].models.values()][:3]
    [('split', ('force', 'moment')), ('multi', ('force', 'moment')), ('equivalent', ('force',))]
    """
    contexts = []
    for k, segment in enumerate(trajectory.segments):
        states = trajectory.states(segment)
        ref = (
            references[k]
            if references is not None
            else reference_load(states, case.environment, rtol=rtol).load
        )
        scale = np.linalg.norm(ref.total, axis=-1)
        exported = {
            m: f
            for m in AWEBOX_MODEL_NAMES
            if (f := trajectory.awebox_forces.get((m, segment.node))) is not None
        }
        contexts.append(
            _Segment(
                segment,
                states,
                ref,
                ref.moment(states.axis),
                _reference_power(ref, states),
                np.where(scale > 0.0, scale, np.nan),
                exported,
                {},
            )
        )

    # The model in use: the one 'homotopy' equals on every segment that holds both.
    deviations: dict[str, float] = {}
    for ctx in contexts:
        homotopy = ctx.exported.get("homotopy")
        if homotopy is None:
            continue
        for m, forces in ctx.exported.items():
            if m == "homotopy":
                continue
            dev = max(
                _largest(np.linalg.norm(homotopy[side] - forces[side], axis=-1) / ctx.scale) or 0.0
                for side in ("upper", "lower")
            )
            deviations[m] = max(deviations.get(m, 0.0), dev)
    candidates = [m for m, dev in deviations.items() if dev <= IDENTICAL_TOLERANCE]
    in_use = (
        min(candidates, key=lambda m: (deviations[m], AWEBOX_MODEL_NAMES.index(m))) if candidates else None
    )

    n = case.n_elements
    audits = []
    for ctx in contexts:
        models: dict[str, ModelAudit] = {}
        for m in ctx.exported:
            if m == "homotopy":
                if in_use is None:
                    models[m] = _judge(m, n, ctx, case, None, "equals none of the models exported beside it")
                    continue
                tool, note = _tool_forces(in_use, trajectory, ctx.segment, ctx.states, case)
                judged = _judge(m, 1 if in_use in ONE_ELEMENT else n, ctx, case, tool, note)
                models[m] = replace(judged, note=note or f"equals '{in_use}'", equals=in_use)
                continue
            tool, note = _tool_forces(m, trajectory, ctx.segment, ctx.states, case)
            models[m] = _judge(m, 1 if m in ONE_ELEMENT else n, ctx, case, tool, note)
        absent = tuple(m for m in AWEBOX_MODEL_NAMES if m not in models)
        audits.append(SegmentAudit(ctx.segment, models, absent))
    return TrajectoryAudit(audits, in_use, deviations, n)


__all__ = [
    "CONSERVED_TOLERANCE",
    "IDENTICAL_TOLERANCE",
    "REPRODUCED_TOLERANCE",
    "ModelAudit",
    "SegmentAudit",
    "TrajectoryAudit",
    "audit_trajectory",
]

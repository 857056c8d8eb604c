"""The straight segment's floor: how far the straight segment itself is off the flexible tether.

The N_E study (:mod:`~tetherdrag_cli.studies.convergence`) measures 'multi' against the straight
reference. Where the case has a ``[tether]``, the straight reference is itself off the flexible
tether (:mod:`~tetherdrag_cli.physics.flexible`) by the **straight-segment error**, and refining
'multi' below that error buys nothing. Per quantity, with ``c`` the chord's unit vector,
``P = I - c c^T`` the projection normal to it, ``dF_u = F_u,flexible - F_u,straight`` and
``dF_l`` likewise (the same loads on both: drag, weight, centrifugal; docs/convergence.md, "The
straight segment's floor"):

- ``upper``, ``lower``: the node's straight-segment error ``|P dF| / |D_ref|``, the
  :class:`~tetherdrag_cli.physics.flexible.FlexibleResult`'s ``straight_error_upper/lower``;
- ``total``: ``|P (dF_u + dF_l)| / |D_ref|``, the chord-normal part of the difference of the
  total node force;
- ``moment``: ``|P (dF_u - dF_l)| / (2 |D_ref|)``: the moment about the chord's midpoint of the
  node forces, ``(L/2) c x (F_u - F_l)``, differs between the two tethers by
  ``(L/2) c x (dF_u - dF_l)``, normalised like the moment's error by ``|D_ref| L``. The
  equivalent split carries the straight segment's moment ``tau`` (normal to the chord) exactly as
  that moment of its node forces, so this is the part of ``tau`` the straight segment gets wrong;
- ``all``: the largest of the four, the floor of the ``all`` quantity (the largest error).

The **elements useful** of a quantity is the smallest ``N_E`` whose error against the straight
reference is below that quantity's floor, found exactly as an N_E needed for a tolerance equal
to the floor (:func:`~tetherdrag_cli.studies.elements_needed.find_elements_needed`: in the
sweep's bracket, every N evaluated or bisected; beyond the sweep from the error models, then
evaluated).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.flexible import FlexibleResult, normal_to_chord
from ..physics.models import QUANTITIES
from ..physics.segment import SegmentStates
from .elements_needed import ElementsNeeded, ErrorEvaluator, find_elements_needed
from .error_model import ErrorModel
from .sweep import Sweep

#: The quantities with a floor: the four of the sweep and 'all' (the largest of them).
FLOOR_QUANTITIES: tuple[str, ...] = (*QUANTITIES, "all")


@dataclass(frozen=True)
class StraightFloor:
    """The straight segment's floor of one state, and the ``N_E`` past which 'multi' gains nothing.

    Parameters
    ----------
    shape : FlexibleResult
        The flexible tether of the state (``M = 1``).
    floor : dict of str to float
        The straight-segment error of each of :data:`FLOOR_QUANTITIES` [-] (module docstring);
        NaN when the shape did not converge or ``|D_ref| = 0``.
    useful : dict of str to ElementsNeeded or None
        Per quantity, the smallest ``N_E`` whose error against the straight reference is below
        its floor (an :class:`ElementsNeeded` for the tolerance ``floor[q]``); ``None`` where the
        floor is undefined.
    """

    shape: FlexibleResult
    floor: dict[str, float]
    useful: dict[str, ElementsNeeded | None]

    @property
    def converged(self) -> bool:
        """Whether the flexible tether's shape was solved to its tolerance."""
        return bool(self.shape.converged[0])

    @property
    def reason(self) -> str:
        """Why the shape did not converge; ``""`` when it did."""
        return self.shape.reason[0] if self.shape.reason else ""

    def elements_useful(self, quantity: str) -> int | None:
        """The smallest ``N_E`` below the floor of ``quantity``; ``None`` when there is none."""
        need = self.useful.get(quantity)
        return None if need is None else need.n_elements

    def below_floor(self, need: ElementsNeeded) -> bool:
        """Whether the tolerance of ``need`` is below the floor of its quantity: the straight
        segment itself is further off the flexible tether than the tolerance asks."""
        floor = self.floor.get(need.quantity, math.nan)
        return math.isfinite(floor) and need.tolerance < floor


def straight_floors(shape: FlexibleResult, states: SegmentStates, i: int = 0) -> dict[str, float]:
    """The straight-segment error of each quantity of state ``i`` [-] (module docstring).

    Parameters
    ----------
    shape : FlexibleResult
        The flexible tether of ``states``.
    states : SegmentStates
        The segment states (their chord).
    i : int
        The state.

    Returns
    -------
    dict of str to float
        Keyed by :data:`FLOOR_QUANTITIES`; NaN everywhere when the shape did not converge or
        ``|D_ref| = 0``.
    """
    scale = float(shape.drag_scale[i])
    if not (bool(shape.converged[i]) and scale > 0.0 and math.isfinite(scale)):
        return dict.fromkeys(FLOOR_QUANTITIES, math.nan)
    chord = states.axis[i]
    d_upper = shape.upper[i] - shape.straight_upper[i]
    d_lower = shape.lower[i] - shape.straight_lower[i]
    floors = {
        "total": float(np.linalg.norm(normal_to_chord(d_upper + d_lower, chord))) / scale,
        "upper": float(shape.straight_error_upper[i]),
        "lower": float(shape.straight_error_lower[i]),
        "moment": float(np.linalg.norm(normal_to_chord(d_upper - d_lower, chord))) / (2.0 * scale),
    }
    floors["all"] = max(floors.values())
    return floors


def straight_floor_study(
    shape: FlexibleResult | None,
    states: SegmentStates,
    sweep: Sweep,
    models: dict[str, ErrorModel],
    evaluator: ErrorEvaluator,
    estimate: float,
) -> StraightFloor | None:
    """The floors of one state and the elements useful of each quantity (``None`` without a shape).

    Parameters
    ----------
    shape : FlexibleResult or None
        The flexible tether of the state; ``None`` for a case without ``[tether]``.
    states : SegmentStates
        The state (``M = 1``).
    sweep, models, evaluator, estimate
        The N_E study's sweep, error models, error evaluator and reference estimate [-], as
        :func:`~tetherdrag_cli.studies.elements_needed.find_elements_needed` takes them.
    """
    if shape is None:
        return None
    floor = straight_floors(shape, states)
    useful: dict[str, ElementsNeeded | None] = {
        q: (
            find_elements_needed(floor[q], q, sweep, models, evaluator, estimate)
            if math.isfinite(floor[q]) and floor[q] > 0.0
            else None
        )
        for q in FLOOR_QUANTITIES
    }
    return StraightFloor(shape, floor, useful)


__all__ = ["FLOOR_QUANTITIES", "StraightFloor", "straight_floor_study", "straight_floors"]

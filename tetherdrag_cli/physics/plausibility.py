"""Plausibility: input that is valid but probably a mistake, reported and never changed.

A case file or a state file can hold numbers that the models evaluate without complaint but that
no tether in airborne wind energy has: a diameter of 5 m (millimetres given as metres gave
5e5 N without a word), a node under the ground, where the wind profiles are zero. The rules
here say so, one line each, aggregated over the states; the commands print them as warnings,
put them in their JSON ``warnings`` and, with ``--strict``, exit with code 2. No number is
changed: the models see the input as it is.

The rules (:data:`PLAUSIBLE`): every quantity with its plausible range, its unit, and what a
value outside usually means. Limits are inclusive: a value on a limit is plausible.

Examples
--------
>>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
>>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
>>> env = Environment(UniformWind(10.0), UniformAir(1.225), ConstantDragCoefficient(1.0))
>>> s = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], 5.0)
>>> plausibility_warnings(s, env)
['diameter 5 m is above 0.1 m (millimetres given as metres?)']
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .environment import Environment, environment_warnings
from .models import Evaluation, reynolds_warnings
from .segment import SegmentStates

#: quantity -> (lowest plausible, highest plausible, unit, label, what a value outside suggests).
PLAUSIBLE: dict[str, tuple[float, float, str, str, str]] = {
    "diameter": (0.0, 0.1, "m", "diameter", "millimetres given as metres?"),
    "height": (0.0, math.inf, "m", "node height", "the power and log wind profiles are zero there"),
    "length": (0.0, 10e3, "m", "segment length", "a segment longer than 10 km"),
    "speed": (0.0, 300.0, "m/s", "node speed", "faster than any kite flies"),
    "density": (0.3, 1.5, "kg/m^3", "air density", "not the density of air below 10 km"),
    "cd": (0.3, 3.0, "", "C_D", "not the drag coefficient of a cylinder"),
}


@dataclass(frozen=True)
class Implausible:
    """The states in which one quantity leaves its plausible range.

    Parameters
    ----------
    quantity : str
        A key of :data:`PLAUSIBLE`.
    count : int
        States concerned.
    n_states : int
        States looked at.
    low, high : float
        The smallest and the largest value outside the range, in the quantity's unit.
    """

    quantity: str
    count: int
    n_states: int
    low: float
    high: float

    def merged(self, other: Implausible) -> Implausible:
        """The finding over the states of both (e.g. two chunks of a state file)."""
        return Implausible(
            self.quantity,
            self.count + other.count,
            self.n_states + other.n_states,
            min(self.low, other.low),
            max(self.high, other.high),
        )

    @property
    def message(self) -> str:
        """One line: the value, the range it leaves, and how many states."""
        lowest, highest, unit, label, hint = PLAUSIBLE[self.quantity]
        u = f" {unit}" if unit else ""
        value = (
            f"{self.low:.4g}{u}" if self.low == self.high else f"from {self.low:.4g} to {self.high:.4g}{u}"
        )
        if self.quantity == "height":
            relation = "is below the ground (z < 0)"
        elif self.low > highest:
            relation = f"is above {highest:g}{u}"
        elif self.high < lowest:
            relation = f"is below {lowest:g}{u}"
        else:
            relation = f"is outside {lowest:g} to {highest:g}{u}"
        states = "" if self.n_states == 1 else f" in {self.count:,} of {self.n_states:,} states"
        return f"{label} {value} {relation}{states} ({hint})"


def _outside(quantity: str, values: NDArray[np.float64]) -> Implausible | None:
    """The finding for ``values`` of shape (M, K) (K values per state), or None when plausible."""
    lowest, highest, *_ = PLAUSIBLE[quantity]
    values = np.asarray(values, dtype=float).reshape(len(values), -1)
    bad = (values < lowest) | (values > highest)
    per_state = bad.any(axis=1)
    if not per_state.any():
        return None
    chosen = values[bad]
    return Implausible(quantity, int(per_state.sum()), len(values), float(chosen.min()), float(chosen.max()))


def find_implausible(states: SegmentStates, environment: Environment) -> list[Implausible]:
    """Every rule of :data:`PLAUSIBLE` on ``M`` segment states in an environment.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states: diameter [m], node positions [m] and velocities [m/s].
    environment : Environment
        The air density [kg/m^3] is taken at both node heights. C_D is checked where the user
        gave it: a constant, or the points of a C_D table; a published correlation's C_D at a
        Reynolds number is what it is (its range of validity is checked elsewhere:
        :func:`~tetherdrag_cli.physics.models.reynolds_warnings`): White's is 11 at Re = 1, as a
        cylinder's should be.

    Returns
    -------
    list of Implausible
        In the order of :data:`PLAUSIBLE`; empty when every value is plausible.

    Notes
    -----
    Heights come from the nodes (a straight segment is below the ground only if a node is), and
    so does the density (every air model's density is monotonic in height).
    """
    if len(states) == 0:
        return []
    heights = np.stack([states.upper_position[:, 2], states.lower_position[:, 2]], axis=1)
    with np.errstate(over="ignore"):  # a speed beyond 1e154 m/s is inf here: implausible all the same
        speeds = np.stack(
            [np.linalg.norm(states.upper_velocity, axis=1), np.linalg.norm(states.lower_velocity, axis=1)],
            axis=1,
        )
    density = np.asarray(environment.air.density(heights), dtype=float)
    cd = _given_drag_coefficients(environment, len(states))
    found = [
        _outside("diameter", states.diameter[:, None]),
        _outside("height", heights),
        _outside("length", states.length[:, None]),
        _outside("speed", speeds),
        _outside("density", density),
        _outside("cd", cd),
    ]
    return [f for f in found if f is not None]


def _given_drag_coefficients(environment: Environment, m: int) -> NDArray[np.float64]:
    """The C_D values the user wrote, shape (M, K): a constant, or a table's points."""
    model = environment.drag_coefficient
    if not getattr(model, "needs_reynolds", False):
        return np.asarray(model(np.ones((m, 1))), dtype=float)
    table = getattr(model, "cd", None)
    if isinstance(table, tuple):
        return np.broadcast_to(np.asarray(table, dtype=float), (m, len(table)))
    return np.ones((m, 1))  # a published correlation: nothing the user wrote


def merge_findings(*groups: Iterable[Implausible]) -> list[Implausible]:
    """Merge findings of disjoint groups of states (chunks), quantity by quantity.

    A quantity plausible in one group and not in another is counted over the states where it
    was found; ``n_states`` then counts only the groups that had it, so the caller passes the
    total (see :func:`with_total`).
    """
    out: dict[str, Implausible] = {}
    for group in groups:
        for f in group:
            out[f.quantity] = out[f.quantity].merged(f) if f.quantity in out else f
    return [out[q] for q in PLAUSIBLE if q in out]


def with_total(findings: Iterable[Implausible], n_states: int) -> list[Implausible]:
    """The findings with ``n_states`` set to the number of states looked at in all."""
    return [Implausible(f.quantity, f.count, n_states, f.low, f.high) for f in findings]


def plausibility_warnings(states: SegmentStates, environment: Environment) -> list[str]:
    """:func:`find_implausible` as lines of text, one per quantity."""
    return [f.message for f in find_implausible(states, environment)]


def input_warnings(
    states: SegmentStates,
    environment: Environment,
    evaluation: Evaluation | None = None,
    state: int | None = None,
) -> list[str]:
    """Everything a command warns about on segment states, one line each, in a fixed order.

    The environment's height warnings (a segment leaving a wind table, or the ISA troposphere:
    :func:`~tetherdrag_cli.physics.environment.environment_warnings`), the implausible values
    (:func:`find_implausible`), and, given an evaluation of these states, the Reynolds numbers of
    every model, estimate and the reference outside the correlation's range
    (:func:`~tetherdrag_cli.physics.models.reynolds_warnings`).

    Parameters
    ----------
    states : SegmentStates
        The states (all of them; ``state`` selects one).
    environment : Environment
        The models.
    evaluation : Evaluation, optional
        An evaluation of ``states``, for the Reynolds numbers.
    state : int, optional
        Only that state; default all, aggregated.
    """
    chosen = states if state is None else states.take([state])
    messages = environment_warnings(chosen, environment) + plausibility_warnings(chosen, environment)
    if evaluation is not None:
        messages += reynolds_warnings(evaluation, state)
    return messages

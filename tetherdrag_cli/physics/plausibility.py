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
        In the order of :data:`PLAUSIBLE`; empty when every value is plausible. The same
        findings as :func:`implausible_by_rules`.

    Notes
    -----
    Heights come from the nodes (a straight segment is below the ground only if a node is), and
    so does the density (every air model's density is monotonic in height).

    Each quantity is first screened by a few whole-array reductions that can only say "every
    value is plausible" (:func:`_surely_plausible`); only a quantity that fails its screen is
    evaluated value by value (:func:`implausible_by_rules`'s rule). The screen of a norm
    compares the largest component, then the largest squared norm, with the squared limit
    less :data:`SCREEN_MARGIN`; a NaN or an infinity fails every screen, so such values are
    judged by the rule itself. About ten times cheaper than the rules on plausible states.
    """
    if len(states) == 0:
        return []
    found = []
    for quantity in PLAUSIBLE:
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow fails the screen
            if _surely_plausible(quantity, states, environment):
                continue
        finding = _outside(quantity, _rule_values(quantity, states, environment))
        if finding is not None:
            found.append(finding)
    return found


def implausible_by_rules(states: SegmentStates, environment: Environment) -> list[Implausible]:
    """The rules of :data:`PLAUSIBLE` evaluated on every value of every state: the definition
    of :func:`find_implausible`'s findings (which it gives faster)."""
    if len(states) == 0:
        return []
    found = [_outside(q, _rule_values(q, states, environment)) for q in PLAUSIBLE]
    return [f for f in found if f is not None]


#: Relative margin [-] of the screens of norms and of the ISA density: a squared norm within
#: it of its squared limit (or a density of its limit) is judged by the rule itself. The
#: screen's squared norms may differ from the rule's ``np.linalg.norm`` by a few ulp (another
#: order of summation), and a computed density need not be monotonic to the last ulp.
SCREEN_MARGIN = 1e-12


def _rule_values(quantity: str, states: SegmentStates, environment: Environment) -> NDArray[np.float64]:
    """The values the rule of ``quantity`` looks at, shape (M, K)."""
    if quantity == "diameter":
        return states.diameter[:, None]
    if quantity == "length":
        return states.length[:, None]
    if quantity == "speed":
        with np.errstate(over="ignore"):  # a speed beyond 1e154 m/s is inf: implausible all the same
            return np.stack(
                [
                    np.linalg.norm(states.upper_velocity, axis=1),
                    np.linalg.norm(states.lower_velocity, axis=1),
                ],
                axis=1,
            )
    if quantity == "cd":
        return _given_drag_coefficients(environment, len(states))
    heights = np.stack([states.upper_position[:, 2], states.lower_position[:, 2]], axis=1)
    if quantity == "height":
        return heights
    assert quantity == "density", quantity
    return np.asarray(environment.air.density(heights), dtype=float)


def _within(low: float, high: float, lowest: float, highest: float) -> bool:
    """Whether ``[low, high]`` lies in the plausible range (False for a NaN)."""
    return bool(low >= lowest and high <= highest)


def _norms_below(vectors: NDArray[np.float64], limit: float) -> bool:
    """Whether every row of ``vectors`` (M, 3) surely has a norm <= ``limit``: by its largest
    component (``|v|^2 <= 3 max |v_k|^2``), else by its largest squared norm."""
    bound = limit * limit * (1.0 - SCREEN_MARGIN)
    biggest = max(float(vectors.max()), -float(vectors.min()))
    if 3.0 * biggest * biggest <= bound:
        return True
    return bool(np.einsum("mk,mk->m", vectors, vectors).max() <= bound)


def _lengths_below(states: SegmentStates, limit: float) -> bool:
    """:func:`_norms_below` for ``t = q_u - q_l``; the first bound from the extreme coordinates
    (``|t_k| <= max(max q_u - min q_l, max q_l - min q_u)``), without computing ``t``."""
    upper, lower = states.upper_position, states.lower_position
    top_u, bottom_u = float(upper.max()), float(upper.min())
    top_l, bottom_l = float(lower.max()), float(lower.min())
    biggest = max(top_u - bottom_l, top_l - bottom_u)
    if 3.0 * biggest * biggest <= limit * limit * (1.0 - SCREEN_MARGIN):
        return True
    return _norms_below(upper - lower, limit)


def _height_range(states: SegmentStates, highest: bool = True) -> tuple[float, float]:
    """The lowest and (if ``highest``, else NaN) the highest node height [m]; NaN where a
    height is NaN."""
    zu, zl = states.upper_position[:, 2], states.lower_position[:, 2]
    low = min(float(zu.min()), float(zl.min()))
    return low, max(float(zu.max()), float(zl.max())) if highest else math.nan


def _surely_plausible(quantity: str, states: SegmentStates, environment: Environment) -> bool:
    """Whether every value of ``quantity`` is plausible, by whole-array reductions; False
    means "look at every value" (it may still all be plausible)."""
    lowest, highest, *_ = PLAUSIBLE[quantity]
    if quantity == "diameter":
        return _within(float(states.diameter.min()), float(states.diameter.max()), lowest, highest)
    if quantity == "height":  # no upper limit (inf): the highest node is not looked for
        low, high = _height_range(states, math.isfinite(highest))
        return _within(low, high if math.isfinite(highest) else low, lowest, highest)
    if quantity in ("speed", "length"):
        if lowest > 0.0:  # a norm is never below 0: only the upper limit is screened
            return False
        if quantity == "length":
            return _lengths_below(states, highest)
        return _norms_below(states.upper_velocity, highest) and _norms_below(states.lower_velocity, highest)
    if quantity == "cd":  # the same values for every state (a constant or a table's points)
        cd = _given_drag_coefficients(environment, 1)
        return _within(float(cd.min()), float(cd.max()), lowest, highest)
    assert quantity == "density", quantity
    air = environment.air
    profile = getattr(air, "density_profile", None)  # what the model says of its density
    if profile == "constant":  # the same density at every height
        rho = air.density(np.zeros(1))
        return _within(float(rho.min()), float(rho.max()), lowest, highest)
    if profile == "monotonic":  # its extremes are at the extreme heights
        rho = air.density(np.array(_height_range(states)))
        margin = 1.0 - SCREEN_MARGIN
        return _within(float(rho.min()) * margin, float(rho.max()), lowest, highest * margin)
    return False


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


#: The largest magnitude [m, m/s] of a node coordinate, of a node velocity component and of a
#: diameter that the models compute in float64 without an overflow anywhere inside. Derived
#: from the float range: the largest intermediate of every formula is the squared norm of the
#: moment, ``|tau|^2 ~ (rho C_D d L^2 |u_a|^2)^2``. With every length and speed at this bound
#: (L up to 3.5e12 m; the wind of a power law with exponent < 1 up to 1e18 m/s at such heights;
#: the ISA density up to 1e31 kg/m^3 far below the ground; rho C_D up to 1e7 from a case's
#: ranges) ``|tau|^2`` stays below about 1e216, 1e92 below float64's largest number (1.8e308),
#: as ``tests/cli/test_hostile_numbers.py`` checks with overflows raised. Beyond it, a state
#: is refused (:func:`find_unrepresentable`), not computed: its forces would overflow to inf
#: or its errors to NaN. Every real tether is 1e7 times inside: the plausibility rules above
#: warn from 10 km and 300 m/s.
MAX_REPRESENTABLE = 1e12


@dataclass(frozen=True)
class Unrepresentable:
    """The first value of some states that the models cannot compute in float64.

    Parameters
    ----------
    quantity : str
        ``"upper position"``, ``"lower position"``, ``"upper velocity"``, ``"lower velocity"``
        or ``"diameter"``: the array, as the callers name their inputs.
    state : int
        The state (row) holding it, from 0.
    component : int or None
        Its component (0, 1, 2) in a vector; None for the diameter.
    value : float
        The value [m, m/s].
    problem : str
        Why it is refused, in a few words, with the bound.
    """

    quantity: str
    state: int
    component: int | None
    value: float
    problem: str

    def describe(self, component: bool = True) -> str:
        """The value (with its component unless ``component`` is false: the caller names it)
        and the problem: ``1e+150 m/s (component 2) is beyond ...``."""
        unit = "m/s" if "velocity" in self.quantity else "m"
        part = f" (component {self.component + 1})" if component and self.component is not None else ""
        return f"{self.value:g} {unit}{part} is {self.problem}"


def find_unrepresentable(states: SegmentStates, environment: Environment) -> Unrepresentable | None:
    """The first input of ``states`` the models cannot compute, or None when there is none.

    A coordinate, a velocity component or a diameter beyond :data:`MAX_REPRESENTABLE` (or NaN),
    and a node above the air model's ``height_limit`` (the ISA troposphere's 40 km, where its
    density stops being defined) are refused: the case files' ranges keep every case far
    inside, this is what a state file or a trajectory must respect. Whole-array reductions
    first; only states that fail them are looked at one by one.

    Examples
    --------
    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(10.0), UniformAir(1.225), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 1e150, 0], [0, 0, 0], 0.005)
    >>> found = find_unrepresentable(s, env)
    >>> found.quantity, found.state, found.component, found.problem
    ('upper velocity', 0, 1, 'beyond 1e+12 in magnitude, the largest the models compute without overflowing float64')
    """
    arrays = {
        "upper position": states.upper_position,
        "lower position": states.lower_position,
        "upper velocity": states.upper_velocity,
        "lower velocity": states.lower_velocity,
        "diameter": states.diameter[:, None],
    }
    problem = f"beyond {MAX_REPRESENTABLE:g} in magnitude, the largest the models compute without overflowing float64"
    for quantity, values in arrays.items():
        if not len(values) or max(float(values.max()), -float(values.min())) <= MAX_REPRESENTABLE:
            continue  # a NaN fails the comparison: looked at below
        bad = ~(np.abs(values) <= MAX_REPRESENTABLE)
        if bad.any():
            state, component = (int(k) for k in np.argwhere(bad)[0])
            vector = quantity != "diameter"
            return Unrepresentable(
                quantity, state, component if vector else None, float(values[state, component]), problem
            )
    limit = getattr(environment.air, "height_limit", None)  # (highest node [m], what it is)
    if limit is None:
        return None
    for quantity, positions in (
        ("upper position", states.upper_position),
        ("lower position", states.lower_position),
    ):
        heights = positions[:, 2]
        if len(heights) and float(heights.max()) > limit[0]:
            state = int(np.flatnonzero(heights > limit[0])[0])
            return Unrepresentable(
                quantity,
                state,
                2,
                float(heights[state]),
                f"a height above {limit[0]:g} m, the highest {limit[1]}",
            )
    return None

"""The note's three models and the reference, evaluated side by side (note, section 3).

- 'split': one element (``N_E = 1``), half of its drag to each node;
- 'single': one element through the split rule (the corrected equivalent split by default);
  its moment arm is zero, so it equals 'split' to round-off;
- 'multi': ``N_E`` elements through the split rule;
- the reference: the continuous integral (:mod:`tetherdrag_cli.physics.reference`) through the same
  split rule.

Next to the models, estimates (``ESTIMATES``) that are not models of the note but rules of thumb
used in practice: 'quarter', the classic lumped rule of quasi-steady (QSM) codes, a quarter of
the segment's drag at the upper node's apparent velocity, all of it at the upper node; and
'trivial', the public awebox toolbox's model of that name, the drag of the whole segment at its
average state with the full length (no perpendicular projection), half to each node.

Errors are normalised as in the JSON contract: ``|x - x_ref| / |D_ref|`` for forces and
``|tau - tau_ref| / (|D_ref| L)`` for the moment.

When the drag coefficient comes from a Reynolds-number correlation, the Reynolds numbers each
model uses are checked against the correlation's range of validity (:class:`ReynoldsCheck`,
:func:`reynolds_warnings`): never clamped, always reported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from .awebox_models import trivial_forces
from .drag_coefficient import outside_validity
from .elements import (
    SegmentLoad,
    element_load,
    element_midpoints,
    local_coefficients,
    reynolds_numbers,
)
from .environment import Environment
from .quadrature import DEFAULT_QUADRATURE, QUADRATURES, QuadratureRule, quadrature_rule
from .reference import DEFAULT_RTOL, ReferenceResult, reference_load
from .segment import SegmentStates
from .split import DEFAULT_RULE, SPLIT_RULES, half_split

MODEL_NAMES = ("split", "single", "multi")
QUANTITIES = ("total", "upper", "lower", "moment")
#: Number of equally spaced points (ends included) at which the reference's Reynolds numbers
#: are sampled to check them against a correlation's range.
REFERENCE_REYNOLDS_SAMPLES = 257


@dataclass(frozen=True)
class NodeForces:
    """What a model says about ``M`` segments, in the earth frame.

    Parameters
    ----------
    total : ndarray, shape (M, 3)
        Total drag ``D`` [N].
    moment : ndarray, shape (M, 3)
        Moment about the segment midpoint ``tau`` (physical sign) [N m].
    upper, lower : ndarray, shape (M, 3)
        Equivalent node forces ``F_u``, ``F_l`` [N].
    """

    total: NDArray[np.float64]
    moment: NDArray[np.float64]
    upper: NDArray[np.float64]
    lower: NDArray[np.float64]

    def get(self, quantity: str) -> NDArray[np.float64]:
        """The array of ``quantity``, one of ``QUANTITIES``."""
        return getattr(self, quantity)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class ModelResult:
    """One model's node forces and its normalised errors against the reference.

    Parameters
    ----------
    name : str
        'split', 'single' or 'multi'.
    n_elements : int
        ``N_E`` used.
    rule : str
        Split rule that produced the node forces.
    forces : NodeForces
        The model's forces and moment.
    error : dict of str to ndarray, shape (M,)
        Normalised errors of 'total', 'upper', 'lower' and 'moment' [-]; absent (``None``) when
        the reference was not computed.
    quadrature : str
        The quadrature rule (a key of ``QUADRATURES``; 'midpoint' for 'split' and 'single').
    evaluations : int
        Drag evaluations per segment (``N_E`` for the midpoint rule, ``N_E + 1`` for the
        trapezoid).
    """

    name: str
    n_elements: int
    rule: str
    forces: NodeForces
    error: dict[str, NDArray[np.float64]] | None
    quadrature: str = DEFAULT_QUADRATURE
    evaluations: int = 0


@dataclass(frozen=True)
class EstimateResult:
    """A rule-of-thumb estimate's node forces and its errors against the reference.

    Parameters
    ----------
    name : str
        A key of ``ESTIMATES``.
    formula : str
        The rule, in words, for tables and JSON.
    forces : NodeForces
        Its forces and moment.
    error : dict of str to ndarray, shape (M,), or None
        Normalised errors as :class:`ModelResult`.
    """

    name: str
    formula: str
    forces: NodeForces
    error: dict[str, NDArray[np.float64]] | None


@dataclass(frozen=True)
class ReynoldsCheck:
    """The Reynolds numbers one model uses, against the correlation's range of validity.

    Parameters
    ----------
    points : int
        Reynolds numbers per state: the elements of an element model, 1 for 'quarter', the
        sample points of the reference.
    sampled : bool
        Whether they are samples along the segment (the reference) rather than elements.
    minimum, maximum : ndarray, shape (M,)
        Smallest and largest Reynolds number of each state [-].
    out_of_range : ndarray of int, shape (M,)
        How many lie outside the range of validity.
    low, high : ndarray, shape (M,)
        Smallest and largest of those outside [-]; NaN where none is.
    """

    points: int
    sampled: bool
    minimum: NDArray[np.float64]
    maximum: NDArray[np.float64]
    out_of_range: NDArray[np.int64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]


def check_reynolds(
    reynolds: NDArray[np.float64], correlation: object, sampled: bool = False
) -> ReynoldsCheck:
    """Count, per state, the Reynolds numbers ``reynolds`` (M, P) outside ``correlation``'s range.

    ``Re = 0`` exactly (no apparent velocity: no drag, whatever ``C_D``) is not counted.
    """
    out = outside_validity(correlation, reynolds) & (reynolds != 0.0)
    with np.errstate(invalid="ignore"):
        low = np.where(out, reynolds, np.inf).min(axis=1)
        high = np.where(out, reynolds, -np.inf).max(axis=1)
    count = out.sum(axis=1)
    return ReynoldsCheck(
        points=int(reynolds.shape[1]),
        sampled=sampled,
        minimum=reynolds.min(axis=1),
        maximum=reynolds.max(axis=1),
        out_of_range=count.astype(np.int64),
        low=np.where(count > 0, low, np.nan),
        high=np.where(count > 0, high, np.nan),
    )


@dataclass(frozen=True)
class Evaluation:
    """The models, the estimates and the reference for ``M`` states.

    ``estimates`` holds the rule-of-thumb estimates (:data:`ESTIMATES`), ``reynolds`` the
    Reynolds-number checks of every model, estimate and the reference (empty unless the drag
    coefficient is a correlation with a range of validity), ``correlation`` its name and
    ``valid_reynolds`` its range, ``law`` the drag law's name.
    """

    states: SegmentStates
    models: dict[str, ModelResult]
    reference: ReferenceResult | None
    reference_forces: NodeForces | None
    rule: str
    epsilon: float
    estimates: dict[str, EstimateResult] = field(default_factory=dict)
    reynolds: dict[str, ReynoldsCheck] = field(default_factory=dict)
    correlation: str | None = None
    valid_reynolds: tuple[float, float] | None = None
    law: str = "note"


def node_forces(load: SegmentLoad, states: SegmentStates, rule: str) -> NodeForces:
    """Total, moment and node forces of a segment load through the split rule ``rule``."""
    axis = states.axis
    upper, lower = SPLIT_RULES[rule](load, axis)
    return NodeForces(load.total, load.moment(axis), upper, lower)


def quarter_estimate(states: SegmentStates, environment: Environment) -> NodeForces:
    """The classic lumped estimate: a quarter of the drag, at the upper node's apparent velocity.

    ``F_u = C_D (rho/2) d L |u_a,u| u_a,u / 4`` and ``F_l = 0`` [N], with the apparent velocity
    of the upper node ``u_a,u = u_inf(z_u) - dq_u`` (exact norm), ``rho`` and ``C_D`` there
    (``C_D`` from the upper node's Reynolds number for a correlation) and the full length ``L``
    [m]. Total ``D = F_u``, moment about the midpoint ``(t/2) x F_u`` [N m].

    Notes
    -----
    For a segment pinned at the ground with no wind and the speed linear in height (from 0 to
    ``v`` at the upper node, perpendicular to the tether), the exact moment-consistent pair is
    ``F_u = 1/4`` and ``F_l = 1/12`` in units of ``C_D (rho/2) d L v^2`` (the integrals of
    ``phi^3`` and ``phi^2 (1 - phi)``): the rule gets the upper node exactly and misses the
    lower node's third of the drag. The rule does not depend on ``[drag] law``: it is the
    classic formula, reported as an estimate.

    Examples
    --------
    >>> from tetherdrag_cli.physics.environment import UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    >>> quarter_estimate(s, env).upper.tolist()  # 64 / 4 = 16, against the exact 16
    [[16.0, 0.0, 0.0]]
    """
    z = states.upper_position[:, 2]
    apparent = environment.wind.velocity(z) - states.upper_velocity
    speed = np.linalg.norm(apparent, axis=-1)
    density, _, cd = local_coefficients(environment, z, speed, states.diameter)
    scale = 0.25 * cd * 0.5 * density * states.diameter * states.length * speed
    upper = scale[:, None] * apparent
    moment = np.cross(0.5 * states.axis, upper)
    return NodeForces(upper, moment, upper.copy(), np.zeros_like(upper))


def trivial_estimate(states: SegmentStates, environment: Environment, epsilon: float = 1e-6) -> NodeForces:
    """awebox's 'trivial' model as an estimate: the segment's drag at its average state, full ``L``.

    ``D = C_D (rho/2) |u_a|_eps u_a d L`` with ``u_a`` the apparent velocity at the segment
    midpoint, ``F_u = F_l = D/2`` [N] (:func:`~tetherdrag_cli.physics.awebox_models.trivial_forces`);
    moment about the midpoint 0. One element of the note's model with the perpendicular length
    ``l_perp`` replaced by ``L``: its total is the 'split' total times ``L / l_perp``.

    Examples
    --------
    The note's worked example (``u_a`` perpendicular to the tether, so ``l_perp = L``): 'split'.

    >>> from tetherdrag_cli.physics.environment import UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    >>> trivial_estimate(s, env, 0.0).total.tolist()  # (4 m/s)^2, as 'split'
    [[16.0, 0.0, 0.0]]
    """
    upper, lower = trivial_forces(states, environment, epsilon)
    return NodeForces(upper + lower, np.zeros_like(upper), upper, lower)


def _quarter(states: SegmentStates, environment: Environment, epsilon: float) -> NodeForces:
    return quarter_estimate(states, environment)  # exact norm by definition: epsilon unused


#: Rule-of-thumb estimates reported next to the models: name -> (function of the states, the
#: environment and the smoothing epsilon, formula in words).
ESTIMATES: dict[str, tuple[Callable[[SegmentStates, Environment, float], NodeForces], str]] = {
    "quarter": (_quarter, "F_u = C_D (rho/2) d L |u_a,u| u_a,u / 4, F_l = 0"),
    "trivial": (
        trivial_estimate,
        "F_u = F_l = C_D (rho/2) d L |u_a|_eps u_a / 2 at the segment midpoint (awebox 'trivial', full L)",
    ),
}
#: Where each estimate evaluates its Reynolds number: position phi along the segment.
ESTIMATE_REYNOLDS_AT = {"quarter": 1.0, "trivial": 0.5}
ESTIMATE_NAMES = tuple(ESTIMATES)


def normalised_errors(
    forces: NodeForces, reference: NodeForces, length: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """Errors of ``forces`` against ``reference`` [-], shape (M,) each.

    ``|x - x_ref| / |D_ref|`` for total and node forces, ``|tau - tau_ref| / (|D_ref| L)`` for
    the moment; NaN where ``|D_ref| = 0`` (the error is then undefined).
    """
    scale = np.linalg.norm(reference.total, axis=-1)
    safe = np.where(scale > 0.0, scale, np.nan)
    out = {}
    for q in QUANTITIES:
        diff = np.linalg.norm(forces.get(q) - reference.get(q), axis=-1)
        out[q] = diff / (safe * length) if q == "moment" else diff / safe
    return out


@dataclass(frozen=True)
class ModelOptions:
    """How the note's models are evaluated: the options every evaluation shares, checked once.

    Parameters
    ----------
    n_elements : int
        ``N_E`` of 'multi' (>= 1): the ``N`` its quadrature rule is built for.
    epsilon : float
        Smooth-norm parameter ``eps`` of eqs. (8) and (9) [m/s, m].
    rule : str
        Split rule of 'single' and 'multi' (a key of ``SPLIT_RULES``); 'split' always halves.
    models : tuple of str
        Which of 'split', 'single', 'multi' (``MODEL_NAMES``), in the order of the results.
    quadrature : str or QuadratureRule
        The quadrature rule of 'multi': a name of ``QUADRATURES`` (built for ``n_elements`` and,
        for a rule that depends on the state, for the states evaluated), or a rule already
        built for them. Default: the midpoint rule, the note's 'multi'.

    Raises
    ------
    ValueError
        For an unknown split rule, model or quadrature rule, or ``n_elements < 1``.

    Examples
    --------
    >>> ModelOptions(4, rule="lever", models=["multi"]).models
    ('multi',)
    >>> ModelOptions(4, rule="levr")
    Traceback (most recent call last):
    ...
    ValueError: unknown split rule 'levr'; known: equivalent, document, lever, half, awebox-equivalent
    """

    n_elements: int
    epsilon: float = 1e-6
    rule: str = DEFAULT_RULE
    models: tuple[str, ...] = MODEL_NAMES
    quadrature: str | QuadratureRule = DEFAULT_QUADRATURE

    def __post_init__(self) -> None:
        SPLIT_RULES.known(self.rule)
        object.__setattr__(self, "models", tuple(self.models))
        for name in self.models:
            if name not in MODEL_NAMES:
                raise ValueError(f"unknown model {name!r}; known: {', '.join(MODEL_NAMES)}")
        if not isinstance(self.quadrature, QuadratureRule):
            QUADRATURES.known(self.quadrature)
        if self.n_elements < 1:
            raise ValueError(f"n_elements must be >= 1, got {self.n_elements}")

    def multi_rule(self, states: SegmentStates, environment: Environment) -> QuadratureRule:
        """The quadrature rule of 'multi' for these states (``quadrature`` itself if it is built)."""
        if isinstance(self.quadrature, QuadratureRule):
            return self.quadrature
        return quadrature_rule(self.quadrature, self.n_elements, states, environment)

    def with_rule(self, quadrature: QuadratureRule) -> ModelOptions:
        """The same options with 'multi' on the rule ``quadrature``, already built."""
        return replace(self, quadrature=quadrature)


def evaluate_states(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float = 1e-6,
    rule: str = DEFAULT_RULE,
    models: Sequence[str] = MODEL_NAMES,
    reference: bool = True,
    rtol: float = DEFAULT_RTOL,
    estimates: Sequence[str] = ESTIMATE_NAMES,
    quadrature: str | QuadratureRule | None = None,
) -> Evaluation:
    """Evaluate the note's models, the estimates, and the reference, on ``M`` segment states.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states.
    environment : Environment
        Wind, air and drag-coefficient models.
    n_elements : int
        ``N_E`` of 'multi'.
    epsilon : float
        Smooth-norm parameter of the element models [m/s, m].
    rule : str
        Split rule of 'single' and 'multi' (a key of ``SPLIT_RULES``).
    models : sequence of str
        Which of 'split', 'single', 'multi' to evaluate.
    reference : bool
        Whether to compute the reference and the errors against it.
    rtol : float
        Relative tolerance of the reference [-].
    estimates : sequence of str
        Which of ``ESTIMATES`` to evaluate (default: all).
    quadrature : str or QuadratureRule, optional
        The quadrature rule of 'multi': a name of ``QUADRATURES`` (built for ``n_elements`` and,
        for 'graded', these states), or a rule already built for them. Default: the midpoint
        rule, the note's 'multi'.

    Returns
    -------
    Evaluation

    Examples
    --------
    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    >>> ev = evaluate_states(s, env, n_elements=4, epsilon=0.0)
    >>> float(ev.models["multi"].forces.total[0, 0]), round(float(ev.models["multi"].error["total"][0]), 6)
    (21.0, 0.015625)
    """
    options = ModelOptions(n_elements, epsilon, rule, tuple(models), quadrature or DEFAULT_QUADRATURE)
    return evaluate_with(states, environment, options, reference, rtol, estimates)


def evaluate_with(
    states: SegmentStates,
    environment: Environment,
    options: ModelOptions,
    reference: bool = True,
    rtol: float = DEFAULT_RTOL,
    estimates: Sequence[str] = ESTIMATE_NAMES,
) -> Evaluation:
    """:func:`evaluate_states` with its options in one object (parameters as there)."""
    multi_rule = options.multi_rule(states, environment)
    ref_result = reference_load(states, environment, rtol=rtol) if reference else None
    ref_forces = node_forces(ref_result.load, states, options.rule) if ref_result is not None else None
    results = _model_results(states, environment, options, multi_rule, ref_forces)
    guesses: dict[str, EstimateResult] = {}
    for name in estimates:
        if name not in ESTIMATES:
            raise ValueError(f"unknown estimate {name!r}; known: {', '.join(ESTIMATES)}")
        function, formula = ESTIMATES[name]
        forces = function(states, environment, options.epsilon)
        error = normalised_errors(forces, ref_forces, states.length) if ref_forces is not None else None
        guesses[name] = EstimateResult(name, formula, forces, error)
    correlation = environment.drag_coefficient
    valid = getattr(correlation, "valid_reynolds", None)
    checks = (
        _reynolds_checks(
            states, environment, options.epsilon, multi_rule, list(results), list(guesses), reference
        )
        if valid is not None
        else {}
    )
    return Evaluation(
        states,
        results,
        ref_result,
        ref_forces,
        options.rule,
        options.epsilon,
        estimates=guesses,
        reynolds=checks,
        correlation=getattr(correlation, "name", None) if valid is not None else None,
        valid_reynolds=valid,
        law=getattr(environment.law, "name", type(environment.law).__name__),
    )


def _model_results(
    states: SegmentStates,
    environment: Environment,
    options: ModelOptions,
    multi_rule: QuadratureRule,
    ref_forces: NodeForces | None,
) -> dict[str, ModelResult]:
    """The models of ``options``, 'multi' on ``multi_rule``, with their errors against ``ref_forces``."""
    single_rule = quadrature_rule(DEFAULT_QUADRATURE, 1)
    epsilon, rule = options.epsilon, options.rule
    one = element_load(states, environment, 1, epsilon) if {"split", "single"} & set(options.models) else None
    results: dict[str, ModelResult] = {}
    for name in options.models:
        if name == "split":
            assert one is not None
            axis = states.axis
            up, low = half_split(one, axis)
            forces = NodeForces(one.total, one.moment(axis), up, low)
            n, used = 1, "half"
        elif name == "single":
            assert one is not None
            forces, n, used = node_forces(one, states, rule), 1, rule
        else:  # multi (ModelOptions knows no other)
            load = element_load(states, environment, options.n_elements, epsilon, multi_rule)
            forces, n, used = node_forces(load, states, rule), options.n_elements, rule
        error = normalised_errors(forces, ref_forces, states.length) if ref_forces is not None else None
        quad = multi_rule if name == "multi" else single_rule
        results[name] = ModelResult(name, n, used, forces, error, quad.name, quad.evaluations)
    return results


def _reynolds_checks(
    states: SegmentStates,
    environment: Environment,
    epsilon: float,
    multi_rule: QuadratureRule,
    models: list[str],
    estimates: list[str],
    reference: bool,
) -> dict[str, ReynoldsCheck]:
    """The Reynolds numbers of each model, estimate and the reference, against the correlation."""
    correlation = environment.drag_coefficient
    checks: dict[str, ReynoldsCheck] = {}
    positions = {"split": element_midpoints(1), "single": element_midpoints(1), "multi": multi_rule.nodes}
    for name in models:
        re = reynolds_numbers(states, positions[name], environment, epsilon)
        checks[name] = check_reynolds(re, correlation)
    for name in estimates:
        phi = np.full(1, ESTIMATE_REYNOLDS_AT[name])
        smoothing = 0.0 if name == "quarter" else epsilon
        checks[name] = check_reynolds(reynolds_numbers(states, phi, environment, smoothing), correlation)
    if reference:
        samples = np.linspace(0.0, 1.0, REFERENCE_REYNOLDS_SAMPLES)
        checks["reference"] = check_reynolds(
            reynolds_numbers(states, samples, environment), correlation, sampled=True
        )
    return checks


def reynolds_warnings(ev: Evaluation, state: int | None = None) -> list[str]:
    """One line per model whose Reynolds numbers leave the correlation's range of validity.

    Parameters
    ----------
    ev : Evaluation
        An evaluation with Reynolds checks (none without a correlation).
    state : int, optional
        Only that state; default all, aggregated.

    Returns
    -------
    list of str
        Messages naming the model, how many of its elements (or of the reference's sample
        points) are out of range, and their range of Reynolds numbers.
    """
    if not ev.reynolds or ev.valid_reynolds is None:
        return []
    index = np.arange(len(ev.states)) if state is None else np.array([state])
    low_valid, high_valid = ev.valid_reynolds
    range_text = f"the range of '{ev.correlation}' ({low_valid:g} to {high_valid:g})"
    messages = []
    for name, check in ev.reynolds.items():
        count = check.out_of_range[index]
        bad = count > 0
        if not bad.any():
            continue
        low = float(np.nanmin(check.low[index]))
        high = float(np.nanmax(check.high[index]))
        states_text = "" if len(index) == 1 else f" in {int(bad.sum())} of {len(index)} states"
        if check.sampled:
            what = f"the reference: Re leaves {range_text} along part of the segment"
            detail = f"{int(count.max())} of {check.points} sampled points"
        elif name in MODEL_NAMES:
            what = f"'{name}': Re outside {range_text}"
            detail = f"{int(count.max())} of {check.points} element{'s' if check.points > 1 else ''}"
        else:
            what = f"'{name}' (estimate): Re outside {range_text}"
            detail = "at the upper node" if ESTIMATE_REYNOLDS_AT.get(name) == 1.0 else "at the midpoint"
        values = f"Re = {low:.3g}" if low == high else f"Re from {low:.3g} to {high:.3g}"
        messages.append(
            f"{what}{states_text} ({detail}, {values}); the correlation is evaluated there all the same"
        )
    return messages

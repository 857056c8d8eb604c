"""The Python API: the functions the commands call, on case objects.

Examples
--------
>>> import tetherdrag_cli as td
>>> case = td.load_case("cases/note-worked-example.toml")
>>> ev = td.evaluate_case(case)
>>> round(float(ev.reference_forces.total[0, 0]), 9)
21.333333333
"""

from __future__ import annotations

from .errors import FrameUndefinedError
from .io.case import Case
from .physics.finite import require_finite_evaluation
from .physics.flexible import DEFAULT_SHAPE_RTOL, FlexibleResult, solve_shapes
from .physics.models import Evaluation, evaluate_states
from .physics.plausibility import input_warnings
from .physics.reference import DEFAULT_RTOL
from .physics.split import DEFAULT_RULE


def evaluate_case(
    case: Case,
    elements: int | None = None,
    rule: str | None = None,
    rtol: float = DEFAULT_RTOL,
    quadrature: str | None = None,
) -> Evaluation:
    """Evaluate 'split', 'single', 'multi' and the reference on a case's segment.

    Parameters
    ----------
    case : Case
        A case with a ``[segment]``.
    elements : int, optional
        ``N_E`` of 'multi'; default the case's ``[models] elements``.
    rule : str, optional
        Split rule of 'single' and 'multi'; default the case's ``[models] rule``.
    rtol : float
        Relative tolerance of the reference [-].
    quadrature : str, optional
        Quadrature rule of 'multi'; default the case's ``[models] quadrature``.

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> ev = evaluate_case(load_case("cases/note-worked-example.toml"), elements=2)
    >>> float(ev.models["multi"].forces.total[0, 0])  # the note's N_E = 2 value
    20.0

    Raises
    ------
    InputError
        When a force or moment comes out NaN or infinite (the case names the file).
    """
    if case.states is None:
        raise ValueError(f"{case.path}: the case has no [segment] to evaluate")
    try:
        ev = evaluate_states(
            case.states,
            case.environment,
            n_elements=elements if elements is not None else case.n_elements,
            epsilon=case.epsilon,
            rule=rule if rule is not None else case.rule,
            rtol=rtol,
            quadrature=quadrature if quadrature is not None else case.quadrature,
        )
    except FrameUndefinedError as exc:  # the 'document' rule on a tether parallel to y
        raise FrameUndefinedError(f"{case.path}: {exc}") from None
    require_finite_evaluation(ev, case.path)
    return ev


def evaluation_warnings(case: Case, ev: Evaluation, state: int | None = None) -> list[str]:
    """What a command should say on stderr about an evaluation of ``case``, one line each.

    The environment's height warnings (a segment leaving a wind table, or the ISA troposphere),
    the implausible values (a diameter above 0.1 m, a node below the ground, ...:
    :mod:`~tetherdrag_cli.physics.plausibility`) and the Reynolds numbers outside the
    correlation's range of validity (:func:`~tetherdrag_cli.physics.models.reynolds_warnings`);
    see :func:`~tetherdrag_cli.physics.plausibility.input_warnings`. Not included: the
    reference's convergence, which the commands report themselves.

    Parameters
    ----------
    case : Case
        The case evaluated (its environment).
    ev : Evaluation
        The evaluation.
    state : int, optional
        Only that state of ``ev.states``; default all, aggregated.

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> case = load_case("cases/crosswind-main-tether.toml")
    >>> evaluation_warnings(case, evaluate_case(case))
    []
    >>> case = load_case("cases/note-worked-example.toml")  # a thought experiment: d = 1 m
    >>> evaluation_warnings(case, evaluate_case(case))[0]
    'diameter 1 m is above 0.1 m (millimetres given as metres?)'
    """
    return input_warnings(ev.states, case.environment, ev, state)


def case_warnings(
    case: Case,
    elements: int | None = None,
    models: tuple[str, ...] = ("split", "single", "multi"),
    reference: bool = True,
) -> list[str]:
    """The warnings of :func:`evaluation_warnings` for a command that does not evaluate the case
    itself: the case's segment evaluated with ``models`` at ``elements`` (default the case's
    ``N_E``), and the reference's Reynolds numbers when ``reference``; no estimates unless the
    three models are asked for.

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> case = load_case("cases/cd-table-main-tether.toml")  # the table starts at Re = 1380
    >>> [m.split(":")[0] for m in case_warnings(case, models=("multi",), reference=False)]
    ["'multi'"]
    """
    if case.states is None:
        return []
    ev = evaluate_states(
        case.states,
        case.environment,
        n_elements=elements if elements is not None else case.n_elements,
        epsilon=case.epsilon,
        rule=DEFAULT_RULE,  # the Reynolds numbers do not depend on the rule; 'document' may be undefined
        models=models,
        reference=reference,
        estimates=() if set(models) != {"split", "single", "multi"} else ("quarter",),
    )
    return evaluation_warnings(case, ev)


def flexible_shape(
    case: Case,
    tension: float | None = None,
    length: float | None = None,
    rtol: float = DEFAULT_SHAPE_RTOL,
) -> FlexibleResult:
    """The flexible tether of a case with ``[segment]`` and ``[tether]`` (one state).

    Parameters
    ----------
    case : Case
        The case.
    tension, length : float, optional
        The tension at the upper node [N] or the length [m], in place of the case's.
    rtol : float
        Relative tolerance of the node forces on ``|D_ref|`` [-].

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> shape = flexible_shape(load_case("cases/flexible-main-tether.toml"))
    >>> bool(shape.converged[0]), round(float(shape.tension_upper[0]), 6)
    (True, 3000.0)
    """
    if case.states is None:
        raise ValueError(f"{case.path}: the case has no [segment] to solve")
    if case.tether is None:
        raise ValueError(f"{case.path}: the case has no [tether] table")
    return solve_shapes(
        case.states, case.environment, case.tether, case.epsilon, tension=tension, length=length, rtol=rtol
    )

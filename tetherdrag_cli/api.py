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

from .io.case import Case
from .physics.environment import environment_warnings
from .physics.models import Evaluation, evaluate_states, reynolds_warnings
from .physics.reference import DEFAULT_RTOL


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
    """
    if case.states is None:
        raise ValueError(f"{case.path}: the case has no [segment] to evaluate")
    return evaluate_states(
        case.states,
        case.environment,
        n_elements=elements if elements is not None else case.n_elements,
        epsilon=case.epsilon,
        rule=rule if rule is not None else case.rule,
        rtol=rtol,
        quadrature=quadrature if quadrature is not None else case.quadrature,
    )


def evaluation_warnings(case: Case, ev: Evaluation, state: int | None = None) -> list[str]:
    """What a command should say on stderr about an evaluation of ``case``, one line each.

    The environment's height warnings (a segment leaving a wind table, or the ISA troposphere;
    :func:`~tetherdrag_cli.physics.environment.environment_warnings`) and the Reynolds numbers outside
    the correlation's range of validity (:func:`~tetherdrag_cli.physics.models.reynolds_warnings`). Not
    included: the reference's convergence, which the commands report themselves.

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
    >>> case = load_case("cases/note-worked-example.toml")
    >>> evaluation_warnings(case, evaluate_case(case))
    []
    """
    states = ev.states if state is None else ev.states.take([state])
    return environment_warnings(states, case.environment) + reynolds_warnings(ev, state)

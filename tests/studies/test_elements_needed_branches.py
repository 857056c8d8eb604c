"""The search for the ``N_E`` of a tolerance (studies/elements_needed.py) on its less common paths.

Oracles:

- closed-form errors ``C N^-p`` whose first ``N`` below a tolerance is ``ceil((C / tol)^(1/p))``,
  computed by hand in each test;
- the note's worked example at ``epsilon = 0`` (cases/note-worked-example.toml): apparent speed
  ``8 s`` along ``s in [0, 1]``, drag density ``64 s^2``, reference ``D* = 64/3``, ``M1* = 16``.
  The midpoint rule is exact up to ``h^2`` terms on these polynomials: ``D_N = 64/3 - 16/(3 N^2)``
  and ``M1_N = 64 sum h s_j^3 = 16 - 8/N^2``, so the errors are ``1/(4 N^2)`` (total),
  ``3/(8 N^2)`` (upper node), ``1/(8 N^2)`` (lower node) and the largest is the upper node's
  ``3/(8 N^2)`` (the case file's exact values: 3/8 at ``N_E = 1``, 3/128 at ``N_E = 4``);
- the ground case's singular order ``1 + 2 alpha`` (docs/convergence.md, alpha = 0.14);
- the floors: ``NEAR_FLOOR x (estimate + ROUNDOFF)`` is at least ``1e-12`` whatever the estimate,
  so a tolerance below it cannot be verified.

The shipped cases go through :func:`convergence_study`, which calls :func:`find_elements_needed`
with the error models fitted to its sweep and an :class:`ErrorEvaluator` of the real model; the
made-up errors call :func:`find_elements_needed` directly with a :class:`Sweep` of closed-form
errors, hand-built error models and an evaluator of the same closed form.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import cast

import numpy as np
from conftest import CASES

from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.models import QUANTITIES
from tetherdrag_cli.studies.convergence import Convergence, convergence_study
from tetherdrag_cli.studies.elements_needed import (
    CHECK_POINTS,
    VERIFY_LIMIT,
    ElementsNeeded,
    ErrorEvaluator,
    check_below,
    find_elements_needed,
    first_below,
)
from tetherdrag_cli.studies.error_model import ErrorModel, ModelSolver
from tetherdrag_cli.studies.sweep import NEAR_FLOOR, ROUNDOFF, Sweep

Error = Callable[[float], float]


def _outcome(answer: ElementsNeeded) -> tuple[int | None, int | None, bool, bool]:
    """The answer's ``(n_elements, predicted, exact, extrapolated)``."""
    return answer.n_elements, answer.predicted, answer.exact, answer.extrapolated


# --- first_below / check_below -----------------------------------------------------------------


def test_bisection_finds_the_closed_form_answer_when_brute_force_is_too_costly() -> None:
    """With a work budget below the bracket's cost, bisection gives the first N of a falling error."""
    # 100 / N^2 <= 1e-4  <=>  N >= 1000, inside the bracket (512, 1024].
    error = lambda n: 100.0 / n**2  # noqa: E731
    assert first_below(error, 512, 1024, 1e-4, work=100) == (1000, "bisection between 512 and 1024")
    # The default budget affords every N from 1 (1024^2 / 2 evaluations): the same answer.
    assert first_below(error, 512, 1024, 1e-4) == (1000, "every N from 1 to 1024")


def test_every_n_from_one_finds_a_dip_before_the_bracket_that_bisection_misses() -> None:
    """Brute force from 1 finds an oscillating error's dip below the bracket; bisection cannot."""
    # 1 / N^2 <= 0.01 from N = 10 on, but this error also dips to 0 at N = 3, below the bracket.
    error = lambda n: 0.0 if n == 3 else 1.0 / n**2  # noqa: E731
    assert first_below(error, 4, 16, 0.01) == (3, "every N from 1 to 16")
    # Budget 100 < 16^2 / 2 and < (16 - 4) x 16: bisection, which assumes a monotone error.
    assert first_below(error, 4, 16, 0.01, work=100) == (10, "bisection between 4 and 16")


def test_a_bracket_whose_top_is_not_below_the_tolerance_answers_its_top() -> None:
    """When the caller's premise error(high) <= tol fails, the brute force answers high, not nothing."""
    # A constant error 1 never reaches 0.5: no N of 1..4 is below, the answer is the bracket's top.
    assert first_below(lambda n: 1.0, 0, 4, 0.5) == (4, "every N from 1 to 4")


def test_check_below_finds_a_bump_above_the_tolerance_every_n_or_sampled() -> None:
    """Every N gives a bump's exact first and last N above; sampling gives the sampled ones in it."""
    # Below the tolerance 1e-2 except on N = 500..600.
    error = lambda n: 1.0 if 500 <= n <= 600 else 1e-3  # noqa: E731
    assert check_below(error, 0, 1000, 1e-2) == (500, 600, "every N up to 1000")
    # Budget 100 < 1000^2: CHECK_POINTS = 64 points round(1 + 999 k / 63), k = 0..63; the first in
    # the bump is k = 32 (508.4 -> 508), the last k = 37 (587.7 -> 588).
    assert CHECK_POINTS == 64
    assert check_below(error, 0, 1000, 1e-2, work=100) == (508, 588, "64 evenly spaced N up to 1000")
    assert check_below(error, 1000, 1000, 1e-2) == (None, None, "nothing to check")


# --- find_elements_needed on shipped cases ---------------------------------------------------------


def _worked_example(n_elements: list[int], tolerances: list[float]) -> Convergence:
    case = load_case(CASES / "note-worked-example.toml")
    assert case.states is not None
    assert case.epsilon == 0.0  # no smoothing bias: the floor is the reference's estimate + round-off
    return convergence_study(case.states, case.environment, n_elements, epsilon=0.0, tolerances=tolerances)


def test_the_worked_example_beyond_the_verify_limit_is_predicted_and_not_evaluated() -> None:
    """An answer beyond VERIFY_LIMIT is the error model's, marked not exact and not evaluated."""
    tol = 2e-12
    c = _worked_example([2**k for k in range(11)], [tol])
    # The largest error is the upper node's 3/(8 N^2) (module docstring), at every sweep point.
    n = c.sweep.n_elements
    np.testing.assert_allclose(c.sweep.error["upper"] * n**2, 3.0 / 8.0, rtol=1e-9)
    # 3/(8 N^2) <= 2e-12  <=>  N >= sqrt(1.875e11) = 433012.7: N = 433013 > VERIFY_LIMIT = 262144.
    expected = math.ceil(math.sqrt(3.0 / (8.0 * tol)))
    assert expected == 433013 > VERIFY_LIMIT
    # The tolerance is above what the reference can verify, and twice the floor is below it.
    assert NEAR_FLOOR * (c.reference.error_estimate + ROUNDOFF) < tol
    (answer,) = c.needed
    assert c.models["upper"].kind == "power"
    assert _outcome(answer) == (expected, expected, False, True)
    assert answer.error is None
    assert (
        answer.note == f"beyond the sweep: power error model; beyond {VERIFY_LIMIT} elements: not evaluated"
    )


def test_a_tolerance_below_what_the_reference_can_verify_has_no_answer() -> None:
    """A tolerance under NEAR_FLOOR x (estimate + round-off) is refused before any model is used."""
    # NEAR_FLOOR x (estimate + ROUNDOFF) >= 100 x 1e-14 = 1e-12 > 5e-13 whatever the estimate.
    tol = 5e-13
    assert NEAR_FLOOR * ROUNDOFF > tol
    (answer,) = _worked_example([1, 2, 4, 8], [tol]).needed
    assert _outcome(answer) == (None, None, False, True)
    assert answer.note == "below what the reference can verify (100 x its estimate + round-off)"


def test_a_sweep_of_one_point_fits_no_error_model_and_gives_no_answer() -> None:
    """With one sweep point above the tolerance no error model is fitted: no answer beyond the sweep."""
    # N_E = 1 alone: the largest error is 3/8 > 1e-3, and a model needs 2 points above the floor.
    c = _worked_example([1], [1e-3])
    np.testing.assert_allclose(c.sweep.error["upper"], [0.375], rtol=1e-12)
    assert {m.kind for m in c.models.values()} == {"none"}
    (answer,) = c.needed
    assert (answer.n_elements, answer.predicted, answer.extrapolated) == (None, None, True)
    assert answer.note == "not reached in the sweep, and no error model could be fitted"


def test_the_ground_case_beyond_the_verify_limit_follows_its_singular_order() -> None:
    """The ground case's answer at 1e-9 lies beyond VERIFY_LIMIT, where the N^-(1 + 2 alpha) term rules."""
    case = load_case(CASES / "ground-power-main-tether.toml")
    assert case.states is not None
    tol = 1e-9
    # epsilon = 0: no smoothing bias, so the floor (estimate + round-off, ~1e-13) does not stop it.
    c = convergence_study(case.states, case.environment, epsilon=0.0, tolerances=[tol])
    assert NEAR_FLOOR * (c.reference.error_estimate + ROUNDOFF) < tol
    (answer,) = c.needed
    assert {m.kind for m in c.models.values()} == {"two-term"}
    assert answer.n_elements == answer.predicted and not answer.exact and answer.extrapolated
    assert answer.n_elements is not None and answer.n_elements > VERIFY_LIMIT
    assert (
        answer.note
        == f"beyond the sweep: two-term error model; beyond {VERIFY_LIMIT} elements: not evaluated"
    )
    # Far beyond the sweep C1 N^-2 is negligible beside C2 N^-(1 + 2 alpha), alpha = 0.14: the
    # largest over the quantities of N_K (e_K / tol)^(1 / 1.28) from the finest point N_K = 1024
    # (the local slopes there are 1.27..1.45, docs/convergence.md) is within 5 % of the answer.
    order = 1.0 + 2.0 * 0.14
    n_k = float(c.sweep.n_elements[-1])
    singular = max(n_k * (float(c.sweep.error[q][-1]) / tol) ** (1.0 / order) for q in QUANTITIES)
    assert abs(answer.n_elements / singular - 1.0) < 0.05


# --- find_elements_needed on made-up errors -----------------------------------------------------


class ClosedFormEvaluator:
    """The errors ``error(N)`` of every quantity (and 'all') and a floor ``floor(N)`` [-]."""

    def __init__(self, error: Error, floor: Error = lambda n: ROUNDOFF) -> None:
        self.error, self.floor_at = error, floor

    def errors(self, n: int) -> dict[str, float]:
        return dict.fromkeys((*QUANTITIES, "all"), self.error(n))

    def floor(self, n: int) -> float:
        return self.floor_at(n)


def _sweep(ns: list[int], error: Error, status: dict[int, str] | None = None) -> Sweep:
    """A sweep whose errors of every quantity are ``error(N)``; status 'fit' unless given."""
    e = np.array([error(k) for k in ns])
    status = status or {}
    return Sweep(
        n_elements=np.array(ns),
        values={},
        error=dict.fromkeys(QUANTITIES, e),
        smoothing_bias={},
        floor={},
        status=np.array([status.get(k, "fit") for k in ns]),
    )


def _model(quantity: str, *candidates: Error) -> ErrorModel:
    """An error model whose solver uses ``candidates`` (the first the best)."""
    model = ErrorModel(quantity, "power", (2.0,), (16, 32), "made up")
    object.__setattr__(model, "_solver", ModelSolver(model, list(candidates), 0))
    return model


def _find(
    tol: float, quantity: str, sweep: Sweep, models: dict[str, ErrorModel], ev: ClosedFormEvaluator
) -> ElementsNeeded:
    """:func:`find_elements_needed` with the closed-form evaluator and a reference estimate of 0."""
    return find_elements_needed(tol, quantity, sweep, models, cast(ErrorEvaluator, ev), 0.0)


POWERS_OF_TWO = [2**k for k in range(6)]  # 1..32


def test_an_error_back_above_the_tolerance_at_a_later_sweep_point_is_reported() -> None:
    """An error that comes back above the tolerance two sweep points on is 'exceeded again' there."""
    ns = [*POWERS_OF_TWO, 64]
    # 1/N^2, except above the tolerance 0.1 again at N = 16 (usable) and N = 64 (at the floor).
    error = lambda n: 0.5 if n in (16, 64) else 1.0 / n**2  # noqa: E731
    sweep = _sweep(ns, error, {64: "at floor"})
    answer = _find(0.1, "all", sweep, {}, ClosedFormEvaluator(error))
    # 1/N^2 <= 0.1  <=>  N >= 3.16: N = 4, the first sweep point below, stays below up to 8.
    assert (answer.n_elements, answer.exact, answer.extrapolated) == (4, True, False)
    # Beyond the next sweep point, 16 is above again; 64 is at the floor, so not counted; from 32
    # on, every usable point checked is below.
    assert (answer.exceeded_again_at, answer.stays_below_from) == (16, 32)
    assert answer.note == "evaluated: every N from 1 to 4; exceeded again at N_E = 16 (the error oscillates)"


def test_a_model_that_never_reaches_the_tolerance_gives_no_prediction_and_is_skipped() -> None:
    """A model stuck above the tolerance predicts nothing; under 'all' the others' answer is evaluated."""
    error = lambda n: 1.0 / n**2  # noqa: E731  the real error, of every quantity
    sweep = _sweep(POWERS_OF_TWO, error)  # 1/32^2 ~ 1e-3 > 1e-4: not reached in the sweep
    flat = lambda n: 0.1  # noqa: E731  a model that levels off at 0.1 (no N up to 1e12 reaches 1e-4)
    models = {q: _model(q, error) for q in ("total", "upper", "lower")} | {"moment": _model("moment", flat)}
    ev = ClosedFormEvaluator(error)
    alone = _find(1e-4, "moment", sweep, models, ev)
    assert (alone.n_elements, alone.predicted) == (None, None)
    assert alone.note == "not reached in the sweep, and no error model could be fitted"
    # 'all': the three models that reach give 1/N^2 <= 1e-4 <=> N >= 100, evaluated exactly.
    answer = _find(1e-4, "all", sweep, models, ev)
    assert _outcome(answer) == (100, 100, True, True)


def test_an_optimistic_model_whose_answer_is_under_the_growing_floor_gives_no_answer() -> None:
    """A floor that grows like N^2 can pass at the predicted N and reach the tolerance at the true one."""
    tol = 2e-6
    error = lambda n: 1.0 / n**2  # noqa: E731  true answer: N >= sqrt(5e5) = 707.1 -> 708
    optimistic = lambda n: 0.25 / n**2  # noqa: E731  predicts N >= sqrt(1.25e5) = 353.6 -> 354
    bias = lambda n: 5e-12 * n**2  # noqa: E731  a smoothing bias ~ N^2
    # Twice the floor at 354 is 1.25e-6 < tol: evaluated; the floor at 708 is 2.5e-6 >= tol.
    models = {q: _model(q, optimistic) for q in QUANTITIES}
    answer = _find(tol, "all", _sweep(POWERS_OF_TWO, error), models, ClosedFormEvaluator(error, bias))
    assert _outcome(answer) == (None, 354, False, True)
    assert answer.note == (
        "beyond the sweep: power error model; below the floor: at N_E = 708 the floor alone is 2.5e-06"
    )


def test_an_error_that_levels_off_is_evaluated_up_to_the_verify_limit_and_not_reached() -> None:
    """An error that stops falling above the tolerance is searched up to VERIFY_LIMIT and reported not reached."""
    tol = 5e-6
    # The error levels off at 1e-5 > tol (e.g. a reference off by 1e-5); the model, fitted where
    # 1/N^2 dominates, predicts 1/N^2 <= 5e-6 <=> N >= sqrt(2e5) = 447.2 -> 448.
    error = lambda n: 1.0 / n**2 + 1e-5  # noqa: E731
    models = {q: _model(q, lambda n: 1.0 / n**2) for q in QUANTITIES}
    answer = _find(tol, "all", _sweep(POWERS_OF_TWO, error), models, ClosedFormEvaluator(error))
    assert _outcome(answer) == (None, 448, False, True)
    assert (
        answer.note
        == f"beyond the sweep: power error model; not reached when evaluated up to N_E = {VERIFY_LIMIT}"
    )

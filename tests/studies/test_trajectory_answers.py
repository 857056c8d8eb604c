"""``trajectory --sweep``'s answer beyond the sweep (studies/trajectory.py ``elements_needed``)
and the cycle mean of a single instant, on made-up errors whose model is known exactly.

Oracles: errors built from ``a N^-2 + b N^-s`` with chosen ``a``, ``b``, ``s`` (the model the
function fits when a singular term of order ``s < 2`` is predicted), whose root at the
tolerance scipy's ``brentq`` finds independently; the function steps N by 1 % from the finest
point, so its answer lies between the root and 1.01 times it (plus the rounding up).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from tetherdrag_cli.studies.trajectory import cycle_mean, elements_needed


def test_errors_that_do_not_fall_give_no_answer() -> None:
    answer = elements_needed([1, 2, 4], [0.1, 0.1, 0.1], 1e-3)
    assert answer.n_elements is None and answer.extrapolated
    assert answer.note == "not reached in the sweep, and the errors do not fall"
    assert elements_needed([4], [0.1], 1e-3).n_elements is None  # one point: no slope


@pytest.mark.parametrize(("a", "b", "s"), [(1.0, 0.5, 1.5), (0.2, 2.0, 1.0)])
def test_a_singular_term_is_fitted_beyond_the_sweep(a: float, b: float, s: float) -> None:
    ns = np.array([4.0, 8.0, 16.0])
    errors = a * ns**-2.0 + b * ns**-s
    tol = 1e-4
    answer = elements_needed(ns.astype(int).tolist(), errors.tolist(), tol, order=s, singular=s)
    root = brentq(lambda n: a * n**-2.0 + b * n**-s - tol, 16.0, 1e12, xtol=1e-9, rtol=1e-14)
    assert answer.extrapolated and answer.predicted == answer.n_elements
    assert root <= answer.n_elements <= 1.01 * root + 1
    assert answer.note == f"a N^-2 + b N^-{s:.3g}"


def test_the_cycle_mean_of_one_instant_is_its_value() -> None:
    # No interval to average over: the value itself (the trapezoid rule needs two instants).
    assert cycle_mean(np.array([7.5]), np.array([3.0])) == 7.5
    # Two instants: the trapezoid mean, (1 + 3) / 2.
    assert cycle_mean(np.array([1.0, 3.0]), np.array([0.0, 2.0])) == 2.0

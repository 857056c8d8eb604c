"""The shape study (`tetherdrag shape`): the tension sweep and the thresholds of each tolerance.

The thresholds are checked by what they promise, not against a finer sweep of the same solver:
on closed-form error curves (where the threshold is known exactly), and on the solver's own
shapes by their bracket (the error exceeds the tolerance at the bracket's lower end and is within
it at the upper end, 1 % apart) and by the issue's independent measurements of the shipped case.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from conftest import CASES

from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics import flexible
from tetherdrag_cli.studies.flexible import (
    ABOVE,
    NOWHERE,
    TENSION_PRECISION,
    UNRESOLVED,
    WHOLE_RANGE,
    chord_plane,
    find_thresholds,
    shape_study,
)

CASE = CASES / "flexible-main-tether.toml"
#: The issue's measurements with an independent shooting solver (issue 22; the physics notes,
#: "The flexible tether") of the configuration the shipped case holds (8 m/s at 10 m): the upper
#: node's straight-segment error is 0.59 % of |D| at 3 kN (sag 6.0 m) and 2.4 % at 800 N (sag
#: 24.6 m), given to two digits.
#: Each as (error, half a unit of its last digit, sag [m]).
MEASURED = {3000.0: (0.0059, 0.5e-4, 6.0), 800.0: (0.024, 0.5e-3, 24.6)}


def _curve(a: float) -> Any:
    return lambda t: a / np.asarray(t, dtype=float)


# ----------------------------------------------------------- thresholds on closed-form curves


@pytest.mark.parametrize("tolerance", [1e-2, 3.3e-3, 1.7e-1])
def test_a_falling_error_gives_the_tension_where_it_meets_the_tolerance(tolerance: float) -> None:
    """error = a / T: within tol exactly above T* = a / tol; the bracket holds T* and is 1 % wide."""
    tensions = np.geomspace(100.0, 1e4, 25)
    error = _curve(26.0)
    (th,), calls = find_thresholds(tensions, error(tensions), [tolerance], error)
    exact = 26.0 / tolerance
    assert th.status == ABOVE and th.refined and th.crossings == 1
    low, high = th.bracket
    assert low < exact <= high and th.tension == high
    assert high / low <= 1.0 + TENSION_PRECISION
    assert th.errors[0] > tolerance >= th.errors[1]
    # bisection in log T from a grid step of 10^(2/24): ceil(log2(log(1.212) / log(1.01))) = 5 steps
    assert calls == 5


def test_every_tolerance_is_refined_in_the_same_calls() -> None:
    tensions = np.geomspace(100.0, 1e4, 25)
    error = _curve(26.0)
    seen: list[int] = []

    def counting(t: Any) -> Any:
        seen.append(len(t))
        return error(t)

    thresholds, calls = find_thresholds(tensions, error(tensions), [1e-2, 2e-2, 5e-2], counting)
    assert [th.status for th in thresholds] == [ABOVE] * 3
    assert calls == len(seen) == 5 and seen[0] == 3  # one call a step for all three brackets
    for th, tol in zip(thresholds, [1e-2, 2e-2, 5e-2], strict=True):
        assert th.bracket[0] < 26.0 / tol <= th.bracket[1]


def test_the_whole_range_nowhere_and_unresolved() -> None:
    tensions = np.geomspace(100.0, 1e4, 9)
    error = _curve(26.0)  # 0.26 at 100 N, 2.6e-3 at 10 kN
    whole, nowhere = find_thresholds(tensions, error(tensions), [0.5, 1e-3], error)[0]
    assert whole.status == WHOLE_RANGE and math.isnan(whole.tension)
    assert nowhere.status == NOWHERE and math.isnan(nowhere.tension)
    (none,), calls = find_thresholds(tensions, np.full(9, np.nan), [1e-2], error)
    assert none.status == UNRESOLVED and calls == 0


def test_a_tension_that_did_not_converge_is_never_a_bracket_end() -> None:
    """Shapes between 2 and 3 kN fail: the grid bracket skips them, bisection stops at them."""
    tensions = np.geomspace(100.0, 1e4, 25)

    def error(t: Any) -> Any:
        t = np.asarray(t, dtype=float)
        return np.where((t > 2000.0) & (t < 3000.0), np.nan, 26.0 / t)

    (th,), _ = find_thresholds(tensions, error(tensions), [1e-2], error)
    low, high = th.bracket
    assert th.status == ABOVE and not th.refined  # 2600 N lies in the gap
    assert not (2000.0 < low < 3000.0) and not (2000.0 < high < 3000.0)
    assert 26.0 / low > 1e-2 >= 26.0 / high  # still a bracket, of converged ends


def test_a_non_monotone_error_gives_the_highest_crossing() -> None:
    """A bump above the tolerance at high tension: within it only above the bump's far side."""
    tensions = np.geomspace(100.0, 1e4, 41)

    def error(t: Any) -> Any:
        t = np.asarray(t, dtype=float)
        return 26.0 / t + 0.05 * np.exp(-(np.log(t / 5000.0) ** 2) / 0.02)

    (th,), _ = find_thresholds(tensions, error(tensions), [1e-2], error)
    assert th.status == ABOVE and th.crossings == 3 and th.tension > 5000.0
    low, high = th.bracket
    assert error(low) > 1e-2 >= error(high) and np.all(error(np.geomspace(high, 1e4, 200)) <= 1e-2)


# ----------------------------------------------------------- the study on the shipped case


@pytest.fixture(scope="module")
def measured_case() -> Any:
    """The configuration the issue measured: the shipped case."""
    case = load_case(CASE)
    assert case.environment.wind.speed == 8.0
    return case


@pytest.fixture(scope="module")
def swept(measured_case: Any) -> Any:
    # from 600 N: below about 480 N no shape holds (the drag grows as the tether bellies)
    return shape_study(measured_case, sweep=(600.0, 10000.0), points=6, tolerances=(1e-2, 5e-3, 1e-1))


@pytest.mark.parametrize("tension", sorted(MEASURED))
def test_the_shape_is_the_issue_measurement(measured_case: Any, tension: float) -> None:
    """The upper node's straight-segment error to the two digits the issue gives; the sag to 5 %:
    the issue does not define its sag, and its values lie 1 to 2.5 % below the largest distance
    from the chord (which the catenary tests of tests/physics hold to 1e-9)."""
    shape = shape_study(measured_case, tension=tension).shape
    error, digit, sag = MEASURED[tension]
    assert bool(shape.converged[0])
    assert float(shape.straight_error_upper[0]) == pytest.approx(error, abs=digit)
    assert float(shape.sag[0]) == pytest.approx(sag, rel=0.05)


def test_the_taut_limit_the_error_falls_with_the_tension(swept: Any) -> None:
    """The straight segment is the flexible tether's limit of infinite tension: its error falls
    monotonically, and at high tension like 1 / T (the sag's first-order term, sag ~ q L^2 / 8T)."""
    sweep = swept.sweep
    assert sweep.converged.all()
    for node in ("upper", "lower"):
        error = getattr(sweep, f"error_{node}")
        assert np.all(np.diff(error) < 0.0), (node, error)
    high = shape_study(load_case(CASE), sweep=(4e4, 8e4), points=2, tolerances=()).sweep
    ratio = high.error_upper[1] / high.error_upper[0]
    assert ratio == pytest.approx(0.5, abs=0.05)


def test_each_threshold_brackets_its_tolerance_to_one_percent(swept: Any, measured_case: Any) -> None:
    """At the answer the error is within the tolerance, 1 % below it exceeds it: both checked by
    solving the shapes there again."""
    case = measured_case
    sweep = swept.sweep
    (t1, t2, t3) = sweep.thresholds
    assert t3.status == WHOLE_RANGE  # 1e-1: the error at 600 N (3.8 %) is below it
    for th in (t1, t2):
        assert th.status == ABOVE and th.refined
        low, high = th.bracket
        assert high / low <= 1.0 + TENSION_PRECISION
        states = case.states.take(np.zeros(2, dtype=int))
        again = flexible.solve_shapes(
            states, case.environment, case.tether, case.epsilon, tension=[low, high]
        )
        assert again.converged.all()
        assert again.straight_error[0] > th.tolerance >= again.straight_error[1]
    # the answer for 1e-2 lies between the issue's measurements: 2.4 % at 800 N, 0.59 % at 3 kN
    assert 800.0 < t1.tension < 3000.0
    assert t1.tension < t2.tension  # a tighter tolerance needs a higher tension


def test_the_sweep_is_one_vectorised_call(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Any] = []
    real = flexible.solve_shapes

    def spy(states: Any, *args: Any, **kwargs: Any) -> Any:
        calls.append((len(states), np.atleast_1d(kwargs.get("tension")).size))
        return real(states, *args, **kwargs)

    monkeypatch.setattr(flexible, "solve_shapes", spy)
    study = shape_study(load_case(CASE), sweep=(600.0, 10000.0), points=7, tolerances=(1e-2,))
    assert calls[0][0] == 1 and calls[1] == (7, 7)  # the case's shape, then the whole sweep at once
    assert len(calls) == 2 + study.sweep.solver_calls and all(c == (1, 1) for c in calls[2:])


def test_tensions_that_did_not_converge_are_not_results(monkeypatch: pytest.MonkeyPatch) -> None:
    """A solver failing below 1 kN: those tensions are NaN in the sweep, and no bracket uses them."""
    real = flexible.solve_shapes

    def failing_below(states: Any, *args: Any, tension: Any = None, **kwargs: Any) -> Any:
        result = real(states, *args, tension=tension, **kwargs)
        if tension is None:
            return result
        bad = np.broadcast_to(np.asarray(tension, dtype=float), (len(states),)) < 1000.0
        return _not_converged(result, bad)

    monkeypatch.setattr(flexible, "solve_shapes", failing_below)
    study = shape_study(load_case(CASE), sweep=(600.0, 10000.0), points=5, tolerances=(1e-2, 1e-1))
    sweep = study.sweep
    assert list(sweep.converged) == list(sweep.tensions >= 1000.0)
    assert np.isnan(sweep.error_upper[~sweep.converged]).all()
    t1, t2 = sweep.thresholds
    assert t1.status == ABOVE and t1.bracket[0] >= 1000.0
    assert t2.status == WHOLE_RANGE  # over the converged tensions: 1e-1 is never exceeded there


def _not_converged(result: flexible.FlexibleResult, bad: Any) -> flexible.FlexibleResult:
    """``result`` with the states ``bad`` marked as not converged (NaN results), as the solver does."""
    from dataclasses import fields, replace

    changes: dict[str, Any] = {}
    for f in fields(result):
        value = getattr(result, f.name)
        if f.name in ("converged",):
            changes[f.name] = value & ~bad
        elif f.name == "reason":
            changes[f.name] = tuple("test: failed" if b else r for r, b in zip(value, bad, strict=True))
        elif (
            isinstance(value, np.ndarray)
            and value.dtype.kind == "f"
            and f.name
            not in (
                "straight_upper",
                "straight_lower",
                "drag_scale",
                "arc",
            )
        ):
            value = value.copy()
            value[bad] = np.nan
            changes[f.name] = value
    return replace(result, **changes)


def test_the_chord_plane_holds_the_largest_sag(swept: Any) -> None:
    """The plane's normal points to the largest distance from the chord, which is the sag; the
    coordinates rebuild the positions."""
    shape, states = swept.shape, swept.states
    plane = chord_plane(states, shape)
    # the sag is the shape's largest distance, the samples' largest is at most it (to their spacing)
    largest = float(np.max(np.hypot(plane["normal"], plane["out"])))
    assert float(np.max(plane["normal"])) == pytest.approx(largest, rel=1e-12)
    assert 0.999 * float(shape.sag[0]) <= largest <= float(shape.sag[0]) * (1 + 1e-12)
    assert plane["along"][0] == pytest.approx(0.0, abs=1e-9)
    assert plane["along"][-1] == pytest.approx(float(states.length[0]), rel=1e-9)
    rebuilt = (
        states.lower_position[0]
        + plane["along"][:, None] * plane["c"]
        + plane["normal"][:, None] * plane["n"]
        + plane["out"][:, None] * plane["b"]
    )
    assert np.allclose(rebuilt, shape.positions[0], atol=1e-9 * float(states.length[0]))


def test_a_case_without_tether_is_refused(tmp_path: Any) -> None:
    from tetherdrag_cli.errors import InputError

    text = CASE.read_text().split("[tether]")[0]
    path = tmp_path / "no-tether.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=r"no-tether.toml: \[tether\]: missing"):
        shape_study(load_case(path))

"""The straight segment's floor in ``convergence`` and the flexible tether in ``validate``.

The floors are the definitions of docs/convergence.md ("The straight segment's floor"), computed
here from the :class:`FlexibleResult`'s fields with a projection of this file's own; planted
offsets give them in closed form. ``elements useful`` is checked against the sweep's own errors
(a sweep of every N_E, so that the answer and the N_E below it are both sweep points).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import CASES, run, write
from flexible_standin import PLANTED_LOWER, PLANTED_UPPER, not_converged, planted_shapes

import tetherdrag_cli.api as api
import tetherdrag_cli.studies.convergence as convergence_module
import tetherdrag_cli.studies.validation as validation_module
from tetherdrag_cli.figures.convergence import convergence_figure
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.models import QUANTITIES
from tetherdrag_cli.studies.convergence import convergence_case
from tetherdrag_cli.studies.straight_floor import FLOOR_QUANTITIES

CASE = CASES / "flexible-main-tether.toml"
#: Every N_E from 1 to 48: the answers and their neighbours below are sweep points.
EVERY_N = tuple(range(1, 49))
MODULES = (api, convergence_module, validation_module)


_STUDY: dict[str, object] = {}


@pytest.fixture
def study() -> object:
    """The study of the shipped case over every N_E to 48 (computed once)."""
    if "c" not in _STUDY:
        _STUDY["c"] = convergence_case(load_case(str(CASE)), EVERY_N, tolerances=(1e-1, 1e-4))
    return _STUDY["c"]


def _unconverged(monkeypatch: pytest.MonkeyPatch, reason: str) -> None:
    for module in MODULES:
        solve = module.solve_shapes
        monkeypatch.setattr(
            module, "solve_shapes", lambda *a, _s=solve, **k: not_converged(_s(*a, **k), reason)
        )


def _normal(v: np.ndarray, chord: np.ndarray) -> np.ndarray:
    c = chord / math.sqrt(float(chord @ chord))
    return v - (v @ c) * c


def test_floors_are_the_straight_segment_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    case = load_case(str(CASE))
    c = convergence_case(case, (1, 2, 4, 8))
    assert c.straight is not None and c.straight.converged
    shape, floor = c.straight.shape, c.straight.floor
    assert floor["upper"] == float(shape.straight_error_upper[0])
    assert floor["lower"] == float(shape.straight_error_lower[0])
    chord = np.array([259.8076211353316, 0.0, 150.0])  # the case file's upper node; the lower at 0
    d_upper = shape.upper[0] - shape.straight_upper[0]
    d_lower = shape.lower[0] - shape.straight_lower[0]
    scale = float(shape.drag_scale[0])
    total = np.linalg.norm(_normal(d_upper + d_lower, chord)) / scale
    moment = np.linalg.norm(_normal(d_upper - d_lower, chord)) / (2.0 * scale)
    assert floor["total"] == pytest.approx(total, rel=1e-12)
    assert floor["moment"] == pytest.approx(moment, rel=1e-12)
    assert floor["all"] == max(floor[q] for q in QUANTITIES)
    # Planted chord-normal offsets, orthogonal to each other, plus along-chord parts that no
    # straight-segment error may see: the floors in closed form.
    monkeypatch.setattr(convergence_module, "solve_shapes", planted_shapes)
    planted = convergence_case(case, (1, 2, 4, 8)).straight
    assert planted is not None
    expected = {
        "upper": PLANTED_UPPER,
        "lower": PLANTED_LOWER,
        "total": math.hypot(PLANTED_UPPER, PLANTED_LOWER),
        "moment": math.hypot(PLANTED_UPPER, PLANTED_LOWER) / 2.0,
    }
    for q, value in expected.items():
        assert planted.floor[q] == pytest.approx(value, rel=1e-12), q


def test_elements_useful_bracket_the_floor_in_the_sweep(study: object) -> None:
    c = study
    assert c.straight is not None
    n = list(c.sweep.n_elements)
    errors = {q: c.sweep.error[q] for q in QUANTITIES}
    errors["all"] = np.max(np.stack([errors[q] for q in QUANTITIES]), axis=0)
    for q in FLOOR_QUANTITIES:
        useful, floor = c.straight.elements_useful(q), c.straight.floor[q]
        assert useful is not None and 1 < useful <= EVERY_N[-1], (q, useful, floor)
        k = n.index(useful)
        assert errors[q][k] <= floor < errors[q][k - 1], q  # below at N_E useful, above at one less


def test_a_tolerance_below_the_floor_is_answered_with_the_note(tmp_path: Path) -> None:
    result = run("convergence", str(CASE), "--sweep", "1..64", "-t", "1e-1", "-t", "1e-4", "--json")
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert set(out["straight_floor"]) == set(out["elements_useful"]) == set(FLOOR_QUANTITIES)
    floor, useful = out["straight_floor"]["all"], out["elements_useful"]["all"]
    assert 1e-4 < floor < 1e-1 and out["flexible"]["converged"] is True
    tight, loose = out["elements_needed"]["1e-4"], out["elements_needed"]["1e-1"]
    assert tight["below_straight_floor"] is True and loose["below_straight_floor"] is False
    line = (
        f"1e-4 needs N_E = {tight['n_elements']}, but the straight segment is {floor:.2e} off the "
        f"flexible tether: N_E past {useful} buys nothing"
    )
    assert tight["straight_note"] == line and loose["straight_note"] is None
    assert useful < tight["n_elements"]
    table = run("convergence", str(CASE), "--sweep", "1..64", "-t", "1e-1", "-t", "1e-4")
    words = " ".join(table.stdout.split())
    assert line in words and "1e-1 needs" not in words
    assert "the straight segment against the flexible tether" in words
    # Without [tether]: none of it.
    text = CASE.read_text()
    plain = write(tmp_path, text[: text.index("[tether]")])
    out = json.loads(run("convergence", plain, "--sweep", "1..64", "-t", "1e-4", "--json").stdout)
    assert not {"straight_floor", "elements_useful", "flexible"} & set(out)
    assert "below_straight_floor" not in out["elements_needed"]["1e-4"]


def test_the_figure_draws_the_floor_lines(study: object, tmp_path: Path) -> None:
    c = study
    assert c.straight is not None
    fig = convergence_figure([("flexible", c)])
    lines = {str(line.get_gid()): line for line in fig.axes[0].get_lines()}
    for q in QUANTITIES:
        line = lines[f"floor:straight:{q}"]
        assert list(line.get_ydata()) == [c.straight.floor[q]] * 2  # horizontal, at the floor
    labels = [t.get_text() for ax in fig.axes for leg in _legends(ax) for t in leg.get_texts()]
    assert any(t.startswith("straight segment: N_E past") for t in labels)
    text = CASE.read_text()
    plain = convergence_case(load_case(write(tmp_path, text[: text.index("[tether]")])), (1, 2, 4, 8))
    fig = convergence_figure([("straight", plain)])
    assert not any(str(line.get_gid()).startswith("floor:straight") for line in fig.axes[0].get_lines())
    labels = [t.get_text() for ax in fig.axes for leg in _legends(ax) for t in leg.get_texts()]
    assert not any("straight segment" in t for t in labels)


def _legends(ax: object) -> list[object]:
    from matplotlib.legend import Legend

    return [a for a in ax.get_children() if isinstance(a, Legend)]  # type: ignore[attr-defined]


def test_convergence_on_a_shape_that_does_not_converge(monkeypatch: pytest.MonkeyPatch) -> None:
    reason = "the shooting did not close after 60 iterations"
    _unconverged(monkeypatch, reason)
    result = run("convergence", str(CASE), "--sweep", "1..8", "-t", "1e-4", "--json")
    assert result.exit_code == 0
    assert f"warning: {CASE}: the flexible tether's shape did not converge ({reason})" in result.stderr
    out = json.loads(result.stdout)
    assert out["flexible"]["converged"] is False and out["flexible"]["reason"] == reason
    assert all(v is None for v in out["straight_floor"].values())
    assert all(v is None for v in out["elements_useful"].values())
    assert out["elements_needed"]["1e-4"]["below_straight_floor"] is False
    table = run("convergence", str(CASE), "--sweep", "1..8", "-t", "1e-4")
    words = " ".join(table.stdout.split())
    assert "flexible tether: the shape did not converge" in words and "N_E past" not in words
    assert run("convergence", str(CASE), "--sweep", "1..8", "--strict").exit_code == 2


def test_validate_fails_a_shape_that_does_not_converge(monkeypatch: pytest.MonkeyPatch) -> None:
    good = json.loads(run("validate", str(CASE), "--json").stdout)
    (flexible,) = [t for t in good["results"][0]["tests"] if t["name"] == "flexible"]
    assert good["exit_code"] == 0 and flexible["status"] == "passed"
    assert "straight-segment error: upper" in flexible["message"]
    reason = "the shooting did not close after 60 iterations"
    _unconverged(monkeypatch, reason)
    result = run("validate", str(CASE))
    assert result.exit_code == 1
    assert f"FAILED {CASE} flexible: the flexible tether's shape did not converge: {reason}" in result.stdout


def test_validate_straight_tolerance(tmp_path: Path) -> None:
    shape = api.flexible_shape(load_case(str(CASE)))
    worst = max(float(shape.straight_error_upper[0]), float(shape.straight_error_lower[0]))
    text = CASE.read_text()
    for factor, code in ((1.01, 0), (0.99, 1)):
        path = write(tmp_path, text + f"\n[validate]\nstraight = {worst * factor!r}\n", f"s{code}.toml")
        out = json.loads(run("validate", path, "--json").stdout)
        (test,) = [t for t in out["results"][0]["tests"] if t["name"] == "tolerance[straight]"]
        assert out["exit_code"] == code and test["value"] == pytest.approx(worst, rel=1e-15)
    plain = write(tmp_path, text[: text.index("[tether]")] + "[validate]\nstraight = 0.01\n", "plain.toml")
    result = run("validate", plain)
    assert result.exit_code == 2
    assert f"{plain}: [validate] straight: needs a [tether] table" in result.stderr


def test_validate_errors_both_checks_when_the_solver_refuses(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from tetherdrag_cli.errors import InputError

    def refuse(*args: object, **kwargs: object) -> None:
        raise InputError(str(CASE), "[tether] angular_velocity", "disagrees with the node velocities")

    monkeypatch.setattr(validation_module, "solve_shapes", refuse)
    path = write(tmp_path, CASE.read_text() + "\n[validate]\nstraight = 0.01\n")
    out = json.loads(run("validate", path, "--json").stdout)
    tests = {t["name"]: t for t in out["results"][0]["tests"]}
    assert out["exit_code"] == 2
    assert tests["flexible"]["status"] == "error" and tests["flexible"]["error_type"] == "InputError"
    assert "[tether] angular_velocity: disagrees" in tests["flexible"]["message"]
    assert tests["tolerance[straight]"]["status"] == "error"


def test_no_drag_no_floor(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A shape whose straight reference has no drag (|D_ref| = 0): its straight-segment errors are
    NaN (the FlexibleResult's contract), so the floors, the elements useful and [validate]
    straight are undefined, and said to be."""

    def no_drag(*args: object, **kwargs: object) -> object:
        shape = solve(*args, **kwargs)
        nan = np.full(1, np.nan)
        return replace(
            shape, drag_scale=np.zeros(1), straight_error_upper=nan, straight_error_lower=nan, estimate=nan
        )

    solve = convergence_module.solve_shapes
    for module in (convergence_module, validation_module):
        monkeypatch.setattr(module, "solve_shapes", no_drag)
    path = write(tmp_path, CASE.read_text() + "\n[validate]\nstraight = 0.01\n")
    c = convergence_case(load_case(path), (1, 2, 4))
    assert c.straight is not None and all(math.isnan(c.straight.floor[q]) for q in FLOOR_QUANTITIES)
    assert all(c.straight.elements_useful(q) is None for q in FLOOR_QUANTITIES)
    out = json.loads(run("validate", path, "--json").stdout)
    tests = {t["name"]: t for t in out["results"][0]["tests"]}
    assert tests["tolerance[straight]"]["status"] == "failed" and out["exit_code"] == 1
    assert "undefined (|D_ref| = 0)" in tests["tolerance[straight]"]["message"]


def test_the_catenary_has_no_floor(tmp_path: Path) -> None:
    """The shipped case in still air with its nodes at rest: a catenary, solved, with no drag."""
    text = CASE.read_text().replace("velocity = [0.0, 40.0, 0.0]", "velocity = [0.0, 0.0, 0.0]")
    text = re.sub(r"^speed = .*$", "speed = 0.0", text, flags=re.MULTILINE)
    assert "speed = 0.0" in text
    c = convergence_case(load_case(write(tmp_path, text)), (1, 2, 4))
    assert c.straight is not None and c.straight.converged
    assert all(math.isnan(c.straight.floor[q]) for q in FLOOR_QUANTITIES)

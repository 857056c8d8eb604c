"""`tetherdrag shape`: what the command line adds to the shape study (answer line, tables, JSON,
the figure, exit codes, messages). The numbers are the library's (tests/studies/test_shape_sweep.py)."""

from __future__ import annotations

import json
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import CASES, run

from tetherdrag_cli.api import flexible_shape
from tetherdrag_cli.commands.flexible_block import flexible_json
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics import flexible

CASE = str(CASES / "flexible-main-tether.toml")


def one_line_error(result: Any, *parts: str) -> str:
    """Exit code 2, one line on stderr holding every part, nothing on stdout, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    assert "Traceback" not in result.output and result.stdout == ""
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


def test_the_answer_comes_first_in_one_line_then_the_tables() -> None:
    result = run("shape", CASE)
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    shape = flexible_shape(load_case(CASE))
    upper, lower = float(shape.straight_error_upper[0]), float(shape.straight_error_lower[0])
    node = "upper" if upper >= lower else "lower"
    worst = max(upper, lower)
    assert lines[0].startswith(f"{node} node: the straight segment is {100 * worst:.2g} % of |D| off")
    assert f"sag {float(shape.sag[0]):.2g} m" in lines[0] and "L_t = " in lines[0]
    text = result.stdout
    for label in (
        "length L_t",
        "sag (largest distance from the chord)",
        "straight-segment error, upper node",
    ):
        assert label in text
    assert "node forces [N]" in text and "flexible" in text and "straight" in text
    # the node forces shown are the library's, to the digits shown
    for value in (*shape.upper[0], *shape.straight_lower[0]):
        assert f"{float(value) + 0.0:.5g}" in text
    assert result.stderr == ""


def test_a_sweep_answers_each_tolerance_in_a_line() -> None:
    result = run("shape", CASE, "--tension", "600..1e4", "--points", "4", "-t", "1e-2", "-t", "1e-9")
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[1].startswith("the straight segment is within 1e-2 above ")
    assert lines[1].endswith("kN (exceeding it at " + lines[1].split("exceeding it at ")[1])
    assert lines[2].startswith("the straight segment is not within 1e-9 above any tension of 600 N..10 kN")
    assert "straight-segment error against the tension" in result.stdout


def test_the_json_holds_the_flexible_block_the_sweep_and_the_answers() -> None:
    result = run("shape", CASE, "--tension", "600..1e4", "--points", "5", "--json", "-t", "1e-2,0.5")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    case = load_case(CASE)
    shape = flexible_shape(case)
    assert doc["case"] == case.name and doc["path"] == CASE and doc["given"] == "tension"
    assert doc["flexible"] == json.loads(json.dumps(flexible_json(shape)))
    assert np.allclose(doc["straight"]["upper"], shape.straight_upper[0])
    assert doc["answer"].startswith(("upper node: ", "lower node: "))
    sweep = doc["sweep"]
    assert np.allclose(sweep["tensions"], np.geomspace(600.0, 1e4, 5))
    assert set(sweep["straight_error"]) == {"upper", "lower"} and len(sweep["converged"]) == 5
    first, second = sweep["thresholds"]
    assert first["tolerance"] == 1e-2 and first["status"] == "above"
    assert first["tension"] == first["bracket"][1] and first["errors"][0] > 1e-2 >= first["errors"][1]
    assert first["answer"].startswith("the straight segment is within 1e-2 above")
    assert second["status"] == "whole range" and second["tension"] is None
    assert doc["warnings"] == []


def test_several_cases_give_a_list_and_without_a_sweep_null() -> None:
    result = run("shape", CASE, CASE, "--json")
    assert result.exit_code == 0, result.stderr
    docs = json.loads(result.stdout)
    assert isinstance(docs, list) and len(docs) == 2 and docs[0]["sweep"] is None


def test_a_single_tension_replaces_the_case_one() -> None:
    result = run("shape", CASE, "--tension", "800", "--json")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["flexible"]["tension_upper"] == pytest.approx(800.0, rel=1e-9)
    table = run("shape", CASE, "--tension", "800")
    assert "the flexible tether, at 800 N (--tension)" in table.stdout


def test_the_plot_is_written_and_announced(tmp_path: Path) -> None:
    out = tmp_path / "fig" / "shape.png"
    result = run(
        "shape", CASE, "--tension", "600..1e4", "--points", "3", "--plot", str(out), "--plot-width", "3.5"
    )
    assert result.exit_code == 0, result.stderr
    assert result.stderr.strip() == f"wrote {out}"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_figure_draws_what_its_legend_names() -> None:
    from tetherdrag_cli.figures.shape import shape_figure
    from tetherdrag_cli.studies.flexible import shape_study

    case = load_case(CASE)
    study = shape_study(case, sweep=(600.0, 1e4), points=5, tolerances=(1e-2,))
    fig = shape_figure(case, study, width=7.0)
    shape_ax, _, sweep_ax, _ = fig.axes
    gids = {str(a.get_gid()) for a in shape_ax.get_children()}
    assert {"shape", "chord"} <= gids
    assert {f"force:{k}:{n}" for k in ("flexible", "straight") for n in ("upper", "lower")} <= gids
    sweep_gids = {str(line.get_gid()) for line in sweep_ax.get_lines()}
    assert {"error:upper", "error:lower", "tolerance:0.01", "threshold:0.01", "case-tension"} <= sweep_gids
    (star,) = [line for line in sweep_ax.get_lines() if line.get_gid() == "threshold:0.01"]
    assert star.get_xdata()[0] == study.sweep.thresholds[0].tension
    # the shape drawn is the solver's: its largest distance from the chord is the sag
    (line,) = [line for line in shape_ax.get_lines() if line.get_gid() == "shape"]
    assert max(line.get_ydata()) == pytest.approx(float(study.shape.sag[0]), rel=1e-3)  # sampled
    assert "Not drawn: the parts out of this plane" in shape_ax.get_title(loc="left").replace("\n", " ")


def test_a_case_without_tether_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "plain.toml"
    path.write_text(Path(CASE).read_text().split("[tether]")[0])
    one_line_error(run("shape", str(path)), str(path), "[tether]", "missing")


@pytest.mark.parametrize(
    ("value", "part"),
    [
        ("abc", "is not a tension"),
        ("0", "must be > 0"),
        ("-5", "must be > 0"),
        ("nan", "must be > 0"),
        ("1e400", "must be > 0"),
        ("10..5", "LOW must be below HIGH"),
        ("5..5", "LOW must be below HIGH"),
        ("1..2..3", "is not a tension"),
        ("..100", "is not a tension"),
    ],
)
def test_a_bad_tension_is_one_line(value: str, part: str) -> None:
    one_line_error(run("shape", CASE, "--tension", value), "--tension", part)


@pytest.mark.parametrize(
    ("args", "part"),
    [
        (["-t", "1e-2"], "--tolerance: only with a sweep"),
        (["--points", "5"], "--points: only with a sweep"),
        (["--tension", "1..10", "-t", "0"], "--tolerance"),
        (["--tension", "1..10", "--points", "1"], "--points"),
        ([CASE, "--plot", "two.png"], "--plot: the figure shows one case, got 2"),
        (["--plot", "shape.txt"], "unknown plot format"),
    ],
)
def test_bad_options_are_one_line(
    args: list[str], part: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    one_line_error(run("shape", CASE, *args), part)
    assert list(tmp_path.iterdir()) == []


def _failing(monkeypatch: pytest.MonkeyPatch, below: float) -> None:
    """The package's solver, with every state of a tension below ``below`` [N] (and the case's
    own shape, when ``below`` is infinite) marked as not converged, as the solver marks one."""
    real = flexible.solve_shapes

    def solve(states: Any, *args: Any, tension: Any = None, **kwargs: Any) -> Any:
        result = real(states, *args, tension=tension, **kwargs)
        given = np.broadcast_to(
            np.asarray(np.inf if tension is None else tension, dtype=float), (len(states),)
        )
        bad = given < below if np.isfinite(below) else np.ones(len(states), dtype=bool)
        changes: dict[str, Any] = {"converged": result.converged & ~bad}
        changes["reason"] = tuple(
            "test: did not close" if b else r for r, b in zip(result.reason, bad, strict=True)
        )
        for f in fields(result):
            value = getattr(result, f.name)
            keep = ("straight_upper", "straight_lower", "drag_scale", "arc")
            if isinstance(value, np.ndarray) and value.dtype.kind == "f" and f.name not in keep:
                value = value.copy()
                value[bad] = np.nan
                changes[f.name] = value
        return replace(result, **changes)

    monkeypatch.setattr(flexible, "solve_shapes", solve)


def test_a_shape_that_did_not_converge_is_a_warning_no_numbers_exit_1(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _failing(monkeypatch, np.inf)
    result = run("shape", CASE)
    assert result.exit_code == 1, result.stderr
    assert result.stderr.strip() == (
        f"warning: {CASE}: the flexible shape did not converge (test: did not close): no result"
    )
    assert result.stdout.startswith("no result: the flexible shape did not converge")
    assert "node forces" not in result.stdout
    assert not any(ch.isdigit() for ch in result.stdout)  # no number is shown as a result
    doc = json.loads(run("shape", CASE, "--json").stdout)
    assert doc["flexible"]["converged"] is False and doc["flexible"]["sag"] is None
    assert doc["straight"]["upper"] == [None, None, None]


def test_sweep_tensions_that_did_not_converge_are_said_and_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    """Shapes below 1 kN fail: said on stderr (with the solver's reason), null in the JSON, no
    number in the table; every answer is still given from the others, so the exit code is 0."""
    _failing(monkeypatch, 1000.0)
    result = run("shape", CASE, "--tension", "600..1e4", "--points", "5", "--json", "-t", "1e-2,0.5")
    assert result.exit_code == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines == [
        f"warning: {CASE}: 1 of 5 tensions of the sweep did not converge (600 N): not used "
        "(at 600 N: test: did not close)"
    ]
    doc = json.loads(result.stdout)
    sweep = doc["sweep"]
    assert sweep["converged"] == [False, True, True, True, True]
    assert sweep["straight_error"]["upper"][0] is None and sweep["sag"][0] is None
    first, second = sweep["thresholds"]
    assert first["status"] == "above" and first["bracket"][0] >= 1000.0  # never a failed tension
    assert second["status"] == "whole range"
    assert second["answer"] == (
        "the straight segment is within 5e-1 at every tension of 600 N..10 kN with a shape "
        "(1.21 kN..10 kN; 1 did not converge)"
    )
    assert doc["warnings"] == lines[0].split(": ", 2)[2:]
    table = run("shape", CASE, "--tension", "600..1e4", "--points", "5").stdout
    assert table.count("did not converge") == 1  # its row; the answers of 1e-2 and 1e-3 need it not


def test_no_answer_at_all_is_exit_1(monkeypatch: pytest.MonkeyPatch) -> None:
    """No tension of the sweep has a shape: the tolerances have no answer, exit code 1."""
    _failing(monkeypatch, 1e9)
    result = run("shape", CASE, "--tension", "600..1e4", "--points", "3", "-t", "1e-2")
    assert result.exit_code == 1
    assert "within 1e-2: no answer (no tension of the sweep converged)" in result.stdout.splitlines()[1]


def test_strict_makes_a_warning_exit_2_with_the_output_complete(tmp_path: Path) -> None:
    text = Path(CASE).read_text().replace("cd = 1.0", "cd = 0.25")  # below 0.3: implausible for a cylinder
    path = tmp_path / "low-cd.toml"
    path.write_text(text)
    plain = run("shape", str(path))
    assert plain.exit_code == 0 and plain.stderr.startswith(f"warning: {path}: C_D 0.25")
    strict = run("shape", str(path), "--strict")
    assert strict.exit_code == 2 and strict.stdout == plain.stdout
    assert "--strict: 1 warning(s)" in strict.stderr

"""`tetherdrag trajectory` on the real awebox export and on synthetic multi-kite exports."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CASES, ROOT
from input_files import dual_kite, write_export
from numpy.testing import assert_allclose

from tetherdrag_cli.cli import cli
from tetherdrag_cli.io.awebox_csv import read_awebox_csv
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.models import QUANTITIES, evaluate_states
from tetherdrag_cli.studies.trajectory import analyse_trajectory, cycle_mean, elements_needed

DATA = ROOT / "tests" / "data"
EXPORT = str(DATA / "awebox-single-kite.csv")
COMPANION = str(DATA / "awebox-single-kite-tether-drag.csv")
TEMPLATE = str(CASES / "awebox-single-kite.toml")


@pytest.fixture(scope="module")
def analysis():
    traj = read_awebox_csv(EXPORT, COMPANION)
    case = load_case(TEMPLATE, require_segment=False)
    return traj, case, analyse_trajectory(traj, case, sweep=[1, 2, 4, 8, 16, 32])


def test_agrees_with_awebox_outputs(analysis) -> None:
    # awebox's exported 'split' and 'multi' (lever rule, N_E = 5, ISA air, log wind) are outputs
    # of its own functions at the same interpolated states the export holds, so the tool must
    # reproduce them at the level of double-precision evaluation, not merely closely. The data
    # allow about 1e-15: every value is written with 16-17 significant digits. Measured here:
    # 6.2e-13 ('split') and 1.9e-12 ('multi', lower node) of |D_ref|, the largest over the 400
    # instants; the rest is evaluation order (CasADi vs numpy) and awebox's smoothed |z| in the
    # log profile, neither worth chasing at 1e-12. The bar is 1e-9, as the issue sets it.
    traj, case, (a,) = analysis
    assert set(a.awebox_deviation) == {"split", "multi"}
    for model, dev in a.awebox_deviation.items():
        assert dev["upper"] < 1e-9 and dev["lower"] < 1e-9, (model, dev)


def test_awebox_comparison_is_sensitive(analysis) -> None:
    # The comparison is not vacuous: with uniform air instead of ISA it differs at ~1e-3
    # (density at 60 m is 0.6 % below sea level).
    traj, case, _ = analysis
    from dataclasses import replace

    from tetherdrag_cli.physics.environment import UniformAir

    uniform = replace(case, environment=replace(case.environment, air=UniformAir(1.225)))
    (b,) = analyse_trajectory(traj, uniform)
    assert max(b.awebox_deviation["multi"].values()) > 1e-4


def test_orbit_errors_are_those_of_evaluate(analysis) -> None:
    traj, case, (a,) = analysis
    i = 81  # the instant of cases/crosswind-main-tether.toml
    ev = evaluate_states(traj.states(a.segment).take([i]), case.environment, 5, case.epsilon, "lever")
    for q in ("upper", "lower", "total"):
        assert_allclose(a.evaluation.models["multi"].error[q][i], ev.models["multi"].error[q][0], rtol=1e-12)
    e = a.errors["multi"]["upper"]
    err = a.evaluation.models["multi"].error["upper"]
    assert e.max == err.max() and e.time_of_max == traj.time[int(np.argmax(err))]


def test_drag_power(analysis) -> None:
    # With the lever rule the node forces reproduce the power of the distributed drag exactly
    # (docs/checks.md): the reference's dissipated power is -(D*.v_l + M1*.(v_u - v_l)), here with
    # the ground node at rest -M1*.v_u. The energy is its trapezoidal integral over time.
    traj, case, (a,) = analysis
    ref = a.evaluation.reference
    expected = -np.einsum("tk,tk->t", ref.load.first_moment, traj.velocities[1])
    assert_allclose(a.drag_power["reference"], expected, rtol=1e-12)
    assert a.drag_energy["reference"] == pytest.approx(np.trapezoid(expected, traj.time), rel=1e-12)
    # Drag dissipates: positive power at every instant, and 'split' (N_E = 1) underestimates it.
    assert np.all(a.drag_power["reference"] > 0)
    assert a.drag_energy["split"] < a.drag_energy["multi"] < a.drag_energy["reference"]


def test_elements_needed_by_bisection(analysis) -> None:
    # The sweep answer is the smallest N_E: N_E meets the tolerance at the worst instant and
    # N_E - 1 does not (checked by evaluating both).
    traj, case, (a,) = analysis
    states = traj.states(a.segment)
    for tol, row in a.needed.items():
        for q, ans in row.items():
            if not ans.exact:
                continue
            for n, ok in ((ans.n_elements, True), (ans.n_elements - 1, False)):
                if n < 1:
                    continue
                ev = evaluate_states(
                    states, case.environment, n, case.epsilon, "lever", models=["multi"], reference=False
                )
                from tetherdrag_cli.physics.models import normalised_errors

                errors = normalised_errors(
                    ev.models["multi"].forces, a.evaluation.reference_forces, states.length
                )
                # 'all': the largest of the four quantities at each instant
                err = np.max([errors[k] for k in QUANTITIES], axis=0) if q == "all" else errors[q]
                assert (err.max() <= tol) == ok, (tol, q, n)


def test_elements_needed_extrapolation() -> None:
    # Closed form: errors 4^-k (order 2) extrapolate to N = 4 * sqrt(0.01 / 1e-4) = 40.
    assert elements_needed([1, 2, 4], [0.16, 0.04, 0.01], 1e-4).n_elements == 40
    assert elements_needed([1, 2], [0.1, 0.2], 1e-4).n_elements is None  # not falling


def test_cycle_mean() -> None:
    t = np.linspace(0, 2, 201)
    assert cycle_mean(t**2, t) == pytest.approx(4 / 3, rel=1e-4)  # trapezoid of t^2 on [0, 2] / 2


def test_dual_kite_export(tmp_path: Path, rng: np.random.Generator) -> None:
    cols, truth = dual_kite(rng)
    path = tmp_path / "dual.csv"
    write_export(path, cols)
    traj = read_awebox_csv(path)
    case = load_case(TEMPLATE, require_segment=False)
    analyses = analyse_trajectory(traj, case)
    assert [a.segment.name for a in analyses] == ["10", "21", "31"]
    # segment 21 runs from node 1 (lower) to kite 2 (upper)
    ev = analyses[1].evaluation
    direct = evaluate_states(traj.states(traj.segments[1]), case.environment, 5, case.epsilon, "lever")
    assert_allclose(ev.models["multi"].forces.upper, direct.models["multi"].forces.upper, rtol=1e-15)
    assert_allclose(traj.states(traj.segments[1]).axis, truth[2][0] - truth[1][0], rtol=0, atol=0)


def test_cli_json_and_outputs(tmp_path: Path) -> None:
    out = tmp_path / "r.h5"
    figs = tmp_path / "fig"
    result = CliRunner().invoke(
        cli,
        [
            "trajectory",
            EXPORT,
            "--case",
            TEMPLATE,
            "--sweep",
            "1,2,4,8",
            "--json",
            "--out",
            str(out),
            "--plot-dir",
            str(figs),
        ],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    seg = data["segments"][0]
    assert seg["segment"] == "10" and seg["kind"] == "main"
    assert data["awebox_outputs"].endswith("awebox-single-kite-tether-drag.csv")  # found beside the export
    assert seg["awebox"]["multi"]["upper"] < 1e-9
    assert set(seg["elements_needed"]) == {"0.01", "0.001", "0.0001"}
    assert set(seg["elements_needed"]["0.01"]) == {"total", "upper", "lower", "moment", "all"}
    assert "cause" in seg["sweep"]["predicted_order"]
    with h5py.File(out) as f:
        assert f["time"].shape == (400,)
        for model in ("split", "single", "multi", "reference"):
            for q in ("total", "moment", "upper", "lower"):
                assert f[f"segments/10/results/{model}/{q}"].shape == (400, 3)
        assert f["segments/10/results/multi/error/upper"].shape == (400,)
        # the sweep, as in the JSON
        sweep = f["segments/10/sweep"]
        assert sweep["n_elements"][:].tolist() == seg["sweep"]["n_elements"] == [1, 2, 4, 8]
        assert_allclose(sweep["max_error/upper"][:], seg["sweep"]["max_error"]["upper"], rtol=0)
        assert sweep["needed/all"][:].tolist() == [
            seg["elements_needed"][k]["all"]["n_elements"] for k in ("0.01", "0.001", "0.0001")
        ]
    pngs = sorted(p.name for p in figs.glob("*.png"))
    assert pngs == [f"segment-10-{k}.png" for k in ("errors", "forces", "orbit", "power", "sweep")]
    assert all((figs / p).read_bytes()[:4] == b"\x89PNG" for p in pngs)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--sweep", "1,x"], "--sweep: 'x' is not a positive integer or a range A..B"),
        (["--tolerance", "0"], "--tolerance: '0' must be a finite number > 0"),
        (["--quantity", "kite"], "--quantity: 'kite' is not one of"),
    ],
)
def test_cli_bad_options(args: list[str], message: str) -> None:
    result = CliRunner().invoke(cli, ["trajectory", EXPORT, "--case", TEMPLATE, *args])
    assert result.exit_code == 2 and message in result.stderr and result.stdout == ""


def test_cli_bad_export(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "time,x_q10_0,x_q10_1,x_q10_2,x_dq10_0,x_dq10_1,x_dq10_2,theta_diam_t_0\n0,1,2,3,0,0,0,0.004\n1,1,2,zz,0,0,0,\n"
    )
    out = tmp_path / "r.h5"
    result = CliRunner().invoke(cli, ["trajectory", str(bad), "--case", TEMPLATE, "--out", str(out)])
    assert result.exit_code == 2
    assert "column x_q10_2, row 3: not a number: 'zz'" in result.stderr
    assert not out.exists()


def test_cli_table_reads_without_the_docs() -> None:
    result = CliRunner().invoke(cli, ["trajectory", EXPORT, "--case", TEMPLATE, "--sweep", "1,2,4,8,16,32"])
    assert result.exit_code == 0, result.output
    out = result.stdout
    for text in (
        "segment 10: main tether from node 0 to node 1",
        "error against the reference along the orbit",
        "drag power dissipated by the tether",
        "energy over the cycle [kJ]",  # units survive rich's markup
        "awebox's own tether forces on this orbit",
        "homotopy = multi",
        "* in use: 'multi'",
        "N_E 'multi' needs",
    ):
        assert text in out, text
    assert "DIFFER" not in out

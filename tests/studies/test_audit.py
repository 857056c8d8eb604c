"""The audit of an awebox export (issue 17): every tether model reproduced and judged.

Two oracles: ``tests/awebox_export.py``, awebox's models written again from the issue's formulas
in plain Python (it imports nothing of the package), which must reproduce the shipped export's
own outputs; and first-principles identities (what each model conserves, by derivation).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import awebox_export as ax
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CASES, ROOT, WINDS, make_env, random_states
from numpy.testing import assert_allclose

from tetherdrag_cli.cli import cli
from tetherdrag_cli.io.awebox_csv import read_awebox_csv
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.elements import element_load
from tetherdrag_cli.physics.models import evaluate_states, quarter_estimate
from tetherdrag_cli.physics.reference import reference_load
from tetherdrag_cli.physics.split import SPLIT_RULES
from tetherdrag_cli.studies.audit import audit_trajectory
from tetherdrag_cli.studies.checks import check_states

DATA = ROOT / "tests" / "data"
EXPORT = DATA / "awebox-single-kite.csv"
TEMPLATE = CASES / "awebox-single-kite.toml"
MODELS = ("split", "multi", "equivalent", "trivial", "kite_only", "homotopy")
# The bar: every model present reproduced to 1e-9 of |D_ref|.
BAR = 1e-9


def _columns(path: Path) -> dict[str, list[float]]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    return {c: [float(r[j]) if r[j].strip() else math.nan for r in body] for j, c in enumerate(header)}


def _vec(cols: dict[str, list[float]], name: str, i: int) -> list[float]:
    return [cols[f"{name}_{k}"][i] for k in range(3)]


@pytest.fixture(scope="module")
def shipped():
    traj = read_awebox_csv(EXPORT)
    case = load_case(TEMPLATE, require_segment=False)
    return traj, case, audit_trajectory(traj, case)


@pytest.fixture(scope="module")
def dual(tmp_path_factory):
    path = tmp_path_factory.mktemp("dual") / "dual-kite.csv"
    ax.dual_kite_export(path, ax.Air(ax.log_wind()), n_elements=5, in_use="equivalent")
    traj = read_awebox_csv(path)
    case = load_case(TEMPLATE, require_segment=False)  # log wind, ISA, C_D = 1, N_E = 5, eps 1e-6
    return path, traj, case, audit_trajectory(traj, case)


def test_independent_models_reproduce_the_shipped_export() -> None:
    # The oracle first: the formulas, written again in plain Python, reproduce awebox's
    # own outputs in the shipped export (awebox 03adf95; log wind u_ref = 5 m/s, z0 = 0.1 m,
    # ISA, C_D = 1, N_E = 5, eps = 1e-6, from its provenance file). Normalised by |D_ref| (the
    # tool's reference quadrature, used here only as the scale).
    cols = _columns(EXPORT)
    air = ax.Air(ax.log_wind())
    d = cols["theta_diam_t_0"][0]
    traj = read_awebox_csv(EXPORT)
    scale = np.linalg.norm(
        reference_load(traj.states(traj.segments[0]), load_case(TEMPLATE).environment).load.total, axis=-1
    )
    worst = dict.fromkeys(MODELS, 0.0)
    for i in range(len(cols["time"])):
        qu, vu = _vec(cols, "x_q10", i), _vec(cols, "x_dq10", i)
        ql = vl = [0.0, 0.0, 0.0]
        pre = "outputs_aerodynamics_"
        forces = {
            "split": ax.split(qu, ql, vu, vl, d, air),
            "multi": ax.multi(qu, ql, vu, vl, d, 5, air),
            "equivalent": ax.equivalent(qu, ql, vu, vl, d, 5, air),
            "trivial": ax.trivial(qu, ql, vu, vl, d, air),  # node 1 is the kite
            "kite_only": ax.kite_only(
                qu,
                ql,
                d,
                cols[f"{pre}dyn_pressure1_0"][i],
                cols[f"{pre}alpha1_0"][i],
                _vec(cols, f"{pre}ehat_chord1", i),
                _vec(cols, f"{pre}ehat_span1", i),
                air,
            ),
        }
        forces["homotopy"] = forces["multi"]  # provenance: tether_drag_model = 'multi'
        for m, (up, low) in forces.items():
            for side, f in (("upper", up), ("lower", low)):
                exported = _vec(cols, f"outputs_tether_aero_{m}_{side}1", i)
                worst[m] = max(worst[m], math.dist(f, exported) / scale[i])
    # Measured: split 6e-13, multi 1.9e-12, equivalent 1.3e-12, trivial 6.7e-13, kite_only 2e-16.
    assert max(worst.values()) < BAR, worst
    assert worst["kite_only"] < 1e-14  # no wind model involved: only the export's own numbers


def test_tool_reproduces_every_model_of_the_shipped_export(shipped) -> None:
    traj, case, audit = shipped
    (seg,) = audit.segments
    assert list(seg.models) == list(MODELS) and seg.absent == () and audit.absent == ()
    for name, m in seg.models.items():
        assert m.upper is not None and m.lower is not None
        assert max(m.upper, m.lower) < BAR, (name, m)
    # homotopy is bit for bit 'multi', the model the provenance file names; every other model
    # differs from it by > 0.1 |D_ref| somewhere on the orbit.
    assert audit.in_use == "multi" and audit.homotopy_deviation["multi"] == 0.0
    assert min(v for k, v in audit.homotopy_deviation.items() if k != "multi") > 0.1
    assert seg.models["homotopy"].equals == "multi"


def test_what_each_model_conserves_on_the_shipped_orbit(shipped) -> None:
    traj, case, audit = shipped
    models = audit.segments[0].models
    states = traj.states(traj.segments[0])
    # multi (lever) and split keep the force and the moment of their own elements (the
    # exported values differ from the tool's element drag by awebox's ~1e-12 only).
    for name in ("split", "multi"):
        assert models[name].own["force"] < 1e-11 and models[name].own["moment"] < 1e-11
    # equivalent keeps the force, not the moment: by the derivation in docs/checks.md its
    # residual is 2 |tau . e_y| / (|D| L), e_y = normalise(e_z x normalise(y x t)), here
    # computed from the tool's 5-element drag and an independent frame.
    eq = models["equivalent"]
    assert eq.own["force"] < 1e-11
    load = element_load(states, case.environment, 5, case.epsilon)
    t = states.axis
    tau = load.moment(t)
    ex = np.cross([0.0, 1.0, 0.0], t)
    ex /= np.linalg.norm(ex, axis=-1, keepdims=True)
    ey = np.cross(t / states.length[:, None], ex)
    ey /= np.linalg.norm(ey, axis=-1, keepdims=True)
    expected = (
        2 * np.abs(np.einsum("mk,mk->m", tau, ey)) / (np.linalg.norm(load.total, axis=-1) * states.length)
    )
    assert eq.own["moment"] == pytest.approx(expected.max(), rel=1e-9)
    assert 0.45 < eq.own["moment"] < 0.55  # physics notes: ~0.51 |D| L on this export
    # trivial: full L instead of l_perp, so against its own one element it is off by
    # L / l_perp - 1 (same direction, same speed, density and C_D at the midpoint).
    one = element_load(states, case.environment, 1, case.epsilon).total
    triv = models["trivial"]
    ratio = np.linalg.norm(2 * traj.awebox_forces[("trivial", 1)]["upper"], axis=-1) / np.linalg.norm(
        one, axis=-1
    )
    assert triv.own["force"] == pytest.approx((ratio - 1).max(), rel=1e-9)
    assert triv.own["force"] > 0.1 and triv.own["moment"] < 1e-15
    # kite_only: the quarter estimate with the kite's own airspeed. On this 3-DOF export
    # alpha = 0 and the kite's apparent velocity is u_inf(z_u) - dq_u, so it IS the quarter
    # estimate at the upper node (wind evaluation ~1e-13 apart).
    quarter = quarter_estimate(states, case.environment).upper
    kite = traj.awebox_forces[("kite_only", 1)]["upper"]
    assert_allclose(kite, quarter, rtol=0, atol=1e-11 * np.abs(quarter).max())
    assert models["kite_only"].conserves == ()


def test_dual_kite_export_reproduced(dual) -> None:
    # A second architecture: main tether 10 to a junction, secondary tethers 21 and 31 to two
    # kites, written by tests/awebox_export.py (its own implementation of every model, a
    # reeling orbit, kites at alpha = 0.05..0.11 rad so that 'kite_only' leans to the span).
    path, traj, case, audit = dual
    assert [(s.name, s.kind, s.kite) for s in traj.segments] == [
        ("10", "main", False),
        ("21", "secondary", True),
        ("31", "secondary", True),
    ]
    assert audit.in_use == "equivalent"
    for seg in audit.segments:
        assert list(seg.models) == list(MODELS)
        for name, m in seg.models.items():
            assert m.upper is not None and m.lower is not None
            assert max(m.upper, m.lower) < BAR, (seg.segment.name, name, m)
    main = audit.segments[0].models
    # trivial and kite_only are zero on the main tether: all of its drag is missing.
    for name in ("trivial", "kite_only"):
        assert np.all(traj.awebox_forces[(name, 1)]["upper"] == 0.0)
        assert main[name].residuals["force"] == pytest.approx(1.0, rel=1e-15)
    # equivalent misses the moment on every segment, multi keeps it.
    for seg in audit.segments:
        assert seg.models["equivalent"].own["moment"] > 0.1
        assert seg.models["multi"].own["moment"] < 1e-12
        assert seg.models["homotopy"].own == seg.models["equivalent"].own


def test_kite_only_direction_is_not_the_apparent_wind_at_incidence(dual) -> None:
    # d_hat = cos(alpha) e_chord + sin(alpha) e_span, while the generator's kite has
    # u_a/|u_a| = cos(alpha) e_chord + sin(alpha) e_up: they differ by sqrt(2) sin(alpha)
    # (e_span perpendicular to e_up), and the tool follows awebox's formula.
    path, traj, case, audit = dual
    kite = traj.kite_aerodynamics[2]
    cols = _columns(path)
    ua = np.array([_vec(cols, "outputs_aerodynamics_air_velocity2", i) for i in range(len(traj.time))])
    f = traj.awebox_forces[("kite_only", 2)]["upper"]
    cosine = np.einsum("mk,mk->m", f, ua) / (np.linalg.norm(f, axis=-1) * np.linalg.norm(ua, axis=-1))
    assert_allclose(np.sqrt(2 - 2 * cosine), np.sqrt(2) * np.sin(kite.alpha), rtol=1e-9)


def test_homotopy_identified_across_segments(tmp_path: Path) -> None:
    # With 'kite_only' in use, homotopy equals 'trivial' too on the main tether (both zero):
    # only the kite segments tell them apart, and the audit decides over all segments.
    path = tmp_path / "k.csv"
    ax.dual_kite_export(path, ax.Air(ax.log_wind()), in_use="kite_only", instants=9)
    audit = audit_trajectory(read_awebox_csv(path), load_case(TEMPLATE, require_segment=False))
    assert audit.in_use == "kite_only"
    assert audit.segments[0].models["homotopy"].equals == "kite_only"


def test_absent_models_and_missing_kite_aerodynamics(tmp_path: Path) -> None:
    # An older export: only split and multi, no kite aerodynamics. Audited for what it holds.
    path = tmp_path / "old.csv"
    ax.dual_kite_export(
        path,
        ax.Air(ax.log_wind()),
        models=("split", "multi", "kite_only"),
        instants=9,
        kite_aerodynamics=False,
    )
    traj = read_awebox_csv(path)
    audit = audit_trajectory(traj, load_case(TEMPLATE, require_segment=False))
    assert audit.absent == ("equivalent", "trivial", "homotopy") and audit.in_use is None
    kite = audit.segments[1].models["kite_only"]
    assert kite.upper is None and "lacks the aerodynamics outputs of kite 2" in kite.note
    assert kite.residuals["force"] is not None  # still judged from first principles
    assert audit.segments[0].models["kite_only"].upper == 0.0  # zero on the main tether: reproduced
    assert max(audit.segments[1].models["multi"].upper, audit.segments[1].models["multi"].lower) < BAR


def test_awebox_equivalent_rule_fails_the_moment_by_twice_tau_y(rng: np.random.Generator) -> None:
    # Random 3D states: check's moment residual of 'awebox-equivalent' is 2 |tau . e_y| / (|D| L)
    # (docs/checks.md), force and axial share at round-off.
    states = random_states(rng, 60)
    result = check_states(states, make_env(WINDS["power"]), 8)
    r = result.rules["awebox-equivalent"]
    d = result.distributed
    t = states.axis
    ex = np.cross([0.0, 1.0, 0.0], t)
    ex /= np.linalg.norm(ex, axis=-1, keepdims=True)
    ey = np.cross(t / states.length[:, None], ex)
    ey /= np.linalg.norm(ey, axis=-1, keepdims=True)
    expected = (
        2 * np.abs(np.einsum("mk,mk->m", d.moment, ey)) / (np.linalg.norm(d.total, axis=-1) * states.length)
    )
    assert_allclose(r.moment_residual, expected, rtol=1e-9)
    assert r.force_residual.max() < 1e-14 and r.axial_residual.max() < 1e-14
    assert not r.passed.any() and set(r.promises) == {"force", "moment", "axial"}


def test_awebox_equivalent_on_the_note_example() -> None:
    # Tether along z, drag along x, N_E = 4: D = (21, 0, 0), tau = (0, 5, 0) (docs/checks.md).
    # awebox's frame: e_x = x, e_y = y; M = -tau, M_y = -5: F_u = 10.5 - 5, F_l = 10.5 + 5; their
    # moment (0, -5, 0) misses tau by 10: residual 10 / 21.
    result = CliRunner().invoke(cli, ["check", str(CASES / "note-worked-example.toml"), "--json"])
    data = json.loads(result.stdout)["rules"]["awebox-equivalent"]
    assert data["upper"] == pytest.approx([5.5, 0.0, 0.0], abs=1e-13)
    assert data["lower"] == pytest.approx([15.5, 0.0, 0.0], abs=1e-13)
    assert data["moment_residual"] == pytest.approx(10 / 21, rel=1e-13)
    assert data["failed"] == ["moment"]


def test_rule_option_takes_awebox_equivalent() -> None:
    assert "awebox-equivalent" in SPLIT_RULES
    result = CliRunner().invoke(
        cli, ["evaluate", str(CASES / "note-worked-example.toml"), "--rule", "awebox-equivalent", "--json"]
    )
    assert result.exit_code == 0, result.output
    multi = json.loads(result.stdout)["models"]["multi"]
    assert multi["rule"] == "awebox-equivalent" and multi["upper"][0] == pytest.approx(5.5, rel=1e-13)


def test_trivial_estimate_in_evaluate() -> None:
    # Worked example: apparent speed 0 -> 8 m/s along x, tether along z, C_D (rho/2) d L = 1:
    # trivial = (4 m/s)^2 = 16 in total (u_a perpendicular to the tether, l_perp = L), 8 at
    # each node, against the reference 64/3 and its node forces (upper 15.5 * 64/63 ...).
    ev = evaluate_states(
        load_case(CASES / "note-worked-example.toml").states,
        load_case(CASES / "note-worked-example.toml").environment,
        4,
        0.0,
    )
    triv = ev.estimates["trivial"]
    assert_allclose(triv.forces.total[0], [16.0, 0.0, 0.0], rtol=1e-15)
    assert_allclose(triv.forces.upper[0], [8.0, 0.0, 0.0], rtol=1e-15)
    assert triv.error["total"][0] == pytest.approx((64 / 3 - 16) / (64 / 3), rel=1e-12)  # 1/4
    result = CliRunner().invoke(cli, ["evaluate", str(CASES / "note-worked-example.toml")])
    assert "trivial (est.)" in result.stdout and "quarter (est.)" in result.stdout


def test_trivial_overstates_a_tether_along_the_wind() -> None:
    # Wind along the tether: the note's drag vanishes (l_perp ~ 0), trivial keeps all of it.
    from tetherdrag_cli.physics.awebox_models import trivial_forces
    from tetherdrag_cli.physics.segment import SegmentStates

    s = SegmentStates.from_arrays([100.0, 0, 50], [0.0, 0, 50], [0, 0, 0], [0, 0, 0], 0.01)
    env = make_env(WINDS["power"].__class__(10.0, 10.0, 0.0, (1.0, 0.0, 0.0)), density=1.2)
    up, low = trivial_forces(s, env, 0.0)
    # C_D (rho/2) |u| u d L = 1 * 0.6 * 10 * 10 * 0.01 * 100 = 60 N, half to each node.
    assert_allclose(up[0], [30.0, 0, 0], rtol=1e-14) and assert_allclose(low[0], [30.0, 0, 0], rtol=1e-14)
    assert np.linalg.norm(element_load(s, env, 1, 0.0).total) < 1e-12


def test_cli_json_and_table() -> None:
    args = ["trajectory", str(EXPORT), "--case", str(TEMPLATE)]
    result = CliRunner().invoke(cli, [*args, "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    aw = data["segments"][0]["awebox"]
    assert list(aw) == list(MODELS) and data["awebox_in_use"] == "multi" and data["awebox_absent"] == []
    for entry in aw.values():
        assert entry["upper"] < BAR and entry["lower"] < BAR
        assert set(entry["residuals"]) == {"force", "moment", "power"} and set(entry["own"]) == {
            "force",
            "moment",
        }
    assert aw["equivalent"]["own"]["moment"] > 0.4 and aw["homotopy"]["equals"] == "multi"
    table = CliRunner().invoke(cli, args).stdout
    assert "awebox's own tether forces on this orbit" in table and "homotopy = multi" in table
    assert "force only" in table  # equivalent


def test_cli_dual_kite_table_names_absent_models(tmp_path: Path) -> None:
    path = tmp_path / "old.csv"
    ax.dual_kite_export(path, ax.Air(ax.log_wind()), models=("split", "multi"), instants=9)
    result = CliRunner().invoke(cli, ["trajectory", str(path), "--case", str(TEMPLATE)])
    assert result.exit_code == 0, result.output
    assert "absent from the export: equivalent, trivial, kite_only, homotopy" in result.stdout


def test_homotopy_equal_to_no_model(tmp_path: Path) -> None:
    # Half way through awebox's homotopy (the mean of split and multi): no model in use is
    # named, homotopy is not reproduced but still judged from first principles.
    path = tmp_path / "b.csv"
    ax.dual_kite_export(path, ax.Air(ax.log_wind()), in_use="blend", instants=9)
    audit = audit_trajectory(read_awebox_csv(path), load_case(TEMPLATE, require_segment=False))
    assert audit.in_use is None and min(audit.homotopy_deviation.values()) > 1e-3
    h = audit.segments[1].models["homotopy"]
    assert h.upper is None and h.equals is None and "equals none" in h.note
    # Its total is (D_1 + D_5)/2, so against the reference its force residual is at most the
    # mean of split's and multi's (triangle inequality); and above multi's on this orbit, where
    # both miss the drag on the same side (fewer elements, less drag), so the mean is between.
    split = audit.segments[1].models["split"]
    multi = audit.segments[1].models["multi"]
    assert (
        multi.residuals["force"]
        < h.residuals["force"]
        <= 0.5 * (split.residuals["force"] + multi.residuals["force"]) + 1e-12
    )


def test_equivalent_frame_undefined_on_an_export(tmp_path: Path) -> None:
    # A main tether along y: awebox's frame (y x t = 0) is undefined; the audit says so.
    from input_files import write_export

    cols = {"time": ["0", "1"], "theta_diam_t_0": ["0.004", ""]}
    for k, (q, v) in enumerate(zip((0.0, 100.0, 50.0), (0.0, 0.0, 0.0), strict=True)):
        cols[f"x_q10_{k}"] = [repr(q), repr(q)]
        cols[f"x_dq10_{k}"] = [repr(v), repr(v)]
    cols["x_q10_2"] = ["0.0", "0.0"]  # along y exactly, at ground level
    for side in ("upper", "lower"):
        for k in range(3):
            cols[f"outputs_tether_aero_equivalent_{side}1_{k}"] = ["1.0", "1.0"]
    path = tmp_path / "y.csv"
    write_export(path, cols)
    case = load_case(CASES / "crosswind-main-tether.toml", require_segment=False)
    audit = audit_trajectory(read_awebox_csv(path), case)
    eq = audit.segments[0].models["equivalent"]
    assert eq.upper is None and "parallel to y" in eq.note


def test_element_model_forces_names_its_models() -> None:
    from tetherdrag_cli.physics.awebox_models import element_model_forces

    with pytest.raises(ValueError, match="not one of awebox's element models"):
        element_model_forces("trivial", load_case(CASES / "note-worked-example.toml").states, make_env(), 4)


def test_cli_export_without_awebox_outputs(tmp_path: Path) -> None:
    path = tmp_path / "bare.csv"
    ax.dual_kite_export(path, ax.Air(ax.log_wind()), models=(), instants=5)
    result = CliRunner().invoke(cli, ["trajectory", str(path), "--case", str(TEMPLATE)])
    assert result.exit_code == 0, result.output
    assert "none in the export" in result.stdout
    data = json.loads(
        CliRunner().invoke(cli, ["trajectory", str(path), "--case", str(TEMPLATE), "--json"]).stdout
    )
    assert data["awebox_absent"] == list(MODELS) and all(s["awebox"] == {} for s in data["segments"])

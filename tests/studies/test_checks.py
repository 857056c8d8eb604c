"""``tetherdrag check``: residuals of every split rule, from first principles, and the command.

Where the expected values come from:
- which criteria each rule meets: the derivations of docs/theory.md (the table of split rules)
  and the measurements of shared/notes/physics.md;
- eq. (14) verbatim: its rows turn the perpendicular moment by 90 degrees (docs/checks.md), so
  its moment residual is exactly sqrt(2) |tau| / (|D| L);
- the power: P_nodes - P = (F_u - M1) . (dq_u - dq_l) for any rule with F_u + F_l = D (the
  docstring of tetherdrag_cli.studies.checks), and a constructed case worked out by hand below.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import CASES, WINDS, make_env, random_states, run, write
from independent import literal_elements
from numpy.testing import assert_allclose

from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.environment import UniformWind
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.studies.checks import Tolerances, check_case, check_states, distributed_load

# Round-off bound of the residuals of a rule that meets a criterion: the residuals are sums of a
# few dozen products of O(|D|) numbers, normalised by |D|; measured at most 4.3e-16 on the random states used here.
ROUND = 1e-13

# The hand-worked case: a vertical 1 m tether, no wind, the upper node moving at
# dq_u = (-8, 0, 6) m/s (reeling out at 6 m/s), the lower node at rest, eps = 0, in units with
# C_D (rho/2) d L = 1 (cd = 1, rho = 2, d = 1, L = 1). The apparent velocity is
# u_a = (8 phi, 0, -6 phi), |u_a| = 10 phi, l_perp = |t x u_a| / |u_a| = 0.8, so the drag
# density is f = 10 phi * 0.8 * (8 phi, 0, -6 phi) = phi^2 c with c = (64, 0, -48) N.
# With N_E = 4 (phi_e = 1/8, 3/8, 5/8, 7/8): sum phi_e^2 = 21/16, sum phi_e^3 = 31/32, so
# D = c (21/16)/4 = (21, 0, -15.75), |D| = 26.25, M1 = c (31/32)/4 = (15.5, 0, -11.625),
# M1 - D/2 = (5, 0, -3.75), and the distributed power P = sum D_e . (phi_e dq_u)
# = (c . dq_u)(31/32)/4 = -800 * 31/128 = -193.75 W; |v|max = |dq_u| = 10 m/s.
HAND = """
name = "reeling-out"
[segment]
diameter = 1.0
upper = { position = [0.0, 0.0, 1.0], velocity = [-8.0, 0.0, 6.0] }
lower = { position = [0.0, 0.0, 0.0] }
[drag]
epsilon = 0.0
[air]
density = 2.0
[wind]
profile = "uniform"
speed = 0.0
[models]
elements = 4
"""


@pytest.fixture(params=sorted(WINDS))
def generic(request: pytest.FixtureRequest, rng: np.random.Generator):
    states = random_states(rng, 60)
    env = make_env(WINDS[request.param])
    return states, env, check_states(states, env, 12, 1e-6)


def _perp_moment(states: SegmentStates, env, n: int) -> np.ndarray:
    load = distributed_load(states, env, n).load
    return np.linalg.norm(load.moment(states.axis), axis=-1)


def test_distributed_sums_match_their_identities(rng: np.random.Generator) -> None:
    # tau = t x (M1 - D/2) and P = D . dq_l + M1 . (dq_u - dq_l) (docs/theory.md), against the
    # element-by-element sums the checks use.
    states = random_states(rng, 40)
    d = distributed_load(states, make_env(WINDS["log"]), 9)
    dv = states.upper_velocity - states.lower_velocity
    identity = np.einsum("mk,mk->m", d.total, states.lower_velocity) + np.einsum(
        "mk,mk->m", d.load.first_moment, dv
    )
    scale = np.linalg.norm(d.total, axis=-1) * np.linalg.norm(states.upper_velocity, axis=-1)
    assert np.all(np.abs(d.power - identity) <= 1e-13 * scale)
    assert_allclose(d.moment, d.load.moment(states.axis), rtol=0, atol=1e-12 * np.abs(d.moment).max())


def test_distributed_power_against_an_independent_element_sum(rng: np.random.Generator) -> None:
    # tests/independent.py: the literal eqs. (1)-(10), one element at a time; the power of each
    # element drag at its mid-velocity, summed in plain Python.
    states = random_states(rng, 5)
    wind = WINDS["uniform"]
    env = make_env(wind)
    n = 7
    d = distributed_load(states, env, n)
    for i in range(len(states)):
        qu, ql = states.upper_position[i].tolist(), states.lower_position[i].tolist()
        vu, vl = states.upper_velocity[i].tolist(), states.lower_velocity[i].tolist()
        drags, total, moment = literal_elements(
            qu,
            ql,
            vu,
            vl,
            float(states.diameter[i]),
            n,
            lambda z: wind.velocity(z).tolist(),
            1.225,
            1.0,
            1e-6,
        )
        power = 0.0
        for e, de in enumerate(drags):
            phi = (e + 0.5) / n
            power += sum(de[k] * (vl[k] + phi * (vu[k] - vl[k])) for k in range(3))
        assert d.power[i] == pytest.approx(power, rel=1e-10)
        assert_allclose(d.total[i], total, rtol=1e-10)
        assert_allclose(d.moment[i], moment, rtol=1e-9, atol=1e-10 * np.abs(moment).max())


def test_equivalent_rule_at_round_off(generic) -> None:
    _, _, result = generic
    r = result.rules["equivalent"]
    assert r.force_residual.max() < ROUND and r.moment_residual.max() < ROUND
    assert r.axial_residual.max() < ROUND
    assert r.passed.all() and all(r.status(i) == "pass" for i in range(len(r.passed)))


def test_document_rule_fails_the_moment_by_sqrt2_tau(generic) -> None:
    states, env, result = generic
    r = result.rules["document"]
    assert r.force_residual.max() < ROUND and r.axial_residual.max() < ROUND
    # docs/checks.md: eq. (14)'s rows return the moment turned by 90 degrees about the tether,
    # so the miss is |R tau - tau| = sqrt(2) |tau| (tau is perpendicular to t).
    expected = (
        math.sqrt(2.0)
        * _perp_moment(states, env, 12)
        / (np.linalg.norm(result.distributed.total, axis=-1) * states.length)
    )
    assert_allclose(r.moment_residual, expected, rtol=1e-9)
    assert np.median(r.moment_residual) > 1e-2  # physics notes: of the order of the moment
    assert not r.passed.any()
    assert all(r.failed(i) == ["moment"] for i in range(len(states)))


def test_lever_rule_fails_only_the_axial_share(generic) -> None:
    _, _, result = generic
    r = result.rules["lever"]
    assert r.force_residual.max() < ROUND and r.moment_residual.max() < ROUND
    assert r.axial_residual.min() > 1e-6  # generic states: the lever shares the axial force by lever
    assert r.passed.all()  # it does not promise the axial share (RULE_PROMISES)
    assert r.power_residual.max() < ROUND  # and it matches the power exactly (F_u = M1)
    assert r.power_matched.all()


def test_half_rule_fails_the_moment_when_several_elements(generic) -> None:
    _, _, result = generic
    r = result.rules["half"]
    assert r.force_residual.max() < ROUND and r.axial_residual.max() < ROUND
    assert r.moment_residual.min() > 1e-4
    assert not r.within("moment").any() and r.passed.all()  # the moment is not promised


def test_half_rule_meets_the_moment_with_one_element(rng: np.random.Generator) -> None:
    # One element: phi_0 = 1/2, M1 = D/2, tau = 0: nothing to reproduce.
    states = random_states(rng, 30)
    r = check_states(states, make_env(WINDS["power"]), 1).rules["half"]
    assert r.moment_residual.max() < ROUND and r.power_residual.max() < ROUND


def test_power_difference_formula(generic) -> None:
    # P_nodes - P = (F_u - M1) . (dq_u - dq_l); for the equivalent split F_u - M1 is minus the
    # axial part of M1 - D/2, so it misses the power by -((M1 - D/2).e)(e.(dq_u - dq_l)).
    states, _, result = generic
    load = result.distributed.load
    e = states.axis / states.length[:, None]
    dv = states.upper_velocity - states.lower_velocity
    offset = load.first_moment - 0.5 * load.total
    expected = -np.einsum("mk,mk->m", offset, e) * np.einsum("mk,mk->m", e, dv)
    scale = np.linalg.norm(load.total, axis=-1) * np.maximum(
        np.linalg.norm(states.upper_velocity, axis=-1), np.linalg.norm(states.lower_velocity, axis=-1)
    )
    r = result.rules["equivalent"]
    assert_allclose(r.node_power - result.distributed.power, expected, rtol=1e-9, atol=1e-13 * scale.max())
    assert_allclose(r.power_residual, np.abs(expected) / scale, rtol=1e-9, atol=1e-14)


def test_equivalent_matches_the_power_at_constant_length(rng: np.random.Generator) -> None:
    # dq_u - dq_l perpendicular to t: the length does not change, e.(dq_u - dq_l) = 0, so the
    # equivalent split does the work of the distributed drag (the formula above is zero).
    states = random_states(rng, 30)
    t = states.axis
    e = t / states.length[:, None]
    dv = states.upper_velocity - states.lower_velocity
    dv = dv - np.einsum("mk,mk->m", dv, e)[:, None] * e
    rigid = SegmentStates.from_arrays(
        states.upper_position, states.lower_position, states.lower_velocity + dv, states.lower_velocity, 0.004
    )
    result = check_states(rigid, make_env(WINDS["power"]), 10)
    assert result.rules["equivalent"].power_residual.max() < ROUND
    assert result.rules["half"].power_residual.min() > 1e-6  # half still misses it


def test_hand_worked_power_case(tmp_path: Path) -> None:
    # HAND above: expected values derived by hand from D, M1, P.
    result = check_case(load_case(write(tmp_path, HAND)))
    assert_allclose(result.distributed.total[0], [21.0, 0.0, -15.75], rtol=1e-15)
    assert result.distributed.power[0] == pytest.approx(-193.75, rel=1e-15)
    rules = result.rules
    # lever: node power M1 . dq_u = 15.5 * -8 - 11.625 * 6 = -193.75 W, equal.
    assert rules["lever"].node_power[0] == pytest.approx(-193.75, rel=1e-15)
    assert rules["lever"].power_residual[0] < 1e-15
    # equivalent: misses -((M1 - D/2).e)(e . dq_u) = 3.75 * 6 = 22.5 W; 22.5 / (26.25 * 10) = 3/35.
    assert rules["equivalent"].node_power[0] == pytest.approx(-193.75 + 22.5, rel=1e-15)
    assert rules["equivalent"].power_residual[0] == pytest.approx(3 / 35, rel=1e-14)
    # half: misses -(M1 - D/2) . dq_u = -(5 * -8 - 3.75 * 6) = 62.5 W; 62.5 / 262.5 = 5/21.
    assert rules["half"].power_residual[0] == pytest.approx(5 / 21, rel=1e-14)
    # half's moment residual |t x (M1 - D/2)| / (|D| L) = 5 / 26.25 = 4/21.
    assert rules["half"].moment_residual[0] == pytest.approx(4 / 21, rel=1e-14)
    # lever's axial residual |2 M1.e - D.e| / |D| = |-23.25 + 15.75| / 26.25 = 2/7.
    assert rules["lever"].axial_residual[0] == pytest.approx(2 / 7, rel=1e-14)
    assert rules["equivalent"].axial_residual[0] < 1e-15 and rules["equivalent"].moment_residual[0] < 1e-15
    assert [r.status(0) for r in rules.values()] == ["pass", "fail", "pass", "pass", "fail"]


def test_document_rule_on_the_note_example_by_hand() -> None:
    # Worked example (tether along z, drag along x, N_E = 4): D = (21, 0, 0), M1 = (15.5, 0, 0),
    # tau = z x (5, 0, 0) = (0, 5, 0). In the note's frame e_x = x, e_y = -y, e_z = -z; the
    # printed A^-1 gives F_u = (10.5, -5, 0), F_l = (10.5, 5, 0): a sideways pair whose moment
    # (t/2) x (F_u - F_l) = (5, 0, 0) is tau turned by 90 degrees. Residual 5 sqrt(2) / 21.
    result = check_case(load_case(CASES / "note-worked-example.toml"))
    r = result.rules["document"]
    assert_allclose(r.upper[0], [10.5, -5.0, 0.0], atol=1e-14)
    assert_allclose(r.lower[0], [10.5, 5.0, 0.0], atol=1e-14)
    assert r.moment_residual[0] == pytest.approx(5 * math.sqrt(2) / 21, rel=1e-14)


def test_tether_parallel_to_y() -> None:
    # The note's frame is undefined there: 'document' is undefined with the reason, the others work.
    states = SegmentStates.from_arrays(
        [[0, 100, 50], [30, 40, 120]], [[0, 0, 50], [0, 0, 20]], [0, 0, 3], [0, 0, 0], 0.005
    )
    result = check_states(states, make_env(WINDS["power"]), 10)
    doc = result.rules["document"]
    assert doc.status(0) == "undefined" and doc.status(1) == "fail"
    assert "parallel to y" in doc.reason(0) and "1 of 2 states" in doc.reason(0)
    assert doc.reason(1) == ""
    assert np.isnan(doc.moment_residual[0]) and np.isfinite(doc.moment_residual[1])
    # awebox's frame (e_x = normalise(y x t)) is undefined there too.
    aw = result.rules["awebox-equivalent"]
    assert aw.status(0) == "undefined" and aw.status(1) == "fail" and "awebox's tether frame" in aw.reason(0)
    for name in ("equivalent", "lever", "half"):
        assert result.rules[name].status(0) == "pass", name
    assert result.rules["equivalent"].moment_residual[0] < ROUND


def test_zero_drag_is_undefined() -> None:
    # No wind, nodes at rest: D = 0, so the residuals normalised by |D| are undefined.
    states = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    result = check_states(states, make_env(UniformWind(0.0)), 5)
    r = result.rules["equivalent"]
    assert r.status(0) == "undefined" and "|D| = 0" in r.reason(0) and not r.passed[0]


def test_tolerances() -> None:
    with pytest.raises(ValueError, match="moment tolerance"):
        Tolerances(moment=0.0)
    with pytest.raises(ValueError, match="force tolerance"):
        Tolerances(force=math.nan)
    # The document rule's moment residual on the worked example is 5 sqrt(2)/21 = 0.337: it
    # passes with a tolerance above that and fails below.
    case = load_case(CASES / "note-worked-example.toml")
    assert check_case(case, tolerances=Tolerances(moment=0.34)).rules["document"].passed[0]
    assert not check_case(case, tolerances=Tolerances(moment=0.33)).rules["document"].passed[0]


# ------------------------------------------------------------------------------------ command


def test_check_json_contract() -> None:
    result = run("check", str(CASES / "crosswind-main-tether.toml"), "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["case"] == "crosswind-main-tether" and data["rule"] == "equivalent"
    assert data["passed"] is True and data["n_elements"] == 5
    assert list(data["rules"]) == ["equivalent", "document", "lever", "half", "awebox-equivalent"]
    for entry in data["rules"].values():
        for key in ("force_residual", "moment_residual", "axial_residual", "power_residual"):
            assert isinstance(entry[key], float) and entry[key] >= 0.0
        assert isinstance(entry["passed"], bool)
    # On this generic 3D state eq. (14) verbatim misses the moment it promises; the lever rule
    # misses the axial share it does not promise and matches the power.
    assert data["rules"]["document"]["passed"] is False
    assert data["rules"]["document"]["failed"] == ["moment"]
    assert data["rules"]["document"]["moment_residual"] > 0.1
    # awebox's 'equivalent' as coded fails the moment too, and only the moment.
    assert data["rules"]["awebox-equivalent"]["failed"] == ["moment"]
    assert data["rules"]["lever"]["passed"] is True and data["rules"]["lever"]["axial_residual"] > 1e-3
    assert data["rules"]["lever"]["power_matched"] is True
    # The reeling tether (dL/dt != 0): the equivalent split matches force and moment, not power.
    assert abs(data["length_rate"]) > 1.0 and data["rules"]["equivalent"]["power_matched"] is False


def test_check_table() -> None:
    result = run("check", str(CASES / "crosswind-main-tether.toml"))
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "case rule 'equivalent': PASS" in out
    doc = next(line for line in out.splitlines() if "document" in line and "FAIL" in line)
    assert "fail" in doc


def _with_rule(text: str, rule: str) -> str:
    return text.replace("elements = 4", f'elements = 4\nrule = "{rule}"')


@pytest.mark.parametrize(
    ("rule", "code"),
    # docs/theory.md's table: on this reeling, 2D case every rule but eq. (14) meets its promises.
    [("equivalent", 0), ("document", 1), ("lever", 0), ("half", 0)],
)
def test_check_exit_code_follows_the_case_rule(tmp_path: Path, rule: str, code: int) -> None:
    result = run("check", write(tmp_path, _with_rule(HAND, rule)), "--json")
    assert result.exit_code == code, result.output
    assert json.loads(result.stdout)["passed"] is (code == 0)


def test_check_tolerance_options(tmp_path: Path) -> None:
    path = write(tmp_path, _with_rule(HAND, "document"))
    assert run("check", path, "--moment-tolerance", "1.0").exit_code == 0
    assert run("check", path, "--moment-tolerance", "0").exit_code == 2  # must be > 0


def test_check_several_cases_and_elements() -> None:
    paths = [str(p) for p in sorted(CASES.glob("*.toml"))]
    result = run("check", *paths, "--elements", "16", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert len(data) == len(paths) and all(d["n_elements"] == 16 for d in data)


def test_check_parallel_to_y(tmp_path: Path) -> None:
    text = HAND.replace(
        "[0.0, 0.0, 1.0], velocity = [-8.0, 0.0, 6.0]", "[0.0, 1.0, 0.0], velocity = [-8.0, 0.0, 6.0]"
    )
    ok = run("check", write(tmp_path, text, "a.toml"), "--json")
    assert ok.exit_code == 0, ok.output
    doc = json.loads(ok.stdout)["rules"]["document"]
    assert doc["status"] == "undefined" and "parallel to y" in doc["message"]
    assert doc["moment_residual"] is None
    bad = run("check", write(tmp_path, _with_rule(text, "document"), "b.toml"))
    assert bad.exit_code == 1 and "parallel to y" in bad.stdout


def test_check_bad_input(tmp_path: Path) -> None:
    path = write(tmp_path, HAND.replace("density = 2.0", "density = -2.0"))
    result = run("check", path, "--json")
    assert result.exit_code == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and path in lines[0] and "[air] density" in lines[0]
    assert "Traceback" not in result.stderr

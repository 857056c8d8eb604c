"""``tetherdrag convergence``: errors, observed orders, floor, elements needed, plots, CSV/JSON."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import mpmath
import numpy as np
import pytest
from conftest import CASES, WINDS, make_env, random_states, run
from numpy.testing import assert_allclose

from tetherdrag_cli.figures.convergence import convergence_figure
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.environment import PowerWind, UniformWind
from tetherdrag_cli.physics.models import QUANTITIES
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.studies.convergence import (
    DEFAULT_ELEMENTS,
    NEAR_FLOOR,
    ROUNDOFF,
    choose_fit_range,
    convergence_case,
    convergence_study,
    local_slopes,
    tolerance_key,
)

WORKED = str(CASES / "note-worked-example.toml")
CROSSWIND = str(CASES / "crosswind-main-tether.toml")
NEAR_PARALLEL = str(CASES / "near-parallel-tether.toml")


# --- the note's worked example ----------------------------------------------------------------


def test_worked_example_errors_are_exact() -> None:
    # Note, section 3: 'multi' gives m_1 = 16, m_2 = 20, m_4 = 21 against 64/3 (epsilon = 0).
    c = convergence_case(load_case(WORKED))
    n = c.sweep.n_elements
    assert n.tolist() == list(DEFAULT_ELEMENTS)
    for ne, m in ((1, 16.0), (2, 20.0), (4, 21.0)):
        i = int(np.flatnonzero(n == ne)[0])
        assert c.sweep.error["total"][i] == pytest.approx((64 / 3 - m) / (64 / 3), rel=1e-13)
    # Every N_E in closed form: the integrand 64 phi^2 (total) and 64 phi^3 (first moment) are
    # polynomials, so the midpoint rule's error is exactly h^2/24 [f'] (Euler-Maclaurin, no higher
    # terms): D* - D_N = 16/3 h^2, M1* - M1_N = 8 h^2. With F_u = M1, F_l = D - M1 and
    # tau = L (M1 - D/2) here, normalised by |D*| = 64/3: total 1/(4N^2), upper 3/(8N^2),
    # lower 1/(8N^2), moment 1/(4N^2). atol: the kernels' round-off (ROUNDOFF).
    expected = {"total": 1 / 4, "upper": 3 / 8, "lower": 1 / 8, "moment": 1 / 4}
    for q, k in expected.items():
        assert_allclose(c.sweep.error[q], k / n.astype(float) ** 2, rtol=1e-12, atol=ROUNDOFF)
    # Order 2 exactly (the errors are an exact power law; round-off moves the fit by < 1e-6).
    assert c.fit.fit_range == (1, 1024) and c.fit.stable
    for q in QUANTITIES:
        assert c.fit.order[q] == pytest.approx(2.0, abs=1e-6)
    # Richardson with p = 2 is exact for these polynomials: it reproduces the reference.
    assert c.richardson is not None
    assert max(c.richardson.difference.values()) < 1e-12
    assert_allclose(c.richardson.values["total"], [64 / 3, 0, 0], atol=1e-12)
    # epsilon = 0: no smoothing bias; the reference's own estimate is at round-off.
    assert all(np.all(c.sweep.smoothing_bias[q] == 0.0) for q in QUANTITIES)
    assert c.reference.error_estimate < 1e-15 and c.reference.converged


def test_worked_example_elements_needed() -> None:
    # The largest error is the upper node's, 3/(8 N^2) (above): below 1e-2 from N = 6.12, 1e-3
    # from 19.4, 1e-4 from 61.2: the smallest integers are 7, 20 and 62 (not the sweep's 8, 32, 64).
    c = convergence_case(load_case(WORKED))
    assert [(e.tolerance, e.n_elements, e.exact, e.extrapolated) for e in c.needed] == [
        (1e-2, 7, True, False),
        (1e-3, 20, True, False),
        (1e-4, 62, True, False),
    ]
    assert all(e.exceeded_again_at is None and e.quantity == "all" for e in c.needed)
    # A sweep that stops at 8: 1e-3 and 1e-4 lie beyond it. The error model (order 2 predicted,
    # C N^-2 fitted) predicts ceil(sqrt(375)) = 20 and ceil(sqrt(3750)) = 62, and evaluating
    # the model there confirms them.
    short = convergence_case(load_case(WORKED), [1, 2, 4, 8])
    assert [(e.n_elements, e.exact, e.extrapolated, e.predicted) for e in short.needed] == [
        (7, True, False, None),
        (20, True, True, 20),
        (62, True, True, 62),
    ]
    # Per quantity: the lower node's error is 1/(8 N^2): 1e-2 from N = 3.54, so 4.
    lower = convergence_case(load_case(WORKED), tolerances=[1e-2], quantity="lower")
    assert (lower.needed[0].n_elements, lower.needed[0].quantity) == (4, "lower")


# --- orders on smooth and singular cases -------------------------------------------------------


@pytest.mark.parametrize("wind", ["uniform", "power", "log"])
def test_smooth_random_cases_have_order_two(rng: np.random.Generator, wind: str) -> None:
    # Generic segments above the ground: the drag density is smooth along the segment (the apparent
    # velocity is neither zero nor parallel to the tether), so the midpoint rule is of order 2
    # (docs/theory.md). The issue asks for 2 within 0.05.
    states = random_states(rng, 4)
    for i in range(len(states)):
        c = convergence_study(states.take([i]), make_env(WINDS[wind]))
        assert c.fit.stable, c.fit.reason
        for q in QUANTITIES:
            assert abs(c.fit.order[q] - 2.0) < 0.05, (i, q, c.fit.order[q], c.fit.fit_range)


def _power_law_exact_errors(n_elements: np.ndarray, beta: float) -> dict[str, np.ndarray]:
    """Exact normalised errors of the vertical tether at rest in a power-law wind from the ground.

    The drag density is ``f = K phi^beta`` (beta = 2 alpha) along the wind, perpendicular to the
    tether, so ``D* = K/(1+beta)``, ``M1* = K/(2+beta)`` and the midpoint sums are Hurwitz zeta
    functions: ``sum_{k<N} (k+1/2)^s = zeta(-s, 1/2) - zeta(-s, N+1/2)``. Node forces as in the
    worked example: ``F_u = M1``, ``F_l = D - M1``, ``tau = L (M1 - D/2)``. 30 digits (mpmath).
    """
    out: dict[str, list[float]] = {q: [] for q in QUANTITIES}
    with mpmath.workdps(30):
        b = mpmath.mpf(beta)
        d_ref, m_ref = 1 / (1 + b), 1 / (2 + b)
        for n in n_elements:
            h = mpmath.mpf(1) / int(n)
            d = h ** (1 + b) * (mpmath.zeta(-b, 0.5) - mpmath.zeta(-b, int(n) + 0.5))
            m = h ** (2 + b) * (mpmath.zeta(-1 - b, 0.5) - mpmath.zeta(-1 - b, int(n) + 0.5))
            out["total"].append(float(abs(d - d_ref) / d_ref))
            out["upper"].append(float(abs(m - m_ref) / d_ref))
            out["lower"].append(float(abs((d - m) - (d_ref - m_ref)) / d_ref))
            out["moment"].append(float(abs((m - d / 2) - (m_ref - d_ref / 2)) / d_ref))
    return {q: np.array(v) for q, v in out.items()}


def test_power_law_from_the_ground_has_a_lower_order() -> None:
    alpha, height = 0.15, 100.0
    states = SegmentStates.from_arrays([0, 0, height], [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.005)
    c = convergence_study(states, make_env(PowerWind(10.0, 10.0, alpha)))
    n = c.sweep.n_elements
    exact = _power_law_exact_errors(n, 2 * alpha)
    # The tool's errors are the exact ones up to the smoothing bias of the length,
    # (N eps)^2 / (2 L^2) <= (1024e-6)^2 / (2 * 100^2) = 5.2e-11, and the reference's estimate.
    for q in QUANTITIES:
        assert_allclose(c.sweep.error[q], exact[q], rtol=1e-9, atol=1e-10)
    # The fit range comes from the data: it ends at 1024 (no floor is near) and leaves out the
    # smallest N_E, where the h^2 term still bends the slopes of the moment (1.48 -> 1.41 from
    # N = 2 to 16 in the exact sequence).
    assert c.fit.stable and c.fit.fit_range is not None
    lo, hi = c.fit.fit_range
    assert hi == 1024 and 4 <= lo <= 64, c.fit.fit_range
    a, b = int(np.searchsorted(n, lo)), int(np.searchsorted(n, hi))
    x = np.log(n[a : b + 1].astype(float))
    for q in QUANTITIES:
        # Expected: the least-squares slope of the exact errors over the same range. The tool's
        # errors differ from them by < 1e-5 relative (above), which moves the slope by < 1e-5.
        expected = -np.polyfit(x, np.log(exact[q][a : b + 1]), 1)[0]
        assert c.fit.order[q] == pytest.approx(expected, abs=1e-4), q
    # The asymptotic order of D, F_l and tau is 1 + 2 alpha = 1.3: the error is
    # (1+beta) |zeta(-beta, 1/2)| N^-(1+beta) + O(N^-2). In the range the exact local slopes of
    # the total are 1.27..1.30 (the O(N^-2) term, relatively N^-0.7, still lowers them), hence
    # the band; the physics notes measured 1.28 (N = 256..1024) on another state from the ground.
    slopes = local_slopes(n[a : b + 1], exact["total"][a : b + 1])
    assert 1.26 < slopes.min() and slopes.max() < 1.30
    assert 1.26 < c.fit.order["total"] < 1.30
    for q in ("lower", "moment"):
        assert 1.28 < c.fit.order[q] < 1.40, q  # approach 1.3 from above (exact slopes 1.31-1.38)
    # F_u = M1, whose integrand phi^(1+beta) is less singular: its leading error is the smooth
    # h^2 term, so its order is close to 2 (exact local slopes 1.91 -> 1.98).
    assert 1.9 < c.fit.order["upper"] < 2.0


def test_oscillating_error_is_reported_as_uncertain() -> None:
    # The near-parallel case: the apparent wind is parallel to the tether mid-way, a kink of
    # l_perp (case file); the midpoint rule's error there depends on where the kink falls inside
    # its element, so the local slopes never settle and no Richardson value is given.
    c = convergence_case(load_case(NEAR_PARALLEL))
    assert not c.fit.stable and c.fit.fit_range is not None
    assert "uncertain" in c.fit.reason and "oscillate" in c.fit.reason
    assert c.is_oscillating and "parallel" in c.predicted.features
    assert c.richardson is None
    # 1e-4: every N between the sweep points 16 and 32 evaluated: the first below is 26, and the
    # error comes back above at 27 (the kink's place in its element changes with N).
    e = {x.tolerance: x for x in c.needed}[1e-4]
    assert (e.n_elements, e.exceeded_again_at) == (26, 27)
    assert e.stays_below_from is not None and e.stays_below_from > 27


def _all_clean(n: np.ndarray) -> dict[str, np.ndarray]:
    return {q: np.ones(len(n), dtype=bool) for q in QUANTITIES}


def test_fit_range_rule_on_synthetic_sequences() -> None:
    n = np.array([2**k for k in range(11)])
    # e = N^-2 (1 + 3/N): the local slope from N to 2N is 2 + log2((1 + 3/N) / (1 + 1.5/N)),
    # i.e. 2.68, 2.52, 2.35, 2.21, 2.119 (N = 16), 2.062, 2.032, 2.016, 2.008, 2.004 (N = 512).
    # From the top the spread stays <= 0.1 down to N = 32 (2.062 - 2.004) and exceeds it with
    # N = 16 (2.119 - 2.004): the range is 32..1024.
    pre = n.astype(float) ** -2 * (1 + 3 / n)
    a, b, stable, _, _ = choose_fit_range(n, {q: pre for q in QUANTITIES}, _all_clean(n))
    assert (n[a], n[b], stable) == (32, 1024, True)
    # An error alternating by +-15% around N^-2: local slopes 2 +- log2(1.15/0.85) = 2 +- 0.44,
    # never stable; the fit falls back to every clean point and says it is uncertain.
    wobble = n.astype(float) ** -2 * (1 + 0.15 * (-1.0) ** np.arange(len(n)))
    a, b, stable, _, reason = choose_fit_range(n, {q: wobble for q in QUANTITIES}, _all_clean(n))
    assert (n[a], n[b], stable) == (1, 1024, False) and "uncertain" in reason
    # The same wobble only below N = 64, with a clean power law above it: the range ends at the
    # finest clean point and reaches down to where the wobble starts (64..1024 has slopes 2).
    mixed = np.where(n >= 64, n.astype(float) ** -2, wobble)
    a, b, stable, _, _ = choose_fit_range(n, {q: mixed for q in QUANTITIES}, _all_clean(n))
    assert (n[a], n[b], stable) == (64, 1024, True)
    # Points not clean (near the floor) end the range below them.
    clean = {q: n <= 256 for q in QUANTITIES}
    a, b, stable, _, reason = choose_fit_range(n, {q: pre for q in QUANTITIES}, clean)
    assert n[b] == 256 and stable and "near the floor" in reason


# --- the floor -----------------------------------------------------------------------------------


def test_smoothing_bias_floor_is_flagged_and_excluded() -> None:
    c = convergence_case(load_case(CROSSWIND), [2**k for k in range(17)])
    s = c.sweep
    # The smoothing bias is dominated by the (N_E eps)^2 of the length (eq. 9 summed): it grows
    # like N_E^2, i.e. 4x per doubling, once above round-off.
    bias = s.smoothing_bias["total"]
    ratios = bias[9:] / bias[8:-1]  # N_E >= 512
    assert np.all((3.8 < ratios) & (ratios < 4.2)), ratios
    # Above the crossing (errors ~ 0.28 N^-2, bias ~ 2e-17 N^2, so near N ~ 1e4) the errors grow
    # again: the points are at the floor, marked, and out of the fit; the fit stops before.
    assert s.status[-1] == "at floor" and s.error["total"][-1] > s.error["total"][-4]
    assert c.fit.fit_range is not None and c.fit.fit_range[1] <= 4096
    inside = s.status == "fit"
    for q in QUANTITIES:
        assert np.all(s.error[q][inside] > NEAR_FLOOR * s.floor[q][inside])
        assert abs(c.fit.order[q] - 2.0) < 0.05
    # The tolerance 1e-9 is below what any N_E reaches with this epsilon.
    (e,) = convergence_case(load_case(CROSSWIND), tolerances=[1e-9]).needed
    assert e.n_elements is None and "floor" in e.note


def test_exact_case_is_at_the_floor_everywhere() -> None:
    # A tether at rest in uniform wind: the drag density is constant, so the midpoint rule is
    # exact and every error is round-off: no order is fitted, N_E = 1 suffices.
    states = SegmentStates.from_arrays([30, 0, 100], [0, 0, 50], [0, 0, 0], [0, 0, 0], 0.005)
    c = convergence_study(states, make_env(UniformWind(10.0)))
    assert set(c.sweep.status) == {"at floor"}
    assert c.fit.fit_range is None and all(math.isnan(c.fit.order[q]) for q in QUANTITIES)
    assert [e.n_elements for e in c.needed] == [1, 1, 1]


def test_zero_drag_gives_undefined_errors() -> None:
    # No wind, tether at rest: |D_ref| = 0, the normalised errors are undefined (docs/theory.md).
    states = SegmentStates.from_arrays([0, 0, 100], [0, 0, 50], [0, 0, 0], [0, 0, 0], 0.005)
    c = convergence_study(states, make_env(UniformWind(0.0)))
    assert set(c.sweep.status) == {"undefined"} and c.fit.fit_range is None
    assert all(e.n_elements is None for e in c.needed)


def test_reference_tightens_itself() -> None:
    # Started at a loose tolerance, the reference must be tightened until its estimate is at
    # least NEAR_FLOOR times below the smallest error of the sweep; the errors then agree with
    # those against the default reference to well within that margin.
    case = load_case(NEAR_PARALLEL)
    assert case.states is not None
    loose = convergence_study(case.states, case.environment, epsilon=case.epsilon, rtol=1e-6)
    default = convergence_case(case)
    assert loose.reference.tightened and not default.reference.tightened
    smallest = min(float(np.nanmin(loose.sweep.error[q])) for q in QUANTITIES)
    assert loose.reference.error_estimate * NEAR_FLOOR <= smallest
    for q in QUANTITIES:
        assert_allclose(loose.sweep.error[q], default.sweep.error[q], rtol=1e-2)


# --- elements needed -----------------------------------------------------------------------------


@pytest.mark.parametrize("path", sorted(str(p) for p in CASES.glob("*.toml")))
def test_elements_needed_is_monotone_in_the_tolerance(path: str) -> None:
    # A smaller tolerance never needs fewer elements ('none' counts as infinitely many).
    tolerances = [10.0**-k for k in range(1, 11)] + [3e-3, 3e-5]
    c = convergence_case(load_case(path), tolerances=tolerances)
    answers = sorted(((e.tolerance, e.n_elements) for e in c.needed), reverse=True)
    counts = [math.inf if n is None else n for _, n in answers]
    assert counts == sorted(counts), answers
    # and every evaluated answer does meet its tolerance
    for e in c.needed:
        if e.n_elements is not None and e.exact:
            assert e.error is not None and e.error <= e.tolerance


def test_tolerance_key() -> None:
    assert [tolerance_key(t) for t in (1e-2, 1e-3, 1e-4, 2.5e-4, 0.5)] == [
        "1e-2",
        "1e-3",
        "1e-4",
        "2.5e-4",
        "5e-1",
    ]


# --- the command line ----------------------------------------------------------------------------


def test_json_contract() -> None:
    result = run("convergence", CROSSWIND, "--json")
    assert result.exit_code == 0, result.output
    assert result.stderr == ""  # no progress bar: --json, and stderr is not a terminal
    data = json.loads(result.stdout)
    assert data["case"] == "crosswind-main-tether"
    assert [r["n_elements"] for r in data["rows"]] == list(DEFAULT_ELEMENTS)
    for row in data["rows"]:
        assert set(row["error"]) == set(QUANTITIES)
        assert all(isinstance(v, float) for v in row["error"].values())
    assert set(data["observed_order"]) == set(QUANTITIES)
    assert all(abs(p - 2.0) < 0.05 for p in data["observed_order"].values())  # smooth: order 2
    n_min, n_max = data["fit_range"]
    assert 1 <= n_min < n_max <= 1024
    assert set(data["elements_needed"]) == {"1e-2", "1e-3", "1e-4"}
    for entry in data["elements_needed"].values():
        assert isinstance(entry["n_elements"], int) and isinstance(entry["extrapolated"], bool)
        assert entry["exact"] is True and entry["quantity"] == "all"
    assert data["predicted_order"]["value"] == dict.fromkeys(QUANTITIES, 2.0)
    assert "z0" in data["predicted_order"]["cause"]  # the log wind's z0 inside the segment
    assert data["oscillating"] is False
    assert 0 < data["reference"]["error_estimate"] < 1e-12


def test_csv_and_json_agree(tmp_path: Path) -> None:
    out = tmp_path / "conv.csv"
    result = run("convergence", CROSSWIND, NEAR_PARALLEL, "--json", "--csv", str(out), "-s", "1..256")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    expected = [(d["case"], r) for d in data for r in d["rows"]]
    assert len(rows) == len(expected) == 2 * 9
    for row, (case, r) in zip(rows, expected, strict=True):
        assert row["case"] == case and int(row["n_elements"]) == r["n_elements"]
        assert row["status"] == r["status"]
        for q in QUANTITIES:  # full precision in both: equal, not just close
            assert float(row[f"error_{q}"]) == r["error"][q]
            assert float(row[f"floor_{q}"]) == r["floor"][q]


def test_table_is_self_explanatory() -> None:
    result = run("convergence", CROSSWIND, "--sweep", "1..16384")
    assert result.exit_code == 0, result.output
    out = result.stdout
    for words in (
        "N_E",
        "split = single",
        "total D",
        "upper F_u",
        "lower F_l",
        "moment tau",
        "floor",
        "AT FLOOR",
        "observed p",
        "predicted",
        "fit range: N_E 1..2048",
        "Richardson",
        "smallest N_E with every error below the tolerance",
        "reference: adaptive Gauss-Kronrod, error estimate",
    ):
        assert words in out, words


@pytest.mark.parametrize(("suffix", "magic"), [(".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<svg")])
def test_plot_file_is_a_valid_image(tmp_path: Path, suffix: str, magic: bytes) -> None:
    path = tmp_path / f"conv{suffix}"
    result = run("convergence", WORKED, CROSSWIND, "--plot", str(path))
    assert result.exit_code == 0, result.output
    head = path.read_bytes()[:400]
    if suffix == ".svg":
        assert head.startswith(b"<?xml") and magic in head
    else:
        assert head.startswith(magic)


def test_plot_dir_writes_one_figure_per_case(tmp_path: Path) -> None:
    result = run(
        "convergence", WORKED, CROSSWIND, "--plot-dir", str(tmp_path / "figs"), "--plot-format", "svg"
    )
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == ["crosswind-main-tether.svg", "note-worked-example.svg"]


def test_figure_has_one_line_per_quantity() -> None:
    results = [(load_case(p).name, convergence_case(load_case(p))) for p in (WORKED, NEAR_PARALLEL)]
    fig = convergence_figure(results)
    panels = [ax for ax in fig.axes if ax.get_lines()]
    assert len(panels) == 2  # one panel per case (each with a legend column beside it)
    for ax, (name, c) in zip(panels, results, strict=True):
        gids = [str(line.get_gid()) for line in ax.get_lines()]
        assert sorted(g for g in gids if g.startswith("error:")) == sorted(f"error:{q}" for q in QUANTITIES)
        assert sorted(g for g in gids if g.startswith("fit:")) == sorted(f"fit:{q}" for q in QUANTITIES)
        # the reference's estimate: a line, or (far below the data) a legend entry saying so
        texts = [t.get_text() for a in fig.axes for leg in _legends(a) for t in leg.get_texts()]
        assert "floor:reference" in gids or any("(below the axis)" in t for t in texts)
        # each tolerance a horizontal line, each answer a marker on it
        tols = [e.tolerance for e in c.needed]
        assert sorted(g for g in gids if g.startswith("tolerance:")) == sorted(
            f"tolerance:{t:g}" for t in tols
        )
        for e in c.needed:
            (mark,) = [line for line in ax.get_lines() if line.get_gid() == f"needed:{e.tolerance:g}"]
            assert mark.get_xdata()[0] == e.n_elements and mark.get_ydata()[0] == e.tolerance
        # the y range is clipped: at most a decade below the smallest error or tolerance
        smallest = min(min(float(np.nanmin(c.sweep.error[q])) for q in QUANTITIES), *tols)
        assert ax.get_ylim()[0] >= smallest / 10.0**1.01
        assert "predicted" in ax.get_title(loc="left")  # the conditions, under the title
        assert ax.figure.get_suptitle().startswith(name)  # the panel's title: the case's name
        assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
        assert "N_E" in ax.get_xlabel() and "error" in ax.get_ylabel()
        # the data line of each quantity holds the sweep's errors
        for line in ax.get_lines():
            gid = str(line.get_gid())
            if gid.startswith("error:"):
                assert_allclose(np.asarray(line.get_ydata(), dtype=float), c.sweep.error[gid.split(":")[1]])
        # the fitted slope is in the legend: the key axes beside the panel holds the labels
    labels = [t.get_text() for ax in fig.axes for leg in _legends(ax) for t in leg.get_texts()]
    # the worked example's fitted and predicted orders
    assert "total D: slope -2.00 fitted, -2 predicted" in labels


def _legends(ax):
    from matplotlib.legend import Legend

    return [a for a in ax.get_children() if isinstance(a, Legend)]


def test_near_parallel_figure_shows_the_smoothing_floor() -> None:
    fig = convergence_figure([("np", convergence_case(load_case(NEAR_PARALLEL)))])
    gids = [str(line.get_gid()) for line in fig.axes[0].get_lines()]
    assert "floor:smoothing" in gids


BAD_OPTIONS = {
    "sweep zero": (["--sweep", "0"], "--sweep: '0' is not a positive integer"),
    "sweep word": (["--sweep", "many"], "--sweep: 'many' is not a positive integer"),
    "sweep range": (["-s", "8..2"], "--sweep: '8..2'"),
    "sweep too many": (["--sweep", "2000000"], "--sweep: '2000000' is out of range 1..1000000"),
    "sweep as typed": (["--sweep", "1, 2,x "], "--sweep: 'x ' is not a positive integer"),
    "elements alias": (["--elements", "many"], "--elements: 'many' is not a positive integer"),
    "sweep twice": (["--elements", "1..8", "--sweep", "1..8"], "--elements: give the sweep once"),
    "tolerance negative": (["--tolerance", "-1e-3"], "--tolerance: '-1e-3' must be a finite number > 0"),
    "tolerance word": (["--tolerance", "1e-3,tight"], "--tolerance: 'tight' is not a number"),
    "tolerance nan": (["--tolerance", "nan"], "--tolerance: 'nan' must be a finite number > 0"),
    "quantity": (["--quantity", "kite"], "--quantity: 'kite' is not one of total, upper, lower, moment, all"),
    "rule": (["--rule", "magic"], "--rule: unknown split rule 'magic'"),
    "plot suffix": (["--plot", "conv.gif"], "unknown plot format '.gif'"),
    "plot no suffix": (["--plot", "conv"], "unknown plot format '(no suffix)'"),
    "plot format": (["--plot-dir", "figs", "--plot-format", "bmp"], "--plot-format: unknown format 'bmp'"),
    # A missing directory is created (docs/outputs.md); a file where a directory should be is not.
    "csv directory": (
        ["--csv", f"{WORKED}/c.csv"],
        f"--csv: cannot write {WORKED}/c.csv: {WORKED} is not a directory",
    ),
}


@pytest.mark.parametrize("label", sorted(BAD_OPTIONS))
def test_bad_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, label: str) -> None:
    monkeypatch.chdir(tmp_path)
    args, message = BAD_OPTIONS[label]
    result = run("convergence", WORKED, *args)
    assert result.exit_code == 2, (label, result.output)
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not list(tmp_path.iterdir())  # nothing computed, nothing written


def test_bad_case_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(WORKED).read_text().replace("cd = 1.0", "cd = -1.0"))
    result = run("convergence", WORKED, str(bad), "--json")
    assert result.exit_code == 2 and result.stdout == ""
    assert "bad.toml: [drag] cd: must be > 0" in result.stderr
    assert run("convergence", str(tmp_path / "missing.toml")).exit_code == 2


def test_tolerances_repeatable_and_comma_separated() -> None:
    result = run("convergence", WORKED, "-t", "1e-2,1e-5", "-t", "2.5e-4", "--json")
    assert result.exit_code == 0, result.output
    assert list(json.loads(result.stdout)["elements_needed"]) == ["1e-2", "1e-5", "2.5e-4"]


def test_elements_range_and_n1_row() -> None:
    result = run("convergence", WORKED, "--sweep", "16..128,3", "--json")
    data = json.loads(result.stdout)
    # N_E = 1, the row of 'split' and 'single', is always there
    assert [r["n_elements"] for r in data["rows"]] == [1, 3, 16, 32, 64, 128]
    assert data["rows"][0]["model"] == "split = single"


def test_help_has_an_example() -> None:
    result = run("convergence", "--help")
    assert result.exit_code == 0 and "Example:" in result.output and "--plot-dir" in result.output


def test_elements_is_a_deprecated_alias_of_sweep() -> None:
    new = run("convergence", WORKED, "--sweep", "1..64", "--json")
    old = run("convergence", WORKED, "-n", "1..64", "--json")
    assert new.exit_code == old.exit_code == 0
    assert json.loads(new.stdout) == json.loads(old.stdout)

    # Besides the worked example's plausibility warnings (d = 1 m, rho = 2 kg/m^3), the old
    # spelling adds exactly the deprecation note.
    def notes(stderr: str) -> list[str]:
        return [ln for ln in stderr.strip().splitlines() if not ln.startswith("warning:")]

    assert notes(new.stderr) == []
    assert notes(old.stderr) == ["note: --elements/-n LIST is deprecated in convergence; use --sweep/-s LIST"]


def test_quantity_option_answers_per_quantity() -> None:
    # The worked example's errors are k/N^2 with k = 3/8 (upper), 1/8 (lower), 1/4 (total,
    # moment), test above: 1.1e-2 is met from N = ceil(sqrt(k / 1.1e-2)) (1e-2 would put the
    # total's answer exactly on the tolerance, at the mercy of rounding).
    for q, n in (("upper", 6), ("lower", 4), ("total", 5), ("moment", 5), ("all", 6)):
        result = run("convergence", WORKED, "-t", "1.1e-2", "--quantity", q, "--json")
        entry = json.loads(result.stdout)["elements_needed"]["1.1e-2"]
        assert (entry["n_elements"], entry["quantity"], entry["exact"]) == (n, q, True), q


def test_plot_of_zero_drag_is_one_line(tmp_path: Path) -> None:
    case = tmp_path / "calm.toml"
    case.write_text(Path(WORKED).read_text().replace("[segment]", "[segment]", 1))
    text = Path(WORKED).read_text()
    # no wind and a tether at rest: the reference drag is zero (docs/theory.md)
    import re

    text = re.sub(r"velocity = \[[^\]]*\]", "velocity = [0.0, 0.0, 0.0]", text)
    case.write_text(text)
    result = run("convergence", str(case), "--plot", str(tmp_path / "z.png"))
    assert result.exit_code == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "the reference drag is zero" in lines[0], lines
    assert not (tmp_path / "z.png").exists()

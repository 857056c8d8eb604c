"""Drag-coefficient correlations against their sources, the out-of-range flags, the [drag] keys
of a case, and the curves ``tetherdrag cd`` shows (the command itself:
tests/cli/test_cli_drag_coefficient.py)."""

from __future__ import annotations

import math
from pathlib import Path

import mpmath
import numpy as np
import pytest
from conftest import DRAG_CASE as BASE
from independent_env import awebox_cd, white_cd
from numpy.testing import assert_allclose

from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.physics.drag_coefficient import (
    ACHENBACH_1968,
    AWEBOX_PIECES,
    AweboxPiecewise,
    TableCorrelation,
    White,
    correlation_curve,
    outside_validity,
)
from tetherdrag_cli.physics.environment import Environment, UniformAir, UniformWind
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.segment import SegmentStates

# --- awebox-piecewise --------------------------------------------------------------------------

# The fits of awebox's get_roshko_unitstep (coefficients.py, commit e99339e), evaluated by hand
# in the middle of each piece's interval of log10 Re: with sharp steps (smoothing 1e-12) the blend
# is the piece itself there. C_D = slope Re + offset, or 100/Re for the first piece.
AWEBOX_MIDPOINTS = [
    (10.0, 100.0 / 10.0),  # log Re = 1: 'stokes' 100/Re
    (1e3, 1.0),  # log Re = 3: 'laminar'
    (10**4.15, 1.02198077356237e-5 * 10**4.15 + 1.01141242),  # 'lamsep'
    (10**4.78, -1.03659206648679e-7 * 10**4.78 + 1.2046901692),  # 'level'
    (10**5.5, -3.28441892597317e-6 * 10**5.5 + 1.8415437577),  # 'transition'
    (10**6.37, 7.10799367510221e-8 * 10**6.37 + 0.2824178662),  # 'turbsep'
    (10**8.5, 0.8),  # 'final'
]


@pytest.mark.parametrize(("re", "expected"), AWEBOX_MIDPOINTS)
def test_awebox_pieces_with_sharp_steps(re: float, expected: float) -> None:
    # Leakage of the neighbours with w = 1e-12 is ~ w / (pi * 0.15 decades) ~ 1e-12, times a
    # neighbour's value (at most ~1e3 for 'lamsep' at Re = 10^8.5): 1e-8 relative at worst.
    assert_allclose(AweboxPiecewise(1e-12)(re), expected, rtol=1e-8)


def test_awebox_piece_table_is_the_source() -> None:
    # The interval bounds of get_roshko_unitstep: 0, 2, 4, 4.3, 5.26, 5.74, 7, 10 (log10 Re).
    bounds = [p[0] for p in AWEBOX_PIECES] + [AWEBOX_PIECES[-1][1]]
    assert bounds == [0.0, 2.0, 4.0, 4.3, 5.26, 5.74, 7.0, 10.0]
    assert all(AWEBOX_PIECES[k][1] == AWEBOX_PIECES[k + 1][0] for k in range(len(AWEBOX_PIECES) - 1))


@pytest.mark.parametrize("smoothing", [0.1, 0.02, 0.5])
def test_awebox_blend_against_an_independent_evaluation(smoothing: float) -> None:
    # awebox's formula (sum of arctan-stepped pieces) re-typed in tests/independent_env.py and
    # evaluated in 30 digits; the vectorised float version agrees to round-off. Each weight is a
    # difference of two steps near 1 (absolute error ~ 2 ulp) times a fit that grows with Re
    # ('lamsep' is ~1e4 at Re = 1e9), so the bound is 4 eps sum_k |C_k(Re)| absolute, plus
    # 4 eps relative.
    re = np.logspace(0.0, 9.0, 91)
    ours = AweboxPiecewise(smoothing)(re)
    with mpmath.workdps(30):
        theirs = np.array([float(awebox_cd(mpmath.mpf(float(r)), smoothing)) for r in re])
    pieces = sum(
        np.abs(offset / re if slope is None else slope * re + offset) for _, _, slope, offset in AWEBOX_PIECES
    )
    eps = np.finfo(float).eps
    assert np.all(np.abs(ours - theirs) <= 4 * eps * (pieces + np.abs(theirs)))


def test_awebox_default_smoothing_values() -> None:
    # Values at awebox's default w = 0.1, as the formula gives them (independent evaluation above);
    # written down because they show the blend's leakage: 0.967 at Re = 1e3, not the piece's 1.
    cd = AweboxPiecewise()(np.array([1e3, 1e4, 1e5]))
    assert_allclose(cd, [0.96690, 1.03877, 1.17680], atol=5e-5)
    with pytest.raises(ValueError):
        AweboxPiecewise(0.0)


# --- White -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("re", "expected"),
    # F. M. White's fit C_D = 1 + 10 Re^(-2/3) at Reynolds numbers whose 2/3 power is exact:
    [
        (1.0, 11.0),
        (8.0, 3.5),
        (125.0, 1.4),
        (1000.0, 1.1),
        (8000.0, 1.025),
        (1e5 * 0.125 * 8, 1.0 + 10.0 / 1e5 ** (2 / 3)),
    ],
)
def test_white_closed_form(re: float, expected: float) -> None:
    assert_allclose(White()(re), expected, rtol=1e-15)
    assert_allclose(float(white_cd(mpmath.mpf(re))), expected, rtol=1e-15)


def test_white_against_achenbach() -> None:
    # The docstring's claim, checked against the Achenbach (1968) points with Re <= 2e5 (White's
    # range): 4 to 21 % below the four points under 1.5e5, +10 % and +34 % at the two at the onset
    # of the drag crisis (1.77e5, 1.89e5). Data: awebox's listing of Achenbach's fig. 9.
    re = np.array(ACHENBACH_1968.reynolds)
    cd = np.array(ACHENBACH_1968.cd)
    sub = re <= 2e5
    ratio = White()(re[sub]) / cd[sub] - 1
    assert sub.sum() == 6
    assert np.all((ratio[:4] > -0.21) & (ratio[:4] < -0.036))
    assert_allclose(ratio[4:], [0.0985, 0.335], atol=5e-4)


def test_achenbach_points_as_listed() -> None:
    # awebox lists 31 points, 3.9377e4 < Re < 4.8157e6 (its comment: "data 39376 < Re < 4815676").
    assert len(ACHENBACH_1968.reynolds) == len(ACHENBACH_1968.cd) == 31
    assert math.isclose(ACHENBACH_1968.reynolds[0], 39376.9444845985)
    assert math.isclose(ACHENBACH_1968.reynolds[-1], 4815676.41745568)


# --- table -------------------------------------------------------------------------------------


def test_table_interpolates_in_log_re() -> None:
    # Points (1e2, 2), (1e4, 1): at the geometric mean 1e3 the value is the arithmetic mean 1.5;
    # at 10^2.5 it is 2 - 0.25 = 1.75 (linear in log10 Re); the nodes are reproduced exactly.
    table = TableCorrelation((1e2, 1e4), (2.0, 1.0))
    assert_allclose(table(np.array([1e2, 10**2.5, 1e3, 1e4])), [2.0, 1.75, 1.5, 1.0], rtol=1e-15)
    # beyond the ends: held, and flagged
    assert_allclose(table(np.array([1.0, 1e6])), [2.0, 1.0])
    assert outside_validity(table, [1.0, 1e2, 1e4, 1e6]).tolist() == [True, False, False, True]


@pytest.mark.parametrize(
    ("reynolds", "cd", "message"),
    [
        ((1e3,), (1.0,), "at least two"),
        ((1e3, 1e3), (1.0, 1.0), "strictly increasing"),
        ((0.0, 1.0), (1.0, 1.0), "> 0"),
    ],
)
def test_table_rejects_bad_points(reynolds, cd, message) -> None:
    with pytest.raises(ValueError, match=message):
        TableCorrelation(reynolds, cd)


def test_validity_ranges() -> None:
    assert AweboxPiecewise().valid_reynolds == (1.0, 1e7)
    assert White().valid_reynolds == (1.0, 2e5)
    assert outside_validity(White(), [math.nan]).tolist() == [True]


# --- out-of-range flags in an evaluation ---------------------------------------------------------


def _thick_fast(speed_top: float) -> tuple[SegmentStates, Environment]:
    # A 5 cm cylinder, lower node at rest in zero wind, upper node at speed_top perpendicular to it:
    # Re = rho |u_a| d / mu = 1.225 * 0.05 / 1.789e-5 * v = 3423.7 v, linear along the segment.
    states = SegmentStates.from_arrays([0, 0, 100], [0, 0, 0], [-speed_top, 0, 0], [0, 0, 0], 0.05)
    return states, Environment(UniformWind(0.0), UniformAir(1.225, 1.789e-5), White())


def test_out_of_range_elements_are_counted() -> None:
    # v = 100 m/s: Re from 0 to 3.42e5; White's range ends at 2e5, so elements with midpoint
    # speed > 2e5 / 3423.7 = 58.4 m/s are out: N_E = 10, midpoints 5, 15, ..., 95 m/s: 4 of them
    # (65, 75, 85, 95 m/s, Re 2.23e5 to 3.25e5). 'split'/'single' (50 m/s) are in range; the
    # upper node (quarter) is out; the reference sampled: phi > 0.584.
    states, env = _thick_fast(100.0)
    ev = evaluate_states(states, env, n_elements=10, epsilon=0.0)
    re_per_speed = 1.225 * 0.05 / 1.789e-5
    multi = ev.reynolds["multi"]
    assert multi.points == 10 and int(multi.out_of_range[0]) == 4
    assert_allclose([multi.low[0], multi.high[0]], [65 * re_per_speed, 95 * re_per_speed], rtol=1e-12)
    assert int(ev.reynolds["split"].out_of_range[0]) == 0 and math.isnan(ev.reynolds["split"].low[0])
    assert int(ev.reynolds["quarter"].out_of_range[0]) == 1
    ref = ev.reynolds["reference"]
    assert ref.sampled and int(ref.out_of_range[0]) == int(
        np.sum(np.linspace(0, 1, 257) * 100 * re_per_speed > 2e5)
    )
    # the values are the correlation's formula all the same (never clamped)
    assert np.isfinite(ev.models["multi"].forces.total).all()


def test_no_flags_for_the_constant_model() -> None:
    states, _ = _thick_fast(100.0)
    env = Environment(UniformWind(0.0), UniformAir(), __import__("tetherdrag_cli").ConstantDragCoefficient())
    ev = evaluate_states(states, env, 4)
    assert ev.reynolds == {} and ev.correlation is None


# --- case keys ---------------------------------------------------------------------------------


def _case(tmp_path: Path, drag: str):
    path = tmp_path / "c.toml"
    path.write_text(BASE + drag)
    return path


def test_reynolds_cases(tmp_path: Path) -> None:
    env = load_case(_case(tmp_path, 'model = "reynolds"\ncorrelation = "awebox-piecewise"\n')).environment
    assert env.drag_coefficient == AweboxPiecewise(0.1)
    env = load_case(
        _case(tmp_path, 'model = "reynolds"\ncorrelation = "awebox-piecewise"\nsmoothing = 1e-3\n')
    ).environment
    assert env.drag_coefficient == AweboxPiecewise(1e-3)
    env = load_case(
        _case(tmp_path, 'model = "reynolds"\ncorrelation = "table"\npoints = [[1e3, 1.0], [1e5, 1.2]]\n')
    ).environment
    assert env.drag_coefficient == TableCorrelation((1e3, 1e5), (1.0, 1.2))


# --- the curves of tetherdrag cd ---------------------------------------------------------------


def test_white_curve_at_half_decades() -> None:
    # What `tetherdrag cd -c white --range 10 1e6 --json` shows (its grid and document:
    # tests/cli/test_cli_drag_coefficient.py): White (1 + 10 Re^(-2/3)), valid 1 <= Re <= 2e5.
    re = 10.0 ** (np.arange(2.0, 13.0) / 2)  # the half decades from 10 to 1e6, as `cd` builds them
    white = correlation_curve("white", White(), re)
    assert list(white.valid) == [1.0, 2e5]
    assert_allclose(white.cd, 1 + 10 * np.array(re) ** (-2 / 3), rtol=1e-15)
    assert white.in_range.tolist() == [r <= 2e5 for r in re]

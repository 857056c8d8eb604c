"""The reference splits at the features of C_D(Re), and its error estimate is honest there.

The oracle is scipy's QUADPACK ``quad`` on an integrand written here from the note's formulas
(``f = C_D(Re) rho/2 |u_a| u_a d l_perp``, ``l_perp = |t x u_a| / |u_a|``), split at the
positions where the Reynolds number meets the table's points, which this file computes in
closed form: the states are chosen so that ``|u_a(phi)|`` is known analytically (uniform air
and wind, node velocities along x and y), and ``Re = k |u_a|`` with ``k = rho d / mu``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from tetherdrag_cli.physics.drag_coefficient import AweboxPiecewise, TableCorrelation
from tetherdrag_cli.physics.environment import Environment, UniformAir, UniformWind
from tetherdrag_cli.physics.reference import reference_load, reynolds_feature_positions
from tetherdrag_cli.physics.segment import SegmentStates

RHO, MU, D = 1.225, 1.789e-5, 0.004
K = RHO * D / MU  # Re per m/s of apparent speed [s/m]
T = np.array([100.0, 0.0, 100.0])  # segment vector of every state here [m]


def _speed(phi: float, u: float, a: float, w: float) -> float:
    """|u_a| for wind u along x, upper node moving at -a along x, lower at rest, and a
    constant side component w: u_a = (u + a phi, w, 0)."""
    return math.hypot(u + a * phi, w)


def _crossings(re_points: list[float], u: float, a: float, w: float) -> list[float]:
    """Closed form: (u + a phi)^2 + w^2 = (Re_k / K)^2, roots in (0, 1)."""
    out = []
    for re in re_points:
        s2 = (re / K) ** 2 - w * w
        if s2 <= 0:
            continue
        for root in (math.sqrt(s2), -math.sqrt(s2)):
            phi = (root - u) / a
            if 0 < phi < 1:
                out.append(phi)
    if 0 < -u / a < 1:
        out.append(-u / a)  # the minimum of |u_a|
    return sorted(out)


def _oracle(cd, u: float, a: float, w: float, points: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """D* and M1* (x and y components) by scipy quad split at ``points``."""

    def f(phi: float, k: int, weight: bool) -> float:
        ua = np.array([u + a * phi, w, 0.0])
        s = float(np.linalg.norm(ua))
        if s == 0.0:
            return 0.0
        l_perp = float(np.linalg.norm(np.cross(T, ua))) / s
        value = float(cd(K * s)) * RHO / 2 * s * ua[k] * D * l_perp
        return value * phi if weight else value

    out = []
    for weight in (False, True):
        row = []
        for k in (0, 1):
            val, _ = quad(
                f, 0.0, 1.0, args=(k, weight), points=points or None, limit=2000, epsabs=0, epsrel=1e-12
            )
            row.append(val)
        out.append(row)
    return np.array(out[0]), np.array(out[1])


def _states(u: float, a: float, w: float) -> tuple[SegmentStates, Environment]:
    # wind (u, w, 0) (w along y, in the uniform wind's direction), upper node at (-a, 0, 0)
    speed = math.hypot(u, w)
    wind = UniformWind(speed, (u / speed, w / speed, 0.0)) if speed > 0 else UniformWind(0.0)
    states = SegmentStates.from_arrays(T, [0, 0, 0], [-a, 0, 0], [0, 0, 0], D)
    return states, wind  # type: ignore[return-value]


def _peak_table(centre_re: float, width: float, height: float) -> TableCorrelation:
    """C_D = 1 with a triangular peak (height > 1) or dip (< 1) of relative width ``width`` in Re."""
    lo, hi = centre_re * (1 - width), centre_re * (1 + width)
    return TableCorrelation((10.0, lo, centre_re, hi, 1e6), (1.0, 1.0, height, 1.0, 1.0))


# (u, a, w): |u_a| linear from 0; linear through zero (Re falls then rises); a smooth minimum
# away from zero (a side wind); a state where only part of the peak is crossed.
FLOWS = [(0.0, 15.0, 0.0), (6.0, -15.0, 0.0), (6.0, -15.0, 2.0), (0.0, 10.0, 0.0)]


@pytest.mark.parametrize("width", [0.3, 0.03, 3e-3, 3e-4])
@pytest.mark.parametrize("height", [30.0, 0.2])
@pytest.mark.parametrize("flow", FLOWS)
def test_peaks_and_dips_against_scipy_quad(
    width: float, height: float, flow: tuple[float, float, float]
) -> None:
    u, a, w = flow
    centre = 0.61 * K * 15.0  # Re at phi = 0.61 of the first flow
    cd = _peak_table(centre, width, height)
    states, wind = _states(u, a, w)
    env = Environment(wind, UniformAir(RHO, MU), cd)  # type: ignore[arg-type]
    ref = reference_load(states, env, rtol=1e-12)
    points = _crossings(list(cd.reynolds), u, a, w)
    total, first = _oracle(cd, u, a, w, points)
    scale = float(np.linalg.norm(total))
    error = (
        np.linalg.norm(ref.load.total[0, :2] - total) + np.linalg.norm(ref.load.first_moment[0, :2] - first)
    ) / scale
    # agreement to the requested tolerance (quad's own tolerance 1e-12 is of the same order),
    # and an honest estimate: the true error within it (plus quad's share), or not converged
    assert ref.converged[0]
    assert error <= 1e-11
    assert error <= ref.error_estimate[0] + 2e-12
    # the features were found where the closed form puts them
    sid, phi = reynolds_feature_positions(states, env)
    found = np.sort(phi[sid == 0])
    for p in points:
        # a smooth minimum of |u_a| (w != 0) is flat: golden section places it to ~sqrt(eps)
        # only, and nothing needs more there; crossings and a kink at u_a = 0 to round-off
        smooth_minimum = w != 0 and abs(p + u / a) < 1e-15
        assert np.min(np.abs(found - p)) < (1e-7 if smooth_minimum else 1e-12)


def test_the_narrow_peak_of_the_issue() -> None:
    # Issue 12: a narrow peak gave a reference 49 % low with an estimate of 1e-16. Width 1e-3 of
    # its Reynolds number (phi width ~1e-3), peak C_D 30 against 1 elsewhere.
    cd = _peak_table(0.61 * K * 15.0, 1e-3, 30.0)
    states, wind = _states(0.0, 15.0, 0.0)
    ref = reference_load(states, Environment(wind, UniformAir(RHO, MU), cd))  # type: ignore[arg-type]
    total, _ = _oracle(cd, 0.0, 15.0, 0.0, _crossings(list(cd.reynolds), 0.0, 15.0, 0.0))
    assert abs(ref.load.total[0, 0] - total[0]) / total[0] < 1e-11
    # the peak is worth ~2 % of the drag here: without it the answer would be visibly off
    flat = _oracle(lambda re: 1.0, 0.0, 15.0, 0.0, [])[0]
    assert abs(flat[0] - total[0]) / total[0] > 5e-3


@pytest.mark.parametrize("smoothing", [0.1, 1e-3])
def test_awebox_piecewise_blend_centres(smoothing: float) -> None:
    # The blend's steps are centred at 10^a_k; with a small smoothing they are nearly jumps.
    # The oracle splits at the positions where Re = 10^4, 10^4.3, 10^5.26 (closed form).
    cd = AweboxPiecewise(smoothing)
    u, a, w = 0.0, 100.0, 0.0  # Re from 0 to K 100 ~ 2.7e4: crosses 1, 100, 1e4, 10^4.3
    states, wind = _states(u, a, w)
    env = Environment(wind, UniformAir(RHO, MU), cd)  # type: ignore[arg-type]
    ref = reference_load(states, env, rtol=1e-12)
    points = _crossings(list(cd.feature_reynolds), u, a, w)
    assert len(points) == 4
    total, first = _oracle(cd, u, a, w, points)
    error = np.linalg.norm(ref.load.total[0, :2] - total) / np.linalg.norm(total)
    assert ref.converged[0]
    assert error <= max(ref.error_estimate[0], 1e-12) + 2e-12


def test_no_features_for_smooth_models() -> None:
    # constant C_D and White's smooth fit have no features: nothing is searched
    from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient, White

    states, wind = _states(0.0, 15.0, 0.0)
    for cd in (ConstantDragCoefficient(1.0), White()):
        sid, phi = reynolds_feature_positions(states, Environment(wind, UniformAir(RHO, MU), cd))  # type: ignore[arg-type]
        assert len(phi) == 0

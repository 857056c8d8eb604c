"""A taut tether given by its length: a few centimetres of slack over hundreds of metres, where
the tension hangs on the slack (``T ~ (L_t - c)^(-1/2)``) and Newton does not reach the shape
from the straight start; the package goes through shapes of given tension. Held to the
independent shooting solver of tests/physics/flexible_oracle.py."""

from __future__ import annotations

import functools

import numpy as np
from flexible_oracle import Tether, solve

from tetherdrag_cli import flexible_shape, load_case

#: An airborne segment in a uniform oblique wind, both nodes moving (a random state of the
#: stress round that first failed: 0.188 m of slack over a 378 m chord at 2062 N).
TAUT = {
    "segment": {
        "diameter": 0.00267630195033722,
        "upper": {
            "position": [116.6938161935186, -290.0544484146105, 349.3708211969542],
            "velocity": [9.87864158061517, 17.472382270490048, 37.58016614193474],
        },
        "lower": {
            "position": [11.075078561352626, -30.874731991510263, 94.67131727351479],
            "velocity": [14.84445473378649, -11.45176907189325, -16.88671580267857],
        },
    },
    "drag": {"cd": 1.0506447277312483, "epsilon": 1e-06},
    "air": {"density": 1.225},
    "wind": {
        "profile": "uniform",
        "speed": 6.816038374347388,
        "direction": [0.9831505644279677, -0.18279761394768998, 0.0],
    },
    "tether": {"density": 970.0, "tension": 2061.824807763365},
}


@functools.cache
def oracle() -> object:
    return solve(Tether.from_case(TAUT), tension=TAUT["tether"]["tension"])


def test_a_taut_tether_given_by_its_length_gives_the_tension_back() -> None:
    """The oracle's length at 2061.8 N given as the length: the package's tension is the oracle's
    2061.8 N to 1e-9, and the node forces are the oracle's to 1e-8 of |D_ref| (the oracle's own
    error is below 1e-10 of it)."""
    shape = oracle()
    chord = float(
        np.linalg.norm(
            np.subtract(TAUT["segment"]["upper"]["position"], TAUT["segment"]["lower"]["position"])
        )
    )
    assert 0.1 < shape.length - chord < 0.3  # centimetres of slack over 378 m: the case in point
    case = {**TAUT, "tether": {"density": 970.0, "length": shape.length}}
    result = flexible_shape(load_case(case))
    assert result.converged.tolist() == [True], result.reason
    scale = float(result.drag_scale[0])
    assert abs(result.tension_upper[0] - shape.tension) < 1e-9 * shape.tension
    assert np.linalg.norm(result.upper[0] - shape.upper) < 1e-8 * scale
    assert np.linalg.norm(result.lower[0] - shape.lower) < 1e-8 * scale
    assert result.estimate[0] < result.tolerance

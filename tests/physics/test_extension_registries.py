"""A wind profile and a C_D correlation defined here, in the test file alone, registered through
the public registries and run through ``evaluate``, ``convergence`` and ``cd`` in-process.

The physics is checked against values computed here independently: the reference total drag
against ``scipy.integrate.quad`` of the note's drag density (eq. 10 with exact norms) in this
profile and correlation; the observed order of a smooth density (2, the midpoint rule's); C_D at
a Reynolds number by hand.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import quad

from tetherdrag_cli.cli import cli
from tetherdrag_cli.physics.drag_coefficient import CORRELATIONS, CorrelationEntry
from tetherdrag_cli.physics.environment import WIND_PROFILES, read_direction
from tetherdrag_cli.physics.registry import CaseTable, Entry, positive


@dataclass(frozen=True)
class ExponentialWind:
    """``u(z) = U (1 - exp(-z / H))`` along a horizontal direction: smooth at every height."""

    speed: float
    scale_height: float
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    kink_heights: tuple[float, ...] = field(default=(), init=False)
    features: tuple[object, ...] = field(default=(), init=False)

    def velocity(self, z: ArrayLike) -> NDArray[np.float64]:
        z = np.asarray(z, dtype=float)
        u = self.speed * -np.expm1(-z / self.scale_height)
        return u[..., None] * np.asarray(self.direction, dtype=float)


def read_exponential(table: CaseTable) -> ExponentialWind:
    speed = table.number("speed", check=positive, expect="> 0 (m/s)")
    height = table.number("scale_height", 50.0, positive, "> 0 (metres)")
    return ExponentialWind(speed, height, read_direction(table))


@dataclass(frozen=True)
class SquareRootFit:
    """``C_D = a + b / sqrt(Re)``: a constant plus the laminar boundary layer's ``Re^-1/2``
    (an illustrative form with made-up coefficients, not a published fit)."""

    a: float = 1.0
    b: float = 6.0
    needs_reynolds: bool = field(default=True, init=False)
    name: str = field(default="square-root-fit", init=False)
    source: str = field(default="test: C_D = a + b Re^(-1/2)", init=False)
    valid_reynolds: tuple[float, float] = field(default=(10.0, 1e5), init=False)
    feature_reynolds: tuple[float, ...] = field(default=(), init=False)

    def __call__(self, reynolds: ArrayLike) -> NDArray[np.float64]:
        return self.a + self.b / np.sqrt(np.asarray(reynolds, dtype=float))


WIND = ExponentialWind(12.0, 40.0)
DENSITY, VISCOSITY, DIAMETER = 1.2, 1.8e-5, 0.005
LOWER, UPPER = np.array([0.0, 0.0, 20.0]), np.array([60.0, 30.0, 140.0])
UPPER_VELOCITY = np.array([0.0, 4.0, 1.0])  # the lower node at rest

CASE = f"""
name = "registered"
[segment]
diameter = {DIAMETER}
upper = {{ position = {UPPER.tolist()}, velocity = {UPPER_VELOCITY.tolist()} }}
lower = {{ position = {LOWER.tolist()} }}
[wind]
profile = "exponential"
speed = {WIND.speed}
scale_height = {WIND.scale_height}
[air]
density = {DENSITY}
viscosity = {VISCOSITY}
[drag]
model = "reynolds"
correlation = "square-root-fit"
epsilon = 0.0
"""


@pytest.fixture
def registered(tmp_path: Path) -> Iterator[Path]:
    """The two entries registered, and a case that uses them; both unregistered afterwards."""
    WIND_PROFILES.register(
        "exponential", Entry(ExponentialWind, read_exponential, ("speed", "scale_height", "direction"))
    )
    CORRELATIONS.register(
        "square-root-fit",
        CorrelationEntry(
            SquareRootFit, lambda table: SquareRootFit(), example=lambda o: ("sqrt", SquareRootFit())
        ),
    )
    path = tmp_path / "registered.toml"
    path.write_text(CASE)
    try:
        yield path
    finally:
        WIND_PROFILES.unregister("exponential")
        CORRELATIONS.unregister("square-root-fit")


def run(*args: str) -> dict:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def quad_total() -> NDArray[np.float64]:
    """The total drag [N]: the note's eq. (10) with exact norms, ``f = C_D (rho/2) d |t x u_a| u_a``,
    integrated over ``phi`` by scipy's adaptive quadrature, component by component."""
    t = UPPER - LOWER

    def density(phi: float) -> NDArray[np.float64]:
        z = LOWER[2] + phi * t[2]
        apparent = WIND.velocity(z) - phi * UPPER_VELOCITY
        speed = float(np.linalg.norm(apparent))
        cd = float(SquareRootFit()(DENSITY * speed * DIAMETER / VISCOSITY))
        return cd * 0.5 * DENSITY * DIAMETER * float(np.linalg.norm(np.cross(t, apparent))) * apparent

    return np.array(
        [quad(lambda p, k=k: density(p)[k], 0.0, 1.0, epsabs=0.0, epsrel=1e-13)[0] for k in range(3)]
    )


def test_evaluate_with_registered_models(registered: Path) -> None:
    out = run("evaluate", str(registered), "--json", "--elements", "64")
    expected = quad_total()
    # Both are adaptive quadratures of a smooth integrand at tolerance 1e-13: agreement to 1e-10.
    np.testing.assert_allclose(out["reference"]["total"], expected, rtol=1e-10)
    # The midpoint rule with 64 elements: error ~ f''/(24 N^2) ~ 1e-5 of the drag.
    np.testing.assert_allclose(out["models"]["multi"]["total"], expected, rtol=1e-4)
    # The validity check asks the registered correlation: Re = rho |u_a| d / mu ~ 4e3 here, inside.
    assert out["reynolds"]["correlation"] == "square-root-fit"
    assert out["reynolds"]["valid"] == [10.0, 1e5]
    assert out["reynolds"]["models"]["multi"]["out_of_range"] == 0 and out["warnings"] == []


def test_convergence_with_registered_models(registered: Path) -> None:
    out = run("convergence", str(registered), "--sweep", "2..256", "--json")
    # The density is smooth along the segment: the midpoint rule's order 2, predicted and observed.
    assert out["predicted_order"]["value"] == dict.fromkeys(("total", "upper", "lower", "moment"), 2.0)
    assert out["predicted_order"]["cause"].startswith("the drag density is smooth")
    for quantity, order in out["observed_order"].items():
        assert abs(order - 2.0) < 0.05, (quantity, order)


def test_cd_with_registered_correlation(registered: Path) -> None:
    out = run("cd", "--case", str(registered), "--range", "100", "1e4", "--json")
    (curve,) = out["correlations"]
    assert curve["label"] == "registered: square-root-fit"
    assert curve["valid"] == [10.0, 1e5]
    at = out["reynolds"].index(1000.0)
    assert curve["cd"][at] == pytest.approx(1.0 + 6.0 / math.sqrt(1000.0), rel=1e-14)  # by hand: 1.18974
    named = run("cd", "-c", "square-root-fit", "--range", "100", "1e4", "--json")
    assert named["correlations"][0]["label"] == "sqrt"


def test_names_come_from_the_registry(registered: Path) -> None:
    # The case reader's choices and its suggestion are the registry's names when it runs.
    misspelt = registered.with_name("misspelt.toml")
    misspelt.write_text(CASE.replace('profile = "exponential"', 'profile = "exponentail"'))
    result = CliRunner().invoke(cli, ["evaluate", str(misspelt)])
    assert result.exit_code == 2
    assert (
        "expected one of uniform, power, log, table, exponential; did you mean 'exponential'?"
        in result.output
    )

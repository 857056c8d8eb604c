"""Shared fixtures: deterministic console output, random segment states, environments."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.environment import Environment, LogWind, PowerWind, UniformAir, UniformWind
from tetherdrag_cli.physics.segment import SegmentStates

os.environ["TETHERDRAG_PLAIN"] = "1"

ROOT = Path(__file__).resolve().parent.parent
CASES = ROOT / "cases"


def make_env(wind: object = None, density: float = 1.225, cd: float = 1.0) -> Environment:
    return Environment(wind or UniformWind(10.0), UniformAir(density), ConstantDragCoefficient(cd))


def random_states(rng: np.random.Generator, m: int, above_ground: bool = True) -> SegmentStates:
    """Generic 3D segments: tens to hundreds of metres long, tens of m/s, a few mm thick."""
    ql = rng.uniform(-50, 50, (m, 3))
    qu = ql + rng.uniform(-200, 200, (m, 3))
    if above_ground:
        ql[:, 2] = rng.uniform(20, 100, m)
        qu[:, 2] = ql[:, 2] + rng.uniform(10, 300, m)
    vl = rng.uniform(-5, 5, (m, 3))
    vu = rng.uniform(-40, 40, (m, 3))
    d = rng.uniform(0.002, 0.01, m)
    return SegmentStates.from_arrays(qu, ql, vu, vl, d)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20200227)  # the note's date


WINDS = {
    "uniform": UniformWind(8.0, (0.8, 0.6, 0.0)),
    "power": PowerWind(10.0, 10.0, 0.15, (1.0, 0.0, 0.0)),
    "log": LogWind(5.0, 10.0, 0.1, (0.0, 1.0, 0.0)),
}

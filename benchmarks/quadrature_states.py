"""Errors of every quadrature rule at a fixed number of drag evaluations, on varied states.

The states (a fixed seed, printed with their numbers) mix what a pumping or dual-kite system
meets: main tethers from a ground station at rest in power-law (alpha 0.1 to 0.4), log and
uniform winds, of 50 m to 1 km, at elevations of 15 to 75 degrees, with the kite moving
crosswind at 10 to 60 m/s; secondary tethers with both nodes airborne and moving; a reeling
tether (lower node moving along it); tethers nearly parallel to the apparent wind. Reference:
the package's adaptive Gauss-Kronrod quadrature at rtol 1e-14 (split at the wind's kinks, its
own error estimate printed), which the tests pin to an independent 30-digit integration.

Run: .venv/bin/python benchmarks/quadrature_states.py [EVALUATIONS]
"""

from __future__ import annotations

import sys

import numpy as np

from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.environment import Environment, LogWind, PowerWind, UniformAir, UniformWind
from tetherdrag_cli.physics.models import evaluate_states
from tetherdrag_cli.physics.segment import SegmentStates

SEED = 20261216


def varied_states(rng: np.random.Generator) -> list[tuple[str, SegmentStates, Environment]]:
    """Thirty-two (name, state, environment) triples."""
    out = []
    air = UniformAir(1.225)
    cd = ConstantDragCoefficient(1.0)

    def add(name, qu, ql, vu, vl, d, wind):
        s = SegmentStates.from_arrays(qu, ql, vu, vl, d)
        out.append((name, s, Environment(wind, air, cd)))

    def crosswind_kite(length, elevation, speed):
        azimuth = rng.uniform(-0.5, 0.5)
        e = np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        q = length * e
        a = np.cross(e, [0.0, 0.0, 1.0])
        a /= np.linalg.norm(a)
        b = np.cross(e, a)
        angle = rng.uniform(0, 2 * np.pi)
        v = speed * (np.cos(angle) * a + np.sin(angle) * b) + rng.uniform(-2, 4) * e
        return q, v

    # main tethers from a ground station at rest, power law (16)
    for alpha in (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.15, 0.15, 0.12, 0.143, 0.2, 0.3, 0.15, 0.25, 0.35, 0.15):
        length = rng.uniform(50, 1000)
        q, v = crosswind_kite(length, np.radians(rng.uniform(15, 75)), rng.uniform(10, 60))
        wind = PowerWind(rng.uniform(4, 14), 10.0, alpha)
        add(
            f"main power a={alpha:g} L={length:.0f}",
            q,
            [0, 0, 0],
            v,
            [0, 0, 0],
            rng.uniform(3e-3, 2e-2),
            wind,
        )
    # main tethers, log law (5)
    for _ in range(5):
        length = rng.uniform(50, 800)
        q, v = crosswind_kite(length, np.radians(rng.uniform(15, 75)), rng.uniform(10, 60))
        wind = LogWind(rng.uniform(4, 12), 10.0, rng.choice([0.03, 0.1, 0.3]))
        add(f"main log L={length:.0f}", q, [0, 0, 0], v, [0, 0, 0], rng.uniform(3e-3, 2e-2), wind)
    # secondary tethers of a dual-kite system, both nodes airborne (6)
    for k in range(6):
        ql = np.array([0.0, 0.0, 0.0]) + rng.uniform(150, 400) * np.array([0.7, 0.0, 0.7])
        qu = ql + rng.uniform(30, 200) * rng.normal(size=3) / 1.7
        qu[2] = abs(qu[2] - ql[2]) + ql[2] + 5
        vl = rng.normal(size=3) * 5
        vu = rng.normal(size=3) * 30
        wind = [PowerWind(10.0, 10.0, 0.15), LogWind(8.0, 10.0, 0.1), UniformWind(9.0)][k % 3]
        add(f"secondary {type(wind).__name__}", qu, ql, vu, vl, rng.uniform(2e-3, 8e-3), wind)
    # uniform wind, main tether (2)
    for _ in range(2):
        q, v = crosswind_kite(rng.uniform(100, 600), np.radians(rng.uniform(20, 60)), rng.uniform(10, 50))
        add("main uniform", q, [0, 0, 0], v, [0, 0, 0], 5e-3, UniformWind(rng.uniform(5, 12)))
    # reeling out: lower node on the ground, moving along the tether (1)
    q, v = crosswind_kite(400.0, np.radians(30), 30.0)
    add(
        "main power, ground node reeling",
        q,
        [0, 0, 0],
        v,
        3.0 * q / np.linalg.norm(q),
        5e-3,
        PowerWind(8.0, 10.0, 0.15),
    )
    # tether nearly parallel to the apparent wind (2)
    add(
        "near-parallel power",
        [300.0, 0.0, 20.0],
        [0, 0, 0],
        [0, 0, 0],
        [0, 0, 0],
        5e-3,
        PowerWind(10.0, 10.0, 0.15),
    )
    add(
        "near-parallel uniform", [300.0, 1.0, 40.0], [0, 0, 0], [-2, 0, 0], [0, 0, 0], 5e-3, UniformWind(10.0)
    )
    return out


def main(evaluations: int = 8) -> None:
    rng = np.random.default_rng(SEED)
    states = varied_states(rng)
    rules = ("midpoint", "trapezoid", "gauss", "graded")
    errors = {r: [] for r in rules}
    print(f"upper-node error / |D_ref| at {evaluations} drag evaluations per segment, {len(states)} states")
    print(f"{'state':40s} " + " ".join(f"{r:>10s}" for r in rules) + "   ref est.")
    for name, s, env in states:
        row = []
        ref_est = None
        for r in rules:
            n = evaluations - 1 if r == "trapezoid" else evaluations
            ev = evaluate_states(
                s, env, n, 1e-6, "equivalent", models=["multi"], rtol=1e-14, estimates=(), quadrature=r
            )
            e = float(ev.models["multi"].error["upper"][0])
            ref_est = float(ev.reference.error_estimate[0])
            errors[r].append(e)
            row.append(e)
        print(f"{name:40s} " + " ".join(f"{e:10.2e}" for e in row) + f"   {ref_est:.1e}")
    print()
    for r in rules:
        e = np.array(errors[r])
        print(
            f"{r:10s} median {np.median(e):.2e}  max {e.max():.2e}  "
            f"<= 1e-5: {np.mean(e <= 1e-5) * 100:.0f} %  <= 1e-7: {np.mean(e <= 1e-7) * 100:.0f} %"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 8)

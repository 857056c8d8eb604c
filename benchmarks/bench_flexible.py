"""Benchmarks of the flexible tether (``make bench``, section 5), each beside a baseline.

1. One state's shape (``cases/flexible-main-tether.toml`` at 3 kN): ``solve_shapes`` against the
   shooting a user would write with scipy (``solve_ivp`` DOP853 at rtol 1e-11 from the lower
   node, ``scipy.optimize.root`` on ``T(0)`` and ``L_t``, the same loads), from the same start.
2. A sweep of 25 tensions in one vectorised call, per shape.
3. The shipped awebox export's main tether at every instant (``tetherdrag trajectory`` with a
   ``[tether]`` template, a fresh process each run), against the same command without it.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CASE = ROOT / "cases" / "flexible-main-tether.toml"
EXPORT = ROOT / "tests" / "data" / "awebox-single-kite.csv"
TEMPLATE = ROOT / "cases" / "awebox-single-kite.toml"


def _median(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median and spread (max - min) of ``repeat`` timed calls [s], after one untimed call."""
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), max(times) - min(times)


def scipy_shooting(case) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The baseline: single shooting with scipy on ``(T(0), L_t)``; returns the upper node force."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import root

    from tetherdrag_cli.physics.tether import TetherLoad

    load = TetherLoad.of(case.states, case.environment, case.tether, case.epsilon)
    lower, upper = case.states.lower_position[0], case.states.upper_position[0]
    chord = float(case.states.length[0])
    tension = float(case.tether.tension)
    unit = (upper - lower) / chord

    def end(x: np.ndarray) -> np.ndarray:
        length = x[3]

        def f(s: float, y: np.ndarray) -> np.ndarray:
            t = y[3:] / np.linalg.norm(y[3:])
            q = load.total(y[None, None, :3], t[None, None, :], np.array([[s / length]]))[0, 0]
            return np.concatenate([t, -q])

        sol = solve_ivp(
            f, (0.0, length), np.concatenate([lower, x[:3]]), method="DOP853", rtol=1e-11, atol=1e-9
        )
        y = sol.y[:, -1]
        return np.concatenate([(y[:3] - upper) / chord, [(np.linalg.norm(y[3:]) - tension) / tension]])

    guess = np.concatenate([tension * unit, [chord]])
    solution = root(end, guess, method="hybr", options={"xtol": 1e-12})
    return np.asarray(solution.x)


def bench_flexible(repeat: int, row: Callable[..., None]) -> None:
    """Section 5 of ``make bench``: print each figure with its baseline, through ``row``."""
    import tetherdrag_cli as td

    print("\n5. the flexible tether (issue 22)")
    case = td.load_case(CASE)
    shape, spread = _median(lambda: td.flexible_shape(case), max(5, repeat))
    goal = f"goal <= 50 ms: {'met' if shape <= 0.05 else 'NOT met'}"
    row(
        "one state's shape (3 kN, 300 m), median",
        f"{shape * 1e3:.1f} ms (spread {spread * 1e3:.0f})",
        "",
        goal,
    )
    base, base_spread = _median(lambda: scipy_shooting(case), max(3, repeat // 2))
    row(
        "  baseline: scipy solve_ivp + root, one state",
        f"{base * 1e3:.0f} ms (spread {base_spread * 1e3:.0f})",
        f"shape is {base / shape:.1f} x",
    )
    tensions = np.geomspace(600.0, 10000.0, 25)
    many = case.states.take(np.zeros(tensions.size, dtype=int))
    sweep, _ = _median(
        lambda: td.solve_shapes(many, case.environment, case.tether, case.epsilon, tension=tensions),
        max(3, repeat // 2),
    )
    row("25 tensions in one call, per shape", f"{sweep / tensions.size * 1e3:.1f} ms")
    _bench_trajectory(repeat, row)


def _bench_trajectory(repeat: int, row: Callable[..., None]) -> None:
    """The shipped export's main tether at every instant, a fresh process per run."""
    binary = str(Path(sys.executable).parent / "tetherdrag")
    with tempfile.TemporaryDirectory(prefix="tetherdrag-bench-flexible-") as tmp:
        template = Path(tmp) / "template.toml"
        template.write_text(
            TEMPLATE.read_text() + "\n[tether]\ndensity = 970.0\ntension = 1000.0  # not used\n"
        )
        runs = {"with [tether]": template, "without (the same command)": TEMPLATE}
        times = {}
        for label, path in runs.items():
            command = [binary, "trajectory", str(EXPORT), "--case", str(path), "--json"]

            def once(command: list[str] = command) -> None:
                subprocess.run(command, check=True, capture_output=True)

            times[label] = _median(once, max(3, repeat // 2))
    with_tether, spread = times["with [tether]"]
    goal = f"goal <= 30 s: {'met' if with_tether <= 30.0 else 'NOT met'}"
    row(
        "trajectory, awebox export (400 instants), main tether",
        f"{with_tether:.2f} s (spread {spread:.2f})",
        f"{with_tether / times['without (the same command)'][0]:.1f} x the run without",
        goal,
    )

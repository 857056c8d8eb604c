"""Input files written with h5py and csv directly, not with the code under test.

Shared by the tests of several layers: HDF5 state files and their results (``tetherdrag
batch``), and synthetic awebox ``write_to_csv`` exports (``read_awebox_csv``, ``trajectory``).
"""

from __future__ import annotations

import csv
from pathlib import Path

import h5py
import numpy as np
from conftest import random_states

from tetherdrag_cli.io.synthetic import CrosswindOrbit, orbit_states, sample_times
from tetherdrag_cli.physics.segment import SegmentStates


def write_states(
    path: Path, states: SegmentStates, with_diameter: bool = True, **override: np.ndarray
) -> Path:
    """A state file written with h5py directly (not with the code under test)."""
    data = {
        "q_upper": states.upper_position,
        "q_lower": states.lower_position,
        "dq_upper": states.upper_velocity,
        "dq_lower": states.lower_velocity,
    }
    if with_diameter:
        data["diameter"] = states.diameter
    data.update(override)
    with h5py.File(path, "w") as f:
        for name, value in data.items():
            if value is not None:
                f[f"states/{name}"] = value
    return path


def sample_states(rng: np.random.Generator, m: int) -> SegmentStates:
    """Generic 3D states (half of them crossing the ground, where the power law has its kink)
    followed by instants of the synthetic crosswind orbit (anchored on the ground)."""
    generic = random_states(rng, m - m // 2, above_ground=bool(rng.integers(2)))
    orbit = CrosswindOrbit()
    o = orbit_states(orbit, sample_times(orbit, m // 2))
    return SegmentStates(
        *(np.concatenate([a, b]) for a, b in zip(state_arrays(generic), state_arrays(o), strict=True))
    )


def state_arrays(s: SegmentStates) -> tuple[np.ndarray, ...]:
    """The five arrays of ``s``, in the order of ``SegmentStates``'s fields."""
    return (s.upper_position, s.lower_position, s.upper_velocity, s.lower_velocity, s.diameter)


def read_results(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None
        )
    return out


def write_export(path: Path, columns: dict[str, list[str]]) -> None:
    n = max(len(v) for v in columns.values())
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(columns))
        for i in range(n):
            w.writerow([v[i] if i < len(v) else "" for v in columns.values()])


def dual_kite(rng: np.random.Generator, t: int = 30) -> tuple[dict[str, list[str]], dict]:
    """A dual-kite export with awebox's column scheme: node 1 (junction, parent 0), kites 2, 3."""
    time = np.linspace(0.0, 3.0, t)
    truth = {}
    cols: dict[str, list[str]] = {"time": [repr(float(x)) for x in time]}
    for node, parent in ((1, 0), (2, 1), (3, 1)):
        q = rng.uniform(10, 300, (t, 3))
        dq = rng.uniform(-50, 50, (t, 3))
        truth[node] = (q, dq)
        for k in range(3):
            cols[f"x_q{node}{parent}_{k}"] = [repr(float(x)) for x in q[:, k]]
            cols[f"x_dq{node}{parent}_{k}"] = [repr(float(x)) for x in dq[:, k]]
    cols["theta_diam_t_0"] = ["0.006"]
    cols["theta_diam_s_0"] = ["0.003"]
    cols["nodes"] = ["1", "2", "3"]
    cols["parent"] = ["0", "1", "1"]
    cols["kites"] = ["2", "3"]
    cols["z_lambda10_0"] = ["1.0"] * t  # a column the reader does not know: ignored
    return cols, truth

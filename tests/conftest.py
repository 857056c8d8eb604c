"""Shared fixtures and helpers of every test folder (physics, io, studies, cli).

Deterministic console output, random segment states, environments, the command line run in
this process or in a process of its own, and the two paths of the models' node forces. A test
file at any depth imports them as ``from conftest import ...`` (``pythonpath = ["tests"]`` in
pyproject.toml); there is no other module named ``conftest`` in the tree.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result

from tetherdrag_cli.cli import cli
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.environment import Environment, LogWind, PowerWind, UniformAir, UniformWind
from tetherdrag_cli.physics.fast import NO_NUMBA_VARIABLE
from tetherdrag_cli.physics.segment import SegmentStates

os.environ["TETHERDRAG_PLAIN"] = "1"

ROOT = Path(__file__).resolve().parent.parent
CASES = ROOT / "cases"

#: A case's text that ends in an open ``[drag]`` table, to which a test appends the keys it checks:
#: a 5 mm segment, its upper node moving crosswind at 30 m/s, in a uniform 5 m/s wind.
DRAG_CASE = """
[segment]
diameter = 0.005
upper = { position = [100.0, 0.0, 150.0], velocity = [0.0, 30.0, 0.0] }
lower = { position = [0.0, 0.0, 0.0] }
[wind]
profile = "uniform"
speed = 5.0
[drag]
"""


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


def run(*args: str) -> Result:
    """``tetherdrag ARGS`` in this process, by click's ``CliRunner`` (stdout and stderr apart)."""
    return CliRunner().invoke(cli, list(args))


def run_process(
    *args: str | Path,
    cwd: Path | None = None,
    env: dict[str, str] | None = None,
    preexec: Callable[[], None] | None = None,
    timeout: float = 300,
) -> subprocess.CompletedProcess[str]:
    """``python -m tetherdrag_cli ARGS`` in a process of its own, as a user runs it.

    For the tests whose subject is the process itself: signals, exit codes, files left on disk,
    imports and start-up. ``env`` is added to this process's environment, with
    ``TETHERDRAG_PLAIN`` set (as here) and ``PYTHONDONTWRITEBYTECODE`` (no byte code written
    beside the sources while the tests look at the files on disk).
    """
    return subprocess.run(
        [sys.executable, "-m", "tetherdrag_cli", *map(str, args)],
        cwd=cwd,
        env={**os.environ, "TETHERDRAG_PLAIN": "1", "PYTHONDONTWRITEBYTECODE": "1", **(env or {})},
        capture_output=True,
        text=True,
        preexec_fn=preexec,
        timeout=timeout,
    )


def python_code(code: str, *args: str) -> list[str]:
    """The command that runs Python ``code`` in a process of its own, with ``args``.

    Where coverage measures this test process (``make test``), the code runs under
    ``coverage run --parallel-mode`` with the same data file, so that the lines only a fresh
    process reaches (the compiled-kernel loader linking a cached kernel, which it refuses once
    numba is imported, as it is in this process) count; its data is combined with the run's.
    Elsewhere it is ``python -c CODE``.
    """
    try:
        import coverage
    except ImportError:  # pragma: no cover - coverage comes with the test extra
        return [sys.executable, "-c", code, *args]
    current = coverage.Coverage.current()
    if current is None:
        return [sys.executable, "-c", code, *args]
    script = Path(tempfile.mkdtemp(prefix="tetherdrag-probe-")) / "probe.py"
    script.write_text(code)
    data_file = current.get_option("run:data_file")
    return [
        sys.executable, "-m", "coverage", "run", "--parallel-mode", f"--data-file={ROOT / str(data_file)}",
        f"--source={ROOT / 'tetherdrag_cli'}", str(script), *args,
    ]  # fmt: skip


def write(tmp_path: Path, text: str, name: str = "case.toml") -> str:
    """A case file ``name`` holding ``text`` in ``tmp_path``; its path as a string."""
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.fixture(params=["numpy", "numba"])
def kernel_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The test once on the numpy path and once on the compiled path of ``fast.model_forces``.

    As pvlib's ``NumpySpaTest``/``NumbaSpaTest``: the same assertions on both, the path chosen
    by ``TETHERDRAG_NO_NUMBA`` (set for "numpy", cleared for "numba", for this test only).
    """
    if request.param == "numba":
        pytest.importorskip("numba")
        monkeypatch.delenv(NO_NUMBA_VARIABLE, raising=False)
    else:
        monkeypatch.setenv(NO_NUMBA_VARIABLE, "1")
    return str(request.param)


@pytest.fixture
def sigint_raises() -> Iterator[None]:
    """Python's own SIGINT handler (``KeyboardInterrupt``) for the test, the previous one after.

    A shell without job control starts a background job (``make test &`` in a script) with
    SIGINT ignored, and Python then leaves it ignored: a test that raises SIGINT in this process
    and expects ``KeyboardInterrupt`` would see nothing.
    """
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)

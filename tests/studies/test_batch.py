"""``tetherdrag batch``: HDF5 in and out, streaming, workers, bad input, interruption, memory.

Expected values come from ``models.evaluate_states``, the function behind ``tetherdrag
evaluate`` (tested against the note and an independent implementation elsewhere), applied to
each state on its own; layouts and messages from docs/hdf5-format.md.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import CASES, random_states, run
from input_files import read_results, sample_states, state_arrays, write_states
from numpy.testing import assert_allclose, assert_array_equal

import tetherdrag_cli
from tetherdrag_cli.commands.batch import COMPRESSION_CHOICES, MODEL_CHOICES
from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.io.hdf5io import COMPRESSION
from tetherdrag_cli.io.synthetic import CrosswindOrbit, orbit_states
from tetherdrag_cli.physics import fast
from tetherdrag_cli.physics.models import MODEL_NAMES, QUANTITIES, evaluate_states
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.studies.batch import BatchOptions, options_for, result_paths, run_batch, write_example

TEMPLATE = """
name = "batch-template"
[drag]
cd = 1.1
epsilon = 1e-6
[air]
density = 1.2
[wind]
profile = "power"
speed = 9.0
exponent = 0.14
[models]
elements = 6
"""

CROSSWIND = CASES / "crosswind-main-tether.toml"


@pytest.fixture
def template(tmp_path: Path) -> Path:
    p = tmp_path / "template.toml"
    p.write_text(TEMPLATE)
    return p


def leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".part"))


# ---- the numbers ------------------------------------------------------------------------


def test_rows_agree_with_evaluate(tmp_path: Path, template: Path, rng: np.random.Generator) -> None:
    states = sample_states(rng, 40)
    path = write_states(tmp_path / "s.h5", states)
    case = load_case(template, require_segment=False)
    options = options_for(case, reference=True, chunk_size=16)
    run_batch(path, case, tmp_path / "r.h5", options)
    got = read_results(tmp_path / "r.h5")
    for i in range(len(states)):
        one = states.take([i])
        ev = evaluate_states(one, case.environment, case.n_elements, case.epsilon, case.rule)
        assert ev.reference is not None and ev.reference_forces is not None
        scale = float(np.linalg.norm(ev.reference_forces.total[0]))
        length = float(one.length[0])
        for q in QUANTITIES:
            # The reference is the same code on the same state: every state is refined on its
            # own, so batching changes nothing, bit for bit.
            assert_array_equal(got[f"results/reference/{q}"][i], ev.reference_forces.get(q)[0])
        assert got["results/reference/converged"][i] == ev.reference.converged[0]
        assert got["results/reference/n_intervals"][i] == ev.reference.n_intervals[0]
        assert got["results/reference/error_estimate"][i] == ev.reference.error_estimate[0]
        for name in MODEL_NAMES:
            forces = ev.models[name].forces
            for q in QUANTITIES:
                # The fused kernel against the generic path: round-off (tests/physics/test_fast.py).
                tol = 1e-14 * scale * (length if q == "moment" else 1.0)
                assert_allclose(got[f"results/{name}/{q}"][i], forces.get(q)[0], rtol=0, atol=tol)
                # Errors are differences of nearly equal vectors (model vs reference, >= 1e-8
                # apart here): a 1e-14 change of the model shows as <= 1e-6 relative in them.
                error = ev.models[name].error
                assert error is not None
                assert_allclose(got[f"results/{name}/error/{q}"][i], error[q][0], rtol=1e-6, atol=1e-15)


def _kernel_params() -> list:
    return [pytest.param("numba", id="numba"), pytest.param("numpy", id="numpy")]


@pytest.mark.parametrize("kernel", _kernel_params())
def test_chunk_size_and_workers_give_identical_results(
    tmp_path: Path, template: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch, kernel: str
) -> None:
    if kernel == "numpy":
        monkeypatch.setenv(fast.NO_NUMBA_VARIABLE, "1")
    else:
        pytest.importorskip("numba")
        monkeypatch.delenv(fast.NO_NUMBA_VARIABLE, raising=False)
    states = sample_states(rng, 300)
    path = write_states(tmp_path / "s.h5", states)
    case = load_case(template, require_segment=False)
    runs = {}
    for chunk, workers in ((300, 1), (7, 1), (64, 2), (1, 1)):
        out = tmp_path / f"r-{chunk}-{workers}.h5"
        options = options_for(case, reference=chunk != 1, chunk_size=chunk, workers=workers)
        summary = run_batch(path, case, out, options)
        assert summary.kernel == kernel
        runs[(chunk, workers)] = read_results(out)
    first = runs[(300, 1)]
    for key, got in runs.items():
        for name, value in got.items():
            if name in first:
                # bit for bit, NaN included (errors where |D_ref| = 0)
                assert value.dtype == first[name].dtype
                assert value.tobytes() == first[name].tobytes(), (key, name)


def test_output_layout_and_attributes(tmp_path: Path, template: Path, rng: np.random.Generator) -> None:
    m = 50
    path = write_states(tmp_path / "s.h5", sample_states(rng, m))
    case = load_case(template, require_segment=False)
    options = options_for(case, elements=8, rule="lever", reference=True, chunk_size=20)
    run_batch(path, case, tmp_path / "r.h5", options, command_line="tetherdrag batch s.h5 ...")
    with h5py.File(tmp_path / "r.h5", "r") as f:
        paths: list[str] = []
        f.visititems(lambda name, obj: paths.append(name) if isinstance(obj, h5py.Dataset) else None)
        assert sorted(paths) == sorted(result_paths(options))
        for name in MODEL_NAMES:
            for q in QUANTITIES:
                ds = f[f"results/{name}/{q}"]
                assert ds.shape == (m, 3) and ds.dtype == np.float64
                assert ds.compression == "gzip" and ds.chunks is not None and ds.shuffle
                assert ds.attrs["unit"] == ("N m" if q == "moment" else "N")
                assert f[f"results/{name}/error/{q}"].shape == (m,)
        assert f["results/reference/converged"].dtype == np.bool_
        assert f["results/multi"].attrs["n_elements"] == 8
        assert f["results/multi"].attrs["rule"] == "lever"
        assert f["results/split"].attrs["rule"] == "half"
        assert f["results/single"].attrs["n_elements"] == 1
        attrs = f.attrs
        assert attrs["version"] == tetherdrag_cli.__version__
        assert attrs["template"] == TEMPLATE
        assert attrs["template_path"] == str(template)
        assert attrs["n_elements"] == 8 and attrs["rule"] == "lever"
        assert attrs["command_line"] == "tetherdrag batch s.h5 ..."
        assert attrs["n_states"] == m and attrs["diameter_source"] == "states"
        assert attrs["reference"] and attrs["reference_tolerance"] == options.rtol
        assert attrs["reference_not_converged"] == 0


def test_single_equals_split_and_only_requested_models(tmp_path: Path, template: Path, rng) -> None:
    path = write_states(tmp_path / "s.h5", sample_states(rng, 30))
    case = load_case(template, require_segment=False)
    run_batch(path, case, tmp_path / "r.h5", options_for(case, models=("single", "split")))
    got = read_results(tmp_path / "r.h5")
    assert not any(k.startswith("results/multi") or "reference" in k for k in got)
    # 'single' equals 'split' to round-off (one element: zero moment arm, docs/theory.md).
    scale = np.linalg.norm(got["results/split/total"], axis=-1, keepdims=True)
    assert np.all(np.abs(got["results/single/upper"] - got["results/split/upper"]) <= 1e-15 * scale)


def test_diameter_from_the_template(tmp_path: Path, rng: np.random.Generator) -> None:
    states = sample_states(rng, 20)
    d = load_case(CROSSWIND).states.diameter[0]  # the case's [segment] diameter
    with_d = write_states(tmp_path / "a.h5", SegmentStates(*state_arrays(states)[:4], np.full(20, d)))
    without = write_states(tmp_path / "b.h5", states, with_diameter=False)
    case = load_case(CROSSWIND, require_segment=False)
    run_batch(with_d, case, tmp_path / "ra.h5", options_for(case))
    summary = run_batch(without, case, tmp_path / "rb.h5", options_for(case))
    a, b = read_results(tmp_path / "ra.h5"), read_results(tmp_path / "rb.h5")
    assert all(a[k].tobytes() == b[k].tobytes() for k in a)
    with h5py.File(tmp_path / "rb.h5") as f:
        assert f.attrs["diameter_source"] == "template"
    assert summary.n_states == 20


def test_no_diameter_anywhere(tmp_path: Path, template: Path, rng: np.random.Generator) -> None:
    path = write_states(tmp_path / "s.h5", sample_states(rng, 5), with_diameter=False)
    case = load_case(template, require_segment=False)
    with pytest.raises(InputError, match=r"/states/diameter: missing, and the template has no \[segment\]"):
        run_batch(path, case, tmp_path / "r.h5", options_for(case))
    assert not (tmp_path / "r.h5").exists()


def test_progress_is_reported(tmp_path: Path, template: Path, rng: np.random.Generator) -> None:
    path = write_states(tmp_path / "s.h5", sample_states(rng, 25))
    case = load_case(template, require_segment=False)
    calls: list[tuple[int, int]] = []
    run_batch(
        path,
        case,
        tmp_path / "r.h5",
        options_for(case, chunk_size=10),
        progress=lambda d, t: calls.append((d, t)),
    )
    assert calls == [(0, 25), (10, 25), (20, 25), (25, 25)]


def test_example_orbit_is_consistent() -> None:
    # The velocities of the synthetic orbit are the time derivatives of its positions (central
    # differences, error O(h^2) ~ 1e-7 m/s here), the kite flies at the stated speed at t = 0
    # on the stated tether length, and the lower node is the ground station at rest.
    orbit = CrosswindOrbit()
    h = 1e-4
    t = np.linspace(0.0, orbit.duration, 7)
    s, plus, minus = orbit_states(orbit, t), orbit_states(orbit, t + h), orbit_states(orbit, t - h)
    derivative = (plus.upper_position - minus.upper_position) / (2 * h)
    assert_allclose(s.upper_velocity, derivative, rtol=0, atol=1e-5)
    assert s.length[0] == pytest.approx(orbit.initial_length, rel=1e-15)
    speed0 = np.linalg.norm(s.upper_velocity[0])
    assert speed0 == pytest.approx(np.hypot(orbit.loop_speed, orbit.reel_out_speed), rel=1e-12)
    assert np.all(s.lower_position == 0.0) and np.all(s.lower_velocity == 0.0)
    assert np.all(s.upper_position[:, 2] > 0.0)


# ---- bad input --------------------------------------------------------------------------

M_BAD = 2000  # rows of the files below; bad rows are placed after the first chunks


def _bad_files(s: SegmentStates) -> dict[str, tuple[dict, str]]:
    qu = s.upper_position.copy()
    qu_nan = qu.copy()
    qu_nan[1234, 1] = np.nan
    dql_inf = s.lower_velocity.copy()
    dql_inf[1500, 0] = np.inf
    zero = qu.copy()
    zero[1777] = s.lower_position[1777]
    d_neg = s.diameter.copy()
    d_neg[1999] = -0.004
    d_zero = s.diameter.copy()
    d_zero[3] = 0.0
    two_bad = qu.copy()
    two_bad[1600, 0] = np.nan
    dql_two = s.lower_velocity.copy()
    dql_two[1599, 2] = np.nan
    return {
        "nan row": ({"q_upper": qu_nan}, "/states/q_upper row 1234: must be finite, got ["),
        "inf row": ({"dq_lower": dql_inf}, "/states/dq_lower row 1500: must be finite"),
        "zero length": ({"q_upper": zero}, "/states/q_upper row 1777: zero-length segment"),
        "negative diameter": (
            {"diameter": d_neg},
            "/states/diameter row 1999: must be > 0 (metres), got -0.004",
        ),
        "zero diameter": ({"diameter": d_zero}, "/states/diameter row 3: must be > 0"),
        "first of two bad rows": ({"q_upper": two_bad, "dq_lower": dql_two}, "/states/dq_lower row 1599:"),
        "wrong shape": (
            {"q_lower": np.zeros((M_BAD, 4))},
            "/states/q_lower: must have shape (M, 3), got (2000, 4)",
        ),
        "1-d vectors": ({"dq_upper": np.zeros(M_BAD)}, "/states/dq_upper: must have shape (M, 3)"),
        "diameter shape": ({"diameter": np.ones((M_BAD, 1))}, "/states/diameter: must have shape (M,)"),
        "wrong dtype": ({"q_upper": qu.astype(np.float32)}, "/states/q_upper: must be float64, got float32"),
        "integer dtype": (
            {"dq_lower": np.zeros((M_BAD, 3), dtype=np.int64)},
            "/states/dq_lower: must be float64, got int64",
        ),
        "row count": (
            {"dq_upper": np.zeros((M_BAD - 1, 3))},
            "/states/dq_upper: has 1999 rows, /states/q_upper has 2000",
        ),
        "missing dataset": ({"dq_upper": None}, "/states/dq_upper: missing (a required dataset)"),
        "unknown dataset": ({"diameters": s.diameter}, "/states/diameters: unknown dataset"),
        "no rows": (
            {k: np.zeros((0, 3)) for k in ("q_upper", "q_lower", "dq_upper", "dq_lower")}
            | {"diameter": np.zeros(0)},
            "/states/q_upper: has no rows",
        ),
    }


def _bad_base() -> SegmentStates:
    return random_states(np.random.default_rng(1), M_BAD)


BAD_LABELS = sorted(_bad_files(_bad_base()))


@pytest.mark.parametrize("label", BAD_LABELS)
def test_bad_state_file(tmp_path: Path, template: Path, label: str) -> None:
    s = _bad_base()
    override, message = _bad_files(s)[label]
    path = write_states(tmp_path / "s.h5", s, **override)
    out = tmp_path / "r.h5"
    result = run("batch", str(path), "--case", str(template), "--out", str(out), "--chunk-size", "500")
    assert result.exit_code == 2, (label, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"Error: {path}: "), lines[0]
    assert message in lines[0], lines[0]
    assert "Traceback" not in result.stderr and result.stdout == ""
    assert not out.exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "file not found"),
        (b"not hdf5 at all", "not an HDF5 file"),
        ("group", "/states: missing (a required group)"),
    ],
)
def test_bad_file(tmp_path: Path, template: Path, content, message: str) -> None:
    path = tmp_path / "s.h5"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content == "group":
        with h5py.File(path, "w") as f:
            f["other"] = np.zeros(3)
    result = run("batch", str(path), "--case", str(template), "--out", str(tmp_path / "r.h5"))
    assert result.exit_code == 2 and message in result.stderr, result.output
    assert not (tmp_path / "r.h5").exists()


def test_bad_command_lines(tmp_path: Path, template: Path, rng: np.random.Generator) -> None:
    path = str(write_states(tmp_path / "s.h5", sample_states(rng, 4)))
    out = str(tmp_path / "r.h5")
    cases = {
        "unknown model": (["--models", "split,double"], "unknown model 'double'"),
        "repeated model": (["--models", "multi,multi"], "repeated"),
        "bad elements": (["--elements", "0"], "--elements"),
        "bad workers": (["--workers", "0"], "--workers"),
    }
    for label, (extra, message) in cases.items():
        result = run("batch", path, "--case", str(template), "--out", out, *extra)
        assert result.exit_code == 2 and message in result.output, (label, result.output)
    result = run("batch", path, "--out", out)
    assert result.exit_code == 2 and "missing --case" in result.output
    result = run("batch", path, "--case", str(template), "--out", path)
    assert result.exit_code == 2 and "is the same file as the input" in result.stderr
    # A missing directory of --out is created, as for every output (docs/outputs.md).
    result = run("batch", path, "--case", str(template), "--out", str(tmp_path / "no" / "r.h5"))
    assert result.exit_code == 0 and (tmp_path / "no" / "r.h5").is_file()
    bad_template = tmp_path / "bad.toml"
    bad_template.write_text(TEMPLATE.replace("cd = 1.1", "cd = -1.0"))
    result = run("batch", path, "--case", str(bad_template), "--out", out)
    assert result.exit_code == 2 and "[drag] cd: must be > 0" in result.stderr
    result = run("batch", path, "--example", str(tmp_path / "e.h5"))
    assert result.exit_code == 2 and "without STATES" in result.output
    assert not Path(out).exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize("rule", ["document", "awebox-equivalent"])
def test_frame_rules_on_a_tether_parallel_to_y(tmp_path: Path, template: Path, rng, rule: str) -> None:
    # The note's frame, and awebox's, are undefined there (docs/theory.md): named by row, exit 2.
    states = random_states(rng, 300)
    qu = states.upper_position.copy()
    qu[211] = states.lower_position[211] + [0.0, 50.0, 0.0]
    path = write_states(tmp_path / "s.h5", states, q_upper=qu)
    out = tmp_path / "r.h5"
    result = run("batch", str(path), "--case", str(template), "--out", str(out), "--rule", rule)
    assert result.exit_code == 2, result.output
    assert "/states/q_upper row 211: the tether is parallel to y" in result.stderr
    assert f"split rule '{rule}'" in result.stderr
    assert not out.exists() and leftovers(tmp_path) == []
    assert run("batch", str(path), "--case", str(template), "--out", str(out)).exit_code == 0


def test_cli_example_then_batch(tmp_path: Path) -> None:
    states = tmp_path / "s.h5"
    result = run("batch", "--example", str(states), "--states", "3000")
    assert result.exit_code == 0, result.output
    assert f"wrote {states}: 3,000 states" in result.stderr
    with h5py.File(states) as f:
        assert f["states/q_upper"].shape == (3000, 3) and f["time"].shape == (3000,)
        assert f.attrs["orbit_loops"] == CrosswindOrbit().loops
    out = tmp_path / "r.h5"
    result = run("batch", str(states), "--case", str(CROSSWIND), "--out", str(out), "--elements", "12")
    assert result.exit_code == 0, result.output
    assert result.stdout == ""  # data go to the file; the summary line to stderr
    assert "3,000 states" in result.stderr and "N_E = 12" in result.stderr
    with h5py.File(out) as f:
        assert f["results/multi/total"].shape == (3000, 3)
        assert f.attrs["n_elements"] == 12
    quiet = run("batch", str(states), "--case", str(CROSSWIND), "--out", str(out), "--quiet")
    assert quiet.exit_code == 0 and quiet.stderr == ""


def test_quiet_run_imports_only_what_it_uses(tmp_path: Path) -> None:
    # Start-up is part of every run (docs/performance.md, run E): a quiet batch with one worker
    # that prints nothing needs no rich (tables, progress), no importlib.metadata (the version
    # is a constant) and no process pool; a run that prints its summary does import rich.
    states = write_example(tmp_path / "s.h5", 500)
    code = (
        "import sys; before = set(sys.modules); from tetherdrag_cli.cli import cli\n"
        "cli(sys.argv[1:], standalone_mode=False)\n"
        "print(' '.join(sorted(set(sys.modules) - before)))"
    )
    args = ["batch", str(states), "--case", str(CROSSWIND), "--out", str(tmp_path / "r.h5")]
    env = {**os.environ, "TETHERDRAG_NO_NUMBA": "1"}

    def imported(*extra: str) -> set[str]:
        proc = subprocess.run(
            [sys.executable, "-c", code, *args, *extra], capture_output=True, text=True, env=env, check=False
        )
        assert proc.returncode == 0, proc.stderr
        return set(proc.stdout.split())

    quiet = imported("--quiet")
    assert "tetherdrag_cli.studies.batch" in quiet and "h5py" in quiet  # it did run
    unused = {"rich", "rich.console", "importlib.metadata", "concurrent.futures.process"}
    assert quiet & unused == set()
    assert "rich.console" in imported()


def test_cli_names_match_the_library() -> None:
    assert MODEL_CHOICES == MODEL_NAMES
    assert set(COMPRESSION_CHOICES) == set(COMPRESSION)


def test_options_are_checked() -> None:
    with pytest.raises(ValueError, match="models"):
        BatchOptions(n_elements=3, rule="equivalent", epsilon=0.0, models=("quad",))
    with pytest.raises(ValueError, match="split rule"):
        BatchOptions(n_elements=3, rule="magic", epsilon=0.0)


# ---- failure and interruption leave nothing -----------------------------------------------


class Stop(Exception):
    pass


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("exception", [KeyboardInterrupt, Stop])
def test_interrupted_run_leaves_no_file(tmp_path: Path, template: Path, rng, workers: int, exception) -> None:
    path = write_states(tmp_path / "s.h5", sample_states(rng, 400))
    case = load_case(template, require_segment=False)
    out = tmp_path / "r.h5"

    def progress(done: int, total: int) -> None:
        if done >= 100:
            assert leftovers(tmp_path), "the run writes under a temporary name"
            raise exception

    with pytest.raises(exception):
        run_batch(path, case, out, options_for(case, chunk_size=50, workers=workers), progress=progress)
    assert not out.exists() and leftovers(tmp_path) == []


def test_failed_run_keeps_an_existing_file(tmp_path: Path, template: Path, rng) -> None:
    # An earlier result under the requested name is replaced only by a complete new one.
    states = random_states(rng, 300)
    qu = states.upper_position.copy()
    qu[250] = np.nan
    path = write_states(tmp_path / "s.h5", states, q_upper=qu)
    out = tmp_path / "r.h5"
    out.write_bytes(b"previous results")
    case = load_case(template, require_segment=False)
    with pytest.raises(InputError, match="row 250"):
        run_batch(path, case, out, options_for(case, chunk_size=100))
    assert out.read_bytes() == b"previous results" and leftovers(tmp_path) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_signal_leaves_no_file(tmp_path: Path, template: Path, sig: int) -> None:
    # The real thing: a CLI process interrupted while writing (with the reference on, 200,000
    # states take tens of seconds; the signal comes as soon as the temporary file exists).
    states = tmp_path / "s.h5"
    write_example(states, 200_000, compression="none")
    out = tmp_path / "r.h5"
    command = [sys.executable, "-m", "tetherdrag_cli", "batch", str(states), "--case", str(CROSSWIND)]
    command += ["--out", str(out), "--reference", "--chunk-size", "2000"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not leftovers(tmp_path) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.02)
    assert leftovers(tmp_path), "the run did not start writing"
    time.sleep(0.2)
    process.send_signal(sig)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode != 0, stderr
    assert b"Traceback" not in stderr
    assert not out.exists() and leftovers(tmp_path) == []


# ---- memory --------------------------------------------------------------------------------


def _peak_rss_mb(states: Path, out: Path) -> float:
    """Peak resident memory [MB] of one CLI run in its own process (os.wait4 reports that
    child's own rusage, not the maximum over every child this test process ever had)."""
    command = [sys.executable, "-m", "tetherdrag_cli", "batch", str(states), "--case", str(CROSSWIND)]
    command += ["--out", str(out), "--models", "multi", "--chunk-size", "8192", "--quiet"]
    process = subprocess.Popen(command, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, process.stderr.read() if process.stderr else ""
    return usage.ru_maxrss / 1024  # kB on Linux


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ru_maxrss units and os.wait4")
def test_peak_memory_does_not_grow_with_the_number_of_states(tmp_path: Path) -> None:
    # Both large enough that the HDF5 chunk caches (32,768 rows a chunk) are in full use.
    small, large = 140_000, 560_000
    for m in (small, large):
        write_example(tmp_path / f"s{m}.h5", m, compression="none")
    rss = {m: _peak_rss_mb(tmp_path / f"s{m}.h5", tmp_path / f"r{m}.h5") for m in (small, large)}
    # Held in memory at once, the 420,000 extra states would take 420,000 x (104 B in + 96 B
    # out) = 84 MB; streamed, peak memory is the chunk's and the HDF5 chunk caches', the same
    # for both (measured: 201 and 204 MB). 15 MB allows allocator noise.
    assert rss[large] - rss[small] < 15.0, rss

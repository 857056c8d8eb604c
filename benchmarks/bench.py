"""Benchmarks of ``tetherdrag batch`` and its kernels, each against baselines measured in the same run.

Run with ``make bench`` (or ``.venv/bin/python benchmarks/bench.py [--states M] [--repeat R]``).
Every figure is the median of ``R`` repeated runs; each is printed with the baselines it is
compared against, as ratios:

1. kernel throughput, N_E = 10, power-law wind, drag + moment + equivalent split, one core,
   in element evaluations per second: the fused numba loop, the generic numpy path
   (``evaluate_states``), a naive Python loop over states and elements, and a CasADi SX function
   of the note's eqs. (1)-(10) mapped over the elements and called once per state, the way
   awebox evaluates it (CasADi: ``pip install -e '.[bench]'``; skipped when absent);
2. the whole ``tetherdrag batch`` run on M states (default 1e6) at N_E = 10 without reference
   (a fresh process: start-up, reading, computing, writing), against the CasADi evaluation of
   the same states (evaluation only, timed on a sample and scaled to M);
3. the reference at scale: states per second at rtol 1e-10 on smooth states, against a
   per-state ``scipy.integrate.quad_vec`` loop;
4. ``tetherdrag --help`` wall time, and numba's import, compile and cache-load times;
5. the flexible tether: one state's shape against scipy shooting, a tension sweep, and the
   awebox export's main tether at every instant (``benchmarks/bench_flexible.py``).

Nothing here is asserted in the tests: speed depends on the machine and on what else runs on it.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tetherdrag_cli.physics import fast  # noqa: E402
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient  # noqa: E402
from tetherdrag_cli.physics.environment import Environment, PowerWind, UniformAir  # noqa: E402
from tetherdrag_cli.physics.models import evaluate_states  # noqa: E402
from tetherdrag_cli.physics.reference import reference_load  # noqa: E402
from tetherdrag_cli.physics.segment import SegmentStates  # noqa: E402

N_E = 10
U_REF, Z_REF, ALPHA, RHO, CD, EPS = 10.0, 10.0, 0.15, 1.225, 1.0, 1e-6
ENV = Environment(PowerWind(U_REF, Z_REF, ALPHA), UniformAir(RHO), ConstantDragCoefficient(CD))
TEMPLATE = ROOT / "cases" / "dual-kite-secondary-tether.toml"  # power-law wind 10 m/s, N_E = 10
BIN = Path(sys.executable).parent


def median_time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time [s] of ``repeat`` calls of ``fn`` (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def smooth_states(m: int, seed: int = 5) -> SegmentStates:
    """Generic 3D segments above the ground (smooth integrands), as tests/conftest.py."""
    rng = np.random.default_rng(seed)
    ql = rng.uniform(-50, 50, (m, 3))
    qu = ql + rng.uniform(-200, 200, (m, 3))
    ql[:, 2] = rng.uniform(20, 100, m)
    qu[:, 2] = ql[:, 2] + rng.uniform(10, 300, m)
    vl = rng.uniform(-5, 5, (m, 3))
    vu = rng.uniform(-40, 40, (m, 3))
    return SegmentStates.from_arrays(qu, ql, vu, vl, rng.uniform(0.002, 0.01, m))


# ---- baseline 1: a naive Python loop over states and elements ---------------------------


def naive_loop(states: SegmentStates, n: int) -> list[tuple[float, ...]]:
    """The note's eqs. (1)-(11) and the equivalent split, one element at a time, in Python."""
    out = []
    for i in range(len(states)):
        qu, ql = states.upper_position[i].tolist(), states.lower_position[i].tolist()
        vu, vl = states.upper_velocity[i].tolist(), states.lower_velocity[i].tolist()
        d = float(states.diameter[i])
        t = [qu[k] - ql[k] for k in range(3)]
        d_total = [0.0, 0.0, 0.0]
        m1 = [0.0, 0.0, 0.0]
        for e in range(n):
            phi = (e + 0.5) / n
            z = ql[2] + phi * t[2]
            u = U_REF * (z / Z_REF) ** ALPHA if z > 0 else 0.0
            ua = [(u if k == 0 else 0.0) - (vl[k] + phi * (vu[k] - vl[k])) for k in range(3)]
            speed = math.sqrt(ua[0] ** 2 + ua[1] ** 2 + ua[2] ** 2 + EPS**2)
            te = [t[k] / n for k in range(3)]
            dot = (te[0] * ua[0] + te[1] * ua[1] + te[2] * ua[2]) / speed
            lp = math.sqrt(max(te[0] ** 2 + te[1] ** 2 + te[2] ** 2 - dot * dot, 0.0) + EPS**2)
            for k in range(3):
                de = CD * 0.5 * RHO * speed * d * lp * ua[k]
                d_total[k] += de
                m1[k] += phi * de
        r = [m1[k] - 0.5 * d_total[k] for k in range(3)]
        tau = [t[1] * r[2] - t[2] * r[1], t[2] * r[0] - t[0] * r[2], t[0] * r[1] - t[1] * r[0]]
        length = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
        e_ = [t[k] / length for k in range(3)]
        off = [
            (tau[1] * e_[2] - tau[2] * e_[1]) / length,
            (tau[2] * e_[0] - tau[0] * e_[2]) / length,
            (tau[0] * e_[1] - tau[1] * e_[0]) / length,
        ]
        out.append((*d_total, *tau, *(0.5 * d_total[k] + off[k] for k in range(3))))
    return out


# ---- baseline 2: CasADi SX, the element mapped over N_E elements (awebox's way) ------------


def casadi_segment(n_elements: int, models: str = "multi"):
    """A CasADi Function of one packed state ``x`` (13 numbers) -> drag, moment and node forces.

    The element function implements the note's eqs. (5)-(10) on the element's end nodes (its
    averages are the midpoints, eqs. 1-4), ``Function.map`` evaluates it over the elements, and
    the moment (eq. 11, physical sign) and the corrected equivalent split follow.
    ``models="all"`` adds the one-element 'split' and 'single' models, as the batch computes.
    """
    import casadi as ca

    qu, ql, vu, vl = (ca.SX.sym(name, 3) for name in ("qu", "ql", "vu", "vl"))
    d = ca.SX.sym("d")
    qbar, dqbar = (qu + ql) / 2, (vu + vl) / 2  # element averages (eqs. 1-4)
    z = qbar[2]
    u = ca.if_else(z > 0, U_REF * (ca.fmax(z, 0) / Z_REF) ** ALPHA, 0)  # power-law wind
    ua = ca.vertcat(u, 0, 0) - dqbar  # eqs. (6)-(7)
    speed = ca.sqrt(ca.dot(ua, ua) + EPS**2)  # eq. (8)
    te = qu - ql
    l_perp = ca.sqrt(ca.dot(te, te) - (ca.dot(te, ua) / speed) ** 2 + EPS**2)  # eq. (9)
    drag = CD * RHO / 2 * speed * d * l_perp * ua  # eqs. (5), (10)
    element = ca.Function("element", [qu, ql, vu, vl, d], [drag])

    x = ca.SX.sym("x", 13)
    q_u, q_l, dq_u, dq_l, dia = x[0:3], x[3:6], x[6:9], x[9:12], x[12]
    t = q_u - q_l
    length = ca.norm_2(t)
    unit = t / length

    def model(n: int) -> list:
        edges = np.linspace(0.0, 1.0, n + 1)
        mapped = element.map(n)
        at = lambda q0, dq, s: ca.horzcat(*[q0 + s[e] * dq for e in range(n)])  # noqa: E731
        de = mapped(
            at(q_l, t, edges[1:]),
            at(q_l, t, edges[:-1]),
            at(dq_l, dq_u - dq_l, edges[1:]),
            at(dq_l, dq_u - dq_l, edges[:-1]),
            ca.repmat(dia, 1, n),
        )
        total = ca.sum2(de)
        first = ca.mtimes(de, ca.DM((np.arange(n) + 0.5) / n))
        tau = ca.cross(t, first - total / 2)
        offset = ca.cross(tau, unit) / length
        return [total, tau, total / 2 + offset, total / 2 - offset]

    outputs = model(n_elements)
    if models == "all":
        one = model(1)
        outputs += [one[0], one[1], one[0] / 2, one[0] / 2] + one
    return ca.Function("segment", [x], [ca.vertcat(*outputs)])


def packed(states: SegmentStates) -> np.ndarray:
    return np.concatenate(
        [
            states.upper_position,
            states.lower_position,
            states.upper_velocity,
            states.lower_velocity,
            states.diameter[:, None],
        ],
        axis=1,
    )


def have_casadi() -> bool:
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


# ---- reporting ---------------------------------------------------------------------------

ROWS: list[tuple[str, str, str, str]] = []


def row(figure: str, value: str, versus: str = "", goal: str = "") -> None:
    ROWS.append((figure, value, versus, goal))
    print(f"  {figure:<52} {value:>16}  {versus:<44} {goal}", flush=True)


def fmt_rate(x: float) -> str:
    return f"{x:.3g}/s"


def subprocess_time(command: list[str], repeat: int, env: dict[str, str] | None = None) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env=env)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def machine() -> None:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores (nproc), CPU {cpu}")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"casadi {'absent' if not have_casadi() else __import__('casadi').__version__}"
    )
    blas = {k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}
    print(f"OpenBLAS variables: {blas} (no BLAS call is on the timed paths)")
    print(f"date: {time.strftime('%Y-%m-%d %H:%M %Z')}")
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"load average (1, 5, 15 min) at start: {load} (other processes share the {os.cpu_count()} cores)")


#: Floating-point operations of one element evaluation of the compiled loop (power-law wind),
#: counted in physics/fast_kernel.py: the height 2, log 35, exp 37, the wind 3, the element's
#: drag and sums 49; besides them one division (in log) and one square root.
FLOPS_PER_EVALUATION = 126


def roofline() -> float:
    """Element evaluations per second this core could do at best: FLOPS_PER_EVALUATION at the
    measured peak of vector fused multiply-adds, plus one division and one square root at their
    measured vector throughput (they share the divider, so their times add)."""
    import numba

    @numba.njit(fastmath={"contract"}, error_model="numpy")
    def fma_loop(x, a, b, repeat):  # 64 independent chains of v = a v + b, 16 flops a load
        for _ in range(repeat):
            for j in range(x.shape[0]):
                v = x[j]
                v = a * v + b
                v = a * v + b
                v = a * v + b
                v = a * v + b
                v = a * v + b
                v = a * v + b
                v = a * v + b
                v = a * v + b
                x[j] = v
        return x

    @numba.njit(error_model="numpy")
    def div_sqrt_loop(x, repeat):  # one division and one square root per element
        for _ in range(repeat):
            for j in range(x.shape[0]):
                x[j] = np.sqrt(1.0 + 1.0 / x[j])
        return x

    x = np.full(64, 1.5)
    fma_loop(x, 0.999, 0.001, 10)
    div_sqrt_loop(x, 10)
    repeat = 200_000
    t = median_time(lambda: fma_loop(x, 0.999, 0.001, repeat // 4), 5)
    flops = 16 * 64 * (repeat // 4) / t
    t = median_time(lambda: div_sqrt_loop(x, repeat // 10), 5)
    div_sqrt = 64 * (repeat // 10) / t
    print(f"  (roofline probes: {flops:.3g} flop/s in FMAs, {div_sqrt:.3g} division + sqrt pairs/s)")
    return 1.0 / (FLOPS_PER_EVALUATION / flops + 1.0 / div_sqrt)


def bench_kernel(repeat: int) -> dict[str, float]:
    print("\n1. kernel throughput: N_E = 10, power-law wind, drag + moment + split, one core")
    m = 200_000
    states = smooth_states(m)
    rates: dict[str, float] = {}
    kernel_repeat = max(9, repeat)  # cheap: more repetitions against the noise of a shared machine
    t = median_time(lambda: fast.model_forces(states, ENV, N_E, EPS, "equivalent", ("multi",)), kernel_repeat)
    rates["numba"] = m * N_E / t
    t = median_time(lambda: fast.model_forces(states, ENV, N_E, EPS), kernel_repeat)
    rates["numba, all three models"] = m * (N_E + 1) / t
    small = states.take(np.arange(20_000))
    t = median_time(lambda: evaluate_states(small, ENV, N_E, EPS, models=("multi",), reference=False), repeat)
    rates["numpy"] = 20_000 * N_E / t
    tiny = states.take(np.arange(1000))
    t = median_time(lambda: naive_loop(tiny, N_E), max(1, repeat // 2))
    rates["naive"] = 1000 * N_E / t
    # Check that the baselines compute the same thing (the kernel is tested; these are not).
    ref = fast.model_forces(tiny, ENV, N_E, EPS, "equivalent", ("multi",))["multi"]
    naive = np.array(naive_loop(tiny, N_E))
    scale = np.linalg.norm(ref.total, axis=1)
    agree = {"naive": float(np.max(np.linalg.norm(naive[:, :3] - ref.total, axis=1) / scale))}
    if have_casadi():
        f = casadi_segment(N_E)
        x = packed(tiny)
        t = median_time(lambda: [f(x[i]) for i in range(len(x))], max(1, repeat // 2))
        rates["casadi"] = 1000 * N_E / t
        got = np.array([np.asarray(f(x[i])).ravel() for i in range(len(x))])
        agree["casadi"] = float(np.max(np.linalg.norm(got[:, :3] - ref.total, axis=1) / scale))
        many = states.take(np.arange(20_000))
        fm = f.map(20_000)
        xm = packed(many).T
        t = median_time(lambda: fm(xm), repeat)
        rates["casadi, also mapped over states"] = 20_000 * N_E / t
    goal = "goal >= 1e8/s"
    row(
        "fused loop (numba), 'multi'",
        fmt_rate(rates["numba"]),
        "",
        f"{goal}: {'met' if rates['numba'] >= 1e8 else 'NOT met'}",
    )
    roof = roofline()
    rates["roofline"] = roof
    row(
        "  roofline of one element evaluation, this core",
        fmt_rate(roof),
        f"kernel at {rates['numba'] / roof:.0%} of it",
    )
    row("fused loop (numba), split + single + multi", fmt_rate(rates["numba, all three models"]))
    for name in ("numpy", "naive", "casadi", "casadi, also mapped over states"):
        if name in rates:
            label = {
                "numpy": "generic numpy path (evaluate_states)",
                "naive": "naive Python loop",
                "casadi": "CasADi SX mapped over elements, per state",
                "casadi, also mapped over states": "CasADi SX mapped over elements and states",
            }[name]
            row(
                f"  baseline: {label}",
                fmt_rate(rates[name]),
                f"fused loop is {rates['numba'] / rates[name]:,.1f} x",
            )
    print(f"  (baselines' total drag against the kernel's, max relative difference: {agree})")
    return rates


def copy_with_h5py_filter(source: Path, target: Path) -> None:
    """Copy a state file's datasets and attributes, written by h5py's gzip filter (level 4)."""
    import h5py

    with h5py.File(source, "r") as a, h5py.File(target, "w") as b:
        for key, value in a.attrs.items():
            b.attrs[key] = value

        def copy(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                chunks = (min(32768, obj.shape[0]), *obj.shape[1:]) if obj.ndim else None
                d = b.create_dataset(name, data=obj[()], chunks=chunks, compression="gzip", shuffle=True)
                for key, value in obj.attrs.items():
                    d.attrs[key] = value
            elif isinstance(obj, h5py.Group):
                group = b.require_group(name)
                for key, value in obj.attrs.items():
                    group.attrs[key] = value

        a.visititems(copy)


def bench_whole_run(m: int, repeat: int, rates: dict[str, float], directory: Path) -> None:
    print(f"\n2. whole `tetherdrag batch` run: {m:,} states, N_E = 10, no reference (fresh process each)")
    states_file = directory / "states.h5"
    subprocess.run(
        [str(BIN / "tetherdrag"), "batch", "--example", str(states_file), "--states", str(m), "--quiet"],
        check=True,
    )
    # The same states as a user's file would hold them: written by h5py's own gzip filter
    # (level 4, shuffle), which tetherdrag's reader inflates as it is (no stored planes).
    h5py_file = directory / "states-h5py.h5"
    copy_with_h5py_filter(states_file, h5py_file)
    # Rounds, each one CasADi sample and one run of every configuration, so that the ratios
    # compare figures measured under the same load of the shared machine.
    configs = [(c, w) for c in ("gzip", "lzf", "none") for w in (1, 2)] + [("gzip, h5py-written input", 1)]
    samples: dict[tuple[str, int], list[float]] = {key: [] for key in configs}
    casadi_samples: list[float] = []
    casadi = None
    if have_casadi():
        # CasADi on the same states, all three models as the batch computes them: timed on a
        # sample of the file's states and scaled to M.
        from tetherdrag_cli.io.hdf5io import StateReader

        with StateReader(states_file) as reader:
            sample = reader.read(0, min(m, 10_000)).states
        f = casadi_segment(N_E, "all")
        x = packed(sample)
        [f(x[i]) for i in range(100)]  # warm-up
        casadi = (f, x)
    for _ in range(max(3, repeat // 2 + 1)):
        if casadi is not None:
            f, x = casadi
            t = time.perf_counter()
            [f(x[i]) for i in range(len(x))]
            casadi_samples.append((time.perf_counter() - t) / len(x) * m)
        for compression, workers in configs:
            source = h5py_file if "h5py" in compression else states_file
            codec = compression.split(",")[0]
            out = directory / f"r-{codec}-{workers}.h5"
            command = [str(BIN / "tetherdrag"), "batch", str(source), "--case", str(TEMPLATE)]
            command += ["--out", str(out), "--elements", str(N_E), "--quiet"]
            command += ["--compression", codec, "--workers", str(workers)]
            samples[(compression, workers)].append(subprocess_time(command, 1))
            out.unlink()
    runs = {key: statistics.median(v) for key, v in samples.items()}
    casadi_all = statistics.median(casadi_samples) if casadi_samples else None
    if casadi_all is not None:
        row(
            "  baseline: CasADi evaluation of the same states",
            f"{casadi_all:.1f} s",
            f"(per-state calls, scaled to M; rounds {', '.join(f'{c:.1f}' for c in casadi_samples)})",
        )
        for key, label in [
            (("gzip", 1), "default run"),
            (("gzip, h5py-written input", 1), "h5py-written input"),
        ]:
            per_round = [c / r for c, r in zip(casadi_samples, samples[key], strict=True)]
            row(
                f"  {label} vs CasADi, round by round",
                ", ".join(f"{r:.1f} x" for r in per_round),
                f"median {statistics.median(per_round):.1f} x",
            )
    command = [str(BIN / "tetherdrag"), "batch", str(states_file), "--case", str(TEMPLATE), "--quiet"]
    command += ["--out", str(directory / "r-numpy.h5"), "--elements", str(N_E), "--compression", "none"]
    env = dict(os.environ, TETHERDRAG_NO_NUMBA="1")
    numpy_run = subprocess_time(command, max(1, repeat // 2), env=env)
    naive_all = m * (N_E + 1) / rates["naive"]
    row("  baseline: naive Python loop on the same states", f"{naive_all:.0f} s", "(scaled to M)")
    for (compression, workers), seconds in runs.items():
        versus = f"naive {naive_all / seconds:,.0f} x"
        goal = ""
        if casadi_all is not None:
            ratio = casadi_all / seconds
            versus = f"CasADi {ratio:,.1f} x, " + versus
            goal = f"goal >= 25 x CasADi: {'met' if ratio >= 25 else 'NOT met'}"
        row(f"batch, --compression {compression}, --workers {workers}", f"{seconds:.2f} s", versus, goal)
    versus = f"numba kernel (same options) is {numpy_run / runs[('none', 1)]:.1f} x faster"
    row("batch, numpy path (TETHERDRAG_NO_NUMBA=1), --compression none", f"{numpy_run:.2f} s", versus)
    bench_breakdown(states_file, directory, repeat)


BREAKDOWN = """
import sys, time
t0 = time.perf_counter()
from tetherdrag_cli.cli import keep_freed_memory
keep_freed_memory()  # as the command line does
import numpy, h5py, click, rich
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.io.hdf5io import AtomicWriter, StateReader
from tetherdrag_cli.physics import fast
from tetherdrag_cli.studies import batch
t1 = time.perf_counter()
case = load_case(sys.argv[2], require_segment=False)
fast.warm_up(case.environment)
t2 = time.perf_counter()
options = batch.options_for(case, 10)
size = batch.DEFAULT_CHUNK_SIZE
with StateReader(sys.argv[1]) as reader:
    m = reader.n_states
    chunks = [reader.read(a, min(a + size, m)) for a in range(0, m, size)]
t3 = time.perf_counter()
for c in chunks:  # as a run computes: one chunk's results at a time, their memory reused
    batch.compute_chunk(c.states, case.environment, options)
t4 = time.perf_counter()
results = [batch.compute_chunk(c.states, case.environment, options) for c in chunks]  # kept: untimed
specs, groups = batch._specs(options)
times = []
for compression in ("gzip", "lzf", "none"):
    t = time.perf_counter()
    with AtomicWriter(sys.argv[3], m, specs, {}, groups, compression) as writer:
        for c, r in zip(chunks, results):
            writer.write(c.start, r)
        writer.commit()
    times.append(time.perf_counter() - t)
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3, *times)
"""


def bench_breakdown(states_file: Path, directory: Path, repeat: int) -> None:
    """Where a whole run's time goes: each part on its own, in a fresh process, medians."""
    script = directory / "breakdown.py"
    script.write_text(BREAKDOWN)
    out = directory / "breakdown.h5"
    runs = []
    for _ in range(max(3, repeat // 2 + 1)):
        done = subprocess.run(
            [sys.executable, str(script), str(states_file), str(TEMPLATE), str(out)],
            check=True,
            capture_output=True,
            text=True,
        )
        runs.append([float(v) for v in done.stdout.split()])
    start = subprocess_time([sys.executable, "-c", "pass"], 5)
    parts = [statistics.median(r[k] for r in runs) for k in range(7)]
    print("  breakdown of a run, each part alone in one fresh process (medians):")
    labels = [
        "interpreter start",
        "imports (numpy, h5py, click, rich, tetherdrag)",
        "load the compiled loop (llvmlite, from the kernel cache)",
        "read and check the states",
        "compute the three models, one thread",
        "write the results: gzip (direct chunks, threads)",
        "write the results: lzf (h5py filter)",
        "write the results: none (direct chunks)",
    ]
    for label, value in zip(labels, [start, *parts], strict=True):
        row(f"    {label}", f"{value:.3f} s")


def bench_workers(repeat: int, directory: Path) -> None:
    m = 40_000
    print(f"\n2b. workers: `tetherdrag batch --reference` on {m:,} states of the orbit example")
    states_file = directory / "orbit.h5"
    subprocess.run(
        [str(BIN / "tetherdrag"), "batch", "--example", str(states_file), "--states", str(m), "--quiet"],
        check=True,
    )
    times = {}
    for workers in (1, 2):
        command = [str(BIN / "tetherdrag"), "batch", str(states_file), "--case", str(TEMPLATE), "--quiet"]
        command += ["--out", str(directory / "ref.h5"), "--elements", str(N_E), "--reference"]
        command += ["--workers", str(workers), "--chunk-size", "4096"]
        times[workers] = subprocess_time(command, max(1, repeat // 2))
    row("batch --reference, --workers 1", f"{m / times[1]:,.0f} states/s", f"{times[1]:.2f} s")
    row(
        "batch --reference, --workers 2",
        f"{m / times[2]:,.0f} states/s",
        f"{times[1] / times[2]:.2f} x --workers 1",
    )


def bench_reference(repeat: int) -> None:
    print("\n3. the reference at scale: rtol 1e-10, smooth states (above the ground, power-law wind)")
    from scipy.integrate import quad_vec

    from tetherdrag_cli.physics.elements import drag_density
    from tetherdrag_cli.studies.batch import REFERENCE_STATES_PER_CALL

    m = 20_000
    states = smooth_states(m, seed=11)

    def chunked() -> None:
        for start in range(0, m, REFERENCE_STATES_PER_CALL):
            reference_load(fast.state_rows(states, start, start + REFERENCE_STATES_PER_CALL), ENV, rtol=1e-10)

    rate = m / median_time(chunked, max(3, repeat // 2))
    whole = m / median_time(lambda: reference_load(states, ENV, rtol=1e-10), 3)
    few = states.take(np.arange(30))

    def scipy_loop() -> None:
        for i in range(len(few)):
            one = few.take([i])

            def g(phi: float, one: SegmentStates = one) -> np.ndarray:
                f = drag_density(one, np.array([phi]), ENV)[0, 0]
                return np.concatenate([f, phi * f])

            quad_vec(g, 0.0, 1.0, epsrel=1e-10, epsabs=0.0)

    scipy_rate = len(few) / median_time(scipy_loop, 1)
    goal = f"goal >= 5,000/s: {'met' if rate >= 5000 else 'NOT met'}"
    row(f"reference_load, {REFERENCE_STATES_PER_CALL} states per call", fmt_rate(rate), "", goal)
    row(f"reference_load, all {m:,} states in one call", fmt_rate(whole))
    row(
        "  baseline: scipy quad_vec, one state at a time",
        fmt_rate(scipy_rate),
        f"reference is {rate / scipy_rate:,.0f} x",
    )


def bench_startup(repeat: int, directory: Path) -> None:
    print("\n4. start-up")
    t = subprocess_time([str(BIN / "tetherdrag"), "--help"], max(5, repeat))
    row("tetherdrag --help", f"{t * 1000:.0f} ms", "", f"goal < 400 ms: {'met' if t < 0.4 else 'NOT met'}")
    probe = (
        "import sys, time; "
        "from tetherdrag_cli.physics import fast; from tetherdrag_cli.physics.environment import Environment, PowerWind, UniformAir; "
        "from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient; "
        "from tetherdrag_cli.physics.segment import SegmentStates; "
        "env = Environment(PowerWind(10.0), UniformAir(), ConstantDragCoefficient()); "
        "s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 0, 0], 1e-3); "
        "t2 = time.perf_counter(); fast.model_forces(s, env, 10); t3 = time.perf_counter(); "
        "print(t3 - t2, int('numba' in sys.modules))"
    )
    cache = directory / "kernel-cache"

    def probe_run() -> tuple[float, float]:
        env = dict(
            os.environ, NUMBA_CACHE_DIR=str(cache / "numba"), TETHERDRAG_CACHE_DIR=str(cache / "native")
        )
        out = subprocess.run(
            [sys.executable, "-c", probe], check=True, capture_output=True, text=True, env=env
        )
        a, b = out.stdout.split()
        return float(a), float(b)

    numba_import = subprocess_time(
        [sys.executable, "-c", "import numba"], max(3, repeat // 2)
    ) - subprocess_time([sys.executable, "-c", "import numpy"], max(3, repeat // 2))
    cold = []
    for _ in range(max(1, repeat // 2)):
        shutil.rmtree(cache, ignore_errors=True)
        cold.append(probe_run())
    warm = [probe_run() for _ in range(max(1, repeat // 2))]
    row("import numba (not done once the kernels are cached)", f"{numba_import * 1000:.0f} ms")
    row(
        "first call, empty caches (numba compiles the loop)",
        f"{statistics.median(c[0] for c in cold) * 1000:.0f} ms",
    )
    imported = "numba imported" if any(w[1] for w in warm) else "numba not imported"
    row(
        "first call, kernel cached (llvmlite links it)",
        f"{statistics.median(w[0] for w in warm) * 1000:.0f} ms",
        f"({imported})",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=1_000_000, help="M of the whole-run figure")
    parser.add_argument("--repeat", type=int, default=5, help="repetitions per figure (median)")
    args = parser.parse_args()
    machine()
    with tempfile.TemporaryDirectory(prefix="tetherdrag-bench-") as tmp:
        rates = bench_kernel(args.repeat)
        bench_whole_run(args.states, args.repeat, rates, Path(tmp))
        bench_workers(args.repeat, Path(tmp))
        bench_reference(args.repeat)
        bench_startup(args.repeat, Path(tmp))
    from bench_flexible import bench_flexible

    bench_flexible(args.repeat, row)


if __name__ == "__main__":
    main()

"""``tetherdrag batch`` at speed: direct-chunk writing and reading, and the failures around it.

The oracle of the file tests is h5py's own filter pipeline (and h5dump where installed): a file
written by direct chunks must read back, through plain h5py, exactly as the arrays written and
as a file h5py wrote with the same filters. The failure tests run the CLI in a subprocess,
where signals, exit codes and files on disk are the point (issue 12's cases for batch).
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import CASES, random_states, run_process
from input_files import read_results, sample_states, write_states

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io import hdf5_codec, hdf5io
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.io.hdf5io import AtomicWriter, DatasetSpec, NoSpaceError, StateReader
from tetherdrag_cli.studies.batch import options_for, run_batch, write_example

CROSSWIND = CASES / "crosswind-main-tether.toml"
SPECS = [
    DatasetSpec("results/a/total", (3,), "f8", {"unit": "N"}),
    DatasetSpec("results/a/scalar", (), "f8", {}),
    DatasetSpec("results/a/flag", (), "bool", {}),
    DatasetSpec("results/a/count", (), "i4", {}),
]


def _arrays(rng: np.random.Generator, m: int) -> dict[str, np.ndarray]:
    return {
        "results/a/total": rng.normal(size=(m, 3)) * 10.0 ** rng.integers(-5, 5, (m, 1)),
        "results/a/scalar": np.where(rng.random(m) < 0.1, np.nan, rng.normal(size=m)),
        "results/a/flag": rng.random(m) < 0.5,
        "results/a/count": rng.integers(-(2**31), 2**31 - 1, m).astype(np.int32),
    }


def _write_direct(path: Path, arrays: dict[str, np.ndarray], compression: str, pieces: list[int]) -> None:
    m = len(arrays["results/a/total"])
    with AtomicWriter(path, m, SPECS, {"tool": "test"}, compression=compression, threads=3) as writer:
        start = 0
        for size in pieces:
            stop = min(m, start + size)
            writer.write(start, {k: v[start:stop] for k, v in arrays.items()})
            start = stop
        assert start == m
        writer.commit()


@pytest.mark.parametrize("dtype", ["<f8", ">f8", "<i4", "<i8", "|b1"])
@pytest.mark.parametrize("n", [1, 7, 4096, 98_304])
def test_compiled_shuffle_is_numpys_transpose(dtype: str, n: int) -> None:
    # Oracle: HDF5's shuffle filter is the transpose of the (elements, bytes) matrix, written
    # here in numpy; the compiled loops (8-byte elements through uint64 shifts, others byte by
    # byte) must give the same bytes and invert each other.
    assert hdf5_codec.use_compiled_shuffle()
    rng = np.random.default_rng(n)
    block = rng.integers(0, 256, n * np.dtype(dtype).itemsize, dtype=np.uint8).view(dtype)
    raw = block.view(np.uint8)
    expected = np.ascontiguousarray(raw.reshape(-1, block.dtype.itemsize).T).reshape(-1)
    shuffled = hdf5_codec.shuffle_bytes(block)
    assert shuffled.tobytes() == expected.tobytes()
    back = hdf5_codec.unshuffle_bytes(expected.tobytes(), block.dtype)
    assert back.dtype == block.dtype and back.tobytes() == raw.tobytes()


@pytest.mark.parametrize("planes", [1, 4, 8])
@pytest.mark.parametrize("kind", ["random", "zeros", "mixed", "exponents"])
@pytest.mark.parametrize("n", [1, 100, 16_383, 65_535, 65_536, 140_000])
def test_plane_deflate_is_a_standard_zlib_stream(planes: int, kind: str, n: int) -> None:
    # Oracle: Python's zlib (the reference inflater, which checks the Adler-32) must give back
    # the bytes; planes of random bytes are stored, others deflated, and a plane longer than a
    # stored block (65,535 bytes) spans several.
    rng = np.random.default_rng(n + planes)
    size = n * planes
    if kind == "random":
        data = rng.integers(0, 256, size, dtype=np.uint8)
    elif kind == "zeros":
        data = np.zeros(size, dtype=np.uint8)
    elif kind == "mixed":  # random planes, then constant ones: the shuffled doubles' pattern
        data = np.concatenate([rng.integers(0, 256, n, dtype=np.uint8) if k % 2 else np.full(n, 0x40, np.uint8)
                               for k in range(planes)])  # fmt: skip
    else:
        data = hdf5_codec.shuffle_bytes(rng.normal(size=size // 8 + 1)).reshape(-1)[:size].copy()
    stream = hdf5_codec.deflate_planes(data, planes)
    assert stream[:2] == hdf5_codec.ZLIB_HEADER
    assert zlib.decompress(stream) == data.tobytes()
    if kind == "zeros" and size > 1000:
        assert len(stream) < size / 50  # deflated, not stored
    if kind == "random":  # stored: 5 bytes of block header per 65,535, header and trailer
        assert len(stream) <= size + 5 * (size // 65_535 + planes + 1) + 6


def test_plane_deflate_is_no_larger_than_whole_deflate_by_much() -> None:
    # The doubles of a result: whole-chunk ISA-L deflate is the yardstick (the previous writer).
    rng = np.random.default_rng(3)
    block = rng.normal(size=(32_768, 3)) * np.array([1e3, 1e2, 1e1])
    data = hdf5_codec.shuffle_bytes(block)
    planes = hdf5_codec.deflate_planes(data, 8)
    whole = hdf5_codec._DEFLATE(data, hdf5_codec.ISAL_LEVEL)
    assert zlib.decompress(planes) == zlib.decompress(whole) == data.tobytes()
    assert len(planes) < 1.05 * len(whole)


@pytest.mark.parametrize("compression", ["gzip", "none"])
def test_direct_chunks_read_back_as_h5py_filters_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, compression: str
) -> None:
    # Small HDF5 chunks (37 rows) and writes of uneven sizes: chunks filled from several writes,
    # whole chunks straight from one write, and the file's last, partial chunk.
    monkeypatch.setattr(hdf5io, "CHUNK_ROWS", 37)
    rng = np.random.default_rng(16)
    m = 1000
    arrays = _arrays(rng, m)
    direct = tmp_path / "direct.h5"
    _write_direct(direct, arrays, compression, [5, 80, 37, 37, 1, 200, 640])
    # The previous writer: h5py's filter pipeline with the same options.
    filtered = tmp_path / "filtered.h5"
    options = hdf5io.COMPRESSION[compression]
    with h5py.File(filtered, "w") as f:
        for spec in SPECS:
            f.create_dataset(spec.path, data=arrays[spec.path], chunks=(37, *spec.row_shape), **options)
    with h5py.File(direct, "r") as a, h5py.File(filtered, "r") as b:
        for spec in SPECS:
            x, y = a[spec.path], b[spec.path]
            assert (x.compression, x.compression_opts, x.shuffle) == (
                y.compression,
                y.compression_opts,
                y.shuffle,
            )
            assert x.chunks == y.chunks and x.dtype == y.dtype
            # identical decompressed data, NaN included, and equal to what was written
            assert x[()].tobytes() == y[()].tobytes() == arrays[spec.path].tobytes()
    if compression == "gzip":  # stored deflated: a chunk of the 0/1 flags shrinks
        with h5py.File(direct, "r") as a:
            assert a["results/a/flag"].id.get_chunk_info(0).size < 37


def test_large_direct_chunks_of_planes_read_back_as_h5py_filters_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Chunks of 2,048 rows (48 KiB of doubles): deflated plane by plane (deflate_planes), which
    # plain h5py must read as it reads its own filter's output.
    monkeypatch.setattr(hdf5io, "CHUNK_ROWS", 2048)
    rng = np.random.default_rng(17)
    m = 10_000
    arrays = _arrays(rng, m)
    arrays["results/a/total"][:3000] = 0.0  # planes that deflate to nothing
    direct = tmp_path / "direct.h5"
    _write_direct(direct, arrays, "gzip", [3000, 2048, 4952])
    with h5py.File(direct, "r") as a:
        for spec in SPECS:
            assert a[spec.path].compression == "gzip" and a[spec.path].shuffle
            assert a[spec.path][()].tobytes() == arrays[spec.path].tobytes()
        # zeros, deflated (8 planes of about 30 bytes each), not stored (49,152 bytes)
        assert a["results/a/total"].id.get_chunk_info(0).size < 1000


@pytest.mark.skipif(shutil.which("h5dump") is None, reason="h5dump (hdf5-tools) not installed")
def test_h5dump_reads_a_direct_chunk_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The HDF5 library's own tool, without h5py: the file is standard shuffle + deflate.
    monkeypatch.setattr(hdf5io, "CHUNK_ROWS", 64)
    rng = np.random.default_rng(5)
    arrays = _arrays(rng, 300)
    path = tmp_path / "r.h5"
    _write_direct(path, arrays, "gzip", [100, 200])
    out = subprocess.run(
        ["h5dump", "-p", "-m", "%.17g", "-d", "/results/a/total", str(path)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "SHUFFLE" in out and "DEFLATE" in out
    body = out.split("DATA {", 1)[1].split("}", 1)[0]
    rows = [line.split(":", 1)[1] for line in body.splitlines() if re.match(r"\s*\(\d+,\d+\):", line)]
    numbers = [float(v) for line in rows for v in line.split(",") if v.strip()]
    assert np.array_equal(np.array(numbers).reshape(-1, 3), arrays["results/a/total"])


def test_rows_must_come_in_order(tmp_path: Path) -> None:
    with AtomicWriter(tmp_path / "r.h5", 10, SPECS[:1], {}) as writer:
        writer.write(0, {"results/a/total": np.zeros((4, 3))})
        with pytest.raises(ValueError, match="in order"):
            writer.write(6, {"results/a/total": np.zeros((4, 3))})
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_results_bit_identical_across_chunk_sizes_and_workers_over_many_hdf5_chunks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kernel: str
) -> None:
    # HDF5 chunks of 101 rows, so that every run below stages rows across chunk boundaries in
    # its own way; the kernel's blocks of 64 states fall differently in every chunk size.
    from tetherdrag_cli.physics import fast

    if kernel == "numpy":
        monkeypatch.setenv(fast.NO_NUMBA_VARIABLE, "1")
    else:
        pytest.importorskip("numba")
        monkeypatch.delenv(fast.NO_NUMBA_VARIABLE, raising=False)
    monkeypatch.setattr(hdf5io, "CHUNK_ROWS", 101)
    rng = np.random.default_rng(12)
    path = write_states(tmp_path / "s.h5", sample_states(rng, 2000))
    case = load_case(CROSSWIND, require_segment=False)
    runs = {}
    for chunk, workers in ((2000, 1), (333, 1), (64, 2), (999, 2), (1, 1)):
        out = tmp_path / f"r-{chunk}-{workers}.h5"
        run_batch(path, case, out, options_for(case, chunk_size=chunk, workers=workers))
        runs[(chunk, workers)] = read_results(out)
    first = runs[(2000, 1)]
    for key, got in runs.items():
        assert set(got) == set(first)
        for name, value in got.items():
            assert value.tobytes() == first[name].tobytes(), (key, name)


# ---- reading state files directly ---------------------------------------------------------

LAYOUTS = {
    "gzip+shuffle": {"chunks": (1000, 3), "compression": "gzip", "shuffle": True},
    "gzip": {"chunks": (777, 3), "compression": "gzip", "compression_opts": 6},
    "chunked raw": {"chunks": (500, 3)},
    "contiguous": {},
    "lzf (through h5py)": {"chunks": (1000, 3), "compression": "lzf"},
    "fletcher32 (through h5py)": {"chunks": (1000, 3), "fletcher32": True},
    "partial rows (through h5py)": {"chunks": (1000, 1), "compression": "gzip"},
}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("byteorder", ["<f8", ">f8"])
def test_state_reader_reads_every_layout_as_h5py(tmp_path: Path, layout: str, byteorder: str) -> None:
    rng = np.random.default_rng(7)
    states = random_states(rng, 4321)
    data = {
        "q_upper": states.upper_position,
        "q_lower": states.lower_position,
        "dq_upper": states.upper_velocity,
        "dq_lower": states.lower_velocity,
    }
    path = tmp_path / "s.h5"
    options = LAYOUTS[layout]
    with h5py.File(path, "w") as f:
        for name, value in data.items():
            f.create_dataset(f"states/{name}", data=value.astype(byteorder), **options)
        diameter_options = {k: (v[0],) if k == "chunks" else v for k, v in options.items()}
        f.create_dataset("states/diameter", data=states.diameter.astype(byteorder), **diameter_options)
    direct_expected = "through" not in layout and layout != "contiguous"
    with StateReader(path) as reader:
        assert (reader._direct["q_upper"] is not None) == direct_expected
        for start, stop in ((0, 4321), (999, 2001), (4000, 4321), (10, 11), (0, 1000)):
            chunk = reader.read(start, stop).states
            assert np.array_equal(chunk.upper_position, data["q_upper"][start:stop])
            assert np.array_equal(chunk.lower_velocity, data["dq_lower"][start:stop])
            assert np.array_equal(chunk.diameter, states.diameter[start:stop])
            assert chunk.upper_position.dtype == np.float64 and chunk.upper_position.dtype.isnative


@pytest.mark.parametrize("layout", ["gzip+shuffle", "gzip", "chunked raw", "lzf (through h5py)"])
@pytest.mark.parametrize("byteorder", ["<f8", ">f8"])
@pytest.mark.parametrize("shuffle", ["compiled", "numpy"])
def test_sequential_reads_are_the_bytes_h5py_reads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, layout: str, byteorder: str, shuffle: str
) -> None:
    # The reader decodes a chunk that lies wholly in the rows asked for straight into the
    # result's rows, and a chunk a read cuts on its own (kept for the next read). Read as the
    # batch reads, in consecutive ranges of several sizes (on, across and inside the chunks
    # of 1000 rows), every row must be the bytes h5py's filters give, -0.0 and subnormal
    # values included, with the compiled and with numpy's unshuffle.
    if shuffle == "compiled":
        if not hdf5_codec.use_compiled_shuffle():
            pytest.skip("numba not installed")
    else:
        monkeypatch.setitem(hdf5_codec._COMPILED_SHUFFLE, "module", None)
    rng = np.random.default_rng(17)
    m = 5003
    data = {
        name: rng.normal(size=(m, 3)) * 10.0 ** rng.integers(-150, 150, (m, 1))
        for name in ("q_upper", "q_lower", "dq_upper", "dq_lower")
    }
    data["dq_lower"][::7, 1] = -0.0
    data["dq_upper"][::11, 2] = 5e-324
    diameter = rng.uniform(1e-3, 1e-2, m)
    path = tmp_path / "s.h5"
    options = LAYOUTS[layout]
    with h5py.File(path, "w") as f:
        for name, value in data.items():
            f.create_dataset(f"states/{name}", data=value.astype(byteorder), **options)
        diameter_options = {k: (v[0],) if k == "chunks" else v for k, v in options.items()}
        f.create_dataset("states/diameter", data=diameter.astype(byteorder), **diameter_options)
    with h5py.File(path) as f:
        expected = {name: np.asarray(f[f"states/{name}"][()], dtype=np.float64) for name in data}
    for size in (1000, 2000, 999, 1001, 333, 5003, 1):
        with StateReader(path) as reader:
            got: dict[str, list[np.ndarray]] = {name: [] for name in data}
            diameters = []
            for start in range(0, m, size) if size > 1 else range(990, 1010):
                states = reader.read(start, min(m, start + size)).states
                got["q_upper"].append(states.upper_position)
                got["q_lower"].append(states.lower_position)
                got["dq_upper"].append(states.upper_velocity)
                got["dq_lower"].append(states.lower_velocity)
                diameters.append(states.diameter)
        rows = slice(None) if size > 1 else slice(990, 1010)
        for name, parts in got.items():
            assert np.concatenate(parts).tobytes() == expected[name][rows].tobytes(), (size, name)
        assert np.concatenate(diameters).tobytes() == diameter[rows].tobytes(), size


@pytest.mark.parametrize("userblock", [0, 1024])
def test_chunks_read_from_the_file_are_hdf5s(tmp_path: Path, userblock: int) -> None:
    # The reader reads a chunk's stored bytes itself (os.pread at the address HDF5 gives, in
    # the pool's threads) where the file has no user block: there the addresses are offsets
    # in the file. With a user block HDF5 reads them. Either way the rows are h5py's.
    rng = np.random.default_rng(19)
    states = random_states(rng, 3000)
    path = tmp_path / "s.h5"
    data = {
        "q_upper": states.upper_position,
        "q_lower": states.lower_position,
        "dq_upper": states.upper_velocity,
        "dq_lower": states.lower_velocity,
    }
    with h5py.File(path, "w", userblock_size=userblock) as f:
        for name, value in data.items():
            f.create_dataset(f"states/{name}", data=value, chunks=(700, 3), compression="gzip", shuffle=True)
        f.create_dataset("states/diameter", data=states.diameter, chunks=(700,), compression="gzip")
    with StateReader(path) as reader:
        located = [bool(d._where) for d in reader._direct.values() if d is not None]
        assert located == [userblock == 0] * 5
        got = [reader.read(a, min(3000, a + 1000)).states for a in range(0, 3000, 1000)]
    assert np.concatenate([g.lower_velocity for g in got]).tobytes() == data["dq_lower"].tobytes()
    assert np.concatenate([g.diameter for g in got]).tobytes() == states.diameter.tobytes()


def test_fast_row_check_agrees_with_the_row_by_row_rules(rng: np.random.Generator) -> None:
    # rows_look_good (sums, minima and maxima) must say False wherever first_bad_row finds a
    # row: NaN, infinities, a diameter <= 0, zero-length and overflowing segments, planted in
    # the first, a middle and the last row of every dataset.
    from tetherdrag_cli.io.hdf5io import VECTOR_DATASETS, first_bad_row, rows_look_good

    m = 200
    base = random_states(rng, m)
    arrays = {
        "q_upper": base.upper_position,
        "q_lower": base.lower_position,
        "dq_upper": base.upper_velocity,
        "dq_lower": base.lower_velocity,
    }
    assert rows_look_good(arrays, base.diameter) and first_bad_row(arrays, base.diameter) is None
    for name in (*VECTOR_DATASETS, "diameter"):
        for row in (0, 77, m - 1):
            for value in (np.nan, np.inf, -np.inf, 0.0, -1e-3, 1e200):
                planted = {k: v.copy() for k, v in arrays.items()}
                diameter = base.diameter.copy()
                if name == "diameter":
                    diameter[row] = value
                else:
                    planted[name][row, 1] = value
                found = first_bad_row(planted, diameter)
                if found is not None:
                    assert not rows_look_good(planted, diameter), (name, row, value, found)
    # A zero-length segment, and one whose |t|^2 overflows: no single value is bad.
    for upper in (arrays["q_lower"][5], arrays["q_lower"][5] + 1e155):
        planted = {k: v.copy() for k, v in arrays.items()}
        planted["q_upper"][5] = upper
        assert first_bad_row(planted, base.diameter) is not None
        assert not rows_look_good(planted, base.diameter)
    # Finite values whose sum overflows: the fast check declines, the rules find nothing.
    planted = {k: v.copy() for k, v in arrays.items()}
    planted["dq_upper"][:2] = 1.5e308
    assert not rows_look_good(planted, base.diameter) and first_bad_row(planted, base.diameter) is None


def _corrupt_chunk(path: Path, dataset: str, index: int) -> None:
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info(index)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 3)
        fh.write(b"\xa5" * 64)


@pytest.mark.parametrize("filters", ["gzip", "fletcher32"])
def test_corrupted_chunk_is_one_line(tmp_path: Path, filters: str) -> None:
    # gzip: read directly, deflate's own checksum fails; fletcher32 (with lzf): read by HDF5,
    # whose checksum filter fails. (A filter without a checksum, lzf alone, cannot tell.)
    options = {"compression": "gzip"} if filters == "gzip" else {"compression": "lzf", "fletcher32": True}
    rng = np.random.default_rng(8)
    states = random_states(rng, 5000)
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        for name, value in (
            ("q_upper", states.upper_position),
            ("q_lower", states.lower_position),
            ("dq_upper", states.upper_velocity),
            ("dq_lower", states.lower_velocity),
        ):
            f.create_dataset(f"states/{name}", data=value, chunks=(1000, 3), **options)
    _corrupt_chunk(path, "states/dq_upper", 3)
    out = tmp_path / "r.h5"
    result = _cli(path, out)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "/states/dq_upper rows" in lines[0], lines
    assert "corrupted" in lines[0] or "cannot be read" in lines[0]
    assert not out.exists() and list(tmp_path.glob(".*.part")) == []


def test_dangling_links_are_one_line(tmp_path: Path) -> None:
    rng = np.random.default_rng(9)
    states = random_states(rng, 100)
    soft = write_states(tmp_path / "soft.h5", states, with_diameter=False)
    with h5py.File(soft, "a") as f:
        f["states/diameter"] = h5py.SoftLink("/nowhere")
    external = write_states(tmp_path / "external.h5", states, with_diameter=False)
    with h5py.File(external, "a") as f:
        del f["states/q_lower"]
        f["states/q_lower"] = h5py.ExternalLink("missing.h5", "/q")
    with pytest.raises(InputError, match=r"/states/diameter: a dangling link \(to '/nowhere'\)"):
        StateReader(soft)
    with pytest.raises(InputError, match=r"/states/q_lower: a dangling link \(to 'missing.h5:/q'\)"):
        StateReader(external)
    link = tmp_path / "link.h5"
    link.symlink_to(tmp_path / "gone.h5")
    result = _cli(link, tmp_path / "r.h5")
    assert result.returncode == 2
    assert result.stderr.strip() == f"Error: {link}: a dangling symbolic link (to '{tmp_path / 'gone.h5'}')"


# ---- signals, kills and a full disk, through the CLI ------------------------------------------


def _command(states: Path, out: Path, *extra: str) -> list[str]:
    command = [sys.executable, "-m", "tetherdrag_cli", "batch", str(states), "--case", str(CROSSWIND)]
    return [*command, "--out", str(out), "--quiet", *extra]


def _cli(
    states: Path, out: Path, *extra: str, preexec: Callable[[], None] | None = None
) -> subprocess.CompletedProcess:
    return run_process(
        "batch", states, "--case", CROSSWIND, "--out", out, "--quiet", *extra, preexec=preexec, timeout=120
    )


@pytest.fixture(scope="module")
def orbit_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("orbit") / "s.h5"
    write_example(path, 100_000, compression="none")
    return path


def _wait_for_children(pid: int, count: int, timeout: float = 60.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
        except OSError:
            return []
        kids = [int(k) for k in text.split()]
        if len(kids) >= count:
            return kids
        time.sleep(0.05)
    return []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and prctl")


@linux_only
@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_within_a_second(
    tmp_path: Path, orbit_file: Path, workers: int, sig: int, code: int
) -> None:
    # With the reference on, 100,000 orbit states take tens of seconds: the signal comes while
    # chunks are being computed (workers started, the temporary file open).
    out = tmp_path / "r.h5"
    command = _command(orbit_file, out, "--reference", "--chunk-size", "2048", "--workers", str(workers))
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".r.h5.*.part")) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert list(tmp_path.glob(".r.h5.*.part")), "the run did not start writing"
    if workers > 1:
        assert len(_wait_for_children(process.pid, workers)) >= workers
    time.sleep(0.5)
    sent = time.monotonic()
    process.send_signal(sig)
    _, stderr = process.communicate(timeout=30)
    elapsed = time.monotonic() - sent
    assert process.returncode == code, stderr
    assert stderr.strip() == f"interrupted: nothing written to {out}"
    assert elapsed < 1.0, elapsed
    assert not out.exists() and list(tmp_path.iterdir()) == []


@linux_only
def test_workers_end_when_the_parent_is_killed(tmp_path: Path, orbit_file: Path) -> None:
    # kill -9 of the parent: the workers notice (the kernel's parent-death signal, and their own
    # watch of the parent) and end, releasing the caller's stdout.
    command = _command(orbit_file, tmp_path / "r.h5", "--reference", "--chunk-size", "2048", "--workers", "2")
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    workers = _wait_for_children(process.pid, 2)
    assert len(workers) == 2
    time.sleep(0.5)
    process.kill()
    process.wait()
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers)
    assert process.stdout is not None and process.stdout.read() == b""  # EOF: nobody holds it
    for part in tmp_path.glob(".*.part"):  # SIGKILL cannot clean up (docs/hdf5-format.md)
        part.unlink()


@linux_only
def test_a_killed_worker_is_one_line(tmp_path: Path, orbit_file: Path) -> None:
    out = tmp_path / "r.h5"
    command = _command(orbit_file, out, "--reference", "--chunk-size", "2048", "--workers", "2")
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    workers = _wait_for_children(process.pid, 2)
    assert len(workers) == 2
    time.sleep(0.5)
    os.kill(workers[-1], signal.SIGKILL)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 1
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: a worker process ended"), stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def _limit_file_size(limit: int):
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.parametrize(
    ("limit", "extra"),
    [(4_000_000, ()), (3_000, ()), (4_000_000, ("--compression", "lzf")), (4_000_000, ("--workers", "2"))],
    ids=["gzip", "at-once", "lzf", "workers"],
)
def test_full_disk_is_one_line(tmp_path: Path, orbit_file: Path, limit: int, extra: tuple[str, ...]) -> None:
    # A file-size limit stands in for a full disk: the results (about 20 MB) do not fit in 4 MB
    # (nor in 3 kB: the file's first metadata). The destination keeps its old content.
    out = tmp_path / "r.h5"
    out.write_bytes(b"previous results")
    result = _cli(orbit_file, out, *extra, preexec=_limit_file_size(limit))
    assert result.returncode == 2, result.stderr
    assert result.stderr == f"Error: no space left writing {out}\n"
    assert out.read_bytes() == b"previous results"
    assert list(tmp_path.glob(".*.part")) == []


def test_no_space_error_in_the_library(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # What the command relies on: an ENOSPC on the way to the disk becomes NoSpaceError naming
    # the target, and the temporary file is gone.
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(hdf5io, "encode_chunk", full)
    with pytest.raises(NoSpaceError) as info:
        with AtomicWriter(tmp_path / "r.h5", 10, SPECS[:1], {}) as writer:
            writer.write(0, {"results/a/total": np.zeros((10, 3))})
            writer.commit()
    assert str(info.value) == f"no space left writing {tmp_path / 'r.h5'}"
    assert list(tmp_path.iterdir()) == []


def test_reference_in_several_runs_and_its_stop(rng: np.random.Generator) -> None:
    # More states than one run of the reference holds: the runs' results join up as one call's
    # (bit for bit, each state is refined on its own), and a stop request ends the chunk.
    from tetherdrag_cli.physics.reference import reference_load
    from tetherdrag_cli.studies.batch import REFERENCE_STATES_PER_CALL, BatchInterrupted, compute_chunk

    case = load_case(CROSSWIND, require_segment=False)
    states = random_states(rng, REFERENCE_STATES_PER_CALL + 37)
    options = options_for(case, reference=True)
    out = compute_chunk(states, case.environment, options)
    whole = reference_load(states, case.environment, rtol=options.rtol)
    assert np.array_equal(out["results/reference/n_intervals"], whole.n_intervals)
    calls = []

    def stop_on_second() -> bool:
        calls.append(1)
        return len(calls) > 1

    with pytest.raises(BatchInterrupted):
        compute_chunk(states, case.environment, options, should_stop=stop_on_second)
    assert len(calls) == 2


def test_a_plane_plan_is_reused_then_sampled_again() -> None:
    # The stream is right whatever the plan says (zlib is the oracle); a plan holds for
    # PLAN_CHUNKS chunks, then the planes are sampled again, so a dataset whose values change
    # from random to constant gets its constant planes deflated after at most that many chunks.
    rng = np.random.default_rng(8)
    plan = hdf5_codec.PlanePlan()
    noisy = rng.normal(size=(8192, 3))
    for _ in range(hdf5_codec.PLAN_CHUNKS - 1):
        stream = hdf5_codec.encode_chunk(noisy, True, plan)
        assert zlib.decompress(stream) == hdf5_codec.shuffle_bytes(noisy).tobytes()
    assert plan.planes is not None and not all(plan.planes) and plan.uses == hdf5_codec.PLAN_CHUNKS - 1
    constant = np.full((8192, 3), 2.5)
    stored = hdf5_codec.encode_chunk(constant, True, plan)  # the old plan: random planes stored
    assert zlib.decompress(stored) == hdf5_codec.shuffle_bytes(constant).tobytes()
    resampled = hdf5_codec.encode_chunk(constant, True, plan)
    assert zlib.decompress(resampled) == hdf5_codec.shuffle_bytes(constant).tobytes()
    assert plan.planes == (True,) * 8 and len(resampled) < len(stored) / 10

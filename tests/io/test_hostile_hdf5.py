"""Hostile HDF5 state files (issue 26): data that is not there, links to FIFOs and in loops,
deflate bombs, odd objects and another process writing the file. Each is one line naming the
file and the dataset, exit code 2, no traceback, no hang, and no input changed."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ROOT, run, run_process

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io import hdf5_codec
from tetherdrag_cli.io.hdf5io import VECTOR_DATASETS, StateReader

CASE = str(ROOT / "cases" / "crosswind-main-tether.toml")
M = 1000


def _arrays(m: int = M) -> dict[str, np.ndarray]:
    """Valid states: segments 200 m up, finite, 5 mm thick."""
    rng = np.random.default_rng(26)
    out = {name: rng.uniform(1.0, 100.0, (m, 3)) for name in VECTOR_DATASETS}
    out["q_upper"][:, 2] += 200.0
    out["diameter"] = np.full(m, 0.005)
    return out


STATES = _arrays()


def states_file(path: Path, replace: str, make: Callable[[h5py.File, str], object]) -> Path:
    """A valid state file whose dataset ``replace`` is made by ``make(file, name)`` instead."""
    with h5py.File(path, "w") as f:
        for name, value in STATES.items():
            if name != replace:
                f[f"states/{name}"] = value
        make(f, f"states/{replace}")
    return path


def refused(path: Path, *parts: str) -> str:
    """The reader refuses ``path`` with one line naming it and ``parts``; the message."""
    with pytest.raises(InputError) as info:
        with StateReader(path) as reader:
            reader.read(0, reader.n_states)
    message = str(info.value)
    assert "\n" not in message and str(path) in message, message
    for part in parts:
        assert part in message, message
    return message


def one_line_cli(path: Path, tmp_path: Path, *parts: str) -> None:
    """``batch`` on ``path``: exit 2, one line on stderr naming the file and ``parts``, no output
    file, no temporary file, the input unchanged."""
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    out = tmp_path / "r.h5"
    result = run("batch", str(path), "--case", CASE, "--out", str(out), "--quiet")
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for part in (str(path), *parts):
        assert part in lines[0], lines[0]
    assert not out.exists() and list(tmp_path.glob(".*.part")) == []
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def _virtual(path: Path, mappings: Callable[[h5py.VirtualLayout], None]) -> Path:
    def make(f: h5py.File, name: str) -> None:
        layout = h5py.VirtualLayout((M, 3), "f8")
        mappings(layout)
        f.create_virtual_dataset(name, layout, fillvalue=1.0)

    return states_file(path, "q_lower", make=make)


@pytest.fixture
def sources(tmp_path: Path) -> Path:
    """``src.h5`` beside the state files: ``q`` (all of q_lower), ``half`` (its first 500 rows),
    ``chunky`` (chunked, only its first 500 rows written)."""
    with h5py.File(tmp_path / "src.h5", "w") as f:
        f["q"] = STATES["q_lower"]
        f["half"] = STATES["q_lower"][:500]
        chunky = f.create_dataset("chunky", (M, 3), "f8", chunks=(100, 3))
        chunky[:500] = STATES["q_lower"][:500]
    return tmp_path / "src.h5"


def source(name: str, shape: tuple[int, int] = (M, 3), file: str = "src.h5") -> h5py.VirtualSource:
    return h5py.VirtualSource(file, name, shape=shape)


# ---- data that is not there -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("mapping", "expected"),
    [
        (
            lambda lay: lay.__setitem__(slice(None), source("q", file="gone.h5")),
            "source file 'gone.h5' is missing",
        ),
        (
            lambda lay: lay.__setitem__(slice(None), source("nothing")),
            "source 'nothing' in 'src.h5' is missing",
        ),
        (lambda lay: lay.__setitem__(slice(None), source("half")), "holds 1,500 of the 3,000 values"),
        (lambda lay: lay.__setitem__(slice(0, 500), source("half", (500, 3))), "leave part of it unmapped"),
        (lambda lay: lay.__setitem__(slice(0, None, 2), source("q")[::2]), "leave part of it unmapped"),
        (lambda lay: lay.__setitem__(slice(None), source("chunky")), "only 5 of its 10 chunks are stored"),
    ],
    ids=[
        "source-file-missing",
        "source-dataset-missing",
        "source-too-small",
        "half-mapped",
        "strided-half",
        "source-half-written",
    ],
)
def test_class_virtual_dataset_missing_source_is_refused(
    tmp_path: Path, sources: Path, mapping: Callable[[h5py.VirtualLayout], None], expected: str
) -> None:
    """ "HDF5 virtual datasets whose source file is missing read as their fill values: batch
    computes 1000 states from them and exits 0. A dataset that is not all there (virtual with
    missing sources, ...) is refused, naming it." """
    path = _virtual(tmp_path / "v.h5", mapping)
    refused(path, "/states/q_lower", "virtual dataset", expected)


def test_class_virtual_dataset_missing_source_through_the_command(tmp_path: Path, sources: Path) -> None:
    """ "... batch computes 1000 states from them and exits 0." """
    path = _virtual(tmp_path / "v.h5", lambda lay: lay.__setitem__(slice(None), source("q", file="gone.h5")))
    one_line_cli(path, tmp_path, "/states/q_lower", "'gone.h5' is missing")


def test_complete_virtual_datasets_and_links_read_as_h5py_reads(
    tmp_path: Path, sources: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The controls of the refusals: every element mapped, sources present, read as h5py reads.
    def halves(lay: h5py.VirtualLayout) -> None:
        lay[0::2] = source("q")[0::2]
        lay[1::2] = source("q")[1::2]

    files = [
        _virtual(tmp_path / "whole.h5", lambda lay: lay.__setitem__(slice(None), source("q"))),
        _virtual(tmp_path / "strided.h5", halves),
        states_file(
            tmp_path / "elink.h5",
            "q_lower",
            make=lambda f, n: f.__setitem__(n, h5py.ExternalLink("src.h5", "/q")),
        ),
        states_file(
            tmp_path / "soft.h5",
            "q_lower",
            make=lambda f, n: (
                f.__setitem__("data/q", STATES["q_lower"]),
                f.__setitem__(n, h5py.SoftLink("/data/q")),
            ),
        ),
    ]
    (tmp_path / "raw.bin").write_bytes(STATES["q_lower"].astype("<f8").tobytes())
    monkeypatch.chdir(tmp_path)  # external raw files are named relative to the working directory
    files.append(
        states_file(
            tmp_path / "external.h5",
            "q_lower",
            make=lambda f, n: f.create_dataset(n, (M, 3), "<f8", external=[("raw.bin", 0, M * 24)]),
        )
    )
    for path in files:
        with StateReader(path) as reader:
            chunk = reader.read(0, M)
        np.testing.assert_array_equal(chunk.states.lower_position, STATES["q_lower"], err_msg=str(path))


@pytest.mark.parametrize("compression", [None, "gzip"])
def test_class_chunked_dataset_with_unwritten_chunks_is_refused(
    tmp_path: Path, compression: str | None
) -> None:
    """ "A gzip or plain chunked dataset with only half its chunks written" (a traceback today);
    "chunked with unwritten chunks ... is refused, naming it." """

    def make(f: h5py.File, name: str) -> None:
        f.create_dataset(name, (M, 3), "f8", chunks=(100, 3), compression=compression)[:500] = STATES[
            "q_lower"
        ][:500]

    path = states_file(tmp_path / "half.h5", "q_lower", make=make)
    refused(path, "/states/q_lower", "only 5 of its 10 chunks are stored", "rows 500 to 599")
    one_line_cli(path, tmp_path, "/states/q_lower", "chunks are stored")


@pytest.mark.parametrize("rows", [2**40, 10**9])
@pytest.mark.parametrize("chunked", [True, False])
def test_class_declared_huge_dataset_with_nothing_stored_is_refused(
    tmp_path: Path, rows: int, chunked: bool
) -> None:
    """ "a dataset declared (2^40, 3) or (1e9, 3) with nothing stored" (a traceback today): one line."""
    path = tmp_path / "huge.h5"
    with h5py.File(path, "w") as f:
        for name in VECTOR_DATASETS:
            f.create_dataset(f"states/{name}", (rows, 3), "f8", chunks=(32768, 3) if chunked else None)
    expected = "chunks are stored" if chunked else "nothing of it is stored"
    refused(path, "/states/q_upper", expected)
    one_line_cli(path, tmp_path, "/states/q_upper", expected)


@pytest.mark.parametrize(("size", "expected"), [(None, "is missing"), (800, "has 800 bytes")])
def test_class_external_storage_missing_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, size: int | None, expected: str
) -> None:
    """ "A dataset that is not all there (..., external storage missing) is refused, naming it."
    A short external file would read as zeros."""
    monkeypatch.chdir(tmp_path)
    if size is not None:
        (tmp_path / "raw.bin").write_bytes(bytes(size))
    make = lambda f, n: f.create_dataset(n, (M, 3), "<f8", external=[("raw.bin", 0, M * 24)])  # noqa: E731
    path = states_file(tmp_path / "ext.h5", "q_lower", make=make)
    refused(path, "/states/q_lower", "external raw data file 'raw.bin'", expected)


# ---- hangs and loops --------------------------------------------------------------------------


def _fifo_states(tmp_path: Path, how: str) -> Path:
    os.mkfifo(tmp_path / "pipe.h5")
    if how == "external-link":
        return states_file(
            tmp_path / "s.h5",
            "q_lower",
            make=lambda f, n: f.__setitem__(n, h5py.ExternalLink("pipe.h5", "/q")),
        )
    if how == "external-link-group":
        with h5py.File(tmp_path / "s.h5", "w") as f:
            f["states"] = h5py.ExternalLink("pipe.h5", "/states")
        return tmp_path / "s.h5"
    if how == "virtual-source":
        return _virtual(
            tmp_path / "s.h5", lambda lay: lay.__setitem__(slice(None), source("q", file="pipe.h5"))
        )
    make = lambda f, n: f.create_dataset(n, (M, 3), "<f8", external=[("pipe.h5", 0, M * 24)])  # noqa: E731
    return states_file(tmp_path / "s.h5", "q_lower", make=make)


@pytest.mark.parametrize(
    "how", ["external-link", "external-link-group", "virtual-source", "external-storage"]
)
def test_class_link_to_a_fifo_does_not_hang(tmp_path: Path, how: str) -> None:
    """ "An HDF5 external link (or a virtual-dataset source) pointing at a FIFO blocks forever,
    and SIGINT/SIGTERM do not stop it." Linked files are opened only when they are regular."""
    path = _fifo_states(tmp_path, how)
    result = run_process(
        "batch", path, "--case", CASE, "--out", tmp_path / "r.h5", "--quiet", cwd=tmp_path, timeout=20
    )
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "a FIFO" in lines[0], result.stderr
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("where", ["dataset", "group", "two-links"])
def test_class_soft_link_loop_is_one_line(tmp_path: Path, where: str) -> None:
    """ "An HDF5 soft-link loop" (a traceback today): one line naming the file and the link."""
    path = tmp_path / "loop.h5"
    if where == "dataset":
        states_file(path, "q_lower", make=lambda f, n: f.__setitem__(n, h5py.SoftLink(f"/{n}")))
        key = "/states/q_lower"
    else:
        with h5py.File(path, "w") as f:
            f["states"] = h5py.SoftLink("/states" if where == "group" else "/other")
            if where == "two-links":
                f["other"] = h5py.SoftLink("/states")
        key = "/states"
    refused(path, key, "soft-link loop")
    one_line_cli(path, tmp_path, key, "soft-link loop")


# ---- deflate bombs and memory -----------------------------------------------------------------

BOMB_MIB = 256


def _bomb_stream(mebibytes: int) -> bytes:
    """A zlib stream of ``mebibytes`` MiB of zeros (about 1/1000 of that; ISA-L makes it in a
    fraction of the time zlib takes)."""
    from isal import isal_zlib

    engine = isal_zlib.compressobj(1)
    block = bytes(1 << 20)
    return b"".join([*(engine.compress(block) for _ in range(mebibytes)), engine.flush()])


def _bomb_file(path: Path, chunks: tuple[int, int]) -> Path:
    """States of 100,000 rows, gzip, one chunk of q_lower replaced by a deflate bomb."""
    states = _arrays(100_000)
    with h5py.File(path, "w") as f:
        for name, value in states.items():
            f.create_dataset(f"states/{name}", data=value, chunks=chunks[: value.ndim], compression="gzip")
        f["states/q_lower"].id.write_direct_chunk((0, 0), _bomb_stream(BOMB_MIB), filter_mask=0)
    return path


PEAK_RSS = """
import resource, subprocess, sys
subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


@pytest.mark.parametrize("chunks", [(32768, 3), (32768, 1)], ids=["read-directly", "read-by-hdf5"])
def test_class_deflate_bomb_is_refused_in_bounded_memory(tmp_path: Path, chunks: tuple[int, int]) -> None:
    """ "A deflate bomb (a 1 MB chunk that inflates to 1 GiB) is inflated whole before the size
    check: peak RSS 1155 MiB against the documented ~200 MB." Scaled: 256 KB that inflate to
    256 MiB, in a dataset read chunk by chunk here and in one HDF5 reads itself."""
    path = _bomb_file(tmp_path / "bomb.h5", chunks)
    message = refused(path, "/states/q_lower", "inflates to more than", "bytes it holds")
    assert "deflate bomb" in message
    command = [
        sys.executable,
        "-m",
        "tetherdrag_cli",
        "batch",
        str(path),
        "--case",
        CASE,
        "--out",
        str(tmp_path / "r.h5"),
    ]
    env = {**os.environ, "TETHERDRAG_NO_NUMBA": "1", "TETHERDRAG_PLAIN": "1"}
    peak = subprocess.run(
        [sys.executable, "-c", PEAK_RSS, *command], capture_output=True, text=True, env=env, timeout=60
    )
    peak_mib = int(peak.stdout.strip()) / 1024  # ru_maxrss is in KiB on Linux
    assert peak_mib < BOMB_MIB * 0.75, f"peak RSS {peak_mib:.0f} MiB"
    assert not (tmp_path / "r.h5").exists()


def test_class_chunks_declared_too_large_are_refused_before_reading(tmp_path: Path) -> None:
    """ "Check the declared size/memory estimate before any read (the chunk shape x dtype size
    bounded)": a chunk declared 96 MiB is refused, nothing inflated."""
    path = tmp_path / "big.h5"
    with h5py.File(path, "w") as f:
        for name in VECTOR_DATASETS:
            ds = f.create_dataset(f"states/{name}", (2**22, 3), "f8", chunks=(2**22, 3), compression="gzip")
            ds.id.write_direct_chunk((0, 0), _bomb_stream(96), filter_mask=0)
    refused(path, "/states/q_upper", "chunks of 96.0 MiB", "h5repack")


def test_class_memory_error_names_what_ran_out(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """ "under ulimit -v 3G the message has an empty reason": a MemoryError while inflating
    says that memory ran out, for which rows."""
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        for name, value in STATES.items():
            f.create_dataset(f"states/{name}", data=value, chunks=(100, *value.shape[1:]), compression="gzip")

    def no_memory(data: bytes, size: int) -> bytes:
        raise MemoryError

    monkeypatch.setattr(hdf5_codec, "_inflate_at_most", no_memory, raising=False)
    monkeypatch.setattr(hdf5_codec, "_INFLATE", no_memory, raising=False)
    message = refused(path, "rows 0 to 999", "out of memory")
    assert "()" not in message


# ---- another process writing the file ---------------------------------------------------------


def _growing(path: Path, **options: object) -> Path:
    with h5py.File(path, "w", **options) as f:  # type: ignore[arg-type]
        for name, value in STATES.items():
            f.create_dataset(
                f"states/{name}",
                data=value,
                chunks=(100, *value.shape[1:]),
                maxshape=(None, *value.shape[1:]),
            )
    return path


APPEND = """
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "a", locking=False) as f:
    for name, ds in f["states"].items():
        ds.resize(ds.shape[0] + 100, axis=0)
        ds[-100:] = ds[:100]
"""


def test_class_rows_appended_while_reading_are_refused(tmp_path: Path) -> None:
    """ "Rows appended to the states file by another process while batch reads it are taken or
    dropped at random; decide": the rows are those of the file at open, and a file written while
    it is read (a writer that does not take HDF5's lock) is refused at the next chunk."""
    path = _growing(tmp_path / "s.h5")
    with StateReader(path) as reader:
        assert reader.n_states == M
        reader.read(0, 100)
        subprocess.run(
            [sys.executable, "-c", APPEND, str(path)],
            check=True,
            timeout=60,
            env={**os.environ, "HDF5_USE_FILE_LOCKING": "FALSE"},
        )
        with pytest.raises(InputError, match="changed while it was being read"):
            reader.read(100, 200)


HOLD = """
import sys, h5py
f = h5py.File(sys.argv[1], "a", libver=sys.argv[2] or None)
if sys.argv[3] == "swmr":
    f.swmr_mode = True
print("open", flush=True)
sys.stdin.read()
f.close()
"""


@pytest.mark.parametrize(
    ("libver", "mode", "expected"),
    [("", "plain", "open for writing by another process"), ("latest", "swmr", "marked as open for writing")],
)
def test_class_file_open_for_writing_is_refused(
    tmp_path: Path, libver: str, mode: str, expected: str
) -> None:
    """ "... or refuse a file open for writing: HDF5 file locking / SWMR flags": a file another
    process has open for writing (HDF5's lock, or the SWMR mark) is refused in one line."""
    path = _growing(tmp_path / "s.h5", **({"libver": libver} if libver else {}))
    writer = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(path), libver, mode],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert writer.stdout is not None and writer.stdout.readline().strip() == "open"
        out = tmp_path / "r.h5"
        result = run("batch", str(path), "--case", CASE, "--out", str(out), "--quiet")
        assert result.exit_code == 2, result.output
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0] and expected in lines[0], result.stderr
        assert not out.exists()
    finally:
        writer.communicate("", timeout=30)


# ---- odd objects -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda f, n: f.__setitem__(n, np.array([[b"a", b"b", b"c"]] * M)), "must be float64, got |S1"),
        (lambda f, n: f.__setitem__(n, np.zeros((M, 3), dtype=[("x", "f8")])), "must be float64"),
        (lambda f, n: f.__setitem__(n, 1.0), "got ()"),
        (lambda f, n: f.create_dataset(n, data=h5py.Empty("f8")), "null dataspace"),
        (lambda f, n: f.create_group(n), "got a group"),
        (lambda f, n: f.__setitem__(n, np.dtype("f8")), "got a named datatype"),
        (lambda f, n: f.__setitem__(n, h5py.SoftLink("/nowhere")), "a dangling link (to '/nowhere')"),
    ],
    ids=["strings", "compound", "scalar", "null", "group", "named-type", "dangling"],
)
def test_class_odd_objects_are_one_line(
    tmp_path: Path, make: Callable[[h5py.File, str], None], expected: str
) -> None:
    """ "Also any other HDF5 way to get a traceback": types, shapes and objects of other kinds."""
    path = states_file(tmp_path / "odd.h5", "q_lower", make=make)
    refused(path, "/states/q_lower", expected)


def test_class_names_with_control_characters_are_escaped(tmp_path: Path) -> None:
    """A dataset name holding a newline and a terminal escape is shown escaped, on one line."""
    path = states_file(
        tmp_path / "odd.h5", "q_lower", make=lambda f, n: f.__setitem__("states/x\n\x1b[2Jy", 1.0)
    )
    message = refused(path, "unknown dataset")
    assert "\x1b" not in message and "\\x1b" in message


# ---- more of the same classes: other links, layouts and limits ---------------------------------


def _unlimited(f: h5py.File, name: str) -> None:
    with h5py.File(Path(f.filename).parent / "grow.h5", "w") as g:
        g.create_dataset("q", data=STATES["q_lower"], maxshape=(None, 3), chunks=(100, 3))
    layout = h5py.VirtualLayout(shape=(M, 3), maxshape=(None, 3), dtype="f8")
    grow = h5py.VirtualSource("grow.h5", "q", shape=(M, 3), maxshape=(None, 3))
    layout[: h5py.h5s.UNLIMITED, :] = grow[: h5py.h5s.UNLIMITED, :]
    f.create_virtual_dataset(name, layout)


def _mapping(f: h5py.File, name: str, mapped: h5py.VirtualSource) -> None:
    layout = h5py.VirtualLayout((M, 3), "f8")
    layout[:] = mapped
    f.create_virtual_dataset(name, layout)


def _deflate_then_shuffle(f: h5py.File, name: str) -> None:
    plist = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    plist.set_chunk((100, 3))
    plist.set_deflate(1)
    plist.set_shuffle()  # after deflate: the stored bytes are no deflate stream
    space = h5py.h5s.create_simple((M, 3))
    h5py.h5d.create(f.id, name.encode(), h5py.h5t.IEEE_F64LE, space, dcpl=plist)
    f[name][:] = STATES["q_lower"]


def _oversized_chunk(f: h5py.File, name: str) -> None:
    ds = f.create_dataset(name, data=STATES["q_lower"], chunks=(100, 3))
    ds.id.write_direct_chunk((0, 0), bytes(100_000), filter_mask=0)


OTHERS = {
    "virtual-loop": (
        lambda f, n: _mapping(f, n, source("/states/q_lower", file=".")),
        "nested more than 4 deep",
    ),
    "virtual-same-file-group": (
        lambda f, n: (f.create_group("g"), _mapping(f, n, source("/g", file="."))),
        "is not a dataset",
    ),
    "virtual-beyond-source": (
        lambda f, n: (
            f.__setitem__("small", STATES["q_lower"][:5]),
            _mapping(f, n, source("/small", (2 * M, 3), ".")[M:]),
        ),
        "smaller than its mapping",
    ),
    "virtual-unlimited": (_unlimited, "of unlimited extent"),
    "link-through-a-dataset": (
        lambda f, n: f.__setitem__(n, h5py.SoftLink("/states/q_upper/x")),
        "which is not a group",
    ),
    "deflate-then-shuffle": (_deflate_then_shuffle, "deflate twice, or after another filter"),
    "chunk-larger-than-it-holds": (_oversized_chunk, "stores 100,000 bytes, more than the 2,400 it holds"),
}


@pytest.mark.parametrize("case", OTHERS, ids=list(OTHERS))
def test_class_other_links_and_layouts_are_one_line(tmp_path: Path, case: str) -> None:
    """ "the hidden round uses other values of the same classes": virtual datasets that loop,
    map a group, reach beyond their source or grow; links through a dataset; filters whose
    inflated size cannot be checked first; a chunk stored larger than it holds."""
    make, expected = OTHERS[case]
    path = states_file(tmp_path / "s.h5", "q_lower", make=make)
    refused(path, "/states/q_lower", expected)


@pytest.mark.parametrize("how", ["absolute", "prefix-variable"])
def test_class_link_to_a_fifo_is_refused_wherever_hdf5_would_look(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str
) -> None:
    """ "An HDF5 external link ... pointing at a FIFO blocks forever": also when it is named by
    an absolute path, or found under a directory of HDF5_EXT_PREFIX / HDF5_VDS_PREFIX."""
    (tmp_path / "elsewhere").mkdir()
    os.mkfifo(tmp_path / "elsewhere" / "pipe.h5")
    if how == "absolute":
        target = str(tmp_path / "elsewhere" / "pipe.h5")
    else:
        target = "pipe.h5"
        monkeypatch.setenv("HDF5_EXT_PREFIX", str(tmp_path / "elsewhere"))
        monkeypatch.setenv("HDF5_VDS_PREFIX", "${ORIGIN}/elsewhere")
    elink = states_file(
        tmp_path / "e.h5", "q_lower", make=lambda f, n: f.__setitem__(n, h5py.ExternalLink(target, "/q"))
    )
    refused(elink, "/states/q_lower", "a FIFO")
    virtual = _virtual(tmp_path / "v.h5", lambda lay: lay.__setitem__(slice(None), source("q", file=target)))
    refused(virtual, "/states/q_lower", "a FIFO")


def test_class_truncated_file_is_one_line(tmp_path: Path) -> None:
    """A state file cut short (a copy that did not finish) is one line, not a traceback."""
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        for name, value in STATES.items():
            f[f"states/{name}"] = value
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    refused(path, "cannot open")


def test_class_memory_limit_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    """ "make a MemoryError's message say what ran out": the process's limit is given."""
    import resource

    from tetherdrag_cli.io.hdf5_checks import memory_limit_text

    monkeypatch.setattr(resource, "getrlimit", lambda which: (3 << 30, resource.RLIM_INFINITY))
    assert memory_limit_text() == "; the process may use at most 3,072 MiB (ulimit -v)"


@pytest.mark.parametrize("kind", ["missing", "dangling", "directory", "fifo", "text"])
def test_class_state_file_that_is_not_a_regular_hdf5_file_is_one_line(tmp_path: Path, kind: str) -> None:
    """The reader itself (not only the command) refuses a state file that is not a regular HDF5
    file before HDF5 opens it: a FIFO would block the open."""
    path = tmp_path / "s.h5"
    expected = {
        "missing": "file not found",
        "dangling": "a dangling symbolic link",
        "directory": "is a directory",
        "fifo": "not a regular file (a FIFO)",
        "text": "not an HDF5 file",
    }[kind]
    if kind == "dangling":
        path.symlink_to(tmp_path / "gone.h5")
    elif kind == "directory":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "text":
        path.write_text("q_upper = 1\n")
    refused(path, expected)

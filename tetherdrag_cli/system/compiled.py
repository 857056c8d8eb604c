"""Compiled kernels without importing numba: numba compiles once, llvmlite loads the machine code.

``import numba`` costs about 0.4 s of Python (GIL-bound) in every process, and numba's own cache
loads through it; that was a third of a whole ``tetherdrag batch`` run of a million states. A
kernel here is a numba ``cfunc`` (a C function of pointers and numbers) that allocates
nothing. The first process that needs it imports numba, compiles it, and writes its object
code to a cache file; every later process reads that file and links it with llvmlite's MCJIT
(``llvmlite.binding``: about 0.05 s), then calls it through :mod:`ctypes`, which releases the
GIL for the call. The numbers are the same machine code's either way.

A cache file is code, and it is trusted no more than the place it lives in
(:mod:`~tetherdrag_cli.system.trust`, the rules ssh applies to its keys): a file or directory
not owned by the running user (or root), or writable by group or others, is refused; the kernel
is then compiled in memory, and one line on stderr says so. A file is bound to what made it:
its header holds :func:`binding` (the SHA-256 of the kernel's and this module's sources, the
numba, llvmlite and Python versions, the host CPU's name and features as LLVM sees them, the
target triple, numba's ``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES`` and ``NUMBA_OPT``), checked
on load against this process's, not only the key in its name; its symbol must be the kernel's
own (numba's mangled name holds the module), and the external symbols it refers to must be
among those the kernels use (:data:`ALLOWED_SYMBOLS`: the C library's mathematics, the Python
C API's error functions). The file records the object's symbol, its SHA-256, and those
external symbols. Those are resolved in the process (Python's C API, the C library), except
numba's runtime helpers (``numba_*``, ``NRT_*``): a kernel that allocates nothing reaches them
only on paths that raise a Python exception, which these kernels do not have, so they are bound
to ``abort`` (a kernel that did reach one would stop the process, never return a wrong number).
Anything unexpected (a symbol not found, a corrupt or foreign file, a link error) means the
kernel is compiled by numba again, and one line on stderr names the file and the reason. When
numba cannot compile it at all (``NUMBA_DISABLE_JIT=1``, a broken installation), one line says
so and the callers use the numpy path (:class:`KernelUnavailable` is an ``ImportError``).
numba's own on-disk cache (``cache=True`` of the functions the kernels call, which makes a
first compile about 1.5 s instead of 9 s) lives beside the sources in ``__pycache__`` or in
numba's cache in the user's home: places as trusted as the package's source itself (whoever can
write there can change the code); ``NUMBA_CACHE_DIR`` is the user's own choice.

The object code is taken from numba's internals (``_library``, ``serialize_using_object_code``,
its LLVM text), which numba does not promise to keep: this is done only with the numba and
llvmlite versions it was tested with (:data:`TESTED_NUMBA`, :data:`TESTED_LLVMLITE`, the bounds
of ``pyproject.toml``). With any other, one line on stderr says so and every kernel is numba's
own compiled ``cfunc`` (its ``address``): the same numbers, a slower start.

Where the kernels are cached: ``TETHERDRAG_CACHE_DIR`` if set, else ``__pycache__`` beside the
kernel's module if it can be written (numba's choice), else ``~/.cache/tetherdrag``.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import importlib
import importlib.util
import json
import os
import platform
import re
import sys
import threading
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .files import write_atomically
from .trust import UntrustedPlace, directory_problem, read_trusted

#: First bytes of a cache file (the format's version is part of it).
MAGIC = b"tetherdrag-native 2\n"
#: Environment variable naming the cache directory.
CACHE_VARIABLE = "TETHERDRAG_CACHE_DIR"
#: Prefixes of numba's runtime symbols (bound to ``abort`` when a kernel is linked here).
RUNTIME_PREFIXES = ("numba_", "NRT_")
#: The runtime symbols a kernel that allocates nothing refers to: the cfunc wrapper's path for a
#: raised exception, and the release of an array's memory when its last reference goes (arrays
#: made by ``carray`` own none). Any other (``NRT_MemInfo_alloc``, a kernel that allocates)
#: means numba's own machine code is used instead.
RUNTIME_UNREACHED = frozenset(
    {
        "NRT_Free",
        "NRT_MemInfo_call_dtor",
        "numba_do_raise",
        "numba_gil_ensure",
        "numba_gil_release",
        "numba_runtime_build_excinfo_struct",
        "numba_unpickle",
    }
)
#: The external symbols a kernel may refer to besides :data:`RUNTIME_UNREACHED`: the C library's
#: mathematics and memory functions, and the Python C API's functions of the cfunc wrapper's
#: path for a raised exception. A cache file naming any other (``system``) is refused.
ALLOWED_SYMBOLS = frozenset(
    {
        *("sqrt exp exp2 expm1 log log1p log2 log10 pow fabs floor ceil trunc round fmod hypot cbrt"
          " sin cos tan asin acos atan atan2 sinh cosh tanh copysign fmin fmax memcpy memmove"
          " memset memcmp").split(),
        *("PyBytes_FromStringAndSize PyErr_Clear PyErr_Occurred PyErr_SetNone PyErr_SetString"
          " PyErr_WriteUnraisable PyExc_RuntimeError PyExc_StopIteration PyExc_SystemError"
          " PyExc_ZeroDivisionError PyExc_ValueError PyExc_TypeError PyExc_IndexError"
          " PyExc_OverflowError PyUnicode_FromString Py_DecRef Py_IncRef").split(),
    }
)  # fmt: skip
#: Mode of a cache file: never writable by group or others, whatever the umask.
CACHE_FILE_MODE = 0o644
#: Mode of a cache directory this process creates.
CACHE_DIRECTORY_MODE = 0o755
#: Environment variables of numba's code generation (part of the key).
CODEGEN_VARIABLES = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_OPT")
#: The (major, minor) versions of numba and llvmlite whose internals this module was tested
#: with, first and last (``pyproject.toml`` bounds them alike); outside, numba's own code is used.
TESTED_NUMBA = ((0, 59), (0, 68))
TESTED_LLVMLITE = ((0, 42), (0, 50))


class NativeError(Exception):
    """A kernel's machine code could not be cached or loaded (the caller falls back to numba)."""


class KernelUnavailable(ImportError):
    """numba is installed but cannot compile a kernel (the callers use the numpy path)."""


@dataclass(frozen=True)
class KernelSpec:
    """What a native kernel is and how numba builds it.

    Parameters
    ----------
    name : str
        The cache file's stem.
    module : str
        The module (absolute name) whose function ``builder`` returns the numba ``cfunc``;
        its source file is part of the key, and so are those of ``depends``.
    builder : str
        The name of that function (it imports numba).
    argtypes : sequence
        The C argument types (:mod:`ctypes`) of the function; it returns nothing.
    depends : sequence of str
        Other modules whose source the kernel compiles.
    """

    name: str
    module: str
    builder: str
    argtypes: tuple[Any, ...]
    depends: tuple[str, ...] = ()


@dataclass
class LoadedKernel:
    """A kernel ready to call: the ctypes function, and where its machine code came from."""

    function: Callable[..., None]
    source: str  # "cache" (llvmlite), "compiled" (numba, then cached) or "numba" (fallback)
    path: Path | None
    keep: Any = None  # the engine or numba object that owns the machine code


_LOCK = threading.Lock()
_LOADED: dict[str, LoadedKernel] = {}


def _source_path(module: str) -> Path:
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise NativeError(f"module {module} not found")
    return Path(spec.origin)


def _package_file(package: str, name: str) -> bytes:
    """A file of an installed package, read without importing the package (b"" if absent)."""
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        return b""
    try:
        return (Path(spec.origin).parent / name).read_bytes()
    except OSError:
        return b""


#: The version in a package's ``_version.py`` (versioneer's, as numba and llvmlite write it).
_VERSION_TEXT = re.compile(r"""(?:["']version["']\s*:|version_version\s*=)\s*["']([^"']+)["']""")


def installed_version(package: str) -> str:
    """The installed version of ``package`` (numba, llvmlite), read without importing it from its
    ``_version.py`` (about 30 ms less than :mod:`importlib.metadata`, which is the fallback);
    ``""`` if it is not installed."""
    found = _VERSION_TEXT.search(_package_file(package, "_version.py").decode("utf-8", "replace"))
    if found:
        return found.group(1)
    from importlib import metadata

    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return ""


def _major_minor(version: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", version)[:2])


def untested_versions() -> str:
    """The line to print when the installed numba or llvmlite is outside the tested range (``""``
    when both are inside it: then object code is linked as the module's notes say).

    Examples
    --------
    >>> untested_versions()
    ''
    """
    for package, (first, last) in (("numba", TESTED_NUMBA), ("llvmlite", TESTED_LLVMLITE)):
        version = installed_version(package)
        if version and not first <= _major_minor(version) <= last:
            tested = f"{first[0]}.{first[1]}-{last[0]}.{last[1]}"
            return (
                f"tetherdrag: {package} {version} is outside the tested range {tested}; "
                "using numba's own compiled code (slower start)"
            )
    return ""


def _llvm() -> Any:
    import llvmlite.binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    return llvm


def binding(spec: KernelSpec) -> dict[str, Any]:
    """Everything ``spec``'s machine code depends on (see the module's notes), as a cache file's
    header records it and as it must be in this process for the file to be linked."""
    llvm = _llvm()
    sources = hashlib.sha256()
    for module in (spec.module, *spec.depends, __name__):
        sources.update(_source_path(module).read_bytes())
    return {
        "kernel": spec.name,
        "sources": sources.hexdigest(),
        "numba": installed_version("numba"),
        "llvmlite": installed_version("llvmlite"),
        "python": sys.version,
        "machine": platform.machine(),
        "byteorder": sys.byteorder,
        "cpu": llvm.get_host_cpu_name(),
        "features": llvm.get_host_cpu_features().flatten(),
        "triple": llvm.get_process_triple(),
        "codegen": {name: os.environ.get(name, "") for name in CODEGEN_VARIABLES},
    }


def key_of(facts: dict[str, Any]) -> str:
    """The hex key of a :func:`binding` (the cache file's name holds it)."""
    text = json.dumps(facts, sort_keys=True)
    return hashlib.sha256(MAGIC + text.encode()).hexdigest()[:32]


def cache_key(spec: KernelSpec) -> str:
    """The hex key of everything ``spec``'s machine code depends on (see the module's notes)."""
    return key_of(binding(spec))


def cache_directories(spec: KernelSpec) -> list[Path]:
    """Where ``spec``'s cache file may live, in the order tried."""
    given = os.environ.get(CACHE_VARIABLE, "")
    if given:
        return [Path(given)]
    beside = _source_path(spec.module).parent / "__pycache__"
    return [beside, Path.home() / ".cache" / "tetherdrag"]


#: Largest cache file read (the kernels' objects are about 40 KB).
MAX_CACHE_BYTES = 16 << 20


#: Longest header line read (the kernels' are about 1.5 KB).
MAX_HEADER_BYTES = 64 << 10
#: A symbol's name: C identifiers, and the dots and dollars of numba's mangled names.
_SYMBOL = re.compile(r"[A-Za-z_][A-Za-z0-9_.$]{0,1023}")
#: The header's keys and the type of each.
_HEADER_TYPES = {"symbol": str, "undefined": list, "size": int, "sha256": str, "binding": dict}


def _read(path: Path) -> tuple[dict[str, Any], bytes]:
    """The header and object code of the cache file ``path``: a trusted file
    (:func:`~tetherdrag_cli.system.trust.read_trusted`) of this format whose object code has
    the recorded size and SHA-256. Raises ``NativeError`` (or ``FileNotFoundError``)."""
    try:
        data = read_trusted(path, MAX_CACHE_BYTES)
    except UntrustedPlace as exc:
        raise NativeError(str(exc)) from None
    if not data.startswith(MAGIC):
        raise NativeError(f"{path}: not a kernel cache file of this version")
    header_end = data.find(b"\n", len(MAGIC), len(MAGIC) + MAX_HEADER_BYTES)
    if header_end < 0:
        raise NativeError(f"{path}: the header is malformed (no end within {MAX_HEADER_BYTES} bytes)")
    try:
        header = json.loads(data[len(MAGIC) : header_end])
    except (ValueError, RecursionError):
        raise NativeError(f"{path}: the header is malformed (not JSON)") from None
    _check_header_types(path, header)
    obj = data[header_end + 1 :]
    if len(obj) != header["size"] or hashlib.sha256(obj).hexdigest() != header["sha256"]:
        raise NativeError(f"{path}: the object code is damaged")
    return header, obj


def _check_header_types(path: Path, header: Any) -> None:
    """Raise ``NativeError`` unless ``header`` has each key of the format with its type."""
    if not isinstance(header, dict):
        raise NativeError(f"{path}: the header is malformed (not an object)")
    for key, kind in _HEADER_TYPES.items():
        value = header.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise NativeError(f"{path}: the header is malformed (key '{key}')")
    if not all(isinstance(name, str) and _SYMBOL.fullmatch(name) for name in header["undefined"]):
        raise NativeError(f"{path}: the header is malformed (key 'undefined')")


def _mangled(module: str) -> str:
    """How numba's mangled symbol names spell a module (``14tetherdrag_cli2io...``)."""
    return "".join(f"{len(part)}{part}" for part in module.split("."))


def check_binding(path: Path, header: dict[str, Any], spec: KernelSpec, facts: dict[str, Any]) -> None:
    """Raise ``NativeError`` unless the cache file's header is ``spec``'s kernel made from this
    process's :func:`binding` ``facts``: the same sources, toolchain and machine, the kernel's own
    symbol, and external symbols among :data:`ALLOWED_SYMBOLS` and :data:`RUNTIME_UNREACHED`."""
    recorded = header["binding"]
    differ = sorted(k for k in {*recorded, *facts} if recorded.get(k) != facts.get(k))
    if differ:
        raise NativeError(f"{path}: made from other {', '.join(differ)} than this kernel's")
    if not header["symbol"].startswith("cfunc.") or _mangled(spec.module) not in header["symbol"]:
        raise NativeError(f"{path}: its code is not the {spec.name} kernel's")
    foreign = sorted(set(header["undefined"]) - ALLOWED_SYMBOLS - RUNTIME_UNREACHED)
    if foreign:
        raise NativeError(f"{path}: it calls {', '.join(foreign[:3])}, which no kernel calls")


def _write(directories: Sequence[Path], name: str, header: dict[str, Any], obj: bytes) -> Path | None:
    """Write the cache file atomically (:func:`~tetherdrag_cli.system.files.write_atomically`,
    mode :data:`CACHE_FILE_MODE`) in the first trusted directory that takes it (None if none); a
    missing directory is made with :data:`CACHE_DIRECTORY_MODE`."""
    payload = MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n" + obj
    for directory in directories:
        try:
            if directory_problem(directory):
                continue
            directory.mkdir(mode=CACHE_DIRECTORY_MODE, parents=True, exist_ok=True)
            if directory_problem(directory):
                continue
            return write_atomically(directory / name, payload, CACHE_FILE_MODE)
        except OSError:
            continue
    return None


def _address(name: str) -> int:
    """The address of an external symbol of a kernel in this process."""
    if name.startswith(RUNTIME_PREFIXES):
        if name not in RUNTIME_UNREACHED:
            raise NativeError(f"the kernel needs numba's runtime ({name})")
        return _symbol_address(ctypes.CDLL(None), "abort")
    return _symbol_address(ctypes.CDLL(None), name)


def _symbol_address(library: Any, name: str) -> int:
    try:
        return ctypes.addressof(ctypes.c_char.in_dll(library, name))
    except ValueError:
        raise NativeError(f"symbol {name} not found in this process") from None


def link(header: dict[str, Any], obj: bytes, argtypes: Sequence[Any]) -> tuple[Callable[..., None], Any]:
    """Link object code with llvmlite; returns the ctypes function and the engine owning it.

    Refused (``NativeError``) while numba is imported in this process: binding its runtime
    helpers to ``abort`` would then override numba's own (numba binds them again on import, so
    the other order is safe).
    """
    if "numba" in sys.modules:
        raise NativeError("numba is loaded: its runtime symbols are not rebound")
    llvm = _llvm()
    resolved = {name: _address(name) for name in header["undefined"]}
    try:
        target = llvm.Target.from_triple(llvm.get_process_triple())
        machine = target.create_target_machine(
            cpu=llvm.get_host_cpu_name(),
            features=llvm.get_host_cpu_features().flatten(),
            codemodel="jitdefault",
        )
        engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), machine)
        for name, address in resolved.items():
            llvm.add_symbol(name, address)
        engine.add_object_file(llvm.ObjectFileRef.from_data(obj))
        engine.finalize_object()
        address = engine.get_function_address(header["symbol"])
    except Exception as exc:  # pragma: no cover - LLVM's own errors
        raise NativeError(f"link: {exc}") from None
    if not address:
        raise NativeError(f"symbol {header['symbol']} not in the object code")
    function = ctypes.CFUNCTYPE(None, *argtypes)(address)
    return function, engine


def _undefined_symbols(llvm_text: str) -> list[str]:
    """The external functions and globals an LLVM module refers to (intrinsics excepted)."""
    names = []
    for line in llvm_text.splitlines():
        if line.startswith("declare"):
            at = line.find("@")
            name = line[at + 1 : line.index("(", at)].strip('"')
        elif " = external " in line and line.startswith("@"):
            name = line[1 : line.index(" = ")].strip('"')
        else:
            continue
        if not name.startswith("llvm."):
            names.append(name)
    return sorted(set(names))


def compile_kernel(spec: KernelSpec) -> Any:
    """Compile ``spec`` with numba (imports it); returns the numba ``cfunc``.

    numba's warnings while it is imported and compiles (``NUMBA_OPT=banana``: a warning with a
    traceback in its text) become one line each on stderr. Raises :class:`KernelUnavailable`,
    after one line on stderr, when numba cannot compile the kernel (``NUMBA_DISABLE_JIT=1``, a
    broken installation): the callers use the numpy path.
    """
    problem = codegen_problem(os.environ)
    if problem:
        say(f"tetherdrag: {problem}; using the numpy path")
        raise KernelUnavailable(problem)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            module = importlib.import_module(spec.module)
            function = getattr(module, spec.builder)()
    except ImportError:
        raise
    except Exception as exc:
        reason = _first_line(str(exc)) or type(exc).__name__
        say(f"tetherdrag: numba cannot compile the {spec.name} kernel ({reason}); using the numpy path")
        raise KernelUnavailable(reason) from None
    for warning in caught:
        say(f"tetherdrag: numba: {_first_line(str(warning.message))}")
    return function


#: An LLVM feature list as ``NUMBA_CPU_FEATURES`` must hold it: ``+name`` or ``-name``, by commas.
_FEATURE_LIST = re.compile(r"[+-][A-Za-z0-9_.]+(,[+-][A-Za-z0-9_.]+)*")


def codegen_problem(environ: Mapping[str, str]) -> str:
    """Why numba must not compile under ``environ``'s code-generation variables (``""`` if it may):
    LLVM stops the process (SIGABRT) on a ``NUMBA_CPU_FEATURES`` that is not a feature list.

    Examples
    --------
    >>> codegen_problem({"NUMBA_CPU_FEATURES": "+avx2,-sse4a"}), codegen_problem({})
    ('', '')
    >>> codegen_problem({"NUMBA_CPU_FEATURES": "banana"})
    "NUMBA_CPU_FEATURES='banana' is not a list of +feature or -feature (LLVM would stop the process)"
    """
    features = environ.get("NUMBA_CPU_FEATURES", "")
    if features and not _FEATURE_LIST.fullmatch(features):
        shown = features if len(features) <= 40 else features[:37] + "..."
        return f"NUMBA_CPU_FEATURES={shown!r} is not a list of +feature or -feature (LLVM would stop the process)"
    return ""


def _first_line(text: str) -> str:
    """The first line of ``text``, at most 200 characters."""
    line = text.strip().splitlines()[0] if text.strip() else ""
    return line if len(line) <= 200 else line[:199] + "…"


_SAID: set[str] = set()


def say(line: str) -> None:
    """Write ``line`` to stderr once per process (the same line twice is said once)."""
    if line in _SAID:
        return
    _SAID.add(line)
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.write(line + "\n")
        sys.stderr.flush()


def object_code(spec: KernelSpec, function: Any, facts: dict[str, Any]) -> tuple[dict[str, Any], bytes]:
    """The cache header and the object code of a numba ``cfunc`` compiled in this process, with
    this process's :func:`binding` ``facts``."""
    library = function._library
    _name, kind, data = library.serialize_using_object_code()
    if kind != "object":  # pragma: no cover - numba's format
        raise NativeError(f"numba gave {kind!r}, not object code")
    obj = bytes(data[0])
    header = {
        "symbol": function.native_name,
        "undefined": _undefined_symbols(library.get_llvm_str()),
        "size": len(obj),
        "sha256": hashlib.sha256(obj).hexdigest(),
        "binding": facts,
    }
    foreign = sorted(set(header["undefined"]) - ALLOWED_SYMBOLS - RUNTIME_UNREACHED)
    if foreign:  # pragma: no cover - a numba that calls more: the kernel works, uncached
        raise NativeError(f"the {spec.name} kernel calls {', '.join(foreign)}: not cached")
    return header, obj


def _remove_stale(directory: Path, name: str, keep: str) -> None:
    """Remove the cache files of kernel ``name`` with other keys (sources or machine changed)."""
    for old in directory.glob(f"{name}-*.kernel"):
        if old.name != keep:
            old.unlink(missing_ok=True)


def say_untested_versions() -> bool:
    """Say on stderr, once per process, that the installed numba or llvmlite is untested (the
    line of :func:`untested_versions`); whether they are. A parent calls it before it forks its
    workers, so that a run says it once, not once per worker."""
    line = untested_versions()
    if line:
        say(line)
    return bool(line)


def _numba_only(spec: KernelSpec) -> LoadedKernel:
    """``spec``'s kernel as numba compiles it, without its object code cached or linked here (an
    untested numba or llvmlite); says so on stderr, once per process."""
    say_untested_versions()
    compiled = compile_kernel(spec)
    function = ctypes.CFUNCTYPE(None, *spec.argtypes)(compiled.address)
    return LoadedKernel(function, "numba", None, compiled)


def load(spec: KernelSpec) -> LoadedKernel:
    """``spec``'s kernel: from a trusted cache file by llvmlite if there is one (numba not
    imported), else compiled by numba and cached in the first trusted directory that takes it;
    with an untested numba or llvmlite, numba's own compiled code. A cache file or directory
    refused says so in one line on stderr (see the module's notes). Raises ``ImportError`` if
    numba is needed and missing, :class:`KernelUnavailable` if it cannot compile the kernel."""
    with _LOCK:
        if spec.name in _LOADED:
            return _LOADED[spec.name]
        if untested_versions():
            _LOADED[spec.name] = _numba_only(spec)
            return _LOADED[spec.name]
        try:
            facts = binding(spec)
        except (ImportError, NativeError, OSError):  # pragma: no cover - no llvmlite, no source
            facts = {}
        filename = f"{spec.name}-{key_of(facts)}.kernel"
        directories = cache_directories(spec) if facts else []
        found = _from_cache(spec, facts, directories, filename)
        if found is not None:
            _LOADED[spec.name] = found
            return found
        compiled = compile_kernel(spec)
        written: Path | None = None
        if facts:
            try:
                header, obj = object_code(spec, compiled, facts)
                written = _write(directories, filename, header, obj)
                if written is not None:
                    _remove_stale(written.parent, spec.name, filename)
            except (NativeError, RuntimeError, AttributeError, OSError):  # pragma: no cover
                written = None  # numba's internals differ: the kernel works, uncached
            if written is None:
                _say_refused_directories(directories)
        # numba is imported now, so its own machine code is used in this process.
        function = ctypes.CFUNCTYPE(None, *spec.argtypes)(compiled.address)
        _LOADED[spec.name] = LoadedKernel(function, "compiled", written, compiled)
        return _LOADED[spec.name]


def _from_cache(
    spec: KernelSpec, facts: dict[str, Any], directories: Sequence[Path], filename: str
) -> LoadedKernel | None:
    """``spec``'s kernel linked from the first trusted cache file of ``directories`` that is its
    own (:func:`check_binding`), or None. Each file there that is refused is named on stderr
    with the reason; untrusted directories are passed over (said when nothing could be cached)."""
    if "numba" in sys.modules:
        return None  # its runtime symbols are numba's now: compiled by numba (not a refusal)
    for directory in directories:
        if directory_problem(directory):
            continue
        path = directory / filename
        try:
            header, obj = _read(path)
            check_binding(path, header, spec, facts)
            function, engine = link(header, obj, spec.argtypes)
        except FileNotFoundError:
            continue
        except (OSError, NativeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            reason = reason.removeprefix(f"{path}: ")
            say(f"tetherdrag: ignored the kernel cache file {path}: {reason}; compiling the kernel again")
            continue
        return LoadedKernel(function, "cache", path, engine)
    return None


def _say_refused_directories(directories: Sequence[Path]) -> None:
    """One line for each directory of ``directories`` refused as untrusted, when the kernel
    could be cached in none of them (compiled in memory: every run compiles it again)."""
    for directory in directories:
        problem = directory_problem(directory)
        if problem:
            say(
                f"tetherdrag: the kernel cache directory {directory} is not trusted ({problem}); "
                "the kernel is compiled in memory in every run"
            )


def pointer(array: Any) -> int:
    """The address of a C-contiguous numpy array's data (checked)."""
    if not array.flags.c_contiguous:
        raise ValueError("a kernel's arrays must be C-contiguous")
    return int(array.ctypes.data)

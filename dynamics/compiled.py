"""Compiled CasADi functions, cached on disk between runs.

`cached_compile(fn)` generates C for a CasADi Function (and the functions it
calls), compiles it once with the system C compiler into a shared library in
the cache folder, and returns the loaded library function (`casadi.external`):
same inputs, outputs and numbers, evaluated as native code.  `cached_compile_all`
puts several functions into one library (one compiler run);
`cached_compile_groups` makes several libraries, compiling the missing ones
concurrently.  ``LAST`` says what the latest call did (``hit``, ``compiled``
or ``uncompiled``, seconds, library path).

Usage::

    from kickflip.dynamics.compiled import cached_compile
    fast = cached_compile(casadi_function)      # same signature, native code
    fast_map = fast.map(n, "thread", 2)         # maps of it are cheap to build

The library file is named by a SHA-256 of the generated C source, the CasADi
version, the compiler command and flags and the CPU (``-march=native``), so any change of the model, the
problem structure or CasADi compiles afresh and a stale library is never
loaded.  Generating the C only to hash it costs a process start-up more than
the rest of a lookup, so that hash is remembered beside the libraries (a
``.key`` file) under a hash of the functions' serialisation
(`Function.serialize`, which fixes the graph and so the C) with the same
version, compiler and CPU; a later process reads it instead of generating the
C.  A memo is only followed to a library that exists: otherwise (no memo, a
function that cannot be serialised, the library gone) the C is generated and
hashed as before.  A new library is written under a temporary name and renamed into
place (atomic: concurrent processes never see half a file); a lock file per
library makes a second process that needs the same library wait for the
first one's compile instead of compiling it again.

Cache folder: ``$KICKFLIP_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/kickflip``,
else ``~/.cache/kickflip``.  ``KICKFLIP_COMPILE=0`` disables compiling; when no
C compiler works the functions are returned uncompiled (CasADi's virtual
machine gives the same numbers, slower), with one warning.

Every compiled CasADi function of kickflip goes through here (integrator batches,
the EKF's chunks, the fit's shooting Jacobians, the planner's functions), and
nothing remembers the *outcome* of a call beyond what decides it: the loaded
library is memoised by the function and the library path (content, compiler,
cache folder), a failed compile by that same path only, so turning
``KICKFLIP_COMPILE`` off and on again, another ``CC`` or another cache folder
compiles (or loads) afresh.  `compile_if` is the one switch callers use:
``compile_if(fn, requested)`` is ``fn`` itself when not requested, compiling
is off or no compiler works.

Only compile functions whose graph is small: loops built with ``map`` /
``mapaccum`` stay loops in the generated C (code the size of one step and its
derivatives); an unrolled graph of thousands of steps is not small (its C can
take minutes and gigabytes to compile).  `MAX_SOURCE_BYTES` guards this.

The compiled functions have no derivatives of their own: compile the
derivative functions you need alongside (e.g. an NLP's gradient, Jacobian and
Hessian of the Lagrangian, handed to ``nlpsol`` as options).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import subprocess
import tempfile
import time
import warnings
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock across processes
    fcntl = None  # type: ignore[assignment]

#: refuse to compile generated C larger than this (bytes): a sign of an unrolled graph
MAX_SOURCE_BYTES = 20_000_000


@dataclass(frozen=True)
class CompileOptions:
    """C compiler command (``$CC`` or ``cc``) and flags; part of the cache key."""

    compiler: str = ""
    flags: tuple[str, ...] = ("-O2", "-march=native", "-fPIC", "-shared")
    timeout_s: float = 600.0

    def command(self) -> list[str]:
        cc = self.compiler or os.environ.get("CC", "cc")
        return [*shlex.split(cc), *self.flags]


DEFAULT_OPTIONS = CompileOptions()

#: what the last compile of this process did: ("hit" | "compiled" | "uncompiled", seconds, path)
LAST: dict[str, object] = {}
_warned = False
_loaded: dict[tuple[str, str], ca.Function] = {}


def cache_dir() -> Path:
    """The folder of the compiled libraries (created on first use)."""
    if os.environ.get("KICKFLIP_CACHE_DIR"):
        return Path(os.environ["KICKFLIP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "kickflip"


def compiling_enabled() -> bool:
    return os.environ.get("KICKFLIP_COMPILE", "1").strip().lower() not in ("0", "no", "false", "off")


def _warn_once(msg: str) -> None:
    global _warned
    if not _warned:
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
        _warned = True


def source_of(fns: Sequence[ca.Function], libname: str) -> str:
    """The C source of ``fns`` in one translation unit (deterministic for the same graphs)."""
    cg = ca.CodeGenerator(libname + ".c")
    for f in fns:
        cg.add(f)
    return cg.dump()


@lru_cache(maxsize=1)
def _machine_id() -> str:
    """The CPU the code is built for (``-march=native``): a cache shared between machines never loads
    another CPU's library."""
    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            lines = fh.read().splitlines()
        cpu += "".join(sorted({ln for ln in lines if ln.startswith(("model name", "flags"))}))
    except OSError:
        cpu += platform.processor()
    return cpu


def library_key(source: str, opts: CompileOptions = DEFAULT_OPTIONS) -> str:
    """SHA-256 (24 hex digits) of the source, CasADi version, compiler command and CPU."""
    h = hashlib.sha256()
    for part in (source, ca.__version__, " ".join(opts.command()), _machine_id()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def _start_compile(
    source: str, target: Path, opts: CompileOptions, tmp: str
) -> tuple[subprocess.Popen, Path]:
    """Start the compiler on ``source`` (output under a temporary name next to ``target``)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    c_file = Path(tmp) / (target.stem + ".c")
    c_file.write_text(source)
    out = target.parent / f".{target.name}.{os.getpid()}.tmp"
    proc = subprocess.Popen(
        [*opts.command(), str(c_file), "-o", str(out), "-lm"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, out


def _finish_compile(proc: subprocess.Popen, out: Path, target: Path, opts: CompileOptions) -> None:
    """Wait for the compiler, then rename its output into place (atomic)."""
    try:
        _, err = proc.communicate(timeout=opts.timeout_s)
        if proc.returncode != 0:
            raise RuntimeError(f"C compiler failed: {(err or '').strip()[:500]}")
        os.replace(out, target)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise RuntimeError(f"C compiler timed out after {opts.timeout_s} s") from None
    finally:
        if out.exists():
            out.unlink()


#: generated sources of this process, by the identities of the functions (kept alive here); the
#: source is None until something needs it (a compile, or a key not memoised on disk)
_sources: dict[tuple[int, ...], tuple[list[ca.Function], str | None, str]] = {}
_source_keys_by_target: dict[Path, tuple[int, ...]] = {}
_keys: dict[tuple[tuple[int, ...], str], str] = {}
_HEX = frozenset("0123456789abcdef")


def _source(key: tuple[int, ...]) -> str:
    """The C source of the functions ``key`` names (generated once per process)."""
    fns, source, libname = _sources[key]
    if source is None:
        source = source_of(fns, libname)
        if len(source) > MAX_SOURCE_BYTES:
            raise ValueError(
                f"generated C of {[f.name() for f in fns]} is {len(source) / 1e6:.0f} MB: an unrolled graph? "
                "build it with map/mapaccum instead"
            )
        _sources[key] = (fns, source, libname)
    return source


def serial_key(
    fns: Sequence[ca.Function], libname: str, opts: CompileOptions = DEFAULT_OPTIONS
) -> str | None:
    """SHA-256 (24 hex digits) of the functions' serialisation (`Function.serialize`, which fixes the
    graph and so the generated C), the library name, CasADi version, compiler command and CPU; None
    when a function cannot be serialised.  Cheaper than generating the C to hash it: the key under
    which `library_key` of that C is remembered on disk (`_memo_path`)."""
    h = hashlib.sha256()
    try:
        parts = [f.serialize() for f in fns]
    except RuntimeError:
        return None
    for part in (*parts, libname, ca.__version__, " ".join(opts.command()), _machine_id()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def _memo_path(libname: str, serial: str) -> Path:
    return cache_dir() / f".{libname}_{serial}.key"


def _read_memo(path: Path) -> str | None:
    """The library key a memo file holds, or None (absent, unreadable or not a key)."""
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return text if len(text) == 24 and set(text) <= _HEX else None


def _write_memo(path: Path, lib: str) -> None:
    """Remember ``lib`` (written under a temporary name and renamed: never half a file); a cache
    folder that cannot be written just keeps no memo."""
    tmp = path.parent / f"{path.name}.{os.getpid()}.tmp"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(lib)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def _library_key_of(key: tuple[int, ...], libname: str, opts: CompileOptions) -> str:
    """`library_key` of the functions ``key`` names: read from the memo of their `serial_key` when
    it names a library in the cache folder, else from their generated C (then memoised).  A memo is
    only a shortcut to a source hash: the same serialisation generates the same C, and when its
    library is gone the C is generated (and hashed) again."""
    fns = _sources[key][0]
    serial = serial_key(fns, libname, opts)
    memo = None if serial is None else _memo_path(libname, serial)
    lib = None if memo is None else _read_memo(memo)
    if lib is not None and (cache_dir() / f"{libname}_{lib}.so").is_file():
        return lib
    lib = library_key(_source(key), opts)
    if memo is not None:
        _write_memo(memo, lib)
    return lib


def _source_and_target(fns: list[ca.Function], prefix: str, opts: CompileOptions) -> Path:
    """The library file of ``fns`` (named by the hash of their C, `library_key`)."""
    key = tuple(id(f) for f in fns)
    if key not in _sources:
        names = [f.name() for f in fns]
        if len(set(names)) != len(names):
            raise ValueError(f"function names must be distinct: {names}")
        _sources[key] = (fns, None, f"{prefix}_{'_'.join(names)}"[:60])
    libname = _sources[key][2]
    lib_key = (key, " ".join(opts.command()))
    if lib_key not in _keys:  # hashing megabytes of C (or of a serialisation) once per function and compiler
        _keys[lib_key] = _library_key_of(key, libname, opts)
    target = cache_dir() / f"{libname}_{_keys[lib_key]}.so"
    _source_keys_by_target[target] = key
    return target


#: libraries whose compile failed in this process (the path is the source, compiler and folder:
#: the same compile would fail the same way; anything that changes it is another path)
_failed: set[Path] = set()


def _load(group: list[ca.Function], target: Path) -> list[ca.Function]:
    out = []
    for f in group:
        key = (str(target), f.name())
        if key not in _loaded:
            _loaded[key] = ca.external(f.name(), str(target))
        out.append(_loaded[key])
    return out


#: what `_lock` returns when no lock file can be made
_NO_LOCK = object()


def _lock(target: Path, wait: bool):
    """An exclusive lock on the library ``target`` across processes (an open lock file), or None when
    ``wait`` is False and another process holds it; a no-op lock where ``fcntl`` is missing."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fh = open(target.parent / f".{target.name}.lock", "a")  # noqa: SIM115 (held past this function)
    except OSError:  # e.g. a read-only cache folder: no lock (the compile itself reports the failure)
        return _NO_LOCK
    if fcntl is None:
        return fh
    try:
        fcntl.flock(fh, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        return None
    return fh


def _unlock(fh) -> None:
    if fh is _NO_LOCK:
        return
    if fcntl is not None:
        fcntl.flock(fh, fcntl.LOCK_UN)
    fh.close()


@contextmanager
def _held(fh):
    try:
        yield fh
    finally:
        _unlock(fh)


def _compile(targets: list[Path], ks: list[int], opts: CompileOptions, failed: set[int]) -> set[int]:
    """Compile the missing libraries ``targets[k]`` for ``k`` in ``ks`` concurrently (their locks
    held); a compile that fails adds ``k`` to ``failed``.  The ``k`` compiled here."""
    ks = [k for k in ks if not targets[k].is_file()]  # another process may have made it meanwhile
    if not ks:
        return set()
    with tempfile.TemporaryDirectory(prefix="kickflip-cc-") as tmp:
        running: dict[int, tuple[subprocess.Popen, Path]] = {}
        for k in ks:
            try:
                source = _source(_source_keys_by_target[targets[k]])
                running[k] = _start_compile(source, targets[k], opts, tmp)
            except OSError as exc:
                failed.add(k)
                _failed.add(targets[k])
                _warn_once(f"kickflip: compiling CasADi functions failed ({exc}); using the interpreter")
        for k, (proc, out) in running.items():
            try:
                _finish_compile(proc, out, targets[k], opts)
            except (OSError, RuntimeError) as exc:
                failed.add(k)
                _failed.add(targets[k])
                _warn_once(f"kickflip: compiling CasADi functions failed ({exc}); using the interpreter")
    return set(ks) - failed


def cached_compile_groups(
    groups: Sequence[Sequence[ca.Function]],
    opts: CompileOptions | None = None,
    prefixes: Sequence[str] | None = None,
) -> list[list[ca.Function]]:
    """Several libraries at once: one library per group of functions, the missing ones compiled
    concurrently (one compiler process each); the loaded functions, group by group.

    A group whose compile fails comes back uncompiled (one warning per process); with compiling
    off (``KICKFLIP_COMPILE=0``) every group does.
    """
    opts = opts or DEFAULT_OPTIONS
    groups = [list(g) for g in groups]
    prefixes = list(prefixes) if prefixes is not None else ["kickflip"] * len(groups)
    if not compiling_enabled():
        LAST.update(status="uncompiled", seconds=0.0, path=None)
        return groups
    t = time.perf_counter()
    targets = [_source_and_target(g, pre, opts) for g, pre in zip(groups, prefixes, strict=True)]
    status = ["hit" if target.is_file() else "compiled" for target in targets]
    failed = {k for k, target in enumerate(targets) if status[k] == "compiled" and target in _failed}
    todo = [k for k, target in enumerate(targets) if status[k] == "compiled" and k not in failed]
    todo = [k for i, k in enumerate(todo) if targets[k] not in [targets[j] for j in todo[:i]]]
    # another process compiling the same library (its lock held): wait for it, then load its library
    locks = {k: _lock(targets[k], wait=False) for k in todo}
    made = _compile(targets, [k for k in todo if locks[k] is not None], opts, failed)
    for k in todo:
        if locks[k] is None:
            with _held(_lock(targets[k], wait=True)):
                made |= _compile(targets, [k], opts, failed)
        else:
            _unlock(locks[k])
    for k in todo:
        if k not in made and k not in failed:
            status[k] = "hit"  # made by another process meanwhile
    result = [
        g if k in failed or not targets[k].is_file() else _load(g, targets[k]) for k, g in enumerate(groups)
    ]
    worst = "uncompiled" if failed else ("compiled" if "compiled" in status else "hit")
    LAST.update(status=worst, seconds=time.perf_counter() - t, path=str(targets[-1]) if targets else None)
    return result


def cached_compile_all(
    fns: Sequence[ca.Function], opts: CompileOptions | None = None, prefix: str = "kickflip"
) -> list[ca.Function]:
    """Compile ``fns`` into one cached library; the loaded functions, in order.

    Function names must be distinct.  Falls back to ``fns`` themselves (with
    one warning per process) when compiling is disabled or no C compiler works.
    """
    return cached_compile_groups([fns], opts, [prefix])[0]


def cached_compile(fn: ca.Function, opts: CompileOptions | None = None) -> ca.Function:
    """``fn`` compiled to native code through the on-disk cache (see the module docstring)."""
    return cached_compile_all([fn], opts)[0]


def compile_if(fn: ca.Function, requested: bool = True, opts: CompileOptions | None = None) -> ca.Function:
    """``fn`` compiled through the disk cache when ``requested`` (and compiling is on and works),
    else ``fn`` itself.  Cheap to call again: the loaded library is memoised (module docstring)."""
    return cached_compile(fn, opts) if requested else fn

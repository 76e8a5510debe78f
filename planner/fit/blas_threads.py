"""One BLAS thread for the small dense algebra of a fit (`single_threaded_blas`).

NumPy's and SciPy's OpenBLAS start a thread per core for a matrix decomposition.  For the few
hundred by few tens of a street fit's Jacobian the threads cost more than they save, and on a busy
machine far more: the least-squares solver's SVD of each step took a hundred times longer with
them (`benchmarks/RESULTS.md`, street flicks).  The context manager sets every loaded OpenBLAS to
one thread and restores each one's count on exit; without an OpenBLAS (another BLAS, or a
platform without ``/proc/self/maps``) it does nothing.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache

#: (set, get) symbol pairs of the OpenBLAS builds NumPy and SciPy ship (64-bit integer builds suffixed)
_SYMBOLS = (
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
)


@lru_cache(maxsize=1)
def _controls() -> tuple[tuple[object, object], ...]:
    try:
        with open("/proc/self/maps") as f:
            paths = sorted({ln.split()[-1] for ln in f if "openblas" in ln.lower() and "/" in ln})
    except OSError:
        return ()
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _SYMBOLS:
            if hasattr(lib, set_name) and hasattr(lib, get_name):
                set_fn, get_fn = getattr(lib, set_name), getattr(lib, get_name)
                set_fn.argtypes, set_fn.restype = [ctypes.c_int], None
                get_fn.argtypes, get_fn.restype = [], ctypes.c_int
                out.append((set_fn, get_fn))
                break
    return tuple(out)


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the body with every loaded OpenBLAS at one thread."""
    import numpy.linalg  # noqa: F401  (loads NumPy's BLAS)
    import scipy.linalg  # noqa: F401  (loads SciPy's)

    controls = _controls()
    before = [int(get()) for _, get in controls]
    for set_threads, _ in controls:
        set_threads(1)
    try:
        yield
    finally:
        for (set_threads, _), n in zip(controls, before, strict=True):
            set_threads(n)

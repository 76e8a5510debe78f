"""Writing outputs safely: to a temporary file in the target folder, then renamed.

A failed run never leaves a half-written file, and an existing output is only
replaced once the new one is complete.  Inside `all_or_none` (every command but
``demo``, see `planner.cli`) the outputs of a command are renamed into place
together at its end, or all removed.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import numpy as np

from kickflip.dynamics.errors import InputError

#: figure formats matplotlib writes (the file name's suffix chooses one)
FIGURE_FORMATS = ("png", "pdf", "svg", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")

#: while a command runs under `all_or_none`: the (temporary, final) paths written so far
_pending: ContextVar[list[tuple[Path, Path]] | None] = ContextVar("kickflip_pending_outputs", default=None)


def _target(path: str | Path) -> Path:
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        if not parent.is_dir():
            raise InputError(f"{path}: output folder {parent} does not exist")
        if path.is_dir():
            raise InputError(f"{path}: is a folder, expected a file name")
    except OSError as exc:
        raise _cannot_write(path, exc) from None
    return path


def _cannot_write(path: Path, exc: OSError) -> InputError:
    return InputError(f"{path}: cannot write ({exc.strerror or exc or type(exc).__name__})")


def check_output_path(path: str | Path, inputs: Sequence[str | Path] = (), kind: str = "file") -> Path:
    """Fail early (`InputError`) if ``path`` cannot be written as an output: its folder is
    missing or not writable, the name is impossible, it is a folder, it is one of ``inputs``, or
    (``kind="figure"``) its suffix is not a figure format.  Commands call this for every output
    before the work, so a bad output name never costs a run or leaves some outputs written."""
    path = _target(path)
    if kind == "figure":
        fmt = path.suffix.lstrip(".").lower()
        if fmt not in FIGURE_FORMATS:
            raise InputError(
                f"{path}: unknown figure format {path.suffix or '(no suffix)'!r}; use one of "
                + ", ".join(f".{f}" for f in FIGURE_FORMATS)
            )
    for src in inputs:
        try:
            if Path(src).exists() and path.exists() and os.path.samefile(src, path):
                raise InputError(f"{path}: refusing to overwrite an input file")
        except OSError:
            pass
    try:  # the folder takes a file of this name (permissions, read-only mounts, name length)
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise _cannot_write(path, exc) from None
    return path


@contextmanager
def all_or_none() -> Iterator[None]:
    """Every output written inside goes to a temporary file; on success all are renamed into
    place together, on any failure all are removed (a command leaves all its outputs or none)."""
    if _pending.get() is not None:  # already inside: the outer block commits
        yield
        return
    pending: list[tuple[Path, Path]] = []
    token = _pending.set(pending)
    try:
        yield
        for tmp, path in pending:
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise _cannot_write(path, exc) from None
    finally:
        _pending.reset(token)
        for tmp, _ in pending:
            tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, write: Callable[[Path], None], inputs: Sequence[str | Path] = ()) -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` to ``path`` (inside `all_or_none`: when
    the block ends).  Refuses to overwrite any of ``inputs`` (inputs are never modified); OS errors
    are `InputError` naming the path."""
    path = check_output_path(path, inputs)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise _cannot_write(path, exc) from None
    tmp_path = Path(tmp)
    pending = _pending.get()
    try:
        write(tmp_path)
        os.chmod(tmp_path, 0o644)
        if pending is None:
            os.replace(tmp_path, path)
        elif any(p == path for _, p in pending):
            raise InputError(f"{path}: written twice by one command")
        else:
            pending.append((tmp_path, path))
    except OSError as exc:
        tmp_path.unlink(missing_ok=True)
        raise _cannot_write(path, exc) from None
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def check_outputs(args: Any) -> None:
    """Validate every output a command declares (``outputs``: argument name -> kind) before the
    work: each path as `check_output_path`, none the same as another or as an input."""
    declared: dict[str, str] = getattr(args, "outputs", None) or {}
    inputs = []
    for n in ("recording", "meta", "calibration", "result"):
        value = getattr(args, n, None)  # one path, or a list (several recordings, --meta repeated)
        inputs += list(value) if isinstance(value, list | tuple) else [value] if value else []
    seen: dict[Path, str] = {}
    for name, kind in declared.items():
        value = getattr(args, name, None)
        if not value:
            continue
        path = check_output_path(value, inputs, kind)
        key = path.resolve()
        if key in seen:
            raise InputError(f"{value}: given to both --{seen[key]} and --{name}")
        seen[key] = name


def write_text(path: str | Path, text: str, inputs: Sequence[str | Path] = ()) -> Path:
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"), inputs)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def write_json(path: str | Path, data: dict, inputs: Sequence[str | Path] = ()) -> Path:
    text = json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n"
    return write_text(path, text, inputs)


def csv_text(header: Sequence[str], columns: Sequence[np.ndarray], fmt: Sequence[str] | str = "%.6f") -> str:
    cols = [np.asarray(c, float) for c in columns]
    fmts = [fmt] * len(cols) if isinstance(fmt, str) else list(fmt)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in zip(*cols, strict=True):
        w.writerow([f % v for f, v in zip(fmts, row, strict=True)])
    return buf.getvalue()


def write_csv(
    path: str | Path,
    header: Sequence[str],
    columns: Sequence[np.ndarray],
    fmt: Sequence[str] | str = "%.6f",
    inputs: Sequence[str | Path] = (),
) -> Path:
    return write_text(path, csv_text(header, columns, fmt), inputs)


def save_figure(path: str | Path, fig: Any, inputs: Sequence[str | Path] = ()) -> Path:
    """Save a matplotlib figure atomically (PNG unless the suffix says otherwise)."""
    import matplotlib.pyplot as plt

    try:
        fmt = check_output_path(path, inputs, "figure").suffix.lstrip(".").lower()
    except InputError:
        plt.close(fig)
        raise

    def write(p: Path) -> None:
        fig.savefig(p, format=fmt, dpi=120, bbox_inches="tight")

    try:
        return atomic_write(path, write, inputs)
    finally:
        plt.close(fig)

"""Writing outputs safely: to a temporary file in the target folder, then renamed.

A failed run never leaves a half-written file, and an existing output is only
replaced once the new one is complete.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from kickflip.dynamics.errors import InputError


def _target(path: str | Path) -> Path:
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{path}: output folder {parent} does not exist")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected a file name")
    return path


def check_output_path(path: str | Path, inputs: Sequence[str | Path] = ()) -> Path:
    """Fail early (`InputError`) if ``path`` cannot be written as an output: its folder is
    missing, it is a folder, or it is one of ``inputs``.  Commands call this for every output
    before the work, so a bad output name never costs a run or leaves some outputs written."""
    path = _target(path)
    for src in inputs:
        try:
            if Path(src).exists() and path.exists() and os.path.samefile(src, path):
                raise InputError(f"{path}: refusing to overwrite an input file")
        except OSError:
            pass
    return path


def atomic_write(path: str | Path, write: Callable[[Path], None], inputs: Sequence[str | Path] = ()) -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` to ``path``.

    Refuses to overwrite any of ``inputs`` (inputs are never modified).
    """
    path = check_output_path(path, inputs)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent or ".")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.chmod(tmp_path, 0o644)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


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

    fmt = Path(path).suffix.lstrip(".") or "png"

    def write(p: Path) -> None:
        fig.savefig(p, format=fmt, dpi=120, bbox_inches="tight")

    try:
        return atomic_write(path, write, inputs)
    finally:
        plt.close(fig)

"""Random corruption of valid input files never gives a traceback, never exit 1 and never leaves
a file: every corrupted recording (CSV or raw log) or experiment file is either still a valid
input (exit 0, the output written) or refused with one line (exit 2, nothing written)."""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kickflip.planner.cli import main
from kickflip.sensing.data import lab_paths

SOURCES = {
    "csv": lab_paths("flip-5N")[0].read_bytes(),
    "raw": lab_paths("flip-5N-raw")[0].read_bytes(),
}
TOML = lab_paths("flip-5N")[1].read_bytes()
#: what corrupted bytes are drawn from: digits, separators, signs, exponents, words of the formats
PIECES = st.sampled_from(
    [
        b"0",
        b"9",
        b"-",
        b".",
        b",",
        b"\n",
        b"\r\n",
        b" ",
        b"e",
        b"e999",
        b"nan",
        b"inf",
        b"-inf",
        b"\x00",
        b"\xff",
        b'"',
        b"=",
        b"[",
        b"]",
        b"#",
        b"1e-300",
        b"32767",
        b"-32768",
        b"99999",
        b"time_s",
        b"force_N",
        b"t_ms",
        b"[board]",
        b"length_m = ",
        b'preset = "street"',
        b"[sensor]",
        b"\xef\xbb\xbf",
    ]
)


@st.composite
def corrupted(draw, data: bytes) -> bytes:
    """``data`` with a few random edits: bytes replaced, inserted or deleted, lines dropped,
    duplicated or swapped, or the file cut short."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["replace", "insert", "delete", "drop_line", "dup_line", "swap", "cut"]))
        n = len(out)
        pos = draw(st.integers(0, max(n - 1, 0)))
        if kind == "replace" and n:
            piece = draw(PIECES)
            out[pos : pos + len(piece)] = piece
        elif kind == "insert":
            out[pos:pos] = draw(PIECES)
        elif kind == "delete" and n:
            del out[pos : pos + draw(st.integers(1, 40))]
        elif kind in ("drop_line", "dup_line", "swap"):
            lines = bytes(out).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            if kind == "drop_line":
                del lines[i]
            elif kind == "dup_line":
                lines.insert(i, lines[j])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            out = bytearray(b"\n".join(lines))
        elif kind == "cut":
            del out[pos:]
    return bytes(out)


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue()


def _check(folder: Path, rec: bytes | None, meta: bytes, kind: str = "csv") -> None:
    for p in folder.iterdir():
        p.unlink()
    rec_path, meta_path, out = folder / "flip.csv", folder / "flip.toml", folder / "att.csv"
    rec_path.write_bytes(SOURCES[kind] if rec is None else rec)
    meta_path.write_bytes(meta)
    code, err = _run(["estimate", str(rec_path), "--filter", "tilt", "--out", str(out)])
    assert code in (0, 2), err
    assert "Traceback" not in err and "internal failure" not in err, err
    left = sorted(p.name for p in folder.iterdir())
    if code == 2:
        assert err.strip().splitlines()[-1].startswith("kickflip: error: "), err
        assert left == ["flip.csv", "flip.toml"], left
    else:
        assert left == ["att.csv", "flip.csv", "flip.toml"], left
    # inputs are never modified
    assert rec_path.read_bytes() == (SOURCES[kind] if rec is None else rec)


#: 3 x 200 examples (about 20 s on 2 busy cores, mostly hypothesis drawing the edits)
_SETTINGS = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@pytest.mark.slow
@_SETTINGS
@given(rec=corrupted(SOURCES["csv"]))
def test_corrupted_csv_recordings(rec):
    with tempfile.TemporaryDirectory() as d:
        _check(Path(d), rec, TOML, "csv")


@pytest.mark.slow
@_SETTINGS
@given(rec=corrupted(SOURCES["raw"]))
def test_corrupted_raw_logs(rec):
    with tempfile.TemporaryDirectory() as d:
        _check(Path(d), rec, lab_paths("flip-5N-raw")[1].read_bytes(), "raw")


@pytest.mark.slow
@_SETTINGS
@given(meta=corrupted(TOML))
def test_corrupted_experiment_files(meta):
    with tempfile.TemporaryDirectory() as d:
        _check(Path(d), None, meta, "csv")

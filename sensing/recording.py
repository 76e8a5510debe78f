"""Recordings of a flip: the CSV of spec section 3 and the raw int16 MPU6050 log.

A `Recording` holds the samples in sensor axes: accelerometer in g, gyroscope
in deg/s, the optional flick force in N, and per-sample saturation flags
(readings at the full scale of the sensor, where the true value may be larger).

`load_recording` reads either file format and validates it; every failure is
an `InputError` naming the file and, where it applies, the line and column.
Inputs are only read, never modified.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Sensor
from kickflip.sensing.plausibility import check_samples

#: columns of the CSV of spec section 3 (force_N optional)
CSV_COLUMNS = ("time_s", "acc_x_g", "acc_y_g", "acc_z_g", "gyro_x_dps", "gyro_y_dps", "gyro_z_dps")
#: columns of the raw Arduino log (fsr_N optional): int16 counts, milliseconds
RAW_COLUMNS = ("t_ms", "ax", "ay", "az", "gx", "gy", "gz")
FORCE_COLUMNS = {"csv": "force_N", "raw": "fsr_N"}

#: fewest samples a recording may have (rest window plus a flick)
MIN_SAMPLES = 20
INT16_MIN, INT16_MAX = -32768, 32767


@dataclass(frozen=True)
class Recording:
    """One flip as the IMU logged it.

    ``time_s`` (N,) strictly increasing, s; ``acc_g`` (N, 3) specific force in
    sensor axes, g; ``gyro_dps`` (N, 3) angular rate in sensor axes, deg/s;
    ``force_N`` (N,) flick force or None; ``gyro_saturated`` / ``acc_saturated``
    (N, 3) True where the reading is at full scale.  ``true_time_s`` is only set
    by the synthetic recorder: the instants the sensor really sampled (the logged
    ``time_s`` are ``millis()`` stamps of them).
    """

    time_s: np.ndarray
    acc_g: np.ndarray
    gyro_dps: np.ndarray
    force_N: np.ndarray | None = None
    source: str = "<memory>"
    gyro_saturated: np.ndarray | None = None
    acc_saturated: np.ndarray | None = None
    true_time_s: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, float)
        n = len(t)
        object.__setattr__(self, "time_s", t)
        for name in ("acc_g", "gyro_dps"):
            a = np.asarray(getattr(self, name), float)
            if a.shape != (n, 3):
                raise InputError(f"{self.source}: {name} must have shape ({n}, 3), got {a.shape}")
            object.__setattr__(self, name, a)
        if self.force_N is not None:
            f = np.asarray(self.force_N, float)
            if f.shape != (n,):
                raise InputError(f"{self.source}: force_N must have shape ({n},), got {f.shape}")
            object.__setattr__(self, "force_N", f)
        for name in ("gyro_saturated", "acc_saturated"):
            v = getattr(self, name)
            v = np.zeros((n, 3), bool) if v is None else np.asarray(v, bool)
            if v.shape != (n, 3):
                raise InputError(f"{self.source}: {name} must have shape ({n}, 3), got {v.shape}")
            object.__setattr__(self, name, v)
        if n >= 2 and np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0)) + 1
            raise InputError(f"{self.source}: time_s must be strictly increasing (sample {k})")

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.time_s)

    @property
    def fs_hz(self) -> float:
        """Sample rate from the median sample interval, Hz."""
        return 1.0 / float(np.median(np.diff(self.time_s)))

    @property
    def jitter_ms(self) -> float:
        """Standard deviation of the sample intervals, ms (timestamp jitter)."""
        return 1e3 * float(np.std(np.diff(self.time_s)))

    @property
    def interval_range_ms(self) -> tuple[float, float]:
        """Shortest and longest sample interval, ms."""
        dt = np.diff(self.time_s)
        return 1e3 * float(dt.min()), 1e3 * float(dt.max())

    @property
    def n_saturated(self) -> tuple[int, int]:
        """Samples with any gyro axis, any accelerometer axis at full scale."""
        return int(self.gyro_saturated.any(axis=1).sum()), int(self.acc_saturated.any(axis=1).sum())

    def summary(self) -> str:
        """One line: samples, rate, jitter, saturation."""
        lo, hi = self.interval_range_ms
        gs, as_ = self.n_saturated
        return (
            f"{self.source}: {self.n} samples, {self.fs_hz:.1f} Hz (intervals {lo:.1f}-{hi:.1f} ms, "
            f"jitter {self.jitter_ms:.2f} ms), {gs} gyro / {as_} accelerometer samples at full scale"
        )


# --------------------------------------------------------------------------- saturation


def gyro_full_scale_dps(sensor: Sensor) -> float:
    """Largest positive gyro reading, deg/s (32767 counts)."""
    return INT16_MAX / sensor.gyro_lsb_per_dps


def acc_full_scale_g(sensor: Sensor) -> float:
    """Largest positive accelerometer reading, g (32767 counts)."""
    return INT16_MAX / sensor.accel_lsb_per_g


def saturation_flags(values: np.ndarray, lsb_per_unit: float) -> np.ndarray:
    """True where a reading (in physical units) is within half a count of full scale."""
    counts = np.asarray(values, float) * lsb_per_unit
    return (counts >= INT16_MAX - 0.5) | (counts <= INT16_MIN + 0.5)


# --------------------------------------------------------------------------- reading


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such recording file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a recording file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    if b"\x00" in data:
        raise InputError(f"{path}: not a text file (binary data)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None


def _header(path: Path, first: str) -> tuple[str, list[str]]:
    cols = [c.strip() for c in next(csv.reader([first]))]
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise InputError(f"{path}: line 1: duplicate column(s) {', '.join(dup)}")
    if "time_s" in cols or any(c in cols for c in CSV_COLUMNS[1:]):
        kind, need = "csv", CSV_COLUMNS
    elif "t_ms" in cols or any(c in cols for c in RAW_COLUMNS[1:]):
        kind, need = "raw", RAW_COLUMNS
    else:
        raise InputError(
            f"{path}: line 1: not a recording header; expected columns {','.join(CSV_COLUMNS)}[,force_N] "
            f"or the raw log {','.join(RAW_COLUMNS)}[,fsr_N]"
        )
    missing = [c for c in need if c not in cols]
    if missing:
        raise InputError(f"{path}: line 1: missing column(s) {', '.join(missing)}")
    return kind, cols


def _parse_rows(path: Path, rows: list[tuple[int, str]], cols: list[str]) -> np.ndarray:
    """All cells as floats (rows x columns); the first bad cell is named by line and column."""
    text = "\n".join(line for _, line in rows)
    try:
        with np.errstate(all="ignore"):
            values = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2, dtype=float)
        if values.shape == (len(rows), len(cols)):
            return values
    except ValueError:
        pass
    # slow path: find the first offending cell
    for lineno, line in rows:
        cells = next(csv.reader([line]))
        if len(cells) != len(cols):
            raise InputError(f"{path}: line {lineno}: expected {len(cols)} values, got {len(cells)}")
        for name, cell in zip(cols, cells, strict=True):
            try:
                float(cell)
            except ValueError:
                raise InputError(
                    f"{path}: line {lineno}, column {name}: {cell.strip()!r} is not a number"
                ) from None
    raise InputError(f"{path}: cannot parse the samples")  # pragma: no cover - loadtxt disagreed


def load_recording(path: str | Path, sensor: Sensor | None = None, rest: bool = True) -> Recording:
    """Read and validate a recording (CSV of spec section 3, or the raw int16 log).

    ``sensor`` gives the full-scale ranges (raw counts are converted with them,
    and saturation is flagged against them); default +-2000 deg/s, +-16 g.
    Checks: header with the required columns, numbers only, finite values,
    strictly increasing time, at least `MIN_SAMPLES` samples, and (unless
    ``rest`` is False, as for riding sessions) a rest window at the start.
    Raises `InputError` naming file, line and column.
    """
    path = Path(path)
    sensor = sensor or Sensor()
    text = _read_text(path)
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise InputError(f"{path}: empty file; expected a header line {','.join(CSV_COLUMNS)}[,force_N]")
    kind, cols = _header(path, lines[0])
    rows = [(i + 1, line) for i, line in enumerate(lines) if i > 0 and line.strip()]
    if len(rows) < MIN_SAMPLES:
        raise InputError(f"{path}: {len(rows)} samples; a recording needs at least {MIN_SAMPLES}")
    values = _parse_rows(path, rows, cols)

    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputError(
            f"{path}: line {rows[r][0]}, column {cols[c]}: {values[r, c]} is not a finite number"
        )

    need = CSV_COLUMNS if kind == "csv" else RAW_COLUMNS
    idx = [cols.index(c) for c in need]
    t = values[:, idx[0]] * (1.0 if kind == "csv" else 1e-3)
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0)) + 1
        raise InputError(
            f"{path}: line {rows[k][0]}, column {need[0]}: time {values[k, idx[0]]:g} is not after "
            f"the previous sample's {values[k - 1, idx[0]]:g} (time must be strictly increasing)"
        )
    acc = values[:, idx[1:4]]
    gyro = values[:, idx[4:7]]
    raw = kind == "raw"
    check_samples(
        str(path),
        need[0],
        t,
        acc / sensor.accel_lsb_per_g if raw else acc,
        gyro / sensor.gyro_lsb_per_dps if raw else gyro,
        gyro_full_scale_dps(sensor),
        raw=raw,
        range_g=sensor.accel_range_g,
        lsb_per_dps=sensor.gyro_lsb_per_dps,
    )
    if raw:
        for j, name in zip(idx[1:7], need[1:7], strict=True):
            col = values[:, j]
            off = (col != np.round(col)) | (col < INT16_MIN) | (col > INT16_MAX)
            if off.any():
                r = int(np.argmax(off))
                raise InputError(
                    f"{path}: line {rows[r][0]}, column {name}: {col[r]:g} is not an int16 count "
                    f"({INT16_MIN}..{INT16_MAX})"
                )
        acc_sat = (acc >= INT16_MAX) | (acc <= INT16_MIN)
        gyro_sat = (gyro >= INT16_MAX) | (gyro <= INT16_MIN)
        acc = acc / sensor.accel_lsb_per_g
        gyro = gyro / sensor.gyro_lsb_per_dps
    else:
        acc_sat = saturation_flags(acc, sensor.accel_lsb_per_g)
        gyro_sat = saturation_flags(gyro, sensor.gyro_lsb_per_dps)
        limit_g, limit_dps = acc_full_scale_g(sensor), gyro_full_scale_dps(sensor)
        for block, limit, names in ((acc, limit_g, need[1:4]), (gyro, limit_dps, need[4:7])):
            over = np.abs(block) > limit * 1.01 + 1e-9
            if over.any():
                r, c = np.argwhere(over)[0]
                raise InputError(
                    f"{path}: line {rows[r][0]}, column {names[c]}: {block[r, c]:g} exceeds the sensor's "
                    f"full scale {limit:.4g} (set [sensor] ranges in the experiment file)"
                )
    force = None
    fcol = FORCE_COLUMNS[kind]
    if fcol in cols:
        force = values[:, cols.index(fcol)]
        neg = force < -1e-9
        if neg.any():
            r = int(np.argmax(neg))
            raise InputError(f"{path}: line {rows[r][0]}, column {fcol}: force {force[r]:g} N is negative")

    rec = Recording(
        time_s=t,
        acc_g=acc,
        gyro_dps=gyro,
        force_N=force,
        source=str(path),
        gyro_saturated=gyro_sat,
        acc_saturated=acc_sat,
    )
    if rest:
        from kickflip.sensing.rest import calibrate_rest  # here: sensing.rest imports this module

        calibrate_rest(rec)  # raises InputError when there is no rest window at the start
    return rec


def recording_columns(rec: Recording) -> tuple[list[str], list[np.ndarray]]:
    """Header and columns of the CSV of spec section 3 for a recording."""
    header = list(CSV_COLUMNS)
    cols = [rec.time_s, *rec.acc_g.T, *rec.gyro_dps.T]
    if rec.force_N is not None:
        header.append("force_N")
        cols.append(rec.force_N)
    return header, cols


def recording_csv_text(rec: Recording) -> str:
    """The recording as CSV text (spec section 3): 6 decimals in time, 5 in g, 4 in deg/s."""
    from kickflip.planner.output import csv_text

    header, cols = recording_columns(rec)
    fmt = ["%.6f"] + ["%.5f"] * 3 + ["%.4f"] * 3 + (["%.3f"] if rec.force_N is not None else [])
    return csv_text(header, cols, fmt)

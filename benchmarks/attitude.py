"""Attitude estimation: accuracy on synthetic kickflips and on the BROAD trials, and throughput.

Filters: the default estimator ``ekf-rts`` (the EKF of ``sensing.filters.ekf`` and its
Rauch-Tung-Striebel backward pass), the EKF alone (forward only), the seed paper's complementary and
Kalman filters, gyro-only integration, and, when pip-installed (benchmark only, never
required by the package), established libraries: ``ahrs`` (Madgwick), ``imufusion``
(Fusion AHRS, no magnetometer) and ``vqf`` (offline VQF, 6D).  The libraries get the
same gyro with the rest bias removed (the paper filters get it too).

- Synthetic flips: the dynamics model through the MPU6050 recorder (noise 0.05 deg/s,
  gyro bias up to +-20 deg/s, 1 ms jitter, ``millis()`` stamps, 4 cm lever arm, landing
  impact), 5 N flicks and 12 N flicks whose flight saturates the +-2000 deg/s gyro.
  Metric: rotation angle between estimate and truth, RMS over the flight (flick start to
  the landing), per recording; the table gives the median and worst over the seeds.
- BROAD (``../shared/data/broad``, real IMU with optical ground truth; skipped with a
  note when the folder is absent): the dataset's metric, the inclination part of
  ``q_est (x) q_truth^-1`` (heading ignored), RMS over the samples the dataset marks as
  motion and where tracking is valid.
- Sensitivity: the default on BROAD with each setting of ``EkfConfig`` halved and doubled.
- Throughput: samples per second of each filter on a long recording (median of repeats),
  and the default's ratio to the others in the same process.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from kickflip.dynamics.experiment import default_experiment
from kickflip.dynamics.model import GRAVITY_MPS2
from kickflip.dynamics.rotations import quat_multiply, quat_normalize
from kickflip.sensing.events import detect_events
from kickflip.sensing.filters import attitude_error_deg, estimate, inclination_error_deg, rms
from kickflip.sensing.filters.delay import delay_rotations
from kickflip.sensing.filters.ekf import EkfConfig, ekf_attitude
from kickflip.sensing.recording import Recording, load_recording
from kickflip.sensing.rest import RestCalibration, calibrate_rest
from kickflip.testing.recorder import RecorderConfig, full_truth, record, truth_from_model

TITLE = "Attitude estimation (synthetic kickflips, BROAD, throughput)"

BROAD_DIR = Path(
    os.environ.get("KICKFLIP_BROAD_DIR", Path(__file__).resolve().parents[2] / "shared/data/broad")
)
BROAD_TRIALS = (
    "02_undisturbed_slow_rotation_B",
    "06_undisturbed_fast_rotation_A",
    "15_undisturbed_fast_translation_A",
)
LEVER_M = (0.04, 0.0, 0.0)
OWN = ("ekf+rts", "ekf", "complementary", "kalman", "gyro")


# ----------------------------------------------------------------------------- libraries


def _lib_madgwick(rec: Recording, rest: RestCalibration) -> np.ndarray:
    import ahrs

    g = np.radians(rec.gyro_dps - rest.gyro_bias_dps)
    a = rec.acc_g * GRAVITY_MPS2
    return np.asarray(ahrs.filters.Madgwick(gyr=g, acc=a, frequency=rec.fs_hz).Q)


def _lib_fusion(rec: Recording, rest: RestCalibration) -> np.ndarray:
    import imufusion

    ahrs_ = imufusion.Ahrs()
    settings = imufusion.AhrsSettings()
    settings.gyroscope_range = 2000.0
    settings.sample_rate = int(round(rec.fs_hz))
    ahrs_.set_settings(settings)
    g = rec.gyro_dps - rest.gyro_bias_dps
    dt = np.diff(rec.time_s, prepend=rec.time_s[0] - 1 / rec.fs_hz)
    out = np.empty((rec.n, 4))
    for k in range(rec.n):
        ahrs_.set_sample_period(float(dt[k]))
        ahrs_.update_no_magnetometer(g[k], rec.acc_g[k])
        out[k] = ahrs_.get_quaternion()
    return out


def _lib_vqf(rec: Recording, rest: RestCalibration) -> np.ndarray:
    from vqf import offlineVQF

    g = np.ascontiguousarray(np.radians(rec.gyro_dps - rest.gyro_bias_dps))
    a = np.ascontiguousarray(rec.acc_g * GRAVITY_MPS2)
    return np.asarray(offlineVQF(g, a, None, 1.0 / rec.fs_hz)["quat6D"])


LIBRARIES: dict[str, tuple[str, Callable[[Recording, RestCalibration], np.ndarray]]] = {
    "ahrs Madgwick": ("ahrs", _lib_madgwick),
    "imufusion": ("imufusion", _lib_fusion),
    "vqf (offline, 6D)": ("vqf", _lib_vqf),
}


def _available() -> dict[str, bool]:
    out = {}
    for name, (module, _) in LIBRARIES.items():
        try:
            __import__(module)
            out[name] = True
        except Exception:  # not installed, or broken: reported as such
            out[name] = False
    return out


def _run_all(rec: Recording, exp, rest, events, libs: dict[str, bool], config: EkfConfig | None = None):
    """Quaternions of every filter (None: library not installed) and their run times, s."""
    quats, times = {}, {}
    for f in OWN:
        t0 = time.perf_counter()
        if f == "ekf+rts":
            smooth = dataclasses.replace(config or EkfConfig(), smoother=True)
            if config is not None:
                quats[f] = ekf_attitude(rec, rest, events, smooth).quat
            else:
                quats[f] = estimate(rec, exp, "ekf", rest, events, config=smooth).quat
        elif f == "ekf" and config is not None:
            quats[f] = ekf_attitude(rec, rest, events, config).quat
        else:
            quats[f] = estimate(rec, exp, f, rest, events).quat
        times[f] = time.perf_counter() - t0
    for name, (_, fn) in LIBRARIES.items():
        if not libs[name]:
            quats[name] = None
            continue
        t0 = time.perf_counter()
        quats[name] = fn(rec, rest)
        times[name] = time.perf_counter() - t0
    return quats, times


def _label(name: str) -> str:
    return {
        "ekf": "EKF (forward only)",
        "complementary": "paper complementary (eq 25)",
        "kalman": "paper Kalman (filterpy)",
        "gyro": "gyro only",
        "ekf+rts": "**default: EKF + RTS smoother**",
    }.get(name, name)


# ----------------------------------------------------------------------------- synthetic flips


def _synthetic(quick: bool, libs: dict[str, bool]) -> str:
    seeds = range(2) if quick else range(8)
    cases = [(5.0, 200.0), (5.0, 500.0), (12.0, 500.0)]
    if not quick:
        cases += [(12.0, 200.0), (5.0, 100.0), (5.0, 1000.0), (12.0, 1000.0), (14.0, 500.0)]
    names = list(OWN) + list(LIBRARIES)
    lines = []
    for force, fs in cases:
        exp = default_experiment().with_flick(force_N=force)
        exp = dataclasses.replace(exp, sensor=dataclasses.replace(exp.sensor, position_m=LEVER_M))
        truth = truth_from_model(exp)
        err: dict[str, list[float]] = {n: [] for n in names}
        inc: dict[str, list[float]] = {n: [] for n in names}
        sat = []
        for seed in seeds:
            rng = np.random.default_rng(1000 + seed)
            cfg = RecorderConfig(
                fs_hz=fs,
                jitter_ms=1.0,
                gyro_bias_dps=tuple(rng.uniform(-20, 20, 3)),
                sensor_position_m=LEVER_M,
            )
            rec = record(truth, cfg, rng)
            q_true = full_truth(truth, cfg).at(rec.true_time_s).quat
            rest = calibrate_rest(rec)
            ev = detect_events(rec, rest)
            flight = (rec.time_s >= ev.flick_start_s) & (np.arange(rec.n) < ev.fit_end_index)
            sat.append(rec.gyro_saturated[flight].any(axis=1).mean())
            quats, _ = _run_all(rec, exp, rest, ev, libs)
            for n, q in quats.items():
                if q is not None:
                    err[n].append(rms(attitude_error_deg(q, q_true)[flight]))
                    inc[n].append(rms(inclination_error_deg(q, q_true)[flight]))
        head = f"{force:.0f} N, {fs:.0f} Hz ({100 * np.mean(sat):.0f} % of flight samples saturated)"
        row = [head]
        for n in names:
            if not err[n]:
                row.append("not installed")
            else:
                row.append(f"{np.median(err[n]):.2f} / {np.max(err[n]):.2f} ({np.median(inc[n]):.2f})")
        lines.append("| " + " | ".join(row) + " |")
    header = "| flick, rate | " + " | ".join(_label(n) for n in names) + " |"
    sep = "|" + "---|" * (len(names) + 1)
    return (
        f"Synthetic kickflips: {len(seeds)} seeded recordings per row (noise, bias up to +-20 deg/s, 1 ms "
        "jitter, millis() stamps up to 500 Hz, micros() above, 4 cm lever arm, landing impact). Cells: "
        "attitude error (rotation angle to the truth) RMS over the flight, deg: median / worst over the "
        "seeds (median inclination-only error in brackets).\n\n" + "\n".join([header, sep, *lines])
    )


# ----------------------------------------------------------------------------- BROAD


def _truth_rate_rps(q_true: np.ndarray, fs_hz: float, half: int = 2) -> np.ndarray:
    """Body rate of the optical truth at every row from ``log(q_{k-h}^-1 q_{k+h}) / (2 h dt)``, rad/s
    (nan where a row is missing)."""
    from kickflip.dynamics.rotations import quat_conjugate, quat_multiply, quat_to_rotvec

    n = len(q_true)
    out = np.full((n, 3), np.nan)
    a, b = q_true[: n - 2 * half], q_true[2 * half :].copy()
    b[np.sum(a * b, axis=1) < 0] *= -1
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    d = np.full((len(a), 3), np.nan)
    d[ok] = quat_to_rotvec(quat_multiply(quat_conjugate(a[ok]), b[ok])) * fs_hz / (2 * half)
    out[half : n - half] = d
    return out


def truth_lag_samples(q_true: np.ndarray, gyro_rps: np.ndarray, fs_hz: float, max_lag: int = 6) -> float:
    """How many samples the IMU lags the optical truth, from the rates alone (no filter involved):
    the lag ``L`` minimising the mean squared difference between the truth's rate at ``k`` and the
    gyro at ``k + L``, refined by a parabola through the best integer lag and its neighbours."""
    wt = _truth_rate_rps(q_true, fs_hz)
    n = len(wt)
    lags = np.arange(-max_lag, max_lag + 1)
    cost = []
    for lag in lags:
        a = wt[max(0, -lag) : n - max(0, lag)]
        b = gyro_rps[max(0, lag) : n - max(0, -lag)]
        ok = np.all(np.isfinite(a), axis=1)
        cost.append(float(np.mean(np.sum((a[ok] - b[ok]) ** 2, axis=1))))
    c = np.array(cost)
    i = int(np.clip(np.argmin(c), 1, len(c) - 2))
    den = c[i - 1] - 2 * c[i] + c[i + 1]
    return float(lags[i] + (0.5 * (c[i - 1] - c[i + 1]) / den if den > 0 else 0.0))


def delayed_truth(q_true: np.ndarray, lag: float) -> np.ndarray:
    """The truth ``lag`` samples earlier at every row (slerp between rows; nan next to missing rows)."""
    from kickflip.dynamics.rotations import quat_conjugate, quat_from_rotvec, quat_multiply, quat_to_rotvec

    n = len(q_true)
    x = np.arange(n) - lag
    i0 = np.clip(np.floor(x).astype(int), 0, n - 2)
    f = (x - i0)[:, None]
    qa, qb = q_true[i0], q_true[i0 + 1].copy()
    qb[np.sum(qa * qb, axis=1) < 0] *= -1
    ok = np.all(np.isfinite(qa), axis=1) & np.all(np.isfinite(qb), axis=1) & (x >= 0) & (x <= n - 1)
    out = np.full((n, 4), np.nan)
    out[ok] = quat_multiply(
        qa[ok], quat_from_rotvec(f[ok] * quat_to_rotvec(quat_multiply(quat_conjugate(qa[ok]), qb[ok])))
    )
    return out


def _broad_cells(quats: dict, names: list[str], truth: np.ndarray, motion: np.ndarray) -> str:
    """Table cells: each filter's inclination error, RMS over the motion phases with valid truth."""
    valid = motion & np.all(np.isfinite(truth), axis=1)
    filled = np.where(np.isfinite(truth), truth, 1.0)
    cells = [
        "not installed" if quats[n] is None else f"{rms(inclination_error_deg(quats[n], filled)[valid]):.2f}"
        for n in names
    ]
    return " | ".join(cells) + " |"


def _broad(quick: bool, libs: dict[str, bool]) -> str:
    if not BROAD_DIR.is_dir():
        return f"BROAD trials: folder `{BROAD_DIR}` is absent; skipped."
    names = list(OWN) + list(LIBRARIES)
    header = "| trial | samples | " + " | ".join(_label(n) for n in names) + " |"
    sep = "|" + "---|" * (len(names) + 2)
    lines, aligned_lines, convention_lines, lag_notes = [], [], [], []
    # --quick: the fast-rotation trial only (the slow filterpy and ahrs loops take ~10 s per trial)
    trials = BROAD_TRIALS[1:2] if quick else BROAD_TRIALS
    for trial in trials:
        csv = BROAD_DIR / f"{trial}.csv"
        truth_csv = BROAD_DIR / f"{trial}.truth.csv"
        if not csv.exists() or not truth_csv.exists():
            lines.append(f"| {trial} | absent | " + " | ".join("-" for _ in names) + " |")
            continue
        rec = load_recording(csv)
        tr = np.genfromtxt(truth_csv, delimiter=",", names=True)
        q_true = np.stack([tr["qw"], tr["qx"], tr["qy"], tr["qz"]], axis=1)
        motion = tr["movement"] > 0
        rest = calibrate_rest(rec)
        # not a flip: no events, the accelerometer gate alone decides
        quats, _ = _run_all(rec, None, rest, None, libs, config=EkfConfig())
        omega = np.radians(rec.gyro_dps - rest.gyro_bias_dps)
        lag = truth_lag_samples(q_true, omega, rec.fs_hz)
        lag_notes.append(f"{trial.split('_')[0]}: {lag:.2f} samples ({1000 * lag / rec.fs_hz:.1f} ms)")
        label = f"| {trial.replace('_', ' ')} | {rec.n} | "
        lines.append(label + _broad_cells(quats, names, q_true, motion))
        aligned_lines.append(label + _broad_cells(quats, names, delayed_truth(q_true, lag), motion))
        # the libraries' sample convention for ours: each sample the mean rate over the interval
        # ending at it, i.e. the readings half a sample late (`[sensor] delay_ms` = T / 2)
        # (the rotation over half a sample depends on the gyro only: computed once for every filter)
        ahead = delay_rotations(rec.time_s, omega, 0.5 / rec.fs_hz)
        ours = {n: q if n not in OWN else quat_normalize(quat_multiply(q, ahead)) for n, q in quats.items()}
        convention_lines.append(label + _broad_cells(ours, names, q_true, motion))
    return (
        "BROAD trials (Laidig et al., Data 2021; real IMU at 285.7 Hz, optical truth): inclination error "
        "of `q_est (x) q_truth^-1` (heading ignored), RMS over the dataset's motion phases with valid "
        "tracking, deg. The EKF runs without flip events here (the |a| and rate gates alone); the "
        "default estimator is the EKF with `EkfConfig(smoother=True)` (`ekf-rts`)."
        + (" `--quick`: the fast-rotation trial only." if quick else "")
        + "\n\n"
        + "\n".join([header, sep, *lines])
        + "\n\nTime alignment. The gyro lags the optical truth: the lag minimising the difference between "
        "the truth's rate (quaternion differences over +-2 rows) and the gyro, found from the rates alone "
        "(no filter involved), is " + "; ".join(lag_notes) + ". At 935 deg/s one sample (3.5 ms) is "
        "3.3 deg, so on the fast trials this offset dominates the metric above, and it favours filters "
        "whose integration rule puts the estimate half a sample ahead (VQF turns by each new sample over "
        "the whole interval ending at it; ours, the trapezoid between samples, is exact for instantaneous "
        "samples, as the MPU6050 recorder makes them without a `delay_ms`). "
        "The same metric against the truth delayed by the measured "
        "lag (one number per trial, the same for every filter):\n\n"
        + "\n".join([header, sep, *aligned_lines])
        + "\n\nThe same sample convention for every filter. The libraries integrate each gyro sample over "
        "the whole interval ending at it (a sample is the mean rate of that interval), which puts their "
        "estimate half a sample ahead of a trapezoid between samples. Our filters told the same, i.e. "
        "with `[sensor] delay_ms` = half the sample interval (`sensing.filters.delay`; our columns only, "
        "the libraries' columns as in the first table), against the dataset's own truth:\n\n"
        + "\n".join([header, sep, *convention_lines])
    )


SENSITIVITY_FIELDS = (
    "acc_sigma_g",
    "deviation_gain",
    "lowpass_sigma_g",
    "inertial_lowpass_s",
    "gate_g",
    "gate_window_s",
    "gate_rate_dps",
    "bias_walk_dps_per_sqrt_s",
    "timing_sigma_s",
    "innovation_chi2",
)


def _sensitivity(quick: bool) -> str:
    """The default estimator on BROAD with each setting halved and doubled (the defaults were chosen
    with these trials in view: a result on a knife edge of one setting would be overfitted)."""
    if not BROAD_DIR.is_dir():
        return ""
    trials = BROAD_TRIALS[1:2] if quick else BROAD_TRIALS
    data = []
    for trial in trials:
        csv, truth_csv = BROAD_DIR / f"{trial}.csv", BROAD_DIR / f"{trial}.truth.csv"
        if not csv.exists() or not truth_csv.exists():
            continue
        rec = load_recording(csv)
        tr = np.genfromtxt(truth_csv, delimiter=",", names=True)
        q_true = np.stack([tr["qw"], tr["qx"], tr["qy"], tr["qz"]], axis=1)
        rest = calibrate_rest(rec)
        omega = np.radians(rec.gyro_dps - rest.gyro_bias_dps)
        lag = truth_lag_samples(q_true, omega, rec.fs_hz)
        truths = []
        for truth in (q_true, delayed_truth(q_true, lag)):
            valid = (tr["movement"] > 0) & np.all(np.isfinite(truth), axis=1)
            truths.append((np.where(np.isfinite(truth), truth, 1.0), valid))
        data.append((trial, rec, rest, truths))
    if not data:
        return ""

    def errors(cfg: EkfConfig) -> list[str]:
        out = []
        for _, rec, rest, truths in data:
            q = ekf_attitude(rec, rest, None, cfg).quat
            out.append(" / ".join(f"{rms(inclination_error_deg(q, t)[v]):.2f}" for t, v in truths))
        return out

    base = EkfConfig(smoother=True)
    lines = [
        "| setting | value | " + " | ".join(t.split("_")[0] for t, *_ in data) + " |",
        "|" + "---|" * (len(data) + 2),
        "| (defaults) | - | " + " | ".join(errors(base)) + " |",
    ]
    for field in SENSITIVITY_FIELDS:
        for k in (0.5, 2.0):
            value = getattr(base, field) * k
            row = errors(dataclasses.replace(base, **{field: value}))
            lines.append(f"| `{field}` x{k:g} | {value:g} | " + " | ".join(row) + " |")
    return (
        "Sensitivity of the default estimator (EKF + RTS smoother) on BROAD: each setting of `EkfConfig` "
        "halved and doubled, the others at their defaults (one parameter set for every trial; gyro noise "
        "and bias always come from the rest window). Cells: the dataset's metric / against the "
        "lag-aligned truth, deg.\n\n" + "\n".join(lines)
    )


# ----------------------------------------------------------------------------- throughput


def _throughput(quick: bool, libs: dict[str, bool]) -> str:
    n = 200_000 if quick else 1_000_000
    fs = 1000.0
    rng = np.random.default_rng(7)
    t = np.arange(n) / fs + rng.uniform(0, 2e-4, n)
    t[0] = 0.0
    # at rest, then tumbling at a few hundred deg/s: a long recording with every code path used
    moving = t > 1.0
    gyro = np.where(moving[:, None], 300 * np.sin(np.outer(t, [1.1, 0.7, 0.3])), 0.0) + rng.normal(
        0, 0.05, (n, 3)
    )
    acc = np.tile([0.0, 0.0, 1.0], (n, 1)) + rng.normal(0, 0.004, (n, 3))
    rec = Recording(t, acc, gyro, source="<throughput>")
    rest = calibrate_rest(rec)
    repeats = 3
    rates: dict[str, float] = {}
    for name, cfg in (("ekf", EkfConfig()), ("ekf+rts", EkfConfig(smoother=True))):
        runs = []
        ekf_attitude(rec, rest, None, cfg)  # compile once
        for _ in range(repeats):
            t0 = time.perf_counter()
            ekf_attitude(rec, rest, None, cfg)
            runs.append(time.perf_counter() - t0)
        rates[name] = n / float(np.median(runs))
    short = Recording(t[:20_000], acc[:20_000], gyro[:20_000], source="<throughput>")
    for name in ("complementary", "kalman", "gyro"):
        t0 = time.perf_counter()
        estimate(short, None, name, rest)
        rates[name] = short.n / (time.perf_counter() - t0)
    for name, (_, fn) in LIBRARIES.items():
        if libs[name]:
            t0 = time.perf_counter()
            fn(short, rest)
            rates[name] = short.n / (time.perf_counter() - t0)
    lines = ["| filter | samples/s | the default is ... times faster |", "|---|---|---|"]
    for name, r in rates.items():
        ratio = "1" if name == "ekf+rts" else f"{rates['ekf+rts'] / r:.1f}"
        lines.append(f"| {_label(name)} | {r:,.0f} | {ratio} |")
    for name, ok in libs.items():
        if not ok:
            lines.append(f"| {name} | not installed | - |")
    return (
        f"Throughput: the default (EKF + RTS smoother) and the forward EKF on {n:,} samples at 1 kHz "
        f"(median of {repeats} runs after one compile; preprocessing included), the others on 20,000 "
        f"samples. Requirement: at least 200,000 samples/s; measured {rates['ekf+rts']:,.0f} (forward "
        f"only {rates['ekf']:,.0f}).\n\n" + "\n".join(lines)
    )


def run(quick: bool) -> str:
    libs = _available()
    missing = [n for n, ok in libs.items() if not ok]
    note = (
        "Optional libraries not installed (reported as such): " + ", ".join(missing) + "."
        if missing
        else "Optional libraries installed: " + ", ".join(libs) + "."
    )
    parts = [
        note,
        _synthetic(quick, libs),
        _broad(quick, libs),
        _sensitivity(quick),
        _throughput(quick, libs),
    ]
    parts = [p for p in parts if p]
    return "\n\n".join(parts)


if __name__ == "__main__":
    import sys

    print(run("--quick" in sys.argv))

"""Hidden-effect cases: synthetic recordings with a known set of effects hidden in them.

`draw_case(seed, effects)` draws everything a lab flip varies (flick force,
point, duration and pulse shape, sample rate, gyro noise and bias) and the
hidden effects with their sizes, simulates the TRUE flip with the independent
SciPy simulator of `kickflip.testing.hidden_truth` (effect shapes that are not the
fitting model's), then records it through the MPU6050 model of
`kickflip.testing.recorder` (noise, bias, quantisation, clipping, millisecond
jitter, landing impact).  A `HiddenCase` carries the recording, the
experiment file a user would have written for it, and the right answer.

Sizes.  Every hidden effect is sized in *its own signature*: the change it
makes to the gyro readings over the fit window (flick start to landing) after
the part that the base model's force nuisances (force scale and a sub-sample
shift, spec section 2) can absorb has been projected out, as an RMS in units
of each sample's noise (the gyro's white noise combined with the millisecond
time stamp's uncertainty times the rate's slope).  The generator draws a target multiple in
``SIZE_RANGE_X_NOISE`` (3-10) and solves for the effect's amount (secant on
log amount), within datasheet-plausible bounds (`PLAUSIBLE`); a draw that
would need an implausible amount is redrawn with another flick.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from kickflip.dynamics.board import Board
from kickflip.dynamics.experiment import Experiment, Flick, Initial, Sensor
from kickflip.dynamics.rotations import euler_to_quat, quat_multiply, quat_to_matrix
from kickflip.testing.hidden_truth import (
    PULSE_SHAPES,
    SMOOTH_PULSE_SHAPES,
    TruthBoard,
    TruthEffects,
    TruthFlick,
    simulate_truth,
)

#: effects the generator can hide (baseline "rigid"; gyroscopic_coupling is in every rigid truth)
HIDEABLE: tuple[str, ...] = (
    "rebound",
    "table_contact",
    "air_drag",
    "toe_friction",
    "inertia",
    "gyro_scale",
    "gyro_misalignment",
    "force_lag",
)
#: an effect's size in its own signature, RMS in units of the gyro noise
SIZE_RANGE_X_NOISE = (3.0, 10.0)
#: (lower, upper) bound of each effect's amount: datasheet / physically plausible
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "rebound": (1e-5, 0.02),  # peak rebound torque, N m (flick torque is ~0.2 N m)
    "table_contact": (0.02, 1.6),  # fraction of the flick the table holds pitch (>1: after the flick)
    "air_drag": (1e-9, 2e-5),  # roll drag coefficient, N m (s/rad)^1.85; pitch/yaw 6-10x
    "toe_friction": (1e-3, 0.8),  # friction coefficient at the toe
    "inertia": (1e-4, 0.04),  # kg per point mass (two: trucks / electronics) on a 0.3 kg board
    "gyro_scale": (1e-4, 0.05),  # MPU6050 sensitivity tolerance +-3 % (up to 5 % with drift)
    "gyro_misalignment": (1e-4, np.radians(4.0)),  # rad, mounting error of the IMU board
    "force_lag": (0.0, 0.02),  # s beyond 1.5 sample periods (FSR/ADC pipeline delay)
}
#: standard deviation of a millis() time stamp (uniform within 1 ms), s
STAMP_SIGMA_S = 1e-3 / np.sqrt(12.0)
#: sample rates of Arduino + MPU6050 loggers, Hz
SAMPLE_RATES_HZ = (200.0, 250.0, 400.0)
#: the miniature board of the lab (seed paper Table 2)
LAB_BOARD = Board(length_m=0.30372, width_m=0.120, mass_kg=0.300)
#: rest before the flick and flight after it, s
REST_S = (0.22, 0.32)
FLIGHT_S = (0.36, 0.44)


@dataclass(frozen=True)
class SensorTruth:
    """The true sensor errors hidden in a case (gyro_scale, misalignment, force-record errors)."""

    gyro_scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: ZYX angles of the sensor axes relative to the board axes, rad (a full rotation matrix)
    misalignment_zyx_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the force record runs ahead of the IMU by this, s (candidate: force(t) = record(t - lag))
    force_lag_s: float = 0.0
    #: FSR calibration error: the record is this times the true force (a base-model nuisance)
    fsr_scale: float = 1.0


@dataclass(frozen=True)
class HiddenCase:
    """One synthetic recording and its right answer.

    ``effects``: the hidden effects (sorted); ``signature_x_noise``: each one's
    size in its own signature (RMS / noise); ``recording``/``experiment``: what
    the tool gets; the rest documents the draw.
    """

    seed: int
    effects: tuple[str, ...]
    signature_x_noise: dict[str, float]
    amounts: dict[str, float]
    flick: TruthFlick
    truth: TruthEffects
    sensor_truth: SensorTruth
    fs_hz: float
    gyro_noise_dps: tuple[float, float, float]
    gyro_bias_dps: tuple[float, float, float]
    experiment: Experiment
    recording: object = field(repr=False)
    landing_s: float = 0.0

    def describe(self) -> str:
        eff = ", ".join(f"{e} ({self.signature_x_noise[e]:.1f}x noise)" for e in self.effects) or "none"
        f = self.flick
        return (
            f"seed {self.seed}: hidden {eff}; flick {f.force_N:.1f} N {f.shape} "
            f"{1e3 * f.duration_s:.0f} ms at "
            f"({f.point_m[0]:.3f}, {f.point_m[1]:.3f}) m; {self.fs_hz:.0f} Hz, noise "
            f"{np.mean(self.gyro_noise_dps):.2f} deg/s"
        )


# --------------------------------------------------------------------------- the truth of a draw


@dataclass(frozen=True)
class _Draw:
    flick: TruthFlick
    fs_hz: float
    t_end_s: float
    noise_dps: np.ndarray
    bias_dps: np.ndarray
    shape_rng: dict  # per-effect secondary draws (decay, frequency, signs, directions)


def _apply(effect: str, amount: float, d: _Draw, truth: TruthEffects, sens: SensorTruth):
    """Truth and sensor parameters with ``effect`` at ``amount`` added."""
    s = d.shape_rng[effect]
    f = d.flick
    if effect == "rebound":
        truth = replace(
            truth,
            rebound_torque_Nm=s["sign"] * amount,
            rebound_decay_s=s["decay_s"],
            rebound_freq_hz=s["freq_hz"],
            rebound_phase_rad=s["phase_rad"],
            rebound_damping_power=s["damping_power"],
        )
    elif effect == "table_contact":
        truth = replace(truth, table_release_s=f.start_s + amount * f.duration_s)
    elif effect == "air_drag":
        truth = replace(truth, drag_c=tuple(amount * np.asarray(s["ratios"])))
    elif effect == "toe_friction":
        truth = replace(truth, friction_mu=s["sign"] * amount)
    elif effect == "inertia":
        truth = replace(truth, extra_mass_kg=amount, extra_mass_x_m=s["x_m"], extra_mass_z_m=s["z_m"])
    elif effect == "gyro_scale":
        sens = replace(sens, gyro_scale=tuple(amount * np.asarray(s["direction"])))
    elif effect == "gyro_misalignment":
        sens = replace(sens, misalignment_zyx_rad=tuple(amount * np.asarray(s["direction"])))
    elif effect == "force_lag":
        period = 1.0 / d.fs_hz
        sens = replace(sens, force_lag_s=s["sign"] * (1.5 * period + amount))
    else:
        raise ValueError(f"unknown hideable effect {effect!r}")
    return truth, sens


def _misalignment_quat(zyx: Sequence[float]) -> np.ndarray:
    """Sensor-to-body rotation (a full ZYX rotation, not a small-angle vector)."""
    return euler_to_quat(zyx[2], zyx[1], zyx[0])


def _readings(sol, sens: SensorTruth) -> np.ndarray:
    """Noise-free gyro readings (rad/s, sensor axes) of a truth: misalignment, then scale."""
    rm = quat_to_matrix(_misalignment_quat(sens.misalignment_zyx_rad))
    w = sol.omega_rps @ rm  # = (R_m^T w) per row
    return w * (1.0 + np.asarray(sens.gyro_scale))[None, :]


def _simulate(d: _Draw, truth: TruthEffects, times: np.ndarray, flick: TruthFlick | None = None):
    board = TruthBoard(LAB_BOARD.length_m, LAB_BOARD.width_m, LAB_BOARD.mass_kg, truth)
    return simulate_truth(board, flick or d.flick, times)


class _Signature:
    """Signature of an effect: readings change minus its projection on the nuisance sensitivities."""

    def __init__(self, d: _Draw) -> None:
        self.d = d
        period = 1.0 / d.fs_hz
        self.times = np.arange(0.0, d.t_end_s, period)
        self.window = self.times >= d.flick.start_s - 0.5 * period
        null = _simulate(d, TruthEffects(), self.times)
        self.null = _readings(null, SensorTruth())
        f = d.flick
        scaled = _simulate(d, TruthEffects(), self.times, replace(f, force_N=1.01 * f.force_N))
        shifted = _simulate(d, TruthEffects(), self.times, replace(f, start_s=f.start_s + 0.25 * period))
        cols = [
            (_readings(scaled, SensorTruth()) - self.null)[self.window],
            (_readings(shifted, SensorTruth()) - self.null)[self.window],
        ]
        # the per-sample noise of a logged rate: the gyro's white noise and the millis() time stamp
        # (uniform within 1 ms: std 1 ms/sqrt(12)) times the rate's slope
        slope = np.gradient(self.null, self.times, axis=0)[self.window]
        self.sigma = np.sqrt(np.radians(d.noise_dps)[None, :] ** 2 + (STAMP_SIGMA_S * slope) ** 2)
        self.basis = np.stack([(c / self.sigma).ravel() for c in cols], axis=1)

    def of(self, readings: np.ndarray, lag_s: float = 0.0) -> float:
        diff = ((readings - self.null)[self.window] / self.sigma).ravel()
        coef, *_ = np.linalg.lstsq(self.basis, diff, rcond=None)
        return float(np.sqrt(np.mean((diff - self.basis @ coef) ** 2)))

    def effect(self, effect: str, amount: float) -> float:
        truth, sens = _apply(effect, amount, self.d, TruthEffects(), SensorTruth())
        if effect == "force_lag":
            # the IMU sees the same flight; the fit, driven by the lagged record, sees it shifted:
            # the signature is the flight shifted by the lag (beyond the nuisance's sub-sample shift)
            f = replace(self.d.flick, start_s=self.d.flick.start_s - sens.force_lag_s)
            sol = _simulate(self.d, truth, self.times, f)
            return self.of(_readings(sol, sens))
        sol = _simulate(self.d, truth, self.times)
        return self.of(_readings(sol, sens))


def _solve_amount(
    sig: _Signature, effect: str, target: float, size_range: tuple[float, float] = SIZE_RANGE_X_NOISE
) -> tuple[float, float] | None:
    """Amount giving ``target`` x noise (secant on log-log), or None if implausible."""
    lo, hi = PLAUSIBLE[effect]
    if effect == "force_lag":
        # a lag beyond one sample period moves the whole flick by several ms: its signature at the
        # smallest such lag already exceeds 10x the noise, so it is drawn, not sized
        a = float(sig.rng_amount)
        return a, sig.effect(effect, a)
    a = {
        "rebound": 2e-3,
        "table_contact": 0.5,
        "air_drag": 2e-6,
        "toe_friction": 0.1,
        "inertia": 0.01,
        "gyro_scale": 0.02,
        "gyro_misalignment": 0.02,
        "force_lag": 0.003,
    }[effect]
    s = sig.effect(effect, a)
    for _ in range(6):
        if s <= 0:
            return None
        if abs(np.log(s / target)) < 0.05:
            break
        if effect == "table_contact":
            a_new = a * (target / s) ** 0.5
        else:
            a_new = a * target / s
        a = float(np.clip(a_new, lo, hi))
        s = sig.effect(effect, a)
        if a in (lo, hi) and abs(np.log(s / target)) > 0.05:
            break
    if not (size_range[0] * 0.9 <= s <= size_range[1] * 1.1):
        return None
    return a, s


def _rebound_form(form_rng: np.random.Generator, ringing: bool) -> dict[str, float]:
    """The rebound's shape draws beyond ``sign``/``decay_s``/``freq_hz`` (a generator of their own,
    so the draws of every other quantity of a case stay those of earlier versions): the damping
    law's power and, for a ringing deck, its frequency, decay (1-4 cycles per decay time) and phase."""
    power = float(form_rng.uniform(*RINGING_DAMPING_POWER)) if ringing else float(form_rng.uniform(0.8, 1.25))
    if not ringing:
        return {"damping_power": power, "phase_rad": 0.0}
    freq = float(form_rng.uniform(*RINGING_FREQ_HZ))
    cycles = float(form_rng.uniform(*RINGING_CYCLES))
    phase = float(form_rng.uniform(-0.5 * np.pi, 0.5 * np.pi))
    return {"damping_power": power, "phase_rad": phase, "freq_hz": freq, "decay_s": cycles / freq}


def _draw(
    rng: np.random.Generator,
    flight_s: tuple[float, float] = FLIGHT_S,
    form_rng: np.random.Generator | None = None,
    ringing: bool = False,
    shapes: Sequence[str] = PULSE_SHAPES,
) -> _Draw:
    shape = shapes[int(rng.integers(len(shapes)))]
    start = float(rng.uniform(*REST_S))
    duration = float(rng.uniform(0.022, 0.045))
    flick = TruthFlick(
        force_N=float(rng.uniform(2.5, 7.5)),
        point_m=(float(rng.uniform(0.07, 0.11)), float(rng.uniform(0.03, 0.055)), 0.0),
        start_s=start,
        duration_s=duration,
        shape=shape,
    )
    fs = float(SAMPLE_RATES_HZ[int(rng.integers(len(SAMPLE_RATES_HZ)))])
    t_end = start + duration + float(rng.uniform(*flight_s))
    noise = np.full(3, rng.uniform(0.1, 0.35))  # the recorder's white noise is the same on every axis
    bias = rng.uniform(-3.0, 3.0, 3)

    def unit3(positive: bool = False) -> tuple[float, float, float]:
        v = rng.normal(size=3)
        v = np.abs(v) if positive else v
        return tuple(v / np.max(np.abs(v)))

    shape_rng = {
        "rebound": {
            "sign": float(rng.choice([-1.0, 1.0])),
            # a heavily damped ring of the deck (2 pi f decay < 1.2): the torque keeps its sign over
            # about one decay time, then swings back weakly - not the candidate's plain exponential
            "decay_s": float(rng.uniform(0.02, 0.06)),
            "freq_hz": float(rng.uniform(1.5, 3.0)),
        },
        "table_contact": {},
        "air_drag": {"ratios": (1.0, float(rng.uniform(6, 10)), float(rng.uniform(6, 10)))},
        "toe_friction": {"sign": float(rng.choice([-1.0, 1.0]))},
        "inertia": {"x_m": float(rng.uniform(0.05, 0.1)), "z_m": float(rng.uniform(0.01, 0.03))},
        "gyro_scale": {"direction": unit3()},
        "gyro_misalignment": {"direction": unit3()},
        "force_lag": {"sign": float(rng.choice([-1.0, 1.0]))},
    }
    form_rng = form_rng if form_rng is not None else np.random.default_rng(0)
    shape_rng["rebound"].update(_rebound_form(form_rng, ringing))
    return _Draw(flick, fs, t_end, noise, bias, shape_rng)


#: variants of a case (see `draw_case`): confounded on purpose, a ringing deck, a late table release
VARIANTS = ("roll_drag", "ringing_rebound", "late_release")
#: the ringing deck of ``variant="ringing_rebound"``: frequency (Hz), cycles per decay time and the
#: power of its stretched-exponential damping law
RINGING_FREQ_HZ = (12.0, 50.0)
RINGING_CYCLES = (1.0, 4.0)
RINGING_DAMPING_POWER = (0.7, 1.4)
#: the late table release: the board leaves the table this long after the flick ends, s
LATE_RELEASE_S = (0.010, 0.050)
#: pulse families of `draw_case`: the default shapes, or only those with a smooth onset
PULSES: dict[str, tuple[str, ...]] = {"any": PULSE_SHAPES, "smooth": SMOOTH_PULSE_SHAPES}
#: the free flight of the confounded variant: a low flick that lands early, s
SHORT_FLIGHT_S = (0.10, 0.14)


def draw_case(
    seed: int,
    effects: Sequence[str] | None = None,
    n_effects: int | None = None,
    record: bool = True,
    max_tries: int = 20,
    variant: str | None = None,
    size_x_noise: tuple[float, float] | None = None,
    pulse: str = "any",
) -> HiddenCase:
    """A reproducible case: ``effects`` hidden (``()`` for a null recording), or drawn
    at random (``n_effects`` of them, default 0-2) when ``effects`` is None.

    ``variant="roll_drag"``: the air drag acts on the roll axis only (a deck spinning about its
    long axis, pitch and yaw drag negligible) and the flip lands early (`SHORT_FLIGHT_S`): the
    drag's signature is then a short, nearly constant roll deceleration that a slowly decaying
    rebound torque reproduces as well, so the right answer is "not identifiable from this
    recording" (rebound or air drag), not either one.
    ``variant="ringing_rebound"``: the rebound (when hidden) is a ringing deck, a damped
    oscillation of `RINGING_FREQ_HZ` lasting `RINGING_CYCLES` cycles per decay time, with a
    stretched-exponential damping law and a random phase at the flick end.
    ``variant="late_release"`` (needs table_contact): the table edge holds the pitch through the
    flick and releases the board `LATE_RELEASE_S` after the flick ends (drawn, not sized).
    ``size_x_noise`` overrides `SIZE_RANGE_X_NOISE` for the draw of the sizes.
    ``pulse="smooth"`` draws the flick pulse from `SMOOTH_PULSE_SHAPES` (a smooth onset) instead
    of `PULSE_SHAPES`."""
    if variant is not None and variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
    size_range = SIZE_RANGE_X_NOISE if size_x_noise is None else size_x_noise
    rng = np.random.default_rng(seed)
    if effects is None:
        k = int(rng.choice([0, 1, 1, 1, 2])) if n_effects is None else int(n_effects)
        effects = tuple(rng.choice(HIDEABLE, size=k, replace=False))
    effects = tuple(sorted(str(e) for e in effects))
    for e in effects:
        if e not in HIDEABLE:
            raise ValueError(f"cannot hide {e!r}; choose from {', '.join(HIDEABLE)}")
    if variant == "late_release" and "table_contact" not in effects:
        raise ValueError("variant 'late_release' needs table_contact among the hidden effects")
    form_rng = np.random.default_rng([seed, 1616])
    for _ in range(max_tries):
        d = _draw(
            rng,
            SHORT_FLIGHT_S if variant == "roll_drag" else FLIGHT_S,
            form_rng,
            variant == "ringing_rebound",
            PULSES[pulse],
        )
        if variant == "roll_drag":
            d.shape_rng["air_drag"]["ratios"] = (1.0, 0.0, 0.0)
        truth, sens = TruthEffects(), SensorTruth(fsr_scale=float(rng.uniform(0.9, 1.1)))
        amounts: dict[str, float] = {}
        sizes: dict[str, float] = {}
        if effects:
            sig = _Signature(d)
            sig.rng_amount = float(rng.uniform(0.0, 1.0 / d.fs_hz))
            ok = True
            for e in effects:
                target = float(rng.uniform(*size_range))
                if variant == "late_release" and e == "table_contact":
                    f = d.flick
                    late = 1.0 + float(rng.uniform(*LATE_RELEASE_S)) / f.duration_s
                    solved = late, sig.effect(e, late)
                else:
                    solved = _solve_amount(sig, e, target, size_range)
                if solved is None:
                    ok = False
                    break
                amounts[e], sizes[e] = solved
                truth, sens = _apply(e, amounts[e], d, truth, sens)
            if not ok:
                continue
        return _finish(seed, effects, amounts, sizes, d, truth, sens, rng, record)
    raise RuntimeError(f"seed {seed}: no plausible draw of {effects} in {max_tries} tries")


def _finish(seed, effects, amounts, sizes, d: _Draw, truth, sens, rng, record: bool) -> HiddenCase:
    f = d.flick
    exp = Experiment(
        board=LAB_BOARD,
        flick=Flick(
            point_m=f.point_m,
            direction=f.direction,
            force_N=f.force_N,
            start_s=f.start_s,
            duration_s=f.duration_s,
        ),
        sensor=Sensor(),
        initial=Initial(),
        source=f"<hidden case {seed}>",
    )
    rec = _record(d, truth, sens, rng, seed) if record else None
    return HiddenCase(
        seed=seed,
        effects=effects,
        signature_x_noise=sizes,
        amounts=amounts,
        flick=f,
        truth=truth,
        sensor_truth=sens,
        fs_hz=d.fs_hz,
        gyro_noise_dps=tuple(float(v) for v in d.noise_dps),
        gyro_bias_dps=tuple(float(v) for v in d.bias_dps),
        experiment=exp,
        recording=rec,
        landing_s=d.t_end_s,
    )


#: truth sampling for the recorder (it samples the truth at its own jittered instants), Hz
TRUTH_RATE_HZ = 4000.0


def _record(d: _Draw, truth: TruthEffects, sens: SensorTruth, rng: np.random.Generator, seed: int):
    from kickflip.testing.recorder import LandingImpact, RecorderConfig, TruthTrajectory, record

    times = np.arange(0.0, d.t_end_s, 1.0 / TRUTH_RATE_HZ)
    sol = _simulate(d, truth, times)
    # sensor frame: the sensor axes are the body axes rotated by the misalignment (full rotation)
    qm = _misalignment_quat(sens.misalignment_zyx_rad)
    rm = quat_to_matrix(qm)
    quat = quat_multiply(sol.quat, np.broadcast_to(qm, sol.quat.shape))
    omega = sol.omega_rps @ rm
    omega_dot = sol.omega_dot_rps2 @ rm
    # the force record: FSR calibration error, a first-order lag of the sensor (1 ms) and the clock lag
    f_true = sol.force_N
    tau = 1e-3
    alpha = (1.0 / TRUTH_RATE_HZ) / (tau + 1.0 / TRUTH_RATE_HZ)
    f_filt = np.empty_like(f_true)
    acc = 0.0
    for k, v in enumerate(f_true):
        acc += alpha * (v - acc)
        f_filt[k] = acc
    f_rec = sens.fsr_scale * np.interp(times + sens.force_lag_s, times, f_filt, left=0.0, right=0.0)
    tr = TruthTrajectory(
        time_s=times,
        quat=quat,
        omega_rps=omega,
        omega_dot_rps2=omega_dot,
        # resting on the table until the flick: no kinematic acceleration (recorder convention)
        acc_world_mps2=np.where((times < d.flick.start_s)[:, None], 0.0, sol.acc_world_mps2),
        force_N=f_rec,
    )
    cfg = RecorderConfig(
        fs_hz=d.fs_hz,
        gyro_noise_dps=float(d.noise_dps[0]),
        gyro_bias_dps=tuple(float(v) for v in d.bias_dps),
        gyro_scale=tuple(float(v) for v in sens.gyro_scale),
        rest_s=0.0,  # the truth starts with its own rest
        landing=LandingImpact(),
    )
    return record(tr, cfg, rng, source=f"<hidden case {seed}>")


def another_flick(
    case: HiddenCase,
    seed: int,
    flick: TruthFlick | None = None,
    flight_s: tuple[float, float] = FLIGHT_S,
    record: bool = True,
) -> HiddenCase:
    """Another recording of the board and sensor of ``case``: the same hidden effects with the
    same amounts and shapes (rebound ring, drag ratios, sensor errors), the same logger (sample
    rate and gyro noise), a new gyro bias, FSR calibration, noise draw and flick (drawn from
    ``seed``, or ``flick``), its free flight drawn from ``flight_s``.  The table release keeps its
    fraction of the flick and the force lag its excess over 1.5 sample periods (`_apply`); the
    sizes in ``signature_x_noise`` are those of the new flick."""
    rng = np.random.default_rng(seed)
    d = _draw(rng, flight_s)
    if flick is not None:
        d = replace(d, flick=flick, t_end_s=flick.end_s + float(rng.uniform(*flight_s)))
    d = replace(d, fs_hz=case.fs_hz, noise_dps=np.asarray(case.gyro_noise_dps, float))
    truth = case.truth
    sens = replace(case.sensor_truth, fsr_scale=float(rng.uniform(0.9, 1.1)))
    f = d.flick
    if "table_contact" in case.effects:
        truth = replace(truth, table_release_s=f.start_s + case.amounts["table_contact"] * f.duration_s)
    if "force_lag" in case.effects:
        sign = float(np.sign(case.sensor_truth.force_lag_s)) or 1.0
        sens = replace(sens, force_lag_s=sign * (1.5 / d.fs_hz + case.amounts["force_lag"]))
    sizes: dict[str, float] = {}
    if case.effects:
        sig = _Signature(d)
        for e in case.effects:
            t_e, s_e = _apply_from(e, truth, sens)
            # the force lag: the fit, driven by the lagged record, sees the flight shifted (`_Signature`)
            lagged = replace(f, start_s=f.start_s - s_e.force_lag_s)
            sizes[e] = sig.of(_readings(_simulate(d, t_e, sig.times, lagged), s_e))
    return _finish(seed, case.effects, dict(case.amounts), sizes, d, truth, sens, rng, record)


def _apply_from(effect: str, truth: TruthEffects, sens: SensorTruth):
    """The truth and sensor errors of ``effect`` alone, taken from the full ``truth``/``sens`` of a
    case (for the size of one effect in its own signature)."""
    fields = {
        "rebound": ("rebound_torque_Nm", "rebound_decay_s", "rebound_freq_hz"),
        "table_contact": ("table_release_s",),
        "air_drag": ("drag_c",),
        "toe_friction": ("friction_mu",),
        "inertia": ("extra_mass_kg", "extra_mass_x_m", "extra_mass_z_m"),
    }
    sensor_fields = {
        "gyro_scale": ("gyro_scale",),
        "gyro_misalignment": ("misalignment_zyx_rad",),
        "force_lag": ("force_lag_s",),
    }
    alone_t = replace(TruthEffects(), **{k: getattr(truth, k) for k in fields.get(effect, ())})
    alone_s = replace(SensorTruth(), **{k: getattr(sens, k) for k in sensor_fields.get(effect, ())})
    return alone_t, alone_s

"""What the fit needs from one recording: the window, the measured rates and their weights.

`prepare` turns a `sensing.recording.Recording` (with its rest calibration and
events) into `FitData`: the samples of the fit window (flick start to just
before the landing impact, saturated samples dropped), the gyro rates with
the rest bias removed, per-sample standard deviations and the force model.

Weights.  The gyro noise ``sigma`` is measured at rest.  The sample *times*
are uncertain too: an Arduino logs ``millis()``, so a time stamp is only
known to within 1 ms (standard deviation 1 ms / sqrt(12)), and during the
flick the roll rate changes by tens of deg/s per millisecond.  The weight of
each sample therefore uses the effective variance
``sigma_k^2 = sigma^2 + (sigma_t * d(rate)/dt)^2`` (errors in the time axis
propagated through the slope of the measured rates), with ``sigma_t`` zero
when the time stamps are not on a millisecond grid.

Sensor delay.  With ``[sensor] delay_ms`` the gyro sample logged at ``t``
shows the board at ``t - delay`` (the MPU6050's low-pass filter): the model is
compared with it there.  The force record (the FSR, read directly by the
logger) keeps its logged times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment
from kickflip.planner.fit.force import ForceModel, pulse_force_model, record_force_model

#: integration starts this long before the fit window (covers a negative force lag), s
LEAD_S = 0.05
#: smallest gyro standard deviation used as weight: the MPU6050's quantisation (1/16.4 deg/s)/sqrt(12)
MIN_SIGMA_DPS = (1 / 16.4) / np.sqrt(12.0)
#: the sample just before a detected landing is left out of a fit window longer than this (samples)
LANDING_GUARD_MIN = 8


@dataclass(frozen=True)
class FitData:
    """Samples and weights of one recording's fit.

    ``node_time_s`` (M+1,): sample times from the integration start (at rest)
    to the end of the fit window; ``residual_nodes`` (K,): indices into the
    nodes whose gyro readings enter the fit; ``measured_rps`` (K, 3): bias-free
    rates in rad/s (sensor axes); ``sigma_rps`` (K, 3) their standard
    deviations; ``noise_dps`` (3,) the rest noise; ``timing_sigma_s`` the
    time-stamp uncertainty used in the weights.
    """

    node_time_s: np.ndarray
    node_rates_rps: np.ndarray
    residual_nodes: np.ndarray
    measured_rps: np.ndarray
    sigma_rps: np.ndarray
    noise_dps: np.ndarray
    timing_sigma_s: float
    force: ForceModel
    period_s: float

    @property
    def time_s(self) -> np.ndarray:
        return self.node_time_s[self.residual_nodes]

    @property
    def n_samples(self) -> int:
        return len(self.residual_nodes)


def _on_millisecond_grid(t: np.ndarray) -> bool:
    ms = t * 1e3
    return bool(np.all(np.abs(ms - np.round(ms)) < 1e-6))


def prepare(rec, exp: Experiment, rest, events, timing_sigma_s: float | None = None) -> FitData:
    """The fit data of a recording (``rest``/``events`` from `sensing.rest`/`sensing.events`)."""
    t = np.asarray(rec.time_s, float)
    gyro = np.asarray(rec.gyro_dps, float) - np.asarray(rest.gyro_bias_dps, float)[None, :]
    i_fit0, i_fit1 = int(events.fit_start_index), int(events.fit_end_index)
    if not 0 <= i_fit0 < i_fit1 <= len(t) or i_fit1 - i_fit0 < 5:
        raise InputError(f"{rec.source}: fit window [{i_fit0}, {i_fit1}) too short to fit")
    if getattr(events, "landing_s", None) is not None and i_fit1 - i_fit0 > LANDING_GUARD_MIN:
        # the impact began between the last sample before the detected landing and it: its first
        # fraction of a millisecond (below the detector's thresholds) may already be in that sample
        i_fit1 -= 1
    i_a = int(np.searchsorted(t, t[i_fit0] - LEAD_S))
    i_a = max(0, min(i_a, i_fit0))
    nodes = np.arange(i_a, i_fit1)
    node_t = t[nodes] - exp.sensor.delay_ms * 1e-3
    period = float(np.median(np.diff(t)))
    noise = np.maximum(np.asarray(rest.gyro_noise_dps, float), MIN_SIGMA_DPS)
    if timing_sigma_s is None:
        timing_sigma_s = 1e-3 / np.sqrt(12.0) if _on_millisecond_grid(t) else 0.0
    # slope within the window only (the landing impact right after it must not widen the weights)
    slope = np.zeros_like(gyro)
    slope[i_a:i_fit1] = np.gradient(gyro[i_a:i_fit1], t[i_a:i_fit1], axis=0)
    sigma = np.sqrt(noise[None, :] ** 2 + (timing_sigma_s * slope) ** 2)
    sat = np.asarray(getattr(rec, "gyro_saturated", np.zeros_like(gyro, bool)), bool)
    keep = np.arange(i_fit0, i_fit1)
    keep = keep[~sat[keep].any(axis=1)]
    if len(keep) < 5:
        raise InputError(f"{rec.source}: fewer than 5 unsaturated gyro samples in the fit window")
    if rec.force_N is not None and np.nanmax(np.asarray(rec.force_N, float)) > 0:
        force = record_force_model(t, np.nan_to_num(np.asarray(rec.force_N, float)))
    else:
        f = exp.flick
        start = float(events.flick_start_s) if events is not None else f.start_s
        end = getattr(events, "flick_end_s", None)
        dur = float(end) - start if end is not None and float(end) > start else f.duration_s
        if "start_s" in exp.flick_keys and "duration_s" in exp.flick_keys and events is None:
            start, dur = f.start_s, f.duration_s
        force = pulse_force_model(f.force_N, start, dur)
    return FitData(
        node_time_s=node_t,
        node_rates_rps=np.radians(gyro[nodes]),
        residual_nodes=keep - i_a,
        measured_rps=np.radians(gyro[keep]),
        sigma_rps=np.radians(sigma[keep]),
        noise_dps=noise,
        timing_sigma_s=float(timing_sigma_s),
        force=force,
        period_s=period,
    )

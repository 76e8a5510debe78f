"""Seeded synthetic recordings with known effects, for testing and benchmarking the fit.

The truth is the fitting model itself (`kickflip.testing.recorder.truth_from_model`,
with a half-sine flick force, not the fit's piecewise-linear record), recorded
through the MPU6050/Arduino model of `kickflip.testing.recorder` (white noise, bias,
int16 quantisation, millisecond time stamps with jitter, FSR resolution,
landing impact).  So a fit of the right effects should find the drawn values
within its standard errors, and its residual should reach the noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.experiment import Experiment, default_experiment
from kickflip.dynamics.simulate import theta_for


@dataclass(frozen=True)
class SyntheticCase:
    """A recording, the experiment file a user would write for it, and the true effect values."""

    recording: object
    experiment: Experiment
    effects: tuple[str, ...]
    truth: dict[str, float]
    force_N: float
    duration_s: float


def draw_values(effects: Sequence[str], rng: np.random.Generator, flick_end_s: float) -> dict[str, float]:
    """Effect sizes like the lab board's (rebound a few mN m decaying over tens of ms, release
    shortly after the flick ends, ...)."""
    v: dict[str, float] = {}
    for e in effects:
        if e == "rebound":
            v["rebound.torque_Nm"] = float(rng.uniform(-0.015, -0.005))
            v["rebound.decay_s"] = float(rng.uniform(0.03, 0.09))
        elif e == "table_contact":
            v["table_contact.release_s"] = float(flick_end_s + rng.uniform(0.003, 0.02))
        elif e == "air_drag":
            v["air_drag.cx_Nms2"] = float(rng.uniform(1e-6, 4e-6))
            v["air_drag.cy_Nms2"] = float(rng.uniform(1e-5, 5e-5))
            v["air_drag.cz_Nms2"] = float(rng.uniform(1e-5, 5e-5))
        elif e == "gyro_scale":
            for k in ("kx", "ky", "kz"):
                v[f"gyro_scale.{k}"] = float(rng.uniform(-0.03, 0.03))
        elif e == "inertia":
            v["inertia.scale_x"] = float(rng.uniform(1.1, 1.4))
        elif e == "toe_friction":
            v["toe_friction.mu"] = float(rng.uniform(0.1, 0.4))
        else:
            raise ValueError(f"no synthetic draw for effect {e!r}")
    return v


def synthetic_case(
    seed: int,
    effects: Sequence[str] = ("rebound", "table_contact"),
    noise_dps: float = 0.3,
    fs_hz: float = 200.0,
    model: str = "rigid",
    values: dict[str, float] | None = None,
    **recorder: object,
) -> SyntheticCase:
    """One seeded flip of the paper's board with the given effects hidden in it
    (``recorder``: `kickflip.testing.recorder.RecorderConfig` fields to change)."""
    from kickflip.testing.recorder import RecorderConfig, record, truth_from_model

    rng = np.random.default_rng(seed)
    force = float(rng.uniform(3.5, 6.0))
    dur = float(rng.uniform(0.025, 0.04))
    start = 0.02
    exp0 = default_experiment()
    exp = exp0.with_flick(force_N=force, start_s=start, duration_s=dur)
    truth_values = dict(values) if values is not None else draw_values(effects, rng, start + dur)
    theta = theta_for(exp, effects, truth_values, model)

    def force_fn(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        on = (t >= start) & (t < start + dur)
        return np.where(on, force * np.sin(np.pi * (t - start) / dur), 0.0)

    truth = truth_from_model(
        exp, model, theta=theta, force=(force_fn, [start, start + dur]), t_end_s=start + 0.42, fs_hz=2000.0
    )
    cfg = RecorderConfig(fs_hz=fs_hz, gyro_noise_dps=noise_dps, **recorder)
    rec = record(truth, cfg, rng, source=f"<synthetic seed {seed}: {', '.join(effects) or 'base'}>")
    # the recorder prepends its rest: the true effect times move with it
    shifted = {
        k: (val + cfg.rest_s if k == "table_contact.release_s" else val) for k, val in truth_values.items()
    }
    return SyntheticCase(rec, exp, tuple(effects), shifted, force, dur)

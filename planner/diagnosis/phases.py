"""Where and how a fitted model misses: residual RMS per axis and per phase of the flip.

Phases (recording clock, from `sensing.events.Events`): ``flick`` from the
flick start to its end (the toe on the deck), ``contact`` from the flick end
until the board leaves every contact (the first sample after the toe, or the
fitted release from the table edge when ``table_contact`` is a cause),
``free_flight`` from there to the landing (excluded by the fit window).
Every figure is in deg/s and in multiples of the gyro noise measured at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PHASES = ("flick", "contact", "free_flight")
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class PhaseMisfit:
    """Residual (model - measured) RMS, deg/s: ``rms_dps[phase][axis]``; ``x_noise`` the same
    divided by the rest noise of the axis; ``mean_dps`` the mean residual (a bias: how it misses);
    ``n`` samples per phase."""

    rms_dps: dict[str, dict[str, float]]
    x_noise: dict[str, dict[str, float]]
    mean_dps: dict[str, dict[str, float]]
    n: dict[str, int]

    def worst(self) -> tuple[str, str, float]:
        """(phase, axis, x_noise) of the largest misfit."""
        best = ("", "", 0.0)
        for ph, row in self.x_noise.items():
            for ax, v in row.items():
                if np.isfinite(v) and v > best[2]:
                    best = (ph, ax, v)
        return best

    def to_json(self) -> dict:
        return {"rms_dps": self.rms_dps, "x_noise": self.x_noise, "mean_dps": self.mean_dps, "n": self.n}


def phase_masks(time_s: np.ndarray, flick_start_s: float, flick_end_s: float, flight_start_s: float):
    """Boolean masks of the samples in each phase."""
    t = np.asarray(time_s, float)
    flight = max(flight_start_s, flick_end_s)
    return {
        "flick": (t >= flick_start_s - 1e-9) & (t <= flick_end_s + 1e-9),
        "contact": (t > flick_end_s + 1e-9) & (t < flight - 1e-9),
        "free_flight": t >= max(flight - 1e-9, flick_end_s + 1e-9),
    }


def phase_misfit(
    time_s: np.ndarray,
    residual_dps: np.ndarray,
    noise_dps: np.ndarray,
    flick_start_s: float,
    flick_end_s: float,
    flight_start_s: float,
) -> PhaseMisfit:
    """Per-phase, per-axis residual statistics of ``residual_dps`` (K, 3)."""
    res = np.asarray(residual_dps, float)
    noise = np.asarray(noise_dps, float)
    masks = phase_masks(time_s, flick_start_s, flick_end_s, flight_start_s)
    rms, xn, mean, n = {}, {}, {}, {}
    for ph in PHASES:
        m = masks[ph]
        n[ph] = int(m.sum())
        if n[ph] == 0:
            rms[ph] = {a: float("nan") for a in AXES}
            xn[ph] = {a: float("nan") for a in AXES}
            mean[ph] = {a: float("nan") for a in AXES}
            continue
        r = np.sqrt(np.mean(res[m] ** 2, axis=0))
        rms[ph] = {a: float(v) for a, v in zip(AXES, r, strict=True)}
        xn[ph] = {a: float(v / s) for a, v, s in zip(AXES, r, noise, strict=True)}
        mean[ph] = {a: float(v) for a, v in zip(AXES, res[m].mean(axis=0), strict=True)}
    return PhaseMisfit(rms, xn, mean, n)

"""Figure of a calibration fit: measured, base-model and fitted gyro rates, and residuals, per axis."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from kickflip.planner.fit.result import FitResult

_AXES = ("x (roll)", "y (pitch)", "z (yaw)")


def fit_figure(r: FitResult, title: str | None = None):
    """Top row: rates (deg/s) per axis; bottom row: residuals (fit and base model) with the noise band."""
    fig, ax = plt.subplots(2, 3, figsize=(15, 7), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    t_s = r.time_s
    label = ", ".join(r.effects) or "base model"
    # with no effects the fit is the base model: one line and one residual, not the same one twice
    with_base = bool(r.effects)
    for k in range(3):
        a = ax[0, k]
        a.plot(t_s, r.measured_dps[:, k], ".", color="k", ms=4, label="measured")
        if with_base:
            a.plot(t_s, r.base_dps[:, k], "-", color="tab:orange", lw=1.3, label="base model (fitted)")
        a.plot(t_s, r.fitted_dps[:, k], "-", color="tab:blue", lw=1.6, label=f"fitted: {label}")
        a.set_title(f"gyro {_AXES[k]}")
        a.set_ylabel("rate (deg/s)")
        a.grid(alpha=0.3)
        b = ax[1, k]
        res_fit = r.fitted_dps[:, k] - r.measured_dps[:, k]
        res_base = r.base_dps[:, k] - r.measured_dps[:, k]
        noise = r.noise_dps[k]
        band = 3 * (r.sigma_dps[:, k] if r.sigma_dps is not None else np.full(len(t_s), noise))
        b.fill_between(t_s, -band, band, color="0.85", step="mid", label="+-3 sigma (noise + time stamp)")
        b.plot(
            t_s, res_fit, ".-", color="tab:blue", ms=3, lw=0.8, label=f"fit rms {r.rms_per_axis_dps[k]:.2f}"
        )
        # the base residual is usually far larger: show it on its own scale only if it fits the panel
        span = max(np.max(np.abs(res_fit)) * 1.3, 6 * noise)
        span = min(span, max(np.max(band), np.max(np.abs(res_fit))) * 1.1)
        if with_base and np.max(np.abs(res_base)) <= 5 * span:
            b.plot(t_s, res_base, "-", color="tab:orange", lw=0.8, alpha=0.7, label="base model")
            span = max(span, np.max(np.abs(res_base)) * 1.1)
        b.set_ylim(-span, span)
        b.set_xlabel("time (s)")
        b.set_ylabel("model - measured (deg/s)")
        b.grid(alpha=0.3)
        b.legend(fontsize=8, loc="upper right")
    ax[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(
        title
        or (
            f"{Path(r.source).name if r.source else 'recording'}: {label} ({r.model}) - "
            f"rms {r.rms_dps:.2f} deg/s "
            f"({100 * r.rms_relative_to_peak:.2f} % of peak roll {r.peak_roll_dps:.0f} deg/s)"
            + (f", base model {r.baseline_rms_dps:.1f} deg/s" if with_base else "")
        ),
        fontsize=11,
    )
    fig.tight_layout()
    return fig

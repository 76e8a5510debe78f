"""Figure of a joint fit of several recordings: each recording's residuals, and the shared
parameters as each recording alone determines them beside the joint estimate."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from kickflip.planner.fit.joint import JointFitResult

_AXES = ("x (roll)", "y (pitch)", "z (yaw)")


def joint_fit_figure(r: JointFitResult, title: str | None = None):
    """Left: one row per recording, the fit's residual per axis with the +-3 sigma noise band (the
    base model's where it fits the panel); right: each shared parameter, +-2 standard errors, from
    each recording fitted alone and from the joint fit."""
    n = len(r.recordings)
    shared = list(r.shared)
    fig = plt.figure(figsize=(17, 1.2 + 2.3 * max(n, 2)))
    grid = fig.add_gridspec(1, 2, width_ratios=[3, 1.1], wspace=0.25)
    left = grid[0, 0].subgridspec(n, 3, hspace=0.45, wspace=0.3)
    for i, one in enumerate(r.recordings):
        t = one.time_s
        for k in range(3):
            a = fig.add_subplot(left[i, k])
            res = one.fitted_dps[:, k] - one.measured_dps[:, k]
            band = 3 * one.sigma_dps[:, k]
            a.fill_between(t, -band, band, color="0.85", step="mid", label="+-3 sigma")
            a.plot(
                t,
                res,
                ".-",
                color="tab:blue",
                ms=2,
                lw=0.7,
                label=f"joint fit, rms {one.rms_per_axis_dps[k]:.2f}",
            )
            span = max(np.max(np.abs(res)) * 1.3, 6 * one.noise_dps[k])
            span = min(span, max(np.max(band), np.max(np.abs(res))) * 1.1)
            base = one.base_dps[:, k] - one.measured_dps[:, k]
            if r.effects and np.max(np.abs(base)) <= 5 * span:
                a.plot(t, base, "-", color="tab:orange", lw=0.7, alpha=0.7, label="base model")
                span = max(span, np.max(np.abs(base)) * 1.1)
            a.set_ylim(-span, span)
            a.grid(alpha=0.3)
            a.legend(fontsize=7, loc="upper right")
            if i == 0:
                a.set_title(f"residual, gyro {_AXES[k]}", fontsize=10)
            if k == 0:
                a.set_ylabel(
                    f"[{i}] {Path(one.source).name or 'recording'}\nmodel - measured (deg/s)", fontsize=8
                )
            if i == n - 1:
                a.set_xlabel("time (s)")
    if shared:
        right = grid[0, 1].subgridspec(len(shared), 1, hspace=0.8)
        for j, name in enumerate(shared):
            a = fig.add_subplot(right[j, 0])
            for i, alone in enumerate(r.alone):
                v, se = alone[name]
                se = se if np.isfinite(se) else 0.0
                a.errorbar(v, i, xerr=2 * se, fmt="o", color="tab:gray", ms=4, capsize=3)
            v, se = r.params[name], r.stderr[name]
            a.errorbar(
                v, n, xerr=2 * se if np.isfinite(se) else 0.0, fmt="s", color="tab:blue", ms=5, capsize=3
            )
            alone_rows = list(range(len(r.alone)))  # none when redrawn from a diagnosis (not saved there)
            a.set_yticks([*alone_rows, n], [f"[{i}] alone" for i in alone_rows] + ["joint"], fontsize=7)
            a.set_title(f"{name} (+-2 SE)", fontsize=9)
            a.tick_params(axis="x", labelsize=7)
            a.grid(alpha=0.3)
    c = r.consistency
    agree = "" if c is None else f"; recordings {'agree' if c.agree else 'disagree'} (p = {c.p_value:.2g})"
    fig.suptitle(
        title
        or (
            f"joint fit of {n} recordings: {', '.join(r.effects) or 'base model'} ({r.model}) - "
            f"rms {r.rms_dps:.2f} deg/s, base model {r.baseline_rms_dps:.1f} deg/s{agree}"
        ),
        fontsize=11,
    )
    return fig

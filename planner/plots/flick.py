"""Figure of an inferred flick: measured and fitted body rates over the trick, and the pulse."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from kickflip.planner.fit.street import StreetFit

_AXES = ("x (roll)", "y (pitch)", "z (yaw)")


def flick_figure(fit: StreetFit, title: str | None = None):
    """Three rate panels (deg/s, board axes: the gyro around the trick, the model from its start to
    the landing) and the inferred pulse (N) with its onset's standard error; the events marked."""
    w = fit.window
    fig, ax = plt.subplots(4, 1, figsize=(11, 11), sharex=True, gridspec_kw={"height_ratios": [3, 3, 3, 2]})
    events = (
        ("pop", w.pop_s, "tab:red"),
        ("takeoff", w.takeoff_s, "tab:orange"),
        ("feet off", w.free_fall_s, "tab:green"),
        ("landing", w.landing_s, "tab:purple"),
    )
    for k in range(3):
        a = ax[k]
        a.plot(w.show_time_s, w.show_gyro_dps[:, k], ".", color="0.6", ms=3, label="gyro (around the trick)")
        a.plot(
            fit.time_s[fit.used[:, k]],
            fit.measured_dps[fit.used[:, k], k],
            ".",
            color="k",
            ms=4,
            label="gyro (fitted)",
        )
        a.plot(
            fit.time_s,
            fit.fitted_dps[:, k],
            "-",
            color="tab:blue",
            lw=1.5,
            label=f"model ({', '.join(fit.effects) or 'base model'})",
        )
        a.set_ylabel(f"rate {_AXES[k]} (deg/s)")
        a.set_title(
            f"{_AXES[k]}: rms over the flight {fit.rms_flight_per_axis_dps[k]:.2f} deg/s "
            f"(noise {fit.sigma_dps[k]:.2f})",
            fontsize=10,
        )
        a.grid(alpha=0.3)
        for name, t, col in events:
            a.axvline(t, color=col, lw=0.8, ls="--", label=name if k == 0 else None)
    ax[0].legend(loc="best", fontsize=8, ncol=2)
    t = np.linspace(w.show_time_s[0], w.show_time_s[-1], 2000)
    f = fit.force_N(t)
    b = ax[3]
    b.plot(t, f, color="tab:red", lw=1.6, label=f"inferred push ({fit.edge} edge)")
    on, se = fit.params["flick.onset_s"], fit.stderr["flick.onset_s"]
    b.axvspan(on - se, on + se, color="tab:red", alpha=0.15, label="onset +- 1 SE")
    d, dse = fit.derived, fit.derived_stderr
    b.text(
        0.01,
        0.95,
        f"roll impulse {d['roll_impulse_Nms']:.4f} +- {dse['roll_impulse_Nms']:.4f} N m s; "
        f"impulse {fit.params['flick.impulse_Ns']:.2f} N s at "
        f"y = {1e3 * fit.params['flick.point_y_m']:.0f} mm",
        transform=b.transAxes,
        va="top",
        fontsize=9,
    )
    b.set_ylabel("push (N)")
    b.set_xlabel("time (s)")
    b.grid(alpha=0.3)
    b.legend(loc="upper right", fontsize=8)
    fig.suptitle(title or f"{w.source}: trick {w.index} ({w.trick.kind}): inferred flick")
    fig.tight_layout()
    return fig

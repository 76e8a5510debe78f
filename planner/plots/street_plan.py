"""Figure of a street plan: roll and pitch of the plan, of the rider's flick and as measured, the two
pushes, and the landing roll under the rider's scatter."""

from __future__ import annotations

import textwrap

import matplotlib.pyplot as plt
import numpy as np

from kickflip.dynamics.rotations import quat_to_euler_unwrapped_deg
from kickflip.planner.fit.flick_pulse import pulse_numeric
from kickflip.planner.plan.street_problem import FLICK


def street_plan_figure(result, title: str | None = None):
    """Four panels: the ZYX roll and pitch (deg) of the plan and of the rider's inferred flick in the
    model from the trick's start state, with the attitude estimate of the recording; the two pushes
    (N); the roll at the target under the rider's scatter (a histogram of each), or what is missing."""
    pr, sol = result.problem, result.solution
    data = result.to_json()
    w = pr.window
    fig, ax = plt.subplots(4, 1, figsize=(11, 12), gridspec_kw={"height_ratios": [3, 3, 2, 2.4]})
    runs = (
        ("plan", sol.z, "tab:blue", "-"),
        ("rider's flick (inferred), in the model", pr.rider, "tab:orange", "--"),
    )
    est = quat_to_euler_unwrapped_deg(w.quat)
    # the estimate's roll unwrapped from the model's start (the same branch as the model's)
    est_roll = est[:, 0] + 360.0 * np.round((pr.evaluate(pr.rider)["roll_deg"][0] - est[0, 0]) / 360.0)
    for name, z, col, ls in runs:
        ev = pr.evaluate(z)
        ax[0].plot(ev["time_s"], ev["roll_deg"], ls, color=col, lw=1.6, label=name)
        ax[1].plot(ev["time_s"], ev["pitch_deg"], ls, color=col, lw=1.6, label=name)
    ax[0].plot(w.time_s, est_roll, ".", color="0.4", ms=3, label="attitude estimate (recording)")
    ax[1].plot(w.time_s, est[:, 1], ".", color="0.4", ms=3, label="attitude estimate (recording)")
    ax[0].plot(
        [pr.target_s], [pr.target_deg], "k*", ms=12, label=f"target {pr.target_deg:+.0f} deg at landing"
    )
    ax[0].set_ylabel("roll (deg, ZYX, unwrapped)")
    ax[1].set_ylabel("pitch (deg; + nose down)")
    plan, inf = data["plan"], data["inferred"]
    ax[0].set_title(
        f"roll at landing: plan {plan['roll_deg']:.1f} deg, rider's flick {inf['roll_deg']:.1f} deg",
        fontsize=10,
    )
    ax[1].set_title(
        f"peak |pitch|: plan {plan['max_abs_pitch_deg']:.1f} deg, "
        f"rider's flick {inf['max_abs_pitch_deg']:.1f} deg",
        fontsize=10,
    )
    t = np.linspace(pr.start_s, min(pr.target_s, pr.start_s + 0.2), 1500)
    for name, z, col, ls in runs:
        v = FLICK.unpack(z)
        f = pulse_numeric(v["impulse_Ns"], v["onset_s"], v["duration_s"], t, pr.shape)
        ax[2].plot(t, f, ls, color=col, lw=1.6, label=f"{name.split(',')[0]}: {v['impulse_Ns']:.2f} N s")
    ax[2].set_ylabel("push (N)")
    ax[2].set_xlabel("time (s, recording clock)")
    for a in ax[:3]:
        a.grid(alpha=0.3)
        a.axvline(w.free_fall_s, color="tab:green", lw=0.8, ls=":", label="feet off (detector)")
        a.legend(loc="best", fontsize=8)
    ax[0].sharex(ax[1])
    b = ax[3]
    sc = data["scatter"]
    if sc is not None and result.scatter_rolls_deg:
        bins = np.linspace(pr.target_deg - 120, pr.target_deg + 120, 61)
        for name, col in (("plan", "tab:blue"), ("rider", "tab:orange")):
            r = np.clip(result.scatter_rolls_deg[name], bins[0], bins[-1])
            share = sc[name]["landed_share"]
            b.hist(r, bins=bins, color=col, alpha=0.5, label=f"{name}: lands {100 * share:.0f} %")
        tol = sc["roll_tol_deg"]
        b.axvspan(
            pr.target_deg - tol, pr.target_deg + tol, color="0.85", zorder=0, label=f"landed: +-{tol:g} deg"
        )
        b.set_xlabel("roll at landing (deg)")
        b.set_ylabel("draws")
        b.set_title(
            f"under the rider's scatter (inferred flicks of tricks {', '.join(map(str, sc['tricks']))}; "
            f"{sc['n']} draws; ends clipped)",
            fontsize=10,
        )
        b.legend(loc="best", fontsize=8)
    else:
        b.axis("off")
        text = "; ".join(data["warnings"]) or "robustness under the rider's scatter not asked for"
        b.text(0.02, 0.6, "no scatter: " + text, fontsize=10, wrap=True, transform=b.transAxes)
    change = textwrap.fill(data["change"]["sentence"], 130)
    head = title or f"{w.source}: trick {w.index}"
    fig.suptitle(f"{head}: the {pr.trick_kind.replace('_', ' ')}\n{change}", fontsize=10)
    fig.tight_layout()
    return fig

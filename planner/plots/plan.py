"""Figures of ``kickflip plan`` (roll and pitch of plans) and ``kickflip sweep`` (paper Figs 15-17)."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

import kickflip.planner.plots  # noqa: F401  (selects the Agg backend)
from kickflip.dynamics.effects import LAYOUT
from kickflip.dynamics.simulate import Trajectory

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange")


def _label(name: str, tr: Trajectory, t_target: float, heading: bool = False) -> str:
    k = int(np.argmin(np.abs(tr.time_s - t_target)))
    peak = np.max(np.abs(tr.euler_deg[:, 1]))
    turn = f", heading {tr.euler_deg[k, 2]:.1f}" if heading else ""
    return f"{name}: roll {tr.euler_deg[k, 0]:.1f}{turn}, peak |pitch| {peak:.1f} deg"


def _scoop_window(tr: Trajectory) -> tuple[float, float, float] | None:
    """(start, end, peak force N) of a trajectory's scoop (`dynamics.effect_library.Scoop`), None
    without one."""
    if "scoop.force_N" not in LAYOUT.index:
        return None
    force = float(tr.theta[LAYOUT.index["scoop.force_N"]])
    if force == 0.0:
        return None
    t0 = float(tr.theta[LAYOUT.index["scoop.start_s"]])
    return t0, t0 + float(tr.theta[LAYOUT.index["scoop.duration_s"]]), abs(force)


def plan_figure(
    trajs: Mapping[str, Trajectory],
    problem,
    title: str = "",
    flicks: Mapping[str, tuple[float, float]] | None = None,
) -> Figure:
    """Roll (top) and pitch (bottom) in degrees against time for each named trajectory,
    with the flick, the target time and the target roll marked.  ``flicks``: (start, end) of
    the plans' flicks, s (default: each trajectory's own, from the flick end in its parameters),
    shaded in their colours.  A plan with the back foot's scoop (a shove: the problem's heading
    target) also gets a heading panel with its target, and the scoop's pulse hatched."""
    heading_target = getattr(problem, "target_heading_deg", None)
    scoops = {name: w for name, tr in trajs.items() if (w := _scoop_window(tr)) is not None}
    with_heading = heading_target is not None or bool(scoops)
    if with_heading:
        fig, (ax_r, ax_h, ax_p) = plt.subplots(3, 1, figsize=(8.5, 9.5), sharex=True)
    else:
        fig, (ax_r, ax_p) = plt.subplots(2, 1, figsize=(8.5, 7), sharex=True)
        ax_h = None
    axes = [ax for ax in (ax_r, ax_h, ax_p) if ax is not None]
    f = problem.experiment.flick
    # each plan's own flick: the experiment's start to the flick end in its parameters
    end = LAYOUT.index["flick_end_s"]
    shades = {name: (f.start_s, float(tr.theta[end])) for name, tr in trajs.items()}
    shades.update(flicks or {})
    for ax in axes:
        for name, (t0, t1) in shades.items():
            color = _COLORS[list(trajs).index(name) % len(_COLORS)] if name in trajs else "0.5"
            ax.axvspan(t0, t1, color=color, alpha=0.12, zorder=0, lw=0)
        for name, (t0, t1, _) in scoops.items():
            color = _COLORS[list(trajs).index(name) % len(_COLORS)]
            ax.axvspan(t0, t1, facecolor="none", edgecolor=color, hatch="//", alpha=0.5, zorder=0, lw=0)
    for i, (name, tr) in enumerate(trajs.items()):
        c = _COLORS[i % len(_COLORS)]
        lw = 2.2 if i == 0 else 1.4
        label = _label(name, tr, problem.target_s, with_heading)
        ax_r.plot(tr.time_s, tr.euler_deg[:, 0], color=c, lw=lw, label=label)
        ax_p.plot(tr.time_s, tr.euler_deg[:, 1], color=c, lw=lw, label=name)
        if ax_h is not None:
            ax_h.plot(tr.time_s, tr.euler_deg[:, 2], color=c, lw=lw, label=name)
    for ax in axes:
        ax.axvline(problem.target_s, color="0.3", ls=":", lw=1)
        ax.grid(alpha=0.3)
    if ax_h is not None:
        if heading_target is not None:
            ax_h.axhline(heading_target, color="0.3", ls="--", lw=1)
            ax_h.text(problem.target_s, heading_target, " target", va="bottom", fontsize=8)
        ax_h.set_ylabel("heading (deg, yaw unwrapped)")
    ax_r.axhline(problem.target_deg, color="0.3", ls="--", lw=1)
    ax_r.text(problem.target_s, problem.target_deg, " target", va="bottom", fontsize=8)
    ax_p.axhline(0, color="0.5", lw=0.8)
    ax_r.set_ylabel("roll (deg, unwrapped)")
    ax_p.set_ylabel("pitch (deg)")
    if len({tuple(np.round(v, 6)) for v in shades.values()}) > 1:
        parts = [
            f"{name.split(' (')[0].split(',')[0]} {t0:.3f}-{t1:.3f} s" for name, (t0, t1) in shades.items()
        ]
        shaded = "shaded in its colour, each plan's flick: " + ", ".join(parts)
    else:
        t0, t1 = next(iter(shades.values()))
        shaded = f"shaded: the flick {t0:.3f}-{t1:.3f} s"
    if scoops:
        parts = [
            f"{name.split(' (')[0].split(',')[0]} {f:.0f} N peak {t0:.3f}-{t1:.3f} s"
            for name, (t0, t1, f) in scoops.items()
        ]
        shaded += "\nhatched: the back foot's scoop (second force), " + ", ".join(parts)
    ax_p.set_xlabel(f"time (s); {shaded}; dotted: target time")
    ax_r.legend(fontsize=8, loc="lower left")
    ax_p.legend(fontsize=8, loc="best")
    ax_r.set_title(title or "plan", fontsize=10)
    fig.tight_layout()
    return fig


def sweep_figure(sweep: Mapping, title: str = "") -> Figure:
    """One panel per model: roll at the target time against the swept factor, one line per series."""
    models = list(sweep["models"])
    fig, axes = plt.subplots(1, len(models), figsize=(5.2 * len(models), 4.2), sharey=True, squeeze=False)
    for ax, model in zip(axes[0], models, strict=True):
        for i, series in enumerate(sweep["series"]):
            ax.plot(
                series["x"],
                series["roll_deg"][model],
                "o-",
                ms=3,
                color=_COLORS[i % len(_COLORS)],
                label=series["label"],
            )
        ax.axhline(sweep["target_roll_deg"], color="0.3", ls="--", lw=1, label="target")
        ax.axvline(sweep["x_experiment"], color="0.6", ls=":", lw=1)
        ax.set_title(f"model {model}", fontsize=10)
        ax.set_xlabel(sweep["x_label"])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel(f"roll at {sweep['target_time_s']:.3f} s (deg)")
    fig.suptitle(title or f"sweep of {sweep['factor']}", fontsize=10)
    fig.tight_layout()
    return fig

"""The diagnosis figure: measured, base and extended rates per axis, and the candidates' scores."""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

import kickflip.planner.plots  # noqa: F401  (selects the Agg backend)

_AXES = ("roll rate x", "pitch rate y", "yaw rate z")


def percent(fraction: float) -> str:
    """A share as a percentage with the decimals it needs: 99.6 % is never shown as 100 %."""
    if not np.isfinite(fraction):
        return "n/a"
    value = 100.0 * fraction
    for decimals in range(1, 4):
        text = f"{value:.{decimals}f}"
        if (float(text) != 100.0 or fraction >= 1.0) and (float(text) != 0.0 or fraction <= 0.0):
            return text
    return f"{value:.3g}"


def _decision_of(d, effect: str) -> str:
    """The decision of the round that accepted ``effect`` (rounds as objects or saved dicts)."""
    for r in getattr(d, "rounds", None) or ():
        chosen = r.get("chosen") if isinstance(r, dict) else r.chosen
        if chosen == effect:
            return str(r.get("decision", "") if isinstance(r, dict) else r.decision)
    return ""


def _threshold_of(d, effect: str | None) -> float:
    """The threshold of the round that accepted ``effect`` (None: the first round's), else the rule's
    for the candidates listed (`SelectionRule.threshold`: it counts the library)."""
    for r in getattr(d, "rounds", None) or ():
        chosen = r.get("chosen") if isinstance(r, dict) else r.chosen
        value = r.get("threshold") if isinstance(r, dict) else getattr(r, "threshold", None)
        if (effect is None or chosen == effect) and value is not None and np.isfinite(value):
            return float(value)
    return float(d.rule.threshold(len(d.candidates)))


def below_line_reason(d, effect: str) -> str:
    """Why a cause whose score is below the decisive line was accepted (short, for the figure)."""
    decision = _decision_of(d, effect)
    if decision.startswith("accepted far above the noise floor"):
        return "accepted below the line: far above the noise floor" + decision.split("floor", 1)[1]
    if decision:
        return f"accepted below the line: {decision}"
    return "accepted below the line (see the JSON's rounds)"


def diagnosis_figure(d) -> Figure:
    """Left: the three gyro axes (measured, base model, extended model) and their residuals;
    right: each candidate's score against the base model (symmetric log scale) with the
    decisive threshold; causes in the title."""
    fig = plt.figure(figsize=(13, 8.5))
    gs = fig.add_gridspec(6, 2, width_ratios=(2.2, 1), height_ratios=(3, 1.2) * 3, hspace=0.15, wspace=0.28)
    t = d.time_s
    t0, t1, tf = d.phases_s
    named = list(d.named_causes()) if hasattr(d, "named_causes") else list(d.causes)
    ext_label = "extended (" + (", ".join(named) if named else "= base") + ")"
    ax0 = None
    for k in range(3):
        ax = fig.add_subplot(gs[2 * k, 0], sharex=ax0)
        ax0 = ax0 or ax
        ax.plot(t, d.measured_dps[:, k], ".", ms=3, color="0.2", label="measured")
        ax.plot(t, d.base_dps[:, k], "-", color="tab:red", lw=1.2, label="base model")
        ax.plot(t, d.extended_dps[:, k], "--", color="tab:blue", lw=1.2, label=ext_label)
        ax.axvspan(t0, t1, color="0.88", zorder=0)
        ax.set_ylabel(f"{_AXES[k]}\n(deg/s)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelbottom=False)
        if k == 0:
            ax.legend(fontsize=8, loc="best")
        axr = fig.add_subplot(gs[2 * k + 1, 0], sharex=ax0)
        axr.plot(t, d.base_dps[:, k] - d.measured_dps[:, k], "-", color="tab:red", lw=1)
        axr.plot(t, d.extended_dps[:, k] - d.measured_dps[:, k], "-", color="tab:blue", lw=1)
        n = d.noise_per_axis_dps[k]
        axr.axhspan(-3 * n, 3 * n, color="tab:green", alpha=0.2, zorder=0)
        axr.axvspan(t0, t1, color="0.88", zorder=0)
        axr.set_ylabel("resid.", fontsize=8)
        axr.grid(alpha=0.3)
        lim = max(10 * n, float(np.percentile(np.abs(d.extended_dps[:, k] - d.measured_dps[:, k]), 98)) * 1.5)
        base_lim = float(np.max(np.abs(d.base_dps[:, k] - d.measured_dps[:, k])))
        axr.set_ylim(-min(max(lim, 1e-3), base_lim * 1.1 + 1e-3), min(max(lim, 1e-3), base_lim * 1.1 + 1e-3))
        if k < 2:
            axr.tick_params(labelbottom=False)
    axr.set_xlabel("time (s); grey: flick; green band: +-3x rest noise")

    axb = fig.add_subplot(gs[:, 1])
    cands = [c for c in d.candidates]
    names = [c.effect for c in cands]

    # each candidate's best score over the selection rounds (each against the model of its round):
    # a cause shows the score it was accepted with, even if it only mattered after another cause
    def best(c) -> float:
        finite = [v for v in c.round_scores if np.isfinite(v)]
        return max(finite) if finite else np.nan

    scores = np.array([best(c) for c in cands], float)
    colors = []
    confounded = {e for c in d.not_identifiable for e in c.effects}
    for c in cands:
        if c.effect in d.causes:
            colors.append("tab:blue")
        elif c.effect in confounded:
            colors.append("tab:orange")
        else:
            colors.append("0.6")
    y = np.arange(len(names))[::-1]
    axb.barh(y, np.nan_to_num(scores, nan=0.0), color=colors)
    for yi, s, c in zip(y, scores, cands, strict=True):
        txt = "fit failed" if not np.isfinite(s) else f"{s:.3g}"
        axb.text(
            0,
            yi,
            f" {txt}  ({c.rms_dps:.2f} deg/s)" if np.isfinite(c.rms_dps) else f" {txt}",
            va="center",
            fontsize=7.5,
        )
    # every cause below its own decisive line says why it was accepted
    below = [
        (yi, c)
        for yi, s, c in zip(y, scores, cands, strict=True)
        if c.effect in d.causes and np.isfinite(s) and s < _threshold_of(d, c.effect)
    ]
    if below:  # room for the note under the lowest bar
        axb.set_ylim(-1.5 if min(yi for yi, _ in below) == 0 else -0.6, len(names) - 0.4)
    for yi, c in below:
        axb.text(
            0.02,
            yi - 0.42,
            textwrap.fill(below_line_reason(d, c.effect), 48),
            transform=blended_transform_factory(axb.transAxes, axb.transData),
            fontsize=6.5,
            color="tab:blue",
            va="top",
        )
    axb.set_yticks(y, names, fontsize=8.5)
    axb.set_xscale("symlog", linthresh=10.0)
    axb.axvline(_threshold_of(d, None), color="k", ls=":", lw=1)
    axb.set_xlabel(
        "best score over the rounds, vs the model of its round (symlog)\n"
        f"dotted: decisive among {len(cands)}; blue: cause, orange: not identifiable\n"
        "in brackets: rms with the candidate alone"
    )
    axb.grid(alpha=0.3, axis="x")
    title = (
        f"{Path(d.source).name} ({d.baseline} baseline): causes {', '.join(named) or 'none'}; "
        f"rms {d.baseline_rms_dps:.2f} -> {d.extended_rms_dps:.2f} deg/s (gain {percent(d.gain)} %), "
        f"noise {d.noise_dps:.2f} deg/s"
    )
    if d.not_identifiable:
        title += "\nnot identifiable: " + "; ".join(" / ".join(c.effects) for c in d.not_identifiable)
    left = getattr(d, "unexplained", None)
    lines: list[str] = []
    if isinstance(left, dict):  # a diagnosis redrawn from its JSON (``kickflip report``)
        if left.get("above_noise"):
            lines = [
                f"Unexplained: no candidate in the library explains the misfit "
                f"({float(left.get('times_noise', float('nan'))):.1f} times the noise)",
                textwrap.fill(str(left.get("summary", "")), 200, subsequent_indent="    "),
            ]
    elif left is not None and left.above_noise:
        # what the library lacks, under the residual panels: one line per axis with structure
        lines = [
            f"Unexplained: no candidate in the library explains the misfit ({left.times_noise:.1f} times the "
            "noise)" + ("" if left.axes else f"; {left.remains()}")
        ]
        lines += [textwrap.fill(a.short(), 200, subsequent_indent="    ") for a in left.axes]
    if lines:
        text = "\n".join(lines)
        extra_in = 0.16 * (text.count("\n") + 1)
        height = fig.get_figheight()
        fig.set_figheight(height + extra_in)
        fig.subplots_adjust(bottom=(0.11 * height + extra_in) / (height + extra_in))
        fig.text(0.06, 0.01, text, fontsize=7.5, color="tab:purple", va="bottom", family="monospace")
    fig.suptitle(title, fontsize=10)
    return fig

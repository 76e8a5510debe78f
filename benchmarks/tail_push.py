"""Can a street recording tell the generator's tail contact from its absence?  The last push study.

For each single street flip (``kickflip.testing.street_flip``, seeds given) and, for each tail draw,
its null (the same seed with ``effects=()``), the tool's own readings around the detector's takeoff
(`kickflip.sensing.sessions.detector.find_tricks`: board axes, the gyro bias and the mounting tilt
removed, the lever-arm terms of the detector's sensor position taken out of the accelerometer: the
specific force at the centre of mass), on the model's clock (``[sensor] delay_ms`` earlier):

- the last push: the last local maximum above `PUSH_MIN_G` of the deck-normal specific force within
  `SEARCH_S` before the takeoff (and a sample period after it), from the valley before it down its
  falling side;
- over the push, the pitch impulse a force at the tail's end would give from the accelerometer's
  linear impulse ``J`` (``L/2 J_z``; the tail's height about the centre of mass, about a centimetre,
  left out; the lever arm's tangential term integrated exactly, ``(w_b - w_a) x r``) and the gyro's
  pitch impulse ``I_y (w_y(end) - w_y(start)) + int (w x I w)_y dt``, and
  their ratio: about 1 when only the ground under the tail acts (physics, not the generator's form);
- from the generator's truth (for the write-up only, never the tool's): the contact's duration and
  pitch-rate jump, and the pop's own pitch-rate change over the same time (its kinematic ramp) and
  ring amplitude, the scale a contact must beat to be seen; and the same two impulses over the
  contact's true interval (an oracle: how well the readings tie the two when the interval is known),
  and over that interval in the tail draw's null.

Then what two rules would name: `PHYSICS_RULE` (a prominent push with the tail force's ratio to
within a few tens of per cent) and the narrowest rule that names every visible contact of the seeds
(a contact whose jump exceeds the pop's ramp and ring, `visible`), tuned to them; a third rule may be
given (tuned on other seeds: the out-of-sample check).

``python -m benchmarks.tail_push [FIRST LAST [PROMINENCE_G RATIO_LOW RATIO_HIGH]] [--tail]`` (default
80000 80029; ``--tail``: every seed's flip with the tail contact, its null beside): one row a flip
(stderr as it goes), the table and the rules' counts on stdout.  ``--figure`` draws `FIGURE` instead.
"""

from __future__ import annotations

import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: the last push is a local maximum of the deck-normal specific force above this, g
PUSH_MIN_G = 0.5
#: looked for within this long before the detector's takeoff, s (the generator's tail window)
SEARCH_S = 0.03
GRAVITY = 9.80665


def last_push(sig: Readings, takeoff_s: float, exp) -> dict | None:
    """The last push before ``takeoff_s`` (module docstring): its prominence (g), duration (s), the
    accelerometer's tail pitch impulse and the gyro's (N m s), or None without one."""
    t, fc = sig.time_s, sig.fc
    period = float(np.median(np.diff(t)))
    sel = np.flatnonzero((t >= takeoff_s - SEARCH_S) & (t <= takeoff_s + 1.01 * period))
    fz = fc[sel, 2] / GRAVITY
    maxima = [i for i in range(1, len(sel) - 1) if fz[i] >= max(fz[i - 1], fz[i + 1]) and fz[i] > PUSH_MIN_G]
    peak = maxima[-1] if maxima else None
    if peak is None:
        return None
    lo = peak
    while lo > 0 and fz[lo - 1] <= fz[lo]:
        lo -= 1
    hi = peak
    while hi < len(sel) - 1 and fz[hi + 1] < fz[hi] and fz[hi] > fz[lo]:
        hi += 1
    a, b = sel[lo], sel[hi]
    return {
        "prominence_g": float(fz[peak] - fz[lo]),
        "duration_s": float(t[b] - t[a]),
        **pitch_impulses(sig, a, b, exp),
    }


def pitch_impulses(sig: Readings, a: int, b: int, exp) -> dict:
    """From sample ``a`` to ``b``: the pitch impulse a push at the tail's end would give from the
    accelerometer's linear impulse (``L/2 J_z``), the gyro's pitch impulse (N m s) and their ratio.
    The lever arm's tangential term integrates exactly to ``(w_b - w_a) x r`` (no differences of
    the rates)."""
    t, w, r = sig.time_s, sig.omega_rps, sig.position_m
    seg = slice(a, b + 1)
    inertia = np.asarray(exp.board.inertia, float)
    centripetal = np.cross(w[seg], np.cross(w[seg], r))
    velocity = (
        np.trapezoid(sig.acc_mps2[seg], t[seg], axis=0)
        - np.cross(w[b] - w[a], r)
        - np.trapezoid(centripetal, t[seg], axis=0)
    )
    linear = exp.board.mass_kg * velocity
    gyroscopic = np.trapezoid(np.cross(w[seg], w[seg] * inertia), t[seg], axis=0)
    angular = inertia * (w[b] - w[a]) + gyroscopic
    accel_pitch = 0.5 * exp.board.length_m * linear[2]
    return {
        "accel_pitch_Nms": float(accel_pitch),
        "gyro_pitch_Nms": float(angular[1]),
        "ratio": float(angular[1] / accel_pitch) if accel_pitch != 0 else float("nan"),
    }


def over_interval(sig: Readings, interval: tuple[float, float], exp) -> dict:
    """`pitch_impulses` from the sample before ``interval`` (s, the model's clock) to the one after."""
    t = sig.time_s
    a = max(int(np.searchsorted(t, interval[0])) - 1, 0)
    b = min(int(np.searchsorted(t, interval[1], side="right")), len(t) - 1)
    return pitch_impulses(sig, a, b, exp)


def contact_interval(flip, exp) -> tuple[float, float] | None:
    """The generator's contact, from its start to its release and three filter delays after (the
    low-pass filter's memory), s on the model's clock; None without a contact."""
    h = flip.flip["hidden"].get("tail_contact")
    if h is None or h["contact_start_s"] is None:
        return None
    return (h["contact_start_s"], h["release_s"] + 3.0 * float(exp.sensor.delay_ms) * 1e-3)


@dataclass(frozen=True)
class Readings:
    """The readings in board axes on the model's clock: the accelerometer at the sensor and with the
    lever-arm terms of ``position_m`` (the detector's) taken out (``fc``: at the centre of mass)."""

    time_s: np.ndarray
    omega_rps: np.ndarray
    acc_mps2: np.ndarray
    fc: np.ndarray
    position_m: np.ndarray


def readings(rec):
    """The detector's report and the `Readings` of ``rec``."""
    from kickflip.sensing.sessions import flight
    from kickflip.sensing.sessions.detector import find_tricks
    from kickflip.sensing.sessions.filter_inputs import board_recording
    from kickflip.sensing.sessions.mounting import tilt_matrix

    exp = rec.experiment
    report = find_tricks(rec.samples, exp)
    board = board_recording(rec.samples, exp.sensor.axes)
    c = tilt_matrix(*np.radians(report.mounting["tilt_deg"]))
    bias = np.asarray(report.gyro_bias.get("bias_dps", np.zeros(3)), float)
    w = np.radians((board.gyro_dps - bias) @ c.T)
    acc = board.acc_g @ c.T * GRAVITY
    wd = flight.angular_acceleration(board.time_s, w)
    r = np.asarray(report.sensor_position_m, float)
    fc = acc - flight.lever_force(w, wd, r)
    return report, Readings(board.time_s - float(exp.sensor.delay_ms) * 1e-3, w, acc, fc, r)


def contact_scale(flip) -> dict | None:
    """From the generator's truth: the contact's duration (s) and pitch-rate jump (deg/s, nose-down
    positive), the pop's kinematic pitch-rate change over that time and its ring's amplitude (deg/s),
    the largest specific force at the sensor over the contact (g, any axis) and the accelerometer's
    range (its front end clips at 1.05 times it, before the low-pass filter)."""
    h = flip.flip["hidden"].get("tail_contact")
    if h is None or h["contact_start_s"] is None:
        return None
    plan = flip.pieces[0].plan
    duration = h["release_s"] - h["contact_start_s"]
    slope = (plan.pitch_rate_takeoff_rps - plan.pitch_rate_pop_rps) / (plan.takeoff_s - plan.pop_s)
    t = flip.grid_time_s
    on = (t >= h["contact_start_s"]) & (t <= h["release_s"])
    r = np.asarray(flip.imu.position_m, float)
    w, wd = flip.grid_omega[on], flip.grid_domega[on]
    at_sensor = flip.grid_f_com[on] + np.cross(wd, r) + np.cross(w, np.cross(w, r))
    return {
        "peak_g": float(np.abs(at_sensor).max() / GRAVITY),
        "range_g": float(flip.imu.accel_range_g),
        "duration_s": duration,
        "jump_dps": math.degrees(-h["pitch_impulse_Nms"] / flip.flip["board"]["inertia_kgm2"][1]),
        "ramp_dps": abs(math.degrees(slope * duration)),
        "ring_dps": math.degrees(plan.ring_amp_rps),
    }


def row(seed: int, effects, folder: Path, interval: tuple[float, float] | None = None) -> dict:
    """One flip's table row and numbers; ``interval`` (s) the contact's of its tail draw, for a null
    (else its own contact's)."""
    import kickflip
    from kickflip.testing.street_flip import generate_street_flip

    f = generate_street_flip(seed) if effects is None else generate_street_flip(seed, effects=effects)
    csv, toml = f.write(folder, f"flip-{seed}-{'drawn' if effects is None else '-'.join(effects) or 'null'}")
    rec = kickflip.load_recording(csv, toml)
    report, sig = readings(rec)
    scale = contact_scale(f)
    interval = contact_interval(f, rec.experiment) or interval
    oracle = None if interval is None else over_interval(sig, interval, rec.experiment)
    if not report.tricks:
        line = (
            f"| {seed} | {','.join(f.flip['effects']) or 'none'} | {f.imu.rate_hz:.0f} | no trick detected |"
        )
        return {
            "line": line + " - |" * 7,
            "contact": scale,
            "push": None,
            "interval": interval,
            "oracle": oracle,
        }
    trick = report.tricks[0]
    delay = float(rec.experiment.sensor.delay_ms) * 1e-3
    takeoff = trick.takeoff_s - delay
    gen_takeoff = f.truth["tricks"][0]["takeoff_s"]
    push = last_push(sig, takeoff, rec.experiment)
    hidden = ",".join(f.flip["effects"]) or "none"
    if effects == ():
        hidden += " (null of the tail draw)"
    cells = [
        str(seed),
        hidden,
        f"{f.imu.rate_hz:.0f}",
        f"{1e3 * (trick.pop_s - delay - gen_takeoff):+.1f} / {1e3 * (takeoff - gen_takeoff):+.1f}",
    ]
    if scale:
        cells.append(
            f"{1e3 * scale['duration_s']:.1f} ms, {scale['jump_dps']:.0f} (ramp {scale['ramp_dps']:.0f}, "
            f"ring {scale['ring_dps']:.0f}); {scale['peak_g']:.0f} g at the sensor, range "
            f"{scale['range_g']:g} g"
        )
    else:
        cells.append("-")
    if push:
        cells += [
            f"{push['prominence_g']:.1f}",
            f"{1e3 * push['duration_s']:.1f}",
            f"{push['accel_pitch_Nms']:.3f}",
            f"{push['gyro_pitch_Nms']:.3f}",
            f"{push['ratio']:.2f}",
        ]
    else:
        cells += ["no push"] + ["-"] * 4
    if oracle:
        cells.append(
            f"{oracle['accel_pitch_Nms']:.3f} / {oracle['gyro_pitch_Nms']:.3f} ({oracle['ratio']:.2f})"
        )
    else:
        cells.append("-")
    return {
        "line": "| " + " | ".join(cells) + " |",
        "contact": scale,
        "push": push,
        "interval": interval,
        "oracle": oracle,
    }


def visible(contact: dict | None) -> bool:
    """A contact whose pitch-rate jump exceeds both the pop's own change over the same time and its
    ring's amplitude (truth): one the readings could show apart from the pop at all."""
    return contact is not None and contact["jump_dps"] > max(contact["ramp_dps"], contact["ring_dps"])


def named_by(rule: tuple[float, float, float], r: dict) -> bool:
    """Whether the rule ``(least prominence g, ratio low, ratio high)`` calls the last push a tail contact."""
    p = r["push"]
    return p is not None and p["prominence_g"] >= rule[0] and rule[1] <= p["ratio"] <= rule[2]


#: the rule of the physics alone: a prominent push whose gyro pitch impulse is the tail force's to
#: within the lever-arm and inertia uncertainties (a few tens of per cent)
PHYSICS_RULE = (2.0, 0.7, 1.5)


def summary(rows: list[dict], rule: tuple[float, float, float], what: str) -> str:
    seen = [r for r in rows if visible(r["contact"])]
    unseen = [r for r in rows if r["contact"] is not None and not visible(r["contact"])]
    others = [r for r in rows if r["contact"] is None]
    counts = [f"{sum(named_by(rule, r) for r in group)}/{len(group)}" for group in (seen, unseen, others)]
    return (
        f"{what} (prominence >= {rule[0]:.1f} g, ratio {rule[1]:.2f}-{rule[2]:.2f}) names {counts[0]} "
        f"visible contacts, {counts[1]} invisible ones, {counts[2]} draws without a contact (the nulls of "
        "the tail draws included)"
    )


def tuned_rule(rows: list[dict]) -> tuple[float, float, float] | None:
    """The narrowest rule that names every visible contact of ``rows``: their least prominence and
    the span of their ratios."""
    seen = [r["push"] for r in rows if visible(r["contact"]) and r["push"] is not None]
    if not seen:
        return None
    ratios = [p["ratio"] for p in seen]
    return (min(p["prominence_g"] for p in seen), min(ratios), max(ratios))


HEADER = (
    "| seed | hidden | Hz | detector's pop / takeoff from the generator's takeoff (ms) | contact (truth): "
    "duration, pitch-rate jump (the pop's ramp over it, ring amplitude), deg/s; peak specific force at the "
    "sensor, the accelerometer's range | last push: prominence (g) | "
    "duration (ms) | L/2 J_z (N m s) | gyro pitch impulse (N m s) | ratio | over the contact's true interval "
    "(the tail draw's, for its null): L/2 J_z / gyro (ratio) |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|"
)


def main(first: int, last: int, rule: tuple[float, float, float] | None = None, tail: bool = False) -> str:
    """The table of seeds ``first``-``last`` and what `PHYSICS_RULE`, the rule tuned to this set's
    visible contacts and ``rule`` (tuned elsewhere) name.  With ``tail`` every seed's flip has the
    tail contact (and its null beside)."""
    from kickflip.testing.street_flip import drawn_effects

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(first, last + 1):
            if tail:
                runs = (("tail_contact",), ())
            else:
                runs = (None, ()) if "tail_contact" in drawn_effects(seed) else (None,)
            for effects in runs:
                rows.append(row(seed, effects, Path(tmp), rows[-1]["interval"] if effects == () else None))
                print(rows[-1]["line"], file=sys.stderr, flush=True)
    out = [HEADER, *(r["line"] for r in rows), ""]
    out.append(summary(rows, PHYSICS_RULE, "The physics rule"))
    tuned = tuned_rule(rows)
    if tuned is not None:
        out.append(summary(rows, tuned, "The rule tuned to these visible contacts"))
    if rule is not None:
        out.append(summary(rows, rule, "The rule given"))
    oracle = [r["oracle"]["ratio"] for r in rows if visible(r["contact"]) and r["oracle"] is not None]
    if oracle:
        out.append(
            f"Over their true intervals the visible contacts' ratios span {min(oracle):.2f} to "
            f"{max(oracle):.2f} (median {np.median(oracle):.2f}, {len(oracle)} contacts)"
        )
    return "\n".join(out)


FIGURE = Path(__file__).parent / "figures" / "tail_push.png"
#: the figure's flips: two visible contacts (the second read by the detector as the pop) and one not
FIGURE_SEEDS = (80007, 80014, 80013)


def figure(path: Path = FIGURE, seeds: tuple[int, ...] = FIGURE_SEEDS) -> Path:
    """Each of ``seeds`` with its null: the pitch rate and the deck-normal specific force at the
    centre of mass around the takeoff, the contact's true interval shaded, the detector's pop and
    takeoff marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import kickflip
    from kickflip.testing.street_flip import generate_street_flip

    fig, axes = plt.subplots(2, len(seeds), figsize=(4.2 * len(seeds), 6.0), sharex="col", squeeze=False)
    with tempfile.TemporaryDirectory() as tmp:
        for j, seed in enumerate(seeds):
            for effects, style, label in (
                (("tail_contact",), "-", "with the contact"),
                ((), "--", "its null"),
            ):
                f = generate_street_flip(seed, effects=effects)
                csv, toml = f.write(Path(tmp), f"flip-{seed}-{len(effects)}")
                rec = kickflip.load_recording(csv, toml)
                report, sig = readings(rec)
                t0 = f.truth["tricks"][0]["takeoff_s"]
                near = (sig.time_s > t0 - 0.05) & (sig.time_s < t0 + 0.04)
                ms = 1e3 * (sig.time_s[near] - t0)
                line = axes[0, j].plot(
                    ms, np.degrees(sig.omega_rps[near, 1]), style, marker=".", label=label
                )[0]
                axes[1, j].plot(ms, sig.fc[near, 2] / GRAVITY, style, marker=".", color=line.get_color())
                delay = float(rec.experiment.sensor.delay_ms) * 1e-3
                if report.tricks:
                    trick = report.tricks[0]
                    for ax in axes[:, j]:
                        for when, mark in ((trick.pop_s, ":"), (trick.takeoff_s, "-.")):
                            ax.axvline(1e3 * (when - delay - t0), color=line.get_color(), ls=mark, lw=0.8)
                h = f.flip["hidden"].get("tail_contact")
                if h:
                    for ax in axes[:, j]:
                        ax.axvspan(
                            1e3 * (h["contact_start_s"] - t0),
                            1e3 * (h["release_s"] - t0),
                            color="y",
                            alpha=0.3,
                        )
                    jump = -h["pitch_impulse_Nms"] / f.flip["board"]["inertia_kgm2"][1]
                    axes[0, j].set_title(
                        f"{seed}: {f.imu.rate_hz:.0f} Hz, contact {np.degrees(jump):.0f} deg/s nose-down",
                        fontsize=9,
                    )
            axes[1, j].set_xlabel("ms from the generator's takeoff (the model's clock)")
            for ax in axes[:, j]:
                ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("pitch rate (deg/s, nose-down +)")
    axes[1, 0].set_ylabel("deck-normal specific force at the\ncentre of mass (g)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    axes[1, -1].legend(
        handles,
        labels,
        loc="upper right",
        fontsize=8,
        title="shaded: the contact\ndotted: the detector's pop\ndash-dot: its takeoff",
        title_fontsize=7,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = path.with_suffix(".tmp.png")
    fig.savefig(tmp_path, dpi=90)
    plt.close(fig)
    tmp_path.replace(path)
    return path


if __name__ == "__main__":
    if "--figure" in sys.argv:
        print(figure())
        sys.exit(0)
    nums = [float(a) for a in sys.argv[1:] if a != "--tail"]
    seeds = (int(nums[0]), int(nums[1])) if len(nums) >= 2 else (80_000, 80_029)
    given = tuple(nums[2:5]) if len(nums) >= 5 else None
    print(main(*seeds, given, "--tail" in sys.argv))  # type: ignore[arg-type]

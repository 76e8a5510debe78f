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
  left out) and the gyro's pitch impulse ``I_y (w_y(end) - w_y(start)) + int (w x I w)_y dt``, and
  their ratio: about 1 when only the ground under the tail acts (physics, not the generator's form);
- from the generator's truth (for the write-up only, never the tool's): the contact's duration and
  pitch-rate jump, and the pop's own pitch-rate change over the same time (its kinematic ramp) and
  ring amplitude, the scale a contact must beat to be seen.

``python -m benchmarks.tail_push [FIRST LAST]`` (default 80000 80029): one row a flip on stdout.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

#: the last push is a local maximum of the deck-normal specific force above this, g
PUSH_MIN_G = 0.5
#: looked for within this long before the detector's takeoff, s (the generator's tail window)
SEARCH_S = 0.03
GRAVITY = 9.80665


def last_push(t: np.ndarray, w: np.ndarray, fc: np.ndarray, takeoff_s: float, exp) -> dict | None:
    """The last push before ``takeoff_s`` (module docstring): its prominence (g), duration (s), the
    accelerometer's tail pitch impulse and the gyro's (N m s), or None without one."""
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
    seg = slice(a, b + 1)
    inertia = np.asarray(exp.board.inertia, float)
    linear = exp.board.mass_kg * np.trapezoid(fc[seg], t[seg], axis=0)
    gyroscopic = np.trapezoid(np.cross(w[seg], w[seg] * inertia), t[seg], axis=0)
    angular = inertia * (w[b] - w[a]) + gyroscopic
    accel_pitch = 0.5 * exp.board.length_m * linear[2]
    return {
        "prominence_g": float(fz[peak] - fz[lo]),
        "duration_s": float(t[b] - t[a]),
        "accel_pitch_Nms": float(accel_pitch),
        "gyro_pitch_Nms": float(angular[1]),
        "ratio": float(angular[1] / accel_pitch) if accel_pitch != 0 else float("nan"),
    }


def readings(rec):
    """The detector's report and the readings in board axes on the model's clock: time (s), body
    rates (rad/s), the specific force at the centre of mass (m/s^2)."""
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
    fc = acc - flight.lever_force(w, wd, np.asarray(report.sensor_position_m, float))
    return report, board.time_s - float(exp.sensor.delay_ms) * 1e-3, w, fc


def contact_scale(flip) -> dict | None:
    """From the generator's truth: the contact's duration (s) and pitch-rate jump (deg/s, nose-down
    positive), the pop's kinematic pitch-rate change over that time and its ring's amplitude (deg/s)."""
    h = flip.flip["hidden"].get("tail_contact")
    if h is None or h["contact_start_s"] is None:
        return None
    plan = flip.pieces[0].plan
    duration = h["release_s"] - h["contact_start_s"]
    slope = (plan.pitch_rate_takeoff_rps - plan.pitch_rate_pop_rps) / (plan.takeoff_s - plan.pop_s)
    return {
        "duration_s": duration,
        "jump_dps": math.degrees(-h["pitch_impulse_Nms"] / flip.flip["board"]["inertia_kgm2"][1]),
        "ramp_dps": abs(math.degrees(slope * duration)),
        "ring_dps": math.degrees(plan.ring_amp_rps),
    }


def row(seed: int, effects, folder: Path) -> str:
    import kickflip
    from kickflip.testing.street_flip import generate_street_flip

    f = generate_street_flip(seed) if effects is None else generate_street_flip(seed, effects=effects)
    csv, toml = f.write(folder, f"flip-{seed}-{'drawn' if effects is None else 'null'}")
    rec = kickflip.load_recording(csv, toml)
    report, t, w, fc = readings(rec)
    trick = report.tricks[0]
    delay = float(rec.experiment.sensor.delay_ms) * 1e-3
    takeoff = trick.takeoff_s - delay
    gen_takeoff = f.truth["tricks"][0]["takeoff_s"]
    push = last_push(t, w, fc, takeoff, rec.experiment)
    scale = contact_scale(f)
    hidden = ",".join(f.flip["effects"]) or "none"
    if effects is not None:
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
            f"ring {scale['ring_dps']:.0f})"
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
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| seed | hidden | Hz | detector's pop / takeoff from the generator's takeoff (ms) | contact (truth): "
    "duration, pitch-rate jump (the pop's ramp over it, ring amplitude), deg/s | last push: prominence (g) | "
    "duration (ms) | L/2 J_z (N m s) | gyro pitch impulse (N m s) | ratio |\n"
    "|---|---|---|---|---|---|---|---|---|---|"
)


def main(first: int, last: int) -> str:
    from kickflip.testing.street_flip import drawn_effects

    lines = [HEADER]
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(first, last + 1):
            lines.append(row(seed, None, Path(tmp)))
            print(lines[-1], file=sys.stderr, flush=True)
            if "tail_contact" in drawn_effects(seed):
                lines.append(row(seed, (), Path(tmp)))
                print(lines[-1], file=sys.stderr, flush=True)
    return "\n".join(lines)


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:3]]
    print(main(*(args if len(args) == 2 else (80_000, 80_029))))

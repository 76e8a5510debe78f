"""Calibrate a board on a recording, then plan the flick for it: no files in between.

    python examples/calibrate_and_plan.py [REC.csv]

Without an argument it uses the embedded (simulated) lab recording ``flip-5N``; a recording
of your own needs its experiment file beside it (``flip.csv`` -> ``flip.toml``).
"""

from __future__ import annotations

import sys

import kickflip


def main(argv: list[str]) -> int:
    rec = kickflip.load_recording(argv[0]) if argv else kickflip.lab_recording("flip-5N")
    diagnosis = kickflip.diagnose(rec)
    print(f"{rec.name}: the base model misses {', '.join(diagnosis.causes) or 'nothing'}")
    cal = kickflip.fit(rec, effects=diagnosis.causes)
    print(f"calibrated: residual {cal.rms_dps:.2f} deg/s (base model {cal.baseline_rms_dps:.1f} deg/s)")
    for name, value in cal.values.items():
        print(f"  {name} = {value:.4g} +- {cal.stderr.get(name, float('nan')):.2g}")
    p = kickflip.plan(calibration=cal)
    x_mm, y_mm = (1e3 * v for v in p.point_m[:2])
    print(
        f"plan: {p.force_N:.2f} N at [{x_mm:.1f}, {y_mm:.1f}] mm: roll {p.roll_deg:.1f} deg "
        f"at {p.target_time_s:.3f} s, peak |pitch| {p.max_abs_pitch_deg:.2f} deg"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Sweep the flick force against the toe's position across the board into a CSV.

    python examples/sweep_force_point.py OUT.csv [EXP.toml]

Each row is one flick simulated through the rigid-body model: its force (N), the toe's
y position (mm, across the board), the roll at the experiment's target time and the peak
|pitch| from the flick start to then (deg).  Default experiment: the seed paper's.
"""

from __future__ import annotations

import csv
import sys

import numpy as np

import kickflip

FORCES_N = np.linspace(3.0, 8.0, 6)
POINTS_Y_MM = np.linspace(20.0, 60.0, 5)
HEADER = ("force_N", "point_y_mm", "roll_at_target_deg", "max_abs_pitch_deg")


def main(argv: list[str]) -> int:
    if not argv:
        print("usage: sweep_force_point.py OUT.csv [EXP.toml]", file=sys.stderr)
        return 2
    exp = kickflip.load_experiment(argv[1]) if len(argv) > 1 else kickflip.paper_experiment()
    x_m, _, z_m = exp.flick.point_m
    rows = []
    for force in FORCES_N:
        for y_mm in POINTS_Y_MM:
            flick = exp.with_flick(force_N=float(force), point_m=(x_m, float(y_mm) / 1e3, z_m))
            tr = kickflip.simulate(flick, t_end_s=exp.plan.target_time_s, fs_hz=1000.0)
            peak = np.max(np.abs(tr.pitch_deg[tr.time_s >= exp.flick.start_s]))
            rows.append((f"{force:.2f}", f"{y_mm:.1f}", f"{tr.roll_deg[-1]:.3f}", f"{peak:.3f}"))
    with open(argv[0], "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(HEADER)
        writer.writerows(rows)
    print(f"{len(rows)} flicks ({len(FORCES_N)} forces x {len(POINTS_Y_MM)} points) -> {argv[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""``kickflip demo``: the main job on the embedded default data.

For now: the seed paper's pre-experiment simulated with both models, a
figure and a short table in ``DIR/report.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dynamics.experiment import default_experiment
from dynamics.simulate import simulate
from planner.cli import progress
from planner.output import save_figure, write_text


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="run the whole story on the embedded lab data and write a report",
        description="Run kickflip on its embedded default data and write DIR/report.md.",
    )
    p.add_argument("--out", default="kickflip-demo", help="output folder (default: ./kickflip-demo)")
    p.set_defaults(run=run)


def _at(tr, t: float) -> np.ndarray:
    return np.array([np.interp(t, tr.time_s, tr.euler_deg[:, k]) for k in range(3)])


def run(args: argparse.Namespace) -> int:
    from planner.plots.trajectory import trajectory_figure

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    exp = default_experiment()
    progress("kickflip demo: simulating the seed paper's pre-experiment (5 N at [89.5, 42.5] mm) ...")
    trajs = [simulate(exp, m) for m in ("rigid", "paper")]
    fig = trajectory_figure(
        trajs,
        title="seed paper's flick: rigid body (solid) vs paper model (dashed)",
        flick=(exp.flick.start_s, exp.flick.end_s),
    )
    save_figure(out / "simulate.png", fig)
    t_target = exp.plan.target_time_s
    rows = [
        f"| model | roll at {t_target:.3f} s (deg) | pitch (deg) | yaw (deg) | roll at end (deg) |",
        "|---|---|---|---|---|",
    ]
    for tr in trajs:
        r, p, y = _at(tr, t_target)
        rows.append(f"| {tr.model} | {r:.1f} | {p:.1f} | {y:.1f} | {tr.euler_deg[-1, 0]:.1f} |")
    table = "\n".join(rows)
    report = (
        "# kickflip demo\n\n## Simulation of the seed paper's flick\n\n"
        "The paper's model drops the gyroscopic term of Euler's equations and integrates body rates "
        "as Euler-angle rates; the rigid-body model keeps both.\n\n"
        f"{table}\n\n![simulation](simulate.png)\n"
    )
    write_text(out / "report.md", report)
    print(table)
    print(f"report: {out / 'report.md'}")
    return 0

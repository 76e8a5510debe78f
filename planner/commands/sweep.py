"""``kickflip sweep force|point|direction``: roll at the target against one factor (paper Figs 15-17)."""

from __future__ import annotations

import argparse
import csv
import io
import json

import numpy as np

from kickflip.dynamics.effects import EFFECTS, parse_effects, typical_values
from kickflip.dynamics.errors import InputError
from kickflip.planner.commands.common import experiment_for, positive_float, require_file
from kickflip.planner.output import save_figure, write_json, write_text
from kickflip.planner.plan.problem import PlanProblem, load_calibration
from kickflip.planner.plan.sweep import FACTORS, sweep


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="roll at the target time against force, point or direction (both models)",
        description="One-factor sweeps of the roll at the target time, the seed paper's Figures 15-17, "
        "in the rigid and the paper model side by side.",
    )
    p.add_argument("factor", choices=FACTORS, help="the factor to sweep")
    p.add_argument("--meta", default=None, help="experiment file (TOML); default: the seed paper's")
    p.add_argument(
        "--models", default="rigid,paper", help="comma-separated models side by side (default rigid,paper)"
    )
    p.add_argument("--effects", default=None, help="effects at typical sizes, in every model they apply to")
    p.add_argument(
        "--calibration", default=None, metavar="FIT.json", help="fitted effects from 'kickflip fit'"
    )
    p.add_argument(
        "--target-time", type=positive_float, default=None, help="target time, s (default: [plan])"
    )
    p.add_argument("--points", type=int, default=41, help="values per series (default 41)")
    p.add_argument("--json", default=None, help="write the sweep as JSON")
    p.add_argument(
        "--out",
        default=None,
        help="write the sweep as CSV (series,x,model,roll_deg,pitch_deg,max_abs_pitch_deg)",
    )
    p.add_argument("--plot", default=None, help="figure of roll at the target against the factor (PNG)")
    p.set_defaults(run=run)


def _problems(args: argparse.Namespace) -> dict[str, PlanProblem]:
    if args.meta is not None:
        require_file(args.meta, "experiment")
    exp = experiment_for(args.meta)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    if not models or any(m not in ("rigid", "paper") for m in models) or len(set(models)) != len(models):
        raise InputError(f"--models {args.models!r}: a comma-separated list of rigid, paper")
    out = {}
    for m in models:
        values: dict[str, float] = {}
        requested = parse_effects(args.effects, "paper") if args.effects else ()
        for e in parse_effects([e for e in requested if m in EFFECTS[e].models], m):
            values.update(typical_values(e, exp.flick.end_s))
        if args.calibration:
            values.update(load_calibration(args.calibration, m, exp.flick.start_s))
        out[m] = PlanProblem(exp, m, ("force",), "peak-pitch", values, target_time_s=args.target_time)
    return out


def run(args: argparse.Namespace) -> int:
    from kickflip.planner.cli import progress

    problems = _problems(args)
    progress(f"sweep: {args.factor}, {args.points} values per series, models {', '.join(problems)}")
    result = sweep(problems, args.factor, args.points)
    inputs = [p for p in (args.meta, args.calibration) if p]
    if args.json:
        write_json(args.json, result, inputs=inputs)
    if args.out:
        write_text(args.out, sweep_csv(result), inputs=inputs)
    if not args.json and not args.out:
        print(json.dumps(_compact(result), indent=1))
    if args.plot:
        from kickflip.planner.plots.plan import sweep_figure

        title = f"{problems[result['models'][0]].experiment.source}: roll at the target vs {args.factor}"
        save_figure(args.plot, sweep_figure(result, title), inputs=inputs)
    return 0


def sweep_csv(result: dict) -> str:
    """CSV text: one row per (series, value, model): series,x,model,roll_deg,pitch_deg,max_abs_pitch_deg."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(("series", "x", "model", "roll_deg", "pitch_deg", "max_abs_pitch_deg"))
    for s in result["series"]:
        for m in result["models"]:
            for k, x in enumerate(s["x"]):
                w.writerow(
                    (
                        s["label"],
                        f"{x:.6g}",
                        m,
                        f"{s['roll_deg'][m][k]:.4f}",
                        f"{s['pitch_deg'][m][k]:.4f}",
                        f"{s['max_abs_pitch_deg'][m][k]:.4f}",
                    )
                )
    return buf.getvalue()


def _compact(result: dict) -> dict:
    return json.loads(json.dumps(result, default=lambda o: np.round(o, 4).tolist()))

"""``kickflip design``: the flick that best separates each pair a recording cannot tell apart."""

from __future__ import annotations

import argparse

from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import progress
from kickflip.planner.commands.common import experiment_for, load_recording_for, require_file
from kickflip.planner.output import save_figure, write_json

#: most random flicks the screen takes (``--starts``)
MAX_STARTS = 4096


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="design the flick that separates effects a recording cannot tell apart",
        description=(
            "Diagnose a recording; for every pair of effects it reports not identifiable, fit the "
            "recording with each, and find the flick (force, point, direction, duration within the "
            "experiment's [plan] bounds) whose predicted gyro rates under the two explanations differ "
            "most in units of the recording's noise, after refitting each to the other. Reports the "
            "flick, its predicted separation and the recording's own flick's."
        ),
    )
    p.add_argument("recording", metavar="REC.csv", help="recording (CSV of spec section 3 or raw int16 log)")
    p.add_argument("--meta", default=None, help="experiment file (default: beside the recording)")
    p.add_argument(
        "--baseline", choices=("rigid", "paper"), default="rigid", help="base model (default: rigid)"
    )
    p.add_argument(
        "--vary",
        default=None,
        help="what the design may change: a comma list of force, point, direction, duration (default: all)",
    )
    p.add_argument(
        "--starts", type=int, default=None, help="random flicks screened before the local solves (default 48)"
    )
    p.add_argument("--json", default=None, metavar="DESIGN.json", help="write the design as JSON")
    p.add_argument(
        "--plot",
        default=None,
        metavar="FIG.png",
        help="figure: both explanations' predicted rates under the own and the designed flick",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes for the diagnosis's fits (this one and N - 1 workers)",
    )
    p.set_defaults(run=run, outputs={"json": "file", "plot": "figure"})


def run(args: argparse.Namespace) -> int:
    from kickflip.planner.design.report import design_recording
    from kickflip.planner.design.search import DESIGN_GROUPS, SCREEN_STARTS
    from kickflip.planner.plan.problem import parse_vary

    require_file(args.recording, "recording")
    if args.meta is not None:
        require_file(args.meta, "experiment")
    vary = parse_vary(args.vary) if args.vary is not None else DESIGN_GROUPS
    for g in vary:
        if g not in DESIGN_GROUPS:
            raise InputError(f"--vary {g}: not part of the flick; choose from {', '.join(DESIGN_GROUPS)}")
    starts = SCREEN_STARTS if args.starts is None else args.starts
    if not 1 <= starts <= MAX_STARTS:
        raise InputError(f"--starts {starts}: must be between 1 and {MAX_STARTS}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be at least 1")
    exp = experiment_for(args.meta, args.recording)
    rec = load_recording_for(args.recording, exp, one_flip="design")
    report = design_recording(
        rec, exp, args.baseline, vary=vary, starts=starts, workers=args.workers, progress=progress
    )
    inputs = [args.recording] + ([args.meta] if args.meta else [])
    progress(f"design: {report.message}")
    for p in report.pairs:
        a, b = p.effects
        f, s, c = p.designed, p.designed_separation, p.current_separation
        progress(
            f"design: {a} or {b}: flick {f.force_N:.2f} N for {1e3 * f.duration_s:.0f} ms at "
            f"({1e3 * f.point_m[0]:.0f}, {1e3 * f.point_m[1]:.0f}) mm, direction "
            f"({f.direction[0]:.3f}, {f.direction[1]:.3f}, {f.direction[2]:.3f}); predicted separation "
            f"chi-square {s.chi2:.3g} ({s.sigma:.1f} sigma) against {c.chi2:.3g} ({c.sigma:.1f} sigma) "
            "for the recording's own flick"
        )
        for note in p.at_bound:
            progress(f"design:   {note}")
    if args.json:
        write_json(args.json, report.to_json(), inputs=inputs)
    if args.plot:
        from kickflip.planner.plots.design import design_figure

        save_figure(args.plot, design_figure(report), inputs=inputs)
    if not args.json:
        print(report.message if not report.pairs else f"{len(report.pairs)} pair(s) designed (see stderr)")
    return 0

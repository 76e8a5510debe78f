"""``kickflip diagnose``: what the base model gets wrong on a recording, its causes, the gain."""

from __future__ import annotations

import argparse

from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import progress
from kickflip.planner.commands.common import (
    experiment_for,
    load_recording_for,
    require_file,
)
from kickflip.planner.output import save_figure, write_json


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="find which effects the base model lacks on a recording",
        description=(
            "Fit the base model to a recording, try every candidate effect (spec section 5) with the "
            "calibration fit, keep those that improve a noise-aware BIC decisively (forward selection), "
            "and report the causes, the gain, and pairs that this recording cannot tell apart."
        ),
    )
    p.add_argument("recording", metavar="REC.csv", help="recording (CSV of spec section 3 or raw int16 log)")
    p.add_argument("--meta", default=None, help="experiment file (default: beside the recording)")
    p.add_argument(
        "--baseline",
        choices=("rigid", "paper"),
        default="rigid",
        help="base model: rigid (spec section 2) or the seed paper's simplified model (default: rigid)",
    )
    p.add_argument("--json", default=None, metavar="DIAG.json", help="write the diagnosis as JSON")
    p.add_argument(
        "--plot", default=None, metavar="FIG.png", help="write a figure: rates and candidate scores"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes for the candidate fits (default: one per available CPU, at most one "
        "per candidate; 1 fits in this process)",
    )
    p.set_defaults(run=run, outputs={"json": "file", "plot": "figure"})


def run(args: argparse.Namespace) -> int:
    from kickflip import RecordedFlip, diagnose
    from kickflip.planner.plots.diagnose import percent

    require_file(args.recording, "recording")
    if args.meta is not None:
        require_file(args.meta, "experiment")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be at least 1")
    exp = experiment_for(args.meta, args.recording)
    rec = load_recording_for(args.recording, exp, one_flip="diagnose")
    d = diagnose(RecordedFlip(rec, exp), args.baseline, workers=args.workers, progress=progress)
    inputs = [args.recording] + ([args.meta] if args.meta else [])
    if d.causes:
        causes = ", ".join(d.causes)
    elif d.base_chi2 <= d.rule.floor_chi2:
        causes = "none (the base model fits to within the noise)"
    else:
        times = d.baseline_rms_dps / d.noise_dps if d.noise_dps > 0 else float("inf")
        causes = f"none: no candidate in the library explains the misfit ({times:.0f} times the noise)"
    progress(
        f"diagnose: causes: {causes}; rms {d.baseline_rms_dps:.3f} -> {d.extended_rms_dps:.3f} deg/s "
        f"(gain {percent(d.gain)} %), noise at rest {d.noise_dps:.3f} deg/s; "
        f"{d.n_fits} fits in {d.elapsed_s:.1f} s"
    )
    for c in d.not_identifiable:
        progress(
            f"diagnose: not identifiable from this recording: {c.effects[0]} or {c.effects[1]}; "
            f"to separate them, collect {c.collect}"
        )
    ph, ax, xn = d.base_misfit.worst()
    if ph:
        progress(
            f"diagnose: the base model misses most in the {ph.replace('_', ' ')} phase, "
            f"axis {ax} ({xn:.1f}x noise)"
        )
    if args.json:
        write_json(args.json, d.to_json(), inputs=inputs)
    if args.plot:
        from kickflip.planner.plots.diagnose import diagnosis_figure

        save_figure(args.plot, diagnosis_figure(d), inputs=inputs)
    if not args.json:
        print(f"causes: {causes}")
    return 0

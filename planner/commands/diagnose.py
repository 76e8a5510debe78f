"""``kickflip diagnose``: what the base model gets wrong on a recording, its causes, the gain."""

from __future__ import annotations

import argparse

from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import progress
from kickflip.planner.commands.common import add_recordings_args, add_trick_arg, one_session, recorded_flips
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
    add_recordings_args(p, "diagnosed")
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
        help="processes for the candidate fits, this one and N - 1 workers (default: one per CPU, at "
        "most one per candidate; 1 fits in this process alone)",
    )
    add_trick_arg(p)
    p.set_defaults(run=run, outputs={"json": "file", "plot": "figure"})


def run(args: argparse.Namespace) -> int:
    from kickflip import diagnose
    from kickflip.planner.plots.diagnose import percent

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be at least 1")
    if args.trick is not None:
        return run_trick(args)
    flips, inputs = recorded_flips(args, "diagnose")
    d = diagnose(
        flips[0] if len(flips) == 1 else flips,
        args.baseline,
        workers=args.workers,
        progress=progress,
        per_recording=args.per_recording,
    )
    joint = len(flips) > 1
    left = getattr(d, "unexplained", None)
    left = left if left is not None and left.above_noise else None
    if d.causes:
        causes = ", ".join(d.named_causes() if hasattr(d, "named_causes") else d.causes)
        if left is not None:
            lacks = "which no candidate in the library explains"
            causes += f"; {left.times_noise:.1f} times the noise remains, {lacks}"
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
            f"diagnose: not identifiable from {'these recordings' if joint else 'this recording'}: "
            f"{c.effects[0]} or {c.effects[1]}; "
            f"to separate them, collect {c.collect}"
        )
    if left is not None:
        progress(f"diagnose: what remains: {left.remains()}")
    for one in d.recordings if joint else [d]:
        ph, ax, xn = one.base_misfit.worst()
        if ph:
            where = f" on {one.source}" if joint else ""
            progress(
                f"diagnose: the base model misses most{where} in the {ph.replace('_', ' ')} phase, "
                f"axis {ax} ({xn:.1f}x noise)"
            )
    if args.json:
        write_json(args.json, d.to_json(), inputs=inputs)
    if args.plot:
        if joint:
            from kickflip.planner.plots.joint import joint_fit_figure

            fig = joint_fit_figure(d.extended, title=f"joint diagnosis: causes {causes}")
        else:
            from kickflip.planner.plots.diagnose import diagnosis_figure

            fig = diagnosis_figure(d)
        save_figure(args.plot, fig, inputs=inputs)
    if not args.json:
        print(f"causes: {causes}")
    return 0


def run_trick(args: argparse.Namespace) -> int:
    """``diagnose --trick N``: the street fit's misfit on one trick of a session and its causes."""
    from kickflip.planner.output import check_output_path
    from kickflip.street_fit import diagnose_trick, load_session

    if args.baseline != "rigid":
        raise InputError("--trick diagnoses against the rigid model (--baseline rigid)")
    path, meta = one_session(args, "diagnose")
    inputs = [path] + ([meta] if meta else [])
    for out, kind in ((args.json, "file"), (args.plot, "figure")):
        if out:
            check_output_path(out, inputs, kind)
    rec = load_session(path, meta, progress=progress)
    d = diagnose_trick(rec, args.trick, progress=progress)
    progress(
        f"diagnose: trick {args.trick}: causes: {d.verdict()}; rms {d.base.rms_dps:.2f} -> "
        f"{d.extended.rms_dps:.2f} deg/s (free flight {d.base.rms_flight_dps:.2f} -> "
        f"{d.extended.rms_flight_dps:.2f}, in-flight noise "
        f"{max(d.base.sigma_dps):.2f} deg/s); {d.n_fits} fits"
    )
    for phase, v in d.misfit.items():
        progress(
            f"diagnose: base model over the {phase.replace('_', ' ')}: "
            + ", ".join(f"{a} {x:.0f}x noise" for a, x in zip("xyz", v, strict=True))
        )
    if args.json:
        write_json(args.json, d.to_json(), inputs=inputs)
    if args.plot:
        from kickflip.planner.plots.flick import flick_figure

        save_figure(args.plot, flick_figure(d.extended), inputs=inputs)
    if not args.json:
        print(f"causes: {d.verdict()}")
    return 0

"""``kickflip fit``: calibrate effects of the model to a recording (spec section 6)."""

from __future__ import annotations

import argparse

from kickflip.dynamics.effects import parse_effects
from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import progress
from kickflip.planner.commands.common import (
    add_model_arg,
    effects_epilog,
    experiment_for,
    load_recording_for,
    require_file,
)
from kickflip.planner.output import check_output_path, save_figure, write_json


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        epilog=effects_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="fit effects of the model to a recording",
        description=(
            "Fit the base model's force nuisances and the parameters of the named effects to a recording's "
            "gyro rates (weighted least squares over the flight, IPOPT), with standard errors, correlations "
            "and identifiability warnings."
        ),
    )
    p.add_argument("recording", metavar="REC.csv", help="recording (CSV of spec section 3 or raw int16 log)")
    p.add_argument("--meta", default=None, help="experiment file (default: beside the recording)")
    p.add_argument(
        "--effects", default="", help="comma-separated effects to fit (default: none, the base model only)"
    )
    p.add_argument("--json", default=None, metavar="FIT.json", help="write the fit as JSON")
    p.add_argument("--plot", default=None, metavar="FIG.png", help="figure: measured, base and fitted rates")
    add_model_arg(p)
    p.add_argument("--starts", type=int, default=1, help="multi-starts of the effect parameters (default 1)")
    p.set_defaults(run=run, outputs={"json": "file", "plot": "figure"})


def run(args: argparse.Namespace) -> int:
    from kickflip import RecordedFlip, fit
    from kickflip.planner.fit.problem import MAX_STARTS, refuse_inputs

    require_file(args.recording, "recording")
    if args.meta is not None:
        require_file(args.meta, "experiment")
    if args.starts < 1 or args.starts > MAX_STARTS:
        raise InputError(f"--starts {args.starts}: must be between 1 and {MAX_STARTS}")
    effects = parse_effects(args.effects, args.model)
    refuse_inputs(effects)
    inputs = [args.recording] + ([args.meta] if args.meta else [])
    for out in (args.json, args.plot):
        if out:
            check_output_path(out, inputs)
    exp = experiment_for(args.meta, args.recording)
    rec = load_recording_for(args.recording, exp, one_flip="fit")
    r = fit(RecordedFlip(rec, exp), effects, model=args.model, starts=args.starts, progress=progress).fit
    progress(
        f"fit: {', '.join(effects) or 'base model'}: rms {r.rms_dps:.3f} deg/s "
        f"({100 * r.rms_relative_to_peak:.2f} % of the peak roll rate {r.peak_roll_dps:.0f} deg/s), "
        f"base model {r.baseline_rms_dps:.3f} deg/s, noise {max(r.noise_dps):.3f} deg/s; "
        f"{r.status}, {r.iterations} iterations, {r.solve_time_s:.2f} s"
    )
    for name, value in r.params.items():
        se = r.stderr[name]
        progress(f"fit:   {name} = {value:.6g} +- {se:.2g}")
    for w in r.warnings:
        progress(f"fit: warning: {w}")
    if args.json:
        write_json(args.json, r.to_json(), inputs=inputs)
    if args.plot:
        from kickflip.planner.plots.fit import fit_figure

        save_figure(args.plot, fit_figure(r), inputs=inputs)
    return 0

"""``kickflip fit``: calibrate effects of the model to a recording (spec section 6)."""

from __future__ import annotations

import argparse

from kickflip.dynamics.effects import parse_effects
from kickflip.dynamics.errors import InputError
from kickflip.planner.cli import progress
from kickflip.planner.commands.common import (
    add_model_arg,
    add_recordings_args,
    add_trick_arg,
    effects_epilog,
    one_session,
    recorded_flips,
)
from kickflip.planner.output import check_output_path, save_figure, write_json


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        epilog=effects_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="fit effects of the model to a recording (or to several of one board, jointly)",
        description=(
            "Fit the base model's force nuisances and the parameters of the named effects to a recording's "
            "gyro rates (weighted least squares over the flight, IPOPT), with standard errors, correlations "
            "and identifiability warnings."
        ),
    )
    add_recordings_args(p, "fitted")
    p.add_argument(
        "--effects", default="", help="comma-separated effects to fit (default: none, the base model only)"
    )
    p.add_argument("--json", default=None, metavar="FIT.json", help="write the fit as JSON")
    p.add_argument("--plot", default=None, metavar="FIG.png", help="figure: measured, base and fitted rates")
    add_model_arg(p)
    p.add_argument("--starts", type=int, default=1, help="multi-starts of the effect parameters (default 1)")
    add_trick_arg(p)
    p.set_defaults(run=run, outputs={"json": "file", "plot": "figure"})


def run(args: argparse.Namespace) -> int:
    from kickflip import fit
    from kickflip.planner.fit.problem import MAX_STARTS, refuse_inputs

    if args.starts < 1 or args.starts > MAX_STARTS:
        raise InputError(f"--starts {args.starts}: must be between 1 and {MAX_STARTS}")
    effects = parse_effects(args.effects, args.model)
    refuse_inputs(effects)
    if args.trick is not None:
        path, meta = one_session(args, "fit")
        inputs = [path] + ([meta] if meta else [])
        for out in (args.json, args.plot):
            if out:
                check_output_path(out, inputs)
        return run_trick(args, effects, inputs, path, meta)
    flips, inputs = recorded_flips(args, "fit")
    cal = fit(
        flips[0] if len(flips) == 1 else flips,
        effects,
        model=args.model,
        starts=args.starts,
        progress=progress,
        per_recording=args.per_recording,
    )
    r = cal.fit
    joint = len(flips) > 1
    progress(
        f"fit: {', '.join(effects) or 'base model'}"
        + (f", {len(flips)} recordings jointly" if joint else "")
        + f": rms {r.rms_dps:.3f} deg/s "
        f"({100 * r.rms_relative_to_peak:.2f} % of the peak roll rate {r.peak_roll_dps:.0f} deg/s), "
        f"base model {r.baseline_rms_dps:.3f} deg/s, noise {max(r.noise_dps):.3f} deg/s; "
        f"{r.status}, {r.iterations} iterations, {r.solve_time_s:.2f} s"
    )
    for effect, form in getattr(r, "forms", {}).items():
        progress(f"fit:   {effect}: {form}")
    for name, value in r.params.items():
        progress(f"fit:   {name} = {value:.6g} +- {r.stderr[name]:.2g}" + (" (shared)" if joint else ""))
    if joint:
        for i, one in enumerate(r.recordings):
            own = ", ".join(
                f"{k} = {v:.6g} +- {one.stderr[k]:.2g}" for k, v in one.params.items() if k not in r.params
            )
            progress(f"fit:   [{i}] {one.source}: rms {one.rms_dps:.3f} deg/s; {own}")
        if r.consistency is not None:
            c = r.consistency
            progress(
                f"fit: the recordings {'agree' if c.agree else 'DISAGREE'} on the shared parameters "
                f"(likelihood ratio {c.statistic:.1f} on {c.dof} degrees of freedom, p = {c.p_value:.2g})"
            )
    for w in r.warnings:
        progress(f"fit: warning: {w}")
    if args.json:
        write_json(args.json, r.to_json(), inputs=inputs)
    if args.plot:
        if joint:
            from kickflip.planner.plots.joint import joint_fit_figure as figure
        else:
            from kickflip.planner.plots.fit import fit_figure as figure

        save_figure(args.plot, figure(r), inputs=inputs)
    return 0


def run_trick(
    args: argparse.Namespace, effects: list[str], inputs: list[str], path: str, meta: str | None
) -> int:
    """``fit --trick N``: one trick of a session from its measured state, the flick a nuisance pulse."""
    from kickflip.street_fit import flick, load_session

    if args.model != "rigid":
        raise InputError("--trick fits the rigid model (--model rigid)")
    if args.starts != 1:
        raise InputError("--trick: the street fit starts once on each edge; --starts does not apply")
    rec = load_session(path, meta, progress=progress)
    result = flick(rec, trick=args.trick, effects=effects, progress=progress)
    r, data = result.fit, result.to_json()
    progress(
        f"fit: trick {args.trick}: {', '.join(effects) or 'base model'}: rms {r.rms_dps:.3f} deg/s, "
        f"over the free flight {r.rms_flight_dps:.3f} deg/s (in-flight noise {max(r.sigma_dps):.3f} "
        f"deg/s, reduced chi-square {r.chi2:.3g}); {r.edge}-side edge; {r.solve_time_s:.1f} s"
    )
    for name in r.names:
        progress(f"fit:   {name} = {r.params[name]:.6g} +- {r.stderr[name]:.2g}")
    for w in r.warnings:
        progress(f"fit: warning: {w}")
    if args.json:
        write_json(args.json, data, inputs=inputs)
    if args.plot:
        from kickflip.planner.plots.flick import flick_figure

        save_figure(args.plot, flick_figure(r), inputs=inputs)
    return 0

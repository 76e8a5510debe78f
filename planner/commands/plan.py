"""``kickflip plan``: the flick that lands the target roll with the least pitch."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from kickflip.dynamics.effects import parse_effects
from kickflip.dynamics.errors import InputError
from kickflip.dynamics.trick_kinds import PLAN_KINDS
from kickflip.planner.calibration import load_calibration
from kickflip.planner.commands import plan_from
from kickflip.planner.commands.common import (
    add_model_arg,
    effects_epilog,
    experiment_for,
    experiment_name,
    positive_float,
    require_file,
    state_defaults,
)
from kickflip.planner.output import save_figure, write_json
from kickflip.planner.plan.nlp import SOLVERS
from kickflip.planner.plan.problem import (
    DEFAULT_LOCAL,
    OBJECTIVES,
    SCOOP_LOCAL,
    SCOOP_STARTS,
    STARTS_BY_SOLVER,
    parse_vary,
)

#: most Monte Carlo flips and screened starts (each is a simulated flight held in memory at once)
MAX_MC = 200_000
MAX_SCREEN = 8192


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        epilog=effects_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="plan the flick: target roll with the least pitch",
        description=(
            "Find the flick (force, point, direction, optionally duration) whose roll at the target "
            "time equals the target roll with the smallest peak |pitch| over the flight: a batched "
            "multi-start screen, then an SQP (or IPOPT) from the best starts. With --from REC.csv --trick N: "
            "the plan for one trick of a riding session, from its measured pop state and street fit, and the "
            "change from the rider's inferred flick."
        ),
    )
    p.add_argument("--meta", default=None, help="experiment file (TOML); default: the seed paper's")
    add_model_arg(p)
    p.add_argument(
        "--vary",
        default=None,
        help="factors to free: force,point,direction[,duration][,scoop,scoop_direction] (default: the first "
        "three, and the scoop's two for a kind with a shove)",
    )
    p.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="peak-pitch",
        help="peak-pitch (default) or the paper's pitch-at-target",
    )
    p.add_argument(
        "--target-time", type=positive_float, default=None, help="target time, s (default: [plan])"
    )
    p.add_argument(
        "--target-roll", type=float, default=None, help="target roll, deg (default: [plan]; -360 kickflip)"
    )
    # --- trick kinds (street-plan): the trick to land, its roll and heading targets ------------
    p.add_argument(
        "--kind",
        choices=PLAN_KINDS,
        default=None,
        help="the trick to land (default: [plan] kind, else the target roll alone): its roll and, with a "
        "shove, its heading at the target time, for [rider] stance (goofy mirrors); a shove frees the "
        "back foot's scoop, the second force",
    )
    p.add_argument(
        "--filmstrip",
        default=None,
        metavar="FIG.png",
        help="the planned trick as a filmstrip of the board in 3D (roll at quarters of the target; a "
        "shove-it: its heading)",
    )
    # --- end of trick kinds ---------------------------------------------------------------------
    p.add_argument(
        "--effects", default=None, help="effects switched on at typical sizes, e.g. rebound,table_contact"
    )
    p.add_argument(
        "--calibration",
        default=None,
        metavar="FIT.json",
        help="plan with the effects fitted by 'kickflip fit'",
    )
    p.add_argument(
        "--starts",
        type=int,
        default=None,
        help="plans screened in the batched multi-start (default "
        + ", ".join(f"{n} for {s}" for s, n in STARTS_BY_SOLVER.items())
        + f"; at least {SCOOP_STARTS} with the scoop)",
    )
    p.add_argument(
        "--local",
        type=int,
        default=None,
        help="local solves from the best screened starts (default "
        + ", ".join(f"{n} for {o}" for o, n in DEFAULT_LOCAL.items())
        + f"; at least {SCOOP_LOCAL} with the scoop)",
    )
    p.add_argument(
        "--solver",
        choices=SOLVERS,
        default=SOLVERS[0],
        help="local NLP solver: sqp (default: CasADi's active-set SQP, IPOPT if it fails) or ipopt",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the screen and Monte Carlo")
    p.add_argument(
        "--robust",
        nargs="?",
        const="evaluate",
        choices=("evaluate", "optimise"),
        default=None,
        help="Monte Carlo success probability under execution noise; 'optimise' also maximises it",
    )
    p.add_argument(
        "--mc", type=int, default=None, help="Monte Carlo flips (default 10000; with --from: 2000 draws)"
    )
    p.add_argument("--force-noise", type=float, default=0.10, help="force error, relative std (default 0.10)")
    p.add_argument("--point-noise-mm", type=float, default=5.0, help="toe point error std, mm (default 5)")
    p.add_argument(
        "--direction-noise-deg", type=float, default=5.0, help="direction error std, deg (default 5)"
    )
    p.add_argument(
        "--roll-tol",
        type=positive_float,
        default=30.0,
        help="landed: |roll - target| within this, deg (default 30)",
    )
    p.add_argument(
        "--pitch-limit",
        type=positive_float,
        default=30.0,
        help="landed: peak |pitch| below this, deg (default 30)",
    )
    p.add_argument("--json", default=None, help="write the plan JSON here (else printed)")
    p.add_argument("--plot", default=None, help="roll and pitch of the plan and the paper's plans (PNG)")
    plan_from.add_arguments(p)
    p.set_defaults(run=run, outputs={"json": "file", "plot": "figure", "filmstrip": "figure"})


def success_share(mc: dict) -> str:
    """A Monte Carlo success probability with its standard error, in per cent."""
    return f"{100 * mc['probability']:.1f} +- {100 * mc['stderr']:.1f} %"


def flick_line(plan: dict) -> str:
    """One line of a plan's flick and its result (the summary line of ``kickflip plan``); with a
    scoop, the scoop and the heading too."""
    line = (
        f"F {plan['force_N']:.3f} N at [{plan['point_m'][0] * 1e3:.1f}, {plan['point_m'][1] * 1e3:.1f}] mm"
        f" for {1e3 * plan['duration_s']:.1f} ms: roll {plan['roll_deg']:.2f} deg, peak |pitch| "
        f"{plan['max_abs_pitch_deg']:.2f} deg"
    )
    scoop = plan.get("scoop")
    if scoop:
        line += (
            f"; scoop {scoop['force_N']:.1f} N peak at x {scoop['point_m'][0] * 1e3:.0f} mm from "
            f"{scoop['start_s']:.3f} s for {1e3 * scoop['duration_s']:.1f} ms: heading "
            f"{plan['heading_deg']:.2f} deg"
        )
    return line


def _plan_inputs(args: argparse.Namespace) -> tuple:
    """The experiment and the calibration of the command line (files checked first)."""
    if args.meta is not None:
        require_file(args.meta, "experiment")
        if Path(args.meta).suffix.lower() == ".csv":
            raise InputError(
                f"{args.meta}: a recording, not an experiment file; plan works from an experiment file "
                # street-fit: one trick of a session (the rest of this message is the planner's)
                "(and a fit of one flip, --calibration); for one trick of a session: plan --from "
                "REC.csv --trick N"
            )
    exp = experiment_for(args.meta)
    # the plan frees the force (and the duration with --vary ...,duration); the rest is the experiment's
    vary = parse_vary(getattr(args, "vary", None))
    state_defaults(exp, ("start_s",) if "duration" in vary else ("start_s", "duration_s"))
    calibration = load_calibration(args.calibration) if getattr(args, "calibration", None) else None
    return exp, calibration


def _problem_options(args: argparse.Namespace) -> dict:
    return {
        "vary": getattr(args, "vary", None),  # None: the default, with the scoop for a kind with a shove
        "objective": getattr(args, "objective", "peak-pitch"),
        "model": args.model,
        "effects": parse_effects(args.effects, args.model),
        "target_time_s": args.target_time,
        "target_roll_deg": args.target_roll,
        "kind": getattr(args, "kind", None),
    }


def run(args: argparse.Namespace) -> int:
    from kickflip import plan
    from kickflip.planner.cli import progress
    from kickflip.planner.plan.solve import paper_plan_vectors, trajectory_of

    plan_from.check(args)
    if args.recording is not None:
        return plan_from.run(args)
    args.mc = 10_000 if args.mc is None else args.mc
    if (args.starts is not None and args.starts < 1) or (args.local is not None and args.local < 1):
        raise InputError("--starts and --local must be at least 1")
    if args.robust and not 100 <= args.mc <= MAX_MC:
        raise InputError(f"--mc {args.mc}: between 100 and {MAX_MC} flips")
    if args.starts is not None and args.starts > MAX_SCREEN:
        raise InputError(
            f"--starts {args.starts}: at most {MAX_SCREEN} (one batched evaluation holds them all)"
        )
    result = plan(
        *_plan_inputs(args),
        robust=args.robust,
        **_problem_options(args),
        solver=args.solver,
        starts=args.starts,
        local=args.local,
        seed=args.seed,
        mc=args.mc,
        force_noise=args.force_noise,
        point_noise_m=args.point_noise_mm / 1000.0,
        direction_noise_deg=args.direction_noise_deg,
        roll_tol_deg=args.roll_tol,
        pitch_limit_deg=args.pitch_limit,
        progress=progress,
    )
    problem, report = result.problem, result.to_json()
    if args.meta is not None:  # where the experiment came from: 'kickflip report' redraws it on that board
        report["meta"] = str(args.meta)
    text = json.dumps(report, indent=2)
    if args.json:
        inputs = [p for p in (args.meta, args.calibration) if p]
        write_json(args.json, report, inputs=inputs)
    else:
        print(text)
    progress(f"plan: {flick_line(report)} ({report['solve_time_s']:.2f} s)")
    for entry in report["at_bound"]:
        progress(f"plan: {entry}: the best plan may lie beyond it")
    robust = report.get("robust")
    if robust:
        success = result.robust.success
        heading = " and |heading - target|" if problem.target_heading_deg is not None else ""
        p0 = robust["nominal_plan"]
        progress(
            f"plan: the plan lands (|roll - target|{heading} <= {success.roll_tol_deg:g} deg, peak |pitch| < "
            f"{success.pitch_limit_deg:g} deg) in {success_share(p0)} of {p0['n']} flips under "
            "execution noise"
        )
        if "robust_plan" in robust:
            r = robust["robust_plan"]
            progress(
                f"plan: robust plan: {flick_line(r)}: lands in {success_share(r)}, the plan in "
                f"{success_share(robust['nominal_plan_same_draws'])} of the same flips"
            )
    if getattr(args, "filmstrip", None):
        _filmstrip(args, problem, result, report)
    if args.plot:
        from kickflip.planner.plots.plan import plan_figure

        name = f"plan ({problem.objective})"
        if robust:
            name += f", lands {success_share(robust.get('nominal_plan_same_draws', robust['nominal_plan']))}"
        trajs = {name: trajectory_of(problem, result.solution.z)}
        if result.robust is not None and result.robust.optimised_z is not None:
            rname = f"robust plan, lands {success_share(robust['robust_plan'])}"
            trajs[rname] = trajectory_of(problem, result.robust.optimised_z)
        if problem.trick_kind is None:  # the seed paper's plans are kickflips of its lab board
            for pname, z in paper_plan_vectors(problem).items():
                trajs[pname] = trajectory_of(problem, z)
        title = f"{experiment_name(problem.experiment)}: model {problem.model}, {problem.objective}"
        if problem.trick_kind is not None:
            title += f", {problem.trick_kind.replace('_', ' ')} ({problem.experiment.rider.stance})"
        if report["at_bound"]:
            import textwrap

            title += "\n" + textwrap.fill("; ".join(report["at_bound"]), 120)
        fig = plan_figure(trajs, problem, title=title)
        save_figure(args.plot, fig, inputs=[p for p in (args.meta, args.calibration) if p])
    return 0


def _filmstrip(args: argparse.Namespace, problem, result, report: dict) -> None:
    """``--filmstrip``: the planned trick drawn in 3D at quarters of its target roll (street-plan)."""
    from kickflip.planner.plan.solve import trajectory_of
    from kickflip.planner.plots.filmstrip import Flip, filmstrip_figure, trick_moments

    heading = problem.target_heading_deg
    roll = problem.target_deg
    moments = trick_moments(roll, None if heading is None else heading - problem.experiment.initial.yaw_deg)
    angle = "heading" if roll == 0.0 else "roll"
    tr = trajectory_of(problem, result.solution.z, problem.target_s + 0.02)
    kind = (problem.trick_kind or "plan").replace("_", " ")
    label = f"{kind}\n(planned)"
    extra = ""
    if report.get("scoop"):
        sc = report["scoop"]
        extra = f"; scoop {sc['force_N']:.0f} N peak at x {1e3 * sc['point_m'][0]:.0f} mm"
    title = (
        f"{experiment_name(problem.experiment)}: {kind} ({problem.experiment.rider.stance}), flick "
        f"{report['force_N']:.0f} N at "
        f"[{1e3 * report['point_m'][0]:.0f}, {1e3 * report['point_m'][1]:.0f}] mm"
        f"{extra}: the board when its {angle} passes " + ", ".join(f"{m:.0f}" for m in moments) + " deg"
    )
    flip = Flip(label, tr.time_s, tr.quat, tr.euler_deg[:, 0] if angle == "roll" else None)
    fig = filmstrip_figure([flip], problem.experiment.board, moments, title=title, angle=angle)
    save_figure(args.filmstrip, fig, inputs=[p for p in (args.meta, args.calibration) if p])

"""``kickflip plan --from REC.csv --trick N``: the plan for one rider's trick (`kickflip.plan_from`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from kickflip.dynamics.errors import InputError
from kickflip.planner.commands.common import require_file
from kickflip.planner.output import _jsonable, save_figure, write_json

#: ``kickflip plan`` options that plan from an experiment file, not from a recording's trick
#: (argument name -> its flag); ``--from`` refuses them when given
NOT_WITH_FROM = {
    "calibration": "--calibration",
    "vary": "--vary",
    "target_roll": "--target-roll",
    "target_time": "--target-time",
    "robust": "--robust",
    "starts": "--starts",
    "local": "--local",
    "filmstrip": "--filmstrip",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``--from``, ``--trick`` and ``--no-scatter`` on ``kickflip plan``."""
    p.add_argument(
        "--from",
        dest="recording",
        default=None,
        metavar="REC.csv",
        help="plan for one trick of this riding session (with --trick N): from its measured pop state, "
        "the flick that lands it with the least peak pitch, and the change from the rider's inferred flick",
    )
    p.add_argument(
        "--trick",
        type=int,
        default=None,
        metavar="N",
        help="with --from: the trick, as kickflip tricks numbers it",
    )
    p.add_argument(
        "--no-scatter",
        action="store_true",
        help="with --from: skip the robustness under the rider's scatter (a street fit per trick of "
        "the kind)",
    )


def check(args: argparse.Namespace) -> None:
    """Refuse what ``--from`` does not take (exit 2), before any work."""
    if args.recording is None:
        if args.trick is not None:
            raise InputError("--trick N plans one trick of a riding session: give --from REC.csv too")
        if args.no_scatter:
            raise InputError("--no-scatter goes with --from REC.csv --trick N")
        return
    if args.trick is None:
        raise InputError("--from REC.csv: give --trick N (the trick's number, as kickflip tricks lists them)")
    given = [flag for name, flag in NOT_WITH_FROM.items() if getattr(args, name, None) not in (None, False)]
    if args.model != "rigid":
        given.append("--model paper")
    if args.objective != "peak-pitch":
        given.append(f"--objective {args.objective}")
    if args.solver != "sqp":
        given.append(f"--solver {args.solver}")
    if given:
        raise InputError(
            f"plan --from plans one trick from its street fit: {', '.join(given)} "
            f"{'is' if len(given) == 1 else 'are'} for a plan from an experiment file"
        )
    require_file(args.recording, "recording")
    if args.meta is not None:
        require_file(args.meta, "experiment")


def run(args: argparse.Namespace) -> int:
    from kickflip.planner.cli import progress
    from kickflip.street_fit import load_session
    from kickflip.street_plan import plan_from

    inputs = [args.recording] + ([args.meta] if args.meta else [])
    rec = load_session(args.recording, args.meta, progress=progress)
    result = plan_from(
        rec,
        args.trick,
        kind=args.kind,
        effects=args.effects or (),
        scatter=not args.no_scatter,
        mc=2000 if args.mc is None else args.mc,
        roll_tol_deg=args.roll_tol,
        seed=args.seed,
        progress=progress,
    )
    data = result.to_json()
    _say(data)
    if args.plot:  # the figure first: all outputs are renamed into place together at the end
        from kickflip.planner.plots.street_plan import street_plan_figure

        fig = street_plan_figure(result, title=f"{Path(args.recording).name}: trick {args.trick}")
        save_figure(args.plot, fig, inputs=inputs)
    if args.json:
        write_json(args.json, data, inputs=inputs)
    else:
        print(json.dumps(_jsonable(data), indent=2, allow_nan=False))  # what --json would write
    return 0


def _say(data: dict) -> None:
    from kickflip.planner.cli import progress

    p, r = data["plan"], data["inferred"]
    kind = data["kind"].replace("_", " ")
    progress(
        f"plan: the {kind}: {p['impulse_Ns']:.2f} N s (peak {p['peak_force_N']:.0f} N) at "
        f"[{1e3 * p['point_m'][0]:.0f}, {1e3 * p['point_m'][1]:.0f}] mm, "
        f"{p['direction_from_normal_deg']:.0f} deg from the deck's normal, "
        f"{1e3 * p['onset_after_start_s']:.0f} ms after the start for {1e3 * p['duration_s']:.0f} ms: "
        f"roll {p['roll_deg']:.1f} deg at {data['target_time_s']:.3f} s, peak |pitch| "
        f"{p['max_abs_pitch_deg']:.1f} deg (the rider's flick in the model: roll {r['roll_deg']:.1f} "
        f"deg, peak |pitch| {r['max_abs_pitch_deg']:.1f} deg)"
    )
    progress(f"plan: {data['change']['sentence']}")
    for entry in data["at_bound"]:
        progress(f"plan: {entry}" + ("" if "model's start" in entry else ": the best plan may lie beyond it"))
    sc = data["scatter"]
    if sc is not None:
        a, b = sc["plan"], sc["rider"]
        progress(
            "plan: under the rider's scatter (the inferred flicks of tricks "
            f"{', '.join(map(str, sc['tricks']))}; "
            f"{sc['n']} draws) the plan lands (|roll - target| <= {sc['roll_tol_deg']:g} deg) in "
            f"{100 * a['landed_share']:.1f} +- {100 * a['landed_stderr']:.1f} %, the rider's own flick in "
            f"{100 * b['landed_share']:.1f} +- {100 * b['landed_stderr']:.1f} %"
        )
    for w in data["warnings"]:
        progress(f"plan: {w}")
    t = data["times_s"]
    steps = ", ".join(f"{k} {t[k]:.1f} s" for k in ("fit", "plan", "scatter"))
    progress(f"plan: {t['total']:.1f} s ({steps})")

"""``kickflip flick``: what the toe's flick did in one trick of a session."""

from __future__ import annotations

import argparse
from pathlib import Path

from kickflip.planner.cli import progress
from kickflip.planner.commands.common import require_file
from kickflip.planner.output import check_output_path, save_figure, write_json


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="infer the flick of one trick of a session",
        description=(
            "Infer the flick of one trick (numbered as kickflip tricks lists them) from the gyro alone: the "
            "model starts from the measured state at the takeoff, the push is a smooth pulse whose impulse, "
            "timing, duration, point, edge and direction are fitted (both edges tried, the better kept). "
            "Prints what the recording determines (the roll impulse) and what it cannot pin down."
        ),
    )
    p.add_argument("recording", metavar="REC.csv", help="recording (CSV of spec section 3 or raw int16 log)")
    p.add_argument(
        "--trick", type=int, required=True, metavar="N", help="the trick's number (kickflip tricks)"
    )
    p.add_argument(
        "--meta", default=None, help="experiment file (default: beside the recording, else a street board)"
    )
    p.add_argument(
        "--effects", default="", help="comma-separated effects fitted beside the flick (default: none)"
    )
    p.add_argument("--json", default=None, metavar="J", help="write the inferred flick as JSON")
    p.add_argument("--plot", default=None, metavar="FIG", help="figure: measured and fitted rates, the pulse")
    p.set_defaults(run=run, outputs={"json": "file", "plot": "figure"})


def run(args: argparse.Namespace) -> int:
    from kickflip.street_fit import flick, load_session

    require_file(args.recording, "recording")
    if args.meta is not None:
        require_file(args.meta, "experiment")
    inputs = [args.recording] + ([args.meta] if args.meta else [])
    for out, kind in ((args.json, "file"), (args.plot, "figure")):
        if out:
            check_output_path(out, inputs, kind)
    rec = load_session(args.recording, args.meta, progress=progress)
    result = flick(rec, trick=args.trick, effects=args.effects, progress=progress)
    data = result.to_json()
    for line in data["summary"]:
        progress(f"flick: {line}")
    for w in data["warnings"]:
        progress(f"flick: warning: {w}")
    progress(
        f"flick: rms {data['rms_dps']:.2f} deg/s over the window, {data['rms_flight_dps']:.2f} deg/s "
        f"over the free flight (in-flight noise {max(data['noise_dps']):.2f} deg/s); "
        f"{data['solve_time_s']:.1f} s"
    )
    if args.json:
        write_json(args.json, data, inputs=inputs)
    if args.plot:
        from kickflip.planner.plots.flick import flick_figure

        save_figure(
            args.plot,
            flick_figure(result.fit, title=f"{Path(args.recording).name}: trick {args.trick}"),
            inputs=inputs,
        )
    return 0

"""``kickflip tricks``: every trick in a recording of any length (a riding session)."""

from __future__ import annotations

import argparse
from pathlib import Path

from kickflip.dynamics.experiment import load_experiment, meta_path_for
from kickflip.planner.cli import progress
from kickflip.planner.commands.common import require_file
from kickflip.planner.output import check_output_path, save_figure, write_json


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="find, classify and measure every trick in a recording",
        description=(
            "Find every trick in a recording of any length (no rest needed): the pop, takeoff, free fall "
            "and landing from physics, roll and heading from the attitude through the flight, the kind "
            "(ollie, kickflip, heelflip, doubles, shove-it, varials, tre flip, other)."
        ),
    )
    p.add_argument("recording", metavar="REC.csv", help="recording (CSV of spec section 3 or raw int16 log)")
    p.add_argument(
        "--meta",
        default=None,
        metavar="EXP.toml",
        help="experiment file: board, [sensor] axes/ranges/position, [rider] stance "
        "(default: the .toml beside the recording, else a street board)",
    )
    p.add_argument("--json", default=None, metavar="TRICKS.json", help="write the tricks as JSON")
    p.add_argument(
        "--plot", default=None, metavar="FIG.png", help="figure: the session timeline and a panel per trick"
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from kickflip.sensing.recording import load_recording
    from kickflip.sensing.sessions import find_tricks, session_experiment

    require_file(args.recording, "recording")
    inputs = [args.recording]
    if args.meta is not None:
        require_file(args.meta, "experiment")
        inputs.append(args.meta)
    for out in (args.json, args.plot):
        if out:
            check_output_path(out, inputs)
    defaults = args.meta is None and not meta_path_for(args.recording).exists()
    if args.meta is not None:
        exp = load_experiment(args.meta)
    elif not defaults:
        exp = load_experiment(meta_path_for(args.recording))
    else:
        exp = session_experiment()
    rec = load_recording(args.recording, exp.sensor, rest=False)
    if defaults:
        progress(
            f"{args.recording}: no experiment file beside it; street board, regular stance, axes as logged"
        )
    progress(rec.summary())
    report = find_tricks(rec, exp)
    for w in report.warnings:
        progress(f"tricks: warning: {w}")
    progress(
        f"tricks: {len(report.tricks)} found; gyro bias from {report.gyro_bias.get('from', '-')}, "
        f"tilt {report.mounting['tilt_deg'][0]:.1f}/{report.mounting['tilt_deg'][1]:.1f} deg "
        f"(from {report.mounting['tilt_from']}), sensor at "
        f"[{', '.join(f'{v:.3f}' for v in report.sensor_position_m)}] m ({report.sensor_position_from})"
    )
    lines = []
    for i, t in enumerate(report.tricks, start=1):
        lines.append(
            f"{i:3d}  {t.kind:16s} pop {t.pop_s:8.3f} s  airtime {t.airtime_s:.3f} s  "
            f"roll {t.roll_deg:7.1f} deg  heading {t.yaw_deg:7.1f} deg  "
            + ("landed" if t.landed else "not landed")
        )
        for w in t.warnings:
            lines.append(f"     warning: {w}")
    data = report.to_json()
    if args.json:
        write_json(args.json, data, inputs=inputs)
    if args.plot:
        from kickflip.planner.plots.tricks import tricks_figure

        save_figure(
            args.plot, tricks_figure(rec, exp, report, title=Path(args.recording).name), inputs=inputs
        )
    if not args.json:
        print("\n".join(lines) if lines else "no tricks")
    else:
        for line in lines:
            progress(line)
    return 0

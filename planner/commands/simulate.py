"""``kickflip simulate``: the flick of an experiment file through a model."""

from __future__ import annotations

import argparse
import math

from kickflip.dynamics.effects import EFFECTS, LAYOUT, parse_effects
from kickflip.dynamics.errors import InputError
from kickflip.dynamics.simulate import PAPER_FLIGHT_AFTER_START_S
from kickflip.pipeline import MAX_T_END_S, simulate
from kickflip.planner.commands.common import (
    add_model_arg,
    effects_epilog,
    experiment_for,
    experiment_name,
    positive_float,
    require_file,
    state_defaults,
)
from kickflip.planner.output import check_output_path, save_figure, write_csv

#: most rows of the trajectory CSV (a second at 100 kHz; bounds the work and the file)
MAX_ROWS = 1e6
HEADER = ("time_s", "roll_deg", "pitch_deg", "yaw_deg", "rate_x_dps", "rate_y_dps", "rate_z_dps")


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        epilog=effects_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="simulate the flick of an experiment file",
        description="Simulate the board's airborne rotation from the flick of an experiment file.",
    )
    p.add_argument("--meta", required=True, help="experiment file (TOML)")
    add_model_arg(p)
    p.add_argument("--effects", default=None, help="comma-separated effects to switch on (typical sizes)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a model parameter, e.g. rebound.torque_Nm=-0.01 (repeatable)",
    )
    p.add_argument(
        "--t-end", type=positive_float, default=None, help="end time, s (default: flick start + 0.424 s)"
    )
    p.add_argument("--fs", type=positive_float, default=500.0, help="output rate, Hz (default 500)")
    p.add_argument("--out", required=True, help="output trajectory CSV")
    p.add_argument("--plot", default=None, help="write a figure of angles and rates (PNG)")
    p.add_argument("--compare", action="store_true", help="also simulate the other model (in the plot)")
    p.set_defaults(run=run, outputs={"out": "file", "plot": "figure"})


def parse_params(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"--param {item!r}: expected NAME=VALUE")
        name, value = item.split("=", 1)
        name = name.strip()
        try:
            v = float(value)
        except ValueError:
            raise InputError(f"--param {item!r}: {value!r} is not a number") from None
        if name not in LAYOUT.index:
            raise InputError(f"--param {item!r}: unknown model parameter {name!r}")
        k = LAYOUT.index[name]
        lo, hi = float(LAYOUT.lower[k]), float(LAYOUT.upper[k])
        if not math.isfinite(v) or not lo <= v <= hi:
            raise InputError(f"--param {item!r}: {name} must be within [{lo:g}, {hi:g}]")
        out[name] = v
    return out


def run(args: argparse.Namespace) -> int:
    require_file(args.meta, "experiment")
    exp = experiment_for(args.meta)
    state_defaults(exp)
    effects = parse_effects(args.effects, args.model)
    values = parse_params(args.param)
    if args.fs > 1e5:
        raise InputError(f"--fs {args.fs}: at most 100000 Hz")
    if args.t_end is not None and args.t_end > MAX_T_END_S:
        raise InputError(f"--t-end {args.t_end}: at most {MAX_T_END_S:g} s")
    t_end = args.t_end if args.t_end is not None else exp.flick.start_s + PAPER_FLIGHT_AFTER_START_S
    if t_end * args.fs > MAX_ROWS:
        raise InputError(
            f"--t-end {t_end:g} s at --fs {args.fs:g} Hz would write {t_end * args.fs:.3g} rows; at most "
            f"{MAX_ROWS:g} (lower --fs or --t-end)"
        )
    # every output is checked before the work: a bad name never leaves some outputs written
    check_output_path(args.out, [args.meta])
    if args.plot:
        check_output_path(args.plot, [args.meta, args.out])
    tr = simulate(exp, args.model, effects, values=values, t_end_s=args.t_end, fs_hz=args.fs)
    cols = [tr.time_s, *tr.euler_deg.T, *tr.rates_dps.T]
    write_csv(args.out, HEADER, cols, ["%.6f"] + ["%.4f"] * 6, inputs=[args.meta])
    if args.plot:
        from kickflip.planner.plots.trajectory import trajectory_figure

        trajs = [tr]
        if args.compare:
            other = "paper" if args.model == "rigid" else "rigid"
            other_effects = parse_effects([e for e in effects if other in EFFECTS[e].models], other)
            trajs.append(
                simulate(exp, other, other_effects, values=values, t_end_s=args.t_end, fs_hz=args.fs)
            )
        fig = trajectory_figure(
            trajs,
            title=f"{experiment_name(exp)}: {', '.join(t.model for t in trajs)}",
            flick=(exp.flick.start_s, exp.flick.end_s),
        )
        save_figure(args.plot, fig, inputs=[args.meta])
    return 0

"""``kickflip estimate``: attitude at every sample of a recording."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from kickflip.dynamics.experiment import default_experiment, load_experiment, meta_path_for
from kickflip.planner.cli import progress
from kickflip.planner.commands.common import add_trick_arg, load_recording_for, require_file
from kickflip.planner.output import save_figure, write_csv

HEADER = ("time_s", "roll_deg", "pitch_deg", "yaw_deg")
#: recordings longer than this many samples say what they are doing before the filter runs
LARGE_RECORDING_SAMPLES = 20_000


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    from kickflip.sensing.filters import DEFAULT_FILTER, FILTERS

    p = sub.add_parser(
        name,
        help="estimate the board's attitude from a recording",
        description=(
            "Estimate roll, pitch and yaw (ZYX, degrees, roll and yaw unwrapped) at every sample of a "
            "recording. The default filter is an error-state quaternion EKF with gyro bias, lever-arm "
            "correction and the accelerometer switched off in flight; 'complementary' and 'kalman' are "
            "the seed paper's filters."
        ),
    )
    p.add_argument("recording", help="recording CSV (spec section 3) or raw int16 MPU6050 log")
    p.add_argument(
        "--meta",
        default=None,
        help="experiment file (default: the .toml beside the recording, else the paper's defaults)",
    )
    p.add_argument(
        "--filter",
        choices=FILTERS,
        default=DEFAULT_FILTER,
        help=f"(default {DEFAULT_FILTER}) ekf-rts: the EKF with a backward smoothing pass; ekf: causal; "
        "complementary, kalman: the seed paper's; gyro: gyro integration only (no accelerometer); "
        "tilt: roll and pitch from the accelerometer alone, meaningless in flight and during the flick "
        "(the accelerometer reads about 0 g in free fall, not gravity)",
    )
    p.add_argument("--out", required=True, help="output attitude CSV: time_s,roll_deg,pitch_deg,yaw_deg")
    p.add_argument(
        "--plot", default=None, help="figure of the angles, the paper's filter beside, events (PNG)"
    )
    add_trick_arg(p)
    p.set_defaults(run=run, outputs={"out": "file", "plot": "figure"})


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from kickflip.sensing.filters import estimate
    from kickflip.sensing.sessions.filter_inputs import board_recording, filter_inputs

    require_file(args.recording, "recording")
    if args.meta is not None:
        require_file(args.meta, "experiment")
        exp = load_experiment(args.meta)
    elif meta_path_for(args.recording).exists():
        exp = load_experiment(meta_path_for(args.recording))
    else:
        progress(f"{args.recording}: no experiment file beside it; using the paper's defaults")
        exp = default_experiment()
    rec = load_recording_for(args.recording, exp)
    progress(rec.summary())
    # the board's attitude: the samples in board axes ([sensor] axes), flights found by physics
    rec = board_recording(rec, exp.sensor.axes)
    exp = replace(exp, sensor=replace(exp.sensor, axes=("x", "y", "z")))
    rest, events, what = filter_inputs(rec, exp)
    progress(what)
    if args.filter == "tilt":
        progress(
            "estimate: warning: the tilt filter reads gravity from the accelerometer; in flight it reads "
            "about 0 g, so roll and pitch there are meaningless"
        )
    if rec.n > LARGE_RECORDING_SAMPLES:
        progress(f"estimate: {args.filter} over {rec.n} samples ({rec.time_s[-1] - rec.time_s[0]:.1f} s)")
    att = estimate(rec, exp, args.filter, rest, events)
    keep = _trick_rows(rec, exp, args.trick) if args.trick is not None else None
    inputs = [args.recording] + ([args.meta] if args.meta else [])
    write_csv(
        args.out,
        HEADER,
        [att.time_s, *att.euler_deg.T] if keep is None else [att.time_s[keep], *att.euler_deg[keep].T],
        ["%.6f", "%.4f", "%.4f", "%.4f"],
        inputs=inputs,
    )
    if args.plot:
        from kickflip.planner.plots.attitude import attitude_figure

        others = []
        if args.filter != "complementary":
            others.append(estimate(rec, exp, "complementary", rest, events))
        title = f"{Path(args.recording).name}: attitude"
        if keep is not None:  # the trick's rows only (the filters ran over the whole recording)
            att, others, rec = _cut(att, keep), [_cut(o, keep) for o in others], _cut(rec, keep)
            title += f", trick {args.trick}"
        fig = attitude_figure(att, others, events, rec, title=title)
        save_figure(args.plot, fig, inputs=inputs)
    return 0


def _trick_rows(rec, exp, number: int):
    """The samples of trick ``number`` (from a little before its pop to a little after its landing)."""
    from kickflip.sensing.sessions.detector import find_tricks
    from kickflip.sensing.sessions.window import SHOW_LEAD_S, SHOW_TAIL_S, pick_trick

    t = pick_trick(find_tricks(rec, exp), number)
    keep = (rec.time_s >= t.pop_s - SHOW_LEAD_S) & (rec.time_s <= t.landing_s + SHOW_TAIL_S)
    progress(
        f"estimate: trick {number} ({t.kind}): {int(keep.sum())} samples from {t.pop_s - SHOW_LEAD_S:.3f} s "
        f"(before the pop) to {t.landing_s + SHOW_TAIL_S:.3f} s (after the landing)"
    )
    return keep


def _cut(obj, keep):
    """An `Attitude` or a `Recording` cut to the samples ``keep`` (its per-sample arrays)."""
    from dataclasses import fields, replace

    n = len(keep)
    cut = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray) and v.shape[:1] == (n,):
            cut[f.name] = v[keep]
    return replace(obj, **cut)

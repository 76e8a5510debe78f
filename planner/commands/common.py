"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
from pathlib import Path

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment, default_experiment, load_experiment, meta_path_for


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def experiment_for(meta: str | None, recording: str | None = None) -> Experiment:
    """The experiment from ``--meta``, else beside the recording, else the paper's defaults."""
    if meta is not None:
        return load_experiment(meta)
    if recording is not None:
        path = meta_path_for(recording)
        if not path.exists():
            raise InputError(f"{recording}: no experiment file {path} beside it; pass --meta EXP.toml")
        return load_experiment(path)
    return default_experiment()


def add_recordings_args(p: argparse.ArgumentParser, what: str) -> None:
    """The recordings (one, or several of one board, ``what`` jointly), ``--meta`` (once, or once
    per recording) and ``--per-recording`` of ``kickflip fit`` and ``kickflip diagnose``."""
    p.add_argument(
        "recording",
        metavar="REC.csv",
        nargs="+",
        help="recording (CSV of spec section 3 or raw int16 log); several recordings of one board are "
        f"{what} jointly: the effects' parameters shared, each recording's force nuisances and table "
        "release its own",
    )
    p.add_argument(
        "--meta",
        default=None,
        action="append",
        help="experiment file (default: beside each recording); with several recordings give it once "
        "(for all) or once per recording, in the same order",
    )
    p.add_argument(
        "--per-recording",
        default="",
        metavar="NAMES",
        help="with several recordings: comma-separated effects or effect parameters that each recording "
        "has of its own (they change from flick to flick); the table release always is",
    )


def one_session(args: argparse.Namespace, command: str) -> tuple[str, str | None]:
    """The one recording and experiment file of ``--trick N`` (`add_recordings_args` takes several,
    for the joint fits of lab flips); `InputError` for more."""
    if len(args.recording) > 1:
        raise InputError(
            f"--trick N takes one recording, got {len(args.recording)} (several recordings are a joint "
            f"{command} of lab flips)"
        )
    if args.meta and len(args.meta) > 1:
        raise InputError(f"--trick N: give --meta once, got {len(args.meta)}")
    if getattr(args, "per_recording", ""):
        raise InputError(f"--per-recording needs several recordings (a joint {command})")
    return args.recording[0], (args.meta[0] if args.meta else None)


def recorded_flips(args: argparse.Namespace, command: str) -> tuple[list, list[str]]:
    """The recordings of `add_recordings_args` loaded with their experiments (each checked to be one
    lab flip), and every input path (the outputs are checked by `planner.output.check_outputs`)."""
    from kickflip.results import RecordedFlip

    for path in args.recording:
        require_file(path, "recording")
    for meta in args.meta or []:
        require_file(meta, "experiment")
    if args.per_recording and len(args.recording) == 1:
        raise InputError(f"--per-recording needs several recordings (a joint {command})")
    inputs = list(args.recording) + list(args.meta or [])
    exps = experiments_for(args.meta, args.recording)
    flips = [
        RecordedFlip(load_recording_for(path, exp, one_flip=command), exp)
        for path, exp in zip(args.recording, exps, strict=True)
    ]
    return flips, inputs


def experiments_for(metas: list[str] | None, recordings: list[str]) -> list[Experiment]:
    """One experiment per recording: ``--meta`` given once (for every recording) or once per
    recording in the same order, else each recording's own (``A.toml`` beside ``A.csv``)."""
    metas = list(metas or [])
    if len(metas) not in (0, 1, len(recordings)):
        raise InputError(
            f"--meta given {len(metas)} times for {len(recordings)} recordings: give it once (for every "
            "recording), once per recording in the same order, or not at all (each recording's own "
            "experiment file beside it)"
        )
    if len(metas) == 1:
        exp = load_experiment(metas[0])
        return [exp] * len(recordings)
    if metas:
        return [load_experiment(m) for m in metas]
    return [experiment_for(None, r) for r in recordings]


#: the [flick] values a rectangular pulse needs
FLICK_KEYS = ("force_N", "start_s", "duration_s")


def stated_defaults(exp: Experiment, flick: tuple[str, ...] = FLICK_KEYS) -> list[str]:
    """One line per default that fills a value the command uses: the flick's ``flick`` fields
    missing from ``[flick]``, a board preset's values."""
    from kickflip.dynamics.board import PRESETS

    lines = []
    missing = [k for k in flick if k not in exp.flick_keys]
    if missing:
        f = exp.flick
        given = {
            "force_N": f"{f.force_N:g} N",
            "start_s": f"from {f.start_s:g} s",
            "duration_s": f"for {1e3 * f.duration_s:g} ms",
        }
        lines.append(
            f"{exp.source}: [flick] has no {', '.join(missing)}: using the seed paper's "
            + " ".join(given[k] for k in missing)
        )
    if exp.board_preset is not None:
        b = PRESETS[exp.board_preset]
        lines.append(
            f"{exp.source}: [board] from preset {exp.board_preset!r} where not given "
            f"({b.length_m:g} m x {b.width_m:g} m, {b.mass_kg:g} kg)"
        )
    return lines


def state_defaults(exp: Experiment, flick: tuple[str, ...] = FLICK_KEYS) -> None:
    """Say on stderr which defaults fill values that matter (`stated_defaults`)."""
    from kickflip.planner.cli import progress

    for line in stated_defaults(exp, flick):
        progress(line)


def load_recording_for(path: str | Path, exp: Experiment, rest: bool = False, one_flip: str | None = None):
    """The recording at ``path`` read with the experiment's sensor and checked against the
    experiment (units of the gyro against the measured flick on this board), before any work.
    Without a force column the flick's size comes from ``[flick] force_N``: a default is stated.
    ``one_flip`` (the command's name): refuse a recording that is not one lab flip (`require_one_flip`)."""
    from kickflip.sensing.plausibility import check_against_experiment
    from kickflip.sensing.recording import load_recording

    rec = load_recording(path, exp.sensor, rest=rest)
    check_against_experiment(rec, exp)
    if one_flip is not None:  # the command (fit, diagnose) models one lab flip: refuse a session first
        require_one_flip(rec, exp, one_flip)
    state_defaults(exp, () if rec.force_N is not None else ("force_N",))
    return rec


def experiment_name(exp: Experiment) -> str:
    """The experiment file's name for titles (not its full path), or what stands in for it."""
    return "the seed paper's experiment" if exp.source.startswith("<") else Path(exp.source).name


def require_one_flip(rec, exp: Experiment, command: str) -> None:
    """Refuse (`InputError`, exit 2) a recording that is not one lab flip: a session, or motion
    without a flight.  The message names ``--trick N``, the way to pick one trick of a session."""
    from kickflip.sensing.sessions.filter_inputs import require_one_flip as refuse

    refuse(
        rec,
        exp,
        command,
        "pick one trick of a session with --trick N (`kickflip tricks` lists them)",
    )


def require_file(path: str, what: str = "input") -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError(f"{path}: no such {what} file")
    if p.is_dir():
        raise InputError(f"{path}: is a folder, expected a {what} file")
    return p


def effect_descriptions() -> dict[str, tuple[str, tuple[str, ...]]]:
    """Effect name -> (one-line description, models it applies to), from the effect registry."""
    from kickflip.dynamics.effects import registry

    return {e.name: (e.summary, tuple(e.models)) for e in registry().effects()}


def effects_epilog() -> str:
    """The ``--effects`` names for a command's ``--help`` (one line each)."""
    lines = ["effects (for --effects):"]
    for name, (text, models) in effect_descriptions().items():
        only = "" if set(models) >= {"rigid", "paper"} else f" [model {', '.join(models)} only]"
        lines.append(f"  {name:<20} {text}{only}")
    return "\n".join(lines)


def add_trick_arg(p: argparse.ArgumentParser) -> None:
    """``--trick N``: one trick of a session, numbered as ``kickflip tricks`` lists them (from 1)."""
    p.add_argument(
        "--trick",
        type=int,
        default=None,
        metavar="N",
        help="one trick of a riding session, numbered as `kickflip tricks` lists them (from 1)",
    )


def add_model_arg(p: argparse.ArgumentParser, flag: str = "--model") -> None:
    p.add_argument(flag, choices=("rigid", "paper"), default="rigid", help="model (default: rigid)")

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


def require_one_flip(rec, exp: Experiment, command: str) -> None:
    """Refuse (`InputError`, exit 2) a recording that is not one lab flip: a session, or motion
    without a flight.  The message names ``--trick N``, the way to pick one trick of a session."""
    from kickflip.sensing.sessions.filter_inputs import not_one_flip

    why = not_one_flip(rec, exp)
    if why is not None:
        raise InputError(
            f"{rec.source}: not one lab flip ({why}); {command} models one flick from rest: pick one trick "
            f"of a session with --trick N (not available in this version yet; `kickflip tricks` lists them)"
        )


def require_file(path: str, what: str = "input") -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError(f"{path}: no such {what} file")
    if p.is_dir():
        raise InputError(f"{path}: is a folder, expected a {what} file")
    return p


def add_model_arg(p: argparse.ArgumentParser, flag: str = "--model") -> None:
    p.add_argument(flag, choices=("rigid", "paper"), default="rigid", help="model (default: rigid)")

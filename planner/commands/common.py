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


def load_recording_for(path: str | Path, exp: Experiment):
    """The recording at ``path`` read with the experiment's sensor and checked against the
    experiment (units of the gyro against the measured flick on this board), before any work."""
    from kickflip.sensing.plausibility import check_against_experiment
    from kickflip.sensing.recording import load_recording

    rec = load_recording(path, exp.sensor)
    check_against_experiment(rec, exp)
    return rec


def require_file(path: str, what: str = "input") -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError(f"{path}: no such {what} file")
    if p.is_dir():
        raise InputError(f"{path}: is a folder, expected a {what} file")
    return p


def add_model_arg(p: argparse.ArgumentParser, flag: str = "--model") -> None:
    p.add_argument(flag, choices=("rigid", "paper"), default="rigid", help="model (default: rigid)")

"""The lab recordings shipped with the package (``sensing/data/lab``), via importlib.resources.

``lab_names()`` lists them; ``lab_paths(name)`` gives the recording and its
experiment file as paths; ``load_lab(name)`` reads both (the experiment's
``[sensor]`` ranges convert the raw logs).
"""

from __future__ import annotations

import atexit
import contextlib
from importlib import resources
from pathlib import Path

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment, load_experiment
from kickflip.sensing.recording import Recording, load_recording

_LAB = ("data", "lab")
_STACK = contextlib.ExitStack()
atexit.register(_STACK.close)


def _folder() -> resources.abc.Traversable:
    return resources.files("kickflip.sensing").joinpath(*_LAB)


def lab_names() -> list[str]:
    """Names of the lab flips (``flip-5N``, ...), sorted."""
    return sorted(p.name[:-4] for p in _folder().iterdir() if p.name.endswith(".csv"))


def _as_path(item: resources.abc.Traversable) -> Path:
    # a real file for an ordinary install; a temporary copy (kept until exit) from a zip
    return Path(_STACK.enter_context(resources.as_file(item)))


def lab_paths(name: str) -> tuple[Path, Path]:
    """``(recording CSV, experiment TOML)`` of a lab flip."""
    if name not in lab_names():
        raise InputError(f"unknown lab recording {name!r}; choose from {', '.join(lab_names())}")
    folder = _folder()
    return _as_path(folder.joinpath(f"{name}.csv")), _as_path(folder.joinpath(f"{name}.toml"))


def load_lab(name: str) -> tuple[Recording, Experiment]:
    """The lab flip ``name`` and its experiment."""
    csv_path, toml_path = lab_paths(name)
    exp = load_experiment(toml_path)
    return load_recording(csv_path, exp.sensor), exp

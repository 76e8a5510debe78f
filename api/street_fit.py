"""The public API for one trick of a riding session: `flick` (and `fit` with ``trick=N``).

A session has no rest and no force sensor; one trick of it (numbered from 1, as
`find_tricks` and ``kickflip tricks`` list them) is fitted from its measured state at the takeoff
with the flick a nuisance pulse (`kickflip.planner.fit.street`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kickflip.dynamics.errors import InputError
from kickflip.results import RecordedFlip

Progress = Callable[[str], None]


@dataclass(frozen=True)
class FlickInference:
    """The inferred flick of one trick.

    Attributes
    ----------
    fit : kickflip.planner.fit.street.StreetFit
        The street fit (every parameter with its standard error, the rates, both edges' costs).
    stance : str
        The rider's stance (``regular`` or ``goofy``): which edge is the heel side.
    """

    fit: Any
    stance: str

    @property
    def roll_impulse_Nms(self) -> float:
        """The flick's angular impulse about the board's long axis (what the recording determines), N m s."""
        return float(self.fit.derived["roll_impulse_Nms"])

    @property
    def roll_impulse_se_Nms(self) -> float:
        return float(self.fit.derived_stderr["roll_impulse_Nms"])

    @property
    def edge(self) -> str:
        """``"heel"`` or ``"toe"``: the edge the toe pushed on."""
        return str(self.fit.edge)

    def to_json(self) -> dict:
        """The JSON of ``kickflip flick`` (docs/interfaces.md)."""
        from kickflip.planner.fit.flick_report import flick_json

        return flick_json(self.fit, self.stance)


def load_session(
    path: str | Path, meta: str | Path | None = None, progress: Progress | None = None
) -> RecordedFlip:
    """A recording for the session steps: its experiment from ``meta``, else the file beside it,
    else a street board with the axes as logged and a regular stance (said through ``progress``)."""
    from kickflip.dynamics.experiment import meta_path_for
    from kickflip.pipeline import load_recording
    from kickflip.sensing.sessions import session_experiment

    if meta is None and not meta_path_for(Path(path)).exists():
        if progress is not None:
            progress(f"{path}: no experiment file beside it; street board, regular stance, axes as logged")
        return load_recording(path, session_experiment())
    return load_recording(path, meta)


def trick_window(recording: RecordedFlip, trick: int):
    """The window and measured initial state of trick ``trick`` (cached on the recording)."""
    from kickflip.sensing.sessions.window import trick_window as window

    key = ("trick-window", trick)
    if key not in recording._fit_sessions:
        recording._fit_sessions[key] = window(recording.samples, recording.experiment, trick)
    return recording._fit_sessions[key]


def fit_trick(
    recording: RecordedFlip | str | Path,
    trick: int,
    effects: Sequence[str] | str = (),
    progress: Progress | None = None,
):
    """The street fit (`kickflip.planner.fit.street.StreetFit`) of trick ``trick`` with ``effects``."""
    from kickflip.dynamics.effects import parse_effects
    from kickflip.pipeline import _recording
    from kickflip.planner.fit.problem import refuse_inputs
    from kickflip.planner.fit.street import fit_trick as street_fit

    names = parse_effects(effects, "rigid")
    refuse_inputs(names)
    flip = _recording(recording)
    if flip.samples.force_N is not None:
        raise InputError(
            f"{flip.source}: has a force column; --trick fits a session's trick without one (a lab flip: "
            "without --trick)"
        )
    return street_fit(trick_window(flip, trick), flip.experiment, names, progress=progress)


def flick(
    recording: RecordedFlip | str | Path,
    trick: int,
    effects: Sequence[str] | str = (),
    progress: Progress | None = None,
) -> FlickInference:
    """Infer the flick of one trick of a session from the gyro alone.

    Parameters
    ----------
    recording : RecordedFlip, str or Path
        From `load_recording` (a path is loaded with the experiment file beside it).
    trick : int
        The trick's number, from 1, as `find_tricks` lists them.
    effects : sequence of str or str
        Effects fitted beside the flick (default: none, the base model).
    progress : callable, optional
        Called with a line per step of the fit.

    Returns
    -------
    FlickInference
        ``fit`` (the street fit: impulse, onset, duration, point, direction, edge, initial rates,
        with standard errors and both edges' costs), ``roll_impulse_Nms`` (what the recording
        determines) and ``to_json()`` (the JSON of ``kickflip flick``).

    Raises
    ------
    InputError
        ``trick`` out of range (the recording's tricks are listed by `find_tricks`), an unknown effect.
    """
    from kickflip.pipeline import _recording

    flip = _recording(recording)
    return FlickInference(fit_trick(flip, trick, effects, progress), flip.experiment.rider.stance)


def diagnose_trick(
    recording: RecordedFlip | str | Path,
    trick: int,
    candidates: Sequence[str] | None = None,
    progress: Progress | None = None,
):
    """What the base model misses on trick ``trick`` of a session and which street candidates explain
    it (`kickflip.planner.fit.street_diagnosis.StreetDiagnosis`)."""
    from kickflip.dynamics.effects import parse_effects
    from kickflip.pipeline import _recording
    from kickflip.planner.fit.street_diagnosis import diagnose_trick as search

    flip = _recording(recording)
    listed = None if candidates is None else tuple(parse_effects(list(candidates), "rigid"))
    return search(trick_window(flip, trick), flip.experiment, listed, progress)

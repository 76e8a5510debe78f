"""`Calibration`: what a fit says about the board, with the model values apart from the nuisances.

A fit estimates two kinds of numbers.  The *model values* are parameters of the one
CasADi model (``dynamics.effects.LAYOUT`` names: the effects' parameters, and board
parameters such as the inertia scales); they describe the board and hold for any
flick.  The *nuisances* (``force.*``, ``pulse.*``) describe the force record of one
recording (its scale, a sub-sample shift, the pulse of a recording without a force
column); they mean nothing for another flick.  A `Calibration` keeps them apart, so
the planner takes the model values directly and never sees a nuisance.

`Calibration.from_fit` makes one from a `FitResult`; `Calibration.from_json` reads
the JSON of ``kickflip fit`` into the same type, and `load_calibration` a file of it.
`Calibration.plan_values` gives the values for a plan of a model, with the fitted table
release moved to the plan's clock.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kickflip.dynamics.effects import EFFECTS, LAYOUT
from kickflip.dynamics.errors import InputError

if TYPE_CHECKING:
    from kickflip.dynamics.experiment import Experiment
    from kickflip.planner.fit.joint import JointFitResult
    from kickflip.planner.fit.result import FitResult

#: parameters a plan chooses itself (the flick, and the scoop: a rider's input); a calibration never
#: sets them
PLAN_OWNED = (
    "point_x_m",
    "point_y_m",
    "dir_x",
    "dir_y",
    "dir_z",
    "flick_end_s",
    *(f"scoop.{n}" for n in ("force_N", "point_x_m", "point_y_m", "dir_x", "dir_y", "dir_z")),
    *(f"scoop.{n}" for n in ("start_s", "duration_s")),
)
#: fitted times on the recording's clock, moved to a plan's clock (same delay after the flick start)
CLOCK_TIMES = ("table_contact.release_s",)


def _copy(values: Mapping[str, float]) -> dict[str, float]:
    return {str(k): float(v) for k, v in values.items()}


@dataclass(frozen=True)
class Calibration:
    """A fitted board: model values, the recording's nuisances, and where they came from.

    Attributes
    ----------
    effects : tuple of str
        The effects that were fitted (``dynamics.effects.EFFECTS`` names).
    model : str
        The model they were fitted in (``"rigid"`` or ``"paper"``).
    values : Mapping[str, float]
        Model values: ``LAYOUT`` name -> value (effect and board parameters, SI units as in
        their names), what a plan of the board uses.
    nuisances : Mapping[str, float]
        The recording's force nuisances (``force.*``, ``pulse.*``), kept for the record.
    stderr : Mapping[str, float]
        Standard error of every fitted value and nuisance, same units (0 for a held one).
    flick_start_s : float or None
        The flick start on the recording's clock, s; fitted times are on that clock.
    rms_dps, baseline_rms_dps : float or None
        Gyro residual RMS of the fit and of the base model over the flight, deg/s.
    warnings : tuple of str
        What the fit warned about (parameters at a bound, poorly identified combinations).
    source : str
        The recording (or the file the calibration was read from).
    experiment : Experiment or None
        The recording's experiment (board, flick, bounds) when made from a fit, else None.
    fit : FitResult, JointFitResult or None
        The full fit (rates, residuals, correlations) when made from one, else None.
    recordings : tuple of Calibration
        For a joint fit of several recordings (`from_joint`): each recording's own calibration
        (shared values, its nuisances and per-recording parameters); empty otherwise.
    """

    effects: tuple[str, ...]
    model: str
    values: Mapping[str, float]
    nuisances: Mapping[str, float] = field(default_factory=dict)
    stderr: Mapping[str, float] = field(default_factory=dict)
    flick_start_s: float | None = None
    rms_dps: float | None = None
    baseline_rms_dps: float | None = None
    warnings: tuple[str, ...] = ()
    source: str = ""
    experiment: Experiment | None = field(default=None, repr=False, compare=False)
    fit: FitResult | JointFitResult | None = field(default=None, repr=False, compare=False)
    #: a joint fit of several recordings (`from_joint`): each recording's calibration at the joint
    #: solution (the shared values and its own nuisances), in the order given; else empty
    recordings: tuple[Calibration, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in self.values:
            if name not in LAYOUT.index:
                raise InputError(f"calibration value {name!r} is not a model parameter")
        for name in self.nuisances:
            if name in LAYOUT.index:
                raise InputError(f"calibration nuisance {name!r} is a model parameter")
        object.__setattr__(self, "effects", tuple(self.effects))
        object.__setattr__(self, "values", _copy(self.values))
        object.__setattr__(self, "nuisances", _copy(self.nuisances))
        object.__setattr__(self, "stderr", _copy(self.stderr))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    # ------------------------------------------------------------------ making one
    @classmethod
    def from_fit(cls, fit: FitResult, experiment: Experiment | None = None) -> Calibration:
        """The calibration of a `FitResult`: its ``params`` split into model values and nuisances."""
        values = {k: v for k, v in fit.params.items() if k in LAYOUT.index}
        nuisances = {k: v for k, v in fit.params.items() if k not in LAYOUT.index}
        return cls(
            effects=tuple(fit.effects),
            model=fit.model,
            values=values,
            nuisances=nuisances,
            stderr={k: v for k, v in fit.stderr.items() if math.isfinite(v)},
            flick_start_s=fit.flick_start_s,
            rms_dps=fit.rms_dps,
            baseline_rms_dps=fit.baseline_rms_dps,
            warnings=tuple(fit.warnings),
            source=fit.source,
            experiment=experiment,
            fit=fit,
        )

    @classmethod
    def from_json(cls, data: Any, source: str = "<calibration>") -> Calibration:
        """Read the JSON of ``kickflip fit`` (a parsed object); malformed content is an `InputError`.

        ``params`` keys that are model parameters become `values` (checked against their
        bounds), the rest `nuisances`; every effect named must be known and its parameters
        must belong to the file's model.
        """
        if not isinstance(data, dict) or not isinstance(data.get("params"), dict):
            raise InputError(f"{source}: expected a 'kickflip fit' JSON with a 'params' object")
        effects = data.get("effects", [])
        if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
            raise InputError(f"{source}: 'effects' must be a list of effect names")
        for e in effects:
            if e not in EFFECTS:
                raise InputError(f"{source}: unknown effect {e!r} in 'effects'")
        model = data.get("model", "rigid")
        if model not in ("rigid", "paper"):
            raise InputError(f"{source}: 'model' must be 'rigid' or 'paper', got {model!r}")
        values: dict[str, float] = {}
        nuisances: dict[str, float] = {}
        for name, value in data["params"].items():
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise InputError(f"{source}: params[{name!r}] must be a finite number, got {value!r}")
            if name not in LAYOUT.index:
                nuisances[name] = float(value)
                continue
            if name in PLAN_OWNED:
                continue  # a flick parameter: the plan decides it
            k = LAYOUT.index[name]
            if not LAYOUT.lower[k] <= value <= LAYOUT.upper[k]:
                raise InputError(
                    f"{source}: params[{name!r}] = {value} is outside [{LAYOUT.lower[k]}, {LAYOUT.upper[k]}]"
                )
            values[name] = float(value)
        fitted = {p for e in effects for p in EFFECTS[e].param_names}
        if effects and not fitted & set(values):
            raise InputError(f"{source}: 'params' holds none of the fitted effects' parameters")
        start = data.get("flick_start_s")
        if start is not None and (isinstance(start, bool) or not isinstance(start, int | float)):
            raise InputError(f"{source}: 'flick_start_s' must be a number, got {start!r}")
        stderr = data.get("stderr") or {}
        if not isinstance(stderr, dict):
            raise InputError(f"{source}: 'stderr' must be an object")
        return cls(
            effects=tuple(effects),
            model=model,
            values=values,
            nuisances=nuisances,
            stderr={k: v for k, v in ((k, _number_or_none(v)) for k, v in stderr.items()) if v is not None},
            flick_start_s=None if start is None else float(start),
            rms_dps=_number_or_none(data.get("rms_dps")),
            baseline_rms_dps=_number_or_none(data.get("baseline_rms_dps")),
            warnings=tuple(str(w) for w in data.get("warnings", ()) if isinstance(w, str)),
            source=str(data.get("source", source)),
        )

    def to_json(self) -> dict:
        """The ``kickflip fit`` JSON: the full fit's when there is one, else the keys `from_json` reads."""
        if self.fit is not None:
            return self.fit.to_json()
        return {
            "effects": list(self.effects),
            "model": self.model,
            "params": {**self.values, **self.nuisances},
            "stderr": dict(self.stderr),
            "rms_dps": self.rms_dps,
            "baseline_rms_dps": self.baseline_rms_dps,
            "warnings": list(self.warnings),
            "source": self.source,
            "flick_start_s": self.flick_start_s,
        }

    @classmethod
    def from_joint(cls, fit: JointFitResult, experiments: Sequence[Experiment | None] = ()) -> Calibration:
        """The calibration of a joint fit of several recordings (`planner.fit.joint`): ``values``
        the shared parameters (what holds for the board), ``recordings`` each recording's own
        calibration; parameters fitted per recording (a table release on each recording's clock)
        are in ``recordings`` only, so a plan of the board does not use them."""
        exps = list(experiments) + [None] * (len(fit.recordings) - len(experiments))
        per = tuple(cls.from_fit(r, e) for r, e in zip(fit.recordings, exps, strict=True))
        return cls(
            effects=tuple(fit.effects),
            model=fit.model,
            values=dict(fit.params),
            stderr={k: v for k, v in fit.stderr.items() if math.isfinite(v)},
            rms_dps=fit.rms_dps,
            baseline_rms_dps=fit.baseline_rms_dps,
            warnings=tuple(fit.warnings),
            source=fit.source,
            experiment=exps[0] if exps else None,
            fit=fit,
            recordings=per,
        )

    # ------------------------------------------------------------------ using one
    def plan_values(self, model: str | None = None, flick_start_s: float | None = None) -> dict[str, float]:
        """The model values for a plan in ``model`` (default: the calibration's own).

        Fitted times are on the recording's clock: with ``flick_start_s`` (the plan's flick
        start, s) and a known fitted flick start, the table release keeps its delay after the
        flick start; otherwise it stays as fitted.  A value of an effect that does not apply
        to ``model`` is an `InputError`.
        """
        model = self.model if model is None else model
        out: dict[str, float] = {}
        for name, value in self.values.items():
            owner = name.split(".")[0]
            if "." in name and owner in EFFECTS and model not in EFFECTS[owner].models:
                raise InputError(
                    f"{self.source or 'calibration'}: parameter {name!r} belongs to effect {owner!r}, "
                    f"not in model {model!r}"
                )
            out[name] = value
        if flick_start_s is not None and self.flick_start_s is not None:
            for name in CLOCK_TIMES:
                t = out.get(name)
                if t is not None and t >= 0:  # a negative release is the effect switched off
                    out[name] = max(0.0, t - self.flick_start_s + flick_start_s)
        return out


def _number_or_none(value: object) -> float | None:
    """A finite number as a float, anything else (null, NaN, text) as None."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def load_calibration(path: str | Path) -> Calibration:
    """The `Calibration` in a ``kickflip fit`` JSON file.

    Parameters
    ----------
    path : str or Path
        The JSON that ``kickflip fit --json`` (or ``Calibration.to_json``) wrote.

    Returns
    -------
    Calibration
        Its model values and nuisances; no experiment and no full fit are attached, so a plan
        of it uses the experiment it is given (default: the seed paper's).

    Raises
    ------
    InputError
        A missing file, not JSON, or content `Calibration.from_json` refuses.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{path}: no such calibration file")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON file ({exc})") from None
    return Calibration.from_json(data, source=str(path))

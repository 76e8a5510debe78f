"""kickflip: a trajectory-optimisation trick planner for the skateboard kickflip.

The Python API (the ``kickflip`` command is a thin layer over it)::

    import kickflip

    rec = kickflip.lab_recording("flip-5N")          # or kickflip.load_recording("flip.csv")
    diag = kickflip.diagnose(rec)                     # what the base model lacks: diag.causes
    cal = kickflip.fit(rec, effects=diag.causes)      # a Calibration: model values, nuisances apart
    p = kickflip.plan(calibration=cal)                # the flick with the least pitch
    print(p.force_N, p.point_m, p.roll_deg, p.max_abs_pitch_deg)

``load_recording``, ``load_experiment``, ``paper_experiment``, ``lab_recording``, ``lab_names``
``simulate``   an experiment's flick through the model -> `Trajectory`
``estimate``   attitude at every sample -> ``Attitude``
``fit``        calibrate effects -> `Calibration` (``load_calibration`` reads a saved one)
``diagnose``   name the causes of the misfit -> ``Diagnosis``
``plan``       the perfect flip -> `Plan`
``find_tricks`` every trick of a riding session -> ``TrickReport``
``flick``      the inferred flick of one trick of a session -> `FlickInference`
``plan_from``  the plan for one trick of a session, and the change from the rider's flick -> `StreetPlan`

Wrong arguments raise `InputError` (one clear message); numerical failures `SolverError`.
The steps of the pipeline are in ``kickflip.pipeline``, their results in ``kickflip.results``.
"""

from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import Experiment
from kickflip.pipeline import (
    diagnose,
    estimate,
    find_tricks,
    fit,
    lab_names,
    lab_recording,
    load_experiment,
    load_recording,
    paper_experiment,
    plan,
    simulate,
)
from kickflip.planner.calibration import Calibration, load_calibration
from kickflip.results import Plan, RecordedFlip, Robustness, Trajectory
from kickflip.street_fit import FlickInference, flick
from kickflip.street_plan import StreetPlan, plan_from


def __getattr__(name: str) -> str:
    # the version is looked up on first use: importlib.metadata costs every command's start-up
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("kickflip")
        except PackageNotFoundError:  # pragma: no cover - running from an uninstalled tree
            return "0+unknown"
    raise AttributeError(f"module 'kickflip' has no attribute {name!r}")


__all__ = [
    "Calibration",
    "Experiment",
    "FlickInference",
    "InputError",
    "Plan",
    "RecordedFlip",
    "Robustness",
    "SolverError",
    "StreetPlan",
    "Trajectory",
    "__version__",
    "diagnose",
    "estimate",
    "find_tricks",
    "fit",
    "flick",
    "lab_names",
    "lab_recording",
    "load_calibration",
    "load_experiment",
    "load_recording",
    "paper_experiment",
    "plan",
    "plan_from",
    "simulate",
]

"""Calibration: fit the effect library to a recording (``kickflip fit``).

`fit_recording` fits one set of effects; `FitSession` builds the NLP of one
recording once and fits many effect sets cheaply (warm starts, same NLP).
"""

from kickflip.planner.fit.problem import FitSession, fit_recording
from kickflip.planner.fit.result import FitResult

__all__ = ["FitResult", "FitSession", "fit_recording"]

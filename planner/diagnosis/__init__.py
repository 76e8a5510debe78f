"""Diagnosis (``kickflip diagnose``): what the base model gets wrong on a recording,
which effects of the library cause it, and how much adding them gains.

`diagnose` runs the forward selection of `planner.diagnosis.search`, scored by
`planner.diagnosis.scoring`; confounded pairs are named with the measurement
that separates them (`planner.diagnosis.confounding`); the misfit per axis and
phase is in `planner.diagnosis.phases`; what no candidate explains is described by
`planner.diagnosis.unexplained`.
"""

from kickflip.planner.diagnosis.scoring import SelectionRule
from kickflip.planner.diagnosis.search import Diagnosis, candidates_for, diagnose

__all__ = ["Diagnosis", "SelectionRule", "candidates_for", "diagnose"]

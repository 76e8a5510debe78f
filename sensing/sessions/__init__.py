"""Riding sessions: every trick in a recording of any length (`find_tricks`)."""

from kickflip.sensing.sessions.detector import find_tricks, session_experiment
from kickflip.sensing.sessions.kinds import KINDS
from kickflip.sensing.sessions.report import Trick, TrickReport

__all__ = ["find_tricks", "session_experiment", "Trick", "TrickReport", "KINDS"]

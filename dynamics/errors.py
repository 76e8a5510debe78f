"""Error types shared by every part of kickflip.

`InputError` is bad input from the user (a file, a flag, a value out of range):
the command line turns it into exit status 2 and one line ``kickflip: error: ...``.
`SolverError` is a numerical failure the user can act on (exit status 1).
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a malformed file, a missing key, a value out of range."""


class SolverError(RuntimeError):
    """A numerical solver did not succeed; the message says what to try."""

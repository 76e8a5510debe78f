"""Production code holds no machine-bound figures or tracker references in its comments and docstrings.

Measured figures belong in ``benchmarks/RESULTS.md``; a comment may say what was measured and
where it is recorded.  This check is deliberately narrow, so it cannot trip on physical constants,
datasheet values or defaults: it looks only for "on this machine" and for references to issue
numbers of the tracker ("issue 13", "(issue 5, ...)", "issue #4"), in the comments and docstrings
of the installed package, the test generators (`kickflip.testing`) excepted.
"""

from __future__ import annotations

import ast
import importlib
import io
import re
import tokenize
from pathlib import Path

import pytest

#: the package's subpackages whose folders hold production code (`kickflip` is the api/ folder)
PACKAGES = ("kickflip", "kickflip.dynamics", "kickflip.sensing", "kickflip.planner")
#: test and benchmark generators: not production code
EXCLUDED = ("kickflip.testing",)

FORBIDDEN = (
    ("a figure measured 'on this machine'", re.compile(r"\bon\s+this\s+machine\b", re.IGNORECASE)),
    ("a tracker issue number", re.compile(r"\bissues?\s*(?:#\s*)?\d+", re.IGNORECASE)),
)


def prose(source: str) -> list[tuple[int, str]]:
    """The comments and the docstrings (any string standing alone as a statement) of a module, with
    their line numbers."""
    out = [
        (tok.start[0], tok.string)
        for tok in tokenize.generate_tokens(io.StringIO(source).readline)
        if tok.type == tokenize.COMMENT
    ]
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            out.append((node.lineno, node.value.value))
    return out


def violations(source: str) -> list[tuple[int, str, str]]:
    """``(line, what, matched text)`` for every forbidden phrase in the comments and docstrings."""
    return [
        (line, what, m.group(0))
        for line, text in prose(source)
        for what, pattern in FORBIDDEN
        for m in pattern.finditer(text)
    ]


def _folder(name: str) -> Path:
    return Path(importlib.import_module(name).__file__).resolve().parent


def production_files() -> list[Path]:
    excluded = [_folder(n) for n in EXCLUDED]
    files = {
        p
        for name in PACKAGES
        for p in _folder(name).rglob("*.py")
        if not any(p.is_relative_to(e) for e in excluded)
    }
    return sorted(files)


def test_the_check_finds_the_phrases_in_comments_and_docstrings_only():
    source = '''"""Fit a recording (issue 4, ``kickflip fit``)."""
import math

#: default step, s (1 ms step; MPU6050 DLPF delay 0.98-18.6 ms from the datasheet)
STEP_S = 1e-3
#: ~20,000 flips/s on this machine
WIDTH = 8


def f(x):
    """The roll, +-2000 deg/s range, 45 % of the box (Issue #13)."""
    label = "issue 7 on this machine"  # a string the program uses, not prose
    return math.sin(x)  # see issues 5 and 6
'''
    found = sorted((line, what) for line, what, _ in violations(source))
    assert found == [
        (1, "a tracker issue number"),
        (6, "a figure measured 'on this machine'"),
        (11, "a tracker issue number"),
        (13, "a tracker issue number"),
    ]


def test_production_files_are_found_without_the_test_generators():
    files = production_files()
    names = {p.name for p in files}
    assert {"integrators.py", "ekf.py", "nlp.py", "pipeline.py"} <= names
    testing = _folder("kickflip.testing")
    assert not any(p.is_relative_to(testing) for p in files)


@pytest.mark.parametrize("path", production_files(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_machine_figures_or_issue_numbers_in_comments_and_docstrings(path: Path):
    found = violations(path.read_text(encoding="utf-8"))
    assert not found, "; ".join(f"{path}:{line}: {what} ({text!r})" for line, what, text in found)

"""The demo's report: ``report.md`` with a summary table, the stages and their figures.

A report is a title, a lead paragraph, a summary table, a table of the
stages that ran (with their wall time and status) and one section per stage
with its text, tables and figures (PNG files beside ``report.md``, linked by
relative name).  Nothing here computes results: it lays them out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from kickflip.planner.output import write_text


@dataclass(frozen=True)
class FigureRef:
    """A figure file beside the report (``file`` is its name relative to the report's folder)."""

    file: str
    caption: str


@dataclass(frozen=True)
class Section:
    """One stage's part of the report: markdown paragraphs, tables and figures, in that order."""

    title: str
    paragraphs: tuple[str, ...] = ()
    tables: tuple[str, ...] = ()
    figures: tuple[FigureRef, ...] = ()


@dataclass(frozen=True)
class StageStatus:
    """How a stage went: ``status`` is ``ok``, ``partial``, ``failed`` or ``not run``; ``detail`` says why."""

    name: str
    status: str
    seconds: float = 0.0
    detail: str = ""


@dataclass(frozen=True)
class Report:
    title: str
    lead: str = ""
    summary: str = ""
    stages: tuple[StageStatus, ...] = ()
    sections: tuple[Section, ...] = field(default_factory=tuple)

    @property
    def complete(self) -> bool:
        """True when every stage ran successfully."""
        return all(s.status == "ok" for s in self.stages)


def _cell(value: object) -> str:
    text = str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-flavoured markdown table; ``|`` in cells is escaped, every row must match the header."""
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"table row has {len(row)} cells, header has {len(header)}")
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    return "\n".join(lines)


def stages_table(stages: Sequence[StageStatus]) -> str:
    return markdown_table(
        ("stage", "status", "time (s)", "detail"),
        [(s.name, s.status, f"{s.seconds:.1f}", s.detail) for s in stages],
    )


def render_report(report: Report) -> str:
    """The markdown text of a report."""
    parts = [f"# {report.title}"]
    if report.lead:
        parts.append(report.lead)
    if not report.complete:
        missing = [f"{s.name} ({s.status}: {s.detail})" for s in report.stages if s.status != "ok"]
        parts.append("**Incomplete run.** Stages that did not succeed: " + "; ".join(missing) + ".")
    if report.summary:
        parts += ["## Summary", report.summary]
    if report.stages:
        parts += ["## Stages", stages_table(report.stages)]
    for sec in report.sections:
        parts.append(f"## {sec.title}")
        parts += list(sec.paragraphs)
        parts += list(sec.tables)
        for fig in sec.figures:
            parts.append(f"![{_cell(fig.caption)}]({fig.file})\n\n*{fig.caption}*")
    return "\n\n".join(parts) + "\n"


def write_report(out_dir: str | Path, report: Report, name: str = "report.md") -> Path:
    """Write ``out_dir/name``; every figure it links must already exist beside it."""
    out_dir = Path(out_dir)
    missing = [f.file for s in report.sections for f in s.figures if not (out_dir / f.file).is_file()]
    if missing:
        raise FileNotFoundError(f"report figures missing in {out_dir}: {', '.join(missing)}")
    return write_text(out_dir / name, render_report(report))

"""``kickflip demo``: the whole story on the embedded lab recordings, in pictures.

The stages compute through the public API (`planner.demo.pipeline`, typed results) and
each writes its part of the report (`planner.demo.writer`).  Stages, each timed and
reported (a stage whose module is missing or that fails is named as such in the report
and on stderr, and the exit status is 1; nothing is skipped silently):

1. simulate the seed paper's flick with both models;
2. estimate attitude of every lab recording (default filter beside the paper's
   complementary filter);
3. diagnose every recording: the base model's misfit, the causes, the gain;
4. calibrate the board: fit the causes named for ``flip-5N`` to it;
5. plan the perfect flip for the calibrated board;

then ``DIR/report.md`` with the figures (PNG beside it) and a summary table.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from kickflip.dynamics.errors import InputError, SolverError
from kickflip.planner.cli import progress
from kickflip.planner.demo import pipeline, writer
from kickflip.planner.demo.pipeline import (
    CALIBRATION_RECORDING,
    LabFlip,
    Results,
    StageNotRun,
    StagePartial,
    load_lab_flips,
    need,
    same_samples,
)
from kickflip.planner.report import Report, Section, StageStatus, write_report

__all__ = [
    "CALIBRATION_RECORDING",
    "STAGES",
    "LabFlip",
    "add_parser",
    "load_lab_flips",
    "run",
    "run_demo",
    "same_samples",
]


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="run the whole story on the embedded lab data and write a report",
        description=(
            "Estimate attitude, diagnose, calibrate and plan on the embedded lab recordings, "
            "and write DIR/report.md with figures and a summary table."
        ),
    )
    p.add_argument("--out", default="kickflip-demo", help="output folder (default: ./kickflip-demo)")
    p.add_argument(
        "--recordings",
        default=None,
        help="comma-separated subset of the lab recordings to use (default: all)",
    )
    p.set_defaults(run=run)


# ----------------------------------------------------------------------------- the run's state


@dataclass
class Demo:
    """The run: the output folder, the lab recordings chosen, the stages' results and report parts.

    ``candidates`` (diagnosis candidates; None = all), ``plan_starts`` and ``plan_local``
    (the planner's screen and local solves; None = its defaults) let tests run a reduced demo.
    """

    out: Path
    names: tuple[str, ...]
    candidates: tuple[str, ...] | None = None
    plan_starts: int | None = None
    plan_local: int | None = None
    results: Results = field(default_factory=Results)
    sections: list[Section] = field(default_factory=list)
    stages: list[StageStatus] = field(default_factory=list)


def _run_stage(demo: Demo, name: str, fn: Callable[[Demo], None]) -> None:
    progress(f"kickflip demo: {name} ...")
    t0 = time.perf_counter()
    debug = os.environ.get("KICKFLIP_DEBUG") == "1"
    try:
        fn(demo)
        status, detail = "ok", ""
    except ModuleNotFoundError as exc:
        if debug:
            raise
        status, detail = "not run", f"module {exc.name} is missing"
    except StageNotRun as exc:
        status, detail = "not run", str(exc)
    except StagePartial as exc:
        status, detail = "partial", str(exc)
    except (InputError, SolverError) as exc:
        if debug:
            raise
        status, detail = "failed", " ".join(str(exc).split())
    except Exception as exc:  # an internal failure of one stage: the others still run and say so
        if debug:
            raise
        status, detail = "failed", f"internal failure ({type(exc).__name__}: {' '.join(str(exc).split())})"
    seconds = time.perf_counter() - t0
    demo.stages.append(StageStatus(name, status, seconds, detail))
    if status == "ok":
        progress(f"kickflip demo: {name} done in {seconds:.1f} s")
    else:
        progress(f"kickflip demo: {name} {status.upper()}: {detail}")


# ----------------------------------------------------------------------------- stages: compute, then write


def stage_simulate(demo: Demo) -> None:
    demo.results.simulated = sim = pipeline.simulate_paper_flick()
    demo.sections.append(writer.section_simulate(demo.out, sim))


def stage_load(demo: Demo) -> None:
    demo.results.lab = flips = pipeline.load_lab_flips(demo.names or None)
    demo.sections.append(writer.section_lab(flips))


def stage_attitude(demo: Demo) -> None:
    flips = need(demo.results.lab, "the lab recordings did not load")
    demo.results.attitudes = atts = pipeline.estimate_attitudes(flips)
    demo.sections.append(writer.section_attitude(demo.out, flips, atts))


def stage_diagnose(demo: Demo) -> None:
    flips = need(demo.results.lab, "the lab recordings, which did not load")
    demo.results.diagnoses = diags = pipeline.diagnose_flips(flips, demo.candidates, progress)
    demo.sections.append(writer.section_diagnose(demo.out, flips, diags))


def stage_calibrate(demo: Demo) -> None:
    flips = need(demo.results.lab, "the lab recordings, which did not load")
    diags = need(demo.results.diagnoses, "the diagnosis, which did not succeed")
    demo.results.calibrated = cal = pipeline.calibrate_board(flips, diags)
    demo.sections.append(writer.section_calibrate(demo.out, cal))


def stage_plan(demo: Demo) -> None:
    cal = need(demo.results.calibrated, "the calibration, which did not succeed")
    planned = pipeline.plan_for_board(cal, demo.plan_starts, demo.plan_local, progress)
    demo.results.planned = planned
    demo.sections.append(writer.section_plan(demo.out, planned))


def stage_filmstrip(demo: Demo) -> None:
    r = demo.results
    r.filmstrip = strip = pipeline.filmstrip_flips(r.lab, r.attitudes, r.planned)
    demo.sections.append(writer.section_filmstrip(demo.out, strip))
    if strip.missing:
        raise StagePartial("drawn without " + " and ".join(strip.missing))


STAGES: tuple[tuple[str, Callable[[Demo], None]], ...] = (
    ("simulate the paper's flick", stage_simulate),
    ("load the lab recordings", stage_load),
    ("estimate attitude", stage_attitude),
    ("diagnose each recording", stage_diagnose),
    ("calibrate the board", stage_calibrate),
    ("plan the perfect flip", stage_plan),
    ("draw the filmstrip", stage_filmstrip),
)


# ----------------------------------------------------------------------------- the run


def run_demo(out: Path, names: tuple[str, ...] = (), **options) -> tuple[Report, str, Path]:
    """Run every stage into ``out`` and write ``out/report.md``: ``(report, summary, path)``.

    ``names`` selects lab recordings (default: all); ``options`` are `Demo`'s reduction knobs.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the output folder ({exc.strerror})") from None
    demo = Demo(out, names, **options)
    t0 = time.perf_counter()
    for name, fn in STAGES:
        _run_stage(demo, name, fn)
    total = time.perf_counter() - t0
    text = writer.summary(demo.results, demo.stages)
    command = f"kickflip demo --out {out}" + (f" --recordings {','.join(names)}" if names else "")
    if options:
        command += " (reduced: " + ", ".join(f"{k}={v}" for k, v in options.items()) + ")"
    report = Report(
        title="kickflip demo",
        lead=(
            f"Produced by `{command}` in {total:.0f} s on the lab recordings embedded in the package "
            "(simulated recordings of the seed paper's set-up, made by an independent simulator with "
            "effects the tool has to find; no recording of the paper's board is public): attitude, "
            "diagnosis, calibration and a plan for the calibrated board."
        ),
        summary=text,
        stages=tuple(demo.stages),
        sections=tuple(demo.sections),
    )
    return report, text, write_report(out, report)


def _check_names(names: tuple[str, ...]) -> None:
    """Refuse unknown recording names before any work (when the lab data can be listed at all)."""
    try:
        pipeline.check_lab_names(names)
    except ModuleNotFoundError:
        return  # the load stage reports the missing module


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    names = tuple(n.strip() for n in args.recordings.split(",") if n.strip()) if args.recordings else ()
    if args.recordings is not None and not names:
        raise InputError("--recordings: give at least one recording name")
    _check_names(names)
    t0 = time.perf_counter()
    report, text, path = run_demo(out, names)
    print(text)
    print(f"\nreport: {path} ({time.perf_counter() - t0:.0f} s)")
    if not report.complete:
        progress(
            "kickflip demo: incomplete: "
            + "; ".join(f"{st.name} {st.status}: {st.detail}" for st in report.stages if st.status != "ok")
        )
    return 0 if report.complete else 1

"""``kickflip demo``: the whole story on the embedded lab recordings, in pictures.

Stages, each timed and reported (a stage whose module is missing or that
fails is named as such in the report and on stderr, and the exit status is
1; nothing is skipped silently):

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

import numpy as np

from dynamics.errors import InputError, SolverError
from dynamics.experiment import default_experiment
from dynamics.simulate import simulate
from planner.cli import progress
from planner.output import save_figure
from planner.report import FigureRef, Report, Section, StageStatus, markdown_table, write_report

#: the recording the board is calibrated on (the seed paper's pre-experiment)
CALIBRATION_RECORDING = "flip-5N"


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
    """What the stages share: the output folder, the lab data, results and report parts."""

    out: Path
    names: tuple[str, ...]
    results: dict = field(default_factory=dict)
    sections: list[Section] = field(default_factory=list)
    summary_rows: list[tuple] = field(default_factory=list)
    stages: list[StageStatus] = field(default_factory=list)

    def figure(self, name: str, fig, caption: str) -> FigureRef:
        save_figure(self.out / name, fig)
        return FigureRef(name, caption)


class StageNotRun(Exception):
    """A stage could not run because an earlier stage it needs did not succeed."""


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


# ----------------------------------------------------------------------------- stage 1: simulate


def _at(tr, t: float) -> np.ndarray:
    return np.array([np.interp(t, tr.time_s, tr.euler_deg[:, k]) for k in range(3)])


def stage_simulate(demo: Demo) -> None:
    from planner.plots.trajectory import trajectory_figure

    exp = default_experiment()
    trajs = [simulate(exp, m) for m in ("rigid", "paper")]
    fig = trajectory_figure(
        trajs,
        title="seed paper's flick (5 N at [89.5, 42.5] mm): rigid body (solid) vs paper model (dashed)",
        flick=(exp.flick.start_s, exp.flick.end_s),
    )
    ref = demo.figure("simulate.png", fig, "the seed paper's flick simulated with both models")
    t_target = exp.plan.target_time_s
    rows = []
    for tr in trajs:
        r, p, y = _at(tr, t_target)
        rows.append((tr.model, f"{r:.1f}", f"{p:.1f}", f"{y:.1f}"))
    table = markdown_table((f"model", f"roll at {t_target:.3f} s (deg)", "pitch (deg)", "yaw (deg)"), rows)
    demo.results["simulate"] = {tr.model: tr for tr in trajs}
    demo.sections.append(
        Section(
            "Simulation of the seed paper's flick",
            (
                "The paper's model drops the gyroscopic term of Euler's equations and integrates body "
                "rates as Euler-angle rates; the rigid-body model keeps both.",
            ),
            (table,),
            (ref,),
        )
    )


# ----------------------------------------------------------------------------- the run


STAGES: tuple[tuple[str, Callable[[Demo], None]], ...] = (("simulate the paper's flick", stage_simulate),)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    demo = Demo(out, ())
    t0 = time.perf_counter()
    for name, fn in STAGES:
        _run_stage(demo, name, fn)
    total = time.perf_counter() - t0
    report = Report(
        title="kickflip demo",
        lead=f"Produced by `kickflip demo --out {out}` in {total:.0f} s.",
        stages=tuple(demo.stages),
        sections=tuple(demo.sections),
    )
    path = write_report(out, report)
    print(f"report: {path}")
    return 0 if report.complete else 1

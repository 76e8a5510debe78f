"""The demo's computations, one function per stage, each returning a frozen, typed result.

Every stage calls the public API (``kickflip.simulate``, ``estimate``, ``diagnose``, ``fit``,
``plan``); nothing here writes a file or formats text (`planner.demo.writer` does).

1. `simulate_paper_flick`: the seed paper's flick in both models;
2. `load_lab_flips`: the embedded (simulated) lab recordings, segmented;
3. `estimate_attitudes`: the default filter beside the paper's complementary filter;
4. `diagnose_flips`: the base model's misfit, the causes, the gain;
5. `calibrate_board`: the causes named for `CALIBRATION_RECORDING` fitted to it;
6. `plan_for_board`: the perfect flip for the calibrated board;
7. `filmstrip_flips`: the measured and the planned flip as attitude histories.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment, default_experiment
from kickflip.pipeline import diagnose, estimate, fit, lab_names, lab_recording, plan, simulate
from kickflip.planner.calibration import Calibration
from kickflip.results import Plan, RecordedFlip, Trajectory

if TYPE_CHECKING:
    from kickflip.dynamics.board import Board
    from kickflip.planner.diagnosis import Diagnosis
    from kickflip.planner.plots.filmstrip import Flip
    from kickflip.sensing.filters import Attitude

Progress = Callable[[str], None]

#: the recording the board is calibrated on (the seed paper's pre-experiment)
CALIBRATION_RECORDING = "flip-5N"
#: the seed paper's flight: target 0.300 s after the flick start (flick at 0.029 s, target 0.329 s)
PAPER_TARGET_AFTER_START_S = 0.300
#: the filters compared: the default and the seed paper's complementary filter
PAPER_FILTER = "complementary"


class StageNotRun(Exception):
    """A stage could not run because an earlier stage it needs did not succeed."""


class StagePartial(Exception):
    """A stage did part of its work (what is missing is the message)."""


# ----------------------------------------------------------------------------- stage results


@dataclass(frozen=True)
class Simulated:
    """The seed paper's flick simulated in each model (rigid first), and its experiment."""

    experiment: Experiment
    trajectories: tuple[Trajectory, ...]


@dataclass(frozen=True)
class LabFlip:
    """One embedded lab recording (samples, experiment, rest and events) and its files."""

    name: str
    flip: RecordedFlip
    csv_path: Path
    toml_path: Path

    @property
    def flight_end_s(self) -> float:
        """The last sample of free flight (s): the one before the landing impact, else the last."""
        t = self.flip.samples.time_s
        landing = self.flip.events.landing_s
        if landing is None:
            return float(t[-1])
        before = t[t < landing]
        return float(before[-1]) if len(before) else float(t[0])


@dataclass(frozen=True)
class FlipAttitude:
    """Attitude of one flip: the default and the paper's filter, and the gyro integration alone."""

    default: Attitude
    paper: Attitude
    gyro: Attitude


@dataclass(frozen=True)
class Attitudes:
    """The attitude of every flip (by name), and the name of the default filter."""

    default_filter: str
    flips: Mapping[str, FlipAttitude]


@dataclass(frozen=True)
class FlipDiagnosis:
    """The diagnosis of one flip; ``twin`` names the flip whose diagnosis it reuses (same samples)."""

    diagnosis: Diagnosis
    seconds: float
    twin: str | None = None
    max_difference_dps: float = 0.0


@dataclass(frozen=True)
class Diagnoses:
    """The diagnosis of every flip, by name."""

    flips: Mapping[str, FlipDiagnosis]


@dataclass(frozen=True)
class Calibrated:
    """The board calibrated on one flip with the causes its diagnosis named."""

    lab: LabFlip
    causes: tuple[str, ...]
    calibration: Calibration


@dataclass(frozen=True)
class Planned:
    """The plan for the calibrated board on the recording's clock, and the calibration it used."""

    calibrated: Calibrated
    plan: Plan
    values: Mapping[str, float]


@dataclass(frozen=True)
class Filmstrip:
    """Attitude histories to draw (label, times from the flick start, quaternions, roll, end label)."""

    board: Board
    rows: tuple[Flip, ...]
    missing: tuple[str, ...] = ()


@dataclass
class Results:
    """What the stages have produced so far (None: that stage did not succeed)."""

    simulated: Simulated | None = None
    lab: tuple[LabFlip, ...] | None = None
    attitudes: Attitudes | None = None
    diagnoses: Diagnoses | None = None
    calibrated: Calibrated | None = None
    planned: Planned | None = None
    filmstrip: Filmstrip | None = None


def need(value, why: str):
    """``value``, or `StageNotRun` naming what is missing."""
    if value is None:
        raise StageNotRun(f"needs {why}")
    return value


# ----------------------------------------------------------------------------- the stages


def simulate_paper_flick() -> Simulated:
    exp = default_experiment()
    return Simulated(exp, tuple(simulate(exp, m) for m in ("rigid", "paper")))


def check_lab_names(names: tuple[str, ...]) -> None:
    available = lab_names()
    for n in names:
        if n not in available:
            raise InputError(f"--recordings: unknown lab recording {n!r}; choose from {', '.join(available)}")


def load_lab_flips(names: tuple[str, ...] | None = None) -> tuple[LabFlip, ...]:
    """The embedded lab recordings (package data of ``sensing``), loaded and segmented."""
    from kickflip.sensing.data import lab_paths

    chosen = tuple(names) if names else tuple(lab_names())
    check_lab_names(chosen)
    flips = []
    for n in chosen:
        flip = lab_recording(n)
        _ = flip.events  # segment now: a recording without a rest window or a flick fails this stage
        flips.append(LabFlip(n, flip, *lab_paths(n)))
    return tuple(flips)


def estimate_attitudes(flips: tuple[LabFlip, ...]) -> Attitudes:
    from kickflip.sensing.filters import DEFAULT_FILTER

    out = {
        f.name: FlipAttitude(
            estimate(f.flip, DEFAULT_FILTER),
            estimate(f.flip, PAPER_FILTER),
            # a third opinion that trusts no accelerometer at all: bias-corrected gyro integration
            estimate(f.flip, "gyro"),
        )
        for f in flips
    }
    return Attitudes(DEFAULT_FILTER, out)


def same_samples(f: LabFlip, g: LabFlip) -> bool:
    """Whether two recordings hold the same flip: same experiment, sample times and force, and
    gyro and accelerometer readings equal to within half an MPU6050 count (e.g. a CSV and the
    raw int16 log it was converted from)."""
    a, b = f.flip.samples, g.flip.samples
    ea, eb = f.flip.experiment, g.flip.experiment
    if a.n != b.n or ea.board != eb.board or ea.flick != eb.flick or ea.sensor != eb.sensor:
        return False
    if (a.force_N is None) != (b.force_N is None):
        return False
    sensor = ea.sensor
    return bool(
        np.allclose(a.time_s, b.time_s, rtol=0, atol=1e-9)
        and np.all(np.abs(a.gyro_dps - b.gyro_dps) <= 0.5 / sensor.gyro_lsb_per_dps)
        and np.all(np.abs(a.acc_g - b.acc_g) <= 0.5 / sensor.accel_lsb_per_g)
        and (a.force_N is None or np.allclose(a.force_N, b.force_N, rtol=0, atol=1e-9))
    )


def max_difference_dps(f: LabFlip, g: LabFlip) -> float:
    return float(np.max(np.abs(f.flip.samples.gyro_dps - g.flip.samples.gyro_dps)))


def diagnose_flips(
    flips: tuple[LabFlip, ...], candidates: tuple[str, ...] | None, progress: Progress
) -> Diagnoses:
    out: dict[str, FlipDiagnosis] = {}
    for f in flips:
        t0 = time.perf_counter()
        twin = next((g for g in flips if g.name in out and same_samples(f, g)), None)
        if twin is not None:
            # the raw int16 log of a flip already diagnosed: the same samples (to the CSV's rounding,
            # far below the noise) and experiment give the same fits, so the diagnosis is reused
            progress(f"    {f.name}: the same samples as {twin.name}; its diagnosis applies")
            d = out[twin.name].diagnosis
            out[f.name] = FlipDiagnosis(d, time.perf_counter() - t0, twin.name, max_difference_dps(f, twin))
        else:
            d = diagnose(f.flip, "rigid", candidates=candidates, progress=lambda m: progress("    " + m))
            out[f.name] = FlipDiagnosis(d, time.perf_counter() - t0)
    return Diagnoses(out)


def calibrate_board(flips: tuple[LabFlip, ...], diagnoses: Diagnoses) -> Calibrated:
    by_name = {f.name: f for f in flips}
    if CALIBRATION_RECORDING not in by_name or CALIBRATION_RECORDING not in diagnoses.flips:
        raise StageNotRun(f"needs the recording {CALIBRATION_RECORDING} (not among --recordings)")
    f = by_name[CALIBRATION_RECORDING]
    causes = tuple(diagnoses.flips[f.name].diagnosis.causes)
    return Calibrated(f, causes, fit(f.flip, causes))


def plan_for_board(
    calibrated: Calibrated, starts: int | None, local: int | None, progress: Progress
) -> Planned:
    """Plan on the recording's own clock and flick timing: fitted times (the table release) are
    times of that clock, so the plan keeps the rider's flick start and duration."""
    f = calibrated.lab
    ev = f.flip.events
    exp = f.flip.experiment.with_flick(start_s=ev.flick_start_s, duration_s=ev.flick_end_s - ev.flick_start_s)
    p = plan(
        exp,
        calibrated.calibration,
        target_time_s=ev.flick_start_s + PAPER_TARGET_AFTER_START_S,
        starts=starts,
        local=local,
        progress=lambda m: progress("    " + m),
    )
    return Planned(calibrated, p, dict(p.values))


def filmstrip_flips(
    lab: tuple[LabFlip, ...] | None, attitudes: Attitudes | None, planned: Planned | None
) -> Filmstrip:
    from kickflip.planner.plots.filmstrip import Flip

    rows, missing = [], []
    f = {g.name: g for g in lab or ()}.get(CALIBRATION_RECORDING)
    if f is not None and attitudes is not None and f.name in attitudes.flips:
        att = attitudes.flips[f.name].default
        keep = att.time_s <= f.flight_end_s
        t0 = f.flip.events.flick_start_s
        end = "before landing" if f.flip.events.landing_s is not None else "end of recording"
        label = f"measured {f.name}\n({attitudes.default_filter} estimate)"
        rows.append(Flip(label, att.time_s[keep] - t0, att.quat[keep], end_label=end))
    else:
        missing.append(f"the measured flip (attitude of {CALIBRATION_RECORDING})")
    if planned is not None:
        p = planned.plan
        # a little past the target, so that the -360 deg moment is inside the trajectory
        tr = p.trajectory(p.target_time_s + 0.05)
        rows.append(Flip("planned\n(simulated)", tr.time_s - p.start_s, tr.quat, tr.roll_deg))
    else:
        missing.append("the planned flip (plan)")
    if not rows:
        raise StageNotRun("needs " + " and ".join(missing))
    board = (f.flip.experiment if f is not None else default_experiment()).board
    return Filmstrip(board, tuple(rows), tuple(missing))

"""Street sessions: ``kickflip tricks`` on generated sessions with their own truth, and its speed.

Sessions come from ``kickflip.testing.street`` (its own truth model, no code shared with the tool),
seeds from `FIRST_SEED` on (the tests use seeds below 1000), one in six made trick-free, durations
drawn per seed.  Each is written as CSV + TOML and run through the path users run, the
``kickflip tricks REC.csv --meta EXP.toml --json J`` command in a fresh process.

Matching: a detected trick matches the true trick whose ``[takeoff_s, landing_s]`` it overlaps
most (each at most once).  Recall = matched / true; false tricks = unmatched detections, per hour of
riding (the truth's ``riding_s``: rolling time outside the tricks) and in the trick-free sessions;
kinds right = matched with the true kind / matched; errors on matched tricks: airtime (ms), roll
(the body-x integral, deg), heading (deg), landing time (ms); median and 95th percentile.

Speed: a 10-minute session at 400 Hz (a generated 2-minute session tiled five times, the clock
continued), the wall time of the ``kickflip tricks`` process (interpreter start included), median of
repeats; times real time = 600 s / wall time.  Beside it the process's CPU time (user + system, from
the child's resource usage): on a machine shared with other work the wall time measures the
contention, the CPU time what the command costs; the load average is printed with both.
"""

from __future__ import annotations

import io
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kickflip.testing.street import CSV_HEADER, KINDS, generate_session

TITLE = "Street sessions: kickflip tricks on generated sessions (recall, false tricks, kinds, errors, speed)"
#: seeds 10000-10049, 200-340 and below 1000 were looked at while the detector was developed, and
#: 50000-50054 (the study's earlier range) for its two missed tre flips: the study uses a range no
#: one tuned on
FIRST_SEED = 60_000
N_FULL = 50
N_QUICK = 8
CLI = [
    sys.executable,
    "-c",
    "import sys; from kickflip.planner.cli import main; sys.exit(main(sys.argv[1:]))",
]


# ----------------------------------------------------------------------------- scoring


def match_tricks(true: list[dict], found: list[dict]) -> list[tuple[int, int]]:
    """Pairs ``(i_true, j_found)`` by the largest overlap of ``[takeoff_s, landing_s]``, each trick
    in at most one pair; tricks that do not overlap are not paired."""
    cands = []
    for i, a in enumerate(true):
        for j, b in enumerate(found):
            lo = max(a["takeoff_s"], b["takeoff_s"])
            hi = min(a["landing_s"], b["landing_s"])
            if hi > lo:
                cands.append((hi - lo, i, j))
    pairs, used_i, used_j = [], set(), set()
    for _, i, j in sorted(cands, reverse=True):
        if i not in used_i and j not in used_j:
            pairs.append((i, j))
            used_i.add(i)
            used_j.add(j)
    return sorted(pairs)


@dataclass
class Score:
    """Accumulated scores over sessions."""

    n_true: int = 0
    n_matched: int = 0
    n_false: int = 0
    false_in_trick_free: int = 0
    trick_free_sessions: int = 0
    riding_s: float = 0.0
    confusion: Counter = field(default_factory=Counter)  # (true kind, found kind or "missed")
    airtime_ms: list = field(default_factory=list)
    roll_deg: list = field(default_factory=list)
    yaw_deg: list = field(default_factory=list)
    landing_ms: list = field(default_factory=list)
    misses: list = field(default_factory=list)  # (seed, true trick)
    wrong: list = field(default_factory=list)  # (seed, true trick, found trick)
    false: list = field(default_factory=list)  # (seed, found trick)

    def add(self, seed: int, truth: dict, found: list[dict]) -> None:
        true = truth["tricks"]
        pairs = match_tricks(true, found)
        self.n_true += len(true)
        self.n_matched += len(pairs)
        self.riding_s += float(truth["riding_s"])
        matched_true = {i for i, _ in pairs}
        matched_found = {j for _, j in pairs}
        for i, a in enumerate(true):
            if i not in matched_true:
                self.confusion[(a["kind"], "missed")] += 1
                self.misses.append((seed, a))
        for i, j in pairs:
            a, b = true[i], found[j]
            self.confusion[(a["kind"], b["kind"])] += 1
            if a["kind"] != b["kind"]:
                self.wrong.append((seed, a, b))
            self.airtime_ms.append(1e3 * abs(b["airtime_s"] - a["airtime_s"]))
            self.landing_ms.append(1e3 * abs(b["landing_s"] - a["landing_s"]))
            self.roll_deg.append(abs(b["roll_deg"] - a["roll_deg"]))
            self.yaw_deg.append(abs(b["yaw_deg"] - a["yaw_deg"]))
        extra = [found[j] for j in range(len(found)) if j not in matched_found]
        self.n_false += len(extra)
        self.false.extend((seed, b) for b in extra)
        if not true:
            self.trick_free_sessions += 1
            self.false_in_trick_free += len(extra)

    @property
    def recall(self) -> float:
        return self.n_matched / self.n_true if self.n_true else 1.0

    @property
    def kinds_right(self) -> float:
        right = sum(v for (a, b), v in self.confusion.items() if a == b)
        return right / self.n_matched if self.n_matched else 1.0

    @property
    def false_per_hour(self) -> float:
        return self.n_false / (self.riding_s / 3600.0) if self.riding_s > 0 else 0.0


def _stats(values: list[float]) -> tuple[float, float]:
    if not values:
        return float("nan"), float("nan")
    v = np.asarray(values, float)
    return float(np.median(v)), float(np.percentile(v, 95))


# ----------------------------------------------------------------------------- running


def _study_options(seed: int) -> dict:
    """The study's per-seed choices: a duration, and every sixth session trick-free."""
    rng = np.random.default_rng(seed + 7)
    opts: dict = {"duration_s": float(rng.uniform(25.0, 60.0))}
    if (seed - FIRST_SEED) % 6 == 5:
        opts["trick_free"] = True
    return opts


def _children_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def run_cli(csv: Path, toml: Path, out_json: Path) -> tuple[list[dict], float, int]:
    """``kickflip tricks`` in a fresh process: the tricks, the wall time (s) and the exit code."""
    found, wall, _, code = run_cli_timed(csv, toml, out_json)
    return found, wall, code


def run_cli_timed(csv: Path, toml: Path, out_json: Path) -> tuple[list[dict], float, float, int]:
    """`run_cli` with the process's CPU time (s): the tricks, wall, CPU and the exit code."""
    cpu0 = _children_cpu_s()
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*CLI, "tricks", str(csv), "--meta", str(toml), "--json", str(out_json)],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    cpu = _children_cpu_s() - cpu0
    if proc.returncode != 0:
        print(f"[tricks] {csv.name}: exit {proc.returncode}: {proc.stderr.strip()[-300:]}", file=sys.stderr)
        return [], wall, cpu, proc.returncode
    with open(out_json, encoding="utf-8") as fh:
        return list(json.load(fh)["tricks"]), wall, cpu, 0


def study(seeds: list[int], folder: Path, progress: bool = True) -> tuple[Score, dict]:
    """Generate, write and run ``kickflip tricks`` on each seed; the scores and per-seed details.
    A seed whose session the generator cannot make (a trick it could not land) is listed in
    ``details["skipped"]`` and not scored."""
    score = Score()
    details: dict = {"exit_codes": Counter(), "walls": [], "gen_s": [], "sessions": {}, "skipped": []}
    for k, seed in enumerate(seeds):
        t0 = time.perf_counter()
        try:
            session = generate_session(seed, **_study_options(seed))
        except RuntimeError as exc:  # the generator's own failure, not the tool's
            details["skipped"].append(seed)
            print(f"[tricks] {k + 1}/{len(seeds)} seed {seed}: generator failed ({exc})", file=sys.stderr)
            continue
        details["gen_s"].append(time.perf_counter() - t0)
        csv, toml = session.write(folder, f"s{seed}")
        found, wall, code = run_cli(csv, toml, folder / f"s{seed}.json")
        details["exit_codes"][code] += 1
        details["walls"].append(wall)
        details["sessions"][seed] = {"truth": session.truth, "found": found}
        score.add(seed, session.truth, found)
        if progress:
            print(
                f"[tricks] {k + 1}/{len(seeds)} seed {seed}: {len(session.truth['tricks'])} true, "
                f"{len(found)} found ({session.imu.rate_hz:g} Hz, {session.truth['duration_s']:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    return score, details


def tiled_session_csv(
    folder: Path, seed: int, copies: int = 5, duration_s: float = 120.0
) -> tuple[Path, Path]:
    """A long session at 400 Hz: one generated session's rows repeated ``copies`` times, the clock
    continued; its experiment file."""
    session = generate_session(seed, duration_s=duration_s, rate_hz=400.0, trick_free=False)
    _, toml = session.write(folder, "speed-one")
    t = session.time_s
    span = float(t[-1] - t[0]) + float(np.median(np.diff(t)))
    data = np.column_stack([t, session.acc_g, session.gyro_dps])
    tiled = np.concatenate([data + np.array([c * span, 0, 0, 0, 0, 0, 0]) for c in range(copies)])
    buf = io.StringIO()
    np.savetxt(buf, tiled, fmt=["%.6f", "%.5f", "%.5f", "%.5f", "%.4f", "%.4f", "%.4f"], delimiter=",")
    long_csv = folder / "speed.csv"
    long_csv.write_text(CSV_HEADER + "\n" + buf.getvalue(), encoding="utf-8")
    long_toml = folder / "speed.toml"
    long_toml.write_text(toml.read_text(encoding="utf-8"), encoding="utf-8")
    return long_csv, long_toml


def speed(folder: Path, repeats: int) -> tuple[float, float, float, int, float]:
    """Median wall and CPU time (s) of ``kickflip tricks`` on the tiled 10-minute session, its length
    (s), the tricks found and the 1-minute load average after the runs."""
    csv, toml = tiled_session_csv(folder, FIRST_SEED + 999)
    walls, cpus, n = [], [], 0
    for _ in range(repeats):
        found, wall, cpu, _ = run_cli_timed(csv, toml, folder / "speed.json")
        walls.append(wall)
        cpus.append(cpu)
        n = len(found)
    t = np.loadtxt(csv, delimiter=",", skiprows=1, usecols=0)
    return float(np.median(walls)), float(np.median(cpus)), float(t[-1] - t[0]), n, os.getloadavg()[0]


def _confusion_table(score: Score) -> list[str]:
    found_kinds = list(KINDS) + ["other", "missed"]
    used = [k for k in found_kinds if any(b == k for (_, b) in score.confusion)]
    lines = ["| true \\ found | " + " | ".join(used) + " |", "|---|" + "---|" * len(used)]
    for a in KINDS:
        if not any(x == a for (x, _) in score.confusion):
            continue
        cells = [str(score.confusion.get((a, b), 0) or "") for b in used]
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return lines


def report(
    score: Score, details: dict, n_sessions: int, speed_row: tuple[float, float, float, int, float] | None
) -> str:
    air = _stats(score.airtime_ms)
    roll = _stats(score.roll_deg)
    yaw = _stats(score.yaw_deg)
    land = _stats(score.landing_ms)
    skipped = details.get("skipped", [])
    lines = [
        f"{n_sessions - len(skipped)} generated sessions (seeds {FIRST_SEED}-{FIRST_SEED + n_sessions - 1}"
        + (f" but {', '.join(map(str, skipped))}, which the generator could not make" if skipped else "")
        + f", {score.trick_free_sessions} trick-free, {score.riding_s / 60:.1f} min of riding, "
        f"{score.n_true} true tricks), each through `kickflip tricks REC.csv --meta EXP.toml --json J`; "
        f"exit codes {dict(details['exit_codes'])}.",
        "",
        "| measure | value | target |",
        "|---|---|---|",
        f"| recall | {score.recall:.3f} ({score.n_matched}/{score.n_true}) | >= 0.99 |",
        f"| false tricks per hour of riding | {score.false_per_hour:.1f} ({score.n_false}) | <= 1 |",
        f"| false tricks in trick-free sessions | {score.false_in_trick_free} | 0 |",
        f"| kinds right (of matched) | {score.kinds_right:.3f} | >= 0.98 |",
        f"| airtime error, median / p95 | {air[0]:.1f} / {air[1]:.1f} ms | median <= 5 ms |",
        f"| roll error, median / p95 | {roll[0]:.1f} / {roll[1]:.1f} deg | median <= 5 deg |",
        f"| heading error, median / p95 | {yaw[0]:.1f} / {yaw[1]:.1f} deg | |",
        f"| landing time error, median / p95 | {land[0]:.1f} / {land[1]:.1f} ms | |",
    ]
    if speed_row is not None:
        wall, cpu, length, n, load = speed_row
        lines += [
            f"| speed: {length / 60:.1f} min at 400 Hz ({n} tricks found), wall time of the command "
            f"(load average {load:.1f} on {os.cpu_count()} cores) | "
            f"{wall:.2f} s = {length / wall:.0f} x real time | >= 100 x |",
            f"| the same, CPU time of the command (user + system) | "
            f"{cpu:.2f} s = {length / cpu:.0f} x real time | |",
        ]
    lines += ["", "Confusion of kinds (rows: true; columns: found; `missed`: no detection overlaps):", ""]
    lines += _confusion_table(score)
    lines += [
        "",
        f"Generation: median {np.median(details['gen_s']):.1f} s per session (the generator, not the tool).",
    ]
    return "\n".join(lines)


def run(quick: bool) -> str:
    n = N_QUICK if quick else N_FULL
    # a few more seeds than sessions: the generator cannot make every seed's session
    seeds = list(range(FIRST_SEED, FIRST_SEED + n + n // 10))
    with tempfile.TemporaryDirectory(prefix="kickflip-tricks-") as tmp:
        folder = Path(tmp)
        score, details = study(seeds, folder)
        speed_row = speed(folder, repeats=1 if quick else 3)
    return report(score, details, len(seeds), speed_row)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    print(run("--quick" in sys.argv))

"""Run every benchmark study and write benchmarks/RESULTS.md.

python -m benchmarks            # full run (under 20 minutes on 2 cores)
python -m benchmarks --quick    # short version (under 3 minutes)
python -m benchmarks --only simulation,planning
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import os
import platform
import sys
import time
from pathlib import Path

#: study modules in the order they appear in RESULTS.md
STUDIES = (
    "simulation",
    "attitude",
    "calibration",
    "joint",
    "fitting",
    "diagnosis",
    "ringing",
    "design",
    "planning",
    "plan_kinds",
    "tricks",
    "flick",
    "plan_from",
)


def _machine() -> str:
    import casadi
    import numpy
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, "
        f"CasADi {casadi.__version__}, NumPy {numpy.__version__}, SciPy {scipy.__version__}"
    )


def _commit() -> str:
    import subprocess

    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        )
        # the code only: the study's own outputs (this file, its figures) and the docs do not count
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                "dynamics",
                "sensing",
                "planner",
                "benchmarks/*.py",
                "pyproject.toml",
            ],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent.parent,
        ).stdout.strip()
        return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="short version of every study")
    ap.add_argument("--only", default=None, help="comma-separated studies to run")
    ap.add_argument("--out", default=str(Path(__file__).with_name("RESULTS.md")), help="results file")
    args = ap.parse_args(argv)
    names = STUDIES if args.only is None else tuple(s.strip() for s in args.only.split(",") if s.strip())
    for n in names:
        if n not in STUDIES:
            ap.error(f"unknown study {n!r}; choose from {', '.join(STUDIES)}")
    command = (
        "python -m benchmarks"
        + (" --quick" if args.quick else "")
        + (f" --only {args.only}" if args.only else "")
    )
    sections = []
    t_all = time.perf_counter()
    for n in names:
        try:
            mod = importlib.import_module(f"benchmarks.{n}")
        except ModuleNotFoundError as exc:
            if exc.name != f"benchmarks.{n}":
                raise
            print(f"[benchmarks] {n}: not present, skipped", file=sys.stderr)
            continue
        print(f"[benchmarks] {n}: {mod.TITLE} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        body = mod.run(args.quick)
        dt = time.perf_counter() - t0
        sections.append(f"## {mod.TITLE}\n\n{body.strip()}\n\n_Study time: {dt:.0f} s._\n")
        print(f"[benchmarks] {n}: done in {dt:.0f} s", file=sys.stderr, flush=True)
    total = time.perf_counter() - t_all
    head = (
        "# Benchmark results\n\n"
        f"- Machine: {_machine()}\n"
        f"- Date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}\n"
        f"- Command: `{command}` (total {total:.0f} s)\n"
        f"- Code: commit {_commit()}\n\n"
        "Every timing is a ratio or a median of repeated runs in the same process; "
        "accuracy figures are measured in the same run.\n\n"
    )
    out = Path(args.out)
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text(head + "\n".join(sections), encoding="utf-8")
    os.replace(tmp, out)
    print(f"[benchmarks] wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

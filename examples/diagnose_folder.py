"""Diagnose every recording in a folder: what the base model lacks on each, in one table.

    python examples/diagnose_folder.py FOLDER [--baseline rigid|paper]

Every ``*.csv`` in FOLDER with its experiment file beside it (``flip.csv`` -> ``flip.toml``)
is diagnosed; a recording that cannot be read or fitted is listed with the reason, and the others
still run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import kickflip


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--baseline", choices=("rigid", "paper"), default="rigid")
    args = parser.parse_args(argv)
    paths = sorted(args.folder.glob("*.csv"))
    if not paths:
        print(f"{args.folder}: no recordings (*.csv)", file=sys.stderr)
        return 2
    print("| recording | causes | base rms (deg/s) | extended rms (deg/s) | not identifiable |")
    print("|---|---|---|---|---|")
    failed = 0
    for path in paths:
        try:
            d = kickflip.diagnose(kickflip.load_recording(path), args.baseline)
        except (kickflip.InputError, kickflip.SolverError) as exc:
            failed += 1
            print(f"| {path.name} | failed: {exc} | | | |")
            continue
        unclear = "; ".join(" / ".join(c.effects) for c in d.not_identifiable) or "-"
        causes = ", ".join(d.causes) or "none"
        print(f"| {path.name} | {causes} | {d.baseline_rms_dps:.2f} | {d.extended_rms_dps:.2f} | {unclear} |")
    return 1 if failed == len(paths) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

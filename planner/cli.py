"""The ``kickflip`` command: argparse subcommands, one module each.

Exit status: 0 on success, 2 on bad input or usage (one line
``kickflip: error: ...`` on stderr, no traceback), 1 on an internal or
solver failure.  Set ``KICKFLIP_DEBUG=1`` to see tracebacks.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from functools import cache

from kickflip.dynamics.errors import InputError, SolverError

#: subcommand -> module in planner.commands providing ``add_parser`` and ``run``
COMMANDS: dict[str, str] = {
    "plan": "kickflip.planner.commands.plan",
    "sweep": "kickflip.planner.commands.sweep",
    "simulate": "kickflip.planner.commands.simulate",
    "demo": "kickflip.planner.commands.demo",
    "estimate": "kickflip.planner.commands.estimate",
    "report": "kickflip.planner.commands.report",
    "diagnose": "kickflip.planner.commands.diagnose",
    "fit": "kickflip.planner.commands.fit",
    "tricks": "kickflip.planner.commands.tricks",
    "design": "kickflip.planner.commands.design",
    "flick": "kickflip.planner.commands.flick",
}


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{self.prog.split()[-1] if ' ' in self.prog else 'usage'}: {message}")


@cache
def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or of ``only`` that one (a command line naming its subcommand
    imports that module alone: a short command does not pay for importing the planner); built once
    per process."""
    parser = _Parser(
        prog="kickflip",
        description="Skateboard kickflip simulation, estimation, calibration, diagnosis and planning.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, module in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(module).add_parser(sub, name)
    return parser


class _VersionAction(argparse.Action):
    """``--version``: the version looked up only when asked (no import cost for other commands)."""

    def __init__(self, option_strings, dest, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, help="print the version and exit")

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"kickflip {package_version()}")
        parser.exit()


def package_version() -> str:
    """The installed distribution's version (the source tree's when not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("kickflip")
    except PackageNotFoundError:
        return "unknown (not installed)"


def progress(message: str) -> None:
    """A progress line on stderr (long work says what it is doing)."""
    print(message, file=sys.stderr, flush=True)


#: commands that write their outputs as they go (a report folder that reads its own files back);
#: every other command's outputs are committed together at its end, or none
STREAMING_COMMANDS = frozenset({"demo"})


def run_command(args: argparse.Namespace) -> int:
    """Validate the outputs the command declares, then run it with all its outputs or none."""
    from kickflip.planner.output import all_or_none, check_outputs

    check_outputs(args)
    if args.command in STREAMING_COMMANDS:
        return int(args.run(args) or 0)
    with all_or_none():
        return int(args.run(args) or 0)


def main(argv: Sequence[str] | None = None) -> int:
    debug = os.environ.get("KICKFLIP_DEBUG") == "1"
    try:
        argv = sys.argv[1:] if argv is None else list(argv)
        parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
        if not argv:  # a bare `kickflip`: the usage line, then the one-line error
            print(parser.format_usage().strip(), file=sys.stderr)
            raise InputError(f"a command is required: one of {', '.join(COMMANDS)} (kickflip --help)")
        args = parser.parse_args(argv)
        return run_command(args)
    except InputError as exc:
        if debug:
            raise
        print(f"kickflip: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except SolverError as exc:
        if debug:
            raise
        print(f"kickflip: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("kickflip: error: interrupted", file=sys.stderr)
        return 1
    except Exception as exc:  # an internal failure: still one line, no traceback
        if debug:
            raise
        print(
            f"kickflip: error: internal failure ({type(exc).__name__}: {_one_line(exc)}); "
            "rerun with KICKFLIP_DEBUG=1 for details",
            file=sys.stderr,
        )
        return 1


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())

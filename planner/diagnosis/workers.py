"""Fitting effect sets for the diagnosis: in this process, or in worker processes.

`LocalFits` fits on the recording's `FitSession` here; `WorkerFits` starts
worker processes once per diagnosis, each building its own session from what
it is sent (a `SessionRecipe`, or a pickled `FitSession`: its recording,
experiment and options, never CasADi objects), and hands each worker the next
effect set as soon as it answers.  The workers are started with "forkserver"
where the platform has it (Linux, macOS; the fit modules preloaded in the
server) and "spawn" elsewhere, never "fork" (unsafe with threads, and on
macOS).  A script that calls the diagnosis with more than one worker must
guard its top level with ``if __name__ == "__main__":`` (as for any
multiprocessing program started with spawn or forkserver).

Either way a fit comes back as a `FitOutcome`: its result, or the reason it
failed (the `SolverError` of a fit with no usable cost); an unexpected error in
a worker is raised here as `WorkerError`.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait

from kickflip.dynamics.errors import SolverError

#: modules the forkserver imports once, so that each worker starts with them loaded
PRELOAD = ("kickflip.planner.fit.problem",)


class WorkerError(RuntimeError):
    """A worker process failed (an internal error, not a fit that did not converge)."""


@dataclass(frozen=True)
class FitOutcome:
    """The fit of one effect set: its result (a `FitResult`), or why there is none."""

    effects: tuple[str, ...]
    result: object | None = None
    failure: str = ""

    @property
    def ok(self) -> bool:
        return self.result is not None


@dataclass(frozen=True)
class SessionRecipe:
    """What a worker builds its `FitSession` from (pickled to the worker, built there)."""

    rec: object
    exp: object
    model: str
    ipopt: dict

    def build(self):
        from kickflip.planner.fit import FitSession

        return FitSession(self.rec, self.exp, self.model, ipopt=self.ipopt)


def fit_outcome(session, effects: tuple[str, ...]) -> FitOutcome:
    """Fit ``effects`` on ``session``.  ``strict=False``: a fit IPOPT did not prove optimal still has
    a consistent cost (its parameters integrated in one piece), which is all the scores need; only
    a fit with no usable cost fails."""
    try:
        return FitOutcome(effects, session.fit(list(effects), strict=False))
    except SolverError as exc:
        return FitOutcome(effects, failure=str(exc))


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the platform reports it)."""
    if hasattr(os, "process_cpu_count"):  # Python 3.13+
        n = os.process_cpu_count()
    elif hasattr(os, "sched_getaffinity"):
        n = len(os.sched_getaffinity(0))
    else:
        n = os.cpu_count()
    return max(1, n or 1)


def start_method() -> str:
    """ "forkserver" where available, else "spawn" (both safe on Linux and macOS)."""
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


class LocalFits:
    """Fits in this process, on the session ``source`` is or builds (a `SessionRecipe`)."""

    def __init__(self, source) -> None:
        self.session = source.build() if isinstance(source, SessionRecipe) else source

    def base(self):
        """The base fit and the session's events."""
        return self.session.base(strict=False), self.session.events

    def fit_many(self, sets: Sequence[tuple[str, ...]]) -> list[FitOutcome]:
        return [fit_outcome(self.session, tuple(s)) for s in sets]

    def close(self) -> None:
        pass


def _is_setting(name: str) -> bool:
    """The environment variables a worker takes from the process that starts it (the forkserver
    keeps the environment of the moment it started): ``KICKFLIP_*`` (compiling on or off, the
    cache folder) and ``CC`` (the compiler)."""
    return name.startswith("KICKFLIP_") or name == "CC"


def _worker_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if _is_setting(k)}


def _serve(conn: Connection, source, env: dict[str, str]) -> None:
    """A worker's loop: take the starting process's settings (``env``), build the session once, then
    answer requests until told to stop."""
    for k in [k for k in os.environ if _is_setting(k)]:
        del os.environ[k]
    os.environ.update(env)
    try:
        session = LocalFits(source).session
        while True:
            request = conn.recv()
            if request is None:
                return
            kind, effects = request
            if kind == "base":
                conn.send(("ok", (session.base(strict=False), session.events)))
            else:
                conn.send(("ok", fit_outcome(session, effects)))
    except (EOFError, KeyboardInterrupt):  # the parent went away or was interrupted
        return
    except BaseException:  # sent back to be raised in the parent
        conn.send(("error", traceback.format_exc()))


class WorkerFits:
    """``n`` worker processes, each with its own session built from ``source`` (a `SessionRecipe` or
    a `FitSession`); use as a context manager (the workers stop on exit)."""

    def __init__(self, source, n: int) -> None:
        ctx = multiprocessing.get_context(start_method())
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload(list(PRELOAD))
        self._procs = []
        self._conns: list[Connection] = []
        try:
            for _ in range(n):
                here, there = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(there, source, _worker_env()), daemon=True)
                proc.start()
                there.close()
                self._procs.append(proc)
                self._conns.append(here)
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> WorkerFits:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @staticmethod
    def _send(conn: Connection, request) -> None:
        try:
            conn.send(request)
        except OSError:  # broken pipe, connection reset: the worker is gone
            raise WorkerError("a diagnosis worker process ended unexpectedly") from None

    def _receive(self, conn: Connection):
        try:
            status, payload = conn.recv()
        except (EOFError, OSError):
            raise WorkerError("a diagnosis worker process ended unexpectedly") from None
        if status == "error":
            raise WorkerError(f"a diagnosis worker failed:\n{payload}")
        return payload

    def base(self):
        """The base fit (every worker makes it, as each one's later fits start from it) and the
        session's events."""
        for conn in self._conns:
            self._send(conn, ("base", ()))
        answers = [self._receive(conn) for conn in self._conns]
        return answers[0]

    def fit_many(self, sets: Sequence[tuple[str, ...]]) -> list[FitOutcome]:
        """The outcome of every set, in order; each worker gets the next set when it answers."""
        out: list[FitOutcome | None] = [None] * len(sets)
        pending = list(enumerate(sets))
        idle = list(self._conns)
        busy: dict[Connection, int] = {}
        while pending or busy:
            while pending and idle:
                conn = idle.pop()
                i, effects = pending.pop(0)
                self._send(conn, ("fit", tuple(effects)))
                busy[conn] = i
            for conn in wait(list(busy)):
                out[busy.pop(conn)] = self._receive(conn)  # type: ignore[index]
                idle.append(conn)  # type: ignore[arg-type]
        return out  # type: ignore[return-value]

    def close(self) -> None:
        """Stop the workers (a stop request, then termination of any still running)."""
        for conn in self._conns:
            try:
                conn.send(None)
            except (OSError, ValueError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        for conn in self._conns:
            conn.close()
        self._procs, self._conns = [], []

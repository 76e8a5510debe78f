"""Fitting effect sets for the diagnosis: in this process, or in worker processes.

`LocalFits` fits on the recording's `FitSession` here; `WorkerFits` starts
worker processes once per diagnosis, each building its own session from what
it is sent first (a `SessionRecipe`, or a pickled `FitSession`: its recording,
experiment and options, never CasADi objects), and hands each worker the next
effect set as soon as it answers; with ``here`` this process fits too, between
handing out sets (n processes fitting cost one interpreter, its imports, its
session and its base fit fewer than n workers).  A worker is a fresh interpreter
(``python -c``, the current environment: ``KICKFLIP_COMPILE``, the cache
folder, ``CC``) talking over two pipes: nothing is forked (unsafe with
threads, and on macOS), and unlike multiprocessing's "spawn" and
"forkserver" it never re-runs the calling script's ``__main__``, so a script
needs no ``if __name__ == "__main__":`` guard.

Either way a fit comes back as a `FitOutcome`: its result, or the reason it
failed (the `SolverError` of a fit with no usable cost); an unexpected error in
a worker is raised here as `WorkerError`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait

from kickflip.dynamics.errors import SolverError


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


@dataclass(frozen=True)
class FormHint:
    """How to fit a set whose effects with several forms (`Effect.forms`) were fitted before: their
    chosen forms held (``fixed``: the parameters a form holds at neutral), their fitted values the
    first start (``start``), and whether the fit still chooses a form (``choose_forms``: for an
    effect of the set new to the search).  `DiagnosisSearch.form_hint` makes them, so a form is
    chosen once (the richer forms cost several fits) and every larger or smaller set keeps it.
    ``simplest``: the set's fit in its simplest forms, already made, to choose the forms from
    (`FitSession.fit`'s ``simplest``; None: fitted first)."""

    fixed: dict
    start: dict
    choose_forms: bool
    simplest: object = field(default=None, repr=False)


def fit_outcome(session, effects: tuple[str, ...], hint: FormHint | None = None) -> FitOutcome:
    """Fit ``effects`` on ``session`` (with the forms of ``hint``).  ``strict=False``: a fit IPOPT did
    not prove optimal still has a consistent cost (its parameters integrated in one piece), which is
    all the scores need; only a fit with no usable cost fails."""
    kw = {} if hint is None else {"fixed": hint.fixed, "start": hint.start, "choose_forms": hint.choose_forms}
    if hint is not None and hint.simplest is not None:
        kw["simplest"] = hint.simplest
    try:
        return FitOutcome(effects, session.fit(list(effects), strict=False, **kw))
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


class LocalFits:
    """Fits in this process, on the session ``source`` is or builds (a `SessionRecipe`)."""

    def __init__(self, source) -> None:
        self.session = source.build() if isinstance(source, SessionRecipe) else source

    def base(self):
        """The base fit and the session's events."""
        return self.session.base(strict=False), self.session.events

    def fit_many(
        self, sets: Sequence[tuple[str, ...]], hints: Sequence[FormHint | None] | None = None
    ) -> list[FitOutcome]:
        hints = hints or [None] * len(sets)
        return [fit_outcome(self.session, tuple(s), h) for s, h in zip(sets, hints, strict=True)]

    def close(self) -> None:
        pass


def _serve(requests: Connection, answers: Connection) -> None:
    """A worker's loop: build the session from the first message, then answer requests until told
    to stop (None) or the parent goes away."""
    try:
        session = LocalFits(requests.recv()).session
        while True:
            request = requests.recv()
            if request is None:
                return
            kind, effects, hint = request
            if kind == "base":
                answers.send(("ok", (session.base(strict=False), session.events)))
            else:
                answers.send(("ok", fit_outcome(session, effects, hint)))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):  # the parent went away or was interrupted
        return
    except BaseException:  # sent back to be raised in the parent
        answers.send(("error", traceback.format_exc()))


def _stderr_fd() -> int | None:
    try:
        return sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (captured): inherit stdout
        return None


class _Worker:
    """One worker process: a fresh interpreter running this module, two pipes (requests, answers)."""

    def __init__(self, source) -> None:
        req_r, req_w = os.pipe()
        ans_r, ans_w = os.pipe()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", _WORKER_CODE, str(req_r), str(ans_w)],
                pass_fds=(req_r, ans_w),
                stdin=subprocess.DEVNULL,
                stdout=_stderr_fd(),  # anything a solver prints: stdout is the caller's, for results
            )
        finally:
            os.close(req_r)
            os.close(ans_w)
        self.requests = Connection(req_w, readable=False)
        self.answers = Connection(ans_r, writable=False)
        self.send(source)

    def send(self, message) -> None:
        try:
            self.requests.send(message)
        except OSError:  # broken pipe: the worker is gone
            raise WorkerError("a diagnosis worker process ended unexpectedly") from None

    def receive(self):
        try:
            status, payload = self.answers.recv()
        except (EOFError, OSError):
            raise WorkerError("a diagnosis worker process ended unexpectedly") from None
        if status == "error":
            raise WorkerError(f"a diagnosis worker failed:\n{payload}")
        return payload

    def stop(self) -> None:
        try:
            self.requests.send(None)
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.requests.close()
        self.answers.close()


class WorkerFits:
    """``n`` worker processes, each with its own session built from ``source`` (a `SessionRecipe` or
    a `FitSession`), and with ``here`` this process fitting too on its own (`LocalFits`); use as a
    context manager (the workers stop on exit)."""

    def __init__(self, source, n: int, here: bool = False) -> None:
        self._workers: list[_Worker] = []
        self._local: LocalFits | None = None
        try:
            for _ in range(n):
                self._workers.append(_Worker(source))
            # built while the workers start
            self._local = LocalFits(source) if here else None
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> WorkerFits:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def base(self):
        """The base fit (every worker makes it, and this process with ``here``, as each one's later
        fits start from it) and the session's events."""
        for w in self._workers:
            w.send(("base", (), None))
        here = self._local.base() if self._local is not None else None
        answers = [w.receive() for w in self._workers]
        return here if here is not None else answers[0]

    def fit_many(
        self, sets: Sequence[tuple[str, ...]], hints: Sequence[FormHint | None] | None = None
    ) -> list[FitOutcome]:
        """The outcome of every set (with its `FormHint`), in order; each worker gets the next set
        when it answers.  With ``here`` this process fits the next set itself whenever every worker
        has one; while more sets wait than there are fitters, each worker holds a second one (it
        starts it as soon as it answers, not when this process's own fit ends)."""
        out: list[FitOutcome | None] = [None] * len(sets)
        hints = hints or [None] * len(sets)
        pending = list(range(len(sets)))
        queued: dict[Connection, tuple[_Worker, list[int]]] = {w.answers: (w, []) for w in self._workers}

        def collect(block: bool) -> None:
            """Take every answer that is in (``block``: wait for one first)."""
            waiting = [c for c, (_, q) in queued.items() if q]
            for conn in wait(waiting, None if block else 0) if waiting else []:
                w, q = queued[conn]  # type: ignore[index]
                out[q.pop(0)] = w.receive()
                while q and conn.poll():
                    out[q.pop(0)] = w.receive()

        while pending or any(q for _, q in queued.values()):
            depth = 2 if self._local is not None and len(pending) > len(self._workers) + 1 else 1
            for w, q in queued.values():
                while pending and len(q) < depth:
                    i = pending.pop(0)
                    w.send(("fit", tuple(sets[i]), hints[i]))
                    q.append(i)
            if pending and self._local is not None:
                i = pending.pop(0)
                out[i] = fit_outcome(self._local.session, tuple(sets[i]), hints[i])
                collect(block=False)
            else:
                collect(block=True)
        return out  # type: ignore[return-value]

    def close(self) -> None:
        """Stop the workers (a stop request, then kill any still running after 5 s)."""
        for w in self._workers:
            w.stop()
        self._workers = []


def serve_pipes(requests_fd: int, answers_fd: int) -> None:
    """The entry of a worker process (`_Worker`): serve on the two inherited pipe descriptors."""
    _serve(Connection(requests_fd, writable=False), Connection(answers_fd, readable=False))


#: what a worker process runs (``python -c``: the calling script's ``__main__`` is never imported)
_WORKER_CODE = (
    "import sys; from kickflip.planner.diagnosis.workers import serve_pipes; "
    "serve_pipes(int(sys.argv[1]), int(sys.argv[2]))"
)

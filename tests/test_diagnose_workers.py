"""The diagnosis's fits in worker processes (`kickflip.planner.diagnosis.workers`).

Users rely on: the same diagnosis whatever the number of workers, as many processes as the machine
and the candidates allow, a script without a ``__main__`` guard working (no fork, no re-run of the
script in the workers), a candidate whose fit fails being recorded with its reason while the
search goes on, and an internal failure in a worker reported as an error instead of a hang.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from kickflip.dynamics.errors import SolverError
from kickflip.planner.diagnosis import diagnose, search, workers
from kickflip.planner.fit import FitSession
from kickflip.testing.hidden_effects import draw_case


@pytest.fixture(scope="module")
def rebound_case():
    return draw_case(21, ("rebound",))


def _summary(d):
    return (
        d.causes,
        d.baseline_rms_dps,
        d.extended_rms_dps,
        d.n_fits,
        [(c.effect, c.rms_dps, c.score, c.status) for c in d.candidates],
        [(r.reference, r.chosen, r.decision, r.scores) for r in d.rounds],
    )


@pytest.mark.slow
def test_two_workers_give_the_in_process_diagnosis():
    # a hidden inertia among candidates of one form each: two rounds of fits, a cause found
    case = draw_case(22, ("inertia",))
    cands = ("inertia", "air_drag", "gyro_scale")
    here = diagnose(case.recording, case.experiment, candidates=cands, workers=1)
    there = diagnose(case.recording, case.experiment, candidates=cands, workers=2)
    assert here.causes == ("inertia",)
    assert _summary(there) == _summary(here)  # the same fits, bit for bit


def test_workers_follow_the_machine_and_the_candidates(monkeypatch):
    monkeypatch.setattr(search, "available_cpus", lambda: 64)
    assert search.default_workers(8) == 8
    monkeypatch.setattr(search, "available_cpus", lambda: 3)
    assert search.default_workers(2) == 2
    monkeypatch.setattr(search, "available_cpus", lambda: 2)  # both cores of a small machine
    assert search.default_workers(8) == 2
    assert search.default_workers(1) == 1
    monkeypatch.setattr(search, "available_cpus", lambda: 1)
    assert search.default_workers(8) == 1
    assert 1 <= workers.available_cpus()


@pytest.mark.slow
def test_a_failed_candidate_fit_is_recorded_and_the_search_goes_on(rebound_case, monkeypatch):
    session = FitSession(rebound_case.recording, rebound_case.experiment, "rigid", ipopt={"max_iter": 60})
    real_fit = session.fit

    def fit(effects, *args, **kwargs):
        if "inertia" in effects:
            raise SolverError("inertia: no usable cost")
        return real_fit(effects, *args, **kwargs)

    monkeypatch.setattr(session, "fit", fit)
    outcome = workers.fit_outcome(session, ("inertia",))
    assert not outcome.ok and "no usable cost" in outcome.failure
    d = diagnose(
        rebound_case.recording,
        rebound_case.experiment,
        candidates=("rebound", "inertia"),
        workers=1,
        session=session,
    )
    assert d.causes == ("rebound",)
    status = {c.effect: c.status for c in d.candidates}
    assert status["inertia"] == "failed" and status["rebound"] != "failed"
    assert d.rounds[0].scores["inertia"] == float("-inf")


def test_an_internal_failure_in_a_worker_is_raised_not_hung():
    broken = workers.SessionRecipe(rec=None, exp=None, model="rigid", ipopt={})
    with workers.WorkerFits(broken, 2) as fits, pytest.raises(workers.WorkerError, match="worker failed"):
        fits.base()


def test_a_worker_that_dies_is_reported():
    with workers.WorkerFits(workers.SessionRecipe(rec=None, exp=None, model="rigid", ipopt={}), 1) as fits:
        fits._workers[0].proc.kill()
        fits._workers[0].proc.wait()
        with pytest.raises(workers.WorkerError, match="ended unexpectedly"):
            fits.fit_many([("rebound",)])


_UNGUARDED_SCRIPT = """
from kickflip.planner.diagnosis import workers
from kickflip.sensing.data import load_lab
print("script top level ran", flush=True)
rec, exp = load_lab("flip-scuff")
with workers.WorkerFits(workers.SessionRecipe(rec, exp, "rigid", {"max_iter": 1}), 2) as fits:
    base, events = fits.base()
print("base", base.effects, events.flick_start_s > 0)
"""


@pytest.mark.slow
def test_a_script_without_a_main_guard_runs_once(tmp_path):
    # multiprocessing's spawn and forkserver re-import the calling script in every worker; these
    # workers are fresh interpreters that never import it
    script = tmp_path / "unguarded.py"
    script.write_text(_UNGUARDED_SCRIPT)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("script top level ran") == 1
    assert "base () True" in out.stdout

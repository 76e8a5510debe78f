"""Diagnosis of several recordings of one board at once (``kickflip diagnose A.csv B.csv ...``).

The search of `planner.diagnosis.search` runs unchanged on the joint fit of the recordings
(`planner.fit.joint.JointFitSession`: the effects' board parameters shared, each recording's
nuisances and clock times its own): every candidate is scored on the summed cost of all the
recordings, its parameters counted once when shared (once per recording when they are times on
a recording's clock).  A pair of effects whose signatures are collinear on one recording (a
short flight, one flick point) is usually not on two flicks that differ, so the joint search
can tell apart what one recording reports as not identifiable.

`JointDiagnosis` holds the pooled result and one `Diagnosis` per recording: the joint causes
seen on that recording (its base and extended fits, misfit per phase; the search's record, the
rounds and candidates, is the joint one).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kickflip.planner.diagnosis.scoring import SelectionRule, fit_stats
from kickflip.planner.diagnosis.search import (
    CANDIDATE_MAX_ITER,
    Candidate,
    Confounded,
    Diagnosis,
    DiagnosisSearch,
    Round,
    _diagnosis,
    run_search,
)
from kickflip.planner.diagnosis.workers import SessionRecipe


@dataclass(frozen=True)
class JointRecipe(SessionRecipe):
    """What a worker builds the joint session of several recordings from: ``rec``/``exp`` are
    tuples (one per recording), ``per_recording`` as `planner.fit.joint.JointFitSession`."""

    per_recording: tuple[str, ...] = ()

    def build(self):
        from kickflip.planner.fit import FitSession
        from kickflip.planner.fit.joint import JointFitSession

        pairs = zip(self.rec, self.exp, strict=True)
        sessions = [FitSession(r, e, self.model, fit_flick_end=True, ipopt=self.ipopt) for r, e in pairs]
        return JointFitSession(sessions, self.per_recording)


class _RecordingView:
    """The finished joint search as seen on recording ``i``: its base fit, events and the
    statistics of its base and extended fits; everything else is the joint search's."""

    def __init__(self, search: DiagnosisSearch, i: int, ext) -> None:
        self._search = search
        self.base = search.base.recordings[i]
        self.events = search.events[i]
        final = tuple(search.causes)
        sigma = np.asarray(self.base.sigma_dps)
        self.stats = {(): fit_stats(self.base, sigma), final: fit_stats(ext.recordings[i], sigma)}

    def __getattr__(self, name: str) -> Any:
        return getattr(self._search, name)


@dataclass(frozen=True)
class JointDiagnosis:
    """What a joint diagnosis of several recordings found.

    ``causes``, ``not_identifiable``, ``candidates``, ``rounds`` and ``stop_reason`` are the joint
    search's; the residuals are pooled over every recording (``baseline_rms_dps``,
    ``extended_rms_dps``, ``base_chi2``, ``extended_chi2``); ``extended_params``/``extended_stderr``
    the shared parameters of the extended joint fit; ``recordings`` one `Diagnosis` per recording
    (the joint causes on that recording: its residuals, misfit per phase, its own parameters).
    """

    sources: tuple[str, ...]
    baseline: str
    causes: tuple[str, ...]
    baseline_rms_dps: float
    extended_rms_dps: float
    noise_dps: float
    candidates: tuple[Candidate, ...]
    not_identifiable: tuple[Confounded, ...]
    rounds: tuple[Round, ...]
    stop_reason: str
    base_chi2: float
    extended_chi2: float
    extended_params: dict[str, float]
    extended_stderr: dict[str, float]
    rule: SelectionRule
    n_fits: int
    elapsed_s: float
    recordings: tuple[Diagnosis, ...]
    #: the extended joint fit (`planner.fit.joint.JointFitResult`)
    extended: Any = field(default=None, repr=False)

    @property
    def source(self) -> str:
        return " + ".join(self.sources)

    @property
    def gain(self) -> float:
        return 1.0 - self.extended_rms_dps / self.baseline_rms_dps if self.baseline_rms_dps > 0 else 0.0

    def to_json(self) -> dict:
        """The ``kickflip diagnose`` JSON of several recordings: the single diagnosis's keys (pooled
        residuals, the joint search's candidates, rounds and pairs), ``sources`` and ``recordings``
        (each recording's residuals, misfit and parameters under the joint causes)."""
        out = self.recordings[0].to_json()
        keep = (
            "source",
            "baseline_rms_dps",
            "extended_rms_dps",
            "gain",
            "noise_dps",
            "noise_per_axis_dps",
            "misfit",
            "baseline_chi2",
            "extended_chi2",
            "extended_params",
            "extended_stderr",
        )
        out.pop("misfit", None)
        out.pop("noise_per_axis_dps", None)
        out.update(
            {
                "source": self.source,
                "sources": list(self.sources),
                "baseline_rms_dps": self.baseline_rms_dps,
                "extended_rms_dps": self.extended_rms_dps,
                "gain": self.gain,
                "noise_dps": self.noise_dps,
                "baseline_chi2": self.base_chi2,
                "extended_chi2": self.extended_chi2,
                "extended_params": self.extended_params,
                "extended_stderr": self.extended_stderr,
                "n_fits": self.n_fits,
                "elapsed_s": self.elapsed_s,
                "recordings": [{k: d.to_json()[k] for k in keep} for d in self.recordings],
            }
        )
        return out


def diagnose_joint(
    recs: Sequence,
    exps: Sequence,
    baseline: str = "rigid",
    rule: SelectionRule | None = None,
    candidates: Sequence[str] | None = None,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
    per_recording: Sequence[str] = (),
) -> JointDiagnosis:
    """Find which effects of the library the base model lacks on several recordings of one board,
    scored on their joint fit (module doc); arguments as `planner.diagnosis.search.diagnose`."""
    t_start = time.perf_counter()
    say = progress or (lambda _m: None)
    say(f"diagnose: building the joint fit of {len(recs)} recordings ({baseline} model)")
    recipe = JointRecipe(
        tuple(recs), tuple(exps), baseline, {"max_iter": CANDIDATE_MAX_ITER}, tuple(per_recording)
    )
    search, ext, listed = run_search(recipe, baseline, rule, candidates, workers, say)
    elapsed = time.perf_counter() - t_start
    per = tuple(
        _diagnosis(_RecordingView(search, i, ext), rec, baseline, listed, ext.recordings[i], elapsed)  # type: ignore[arg-type]
        for i, rec in enumerate(recs)
    )
    base = search.base
    final = tuple(search.causes)
    noise = np.array([d.noise_dps for d in per], float)
    return JointDiagnosis(
        sources=tuple(str(getattr(r, "source", "")) for r in recs),
        baseline=baseline,
        causes=final,
        baseline_rms_dps=float(base.rms_dps),
        extended_rms_dps=float(ext.rms_dps),
        noise_dps=float(np.sqrt(np.mean(noise**2))),
        candidates=per[0].candidates,
        not_identifiable=tuple(search.confounded),
        rounds=tuple(search.rounds),
        stop_reason=search.stop,
        base_chi2=search.stats[()].chi2,
        extended_chi2=search.stats[final].chi2,
        extended_params={k: float(v) for k, v in ext.params.items()},
        extended_stderr={k: float(v) for k, v in ext.stderr.items()},
        rule=search.rule,
        n_fits=search.n_fits,
        elapsed_s=elapsed,
        recordings=per,
        extended=ext,
    )

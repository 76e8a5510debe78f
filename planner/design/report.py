"""`design_recording`: diagnose a recording, then design a flick for every pair it cannot tell apart.

`DesignReport.to_json` is the JSON of ``kickflip design`` (docs/interfaces.md): the diagnosis's
causes and pairs, and per pair the designed flick, its predicted separation and the recording's
own flick's (`planner.design.search.PairDesign`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from kickflip.dynamics.experiment import Experiment
from kickflip.planner.design.search import DESIGN_GROUPS, LOCAL_STARTS, SCREEN_STARTS, PairDesign, design_pair

#: what the separations mean, written into the JSON
SEPARATION_MEANING = (
    "chi-square over the new recording's samples (its noise and time-stamp weights, the first "
    "recording's sample rate and flight after the flick) by which the two explanations' predicted "
    "gyro rates differ after both are refitted to bring them together (Gauss-Newton to convergence: "
    "each model's shared effect parameters with the first recording's information as their prior, "
    "the untrue model's force scale free, the true one's within 10 %); chi2 is the smaller of "
    "'a true' and 'b true', sigma = sqrt(chi2); fixed_chi2 holds both models at their fit of the "
    "first recording"
)


@dataclass(frozen=True)
class DesignReport:
    """What ``kickflip design`` found: the diagnosis and one `PairDesign` per confounded pair."""

    source: str
    baseline: str
    causes: tuple[str, ...]
    noise_dps: float
    pairs: tuple[PairDesign, ...]
    diagnosis: object

    @property
    def message(self) -> str:
        if not self.pairs:
            return (
                "no confounded pair: every effect the recording points to is identifiable, nothing to design"
            )
        return f"{len(self.pairs)} confounded pair(s) designed for"

    def to_json(self) -> dict:
        return {
            "source": self.source,
            "baseline": self.baseline,
            "causes": list(self.causes),
            "noise_dps": self.noise_dps,
            "message": self.message,
            "pairs": [p.to_json() for p in self.pairs],
            "separation_meaning": SEPARATION_MEANING,
            "diagnosis": self.diagnosis.to_json(),
        }


def design_recording(
    rec,
    exp: Experiment,
    baseline: str = "rigid",
    vary: Sequence[str] = DESIGN_GROUPS,
    starts: int = SCREEN_STARTS,
    local: int = LOCAL_STARTS,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> DesignReport:
    """Diagnose ``rec`` (`planner.diagnosis.diagnose`) and design the separating flick of every pair
    it reports not identifiable (`design_pair`, the diagnosis's causes in both models)."""
    from kickflip.planner.diagnosis import diagnose
    from kickflip.planner.diagnosis.search import CANDIDATE_MAX_ITER
    from kickflip.planner.fit import FitSession

    d = diagnose(rec, exp, baseline, workers=workers, progress=progress)
    pairs = []
    if d.not_identifiable:
        session = FitSession(rec, exp, baseline, ipopt={"max_iter": CANDIDATE_MAX_ITER})
        for c in d.not_identifiable:
            pair = tuple(c.effects)
            causes = tuple(x for x in d.causes if x not in pair)
            pairs.append(
                design_pair(
                    session, exp, pair, causes, vary=vary, starts=starts, local=local, progress=progress
                )
            )
    return DesignReport(
        source=str(getattr(rec, "source", "")),
        baseline=baseline,
        causes=tuple(d.causes),
        noise_dps=float(d.noise_dps),
        pairs=tuple(pairs),
        diagnosis=d,
    )

"""What the base model misses on one trick of a session (``kickflip diagnose --trick N``).

The street fit (`planner.fit.street`) of the base model first: its misfit per phase (feet on the
board: the model's start to the free fall; free flight: to the landing) and axis against the
in-flight noise.  Then forward selection over the library's candidates that can act on a street
board (every effect registered for the rigid model but those of the lab's set-up, `LAB_ONLY`, and
the rider's own inputs): each added to the current model on the edge the base fit found, scored by
the BIC of a Gaussian fit with unknown scale, ``n ln(SSR_0 / SSR_1) - k ln n``; the best is kept
while its score exceeds `MIN_SCORE` and it explains at least `MIN_SHARE` of the misfit left above
the noise.  "Fits to within the noise" is said only when the reduced chi-square is at
`NOISE_FLOOR_CHI2` or below.

What the recording cannot decide is said, not guessed (``not_identifiable``):

- two candidates that both pass and whose scores differ by less than `MIN_SCORE` (the same
  decisive margin): neither is named; the measurement that separates them (`Effect.separated_from`)
  is what to collect;
- a sensor error whose fitted size is beyond its datasheet tolerance (`SENSOR_TOLERANCE`: the
  MPU6050's sensitivity within +-3 %) by more than `TOLERANCE_SE` standard errors is implausible:
  what it explains is the board's, not the sensor's; it is listed apart (``implausible``) and the
  next candidate is taken;
- the tail's ground contact acts before the tail leaves the ground.  It is tried on every window:
  the takeoff the accelerometer dates is an estimate (at a low rate, or with the strike's push
  smeared by the low-pass filter, it can be dated before the tail left the ground), and where the
  window holds the end of the contact the gyro shows its pitch-rate step.  When it is not named on a
  window that starts at the detector's takeoff or later, it is reported as not identifiable from
  that window: a contact that ended before the model's start is in the measured initial state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.effects import EFFECTS, effect_param_names
from kickflip.dynamics.experiment import Experiment
from kickflip.planner.fit.street import GYRO_SCALE_TOLERANCE, StreetFit, fit_trick
from kickflip.sensing.sessions.window import TrickWindow

#: effects of the lab's set-up (a table under the board, a force record), not of a street board
LAB_ONLY = ("table_contact", "force_lag")
#: decisive BIC improvement (Kass-Raftery "very strong")
MIN_SCORE = 10.0
#: a candidate must explain at least this share of the misfit above the noise that is left
MIN_SHARE = 0.3
#: the reduced chi-square of a fit "within the noise"
NOISE_FLOOR_CHI2 = 1.5
#: most causes named
MAX_CAUSES = 3
#: a sensor effect's datasheet tolerance on each of its parameters (MPU6050: sensitivity +-3 %)
SENSOR_TOLERANCE = {"gyro_scale": GYRO_SCALE_TOLERANCE}
#: a fitted sensor error beyond its tolerance by more than this many standard errors is implausible
TOLERANCE_SE = 3.0
#: the effect that acts while the tail is on the ground (before the takeoff)
TAIL_CONTACT = "tail_contact"
TAIL_CONTACT_COLLECT = (
    "the pitch rate through the pop at 400 Hz or more with the accelerometer dating the tail's strike and "
    "its leaving the ground, in a model that describes the pop itself (the street fit starts at the takeoff)"
)


def street_candidates() -> tuple[str, ...]:
    """The registered effects a street trick's diagnosis tries (registry order): the candidates of
    the street setting (`kickflip.planner.diagnosis.search.candidates_for`; `Effect.applies_to`),
    which leaves out the lab's set-up (`LAB_ONLY`), the rider's own inputs and the effects on the
    accelerometer's prediction (the lever arm: the gyro fit never sees it)."""
    from kickflip.planner.diagnosis.search import candidates_for

    street = candidates_for("rigid", "street")
    return tuple(n for n in street if n not in LAB_ONLY and effect_param_names([n]))


@dataclass(frozen=True)
class StreetDiagnosis:
    """``causes`` (in the order they were added), the base and the extended fit, every candidate's
    score in the first round (``scores``: name -> (score, share of the excess explained)), the
    base misfit per phase and axis in noise units (``misfit``: phase -> 3 values)."""

    causes: tuple[str, ...]
    base: StreetFit
    extended: StreetFit
    scores: dict[str, tuple[float, float]]
    misfit: dict[str, tuple[float, float, float]]
    n_fits: int
    #: what the recording cannot decide: ``{"effects", "reason", "collect", "score_difference"}``
    not_identifiable: tuple[dict, ...] = ()
    #: candidates left out as implausible, with the reason: name -> sentence
    implausible: dict[str, str] | None = None

    @property
    def within_noise(self) -> bool:
        return self.extended.chi2 <= NOISE_FLOOR_CHI2

    def verdict(self) -> str:
        pairs = [c for c in self.not_identifiable if len(c["effects"]) > 1]
        undecided = "; ".join(
            f"not identifiable: {' or '.join(c['effects'])} (to tell them apart: {c['collect']})"
            for c in pairs
        )
        if self.causes:
            return ", ".join(self.causes) + (f"; {undecided}" if undecided else "")
        if undecided:
            return undecided
        if self.base.chi2 <= NOISE_FLOOR_CHI2:
            return "none (the base model fits to within the noise)"
        return (
            "none: no candidate in the library explains the misfit "
            f"({np.sqrt(self.base.chi2):.0f} times the noise)"
        )

    def to_json(self) -> dict:
        w = self.base.window
        return {
            "source": w.source,
            "trick": w.index,
            "kind": w.trick.kind,
            "causes": list(self.causes),
            "verdict": self.verdict(),
            "baseline_rms_dps": self.base.rms_dps,
            "extended_rms_dps": self.extended.rms_dps,
            "baseline_rms_flight_dps": self.base.rms_flight_dps,
            "extended_rms_flight_dps": self.extended.rms_flight_dps,
            "baseline_chi2": self.base.chi2,
            "extended_chi2": self.extended.chi2,
            "noise_dps": [float(x) for x in self.base.sigma_dps],
            "misfit_noise_units": {k: list(v) for k, v in self.misfit.items()},
            "candidates": [
                {"effect": k, "score": s, "share_of_excess": f} for k, (s, f) in self.scores.items()
            ],
            "not_identifiable": [dict(c) for c in self.not_identifiable],
            "implausible": [{"effect": k, "reason": v} for k, v in (self.implausible or {}).items()],
            "edge": self.base.edge,
            "n_fits": self.n_fits,
            "warnings": list(self.extended.warnings),
        }


def phase_misfit(fit: StreetFit) -> dict[str, tuple[float, float, float]]:
    """Rms residual per axis over the feet-on phase and the free flight, in noise units."""
    w = fit.window
    res = np.where(fit.used, fit.fitted_dps - fit.measured_dps, np.nan)
    out = {}
    for name, sel in (("feet_on", w.time_s < w.free_fall_s), ("free_flight", w.time_s >= w.free_fall_s)):
        if sel.any():
            rms = np.sqrt(np.nanmean(res[sel] ** 2, axis=0)) / fit.sigma_dps
            out[name] = tuple(float(v) for v in rms)
    return out


def _score(base: StreetFit, cand: StreetFit) -> tuple[float, float]:
    n = int(fit_residuals(base))
    k = len(cand.names) - len(base.names)
    ssr0, ssr1 = base.chi2 * _dof(base), cand.chi2 * _dof(cand)
    score = n * np.log(ssr0 / max(ssr1, 1e-300)) - k * np.log(n)
    excess = max(ssr0 - n, 1e-300)
    return float(score), float((ssr0 - ssr1) / excess)


def fit_residuals(fit: StreetFit) -> int:
    return int(fit.used.sum())


def _dof(fit: StreetFit) -> int:
    return max(fit_residuals(fit) - len(fit.names), 1)


def diagnose_trick(
    window: TrickWindow,
    exp: Experiment,
    candidates: tuple[str, ...] | None = None,
    progress: Callable[[str], None] | None = None,
) -> StreetDiagnosis:
    """Forward selection of street candidates on one trick (module docstring)."""
    listed = street_candidates() if candidates is None else tuple(candidates)
    undecided: list[dict] = []
    base = fit_trick(window, exp, (), progress=progress)
    current, causes = base, []
    scores: dict[str, tuple[float, float]] = {}
    implausible: dict[str, str] = {}
    n_fits = 1
    for _ in range(MAX_CAUSES):
        if current.chi2 <= NOISE_FLOOR_CHI2:
            break
        passing = []
        for name in [c for c in listed if c not in causes and c not in implausible]:
            cand = fit_trick(window, exp, (*causes, name), edges=(base.edge,))
            n_fits += 1
            s = _score(current, cand)
            if not causes:
                scores[name] = s
            if progress is not None:
                progress(
                    f"diagnose: + {name}: rms {cand.rms_dps:.2f} deg/s, score {s[0]:.1f}, "
                    f"explains {100 * s[1]:.0f} % of the excess"
                )
            if s[0] > MIN_SCORE and s[1] >= MIN_SHARE:
                why = beyond_tolerance(cand, name)
                if why:
                    implausible[name] = why
                    if progress is not None:
                        progress(f"diagnose: {name} left out: {why}")
                    continue
                passing.append((name, s, cand))
        if not passing:
            break
        passing.sort(key=lambda r: -r[1][0])
        best = passing[0]
        if len(passing) > 1 and best[1][0] - passing[1][1][0] < MIN_SCORE:
            rival = passing[1]
            gap = float(best[1][0] - rival[1][0])
            undecided.append(
                {
                    "effects": [best[0], rival[0]],
                    "reason": f"both explain the misfit; their scores differ by {gap:.1f} "
                    f"(decisive: {MIN_SCORE:g})",
                    "collect": separating_measurement(best[0], rival[0]),
                    "score_difference": gap,
                }
            )
            break
        causes.append(best[0])
        current = best[2]
    if TAIL_CONTACT in listed and TAIL_CONTACT not in causes:
        undecided[:0] = tail_before_window(window, exp)
    return StreetDiagnosis(
        tuple(causes),
        base,
        current,
        scores,
        phase_misfit(base),
        n_fits,
        tuple(undecided),
        implausible,
    )


def tail_before_window(window: TrickWindow, exp: Experiment) -> list[dict]:
    """The tail contact as not identifiable when the window starts at the detector's takeoff or later
    (a contact that ended before the model's start is in the measured initial state), else nothing."""
    if window.start_s + float(exp.sensor.delay_ms) * 1e-3 < window.takeoff_s:
        return []
    return [
        {
            "effects": [TAIL_CONTACT],
            "reason": "the model starts when the tail has left the ground (the detector's takeoff): a "
            "contact that ended before the window is in the measured initial state",
            "collect": TAIL_CONTACT_COLLECT,
            "score_difference": None,
        }
    ]


def beyond_tolerance(fit: StreetFit, name: str) -> str | None:
    """Why the sensor effect ``name`` fitted in ``fit`` is implausible (a parameter beyond its
    datasheet tolerance, `SENSOR_TOLERANCE`, by more than `TOLERANCE_SE` standard errors), or None."""
    tol = SENSOR_TOLERANCE.get(name)
    if tol is None:
        return None
    over = []
    for p in effect_param_names([name]):
        v, se = fit.params[p], fit.stderr.get(p, 0.0)
        if abs(v) - tol > TOLERANCE_SE * se:
            over.append(f"{p} = {v:+.3f} +- {se:.3f}")
    if not over:
        return None
    return (
        f"its fitted errors ({', '.join(over)}) exceed the datasheet's +-{100 * tol:g} % by more than "
        f"{TOLERANCE_SE:g} standard errors: what it explains is the board's, not the sensor's"
    )


def separating_measurement(a: str, b: str) -> str:
    """What to collect to tell ``a`` from ``b`` (`Effect.separated_from`, else each one's
    `Effect.isolated_by`)."""
    ea, eb = EFFECTS[a], EFFECTS[b]
    text = ea.separated_from.get(b) or eb.separated_from.get(a)
    if text:
        return text
    alone = [f"{e.name}: {e.isolated_by}" for e in (ea, eb) if e.isolated_by]
    return "; ".join(alone) or "a second recording of the same board with a different flick (kickflip design)"

"""The form of an effect with several (`Effect.forms`): the fit keeps the one the data support.

A fit of a set holding such an effect first fits its simplest form (the form's
held parameters fixed at their neutral values).  When the residual that fit
leaves on the effect's axis after its onset has structure (a damped sine of
the roll-rate residual after the flick end removes a clear share of its
weighted misfit: `RING_MIN_EXPLAINED`), each richer form is fitted from the
starts the effect derives from that structure (`Effect.form_starts`), and
replaces the simpler form when its quasi-BIC score over it is decisive
(`planner.diagnosis.scoring.score`, the rule's ``decisive_score``): extra
parameters must pay for themselves as any candidate must.  The effect keeps
its one name; the result's ``forms`` says which form was fitted, with sizes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from kickflip.dynamics.effects import EFFECTS, LAYOUT
from kickflip.planner.fit.result import FitResult
from kickflip.planner.signals import DampedSine, damped_sine_fit

#: the damped sine of the residual must remove at least this much weighted SSR (chi-square units)
#: over its offset alone, and 4 ln n + 10 (its four extra parameters, BIC, plus a decisive margin)
RING_MIN_EXPLAINED = 25.0


@dataclass(frozen=True)
class OnsetResidual:
    """What the simplest form's fit leaves after the effect's onset (the flick end) on the roll
    axis: the damped sine of the rate residual (model - measured, rad/s; `signals.DampedSine`)
    and the board's roll inertia, kg m^2 (to turn a rate into a torque)."""

    ring: DampedSine
    inertia_x_kgm2: float


def rings(residual: OnsetResidual | None) -> bool:
    """Whether the onset residual has the structure that makes a fit try the richer forms: its damped
    sine removes at least `RING_MIN_EXPLAINED` and ``4 ln n + 10`` of weighted SSR."""
    if residual is None:
        return False
    return bool(residual.ring.explained >= max(RING_MIN_EXPLAINED, 4 * np.log(residual.ring.n) + 10))


def forms_of(effects: Sequence[str], fixed: Mapping[str, float]) -> list[str]:
    """The effects of the set with several forms whose form is not already held by ``fixed``."""
    out = []
    for e in effects:
        held = {n for names in EFFECTS[e].forms.values() for n in names}
        if held and not held & set(fixed):
            out.append(e)
    return out


def held_simplest(effects: Sequence[str], fixed: Mapping[str, float], results: Sequence[FitResult]) -> dict:
    """The parameters to hold at neutral in a fit that joins ``results`` (fits of ``effects``, one
    per recording): an effect's simplest form's held parameters when every one of them chose that
    form (freed, they would start where their derivatives vanish)."""
    held: dict[str, float] = {}
    for e in forms_of(effects, fixed):
        first, names = next(iter(EFFECTS[e].forms.items()))
        if all(EFFECTS[e].form_of(r.params) == first for r in results):
            held.update({n: float(LAYOUT.default[LAYOUT.index[n]]) for n in names})
    return held


def onset_residual(result: FitResult) -> OnsetResidual | None:
    """The roll residual of ``result`` after the flick end, as a damped sine (None: too few samples)."""
    theta = result.theta
    t_end = float(theta[LAYOUT.index["flick_end_s"]])
    t = np.asarray(result.time_s)
    sel = t > t_end
    if int(sel.sum()) < 12:
        return None
    res = np.radians(np.asarray(result.fitted_dps)[sel, 0] - np.asarray(result.measured_dps)[sel, 0])
    sigma = np.radians(np.asarray(result.sigma_dps)[sel, 0])
    ring = damped_sine_fit(t[sel], res, 1.0 / sigma)
    # the offset's origin is the first sample after the flick end: move the ring's phase to the end
    ring = _shifted(ring, float(t[sel][0] - t_end))
    inertia = float(theta[LAYOUT.index["inertia_x_kgm2"]]) * float(result.params.get("inertia.scale_x", 1.0))
    return OnsetResidual(ring, inertia)


def _shifted(ring: DampedSine, delay_s: float) -> DampedSine:
    """The same damped sine with its time origin ``delay_s`` earlier (amplitudes at the new origin)."""
    w = 2 * np.pi * ring.freq_hz
    g = np.exp(delay_s / ring.decay_s)
    c, s = np.cos(w * delay_s), np.sin(w * delay_s)
    a, b = ring.cos_amp, ring.sin_amp
    # a cos(w(u - d)) + b sin(w(u - d)) with u = s + d
    return replace(ring, cos_amp=float(g * (a * c - b * s)), sin_amp=float(g * (a * s + b * c)))


def fit_forms(
    session,
    effects: Sequence[str],
    starts: int,
    fixed: Mapping[str, float],
    strict: bool,
    start: Mapping[str, float] | None = None,
    simplest: FitResult | None = None,
):
    """Fit ``effects`` on ``session`` (a `FitSession`) choosing the form of each effect with several
    (module docstring), the simplest forms' fit from ``start`` (`FitSession.fit`); the result's
    ``forms`` names each one's form.  ``simplest``: that fit, already made (of these effects, the
    forms to choose in their simplest form, ``fixed`` held; its values the richer forms' start)."""
    from kickflip.planner.diagnosis.scoring import SelectionRule, fit_stats, score

    multi = forms_of(effects, fixed)
    held = {n: LAYOUT.default[LAYOUT.index[n]] for e in multi for n in next(iter(EFFECTS[e].forms.values()))}
    start = {n: v for n, v in (start or {}).items() if n not in held}
    best = simplest
    if best is None:
        best = session.fit(effects, starts, {**held, **fixed}, strict, choose_forms=False, start=start)
    rule = SelectionRule()
    for e in multi:
        forms = list(EFFECTS[e].forms.items())
        residual = onset_residual(best)
        if not rings(residual):
            continue
        # the richer form starts where the simpler one ended (its other parameters and nuisances:
        # the switch times are not profiled again), with the form's own parameters from the residual
        ended = {n: v for n, v in best.params.items() if n not in best.fixed and n not in fixed}
        for form, form_held in forms[1:]:
            starts_e = [{**ended, **st} for st in EFFECTS[e].form_starts(form, best.params, residual)]
            if not starts_e:
                continue
            keep = {n: v for n, v in held.items() if n not in EFFECTS[e].param_names or n in form_held}
            tries = []
            for start in starts_e:
                try:
                    tries.append(
                        session.fit(effects, 1, {**keep, **fixed}, False, choose_forms=False, start=start)
                    )
                except Exception:  # a richer form that does not converge leaves the simpler one
                    continue
            span = float(best.time_s[-1]) - float(best.theta[LAYOUT.index["flick_end_s"]])
            tries = [
                r for r in tries if np.isfinite(r.cost) and EFFECTS[e].form_admissible(form, r.params, span)
            ]
            if not tries:
                continue
            rich = min(tries, key=lambda r: r.cost)
            sb, sr = fit_stats(best, best.sigma_dps), fit_stats(rich, rich.sigma_dps)
            if score(sb, sr, rule) > rule.decisive_score:
                best, held = rich, keep
    return best  # its ``forms`` named by the fit (`FitSession.fit` describes every effect's form)

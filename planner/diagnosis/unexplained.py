"""What the extended model of a diagnosis leaves unexplained, described.

After the search (`planner.diagnosis.search`) the residual of the extended
model (every cause added) is tested axis by axis: its reduced chi-square
(weighted by the per-sample noise of the fit) and a Ljung-Box whiteness test
of the weighted residual (`planner.signals.ljung_box`).  An axis whose misfit
is above the noise floor (the selection rule's ``floor_chi2``) and not white
holds structure that no candidate of the library explained.  For each such
axis the report gives

* ``phase``: the phase of the flip (`planner.diagnosis.phases`) holding the
  largest share of its excess misfit (weighted cost above the noise expectation);
* ``freq_hz``, ``decay_s``: the damped sine (`planner.signals.damped_sine_fit`)
  that best describes the residual from the start of that phase to the end of
  the fit window (0 Hz: a trend, not an oscillation);
* ``corr_rates``: the correlation of the residual with the measured rate of
  each axis; ``corr_force``: with the force record (None without one);
* ``torque_form``: the best of a small basis of missing torques on that axis
  (a rate power law ``-c sign(w)|w|^p``, an exponential after the flick end, a
  damped sine after the flick end), each integrated into a rate residual
  ``-(1/I) int tau dt`` and fitted by least squares; the best by BIC, with its
  parameters in their units.

The residual is ``model - measured``; a missing torque ``tau`` leaves a rate
residual whose slope is ``-tau / I`` (I the principal inertia of the axis).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from kickflip.planner.diagnosis.phases import AXES, PHASES, phase_masks
from kickflip.planner.signals import DECAY_GRID_S, Whiteness, damped_sine_fit, ljung_box

#: exponents of the power-law basis scanned
POWER_GRID = np.arange(0.5, 3.501, 0.01)
#: an axis whose weighted residual is not white holds structure when its reduced chi-square is
#: above this (below, what is left is within a model-shape mismatch of the noise)
STRUCTURE_MIN_CHI2 = 1.5


@dataclass(frozen=True)
class TorqueForm:
    """One form of missing torque fitted to an axis's residual: ``name``, its formula, its
    parameters (name -> value, units in the names), the weighted SSR it leaves (``cost``) and
    its BIC (``cost + k ln n``)."""

    name: str
    formula: str
    params: dict[str, float]
    cost: float
    bic: float

    def describe(self) -> str:
        vals = ", ".join(f"{k} = {v:.3g}" for k, v in self.params.items())
        return f"{self.formula} ({vals})"

    def to_json(self) -> dict:
        return {"name": self.name, "formula": self.formula, "params": dict(self.params), "cost": self.cost}


@dataclass(frozen=True)
class AxisStructure:
    """The structure left on one axis (module docstring)."""

    axis: str
    chi2: float
    x_noise: float
    whiteness: Whiteness
    phase: str
    phase_share: float
    freq_hz: float
    decay_s: float
    corr_rates: dict[str, float]
    corr_force: float | None
    torque_form: TorqueForm | None = None

    def describe(self) -> str:
        osc = (
            f"a {self.freq_hz:.3g} Hz oscillation decaying at {1.0 / self.decay_s:.3g} 1/s"
            if self.freq_hz > 0
            else f"a trend (no oscillation; time constant {1e3 * self.decay_s:.3g} ms)"
        )
        corr = max(self.corr_rates.items(), key=lambda kv: abs(kv[1]))
        text = (
            f"axis {self.axis}: {self.x_noise:.1f}x the noise, most in the {self.phase.replace('_', ' ')} "
            f"phase ({100 * self.phase_share:.0f} % of its excess), {osc}; correlation {corr[1]:+.2f} with "
            f"the {corr[0]} rate"
        )
        if self.corr_force is not None:
            text += f", {self.corr_force:+.2f} with the force"
        if self.torque_form is not None:
            text += f"; best missing torque: {self.torque_form.describe()}"
        return text

    def short(self) -> str:
        """The same in one short line (figures)."""
        osc = f"{self.freq_hz:.3g} Hz" if self.freq_hz > 0 else "trend"
        rates = ", ".join(f"{a} {v:+.2f}" for a, v in self.corr_rates.items())
        text = (
            f"axis {self.axis}: {self.x_noise:.1f}x noise, {self.phase.replace('_', ' ')} "
            f"({100 * self.phase_share:.0f} %), {osc}, decay {1.0 / self.decay_s:.3g} 1/s; "
            f"corr. rates {rates}"
        )
        if self.corr_force is not None:
            text += f", force {self.corr_force:+.2f}"
        if self.torque_form is not None:
            vals = ", ".join(f"{k} {v:.3g}" for k, v in self.torque_form.params.items())
            text += f"; torque: {self.torque_form.name.replace('_', ' ')} ({vals})"
        return text

    def to_json(self) -> dict:
        w = self.whiteness
        return {
            "axis": self.axis,
            "chi2": self.chi2,
            "x_noise": self.x_noise,
            "ljung_box": {"statistic": w.statistic, "lags": w.lags, "p_value": w.p_value},
            "max_abs_autocorrelation": w.max_abs_acf,
            "white_noise_band": w.band,
            "phase": self.phase,
            "phase_share": self.phase_share,
            "freq_hz": self.freq_hz,
            "decay_s": self.decay_s,
            "corr_rates": dict(self.corr_rates),
            "corr_force": self.corr_force,
            "torque_form": None if self.torque_form is None else self.torque_form.to_json(),
        }


@dataclass(frozen=True)
class Unexplained:
    """The residual of the extended model: ``above_noise`` (its reduced chi-square above the
    floor), ``times_noise`` (its RMS over the rest noise), the whiteness of every axis
    (``whiteness``) and the structure of each axis that is above the noise and not white
    (``axes``, worst first)."""

    above_noise: bool
    chi2: float
    times_noise: float
    whiteness: dict[str, Whiteness]
    axes: tuple[AxisStructure, ...] = field(default=())

    def remains(self) -> str:
        """The structure left, axis by axis (or that none of the axes holds any)."""
        if not self.axes:
            return "no axis holds structure (the excess is spread like noise)"
        return "; ".join(a.describe() for a in self.axes)

    def summary(self) -> str:
        """One line: within the noise, or what remains and that the library lacks it."""
        if not self.above_noise:
            return "fits to within the noise"
        head = f"no candidate in the library explains the misfit ({self.times_noise:.1f} times the noise)"
        return f"{head}; what remains: {self.remains()}"

    def to_json(self) -> dict:
        return {
            "above_noise": self.above_noise,
            "chi2": self.chi2,
            "times_noise": self.times_noise,
            "whiteness": {
                a: {"statistic": w.statistic, "lags": w.lags, "p_value": w.p_value, "white": w.white}
                for a, w in self.whiteness.items()
            },
            "axes": [a.to_json() for a in self.axes],
            "summary": self.summary(),
        }


#: a damped sine is reported as an oscillation when a whole cycle fits in the samples it describes
#: and its phase advances by at least this per decay time, rad (else: a trend)
OSCILLATION_MIN_PHASE_PER_DECAY = 0.75


def _oscillates(ring, span_s: float) -> bool:
    f = ring.freq_hz
    return f * span_s >= 1.0 and 2 * np.pi * f * ring.decay_s >= OSCILLATION_MIN_PHASE_PER_DECAY


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    den = float(np.sqrt((a @ a) * (b @ b)))
    return float(a @ b / den) if den > 0 else 0.0


def _cumtrapz(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out


def _linear_fit(cols: list[np.ndarray], y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float]:
    a = np.stack(cols, axis=1) * w[:, None]
    coef, *_ = np.linalg.lstsq(a, y * w, rcond=None)
    r = y * w - a @ coef
    return coef, float(r @ r)


def torque_forms(
    time_s: np.ndarray,
    residual_rps: np.ndarray,
    sigma_rps: np.ndarray,
    rate_rps: np.ndarray,
    inertia_kgm2: float,
    onset_s: float,
) -> list[TorqueForm]:
    """The basis of missing torques fitted to one axis's rate residual (module docstring), best
    (lowest BIC) first.  ``rate_rps`` is the measured rate of that axis; ``onset_s`` the flick end.
    Each torque ``tau`` predicts the residual ``-(1/I) int tau dt`` from the first sample, plus an
    offset (the residual's value at the window's start)."""
    t = np.asarray(time_s, float)
    y = np.asarray(residual_rps, float)
    w = 1.0 / np.asarray(sigma_rps, float)
    n = len(y)
    one = np.ones_like(t)
    out: list[TorqueForm] = []

    def integrated(tau_shape: np.ndarray) -> np.ndarray:
        return -_cumtrapz(t, tau_shape) / inertia_kgm2

    def one_shape(grid: np.ndarray, shape) -> tuple[float, float, float]:
        """``(cost, grid value, amplitude)`` of the best torque ``amplitude * shape(value)``."""
        fits = []
        for g in grid:
            coef, cost = _linear_fit([integrated(shape(float(g))), one], y, w)
            fits.append((cost, float(g), float(coef[0])))
        return min(fits)

    after = t >= onset_s
    s = np.where(after, t - onset_s, 0.0)
    # a power law of the rate, tau = -c sign(w) |w|^p; an exponential after the flick end
    cost, p, c = one_shape(POWER_GRID, lambda p: -np.sign(rate_rps) * np.abs(rate_rps) ** p)
    law = "tau = -c sign(w) |w|^p"
    out.append(TorqueForm("power_law", law, {"c_Nm_per_radps_p": c, "p": p}, cost, cost + 3 * np.log(n)))
    cost, tau, a = one_shape(DECAY_GRID_S, lambda tau: np.where(after, np.exp(-s / tau), 0.0))
    law = "tau = A exp(-(t - t_end)/T) after the flick end"
    out.append(TorqueForm("exponential", law, {"A_Nm": a, "T_s": tau}, cost, cost + 3 * np.log(n)))
    # a damped sine after the flick end: from the damped sine of the residual itself
    if int(after.sum()) >= 12:
        ring = damped_sine_fit(t[after], y[after], w[after])
        if ring.freq_hz > 0:
            f, tau = ring.freq_hz, ring.decay_s
            ph = 2 * np.pi * f * s
            env = np.where(after, np.exp(-s / tau), 0.0)
            cols = [integrated(env * np.cos(ph)), integrated(env * np.sin(ph)), one]
            coef, cost = _linear_fit(cols, y, w)
            out.append(
                TorqueForm(
                    "damped_sine",
                    "tau = exp(-(t - t_end)/T) (A cos(2 pi f (t - t_end)) + B sin(...)) after the flick end",
                    {"A_Nm": float(coef[0]), "B_Nm": float(coef[1]), "f_Hz": f, "T_s": tau},
                    cost,
                    cost + 5 * np.log(n),
                )
            )
    return sorted(out, key=lambda f: f.bic)


def describe_unexplained(
    time_s: np.ndarray,
    residual_dps: np.ndarray,
    sigma_dps: np.ndarray,
    measured_dps: np.ndarray,
    noise_dps: np.ndarray,
    phases_s: tuple[float, float, float],
    floor_chi2: float,
    inertia_kgm2: Mapping[str, float] | None = None,
    force_N: np.ndarray | None = None,
    n_params: int = 0,
) -> Unexplained:
    """The `Unexplained` of a residual ``model - measured`` (K, 3, deg/s) with per-sample weights
    ``sigma_dps`` (K, 3) and rest noise ``noise_dps`` (3), over a fit window whose phases start at
    ``phases_s`` (flick start, flick end, free flight).  ``inertia_kgm2`` (axis -> principal
    inertia) enables the basis of missing torques; ``force_N`` (K) the correlation with the force;
    ``n_params`` the extended model's free parameters (the noise expectation of its cost)."""
    t = np.asarray(time_s, float)
    res = np.asarray(residual_dps, float)
    sig = np.asarray(sigma_dps, float)
    meas = np.asarray(measured_dps, float)
    z = res / sig
    n_res = z.size
    chi2 = float(np.sum(z**2) / max(n_res - n_params, 1))
    rms = float(np.sqrt(np.mean(res**2)))
    noise = float(np.sqrt(np.mean(np.asarray(noise_dps, float) ** 2)))
    whiteness = {a: ljung_box(z[:, k]) for k, a in enumerate(AXES)}
    chi2_axes = {a: float(np.mean(z[:, k] ** 2)) for k, a in enumerate(AXES)}
    structured = [a for a in AXES if chi2_axes[a] > STRUCTURE_MIN_CHI2 and not whiteness[a].white]
    above = chi2 > floor_chi2 or bool(structured)
    structures: list[AxisStructure] = []
    masks = phase_masks(t, *phases_s)
    for k, a in enumerate(AXES):
        chi2_k = chi2_axes[a]
        if a not in structured:
            continue
        excess = {ph: float(np.sum(z[masks[ph], k] ** 2) - masks[ph].sum()) for ph in PHASES}
        total = sum(max(v, 0.0) for v in excess.values())
        phase = max(excess, key=excess.get)
        share = max(excess[phase], 0.0) / total if total > 0 else 0.0
        start = t[masks[phase]][0] if masks[phase].any() else t[0]
        sel = t >= start
        ring = damped_sine_fit(t[sel], res[sel, k], 1.0 / sig[sel, k])
        corr_force = None
        if force_N is not None and np.ptp(force_N) > 0:
            corr_force = _corr(res[:, k], np.asarray(force_N, float))
        form = None
        if inertia_kgm2 is not None:
            forms = torque_forms(
                t,
                np.radians(res[:, k]),
                np.radians(sig[:, k]),
                np.radians(meas[:, k]),
                float(inertia_kgm2[a]),
                float(phases_s[1]),
            )
            form = forms[0] if forms else None
        structures.append(
            AxisStructure(
                axis=a,
                chi2=chi2_k,
                x_noise=float(np.sqrt(np.mean(res[:, k] ** 2)) / float(np.asarray(noise_dps)[k])),
                whiteness=whiteness[a],
                phase=phase,
                phase_share=share,
                freq_hz=ring.freq_hz if _oscillates(ring, float(t[sel][-1] - t[sel][0])) else 0.0,
                decay_s=ring.decay_s,
                corr_rates={b: _corr(res[:, k], meas[:, j]) for j, b in enumerate(AXES)},
                corr_force=corr_force,
                torque_form=form,
            )
        )
    structures.sort(key=lambda s: -s.chi2)
    return Unexplained(above, chi2, rms / noise if noise > 0 else float("inf"), whiteness, tuple(structures))

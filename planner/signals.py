"""Structure in a fit residual: whiteness, dominant frequency, a damped-sine fit.

Plain NumPy/SciPy on sampled signals (times need not be uniform), used by the
form choice of a fit (`planner.fit.forms`: does the roll residual after the
flick ring?) and by the report of what a diagnosis leaves unexplained
(`planner.diagnosis.unexplained`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import chdtrc

#: decay times of the damped-sine grid, s (log-spaced; the fit refines between them)
DECAY_GRID_S = np.geomspace(0.004, 1.0, 18)
#: finest frequency step of the grid, as a fraction of 1 / (signal length)
FREQ_STEP_FRACTION = 0.25


@dataclass(frozen=True)
class Whiteness:
    """Ljung-Box test of one residual series: ``statistic`` (Q over ``lags`` lags), ``p_value``
    (chi-square with ``lags`` degrees of freedom), ``max_abs_acf`` (largest normalised
    autocorrelation over the lags) against ``band`` (its 95 % white-noise band, 1.96/sqrt(n))."""

    statistic: float
    lags: int
    p_value: float
    max_abs_acf: float
    band: float

    @property
    def white(self) -> bool:
        """No evidence against white noise at the 1 % level."""
        return bool(self.p_value >= 0.01)


def autocorrelation(x: np.ndarray, lags: int) -> np.ndarray:
    """Normalised autocorrelation of ``x`` (mean removed) at lags 1..``lags``."""
    x = np.asarray(x, float) - np.mean(x)
    den = float(x @ x)
    if den <= 0 or len(x) < 3:
        return np.zeros(lags)
    return np.array([float(x[k:] @ x[:-k]) / den for k in range(1, lags + 1)])


def ljung_box(x: np.ndarray, lags: int | None = None) -> Whiteness:
    """Ljung-Box whiteness test of the series ``x`` (default lags: min(20, n/5))."""
    n = len(x)
    lags = int(max(1, min(20, n // 5))) if lags is None else int(lags)
    r = autocorrelation(x, lags)
    k = np.arange(1, lags + 1)
    q = float(n * (n + 2) * np.sum(r**2 / np.maximum(n - k, 1)))
    return Whiteness(q, lags, float(chdtrc(lags, q)), float(np.max(np.abs(r))), 1.96 / np.sqrt(n))


def dominant_frequency(time_s: np.ndarray, y: np.ndarray, max_hz: float | None = None) -> float:
    """Frequency (Hz) of the largest peak of the (Lomb-Scargle-like) periodogram of ``y`` (mean
    removed), above one cycle over the series; 0.0 when the series is too short."""
    t = np.asarray(time_s, float)
    y = np.asarray(y, float) - np.mean(y)
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    if span <= 0 or len(t) < 6:
        return 0.0
    nyq = 0.5 / float(np.median(np.diff(t)))
    top = min(nyq, max_hz or nyq)
    freqs = np.arange(1.0 / span, top, FREQ_STEP_FRACTION / span)
    if not len(freqs):
        return 0.0
    ph = 2 * np.pi * freqs[:, None] * t[None, :]
    power = (np.cos(ph) @ y) ** 2 + (np.sin(ph) @ y) ** 2
    return float(freqs[int(np.argmax(power))])


@dataclass(frozen=True)
class DampedSine:
    """``y(s) = offset + exp(-s/decay_s) (cos_amp cos(2 pi freq_hz s) + sin_amp sin(...))``
    fitted to a weighted series (s from its first sample); ``cost`` its weighted SSR,
    ``cost_offset`` the SSR of the offset alone, ``n`` the samples."""

    freq_hz: float
    decay_s: float
    cos_amp: float
    sin_amp: float
    offset: float
    cost: float
    cost_offset: float
    n: int

    @property
    def amplitude(self) -> float:
        return float(np.hypot(self.cos_amp, self.sin_amp))

    @property
    def explained(self) -> float:
        """Weighted SSR removed by the damped sine over the offset alone."""
        return float(self.cost_offset - self.cost)

    def value(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, float)
        ph = 2 * np.pi * self.freq_hz * s
        return self.offset + np.exp(-s / self.decay_s) * (
            self.cos_amp * np.cos(ph) + self.sin_amp * np.sin(ph)
        )

    def derivative(self) -> tuple[float, float]:
        """``(cos, sin)`` amplitudes of the time derivative of the oscillating part (same decay
        and frequency), per second."""
        w, r = 2 * np.pi * self.freq_hz, 1.0 / self.decay_s
        return float(-r * self.cos_amp + w * self.sin_amp), float(-r * self.sin_amp - w * self.cos_amp)


def _linear(s: np.ndarray, y: np.ndarray, w: np.ndarray, f: float, tau: float):
    ph = 2 * np.pi * f * s
    e = np.exp(-s / tau)
    cols = [np.ones_like(s), e * np.cos(ph), e * np.sin(ph)]
    if f == 0.0:
        cols = cols[:2] + [e * s]  # the sine column vanishes at 0 Hz: its limit sin(ws)/w instead
    a = np.stack(cols, axis=1) * w[:, None]
    coef, *_ = np.linalg.lstsq(a, y * w, rcond=None)
    res = y * w - a @ coef
    return coef, float(res @ res)


def _grid_best(s: np.ndarray, y: np.ndarray, w: np.ndarray, freqs: np.ndarray) -> tuple[float, float]:
    """``(freq, decay)`` of the grid point (``freqs`` x `DECAY_GRID_S`) whose linear fit (offset,
    cosine and sine amplitudes; at 0 Hz the sine's limit) leaves the least weighted SSR: the
    normal equations of every grid point solved at once."""
    ph = 2 * np.pi * freqs[:, None, None] * s[None, None, :]
    env = np.exp(-s[None, None, :] / DECAY_GRID_S[None, :, None])
    sine = np.where(freqs[:, None, None] > 0, np.sin(ph), s[None, None, :])
    cols = np.stack(np.broadcast_arrays(np.ones_like(ph * env), env * np.cos(ph), env * sine), axis=-1)
    a = cols * w[None, None, :, None]
    yw = y * w
    gram = np.einsum("ftni,ftnj->ftij", a, a) + 1e-12 * np.eye(3)
    rhs = np.einsum("ftni,n->fti", a, yw)
    coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
    cost = float(yw @ yw) - np.einsum("fti,fti->ft", rhs, coef)
    i, j = np.unravel_index(int(np.nanargmin(cost)), cost.shape)
    return float(freqs[i]), float(DECAY_GRID_S[j])


def damped_sine_fit(
    time_s: np.ndarray, y: np.ndarray, weight: np.ndarray | None = None, max_hz: float | None = None
) -> DampedSine:
    """Least-squares damped sine with an offset (`DampedSine`) of ``y`` at ``time_s``, weighted by
    ``weight`` (1/sigma; default 1): a grid over frequency (0 to ``max_hz``, default 0.4 times the
    sample rate) and decay (`DECAY_GRID_S`), the amplitudes and offset linear at each grid point,
    then a local refinement of frequency and decay (the linear part solved at each step)."""
    # imported here: ``scipy.optimize`` costs every process that imports this module (each diagnosis
    # worker, through `planner.fit.forms`) a share of its start-up, and few of them fit a damped sine
    from scipy.optimize import least_squares

    t = np.asarray(time_s, float)
    y = np.asarray(y, float)
    w = np.ones_like(y) if weight is None else np.asarray(weight, float)
    s = t - t[0]
    span = max(float(s[-1]), 1e-6)
    off = float(np.sum(w**2 * y) / np.sum(w**2))
    cost_off = float(np.sum((w * (y - off)) ** 2))
    top = 0.4 / float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    top = min(top, max_hz) if max_hz else top
    freqs = np.concatenate([[0.0], np.arange(0.5 / span, top, FREQ_STEP_FRACTION / span)])
    f0, tau0 = _grid_best(s, y, w, freqs)
    if f0 == 0.0:
        f0 = 0.25 / span  # the refinement starts near a slow oscillation (0 Hz has no sine column)

    def resid(p):
        # variable projection: offset and amplitudes linear at each (frequency, log decay)
        f, lt = p
        coef, _ = _linear(s, y, w, max(float(f), 1e-9), float(np.exp(lt)))
        ph = 2 * np.pi * f * s
        return w * (coef[0] + np.exp(-s / np.exp(lt)) * (coef[1] * np.cos(ph) + coef[2] * np.sin(ph)) - y)

    lo, hi = [0.0, np.log(1e-3)], [max(top, 1e-3), np.log(10.0)]
    p0 = np.clip([f0, np.log(tau0)], lo, hi)
    step = FREQ_STEP_FRACTION / span
    sol = least_squares(resid, p0, bounds=(lo, hi), x_scale=[step, 0.2], max_nfev=100)
    f, lt = sol.x
    (c, a, b), cost = _linear(s, y, w, max(float(f), 1e-9), float(np.exp(lt)))
    return DampedSine(float(f), float(np.exp(lt)), float(a), float(b), float(c), cost, cost_off, len(t))

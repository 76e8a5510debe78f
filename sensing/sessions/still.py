"""Still stretches of a session and the gyro bias.

A session need not start at rest.  The board is *still* where, over a window
of `STILL_WINDOW_S`, every gyro axis varies by less than `STILL_GYRO_STD_DPS`
(sensor noise, not riding vibration), every accelerometer axis by less than
`STILL_ACC_STD_G`, and the specific force is 1 g: nothing but gravity acts.
Runs of at least `MIN_STILL_S` give the gyro bias (their mean rate) and the
noise (their spread).  Without any, the bias is the median rate over the
riding outside the tricks (riding turns the board both ways: its mean rate is
about zero), and the report warns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: window of the still test, s
STILL_WINDOW_S = 0.2
#: still: spread of each gyro axis below this, deg/s (riding vibration is several deg/s)
STILL_GYRO_STD_DPS = 1.0
#: still: spread of each accelerometer axis below this, g
STILL_ACC_STD_G = 0.02
#: still: mean specific force within this of 1 g
STILL_GRAVITY_TOLERANCE_G = 0.05
#: shortest still stretch used, s
MIN_STILL_S = 0.2


@dataclass(frozen=True)
class GyroBias:
    """Gyro bias and noise (deg/s, sensor axes), where they came from (``"still"`` or
    ``"riding"``) and over how many samples / seconds."""

    bias_dps: np.ndarray
    noise_dps: np.ndarray
    source: str
    samples: int
    duration_s: float

    def to_json(self) -> dict:
        return {
            "bias_dps": self.bias_dps,
            "noise_dps": self.noise_dps,
            "from": self.source,
            "samples": self.samples,
            "duration_s": self.duration_s,
        }


def _rolling_std(x: np.ndarray, half: int) -> np.ndarray:
    """Standard deviation of each column over ``[k - half, k + half]`` (cumulative sums)."""
    n = len(x)
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x * x, axis=0)])
    idx = np.arange(n)
    lo, hi = np.maximum(idx - half, 0), np.minimum(idx + half + 1, n)
    cnt = (hi - lo)[:, None]
    mean = (c1[hi] - c1[lo]) / cnt
    var = (c2[hi] - c2[lo]) / cnt - mean**2
    return np.sqrt(np.maximum(var, 0.0)), mean


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` index ranges of the True runs of a boolean vector."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist(), strict=True))


def still_mask(time_s: np.ndarray, acc_g: np.ndarray, gyro_dps: np.ndarray) -> np.ndarray:
    """True where the board stands still (runs of at least `MIN_STILL_S`)."""
    n = len(time_s)
    if n < 3:
        return np.zeros(n, bool)
    period = float(np.median(np.diff(time_s)))
    half = max(1, int(round(STILL_WINDOW_S / period / 2)))
    g_std, _ = _rolling_std(gyro_dps, half)
    a_std, a_mean = _rolling_std(acc_g, half)
    still = (g_std.max(axis=1) < STILL_GYRO_STD_DPS) & (a_std.max(axis=1) < STILL_ACC_STD_G)
    still &= np.abs(np.linalg.norm(a_mean, axis=1) - 1.0) < STILL_GRAVITY_TOLERANCE_G
    out = np.zeros(n, bool)
    for a, b in runs(still):
        if time_s[b - 1] - time_s[a] >= MIN_STILL_S:
            out[a:b] = True
    return out


def gyro_bias(time_s: np.ndarray, gyro_dps: np.ndarray, still: np.ndarray, riding: np.ndarray) -> GyroBias:
    """Bias from the still samples, else the median rate of the ``riding`` samples."""
    if still.any():
        g = gyro_dps[still]
        dur = float(sum(time_s[b - 1] - time_s[a] for a, b in runs(still)))
        return GyroBias(g.mean(axis=0), g.std(axis=0, ddof=1), "still", int(still.sum()), dur)
    use = riding if riding.sum() >= 10 else np.ones(len(time_s), bool)
    g = gyro_dps[use]
    med = np.median(g, axis=0)
    noise = 1.4826 * np.median(np.abs(g - med), axis=0)
    dur = float(np.sum(np.diff(time_s, prepend=time_s[0])[use]))
    return GyroBias(med, noise, "riding", int(use.sum()), dur)

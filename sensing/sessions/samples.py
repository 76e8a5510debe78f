"""Which samples of a recording to trust: held repeats, dropouts and gaps.

- Held repeats: a row identical to the previous one in all six channels (a
  logger that writes its last reading again when no new one arrived, as BLE
  loggers do).  The repeat carries no new measurement: it is treated as a
  missing sample.
- Dropouts: rows whose six channels are all exactly zero (a sensor that lost
  its bus, a logger's filler rows).  Excluded.
- Gaps: time intervals between consecutive rows longer than `GAP_FACTOR` times
  the median interval (rows missing from the log).  Nothing is invented in a
  gap; the samples either side are used as they are, and a trick with a gap
  inside says so.

None of these is an error: `SampleQuality` reports them and the detector
works on the kept samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kickflip.sensing.recording import Recording

#: an interval longer than this many median intervals is a gap
GAP_FACTOR = 2.5


@dataclass(frozen=True)
class SampleQuality:
    """``keep`` (N,) True for the samples used; counts of held repeats and dropouts;
    ``gaps_s`` the (start, end) times of the gaps; ``sample_rate_hz`` the logging rate
    (median interval of all rows)."""

    keep: np.ndarray
    held_repeats: int
    dropouts: int
    gaps_s: tuple[tuple[float, float], ...]
    sample_rate_hz: float

    @property
    def held_fraction(self) -> float:
        """Share of the rows that are held repeats."""
        return self.held_repeats / max(len(self.keep), 1)

    def warnings(self) -> list[str]:
        """One warning per kind of problem found (none for a clean recording)."""
        out = []
        n = len(self.keep)
        if self.held_repeats:
            out.append(
                f"{self.held_repeats} held repeats ({100 * self.held_fraction:.0f} % of {n} rows, "
                "identical to the row before) treated as missing samples"
            )
        if self.dropouts:
            out.append(f"{self.dropouts} dropout rows (all six channels zero) excluded")
        if self.gaps_s:
            longest = max(b - a for a, b in self.gaps_s)
            out.append(
                f"{len(self.gaps_s)} gaps in the time stamps (longest {1e3 * longest:.0f} ms, first at "
                f"{self.gaps_s[0][0]:.3f} s)"
            )
        return out


def sample_quality(rec: Recording) -> SampleQuality:
    """Held repeats, dropouts and gaps of a recording (vectorised, no per-sample loop)."""
    data = np.hstack([rec.acc_g, rec.gyro_dps])
    dropout = np.all(data == 0.0, axis=1)
    held = np.zeros(rec.n, bool)
    held[1:] = np.all(data[1:] == data[:-1], axis=1) & ~dropout[1:]
    keep = ~(held | dropout)
    dt = np.diff(rec.time_s)
    median = float(np.median(dt)) if len(dt) else float("nan")
    big = np.nonzero(dt > GAP_FACTOR * median)[0]
    gaps = tuple((float(rec.time_s[k]), float(rec.time_s[k + 1])) for k in big)
    return SampleQuality(
        keep=keep,
        held_repeats=int(held.sum()),
        dropouts=int(dropout.sum()),
        gaps_s=gaps,
        sample_rate_hz=1.0 / median if median > 0 else float("nan"),
    )

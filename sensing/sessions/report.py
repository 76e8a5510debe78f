"""What `find_tricks` returns: one `Trick` per trick and a `TrickReport` per recording."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Trick:
    """One trick.  Times in s on the recording's clock; angles in deg; rates in deg/s.

    ``pop_s`` the tail strike starts; ``takeoff_s`` the tail leaves the ground;
    ``free_fall_s`` the board falls freely (the feet are off); ``landing_s`` the
    landing impact; ``airtime_s = landing_s - takeoff_s``; ``roll_deg`` the body-x
    rate integrated from ``pop_s`` to ``landing_s``; ``yaw_deg`` the heading change
    of the nose over the same interval; ``flip_turns`` and ``shove_half_turns`` the
    deck normal's turns (towards the kick side) and the nose's half turns the kind
    comes from; ``peak_rate_dps`` the largest |rate| per board axis; ``saturated_samples``
    samples with a gyro axis at full scale (rebuilt); ``landed`` the deck level after
    the impact; ``warnings`` what may make the numbers less certain."""

    kind: str
    pop_s: float
    takeoff_s: float
    free_fall_s: float
    landing_s: float
    airtime_s: float
    roll_deg: float
    yaw_deg: float
    pitch_peak_deg: float
    flip_turns: int
    shove_half_turns: int
    peak_rate_dps: tuple[float, float, float]
    saturated_samples: int
    landed: bool
    warnings: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["peak_rate_dps"] = list(self.peak_rate_dps)
        d["warnings"] = list(self.warnings)
        return d


@dataclass(frozen=True)
class TrickReport:
    """Every trick of a recording, in time order, and what the detector found about the
    recording: rate, held repeats, dropouts and gaps, the mounting, the gyro bias, the
    sensor position used (given or estimated from the flights), warnings."""

    tricks: tuple[Trick, ...]
    source: str
    sample_rate_hz: float
    duration_s: float
    samples: int
    held_repeats: int
    held_fraction: float
    dropouts: int
    gaps_s: tuple[tuple[float, float], ...]
    mounting: dict[str, Any]
    gyro_bias: dict[str, Any]
    sensor_position_m: tuple[float, float, float]
    sensor_position_from: str
    stance: str
    warnings: tuple[str, ...] = field(default=())

    @property
    def kinds(self) -> list[str]:
        return [t.kind for t in self.tricks]

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``kickflip tricks --json`` (docs/interfaces.md)."""
        return {
            "source": self.source,
            "tricks": [t.to_json() for t in self.tricks],
            "sample_rate_hz": self.sample_rate_hz,
            "duration_s": self.duration_s,
            "samples": self.samples,
            "held_repeats": self.held_repeats,
            "held_fraction": self.held_fraction,
            "dropouts": self.dropouts,
            "gaps": [{"start_s": a, "end_s": b} for a, b in self.gaps_s],
            "mounting": self.mounting,
            "gyro_bias": {
                k: np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
                for k, v in self.gyro_bias.items()
            },
            "sensor_position_m": list(self.sensor_position_m),
            "sensor_position_from": self.sensor_position_from,
            "stance": self.stance,
            "warnings": list(self.warnings),
        }

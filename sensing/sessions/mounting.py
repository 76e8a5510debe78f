"""How the IMU sits on the board: ``[sensor] axes`` and the residual tilt.

``[sensor] axes = ["-z", "x", "-y"]`` names, for the board's x, y and z, the
signed sensor axis that points along it; the board-frame reading is
``M @ sensor_reading`` with `axes_matrix`.  A signed permutation is exact, so
saturation flags move with their axes.

What is left after the permutation is a small tilt of the sensor on the board
(a few degrees: a crooked mount).  Where the board stands still, or rolls on
the ground, the mean specific force is gravity along the deck normal, +z;
the roll and pitch that turn the mean reading onto +z are the tilt
(`gravity_tilt`).  A tilt about the deck normal is invisible to gravity and is
not estimated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.rotations import gravity_tilt


def axes_matrix(axes: tuple[str, str, str]) -> np.ndarray:
    """The signed permutation ``M`` (3, 3) with ``board = M @ sensor``."""
    m = np.zeros((3, 3))
    for i, name in enumerate(axes):
        m[i, "xyz".index(name[-1])] = -1.0 if name.startswith("-") else 1.0
    return m


def tilt_matrix(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """``C = Ry(pitch) Rx(roll)``: from the permuted sensor frame to the board frame."""
    cr, sr, cp, sp = np.cos(roll_rad), np.sin(roll_rad), np.cos(pitch_rad), np.sin(pitch_rad)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return ry @ rx


@dataclass(frozen=True)
class Mounting:
    """The mounting used: ``axes`` (board x, y, z as signed sensor axes), the residual
    tilt of the sensor on the board (roll and pitch, deg) and where it came from
    (``"still"``, ``"riding"`` or ``"none"``)."""

    axes: tuple[str, str, str]
    tilt_roll_deg: float = 0.0
    tilt_pitch_deg: float = 0.0
    tilt_source: str = "none"

    @property
    def permutation(self) -> np.ndarray:
        return axes_matrix(self.axes)

    @property
    def tilt(self) -> np.ndarray:
        """From the permuted sensor frame to the board frame (3, 3)."""
        return tilt_matrix(np.radians(self.tilt_roll_deg), np.radians(self.tilt_pitch_deg))

    def to_json(self) -> dict:
        return {
            "axes": list(self.axes),
            "tilt_deg": [self.tilt_roll_deg, self.tilt_pitch_deg],
            "tilt_from": self.tilt_source,
        }


def estimate_tilt(acc_g: np.ndarray, axes: tuple[str, str, str], source: str) -> Mounting:
    """The mounting whose tilt turns the mean of ``acc_g`` (permuted sensor frame, g; samples
    where the board stands or rolls on the ground) onto the deck normal."""
    if len(acc_g) == 0:
        return Mounting(axes)
    roll, pitch = gravity_tilt(np.mean(acc_g, axis=0))
    return Mounting(axes, float(np.degrees(roll)), float(np.degrees(pitch)), source)

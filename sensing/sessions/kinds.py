"""What a trick was, from the board's attitude through it.

The gyro rates (board frame) are integrated to the attitude quaternion from the
pop to the landing (`integrate_gyro`: the exact rotation of each interval),
starting level as gravity shows it just before the pop.  From the attitude,
as unwrapped ZYX angles (spec section 1):

- the nose's heading is the yaw: its change, in half turns, is the shove
  (a shove-it is half a turn, a tre flip's shove a whole one);
- the roll, the turn about the long axis after heading and pitch are taken
  out, counts the deck normal's turns: the flip.

A combined flip and shove is a precessing rigid body: the body-x integral of
a tre flip is near -437 deg, not -360, but its roll is -360 and its heading
360; the count of turns never comes from the body-x integral.  With stance
``regular`` a kickflip turns negative about x; ``goofy`` mirrors it.
"""

from __future__ import annotations

import numpy as np

#: the kinds `classify` names
KINDS = (
    "ollie",
    "kickflip",
    "heelflip",
    "double_kickflip",
    "double_heelflip",
    "shove_it",
    "varial_kickflip",
    "varial_heelflip",
    "tre_flip",
    "other",
)

#: (flip turns towards the kick side, shove half turns, either direction) -> kind
_TABLE = {
    (0, 0): "ollie",
    (1, 0): "kickflip",
    (-1, 0): "heelflip",
    (2, 0): "double_kickflip",
    (-2, 0): "double_heelflip",
    (0, 1): "shove_it",
    (1, 1): "varial_kickflip",
    (-1, 1): "varial_heelflip",
    (1, 2): "tre_flip",
}


def turns(roll_change_deg: float, heading_change_deg: float, stance: str) -> tuple[int, int]:
    """``(flip, shove)``: whole turns of the deck normal towards the kick side (positive: a
    kickflip's direction for the stance) and half turns of the nose's heading (either way)."""
    flip = int(np.round(roll_change_deg / 360.0))
    if stance == "regular":
        flip = -flip
    shove = int(abs(np.round(heading_change_deg / 180.0)))
    return flip, shove


def classify(roll_change_deg: float, heading_change_deg: float, stance: str) -> str:
    """The kind of a trick from its roll and heading changes (deg) through the flight."""
    return _TABLE.get(turns(roll_change_deg, heading_change_deg, stance), "other")

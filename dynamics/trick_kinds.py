"""The tricks the planner aims for: the deck normal's turns and the nose's heading at the target.

A kind is a number of flips (whole turns of the deck normal, towards the kick side of the
stance: a kickflip's direction) and of shove half turns (the nose's heading; negative for a
backside shove of a regular rider, whose heels are on +y).  For stance ``regular`` a kickflip
turns negative about the board's x (to the nose); ``goofy`` mirrors every sign.  The
conventions are ``kickflip tricks``' (`sensing.sessions.kinds`): a planned trick lands as the kind
that classifies it.

A combined flip and shove is a precessing rigid body: its targets are the ZYX roll (the deck
normal's turns once heading and pitch are taken out) and the ZYX yaw (the heading), never the
integral of the body-x rate.
"""

from __future__ import annotations

from dataclasses import dataclass

from kickflip.dynamics.errors import InputError

#: the stances of ``[rider] stance``
STANCES = ("regular", "goofy")

#: kind -> (flips towards the kick side, signed shove half turns for a regular rider)
TRICK_TURNS: dict[str, tuple[int, int]] = {
    "kickflip": (1, 0),
    "heelflip": (-1, 0),
    "double_kickflip": (2, 0),
    "double_heelflip": (-2, 0),
    "shove_it": (0, -1),  # backside
    "varial_kickflip": (1, -1),  # kickflip + backside shove
    "varial_heelflip": (-1, 1),  # heelflip + frontside shove
    "tre_flip": (1, -2),  # kickflip + 360 backside shove
}
PLAN_KINDS: tuple[str, ...] = tuple(TRICK_TURNS)


@dataclass(frozen=True)
class TrickTarget:
    """What a kind asks for at the target time: roll (deg, unwrapped) and, for a kind with a shove,
    the heading change (deg, unwrapped yaw; None: not targeted)."""

    kind: str
    stance: str
    roll_deg: float
    heading_deg: float | None

    @property
    def has_shove(self) -> bool:
        return self.heading_deg is not None


def parse_kind(kind: str) -> str:
    """A planner kind by name; `InputError` naming the kinds otherwise."""
    if kind not in TRICK_TURNS:
        raise InputError(f"unknown trick kind {kind!r}; choose from {', '.join(PLAN_KINDS)}")
    return kind


def trick_target(kind: str, stance: str = "regular") -> TrickTarget:
    """The roll and heading targets of ``kind`` for ``stance`` (``"regular"`` or ``"goofy"``)."""
    flips, half_turns = TRICK_TURNS[parse_kind(kind)]
    if stance not in STANCES:
        raise InputError(f'stance must be "regular" or "goofy", got {stance!r}')
    sign = -1.0 if stance == "regular" else 1.0  # a kickflip: negative roll for a regular rider
    heading = -sign * 180.0 * half_turns if half_turns else None
    return TrickTarget(kind, stance, sign * 360.0 * flips + 0.0, heading)  # + 0.0: no -0 roll

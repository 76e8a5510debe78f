"""Board geometry, mass and principal inertia (body frame, SI units).

Body frame: origin at the centre of mass, x along the length towards the nose,
y across the width, z normal to the deck, up.  The principal axes are the body
axes, so the inertia tensor is diagonal ``diag(Ix, Iy, Iz)`` in kg m^2.
"""

from __future__ import annotations

from dataclasses import dataclass

from kickflip.dynamics.errors import InputError


def plate_inertia_kgm2(length_m: float, width_m: float, mass_kg: float) -> tuple[float, float, float]:
    """Principal inertia of a thin uniform rectangular plate (spec section 2).

    Returns ``(Ix, Iy, Iz)`` in kg m^2: roll about the long axis ``m W^2/12``,
    pitch ``m L^2/12`` and yaw ``m (L^2 + W^2)/12``.
    """
    ix = mass_kg * width_m**2 / 12.0
    iy = mass_kg * length_m**2 / 12.0
    return ix, iy, ix + iy


@dataclass(frozen=True)
class Board:
    """A board: deck size, mass and principal inertia.

    ``inertia_kgm2`` is ``None`` for the thin-plate formula of spec section 2,
    or an explicit ``(Ix, Iy, Iz)`` in kg m^2 about the centre of mass.
    """

    length_m: float
    width_m: float
    mass_kg: float
    inertia_kgm2: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("length_m", "width_m", "mass_kg"):
            value = getattr(self, name)
            if not value > 0.0:
                raise InputError(f"[board] {name} must be positive, got {value}")
        if self.inertia_kgm2 is not None:
            ix, iy, iz = self.inertia_kgm2
            if min(ix, iy, iz) <= 0.0:
                raise InputError(f"[board] inertia_kgm2 must be positive, got {self.inertia_kgm2}")
            # Triangle inequality of principal moments of any physical body.
            if ix + iy < iz * (1 - 1e-9) or iy + iz < ix * (1 - 1e-9) or ix + iz < iy * (1 - 1e-9):
                raise InputError(
                    f"[board] inertia_kgm2 {self.inertia_kgm2} violates the triangle inequality "
                    "of principal moments (each must be at most the sum of the other two)"
                )

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Principal inertia ``(Ix, Iy, Iz)`` in kg m^2 (override or plate formula)."""
        if self.inertia_kgm2 is not None:
            return tuple(float(v) for v in self.inertia_kgm2)  # type: ignore[return-value]
        return plate_inertia_kgm2(self.length_m, self.width_m, self.mass_kg)


#: the range of real boards, from a fingerboard to a longboard: (low, high) per dimension
REAL_BOARD_RANGES: dict[str, tuple[float, float]] = {
    "length_m": (0.08, 1.6),
    "width_m": (0.02, 0.4),
    "mass_kg": (0.005, 10.0),
}
#: unit slips to name when a value is outside the range: (factor to apply, what the value held)
_UNIT_SLIPS: dict[str, tuple[tuple[float, str], ...]] = {
    "length_m": ((1e-3, "millimetres? divide by 1000"), (1e-2, "centimetres? divide by 100")),
    "width_m": ((1e-3, "millimetres? divide by 1000"), (1e-2, "centimetres? divide by 100")),
    "mass_kg": ((1e-3, "grams? divide by 1000"),),
}


def check_real_board(board: Board, source: str = "<board>") -> None:
    """Refuse (`InputError`) a board no real board resembles, naming the likely unit slip
    (a length of 303.72 "m" is millimetres)."""
    for name, (lo, hi) in REAL_BOARD_RANGES.items():
        value = getattr(board, name)
        if lo <= value <= hi:
            continue
        hint = next((h for f, h in _UNIT_SLIPS[name] if lo <= value * f <= hi), None)
        if hint is None:
            hint = f"real boards have {lo:g}-{hi:g} {name.rsplit('_', 1)[1]}"
        raise InputError(f"{source}: [board] {name} = {value:g} is not a skateboard's: {hint}")


#: The seed paper's 3D-printed miniature board (its Table 2).
PAPER_BOARD = Board(length_m=0.30372, width_m=0.120, mass_kg=0.300)

# A complete street board: deck 0.80 m x 0.21 m, 2.4 kg with trucks and wheels.
# Pendulum measurements put the pitch inertia at 0.084-0.100 kg m^2 (we take
# 0.092); about half the roll inertia comes from trucks and wheels, which hang
# below the deck, so roll is twice the deck-only plate value of the deck mass
# (1.4 kg): Ix = 2 * 1.4 * 0.21^2 / 12.  Yaw follows from Iz ~ Ix + Iy for a
# flat-ish body, increased slightly for the trucks' spread.
_STREET_IX = 2.0 * 1.4 * 0.21**2 / 12.0
STREET_BOARD = Board(
    length_m=0.80,
    width_m=0.21,
    mass_kg=2.4,
    inertia_kgm2=(_STREET_IX, 0.092, 0.092 + _STREET_IX),
)

PRESETS: dict[str, Board] = {"paper": PAPER_BOARD, "street": STREET_BOARD}


def preset(name: str) -> Board:
    """Return a board preset by name (``paper`` or ``street``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(f"unknown board preset {name!r}; choose from {sorted(PRESETS)}") from None

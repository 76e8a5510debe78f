"""Real effects outside the library, to grow it in tests and studies of false discoveries.

Each is a physically plausible term no hidden-effect truth contains (`kickflip.testing.hidden_truth`
has none of them): registered with `kickflip.dynamics.effects.extra_effects`, they are candidates a
diagnosis tries, and every time one is named on a hidden-effect case it is a false discovery.
`extra_library` makes fresh instances (an effect object belongs to one registry block).
"""

from __future__ import annotations

import casadi as ca

from kickflip.dynamics.effect import DynamicsContext, Effect, Param


class _ViscousDamping(Effect):
    """Viscous damping of one body rate, ``tau_i = -c w_i`` (a bearing or a soft mount)."""

    channel = "torque"
    axis: int = 0

    def torque_Nm(self, ctx: DynamicsContext) -> ca.SX:
        tau = [0, 0, 0]
        tau[self.axis] = -ctx.theta[self.params[0].name] * ctx.omega_rps[self.axis]
        return ca.vertcat(*tau)


def _damping(axis: int, rate: str, upper: float, typical: float) -> type[Effect]:
    """The `_ViscousDamping` of one axis (``rate``: roll, pitch or yaw), as its own effect class."""
    name, w = f"viscous_{rate}", "xyz"[axis]
    attrs = {
        "name": name,
        "summary": f"viscous damping of the {rate} rate",
        "description": f"a {rate} torque proportional to the {rate} rate: tau_{w} = -c_Nms * w_{w}",
        "params": (
            Param(f"{name}.c_Nms", "N m s", 0.0, 0.0, upper, typical / 3, "damping", typical=typical),
        ),
        "axis": axis,
    }
    return type(f"Viscous{rate.title()}", (_ViscousDamping,), attrs)


ViscousRoll = _damping(0, "roll", 1e-3, 3e-5)
ViscousPitch = _damping(1, "pitch", 1e-2, 3e-4)
ViscousYaw = _damping(2, "yaw", 1e-2, 3e-4)


def extra_library() -> tuple[Effect, ...]:
    """Fresh instances of the effects of this module (for one `extra_effects` block)."""
    return (ViscousRoll(), ViscousPitch(), ViscousYaw())


#: the names of the effects `extra_library` adds
EXTRA_EFFECTS: tuple[str, ...] = tuple(e.name for e in (ViscousRoll, ViscousPitch, ViscousYaw))

"""The planning problem: decision variables, the flight grid and the flight function.

A plan is the vector ``z`` laid out by `planner.plan.variables.PLAN` (names in `VARIABLES`):

``force_N``      flick force magnitude, N (0 .. ``force_max_N``)
``point_x_m``    application point, body x, m (within ``x_range_m``)
``point_y_m``    application point, body y, m (within ``y_range_m``)
``tilt_x``       direction tilt: the world-frame direction is ``(tilt_x, tilt_y, -1) / norm``
``tilt_y``       (smooth, unique; the cone ``angle <= cone_deg`` is ``tilt_x^2 + tilt_y^2 <= tan^2 cone``)
``duration_s``   flick duration, s (the start is the experiment's)

and the back foot's scoop (``scoop_*``, `planner.plan.variables`), free for a kind with a shove.

Targets: the unwrapped roll at the target time (``[plan] target_roll_deg``), or a trick kind
(``[plan] kind``, `dynamics.trick_kinds`): its roll and, for a shove-it, varial or tre flip, the
unwrapped heading (ZYX yaw) as a second equality, both mirrored for a goofy rider.

The flight function integrates the one model (`dynamics.model.get_model(name).step`,
composed by `dynamics.integrators.trajectory_function`) on a grid whose step
sizes are *functions of the duration*: ``n_pre`` steps before the flick,
``n_flick`` inside it, ``n_post`` from its end to the target time, so the flick
edges are always knots and the duration can be a decision variable.

Unwrapped roll without a singularity: at each knot the ZYX roll is
``atan2(s, c)`` with ``s = 2(w x + y z)``, ``c = 1 - 2(x^2 + y^2)``; the roll
increment between consecutive knots is the angle of ``(s1 + i c1)`` relative to
``(s0 + i c0)``, ``atan2(s1 c0 - c1 s0, c1 c0 + s1 s0)``, smooth as long as one
step turns the board by less than 180 deg (a 1 ms step at 3000 deg/s turns
3 deg).  Their sum is exactly the unwrapped roll that `simulate` reports
(numpy's unwrap of the same sequence), differentiable, with no extra state and
no second model.  The paper model integrates Euler-angle rates, so its roll
state is already unwrapped (`dynamics.state.AttitudeForm` holds both).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from kickflip.dynamics.effects import EFFECTS, LAYOUT
from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment, Initial, default_experiment
from kickflip.dynamics.integrators import effects_neutral
from kickflip.dynamics.model import get_model
from kickflip.dynamics.simulate import initial_state, theta_for
from kickflip.dynamics.state import AttitudeForm
from kickflip.dynamics.trick_kinds import TrickTarget, parse_kind, trick_target
from kickflip.planner.calibration import PLAN_OWNED
from kickflip.planner.plan.functions import (
    Structure,
    flight_function,
    flight_params,
    simulation_functions,
    use_compiled,
)
from kickflip.planner.plan.variables import PLAN, SCOOP_VARIABLES, plan_values, scoop_direction

VARIABLES: tuple[str, ...] = PLAN.names
#: ``--vary`` groups -> decision variables
VARY_GROUPS: dict[str, tuple[str, ...]] = {
    "force": ("force_N",),
    "point": ("point_x_m", "point_y_m"),
    "direction": ("tilt_x", "tilt_y"),
    "duration": ("duration_s",),
    "scoop": ("scoop_N", "scoop_x_m", "scoop_start_s", "scoop_duration_s"),
    "scoop_direction": ("scoop_tilt_x", "scoop_tilt_z"),
}
DEFAULT_VARY = ("force", "point", "direction")
#: the groups a kind with a shove adds to the default (the scoop, the second force)
SCOOP_VARY = ("scoop", "scoop_direction")
OBJECTIVES = ("peak-pitch", "pitch-at-target")
#: planning integration step, s: coarser than the 1 ms of ``simulate`` (fewer steps per solve); its
#: roll and pitch error against DOP853 at rtol 1e-10 on the paper's flick was measured by hand, far
#: below the planner's precision, and is not recorded in benchmarks/RESULTS.md (whose "The library's
#: integration step" table has `simulate`'s errors by step)
PLAN_MAX_STEP_S = 2.5e-3
#: the multi-start of ``kickflip plan`` and `planner.plan.solve.solve_plan`: plans screened in one
#: batched call (by local solver), and local solves from the best of them (by objective).  Peak
#: pitch: 32 + 1 with the SQP and 64 + 1 with IPOPT found the optimum of a far larger multi-start
#: (1024 starts + 6 runs) on seeded runs of 7 problems (paper experiment; -720 deg at 0.45 s;
#: targets 0.25 s and 0.45 s; paper model; rebound + table_contact; free duration) and of the double
#: kickflip, where IPOPT with 32 + 1 (and the previous screen merit) sometimes missed it.  Pitch
#: at the target is multimodal (the pitch oscillates): one IPOPT run sometimes ends in a local
#: minimum, two runs (after 32 SQP or 64 IPOPT starts) found the zero on every seed tried.  These
#: seed studies were run by hand and are not in benchmarks/RESULTS.md (its "Planning" section has
#: the defaults' multi-start reliability on the paper experiment)
DEFAULT_STARTS = 32
STARTS_BY_SOLVER = {"sqp": DEFAULT_STARTS, "ipopt": 64}
DEFAULT_LOCAL = {"peak-pitch": 1, "pitch-at-target": 2}
#: with the scoop free (a shove: eleven free variables, two equalities) at least this many screened
#: plans and local solves: on the street preset's tre flip 32 + 1 ended in a local optimum of twice
#: the least peak pitch (regular stance; the goofy mirror found the least), 64 + 2 found it in both
#: stances, as did 128 + 3 and 256 + 3 (compared by hand; not recorded in benchmarks/RESULTS.md)
SCOOP_STARTS, SCOOP_LOCAL = 64, 2


def default_starts(problem: PlanProblem, solver: str) -> int:
    """Plans screened by default: `STARTS_BY_SOLVER`, at least `SCOOP_STARTS` with the scoop free."""
    n = STARTS_BY_SOLVER[solver]
    return max(n, SCOOP_STARTS) if problem.scoop else n


def default_local(problem: PlanProblem) -> int:
    """Local solves by default: `DEFAULT_LOCAL` of the objective, at least `SCOOP_LOCAL` with the
    scoop free."""
    n = DEFAULT_LOCAL[problem.objective]
    return max(n, SCOOP_LOCAL) if problem.scoop else n


#: bounds of a free flick duration, s (a toe flick lasts tens of milliseconds)
DURATION_RANGE_S = (0.005, 0.080)


def parse_vary(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"force,point"`` -> ``("force", "point")`` in canonical order; InputError if unknown."""
    if text is None:
        return DEFAULT_VARY
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else [str(s) for s in text]
    items = [s for s in items if s]
    if not items:
        raise InputError("--vary: give at least one of " + ", ".join(VARY_GROUPS))
    for s in items:
        if s not in VARY_GROUPS:
            raise InputError(f"--vary: unknown factor {s!r}; choose from {', '.join(VARY_GROUPS)}")
    return tuple(g for g in VARY_GROUPS if g in items)


def direction_from_tilt(tilt_x: float, tilt_y: float) -> np.ndarray:
    """World-frame unit direction ``(tilt_x, tilt_y, -1) / norm``."""
    v = np.array([tilt_x, tilt_y, -1.0])
    return v / np.linalg.norm(v)


def tilt_from_direction(direction: Sequence[float]) -> tuple[float, float]:
    """Inverse of `direction_from_tilt`; InputError if the direction does not point down."""
    d = np.asarray(direction, float)
    if not d[2] < -1e-9:
        raise InputError(f"flick direction {list(d)} must point downwards (negative world z) to plan")
    return float(d[0] / -d[2]), float(d[1] / -d[2])


@lru_cache(maxsize=64)
def _initial_state(model: str, roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """`dynamics.simulate.initial_state` for an attitude (it builds a CasADi function: once)."""
    exp = replace(default_experiment(), initial=Initial(roll_deg, pitch_deg, yaw_deg))
    return np.asarray(initial_state(exp, model), float)


@dataclass(frozen=True, eq=False)
class PlanProblem:
    """One planning problem on one experiment and model.

    ``values`` (LAYOUT name -> value) switches effects on (fitted or typical);
    ``vary`` are `VARY_GROUPS` names; ``objective`` one of `OBJECTIVES`.
    Targets default to the experiment's ``[plan]``.  Compared and hashed by
    identity (it caches its CasADi functions).
    """

    experiment: Experiment
    model: str = "rigid"
    vary: tuple[str, ...] = DEFAULT_VARY
    objective: str = "peak-pitch"
    values: Mapping[str, float] = field(default_factory=dict)
    target_time_s: float | None = None
    target_roll_deg: float | None = None
    max_step_s: float = PLAN_MAX_STEP_S
    #: the trick kind aimed for (`dynamics.trick_kinds`; default the experiment's ``[plan] kind``,
    #: None: the roll target alone)
    kind: str | None = None

    def __post_init__(self) -> None:
        get_model(self.model)
        if self.kind is not None:
            parse_kind(self.kind)
            if self.target_roll_deg is not None:
                raise InputError(
                    f"the trick kind {self.kind!r} and a target roll both set the target roll: give one"
                )
        if self.objective not in OBJECTIVES:
            raise InputError(f"--objective {self.objective!r}: choose from {', '.join(OBJECTIVES)}")
        for g in self.vary:
            if g not in VARY_GROUPS:
                raise InputError(f"--vary: unknown factor {g!r}")
        t = self.target_s
        if not t > self.experiment.flick.start_s + DURATION_RANGE_S[0]:
            start = self.experiment.flick.start_s
            raise InputError(f"target time {t} s must be after the flick start ({start} s)")
        if not t <= 5.0:
            raise InputError(f"target time {t} s: at most 5 s")
        if self.target_deg == 0.0 and self.target_heading_deg is None:
            raise InputError("target roll must be non-zero (e.g. -360 for a kickflip)")
        if self.target_heading_deg is not None and not self.scoop:
            raise InputError(
                f"a {self.trick_kind} turns the heading: the scoop must be free (--vary ...,scoop)"
            )
        if self.scoop and self.model != "rigid":
            raise InputError("the scoop (a shove) is planned in model rigid only")
        if "duration" not in self.vary and self.experiment.flick.end_s >= t:
            end = self.experiment.flick.end_s
            raise InputError(f"the flick (ends {end} s) must end before the target time {t} s")
        for name in self.values:
            if name in PLAN_OWNED:
                raise InputError(f"parameter {name!r} is set by the planner, not by the calibration")
            if name not in LAYOUT.index:
                nuisance = name.split(".")[0] in ("force", "pulse")
                raise InputError(
                    f"unknown model parameter {name!r} in the plan's values"
                    + (
                        " (a nuisance of the fit's recording; a Calibration's plan_values() leaves them out)"
                        if nuisance
                        else ""
                    )
                )
        tilt_from_direction(self.experiment.flick.direction)

    # ------------------------------------------------------------------ targets, bounds
    @property
    def target_s(self) -> float:
        return float(self.experiment.plan.target_time_s if self.target_time_s is None else self.target_time_s)

    @property
    def trick_kind(self) -> str | None:
        """The kind aimed for: this problem's, else the experiment's ``[plan] kind`` (None: a roll
        target alone)."""
        if self.kind is not None:
            return self.kind
        return None if self.target_roll_deg is not None else self.experiment.plan.kind

    @property
    def trick(self) -> TrickTarget | None:
        """The kind's targets for the rider's stance (None without a kind)."""
        kind = self.trick_kind
        return None if kind is None else trick_target(kind, self.experiment.rider.stance)

    @property
    def target_deg(self) -> float:
        trick = self.trick
        if trick is not None:
            return float(trick.roll_deg)
        roll = self.experiment.plan.target_roll_deg if self.target_roll_deg is None else self.target_roll_deg
        return float(roll)

    @property
    def target_heading_deg(self) -> float | None:
        """The heading (unwrapped ZYX yaw) at the target time, deg, from the initial heading; None:
        not a target (a kind without a shove, or no kind)."""
        trick = self.trick
        if trick is None or trick.heading_deg is None:
            return None
        return float(self.experiment.initial.yaw_deg + trick.heading_deg)

    @property
    def scoop(self) -> bool:
        """Whether the scoop's force is free (the plan has a second force)."""
        return "scoop" in self.vary

    @property
    def free(self) -> tuple[str, ...]:
        """The free decision variables, in `VARIABLES` order."""
        names = {n for g in self.vary for n in VARY_GROUPS[g]}
        return tuple(n for n in VARIABLES if n in names)

    @property
    def free_index(self) -> np.ndarray:
        """Positions of the free variables in the plan vector."""
        return np.array([PLAN.index(n) for n in self.free], int)

    @property
    def attitude(self) -> AttitudeForm:
        """The model's attitude form (`dynamics.state.AttitudeForm`): what its pitch measure is."""
        return get_model(self.model).layout.form

    @property
    def has_cone(self) -> bool:
        """Whether the direction is free (then the cone is a constraint of the NLP)."""
        return "tilt_x" in self.free or "tilt_y" in self.free

    @property
    def tan_cone(self) -> float:
        return math.tan(math.radians(self.experiment.plan.cone_deg))

    def duration_bounds(self) -> tuple[float, float]:
        lo, hi = DURATION_RANGE_S
        return lo, min(hi, self.target_s - self.experiment.flick.start_s - 0.005)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds of all `VARIABLES` (the cone is a separate constraint)."""
        pb = self.experiment.plan
        tc = self.tan_cone
        dlo, dhi = self.duration_bounds()
        ts = math.tan(math.radians(pb.scoop_cone_deg)) / math.sqrt(2.0)  # the box inside the cone
        f_lo, f_hi = self.scoop_force_bounds()
        s_lo, s_hi = self.scoop_start_bounds()
        lo = PLAN.pack(
            force_N=0.0,
            point_x_m=pb.x_range_m[0],
            point_y_m=pb.y_range_m[0],
            tilt_x=-tc,
            tilt_y=-tc,
            duration_s=dlo,
            scoop_N=f_lo,
            scoop_x_m=pb.scoop_x_range_m[0],
            scoop_tilt_x=-ts,
            scoop_tilt_z=-ts,
            scoop_start_s=s_lo,
            scoop_duration_s=pb.scoop_duration_range_s[0],
        )
        hi = PLAN.pack(
            force_N=pb.force_max_N,
            point_x_m=pb.x_range_m[1],
            point_y_m=pb.y_range_m[1],
            tilt_x=tc,
            tilt_y=tc,
            duration_s=dhi,
            scoop_N=f_hi,
            scoop_x_m=pb.scoop_x_range_m[1],
            scoop_tilt_x=ts,
            scoop_tilt_z=ts,
            scoop_start_s=s_hi,
            scoop_duration_s=pb.scoop_duration_range_s[1],
        )
        return lo, hi

    def scoop_force_bounds(self) -> tuple[float, float]:
        """Bounds of the signed scoop force, N: towards the side that turns the heading to its target
        (a tail behind the centre of mass pushed to +y turns the nose negative), either side
        without a heading target."""
        fmax = self.experiment.plan.scoop_force_max_N
        heading = self.target_heading_deg
        turn = 0.0 if heading is None else heading - self.experiment.initial.yaw_deg
        if turn == 0.0:
            return -fmax, fmax
        return (0.0, fmax) if turn < 0 else (-fmax, 0.0)

    def scoop_start_bounds(self) -> tuple[float, float]:
        """Bounds of the scoop's start, s: ``[plan] scoop_start_range_s``, ending before the target."""
        lo, hi = self.experiment.plan.scoop_start_range_s
        last = self.target_s - self.experiment.plan.scoop_duration_range_s[1]
        return lo, max(lo, min(hi, last))

    def nominal(self) -> np.ndarray:
        """The experiment's own flick as a decision vector (the fixed values)."""
        f = self.experiment.flick
        tx, ty = tilt_from_direction(f.direction)
        if self.scoop:  # the middle of the scoop's box (the screen's first start)
            lo, hi = self.bounds()
            scoop = {n: 0.5 * (lo[PLAN.index(n)] + hi[PLAN.index(n)]) for n in SCOOP_VARIABLES}
        else:  # no scoop: its force is zero (the effect is neutral), the rest at the effect's defaults
            scoop = {
                "scoop_N": 0.0,
                "scoop_x_m": float(LAYOUT.default[LAYOUT.index["scoop.point_x_m"]]),
                "scoop_tilt_x": 0.0,
                "scoop_tilt_z": 0.0,
                "scoop_start_s": float(LAYOUT.default[LAYOUT.index["scoop.start_s"]]),
                "scoop_duration_s": float(LAYOUT.default[LAYOUT.index["scoop.duration_s"]]),
            }
        return PLAN.pack(
            force_N=f.force_N,
            point_x_m=f.point_m[0],
            point_y_m=f.point_m[1],
            tilt_x=tx,
            tilt_y=ty,
            duration_s=f.duration_s,
            **scoop,
        )

    def full(self, w: np.ndarray) -> np.ndarray:
        """Free values ``w`` (n_free,) or (n_free, B) inserted into the nominal vector."""
        w = np.asarray(w, float)
        z = np.tile(self.nominal()[:, None], (1, 1 if w.ndim == 1 else w.shape[1]))
        z[self.free_index, :] = w.reshape(len(self.free), -1)
        return z[:, 0] if w.ndim == 1 else z

    def experiment_for(self, z: np.ndarray) -> Experiment:
        """The experiment with the plan ``z`` as its flick."""
        v = plan_values(z)
        f = self.experiment.flick
        return replace(
            self.experiment,
            flick=replace(
                f,
                force_N=v["force_N"],
                point_m=(v["point_x_m"], v["point_y_m"], f.point_m[2]),
                direction=tuple(float(d) for d in direction_from_tilt(v["tilt_x"], v["tilt_y"])),
                duration_s=v["duration_s"],
            ),
        )

    def scoop_values(self, z: np.ndarray) -> dict[str, float]:
        """The scoop effect's parameters (`dynamics.effect_library.Scoop`) of plan ``z``; none when
        the plan has no scoop (the effect stays neutral)."""
        if not self.scoop:
            return {}
        v = plan_values(z)
        d = scoop_direction(v["scoop_tilt_x"], v["scoop_tilt_z"])
        return {
            "scoop.force_N": v["scoop_N"],
            "scoop.point_x_m": v["scoop_x_m"],
            "scoop.point_y_m": 0.0,
            "scoop.dir_x": float(d[0]),
            "scoop.dir_y": float(d[1]),
            "scoop.dir_z": float(d[2]),
            "scoop.start_s": v["scoop_start_s"],
            "scoop.duration_s": v["scoop_duration_s"],
        }

    def theta(self, z: np.ndarray) -> np.ndarray:
        """The model parameters of plan ``z`` (effects from ``values``, the scoop from ``z``)."""
        e = self.experiment_for(z)
        return theta_for(e, (), {**self.values, **self.scoop_values(z)}, self.model)

    # ------------------------------------------------------------------ grid
    @cached_property
    def steps(self) -> tuple[int, int, int]:
        """Steps before, inside and after the flick (fixed counts; sizes depend on the duration)."""
        f = self.experiment.flick
        h = self.max_step_s
        n_pre = max(1, math.ceil(f.start_s / h - 1e-9)) if f.start_s > 0 else 0
        if "duration" in self.vary:
            dlo, dhi = self.duration_bounds()
            n_flick = max(4, math.ceil(dhi / h - 1e-9))
            n_post = max(4, math.ceil((self.target_s - f.start_s - dlo) / h - 1e-9))
        else:
            n_flick = max(4, math.ceil(f.duration_s / h - 1e-9))
            n_post = max(4, math.ceil((self.target_s - f.end_s) / h - 1e-9))
        return n_pre, n_flick, n_post

    @property
    def n_steps(self) -> int:
        return sum(self.steps)

    @property
    def flight_start_knot(self) -> int:
        return self.steps[0]

    def grid_numeric(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Knot times (N+1,) and step sizes (N,) for a given duration, s: ``n_pre`` equal steps to
        the flick start, ``n_flick`` over the flick, ``n_post`` from its end to the target time
        (the grid of `planner.plan.functions.flight_function`)."""
        n_pre, n_flick, n_post = self.steps
        s = self.experiment.flick.start_s
        e = s + float(duration)
        parts = [(0.0, s, n_pre), (s, e, n_flick), (e, self.target_s, n_post)]
        t0 = [a + (b - a) * np.arange(n) / n for a, b, n in parts if n]
        h = [np.full(n, (b - a) / n) for a, b, n in parts if n]
        return np.append(np.concatenate(t0), self.target_s), np.concatenate(h)

    # ------------------------------------------------------------------ the flight function
    @cached_property
    def theta_base(self) -> np.ndarray:
        return self.theta(self.nominal())

    @cached_property
    def x0(self) -> np.ndarray:
        i = self.experiment.initial
        return _initial_state(self.model, i.roll_deg, i.pitch_deg, i.yaw_deg).copy()

    @cached_property
    def structure(self) -> Structure:
        """What the planning functions depend on besides numbers (`planner.plan.functions`)."""
        # every effect neutral but the scoop (a neutral step keeps the scoop's terms when it acts)
        scoop = [LAYOUT.index[n] for n in EFFECTS["scoop"].param_names]
        theta = self.theta_base.copy()
        theta[scoop] = LAYOUT.default[scoop]
        neutral = effects_neutral(theta[None, :])
        return Structure(self.model, self.steps, neutral, self.target_heading_deg is not None, self.scoop)

    @cached_property
    def flight_p(self) -> np.ndarray:
        """The parameter vector of the structure's flight function for this problem."""
        return flight_params(
            self.structure, self.theta_base, self.x0, self.experiment.flick.start_s, self.target_s
        )

    @cached_property
    def flight(self) -> ca.Function:
        """``flight(z (PLAN)) -> (roll (1 x N+1) rad unwrapped, pitch_sin (1 x N+1), pitch (1 x N+1) rad[,
        heading (1 x N+1) rad unwrapped])``, the heading when it is a target.

        ``pitch_sin`` is sin(pitch) for the rigid model (the epigraph measure:
        monotone in pitch, smooth) and the pitch itself for the paper model.
        MX (`planner.plan.functions.flight_function` with this problem's
        parameters), callable symbolically.
        """
        z = PLAN.symbol("z")
        out = flight_function(self.structure)(z, ca.DM(self.flight_p))
        names = ["roll", "pitch_sin", "pitch", "heading"][: len(out)]
        return ca.Function("flight", [z], out, ["z"], names)

    def evaluate(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Numeric flight of plan ``z`` (PLAN.size,): roll and pitch (deg) at every knot, and summary
        numbers."""
        flight = simulation_functions(self.structure, use_compiled())[0]
        roll, _, pitch, *rest = flight(np.asarray(z, float), self.flight_p)
        roll = np.degrees(np.asarray(roll).ravel())
        pitch = np.degrees(np.asarray(pitch).ravel())
        # the heading only where it is a target (else not computed: nan)
        heading = np.degrees(np.asarray(rest[0]).ravel()) if rest else np.full_like(roll, np.nan)
        t, _ = self.grid_numeric(float(z[PLAN.index("duration_s")]))
        k0 = self.flight_start_knot
        return {
            "time_s": t,
            "roll_deg": roll,
            "pitch_deg": pitch,
            "heading_deg": heading,
            "roll_target_deg": float(roll[-1]),
            "heading_target_deg": float(heading[-1]),
            "pitch_target_deg": float(pitch[-1]),
            "max_abs_pitch_deg": float(np.max(np.abs(pitch[k0:]))),
        }

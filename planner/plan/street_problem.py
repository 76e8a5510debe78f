"""The plan for one rider's trick: the flick from the measured pop state (``plan --from``).

A street fit (`planner.fit.street.StreetFit`) gives the trick's measured start state (the attitude
estimate at the window's start and the fitted body rates there) and the rider's inferred flick.
The plan starts from that state, on the recording's clock, and chooses a flick of the street
fit's own form (`planner.fit.street`: the same CasADi terms): the toe's push on the deck, its pulse
``(J / d) ((1 - a) (pi/2) sin(pi s) + 2 a sin^2(pi s))``, ``s = (t - onset) / d``, of the rider's
fitted shape ``a`` (`planner.fit.flick_pulse.flick_pulse`), along the board-frame direction
``u = normalise(p, q, -1)`` (fixed in the deck: it turns with the board, `body_flick_ode`) at the
body point ``(x, y, 0)``:

``impulse_Ns``   J, the push's impulse (N s)
``onset_s``      when it starts (s, recording clock)
``duration_s``   d, how long it lasts (s)
``point_x_m``    where on the deck, along the board ...
``point_y_m``    ... and across it (m, body frame)
``dir_p``        the direction's tilt from the deck's downward normal towards the nose ...
``dir_q``        ... and towards +y (the board's frame, as the street fit's ``flick.dir_p``,
                 ``flick.dir_q``: the rider's flick and the plan's are tilts of one frame)

The shape is the rider's (the street fit's ``flick.shape``), not a decision: the plan says where,
which way, how hard, when and how long to push, as the rider pushes.

Bounds (`StreetPlanProblem.bounds`): the experiment's ``[plan]`` box (``x_range_m``, ``y_range_m``,
the peak force ``peak_share(a) J / d <= force_max_N``, the direction within ``cone_deg`` of the deck
normal), the duration in `planner.plan.problem.DURATION_RANGE_S`, the onset from the model's start to
when the feet leave the board (the detector's free fall, or the rider's own onset when later): the
toe flicks while it is on the deck.

The flight is an RK4 step of the street fit's model (`body_flick_ode`: the shared model with the
push fixed in the deck; `dynamics.integrators.with_neutral_effects`: the effects the fit had stay
inputs, every other one folded away at its neutral value) from the start state, on a grid of
``n_pre`` steps to the onset, ``n_flick`` over the pulse and ``n_post`` to the target time, the step
sizes functions of the onset and duration (so both are decisions and the pulse's ends are knots).
The pulse at each flick step's start, middle and end is the fit's pulse at fixed fractions of it, so
the force is exact at RK4's points.  The target time is the rider's landing (the pop set the
airtime); the target the trick's roll (`dynamics.trick_kinds`: the unwrapped ZYX roll, -360 for a
regular rider's kickflip), landing with the deck level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from kickflip.dynamics.effects import LAYOUT, registry_cache
from kickflip.dynamics.errors import InputError
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.integrators import with_neutral_effects
from kickflip.dynamics.layout import VariableLayout
from kickflip.dynamics.model import get_model, rk4_step
from kickflip.dynamics.rotations import quat_to_matrix
from kickflip.dynamics.simulate import theta_for
from kickflip.dynamics.trick_kinds import TrickTarget, parse_kind, trick_target
from kickflip.planner.fit.flick_pulse import flick_pulse, peak_share
from kickflip.planner.fit.street import body_flick_ode
from kickflip.planner.plan.problem import DURATION_RANGE_S

#: the decisions of a street plan (the street fit's flick names without ``flick.``)
FLICK = VariableLayout.scalars(
    "impulse_Ns", "onset_s", "duration_s", "point_x_m", "point_y_m", "dir_p", "dir_q"
)
#: typical sizes of the decisions (the solver works on the decisions divided by these)
FLICK_SCALE = FLICK.pack(
    impulse_Ns=1.0, onset_s=0.01, duration_s=0.01, point_x_m=0.05, point_y_m=0.05, dir_p=0.3, dir_q=0.3
)
#: steps before the flick, inside it and after it (one compiled NLP serves every trick whose flight
#: after the flick is at most ``N_POST * MAX_POST_STEP_S``; longer ones take more steps, in multiples
#: of ``POST_ROUNDING``): the flight after the pulse is torque-free (or nearly), where RK4's error at
#: this step is far below a degree (the re-simulation tests compare with DOP853)
N_PRE, N_FLICK, N_POST = 8, 24, 160
MAX_POST_STEP_S = 5e-3
POST_ROUNDING = 40
#: the flick ends at the latest this long before the target (s)
LAST_FLICK_END_S = 0.05


#: the kinds a street plan lands: flips without a shove (a shove's scoop acts during the pop, before
#: the model's start, and the street fit does not infer it)
FLIP_KINDS = ("kickflip", "heelflip", "double_kickflip", "double_heelflip")


def planned_kind(kind: str | None, detected: str, number: int) -> str:
    """The kind a street plan aims for: ``kind``, else the ``detected`` one; `InputError` for a kind
    that is not one of `FLIP_KINDS`."""
    if kind is not None:
        parse_kind(kind)
        if kind not in FLIP_KINDS:
            raise InputError(
                f"plan --from plans a flip without a shove ({', '.join(FLIP_KINDS)}); a "
                f"{kind.replace('_', ' ')} needs the back foot's scoop during the pop, which the street "
                "fit does not infer"
            )
        return kind
    if detected not in FLIP_KINDS:
        raise InputError(
            f"trick {number} is detected as {detected.replace('_', ' ')}: plan --from plans a flip "
            f"({', '.join(FLIP_KINDS)}); give --kind"
        )
    return detected


def fit_flick_values(params: dict[str, float]) -> np.ndarray:
    """The rider's inferred flick (`StreetFit.params`) as a decision vector (`FLICK`)."""
    return FLICK.pack(**{n: float(params[f"flick.{n}"]) for n in FLICK.names})


@dataclass(frozen=True)
class StreetPlanProblem:
    """The plan of one trick from its street fit.

    ``fit``: the street fit (`planner.fit.street.StreetFit`); ``experiment``: the recording's;
    ``kind``: the trick to land (default: the kind `kickflip tricks` detected).  The effects the fit
    had are planned with at their fitted values.
    """

    fit: object
    experiment: Experiment
    kind: str | None = None
    target_time_s: float | None = None
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        planned_kind(self.kind, self.detected_kind, self.window.index)
        t = self.target_s
        lo, hi = self.onset_bounds()
        if not t >= lo + DURATION_RANGE_S[1] + LAST_FLICK_END_S:
            raise InputError(
                f"trick {self.window.index}: its landing ({t:.3f} s) leaves no time for a flick after "
                f"the model's start ({self.window.start_s:.3f} s)"
            )

    # ------------------------------------------------------------------ the trick
    @property
    def window(self):
        return self.fit.window

    @property
    def detected_kind(self) -> str:
        return str(self.window.trick.kind)

    @property
    def trick_kind(self) -> str:
        """The kind aimed for: this problem's, else the detected one."""
        return planned_kind(self.kind, self.detected_kind, self.window.index)

    @property
    def trick(self) -> TrickTarget:
        return trick_target(self.trick_kind, self.experiment.rider.stance)

    @property
    def target_deg(self) -> float:
        """The unwrapped ZYX roll at the target time, deg (the deck level after the trick's turns)."""
        return float(self.trick.roll_deg)

    @property
    def target_s(self) -> float:
        """The target time on the recording's clock: the rider's landing (default)."""
        return float(self.window.landing_s if self.target_time_s is None else self.target_time_s)

    @property
    def start_s(self) -> float:
        return float(self.window.start_s)

    # ------------------------------------------------------------------ start state and frames
    @cached_property
    def x0(self) -> np.ndarray:
        """The start state: the attitude estimate at the window's start, the fitted body rates."""
        m = get_model("rigid")
        x0 = np.zeros(m.nx)
        q = np.asarray(self.window.quat0, float)
        x0[m.layout.attitude] = q / np.linalg.norm(q)
        p = self.fit.params
        x0[m.layout.rates] = [p["initial.rate_x_rps"], p["initial.rate_y_rps"], p["initial.rate_z_rps"]]
        return x0

    @cached_property
    def r_ref(self) -> np.ndarray:
        """Body to world at the rider's inferred pulse's middle (the attitude estimate): the frame of
        the world directions' tilts (`tilts_of`; the JSON's ``direction_tilt``)."""
        w, p = self.window, self.fit.params
        mid = p["flick.onset_s"] + 0.5 * p["flick.duration_s"]
        q = np.array([np.interp(mid, w.time_s, w.quat[:, k]) for k in range(4)])
        return np.asarray(quat_to_matrix(q / np.linalg.norm(q)), float)

    def tilts_of(self, direction_world) -> tuple[float, float]:
        """A world direction as tilts ``(p, q)`` of `r_ref` (the deck's downward normal: (0, 0))."""
        d = self.r_ref.T @ np.asarray(direction_world, float)
        if not d[2] < -1e-9:
            return float("nan"), float("nan")
        return float(-d[0] / d[2]), float(-d[1] / d[2])

    @staticmethod
    def direction_body(p: float, q: float) -> np.ndarray:
        """The push's unit direction in the board's frame, ``normalise(p, q, -1)``."""
        v = np.array([p, q, -1.0])
        return v / np.linalg.norm(v)

    @cached_property
    def shape(self) -> float:
        """The pulse's shape (`planner.fit.flick_pulse.flick_pulse`): the rider's fitted ``flick.shape``."""
        return float(self.fit.params.get("flick.shape", 1.0))

    @property
    def peak_share(self) -> float:
        """The pulse's peak over its mean force for `shape` (`planner.fit.street.peak_share`)."""
        return float(peak_share(self.shape))

    @cached_property
    def rider(self) -> np.ndarray:
        """The rider's inferred flick as a decision vector (the street fit's values, its direction's
        tilts in the board's frame)."""
        return fit_flick_values(self.fit.params)

    @cached_property
    def values(self) -> dict[str, float]:
        """The fitted effects' parameters (planned with as fitted)."""
        from kickflip.dynamics.effects import effect_param_names

        return {n: float(self.fit.params[n]) for n in effect_param_names(self.fit.effects)}

    @cached_property
    def theta_base(self) -> np.ndarray:
        return np.asarray(theta_for(self.experiment, (), self.values, "rigid"), float)

    # ------------------------------------------------------------------ bounds
    def onset_bounds(self) -> tuple[float, float]:
        w = self.window
        hi = max(float(w.free_fall_s), float(self.fit.params["flick.onset_s"]), w.start_s + 0.02)
        return float(w.start_s), min(hi, self.target_s - LAST_FLICK_END_S - DURATION_RANGE_S[1])

    @property
    def tan_cone(self) -> float:
        return math.tan(math.radians(self.experiment.plan.cone_deg))

    @property
    def force_max_N(self) -> float:
        return float(self.experiment.plan.force_max_N)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box of the decisions (the peak force and the cone are constraints of the NLP)."""
        pb = self.experiment.plan
        o_lo, o_hi = self.onset_bounds()
        tc = self.tan_cone
        j_hi = self.force_max_N * DURATION_RANGE_S[1] / self.peak_share
        lo = FLICK.pack(
            impulse_Ns=0.0,
            onset_s=o_lo,
            duration_s=DURATION_RANGE_S[0],
            point_x_m=pb.x_range_m[0],
            point_y_m=pb.y_range_m[0],
            dir_p=-tc,
            dir_q=-tc,
        )
        hi = FLICK.pack(
            impulse_Ns=j_hi,
            onset_s=o_hi,
            duration_s=DURATION_RANGE_S[1],
            point_x_m=pb.x_range_m[1],
            point_y_m=pb.y_range_m[1],
            dir_p=tc,
            dir_q=tc,
        )
        return lo, hi

    # ------------------------------------------------------------------ the flight
    @cached_property
    def steps(self) -> tuple[int, int, int]:
        span = self.target_s - self.onset_bounds()[0] - DURATION_RANGE_S[0]
        n_post = POST_ROUNDING * math.ceil(span / MAX_POST_STEP_S / POST_ROUNDING - 1e-9)
        return N_PRE, N_FLICK, max(N_POST, n_post)

    @cached_property
    def keep(self) -> tuple[str, ...]:
        """The effects the flight keeps: the fit's (at their fitted values), in the registry's order."""
        from kickflip.dynamics.effects import EFFECTS

        return tuple(e for e in EFFECTS if e in self.fit.effects)

    @cached_property
    def flight_p(self) -> np.ndarray:
        """The flight's parameters (`street_flight_function`)."""
        return _params(get_model("rigid").nx).pack(
            x0=self.x0,
            theta=self.theta_base,
            shape=self.shape,
            start_s=self.start_s,
            target_s=self.target_s,
        )

    @property
    def flight(self) -> ca.Function:
        """``flight(z (FLICK), p) -> (roll, measure, time)`` (1 x N+1 each; rad unwrapped, sin pitch, s)."""
        return street_flight_function(self.steps, self.keep)

    def evaluate(self, z: np.ndarray) -> dict[str, np.ndarray | float]:
        """The numeric flight of decisions ``z``: time, roll and pitch (deg) at every knot, and the
        summary numbers (roll at the target, peak |pitch| after the start), the push's world direction
        at the pulse's middle and its angular impulse."""
        roll, measure, t, quat = (np.asarray(a) for a in self.flight(np.asarray(z, float), self.flight_p))
        roll, measure, t = roll.ravel(), measure.ravel(), t.ravel()
        pitch = np.degrees(np.arcsin(np.clip(measure, -1, 1)))
        v = FLICK.unpack(np.asarray(z, float))
        u = self.direction_body(v["dir_p"], v["dir_q"])
        mid = self.steps[0] + self.steps[1] // 2  # the knot at the pulse's middle (N_FLICK even)
        return {
            "time_s": t,
            "roll_deg": np.degrees(roll),
            "pitch_deg": pitch,
            "roll_target_deg": float(np.degrees(roll[-1])),
            "max_abs_pitch_deg": float(np.max(np.abs(pitch[1:]))),
            "direction_world": np.asarray(quat_to_matrix(quat[:, mid]), float) @ u,
            # the torque r x (R^T F u) = r x (F u) of a push fixed in the deck, over the pulse: the
            # street fit's ``roll_impulse_Nms`` (x) of the same flick
            "angular_impulse_Nms": np.cross([v["point_x_m"], v["point_y_m"], 0.0], u) * v["impulse_Ns"],
        }


@registry_cache(maxsize=4)
def _params(nx: int) -> VariableLayout:
    return VariableLayout.of(
        ("x0", nx), ("theta", LAYOUT.size), ("shape", ()), ("start_s", ()), ("target_s", ())
    )


def _pulse_points(n_flick: int) -> np.ndarray:
    """(3, n_flick): the fractions ``s`` of the pulse at each flick step's start, middle and end."""
    k = np.arange(n_flick)
    return np.stack([k, k + 0.5, k + 1.0]) / n_flick


@registry_cache(maxsize=4)
def _unit_pulse(n_flick: int) -> ca.Function:
    """``unit(shape) -> (3, n_flick)``: the street fit's pulse of unit impulse and unit duration
    (`planner.fit.flick_pulse.flick_pulse`) at `_pulse_points`."""
    shape = ca.SX.sym("shape")
    s = ca.DM(_pulse_points(n_flick).ravel(order="F"))  # column-major, as CasADi reshapes
    return ca.Function(
        "street_plan_unit_pulse", [shape], [ca.reshape(flick_pulse(1.0, 0.0, 1.0, shape, s), 3, n_flick)]
    )


def flick_theta(z: dict, th):
    """The model parameters of the named decisions ``z`` on the nominal ``th`` (SX or MX): the point,
    the board-frame direction ``normalise(p, q, -1)`` (`body_flick_ode` turns it with the deck), the
    flick's end."""
    v = ca.vertcat(z["dir_p"], z["dir_q"], -1.0)
    u = v / ca.norm_2(v)
    parts = [th[k] for k in range(LAYOUT.size)]
    updates = {
        "point_x_m": z["point_x_m"],
        "point_y_m": z["point_y_m"],
        "point_z_m": 0.0,
        "dir_x": u[0],
        "dir_y": u[1],
        "dir_z": u[2],
        "flick_end_s": z["onset_s"] + z["duration_s"],
    }
    for name, expr in updates.items():
        parts[LAYOUT.index[name]] = expr
    return ca.vertcat(*parts)


@registry_cache(maxsize=8)
def street_step(keep: tuple[str, ...] = ()) -> ca.Function:
    """The RK4 step of the street fit's model (`body_flick_ode`: the push fixed in the deck), the
    effects but ``keep`` folded away at their neutral values."""
    model = get_model("rigid")
    return with_neutral_effects(rk4_step(body_flick_ode("rigid"), model.layout), keep)


@registry_cache(maxsize=16)
def street_flight_function(steps: tuple[int, int, int], keep: tuple[str, ...] = ()) -> ca.Function:
    """``flight(z (FLICK), p) -> (roll (1 x N+1) rad unwrapped, measure (1 x N+1) sin pitch, time
    (1 x N+1) s, quat (4 x N+1) body to world)`` from the start state ``p.x0`` at ``p.start_s`` to
    ``p.target_s``, the push of shape ``p.shape`` fixed in the deck, the effects ``keep`` acting (the
    others folded away); MX (callable symbolically inside the NLP)."""
    model = get_model("rigid")
    form = model.layout.form
    step = street_step(keep)
    n_pre, n_flick, n_post = steps
    z = FLICK.symbol("z")
    pl = _params(model.nx)
    p = pl.symbol("p")
    zv, pv = FLICK.unpack(z), pl.unpack(p)
    start, target = pv["start_s"], pv["target_s"]
    onset, dur = zv["onset_s"], zv["duration_s"]
    end = onset + dur
    theta = flick_theta(zv, pv["theta"])
    frac = [ca.DM(np.arange(n) / n).T for n in steps]
    t0 = ca.horzcat(start + (onset - start) * frac[0], onset + dur * frac[1], end + (target - end) * frac[2])
    h = ca.horzcat(
        ca.repmat((onset - start) / n_pre, 1, n_pre),
        ca.repmat(dur / n_flick, 1, n_flick),
        ca.repmat((target - end) / n_post, 1, n_post),
    )
    n = sum(steps)
    force = ca.horzcat(
        ca.DM.zeros(3, n_pre),
        (zv["impulse_Ns"] / dur) * _unit_pulse(n_flick)(pv["shape"]),
        ca.DM.zeros(3, n_post),
    )
    acc = step.mapaccum("acc", n)
    x0 = pv["x0"]
    xs = ca.horzcat(x0, acc(x0, force[0, :], force[1, :], force[2, :], t0, h, ca.repmat(theta, 1, n)))
    att = xs[model.layout.attitude, :]
    roll = form.unwrap_roll(*form.roll_parts(att))
    measure = form.clip_measure(form.pitch_measure(att))
    time = ca.horzcat(t0, target)
    return ca.Function(
        "street_plan_flight",
        [z, p],
        [roll, measure, time, att],
        ["z", "p"],
        ["roll", "measure", "time", "quat"],
    )

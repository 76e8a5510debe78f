"""The street fit: one trick of a session, from its measured state, with the flick a nuisance pulse.

A street board has no force sensor and does not start from rest.  The model (`dynamics.model`,
the same CasADi model as every other step, effects from the registry) starts at the trick
window's start (`sensing.sessions.window`: the takeoff) in the measured state: the attitude from
the attitude estimate, the body rates from the gyro (free, starting there: the gyro sample is
noisy too).  The flick is a pulse with unknowns of its own:

``flick.impulse_Ns``    the impulse of the toe's push, N s (its magnitude over time);
``flick.onset_s``       when it starts, s;
``flick.duration_s``    how long it lasts, s (shape: a raised cosine, smooth at both ends);
``flick.point_x_m``     where on the deck, along the board (to the nose) ...
``flick.point_y_m``     ... and across it (the edge: heel side or toe side of the stance);
``flick.dir_p``, ``flick.dir_q``  the direction, tilted from the deck's downward normal (at the
                        pulse's expected middle) towards the nose and towards +y: ``u = R_ref
                        normalise(p, q, -1)``, fixed in the world as the model's flick is.

The data decide the edge: the fit runs from a start on each edge (the point's ``y`` bounded to that
side) and keeps the better one; both costs are reported.  On the wrong edge the push cannot turn
the board the measured way and a parameter ends at a bound: every parameter at a bound is a
warning, never a silent result.

Least squares on the gyro rates from the start to just before the landing impact (weights: the
in-flight noise), single shooting on a grid split at the samples (RK4 substeps of at most
`MAX_STEP_S`), solved by SciPy's trust-region reflective method with the residual Jacobian from
CasADi.  Point and magnitude trade off through the torque: the recording determines the flick's
angular impulse about the board's long axis (`FlickInference.roll_impulse_Nms`, and the roll-rate
change it gives, `roll_rate_change_dps`), reported with its standard error and the correlation of
point and impulse.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from kickflip.dynamics.compiled import compile_if
from kickflip.dynamics.effects import EFFECTS, LAYOUT, effect_param_names, parse_effects, registry_cache
from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.model import get_model, quat_to_rotmat
from kickflip.planner.fit.shooting import COMPILE_OPTIONS
from kickflip.sensing.sessions.window import TrickWindow

#: largest RK4 substep, s (a 10 ms pulse spans 4 or more; in free flight RK4's error at this step is
#: far below the gyro noise)
MAX_STEP_S = 2.5e-3
#: MPU6050 datasheet: gyro sensitivity scale factor tolerance +-3 % (25 C); a uniform spread of
#: that width as the standard uncertainty of any rate the recording measures (`roll_rate_change_dps`)
GYRO_SCALE_TOLERANCE = 0.03
GYRO_SCALE_SIGMA = GYRO_SCALE_TOLERANCE / np.sqrt(3.0)
#: the pulse lasts between these, s
DURATION_BOUNDS_S = (0.004, 0.15)
#: the direction's tilt from the deck normal: |p|, |q| up to this (tan of about 56 deg)
DIRECTION_BOUND = 1.5
#: the initial body rates may move this far from the gyro's reading, rad/s
OMEGA0_SPAN_RPS = 3.0
#: the parameter sensitivities are padded to a multiple of this (one compiled function per size)
PAD = 4
#: a warning when an axis is at full scale on more than this share of the window
SATURATED_SHARE = 0.25
#: a parameter within this share of its range from a bound is at the bound
AT_BOUND_SHARE = 1e-4
EDGES = ("heel", "toe")
#: relative change of the cost (and step) at which the least squares stop
FTOL = 1e-6
#: evaluations of each edge's start before the better is solved to convergence
SCREEN_EVALUATIONS = 12
#: most evaluations of the solve to convergence (a fit that stops there says so in its warnings)
MAX_EVALUATIONS = 100

FLICK_NAMES = (
    "flick.impulse_Ns",
    "flick.onset_s",
    "flick.duration_s",
    "flick.point_x_m",
    "flick.point_y_m",
    "flick.dir_p",
    "flick.dir_q",
)
OMEGA_NAMES = ("initial.rate_x_rps", "initial.rate_y_rps", "initial.rate_z_rps")


def edge_sign(edge: str, stance: str) -> float:
    """The sign of body y on ``edge`` (``"heel"``/``"toe"``): a regular rider's heels are on +y."""
    s = 1.0 if stance == "regular" else -1.0
    return s if edge == "heel" else -s


@dataclass(frozen=True)
class EdgeFit:
    """The fit from a start on one edge: its weighted SSR, the parameters that ended at a bound."""

    edge: str
    cost: float
    at_bound: tuple[str, ...]
    status: str
    iterations: int


@dataclass(frozen=True)
class StreetFit:
    """The street fit of one trick.

    ``params``/``stderr``: every fitted value by name (``flick.*``, ``initial.*``, effect
    parameters); ``correlation`` (names ``names``); ``edge`` the edge kept, ``edges`` both fits;
    ``time_s``/``measured_dps``/``fitted_dps`` (K, 3) the rates compared (board axes);
    ``used`` (K, 3) the readings fitted (an axis at full scale is not); ``sigma_dps`` (3,) the
    weights' noise; ``rms_dps`` overall, ``rms_flight_dps`` from the feet leaving the board (the
    detector's free-fall time) to the end; ``chi2`` the reduced chi-square;
    ``derived``: the flick's angular impulses (N m s), the roll-rate change and force peak, each
    with ``derived_stderr``; ``warnings``."""

    window: TrickWindow
    effects: tuple[str, ...]
    names: tuple[str, ...]
    params: dict[str, float]
    stderr: dict[str, float]
    correlation: np.ndarray
    edge: str
    edges: tuple[EdgeFit, ...]
    time_s: np.ndarray
    measured_dps: np.ndarray
    fitted_dps: np.ndarray
    sigma_dps: np.ndarray
    used: np.ndarray
    rms_dps: float
    rms_flight_dps: float
    rms_flight_per_axis_dps: tuple[float, float, float]
    chi2: float
    stderr_scale: float
    derived: dict[str, float]
    derived_stderr: dict[str, float]
    direction_world: tuple[float, float, float]
    roll_inertia_kgm2: float
    solve_time_s: float
    warnings: tuple[str, ...] = field(default=())

    def force_N(self, t_s: np.ndarray) -> np.ndarray:
        """The fitted pulse at times ``t_s``, N."""
        return pulse_numeric(
            self.params["flick.impulse_Ns"],
            self.params["flick.onset_s"],
            self.params["flick.duration_s"],
            t_s,
        )

    def correlation_of(self, a: str, b: str) -> float:
        i, j = self.names.index(a), self.names.index(b)
        return float(self.correlation[i, j])


def pulse_numeric(impulse: float, onset: float, duration: float, t_s) -> np.ndarray:
    """The raised-cosine pulse of ``impulse`` N s from ``onset`` for ``duration`` s, N."""
    s = (np.asarray(t_s, float) - onset) / duration
    inside = (s > 0) & (s < 1)
    return np.where(inside, impulse / duration * (1.0 - np.cos(2 * np.pi * s)), 0.0)


def _pulse(impulse, onset, duration, t):
    s = (t - onset) / duration
    inside = ca.logic_and(s > 0, s < 1)
    return ca.if_else(inside, impulse / duration * (1.0 - ca.cos(2 * np.pi * s)), 0.0)


@dataclass(frozen=True)
class _Box:
    names: tuple[str, ...]
    start: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray


class StreetFitProblem:
    """The least-squares problem of one trick window (built once, solved from any start)."""

    def __init__(
        self,
        window: TrickWindow,
        exp: Experiment,
        effects: Sequence[str] = (),
        model: str = "rigid",
        max_step_s: float = MAX_STEP_S,
    ) -> None:
        self.window, self.exp = window, exp
        self.model = get_model(model)
        self.effects = tuple(parse_effects(list(effects), model))
        self.effect_names = tuple(effect_param_names(self.effects))
        self.names = FLICK_NAMES + OMEGA_NAMES + self.effect_names
        w = window
        self.used = ~w.saturated  # (K, 3): a saturated axis is left out, its sample's other axes kept
        if self.used.any(axis=1).sum() < 10:
            raise InputError(
                f"{w.source}: trick {w.index}: fewer than 10 unsaturated gyro samples in its window"
            )
        knots = np.concatenate([[w.start_s], w.time_s[w.time_s > w.start_s + 1e-9]])
        self._sample_node = np.searchsorted(knots, w.time_s - 1e-9)  # node index of each sample
        dt = np.diff(knots)
        nsub = max(1, int(np.ceil(np.median(dt) / max_step_s - 1e-9)))
        grid = knots[:-1, None] + (dt / nsub)[:, None] * np.arange(nsub + 1)[None, :]
        t0 = grid[:, :-1].ravel()
        h = np.diff(grid, axis=1).ravel()
        self.nsub, self.n_steps = nsub, len(t0)
        self._build(t0, h)

    # ------------------------------------------------------------------ building
    def _reference_rotation(self) -> np.ndarray:
        """The deck's attitude at the flick's expected middle (estimate), body to world."""
        w = self.window
        mid = self.onset_guess() + 0.015
        k = int(np.clip(np.searchsorted(w.time_s, mid), 0, len(w.time_s) - 1))
        q = w.quat[k]
        return np.asarray(ca.evalf(quat_to_rotmat(ca.DM(q / np.linalg.norm(q)))))

    def onset_guess(self) -> float:
        """The roll rate's rise: where its change from the start first passes a tenth of the largest
        change before the feet leave, less a sample."""
        w = self.window
        sel = w.time_s <= max(w.free_fall_s, w.start_s + 0.05)
        dx = np.abs(w.gyro_rps[sel, 0] - w.omega0_rps[0])
        if not len(dx) or dx.max() <= 0:
            return w.start_s
        k = int(np.argmax(dx > 0.1 * dx.max()))
        return float(max(w.start_s, w.time_s[k] - 1.5 * w.period_s))

    def _build(self, t0: np.ndarray, h: np.ndarray) -> None:
        """The pieces of one evaluation: theta and the pulse as functions of the parameters (small
        SX functions), and the compiled step-with-sensitivities of the shared model (`sensitivity_functions`)
        accumulated over the grid with ``mapaccum``."""
        m, w = self.model, self.window
        if m.name != "rigid":
            raise InputError("the street fit uses the rigid model (its attitude is a quaternion)")
        n_par = len(self.names)
        self._n_pad = PAD * int(np.ceil(n_par / PAD))
        p = ca.SX.sym("p", n_par)
        v = {n: p[i] for i, n in enumerate(self.names)}
        r_ref = ca.DM(self._reference_rotation())
        u_loc = ca.vertcat(v["flick.dir_p"], v["flick.dir_q"], -1.0)
        u = r_ref @ (u_loc / ca.norm_2(u_loc))
        th = [ca.SX(float(x)) for x in self._theta_base()]
        th[LAYOUT.index["point_x_m"]] = v["flick.point_x_m"]
        th[LAYOUT.index["point_y_m"]] = v["flick.point_y_m"]
        th[LAYOUT.index["point_z_m"]] = ca.SX(0.0)
        for k, name in enumerate(("dir_x", "dir_y", "dir_z")):
            th[LAYOUT.index[name]] = u[k]
        th[LAYOUT.index["flick_end_s"]] = v["flick.onset_s"] + v["flick.duration_s"]
        for name in self.effect_names:
            th[LAYOUT.index[name]] = v[name]
        theta = ca.vertcat(*th)
        self._theta = ca.Function("street_theta", [p], [theta, ca.jacobian(theta, p)])
        self._direction = ca.Function("street_dir", [p], [u])
        jod = ca.SX.sym("jod", 3)
        tt = ca.SX.sym("t")
        f = _pulse(jod[0], jod[1], jod[2], tt)
        eps = 1e-7
        self._t_points = np.stack([t0 + frac * h for frac in (eps, 0.5, 1.0 - eps)])  # (3, N)
        self._h = h
        self._pulse = ca.Function("street_pulse", [jod, tt], [f, ca.jacobian(f, jod)]).map(3 * len(t0))
        self._pulse_cols = [
            self.names.index(n) for n in ("flick.impulse_Ns", "flick.onset_s", "flick.duration_s")
        ]
        self._omega_cols = [self.names.index(n) for n in OMEGA_NAMES]
        step, gyro, torque = sensitivity_functions(m.name, self._n_pad)
        self._acc = step.mapaccum("street_steps", len(t0), 2)
        assert self._acc.n_out() == 2
        k = len(w.time_s)
        self._gyro = gyro.map(k)
        self._torque = torque.map(len(t0))
        x0 = np.zeros(m.nx)
        x0[m.layout.attitude] = w.quat0
        self._x0 = x0
        self._rate_slice = m.layout.rates
        #: the step index (states before each step, the last the end) of each sample
        self._sample_step = self._sample_node * self.nsub
        self._last: tuple[bytes, dict] | None = None

    def evaluate(self, params: np.ndarray) -> dict[str, np.ndarray]:
        """Rates (K, 3) at the samples, the weighted residuals and their Jacobian (saturated samples
        left out), and the flick's angular impulse (3,) with its Jacobian (3, n)."""
        key = np.asarray(params, float).tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        w, nx, npad, n, ns = self.window, self.model.nx, self._n_pad, len(self.names), self.n_steps
        theta, dth = (np.asarray(a) for a in self._theta(params))
        dth = np.hstack([dth, np.zeros((len(theta), npad - n))])
        jod = np.array([params[i] for i in self._pulse_cols])
        f, df = self._pulse(jod, self._t_points.reshape(1, -1))
        f = np.asarray(f).reshape(3, ns)  # [RK4 point, step]
        d = np.zeros((3, ns, npad))
        d[:, :, self._pulse_cols] = np.asarray(df).reshape(3, ns, 3)
        x0 = self._x0.copy()
        x0[self._rate_slice] = [params[i] for i in self._omega_cols]
        s0 = np.zeros((nx, npad))
        for r, c in zip(range(self._rate_slice.start, self._rate_slice.stop), self._omega_cols, strict=True):
            s0[r, c] = 1.0
        th_rep = np.repeat(theta, ns, axis=1)
        dth_rep = np.tile(dth, (1, ns))
        xs, ss = self._acc(
            x0, s0, f, d.reshape(3, ns * npad), self._t_points[0], self._h[None, :], th_rep, dth_rep
        )
        xs = np.hstack([x0[:, None], np.asarray(xs)])  # (nx, ns + 1): before every step, and the end
        ss = np.concatenate([s0[:, None, :], np.asarray(ss).reshape(nx, ns, npad)], axis=1)
        idx = self._sample_step
        k = len(idx)
        sk = ss[:, idx, :].reshape(nx, k * npad)
        rates, drates = self._gyro(xs[:, idx], sk, np.repeat(theta, k, axis=1), np.tile(dth, (1, k)))
        rates = np.asarray(rates).T
        drates = np.asarray(drates).reshape(3, k, npad)[:, :, :n]
        sig = w.sigma_rps
        mask = self.used.ravel()
        resid = ((rates - w.gyro_rps) / sig[None, :]).ravel()[mask]
        jac = (drates / sig[:, None, None]).transpose(1, 0, 2).reshape(k * 3, n)[mask]
        # the flick's angular impulse: the torque per newton r x (R^T u) at each substep's start
        # times the substep's middle force and length
        tq, dtq = self._torque(xs[:, :-1], ss[:, :-1, :].reshape(nx, ns * npad), th_rep, dth_rep)
        tq = np.asarray(tq)
        dtq = np.asarray(dtq).reshape(3, ns, npad)[:, :, :n]
        wgt = f[1] * self._h
        imp = tq @ wgt
        dimp = np.einsum("akp,k->ap", dtq, wgt) + tq @ (d[1, :, :n] * self._h[:, None])
        out = {"rates": rates, "resid": resid, "jac": jac, "impulse": imp, "impulse_jac": dimp}
        self._last = (key, out)
        return out

    def _theta_base(self) -> np.ndarray:
        from kickflip.dynamics.simulate import theta_for

        return theta_for(self.exp, (), None, self.model.name)

    # ------------------------------------------------------------------ starts and bounds
    def box(self, edge: str) -> _Box:
        """Start, bounds and scale of every parameter for a start on ``edge``."""
        w, b = self.window, self.exp.board
        sgn = edge_sign(edge, self.exp.rider.stance)
        half_w = b.width_m / 2 + 0.02
        ix = float(b.inertia[0])
        y0 = 0.8 * b.width_m / 2
        free_end = max(w.free_fall_s, w.start_s + 0.05)
        sel = w.time_s <= free_end + 0.03
        dwx = float(np.max(np.abs(w.gyro_rps[sel, 0] - w.omega0_rps[0]))) if sel.any() else 1.0
        j0 = max(ix * dwx / y0, 0.05)
        onset0 = self.onset_guess()
        rows = {
            "flick.impulse_Ns": (j0, 1e-3, 50.0, max(j0, 0.1)),
            "flick.onset_s": (onset0, w.start_s, free_end + 0.02, 0.01),
            "flick.duration_s": (0.03, *DURATION_BOUNDS_S, 0.01),
            "flick.point_x_m": (0.6 * b.length_m / 2, -b.length_m / 2, b.length_m / 2, 0.1),
            "flick.point_y_m": (sgn * y0, *sorted((0.0, sgn * half_w)), 0.05),
            "flick.dir_p": (0.0, -DIRECTION_BOUND, DIRECTION_BOUND, 0.3),
            "flick.dir_q": (0.0, -DIRECTION_BOUND, DIRECTION_BOUND, 0.3),
        }
        for k, n in enumerate(OMEGA_NAMES):
            om = float(w.omega0_rps[k])
            rows[n] = (om, om - OMEGA0_SPAN_RPS, om + OMEGA0_SPAN_RPS, 1.0)
        typical: dict[str, float] = {}
        for e in self.effects:
            typical.update(EFFECTS[e].typical_values(onset0 + 0.03))
        for n in self.effect_names:
            i = LAYOUT.index[n]
            rows[n] = (
                float(typical.get(n, LAYOUT.default[i])),
                LAYOUT.lower[i],
                LAYOUT.upper[i],
                LAYOUT.scale[i],
            )
        start, lo, hi, sc = (np.array([rows[n][k] for n in self.names], float) for k in range(4))
        return _Box(self.names, np.clip(start, lo, hi), lo, hi, sc)

    # ------------------------------------------------------------------ solving
    def solve(self, box: _Box, max_nfev: int = MAX_EVALUATIONS, start: np.ndarray | None = None):
        """Trust-region reflective least squares from ``box.start`` (parameters scaled by ``box.scale``)."""
        sc = box.scale

        def fun(z):
            return self.evaluate(z * sc)["resid"]

        def jac(z):
            return self.evaluate(z * sc)["jac"] * sc[None, :]

        eps = 1e-12
        lo, hi = box.lower / sc, box.upper / sc
        z0 = np.clip((box.start if start is None else start) / sc, lo + eps, hi - eps)
        return least_squares(
            fun,
            z0,
            jac=jac,
            bounds=(lo, hi),
            method="trf",
            x_scale="jac",
            ftol=FTOL,
            xtol=FTOL,
            max_nfev=max_nfev,
        )

    def at_bound(self, box: _Box, params: np.ndarray) -> tuple[str, ...]:
        span = box.upper - box.lower
        near = np.minimum(params - box.lower, box.upper - params) <= AT_BOUND_SHARE * span
        return tuple(n for n, a in zip(self.names, near, strict=True) if a)


@registry_cache(maxsize=8)
def sensitivity_functions(model_name: str, n_par: int) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The model's RK4 step, gyro reading and flick torque per newton, each with its forward
    sensitivities to ``n_par`` parameters, compiled through the disk cache (`dynamics.compiled`):

    ``step(x, S, F (3), dF (3 x n_par), t0, h, theta, dtheta (ntheta x n_par)) -> (x_next, S_next)``
    with ``S = dx/dp``; ``gyro(x, S, theta, dtheta) -> (rates, d rates/dp)``;
    ``torque(x, S, theta, dtheta) -> (r x (R^T u), its d/dp)``."""
    m = get_model(model_name)
    nx, nth = m.nx, LAYOUT.size
    x, sx = ca.SX.sym("x", nx), ca.SX.sym("S", nx, n_par)
    f, df = ca.SX.sym("F", 3), ca.SX.sym("dF", 3, n_par)
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    th, dth = ca.SX.sym("theta", nth), ca.SX.sym("dtheta", nth, n_par)

    def forward(expr):
        return ca.jacobian(expr, x) @ sx + ca.jacobian(expr, th) @ dth

    xn = m.step(x, f[0], f[1], f[2], t0, h, th)
    sn = forward(xn) + ca.jacobian(xn, f) @ df
    step = ca.Function(f"street_step_{model_name}_{n_par}", [x, sx, f, df, t0, h, th, dth], [xn, sn])
    rates = m.gyro(x, th)
    gyro = ca.Function(f"street_gyro_{model_name}_{n_par}", [x, sx, th, dth], [rates, forward(rates)])
    view = LAYOUT.view(th)
    q = m.quat(x)
    per_newton = ca.cross(
        view.vector("point_x_m", "point_y_m", "point_z_m"),
        quat_to_rotmat(q).T @ view.vector("dir_x", "dir_y", "dir_z"),
    )
    torque = ca.Function(
        f"street_torque_{model_name}_{n_par}", [x, sx, th, dth], [per_newton, forward(per_newton)]
    )
    return tuple(compile_if(fn, True, COMPILE_OPTIONS) for fn in (step, gyro, torque))  # type: ignore[return-value]


def fit_trick(
    window: TrickWindow,
    exp: Experiment,
    effects: Sequence[str] = (),
    model: str = "rigid",
    edges: Sequence[str] = EDGES,
    fixed: Mapping[str, float] | None = None,
    progress: Callable[[str], None] | None = None,
) -> StreetFit:
    """Fit one trick from its measured state with the flick a nuisance pulse, from a start on each
    of ``edges``; keep the better fit (`StreetFit`), report both.  ``fixed`` holds named parameters."""
    t_all = time.perf_counter()
    prob = StreetFitProblem(window, exp, effects, model)
    fixed = dict(fixed or {})
    for k in fixed:
        if k not in prob.names:
            raise InputError(f"unknown parameter {k!r} to hold fixed; one of {', '.join(prob.names)}")
    if progress is not None:
        progress(
            f"fit: {window.describe()}; {prob.n_steps} RK4 steps, {len(prob.names) - len(fixed)} parameters, "
            f"{len(edges)} start(s) ({', '.join(edges)} edge)"
        )
    runs = []
    screened = []
    for edge in edges:
        box = prob.box(edge)
        for k, val in fixed.items():
            i = prob.names.index(k)
            box.start[i] = val
            box.lower[i] = val - 1e-12 * max(abs(val), 1.0)
            box.upper[i] = val + 1e-12 * max(abs(val), 1.0)
        screened.append(
            (edge, box, prob.solve(box, SCREEN_EVALUATIONS if len(edges) > 1 else MAX_EVALUATIONS))
        )
    # every edge's start a few iterations, then the best to convergence (the other stays as screened)
    lead = min(range(len(screened)), key=lambda i: screened[i][2].cost)
    for i, (edge, box, sol) in enumerate(screened):
        if i == lead and len(edges) > 1:  # a single edge was solved to convergence already
            sol = prob.solve(box, start=sol.x * box.scale)
        params = sol.x * box.scale
        cost = 2.0 * float(sol.cost)
        bound = tuple(n for n in prob.at_bound(box, params) if n not in fixed)
        runs.append((edge, box, sol, params, cost, bound))
        if progress is not None:
            progress(
                f"fit: {edge}-edge start: weighted SSR {cost:.4g} after {sol.nfev} evaluations"
                + (" (screened only)" if i != lead else "")
                + (f"; at a bound: {', '.join(bound)}" if bound else "")
            )
    ok = [r for r in runs if np.isfinite(r[4])]
    if not ok:
        raise SolverError(f"{window.source}: trick {window.index}: the street fit failed from every start")
    best = min(ok, key=lambda r: r[4])
    edge, box, sol, params, cost, bound = best
    return _result(prob, box, sol, params, edge, runs, fixed, time.perf_counter() - t_all)


def _result(prob: StreetFitProblem, box: _Box, sol, params, edge, runs, fixed, elapsed) -> StreetFit:
    w = prob.window
    names = prob.names
    free = [i for i, n in enumerate(names) if n not in fixed]
    ev = prob.evaluate(params)
    resid, jac = ev["resid"], ev["jac"][:, free]
    n_res = len(resid)
    ssr = float(resid @ resid)
    dof = max(n_res - len(free), 1)
    chi2 = ssr / dof
    scale = max(1.0, float(np.sqrt(chi2)))  # a misfit beyond the noise widens the standard errors
    jtj = jac.T @ jac
    cov = np.linalg.pinv(jtj, rcond=1e-12) * scale**2
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    denom = np.outer(se, se)
    corr = np.divide(cov, denom, out=np.zeros_like(cov), where=denom > 0)
    free_names = tuple(names[i] for i in free)
    values = {n: float(params[i]) for i, n in enumerate(names)}
    stderr = {n: 0.0 for n in names}
    for k, i in enumerate(free):
        stderr[names[i]] = float(se[k])
    i_j, i_d = names.index("flick.impulse_Ns"), names.index("flick.duration_s")
    peak = 2.0 * params[i_j] / params[i_d]
    d_peak = np.zeros((1, len(names)))
    d_peak[0, i_j], d_peak[0, i_d] = 2.0 / params[i_d], -peak / params[i_d]
    der = np.concatenate([ev["impulse"], [peak]])
    dj = np.vstack([ev["impulse_jac"], d_peak])[:, free]
    der_cov = dj @ cov @ dj.T
    ix = float(prob.exp.board.inertia[0])
    derived = {
        "roll_impulse_Nms": float(der[0]),
        "pitch_impulse_Nms": float(der[1]),
        "yaw_impulse_Nms": float(der[2]),
        "peak_force_N": float(der[3]),
        "roll_rate_change_dps": float(np.degrees(der[0] / ix)),
    }
    rel = 0.0 if "gyro_scale" in prob.effects else GYRO_SCALE_SIGMA
    se_roll = float(np.sqrt(max(der_cov[0, 0], 0.0) + (rel * der[0]) ** 2))
    derived_se = {
        "roll_impulse_Nms": se_roll,
        "pitch_impulse_Nms": float(np.sqrt(max(der_cov[1, 1], 0.0) + (rel * der[1]) ** 2)),
        "yaw_impulse_Nms": float(np.sqrt(max(der_cov[2, 2], 0.0) + (rel * der[2]) ** 2)),
        "peak_force_N": float(np.sqrt(max(der_cov[3, 3], 0.0))),
        "roll_rate_change_dps": float(np.degrees(se_roll / ix)),
    }
    fitted = np.degrees(ev["rates"])
    meas = np.degrees(w.gyro_rps)
    used = prob.used
    res = np.where(used, fitted - meas, np.nan)
    flight = w.time_s >= w.free_fall_s
    res_f = res[flight] if flight.any() else res
    warnings = []
    for n in runs_bound(runs, edge):
        i = names.index(n)
        side = "lower" if params[i] - box.lower[i] < box.upper[i] - params[i] else "upper"
        warnings.append(f"{n} ended at its {side} bound ({params[i]:.6g})")
    other = [r for r in runs if r[0] != edge]
    for r in other:
        if np.isfinite(r[4]) and r[4] < 1.02 * runs_cost(runs, edge):
            warnings.append(
                f"the {r[0]}-edge fit is nearly as good (weighted SSR {r[4]:.4g} against "
                f"{runs_cost(runs, edge):.4g}): the recording barely tells the edges apart"
            )
    if chi2 > 4.0:
        warnings.append(
            f"the model misses the rates by {np.sqrt(chi2):.1f} times the in-flight noise (reduced "
            f"chi-square {chi2:.3g}); standard errors widened by that factor"
        )
    if not sol.success:
        warnings.append(f"the least-squares solver stopped: {sol.message}")
    for k, axis in enumerate("xyz"):
        share = float(np.mean(~used[:, k]))
        if share > SATURATED_SHARE:
            warnings.append(
                f"the gyro's {axis} axis is at full scale on {100 * share:.0f} % of the window: what it "
                "would have read comes from the other axes (the torque-free precession) and the model's "
                "inertia"
            )
    return StreetFit(
        window=w,
        effects=prob.effects,
        names=free_names,
        params=values,
        stderr=stderr,
        correlation=corr,
        edge=edge,
        edges=tuple(EdgeFit(r[0], r[4], r[5], str(r[2].message), int(r[2].nfev)) for r in runs),
        time_s=w.time_s.copy(),
        measured_dps=meas,
        fitted_dps=fitted,
        sigma_dps=np.degrees(w.sigma_rps),
        used=used,
        rms_dps=_rms(res),
        rms_flight_dps=_rms(res_f),
        rms_flight_per_axis_dps=tuple(_rms(res_f[:, k]) for k in range(3)),  # type: ignore[arg-type]
        chi2=chi2,
        stderr_scale=scale,
        derived=derived,
        derived_stderr=derived_se,
        direction_world=tuple(float(x) for x in np.asarray(prob._direction(params)).ravel()),  # type: ignore[arg-type]
        roll_inertia_kgm2=ix,
        solve_time_s=elapsed,
        warnings=tuple(warnings),
    )


def _rms(res: np.ndarray) -> float:
    """Rms of the finite entries (NaN: a reading left out); NaN when none is left (an axis at full
    scale throughout: JSON null)."""
    ok = np.isfinite(res)
    return float(np.sqrt(np.mean(res[ok] ** 2))) if ok.any() else float("nan")


def runs_bound(runs, edge: str) -> tuple[str, ...]:
    return next(r[5] for r in runs if r[0] == edge)


def runs_cost(runs, edge: str) -> float:
    return next(r[4] for r in runs if r[0] == edge)

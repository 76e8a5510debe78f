"""The street fit: one trick of a session, from its measured state, with the flick a nuisance pulse.

A street board has no force sensor and does not start from rest.  The model (`dynamics.model`,
the same CasADi model as every other step, effects from the registry) starts at the trick
window's start (`sensing.sessions.window`: the takeoff) in the measured state: the attitude from
the attitude estimate, the body rates from the gyro (free, starting there: the gyro sample is
noisy too).  The flick is a pulse with unknowns of its own:

``flick.impulse_Ns``    the impulse of the toe's push, N s (its magnitude over time);
``flick.onset_s``       when it starts, s;
``flick.duration_s``    how long it lasts, s;
``flick.shape``         its shape, a blend from a half-sine (0) to a raised cosine (1), flatter
                        than a half-sine below 0;
``flick.point_x_m``     where on the deck, along the board (to the nose) ...
``flick.point_y_m``     ... and across it (the edge: heel side or toe side of the stance);
``flick.dir_p``, ``flick.dir_q``  the direction, tilted from the deck's downward normal towards
                        the nose and towards +y: ``u = normalise(p, q, -1)`` in the board's frame
                        (the toe's push turns with the deck: `body_flick_ode`).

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
from kickflip.dynamics.effect import DynamicsContext
from kickflip.dynamics.effects import (
    EFFECTS,
    LAYOUT,
    effect_param_names,
    parse_effects,
    registry,
    registry_cache,
)
from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.model import ONE_SIDED_EPS, get_model, quat_to_rotmat
from kickflip.planner.fit import sensor_filter
from kickflip.planner.fit.blas_threads import single_threaded_blas
from kickflip.planner.fit.flick_pulse import (
    flick_pulse_integral,
    peak_share,
    pulse_numeric,
    rk4_pulse_points,
)
from kickflip.planner.fit.shooting import COMPILE_OPTIONS
from kickflip.sensing.recording import gyro_full_scale_dps
from kickflip.sensing.sessions.window import QUANTISATION_SHARE, TrickWindow, fourth_difference_sigma

#: largest RK4 substep, s (a 10 ms pulse spans 4 or more; in free flight RK4's error at this step is
#: far below the gyro noise)
MAX_STEP_S = 2.5e-3
#: MPU6050 datasheet: gyro sensitivity scale factor tolerance +-3 % (25 C); a uniform spread of
#: that width as the standard uncertainty of any rate the recording measures (`roll_rate_change_dps`)
GYRO_SCALE_TOLERANCE = 0.03
GYRO_SCALE_SIGMA = GYRO_SCALE_TOLERANCE / np.sqrt(3.0)
#: the pulse lasts between these, s
DURATION_BOUNDS_S = (0.004, 0.15)
#: the pulse's shape: 0 a half-sine, 1 a raised cosine (`flick_pulse`)
SHAPE_BOUNDS = (-0.5, 1.0)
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
#: relative change of the cost at which the least squares stop: at a weighted SSR of about the number
#: of readings (hundreds to thousands) a change far below one, which no statistic can tell apart
FTOL = 1e-4
#: relative change of the step at which they stop
XTOL = 1e-6
#: evaluations of each edge's start before the better is solved to convergence
SCREEN_EVALUATIONS = 6
#: a time of the trick starts at least this long after the window's start, s
WINDOW_TIME_MARGIN_S = 0.004
#: a board axis (figures, statistics) counts as saturated where it takes more than this share from a
#: logged axis at full scale (the fit itself compares the logged axes)
BOARD_MIX_SHARE = 1e-3
#: the fit is solved again with the weights from its residuals when one moved by more than this share
REWEIGHT_SHARE = 0.2
#: MPU6050 register map (rev. 4.2, register 25, SMPLRT_DIV): the gyro output rate inside the sensor
#: with its digital low-pass filter on, and off, Hz (`timing_sd_s`)
INTERNAL_RATE_HZ = (1000.0, 8000.0)
#: the flick's times on the readings' clock (with every effect time `within_fit_window`)
TIMES_OF_THE_TRICK = ("flick.onset_s",)
#: other starts of an effect's parameters, each solved from the converged fit with them moved there
#: (`_other_starts`): the trucks' mass, depth and half track fix the board's inertia ratios, which
#: is all the rates see, and their valley holds a second minimum at a shallower, heavier truck than
#: the typical start's (measured on the street-flip generator's truck draws: RESULTS.md "Street flicks")
OTHER_STARTS = {
    "truck_inertia": (
        {"truck_inertia.mass_kg": 1.5, "truck_inertia.height_m": 0.03, "truck_inertia.track_m": 0.035},
    ),
}
#: most evaluations of the solve to convergence (a fit that stops there says so in its warnings)
MAX_EVALUATIONS = 100

FLICK_NAMES = (
    "flick.impulse_Ns",
    "flick.onset_s",
    "flick.duration_s",
    "flick.shape",
    "flick.point_x_m",
    "flick.point_y_m",
    "flick.dir_p",
    "flick.dir_q",
)
OMEGA_NAMES = ("initial.rate_x_rps", "initial.rate_y_rps", "initial.rate_z_rps")
#: the low-pass filter's state at the start (`planner.fit.sensor_filter`): its output per board axis
#: and that output's rate of change
FILTER_NAMES = (
    "filter.rate_x_rps",
    "filter.rate_y_rps",
    "filter.rate_z_rps",
    "filter.slope_x_rps2",
    "filter.slope_y_rps2",
    "filter.slope_z_rps2",
)
#: the sensor effect that holds the mount's rotation left after the detector's gravity tilt (which
#: cannot see a turn about the vertical and carries the accelerometer's bias): always fitted
MOUNT_EFFECT = "gyro_misalignment"
#: the filter's initial slope may be this far from the readings', rad/s^2
FILTER_SLOPE_SPAN_RPS2 = 500.0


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
    #: (K, 3) each reading's weight as a standard deviation: the in-flight noise and, with time stamps
    #: rounded to whole milliseconds, the rate's change over the unknown instant within one
    sample_sigma_dps: np.ndarray | None = None
    #: the fit's rms residual over the readings fitted (the logged axes), in units of each reading's
    #: standard deviation (`sample_sigma_dps`): 1 for a model that explains them to within their noise
    noise_ratio: float = float("nan")

    def force_N(self, t_s: np.ndarray) -> np.ndarray:
        """The fitted pulse at times ``t_s``, N."""
        return pulse_numeric(
            self.params["flick.impulse_Ns"],
            self.params["flick.onset_s"],
            self.params["flick.duration_s"],
            t_s,
            self.params.get("flick.shape", 1.0),
        )

    def correlation_of(self, a: str, b: str) -> float:
        i, j = self.names.index(a), self.names.index(b)
        return float(self.correlation[i, j])


@dataclass(frozen=True)
class _Box:
    """Start, bounds and the solver's variables ``z = (params - origin) / scale`` of each parameter:
    a time of the session is counted from the window's start (``origin``), so that the solver's
    relative step tolerance (`XTOL`, against the norm of ``z``) does not depend on how far into the
    session the trick lies."""

    names: tuple[str, ...]
    start: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    origin: np.ndarray

    def z(self, params: np.ndarray) -> np.ndarray:
        return (np.asarray(params, float) - self.origin) / self.scale

    def params(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z, float) * self.scale + self.origin


class StreetFitProblem:
    """The least-squares problem of one trick window (built once, solved from any start).

    Parameters fall in three groups: the dynamics' (the flick, the initial rates, the torque and
    inertia effects), whose sensitivities are integrated with the state; the sensor's (the mount's
    rotation left after the detector's gravity tilt, `MOUNT_EFFECT`, and any sensor effect given),
    which act on the readings only; and, with ``[sensor] delay_ms``, the low-pass filter's initial
    state (`FILTER_NAMES`: its output and slope per axis at the start, which carry the pop's
    history)."""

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
        with_mount = self.effects + tuple(e for e in (MOUNT_EFFECT,) if e not in self.effects)
        self.effect_names = tuple(effect_param_names(self.effects))
        sensor = tuple(effect_param_names(e for e in with_mount if EFFECTS[e].channel == "sensor"))
        self.filtered = float(exp.sensor.delay_ms) > 0.0
        dyn = FLICK_NAMES + OMEGA_NAMES + tuple(n for n in self.effect_names if n not in sensor)
        self.names = dyn + sensor + (FILTER_NAMES if self.filtered else ())
        self._dyn_cols = np.arange(len(dyn))
        w = window
        self.delay_s = float(exp.sensor.delay_ms) * 1e-3
        # the readings are compared in the logged axes (``[sensor] axes``, before the detector's
        # tilt ``c``): an axis at full scale is left out there alone, the others of its sample kept,
        # with the samples around it that the low-pass filter's memory holds
        self._c = np.eye(3) if w.tilt_rotation is None else np.asarray(w.tilt_rotation, float)
        if w.sensor_saturated is None:
            self._c = np.eye(3)
            sat_sensor = np.asarray(w.saturated, bool)
        else:
            sat_sensor = _dilate(np.asarray(w.sensor_saturated, bool), w.time_s, self.delay_s, w.period_s)
        self.used_sensor = ~sat_sensor
        #: (K, 3) board axes free of every left-out logged axis (for the figures and the statistics)
        self.used = ~((sat_sensor.astype(float) @ (np.abs(self._c) > BOARD_MIX_SHARE).T) > 0)
        self.measured_sensor_rps = w.gyro_rps @ self._c
        if self.used_sensor.any(axis=1).sum() < 10:
            raise InputError(
                f"{w.source}: trick {w.index}: fewer than 10 unsaturated gyro samples in its window"
            )
        # with the filter modelled the readings are compared where they were logged (the filter
        # delays them), else the window's clock (already moved back by the delay) is the model's
        self.sample_time_s = w.time_s + (self.delay_s if self.filtered else 0.0)
        # a logger that writes its time stamps rounded down to whole milliseconds took each reading
        # somewhere in the millisecond after its stamp: compared at the middle, the reading's
        # uncertainty grows by the rate's change over that spread (uniform: res^2 / 12)
        self.stamp_resolution_s = stamp_resolution_s(w.time_s + self.delay_s)
        self.sample_time_s = self.sample_time_s + 0.5 * self.stamp_resolution_s
        self._set_weights(w.sigma_rps, self.measured_sensor_rps)
        knots = np.concatenate([[w.start_s], self.sample_time_s[self.sample_time_s > w.start_s + 1e-9]])
        self._sample_node = np.searchsorted(knots, self.sample_time_s - 1e-9)  # node index of each sample
        dt = np.diff(knots)
        nsub = max(1, int(np.ceil(np.median(dt) / max_step_s - 1e-9)))
        grid = knots[:-1, None] + (dt / nsub)[:, None] * np.arange(nsub + 1)[None, :]
        t0 = grid[:, :-1].ravel()
        h = np.diff(grid, axis=1).ravel()
        self.nsub, self.n_steps = nsub, len(t0)
        if self.filtered:
            self._phi, self._gamma = sensor_filter.step_matrices(sensor_filter.cutoff_rps(self.delay_s), h)
        self._build(t0, h)

    # ------------------------------------------------------------------ building
    def direction_world(self, params: np.ndarray) -> np.ndarray:
        """The flick's direction in the world at the pulse's middle (the attitude estimate there)."""
        w = self.window
        mid = params[self.names.index("flick.onset_s")] + 0.5 * params[self.names.index("flick.duration_s")]
        q = np.array([np.interp(mid, w.time_s, w.quat[:, k]) for k in range(4)])
        r = np.asarray(ca.evalf(quat_to_rotmat(ca.DM(q / np.linalg.norm(q)))))
        return r @ np.asarray(self._direction(params)).ravel()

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
        SX functions), and the compiled step-with-sensitivities of the shared model
        (`sensitivity_functions`, to the dynamics' parameters) accumulated over the grid with
        ``mapaccum``; the readings (`reading_function`, to every parameter)."""
        m = self.model
        if m.name != "rigid":
            raise InputError("the street fit uses the rigid model (its attitude is a quaternion)")
        n_par = len(self.names)
        n_dyn = len(self._dyn_cols)
        self._n_pad = PAD * int(np.ceil(n_dyn / PAD))
        self._n_pad_all = PAD * int(np.ceil(n_par / PAD))
        p = ca.SX.sym("p", n_par)
        v = {n: p[i] for i, n in enumerate(self.names)}
        u_loc = ca.vertcat(v["flick.dir_p"], v["flick.dir_q"], -1.0)
        u = u_loc / ca.norm_2(u_loc)  # board frame
        th = [ca.SX(float(x)) for x in self._theta_base()]
        th[LAYOUT.index["point_x_m"]] = v["flick.point_x_m"]
        th[LAYOUT.index["point_y_m"]] = v["flick.point_y_m"]
        th[LAYOUT.index["point_z_m"]] = ca.SX(0.0)
        for k, name in enumerate(("dir_x", "dir_y", "dir_z")):
            th[LAYOUT.index[name]] = u[k]
        th[LAYOUT.index["flick_end_s"]] = v["flick.onset_s"] + v["flick.duration_s"]
        for name in self.names:
            if name in LAYOUT.index:
                th[LAYOUT.index[name]] = v[name]
        theta = ca.vertcat(*th)
        self._theta = ca.Function("street_theta", [p], [theta, ca.jacobian(theta, p)])
        ix = _roll_inertia(theta)
        self._roll_inertia = ca.Function("street_roll_inertia", [p], [ix, ca.jacobian(ix, p)])
        self._direction = ca.Function("street_dir", [p], [u])
        jod = ca.SX.sym("jod", 4)
        # the flick's impulse within the model's span (exact; the RK4 steps deliver the same,
        # `rk4_pulse_points`)
        span = flick_pulse_integral(jod[0], jod[1], jod[2], jod[3], float(t0[0]), float(t0[-1] + h[-1]))
        self._impulse = ca.Function("street_pulse_integral", [jod], [span, ca.jacobian(span, jod)])
        eps = 1e-7
        self._t_points = np.stack([t0 + frac * h for frac in (eps, 0.5, 1.0 - eps)])  # (3, N)
        self._t0, self._h = t0, h
        # the force at each step's RK4 points, the step's exact share of the impulse with them
        t_step, h_step = ca.SX.sym("t0"), ca.SX.sym("h")
        fp = rk4_pulse_points(jod[0], jod[1], jod[2], jod[3], t_step, h_step, eps)
        pulse = ca.Function("street_pulse", [jod, t_step, h_step], [fp, ca.jacobian(fp, jod)])
        self._pulse = pulse.map(len(t0))
        self._pulse_cols = [
            self.names.index(n)
            for n in ("flick.impulse_Ns", "flick.onset_s", "flick.duration_s", "flick.shape")
        ]
        self._omega_cols = [self.names.index(n) for n in OMEGA_NAMES]
        step, slope, torque = sensitivity_functions(m.name, self._n_pad)
        self._acc = step.mapaccum("street_steps", len(t0), 2)
        assert self._acc.n_out() == 2
        self._slope = slope.map(len(t0) + 1)
        self._gyro = reading_function(m.name, self._n_pad_all).map(len(self.window.time_s))
        self._torque = torque
        self._rate_slice = slice(0, 3)  # the state the fit integrates: the body rates
        self._check_frame_free()
        #: the step index (states before each step, the last the end) of each sample
        self._sample_step = self._sample_node * self.nsub
        if self.filtered:
            self._filter_cols = np.array([self.names.index(n) for n in FILTER_NAMES]).reshape(2, 3)
        self._last: tuple[bytes, dict] | None = None

    def _set_weights(self, noise_rps: np.ndarray, rates_rps: np.ndarray) -> None:
        """Each reading's standard deviation (`sigma_rps`, (K, 3)): the noise ``noise_rps`` (3,) and
        the stamps' spread times the rates' change (``rates_rps`` (K, 3) at the samples)."""
        t = self.window.time_s
        slope = np.gradient(rates_rps, t, axis=0) if len(t) > 2 else np.zeros_like(rates_rps)
        self.noise_rps = np.asarray(noise_rps, float)
        #: the weights' standard deviation of each reading (K, 3), rad/s
        self.sigma_rps = np.sqrt(self.noise_rps[None, :] ** 2 + self.stamp_resolution_s**2 / 12.0 * slope**2)
        self._last = None

    @property
    def noise_dps(self) -> np.ndarray:
        return np.degrees(self.noise_rps)

    def reweight(self, params: np.ndarray) -> bool:
        """The weights from the fit at ``params``: the noise from the fourth differences of its
        residuals over the free flight (the rates' own smooth motion, which the raw readings'
        fourth differences hold at a low sample rate, is gone from them), the stamps' spread from
        its rates' change.  True when a weight moved by more than `REWEIGHT_SHARE`."""
        w = self.window
        ev = self.evaluate(params)
        fitted = ev["sensor_rates"]
        floor = np.radians(gyro_full_scale_dps(self.exp.sensor) * 2 * QUANTISATION_SHARE)
        resid = self.measured_sensor_rps - fitted
        slope = np.gradient(fitted, w.time_s, axis=0)
        noise = self.noise_rps.copy()
        measured = np.zeros(3, bool)
        for k in range(3):  # each logged axis over its own readings of the free flight
            ff = (w.time_s >= w.free_fall_s) & self.used_sensor[:, k]
            # fourth differences over five consecutive readings fitted, never across a left-out one
            run = np.convolve(ff.astype(int), np.ones(5, int), mode="valid") == 5
            if run.sum() < 8:
                continue
            measured[k] = True
            level = [max(float(fourth_difference_sigma(np.diff(resid[:, k], n=4)[run])), float(floor))]
            # less the stamps' spread, which the fourth differences hold as well (uncorrelated from
            # reading to reading), and which the weights count on their own
            spread = self.stamp_resolution_s**2 / 12.0 * float(np.median(slope[ff, k] ** 2))
            noise[k] = np.sqrt(max(float(level[0]) ** 2 - spread, float(floor) ** 2))
        if measured.any() and not measured.all():
            # an axis at full scale through most of the flight leaves too few readings to tell its
            # noise (the window's estimate then is the quantisation floor, far below it): it takes
            # the level of the chip's other axes
            noise[~measured] = np.median(noise[measured])
        old = self.sigma_rps
        self._set_weights(noise, fitted)
        return bool(np.max(np.abs(self.sigma_rps / old - 1.0)) > REWEIGHT_SHARE)

    def _check_frame_free(self) -> None:
        """Refuse an effect whose torque depends on the board's attitude (the fit integrates the
        rates alone, `rates_ode`): the rates' equation at two attitudes, from a fitted start."""
        m = self.model
        p0 = self.box(EDGES[0]).start
        theta_num = np.asarray(self._theta(p0)[0]).ravel()
        rng = np.random.default_rng(0)
        w = rng.normal(0.0, 10.0, 3)
        t = float(p0[self.names.index("flick.onset_s")] + 0.5 * p0[self.names.index("flick.duration_s")])
        ode = body_flick_ode(m.name)
        level = np.asarray(_frame_free_state(m.name, ca.DM(w))).ravel()
        tilted = level.copy()
        q = rng.normal(size=4)
        tilted[m.layout.attitude] = q / np.linalg.norm(q)
        a = np.asarray(ode(level, 10.0, t, theta_num)).ravel()[m.layout.rates]
        b = np.asarray(ode(tilted, 10.0, t, theta_num)).ravel()[m.layout.rates]
        if not np.allclose(a, b, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(a).max())):
            raise InputError(
                f"the street fit integrates the body rates alone; among {', '.join(self.effects)} an "
                "effect's torque depends on the board's attitude"
            )

    def evaluate(self, params: np.ndarray) -> dict[str, np.ndarray]:
        """Rates (K, 3) at the samples, the weighted residuals and their Jacobian (saturated samples
        left out), and the flick's angular impulse (3,) with its Jacobian (3, n)."""
        key = np.asarray(params, float).tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        nx, npad, n, ns = 3, self._n_pad, len(self.names), self.n_steps
        nd = len(self._dyn_cols)
        theta, dth_all = (np.asarray(a) for a in self._theta(params))
        dth = np.hstack([dth_all[:, :nd], np.zeros((len(theta), npad - nd))])
        jod = np.array([params[i] for i in self._pulse_cols])
        f, df = self._pulse(jod, self._t0[None, :], self._h[None, :])
        f = np.asarray(f)  # [RK4 point, step]
        d = np.zeros((3, ns, npad))
        d[:, :, self._pulse_cols] = np.asarray(df).reshape(3, ns, 4)
        x0 = np.array([params[i] for i in self._omega_cols])
        s0 = np.zeros((nx, npad))
        for r, c in enumerate(self._omega_cols):
            s0[r, c] = 1.0
        xs, ss = self._acc(
            x0, s0, f, d.reshape(3, ns * npad), self._t_points[0], self._h[None, :], theta, dth
        )
        xs = np.hstack([x0[:, None], np.asarray(xs)])  # (nx, ns + 1): before every step, and the end
        ss = np.concatenate([s0[:, None, :], np.asarray(ss).reshape(nx, ns, npad)], axis=1)
        rates, drates = self._body_rates(params, theta, dth, xs, ss, f, d)
        idx = self._sample_step
        k = len(idx)
        xk = rates[idx].T
        sk = np.zeros((nx, k, self._n_pad_all))
        sk[:, :, :n] = drates[idx].transpose(1, 0, 2)
        dth_full = np.hstack([dth_all, np.zeros((len(theta), self._n_pad_all - n))])
        readings, dread = self._gyro(xk, sk.reshape(nx, k * self._n_pad_all), theta, dth_full)
        readings_board = np.asarray(readings).T
        readings = readings_board @ self._c  # the logged axes
        dread = np.einsum("ij,ikn->jkn", self._c, np.asarray(dread).reshape(3, k, self._n_pad_all)[:, :, :n])
        sig = self.sigma_rps  # (K, 3)
        mask = self.used_sensor.ravel()
        resid = ((readings - self.measured_sensor_rps) / sig).ravel()[mask]
        jac = (dread / sig.T[:, :, None]).transpose(1, 0, 2).reshape(k * 3, n)[mask]
        # the flick's angular impulse: the torque per newton r x u (in the board's frame, the same
        # throughout) times the pulse's integral over the model's span
        tq, dtq = (np.asarray(a) for a in self._torque(x0, s0, theta, dth))
        tq, dtq = tq.ravel(), dtq[:, :nd]
        span, d_span = (np.asarray(a, float).ravel() for a in self._impulse(jod))
        impulse = float(span[0])
        d_impulse = np.zeros(n)
        d_impulse[self._pulse_cols] = d_span
        imp = tq * impulse
        dimp = np.zeros((3, n))
        dimp[:, :nd] = dtq * impulse + np.outer(tq, d_impulse[:nd])
        out = {
            "rates": readings_board,
            "sensor_rates": readings,
            "resid": resid,
            "jac": jac,
            "impulse": imp,
            "impulse_jac": dimp,
        }
        self._last = (key, out)
        return out

    def _body_rates(self, params, theta, dth, xs, ss, f, d) -> tuple[np.ndarray, np.ndarray]:
        """The body rates the sensor sees at every node (ns + 1, 3) and their sensitivities
        (ns + 1, 3, n): the model's, or with the filter modelled its output."""
        n, nd, ns = len(self.names), len(self._dyn_cols), self.n_steps
        r = self._rate_slice
        u = xs[r].T  # (ns + 1, 3)
        du = np.zeros((ns + 1, 3, n))
        du[:, :, :nd] = ss[r, :, :nd].transpose(1, 0, 2)
        if not self.filtered:
            return u, du
        # the rates' time derivatives at the nodes (the force there: each step's first point, the
        # last step's end for the last node)
        f_node = np.concatenate([f[0], f[2, -1:]])
        d_node = np.concatenate([d[0], d[2, -1:]], axis=0)
        t_node = np.concatenate([self._t_points[0], self._t_points[2, -1:]])
        npad = self._n_pad
        slope, dslope = self._slope(
            xs,
            ss.reshape(xs.shape[0], (ns + 1) * npad),
            f_node[None, :],
            d_node.reshape(1, (ns + 1) * npad),
            t_node[None, :],
            theta,
            dth,
        )
        dslope_all = np.zeros((ns + 1, 3, n))
        dslope_all[:, :, :nd] = np.asarray(dslope).reshape(3, ns + 1, npad)[:, :, :nd].transpose(1, 0, 2)
        slope = np.asarray(slope).T  # (ns + 1, 3)
        # one recurrence for every axis and column: columns (axis, value or parameter)
        z0 = np.zeros((2, 3, n + 1))
        for a in range(3):
            for row in range(2):
                c = self._filter_cols[row, a]
                z0[row, a, 0] = params[c]
                z0[row, a, 1 + c] = 1.0
        uu = np.concatenate([u[:, :, None], du], axis=2).reshape(ns + 1, 3 * (n + 1))
        ds = np.concatenate([slope[:, :, None], dslope_all], axis=2).reshape(ns + 1, 3 * (n + 1))
        y = sensor_filter.run(self._phi, self._gamma, z0.reshape(2, -1), uu, ds).reshape(ns + 1, 3, n + 1)
        return y[:, :, 0], y[:, :, 1:]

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
            "flick.shape": (0.5, *SHAPE_BOUNDS, 0.3),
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
        for n in self.names:
            if n in LAYOUT.index:
                i = LAYOUT.index[n]
                rows[n] = (
                    float(typical.get(n, LAYOUT.default[i])),
                    LAYOUT.lower[i],
                    LAYOUT.upper[i],
                    LAYOUT.scale[i],
                )
        for n in self.names:
            if n in LAYOUT.index and LAYOUT.params[LAYOUT.index[n]].within_fit_window:
                # a time of the trick: within its window
                lo, hi = w.start_s - 0.05, w.end_s + 0.05
                # (a start at the window's very start would put a pulse ending there outside it,
                # where nothing depends on it: a few milliseconds in)
                first = w.start_s + WINDOW_TIME_MARGIN_S
                rows[n] = (float(np.clip(rows[n][0], first, w.end_s)), lo, hi, rows[n][3])
        if self.filtered:
            # the filter's output at the start is what the first readings show, its slope theirs
            t, g = w.time_s[:4], w.gyro_rps[:4]
            slope = np.polyfit(t - t[0], g, 1)[0] if len(t) >= 2 else np.zeros(3)
            for k in range(3):
                y0, s0 = float(g[0, k] - slope[k] * (t[0] - w.start_s)), float(slope[k])
                rows[FILTER_NAMES[k]] = (y0, y0 - OMEGA0_SPAN_RPS, y0 + OMEGA0_SPAN_RPS, 1.0)
                rows[FILTER_NAMES[3 + k]] = (
                    s0,
                    s0 - FILTER_SLOPE_SPAN_RPS2,
                    s0 + FILTER_SLOPE_SPAN_RPS2,
                    50.0,
                )
        start, lo, hi, sc = (np.array([rows[n][k] for n in self.names], float) for k in range(4))
        origin = np.where([is_session_time(n) for n in self.names], w.start_s, 0.0)
        return _Box(self.names, np.clip(start, lo, hi), lo, hi, sc, origin)

    # ------------------------------------------------------------------ solving
    def solve(self, box: _Box, max_nfev: int = MAX_EVALUATIONS, start: np.ndarray | None = None):
        """Trust-region reflective least squares from ``box.start`` in the box's variables (`_Box.z`;
        the parameters are ``box.params(result.x)``)."""
        sc = box.scale

        def fun(z):
            return self.evaluate(box.params(z))["resid"]

        def jac(z):
            return self.evaluate(box.params(z))["jac"] * sc[None, :]

        eps = 1e-12
        lo, hi = box.z(box.lower), box.z(box.upper)
        z0 = np.clip(box.z(box.start if start is None else start), lo + eps, hi - eps)
        return least_squares(
            fun,
            z0,
            jac=jac,
            bounds=(lo, hi),
            method="trf",
            x_scale="jac",
            ftol=FTOL,
            xtol=XTOL,
            max_nfev=max_nfev,
        )

    def at_bound(self, box: _Box, params: np.ndarray) -> tuple[str, ...]:
        span = box.upper - box.lower
        near = np.minimum(params - box.lower, box.upper - params) <= AT_BOUND_SHARE * span
        return tuple(n for n, a in zip(self.names, near, strict=True) if a)


def _frame_free_state(model_name: str, rates: ca.SX) -> ca.SX:
    """The model's state with the body rates ``rates``, level and at rest otherwise: what the rates'
    equation needs when nothing it holds depends on the attitude (`rates_ode`)."""
    m = get_model(model_name)
    attitude = np.zeros(m.layout.attitude.stop - m.layout.attitude.start)
    attitude[0] = 1.0  # the unit quaternion (w, x, y, z)
    return ca.vertcat(
        ca.DM.zeros(m.layout.attitude.start),
        ca.DM(attitude),
        ca.DM.zeros(m.layout.rates.start - m.layout.attitude.stop),
        rates,
        ca.DM.zeros(m.nx - m.layout.rates.stop),
    )


@registry_cache(maxsize=8)
def rates_ode(model_name: str) -> ca.Function:
    """The body rates' equation ``dw/dt = f(w, F, t, theta)`` of the shared model with the flick in
    the board's frame (`body_flick_ode`).  The flick, the street effects and the torque-free motion
    act in the board's frame, so the rates do not depend on the attitude: the street fit integrates
    the three rates alone (`StreetFitProblem` checks that the fitted effects keep it so)."""
    m = get_model(model_name)
    w, f, t = ca.SX.sym("w", 3), ca.SX.sym("F"), ca.SX.sym("t")
    th = ca.SX.sym("theta", LAYOUT.size)
    xdot = body_flick_ode(model_name)(_frame_free_state(model_name, w), f, t, th)
    return ca.Function(f"street_rates_{model_name}", [w, f, t, th], [xdot[m.layout.rates]])


@registry_cache(maxsize=8)
def sensitivity_functions(model_name: str, n_par: int) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The RK4 step of the body rates (`rates_ode`), their time derivative and the flick torque per
    newton, each with its forward sensitivities to ``n_par`` parameters, compiled through the disk
    cache (`dynamics.compiled`):

    ``step(w, S, F (3), dF (3 x n_par), t0, h, theta, dtheta (ntheta x n_par)) -> (w_next, S_next)``
    with ``S = dw/dp`` and the force at the step's start, middle and end (evaluated one-sided at
    the ends, as the model's own step); ``slope(w, S, F, dF (1 x n_par), t, theta, dtheta) ->
    (dw/dt, its d/dp)``; ``torque(w, S, theta, dtheta) -> (r x u, its d/dp)``."""
    nth = LAYOUT.size
    x, sx = ca.SX.sym("w", 3), ca.SX.sym("S", 3, n_par)
    f, df = ca.SX.sym("F", 3), ca.SX.sym("dF", 3, n_par)
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    th, dth = ca.SX.sym("theta", nth), ca.SX.sym("dtheta", nth, n_par)

    def forward(expr):
        return ca.jacobian(expr, x) @ sx + ca.jacobian(expr, th) @ dth

    ode = rates_ode(model_name)
    eps = ONE_SIDED_EPS * h
    k1 = ode(x, f[0], t0 + eps, th)
    k2 = ode(x + h / 2 * k1, f[1], t0 + h / 2, th)
    k3 = ode(x + h / 2 * k2, f[1], t0 + h / 2, th)
    k4 = ode(x + h * k3, f[2], t0 + h - eps, th)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    sn = forward(xn) + ca.jacobian(xn, f) @ df
    step = ca.Function(f"street_step_{model_name}_{n_par}", [x, sx, f, df, t0, h, th, dth], [xn, sn])
    wdot = ode(x, f[0], t0, th)
    slope = ca.Function(
        f"street_slope_{model_name}_{n_par}",
        [x, sx, f[0], df[0, :], t0, th, dth],
        [wdot, forward(wdot) + ca.jacobian(wdot, f[0]) @ df[0, :]],
    )
    view = LAYOUT.view(th)
    per_newton = ca.cross(
        view.vector("point_x_m", "point_y_m", "point_z_m"), view.vector("dir_x", "dir_y", "dir_z")
    )
    torque = ca.Function(
        f"street_torque_{model_name}_{n_par}", [x, sx, th, dth], [per_newton, forward(per_newton)]
    )
    return tuple(compile_if(fn, True, COMPILE_OPTIONS) for fn in (step, slope, torque))  # type: ignore[return-value]


@registry_cache(maxsize=8)
def body_flick_ode(model_name: str) -> ca.Function:
    """The shared model's ``ode(x, F, t, theta)`` with the flick's direction ``dir_*`` in the board's
    frame: the toe pushes the deck, and its push turns with the deck (the model's own flick is fixed
    in the world, as a lab's rod pushes)."""
    m = get_model(model_name)
    x, f, t = ca.SX.sym("x", m.nx), ca.SX.sym("F"), ca.SX.sym("t")
    th = ca.SX.sym("theta", LAYOUT.size)
    u_world = quat_to_rotmat(m.quat(x)) @ LAYOUT.view(th).vector("dir_x", "dir_y", "dir_z")
    th_world = ca.SX(th)
    for k, name in enumerate(("dir_x", "dir_y", "dir_z")):
        th_world[LAYOUT.index[name]] = u_world[k]
    return ca.Function(f"street_ode_{model_name}", [x, f, t, th], [m.ode(x, f, t, th_world)])


@registry_cache(maxsize=8)
def reading_function(model_name: str, n_par: int) -> ca.Function:
    """The gyro's reading of body rates with its sensitivities to ``n_par`` parameters (the sensor
    effects in ``theta``): ``gyro(w, S, theta, dtheta) -> (rates, d rates/dp)``."""
    m = get_model(model_name)
    nth = LAYOUT.size
    x, sx = ca.SX.sym("w", 3), ca.SX.sym("S", 3, n_par)
    th, dth = ca.SX.sym("theta", nth), ca.SX.sym("dtheta", nth, n_par)
    rates = m.gyro(_frame_free_state(model_name, x), th)
    d = ca.jacobian(rates, x) @ sx + ca.jacobian(rates, th) @ dth
    gyro = ca.Function(f"street_gyro_{model_name}_{n_par}", [x, sx, th, dth], [rates, d])
    return compile_if(gyro, True, COMPILE_OPTIONS)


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
    with single_threaded_blas():
        return _fit_trick(window, exp, effects, model, edges, fixed, progress)


def _fit_trick(window, exp, effects, model, edges, fixed, progress) -> StreetFit:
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
            sol = prob.solve(box, start=box.params(sol.x))
        if i == lead:
            sol = _other_starts(prob, box, sol, fixed, progress)
        params = box.params(sol.x)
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
    if prob.reweight(params):
        # the noise and the stamps' spread from the fit's residuals: solved again from there
        sol = prob.solve(box, MAX_EVALUATIONS, start=params)
        params = box.params(sol.x)
        cost = 2.0 * float(sol.cost)
        bound = tuple(n for n in prob.at_bound(box, params) if n not in fixed)
        # the other edges' costs in the same weights (else the comparison of the edges is of two scales)
        runs = [
            (edge, box, sol, params, cost, bound)
            if r[0] == edge
            else (*r[:4], float(np.sum(prob.evaluate(r[3])["resid"] ** 2)), r[5])
            for r in runs
        ]
        if progress is not None:
            progress(
                f"fit: the noise from the residuals ({', '.join(f'{v:.3g}' for v in prob.noise_dps)} deg/s): "
                f"weighted SSR {cost:.4g} after {sol.nfev} more evaluations"
            )
    return _result(prob, box, sol, params, edge, runs, fixed, time.perf_counter() - t_all)


def is_session_time(name: str) -> bool:
    """Whether the parameter ``name`` is a time of the trick on the session's clock (the flick's
    onset, an effect's time `within_fit_window`)."""
    of_window = name in LAYOUT.index and LAYOUT.params[LAYOUT.index[name]].within_fit_window
    return name in TIMES_OF_THE_TRICK or of_window


def timing_sd_s(exp: Experiment) -> float:
    """The standard uncertainty of an instant of the board's motion read off the gyro's clock, s:
    the MPU6050 samples its gyro inside at `INTERNAL_RATE_HZ` and a reading holds the latest
    internal sample, so the instant it shows is anywhere in one internal period before it (a
    uniform spread).  With ``[sensor] delay_ms`` the low-pass filter is on (the slower rate)."""
    on, off = INTERNAL_RATE_HZ
    rate = on if float(exp.sensor.delay_ms) > 0.0 else off
    return 1.0 / rate / np.sqrt(12.0)


def street_covariance(jac: np.ndarray, scale: float, prior_sd: np.ndarray) -> np.ndarray:
    """The parameters' covariance from the weighted residuals' Jacobian ``jac`` (n x p): the
    Gauss-Newton information ``J^T J / scale^2`` (``scale`` the widening of a misfit beyond the
    noise) with each parameter's prior, a uniform spread over its bounds (``prior_sd`` (p,), the
    bounds' span over sqrt 12), added to it.

    A combination the readings do not determine (the flick's impulse against its lever: only their
    product turns the board; the board's absolute inertia with the trucks' mass free: the rates fix
    only its ratios) keeps the spread its bounds allow instead of none: a pseudo-inverse drops such
    a direction, and its parameters would report a standard error too small.  Where the readings do
    determine a parameter the prior adds nothing.  Solved on columns scaled to unit norm (the
    parameters' units span many decades), from the singular values of the weighted Jacobian stacked
    on the prior's rows (``info = A^T A``): forming ``info`` itself squares the condition number,
    and a direction only the prior holds (its share ``1 / (prior_sd unit)^2`` far below the
    rounding of ``J^T J``) can then come out with a negative variance."""
    jac = np.asarray(jac, float)
    prior_sd = np.asarray(prior_sd, float)
    if jac.shape[1] == 0:
        return np.zeros((0, 0))
    norm = np.sqrt(np.sum(jac**2, axis=0))
    unit = np.where(norm > 0, norm, 1.0 / prior_sd)
    stacked = np.vstack([jac / unit[None, :] / scale, np.diag(1.0 / (prior_sd * unit))])
    _, sv, vt = np.linalg.svd(stacked, full_matrices=False)
    cov_scaled = (vt.T / sv[None, :] ** 2) @ vt
    return cov_scaled / np.outer(unit, unit)


def _other_starts(prob: StreetFitProblem, box: _Box, sol, fixed, progress):
    """The better of ``sol`` and the solves from it with an effect's parameters moved to each of its
    `OTHER_STARTS` (the rest of the fit kept): a valley of a parameter the readings fix only in
    combination holds more than one minimum."""
    best = sol
    for effect in prob.effects:
        for values in OTHER_STARTS.get(effect, ()):
            start = box.params(sol.x)
            for name, value in values.items():
                if name in prob.names and name not in fixed:
                    start[prob.names.index(name)] = value
            other = prob.solve(box, start=start)
            if progress is not None:
                moved = ", ".join(f"{k} = {v:g}" for k, v in values.items())
                progress(f"fit: from {moved}: weighted SSR {2.0 * float(other.cost):.4g}")
            if np.isfinite(other.cost) and other.cost < best.cost:
                best = other
    return best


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
    span = (box.upper - box.lower)[free]
    cov = street_covariance(jac, scale, span / np.sqrt(12.0))
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    denom = np.outer(se, se)
    corr = np.divide(cov, denom, out=np.zeros_like(cov), where=denom > 0)
    free_names = tuple(names[i] for i in free)
    values = {n: float(params[i]) for i, n in enumerate(names)}
    stderr = {n: 0.0 for n in names}
    for k, i in enumerate(free):
        stderr[names[i]] = float(se[k])
    # a time of the trick is measured on the readings' clock, which knows the board's motion only to
    # within the sensor's internal sample period (`timing_sd_s`): added to its statistical error
    clock = timing_sd_s(prob.exp)
    for n in free_names:
        if is_session_time(n):
            stderr[n] = float(np.hypot(stderr[n], clock))
    i_j, i_d, i_a = (names.index(f"flick.{n}") for n in ("impulse_Ns", "duration_s", "shape"))
    share = peak_share(params[i_a])
    peak = share * params[i_j] / params[i_d]
    d_peak = np.zeros((1, len(names)))
    d_peak[0, i_j], d_peak[0, i_d] = share / params[i_d], -peak / params[i_d]
    d_peak[0, i_a] = (2.0 - 0.5 * np.pi) * params[i_j] / params[i_d]
    # the roll-rate change the flick's roll impulse gives the board (its roll inertia with the
    # fitted effects: the trucks and wheels add to it)
    ix, d_ix = (np.asarray(a, float) for a in prob._roll_inertia(params))
    ix = float(ix.ravel()[0])
    d_rate = (ev["impulse_jac"][0] - ev["impulse"][0] / ix * d_ix.ravel()) / ix
    der = np.concatenate([ev["impulse"], [peak], [ev["impulse"][0] / ix]])
    dj = np.vstack([ev["impulse_jac"], d_peak, d_rate[None, :]])[:, free]
    der_cov = dj @ cov @ dj.T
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
        "roll_rate_change_dps": float(np.degrees(np.sqrt(max(der_cov[4, 4], 0.0) + (rel * der[4]) ** 2))),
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
        sigma_dps=prob.noise_dps,
        sample_sigma_dps=np.degrees(prob.sigma_rps),
        noise_ratio=float(np.sqrt(np.mean(resid**2))),
        used=used,
        rms_dps=_rms(res),
        rms_flight_dps=_rms(res_f),
        rms_flight_per_axis_dps=tuple(_rms(res_f[:, k]) for k in range(3)),  # type: ignore[arg-type]
        chi2=chi2,
        stderr_scale=scale,
        derived=derived,
        derived_stderr=derived_se,
        direction_world=tuple(float(x) for x in prob.direction_world(params)),  # type: ignore[arg-type]
        roll_inertia_kgm2=ix,
        solve_time_s=elapsed,
        warnings=tuple(warnings),
    )


#: time-stamp resolutions a logger may round to, s
STAMP_RESOLUTIONS_S = (1e-2, 1e-3)


def stamp_resolution_s(time_s: np.ndarray) -> float:
    """The resolution the time stamps were rounded to (every stamp a whole multiple of it, and the
    sample period at least twice it), else 0 (stamps as taken)."""
    t = np.asarray(time_s, float)
    if len(t) < 10:
        return 0.0
    period = float(np.median(np.diff(t)))
    for res in STAMP_RESOLUTIONS_S:
        if period >= 2.0 * res and np.all(np.abs(t / res - np.round(t / res)) < 1e-6):
            return res
    return 0.0


def _dilate(sat: np.ndarray, time_s: np.ndarray, delay_s: float, period_s: float) -> np.ndarray:
    """``sat`` (K, 3) widened by the filter's lag and a sample period before each marked sample (the
    rate clipped before the filter reaches full scale in the readings that much later) and by the
    filter's memory after it (four of its time constants, ``delay_s`` for the second-order filter of
    `sensor_filter`, and a period)."""
    out = sat.copy()
    for k in range(3):
        t_sat = time_s[sat[:, k]]
        if not len(t_sat):
            continue
        i = np.searchsorted(t_sat, time_s)
        after = time_s - t_sat[np.clip(i - 1, 0, len(t_sat) - 1)]
        before = t_sat[np.clip(i, 0, len(t_sat) - 1)] - time_s
        near_after = (i > 0) & (after <= 4.0 * delay_s + period_s * 1.01)
        near_before = (i < len(t_sat)) & (before <= delay_s + period_s * 1.01)
        out[:, k] |= near_after | near_before
    return out


def _roll_inertia(theta: ca.SX) -> ca.SX:
    """The board's roll inertia with the effects' inertia terms (`Effect.inertia_kgm2`), kg m^2."""
    th = LAYOUT.view(theta)
    inertia = th.vector("inertia_x_kgm2", "inertia_y_kgm2", "inertia_z_kgm2")
    zero3 = ca.SX.zeros(3)
    ctx = DynamicsContext(ca.SX(0), ca.SX(0), zero3, ca.SX.eye(3), zero3, zero3, inertia, th)
    for e in registry().for_model("rigid"):
        inertia = e.inertia_kgm2(ctx, inertia)
    return inertia[0]


def _rms(res: np.ndarray) -> float:
    """Rms of the finite entries (NaN: a reading left out); NaN when none is left (an axis at full
    scale throughout: JSON null)."""
    ok = np.isfinite(res)
    return float(np.sqrt(np.mean(res[ok] ** 2))) if ok.any() else float("nan")


def runs_bound(runs, edge: str) -> tuple[str, ...]:
    return next(r[5] for r in runs if r[0] == edge)


def runs_cost(runs, edge: str) -> float:
    return next(r[4] for r in runs if r[0] == edge)

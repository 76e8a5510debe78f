"""The calibration NLP: weighted least squares on the gyro rates, multiple shooting, IPOPT.

One `FitSession` per recording builds ONE CasADi NLP from the shared model's
``step`` Function (``mapaccum`` over the substeps of a sample interval,
``map`` over the intervals):

decision variables
    the state at every sample time of the fit window (multiple-shooting
    nodes; the first node, before the flick, is the fixed rest state), the
    whole parameter vector ``theta`` (``dynamics.effects.LAYOUT``, scaled by
    ``LAYOUT.scale``) and the force nuisances (`planner.fit.force`).
constraints
    continuity: each node equals the RK4 integration of the previous one.
objective
    ``1/2 sum r^2``, ``r = (gyro(x_k, theta) - measured_k) / sigma_k`` over the
    fit window.

Which effects are fitted only changes the bounds: the parameters of the
other effects are fixed at their neutral values by ``lbx = ubx`` (IPOPT
removes fixed variables), so every effect set reuses the same NLP and its
derivatives, and starts warm from the base fit.

Hessian: Gauss-Newton, ``J_r^T J_r`` of the residuals, passed to IPOPT as its
Lagrangian Hessian (``hess_lag``).  It needs first derivatives only (the
exact Lagrangian Hessian would need second derivatives of every RK4 step and
is indefinite away from the solution), it is positive semi-definite, and the
neglected terms (residual times residual curvature, constraint curvature
weighted by multipliers that vanish with the residuals) are small at a fit
that reaches the noise, so convergence is nearly quadratic there.

Nodes are initialised from the measured rates and the attitude integrated
from them, so the first iterate is already close to the data (single
shooting from a poor parameter guess falls into wrong minima).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import casadi as ca
import numpy as np

from kickflip.dynamics.effects import (
    BASE_PARAMS,
    EFFECTS,
    LAYOUT,
    effect_param_names,
    parse_effects,
    registry,
)
from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.integrators import fit_effects, fit_param_indices, fit_step, input_effects
from kickflip.dynamics.layout import VariableLayout
from kickflip.dynamics.model import get_model
from kickflip.dynamics.simulate import initial_state, theta_for
from kickflip.planner.fit.budget import MAX_COMPILED_SUBSTEPS, check_fit_work, substeps_per_interval
from kickflip.planner.fit.covariance import gauss_newton_covariance
from kickflip.planner.fit.data import FitData, prepare
from kickflip.planner.fit.profile import profile_grid
from kickflip.planner.fit.result import FitResult
from kickflip.planner.fit.shooting import (
    compiled_gyro_jacobian,
    compiled_interval,
    compiled_interval_jacobian,
    theta_columns,
    z_size,
)

BASE_SIZE = len(BASE_PARAMS)
#: extra random starts when no start converged
RETRY_STARTS = 2
#: nuisances of the force's shape: every fit with effects starts them at their neutral values, not at
#: the base fit's (the base model's misfit drives them to a bound), and a switch time's profile holds
#: them there (`FitSession._profile_starts`)
SHAPE_NUISANCES = ("force.stretch",)
#: grid points of the profile of a switch time (table_contact's release) for its start value
SCAN_POINTS = 36
#: ... and before that span, from the flick's start (`Param.start_scan_whole_flick`): one more map
#: of the profile's batch function
EARLY_SCAN_POINTS = SCAN_POINTS
#: largest RK4 substep, s: resolves the 1.5 ms table-contact switch (at 2.5 ms the cost ripples with
#: the switch time and IPOPT cycles); the RK4 error is far below the gyro noise
MAX_STEP_S = 1.25e-3
_FLICK_END = LAYOUT.index["flick_end_s"]
#: the base parameters (flick point and direction, inertia, mass, flick end) come first in LAYOUT and
#: are constants of the NLP (from the experiment); the effect parameters are decision variables
N_BASE = BASE_SIZE
assert _FLICK_END < N_BASE
_OK_STATUS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
IPOPT_OPTIONS = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-8,
    "acceptable_tol": 1e-5,
    "acceptable_iter": 5,
    "max_iter": 80,
    "mu_strategy": "adaptive",
}


@dataclass(frozen=True)
class Run:
    """One fit from one start: the solution's ``nodes`` (the rotational state at the fit's sample
    times, column-major) and parameter vector ``z`` (`FitSession.z_layout`, scaled), its weighted
    SSR (single shooting), IPOPT status and iterations, and the bounds of ``z``."""

    nodes: np.ndarray
    z: np.ndarray
    cost: float
    status: str
    iterations: int
    lo: np.ndarray
    hi: np.ndarray


class Box(NamedTuple):
    """A start of the parameter vector ``z`` and its bounds (scaled, `FitSession.z_layout`)."""

    start: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class _Solve:
    """What one IPOPT call returned: nodes and ``z`` of its solution, its cost (the NLP's
    objective, unscaled), status, iterations and time (s)."""

    nodes: np.ndarray
    z: np.ndarray
    cost: float
    status: str
    iterations: int
    time_s: float


@dataclass(frozen=True)
class _FitNlp:
    """The NLP with a given number of free parameters, and the layouts of its vectors:
    ``variables`` = (``nodes``, ``free``), ``params`` = (``objective_scale``, ``z_fixed``,
    ``select``), with ``z = z_fixed + select @ free``."""

    solver: ca.Function
    variables: VariableLayout
    params: VariableLayout


@dataclass(frozen=True)
class _InputFunctions:
    """The functions of ``(z_effects, z_nuisances)`` that the model's inputs (theta, the step
    forces and grid) enter, built for a force record that moves by at most ``reach_s`` (its shift
    plus the input delay; `FitSession._input_functions`): ``inputs`` (theta, forces, step starts
    and lengths), single shooting's ``simulate`` (rates, node states) and ``residual``, the AD
    graph of the residual Jacobian, and with a compiled interval Jacobian ``interval_inputs``
    (the inputs and their sensitivities to z) and ``theta_inputs``."""

    reach_s: float
    inputs: ca.Function
    simulate: ca.Function
    residual: ca.Function
    jacobian_graph: tuple
    interval_inputs: ca.Function | None
    theta_inputs: ca.Function | None


#: most starts `fit` takes (``kickflip fit --starts``)
MAX_STARTS = 50


def more_starts_hint(starts: int) -> str:
    """``"--starts N, "`` with N more than this run used, or ``""`` when it used the most."""
    return f"--starts {min(MAX_STARTS, max(5, 4 * starts))}, " if starts < MAX_STARTS else ""


def nlp_options(
    ipopt: Mapping[str, object], resid, w, p, gaps, scale, gauss_newton: bool = True, jr=None
) -> dict:
    """``nlpsol`` options of a calibration NLP (objective ``scale/2 |resid|^2``, variables ``w``,
    parameters ``p``, constraints ``gaps``): IPOPT's, quiet, and the Gauss-Newton Hessian
    ``scale J_r^T J_r`` as the Lagrangian Hessian (module docstring) unless ``gauss_newton`` is off.
    ``jr``: ``d resid / d w`` as an expression (then also the objective's gradient ``scale J_r^T r``),
    else CasADi's automatic derivative."""
    opts: dict = {
        "print_time": False,
        "ipopt": dict(ipopt),
        "error_on_fail": False,
        "show_eval_warnings": False,
    }
    if jr is not None:
        opts["grad_f"] = ca.Function(
            "nlp_grad_f",
            [w, p],
            [scale * 0.5 * ca.sumsqr(resid), ca.densify(scale * (jr.T @ resid))],
            ["x", "p"],
            ["f", "grad_f_x"],
        )
    if gauss_newton:
        jr = ca.jacobian(resid, w) if jr is None else jr
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", gaps.numel())
        opts["hess_lag"] = ca.Function(
            "nlp_hess_l", [w, p, lam_f, lam_g], [lam_f * scale * ca.triu(jr.T @ jr)]
        )
    return opts


def _best(runs: Sequence[Run]) -> Run:
    """The lowest-cost converged run, else the lowest-cost run."""
    ok = [r for r in runs if r.status in _OK_STATUS and np.isfinite(r.cost)]
    return min(ok or runs, key=lambda r: r.cost)


def refuse_inputs(effects: tuple[str, ...]) -> None:
    """`InputError` for an effect that is a rider's input the planner sets (`input_effects`: the
    scoop): the fit's model has it folded away (`dynamics.integrators.fit_step`); and for an effect
    on the accelerometer's prediction (the lever arm), which the gyro rates the fit uses never show."""
    inputs = [e for e in effects if e in input_effects()]
    if inputs:
        raise InputError(
            f"effect {inputs[0]!r} is a rider's input that the planner sets, not fitted; fit the effects "
            "that a recording can show instead"
        )
    unseen = [e for e in effects if EFFECTS[e].channel == "accelerometer"]
    if unseen:
        raise InputError(
            f"effect {unseen[0]!r} acts on the accelerometer's prediction only; "
            "the fit uses the gyro rates, which it does not change"
        )


def refuse_other_setting(effects: tuple[str, ...]) -> None:
    """`InputError` for an effect of street sessions only (`Effect.applies_to`): a `FitSession` fits
    a lab flip (`fit_effects`); one trick of a street session has its own fit (`planner.fit.street`)."""
    lab = set(fit_effects())
    street = [e for e in effects if e not in lab]
    if street:
        raise InputError(
            f"effect {street[0]!r} applies to street sessions, not to a lab flip off the table; fit one "
            "trick of a session with --trick N"
        )


class FitSession:
    """The calibration NLP of one recording, built once, solved for any set of effects.

    ``rest``/``events`` default to `sensing.rest.calibrate_rest` and
    `sensing.events.detect_events` of the recording.  ``fit_flick_end`` frees the
    flick end (rebound onset) within its sample interval when rebound is fitted.
    ``ipopt`` overrides `IPOPT_OPTIONS` (e.g. ``{"max_iter": 60}``) for this session's solves.
    """

    def __init__(
        self,
        rec,
        exp: Experiment,
        model: str = "rigid",
        rest=None,
        events=None,
        timing_sigma_s: float | None = None,
        max_step_s: float = MAX_STEP_S,
        hessian: str = "gauss-newton",
        fit_flick_end: bool = False,
        ipopt: Mapping[str, object] | None = None,
    ) -> None:
        #: what rebuilds this session elsewhere (`__reduce__`), besides the recording and experiment
        self._options = {
            "model": model,
            "timing_sigma_s": timing_sigma_s,
            "max_step_s": max_step_s,
            "hessian": hessian,
            "fit_flick_end": fit_flick_end,
            "ipopt": dict(ipopt or {}),
        }
        self._fit_end = fit_flick_end
        # IPOPT options are fixed when the session is made (module defaults, then ``ipopt``)
        self._ipopt = {**IPOPT_OPTIONS, **dict(ipopt or {})}
        self._hessian = hessian
        if rest is None:
            from kickflip.sensing.rest import calibrate_rest

            rest = calibrate_rest(rec)
        if events is None:
            from kickflip.sensing.events import detect_events

            events = detect_events(rec, rest)
        self.rec, self.exp, self.rest, self.events = rec, exp, rest, events
        #: called with a line after every IPOPT solve of `fit` (None: quiet)
        self.progress: Callable[[str], None] | None = None
        self.model = get_model(model)
        self.data: FitData = prepare(rec, exp, rest, events, timing_sigma_s)
        self.theta0 = theta_for(exp, (), None, self.model.name)
        self.x0 = np.asarray(initial_state(exp, self.model.name), float)
        self.nu_names = self.data.force.names
        #: the theta entries of the effect parameters the fit moves (`fit_param_indices`: the lab's
        #: effects; the others stay neutral and are folded out of the fit's step)
        self._fit_idx = np.asarray(fit_param_indices(), int)
        #: the fit's parameter vector ``z``: those effect parameters and the force nuisances, each
        #: divided by its scale
        self.z_layout = VariableLayout.of(
            ("effects", tuple(LAYOUT.names[i] for i in self._fit_idx)), ("nuisances", self.nu_names)
        )
        self._z_scale = self.z_layout.pack(
            effects=LAYOUT.scale[self._fit_idx], nuisances=[n.scale for n in self.data.force.nuisances]
        )
        self._max_step = max_step_s
        #: times are bounded by the recording: the board leaves the table between the flick start
        #: and the end of the fit window (outside it the switch has no effect on the data)
        window = (float(self.data.node_time_s[0]), float(self.data.node_time_s[-1]))
        self._window_bounds = {p.name: window for p in LAYOUT.params if p.within_fit_window}
        self._build()
        self._base: FitResult | None = None
        self._base_run: Run | None = None

    def __reduce__(self):
        """Pickled as what builds it (recording, experiment, rest, events, options) and its base fit:
        unpickled (in a worker process) the NLP is built afresh, the base fit is not repeated."""
        return (
            _rebuilt_session,
            (self.rec, self.exp, self.rest, self.events, self._options, self._base_state()),
        )

    def _base_state(self) -> tuple[FitResult, Run] | None:
        return None if self._base is None else (self._base, self._base_run)

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        d, m = self.data, self.model
        nx, nth = m.nx, LAYOUT.size
        tn = d.node_time_s
        n_int = len(tn) - 1
        dt = np.diff(tn)
        nsub = substeps_per_interval(dt, self._max_step)
        knots = tn[:-1, None] + (dt / nsub)[:, None] * np.arange(nsub + 1)[None, :]
        t0 = knots[:, :-1].ravel()
        h = np.diff(knots, axis=1).ravel()
        check_fit_work(str(getattr(self.rec, "source", "")), n_int, nsub)
        self._nsub, self._n_int = nsub, n_int
        self._nu_scale = self.z_layout.unpack(self._z_scale)["nuisances"]

        self._grid = (t0, h)

        # one shooting interval: nsub RK4 steps of the shared model
        xs = ca.MX.sym("x0", nx)
        f0, fm, f1 = (ca.MX.sym(n, 1, nsub) for n in ("F0", "Fm", "F1"))
        ts, hs = ca.MX.sym("t0", 1, nsub), ca.MX.sym("h", 1, nsub)
        th = ca.MX.sym("theta", nth)
        acc = fit_step(m.name).mapaccum("substeps", nsub)
        xend = acc(xs, f0, fm, f1, ts, hs, ca.repmat(th, 1, nsub))[:, -1]
        shoot = ca.Function("shoot", [xs, f0, fm, f1, ts, hs, th], [xend])
        self._shoot_all = shoot.map("intervals", "serial", n_int, [6], [])
        self._solvers: dict[tuple[int, float], _FitNlp] = {}
        # nodes hold the rotational state only (attitude and rates, `StateLayout.rotational`): the
        # rotation never depends on the position and velocity, so they are carried as zeros and
        # never enter the fit (fewer variables and Jacobian columns)
        self._n_rot = m.layout.n_rotational
        self._n_x = self._n_rot * n_int
        k = d.n_samples
        sel = [int(i) for i in d.residual_nodes]
        self._sel = sel
        #: the equation-error profile's batched gaps (`_gap_batch`) by the time they end at, the reach
        #: of their inputs and whether with their Jacobian, built when first needed
        self._gaps: dict[tuple[float, float, bool], ca.Function] = {}
        # the explicit constraint Jacobian (`planner.fit.shooting`): the compiled interval function
        # and the sensitivities of its inputs to z (rows padded to `z_size`)
        self._interval_jac = (
            compiled_interval_jacobian(m.name, nsub) if nsub <= MAX_COMPILED_SUBSTEPS else None
        )
        if self._interval_jac is not None:
            self._interval_jac_all = self._interval_jac.map("intervals", "serial", n_int, [2, 4], [])
        # the gaps and the residual Jacobian in native code too, for an NLP whose constraint Jacobian
        # is the compiled one
        self._interval_end = compiled_interval(m.name, nsub) if self._interval_jac is not None else None
        end = self._interval_end
        self._interval_end_all = None if end is None else end.map("intervals", "serial", n_int, [2], [])
        gjac = compiled_gyro_jacobian(m.name) if self._interval_jac is not None else None
        self._gyro_jac_all = None if gjac is None else gjac.map("samples", "serial", k, [1], [])
        # the residual's rows of node c (column c of x_all; 0 is the fixed rest state) pick the
        # decision variables of node c - 1
        nr = self._n_rot
        rows = [j * nr + i for j, c in enumerate(sel) if c >= 1 for i in range(nr)]
        cols = [(c - 1) * nr + i for c in sel if c >= 1 for i in range(nr)]
        self._residual_pick = ca.DM(ca.Sparsity.triplet(nr * k, self._n_x, rows, cols), 1.0)
        self._residual_weight = ca.DM(ca.Sparsity.diag(3 * k), (1.0 / d.sigma_rps).ravel())
        # the functions of z the inputs enter, for every admissible shift of the force record (the
        # NLPs of the joint fit, `planner.fit.joint`, and the start nodes use these); a fit with the
        # input delay held uses its own (`_inputs_for`)
        self._variants: dict[float, _InputFunctions] = {}
        full = self._input_functions(self._most_shift_s())
        self._inputs, self._simulate, self._residual = full.inputs, full.simulate, full.residual
        self._jacobian_graph = full.jacobian_graph
        if full.interval_inputs is not None:
            self._interval_inputs, self._theta_inputs = full.interval_inputs, full.theta_inputs
        # the single-shooting residual Jacobian by CasADi's AD: built when first asked for
        # (`_jacobian`), as the compiled interval Jacobian gives it too (`_shooting_jacobian`)
        self._jacobian_fn: ca.Function | None = None

    def _input_functions(self, most_shift_s: float) -> _InputFunctions:
        """The functions of ``(z_effects, z_nuisances)`` that the model's inputs enter (`_InputFunctions`),
        for fits whose force record moves by at most ``most_shift_s`` (its shift plus the input
        delay; built once per value)."""
        key = round(float(most_shift_s), 12)
        if key in self._variants:
            return self._variants[key]
        d, m = self.data, self.model
        n_int, nsub, k, sel = self._n_int, self._nsub, d.n_samples, self._sel
        t0, h = self._grid
        zth = ca.MX.sym("ztheta", self.z_layout.shape("effects")[0])
        znu = ca.MX.sym("znu", len(self.nu_names))
        theta_used, forces, t0_row, h_row = self._symbolic_inputs(zth, znu, t0, h, nsub, key)
        # single shooting on the same grid: rates at the samples, all node states, residual
        traj = fit_step(m.name).mapaccum("trajectory", n_int * nsub)
        x_ss = traj(
            ca.DM(self.x0),
            forces[0, :],
            forces[1, :],
            forces[2, :],
            t0_row,
            h_row,
            ca.repmat(theta_used, 1, n_int * nsub),
        )
        nodes_ss = ca.horzcat(ca.DM(self.x0), x_ss[:, nsub - 1 :: nsub])
        rates_ss = m.gyro.map(k)(nodes_ss[:, sel], ca.repmat(theta_used, 1, k))
        resid_ss = ca.vec((rates_ss - ca.DM(d.measured_rps.T)) / ca.DM(d.sigma_rps.T))
        z = ca.vertcat(zth, znu)
        interval_inputs = theta_inputs = None
        if self._interval_jac is not None:
            u_all = ca.vertcat(forces, t0_row, h_row)
            th_cols = ca.vertcat(*[theta_used[i] for i in theta_columns()])
            pad = z_size() - z.numel()
            ju_t = ca.vertcat(ca.jacobian(ca.vec(u_all), z).T, ca.MX(pad, u_all.numel()))
            jth_t = ca.vertcat(ca.jacobian(th_cols, z).T, ca.MX(pad, th_cols.numel()))
            interval_inputs = ca.Function(
                "fit_interval_inputs", [zth, znu], [u_all, theta_used, ca.densify(ju_t), ca.densify(jth_t)]
            )
            theta_inputs = ca.Function("fit_theta_inputs", [zth, znu], [theta_used, ca.densify(jth_t)])
        out = _InputFunctions(
            reach_s=key,
            inputs=ca.Function("fit_inputs", [zth, znu], [theta_used, forces, t0_row, h_row]),
            simulate=ca.Function("fit_simulate", [zth, znu], [rates_ss, nodes_ss[:, 1:]]),
            residual=ca.Function("fit_residual", [zth, znu], [resid_ss]),
            jacobian_graph=(zth, znu, resid_ss, z),
            interval_inputs=interval_inputs,
            theta_inputs=theta_inputs,
        )
        self._variants[key] = out
        return out

    def _inputs_for(self, lo: np.ndarray, hi: np.ndarray) -> _InputFunctions:
        """The `_InputFunctions` of fits with ``z`` within ``lo``..``hi`` (`z_layout`, scaled): the
        force record moves by at most its shift's bound plus the input delay those bounds allow.
        With the delay held (no input effect fitted) the force at each step reads only the few
        pieces of the record within a shift of it: the same numbers as with every delay admitted
        (`_most_shift_s`), with far fewer operations."""
        if not self.data.force.has_record:
            return self._input_functions(self._most_shift_s())
        labels = self.z_layout.labels()
        delay = 0.0
        for e in registry().effects():
            if e.channel != "input":
                continue
            for p in e.param_names:
                if p in labels:
                    i = labels.index(p)
                    delay += max(abs(lo[i]), abs(hi[i])) * self._z_scale[i]
                else:  # not a parameter of the fit: at its neutral value
                    delay += abs(LAYOUT.default[LAYOUT.index[p]])
        return self._input_functions(self._shift_bound_s() + delay)

    @property
    def _jacobian(self) -> ca.Function:
        """``(z_effects, z_nuisances) -> (d resid / d z, resid)`` of single shooting, by CasADi's AD
        (built on first use)."""
        if self._jacobian_fn is None:
            zth, znu, resid, z = self._jacobian_graph
            self._jacobian_fn = ca.Function("fit_jacobian", [zth, znu], [ca.jacobian(resid, z), resid])
        return self._jacobian_fn

    def _shooting_jacobian(
        self, z: np.ndarray, nodes: np.ndarray, inputs: _InputFunctions | None = None
    ) -> np.ndarray:
        """``d resid / d z`` of single shooting at ``z`` whose node states (after the rest state) are
        ``nodes`` (``inputs.simulate``): with the compiled interval and gyro Jacobians, the chain rule along
        the intervals (the sensitivity of node k + 1 is ``A_k S_k + d x_end / d z``); else `_jacobian`.
        The same derivatives as `_jacobian` to rounding, without its forward sweep through every
        substep in CasADi's virtual machine.  ``inputs``: the fit's `_InputFunctions` (default: every
        admissible shift of the force record)."""
        if not self.has_native_terms:
            return np.asarray(self._jacobian(*self._split(z))[0])
        nr, n_int, nz, k = self._n_rot, self._n_int, len(z), self.data.n_samples
        x_all = np.column_stack([self.x0, nodes])
        interval_inputs = inputs.interval_inputs if inputs else self._interval_inputs
        u_all, theta_used, ju_t, jth_t = interval_inputs(*self._split(z))
        _, a_all, gz_t = self._interval_jac_all(x_all[:, :-1], u_all, theta_used, ju_t, jth_t)
        a = np.asarray(a_all).reshape(nr, n_int, nr).transpose(1, 0, 2)
        g = -np.asarray(gz_t)[:nz].reshape(nz, n_int, nr).transpose(1, 2, 0)
        sens = np.zeros((n_int + 1, nr, nz))
        for i in range(n_int):
            sens[i + 1] = a[i] @ sens[i] + g[i]
        _, d_x, d_th = self._gyro_jac_all(x_all[:, self._sel], theta_used)
        d_x = np.asarray(d_x).reshape(3, k, nr).transpose(1, 0, 2)
        d_th = np.asarray(d_th).reshape(3, k, -1).transpose(1, 0, 2)
        jth = np.asarray(jth_t)[:nz].T
        jac = d_x @ sens[self._sel] + d_th @ jth
        return (jac / self.data.sigma_rps[:, :, None]).reshape(3 * k, nz)

    def _split(self, z):
        """``(z_effects, z_nuisances)`` of a parameter vector ``z`` (numpy or CasADi)."""
        zv = self.z_layout.unpack(z)
        return zv["effects"], zv["nuisances"]

    def _solver_for(self, n_free: int, inputs: _InputFunctions | None = None) -> _FitNlp:
        """The NLP with ``n_free`` free parameters whose model inputs are ``inputs``'s (default: every
        admissible shift of the force record; built once per size and reach, then cached).

        Decision variables: the nodes and the free parameters ``zf``; the parameter vector
        is ``z = z_fixed + S zf`` with ``z_fixed`` and the selection ``S`` NLP parameters, so
        one NLP serves every effect set of that size and its derivatives carry only the free
        columns (the constraint Jacobian, the main cost per iteration, has nx + n_free columns)."""
        inputs = inputs or self._input_functions(self._most_shift_s())
        key = (n_free, inputs.reach_s)
        if key in self._solvers:
            return self._solvers[key]
        nr, n_int, nz = self._n_rot, self._n_int, self.z_layout.size
        variables = VariableLayout.of(("nodes", self._n_x), ("free", n_free))
        params = VariableLayout.of(("objective_scale", ()), ("z_fixed", nz), ("select", (nz, n_free)))
        xn = ca.MX.sym("X", nr, n_int)
        zf = ca.MX.sym("zf", n_free)
        z_fixed = ca.MX.sym("z_fixed", nz)
        select = ca.MX.sym("select", nz, n_free)
        scale = ca.MX.sym("objective_scale")
        z = z_fixed + select @ zf
        native = self.has_native_terms and self._hessian == "gauss-newton"
        gaps, resid, x_all = self.shooting_terms(xn, z, native_gaps=native, inputs=inputs)
        w = variables.join(nodes=ca.vec(xn), free=zf)
        p = params.join(objective_scale=scale, z_fixed=z_fixed, select=select)
        # the objective is scaled by a parameter (1 / the expected cost) so that IPOPT's dual
        # infeasibility test is relative: fits far from the noise still terminate cleanly
        objective = scale * 0.5 * ca.sumsqr(resid)
        jr = None
        if native:
            jr_x, jr_z = self.residual_jacobian_terms(z, x_all)
            jr = ca.horzcat(jr_x, jr_z @ select)
        opts = nlp_options(self._ipopt, resid, w, p, gaps, scale, self._hessian == "gauss-newton", jr)
        if self._interval_jac is not None:
            opts["jac_g"] = self._constraint_jacobian(xn, z, select, w, p, x_all, inputs)
        if native:
            # the multipliers of the bounds and parameters need the gaps' derivatives by AD, which
            # the compiled gaps do not have; no fit uses them
            opts.update(calc_lam_p=False, calc_lam_x=False, no_nlp_grad=True)
        solver = ca.nlpsol("kickflip_fit", "ipopt", {"x": w, "p": p, "f": objective, "g": gaps}, opts)
        self._solvers[key] = _FitNlp(solver, variables, params)
        return self._solvers[key]

    def _constraint_jacobian(self, xn, z, select, w, p, x_all, inputs: _InputFunctions) -> ca.Function:
        """``(w, p) -> (gaps, d gaps / d w)`` from `shooting_jacobian_terms`, the parameter
        block through the selection ``S`` of the free parameters."""
        gaps, jac_x, jac_z = self.shooting_jacobian_terms(xn, z, x_all, inputs)
        return ca.Function(
            "nlp_jac_g", [w, p], [gaps, ca.horzcat(jac_x, jac_z @ select)], ["x", "p"], ["g", "jac_g_x"]
        )

    # -- the NLP's terms as functions of symbolic nodes and z: also composed by `planner.fit.joint`
    @property
    def has_compiled_jacobian(self) -> bool:
        """Whether `shooting_jacobian_terms` is available (the interval Jacobian compiled)."""
        return self._interval_jac is not None

    @property
    def has_native_terms(self) -> bool:
        """Whether the gaps and the residual Jacobian are compiled too (`shooting_terms` with
        ``native_gaps``, `residual_jacobian_terms`), beside the constraint Jacobian."""
        return self._interval_end_all is not None and self._gyro_jac_all is not None

    def shooting_terms(
        self, xn: ca.MX, z: ca.MX, native_gaps: bool = False, inputs: _InputFunctions | None = None
    ) -> tuple[ca.MX, ca.MX, ca.MX]:
        """``(gaps, resid, x_all)`` for symbolic nodes ``xn`` (rotational state, ``n_rot x n_int``)
        and parameter vector ``z`` (`z_layout`, scaled): the continuity gaps, the weighted gyro
        residuals and every node's full state (the fixed rest state first).

        ``native_gaps``: the gaps from the compiled interval function (`planner.fit.shooting`),
        which has no derivatives: only for an NLP given the constraint Jacobian
        (`shooting_jacobian_terms`) and a Hessian without the constraints' (Gauss-Newton).
        ``inputs``: the `_InputFunctions` of the fit (default: every admissible shift)."""
        d, m = self.data, self.model
        nr, n_int = self._n_rot, self._n_int
        x_rot = ca.horzcat(ca.DM(self.x0[:nr]), xn)
        x_all = ca.vertcat(x_rot, ca.DM.zeros(m.nx - nr, n_int + 1))
        theta_used, forces, t0_row, h_row = (inputs.inputs if inputs else self._inputs)(*self._split(z))
        if native_gaps and self.has_native_terms:
            u_all = ca.vertcat(forces, t0_row, h_row)
            gaps = ca.vec(xn - self._interval_end_all(x_all[:, :-1], u_all, theta_used))
        else:
            x_next = self._shoot_all(
                x_all[:, :-1], forces[0, :], forces[1, :], forces[2, :], t0_row, h_row, theta_used
            )
            gaps = ca.vec(xn - x_next[:nr, :])
        k = d.n_samples
        rates = m.gyro.map(k)(x_all[:, self._sel], ca.repmat(theta_used, 1, k))
        resid = ca.vec((rates - ca.DM(d.measured_rps.T)) / ca.DM(d.sigma_rps.T))
        return gaps, resid, x_all

    def residual_jacobian_terms(self, z: ca.MX, x_all: ca.MX) -> tuple[ca.MX, ca.MX]:
        """``(d resid / d nodes, d resid / d z)`` of `shooting_terms`' residual from the compiled gyro
        Jacobian (`planner.fit.shooting`), assembled with sparse products (only when compiled)."""
        k, nr = self.data.n_samples, self._n_rot
        theta_used, jth_t = self._theta_inputs(*self._split(z))
        _, d_x, d_th = self._gyro_jac_all(x_all[:, self._sel], theta_used)
        blocks = ca.diagcat(*ca.horzsplit(d_x, nr))
        jac_x = self._residual_weight @ (blocks @ self._residual_pick)
        d_th_rows = ca.vertcat(*ca.horzsplit(d_th, d_th.size2() // k))
        jac_z = self._residual_weight @ (d_th_rows @ jth_t[: z.numel(), :].T)
        return jac_x, jac_z

    def shooting_jacobian_terms(
        self, xn: ca.MX, z: ca.MX, x_all: ca.MX, inputs: _InputFunctions | None = None
    ) -> tuple[ca.MX, ca.MX, ca.MX]:
        """``(gaps, d gaps / d nodes, d gaps / d z)`` from the compiled interval Jacobian
        (`planner.fit.shooting`): the gap of interval k depends on node k (identity), on node
        k - 1 (``-A_k``, the first node is the fixed rest state) and on ``z``
        (``-(d x_end / d z)``); the blocks are assembled with sparse concatenations.  ``inputs``: as
        in `shooting_terms`."""
        nr, n_int = self._n_rot, self._n_int
        interval_inputs = inputs.interval_inputs if inputs else self._interval_inputs
        u_all, theta_used, ju_t, jth_t = interval_inputs(*self._split(z))
        x_end, a_all, gz_t = self._interval_jac_all(x_all[:, :-1], u_all, theta_used, ju_t, jth_t)
        gaps = ca.vec(xn - x_end)
        n = nr * n_int
        sub = ca.diagcat(*ca.horzsplit(a_all, nr)[1:])
        lower = ca.horzcat(ca.vertcat(ca.MX(nr, n - nr), -sub), ca.MX(n, nr))
        jac_x = ca.MX(ca.DM.eye(n)) + lower
        return gaps, jac_x, gz_t[: z.numel(), :].T

    def _symbolic_inputs(
        self, zth: ca.MX, znu: ca.MX, t0: np.ndarray, h: np.ndarray, nsub: int, most_shift_s: float
    ):
        """theta as the model sees it, the step forces and the step grid (rows, MX), for a force
        record that moves by at most ``most_shift_s`` (its shift plus the input delay).

        With a force record the flick end ``force.end_s`` is a nuisance inside one sample
        interval; that interval's substep knots move with it (half before, half after), so
        the rebound onset is always an integration knot and the cost stays smooth."""
        n_fit = len(self._fit_idx)
        scatter = ca.DM(ca.Sparsity.triplet(LAYOUT.size, n_fit, list(self._fit_idx), list(range(n_fit))), 1.0)
        theta = ca.DM(self._theta_full(np.zeros(n_fit))) + ca.mtimes(
            scatter, zth * ca.DM(LAYOUT.scale[self._fit_idx])
        )
        nu_vals = znu * ca.DM(self._nu_scale)
        nu = {n: nu_vals[i] for i, n in enumerate(self.nu_names)}
        lag = registry().input_delay_s(theta)
        end = self.data.force.flick_end(nu, lag)
        theta_used = ca.vertcat(theta[:_FLICK_END], end, theta[_FLICK_END + 1 :])
        t0_row, h_row = ca.DM(t0).T, ca.DM(h).T
        span = self.data.force.end_interval_s
        tn = self.data.node_time_s
        if span is not None and nsub >= 2:
            j = int(np.argmin(np.abs(tn - span[0])))
            if j < len(tn) - 1 and abs(tn[j] - span[0]) < 1e-9 and abs(tn[j + 1] - span[1]) < 1e-9:
                e, m = nu["force.end_s"], nsub // 2
                kn = [tn[j] + (e - tn[j]) * (k / m) for k in range(m + 1)]
                kn += [e + (tn[j + 1] - e) * (k / (nsub - m)) for k in range(1, nsub - m + 1)]
                kn_row = ca.horzcat(*kn)
                a, b = j * nsub, (j + 1) * nsub
                t0_row = ca.horzcat(ca.DM(t0[:a]).T, kn_row[:, :-1], ca.DM(t0[b:]).T)
                h_row = ca.horzcat(ca.DM(h[:a]).T, kn_row[:, 1:] - kn_row[:, :-1], ca.DM(h[b:]).T)
        forces = self.data.force.step_forces(t0_row, h_row, nu, lag, (t0, most_shift_s))
        return theta_used, forces, t0_row, h_row

    def _most_shift_s(self) -> float:
        """The largest time shift of the force record any admissible fit can make, s: the nuisance
        ``force.shift_s`` and every input effect's delay at its bounds."""
        delay = sum(
            max(abs(LAYOUT.lower[LAYOUT.index[p]]), abs(LAYOUT.upper[LAYOUT.index[p]]))
            for e in registry().effects()
            if e.channel == "input"
            for p in e.param_names
        )
        return float(self._shift_bound_s() + delay)

    def _shift_bound_s(self) -> float:
        """The largest time shift of the force record by its nuisance ``force.shift_s``, s."""
        nuisances = self.data.force.nuisances
        shifts = [max(abs(n.lower), abs(n.upper)) for n in nuisances if n.name == "force.shift_s"]
        return float(max(shifts, default=0.0))

    # ------------------------------------------------------------------ helpers
    def _theta_full(self, fit_values: np.ndarray) -> np.ndarray:
        """The whole ``theta`` (LAYOUT) from the fit's effect parameters (`z_layout` "effects"): the
        experiment's base parameters, the other effects at their neutral values."""
        theta = np.asarray(LAYOUT.default, float).copy()
        theta[:N_BASE] = self.theta0[:N_BASE]
        theta[self._fit_idx] = np.asarray(fit_values, float)
        return theta

    def _z_bounds(self, free: set[str], values: dict[str, float]) -> Box:
        """Start, lower and upper bounds of ``z`` (`z_layout`) for the given free names and fixed values."""
        th = LAYOUT.vector({k: v for k, v in values.items() if k in LAYOUT.index}, base=self.theta0)
        nu = np.array([values.get(n.name, n.start) for n in self.data.force.nuisances], float)
        lo_t, hi_t = th.copy(), th.copy()
        for name in free & set(LAYOUT.names):
            i = LAYOUT.index[name]
            lo_t[i], hi_t[i] = LAYOUT.lower[i], LAYOUT.upper[i]
            if name in self._window_bounds:
                lo_t[i], hi_t[i] = self._window_bounds[name]
        lo_n, hi_n = nu.copy(), nu.copy()
        for i, n in enumerate(self.data.force.nuisances):
            if n.name in free:
                lo_n[i], hi_n[i] = n.lower, n.upper
        sc = self._z_scale
        fi = self._fit_idx
        start = self.z_layout.pack(effects=th[fi], nuisances=nu) / sc
        lo = self.z_layout.pack(effects=lo_t[fi], nuisances=lo_n) / sc
        hi = self.z_layout.pack(effects=hi_t[fi], nuisances=hi_n) / sc
        return Box(np.clip(start, lo, hi), lo, hi)

    def _initial_nodes(self, z: np.ndarray) -> np.ndarray:
        """Nodes from the measured rates and the attitude integrated from them as the model's
        kinematics do (`AttitudeForm.integrate_rates`); position and velocity from single shooting."""
        d, lay = self.data, self.model.layout
        _, states = self._simulate(*self._split(z))
        states = np.asarray(states).copy()
        w_meas = d.node_rates_rps
        mid = 0.5 * (w_meas[1:] + w_meas[:-1])
        dt = np.diff(d.node_time_s)
        states[lay.attitude, :] = lay.form.integrate_rates(self.x0[lay.attitude], mid, dt).T
        states[lay.rates, :] = w_meas[1:].T
        return states[: self._n_rot].reshape(self._n_rot * self._n_int, order="F")

    def _base_start(self, z: np.ndarray) -> np.ndarray:
        if self._base_run is not None:
            return self._base_run.nodes.copy()
        return self._initial_nodes(z)

    def _effect_starts(
        self,
        effects: Sequence[str],
        starts: int,
        fixed: Mapping[str, float],
        free: set[str],
        given: Mapping[str, float] | None = None,
    ) -> list[dict[str, float]]:
        """Starting values of the effect parameters: typical sizes, then random draws.

        A time with `Param.start_scan_s` (table_contact's release) is profiled first
        (`_profile_starts`), unless ``given`` (the caller's start) holds it: the first start takes
        the profile's best time and the values fitted there of the other free parameters,
        nuisances included (a second start the best early in the flick, when it profiles better)."""
        end = self.data.force.record_end_s
        typical: dict[str, float] = {}
        for e in effects:
            typical.update(EFFECTS[e].typical_values(float(end)))
        typical = {k: v for k, v in typical.items() if k not in fixed}
        first = dict(typical)
        profiled: list[dict[str, float]] = []
        for name in list(typical):
            if name in (given or {}):
                typical[name] = float(given[name])
            elif LAYOUT.params[LAYOUT.index[name]].start_scan_s is not None:
                first, *profiled = self._profile_starts(name, free, first, fixed)
                typical[name] = first[name]
        # the caller's values hold in every start (the first one gets them in `fit`)
        out = [
            first,
            *({**p, **{k: float(v) for k, v in (given or {}).items() if k not in fixed}} for p in profiled),
        ]
        rng = np.random.default_rng(20240531)
        for _ in range(max(starts, 1) - 1):
            draw = {}
            for name, t in typical.items():
                i = LAYOUT.index[name]
                span = 2 * abs(t - LAYOUT.default[i]) + LAYOUT.scale[i]
                lo, hi = max(LAYOUT.lower[i], t - span), min(LAYOUT.upper[i], t + span)
                draw[name] = float(rng.uniform(lo, hi))
            out.append(draw)
        return out

    def _profile_starts(
        self, name: str, free: set[str], values: dict[str, float], fixed: Mapping[str, float]
    ) -> list[dict[str, float]]:
        """The starts of a fit with a time parameter with `Param.start_scan_s` (table_contact's
        release): its profile (`planner.fit.profile`) over that span after the flick end, within the
        fit window, `SCAN_POINTS` times; the time and the other free parameters at the grid point of
        least cost.  With `Param.start_scan_whole_flick` the profile also covers `EARLY_SCAN_POINTS`
        times from the flick's start to the span, and when one of those is the least cost, its start
        comes second: the profile is an equation error, whose least cost need not be the fit's
        (a release early in the flick can profile better and fit worse than one near its end)."""
        i_th = LAYOUT.index[name]
        before, after = LAYOUT.params[i_th].start_scan_s
        lo_t, hi_t = self._window_bounds.get(name, (-np.inf, np.inf))
        t_end = self.data.force.record_end_s
        grid = np.linspace(max(lo_t, t_end + before), min(hi_t, t_end + after), SCAN_POINTS)
        first = max(lo_t, self._flick_start_s())
        if LAYOUT.params[i_th].start_scan_whole_flick and first < grid[0]:
            early = np.linspace(first, grid[0], EARLY_SCAN_POINTS, endpoint=False)
            grid = np.concatenate([early, grid])
        z0, lo, hi = self._z_bounds(free - set(fixed), {**values, **fixed})
        if self._base_run is not None:
            nu = self.z_layout["nuisances"]
            keep = [
                k
                for k in range(nu.start, nu.stop)
                if self.z_layout.labels()[k] not in values
                and self.z_layout.labels()[k] not in SHAPE_NUISANCES
            ]
            z0[keep] = np.clip(self._base_run.z[keep], lo[keep], hi[keep])
        i = self.z_layout.index(name)
        zs = np.tile(z0[:, None], (1, grid.size))
        zs[i, :] = grid / self._z_scale[i]
        # the record's stretch stays at its start: the equation error of a sample interval is too
        # short a look at the pulse's width (the local NLP frees it with the whole flight)
        held = {i} | {k for k, n in enumerate(self.z_layout.labels()) if n in SHAPE_NUISANCES}
        other = np.array([k for k in np.flatnonzero(hi > lo) if k not in held], int)
        inputs = self._inputs_for(lo, hi)
        cost, zbest = profile_grid(
            lambda zg, jac: self._gap_batch(zg, float(grid[-1]), inputs, jac), zs, other, lo, hi
        )
        labels = self.z_layout.labels()
        n_early = grid.size - SCAN_POINTS

        def at(g: int) -> dict[str, float]:
            out = dict(values)
            for k in [i, *other]:
                out[labels[k]] = float(zbest[k, g] * self._z_scale[k])
            return out

        def least(part: np.ndarray) -> int | None:
            return int(np.nanargmin(part)) if np.any(np.isfinite(part)) else None

        g_span = least(cost[n_early:])
        g_early = least(cost[:n_early]) if n_early else None
        starts = [at(n_early + (g_span or 0))]
        if g_early is not None and (g_span is None or cost[g_early] < cost[n_early + g_span]):
            starts.append(at(g_early))
        return starts

    def _flick_start_s(self) -> float:
        """The flick's start: the force record's first sample (a zero one, just before the force
        rises), or the start of the experiment's pulse."""
        force = self.data.force
        return float(force.record_t_s[0]) if force.has_record else float(force.pulse_start_s)

    def _gap_batch(
        self, zs: np.ndarray, until_s: float, inputs: _InputFunctions, jacobian: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The weighted rate gaps of the NLP at the measured nodes, (m, G), and (with ``jacobian``,
        else None) their Jacobians to ``z``, (G, m, nz), for the ``G`` columns of ``zs`` (in maps of
        `SCAN_POINTS` columns, the last one padded): the intervals from the force record's start to
        ``until_s`` (`_gap_function`), the model inputs from ``inputs``."""
        key = (until_s, inputs.reach_s, jacobian)
        if key not in self._gaps:
            self._gaps[key] = self._gap_function(until_s, inputs, jacobian).map(SCAN_POINTS, "serial")
        g = zs.shape[1]
        pad = -g % SCAN_POINTS
        zp = np.concatenate([zs, np.repeat(zs[:, -1:], pad, axis=1)], axis=1) if pad else zs
        rs, jacs = [], []
        for c in range(0, zp.shape[1], SCAN_POINTS):
            out = self._gaps[key](*self._split(zp[:, c : c + SCAN_POINTS]))
            if not jacobian:
                rs.append(np.asarray(out))
                continue
            r = np.asarray(out[0])
            rs.append(r)
            jacs.append(np.asarray(out[1]).reshape(r.shape[0], SCAN_POINTS, -1).transpose(1, 0, 2))
        r = np.concatenate(rs, axis=1)[:, :g]
        return (r, np.concatenate(jacs, axis=0)[:g]) if jacobian else (r, None)

    def _gap_function(self, until_s: float, inputs: _InputFunctions, jacobian: bool = True) -> ca.Function:
        """``(z_effects, z_nuisances) -> (weighted rate gaps, their Jacobian to z)`` with every node at
        the measured state (`_initial_nodes`): the equation error that `_profile_starts` profiles
        (without ``jacobian``: the gaps alone, from the compiled interval without derivatives).
        A gap's weight is the noise of the two measured rates it joins (zero at a saturated sample).

        Only the intervals from a sample before the force record to ``until_s`` (and a sample
        more) enter: each gap is one interval's integration from measured data, so a switch time
        on the profile's grid moves only those gaps; the rest would cost the profile its time.
        The model inputs are ``inputs``'s (`_InputFunctions`)."""
        d, m = self.data, self.model
        nr, nz, nsub = self._n_rot, self.z_layout.size, self._nsub
        zth = ca.MX.sym("ztheta", self.z_layout.shape("effects")[0])
        znu = ca.MX.sym("znu", self.z_layout.shape("nuisances")[0])
        z = ca.vertcat(zth, znu)
        z_ref = self._z_bounds(set(), {}).start
        tn = d.node_time_s
        n_all = self._n_int
        dt = float(np.median(np.diff(tn)))
        t_lo = float(self.data.force.record_t_s[0]) if self.data.force.has_record else tn[0]
        k0 = int(np.clip(np.searchsorted(tn, t_lo - 2 * dt) - 1, 0, n_all - 1))
        k1 = int(np.clip(np.searchsorted(tn, until_s + 2 * dt), k0 + 1, n_all))
        n_int = k1 - k0
        nodes_all = self._initial_nodes(z_ref).reshape(nr, n_all, order="F")
        x_all = ca.DM(
            np.vstack([np.column_stack([self.x0[:nr], nodes_all]), np.zeros((m.nx - nr, n_all + 1))])
        )[:, k0 : k1 + 1]
        nodes = nodes_all[:, k0:k1]
        d_end = None
        if self._interval_end is not None and not jacobian:
            theta_used, forces, t0_row, h_row = inputs.inputs(zth, znu)
            u_w = ca.vertcat(forces, t0_row, h_row)[:, k0 * nsub : k1 * nsub]
            end_w = self._interval_end.map("intervals", "serial", n_int, [2], [])
            x_end = end_w(x_all[:, :-1], u_w, theta_used)
        elif self._interval_jac is not None:
            u_all, theta_used, ju_t, jth_t = inputs.interval_inputs(zth, znu)
            nu_rows = u_all.size1()
            u_w = u_all[:, k0 * nsub : k1 * nsub]
            ju_w = ju_t[:, k0 * nsub * nu_rows : k1 * nsub * nu_rows]
            jac_w = self._interval_jac.map("intervals", "serial", n_int, [2, 4], [])
            x_end, _, gz_t = jac_w(x_all[:, :-1], u_w, theta_used, ju_w, jth_t)
            d_end = -gz_t[:nz, :].T
        else:
            theta_used, forces, t0_row, h_row = inputs.inputs(zth, znu)
            x_end = self._shoot_all(
                ca.DM(
                    np.vstack([np.column_stack([self.x0[:nr], nodes_all]), np.zeros((m.nx - nr, n_all + 1))])
                )[:, :-1],
                forces[0, :],
                forces[1, :],
                forces[2, :],
                t0_row,
                h_row,
                theta_used,
            )[:nr, k0:k1]
            d_end = ca.jacobian(ca.vec(x_end), z) if jacobian else None
        sigma = np.full((n_all + 1, 3), np.inf)  # a saturated sample in the window carries no weight
        sigma[: int(d.residual_nodes[0])] = np.radians(d.noise_dps)  # the rest state, the lead at rest
        sigma[d.residual_nodes] = d.sigma_rps
        weight = (1.0 / np.sqrt(sigma[:-1] ** 2 + sigma[1:] ** 2))[k0:k1]  # (n_int, 3)
        rates = np.arange(nr)[m.layout.rates]
        rows = (np.arange(n_int)[:, None] * nr + rates[None, :]).ravel()
        w = ca.DM(weight.ravel())
        gaps = ca.vec(ca.DM(nodes) - x_end)
        if d_end is None:
            names = ["z_effects", "z_nuisances"]
            return ca.Function("fit_gap_values", [zth, znu], [w * gaps[rows]], names, ["r"])
        return ca.Function(
            "fit_gaps",
            [zth, znu],
            [w * gaps[rows], -w * d_end[rows, :]],
            ["z_effects", "z_nuisances"],
            ["r", "J"],
        )

    # ------------------------------------------------------------------ solving
    def _solve(
        self, nodes0: np.ndarray, z0: np.ndarray, lo: np.ndarray, hi: np.ndarray, cost_ref: float
    ) -> _Solve:
        """IPOPT from ``nodes0`` and ``z0``; free parameters are those with ``hi > lo``."""
        free = np.flatnonzero(hi > lo)
        nlp = self._solver_for(len(free), self._inputs_for(lo, hi))
        select = np.zeros((len(z0), len(free)))
        select[free, np.arange(len(free))] = 1.0
        z_fixed = z0.copy()
        z_fixed[free] = 0.0
        scale = 1.0 / max(cost_ref, self.data.n_samples * 3.0)
        p = nlp.params.pack(objective_scale=scale, z_fixed=z_fixed, select=select)
        lbx = nlp.variables.pack(nodes=np.full(self._n_x, -np.inf), free=lo[free])
        ubx = nlp.variables.pack(nodes=np.full(self._n_x, np.inf), free=hi[free])
        x0 = nlp.variables.pack(nodes=nodes0, free=np.clip(z0[free], lo[free], hi[free]))
        t = time.perf_counter()
        sol = nlp.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        stats = nlp.solver.stats()
        x = nlp.variables.unpack(np.asarray(sol["x"]).ravel())
        z = z_fixed.copy()
        z[free] = x["free"]
        return _Solve(
            nodes=x["nodes"],
            z=z,
            cost=2.0 * float(sol["f"]) / scale,
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", -1)),
            time_s=time.perf_counter() - t,
        )

    def report_progress(self, progress: Callable[[str], None] | None, starts: int) -> None:
        """Send the size of the work (samples, intervals, substeps, starts) and then a line per
        IPOPT solve to ``progress`` (None: silent)."""
        self.progress = progress
        if progress is not None:
            t = self.data.time_s
            progress(
                f"fit: {self.data.n_samples} samples from {t[0]:.3f} to {t[-1]:.3f} s: "
                f"{self._n_int} intervals x {self._nsub} RK4 substeps x {starts} start(s)"
            )

    def fit(
        self,
        effects: Sequence[str] | str = (),
        starts: int = 1,
        fixed: Mapping[str, float] | None = None,
        strict: bool = True,
        *,
        choose_forms: bool = True,
        start: Mapping[str, float] | None = None,
        simplest: FitResult | None = None,
    ) -> FitResult:
        """Fit the base model's nuisances plus the parameters of ``effects``.

        ``starts`` > 1 adds random starting values of the effect parameters and
        keeps the best converged fit; ``fixed`` holds named parameters (LAYOUT
        or nuisance names) at given values.  A fit whose best start did not
        converge raises `SolverError` when ``strict``, else it is returned with
        its IPOPT status and a warning (its rates and cost are those of its
        parameters, integrated in one piece, so they are consistent).
        An effect with several forms (`Effect.forms`) is fitted in the form the data
        support (`planner.fit.forms`; ``choose_forms=False``: every parameter free);
        ``start`` overrides the first start's values of named effect parameters; ``simplest``: the
        fit of these effects in their simplest forms, already made, from which the forms are chosen
        (`planner.fit.forms.fit_forms`; ignored without ``choose_forms``).
        """
        effects = parse_effects(effects if isinstance(effects, str) else list(effects), self.model.name)
        refuse_inputs(effects)
        refuse_other_setting(effects)
        fixed = dict(fixed or {})
        for k in fixed:
            if k not in LAYOUT.index and k not in self.nu_names:
                raise InputError(f"unknown parameter {k!r} to hold fixed")
        if choose_forms:
            from kickflip.planner.fit.forms import fit_forms, forms_of

            if forms_of(effects, fixed):
                return fit_forms(self, effects, starts, fixed, strict, start, simplest)
        if self._base is None and (effects or fixed):
            self.base(strict)
        check_fit_work(str(getattr(self.rec, "source", "")), self._n_int, self._nsub, starts)
        t_all = time.perf_counter()
        names = effect_param_names(effects)
        # the flick end is held at its falling-edge estimate unless asked (freed, it trades off
        # against the rebound torque on the synthetic benchmark: worse coverage, see the report),
        # or unless an effect rings from it (`forms.rings_from_flick_end`)
        from kickflip.planner.fit.forms import rings_from_flick_end

        asked = self._fit_end and any(EFFECTS[e].onset_at_flick_end for e in effects)
        fit_end = asked or rings_from_flick_end(effects, fixed)
        nuisances = [n for n in self.nu_names if n != "force.end_s" or fit_end]
        free = (set(names) | set(nuisances)) - set(fixed)
        starts_list = self._effect_starts(effects, starts, fixed, free, start) if effects else [{}]
        starts_list[0] = {
            **starts_list[0],
            **{k: float(v) for k, v in (start or {}).items() if k not in fixed},
        }
        runs = []
        for i, v in enumerate(starts_list):
            runs.append(self._run(free, {**v, **fixed}, fixed))
            if self.progress is not None:
                self.progress(
                    f"fit: {', '.join(effects) or 'base model'}: start {i + 1}/{len(starts_list)}: "
                    f"{runs[-1].status}, {runs[-1].iterations} iterations"
                )
        usable = any(np.isfinite(r.cost) for r in runs)
        if effects and not any(r.status in _OK_STATUS for r in runs) and (strict or not usable):
            # no start converged: two more random starts before giving up (a fit that need not be
            # proven optimal, ``strict=False``, takes them only when no start has a usable cost:
            # a diagnosis's candidate fits, whose scores need a consistent cost, not a proof)
            extra = self._effect_starts(effects, len(starts_list) + RETRY_STARTS, fixed, free)[
                len(starts_list) :
            ]
            for v in extra:
                runs.append(self._run(free, {**v, **fixed}, fixed))
                if self.progress is not None:
                    self.progress(
                        f"fit: {', '.join(effects)}: no start converged; retry "
                        f"{len(runs) - len(starts_list)}/{len(extra)}: {runs[-1].status}, "
                        f"{runs[-1].iterations} iterations"
                    )
                if runs[-1].status in _OK_STATUS:
                    break
        base_cost = self._base.cost if self._base is not None else np.inf
        best = _best(runs)
        if effects and best.cost > base_cost * (1 + 1e-9):
            # nested models: the base fit (effect switched off) is feasible and no worse, so start
            # from it too when the typical/random starts ended in a worse local minimum
            neutral = {n: LAYOUT.default[LAYOUT.index[n]] for n in names if n not in fixed}
            runs.append(self._run(free, {**neutral, **fixed}, fixed))
            best = _best(runs)
        notes: list[str] = []
        # values held at their neutral values (a simpler form of an effect) keep the base solution valid
        held_off = [
            k for k, v in fixed.items() if k not in LAYOUT.index or v != LAYOUT.default[LAYOUT.index[k]]
        ]
        if effects and best.cost > base_cost * (1 + 1e-9) and not held_off and self._base_run is not None:
            # no start improved on the base model: report the base solution (effects at neutral)
            _, lo, hi = self._z_bounds(free, {})
            best = replace(
                self._base_run, cost=base_cost, status=best.status, iterations=best.iterations, lo=lo, hi=hi
            )
            notes.append(f"no start improved on the base model; {', '.join(effects)} left at neutral values")
        if best.status not in _OK_STATUS:
            if strict or not np.isfinite(best.cost):
                raise SolverError(
                    f"the fit of {', '.join(effects) or 'the base model'} did not converge "
                    f"(IPOPT status {', '.join(sorted({r.status for r in runs}))}); try "
                    f"{more_starts_hint(starts)}fewer effects, or check the recording's fit window and "
                    "force column"
                )
            notes.append(
                f"IPOPT stopped with {best.status}: the fit is not proven optimal"
                + (f" (try {more_starts_hint(starts).rstrip(', ')})" if more_starts_hint(starts) else "")
            )
        elapsed = time.perf_counter() - t_all
        result = self._result(effects, best, solve_time_s=elapsed, fixed=fixed, starts=len(runs), notes=notes)
        if not effects and not fixed and self._base is None:
            self._base, self._base_run = result, best
        return result

    def _run(self, free: set[str], values: dict[str, float], fixed: Mapping[str, float]) -> Run:
        """One IPOPT solve from the given parameter values, warm-started from the base fit."""
        z0, lo, hi = self._z_bounds(free, values)
        if self._base_run is not None:
            # warm start: the base fit's nodes and nuisances, effect parameters at their start values
            zb = self._base_run.z
            nu = self.z_layout["nuisances"]
            labels = self.z_layout.labels()
            keep = [
                k
                for k in range(nu.start, nu.stop)
                if labels[k] not in values and labels[k] not in SHAPE_NUISANCES
            ]
            z0[keep] = np.clip(zb[keep], lo[keep], hi[keep])
            for n in fixed:
                if n in self.nu_names:
                    i = self.z_layout.index(n)
                    z0[i] = fixed[n] / self._z_scale[i]
        nodes0 = self._base_start(z0)
        inputs = self._inputs_for(lo, hi)
        if self._base is not None:
            cost_ref = self._base.cost
        else:
            resid = np.asarray(inputs.residual(*self._split(z0))).ravel()
            cost_ref = float(resid @ resid)
        sol = self._solve(nodes0, z0, lo, hi, cost_ref)
        resid = np.asarray(inputs.residual(*self._split(sol.z))).ravel()
        cost = float(resid @ resid)
        return Run(
            sol.nodes, sol.z, cost if np.isfinite(cost) else np.inf, sol.status, sol.iterations, lo, hi
        )

    def base(self, strict: bool = True) -> FitResult:
        """The base model with its nuisances only (fitted once per session)."""
        if self._base is None:
            self.fit((), strict=strict)
        assert self._base is not None
        return self._base

    # ------------------------------------------------------------------ results
    def _result(
        self,
        effects: Sequence[str],
        run: Run,
        *,
        solve_time_s: float,
        fixed: Mapping[str, float],
        starts: int,
        notes: Sequence[str],
    ) -> FitResult:
        """The `FitResult` of the best run ``run`` of a fit of ``effects`` (``starts`` runs in
        ``solve_time_s`` seconds, ``fixed`` parameters held, ``notes`` for its warnings)."""
        d = self.data
        z, lo, hi = run.z, run.lo, run.hi
        inputs = self._inputs_for(lo, hi)
        rates, nodes = inputs.simulate(*self._split(z))
        fitted = np.degrees(np.asarray(rates).T)
        resid = ((np.asarray(rates).T - d.measured_rps) / d.sigma_rps).ravel()
        jac = self._shooting_jacobian(z, np.asarray(nodes), inputs)
        ssr = float(resid @ resid)
        all_names = list(self.z_layout.labels())
        scales = self._z_scale
        free_idx = [i for i in range(len(z)) if hi[i] > lo[i]]
        free_names = tuple(all_names[i] for i in free_idx)
        # the flick end, when held, is only known within its sample interval (uniform: the
        # interval / sqrt(12)): a consider parameter of the covariance
        consider = [i for i, n in enumerate(all_names) if n == "force.end_s" and i not in free_idx]
        span = self.data.force.end_interval_s
        sig_c = [] if span is None else [(span[1] - span[0]) / np.sqrt(12.0) / scales[i] for i in consider]
        cov = gauss_newton_covariance(
            jac[:, free_idx], free_names, ssr, len(resid), jac[:, consider], np.asarray(sig_c)
        )
        se_nat = {n: float(s * scales[i]) for n, s, i in zip(free_names, cov.stderr, free_idx, strict=True)}
        report = list(effect_param_names(effects)) + list(self.nu_names)
        values = z * scales
        params = {n: float(values[all_names.index(n)]) for n in report}
        stderr = {n: se_nat.get(n, 0.0) for n in report}
        at_bound = []
        for i in free_idx:
            span = hi[i] - lo[i]
            if min(z[i] - lo[i], hi[i] - z[i]) <= 1e-5 * span:
                at_bound.append(all_names[i])
        warnings = list(notes) + list(cov.warnings)
        for n in at_bound:
            k = all_names.index(n)
            side = "lower" if z[k] - lo[k] < hi[k] - z[k] else "upper"
            warnings.append(f"{n} ended at its {side} bound ({values[k]:.6g})")
        meas = np.degrees(d.measured_rps)
        res = fitted - meas
        base = self._base
        base_dps = fitted if base is None else base.fitted_dps
        base_rms = float(np.sqrt(np.mean((base_dps - meas) ** 2)))
        named = self.z_layout.unpack(values)
        theta = self._theta_full(named["effects"])
        nu_values = dict(zip(self.nu_names, (float(v) for v in named["nuisances"]), strict=True))
        theta[_FLICK_END] = self.data.force.flick_end(nu_values, float(registry().input_delay_s(theta)))
        n_res = len(resid)
        return FitResult(
            flick_start_s=float(self.events.flick_start_s),
            effects=tuple(effects),
            model=self.model.name,
            params=params,
            stderr=stderr,
            correlation=cov.correlation,
            correlation_names=free_names,
            at_bound=tuple(at_bound),
            warnings=tuple(warnings),
            rms_dps=float(np.sqrt(np.mean(res**2))),
            rms_per_axis_dps=tuple(float(v) for v in np.sqrt(np.mean(res**2, axis=0))),
            baseline_rms_dps=base_rms,
            peak_roll_dps=float(np.max(np.abs(meas[:, 0]))),
            noise_dps=tuple(float(v) for v in d.noise_dps),
            n_samples=d.n_samples,
            n_params=len(free_names),
            cost=ssr,
            chi2=ssr / max(n_res - len(free_names), 1),
            status=run.status,
            iterations=run.iterations,
            solve_time_s=solve_time_s,
            time_s=d.time_s.copy(),
            measured_dps=meas,
            fitted_dps=fitted,
            base_dps=base_dps,
            sigma_dps=np.degrees(d.sigma_rps),
            fixed=tuple(n for n in report if n not in free_names),
            stderr_scale=cov.stderr_scale,
            starts=starts,
            source=str(getattr(self.rec, "source", "")),
            theta=theta,
            forms={e: EFFECTS[e].describe_form(params) for e in effects if EFFECTS[e].forms},
            information=jac[:, free_idx].T @ jac[:, free_idx],
        )


def _rebuilt_session(rec, exp, rest, events, options: dict, base) -> FitSession:
    """`FitSession.__reduce__`'s counterpart."""
    session = FitSession(rec, exp, rest=rest, events=events, **options)
    if base is not None:
        session._base, session._base_run = base
    return session


def fit_recording(
    rec,
    exp: Experiment,
    effects: Sequence[str] = (),
    model: str = "rigid",
    rest=None,
    events=None,
    starts: int = 1,
    fixed: Mapping[str, float] | None = None,
    strict: bool = True,
    progress: Callable[[str], None] | None = None,
) -> FitResult:
    """Fit ``effects`` (plus the base model's force nuisances) to one recording (`FitSession.fit`);
    ``progress`` gets the size of the work first, then a line per IPOPT solve."""
    effects = parse_effects(effects if isinstance(effects, str) else list(effects), model)
    refuse_inputs(effects)
    session = FitSession(rec, exp, model, rest, events)
    session.report_progress(progress, starts)
    return session.fit(effects, starts, fixed, strict)

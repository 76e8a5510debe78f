"""The flick that best separates two explanations of a recording (``kickflip design``).

For a pair of effects (a, b) that one recording cannot tell apart (`planner.diagnosis`:
``not_identifiable``), `design_pair` fits the recording twice (the diagnosis's causes plus a, and
plus b: models A and B, `planner.fit.FitSession`), and looks for the flick ``z`` within the
experiment's ``[plan]`` bounds (force, point, direction cone, duration; `planner.plan.problem`)
whose predicted gyro traces under A and B differ most in units of the recording's noise, after
both models' parameters are refitted to bring the predictions together (`planner.design.functions`:
``S_refit``, a linearised min-max).  The NLP (IPOPT, L-BFGS Hessian):

    maximise  s   subject to   s <= ln(1 + S_refit(a true)),  s <= ln(1 + S_refit(b true)),
                               |rate| <= 0.9 gyro range (both models, every knot),
                               the direction within the cone,

from the best of a screen of random flicks (the objective is not convex: a multi-start).  At
the chosen flick and at the recording's own flick the separations are then computed again with
the refit iterated to convergence (Gauss-Newton on the nonlinear model, the first recording's
information as the prior of the shared effect parameters): those are the reported numbers
(`PairDesign`).  The new recording is assumed to last as long after its flick as this one did.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from kickflip.dynamics.compiled import cached_compile_all
from kickflip.dynamics.effects import EFFECTS, LAYOUT, registry_cache
from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.simulate import initial_state
from kickflip.planner.design.functions import (
    DesignStructure,
    design_steps,
    refit_prior,
    residual_function,
    separation_function,
)
from kickflip.planner.plan.functions import use_compiled
from kickflip.planner.plan.problem import (
    DURATION_RANGE_S,
    VARY_GROUPS,
    direction_from_tilt,
    tilt_from_direction,
)
from kickflip.planner.plan.variables import FLICK_VARIABLES, PLAN, SCOOP_VARIABLES, VAR_SCALE, plan_values

#: the predicted rates must stay below this share of the gyro's full scale (a clipped gyro
#: records nothing of the difference)
RANGE_SHARE = 0.9
#: random flicks screened, and local solves from the best of them
SCREEN_STARTS = 48
LOCAL_STARTS = 3
#: Gauss-Newton iterations of the nonlinear refit
REFIT_ITERATIONS = 12
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-6,
    "ipopt.acceptable_tol": 1e-4,
    "ipopt.max_iter": 60,
    "ipopt.hessian_approximation": "limited-memory",
}
_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class DesignFlick:
    """A flick as a user performs it: a rectangular pulse of ``force_N`` for ``duration_s`` at the
    body point ``point_m`` along the world direction ``direction`` (the planner's flick)."""

    force_N: float
    point_m: tuple[float, float, float]
    direction: tuple[float, float, float]
    duration_s: float

    def to_json(self) -> dict:
        return {
            "force_N": self.force_N,
            "point_m": list(self.point_m),
            "direction": list(self.direction),
            "duration_s": self.duration_s,
            "impulse_Ns": self.force_N * self.duration_s,
        }


@dataclass(frozen=True)
class Separation:
    """How far apart the two explanations' predictions of one flick are, chi-square over the new
    recording's samples (`planner.design.functions`): ``refit`` with both models' parameters
    refitted to bring the predictions together (nonlinear, iterated), ``linearised`` the NLP's
    one-step value, each as (a the true model, b the true model); ``fixed`` with the parameters held
    at the first recording's fit.
    ``peak_rate_dps``: the largest predicted rate of either model."""

    refit: tuple[float, float]
    linearised: tuple[float, float]
    fixed: float
    n_samples: float
    peak_rate_dps: float

    @property
    def chi2(self) -> float:
        """The separation that holds whichever explanation is true: the smaller refitted one."""
        return float(min(self.refit))

    @property
    def sigma(self) -> float:
        """``sqrt(chi2)``: the distance of the two predictions in noise units."""
        return math.sqrt(max(self.chi2, 0.0))

    def to_json(self) -> dict:
        return {
            "chi2": self.chi2,
            "sigma": self.sigma,
            "rms_x_noise": math.sqrt(max(self.chi2, 0.0) / max(3.0 * self.n_samples, 1.0)),
            "refit_chi2": list(self.refit),
            "linearised_chi2": list(self.linearised),
            "fixed_chi2": self.fixed,
            "n_samples": self.n_samples,
            "peak_rate_dps": self.peak_rate_dps,
        }


@dataclass(frozen=True)
class PairDesign:
    """The designed flick for one confounded pair, its separation and the recording's own flick's."""

    effects: tuple[str, str]
    models: tuple[tuple[str, ...], tuple[str, ...]]
    designed: DesignFlick
    current: DesignFlick
    designed_separation: Separation
    current_separation: Separation
    fit_rms_dps: tuple[float, float]
    vary: tuple[str, ...]
    at_bound: tuple[str, ...]
    solver_status: str
    starts: int
    elapsed_s: float
    #: plot data: knot times from the flick start (s) and both models' rates (deg/s, K x 3) under
    #: the designed and under the current flick
    traces: dict = field(repr=False, default_factory=dict)

    @property
    def gain(self) -> float:
        """How many times the current flick's separation (chi-square) the design's is."""
        cur = self.current_separation.chi2
        return self.designed_separation.chi2 / cur if cur > 0 else float("inf")

    def to_json(self) -> dict:
        return {
            "effects": list(self.effects),
            "models": {e: list(m) for e, m in zip(self.effects, self.models, strict=True)},
            "designed": self.designed.to_json(),
            "current": self.current.to_json(),
            "separation": self.designed_separation.to_json(),
            "current_separation": self.current_separation.to_json(),
            "gain": self.gain if math.isfinite(self.gain) else None,
            "fit_rms_dps": list(self.fit_rms_dps),
            "vary": list(self.vary),
            "at_bound": list(self.at_bound),
            "solver_status": self.solver_status,
            "starts": self.starts,
            "elapsed_s": self.elapsed_s,
        }


# --------------------------------------------------------------------------- the problem
@dataclass(frozen=True)
class _Setup:
    """The numbers of one pair's design: structure, parameter vector, bounds and the current flick."""

    structure: DesignStructure
    p: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    free: tuple[str, ...]
    z_current: np.ndarray
    tan_cone: float
    limit_rps: float


def _information(fit, names: Sequence[str]) -> np.ndarray:
    """The fit's information about ``names`` (LAYOUT names), in `LAYOUT.scale` units: the inverse of
    their covariance block (the other free parameters, the force nuisances among them, profiled)."""
    cn = list(fit.correlation_names)
    idx = [cn.index(n) for n in names]
    se = np.array([fit.stderr.get(n, np.nan) for n in names], float)
    corr = np.asarray(fit.correlation, float)[np.ix_(idx, idx)]
    scale = np.array([LAYOUT.scale[LAYOUT.index[n]] for n in names])
    se_s = se / scale
    bad = ~np.isfinite(se_s) | (se_s <= 0)
    se_s[bad] = 1e6  # not identified by the first recording: no prior
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    cov = corr * np.outer(se_s, se_s)
    return np.linalg.pinv(cov, rcond=1e-12, hermitian=True)


def _refitted(fit, effects: Sequence[str]) -> list[str]:
    """The model's effect parameters the fit left free (those a second recording refits)."""
    free = set(fit.correlation_names)
    return [n for e in effects for n in EFFECTS[e].param_names if n in free]


def _select(names: Sequence[str], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Selection (LAYOUT x n, columns scaled) and information padding for ``names``, n columns."""
    sel = np.zeros((LAYOUT.size, n))
    for j, name in enumerate(names):
        i = LAYOUT.index[name]
        sel[i, j] = LAYOUT.scale[i]
    return sel, np.eye(n)


#: the `VARY_GROUPS` of the flick: what a design may change (the scoop is not a flick of the lab)
DESIGN_GROUPS = ("force", "point", "direction", "duration")
#: the plan vector's scoop entries (`planner.plan.variables.SCOOP_VARIABLES`) and the model
#: parameters they set: a design has no scoop (its force zero, the rest at the neutral values)
_SCOOP_PARAMS = {
    "scoop_N": "scoop.force_N",
    "scoop_x_m": "scoop.point_x_m",
    "scoop_start_s": "scoop.start_s",
    "scoop_duration_s": "scoop.duration_s",
}


def flick_vector(**flick: float) -> np.ndarray:
    """The plan vector (`PLAN`) of a flick (`FLICK_VARIABLES` by name) without a scoop."""
    scoop = {
        n: float(LAYOUT.default[LAYOUT.index[_SCOOP_PARAMS[n]]]) if n in _SCOOP_PARAMS else 0.0
        for n in SCOOP_VARIABLES
    }
    return PLAN.pack(**flick, **scoop)


def current_flick(session, exp: Experiment) -> tuple[np.ndarray, float]:
    """The recording's own flick as a plan vector (force: the record's impulse over the detected
    duration, times the base fit's force scale; else the pulse) and its start, s."""
    ev = session.events
    start, end = float(ev.flick_start_s), float(ev.flick_end_s)
    data = session.data
    dur = max(end - start, DURATION_RANGE_S[0])
    base = session.base(strict=False)
    if data.force.has_record:
        t, f = data.force.record_t_s, data.force.record_N
        impulse = float(np.trapezoid(f, t)) * float(base.params.get("force.scale", 1.0))
        force = impulse / dur
    else:
        force = float(base.params.get("pulse.force_N", exp.flick.force_N))
    tx, ty = tilt_from_direction(exp.flick.direction)
    z = flick_vector(
        force_N=force,
        point_x_m=exp.flick.point_m[0],
        point_y_m=exp.flick.point_m[1],
        tilt_x=tx,
        tilt_y=ty,
        duration_s=dur,
    )
    return z, start


def _setup(session, exp: Experiment, fit_a, fit_b, effects_a, effects_b, vary: Sequence[str]) -> _Setup:
    data = session.data
    z_cur, start = current_flick(session, exp)
    window = float(data.time_s[-1]) - (start + float(z_cur[PLAN.index("duration_s")]))
    window = max(window, 4 * data.period_s)
    pb = exp.plan
    tc = math.tan(math.radians(pb.cone_deg))
    lo = flick_vector(
        force_N=0.05 * pb.force_max_N,
        point_x_m=pb.x_range_m[0],
        point_y_m=pb.y_range_m[0],
        tilt_x=-tc,
        tilt_y=-tc,
        duration_s=DURATION_RANGE_S[0],
    )
    hi = flick_vector(
        force_N=pb.force_max_N,
        point_x_m=pb.x_range_m[1],
        point_y_m=pb.y_range_m[1],
        tilt_x=tc,
        tilt_y=tc,
        duration_s=DURATION_RANGE_S[1],
    )
    for g in vary:
        if g not in DESIGN_GROUPS:
            raise InputError(
                f"design: --vary {g!r} is not part of the flick; choose from {', '.join(DESIGN_GROUPS)}"
            )
    free = tuple(n for n in FLICK_VARIABLES if any(n in VARY_GROUPS[g] for g in vary))
    names_a, names_b = _refitted(fit_a, effects_a), _refitted(fit_b, effects_b)
    n = max(len(names_a), len(names_b), 1)
    sel_a, info_a = _select(names_a, n)
    sel_b, info_b = _select(names_b, n)
    if names_a:
        info_a[: len(names_a), : len(names_a)] = _information(fit_a, names_a)
    if names_b:
        info_b[: len(names_b), : len(names_b)] = _information(fit_b, names_b)
    i_dur = PLAN.index("duration_s")
    hi_dur = float(hi[i_dur]) if "duration_s" in free else float(z_cur[i_dur])
    ds = DesignStructure(session.model.name, design_steps(hi_dur, window), n)
    p = ds.params.pack(
        theta_a=fit_a.theta,
        theta_b=fit_b.theta,
        select_a=sel_a,
        select_b=sel_b,
        info_a=info_a,
        info_b=info_b,
        x0=np.asarray(initial_state(exp, session.model.name), float),
        start_s=start,
        window_s=window,
        noise_rps=np.radians(np.asarray(data.noise_dps, float)),
        timing_sigma_s=data.timing_sigma_s,
        period_s=data.period_s,
    )
    limit = math.radians(RANGE_SHARE * exp.sensor.gyro_range_dps)
    return _Setup(ds, p, lo, hi, free, z_cur, tc, limit)


# --------------------------------------------------------------------------- the NLP
@registry_cache(maxsize=16)
def _nlp_parts(ds: DesignStructure, free: tuple[str, ...], cone: bool):
    """The design NLP of a structure and free variables: (plain solver, functions to compile,
    lbg, ubg).  Variables: the free plan values over `VAR_SCALE`, then ``s``; parameters: the
    fixed plan values (PLAN), the structure's parameters, the range limit (rad/s) and the cone's
    1/tan^2."""
    sep = separation_function(ds)
    nf = len(free)
    x = ca.MX.sym("x", nf + 1)
    pz = ca.MX.sym("z_fixed", PLAN.size)
    pp = ds.params.symbol("p")
    lim = ca.MX.sym("limit_rps")
    cone_c = ca.MX.sym("cone_c")
    parts = [pz[i] for i in range(PLAN.size)]
    for j, name in enumerate(free):
        parts[PLAN.index(name)] = x[j] * float(VAR_SCALE[PLAN.index(name)])
    z = ca.vertcat(*parts)
    refit, _, ra, rb, _ = sep(z, pp)
    s = x[nf]
    g = [s - ca.log1p(ca.fmax(refit, 0)), ca.vec(ra) / lim, ca.vec(rb) / lim]
    k = ds.n_knots * 3
    lbg = [np.full(2, -np.inf), -np.ones(2 * k)]
    ubg = [np.zeros(2), np.ones(2 * k)]
    if cone:
        g.append((z[PLAN.index("tilt_x")] ** 2 + z[PLAN.index("tilt_y")] ** 2) * cone_c)
        lbg.append(np.array([-np.inf]))
        ubg.append(np.ones(1))
    p_all = ca.vertcat(pz, pp, lim, cone_c)
    nlp = {"x": x, "p": p_all, "f": -s, "g": ca.vertcat(*g)}
    plain = ca.nlpsol("design", "ipopt", nlp, IPOPT_OPTIONS)
    oracle = ca.Function("design_nlp", [x, p_all], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])
    fns = [oracle, plain.get_function("nlp_grad_f"), plain.get_function("nlp_jac_g")]
    return plain, fns, np.concatenate(lbg), np.concatenate(ubg)


def _solver(ds: DesignStructure, free: tuple[str, ...], cone: bool, compiled: bool) -> ca.Function:
    """IPOPT on the design NLP, on compiled functions (disk cache) when asked and compiling works."""
    plain, fns, _, _ = _nlp_parts(ds, free, cone)
    if not use_compiled(compiled):
        return plain
    out = cached_compile_all(fns, prefix=f"kickflip_design_{ds.model}")
    if out[0] is fns[0]:
        return plain
    return _compiled_solver(ds, free, cone, tuple(out))


@registry_cache(maxsize=16)
def _compiled_solver(ds, free, cone, out: tuple) -> ca.Function:
    opts = {
        **IPOPT_OPTIONS,
        "grad_f": out[1],
        "jac_g": out[2],
        "no_nlp_grad": True,
        "calc_lam_p": False,
        "calc_lam_x": False,
        "calc_f": False,
        "calc_g": False,
    }
    return ca.nlpsol("design", "ipopt", out[0], opts)


# --------------------------------------------------------------------------- evaluation
def _separations(su: _Setup, z: np.ndarray):
    """(linearised refit separations (2), fixed separation, rates_a, rates_b (3 x K), knot times)."""
    refit, fixed, ra, rb, t = separation_function(su.structure)(z, su.p)
    return (
        np.asarray(refit).ravel(),
        float(fixed),
        np.asarray(ra),
        np.asarray(rb),
        np.asarray(t).ravel(),
    )


def nonlinear_refit(su: _Setup, z: np.ndarray) -> tuple[tuple[float, float], tuple[np.ndarray, np.ndarray]]:
    """The separations with both models' parameters refitted by Gauss-Newton to convergence (a the
    truth, then b; priors of `planner.design.functions.refit_prior`): the least chi-square by which
    the two models' predictions of flick ``z`` can be brought together, and the refit's shifts
    (`DesignStructure.v_layout`) for each."""
    ds = su.structure
    fn = residual_function(ds)
    pv = ds.params.unpack(su.p)
    n = ds.v_layout.size
    out, shifts = [], []
    for truth in ("a", "b"):
        prior = np.asarray(ca.DM(refit_prior(ds, ca.DM(pv["info_a"]), ca.DM(pv["info_b"]), truth)))

        def cost(vv, prior=prior):
            r, j = (np.asarray(x) for x in fn(z, su.p, vv)[:2])
            r = r.ravel()
            with np.errstate(over="ignore", invalid="ignore"):  # a step too far: an infinite cost
                c = float(r @ r + vv @ prior @ vv)
            return (c if np.isfinite(c) else np.inf), r, j

        v = np.zeros(n)
        c, r, j = cost(v)
        for _ in range(REFIT_ITERATIONS):
            step = np.linalg.solve(j.T @ j + prior, -(j.T @ r + prior @ v))
            lam, improved = 1.0, False
            for _ in range(8):
                c_new, r_new, j_new = cost(v + lam * step)
                if c_new < c:
                    v, c, r, j, improved = v + lam * step, c_new, r_new, j_new, True
                    break
                lam *= 0.5
            if not improved or np.abs(lam * step).max() < 1e-8:
                break
        out.append(c)
        shifts.append(v)
    return (out[0], out[1]), (shifts[0], shifts[1])


def _separation(su: _Setup, z: np.ndarray) -> tuple[Separation, dict]:
    """The `Separation` of flick ``z`` and its plot data: the knot times from the flick start, both
    models' rates as fitted to the first recording (deg/s, K x 3) and after the refit that brings
    them closest (``a_refit_dps``, ``b_refit_dps``: the reported chi-square's)."""
    refit, fixed, ra, rb, t = _separations(su, z)
    nl, shifts = nonlinear_refit(su, z)
    period = float(su.structure.params.unpack(su.p)["period_s"])
    sep = Separation(
        refit=(float(nl[0]), float(nl[1])),
        linearised=(float(refit[0]), float(refit[1])),
        fixed=fixed,
        n_samples=float((t[-1] - t[0]) / period),
        peak_rate_dps=float(np.degrees(max(np.abs(ra).max(), np.abs(rb).max()))),
    )
    out = residual_function(su.structure)(z, su.p, shifts[int(np.argmin(nl))])
    trace = {
        "time_s": t - t[0],
        "a_dps": np.degrees(ra.T),
        "b_dps": np.degrees(rb.T),
        "a_refit_dps": np.degrees(np.asarray(out[3]).T),
        "b_refit_dps": np.degrees(np.asarray(out[4]).T),
        "flick_end_s": float(z[PLAN.index("duration_s")]),
    }
    return sep, trace


def _flick(z: np.ndarray) -> DesignFlick:
    v = plan_values(z)
    return DesignFlick(
        force_N=v["force_N"],
        point_m=(v["point_x_m"], v["point_y_m"], 0.0),
        direction=tuple(float(d) for d in direction_from_tilt(v["tilt_x"], v["tilt_y"])),
        duration_s=v["duration_s"],
    )


def _screen(su: _Setup, rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """``n`` random flicks within the bounds (direction in the cone), best first by the smaller
    linearised separation; flicks whose predicted rates leave the gyro's range go last."""
    fi = [PLAN.index(f) for f in su.free]
    cands = [su.z_current.copy()]
    for _ in range(n):
        z = su.z_current.copy()
        for i in fi:
            z[i] = rng.uniform(su.lo[i], su.hi[i])
        if "tilt_x" in su.free or "tilt_y" in su.free:
            ang, rad = rng.uniform(0, 2 * np.pi), su.tan_cone * math.sqrt(rng.uniform())
            z[PLAN.index("tilt_x")], z[PLAN.index("tilt_y")] = rad * math.cos(ang), rad * math.sin(ang)
        cands.append(z)
    fn = separation_function(su.structure).map(len(cands))
    refit, _, ra, rb, _ = fn(np.stack(cands, axis=1), np.tile(su.p[:, None], (1, len(cands))))
    refit = np.asarray(refit)
    k = su.structure.n_knots
    peak = np.maximum(
        np.abs(np.asarray(ra)).reshape(3, len(cands), k).max(axis=(0, 2)),
        np.abs(np.asarray(rb)).reshape(3, len(cands), k).max(axis=(0, 2)),
    )
    merit = np.where(peak <= su.limit_rps, np.min(refit, axis=0), -np.inf + 0 * peak)
    merit = np.where(np.isfinite(merit), merit, -1e300)
    order = np.argsort(-merit)
    return [cands[i] for i in order]


def _solve(su: _Setup, z0: np.ndarray, compiled: bool) -> tuple[np.ndarray, str]:
    cone = "tilt_x" in su.free or "tilt_y" in su.free
    solver = _solver(su.structure, su.free, cone, compiled)
    _, _, lbg, ubg = _nlp_parts(su.structure, su.free, cone)
    fi = [PLAN.index(f) for f in su.free]
    sc = VAR_SCALE[fi]
    refit = _separations(su, z0)[0]
    x0 = np.append(z0[fi] / sc, math.log1p(max(float(min(refit)), 0.0)))
    lbx = np.append(su.lo[fi] / sc, -np.inf)
    ubx = np.append(su.hi[fi] / sc, np.inf)
    p = np.concatenate([z0, su.p, [su.limit_rps, 1.0 / su.tan_cone**2 if su.tan_cone > 0 else 1.0]])
    sol = solver(x0=np.clip(x0, lbx, ubx), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    status = str(solver.stats().get("return_status", "unknown"))
    z = z0.copy()
    z[fi] = np.asarray(sol["x"]).ravel()[: len(fi)] * sc
    return np.clip(z, su.lo, su.hi), status


def _at_bound(su: _Setup, z: np.ndarray) -> tuple[str, ...]:
    out = []
    for name in su.free:
        i = PLAN.index(name)
        span = su.hi[i] - su.lo[i]
        if name.startswith("tilt"):
            continue
        if z[i] - su.lo[i] <= 1e-4 * span:
            out.append(f"{name} at its lower bound ({z[i]:.4g})")
        elif su.hi[i] - z[i] <= 1e-4 * span:
            out.append(f"{name} at its upper bound ({z[i]:.4g})")
    if "tilt_x" in su.free and math.hypot(z[PLAN.index("tilt_x")], z[PLAN.index("tilt_y")]) >= su.tan_cone * (
        1 - 1e-4
    ):
        out.append("direction on the cone")
    return tuple(out)


def design_pair(
    session,
    exp: Experiment,
    pair: tuple[str, str],
    causes: Sequence[str] = (),
    vary: Sequence[str] = DESIGN_GROUPS,
    starts: int = SCREEN_STARTS,
    local: int = LOCAL_STARTS,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    compiled: bool = False,
) -> PairDesign:
    """The flick that best separates effect ``pair[0]`` from ``pair[1]`` on the recording of
    ``session`` (a `planner.fit.FitSession`), each added to ``causes`` (module doc).

    ``vary``: the `planner.plan.problem.VARY_GROUPS` the design may change (the others keep the
    recording's flick); ``starts`` random flicks are screened and ``local`` IPOPT solves run from
    the best; ``compiled``: the NLP's functions compiled through the disk cache (the first use of
    a problem size compiles for minutes, later ones load the library); by default CasADi's
    virtual machine, as ``kickflip design`` and the design study run it.

    Raises `InputError` for an effect that is unknown or already a cause, `SolverError` when no
    local solve ends within the bounds."""
    say = progress or (lambda _m: None)
    t_all = time.perf_counter()
    a, b = pair
    for e in pair:
        if e not in EFFECTS:
            raise InputError(f"unknown effect {e!r}")
    if a == b or a in causes or b in causes:
        raise InputError(f"design: the pair {a} / {b} must be two effects that are not causes already")
    effects_a = tuple(c for c in causes) + (a,)
    effects_b = tuple(c for c in causes) + (b,)
    say(
        f"design: {a} / {b}: fitting the recording with {', '.join(effects_a)} "
        f"and with {', '.join(effects_b)}"
    )
    fit_a = session.fit(effects_a, strict=False)
    fit_b = session.fit(effects_b, strict=False)
    su = _setup(session, exp, fit_a, fit_b, effects_a, effects_b, tuple(vary))
    rng = np.random.default_rng(seed)
    say(f"design: {a} / {b}: screening {starts} random flicks, then {local} local solves (IPOPT)")
    screened = _screen(su, rng, starts)
    best, best_val, status = None, -np.inf, "not run"
    for z0 in screened[:local]:
        z, st = _solve(su, z0, compiled)
        refit, _, ra, rb, _ = _separations(su, z)
        feasible = max(np.abs(ra).max(), np.abs(rb).max()) <= su.limit_rps * (1 + 1e-3)
        val = float(min(refit)) if feasible else -np.inf
        say(f"design:   local solve: {st}, separation {val:.1f} (linearised chi-square)")
        if val > best_val:
            best, best_val, status = z, val, st
    if local == 0:  # the screen alone: its best flick within the gyro range
        best, status = screened[0], "screened only"
    if best is None:
        raise SolverError(
            f"design {a} / {b}: no local solve ended with the predicted rates within the gyro range"
        )
    designed, designed_trace = _separation(su, best)
    current, current_trace = _separation(su, su.z_current)
    traces = {"designed": designed_trace, "current": current_trace}
    return PairDesign(
        effects=(a, b),
        models=(effects_a, effects_b),
        designed=_flick(best),
        current=_flick(su.z_current),
        designed_separation=designed,
        current_separation=current,
        fit_rms_dps=(float(fit_a.rms_dps), float(fit_b.rms_dps)),
        vary=tuple(vary),
        at_bound=_at_bound(su, best),
        solver_status=status,
        starts=starts,
        elapsed_s=time.perf_counter() - t_all,
        traces=traces,
    )

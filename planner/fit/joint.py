"""Joint calibration: several recordings of one board in one NLP, board parameters shared.

A board is calibrated from several flicks.  Its parameters (the effects' torques, decays,
drag coefficients, inertia and sensor errors) are the same in every flick; what describes
one recording only stays that recording's own:

shared
    every fitted effect parameter, except those listed below;
per recording
    the force nuisances of each recording (`planner.fit.force`: the force record's scale,
    sub-sample shift and flick end, or the pulse magnitude), the effect parameters that are
    times on a recording's clock (`Param.within_fit_window`: the table release), and any
    effect parameter asked to vary from flick to flick (``per_recording``).  The initial
    state is each recording's rest state (its experiment's initial attitude, the rest bias
    removed by `planner.fit.data`), as in a single fit.

The NLP (`JointFitSession`) is composed from the recordings' own `FitSession` terms
(`FitSession.shooting_terms`, `FitSession.shooting_jacobian_terms`: the same shared model's
RK4 step, ``mapaccum`` over substeps and ``map`` over each recording's intervals): its
variables are every recording's nodes and one vector of free parameters (the shared ones,
then each recording's own), each recording's parameter vector ``z_r = z_fixed_r + S_r free``
(``S_r`` an NLP parameter, so one NLP serves every effect set of a size); the objective is the
sum of the recordings' weighted least squares, the constraints are their continuity gaps,
the Hessian is Gauss-Newton and the constraint Jacobian is block-diagonal in the nodes
(each recording's compiled interval Jacobian) with the parameter columns stacked.  The
recordings' windows have different lengths, sample rates and force records, so their terms are
concatenated, not one ``map`` over recordings.

The flick end (the rebound's onset) is fitted per recording: its sessions are built with
``FitSession(fit_flick_end=True)`` (the API's and the diagnosis's are).  A single fit holds it at
its falling-edge estimate, as a consider parameter, because freed it trades off against the
rebound torque; in a joint fit the shared rebound pins that trade-off, and held, the ends'
uncertainty kept the rebound's standard errors from falling with more recordings (the coverage
study of ``benchmarks/joint.py``).

Starts: each recording is first fitted alone with the same effects (`FitSession.fit`: its
multi-starts and scans); the joint fit starts from those fits, the shared parameters at their
inverse-variance weighted mean (the median when that does not converge).  The recordings' own
fits also give a check that they describe one board (`Consistency`).

Covariance: `gauss_newton_covariance` of the stacked residual Jacobian, with each recording's
own noise factor (``row_groups``: the sandwich with each recording's reduced chi-square), and
the flick ends held at their sample interval's middle as consider parameters.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from kickflip.dynamics.effects import EFFECTS, LAYOUT, effect_param_names, parse_effects
from kickflip.dynamics.errors import InputError, SolverError
from kickflip.dynamics.layout import VariableLayout
from kickflip.planner.fit.budget import check_fit_work, check_joint_work, substeps_per_interval
from kickflip.planner.fit.covariance import gauss_newton_covariance
from kickflip.planner.fit.data import prepare
from kickflip.planner.fit.forms import held_simplest
from kickflip.planner.fit.problem import _OK_STATUS, MAX_STEP_S, N_BASE, FitSession, Run, nlp_options
from kickflip.planner.fit.result import FitResult

#: p-value of the likelihood-ratio test below which the recordings are said to disagree
CONSISTENCY_P = 1e-3
#: each session's fits alone, by (effects, starts, fixed): the starts of the joint fits
_ALONE: weakref.WeakKeyDictionary[FitSession, dict] = weakref.WeakKeyDictionary()


def per_recording_names(extra: Sequence[str] = ()) -> frozenset[str]:
    """The effect parameters each recording of a joint fit has of its own: the times on a
    recording's clock (`Param.within_fit_window`), and ``extra`` (effect names, meaning all their
    parameters, or parameter names)."""
    names = {p.name for p in LAYOUT.params[N_BASE:] if p.within_fit_window}
    for item in extra:
        if item in EFFECTS:
            names.update(EFFECTS[item].param_names)
        elif item in LAYOUT.index and LAYOUT.index[item] >= N_BASE:
            names.add(item)
        else:
            raise InputError(
                f"per-recording parameter {item!r} is neither an effect nor an effect parameter "
                "(see kickflip fit --help)"
            )
    return frozenset(names)


def label(name: str, recording: int) -> str:
    """The name of recording ``recording``'s own parameter in a joint fit: ``name[i]`` (0-based,
    the position in ``recordings``)."""
    return f"{name}[{recording}]"


@dataclass(frozen=True)
class Consistency:
    """Do the recordings describe one board?  The likelihood ratio of the joint fit (shared
    parameters) against each recording fitted alone: ``statistic = (cost_joint - sum cost_alone)
    / phi`` (``phi`` the pooled reduced chi-square, at least 1) against chi-square with ``dof =
    (recordings - 1) x shared parameters``; ``p_value`` its upper tail."""

    statistic: float
    dof: int
    p_value: float
    phi: float

    @property
    def agree(self) -> bool:
        return self.p_value >= CONSISTENCY_P

    def to_json(self) -> dict:
        return {"statistic": self.statistic, "dof": self.dof, "p_value": self.p_value, "phi": self.phi}


@dataclass(frozen=True)
class JointFitResult:
    """One joint fit of a set of effects to several recordings of one board.

    ``params``/``stderr``: the shared parameters (``LAYOUT`` names) and their standard errors
    from the joint covariance; ``recordings``: one `FitResult` per recording at the joint
    solution (its ``params`` the shared values and its own nuisances and per-recording effect
    parameters, its ``stderr`` from the joint covariance, its ``warnings`` what that recording
    alone determines); ``correlation`` over ``correlation_names`` (the free shared parameters,
    then each recording's own as ``name[i]``).  ``cost`` is the summed weighted SSR, ``n_params``
    every free parameter (shared once, own per recording).
    """

    effects: tuple[str, ...]
    model: str
    shared: tuple[str, ...]
    per_recording: tuple[str, ...]
    params: dict[str, float]
    stderr: dict[str, float]
    correlation: np.ndarray
    correlation_names: tuple[str, ...]
    warnings: tuple[str, ...]
    recordings: tuple[FitResult, ...]
    cost: float
    n_params: int
    status: str
    iterations: int
    solve_time_s: float
    starts: int = 1
    consistency: Consistency | None = None
    #: each recording's noise factor in the covariance (its reduced chi-square's root, at least 1)
    stderr_scales: tuple[float, ...] = ()
    #: the shared parameters from each recording fitted alone (value, standard error), per recording
    alone: tuple[dict[str, tuple[float, float]], ...] = field(default=(), repr=False)

    # --------------------------------------------------------------- pooled over the recordings
    @property
    def sources(self) -> tuple[str, ...]:
        return tuple(r.source for r in self.recordings)

    @property
    def source(self) -> str:
        return " + ".join(self.sources)

    @property
    def n_samples(self) -> int:
        return sum(r.n_samples for r in self.recordings)

    @property
    def n_residuals(self) -> int:
        return 3 * self.n_samples

    @property
    def chi2(self) -> float:
        return self.cost / max(self.n_residuals - self.n_params, 1)

    def _stack(self, name: str) -> np.ndarray:
        return np.concatenate([np.asarray(getattr(r, name), float) for r in self.recordings])

    @property
    def measured_dps(self) -> np.ndarray:
        """Every recording's measured rates, stacked (sum of samples, 3), deg/s."""
        return self._stack("measured_dps")

    @property
    def fitted_dps(self) -> np.ndarray:
        return self._stack("fitted_dps")

    @property
    def base_dps(self) -> np.ndarray:
        return self._stack("base_dps")

    @property
    def sigma_dps(self) -> np.ndarray:
        return self._stack("sigma_dps")

    @property
    def time_s(self) -> np.ndarray:
        """The recordings' sample times, stacked (each on its own clock)."""
        return self._stack("time_s")

    @property
    def noise_dps(self) -> tuple[float, float, float]:
        """The rest noise per axis, root mean square over the recordings, deg/s."""
        n = np.array([r.noise_dps for r in self.recordings], float)
        return tuple(float(v) for v in np.sqrt(np.mean(n**2, axis=0)))  # type: ignore[return-value]

    @property
    def rms_dps(self) -> float:
        return float(np.sqrt(np.mean((self.fitted_dps - self.measured_dps) ** 2)))

    @property
    def baseline_rms_dps(self) -> float:
        return float(np.sqrt(np.mean((self.base_dps - self.measured_dps) ** 2)))

    @property
    def peak_roll_dps(self) -> float:
        return max(r.peak_roll_dps for r in self.recordings)

    @property
    def rms_relative_to_peak(self) -> float:
        return self.rms_dps / self.peak_roll_dps if self.peak_roll_dps > 0 else float("nan")

    @property
    def fixed(self) -> tuple[str, ...]:
        return tuple(n for n in self.recordings[0].fixed if n in LAYOUT.index) if self.recordings else ()

    def to_json(self) -> dict:
        """The ``kickflip fit`` JSON of several recordings (``docs/interfaces.md``): the single fit's
        keys for the shared parameters and pooled residuals, ``recordings`` (each one's fit JSON at
        the joint solution), ``shared``, ``per_recording``, ``consistency``, ``stderr_scales``,
        ``alone``."""
        return {
            "effects": list(self.effects),
            "model": self.model,
            "params": dict(self.params),
            "stderr": {k: (v if np.isfinite(v) else None) for k, v in self.stderr.items()},
            "rms_dps": self.rms_dps,
            "baseline_rms_dps": self.baseline_rms_dps,
            "peak_roll_dps": self.peak_roll_dps,
            "rms_relative_to_peak": self.rms_relative_to_peak,
            "noise_dps": list(self.noise_dps),
            "correlation": {
                "names": list(self.correlation_names),
                "matrix": np.where(np.isfinite(self.correlation), self.correlation, np.nan).tolist(),
            },
            "fixed": list(self.fixed),
            "warnings": list(self.warnings),
            "n_samples": self.n_samples,
            "n_params": self.n_params,
            "cost": self.cost,
            "chi2": self.chi2,
            "status": self.status,
            "iterations": self.iterations,
            "starts": self.starts,
            "solve_time_s": self.solve_time_s,
            "source": self.source,
            "shared": list(self.shared),
            "per_recording": list(self.per_recording),
            "stderr_scales": list(self.stderr_scales),
            "consistency": None if self.consistency is None else self.consistency.to_json(),
            "alone": [
                {k: {"value": v, "stderr": (s if np.isfinite(s) else None)} for k, (v, s) in a.items()}
                for a in self.alone
            ],
            "recordings": [r.to_json() for r in self.recordings],
        }


@dataclass(frozen=True)
class _JointNlp:
    solver: ca.Function
    variables: VariableLayout
    params: VariableLayout


def check_recordings(recs, exps, rests, events, starts: int = 1, max_step_s: float = MAX_STEP_S) -> None:
    """Refuse (`InputError`) a joint fit beyond the work budget before any NLP is built: each
    recording's window against the single fit's limits, then all together (`check_joint_work`)."""
    steps, sources = [], []
    for rec, exp, rest, ev in zip(recs, exps, rests, events, strict=True):
        d = prepare(rec, exp, rest, ev)
        n_int, nsub = len(d.node_time_s) - 1, substeps_per_interval(np.diff(d.node_time_s), max_step_s)
        source = str(getattr(rec, "source", ""))
        check_fit_work(source, n_int, nsub)
        steps.append(n_int * nsub)
        sources.append(source)
    check_joint_work(sources, steps, starts)


class JointFitSession:
    """The joint calibration NLP of several recordings (module docstring), built from their
    `FitSession`\\ s; one NLP per number of free parameters, solved for any set of effects.

    ``per_recording``: effects (all their parameters) or effect parameters each recording has of
    its own, besides the times on its clock (`per_recording_names`).
    """

    def __init__(self, sessions: Sequence[FitSession], per_recording: Sequence[str] = ()) -> None:
        self.sessions = tuple(sessions)
        if not self.sessions:
            raise InputError("a joint fit needs at least one recording")
        models = {s.model.name for s in self.sessions}
        if len(models) > 1:
            raise InputError(f"the recordings' fits use different models ({', '.join(sorted(models))})")
        self.model = self.sessions[0].model
        self._per_recording_given = tuple(per_recording)
        self.per_recording = per_recording_names(per_recording)
        check_joint_work(
            [str(getattr(s.rec, "source", "")) for s in self.sessions],
            [s._n_int * s._nsub for s in self.sessions],
        )
        self._ipopt = dict(self.sessions[0]._ipopt)
        self._solvers: dict[int, _JointNlp] = {}
        self._base: JointFitResult | None = None
        #: called with a line after every solve (None: quiet)
        self.progress: Callable[[str], None] | None = None

    def __reduce__(self):
        """Pickled as its recordings' sessions (each as what builds it, with its base fit)."""
        return (JointFitSession, (self.sessions, self._per_recording_given))

    @property
    def events(self) -> tuple:
        """Each recording's events (`sensing.events.Events`)."""
        return tuple(s.events for s in self.sessions)

    @property
    def sources(self) -> tuple[str, ...]:
        return tuple(str(getattr(s.rec, "source", "")) for s in self.sessions)

    def report_progress(self, progress: Callable[[str], None] | None, starts: int) -> None:
        """The size of each recording's work, then a line per solve, to ``progress``."""
        self.progress = progress
        for i, s in enumerate(self.sessions):
            s.report_progress(
                None if progress is None else _prefixed(progress, i, len(self.sessions)), starts
            )

    # ------------------------------------------------------------------ the NLP
    def _solver_for(self, n_free: int) -> _JointNlp:
        """The joint NLP with ``n_free`` free parameters (built once per size)."""
        if n_free in self._solvers:
            return self._solvers[n_free]
        ss = self.sessions
        variables = VariableLayout.of(*[(f"nodes{r}", s._n_x) for r, s in enumerate(ss)], ("free", n_free))
        pfields: list[tuple[str, object]] = [("objective_scale", ())]
        for r, s in enumerate(ss):
            nz = s.z_layout.size
            pfields += [(f"z_fixed{r}", nz), (f"select{r}", (nz, n_free))]
        params = VariableLayout.of(*pfields)
        zf = ca.MX.sym("zf", n_free)
        scale = ca.MX.sym("objective_scale")
        xs, zs, fixed, selects = [], [], [], []
        for r, s in enumerate(ss):
            xs.append(ca.MX.sym(f"X{r}", s._n_rot, s._n_int))
            fixed.append(ca.MX.sym(f"z_fixed{r}", s.z_layout.size))
            selects.append(ca.MX.sym(f"select{r}", s.z_layout.size, n_free))
            zs.append(fixed[-1] + selects[-1] @ zf)
        native = all(s.has_native_terms for s in ss)
        terms = [s.shooting_terms(x, z, native_gaps=native) for s, x, z in zip(ss, xs, zs, strict=True)]
        gaps = ca.vertcat(*[t[0] for t in terms])
        resid = ca.vertcat(*[t[1] for t in terms])
        w = variables.join(**{f"nodes{r}": ca.vec(x) for r, x in enumerate(xs)}, free=zf)
        p = params.join(
            objective_scale=scale,
            **{f"z_fixed{r}": v for r, v in enumerate(fixed)},
            **{f"select{r}": v for r, v in enumerate(selects)},
        )
        objective = scale * 0.5 * ca.sumsqr(resid)
        jr = None
        if native:
            parts = [s.residual_jacobian_terms(z, t[2]) for s, z, t in zip(ss, zs, terms, strict=True)]
            jr = ca.horzcat(
                ca.diagcat(*[jx for jx, _ in parts]),
                ca.vertcat(*[jz @ sel for (_, jz), sel in zip(parts, selects, strict=True)]),
            )
        opts = nlp_options(self._ipopt, resid, w, p, gaps, scale, jr=jr)
        if native:
            # the compiled gaps have no derivatives (`FitSession._solver_for`)
            opts.update(calc_lam_p=False, calc_lam_x=False, no_nlp_grad=True)
        if all(s.has_compiled_jacobian for s in ss):
            blocks = [
                s.shooting_jacobian_terms(x, z, t[2]) for s, x, z, t in zip(ss, xs, zs, terms, strict=True)
            ]
            jac = ca.horzcat(
                ca.diagcat(*[b[1] for b in blocks]),
                ca.vertcat(*[b[2] @ sel for b, sel in zip(blocks, selects, strict=True)]),
            )
            g_c = ca.vertcat(*[b[0] for b in blocks])
            opts["jac_g"] = ca.Function("joint_jac_g", [w, p], [g_c, jac], ["x", "p"], ["g", "jac_g_x"])
        solver = ca.nlpsol("kickflip_joint_fit", "ipopt", {"x": w, "p": p, "f": objective, "g": gaps}, opts)
        self._solvers[n_free] = _JointNlp(solver, variables, params)
        return self._solvers[n_free]

    # ------------------------------------------------------------------ fitting
    def base(self, strict: bool = True) -> JointFitResult:
        """Every recording's base model (force nuisances only: nothing is shared)."""
        if self._base is None:
            self._base = self.fit((), strict=strict)
        return self._base

    def fit(
        self,
        effects: Sequence[str] | str = (),
        starts: int = 1,
        fixed: Mapping[str, float] | None = None,
        strict: bool = True,
        *,
        choose_forms: bool = True,
        start: Mapping[str, float] | None = None,
    ) -> JointFitResult:
        """Fit ``effects`` to every recording, their board parameters shared (module docstring).

        ``starts``, ``choose_forms``, ``start``: each recording's own fit's (`FitSession.fit`);
        ``fixed``: parameters (``LAYOUT`` or nuisance names) held in every recording.  A joint fit
        whose solve did not converge raises `SolverError` when ``strict``, else it is returned with
        its status and a warning."""
        effects = parse_effects(effects if isinstance(effects, str) else list(effects), self.model.name)
        fixed = dict(fixed or {})
        t_all = time.perf_counter()
        check_joint_work(self.sources, [s._n_int * s._nsub for s in self.sessions], starts)
        own = {"choose_forms": choose_forms, "start": dict(start or {})}
        alone = [self._alone(i, effects, starts, fixed, own) for i in range(len(self.sessions))]
        fixed = {**held_simplest(effects, fixed, alone), **fixed}
        shared = tuple(
            n for n in effect_param_names(effects) if n not in self.per_recording and n not in fixed
        )
        if not shared:
            return self._separate(effects, alone, time.perf_counter() - t_all)
        own_free = [tuple(n for n in r.correlation_names if n not in shared) for r in alone]
        # the flick ends free, from two starts; then held at each recording's own fit (as a single fit
        # holds them: consider parameters) when neither converged
        held = [tuple(n for n in o if n != "force.end_s") for o in own_free]
        attempts = [(own_free, c) for c in (_weighted_mean(alone, shared), _median(alone, shared))]
        if held != own_free:
            attempts.append((held, _weighted_mean(alone, shared)))
        runs, notes = [], []
        for own, center in attempts:
            layout = VariableLayout.of(
                ("shared", shared),
                *[(f"own{r}", tuple(label(n, r) for n in o)) for r, o in enumerate(own) if o],
            )
            boxes = [
                self._box(s, r, shared, o, fixed, layout)
                for s, r, o in zip(self.sessions, alone, own, strict=True)
            ]
            run = self._solve(boxes, np.clip(center, boxes[0].shared_lo, boxes[0].shared_hi), layout)
            runs.append((run, own, layout, boxes))
            if self.progress is not None:
                self.progress(
                    f"fit: joint fit of {len(self.sessions)} recordings, {', '.join(effects)}"
                    + (", flick ends held" if own is held else "")
                    + f": {run.status}, {run.iterations} iterations"
                )
            if run.status in _OK_STATUS:
                if own is held:
                    notes.append(
                        "the joint fit with each recording's flick end free did not converge: the ends are "
                        "held at the recordings' own fits (consider parameters, as in a single fit)"
                    )
                break
        ok = [r for r in runs if r[0].status in _OK_STATUS and np.isfinite(r[0].cost)]
        best, own, layout, boxes = min(ok or runs, key=lambda r: r[0].cost)
        runs = [r[0] for r in runs]
        if best.status not in _OK_STATUS:
            if strict or not np.isfinite(best.cost):
                raise SolverError(
                    f"the joint fit of {', '.join(effects)} to {len(self.sessions)} recordings did not "
                    f"converge (IPOPT status {', '.join(sorted({r.status for r in runs}))}); try fewer "
                    "effects, or fit the recordings one at a time to find the one that does not fit"
                )
            notes.append(f"IPOPT stopped with {best.status}: the joint fit is not proven optimal")
        return self._result(effects, shared, own, layout, boxes, best, alone, fixed, starts, notes, t_all)

    def _alone(
        self, i: int, effects: tuple[str, ...], starts: int, fixed: dict[str, float], own: dict | None = None
    ) -> FitResult:
        """Recording ``i`` fitted alone (kept per session: a later joint fit of the same recording,
        alone or with others, starts from the same fit); ``own``: `FitSession.fit`'s form options."""
        s = self.sessions[i]
        own = own or {}
        key = (
            tuple(effects),
            starts,
            tuple(sorted(fixed.items())),
            own.get("choose_forms", True),
            tuple(sorted((own.get("start") or {}).items())),
        )
        done = _ALONE.setdefault(s, {})
        if key not in done:
            try:
                done[key] = s.fit(effects, starts, fixed, strict=False, **own)
            except SolverError as exc:
                raise SolverError(f"{self.sources[i]}: {exc}") from None
        return done[key]

    def _box(self, s: FitSession, alone: FitResult, shared, own, fixed, layout: VariableLayout) -> _Box:
        """One recording's place in the joint NLP: its z start and bounds (from its own fit, the
        shared entries replaced later), the selection of the joint free vector into its z."""
        free = set(shared) | set(own)
        values = {**alone.params, **fixed}
        z0, lo, hi = s._z_bounds(free, values)
        labels = list(s.z_layout.labels())
        select = np.zeros((len(z0), layout.size))
        for n in shared:
            select[labels.index(n), layout.index(n)] = 1.0
        r = self.sessions.index(s)
        for n in own:
            select[labels.index(n), layout.index(label(n, r))] = 1.0
        idx = [labels.index(n) for n in shared]
        return _Box(z0, lo, hi, select, lo[idx], hi[idx], idx)

    def _solve(self, boxes: list[_Box], shared_start: np.ndarray, layout: VariableLayout) -> _JointRun:
        """IPOPT from the recordings' own fits with the shared parameters at ``shared_start``
        (scaled)."""
        ss = self.sessions
        nlp = self._solver_for(layout.size)
        free0, lo_f, hi_f = np.zeros(layout.size), np.zeros(layout.size), np.zeros(layout.size)
        nodes0, zfix = {}, {}
        cost_ref = 0.0
        for r, (s, b) in enumerate(zip(ss, boxes, strict=True)):
            z0 = b.z0.copy()
            z0[b.shared_idx] = shared_start
            rows, cols = np.nonzero(b.select)
            free0[cols] = z0[rows]
            lo_f[cols], hi_f[cols] = b.lo[rows], b.hi[rows]
            zf = z0.copy()
            zf[rows] = 0.0
            zfix[f"z_fixed{r}"] = zf
            _, states = s._simulate(*s._split(z0))
            nodes0[f"nodes{r}"] = np.asarray(states)[: s._n_rot].reshape(s._n_x, order="F")
            res = np.asarray(s._residual(*s._split(z0))).ravel()
            cost_ref += float(res @ res) if np.all(np.isfinite(res)) else 0.0
        n_res = sum(s.data.n_samples * 3 for s in ss)
        scale = 1.0 / max(cost_ref, n_res)
        p = nlp.params.pack(
            objective_scale=scale, **zfix, **{f"select{r}": b.select for r, b in enumerate(boxes)}
        )
        inf = {f"nodes{r}": np.full(s._n_x, np.inf) for r, s in enumerate(ss)}
        lbx = nlp.variables.pack(**{k: -v for k, v in inf.items()}, free=lo_f)
        ubx = nlp.variables.pack(**inf, free=hi_f)
        x0 = nlp.variables.pack(**nodes0, free=np.clip(free0, lo_f, hi_f))
        t = time.perf_counter()
        sol = nlp.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        stats = nlp.solver.stats()
        x = nlp.variables.unpack(np.asarray(sol["x"]).ravel())
        zs, cost = [], 0.0
        for r, (s, b) in enumerate(zip(ss, boxes, strict=True)):
            z = zfix[f"z_fixed{r}"] + b.select @ x["free"]
            res = np.asarray(s._residual(*s._split(z))).ravel()
            cost += float(res @ res)
            zs.append(z)
        return _JointRun(
            nodes=tuple(x[f"nodes{r}"] for r in range(len(ss))),
            z=tuple(zs),
            free=x["free"],
            cost=cost if np.isfinite(cost) else np.inf,
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", -1)),
            time_s=time.perf_counter() - t,
        )

    # ------------------------------------------------------------------ results
    def _result(
        self, effects, shared, own, layout, boxes, run: _JointRun, alone, fixed, starts, notes, t_all
    ):
        """The `JointFitResult` of the joint solution ``run``."""
        ss = self.sessions
        jac_rows, consider_cols, consider_sig, groups = [], [], [], []
        n_total = sum(3 * s.data.n_samples for s in ss)
        row = 0
        for r, (s, b) in enumerate(zip(ss, boxes, strict=True)):
            jac, resid = s._jacobian(*s._split(run.z[r]))
            jac, resid = np.asarray(jac), np.asarray(resid).ravel()
            jac_rows.append(jac @ b.select)
            labels = list(s.z_layout.labels())
            n_r = len(resid)
            # the flick end held at its sample interval's middle: a consider parameter (as a single fit)
            span = s.data.force.end_interval_s
            if (
                "force.end_s" in labels
                and span is not None
                and not b.select[labels.index("force.end_s")].any()
            ):
                i = labels.index("force.end_s")
                col = np.zeros(n_total)
                col[row : row + n_r] = jac[:, i]
                consider_cols.append(col)
                consider_sig.append((span[1] - span[0]) / np.sqrt(12.0) / s._z_scale[i])
            p_share = len(own[r]) + len(shared) * n_r / n_total
            groups.append((slice(row, row + n_r), float(resid @ resid), n_r - p_share))
            row += n_r
        jac_all = np.vstack(jac_rows)
        names = tuple(shared) + tuple(label(n, r) for r, o in enumerate(own) for n in o)
        scale_of = np.concatenate(
            [[LAYOUT.scale[LAYOUT.index[n]] for n in shared]]
            + [[ss[r]._z_scale[ss[r].z_layout.index(n)] for n in o] for r, o in enumerate(own) if o]
        )
        cov = gauss_newton_covariance(
            jac_all,
            names,
            run.cost,
            n_total,
            np.column_stack(consider_cols) if consider_cols else None,
            np.asarray(consider_sig),
            row_groups=groups,
            subject="these recordings",
        )
        se = {n: float(v * sc) for n, v, sc in zip(names, cov.stderr, scale_of, strict=True)}
        corr = cov.correlation
        values = {n: float(run.free[layout.index(n)] * _scaled(n)) for n in shared}
        per = []
        for r, (s, b) in enumerate(zip(ss, boxes, strict=True)):
            rec_run = Run(run.nodes[r], run.z[r], 0.0, run.status, run.iterations, b.lo, b.hi)
            one = s._result(effects, rec_run, solve_time_s=run.time_s, fixed=fixed, starts=starts, notes=())
            mine = [n for n in names if n in shared or n.endswith(f"[{r}]")]
            idx = [names.index(n) for n in mine]
            plain = tuple(n if n in shared else n[: -len(f"[{r}]")] for n in mine)
            stderr = {k: (se[label(k, r)] if label(k, r) in se else se.get(k, 0.0)) for k in one.stderr}
            per.append(
                replace(
                    one,
                    stderr=stderr,
                    correlation=corr[np.ix_(idx, idx)],
                    correlation_names=plain,
                    stderr_scale=cov.group_scales[r],
                )
            )
        warnings = list(notes) + list(cov.warnings)
        bound = [w for w in per[0].warnings if any(w.startswith(f"{n} ended at its") for n in shared)]
        warnings += bound  # a shared parameter at a bound: the same in every recording's result
        consistency = _consistency(run.cost, alone, per, len(shared), n_total, len(names))
        if consistency is not None and not consistency.agree:
            warnings.append(
                f"the recordings disagree on the shared parameters beyond their noise (likelihood ratio "
                f"{consistency.statistic:.1f} on {consistency.dof} degrees of freedom, p = "
                f"{consistency.p_value:.1e}): not one board, or a parameter that changes from flick to "
                "flick (fit it per recording)"
            )
        return JointFitResult(
            effects=tuple(effects),
            model=self.model.name,
            shared=tuple(shared),
            per_recording=tuple(sorted(n for n in effect_param_names(effects) if n in self.per_recording)),
            params=values,
            stderr={n: se[n] for n in shared},
            correlation=corr,
            correlation_names=names,
            warnings=tuple(warnings),
            recordings=tuple(per),
            cost=run.cost,
            n_params=len(names),
            status=run.status,
            iterations=run.iterations,
            solve_time_s=time.perf_counter() - t_all,
            starts=starts,
            consistency=consistency,
            stderr_scales=cov.group_scales,
            alone=tuple(
                {n: (float(a.params[n]), float(a.stderr.get(n, np.inf))) for n in shared} for a in alone
            ),
        )

    def _separate(self, effects, alone: list[FitResult], elapsed_s: float) -> JointFitResult:
        """Nothing shared (the base model, or only per-recording parameters): the recordings' own fits."""
        names = tuple(label(n, r) for r, a in enumerate(alone) for n in a.correlation_names)
        corr = np.full((len(names), len(names)), 0.0)
        k = 0
        for a in alone:
            m = len(a.correlation_names)
            corr[k : k + m, k : k + m] = a.correlation
            k += m
        status = next((a.status for a in alone if a.status not in _OK_STATUS), alone[0].status)
        return JointFitResult(
            effects=tuple(effects),
            model=self.model.name,
            shared=(),
            per_recording=tuple(sorted(effect_param_names(effects))),
            params={},
            stderr={},
            correlation=corr,
            correlation_names=names,
            warnings=tuple(f"{a.source}: {w}" for a in alone for w in a.warnings),
            recordings=tuple(alone),
            cost=float(sum(a.cost for a in alone)),
            n_params=len(names),
            status=status,
            iterations=int(sum(a.iterations for a in alone)),
            solve_time_s=elapsed_s,
            starts=max(a.starts for a in alone),
            stderr_scales=tuple(a.stderr_scale for a in alone),
        )


@dataclass(frozen=True)
class _Box:
    """A recording's z start and bounds (scaled), the selection of the joint free vector into its z,
    the shared entries' bounds and positions."""

    z0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    select: np.ndarray
    shared_lo: np.ndarray
    shared_hi: np.ndarray
    shared_idx: list[int]


@dataclass(frozen=True)
class _JointRun:
    nodes: tuple[np.ndarray, ...]
    z: tuple[np.ndarray, ...]
    free: np.ndarray
    cost: float
    status: str
    iterations: int
    time_s: float


def _scaled(name: str) -> float:
    return float(LAYOUT.scale[LAYOUT.index[name]])


def _weighted_mean(alone: Sequence[FitResult], shared: Sequence[str]) -> np.ndarray:
    """The shared parameters' start (scaled): the inverse-variance weighted mean of the recordings'
    own fits (the median where no recording gives a finite standard error)."""
    out = []
    for n in shared:
        v = np.array([a.params[n] for a in alone], float)
        s = np.array([a.stderr.get(n, np.inf) for a in alone], float)
        ok = np.isfinite(v) & np.isfinite(s) & (s > 0)
        out.append(
            float(np.sum(v[ok] / s[ok] ** 2) / np.sum(1 / s[ok] ** 2)) if ok.any() else float(np.median(v))
        )
    return np.array(out) / np.array([_scaled(n) for n in shared])


def _median(alone: Sequence[FitResult], shared: Sequence[str]) -> np.ndarray:
    return np.array([np.median([a.params[n] for a in alone]) / _scaled(n) for n in shared])


def _consistency(cost, alone: Sequence[FitResult], joint: Sequence[FitResult], n_shared, n_res, n_params):
    """The likelihood-ratio check that the recordings agree on the shared parameters.  A recording's
    own fit that ended above its cost at the joint solution (a local minimum) counts with the
    latter: the joint solution is a feasible fit of it alone."""
    from scipy.stats import chi2

    dof = (len(alone) - 1) * n_shared
    if dof <= 0:
        return None
    phi = max(1.0, cost / max(n_res - n_params, 1))
    best_alone = sum(min(a.cost, j.cost) for a, j in zip(alone, joint, strict=True))
    stat = max(0.0, (cost - best_alone) / phi)
    return Consistency(float(stat), int(dof), float(chi2.sf(stat, dof)), float(phi))


def _prefixed(progress: Callable[[str], None], i: int, n: int) -> Callable[[str], None]:
    return lambda line: progress(f"{line} [recording {i + 1}/{n}]")

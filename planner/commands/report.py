"""``kickflip report RESULT.json``: the figure of a saved fit, diagnosis or plan.

The kind of result is told by its JSON keys (spec section 6): a diagnosis
has ``causes`` and ``candidates``, a fit ``effects``, ``params`` and
``stderr``, a plan ``force_N``, ``point_m``, ``direction`` and
``max_abs_pitch_deg``.  The figure is the one the producing command draws
with ``--plot``, recomputed from the saved numbers (re-simulated with the
same model), so a result can be looked at again without refitting.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from kickflip.dynamics.errors import InputError
from kickflip.planner.commands.common import require_file
from kickflip.planner.output import check_output_path, save_figure

#: keys that identify each kind of result (spec section 6), checked in this order
KIND_KEYS: dict[str, tuple[str, ...]] = {
    "diagnose": ("causes", "candidates", "baseline_rms_dps", "extended_rms_dps", "gain"),
    "fit": ("effects", "params", "stderr", "rms_dps", "baseline_rms_dps"),
    "sweep": ("factor", "models", "series", "target_roll_deg", "x_label"),
    "plan": (
        "force_N",
        "point_m",
        "direction",
        "start_s",
        "duration_s",
        "target_time_s",
        "max_abs_pitch_deg",
    ),
}


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    p = sub.add_parser(
        name,
        help="draw the figure of a saved fit, diagnose, plan or sweep JSON",
        description=(
            "Render the figure of a saved 'kickflip fit', 'diagnose', 'plan' or 'sweep' result (the kind "
            "is told from the JSON keys), re-simulated from the saved numbers (a sweep: redrawn from them)."
        ),
    )
    p.add_argument("result", metavar="RESULT.json", help="a FIT.json, DIAG.json or PLAN.json")
    p.add_argument(
        "--out",
        default=None,
        metavar="FIG.png|DIR",
        help="figure file, or an existing folder for RESULT.png in it (default: RESULT.png beside the JSON)",
    )
    p.add_argument(
        "--meta",
        default=None,
        help="experiment file (TOML) of the result; default: the one the result names, else the paper's",
    )
    p.set_defaults(run=run)


def load_result(path: str | Path) -> tuple[str, dict]:
    """``(kind, data)`` of a saved result; InputError for anything that is not one."""
    p = require_file(str(path), "result")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON file ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return result_kind(data, str(path)), data


def result_kind(data: dict, source: str = "<result>") -> str:
    """``diagnose``, ``fit`` or ``plan`` from the keys of ``data``; InputError otherwise."""
    for kind, keys in KIND_KEYS.items():
        if all(k in data for k in keys):
            return kind
    # name what is closest, so a truncated file gets a useful message
    best = max(KIND_KEYS, key=lambda k: sum(key in data for key in KIND_KEYS[k]))
    if not any(key in data for key in KIND_KEYS[best]):
        raise InputError(
            f"{source}: not a fit, diagnose or plan result (none of the keys "
            f"{', '.join(sorted({k for keys in KIND_KEYS.values() for k in keys[:2]}))} ...)"
        )
    missing = [k for k in KIND_KEYS[best] if k not in data]
    raise InputError(
        f"{source}: not a fit, diagnose or plan result (closest: {best}, missing key(s) {', '.join(missing)})"
    )


def output_path(result: str | Path, out: str | None) -> Path:
    """Where the figure goes: ``out`` if a file name, ``out/RESULT.png`` if a folder, else beside RESULT."""
    stem = Path(result).stem
    if out is None:
        return Path(result).with_suffix(".png")
    o = Path(out)
    try:
        is_dir = o.is_dir()
    except OSError:  # e.g. a name too long: check_output_path says so
        is_dir = False
    if is_dir or out.endswith(("/", "\\")):
        if not is_dir:
            raise InputError(f"{out}: output folder does not exist")
        return o / f"{stem}.png"
    if o.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise InputError(f"{out}: expected a .png (or .pdf, .svg) file name or an existing folder")
    return o


def _experiment(data: dict, meta: str | None):
    from kickflip.planner.commands.common import experiment_for

    if meta is None and isinstance(data.get("meta"), str) and Path(data["meta"]).is_file():
        meta = data["meta"]
    return experiment_for(meta)


def _number(data: dict, key: str, source: str) -> float:
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InputError(f"{source}: {key!r} must be a number, got {v!r}")
    return float(v)


def _vector3(data: dict, key: str, source: str, n: int = 3) -> tuple[float, ...]:
    v = data[key]
    if not isinstance(v, list) or len(v) not in (2, 3) or not all(isinstance(x, int | float) for x in v):
        raise InputError(f"{source}: {key!r} must be a list of 3 numbers, got {v!r}")
    return tuple(float(x) for x in v) + (0.0,) * (3 - len(v))


def plan_vector(flick: dict, source: str, problem) -> np.ndarray:
    """The decision vector ``z`` (`planner.plan.variables.PLAN`) of a saved flick (force_N, point_m,
    direction, duration_s) and, when it has one, its ``scoop``; the rest from ``problem``'s (a
    `PlanProblem`) nominal plan."""
    from kickflip.planner.plan.problem import tilt_from_direction
    from kickflip.planner.plan.variables import with_values

    point = _vector3(flick, "point_m", source)
    tx, ty = tilt_from_direction(_vector3(flick, "direction", source))
    values = {
        "force_N": _number(flick, "force_N", source),
        "point_x_m": point[0],
        "point_y_m": point[1],
        "tilt_x": tx,
        "tilt_y": ty,
        "duration_s": _number(flick, "duration_s", source),
    }
    scoop = flick.get("scoop")
    if isinstance(scoop, dict):
        d = _vector3(scoop, "direction", source)
        if abs(d[1]) < 1e-9:
            raise InputError(f"{source}: the scoop's direction {list(d)} has no lateral component")
        values.update(
            scoop_N=_number(scoop, "force_N", source) * (1.0 if d[1] > 0 else -1.0),
            scoop_x_m=_vector3(scoop, "point_m", source)[0],
            scoop_tilt_x=d[0] / d[1],
            scoop_tilt_z=d[2] / d[1],
            scoop_start_s=_number(scoop, "start_s", source),
            scoop_duration_s=_number(scoop, "duration_s", source),
        )
    return with_values(problem.nominal(), values)


def plan_problem_of(data: dict, source: str, meta: str | None = None):
    """The `PlanProblem` of a saved plan: its experiment (flick timing from the plan) and targets."""
    from kickflip.planner.plan.problem import PlanProblem

    exp = _experiment(data, meta)
    exp = exp.with_flick(
        start_s=_number(data, "start_s", source), duration_s=_number(data, "duration_s", source)
    )
    values = data.get("effects_params") or {}
    if not isinstance(values, dict):
        raise InputError(f"{source}: 'effects_params' must be an object of parameter values")
    kind = data.get("kind")
    roll = exp.plan.target_roll_deg
    if kind is not None:  # a trick: its kind and the rider's stance set the targets
        from dataclasses import replace

        from kickflip.dynamics.experiment import Rider
        from kickflip.dynamics.trick_kinds import STANCES, parse_kind

        parse_kind(str(kind))
        stance = data.get("stance", exp.rider.stance)
        if stance not in STANCES:
            raise InputError(f"{source}: 'stance' must be one of {', '.join(STANCES)}, got {stance!r}")
        exp = replace(exp, rider=Rider(stance))
    return PlanProblem(
        exp,
        str(data.get("model", "rigid")),
        tuple(data.get("vary") or ("force", "point", "direction")),
        str(data.get("objective", "peak-pitch")),
        {str(k): float(v) for k, v in values.items()},
        target_time_s=_number(data, "target_time_s", source),
        target_roll_deg=None if kind is not None else float(data.get("target_roll_deg", roll)),
        kind=None if kind is None else str(kind),
    )


def plan_trajectories(problem, data: dict, source: str, t_end_s: float | None = None) -> dict:
    """The saved plan and the seed paper's plans (saved with it, else re-made) in the same physics."""
    from kickflip.planner.plan.solve import paper_plan_vectors, trajectory_of

    trajs = {"plan": trajectory_of(problem, plan_vector(data, source, problem), t_end_s)}
    if problem.trick_kind is not None:  # the seed paper's plans are kickflips of its lab board
        return trajs
    saved = data.get("paper_plans")
    if isinstance(saved, dict) and saved:
        papers = {name: plan_vector(flick, source, problem) for name, flick in saved.items()}
    else:
        papers = paper_plan_vectors(problem)
    for name, z in papers.items():
        trajs[name] = trajectory_of(problem, z, t_end_s)
    return trajs


def render_plan(data: dict, source: str, meta: str | None = None):
    from kickflip.planner.commands.plan import success_share
    from kickflip.planner.plan.solve import trajectory_of
    from kickflip.planner.plots.plan import plan_figure

    problem = plan_problem_of(data, source, meta)
    title = f"{Path(source).name}: model {problem.model}, objective {problem.objective}"
    if data.get("at_bound"):
        title += "\n" + "; ".join(str(b) for b in data["at_bound"])
    trajs = plan_trajectories(problem, data, source)
    robust = data.get("robust")
    if isinstance(robust, dict) and isinstance(robust.get("robust_plan"), dict):
        r = robust["robust_plan"]
        nominal = robust.get("nominal_plan_same_draws") or robust.get("nominal_plan") or {}
        named = {}
        try:
            for key, traj in trajs.items():
                named[f"plan, lands {success_share(nominal)}" if key == "plan" and nominal else key] = traj
                if key == "plan":
                    rname = f"robust plan, lands {success_share(r)}"
                    named[rname] = trajectory_of(problem, plan_vector(r, source, problem))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{source}: malformed 'robust' entry ({type(exc).__name__}: {exc})") from None
        trajs = named
    return plan_figure(trajs, problem, title=title)


def _recording_of(data: dict, source: str, meta: str | None):
    """The recording a fit or diagnosis was made on (its ``source``) and its experiment."""
    from kickflip.planner.commands.common import experiment_for, load_recording_for

    rec_path = data.get("source")
    if not isinstance(rec_path, str) or not rec_path:
        raise InputError(f"{source}: no 'source' recording named in the result; cannot redraw it")
    if not Path(rec_path).is_file():
        raise InputError(f"{source}: its recording {rec_path} is not there any more")
    exp = experiment_for(meta, rec_path)
    return load_recording_for(rec_path, exp), exp


def _params(data: dict, key: str, source: str) -> dict[str, float]:
    v = data.get(key)
    if not isinstance(v, dict) or not all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in v.values()
    ):
        raise InputError(f"{source}: {key!r} must be an object of parameter values")
    return {str(k): float(x) for k, x in v.items()}


def refit_saved(data: dict, source: str, meta: str | None, effects, params: dict, model: str):
    """The saved fit's rates again: the fit of the same effects with every saved parameter held
    at its saved value (only the shooting nodes are solved for), and the base model's fit."""
    from kickflip.planner.fit import fit_recording

    rec, exp = _recording_of(data, source, meta)
    return fit_recording(rec, exp, tuple(effects), model=model, fixed=params), rec, exp


def render_joint(data: dict, source: str, meta: str | None, effects, model: str, title: str | None = None):
    """The figure of a fit or diagnosis of several recordings: each recording re-fitted with its
    saved values held (shared and own), the shared parameters as saved."""
    from kickflip.planner.fit.joint import Consistency, JointFitResult
    from kickflip.planner.plots.joint import joint_fit_figure

    entries = data["recordings"]
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries) or not entries:
        raise InputError(f"{source}: 'recordings' must be a list of objects, one per recording")
    key = "params" if "params" in entries[0] else "extended_params"
    per = tuple(refit_saved(e, source, meta, effects, _params(e, key, source), model)[0] for e in entries)
    shared = _params(data, key, source)
    stderr = {k: _num(v) for k, v in (data.get("stderr") or data.get("extended_stderr") or {}).items()}
    alone = tuple(
        {k: (_num(v.get("value")), _num(v.get("stderr"))) for k, v in a.items() if isinstance(v, dict)}
        for a in data.get("alone", ())
        if isinstance(a, dict)
    )
    c = data.get("consistency")
    consistency = None
    if isinstance(c, dict) and {"statistic", "dof", "p_value", "phi"} <= set(c):
        stat, dof, p_value, phi = (_num(c[k]) for k in ("statistic", "dof", "p_value", "phi"))
        consistency = Consistency(stat, int(dof), p_value, phi)
    joint = JointFitResult(
        effects=tuple(effects),
        model=model,
        shared=tuple(shared),
        per_recording=tuple(data.get("per_recording", ())),
        params=shared,
        stderr={k: stderr.get(k, float("nan")) for k in shared},
        correlation=np.zeros((0, 0)),
        correlation_names=(),
        warnings=(),
        recordings=per,
        cost=float(sum(r.cost for r in per)),
        n_params=0,
        status=str(data.get("status", "")),
        iterations=0,
        solve_time_s=0.0,
        consistency=consistency,
        alone=alone if len(alone) == len(per) else (),
    )
    return joint_fit_figure(joint, title=title)


def render_fit(data: dict, source: str, meta: str | None = None):
    from kickflip.planner.plots.fit import fit_figure

    if "recordings" in data:
        effects = data["effects"]
        if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
            raise InputError(f"{source}: 'effects' must be a list of effect names")
        return render_joint(data, source, meta, effects, str(data.get("model", "rigid")))
    effects = data["effects"]
    if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
        raise InputError(f"{source}: 'effects' must be a list of effect names")
    r, _, _ = refit_saved(
        data, source, meta, effects, _params(data, "params", source), data.get("model", "rigid")
    )
    return fit_figure(r)


def _num(v) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else float("nan")


def _from_keys(cls, data: dict, source: str, **overrides):
    """An instance of the dataclass ``cls`` from the same-named keys of a saved JSON object
    (missing keys take the field's default, or None)."""
    from dataclasses import MISSING, fields

    kwargs = {}
    for f in fields(cls):
        if f.name in overrides:
            kwargs[f.name] = overrides[f.name]
        elif f.name in data:
            v = data[f.name]
            kwargs[f.name] = tuple(v) if isinstance(v, list) else v
        elif f.default is not MISSING:
            kwargs[f.name] = f.default
        elif f.default_factory is not MISSING:
            kwargs[f.name] = f.default_factory()
        else:
            kwargs[f.name] = None
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: malformed {cls.__name__} entry ({exc})") from None


def render_diagnose(data: dict, source: str, meta: str | None = None):
    """The diagnosis figure: rates re-fitted with the saved extended parameters, scores as saved."""
    from types import SimpleNamespace

    from kickflip.planner.diagnosis.scoring import SelectionRule
    from kickflip.planner.diagnosis.search import Candidate, Confounded, Diagnosis
    from kickflip.planner.plots.diagnose import diagnosis_figure
    from kickflip.sensing.events import detect_events
    from kickflip.sensing.rest import calibrate_rest

    causes = data["causes"]
    if not isinstance(causes, list) or not all(isinstance(c, str) for c in causes):
        raise InputError(f"{source}: 'causes' must be a list of effect names")
    cands = data["candidates"]
    if not isinstance(cands, list) or not all(isinstance(c, dict) and "effect" in c for c in cands):
        raise InputError(f"{source}: 'candidates' must be a list of objects with an 'effect'")
    baseline = str(data.get("baseline", "rigid"))
    if "recordings" in data:
        n = len(data["recordings"])
        title = f"joint diagnosis of {n} recordings: causes {', '.join(causes) or 'none'}"
        return render_joint(data, source, meta, causes, baseline, title)
    params = _params(data, "extended_params", source) if "extended_params" in data else {}
    r, rec, _ = refit_saved(data, source, meta, causes, params, baseline)
    ev = detect_events(rec, calibrate_rest(rec))
    candidates = tuple(
        _from_keys(
            Candidate,
            c,
            source,
            rms_dps=_num(c.get("rms_dps")),
            score=_num(c.get("score")),
            round_scores=tuple(_num(x) for x in c.get("round_scores") or ()),
        )
        for c in cands
    )
    confounded = tuple(_from_keys(Confounded, c, source) for c in data.get("not_identifiable") or [])
    rule = _from_keys(SelectionRule, data.get("selection") or {}, source)
    # every field of a Diagnosis, from the saved keys of the same name, the re-fitted rates and the events
    values = {f: None for f in Diagnosis.__dataclass_fields__}
    values.update({k: v for k, v in data.items() if k in values})
    values.update(
        source=data["source"],
        baseline=baseline,
        causes=tuple(causes),
        baseline_rms_dps=_num(data["baseline_rms_dps"]),
        extended_rms_dps=_num(data["extended_rms_dps"]),
        noise_dps=_num(data.get("noise_dps")),
        noise_per_axis_dps=tuple(data.get("noise_per_axis_dps") or r.noise_dps),
        candidates=candidates,
        not_identifiable=confounded,
        rule=rule,
        time_s=r.time_s,
        measured_dps=r.measured_dps,
        base_dps=r.base_dps,
        extended_dps=r.fitted_dps,
        phases_s=(ev.flick_start_s, ev.flick_end_s, ev.flight_start_s),
    )
    return diagnosis_figure(SimpleNamespace(**values, gain=_num(data["gain"])))


def render_sweep(data: dict, source: str, meta: str | None = None):
    """The sweep figure from the saved series (nothing is recomputed)."""
    from kickflip.planner.plots.plan import sweep_figure

    models, series = data["models"], data["series"]
    ok = isinstance(models, list) and all(isinstance(m, str) for m in models) and isinstance(series, list)
    for s in series if ok else ():
        rolls = s.get("roll_deg") if isinstance(s, dict) else None
        ok = (
            ok
            and isinstance(s.get("x"), list)
            and isinstance(rolls, dict)
            and all(m in rolls for m in models)
        )
    if not ok:
        raise InputError(f"{source}: 'models' and 'series' must hold model names and sweeps with x, roll_deg")
    title = data["title"] if isinstance(data.get("title"), str) else f"{Path(source).name}: sweep"
    try:
        return sweep_figure(data, title)
    except (TypeError, ValueError, KeyError) as exc:
        raise InputError(f"{source}: malformed sweep ({' '.join(str(exc).split())})") from None


RENDERERS = {"plan": render_plan, "fit": render_fit, "diagnose": render_diagnose, "sweep": render_sweep}


def render(kind: str, data: dict, source: str, meta: str | None = None):
    """The matplotlib figure of a result of the given kind."""
    return RENDERERS[kind](data, source, meta)


def run(args: argparse.Namespace) -> int:
    from kickflip.planner.cli import progress

    kind, data = load_result(args.result)
    if args.meta is not None:
        require_file(args.meta, "experiment")
    target = output_path(args.result, args.out)
    check_output_path(target, [p for p in (args.result, args.meta) if p], "figure")
    progress(f"report: {args.result} is a {kind} result; drawing {target}")
    fig = render(kind, data, args.result, args.meta)
    inputs = [p for p in (args.result, args.meta) if p]
    save_figure(target, fig, inputs=inputs)
    print(f"figure: {target}")
    return 0

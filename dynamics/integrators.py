"""Fixed-step RK4 on a split grid, composed with CasADi ``mapaccum`` / ``map``.

The integration grid holds the output times, every breakpoint of the force
(flick start and end, force-record samples) and equal substeps no longer than
``max_step_s`` in between, so a rectangular pulse or a piecewise-linear force
record is integrated without losing RK4's fourth order at its edges.

Inside one step the force is given at the step's start, middle and end
(``F0, Fm, F1``); at breakpoints the one-sided limits are used.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from kickflip.dynamics.compiled import compile_if
from kickflip.dynamics.effects import EFFECTS, LAYOUT, registry_cache
from kickflip.dynamics.model import ONE_SIDED_EPS, Model, get_model

#: default largest integration step, s.  Chosen for an integration error well below the MPU6050's
#: 0.05 deg/s gyro noise up to the +-2000 deg/s range with any effect on (table_contact's 1.5 ms
#: switch the worst case): the rate and angle errors by step are measured by `benchmarks.simulation`
#: and recorded in benchmarks/RESULTS.md, section "The library's integration step".
DEFAULT_MAX_STEP_S = 1.0e-3

ForceFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Grid:
    """Integration knots ``t_s`` (N+1,) and the indices of the output samples."""

    t_s: np.ndarray
    out_index: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.t_s) - 1

    @property
    def t0_s(self) -> np.ndarray:
        return self.t_s[:-1]

    @property
    def h_s(self) -> np.ndarray:
        return np.diff(self.t_s)


def make_grid(
    t_out_s: Sequence[float], breakpoints_s: Sequence[float] = (), max_step_s: float = DEFAULT_MAX_STEP_S
) -> Grid:
    """Grid over ``[t_out[0], t_out[-1]]`` through the output times and breakpoints."""
    t_out = np.asarray(t_out_s, float)
    if t_out.ndim != 1 or len(t_out) < 2 or np.any(np.diff(t_out) <= 0):
        raise ValueError("output times must be strictly increasing, at least two")
    bp = np.asarray([b for b in breakpoints_s if t_out[0] < b < t_out[-1]], float)
    # a breakpoint within 1 ns of an output time is that output time (outputs stay exact)
    if len(bp):
        bp = bp[np.min(np.abs(bp[:, None] - t_out[None, :]), axis=1) > 1e-9]
    knots = np.unique(np.concatenate([t_out, bp]))
    # merge knots closer than 1 ns (floating-point duplicates)
    keep = np.concatenate([[True], np.diff(knots) > 1e-9])
    knots = knots[keep]
    pieces = [knots[:1]]
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        n = max(1, int(np.ceil((b - a) / max_step_s - 1e-9)))
        pieces.append(np.linspace(a, b, n + 1)[1:])
    t = np.concatenate(pieces)
    idx = np.searchsorted(t, t_out - 1e-10)
    idx = np.clip(idx, 0, len(t) - 1)
    # nearest knot for each output time (they are knots up to the 1 ns merge)
    idx = np.where(np.abs(t[idx] - t_out) <= 1e-9, idx, np.clip(idx - 1, 0, len(t) - 1))
    return Grid(t_s=t, out_index=idx)


def step_forces(force: ForceFn, grid: Grid) -> np.ndarray:
    """Force at each step's start (right limit), middle and end (left limit): (3, N)."""
    t0, h = grid.t0_s, grid.h_s
    eps = ONE_SIDED_EPS * h
    return np.vstack([force(t0 + eps), force(t0 + h / 2), force(t0 + h - eps)])


def pulse_force(force_N: float, start_s: float, duration_s: float) -> ForceFn:
    """Rectangular pulse ``force_N`` on ``[start_s, start_s + duration_s)``."""

    def f(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        return np.where((t >= start_s) & (t < start_s + duration_s), force_N, 0.0)

    return f


def record_force(t_s: np.ndarray, force_N: np.ndarray, lag_s: float = 0.0, scale: float = 1.0) -> ForceFn:
    """Piecewise-linear force record, zero outside, delayed by ``lag_s``."""
    tt = np.asarray(t_s, float)
    ff = np.asarray(force_N, float)

    def f(t: np.ndarray) -> np.ndarray:
        return scale * np.interp(np.asarray(t, float) - lag_s, tt, ff, left=0.0, right=0.0)

    return f


def effects_neutral(thetas: np.ndarray) -> bool:
    """True when every effect parameter of every row of ``thetas`` is at its neutral default."""
    th = np.atleast_2d(np.asarray(thetas, float))
    idx = LAYOUT.effect_index
    return bool(np.array_equal(th[:, idx], np.broadcast_to(LAYOUT.default[idx], (len(th), len(idx)))))


def input_effects() -> tuple[str, ...]:
    """The registered effects that are a rider's inputs, not candidate causes (`Effect.candidate`
    False: the planner's scoop)."""
    return tuple(e.name for e in EFFECTS.values() if not e.candidate)


def fit_effects(setting: str = "lab") -> tuple[str, ...]:
    """The effects a fit of a recording of ``setting`` moves (`Effect.applies_to`; ``"lab"``: a flip
    off the table with a force record, what `planner.fit.FitSession` fits), in registry order: the
    rider's inputs the planner sets (`input_effects`: the scoop) are never among them."""
    fold = set(input_effects())
    return tuple(e.name for e in EFFECTS.values() if setting in e.applies_to and e.name not in fold)


def fit_param_indices(setting: str = "lab") -> tuple[int, ...]:
    """The ``theta`` entries (LAYOUT indices, ascending) of the parameters of `fit_effects`."""
    names = {n for e in fit_effects(setting) for n in EFFECTS[e].param_names}
    return tuple(int(k) for k in LAYOUT.effect_index if LAYOUT.names[int(k)] in names)


def fit_step(model_name: str, setting: str = "lab") -> ca.Function:
    """The model's RK4 ``step`` as a fit and a diagnosis of a recording of ``setting`` use it: the
    effects it cannot move (the rider's inputs, the effects of the other setting: `fit_effects`)
    fixed at their neutral values and folded away, every effect of `fit_effects` an input.  (A lab
    fit's step then holds the lab's terms only: the street effects would add work to every one.)"""
    keep = fit_effects(setting)
    if len(keep) == len(EFFECTS):
        return get_model(model_name).step
    return neutral_step(model_name, keep)


@registry_cache(maxsize=8)
def neutral_step(model_name: str, keep: tuple[str, ...] = ()) -> ca.Function:
    """The model's RK4 ``step`` with every effect parameter fixed at its neutral value (but those of
    the effects named in ``keep``, which stay inputs: the planner's scoop).

    The same symbolic model, specialised: CasADi folds the constants, so the effect terms
    (rebound, contact gate, drag, friction, inertia scales, ...) disappear from the code and
    about a quarter of the operations go.  For a ``theta`` whose effects are neutral it gives
    the same numbers as ``step`` (x * 1, x + 0 and saturated switches are exact); the theta
    entries of the effects are still inputs, and ignored.
    """
    return with_neutral_effects(get_model(model_name).step, keep)


def with_neutral_effects(step: ca.Function, keep: tuple[str, ...] = ()) -> ca.Function:
    """``step`` (any RK4 step of the model's signature, `dynamics.model.rk4_step`) with every effect
    parameter of its ``theta`` fixed at its neutral value but those of ``keep`` (`neutral_step`)."""
    args = step.sx_in()
    theta = args[6]
    fixed = ca.SX(theta)
    kept = {LAYOUT.index[n] for e in keep for n in EFFECTS[e].param_names}
    for k in LAYOUT.effect_index:
        if int(k) not in kept:
            fixed[int(k)] = float(LAYOUT.default[k])
    out = step(*args[:6], fixed)
    name = step.name() + "_neutral" + ("_but_" + "_".join(keep) if keep else "")
    try:  # common-subexpression elimination: identical expressions computed once (same values)
        return ca.Function(name, args, [out], step.name_in(), step.name_out(), {"cse": True})
    except RuntimeError:  # older CasADi without the option
        return ca.Function(name, args, [out], step.name_in(), step.name_out())


def trajectory_function(
    model_name: str,
    steps: int,
    compiled: bool = False,
    select: tuple[int, ...] | None = None,
    neutral_effects: bool = False,
    keep: tuple[str, ...] = (),
) -> ca.Function:
    """``traj(x0, F (3xN), t0 (1xN), h (1xN), theta, fscale) -> X``.

    ``F`` holds the force at each step's start, middle and end, multiplied by
    the scalar ``fscale``.  ``X`` is the state after every step (nx x N), or
    at the knots listed in ``select`` (knot 0 is the initial state).
    ``neutral_effects=True`` uses `neutral_step` (faster; only valid when every
    effect parameter is neutral, but those of the effects named in ``keep``).  ``compiled``: through
    the disk cache (`dynamics.compiled.compile_if`).
    """
    return compile_if(_trajectory(model_name, steps, select, neutral_effects, keep), compiled)


@registry_cache(maxsize=64)
def _trajectory(
    model_name: str,
    steps: int,
    select: tuple[int, ...] | None,
    neutral_effects: bool,
    keep: tuple[str, ...] = (),
) -> ca.Function:
    """The symbolic `trajectory_function`."""
    model = get_model(model_name)
    step = neutral_step(model_name, keep) if neutral_effects else model.step
    acc = step.mapaccum("acc", steps)
    x0 = ca.MX.sym("x0", model.nx)
    forces = ca.MX.sym("F", 3, steps)
    t0 = ca.MX.sym("t0", 1, steps)
    h = ca.MX.sym("h", 1, steps)
    theta = ca.MX.sym("theta", LAYOUT.size)
    fscale = ca.MX.sym("fscale")
    fs = fscale * forces
    xs = acc(x0, fs[0, :], fs[1, :], fs[2, :], t0, h, ca.repmat(theta, 1, steps))
    if select is not None:
        xs = ca.horzcat(*[x0 if k == 0 else xs[:, k - 1] for k in select])
    return ca.Function(
        "traj", [x0, forces, t0, h, theta, fscale], [xs], ["x0", "F", "t0", "h", "theta", "fscale"], ["X"]
    )


def batch_function(
    model_name: str,
    steps: int,
    select: tuple[int, ...],
    batch: int,
    threads: int = 2,
    compiled: bool = True,
    neutral_effects: bool = False,
) -> ca.Function:
    """Batched ``traj`` over ``batch`` flips sharing one grid and force pattern:
    ``(x0 (nx x B), F, t0, h, theta (ntheta x B), fscale (1 x B)) -> X (nx x B*len(select))``.

    Each of ``threads`` threads runs a compiled serial loop over its share
    (CasADi's per-call thread map is slower than one compiled loop per core).
    """
    threads = max(1, min(threads, batch))
    if batch % threads:
        threads = 1
    inner = _batch_chunk(model_name, steps, select, batch // threads, neutral_effects)
    return _threaded(compile_if(inner, compiled), threads)


@registry_cache(maxsize=32)
def _batch_chunk(
    model_name: str, steps: int, select: tuple[int, ...], chunk: int, neutral_effects: bool
) -> ca.Function:
    """``chunk`` trajectories in one serial loop (what `batch_function` compiles)."""
    traj = _trajectory(model_name, steps, select, neutral_effects)
    return traj.map("chunk", "serial", chunk, [1, 2, 3], [])


@lru_cache(maxsize=32)
def _threaded(inner: ca.Function, threads: int) -> ca.Function:
    """``inner`` mapped over ``threads`` threads (``inner`` itself for one), made once per Function
    (compiled or not): the batch's FunctionBuffer (`_buffer_for`) is kept per Function object."""
    return inner if threads == 1 else inner.map("batch", "thread", threads, [1, 2, 3], [])


def integrate(
    model: Model,
    x0: Sequence[float],
    grid: Grid,
    forces: np.ndarray,
    theta: np.ndarray,
    compiled: bool = False,
) -> np.ndarray:
    """States at every knot of the grid: array (N+1, nx)."""
    traj = trajectory_function(model.name, grid.steps, compiled)
    xs = np.asarray(traj(np.asarray(x0, float), forces, grid.t0_s[None, :], grid.h_s[None, :], theta, 1.0))
    return np.vstack([np.asarray(x0, float)[None, :], xs.T])


#: flips integrated side by side in one compiled step function: independent instruction streams
#: keep the core busy while one flip's RK4 stages wait on each other (same numbers).  The width was
#: chosen from the batch throughput at widths 1, 2, 4 and 8; that comparison is not in
#: benchmarks/RESULTS.md (`benchmarks.simulation` times the chosen width only)
BATCH_WIDTH = 8


@registry_cache(maxsize=16)
def _wide_step(model_name: str, width: int, neutral_effects: bool, force_free: bool = False) -> ca.Function:
    """``width`` independent copies of the RK4 step in one Function:
    ``(x (nx x W), F0, Fm, F1 (1 x W), t0, h, theta (ntheta x W)) -> xn (nx x W)``.

    ``force_free=True`` specialises the step to a zero flick force (its inputs are ignored):
    the rotation of the force into the body frame, its torque and its acceleration fold away
    (the share of operations saved: benchmarks/RESULTS.md, "Throughput at matched accuracy").
    Valid for any theta on a step where the force pattern is exactly zero at the start, middle
    and end (every effect still acts)."""
    step = neutral_step(model_name) if neutral_effects else get_model(model_name).step
    nx = step.size1_in(0)
    x = ca.SX.sym("x", nx, width)
    f0, fm, f1 = (ca.SX.sym(n, 1, width) for n in ("F0", "Fm", "F1"))
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    theta = ca.SX.sym("theta", LAYOUT.size, width)
    if force_free:
        cols = [step(x[:, j], 0, 0, 0, t0, h, theta[:, j]) for j in range(width)]
    else:
        cols = [step(x[:, j], f0[j], fm[j], f1[j], t0, h, theta[:, j]) for j in range(width)]
    args, names = [x, f0, fm, f1, t0, h, theta], step.name_in()
    try:
        return ca.Function("step_wide", args, [ca.horzcat(*cols)], names, ["xn"], {"cse": True})
    except RuntimeError:  # older CasADi without the option
        return ca.Function("step_wide", args, [ca.horzcat(*cols)], names, ["xn"])


#: at most this many runs of force-free / forced steps get their own specialised loop; a force
#: record that switches more often is integrated with the general step throughout
MAX_SEGMENTS = 8


def force_segments(forces: np.ndarray) -> tuple[tuple[bool, int], ...]:
    """Runs of steps whose force pattern is exactly zero (start, middle and end) or not:
    ``((force_free, n_steps), ...)`` in grid order; one forced run if there are too many runs."""
    free = ~np.any(np.asarray(forces, float) != 0.0, axis=0)
    starts = np.r_[0, np.flatnonzero(np.diff(free)) + 1]
    if len(starts) > MAX_SEGMENTS:
        return ((False, len(free)),)
    lengths = np.diff(np.r_[starts, len(free)])
    return tuple((bool(free[a]), int(n)) for a, n in zip(starts, lengths, strict=True))


def _wide_batch_function(
    model_name: str,
    segments: tuple[tuple[bool, int], ...],
    select: tuple[int, ...],
    batch: int,
    width: int,
    threads: int,
    compiled: bool,
    neutral_effects: bool,
) -> ca.Function:
    """``(x0 (nx x B), F (3 x N), t0, h, theta (ntheta x B), fscale (1 x B)) -> X (nx x B*K)``
    with ``batch`` a multiple of ``width * threads``: flip after flip, its selected knots in order.
    ``segments`` (see `force_segments`) splits the N steps into runs, each under ``mapaccum``
    with the force-free or the general step."""
    inner = _wide_chunk(model_name, segments, select, batch // threads, width, neutral_effects)
    return _threaded(compile_if(inner, compiled), threads)


@registry_cache(maxsize=32)
def _wide_chunk(
    model_name: str,
    segments: tuple[tuple[bool, int], ...],
    select: tuple[int, ...],
    batch: int,
    width: int,
    neutral_effects: bool,
) -> ca.Function:
    """One thread's share of `_wide_batch_function`: ``batch`` flips (a multiple of ``width``) in a
    serial loop over groups of ``width`` side by side."""
    nx = get_model(model_name).nx
    steps = sum(n for _, n in segments)
    x0 = ca.MX.sym("x0", nx, width)
    forces = ca.MX.sym("F", 3, steps)
    t0 = ca.MX.sym("t0", 1, steps)
    h = ca.MX.sym("h", 1, steps)
    theta = ca.MX.sym("theta", LAYOUT.size, width)
    fscale = ca.MX.sym("fscale", 1, width)
    # per step the W flips' forces, step-major: (W x N) flattened column-major
    fs = [ca.reshape(ca.mtimes(fscale.T, forces[i, :]), 1, width * steps) for i in range(3)]
    parts, x, k0 = [], x0, 0
    for force_free, n in segments:
        acc = _wide_step(model_name, width, neutral_effects, force_free).mapaccum("acc", n)
        cols = slice(k0 * width, (k0 + n) * width)
        xs = acc(
            x,
            fs[0][:, cols],
            fs[1][:, cols],
            fs[2][:, cols],
            t0[:, k0 : k0 + n],
            h[:, k0 : k0 + n],
            ca.repmat(theta, 1, n),
        )
        parts.append(xs)
        x, k0 = xs[:, (n - 1) * width :], k0 + n
    xs = ca.horzcat(*parts)
    # flip-major output, as the caller wants it (the copy is cheaper here, in the threads)
    xs = ca.horzcat(
        *[x0[:, j] if k == 0 else xs[:, (k - 1) * width + j] for j in range(width) for k in select]
    )
    group = ca.Function("traj_wide", [x0, forces, t0, h, theta, fscale], [xs])
    return group.map("chunk", "serial", batch // width, [1, 2, 3], [])


def integrate_batch(
    model: Model,
    x0: np.ndarray,
    grid: Grid,
    forces: np.ndarray,
    thetas: np.ndarray,
    select: Sequence[int],
    fscale: np.ndarray | None = None,
    compiled: bool = True,
    threads: int = 2,
) -> np.ndarray:
    """Many flips on one grid and force pattern ``forces`` (3, N), in parallel.

    ``x0`` (nx,) or (B, nx); ``thetas`` (B, ntheta); ``fscale`` (B,) multiplies
    the force pattern per flip (default 1).  Returns the states at the knots
    ``select``: array (B, len(select), nx).
    """
    thetas = np.atleast_2d(np.asarray(thetas, float))
    b = thetas.shape[0]
    sel = tuple(int(k) for k in select)
    x0 = np.asarray(x0, float)
    x0b = np.tile(x0[None, :], (b, 1)) if x0.ndim == 1 else np.asarray(x0).reshape(b, model.nx)
    fsc = np.ones(b) if fscale is None else np.asarray(fscale, float).reshape(b)
    # groups of BATCH_WIDTH flips side by side (small batches one by one), split over the threads;
    # the batch is padded with copies of its last flip to fill the groups
    threads = max(1, int(threads))
    width = BATCH_WIDTH if b >= BATCH_WIDTH * threads else 1
    threads = min(threads, b)
    unit = width * threads
    padded = -(-b // unit) * unit
    pad = np.r_[np.arange(b), np.full(padded - b, b - 1)]
    thetas_p, x0_p, fsc_p = (np.ascontiguousarray(a[pad]) for a in (thetas, x0b, fsc))
    # every effect off (the common case of a batch): the specialised, leaner step, same numbers
    # and on steps without flick force the force-free step (no torque to rotate), same numbers
    forces = np.asarray(forces, float)
    fn = _wide_batch_function(
        model.name, force_segments(forces), sel, padded, width, threads, compiled, effects_neutral(thetas)
    )
    args = [
        x0_p.T,
        forces,
        grid.t0_s[None, :],
        grid.h_s[None, :],
        thetas_p.T,
        fsc_p[None, :],
    ]
    out = _call_buffered(fn, args)
    if out is None:  # no buffer API: through a DM
        out = np.asarray(fn(*args)).T
    return out.reshape(padded, len(sel), model.nx)[:b]


#: one FunctionBuffer per batch Function, made on first use: creating one checks out fresh
#: CasADi memory (slow for a threaded batch, as slow as integrating thousands of flips: measured by
#: hand, not recorded in benchmarks/RESULTS.md)
_BUFFERS: dict[int, tuple[ca.Function, object, Callable[[], None], threading.Lock]] = {}


def _buffer_for(fn: ca.Function) -> tuple[object, Callable[[], None], threading.Lock] | None:
    entry = _BUFFERS.get(id(fn))
    if entry is None or entry[0] is not fn:
        try:
            buf, evaluate = fn.buffer()
        except (NotImplementedError, TypeError, RuntimeError):
            return None
        entry = (fn, buf, evaluate, threading.Lock())  # fn kept alive: its id stays unique
        if len(_BUFFERS) >= 32:  # as many as the batch functions' cache holds
            _BUFFERS.pop(next(iter(_BUFFERS)))
        _BUFFERS[id(fn)] = entry
    return entry[1], entry[2], entry[3]


def _call_buffered(fn: ca.Function, args: Sequence[np.ndarray]) -> np.ndarray | None:
    """Evaluate ``fn`` reading and writing numpy memory directly (CasADi's FunctionBuffer):
    converting a large DM result to numpy costs more than the integration itself.  The single
    output (r, c) is returned as a row-major array (c, r).  None if the buffer API is missing."""
    if not hasattr(fn, "buffer"):
        return None
    entry = _buffer_for(fn)
    if entry is None:
        return None
    buf, evaluate, lock = entry
    # CasADi matrices are column-major: pass each (r, c) array as its column-major 1-D data
    data = [np.ascontiguousarray(np.asarray(a, float).T).ravel() for a in args]
    out = np.empty((fn.size2_out(0), fn.size1_out(0)))
    # touch the fresh pages here, in one thread: first writes from the worker threads fault them
    # in concurrently, contending in the kernel (batch times then varied widely from call to call)
    out.fill(0.0)
    with lock:  # one buffer per Function: calls from several Python threads take turns
        try:
            for i, a in enumerate(data):
                buf.set_arg(i, memoryview(a))
            buf.set_res(0, memoryview(out.reshape(-1)))
        except (NotImplementedError, TypeError, RuntimeError):
            return None
        evaluate()
    return out

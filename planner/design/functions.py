"""The design problem's CasADi functions: two fitted explanations under one candidate flick.

A *design* is a plan vector ``z`` (`planner.plan.variables.PLAN`: force, point, direction tilts,
duration; a rectangular pulse from the recording's flick start, the planner's flick).  For two
parameter vectors ``theta_a`` and ``theta_b`` (the recording fitted with effect a and with effect b,
`dynamics.effects.LAYOUT`) `rates_function` integrates the one model (`dynamics.model.get_model`,
its RK4 ``step`` composed with ``mapaccum``) over a grid split at the flick's edges, ``n_flick``
steps over the flick and ``n_post`` over the recording's window after it, and reads both gyro
traces at every knot (the board rests before the flick: no effect of the library acts on a board
at rest, so the integration starts at the flick).

`separation_function` turns the two traces into the separation of the explanations in units of
the recording's noise.  With ``r_k = rates_a - rates_b`` at knot ``k`` and the per-sample variance
``sigma_k^2 = sigma_noise^2 + (sigma_t d(rate)/dt)^2`` (the fit's weights, `planner.fit.data`),

    S_fixed = sum_k (w_k / T) |r_k / sigma_k|^2

is the expected chi-square by which one model misses data made by the other, both held at their
fit of the first recording (``w_k`` the knot's share of the window, ``T`` the sample period: the
sum over the new recording's samples).  That over-states it: fitted to both recordings, each
model re-adjusts its parameters, and the true one's are only known as well as the first
recording told.  ``S_refit`` is the least chi-square to which the two predictions can be brought
together, linearised (one Gauss-Newton step):

    S_refit = min_v |W^(1/2) (r + J v)|^2 + v' P v

over ``v`` (`DesignStructure.v_layout`) = both models' effect parameters (their shifts cost
``v_e' I_1 v_e``, ``I_1`` each fit's information about them from the first recording: the
inverse of its covariance, the nuisances profiled) and both log force scales (the true model's
within `FORCE_SCALE_SIGMA`, the FSR's calibration; the other's free: its fit frees it).  Taken
once with a as the true model and once with b (`refit_prior`); the design maximises the smaller.
``S`` is twice an expected log-likelihood ratio (a chi-square); ``sqrt(S)`` the distance of the
two predictions in noise units.  `planner.design.search` reports the same quantity with the
refit iterated to convergence on the nonlinear model (`residual_function`).

Every number enters as a parameter (`DesignStructure.params`), so the functions depend only on
the `DesignStructure` (model, step counts, number of refitted effect parameters) and are built
once per structure.  The refit needs second derivatives of the trajectory in the NLP (its
gradient); the trajectory is a ``mapaccum`` loop of the one step (no unrolled graph).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from kickflip.dynamics.effects import LAYOUT, registry_cache
from kickflip.dynamics.layout import VariableLayout
from kickflip.dynamics.model import get_model
from kickflip.planner.plan.functions import _theta_of
from kickflip.planner.plan.variables import PLAN

#: largest RK4 step of the design's integration, s: the fit's (`planner.fit.problem.MAX_STEP_S`),
#: which resolves the table-contact switch
DESIGN_MAX_STEP_S = 1.25e-3
#: regularisation of the refit's normal equations (relative to the scaled parameters)
REFIT_RIDGE = 1e-9
#: standard deviation of the true force's scale against the record's (the FSR's calibration:
#: about +-0.1 kg on a flick of a kilogram or so, seed paper Table 1), relative
FORCE_SCALE_SIGMA = 0.1


@dataclass(frozen=True)
class DesignStructure:
    """What the design functions depend on besides numbers: the model, the steps over the flick
    and over the window after it, and how many effect parameters each refit frees (``n_refit``,
    the larger of the two models'; a model with fewer pads with zero columns)."""

    model: str
    steps: tuple[int, int]
    n_refit: int

    @property
    def n_knots(self) -> int:
        return sum(self.steps) + 1

    @cached_property
    def v_layout(self) -> VariableLayout:
        """The refit's shifts: a's and b's effect parameters (scaled), their log force scales."""
        n = self.n_refit
        return VariableLayout.of(("a", n), ("b", n), ("log_scale_a", ()), ("log_scale_b", ()))

    @cached_property
    def params(self) -> VariableLayout:
        """``theta_a``, ``theta_b`` (LAYOUT), ``select_a``/``select_b`` (LAYOUT x n_refit: the
        refitted parameters, each column a parameter's `LAYOUT.scale`), ``info_a``/``info_b``
        (n_refit x n_refit: the first recording's information about them, in those scaled units),
        the rest state ``x0``, the flick ``start_s``, the ``window_s`` after the flick, the gyro
        ``noise_rps`` (3), the time-stamp ``timing_sigma_s`` and the sample ``period_s``."""
        nx, n, nth = get_model(self.model).nx, self.n_refit, LAYOUT.size
        return VariableLayout.of(
            ("theta_a", nth),
            ("theta_b", nth),
            ("select_a", (nth, n)),
            ("select_b", (nth, n)),
            ("info_a", (n, n)),
            ("info_b", (n, n)),
            ("x0", nx),
            ("start_s", ()),
            ("window_s", ()),
            ("noise_rps", 3),
            ("timing_sigma_s", ()),
            ("period_s", ()),
        )


#: step counts over the flick and over the window after it: the smallest that keeps the steps at
#: most `DESIGN_MAX_STEP_S` (a few sizes, so recordings of similar length share one structure and
#: its compiled library)
STEP_COUNTS = (8, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024)


def design_steps(
    duration_max_s: float, window_s: float, max_step_s: float = DESIGN_MAX_STEP_S
) -> tuple[int, int]:
    """Steps over the longest flick and over the window after it (`STEP_COUNTS`)."""

    def count(span_s: float) -> int:
        need = span_s / max_step_s - 1e-9
        return next((n for n in STEP_COUNTS if n >= need), math.ceil(need))

    return count(duration_max_s), count(window_s)


@registry_cache(maxsize=16)
def rates_function(model_name: str, steps: tuple[int, int]) -> ca.Function:
    """``rates(z (PLAN), theta (LAYOUT), x0, start_s, window_s, force_scale) -> (rates (3 x K) rad/s,
    t (1 x K) s)``: the gyro readings of the model with parameters ``theta`` at the K knots from the
    flick start to ``window_s`` after its end, for the flick ``z`` (its force times ``force_scale``).
    MX, symbolic-callable."""
    model = get_model(model_name)
    n_flick, n_post = steps
    n = n_flick + n_post
    z = PLAN.symbol("z")
    theta0 = ca.MX.sym("theta", LAYOUT.size)
    x0 = ca.MX.sym("x0", model.nx)
    start, window, fscale = ca.MX.sym("start_s"), ca.MX.sym("window_s"), ca.MX.sym("force_scale")
    zv = PLAN.unpack(z)
    dur = zv["duration_s"]
    theta = _theta_of(zv, theta0, start)
    end = start + dur
    t0 = ca.horzcat(
        start + dur * ca.DM(np.arange(n_flick) / n_flick).T,
        end + window * ca.DM(np.arange(n_post) / n_post).T,
    )
    h = ca.horzcat(ca.repmat(dur / n_flick, 1, n_flick), ca.repmat(window / n_post, 1, n_post))
    force = ca.horzcat(ca.repmat(zv["force_N"] * fscale, 1, n_flick), ca.MX.zeros(1, n_post))
    acc = model.step.mapaccum("design_steps", n)
    xs = ca.horzcat(x0, acc(x0, force, force, force, t0, h, ca.repmat(theta, 1, n)))
    rates = model.gyro.map(n + 1)(xs, ca.repmat(theta, 1, n + 1))
    t = ca.horzcat(t0, end + window)
    return ca.Function(
        "design_rates",
        [z, theta0, x0, start, window, fscale],
        [rates, t],
        ["z", "theta", "x0", "start_s", "window_s", "force_scale"],
        ["rates", "t"],
    )


def _slope(rates: ca.MX, t: ca.MX) -> ca.MX:
    """d(rates)/dt at every knot: central differences inside, one-sided at the ends."""
    k = rates.shape[1]
    d = (rates[:, 1:] - rates[:, :-1]) / ca.repmat(t[:, 1:] - t[:, :-1], 3, 1)
    return ca.horzcat(d[:, 0], 0.5 * (d[:, : k - 2] + d[:, 1:]), d[:, -1])


def _knot_weights(t: ca.MX, period: ca.MX) -> ca.MX:
    """Trapezoid share of each knot in the window, in samples (1 x K)."""
    dt = t[:, 1:] - t[:, :-1]
    return 0.5 * (ca.horzcat(0, dt) + ca.horzcat(dt, 0)) / period


@registry_cache(maxsize=16)
def residual_function(ds: DesignStructure) -> ca.Function:
    """``res(z, p, v) -> (r (3K), J (3K x 2n+2), r_fixed (3K))``: the weighted difference
    ``W^(1/2) (rates_a - rates_b)`` at every knot with the models' parameters shifted by ``v``
    (`DesignStructure.v_layout`: a's and b's refitted effect parameters, scaled, and their log force
    scales), its Jacobian to ``v``, and the weights' square roots ``W^(1/2)`` (from the unshifted
    traces).  What the linearised refit and the Gauss-Newton iterations use."""
    rates = rates_function(ds.model, ds.steps)
    z = PLAN.symbol("z")
    p = ds.params.symbol("p")
    pv = ds.params.unpack(p)
    vl = ds.v_layout
    v = vl.symbol("v")
    vv = vl.unpack(v)
    common = (pv["x0"], pv["start_s"], pv["window_s"])

    def trace(theta, select, shift, log_scale):
        return rates(z, theta + ca.mtimes(select, shift), *common, ca.exp(log_scale))

    zero = ca.MX.zeros(ds.n_refit)
    ra0, t = trace(pv["theta_a"], pv["select_a"], zero, 0)
    rb0, _ = trace(pv["theta_b"], pv["select_b"], zero, 0)
    slope = _slope(0.5 * (ra0 + rb0), t)
    var = ca.repmat(pv["noise_rps"] ** 2, 1, ds.n_knots) + (pv["timing_sigma_s"] * slope) ** 2
    sw = ca.vec(ca.sqrt(ca.repmat(_knot_weights(t, pv["period_s"]), 3, 1) / var))
    ra, _ = trace(pv["theta_a"], pv["select_a"], vv["a"], vv["log_scale_a"])
    rb, _ = trace(pv["theta_b"], pv["select_b"], vv["b"], vv["log_scale_b"])
    r = ca.vec(ra - rb) * sw
    return ca.Function(
        "design_residual",
        [z, p, v],
        [r, ca.jacobian(r, v), sw, ra, rb, t],
        ["z", "p", "v"],
        ["r", "jac", "sqrt_weight", "rates_a", "rates_b", "t"],
    )


def refit_prior(ds: DesignStructure, info_a, info_b, truth: str):
    """The prior information of the refit (`DesignStructure.v_layout` order): the first
    recording's about each model's effect parameters, and for the force scales
    `FORCE_SCALE_SIGMA` on the true model's (``truth``: ``"a"`` or ``"b"``; the data's force is
    the flick as the record measured it) and nothing on the other's (a nuisance its fit frees)."""
    n = ds.n_refit
    s_true = 1.0 / FORCE_SCALE_SIGMA**2
    return ca.diagcat(
        info_a,
        info_b,
        ca.DM(s_true if truth == "a" else 0.0),
        ca.DM(s_true if truth == "b" else 0.0),
    ) + REFIT_RIDGE * ca.DM.eye(2 * n + 2)


@registry_cache(maxsize=16)
def separation_function(ds: DesignStructure) -> ca.Function:
    """``sep(z, p) -> (refit (2), fixed, rates_a (3 x K), rates_b (3 x K), t (1 x K))``: the
    separation (module doc) with both models refitted (linearised), a taken as the truth and b
    (``refit[0]``), then b as the truth (``refit[1]``); ``fixed``: with the parameters held;
    chi-square sums over the new recording's samples."""
    res = residual_function(ds)
    z = PLAN.symbol("z")
    p = ds.params.symbol("p")
    pv = ds.params.unpack(p)
    v0 = ca.MX.zeros(ds.v_layout.size)
    r, jac, _, ra, rb, t = res(z, p, v0)
    b = ca.mtimes(jac.T, r)
    fixed = ca.sumsqr(r)
    normal = ca.mtimes(jac.T, jac)
    refit = [
        fixed - ca.dot(b, ca.solve(normal + refit_prior(ds, pv["info_a"], pv["info_b"], truth), b))
        for truth in ("a", "b")
    ]
    return ca.Function(
        "design_separation",
        [z, p],
        [ca.vertcat(*refit), fixed, ra, rb, t],
        ["z", "p"],
        ["refit", "fixed", "rates_a", "rates_b", "t"],
    )

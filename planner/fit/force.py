"""The flick force inside the fit, with its nuisance parameters (spec section 2).

The measured flick force is uncertain: the force-sensitive resistor is only
good to about +-0.1 kg and drifts, and it is sampled at the IMU rate, so the
shape of a 25-45 ms flick between samples is unknown.  The fit therefore
treats the force's magnitude and its timing within about one sample period as
nuisance parameters of the base model (never effects):

* with a ``force_N`` column:
  ``F(t) = force.scale / s * record(c + (t - force.shift_s - lag - c) / s)``, ``lag`` the delay
  of the input effects (``force_lag``), ``s = force.stretch`` a time scale about the record's
  centroid ``c`` (`STRETCH`: the pulse's width, its impulse kept),
  the record a cubic spline through its samples (`RECORD_UPSAMPLING` points per sample
  interval, linear between them); ``force.shift_s`` is bounded by
  one median sample period (a larger shift is the effect ``force_lag``);
* without one: the experiment's rectangular pulse from the flick start to
  the flick end detected in the recording, its magnitude a nuisance
  (``pulse.force_N``).  The magnitude trades off against the roll inertia,
  which the covariance reports as not identifiable when both are free.

Both are evaluated symbolically (CasADi MX) at the three RK4 points of every
integration step, so the nuisances are differentiable decision variables.
For the pulse the force of a step is its mean over the step (exact impulse,
smooth in the edge times); the record is evaluated pointwise (RK4 keeps its
order on a piecewise-linear input).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from kickflip.sensing.cubic_spline import not_a_knot_spline

#: width over which the force record's corners are rounded, s (see `ForceModel._record_at`)
SMOOTHING_S = 1.0e-3
#: points per sample interval at which the cubic spline through the force samples is evaluated
#: (the record is linear between them).  A flick lasts 5-15 samples: linear interpolation of the
#: samples themselves misplaces the impulse of a smooth pulse within the flick by enough to leave
#: the yaw rate (the impulse weighted by the roll angle reached) measurably off
RECORD_UPSAMPLING = 4
#: most relative change of the force record's time scale (``force.stretch``): the pulse's shape
#: between its samples is unknown, and where within the flick its impulse falls sets the yaw and
#: pitch the roll's turning of the force direction gives (a shift moves it, a stretch widens it)
STRETCH = 0.05
#: RK4 evaluation points inside a step: just after the start, middle, just before the end
_POINT_FRACTIONS = (1e-7, 0.5, 1.0 - 1e-7)


@dataclass(frozen=True)
class Nuisance:
    """A nuisance parameter of the base model: name, unit, start value, bounds, scale."""

    name: str
    unit: str
    start: float
    lower: float
    upper: float
    scale: float
    description: str


@dataclass(frozen=True)
class ForceModel:
    """The force input of one recording: the record (or pulse) and its nuisances.

    ``record_t_s``/``record_N``: the support of the force record (samples
    from just before the first to just after the last non-zero sample), or
    ``None`` for the rectangular pulse of the experiment.
    """

    record_t_s: np.ndarray | None
    record_N: np.ndarray | None
    nuisances: tuple[Nuisance, ...]
    #: start value of the flick end (middle of the record's last interval, or the pulse end), s
    record_end_s: float
    #: start of the rectangular pulse (no force record), s
    pulse_start_s: float = 0.0
    #: the record's centroid (its impulse's mean time), s: ``force.stretch`` scales time about it
    record_centre_s: float = 0.0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.nuisances)

    @property
    def has_record(self) -> bool:
        return self.record_t_s is not None

    def flick_end(self, nu: dict, lag):
        """The time the flick ends (``flick_end_s``, the onset of ``rebound``), s.

        With a record it is the nuisance ``force.end_s``, between the last non-zero and the
        first zero sample of the flick (the toe leaves somewhere in that interval; `FitSession`
        moves an integration knot with it, so the step-like rebound onset keeps the cost
        smooth); without one, the pulse's end detected in the recording.  The force lag moves it.
        """
        if self.has_record:
            return nu["force.end_s"] + lag
        return self.record_end_s + lag

    @property
    def end_interval_s(self) -> tuple[float, float] | None:
        """The sample interval holding the flick end (record only), s."""
        if not self.has_record:
            return None
        end = next(n for n in self.nuisances if n.name == "force.end_s")
        return end.lower, end.upper

    def step_forces(
        self, t0_s, h_s, nu: dict[str, ca.MX], lag: ca.MX, reach: tuple[np.ndarray, float] | None = None
    ) -> ca.MX:
        """Force at each step's three RK4 points: MX (3, N) for steps starting at ``t0_s``
        (row vectors, numbers or MX when the grid moves with a nuisance).

        ``reach = (nominal step starts (N,), most time shift s)``: the record is evaluated only on
        the steps that it can reach with a shift (``force.shift_s`` plus the input delay) of at most
        that much; the others carry structural zeros (the same forces, fewer operations), and each
        of its pieces only on the steps it can reach (`_integral`)."""
        if self.has_record:
            n = _row(t0_s).shape[1]
            a, b = 0, n
            bounds = None
            c = self.record_centre_s
            lo_s, hi_s = self.stretch_bounds
            if reach is not None:
                starts, most = np.asarray(reach[0], float), float(reach[1]) + SMOOTHING_S
                longest = float(np.max(np.diff(starts), initial=0.0))
                # a point at t reads the record at c + (t - shift - c) / stretch: the steps whose
                # points can read its support [t_0, t_N] at the largest stretch and shift
                near = np.flatnonzero(
                    (starts >= c + hi_s * (self.record_t_s[0] - c) - most - longest)
                    & (starts <= c + hi_s * (self.record_t_s[-1] - c) + most)
                )
                if len(near):
                    a, b = int(near[0]), int(near[-1]) + 1
                # where each step's points read the record: [start, start + longest step], shifted
                # and stretched at the bounds
                x_lo, x_hi = starts[a:b] - most - c, starts[a:b] + longest + most - c
                corners = [x / st for x in (x_lo, x_hi) for st in (lo_s, hi_s)]
                bounds = (c + np.min(corners, axis=0), c + np.max(corners, axis=0))
            t0w, hw = _row(t0_s)[:, a:b], _row(h_s)[:, a:b]
            stretch = nu["force.stretch"]
            shift = nu["force.shift_s"] + lag
            rows = [
                ca.horzcat(
                    ca.MX(1, a),
                    # scale / stretch: the stretch changes the pulse's width, not its impulse
                    self._record_at(c + (t0w + frac * hw - shift - c) / stretch, 0.0, bounds)
                    * (nu["force.scale"] / stretch),
                    ca.MX(1, n - b),
                )
                for frac in _POINT_FRACTIONS
            ]
            return ca.vertcat(*rows)
        start = self.pulse_start_s + lag
        end = self.record_end_s + lag
        a, h = _row(t0_s), _row(h_s)
        b = a + h
        overlap = ca.fmax(0, ca.fmin(b, end) - ca.fmax(a, start))
        mean = nu["pulse.force_N"] * overlap / h
        return ca.vertcat(mean, mean, mean)

    @property
    def stretch_bounds(self) -> tuple[float, float]:
        """Bounds of ``force.stretch`` (record only)."""
        n = next(n for n in self.nuisances if n.name == "force.stretch")
        return n.lower, n.upper

    def _record_at(
        self, t_s: np.ndarray, shift: ca.MX, bounds: tuple[np.ndarray, np.ndarray] | None = None
    ) -> ca.MX:
        """The record at ``t_s - shift`` (row MX), zero outside its support, with its corners
        rounded: the mean of the piecewise-linear record over a window of ``SMOOTHING_S``.
        ``bounds``: numeric rows between which ``t_s - shift`` stays (None: anywhere).

        The rounding keeps the fit's cost continuously differentiable in the shift (a kink
        of the linear record crossing an RK4 point would give the gradient jumps that make
        Gauss-Newton cycle); it changes the shape only within the unknown between-samples
        part (a fifth of a 200 Hz sample period)."""
        w = SMOOTHING_S
        t = _row(t_s)
        n = t.shape[1]
        if bounds is None:
            bounds = (np.full(n, -np.inf), np.full(n, np.inf))
        lo_b, hi_b = np.asarray(bounds[0], float) - w / 2, np.asarray(bounds[1], float) + w / 2
        hi = self._integral(t - shift + w / 2, (lo_b, hi_b))
        lo = self._integral(t - shift - w / 2, (lo_b, hi_b))
        return (hi - lo) / w

    def _integral(self, tau: ca.MX, bounds: tuple[np.ndarray, np.ndarray]) -> ca.MX:
        """Antiderivative of the piecewise-linear record (N s), elementwise in ``tau`` (a row whose
        entries stay within the numeric rows ``bounds``): each entry sums only the hats of the record
        it can reach (a matrix of them, a row per hat: a few MX operations whatever the record's
        length), plus the areas of the hats it is past."""
        tk = np.asarray(self.record_t_s, float)
        fk = np.asarray(self.record_N, float)
        lo_b, hi_b = bounds
        n = tau.shape[1]
        past = np.zeros(n)
        reach: list[list[int]] = [[] for _ in range(n)]
        for j in range(1, len(tk) - 1):
            if fk[j] == 0.0:
                continue
            past[lo_b >= tk[j + 1]] += fk[j] * (tk[j + 1] - tk[j - 1]) / 2
            for c in np.flatnonzero((hi_b > tk[j - 1]) & (lo_b < tk[j + 1])):
                reach[c].append(j)
        k = max((len(r) for r in reach), default=0)
        if k == 0:
            return ca.MX(ca.DM(past).T)
        # the hats' knots and values (k, n); an unused row is a zero hat of unit width
        left, mid, right, value = np.full((k, n), -1.0), np.zeros((k, n)), np.ones((k, n)), np.zeros((k, n))
        for c, js in enumerate(reach):
            if js:
                j = np.asarray(js)
                m = len(j)
                left[:m, c], mid[:m, c], right[:m, c], value[:m, c] = tk[j - 1], tk[j], tk[j + 1], fk[j]
        a, b = mid - left, right - mid
        x = ca.repmat(tau, k, 1)
        u = ca.fmin(ca.fmax(x - ca.DM(left), 0), ca.DM(a))
        v = ca.fmin(ca.fmax(x - ca.DM(mid), 0), ca.DM(b))
        piece = ca.DM(value) * (u * u / ca.DM(2 * a) + v - v * v / ca.DM(2 * b))
        return ca.sum1(piece) + ca.DM(past).T

    def numeric(self, values: dict[str, float], lag_s: float = 0.0):
        """A numpy force function ``F(t)`` for the given nuisance values (plots, checks)."""
        if self.has_record:
            scale, shift = values["force.scale"], values["force.shift_s"] + lag_s
            stretch, c = values.get("force.stretch", 1.0), self.record_centre_s

            def rounded(t):
                t = np.atleast_1d(np.asarray(t, float))
                at = c + (t - shift - c) / stretch
                out = self._record_at(at, ca.MX(0.0), (at, at))
                return scale / stretch * np.asarray(ca.evalf(out)).ravel()

            return rounded
        start = self.pulse_start_s + lag_s
        end = self.record_end_s + lag_s
        mag = values["pulse.force_N"]
        return lambda t: np.where((np.asarray(t) >= start) & (np.asarray(t) < end), mag, 0.0)


def _row(x):
    """A CasADi row vector from a numpy array (N,) or a CasADi row (1, N)."""
    if isinstance(x, ca.MX | ca.DM):
        return x
    return ca.DM(np.asarray(x, float).ravel()).T


def record_force_model(time_s: np.ndarray, force_N: np.ndarray) -> ForceModel:
    """The force model of a recording with a ``force_N`` column."""
    t = np.asarray(time_s, float)
    f = np.clip(np.asarray(force_N, float), 0.0, None)
    peak = float(f.max()) if len(f) else 0.0
    on = np.flatnonzero(f > 0.02 * peak) if peak > 0 else np.array([], int)
    if len(on) == 0:
        raise ValueError("the force record has no flick (all zero)")
    i0, i1 = max(int(on[0]) - 1, 0), min(int(on[-1]) + 1, len(t) - 1)
    tk = t[i0 : i1 + 1].copy()
    fk = f[i0 : i1 + 1].copy()
    fk[fk < 0.02 * peak] = 0.0
    # pad with zero samples so that every hat function has two neighbours
    dt = float(np.median(np.diff(t)))
    tk = np.concatenate([[tk[0] - dt], tk, [tk[-1] + dt]])
    fk = np.concatenate([[0.0], fk, [0.0]])
    # the flick ends (the toe leaves) between the last non-zero and the first zero sample;
    # start value: the falling edge (last two samples) extrapolated to zero, within that interval
    j = int(np.flatnonzero(fk > 0)[-1])
    t_last, t_zero = float(tk[j]), float(tk[j + 1])
    end = t_zero
    if fk[j - 1] > fk[j] > 0:
        slope = (fk[j] - fk[j - 1]) / (tk[j] - tk[j - 1])
        end = float(np.clip(t_last - fk[j] / slope, t_last, t_zero))
    tk, fk = _spline_through(tk, fk)
    nu = (
        Nuisance("force.scale", "1", 1.0, 0.5, 2.0, 0.1, "force-record magnitude scale"),
        Nuisance("force.shift_s", "s", 0.0, -dt, dt, 1e-3, "sub-sample shift of the force record"),
        Nuisance("force.end_s", "s", end, t_last, t_zero, 1e-3, "time the flick ends (rebound onset)"),
        Nuisance(
            "force.stretch",
            "1",
            1.0,
            1.0 - STRETCH,
            1.0 + STRETCH,
            0.05,
            "time scale of the force record about its centroid (its width, the impulse kept)",
        ),
    )
    centre = float(np.sum(tk * fk) / np.sum(fk))
    return ForceModel(tk, fk, nu, end, record_centre_s=centre)


def _spline_through(tk: np.ndarray, fk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The record ``(tk, fk)`` (zero at both ends) resampled from the cubic spline through it,
    `RECORD_UPSAMPLING` points per interval: zero outside the flick (from the last zero sample
    before it to the first one after it, where the spline would ring) and where the spline dips
    below zero."""
    n = RECORD_UPSAMPLING
    frac = np.arange(n) / n
    fine = np.concatenate([(tk[:-1, None] + np.diff(tk)[:, None] * frac[None, :]).ravel(), tk[-1:]])
    on = np.flatnonzero(fk > 0)
    first, last = tk[on[0] - 1], tk[on[-1] + 1]
    values = np.clip(not_a_knot_spline(tk, fk, fine), 0.0, None)
    values[(fine <= first) | (fine >= last)] = 0.0
    return fine, values


def pulse_force_model(force_N: float, start_s: float, duration_s: float) -> ForceModel:
    """The force model of a recording without a force column: the experiment's pulse, its
    magnitude a nuisance; start and duration are those detected in the recording (held fixed:
    the pulse edges then never move across integration points, so the cost stays smooth)."""
    nu = (Nuisance("pulse.force_N", "N", force_N, 0.05 * force_N, 20 * force_N, force_N, "pulse magnitude"),)
    return ForceModel(None, None, nu, start_s + duration_s, start_s)

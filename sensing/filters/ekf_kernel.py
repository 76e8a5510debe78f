"""The error-state quaternion EKF step, built once in CasADi and run under ``mapaccum``.

State: attitude quaternion ``q`` (body to world, w x y z), gyro bias ``b``
(rad/s, body) and the upper triangle (21 numbers, row by row) of the
covariance ``P`` (6 x 6) of the error state ``(dtheta, db)``, where
``q_true = q (x) exp(dtheta)`` (body-frame rotation error).

One step takes the previous and the current gyro sample (rad/s, already
corrected by the rest bias), the interval ``dt`` (s), the measured gravity
direction ``z`` (unit vector, body), its variance ``r_var`` (rad^2 per
component), ``use`` (1 to apply the accelerometer update, 0 to skip it) and
``q_scale`` multiplying the gyro process noise (saturated samples):

- propagation by the exact rotation of the rotation vector
  ``phi = w_mean dt + (w0 x w1) dt^2 / 12`` (trapezoidal rate plus the coning
  correction): ``q <- q (x) exp(phi)``; ``P <- Phi P Phi^T + Q`` with
  ``Phi = [[R(phi)^T, -dt I], [0, I]]``;
- update with ``h = R(q)^T e_z``, ``H = [[h]x, 0]``, processed as three
  scalar updates (the noise is isotropic), in symmetric form, skipped when the
  innovation is implausibly large (a chi-square-like gate on ``|z - h|^2``);
  after ``reset_s`` seconds of offered-but-rejected updates the tilt variance
  is inflated so that gravity re-levels the estimate (recovery from a gross
  error, e.g. after a flight the gyro could not follow).

The step is written as scalar expressions (about 600 operations).  A chunk of
`CHUNK` steps is one Function (``mapaccum``), compiled to C when a compiler
works (the generated code is a loop around one small step), and evaluated
through CasADi's buffer interface on numpy memory without copies.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from kickflip.dynamics.compiled import compile_if

NP = 21
#: q (4), b (3), P (21), seconds of consecutive rejected updates (1)
NX = 4 + 3 + NP + 1
NY = 7
#: outputs per step with the smoother's data: q, b, phi (3, the propagation rotation vector), dt,
#: the process noise added to the tilt and bias variances (2), the predicted covariance (NP)
NY_SMOOTH = 7 + 3 + 3 + NP
#: steps per compiled chunk (the last chunk is padded with no-op steps); CasADi builds a mapaccum
#: of up to 512 steps in one level, a longer one nests and costs every process more set-up time
#: than the filter takes to run (measured in benchmarks/RESULTS.md, "kickflip estimate")
CHUNK = 512
#: inputs per step: w0 (3), w1 (3), dt, z (3), r_var, use, q_scale
NU = 13

_IDX = {}
for _i in range(6):
    for _j in range(_i, 6):
        _IDX[(_i, _j)] = len(_IDX)


def _pget(p: list, i: int, j: int) -> ca.SX:
    return p[_IDX[(i, j)] if i <= j else _IDX[(j, i)]]


def _qmul(a: list, b: list) -> list:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def _qexp(v: list) -> list:
    th2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    th = ca.sqrt(th2 + 1e-300)
    k = ca.if_else(th > 1e-6, ca.sin(0.5 * th) / th, 0.5 - th2 / 48)
    return [ca.cos(0.5 * th), k * v[0], k * v[1], k * v[2]]


def _normalise(q: list) -> list:
    n = 1 / ca.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [c * n for c in q]


def _rot(q: list) -> list:
    w, x, y, z = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


@lru_cache(maxsize=2)
def step_function(smoother: bool = False) -> ca.Function:
    """``step(x (NX), u (NU), noise (4)) -> (x_next (NX), y)``, ``y = [q, b]`` (7), or with
    ``smoother`` (NY_SMOOTH) also what the backward pass needs of this step: the propagation
    rotation vector ``phi``, ``dt``, the process noise ``qg, qb`` and the predicted covariance.

    ``noise = [gyro noise, rad/s per sample; bias random walk, rad/s/sqrt(s); innovation gate chi2;
    reset_s]``.
    """
    xs = ca.SX.sym("x", NX)
    us = ca.SX.sym("u", NU)
    ns = ca.SX.sym("noise", 4)
    x = [xs[i] for i in range(NX)]
    u = [us[i] for i in range(NU)]
    q, b, p, rejected_s = x[0:4], x[4:7], x[7 : 7 + NP], x[7 + NP]
    w0, w1, dt, z, r_var, use, q_scale = u[0:3], u[3:6], u[6], u[7:10], u[10], u[11], u[12]
    sig_g, sig_b, chi2, reset_s = ns[0], ns[1], ns[2], ns[3]

    # --- propagation
    a0 = [w0[i] - b[i] for i in range(3)]
    a1 = [w1[i] - b[i] for i in range(3)]
    cr = [a0[1] * a1[2] - a0[2] * a1[1], a0[2] * a1[0] - a0[0] * a1[2], a0[0] * a1[1] - a0[1] * a1[0]]
    dt2 = dt * dt / 12
    phi = [0.5 * (a0[i] + a1[i]) * dt + cr[i] * dt2 for i in range(3)]
    dq = _qexp(phi)
    q = _normalise(_qmul(q, dq))
    rs = _rot(dq)
    rt = [[rs[j][i] for j in range(3)] for i in range(3)]  # R^T
    A = [[_pget(p, i, j) for j in range(3)] for i in range(3)]
    B = [[_pget(p, i, 3 + j) for j in range(3)] for i in range(3)]
    C = [[_pget(p, 3 + i, 3 + j) for j in range(3)] for i in range(3)]
    # top rows of Phi P: T1 = R^T A - dt B^T, T2 = R^T B - dt C
    t1 = [[sum(rt[i][k] * A[k][j] for k in range(3)) - dt * B[j][i] for j in range(3)] for i in range(3)]
    t2 = [[sum(rt[i][k] * B[k][j] for k in range(3)) - dt * C[i][j] for j in range(3)] for i in range(3)]
    # Phi P Phi^T: A' = T1 R - dt T2, B' = T2, C' = C
    qg = q_scale * (sig_g * dt) ** 2
    qb = sig_b * sig_b * dt
    pn = {}
    for i in range(3):
        for j in range(i, 3):
            pn[(i, j)] = sum(t1[i][k] * rs[k][j] for k in range(3)) - dt * t2[i][j] + (qg if i == j else 0)
        for j in range(3):
            pn[(i, 3 + j)] = t2[i][j]
    for i in range(3):
        for j in range(i, 3):
            pn[(3 + i, 3 + j)] = C[i][j] + (qb if i == j else 0)
    p = [pn[key] for key in sorted(_IDX, key=_IDX.get)]
    p_pred = p

    # --- accelerometer update: three scalar updates with H_i = row i of [[h]x, 0]
    rq = _rot(q)
    h = [rq[2][0], rq[2][1], rq[2][2]]  # R^T e_z
    skew = [[0, -h[2], h[1]], [h[2], 0, -h[0]], [-h[1], h[0], 0]]
    # innovation gate: skip the update when the measured gravity direction is further from the
    # predicted one than chi2 times its variance (tilt covariance plus measurement noise) allows
    d2 = sum((z[i] - h[i]) ** 2 for i in range(3))
    p_tilt = _pget(p, 0, 0) + _pget(p, 1, 1) + _pget(p, 2, 2)
    offered = use
    use = ca.if_else(d2 < chi2 * (r_var + p_tilt), use, 0)
    # recovery: when gravity has disagreed with the estimate for reset_s seconds of offered
    # updates, the tilt is declared unknown (its variance inflated) so the next update re-levels it
    rejected_s = ca.if_else(use > 0, 0, rejected_s + offered * dt)
    reset = rejected_s > reset_s
    rejected_s = ca.if_else(reset, 0, rejected_s)
    dx = [0.0] * 6
    for m in range(3):
        hr = skew[m]
        ph = [sum(hr[k] * _pget(p, i, k) for k in range(3) if not isinstance(hr[k], int)) for i in range(6)]
        s = sum(hr[k] * ph[k] for k in range(3) if not isinstance(hr[k], int)) + r_var
        innov = z[m] - h[m] - sum(hr[k] * dx[k] for k in range(3) if not isinstance(hr[k], int))
        g = use / s
        dx = [dx[i] + g * ph[i] * innov for i in range(6)]
        p = [p[_IDX[(i, j)]] - g * ph[i] * ph[j] for (i, j) in sorted(_IDX, key=_IDX.get)]
    q = _normalise(_qmul(q, _qexp(dx[0:3])))
    b = [b[i] + dx[3 + i] for i in range(3)]
    for i in range(3):
        p[_IDX[(i, i)]] = p[_IDX[(i, i)]] + ca.if_else(reset, 1.0, 0.0)
    xn = ca.vertcat(*q, *b, *p, rejected_s)
    y = ca.vertcat(*q, *b)
    if smoother:
        y = ca.vertcat(y, *phi, dt, qg, qb, *p_pred)
    return ca.Function("ekf_step", [xs, us, ns], [xn, y], ["x", "u", "noise"], ["xn", "y"])


def chunk_function(steps: int = CHUNK, compiled: bool = True, smoother: bool = False) -> ca.Function:
    """``chunk(x0 (NX), U (NU x steps), noise (4)) -> (Y (NY or NY_SMOOTH x steps), x_last (NX))``,
    ``compiled``: through the disk cache (`dynamics.compiled.compile_if`)."""
    return compile_if(_chunk(steps, smoother), compiled)


@lru_cache(maxsize=4)
def _chunk(steps: int, smoother: bool) -> ca.Function:
    step = step_function(smoother)
    acc = step.mapaccum("ekf_chunk", steps, [0], [0])
    x0 = ca.MX.sym("x0", NX)
    U = ca.MX.sym("U", NU, steps)
    noise = ca.MX.sym("noise", 4)
    X, Y = acc(x0, U, ca.repmat(noise, 1, steps))
    return ca.Function(
        "ekf_run_s" if smoother else "ekf_run",
        [x0, U, noise],
        [Y, X[:, steps - 1]],
        ["x0", "U", "noise"],
        ["Y", "x_last"],
    )


def _qlog_err(qa: list, qb: list) -> list:
    """Rotation vector of ``qa^-1 (x) qb`` (body-frame error of ``qb`` relative to ``qa``), rad."""
    e = _qmul([qa[0], -qa[1], -qa[2], -qa[3]], qb)
    sign = ca.if_else(e[0] < 0, -1.0, 1.0)
    vn = ca.sqrt(e[1] * e[1] + e[2] * e[2] + e[3] * e[3] + 1e-300)
    k = ca.if_else(vn > 1e-9, 2 * ca.atan2(vn, sign * e[0]) / vn, 2.0) * sign
    return [k * e[1], k * e[2], k * e[3]]


def _cholesky_solve(p: list, v: list) -> list:
    """``P^-1 v`` for the symmetric positive definite 6 x 6 ``P`` (upper triangle ``p``)."""
    low = [[None] * 6 for _ in range(6)]
    for j in range(6):
        d = _pget(p, j, j) - sum(low[j][k] * low[j][k] for k in range(j))
        # floor relative to the diagonal: a covariance that rounding left barely definite gives a
        # large but finite correction instead of a nan that the backward pass would carry everywhere
        low[j][j] = ca.sqrt(ca.fmax(d, 1e-12 * _pget(p, j, j) + 1e-300))
        for i in range(j + 1, 6):
            low[i][j] = (_pget(p, i, j) - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    z = [None] * 6
    for i in range(6):
        z[i] = (v[i] - sum(low[i][k] * z[k] for k in range(i))) / low[i][i]
    y = [None] * 6
    for i in reversed(range(6)):
        y[i] = (z[i] - sum(low[k][i] * y[k] for k in range(i + 1, 6))) / low[i][i]
    return y


@lru_cache(maxsize=1)
def smoother_step() -> ca.Function:
    """One backward Rauch-Tung-Striebel step of the error-state filter.

    ``step(s (7) = smoothed [q, b] at k+1, u (NY_SMOOTH) = [filtered q, b at k; phi, dt, qg, qb and
    the predicted covariance P_pred of the step k -> k+1]) -> (s_k, y = s_k)``.

    The predicted nominal state at k+1 is ``q_k (x) exp(phi)``, ``b_k``; the smoothed error
    relative to it, ``e = (log(q_pred^-1 q_s), b_s - b_k)``, maps back through the gain
    ``G = P_k Phi^T P_pred^-1``.  As ``P_pred = Phi P_k Phi^T + Q`` (``Q`` diagonal),
    ``G e = Phi^-1 (e - Q P_pred^-1 e)`` with ``Phi^-1 = [[R, dt R], [0, I]]`` (``R`` the rotation
    of ``phi``): one Cholesky solve, no stored gain matrix."""
    ss = ca.SX.sym("s", 7)
    us = ca.SX.sym("u", NY_SMOOTH)
    qs, bs = [ss[i] for i in range(4)], [ss[4 + i] for i in range(3)]
    qf, bf = [us[i] for i in range(4)], [us[4 + i] for i in range(3)]
    phi = [us[7 + i] for i in range(3)]
    dt, qg, qb = us[10], us[11], us[12]
    p_pred = [us[13 + i] for i in range(NP)]
    dq = _qexp(phi)
    q_pred = _normalise(_qmul(qf, dq))
    err = _qlog_err(q_pred, qs) + [bs[i] - bf[i] for i in range(3)]
    y = _cholesky_solve(p_pred, err)
    v = [err[i] - (qg if i < 3 else qb) * y[i] for i in range(6)]
    r = _rot(dq)
    w = [v[i] + dt * v[3 + i] for i in range(3)]
    dx = [sum(r[i][k] * w[k] for k in range(3)) for i in range(3)] + v[3:6]
    q = _normalise(_qmul(qf, _qexp(dx[0:3])))
    b = [bf[i] + dx[3 + i] for i in range(3)]
    sn = ca.vertcat(*q, *b)
    return ca.Function("ekf_smooth_step", [ss, us], [sn, sn])


def smoother_chunk(steps: int = CHUNK, compiled: bool = True) -> ca.Function:
    """``chunk(s (7), U (NY_SMOOTH x steps)) -> (Y (7 x steps), s_last (7))``: ``steps`` backward
    steps (`smoother_step`) from the smoothed state ``s``, in the order of ``U``'s columns (the
    caller hands them latest first); ``compiled`` through the disk cache."""
    return compile_if(_smoother_chunk(steps), compiled)


@lru_cache(maxsize=4)
def _smoother_chunk(steps: int) -> ca.Function:
    acc = smoother_step().mapaccum("ekf_smooth_chunk", steps, [0], [0])
    s0 = ca.MX.sym("s0", 7)
    U = ca.MX.sym("U", NY_SMOOTH, steps)
    S, Y = acc(s0, U)
    return ca.Function("ekf_smooth_run", [s0, U], [Y, S[:, steps - 1]])


@lru_cache(maxsize=1)
def strapdown_step() -> ca.Function:
    """``step(q (4), u (10) = [w0, w1, dt, a]) -> (q_next, y (7) = [q_next, R(q_next) a])``:
    gyro-only propagation (as in the filter) and the accelerometer turned into that frame."""
    qs = ca.SX.sym("q", 4)
    us = ca.SX.sym("u", 10)
    q = [qs[i] for i in range(4)]
    u = [us[i] for i in range(10)]
    w0, w1, dt, a = u[0:3], u[3:6], u[6], u[7:10]
    cr = [w0[1] * w1[2] - w0[2] * w1[1], w0[2] * w1[0] - w0[0] * w1[2], w0[0] * w1[1] - w0[1] * w1[0]]
    phi = [0.5 * (w0[i] + w1[i]) * dt + cr[i] * dt * dt / 12 for i in range(3)]
    q = _normalise(_qmul(q, _qexp(phi)))
    r = _rot(q)
    af = [sum(r[i][k] * a[k] for k in range(3)) for i in range(3)]
    return ca.Function("strapdown_step", [qs, us], [ca.vertcat(*q), ca.vertcat(*q, *af)])


def strapdown_chunk(steps: int = CHUNK, compiled: bool = True) -> ca.Function:
    """``chunk(q0 (4), U (10 x steps)) -> (Y (7 x steps), q_last (4))``, ``compiled`` through the
    disk cache."""
    return compile_if(_strapdown_chunk(steps), compiled)


@lru_cache(maxsize=4)
def _strapdown_chunk(steps: int) -> ca.Function:
    acc = strapdown_step().mapaccum("strapdown_chunk", steps, [0], [0])
    q0 = ca.MX.sym("q0", 4)
    U = ca.MX.sym("U", 10, steps)
    Q, Y = acc(q0, U)
    return ca.Function("strapdown_run", [q0, U], [Y, Q[:, steps - 1]])


def _run_chunks(
    fn: ca.Function, x0: np.ndarray, inputs: np.ndarray, extra: list[np.ndarray], ny: int, pad_row: np.ndarray
) -> np.ndarray:
    """Evaluate a chunk function ``(x0, U, *extra) -> (Y, x_last)`` over all rows of ``inputs``
    through CasADi's buffer interface: full chunks read and write the numpy arrays in place, the
    last, partial one goes through padded buffers (padding rows are no-ops)."""
    n = len(inputs)
    inputs = np.ascontiguousarray(inputs, float)
    buf, evaluate = fn.buffer()
    x = np.array(x0, float)
    x_last = np.zeros_like(x)
    out = np.empty((n, ny))
    # CasADi matrices are column-major: a (nu x CHUNK) matrix is a C-contiguous (CHUNK, nu) array
    buf.set_arg(0, memoryview(x))
    for i, e in enumerate(extra):
        buf.set_arg(2 + i, memoryview(e))
    buf.set_res(1, memoryview(x_last))
    for s in range(0, n, CHUNK):
        m = min(CHUNK, n - s)
        if m == CHUNK:
            u, y = inputs[s : s + m], out[s : s + m]
        else:
            u, y = np.empty((CHUNK, inputs.shape[1])), np.empty((CHUNK, ny))
            u[:m] = inputs[s:]
            u[m:] = pad_row
        buf.set_arg(1, memoryview(u))
        buf.set_res(0, memoryview(y))
        evaluate()
        if m < CHUNK:
            out[s:] = y[:m]
        x[:] = x_last  # padding steps change nothing: the state after the m real steps
    return out


def run(
    x0: np.ndarray, inputs: np.ndarray, noise: tuple[float, float, float, float], compiled: bool = True
) -> np.ndarray:
    """Run the filter from state ``x0`` over ``inputs`` (N, NU); returns ``[q, b]`` after each step (N, 7)."""
    pad = np.zeros(NU)
    pad[9] = 1.0  # z = e_z, r_var = 1, dt = 0, use = 0: a no-op step
    pad[10] = 1.0
    noise_v = np.array(noise, float)
    return _run_chunks(chunk_function(CHUNK, compiled), x0, np.asarray(inputs, float), [noise_v], NY, pad)


def run_smoothed(
    x0: np.ndarray, inputs: np.ndarray, noise: tuple[float, float, float, float], compiled: bool = True
) -> np.ndarray:
    """The filter forward, then the Rauch-Tung-Striebel pass backward: the smoothed ``[q, b]`` at every
    step (N, 7), each using the whole recording (offline analysis)."""
    pad = np.zeros(NU)
    pad[9] = 1.0
    pad[10] = 1.0
    fwd = _run_chunks(
        chunk_function(CHUNK, compiled, True),
        x0,
        np.asarray(inputs, float),
        [np.array(noise, float)],
        NY_SMOOTH,
        pad,
    )
    n = len(fwd)
    out = np.empty((n, NY))
    out[-1] = fwd[-1, 0:NY]
    if n < 2:
        return out
    # backward step k (k = n-2 ... 0) combines the filtered state at k with the propagation data of
    # the step k -> k+1; the steps run latest first, so their inputs are handed over reversed
    steps = np.hstack([fwd[:-1, 0:NY], fwd[1:, NY:]])[::-1]
    # padding (after the earliest step, its output dropped): identity quaternion, P_pred = I
    pad = np.zeros(NY_SMOOTH)
    pad[0] = 1.0
    for i in range(6):
        pad[13 + _IDX[(i, i)]] = 1.0
    fn = smoother_chunk(CHUNK, compiled)
    out[:-1] = _run_chunks(fn, out[-1], steps, [], NY, pad)[::-1]
    return out


def run_strapdown(q0: np.ndarray, inputs: np.ndarray, compiled: bool = True) -> np.ndarray:
    """Gyro-only quaternions and the accelerometer in their frame: inputs (N, 10) = [w0, w1, dt, a],
    returns (N, 7) = [q, R(q) a]."""
    return _run_chunks(strapdown_chunk(CHUNK, compiled), q0, np.asarray(inputs, float), [], 7, np.zeros(10))

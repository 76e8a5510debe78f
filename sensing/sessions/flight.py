"""Free flight: where the board's centre of mass falls freely, and where the sensor sits.

In free flight no force but gravity acts, so the specific force at the centre
of mass is zero.  The sensor sits at ``r`` from the centre of mass and reads
the lever-arm terms

    f = dw/dt x r + w x (w x r) = A(w, dw/dt) r,    A = [dw/dt]x + [w]x [w]x

(body frame).  On the ground the specific force is about 1 g (the ground holds
the board against gravity) and no ``r`` explains it.

- `free_fall_score`: over a short sliding window, the least-squares ``r`` of
  the window (bounded by a ridge to the size of a board) and the RMS of what
  it leaves; about the sensor noise in free flight whatever ``r`` is.  All
  windows at once from cumulative sums of ``A^T A``, ``A^T f`` and ``|f|^2``.
- `sensor_position`: one ``r`` for the whole recording by weighted least
  squares over the flights (exact there) and the scoop before each flight
  (the feet press on the deck there, so it counts with a loose weight; it is
  what fixes ``r`` along the board when every flight spins about x).
- `centre_of_mass_force`: the specific force with the lever-arm terms of a
  given ``r`` removed.
- `torque_free_residual`: free flight is torque-free as well: the angular
  acceleration the gyro shows against Euler's torque-free one (the detector
  ends a flight at its last torque-free sample: in a landing impact the
  lever-arm terms of the impact's own angular acceleration can make the specific
  force look free for a sample or two; the torque cannot).
"""

from __future__ import annotations

import numpy as np

from kickflip.dynamics.model import GRAVITY_MPS2

#: sliding window of the free-fall score, s (at least 3 samples)
SCORE_WINDOW_S = 0.04
#: ridge of the window's fit: an ``r`` of this length costs as much as 1 g of misfit, m (a board is
#: shorter: the ridge only keeps windows without rotation from fitting gravity)
RIDGE_LENGTH_M = 2.0
#: the lever-arm terms from sampled, filtered gyro rates are uncertain by this share of their size
#: (a few ms of filter delay and finite differences in a tumble at 2000 deg/s): `free_fall_force`
#: scales the force by ``1 + LEVER_ERROR |A r|``
LEVER_ERROR = 0.08
#: weights of `sensor_position`: flight samples, scoop samples (g)
FLIGHT_SIGMA_G = 0.03
SCOOP_SIGMA_G = 0.5
#: `sensor_position`: reweighting rounds and the Huber threshold, in sigmas
ROBUST_ITERATIONS = 3
HUBER_K = 2.0


#: `torque_free_residual`'s allowance, a share of ``|w|^2``: finite differences over a sample spacing
#: ``h`` of a torque-free precession at ``|w|`` are off by about ``(|w| h)^2 / 6`` of ``|w|^2``
#: (central) and ``|w| h / 2`` (one-sided; the smallest of the three is taken), the low-pass filter's
#: lag and a board inertia misstated by its trucks by a few hundredths; under 0.1 at 100 Hz and
#: 2000 deg/s
TORQUE_FREE_SHARE = 0.5
#: ... and a floor, rad/s^2: well above the gyro noise differentiated over a sample spacing (a few
#: rad/s^2 at 400 Hz), below what a landing impact gives (a torque of newton metres: RESULTS.md,
#: "Street flicks", for the impacts of the street-flip generator)
TORQUE_FREE_FLOOR_RPS2 = 50.0


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (N, 3, 3) of vectors (N, 3)."""
    z = np.zeros(len(v))
    x, y, w = v[:, 0], v[:, 1], v[:, 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], 1)


def angular_acceleration(time_s: np.ndarray, omega_rps: np.ndarray) -> np.ndarray:
    """dw/dt (N, 3), rad/s^2, second-order differences on the (uneven) time stamps."""
    if len(time_s) < 3:
        return np.zeros_like(omega_rps)
    return np.gradient(omega_rps, time_s, axis=0)


def one_sided_accelerations(time_s: np.ndarray, omega_rps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dw/dt from the interval before and the interval after each sample (N, 3) each, rad/s^2.

    At the edge of a flight the central difference mixes in the impact on the other side;
    one of the two one-sided differences stays inside the flight."""
    d = np.diff(omega_rps, axis=0) / np.diff(time_s)[:, None]
    back = np.vstack([d[:1], d])
    ahead = np.vstack([d, d[-1:]])
    return back, ahead


def torque_free_residual(time_s: np.ndarray, omega_rps: np.ndarray, inertia_kgm2) -> np.ndarray:
    """How far the measured angular acceleration (board axes, rad/s^2) strays from torque-free
    rotation, ``|dw/dt + I^-1 (w x I w)|`` (N,), relative to its allowance
    ``TORQUE_FREE_SHARE |w|^2 + TORQUE_FREE_FLOOR_RPS2``: at most 1 in free flight.  The smallest
    over the central and the two one-sided estimates of dw/dt (a flight's first and last samples
    judged on their own), principal inertia ``inertia_kgm2`` (3,)."""
    out = np.full(len(time_s), np.inf)
    if len(time_s) < 2:
        return out
    inertia = np.asarray(inertia_kgm2, float)
    free = -np.cross(omega_rps, inertia * omega_rps) / inertia
    allowance = TORQUE_FREE_SHARE * np.einsum("ni,ni->n", omega_rps, omega_rps) + TORQUE_FREE_FLOOR_RPS2
    for wd in (angular_acceleration(time_s, omega_rps), *one_sided_accelerations(time_s, omega_rps)):
        out = np.minimum(out, np.linalg.norm(wd - free, axis=1) / allowance)
    return out


def free_fall_force(
    time_s: np.ndarray,
    omega_rps: np.ndarray,
    acc_g: np.ndarray,
    r_m: np.ndarray,
    saturated: np.ndarray | None = None,
) -> np.ndarray:
    """|specific force at the centre of mass| (N,), g, relative to its uncertainty
    ``1 + LEVER_ERROR |A r|``: the smallest over three estimates of dw/dt, the central difference
    (second order: inside a flight sampled at 100 Hz, where a tre flip's precession changes the
    rates by hundreds of deg/s a sample, the one-sided ones are off by several g of ``dw/dt x r``)
    and the two one-sided ones (so that a flight's first and last samples are judged on their
    own, without the impact on the other side).
    ``saturated`` (N, 3): axes read at full scale, which bound the force (`clipped_residual`)."""
    out = np.full(len(time_s), np.inf)
    if len(time_s) < 2:
        return out
    for wd in (angular_acceleration(time_s, omega_rps), *one_sided_accelerations(time_s, omega_rps)):
        lever_g = lever_force(omega_rps, wd, r_m) / GRAVITY_MPS2
        fc = acc_g - lever_g
        if saturated is not None:
            fc = clipped_residual(fc, acc_g, saturated)
        size = np.linalg.norm(lever_g, axis=1)
        out = np.minimum(out, np.linalg.norm(fc, axis=1) / (1.0 + LEVER_ERROR * size))
    return out


def clipped_residual(fc_g: np.ndarray, acc_g: np.ndarray, saturated: np.ndarray) -> np.ndarray:
    """The centre of mass's specific force (N, 3), g, with saturated accelerometer axes read as
    bounds: a clipped axis only says the true reading lies at or beyond full scale, so there the
    force counts only where the lever-arm terms fall short of the reading (a clipped impact on
    the ground still counts in full; a fast tumble whose lever-arm terms pass full scale does
    not)."""
    beyond = saturated & (np.sign(acc_g) * fc_g < 0.0)
    return np.where(beyond, 0.0, fc_g)


def smooth_force(time_s: np.ndarray, acc_g: np.ndarray, spacing_s: float | None = None) -> np.ndarray:
    """How far the specific force (g) strays from a straight line through its neighbours (N,),
    relative to ``1 + |f|``: small in torque-free flight, where the lever-arm terms change slowly
    and smoothly, whatever their size; large on the ground (vibration) and at impacts.  Each
    sample takes the smallest of the three triples it belongs to (the flight's first and last
    samples are judged with their neighbours inside the flight).

    A smooth signal strays from the chord through its neighbours by its curvature times the
    square of the sample spacing: with ``spacing_s`` the deviation is divided by
    ``max(1, (h / spacing_s)^2)``, ``h`` the triple's mean spacing (a tumble's lever-arm terms
    sampled at 100 Hz, held rows left out, stray from the chord by several times what they do at
    400 Hz; riding vibration and impacts, aliased at any rate, stay rough)."""
    n = len(time_s)
    if n < 3:
        return np.full(n, np.inf)
    t0, t1, t2 = time_s[:-2], time_s[1:-1], time_s[2:]
    w = ((t1 - t0) / (t2 - t0))[:, None]
    line = acc_g[:-2] + w * (acc_g[2:] - acc_g[:-2])
    spacing = 1.0 if spacing_s is None else np.maximum(1.0, (0.5 * (t2 - t0) / spacing_s) ** 2)
    dev = np.linalg.norm(acc_g[1:-1] - line, axis=1) / (1.0 + np.linalg.norm(acc_g[1:-1], axis=1)) / spacing
    centred = np.concatenate([[np.inf], dev, [np.inf]])
    return np.minimum(np.minimum(centred, np.roll(centred, 1)), np.roll(centred, -1))


def lever_matrices(omega_rps: np.ndarray, omega_dot: np.ndarray) -> np.ndarray:
    """``A`` (N, 3, 3) with lever-arm specific force ``A @ r``, m/s^2 per m."""
    # [w]x [w]x = w w^T - |w|^2 I, without the batched 3x3 product
    ww = omega_rps[:, :, None] * omega_rps[:, None, :]
    return skew(omega_dot) + ww - np.einsum("ni,ni->n", omega_rps, omega_rps)[:, None, None] * np.eye(3)


def lever_force(omega_rps: np.ndarray, omega_dot: np.ndarray, r_m: np.ndarray) -> np.ndarray:
    """``A @ r`` (N, 3), m/s^2, for one ``r``: ``dw/dt x r + w x (w x r)`` without the matrices."""
    r = np.asarray(r_m, float)
    return np.cross(omega_dot, r) + np.cross(omega_rps, np.cross(omega_rps, r))


def centre_of_mass_force(acc_g: np.ndarray, lever: np.ndarray, r_m: np.ndarray) -> np.ndarray:
    """Specific force at the centre of mass (N, 3), g: the reading minus ``A r``."""
    return acc_g - (lever @ np.asarray(r_m, float)) / GRAVITY_MPS2


def _window_sums(x: np.ndarray, half: int) -> np.ndarray:
    """Sum over ``[k - half, k + half]`` along axis 0 (cumulative sums)."""
    c = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])
    n = len(x)
    idx = np.arange(n)
    return c[np.minimum(idx + half + 1, n)] - c[np.maximum(idx - half, 0)]


def free_fall_score(
    time_s: np.ndarray, acc_g: np.ndarray, lever: np.ndarray, saturated: np.ndarray | None = None
) -> np.ndarray:
    """RMS specific force (g) a window's own best ``r`` cannot explain, per sample, relative to
    the uncertainty of the lever-arm terms (``1 + LEVER_ERROR`` times the window's RMS force);
    saturated accelerometer axes (``saturated`` (N, 3)) are left out of the window's fit."""
    n = len(time_s)
    if n < 3:
        return np.full(n, np.inf)
    period = float(np.median(np.diff(time_s)))
    half = max(1, int(round(SCORE_WINDOW_S / period / 2)))
    m = np.ones((n, 3)) if saturated is None else (~saturated).astype(float)
    f = acc_g * GRAVITY_MPS2 * m
    ata = _window_sums(np.einsum("nji,nj,njk->nik", lever, m, lever), half)
    atf = _window_sums(np.einsum("nji,nj->ni", lever, f), half)
    ff = _window_sums(np.einsum("ni,ni->n", f, f), half)
    count = np.maximum(_window_sums(m.sum(axis=1) / 3.0, half), 1.0 / 3.0)
    ridge = count * (GRAVITY_MPS2 / RIDGE_LENGTH_M) ** 2
    r = np.linalg.solve(ata + ridge[:, None, None] * np.eye(3), atf[..., None])[..., 0]
    res = ff - 2 * np.einsum("ni,ni->n", r, atf) + np.einsum("ni,nij,nj->n", r, ata, r)
    size = np.sqrt(ff / count) / GRAVITY_MPS2  # about |A r| in free fall
    return np.sqrt(np.maximum(res, 0.0) / count) / GRAVITY_MPS2 / (1.0 + LEVER_ERROR * size)


def sensor_position(
    acc_g: np.ndarray,
    lever: np.ndarray,
    flight: np.ndarray,
    scoop: np.ndarray,
    limit_m: np.ndarray,
    saturated: np.ndarray | None = None,
) -> np.ndarray:
    """Weighted least-squares ``r`` (m) from flight and scoop samples, clipped to ``limit_m``;
    saturated accelerometer axes (``saturated`` (N, 3)) left out."""
    f = acc_g * GRAVITY_MPS2
    w = np.where(flight, 1 / FLIGHT_SIGMA_G**2, 0.0) + np.where(scoop & ~flight, 1 / SCOOP_SIGMA_G**2, 0.0)
    use = w > 0
    if not use.any():
        return np.zeros(3)
    m = np.ones((int(use.sum()), 3)) if saturated is None else (~saturated[use]).astype(float)
    a, fu, sigma = lever[use], f[use], GRAVITY_MPS2 / np.sqrt(w[use])
    huber = np.ones(len(a))
    for _ in range(ROBUST_ITERATIONS + 1):
        ww = (w[use] * huber)[:, None] * m
        ata = np.einsum("nj,nji,njk->ik", ww, a, a)
        atf = np.einsum("nj,nji,nj->i", ww, a, fu)
        # a weak pull towards the centre keeps unobservable components at zero
        ridge = 1e-6 * np.trace(ata) / 3 + 1e-9
        r = np.linalg.solve(ata + ridge * np.eye(3), atf)
        # Huber weights: a sample its noise cannot explain (a flight's ragged edge, a foot still
        # on the deck) counts as if it lay at HUBER_K sigma
        misfit = np.linalg.norm((fu - a @ r) * m, axis=1) / sigma
        huber = np.minimum(1.0, HUBER_K / np.maximum(misfit, 1e-12))
    return np.clip(r, -limit_m, limit_m)

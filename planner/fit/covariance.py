"""Uncertainty of fitted parameters from the Gauss-Newton covariance.

With weighted residuals ``r = (model - measured) / sigma`` and their Jacobian
``J`` with respect to the free parameters (on the converged trajectory), the
covariance is ``C = (J^T J)^-1`` (the sigmas are already in ``r``).  When the
model does not reach the noise (reduced chi-square ``s^2 = SSR/(n - p) > 1``)
the covariance is multiplied by ``s^2`` (Birge ratio), so an incomplete model
reports wider, not falsely tight, errors.

A nuisance held fixed at an uncertain value (the flick end, known only to lie
in one sample interval) enters as a *consider* parameter: its uncertainty is
propagated to the fitted parameters through their sensitivity to it.

Identifiability is read off the eigen-structure of ``J^T J`` after scaling it
to unit diagonal (a correlation-like matrix, independent of units): an
eigenvalue below ``IDENT_RTOL`` times the largest is a combination of
parameters this recording cannot tell apart; the parameters with the largest
components of its eigenvector are named.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: relative eigenvalue below which a parameter combination is reported as not identifiable
#: (a condition number of 1e8 on the unit-diagonal information matrix: standard errors would be
#: 1e4 times those of the best-determined combination)
IDENT_RTOL = 1e-8
#: |correlation| above which a pair is reported as strongly correlated
STRONG_CORRELATION = 0.995


@dataclass(frozen=True)
class Covariance:
    """Standard errors (natural units), correlation matrix and identifiability of free parameters."""

    names: tuple[str, ...]
    stderr: np.ndarray
    correlation: np.ndarray
    condition: float
    stderr_scale: float
    warnings: tuple[str, ...]


def gauss_newton_covariance(
    jac: np.ndarray,
    names: tuple[str, ...],
    ssr: float,
    n_residuals: int,
    consider_jac: np.ndarray | None = None,
    consider_sigma: np.ndarray | None = None,
) -> Covariance:
    """Covariance of the parameters ``names`` from the weighted residual Jacobian ``jac`` (n x p).

    ``consider_jac`` (n x c) and ``consider_sigma`` (c,): parameters held fixed at uncertain
    values (a "consider" covariance): their uncertainty propagates to the estimates through
    the sensitivity ``S = -(J^T J)^-1 J^T J_c``, adding ``S diag(sigma_c^2) S^T``."""
    p = len(names)
    if p == 0:
        return Covariance((), np.zeros(0), np.zeros((0, 0)), 1.0, 1.0, ())
    info = jac.T @ jac
    d = np.sqrt(np.clip(np.diag(info), 0.0, None))
    warnings: list[str] = []
    dead = d <= 1e-12 * max(float(d.max()), 1e-300)
    for i in np.flatnonzero(dead):
        warnings.append(
            f"{names[i]} is not identifiable from this recording (the gyro rates do not depend on it here)"
        )
    dsafe = np.where(dead, 1.0, d)
    unit = info / np.outer(dsafe, dsafe)
    evals, evecs = np.linalg.eigh(unit)
    lmax = float(max(evals.max(), 1e-300))
    condition = float(lmax / max(evals.min(), 1e-300))
    for k in np.flatnonzero(evals < IDENT_RTOL * lmax):
        v = evecs[:, k]
        if np.all(np.abs(v[~dead]) < 1e-6):
            continue
        order = [i for i in np.argsort(-np.abs(v)) if abs(v[i]) > 0.2 and not dead[i]]
        if len(order) >= 2:
            combo = " + ".join(f"{v[i]:+.2f}*{names[i]}" for i in order)
            warnings.append(
                f"not identifiable from this recording: {', '.join(names[i] for i in order)} "
                f"trade off against each other (combination {combo} in relative units, "
                f"relative information {evals[k] / lmax:.1e}); fix one of them"
            )
    inv = np.linalg.pinv(unit, rcond=IDENT_RTOL)
    dof = max(n_residuals - p, 1)
    s2 = float(ssr / dof)
    scale = float(np.sqrt(max(s2, 1.0)))
    cov = inv / np.outer(dsafe, dsafe) * scale**2
    if consider_jac is not None and consider_jac.size:
        sens = -(inv / np.outer(dsafe, dsafe)) @ (jac.T @ consider_jac)
        cov = cov + sens @ np.diag(np.asarray(consider_sigma, float) ** 2) @ sens.T
    var = np.diag(cov)
    stderr = np.sqrt(np.clip(var, 0.0, None))
    sd = np.sqrt(np.clip(var, 1e-300, None))
    corr = cov / np.outer(sd, sd)
    bad = dead.copy()
    for k in np.flatnonzero(evals < IDENT_RTOL * lmax):
        bad |= np.abs(evecs[:, k]) > 0.2
    stderr = np.where(bad, np.inf, stderr)
    corr[bad, :] = np.nan
    corr[:, bad] = np.nan
    np.fill_diagonal(corr, 1.0)
    for i in range(p):
        for j in range(i + 1, p):
            if not (bad[i] or bad[j]) and abs(corr[i, j]) > STRONG_CORRELATION:
                warnings.append(
                    f"{names[i]} and {names[j]} are strongly correlated ({corr[i, j]:+.3f}): "
                    "this recording determines mainly a combination of them"
                )
    return Covariance(tuple(names), stderr, corr, condition, scale, tuple(warnings))

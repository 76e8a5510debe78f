"""Uncertainty of fitted parameters from the Gauss-Newton covariance.

With weighted residuals ``r = (model - measured) / sigma`` and their Jacobian
``J`` with respect to the free parameters (on the converged trajectory), the
covariance is ``C = (J^T J)^-1`` (the sigmas are already in ``r``).  When the
model does not reach the noise (reduced chi-square ``s^2 = SSR/(n - p) > 1``)
the covariance is multiplied by ``s^2`` (Birge ratio), so an incomplete model
reports wider, not falsely tight, errors.

Several recordings fitted together (`planner.fit.joint`) each have their own noise estimate:
``row_groups`` gives each recording's rows and degrees of freedom, each gets its own factor
``s_g^2 = max(1, SSR_g / dof_g)``, and the covariance is the sandwich
``C = A^-1 (sum_g s_g^2 J_g^T J_g) A^-1`` with ``A = J^T J`` (the weights of the fit are the rest
noise; the sandwich is the covariance of that estimator when recording g's residuals are
``s_g`` times noisier than its weights say).  With one group it is ``s^2 A^-1``, as above.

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

from collections.abc import Sequence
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
    #: each row group's factor ``s_g`` (with ``row_groups``), else empty
    group_scales: tuple[float, ...] = ()


def gauss_newton_covariance(
    jac: np.ndarray,
    names: tuple[str, ...],
    ssr: float,
    n_residuals: int,
    consider_jac: np.ndarray | None = None,
    consider_sigma: np.ndarray | None = None,
    row_groups: Sequence[tuple[slice, float, float]] | None = None,
    subject: str = "this recording",
) -> Covariance:
    """Covariance of the parameters ``names`` from the weighted residual Jacobian ``jac`` (n x p).

    ``consider_jac`` (n x c) and ``consider_sigma`` (c,): parameters held fixed at uncertain
    values (a "consider" covariance): their uncertainty propagates to the estimates through
    the sensitivity ``S = -(J^T J)^-1 J^T J_c``, adding ``S diag(sigma_c^2) S^T``.
    ``row_groups``: ``(rows, SSR, dof)`` of each recording of a joint fit, each with its own factor
    (module docstring); ``ssr``/``n_residuals`` are then those of all rows.  ``subject`` names
    the data in the warnings."""
    p = len(names)
    if p == 0:
        return Covariance((), np.zeros(0), np.zeros((0, 0)), 1.0, 1.0, ())
    info = jac.T @ jac
    d = np.sqrt(np.clip(np.diag(info), 0.0, None))
    warnings: list[str] = []
    dead = d <= 1e-12 * max(float(d.max()), 1e-300)
    for i in np.flatnonzero(dead):
        warnings.append(
            f"{names[i]} is not identifiable from {subject} (the gyro rates do not depend on it here)"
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
                f"not identifiable from {subject}: {', '.join(names[i] for i in order)} "
                f"trade off against each other (combination {combo} in relative units, "
                f"relative information {evals[k] / lmax:.1e}); fix one of them"
            )
    inv = np.linalg.pinv(unit, rcond=IDENT_RTOL)
    dof = max(n_residuals - p, 1)
    s2 = float(ssr / dof)
    scale = float(np.sqrt(max(s2, 1.0)))
    group_scales: tuple[float, ...] = ()
    if row_groups is None:
        cov = inv / np.outer(dsafe, dsafe) * scale**2
    else:
        # the sandwich A^-1 (sum_g s_g^2 J_g^T J_g) A^-1, in the unit-diagonal scaling of A
        a_inv = inv / np.outer(dsafe, dsafe)
        meat = np.zeros((p, p))
        factors = []
        for rows, ssr_g, dof_g in row_groups:
            s_g2 = max(float(ssr_g) / max(float(dof_g), 1.0), 1.0)
            factors.append(float(np.sqrt(s_g2)))
            jg = jac[rows]
            meat += s_g2 * (jg.T @ jg)
        cov = a_inv @ meat @ a_inv
        group_scales = tuple(factors)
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
                    f"{subject} {'determine' if subject.startswith('these') else 'determines'} mainly a "
                    "combination of them"
                )
    return Covariance(tuple(names), stderr, corr, condition, scale, tuple(warnings), group_scales)

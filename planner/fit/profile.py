"""Start values of switch and timing parameters: a profile over a grid of the time, the rest fitted.

The fit's cost is multimodal in a time that switches the dynamics (table_contact's release: the
pitch acceleration held at zero until then) or moves the input (the force lag): a local solve
that starts in the wrong basin stops there, with the force nuisances pulled the wrong way to
make up for the time.  So such a time is profiled before the fit: on a grid of its values, the
other free parameters (force nuisances, other effects) are fitted to the data, and the fit
starts from the grid point with the lowest profiled cost, with those values.

The profiled cost is the equation error of the multiple-shooting NLP: its continuity gaps with
every node at the measured state (rates as measured, attitude integrated from them), rate
components weighted by the noise.  Each gap is one sample interval's integration from measured
data, so the cost is nearly quadratic in the parameters (a few Gauss-Newton steps converge from
any start) and sharp in the time (a release a sample early or late leaves one interval's pitch
acceleration unexplained), while single shooting at a poor force scale or shift diverges over
the flight and hides the time.  One batched call evaluates every grid point (``map``), with the
compiled interval Jacobian of `planner.fit.shooting` when there is one.  The local NLP then
refines the time with the rest, from inside the right basin.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: Gauss-Newton iterations of the profile at each grid point
PROFILE_ITERATIONS = 3
#: Levenberg-Marquardt damping of those steps, relative to the diagonal of J^T J
DAMPING = 1e-3


def profile_grid(
    batch: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
    z_grid: np.ndarray,
    other: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The profiled cost at each grid point and its parameter vector.

    ``batch(Z, jacobian)`` returns the weighted gaps ``R`` (m, G) and their Jacobians ``J``
    (G, m, nz) of the columns of ``Z`` (nz, G), ``J`` only when asked for (the last evaluation
    needs the costs alone); ``other`` are the rows of ``z`` fitted at each point (within
    ``lo``/``hi``), the rest held at their values in ``z_grid``.  Returns ``(cost (G,), Z (nz, G))``:
    the lowest cost seen at each point and where it was seen."""
    z = np.array(z_grid, float)
    best_z = z.copy()
    best = np.full(z.shape[1], np.inf)
    for it in range(PROFILE_ITERATIONS + 1):
        r, jac = batch(z, it < PROFILE_ITERATIONS and len(other) > 0)
        cost = np.sum(r * r, axis=0)
        better = np.isfinite(cost) & (cost < best)
        best[better] = cost[better]
        best_z[:, better] = z[:, better]
        if it == PROFILE_ITERATIONS or len(other) == 0:
            break
        # a Gauss-Newton step from each column that improved; one that made it worse is shortened
        for g in range(z.shape[1]):
            if not better[g]:
                z[:, g] = best_z[:, g] + 0.3 * (z[:, g] - best_z[:, g])
                continue
            a = jac[g][:, other]
            ata = a.T @ a
            grad = a.T @ r[:, g]
            step = np.linalg.lstsq(ata + DAMPING * np.diag(np.diag(ata)) + 1e-12 * np.eye(len(other)), -grad)[
                0
            ]
            z[other, g] = np.clip(z[other, g] + step, lo[other], hi[other])
    return best, best_z

"""The constraint Jacobian of the calibration NLP, from one compiled shooting-interval function.

The NLP of `planner.fit.problem` has one continuity constraint per sample
interval, ``gap_k = x_{k+1} - shoot(x_k, u_k(z), theta(z))``, ``shoot`` being
``nsub`` RK4 steps of the shared model.  CasADi's automatic Jacobian of the
mapped ``shoot`` (a forward sweep per colour of the sparsity pattern, in the
MX virtual machine) took most of the time of every fit.  Here the Jacobian of
one interval is written out instead:

* ``A_k = d x_end / d x_k`` (rotational states only: the rotation never depends
  on the position and velocity),
* ``G_k = d x_end / d z = D_u u_k'(z) + D_theta theta'(z)``, the chain rule
  through the step inputs ``u_k`` (forces at the three RK4 points, step start
  and length: ``U``, 5 x nsub) and the parameter vector, with the input
  sensitivities ``u_k'(z)``, ``theta'(z)`` computed once per evaluation by the
  NLP (`FitSession`);

as one SX Function of ``(x_k, U_k, theta, u_k'^T, theta'^T)``, compiled to
native code through the on-disk cache (`dynamics.compiled`).  It depends only
on the model and ``nsub`` (the number of ``z`` entries is padded to
`z_size`), never on the recording, so one library serves every recording of
that sample rate; ``map`` over the intervals stays a loop in C.

The derivatives are the same as CasADi's (to rounding: checked in
``tests/test_diagnose_jacobian.py``), so the fits are unchanged (same costs and
iteration counts), and faster.  The time of one fit is measured by `benchmarks.calibration`
(benchmarks/RESULTS.md, "Calibration", "Time"); the speed-up of the Jacobian and of a fit against
CasADi's own Jacobian is not recorded there.
"""

from __future__ import annotations

import casadi as ca

from kickflip.dynamics.compiled import CompileOptions, compile_if
from kickflip.dynamics.effects import LAYOUT, registry_cache
from kickflip.dynamics.integrators import fit_param_indices, fit_step
from kickflip.dynamics.model import get_model

#: the parameter entries the step depends on through the fit's decision variables: the flick end
#: (moved by the force nuisances and the force lag) and every effect parameter; the other base
#: parameters are constants of the NLP
_FLICK_END = LAYOUT.index["flick_end_s"]
#: most force nuisances of any force model (record: scale, shift, end, stretch)
MAX_NUISANCES = 4


def theta_columns() -> tuple[int, ...]:
    """The theta entries the fit's decision variables move: the flick end and the parameters of
    every effect the fit moves (`dynamics.integrators.fit_param_indices`)."""
    return (_FLICK_END, *fit_param_indices())


def z_size() -> int:
    """Rows of the input sensitivities: the fit's effect parameters plus the nuisances, padded with
    zeros."""
    return len(fit_param_indices()) + MAX_NUISANCES


#: the generated C is large (an unrolled interval and its derivatives); -O2 compiled it much more
#: slowly than -O1 and ran no faster (compile and run times by flag are not in benchmarks/RESULTS.md;
#: its "Work of a fit against the substeps" table has the compile cost by substeps at -O1)
COMPILE_OPTIONS = CompileOptions(flags=("-O1", "-march=native", "-fPIC", "-shared"))


@registry_cache(maxsize=16)
def interval_jacobian_function(model_name: str, nsub: int) -> ca.Function:
    """``(x (nx), U (5 x nsub), theta, JuT (z_size() x 5 nsub), JthT (z_size() x len(theta_columns())))
    -> (x_end rotational part, A = d x_end / d x (rotational), GzT = -(d x_end / d z)^T)``.

    ``U`` rows: the force at the three RK4 points of each substep (N, world), the substep
    start (s) and length (s); ``JuT``/``JthT`` the transposed sensitivities of ``vec(U)`` and
    ``theta[theta_columns()]`` to the NLP's parameter vector ``z``."""
    m = get_model(model_name)
    nx, nth = m.nx, LAYOUT.size
    rot = m.layout.rotational
    columns, nz = theta_columns(), z_size()
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("U", 5, nsub)
    th = ca.SX.sym("theta", nth)
    ju_t = ca.SX.sym("JuT", nz, 5 * nsub)
    jth_t = ca.SX.sym("JthT", nz, len(columns))
    xe = x
    step = fit_step(model_name)
    for s in range(nsub):  # nsub (<= 4) substeps of one sample interval: a small graph
        xe = step(xe, u[0, s], u[1, s], u[2, s], u[3, s], u[4, s], th)
    xr = xe[rot]
    d_th = ca.jacobian(xr, ca.vertcat(*[th[i] for i in columns]))
    gz_t = -(ju_t @ ca.jacobian(xr, ca.vec(u)).T + jth_t @ d_th.T)
    return ca.Function(
        f"fit_interval_jac_{model_name}_{nsub}",
        [x, u, th, ju_t, jth_t],
        [xr, ca.jacobian(xr, x[rot]), gz_t],
        ["x", "U", "theta", "JuT", "JthT"],
        ["x_end", "A", "GzT"],
    )


@registry_cache(maxsize=16)
def interval_function(model_name: str, nsub: int) -> ca.Function:
    """``(x (nx), U (5 x nsub), theta) -> x_end`` (rotational part): one sample interval's ``nsub``
    RK4 steps, the continuity gaps' own term, with the inputs of `interval_jacobian_function`."""
    m = get_model(model_name)
    x = ca.SX.sym("x", m.nx)
    u = ca.SX.sym("U", 5, nsub)
    th = ca.SX.sym("theta", LAYOUT.size)
    xe = x
    step = fit_step(model_name)
    for s in range(nsub):
        xe = step(xe, u[0, s], u[1, s], u[2, s], u[3, s], u[4, s], th)
    return ca.Function(
        f"fit_interval_{model_name}_{nsub}",
        [x, u, th],
        [xe[m.layout.rotational]],
        ["x", "U", "theta"],
        ["x_end"],
    )


def compiled_interval(model_name: str, nsub: int) -> ca.Function | None:
    """`interval_function` as native code, or None when compiling is off or fails.  It has no
    derivatives: an NLP evaluates its gaps with it only when the constraint Jacobian comes from
    `compiled_interval_jacobian` and the Hessian ignores the constraints (Gauss-Newton)."""
    fn = interval_function(model_name, nsub)
    out = compile_if(fn, True, COMPILE_OPTIONS)
    return None if out is fn else out


@registry_cache(maxsize=8)
def gyro_jacobian_function(model_name: str) -> ca.Function:
    """``(x (nx), theta) -> (rates, d rates / d x (rotational), d rates / d theta[theta_columns()])``:
    one gyro reading and its derivatives, the blocks of the fit's residual Jacobian."""
    m = get_model(model_name)
    x = ca.SX.sym("x", m.nx)
    th = ca.SX.sym("theta", LAYOUT.size)
    rates = m.gyro(x, th)
    cols = ca.vertcat(*[th[i] for i in theta_columns()])
    return ca.Function(
        f"fit_gyro_jac_{model_name}",
        [x, th],
        [rates, ca.jacobian(rates, x[m.layout.rotational]), ca.jacobian(rates, cols)],
        ["x", "theta"],
        ["rates", "D_x", "D_theta"],
    )


def compiled_gyro_jacobian(model_name: str) -> ca.Function | None:
    """`gyro_jacobian_function` as native code, or None when compiling is off or fails."""
    fn = gyro_jacobian_function(model_name)
    out = compile_if(fn, True, COMPILE_OPTIONS)
    return None if out is fn else out


def compiled_interval_jacobian(model_name: str, nsub: int) -> ca.Function | None:
    """`interval_jacobian_function` as native code, or None when compiling is off or fails
    (the NLP then keeps CasADi's own Jacobian: same numbers, slower).  Asked afresh on every call
    (the library is memoised by `dynamics.compiled`, the outcome here is not)."""
    fn = interval_jacobian_function(model_name, nsub)
    out = compile_if(fn, True, COMPILE_OPTIONS)
    return None if out is fn else out

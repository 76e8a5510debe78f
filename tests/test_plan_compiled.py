"""The on-disk compile cache (`dynamics.compiled`) and the compiled planner against the interpreter."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from kickflip.dynamics import compiled
from kickflip.dynamics.experiment import default_experiment
from kickflip.planner.plan import functions as plan_functions
from kickflip.planner.plan.problem import PlanProblem
from kickflip.planner.plan.screening import evaluate_batch, sample_plans


def _small() -> ca.Function:
    x = ca.MX.sym("x", 3)
    y = ca.MX.sym("y")
    return ca.Function("kf_test_small", [x, y], [ca.sin(x) * y, ca.sumsqr(x)], ["x", "y"], ["a", "b"])


def test_compiled_function_gives_the_interpreters_numbers_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("KICKFLIP_CACHE_DIR", str(tmp_path))
    fn = _small()
    first = compiled.cached_compile(fn)
    assert compiled.LAST["status"] == "compiled"
    libs = list(tmp_path.glob("*.so"))
    assert len(libs) == 1 and not list(tmp_path.glob(".*.tmp"))  # renamed into place, no leftovers
    compiled.cached_compile(fn)
    assert compiled.LAST["status"] == "hit"  # the same graph: the same library, no compiler run
    x, y = np.array([0.3, -1.2, 2.0]), 1.7
    for a, b in zip(first(x, y), fn(x, y), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14, atol=0)
    assert first.name_in() == ["x", "y"] and first.name_out() == ["a", "b"]


def test_a_changed_graph_gets_its_own_library(tmp_path, monkeypatch):
    monkeypatch.setenv("KICKFLIP_CACHE_DIR", str(tmp_path))
    x = ca.MX.sym("x")
    compiled.cached_compile(ca.Function("kf_test_g", [x], [x**2]))
    compiled.cached_compile(ca.Function("kf_test_g", [x], [x**3]))
    assert len(list(tmp_path.glob("*.so"))) == 2  # keyed by the generated source, never a stale library


def test_without_a_compiler_the_interpreter_is_used(tmp_path, monkeypatch):
    monkeypatch.setenv("KICKFLIP_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setattr(compiled, "_warned", False)
    fn = _small()
    with pytest.warns(RuntimeWarning, match="interpreter"):
        out = compiled.cached_compile(fn)
    assert out is fn and compiled.LAST["status"] == "uncompiled"
    assert not list(tmp_path.glob("*.so"))


def test_compiled_planner_functions_agree_with_the_interpreter(tmp_path, monkeypatch):
    # the same graphs in C and in CasADi's virtual machine: equal to rounding (1e-9 deg over 0.3 s of RK4)
    monkeypatch.setenv("KICKFLIP_CACHE_DIR", str(tmp_path))
    pr = PlanProblem(default_experiment(), "rigid")
    zs = sample_plans(pr, 64, seed=3)
    fast = evaluate_batch(pr, zs, compiled=True)
    slow = evaluate_batch(pr, zs, compiled=False)
    for key in fast:
        np.testing.assert_allclose(fast[key], slow[key], rtol=0, atol=1e-9)
    # a problem of the same structure with other numbers reuses the functions (parameters, not constants)
    heavier = PlanProblem(default_experiment().with_flick(force_N=6.0), "rigid", target_roll_deg=-300.0)
    assert heavier.structure == pr.structure
    flight, _ = plan_functions.simulation_functions(pr.structure, True)
    roll, _, _ = flight(heavier.nominal(), heavier.flight_p)
    ref, _, _ = heavier.flight(heavier.nominal())
    np.testing.assert_allclose(np.asarray(roll), np.asarray(ref), rtol=0, atol=1e-12)

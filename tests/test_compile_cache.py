"""Every compiled CasADi function goes through the one disk cache (`kickflip.dynamics.compiled`).

A user relies on three things: a second process loads what the first compiled (no compiler run:
a short command such as ``kickflip estimate`` starts fast), ``KICKFLIP_COMPILE=0`` means no C
compiler at all and the same numbers, and switching compiling back on in the same process gives
compiled functions again (no interpreter version remembered in place of the library).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from kickflip.dynamics import compiled
from kickflip.dynamics.effects import LAYOUT
from kickflip.dynamics.integrators import integrate_batch, make_grid, pulse_force, step_forces
from kickflip.dynamics.model import get_model
from kickflip.sensing.filters import ekf_kernel

# a fresh interpreter: builds the EKF's strapdown chunk through the cache, reports what it did
_PROBE = """
import json, time
from kickflip.dynamics import compiled
from kickflip.sensing.filters import ekf_kernel
t = time.perf_counter()
fn = ekf_kernel.strapdown_chunk(ekf_kernel.CHUNK, True)
print(json.dumps({"status": compiled.LAST["status"], "seconds": time.perf_counter() - t,
                  "native": fn is not ekf_kernel._strapdown_chunk(ekf_kernel.CHUNK)}))
"""


def _probe(env: dict[str, str]) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True, timeout=300
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _compiler_works() -> bool:
    return subprocess.run(["sh", "-c", "command -v ${CC:-cc}"], capture_output=True).returncode == 0


needs_cc = pytest.mark.skipif(not _compiler_works(), reason="no C compiler")


@needs_cc
def test_a_second_process_loads_the_library_the_first_compiled(tmp_path):
    env = {**os.environ, "KICKFLIP_CACHE_DIR": str(tmp_path), "KICKFLIP_COMPILE": "1"}
    first = _probe(env)
    libs = sorted(tmp_path.glob("*.so"))
    assert first == {**first, "status": "compiled", "native": True} and len(libs) == 1
    stamp = libs[0].stat().st_mtime_ns
    second = _probe(env)
    assert second["status"] == "hit" and second["native"]
    assert sorted(tmp_path.glob("*.so")) == libs and libs[0].stat().st_mtime_ns == stamp  # not rebuilt
    assert second["seconds"] < first["seconds"]


def test_compile_off_runs_no_compiler(tmp_path):
    env = {**os.environ, "KICKFLIP_CACHE_DIR": str(tmp_path), "KICKFLIP_COMPILE": "0"}
    probe = _probe(env)
    assert probe["status"] == "uncompiled" and not probe["native"]
    assert not list(tmp_path.iterdir())  # nothing written: no library, no temporary file


def _batch(compiled_on: bool) -> np.ndarray:
    m = get_model("rigid")
    grid = make_grid(np.linspace(0.0, 0.3, 61), (0.05, 0.08))
    forces = step_forces(pulse_force(5.0, 0.05, 0.03), grid)
    rng = np.random.default_rng(5)
    thetas = np.tile(LAYOUT.default, (6, 1))
    thetas[:, LAYOUT.index["point_x_m"]] = rng.uniform(-0.1, 0.1, 6)
    x0 = np.zeros(m.nx)
    x0[0] = 1.0
    return integrate_batch(m, x0, grid, forces, thetas, tuple(grid.out_index), compiled=compiled_on)


def _ekf_run() -> np.ndarray:
    rng = np.random.default_rng(9)
    n = 700  # more than one chunk: the state carried across a boundary
    u = np.zeros((n, ekf_kernel.NU))
    u[:, 0:6] = rng.normal(0.0, 2.0, (n, 6))
    u[:, 6] = 0.005
    z = rng.normal([0.0, 0.0, 1.0], 0.05, (n, 3))
    u[:, 7:10] = z / np.linalg.norm(z, axis=1, keepdims=True)
    u[:, 10] = 1e-3
    u[:, 11] = 1.0
    u[:, 12] = 1.0
    x0 = np.zeros(ekf_kernel.NX)
    x0[0] = 1.0
    for i in range(6):
        x0[7 + ekf_kernel._IDX[(i, i)]] = 1e-3
    return ekf_kernel.run_smoothed(x0, u, (1e-3, 1e-4, 25.0, 0.5), compiled=True)


@pytest.mark.slow
@needs_cc
def test_compile_off_gives_the_compiled_numbers_and_switching_back_compiles_again(tmp_path, monkeypatch):
    monkeypatch.setenv("KICKFLIP_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("KICKFLIP_COMPILE", "0")
    batch_vm, ekf_vm = _batch(True), _ekf_run()
    traj_vm = ekf_kernel.chunk_function(ekf_kernel.CHUNK, True)
    assert not list(tmp_path.glob("*.so")) and traj_vm is ekf_kernel._chunk(ekf_kernel.CHUNK, False)
    # compiling on again in the same process: the libraries, not the interpreter versions kept
    monkeypatch.setenv("KICKFLIP_COMPILE", "1")
    batch_c, ekf_c = _batch(True), _ekf_run()
    assert ekf_kernel.chunk_function(ekf_kernel.CHUNK, True) is not traj_vm
    assert len(list(tmp_path.glob("*.so"))) >= 3  # the batch, the filter and the smoother
    np.testing.assert_allclose(batch_c, batch_vm, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ekf_c, ekf_vm, rtol=0, atol=1e-12)


@pytest.mark.slow
@needs_cc
def test_the_fit_jacobian_is_not_remembered_as_missing(monkeypatch):
    # compiling off at the first call: no library; on again: the library (the shared cache)
    from kickflip.planner.fit.shooting import compiled_interval_jacobian

    monkeypatch.setenv("KICKFLIP_COMPILE", "0")
    assert compiled_interval_jacobian("rigid", 1) is None
    monkeypatch.setenv("KICKFLIP_COMPILE", "1")
    assert compiled_interval_jacobian("rigid", 1) is not None


def test_a_failed_compile_is_retried_when_the_compiler_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("KICKFLIP_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("KICKFLIP_COMPILE", "1")
    monkeypatch.setattr(compiled, "_warned", True)  # the warning is tested elsewhere
    fn = ekf_kernel._strapdown_chunk(64)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    assert compiled.cached_compile(fn) is fn
    assert compiled.cached_compile(fn) is fn and compiled.LAST["status"] == "uncompiled"
    if _compiler_works():
        monkeypatch.delenv("CC")
        assert compiled.cached_compile(fn) is not fn


_CONCURRENT = """
import sys, time
from kickflip.dynamics import compiled
from kickflip.sensing.filters import ekf_kernel
while time.time() < float(sys.argv[1]):  # start together
    time.sleep(0.01)
fn = ekf_kernel.strapdown_chunk(ekf_kernel.CHUNK, True)
print(compiled.LAST["status"], fn is not ekf_kernel._strapdown_chunk(ekf_kernel.CHUNK))
"""


@pytest.mark.slow
@needs_cc
def test_two_processes_needing_one_library_compile_it_once(tmp_path):
    import time

    env = {**os.environ, "KICKFLIP_CACHE_DIR": str(tmp_path), "KICKFLIP_COMPILE": "1"}
    start = str(time.time() + 8.0)
    cmd = [sys.executable, "-c", _CONCURRENT, start]
    procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outs = sorted(p.communicate(timeout=300)[0].split() for p in procs)
    # one compiled it, the other waited for its lock and loaded the library (both native)
    assert outs == [["compiled", "True"], ["hit", "True"]]
    assert len(list(tmp_path.glob("*.so"))) == 1


def _probe_function():
    import casadi as ca

    x = ca.SX.sym("x")
    return ca.Function("memo_probe", [x], [3.0 * ca.sin(x) + x**2])


@needs_cc
def test_a_new_process_finds_the_library_from_the_key_memo_and_a_memo_never_names_a_missing_one(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("KICKFLIP_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("KICKFLIP_COMPILE", "1")
    compiled.cached_compile(_probe_function())
    libs, memos = sorted(tmp_path.glob("*.so")), sorted(tmp_path.glob(".*.key"))
    assert len(libs) == 1 and len(memos) == 1
    generate = compiled.source_of

    def fresh_process(source_of):
        # what a new process knows: no sources, no keys (the function is built anew there)
        monkeypatch.setattr(compiled, "_keys", {})
        monkeypatch.setattr(compiled, "_sources", {})
        monkeypatch.setattr(compiled, "source_of", source_of)
        fn = compiled.cached_compile(_probe_function())
        return fn, compiled.LAST["status"]

    def no_source(*_args):
        raise AssertionError("C generated although the memo names the library")

    fn, status = fresh_process(no_source)
    assert status == "hit" and compiled.LAST["path"] == str(libs[0])
    assert float(fn(0.5)) == pytest.approx(3.0 * np.sin(0.5) + 0.25, rel=1e-15)
    # a memo naming a library that is not there (cleaned, or another version's): the C decides
    memos[0].write_text("0" * 24)
    fn, status = fresh_process(generate)
    assert status == "hit" and compiled.LAST["path"] == str(libs[0])
    assert sorted(tmp_path.glob("*.so")) == libs and memos[0].read_text() == libs[0].stem[-24:]
    # the library removed: compiled again from its C, under the same name
    libs[0].unlink()
    fn, status = fresh_process(generate)
    assert status == "compiled" and sorted(tmp_path.glob("*.so")) == libs
    assert float(fn(0.5)) == pytest.approx(3.0 * np.sin(0.5) + 0.25, rel=1e-15)

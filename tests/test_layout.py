"""Named layouts of flat vectors: the models' states, the plan vector, the EKF kernel's inputs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from kickflip.dynamics.effects import LAYOUT
from kickflip.dynamics.layout import VariableLayout
from kickflip.dynamics.model import MODEL_NAMES, get_model
from kickflip.sensing.filters import ekf_kernel

LAY = VariableLayout.of(("force_N", ()), ("point_m", ("x", "y")), ("select", (2, 3)), ("tail", 1))


def test_pack_and_unpack_are_inverse_and_column_major_like_casadi():
    sel = np.arange(6.0).reshape(2, 3)
    v = LAY.pack(force_N=5.0, point_m=[0.06, 0.04], select=sel, tail=[7.0])
    assert v.shape == (LAY.size,) == (10,)
    back = LAY.unpack(v)
    assert back["force_N"] == 5.0 and LAY["force_N"] == 0  # a scalar sits at an int index
    np.testing.assert_array_equal(back["point_m"], [0.06, 0.04])
    np.testing.assert_array_equal(back["select"], sel)
    np.testing.assert_array_equal(back["tail"], [7.0])  # a vector of one stays a vector
    # the same positions symbolically: CasADi's reshape of the slice gives the same matrix
    sym = LAY.unpack(ca.DM(v))
    np.testing.assert_array_equal(np.asarray(sym["select"]), sel)
    assert LAY.index("y") == 2 and LAY.labels()[:3] == ("force_N", "x", "y")
    joined = LAY.join(force_N=5.0, point_m=ca.DM([0.06, 0.04]), select=ca.DM(sel), tail=7.0)
    np.testing.assert_array_equal(np.asarray(joined).ravel(), v)


def test_pack_broadcasts_a_batch_and_refuses_wrong_fields():
    b = LAY.pack(force_N=np.arange(4.0), point_m=np.ones((2, 4)), select=np.zeros((2, 3)), tail=[1.0])
    assert b.shape == (LAY.size, 4)
    np.testing.assert_array_equal(b[LAY["force_N"]], np.arange(4.0))
    np.testing.assert_array_equal(b[LAY["tail"]], np.ones((1, 4)))
    with pytest.raises(KeyError):
        LAY.pack(force_N=1.0, point_m=[0, 0], select=np.zeros((2, 3)))  # tail missing
    with pytest.raises(KeyError):
        LAY.pack(force_N=1.0, point_m=[0, 0], select=np.zeros((2, 3)), tail=[0], extra=1.0)
    with pytest.raises(ValueError):
        LAY.pack(force_N=1.0, point_m=[0, 0, 0], select=np.zeros((2, 3)), tail=[0])
    with pytest.raises(ValueError):
        VariableLayout.of(("a", ()), ("a", 2))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_state_layout_is_the_models_own(name):
    m = get_model(name)
    lay = m.layout
    assert lay.nx == m.nx == m.step.sparsity_in(0).size1()
    assert lay.names == m.state_names and len(set(lay.names)) == lay.nx
    rng = np.random.default_rng(3)
    x = rng.normal(size=m.nx)
    x[lay.attitude] = lay.form.from_euler(0.3, -0.2, 0.5)
    # the gyro reads the layout's rates when no sensor effect is on
    theta = LAYOUT.vector({})
    np.testing.assert_allclose(np.asarray(m.gyro(x, theta)).ravel(), lay.rates_of(x), rtol=0, atol=1e-15)
    # the attitude's derivative does not depend on position or velocity; the position's is the velocity
    xdot = np.asarray(m.ode(x, 0.0, 0.0, theta)).ravel()
    np.testing.assert_allclose(xdot[lay.position], x[lay.velocity], rtol=0, atol=0)
    moved = x.copy()
    moved[lay.position] += 1.0
    moved[lay.velocity] += 1.0
    xdot2 = np.asarray(m.ode(moved, 0.0, 0.0, theta)).ravel()
    np.testing.assert_array_equal(xdot2[lay.rotational], xdot[lay.rotational])
    # at rest in a given attitude, and its Euler angles back
    x0 = np.array(m.initial_state(0.3, -0.2, 0.5))
    assert np.all(x0[lay.rotational.stop :] == 0) and np.all(lay.rates_of(x0) == 0)
    np.testing.assert_allclose(
        m.attitude_to_euler_deg(x0[None, :])[0], np.degrees([0.3, -0.2, 0.5]), atol=1e-12
    )


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_attitude_integrated_from_rates_follows_a_steady_roll(name):
    form = get_model(name).layout.form
    rate = 2.0  # rad/s about x, for 100 steps of 1 ms
    att = form.integrate_rates(
        form.from_euler(0, 0, 0), np.tile([rate, 0.0, 0.0], (100, 1)), np.full(100, 1e-3)
    )
    assert att.shape == (100, form.size)
    lay = get_model(name).layout
    states = np.zeros((100, lay.nx))
    states[:, lay.attitude] = att
    roll = get_model(name).attitude_to_euler_deg(states)[:, 0]
    np.testing.assert_allclose(roll, np.degrees(rate * 1e-3 * np.arange(1, 101)), atol=1e-9)


def test_ekf_layouts_match_the_kernel_and_the_padding_step_changes_nothing():
    fn = ekf_kernel.step_function()
    assert fn.sparsity_in(0).size1() == ekf_kernel.STATE.size
    assert fn.sparsity_in(1).size1() == ekf_kernel.INPUT.size
    assert fn.sparsity_in(2).size1() == ekf_kernel.NOISE.size
    assert fn.sparsity_out(1).size1() == ekf_kernel.OUTPUT.size
    assert ekf_kernel.step_function(True).sparsity_out(1).size1() == ekf_kernel.SMOOTH_OUTPUT.size
    q = np.array([0.9, 0.1, -0.3, 0.2])
    x0 = ekf_kernel.initial_state(q / np.linalg.norm(q), [1e-4, 1e-4, 1e-8, 1e-6, 1e-6, 1e-6])
    noise = ekf_kernel.NOISE.pack(gyro_sigma=1e-3, bias_walk=1e-5, gate_chi2=16.0, reset_s=0.2)
    x1, y = fn(x0, ekf_kernel.no_op_input(), noise)
    np.testing.assert_allclose(np.asarray(x1).ravel(), x0, rtol=0, atol=1e-15)
    out, state = ekf_kernel.OUTPUT.unpack(np.asarray(y).ravel()), ekf_kernel.STATE.unpack(x0)
    np.testing.assert_allclose(out["q"], state["q"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out["bias"], state["bias"])

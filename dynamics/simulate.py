"""Simulate an experiment: the flick from the experiment file through a model.

`theta_for` turns an `Experiment` (and effect values) into the shared
parameter vector; `simulate` integrates it on a split grid and returns a
`Trajectory` sampled at the output rate.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from kickflip.dynamics.effects import LAYOUT, parse_effects, registry, typical_values
from kickflip.dynamics.experiment import Experiment
from kickflip.dynamics.integrators import (
    DEFAULT_MAX_STEP_S,
    ForceFn,
    Grid,
    integrate,
    make_grid,
    pulse_force,
    step_forces,
)
from kickflip.dynamics.model import get_model
from kickflip.dynamics.rotations import quat_to_euler_unwrapped_deg

#: the seed paper's recording: flick at 0.029 s, 0.453 s in all
PAPER_FLIGHT_AFTER_START_S = 0.424


@dataclass(frozen=True)
class Trajectory:
    """A simulated flip sampled at the output times.

    ``euler_deg`` (N, 3): ZYX roll, pitch, yaw in degrees, roll and yaw
    unwrapped; ``rates_dps`` (N, 3): body rates about x, y, z as the gyro reads
    them (equal to the true rates unless a sensor effect is on), deg/s;
    ``quat`` (N, 4): body-to-world attitude; ``states`` (N, nx): model state.
    """

    model: str
    time_s: np.ndarray
    euler_deg: np.ndarray
    rates_dps: np.ndarray
    quat: np.ndarray
    states: np.ndarray
    theta: np.ndarray


def theta_for(
    experiment: Experiment,
    effects: Sequence[str] = (),
    values: Mapping[str, float] | None = None,
    model: str = "rigid",
) -> np.ndarray:
    """The parameter vector of an experiment with the given effects switched on.

    Effects take their `typical_values` unless ``values`` (name -> value) gives them.
    """
    b, f = experiment.board, experiment.flick
    ix, iy, iz = b.inertia
    base = {
        "point_x_m": f.point_m[0],
        "point_y_m": f.point_m[1],
        "point_z_m": f.point_m[2],
        "dir_x": f.direction[0],
        "dir_y": f.direction[1],
        "dir_z": f.direction[2],
        "inertia_x_kgm2": ix,
        "inertia_y_kgm2": iy,
        "inertia_z_kgm2": iz,
        "mass_kg": b.mass_kg,
        "flick_end_s": f.end_s,
    }
    for name in parse_effects(list(effects), model):
        base.update(typical_values(name, f.end_s))
    base.update(values or {})
    return LAYOUT.vector(base)


def initial_state(experiment: Experiment, model: str) -> list[float]:
    i = experiment.initial
    return get_model(model).initial_state(
        np.radians(i.roll_deg), np.radians(i.pitch_deg), np.radians(i.yaw_deg)
    )


def flick_force(experiment: Experiment, theta: np.ndarray | None = None) -> tuple[ForceFn, list[float]]:
    """The experiment's rectangular pulse (delayed by the input effects of ``theta``) and its edges."""
    f = experiment.flick
    lag = 0.0 if theta is None else float(registry().input_delay_s(np.asarray(theta, float)))
    start = f.start_s + lag
    return pulse_force(f.force_N, start, f.duration_s), [start, start + f.duration_s]


def output_times(t_end_s: float, fs_hz: float) -> np.ndarray:
    n = int(np.floor(t_end_s * fs_hz + 1e-9))
    t = np.arange(n + 1) / fs_hz
    if t[-1] < t_end_s - 1e-12:
        t = np.append(t, t_end_s)
    return t


def simulate(
    experiment: Experiment,
    model: str = "rigid",
    effects: Sequence[str] = (),
    values: Mapping[str, float] | None = None,
    t_end_s: float | None = None,
    fs_hz: float = 500.0,
    max_step_s: float = DEFAULT_MAX_STEP_S,
    force: tuple[ForceFn, Sequence[float]] | None = None,
    theta: np.ndarray | None = None,
) -> Trajectory:
    """Simulate the experiment's flick from rest.

    ``t_end_s`` defaults to the seed paper's duration after the flick start;
    ``fs_hz`` is the output rate (the integration step is at most
    ``max_step_s``, independent of it); ``force`` overrides the experiment's
    pulse with ``(force_fn, breakpoints)``; ``theta`` overrides the parameters.
    """
    m = get_model(model)
    if theta is None:
        theta = theta_for(experiment, effects, values, model)
    if t_end_s is None:
        t_end_s = experiment.flick.start_s + PAPER_FLIGHT_AFTER_START_S
    if not t_end_s > 0:
        raise ValueError("t_end_s must be positive")
    force_fn, edges = force if force is not None else flick_force(experiment, theta)
    grid = make_grid(output_times(t_end_s, fs_hz), edges, max_step_s)
    return simulate_on_grid(experiment, model, grid, step_forces(force_fn, grid), theta, m.name)


def simulate_on_grid(
    experiment: Experiment,
    model: str,
    grid: Grid,
    forces: np.ndarray,
    theta: np.ndarray,
    _name: str | None = None,
) -> Trajectory:
    """Integrate on a prepared grid and sample at its output indices."""
    m = get_model(model)
    x = integrate(m, initial_state(experiment, model), grid, forces, theta)
    xs = x[grid.out_index]
    quat = np.asarray(m.quat.map(len(xs))(xs.T)).T
    if m.name == "paper":
        euler = np.degrees(xs[:, 0:3])
    else:
        euler = quat_to_euler_unwrapped_deg(quat)
    rates = np.degrees(np.asarray(m.gyro.map(len(xs))(xs.T, theta)).T)
    return Trajectory(m.name, grid.t_s[grid.out_index], euler, rates, quat, xs, np.asarray(theta))

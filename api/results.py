"""What the public API's functions return: a recorded flip, a trajectory, a plan and its robustness.

`Calibration` (``planner.calibration``) and `Diagnosis` (``planner.diagnosis``) are
the other two; they live beside the code that makes them because the planner and the
report command read them too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from kickflip.dynamics.experiment import Experiment
    from kickflip.planner.plan.problem import PlanProblem
    from kickflip.planner.plan.robust import ExecutionNoise, RobustReport, Success
    from kickflip.planner.plan.solve import PlanResult
    from kickflip.sensing.events import Events
    from kickflip.sensing.recording import Recording
    from kickflip.sensing.rest import RestCalibration


@dataclass(frozen=True)
class RecordedFlip:
    """One recorded flip: the IMU samples and the experiment they were recorded in.

    Attributes
    ----------
    samples : kickflip.sensing.recording.Recording
        The samples: ``time_s`` (N,) s, ``acc_g`` (N, 3) g, ``gyro_dps`` (N, 3) deg/s in sensor
        axes, ``force_N`` (N,) N or None.
    experiment : kickflip.dynamics.experiment.Experiment
        The board, flick, sensor, initial attitude and plan bounds of the experiment file.
    name : str
        A short name (the file's stem, or the lab recording's name).

    The rest window and the flick, flight and landing events are found once, when first
    asked for (`rest`, `events`); fits of the same flip share one calibration NLP.
    """

    samples: Recording
    experiment: Experiment
    name: str = ""
    _fit_sessions: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def source(self) -> str:
        """Where the samples came from (a path, or ``<memory>``)."""
        return self.samples.source

    @cached_property
    def rest(self) -> RestCalibration:
        """The rest window at the start: gyro bias, noise and the initial tilt."""
        from kickflip.sensing.rest import calibrate_rest

        return calibrate_rest(self.samples)

    @cached_property
    def events(self) -> Events:
        """The flick (from the force column, else the gyro), the free flight and the landing impact."""
        from kickflip.sensing.events import detect_events

        return detect_events(self.samples, self.rest)


@dataclass(frozen=True)
class Trajectory:
    """A simulated flip, sampled at the output times.

    Attributes
    ----------
    model : str
        The model it was simulated with (``"rigid"`` or ``"paper"``).
    effects : tuple of str
        Effects switched on.
    time_s : ndarray, shape (N,)
        Output times, s.
    roll_deg, pitch_deg, yaw_deg : ndarray, shape (N,)
        ZYX attitude, degrees; roll and yaw unwrapped (a kickflip ends near roll = -360).
    rate_x_dps, rate_y_dps, rate_z_dps : ndarray, shape (N,)
        Body rates about x, y, z as the gyro reads them, deg/s (the true rates unless a
        sensor effect is on).
    quat : ndarray, shape (N, 4)
        Body-to-world attitude quaternion ``(w, x, y, z)``.
    """

    model: str
    effects: tuple[str, ...]
    time_s: np.ndarray = field(repr=False)
    roll_deg: np.ndarray = field(repr=False)
    pitch_deg: np.ndarray = field(repr=False)
    yaw_deg: np.ndarray = field(repr=False)
    rate_x_dps: np.ndarray = field(repr=False)
    rate_y_dps: np.ndarray = field(repr=False)
    rate_z_dps: np.ndarray = field(repr=False)
    quat: np.ndarray = field(repr=False)

    @classmethod
    def from_simulation(cls, tr: Any, effects: tuple[str, ...] = ()) -> Trajectory:
        """The named form of a `kickflip.dynamics.simulate.Trajectory`."""
        e, r = np.asarray(tr.euler_deg, float), np.asarray(tr.rates_dps, float)
        return cls(tr.model, tuple(effects), np.asarray(tr.time_s, float), *e.T, *r.T, np.asarray(tr.quat))

    @property
    def euler_deg(self) -> np.ndarray:
        """Roll, pitch, yaw as columns (N, 3), degrees."""
        return np.column_stack([self.roll_deg, self.pitch_deg, self.yaw_deg])

    @property
    def rates_dps(self) -> np.ndarray:
        """Rates about x, y, z as columns (N, 3), deg/s."""
        return np.column_stack([self.rate_x_dps, self.rate_y_dps, self.rate_z_dps])


@dataclass(frozen=True)
class Robustness:
    """How often a rider's flick lands under execution noise (Monte Carlo of ``n`` simulated flips).

    Attributes
    ----------
    mode : str
        ``"evaluate"`` (the plan as it is) or ``"optimise"`` (a plan maximising the probability too).
    noise : ExecutionNoise
        Standard deviations of the execution errors: relative force, point (m), direction (deg).
    success : Success
        What counts as landed: roll within ``roll_tol_deg`` of the target, peak pitch under
        ``pitch_limit_deg``.
    nominal : RobustReport
        The plan's success probability (with its standard error), roll and pitch spread.
    optimised_flick : Mapping or None
        With ``"optimise"``: the robust plan's flick and flight (force_N, point_m, direction, ...).
    optimised : RobustReport or None
        With ``"optimise"``: its success on fresh draws.
    nominal_same_draws : RobustReport or None
        With ``"optimise"``: the nominal plan on those same draws (the fair comparison).
    optimised_z : numpy.ndarray or None
        With ``"optimise"``: the robust plan's variables (`PlanProblem` order), to simulate it.
    """

    mode: str
    noise: ExecutionNoise
    success: Success
    nominal: RobustReport
    optimised_flick: Mapping[str, Any] | None = None
    optimised: RobustReport | None = None
    nominal_same_draws: RobustReport | None = None
    optimised_z: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def probability(self) -> float:
        """The nominal plan's success probability."""
        return self.nominal.probability

    def to_json(self) -> dict:
        """The ``robust`` object of the ``kickflip plan`` JSON."""
        out: dict[str, Any] = {
            "noise": dict(self.noise.__dict__),
            "success": dict(self.success.__dict__),
            "nominal_plan": self.nominal.as_dict(),
        }
        if self.optimised is not None and self.optimised_flick is not None:
            out["robust_plan"] = {**self.optimised_flick, **self.optimised.as_dict()}
        if self.nominal_same_draws is not None:
            out["nominal_plan_same_draws"] = self.nominal_same_draws.as_dict()
        return out


@dataclass(frozen=True)
class Plan:
    """The planned flick and its flight (re-simulated as ``simulate`` would, at the target time).

    Attributes
    ----------
    force_N : float
        Flick force, N.
    point_m : tuple of 3 float
        Application point in the body frame, from the centre of mass, m.
    direction : tuple of 3 float
        Unit force direction in the world frame.
    start_s, duration_s : float
        The flick's start and duration, s.
    target_time_s, target_roll_deg : float
        The target: roll ``target_roll_deg`` at ``target_time_s``.
    roll_deg, pitch_deg : float
        Roll (unwrapped) and pitch at the target time, degrees.
    max_abs_pitch_deg : float
        Peak |pitch| from the flick start to the target time, degrees.
    objective : str
        ``"peak-pitch"`` or ``"pitch-at-target"``.
    model : str
        The model planned in.
    values : Mapping[str, float]
        The model values the plan was made with (fitted or typical effect sizes).
    robust : Robustness or None
        The Monte Carlo under execution noise, when asked for.
    kind : str or None
        The trick kind planned (None: a roll target alone).
    heading_deg : float or None
        Heading (unwrapped ZYX yaw) at the target time, degrees.
    target_heading_deg : float or None
        The heading target of a kind with a shove (None: not a target).
    scoop : Mapping or None
        The back foot's scoop of a shove (``force_N``, ``point_m``, ``direction``, ``start_s``,
        ``duration_s``, ``impulse_Ns``), None without one.
    problem, solution
        The planning problem and the solver's result (for figures and further study).
    """

    force_N: float
    point_m: tuple[float, float, float]
    direction: tuple[float, float, float]
    start_s: float
    duration_s: float
    target_time_s: float
    target_roll_deg: float
    roll_deg: float
    pitch_deg: float
    max_abs_pitch_deg: float
    objective: str
    model: str
    values: Mapping[str, float]
    robust: Robustness | None = None
    kind: str | None = None
    heading_deg: float | None = None
    target_heading_deg: float | None = None
    scoop: Mapping[str, Any] | None = None
    problem: PlanProblem = field(default=None, repr=False, compare=False)  # type: ignore[assignment]
    solution: PlanResult = field(default=None, repr=False, compare=False)  # type: ignore[assignment]
    report: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def to_json(self) -> dict:
        """The ``kickflip plan`` JSON (``docs/interfaces.md`` section 6 and its extensions)."""
        out = dict(self.report)
        if self.robust is not None:
            out["robust"] = self.robust.to_json()
        return out

    def trajectory(self, t_end_s: float | None = None) -> Trajectory:
        """The planned flick simulated to ``t_end_s`` (default: the target time), 2 kHz output."""
        from kickflip.planner.plan.solve import trajectory_of

        tr = trajectory_of(self.problem, self.solution.z, t_end_s)
        return Trajectory.from_simulation(tr)

"""`FitResult`: what one calibration fit found, and its JSON form (spec section 6)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FitResult:
    """One fit of a set of effects to one recording.

    ``params``/``stderr``: parameter name -> value / standard error, for the
    named effects' parameters (``dynamics.effects.LAYOUT`` names) and the base
    model's force nuisances (``force.scale``, ``force.shift_s`` with a force
    record; ``pulse.force_N``, ``pulse.start_s``, ``pulse.duration_s``
    without); parameters held fixed have standard error 0 and are listed in
    ``fixed``.  ``correlation`` is over ``correlation_names`` (the free ones).
    Rates are in deg/s, sensor axes; ``rms_dps`` is over the fit window and all
    three axes; ``baseline_rms_dps`` is the base model (nuisances only) fitted
    to the same samples.  ``cost`` is the weighted sum of squared residuals,
    ``chi2`` the reduced chi-square ``cost / (n_samples*3 - n_params)``.
    """

    effects: tuple[str, ...]
    model: str
    params: dict[str, float]
    stderr: dict[str, float]
    correlation: np.ndarray
    correlation_names: tuple[str, ...]
    at_bound: tuple[str, ...]
    warnings: tuple[str, ...]
    rms_dps: float
    rms_per_axis_dps: tuple[float, float, float]
    baseline_rms_dps: float
    peak_roll_dps: float
    noise_dps: tuple[float, float, float]
    n_samples: int
    n_params: int
    cost: float
    chi2: float
    status: str
    iterations: int
    solve_time_s: float
    time_s: np.ndarray
    measured_dps: np.ndarray
    fitted_dps: np.ndarray
    base_dps: np.ndarray
    #: per-sample standard deviations used as weights (N, 3), deg/s: rest noise and time-stamp
    #: uncertainty times the rate's slope (`planner.fit.data`)
    sigma_dps: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    fixed: tuple[str, ...] = ()
    stderr_scale: float = 1.0
    starts: int = 1
    source: str = ""
    theta: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    #: the flick start on the recording's clock, s: fitted times (``table_contact.release_s``)
    #: are on that clock, and `planner.calibration.Calibration.plan_values` moves them to a plan's
    flick_start_s: float | None = None
    #: the fitted form of each effect with several (`Effect.forms`), in words with its sizes
    forms: dict[str, str] = field(default_factory=dict)
    #: the Gauss-Newton information ``J^T J`` of the weighted residuals over ``correlation_names``,
    #: each parameter in the fit's internal scale (its LAYOUT or nuisance scale); None: not computed.
    #: Its sub-blocks hold what the recording determines with some parameters held (the force
    #: nuisances, say), which the marginal ``stderr``/``correlation`` cannot show once a parameter
    #: trades off against one of them
    information: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]

    @property
    def rms_relative_to_peak(self) -> float:
        """Residual RMS as a fraction of the peak roll rate."""
        return self.rms_dps / self.peak_roll_dps if self.peak_roll_dps > 0 else float("nan")

    @property
    def max_abs_residual_dps(self) -> float:
        return float(np.max(np.abs(self.fitted_dps - self.measured_dps)))

    def to_json(self) -> dict:
        """The spec section 6 keys (effects, params, stderr, rms_dps, baseline_rms_dps) and the rest."""
        return {
            "effects": list(self.effects),
            "model": self.model,
            "params": dict(self.params),
            "stderr": {k: (v if np.isfinite(v) else None) for k, v in self.stderr.items()},
            "rms_dps": self.rms_dps,
            "baseline_rms_dps": self.baseline_rms_dps,
            "rms_per_axis_dps": list(self.rms_per_axis_dps),
            "peak_roll_dps": self.peak_roll_dps,
            "rms_relative_to_peak": self.rms_relative_to_peak,
            "max_abs_residual_dps": self.max_abs_residual_dps,
            "noise_dps": list(self.noise_dps),
            "correlation": {
                "names": list(self.correlation_names),
                "matrix": np.where(np.isfinite(self.correlation), self.correlation, np.nan).tolist(),
            },
            "at_bound": list(self.at_bound),
            "fixed": list(self.fixed),
            "warnings": list(self.warnings),
            "n_samples": self.n_samples,
            "n_params": self.n_params,
            "cost": self.cost,
            "chi2": self.chi2,
            "stderr_scale": self.stderr_scale,
            "status": self.status,
            "iterations": self.iterations,
            "starts": self.starts,
            "solve_time_s": self.solve_time_s,
            "source": self.source,
            "flick_start_s": self.flick_start_s,
            "forms": dict(self.forms),
        }

"""The figures say what was computed: the robust plan and its probability, every cause accepted below
its decisive line labelled, the recording's name in titles, no 99.6 % shown as 100 %, the plan's own
flick shaded and its bounds reported, sweeps titled by what they were computed on, the fit in seconds
with no duplicate legend entries, and report redraws a sweep."""

from __future__ import annotations

import argparse
import json
from types import SimpleNamespace

import numpy as np
import pytest

from kickflip.dynamics.experiment import default_experiment
from kickflip.planner.cli import main
from kickflip.planner.diagnosis.scoring import SelectionRule
from kickflip.planner.plots.diagnose import diagnosis_figure, percent


def test_percentages_are_never_rounded_to_100_or_0():
    assert percent(0.996) == "99.6"
    assert percent(0.9996) == "99.96"
    assert percent(1.0) == "100.0"
    assert percent(0.0004) == "0.04"
    assert percent(0.954) == "95.4"


def _diagnosis(source: str, gain: float):
    t = np.linspace(0.3, 0.7, 81)
    rates = np.c_[-700 * np.ones_like(t), np.zeros_like(t), np.zeros_like(t)]
    cand = lambda e, s: SimpleNamespace(effect=e, rms_dps=1.0, score=s, round_scores=(s,))  # noqa: E731
    return SimpleNamespace(
        source=source,
        baseline="paper",
        causes=("table_contact", "gyroscopic_coupling"),
        baseline_rms_dps=128.7,
        extended_rms_dps=128.7 * (1 - gain),
        gain=gain,
        noise_dps=0.27,
        noise_per_axis_dps=(0.27, 0.27, 0.27),
        candidates=(cand("table_contact", 637.0), cand("gyroscopic_coupling", 5.17), cand("air_drag", -2.0)),
        not_identifiable=(),
        rounds=[
            {"chosen": "table_contact", "decision": "accepted"},
            {
                "chosen": "gyroscopic_coupling",
                "decision": "accepted far above the noise floor (reduced chi-square 1408 > 20): "
                "explains 65 % of the excess misfit",
            },
        ],
        rule=SelectionRule(),
        time_s=t,
        measured_dps=rates,
        base_dps=rates + 5,
        extended_dps=rates + 0.1,
        phases_s=(0.3, 0.33, 0.33),
    )


def test_the_diagnosis_figure_labels_a_cause_below_its_line_and_names_the_recording():
    fig = diagnosis_figure(_diagnosis("/very/long/site-packages/path/flip-5N.csv", 0.996))
    title = fig._suptitle.get_text()
    assert title.startswith("flip-5N.csv (paper baseline)") and "site-packages" not in title
    assert "gain 99.6 %" in title
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    notes = [" ".join(t.split()) for t in texts if t.startswith("accepted below the line")]
    assert len(notes) == 1 and "far above the noise floor" in notes[0] and "1408" in notes[0]


def _fit(effects):
    t = np.linspace(0.3, 0.7, 50)
    m = np.c_[-700 * np.ones_like(t), np.zeros_like(t), np.zeros_like(t)]
    return SimpleNamespace(
        effects=effects,
        time_s=t,
        measured_dps=m,
        base_dps=m + 3,
        fitted_dps=m + (0.1 if effects else 3),
        sigma_dps=np.full_like(m, 0.3),
        noise_dps=(0.3, 0.3, 0.3),
        rms_per_axis_dps=(0.1, 0.1, 0.1),
        source="/a/b/flip.csv",
        model="rigid",
        rms_dps=0.1,
        rms_relative_to_peak=0.001,
        peak_roll_dps=700.0,
        baseline_rms_dps=3.0,
    )


@pytest.mark.parametrize("effects", [(), ("rebound",)])
def test_the_fit_figure_is_in_seconds_with_no_duplicate_legend_entries(effects):
    from kickflip.planner.plots.fit import fit_figure

    fig = fit_figure(_fit(effects))
    assert {ax.get_xlabel() for ax in fig.axes if ax.get_xlabel()} == {"time (s)"}
    for ax in fig.axes:
        lines = [ln.get_ydata() for ln in ax.get_lines()]
        assert not any(np.array_equal(a, b) for i, a in enumerate(lines) for b in lines[i + 1 :])
        legend = ax.get_legend()
        if legend is not None:
            labels = [t.get_text() for t in legend.get_texts()]
            assert len(labels) == len(set(labels))


def test_the_plan_figure_shades_each_plans_own_flick():
    from kickflip.planner.plan.problem import PlanProblem
    from kickflip.planner.plan.solve import trajectory_of
    from kickflip.planner.plots.plan import plan_figure

    problem = PlanProblem(default_experiment(), "rigid", ("force", "point", "direction", "duration"))
    z = problem.nominal()
    z[5] = 0.080
    trajs = {"plan (peak-pitch)": trajectory_of(problem, z)}
    fig = plan_figure(trajs, problem, flicks={"plan (peak-pitch)": (0.029, 0.109)})
    spans = [p.get_x() for p in fig.axes[0].patches] + [
        p.get_x() + p.get_width() for p in fig.axes[0].patches
    ]
    assert min(spans) == pytest.approx(0.029) and max(spans) == pytest.approx(0.109)
    assert "0.029-0.109 s" in fig.axes[1].get_xlabel()


def test_a_plan_on_a_bound_says_so():
    from kickflip.planner.plan.problem import PlanProblem
    from kickflip.planner.plan.solve import bounds_reached

    problem = PlanProblem(default_experiment(), "rigid", ("force", "point", "direction", "duration"))
    lo, hi = problem.bounds()
    z = 0.5 * (lo + hi)
    z[5] = hi[5]
    z[1] = lo[1]
    assert bounds_reached(problem, z) == [
        f"point_x_m = {lo[1]:.4g} at its lower bound",
        f"duration_s = {hi[5]:.4g} at its upper bound",
    ]


def test_a_sweep_is_titled_by_what_it_was_computed_on():
    from kickflip.planner.commands.sweep import sweep_title

    args = argparse.Namespace(calibration="/x/fit-flip-5N.json", effects=None, factor="force")
    title = sweep_title(default_experiment(), args)
    assert title == "the seed paper's experiment, calibrated by fit-flip-5N.json: roll at the target vs force"
    assert "paper defaults" not in title


def test_report_redraws_a_saved_sweep(tmp_path, capsys):
    sweep = {
        "factor": "force",
        "models": ["rigid"],
        "target_time_s": 0.329,
        "target_roll_deg": -360.0,
        "x_label": "force (N)",
        "x_experiment": 5.0,
        "title": "flip-5N.toml, calibrated by fit.json: roll at the target vs force",
        "series": [
            {"label": "force magnitude", "x": [1.0, 2.0, 3.0], "roll_deg": {"rigid": [-70, -140, -210]}}
        ],
    }
    (tmp_path / "sweep.json").write_text(json.dumps(sweep))
    assert main(["report", str(tmp_path / "sweep.json")]) == 0
    assert (tmp_path / "sweep.png").stat().st_size > 10_000
    del sweep["series"][0]["x"]
    (tmp_path / "bad.json").write_text(json.dumps(sweep))
    assert main(["report", str(tmp_path / "bad.json")]) == 2
    assert not (tmp_path / "bad.png").exists()


@pytest.mark.slow
def test_plan_robust_reports_and_draws_the_success_probability(tmp_path, capsys):
    fig, out = tmp_path / "plan.png", tmp_path / "plan.json"
    assert main(["plan", "--robust", "--mc", "200", "--json", str(out), "--plot", str(fig)]) == 0
    err = capsys.readouterr().err
    p = json.loads(out.read_text())["robust"]["nominal_plan"]["probability"]
    assert f"in {100 * p:.1f} +- " in err and "flips under execution noise" in err
    assert fig.stat().st_size > 10_000

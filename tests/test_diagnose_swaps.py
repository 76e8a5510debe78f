"""The greedy order's wrong causes taken back after the forward rounds, on real fits of hidden-effect
recordings (`kickflip.testing.hidden_effects.draw_case`, the independent SciPy truth): three seeds
of the 1000-case study at 7d4eb28 (`benchmarks.diagnosis`, seeds 206101-207100) whose diagnosis
named a false cause, each by one of the mechanisms now in `DiagnosisSearch`:

- a rebound whose first fit kept the plain decaying form beside a cause it did not need: a refit
  from a model's values keeps that model's forms (`DiagnosisSearch.refit_from`), so the backward
  check's refit of the rebound alone rings as it did beside the other cause, and drops it;
- a table release whose swap into a look-alike's place started from values fitted beside the
  look-alike: the best few swaps are fitted again afresh (`DiagnosisSearch.swap_look_alikes`);
- a wrong pair near the floor: both causes replaced at once (`DiagnosisSearch.swap_pair`).
"""

from __future__ import annotations

import pytest

from kickflip.planner.diagnosis import diagnose
from kickflip.testing.hidden_effects import draw_case


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed, hidden, named_before",
    [
        (206167, ("rebound",), ("rebound", "air_drag")),
        (206362, ("rebound", "table_contact"), ("rebound", "gyro_scale")),
        (206106, ("inertia", "toe_friction"), ("gyro_misalignment", "air_drag")),
    ],
)
def test_a_false_cause_of_the_greedy_order_is_taken_back(seed, hidden, named_before) -> None:
    case = draw_case(seed, hidden)
    d = diagnose(case.recording, case.experiment, "rigid", workers=1)
    assert sorted(d.causes) == sorted(hidden), (named_before, case.describe())
    assert d.not_identifiable == ()

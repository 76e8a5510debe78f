"""False discoveries do not grow with the library: the selection threshold counts the candidates."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from kickflip.dynamics.effects import extra_effects
from kickflip.planner.diagnosis.scoring import SelectionRule
from kickflip.planner.diagnosis.search import candidates_for, diagnose
from kickflip.testing.hidden_effects import draw_case
from kickflip.testing.library_effects import EXTRA_EFFECTS, extra_library


@pytest.mark.parametrize("n_residuals", [300, 1200])
@pytest.mark.parametrize("n_added", [1, 2, 3])
def test_the_chance_of_a_false_pass_per_round_does_not_grow_with_the_library(n_residuals, n_added) -> None:
    # white residuals at the noise: each candidate's gain is chi-square with its added parameters'
    # degrees of freedom; a round passes the best of m when its score beats the threshold of m
    rule = SelectionRule()
    ln_n = np.log(n_residuals)

    def family_chance(m: int) -> float:
        p_one = chi2.sf(rule.threshold(m) + n_added * ln_n, n_added)
        return 1.0 - (1.0 - p_one) ** m

    chances = [family_chance(m) for m in range(1, 65)]
    assert rule.threshold(1) == rule.decisive_score
    if n_added <= 2:
        assert np.all(np.diff(chances) <= 1e-15), "a larger library raised the chance of a false cause"
    else:
        # the chi-square tail of 3 degrees of freedom carries a factor sqrt(x): the family's chance
        # grows as sqrt(1 + 2 ln m / x), not as m
        assert max(chances) <= 1.2 * chances[0]
    # without the library term the chance would grow about as m
    flat = SelectionRule(library_weight=0.0)
    p_flat = chi2.sf(flat.threshold(64) + n_added * ln_n, n_added)
    assert 1.0 - (1.0 - p_flat) ** 64 > 30 * chances[0]


#: a few of the library's candidates (quick fits), so that the test stays short
SOME = ("toe_friction", "gyro_misalignment")


@pytest.mark.study
def test_three_more_real_effects_add_no_false_cause_on_a_null_recording() -> None:
    case = draw_case(31, ())
    # the noise-floor stop switched off: the round is decided by the score threshold alone
    rule = SelectionRule(floor_chi2=0.0)
    base = diagnose(case.recording, case.experiment, "rigid", rule=rule, candidates=SOME, workers=1)
    with extra_effects(*extra_library()):
        assert set(EXTRA_EFFECTS) <= set(candidates_for("rigid"))
        grown = diagnose(
            case.recording, case.experiment, "rigid", rule=rule, candidates=SOME + EXTRA_EFFECTS, workers=1
        )
    assert base.causes == () and grown.causes == ()
    # the larger library tried every extra effect, against a threshold higher by 2 ln (5/2)
    assert set(grown.rounds[0].scores) == set(SOME + EXTRA_EFFECTS)
    assert grown.rounds[0].threshold == pytest.approx(base.rounds[0].threshold + 2 * np.log(5 / 2))
    assert "2 ln 5" in grown.stop_reason and "2 ln 2" in base.stop_reason

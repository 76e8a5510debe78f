"""`fit` global over switch times: a late table release, a smooth flick, the fit at the noise floor.

The recording comes from the independent truth simulator (`kickflip.testing.hidden_truth`): a
smooth-onset flick pulse (not the tool's linear force record), the table edge holding the pitch
through the whole flick and letting the board go 10-50 ms after it (a linear ramp, not the tool's
tanh switch).  The fit's cost has a local minimum with the release at the flick's end, where a
start there stays; the profile over the release time has to find the right basin.
"""

from __future__ import annotations

import numpy as np
import pytest

import kickflip
from kickflip.testing.hidden_effects import LATE_RELEASE_S, draw_case

#: a fit at the noise floor: the weighted residual (sqrt of the reduced chi-square) at most this
FLOOR_X_NOISE = 1.5


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11])
def test_a_late_table_release_after_a_smooth_flick_fits_to_the_noise(seed):
    case = draw_case(seed, ("table_contact",), variant="late_release", pulse="smooth")
    after = case.truth.table_release_s - case.flick.end_s
    assert LATE_RELEASE_S[0] <= after <= LATE_RELEASE_S[1]
    flip = kickflip.RecordedFlip(case.recording, case.experiment, f"late-{seed}")
    cal = kickflip.fit(flip, ("table_contact",))
    fit = cal.fit
    assert np.sqrt(fit.chi2) <= FLOOR_X_NOISE, case.describe()
    # the release is found where the board left the table, not at the flick's end: within a sample
    # period and the truth's 2 ms ramp
    period = 1.0 / case.fs_hz
    assert abs(cal.values["table_contact.release_s"] - case.truth.table_release_s) < period + 2e-3

"""The NumPy zero-phase Butterworth low-pass and not-a-knot spline that replace ``scipy.signal`` and
``scipy.interpolate`` in the runtime (their imports cost a fresh command seconds): the same numbers
as SciPy's own, and the Butterworth's defining properties."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt

from kickflip.sensing.cubic_spline import not_a_knot_spline
from kickflip.sensing.filters.butterworth import butterworth2, filtfilt


@pytest.mark.parametrize(("fc", "fs"), [(0.053, 400.0), (0.053, 100.0), (30.0, 250.0), (90.0, 200.0)])
def test_butterworth_is_scipys_and_has_its_response(fc, fs):
    b, a = butterworth2(fc, fs)
    sos = butter(2, fc, fs=fs, output="sos")[0]
    assert np.allclose(b, sos[:3], rtol=1e-12, atol=0) and np.allclose(a, sos[3:], rtol=1e-12, atol=1e-15)

    # unit gain at DC, -3 dB at the cut-off, nothing at Nyquist (the defining properties; at DC the
    # denominator 1 + a1 + a2 is of the order (fc / fs)^2: its rounding sets the tolerance)
    def gain(f):
        zinv = np.exp(-2j * np.pi * f / fs)
        return abs(np.polyval(b[::-1], zinv) / np.polyval(a[::-1], zinv))

    assert gain(0.0) == pytest.approx(1.0, abs=1e-15 * (fs / fc) ** 2)
    assert gain(fc) == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    assert gain(fs / 2) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(("fc", "fs", "n"), [(0.053, 400.0, 6000), (2.0, 100.0, 300), (30.0, 250.0, 12)])
def test_filtfilt_is_sosfiltfilt(fc, fs, n):
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 3)).cumsum(axis=0)
    want = sosfiltfilt(butter(2, fc, fs=fs, output="sos"), x, axis=0)
    b, a = butterworth2(fc, fs)
    got = filtfilt(b, a, x)
    # rounding only (the poles of a 0.05 Hz filter at 400 Hz sit 1e-3 from the unit circle)
    assert np.max(np.abs(got - want)) <= 1e-7 * np.max(np.abs(want))
    assert np.allclose(filtfilt(b, a, x[:, 0]), got[:, 0], rtol=0, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 9, 60])
def test_spline_is_cubicsplines_not_a_knot(n):
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = rng.normal(size=(n, 2))
    at = np.linspace(x[0] - 0.3, x[-1] + 0.3, 101)
    got = not_a_knot_spline(x, y, at)
    if n < 4:  # linear through so few knots (inside them)
        inside = (at >= x[0]) & (at <= x[-1])
        want = np.stack([np.interp(at, x, y[:, k]) for k in range(2)], axis=1)
        assert np.allclose(got[inside], want[inside], atol=1e-12)
        return
    assert np.allclose(got, CubicSpline(x, y)(at), rtol=0, atol=1e-10)
    assert np.allclose(not_a_knot_spline(x, y[:, 1], at), got[:, 1], atol=1e-12)

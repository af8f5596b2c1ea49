"""Zero-phase Butterworth filters: -3 dB at the stated corner, no phase shift."""

import numpy as np
import pytest

from solver.errors import InvalidModelError
from solver.filters import zero_phase_filter, zero_phase_gain

FS = 10_000.0  # Hz, the simulator's 1e-4 s step (REFERENCE section 8)


@pytest.mark.parametrize("order", [2, 4])
def test_lowpass_gain_is_minus_3_dB_at_its_corner(order):
    gain = zero_phase_gain([20.0], FS, high_hz=20.0, order=order)[0]
    assert gain == pytest.approx(1 / np.sqrt(2), rel=1e-9)


def test_highpass_gain_is_minus_3_dB_at_its_corner():
    assert zero_phase_gain([0.4], FS, low_hz=0.4)[0] == pytest.approx(1 / np.sqrt(2), rel=1e-6)


def test_lowpass_rolls_off_like_twice_the_order():
    # zero-phase 4th order: |H| = 1 / (1 + (sqrt2 - 1) (f/fc)^8) (analog form, f << fs)
    expected = 1 / (1 + (np.sqrt(2) - 1) * 2.0**8)
    assert zero_phase_gain([40.0], FS, high_hz=20.0)[0] == pytest.approx(expected, rel=0.02)


def test_band_pass_corners_of_the_gbt_car_body_band():
    g = zero_phase_gain([0.4, 4.0, 40.0], FS, low_hz=0.4, high_hz=40.0)
    assert g[0] == pytest.approx(1 / np.sqrt(2), rel=2e-3)
    assert g[1] == pytest.approx(1.0, abs=1e-3)
    assert g[2] == pytest.approx(1 / np.sqrt(2), rel=2e-3)


def test_filtered_tone_at_the_corner_keeps_71_percent_and_its_phase():
    t = np.arange(0, 2.0, 1 / FS)
    x = np.sin(2 * np.pi * 20.0 * t)
    y = zero_phase_filter(x, FS, high_hz=20.0)
    mid = slice(t.size // 4, 3 * t.size // 4)
    assert np.max(np.abs(y[mid])) == pytest.approx(1 / np.sqrt(2), rel=0.01)
    # zero phase: the filtered tone is the input scaled, not shifted
    assert np.corrcoef(x[mid], y[mid])[0, 1] > 0.9999


def test_no_corner_returns_the_signal():
    x = np.random.default_rng(0).normal(size=100)
    assert np.array_equal(zero_phase_filter(x, FS), x)


def test_corner_above_nyquist_is_refused():
    with pytest.raises(InvalidModelError):
        zero_phase_filter(np.zeros(100), 50.0, high_hz=40.0)

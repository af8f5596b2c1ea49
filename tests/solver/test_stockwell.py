"""S-transform: tones read their amplitude, chirps their instantaneous frequency."""

import time

import numpy as np
import pytest

from solver.errors import InvalidModelError, ResourceLimitError
from solver.stockwell import (
    analytic_spectrum,
    decimated_s_transform,
    inverse_s_transform,
    s_transform_rows,
    stockwell,
)

FS = 1000.0  # Hz


@pytest.mark.parametrize("f0, amplitude", [(50.0, 3.0), (123.4, 0.7), (5.2, 10.0)])
def test_pure_tone_peaks_at_its_frequency_with_its_amplitude(f0, amplitude):
    t = np.arange(0.0, 4.0, 1 / FS)
    x = amplitude * np.cos(2 * np.pi * f0 * t + 0.3)
    _, f, mag = stockwell(x, FS, f_max_hz=200.0)
    mid = slice(t.size // 4, 3 * t.size // 4)
    profile = mag[:, mid].mean(axis=1)
    assert f[np.argmax(profile)] == pytest.approx(f0, abs=FS / t.size)
    assert mag[np.argmax(profile), mid] == pytest.approx(amplitude, rel=0.01)


def test_without_the_analytic_normalisation_a_tone_would_read_half():
    # guard against a regression to the plain spectrum: positive bins are doubled
    t = np.arange(0.0, 1.0, 1 / FS)
    spectrum = analytic_spectrum(np.cos(2 * np.pi * 40.0 * t))
    assert abs(spectrum[40]) == pytest.approx(1.0)
    assert abs(np.fft.fft(np.cos(2 * np.pi * 40.0 * t))[40] / t.size) == pytest.approx(0.5)
    assert np.abs(spectrum[t.size // 2 + 1:]).max() == 0.0


def test_linear_chirp_ridge_follows_the_instantaneous_frequency():
    t = np.arange(0.0, 4.0, 1 / FS)
    f0, rate = 20.0, 20.0  # 20 -> 100 Hz
    x = np.cos(2 * np.pi * (f0 * t + 0.5 * rate * t**2))
    _, f, mag = stockwell(x, FS, f_min_hz=5.0, f_max_hz=150.0)
    inner = slice(int(0.1 * t.size), int(0.9 * t.size))
    ridge = f[np.argmax(mag[:, inner], axis=0)]
    inst = f0 + rate * t[inner]
    assert np.max(np.abs(ridge - inst) / inst) < 0.02
    assert np.mean(mag.max(axis=0)[inner]) == pytest.approx(1.0, rel=0.03)


def test_burst_is_located_in_time():
    t = np.arange(0.0, 2.0, 1 / FS)
    x = np.where(np.abs(t - 1.2) < 0.05, np.cos(2 * np.pi * 250.0 * t), 0.0)
    ts, f, mag = stockwell(x, FS, f_min_hz=200.0, f_max_hz=300.0)
    row = np.argmin(np.abs(f - 250.0))
    assert ts[np.argmax(mag[row])] == pytest.approx(1.2, abs=0.02)


def test_inverse_reconstructs_the_signal():
    x = np.random.default_rng(1).normal(size=501)
    rows = np.arange(x.size // 2 + 1)
    s = s_transform_rows(analytic_spectrum(x), rows)
    assert np.allclose(inverse_s_transform(s), x, atol=1e-10)
    x = x[:500]  # even length
    s = s_transform_rows(analytic_spectrum(x), np.arange(251))
    assert np.allclose(inverse_s_transform(s), x, atol=1e-10)


def test_row_zero_is_the_mean():
    x = 5.0 + np.sin(np.linspace(0, 20, 400))
    _, f, mag = stockwell(x, FS, f_max_hz=10.0)
    assert f[0] == 0.0 and np.allclose(mag[0], x.mean())


def test_decimated_transform_of_26000_samples_is_cheap_and_keeps_the_amplitude():
    fs = 10_000.0  # the simulator's 1e-4 s step
    t = np.arange(26_000) / fs
    x = 61.7 + 2.0 * np.cos(2 * np.pi * 47.5 * t) + np.where(np.abs(t - 1.3) < 0.01,
                                                             1.5 * np.cos(2 * np.pi * 400 * t), 0)
    start = time.perf_counter()
    out = decimated_s_transform(x, fs, max_times=300, max_freqs=150)
    elapsed = time.perf_counter() - start
    mag = np.asarray(out["magnitude"])
    f, ts = np.asarray(out["f_hz"]), np.asarray(out["t_s"])
    assert mag.shape == (f.size, ts.size) and f.size <= 150 and ts.size <= 300
    assert f.max() <= 500.0 and ts[0] > 0 and ts[-1] < 2.6
    row = np.argmin(np.abs(f - 47.5))
    assert abs(f[row] - 47.5) < 2.0
    assert np.median(mag[row]) == pytest.approx(2.0, rel=0.02)
    burst = mag[np.argmin(np.abs(f - 400.0))]
    assert ts[np.argmax(burst)] == pytest.approx(1.3, abs=0.02)
    assert elapsed < 20.0  # the full 13 000 x 26 000 transform would take minutes (and GBs)


def test_full_resolution_guard_and_bad_input():
    with pytest.raises(ResourceLimitError):
        stockwell(np.zeros(26_000), 10_000.0)
    with pytest.raises(InvalidModelError):
        stockwell(np.array([1.0, np.nan, 0.0, 1.0, 2.0]), FS)
    with pytest.raises(InvalidModelError):
        stockwell(np.zeros(100), FS, f_min_hz=300.0, f_max_hz=200.0)
    with pytest.raises(InvalidModelError):
        stockwell(np.zeros(100), FS, gamma=0.0)

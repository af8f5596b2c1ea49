"""Irregularity spectra and samples: Welch PSD, RMS, determinism, scenario kinds."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import welch

from solver.errors import InvalidModelError
from solver.irregularity import (
    SPECTRA,
    FlatProfile,
    HarmonicProfile,
    SampledProfile,
    SumProfile,
    build_irregularity,
    sample_psd,
    spectrum_rms_m,
)
from solver.scenario import IrregularitySpec


@pytest.mark.parametrize(("name", "band", "rms_mm"), [
    ("china_hsr", (2.0, 200.0), 1.22),  # REFERENCE 4 (derived)
    ("china_hsr", (2.0, 120.0), 0.72),  # REFERENCE 4 (derived)
    ("german_low", (1.0, 120.0), 2.57),  # REFERENCE 4 (derived)
])
def test_spectrum_rms_matches_reference_figures(name, band, rms_mm):
    assert 1e3 * spectrum_rms_m(SPECTRA[name], band) == pytest.approx(rms_mm, rel=0.01)


def test_china_spectrum_is_continuous_at_its_breakpoints():
    density = SPECTRA["china_hsr"].density
    for f in (0.0187, 0.0474, 0.1533):
        below, above = density(np.array([f * (1 - 1e-9), f * (1 + 1e-9)]))
        assert above == pytest.approx(below, rel=0.01)


def test_german_high_is_the_low_spectrum_scaled():
    f = np.geomspace(0.01, 1.0, 7)
    ratio = SPECTRA["german_high"].density(f) / SPECTRA["german_low"].density(f)
    np.testing.assert_allclose(ratio, 1.080e-6 / 4.032e-7)


@pytest.mark.parametrize("name", ["china_hsr", "german_low"])
def test_sample_psd_by_welch_and_rms_match_the_target(name):
    spectrum = SPECTRA[name]
    lo, hi = spectrum.default_band_m
    length = 60_000.0
    profile = sample_psd(spectrum, (lo, hi), seed=7, x_start_m=0.0, length_m=length)
    dx = lo / 4  # band-limited: resampling at 4 points per shortest wavelength is exact enough
    z = profile(np.arange(0.0, length, dx))
    f, psd = welch(z, fs=1 / dx, nperseg=int(round(4 * hi / dx)))
    inside = (f > 1.3 / hi) & (f < 0.75 / lo)  # away from the band edges' window leakage
    assert inside.sum() > 100
    np.testing.assert_array_less(np.abs(psd[inside] / spectrum.density(f[inside]) - 1), 0.2)
    assert np.std(z) == pytest.approx(spectrum_rms_m(spectrum, (lo, hi)), rel=0.05)
    shorter = f > 1.5 / lo
    assert np.max(psd[shorter]) < 1e-6 * np.min(psd[inside])  # nothing below lambda_min


def test_same_seed_same_profile_other_seed_other_profile():
    spectrum = SPECTRA["china_hsr"]
    x = np.linspace(10.0, 300.0, 1001)
    a = sample_psd(spectrum, (2.0, 120.0), 3, 0.0, 400.0)(x)
    b = sample_psd(spectrum, (2.0, 120.0), 3, 0.0, 400.0)(x)
    c = sample_psd(spectrum, (2.0, 120.0), 4, 0.0, 400.0)(x)
    assert np.array_equal(a, b)
    assert np.corrcoef(a, c)[0, 1] < 0.5


def test_sample_covers_the_requested_stretch_from_its_start():
    p = sample_psd(SPECTRA["german_low"], (1.0, 120.0), 1, -50.0, 400.0)
    assert p.x_m[0] == -50.0 and p.x_m[-1] >= 350.0


def test_build_irregularity_kinds():
    assert isinstance(build_irregularity(IrregularitySpec(), 0.0, 100.0), FlatProfile)
    h = build_irregularity(IrregularitySpec(kind="harmonic", wavelength_m=20.0, amplitude_mm=2.0),
                           0.0, 100.0)
    np.testing.assert_allclose(h(np.array([0.0, 5.0, 10.0])), [2e-3, 0.0, -2e-3], atol=1e-15)
    meas = build_irregularity(IrregularitySpec(kind="measured", points=[[0, 0], [10, 4], [20, 0]]),
                              0.0, 100.0)
    np.testing.assert_allclose(meas(np.array([5.0, 10.0, 15.0, 50.0])), [2e-3, 4e-3, 2e-3, 0.0])
    psd = build_irregularity(IrregularitySpec(kind="psd", spectrum="german_low", seed=2,
                                              wavelength_band_m=[1.0, 50.0]), 0.0, 300.0)
    assert 1e-4 < np.std(psd(np.linspace(0, 300, 3001))) < 5e-3


@pytest.mark.parametrize(("spec", "field"), [
    (IrregularitySpec(kind="harmonic", amplitude_mm=1.0), "irregularity.wavelength_m"),
    (IrregularitySpec(kind="harmonic", wavelength_m=10.0), "irregularity.amplitude_mm"),
    (IrregularitySpec(kind="psd", spectrum="martian"), "irregularity.spectrum"),
    (IrregularitySpec(kind="psd", wavelength_band_m=[50.0, 2.0]), "irregularity.wavelength_band_m"),
    (IrregularitySpec(kind="measured", points=[[0.0, 1.0]]), "irregularity.points"),
    (IrregularitySpec(kind="measured", points=[[0.0, 1.0], [0.0, 2.0]]), "irregularity.points"),
])
def test_bad_irregularity_names_its_field(spec, field):
    with pytest.raises(InvalidModelError) as err:
        build_irregularity(spec, 0.0, 100.0)
    assert err.value.field == field


def test_sum_profile_adds_settlement_and_geometry():
    dip = SampledProfile(np.array([0.0, 10.0, 20.0]), np.array([0.0, 5e-3, 0.0]))
    wave = HarmonicProfile(4.0, 1e-3)
    x = np.array([0.0, 10.0, 12.0])
    np.testing.assert_allclose(SumProfile((dip, wave))(x), dip(x) + wave(x))

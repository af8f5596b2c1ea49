"""Vertical rail irregularity: none, harmonic, random PSD samples, measured points.

All profiles are downward-positive rail-top deviations in metres, evaluated at
each wheel's own position. Spectra (REFERENCE section 4) are one-sided and are
converted here to ``S(f)`` in m^2/(cycle/m) with ``f`` in cycles/m, so that the
variance of a profile is the integral of ``S`` over ``f``.

Random samples are trigonometric series with deterministic amplitudes
``sqrt(2 S(f_k) df)`` and phases drawn from ``numpy.random.default_rng(seed)``,
summed by one inverse FFT on a fine periodic grid and linearly interpolated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.errors import InvalidModelError
from solver.scenario import IrregularitySpec

# REFERENCE 4: Chinese ballastless high-speed spectrum (TB/T 3352-2014), vertical profile,
# S = A / f^n in mm^2/(1/m), f in 1/m; breakpoints between the four bands.
_CHINA_BREAKS = np.array([0.0187, 0.0474, 0.1533])
_CHINA_A = np.array([1.0544e-5, 3.5588e-3, 1.9784e-2, 3.9488e-4])
_CHINA_N = np.array([3.3891, 1.9271, 1.3643, 3.4516])
# REFERENCE 4: German high-speed spectrum, vertical, Omega in rad/m, S in m^2/(rad/m).
_GERMAN_OMEGA_C = 0.8246
_GERMAN_OMEGA_R = 0.0206
_GERMAN_AV = {"german_low": 4.032e-7, "german_high": 1.080e-6}


def _china_hsr(f: NDArray[np.float64]) -> NDArray[np.float64]:
    band = np.searchsorted(_CHINA_BREAKS, f)
    return _CHINA_A[band] / f ** _CHINA_N[band] * 1e-6  # mm^2 -> m^2


def _german(av: float) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    def density(f: NDArray[np.float64]) -> NDArray[np.float64]:
        om = 2.0 * np.pi * f
        wc2, wr2 = _GERMAN_OMEGA_C**2, _GERMAN_OMEGA_R**2
        s_om = av * wc2 / ((om**2 + wr2) * (om**2 + wc2))
        return 2.0 * np.pi * s_om  # per rad/m -> per cycle/m
    return density


@dataclass(frozen=True, slots=True)
class Spectrum:
    """A one-sided vertical-profile spectrum S(f), m^2/(cycle/m), and its default band."""

    name: str
    density: Callable[[NDArray[np.float64]], NDArray[np.float64]]
    default_band_m: tuple[float, float]
    source: str


SPECTRA: dict[str, Spectrum] = {
    "china_hsr": Spectrum("china_hsr", _china_hsr, (2.0, 200.0),
                          "REFERENCE 4: TB/T 3352-2014 ballastless, valid 2-200 m; "
                          "assumption: power laws extended outside that range"),
    "german_low": Spectrum("german_low", _german(_GERMAN_AV["german_low"]), (1.0, 120.0),
                           "REFERENCE 4: German high-speed spectrum, low interference"),
    "german_high": Spectrum("german_high", _german(_GERMAN_AV["german_high"]), (1.0, 120.0),
                            "REFERENCE 4: German high-speed spectrum, high interference"),
}
DEFAULT_SPECTRUM = "china_hsr"  # assumption: the Chinese spectrum for Chinese ballastless track
DEFAULT_SEED = 0  # assumption: a fixed seed keeps a scenario without one reproducible
POINTS_PER_SHORTEST_WAVELENGTH = 64  # assumption: linear interpolation error < 0.2 % at lambda_min


class Profile:
    """A rail profile z(x) (m, downward +); subclasses implement :meth:`__call__`."""

    def __call__(self, x_m: ArrayLike) -> NDArray[np.float64]:
        raise TypeError("Profile is abstract")


@dataclass(frozen=True, slots=True)
class FlatProfile(Profile):
    """No irregularity."""

    def __call__(self, x_m: ArrayLike) -> NDArray[np.float64]:
        return np.zeros(np.shape(x_m))


@dataclass(frozen=True, slots=True)
class HarmonicProfile(Profile):
    """z = a cos(2 pi x / lambda + phase)."""

    wavelength_m: float
    amplitude_m: float
    phase_rad: float = 0.0

    def __call__(self, x_m: ArrayLike) -> NDArray[np.float64]:
        x = np.asarray(x_m, dtype=float)
        return self.amplitude_m * np.cos(2.0 * np.pi * x / self.wavelength_m + self.phase_rad)


@dataclass(frozen=True, slots=True)
class SampledProfile(Profile):
    """Piecewise-linear profile through points (x_m increasing); end values held outside."""

    x_m: NDArray[np.float64]
    z_m: NDArray[np.float64]

    def __post_init__(self) -> None:
        if self.x_m.ndim != 1 or self.x_m.shape != self.z_m.shape or self.x_m.size < 2:
            raise InvalidModelError("profile needs at least two (x, z) points")
        if np.any(np.diff(self.x_m) <= 0):
            raise InvalidModelError("profile x must be strictly increasing")

    def __call__(self, x_m: ArrayLike) -> NDArray[np.float64]:
        return np.interp(np.asarray(x_m, dtype=float), self.x_m, self.z_m)


@dataclass(frozen=True, slots=True)
class SumProfile(Profile):
    """Sum of profiles (e.g. settlement-induced rail deformation + geometric irregularity)."""

    parts: tuple[Profile, ...]

    def __call__(self, x_m: ArrayLike) -> NDArray[np.float64]:
        total = np.zeros(np.shape(x_m))
        for part in self.parts:
            total = total + part(x_m)
        return total


@dataclass(frozen=True, slots=True)
class FunctionProfile(Profile):
    """A profile given by a vectorised callable x_m -> z_m (e.g. a mapping result)."""

    function: Callable[[NDArray[np.float64]], NDArray[np.float64]]

    def __call__(self, x_m: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(self.function(np.asarray(x_m, dtype=float)), dtype=float)


def _check_band(band_m: tuple[float, float]) -> tuple[float, float]:
    lo, hi = float(band_m[0]), float(band_m[1])
    if not (0 < lo < hi):
        raise InvalidModelError("irregularity.wavelength_band_m: need 0 < min < max",
                                field="irregularity.wavelength_band_m")
    return lo, hi


def spectrum_rms_m(spectrum: Spectrum, band_m: tuple[float, float], n: int = 20_001) -> float:
    """sqrt(integral of S over the band), m (trapezoid on a log-spaced grid)."""
    lo, hi = _check_band(band_m)
    f = np.geomspace(1.0 / hi, 1.0 / lo, n)
    return float(np.sqrt(np.trapezoid(spectrum.density(f), f)))


def sample_psd(spectrum: Spectrum, band_m: tuple[float, float], seed: int,
               x_start_m: float, length_m: float) -> SampledProfile:
    """Random profile over [x_start, x_start + length] with one-sided PSD S in the band.

    The grid spacing is lambda_min / 64 and the period the next power of two
    number of points covering ``length_m``; frequencies are k / period inside
    the band, each with amplitude sqrt(2 S(f_k) df) and a uniform random phase.
    """
    lo, hi = _check_band(band_m)
    if length_m <= 0:
        raise InvalidModelError("profile length must be positive")
    dx = lo / POINTS_PER_SHORTEST_WAVELENGTH
    n = 1 << int(np.ceil(np.log2(max(length_m / dx, 2.0 * hi / dx) + 1)))
    period = n * dx
    k = np.arange(n // 2 + 1)
    f = k / period
    in_band = (f >= 1.0 / hi) & (f <= 1.0 / lo)
    amp = np.zeros(k.size)
    amp[in_band] = np.sqrt(2.0 * spectrum.density(f[in_band]) / period)
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, k.size)
    z = np.fft.irfft(0.5 * n * amp * np.exp(1j * phase), n=n)
    return SampledProfile(x_start_m + dx * np.arange(n), z)


def _required(value: float | None, name: str) -> float:
    if value is None:
        raise InvalidModelError(f"irregularity.{name}: required for this kind",
                                field=f"irregularity.{name}")
    return float(value)


def build_irregularity(spec: IrregularitySpec, x_start_m: float, length_m: float) -> Profile:
    """The geometric irregularity a scenario asks for, valid over [x_start, x_start + length]."""
    if spec.kind == "none":
        return FlatProfile()
    if spec.kind == "harmonic":
        wavelength = _required(spec.wavelength_m, "wavelength_m")
        if wavelength <= 0:
            raise InvalidModelError("irregularity.wavelength_m: must be positive",
                                    field="irregularity.wavelength_m")
        return HarmonicProfile(wavelength, 1e-3 * _required(spec.amplitude_mm, "amplitude_mm"))
    if spec.kind == "psd":
        name = spec.spectrum or DEFAULT_SPECTRUM
        if name not in SPECTRA:
            raise InvalidModelError(f"irregularity.spectrum: one of {', '.join(SPECTRA)}",
                                    field="irregularity.spectrum")
        spectrum = SPECTRA[name]
        band = tuple(spec.wavelength_band_m or spectrum.default_band_m)
        if len(band) != 2:
            raise InvalidModelError("irregularity.wavelength_band_m: two values",
                                    field="irregularity.wavelength_band_m")
        seed = DEFAULT_SEED if spec.seed is None else spec.seed
        return sample_psd(spectrum, band, seed, x_start_m, length_m)
    points = np.asarray(spec.points or [], dtype=float)
    if points.ndim != 2 or points.shape[0] < 2 or points.shape[1] != 2:
        raise InvalidModelError("irregularity.points: at least two [x_m, mm] pairs",
                                field="irregularity.points")
    try:
        return SampledProfile(points[:, 0].copy(), 1e-3 * points[:, 1])
    except InvalidModelError as err:
        raise InvalidModelError(f"irregularity.points: {err.message}",
                                field="irregularity.points") from err

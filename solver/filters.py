"""Zero-phase Butterworth filters for evaluating safety and comfort indices.

Standards filter signals before taking peaks (GB/T 5599-2019 car-body
acceleration 0.4-40 Hz; European practice, EN 14363 / UIC 518, wheel-rail
forces low-passed at 20 Hz, car body 0.4-10 Hz; REFERENCE section 5).
Filtering is forward-backward (``scipy.signal.sosfiltfilt``) so a peak is
not shifted in time.

Ends are padded by odd extension over three periods of the corner (at most the
record), so start-up transients do not masquerade as peaks.

Corner convention
-----------------
A forward-backward pass squares the magnitude response, so a Butterworth
designed at ``f_c`` would be -6 dB there. Each design corner is therefore
moved (the correction of Winter, *Biomechanics and Motor Control of Human
Movement*, for filtfilt) so that the **zero-phase** filter is -3 dB (gain
1/sqrt(2)) exactly at the stated corner. ``order`` is the order of the one-way
design; the zero-phase response rolls off like a filter of order ``2*order``.
A band-pass is a high-pass and a low-pass in cascade, each corrected alone
(exact at each corner when the band is wide, as 0.4-40 Hz is).
"""

from __future__ import annotations

import numpy as np
import scipy.signal as sig
from numpy.typing import ArrayLike, NDArray

from solver.errors import InvalidModelError

DEFAULT_ORDER = 4  # assumption: 4th-order one-way Butterworth (8th-order zero-phase roll-off)
_HALF_POWER = np.sqrt(2.0) - 1.0  # |H|^4 = 1/2  <=>  (f/f_c')^(2n) = sqrt(2) - 1


def _design_corner(corner_hz: float, fs_hz: float, order: int, highpass: bool) -> float:
    """Normalised one-way design corner (0..1 of Nyquist) giving -3 dB zero-phase at ``corner_hz``.

    Bilinear design: one-way ``|H|^2 = 1/(1 + (tan(w/2)/tan(w_c/2))^(2n))`` (low-pass,
    inverted ratio for high-pass), so ``tan(w_c/2)`` is scaled by ``(sqrt 2 - 1)^(+-1/2n)``.
    """
    nyquist = fs_hz / 2.0
    if not 0.0 < corner_hz < nyquist:
        raise InvalidModelError(
            f"filter corner {corner_hz} Hz must lie in (0, {nyquist:g}) Hz for fs = {fs_hz:g} Hz"
        )
    t = np.tan(np.pi * corner_hz / fs_hz)
    shift = _HALF_POWER ** (1.0 / (2 * order))
    t_design = t * shift if highpass else t / shift
    wn = 2.0 * np.arctan(t_design) / np.pi
    if not 0.0 < wn < 1.0:
        raise InvalidModelError(f"filter corner {corner_hz} Hz too close to Nyquist {nyquist:g} Hz")
    return float(wn)


def butterworth_sections(
    fs_hz: float, *, low_hz: float | None = None, high_hz: float | None = None,
    order: int = DEFAULT_ORDER,
) -> list[NDArray[np.float64]]:
    """One-way second-order sections of the high-pass (``low_hz``) and/or low-pass (``high_hz``).

    Returns a list of sos arrays (each ``(n_sections, 6)``), applied in cascade.
    """
    if order < 1:
        raise InvalidModelError("filter order must be at least 1")
    if low_hz is not None and high_hz is not None and low_hz >= high_hz:
        raise InvalidModelError(f"filter band [{low_hz}, {high_hz}] Hz is empty")
    sections = []
    if low_hz is not None:
        wn = _design_corner(low_hz, fs_hz, order, highpass=True)
        sections.append(sig.butter(order, wn, btype="highpass", output="sos"))
    if high_hz is not None:
        wn = _design_corner(high_hz, fs_hz, order, highpass=False)
        sections.append(sig.butter(order, wn, btype="lowpass", output="sos"))
    return sections


def zero_phase_filter(
    signal: ArrayLike, fs_hz: float, *, low_hz: float | None = None,
    high_hz: float | None = None, order: int = DEFAULT_ORDER,
) -> NDArray[np.float64]:
    """Zero-phase Butterworth high-/low-/band-pass along the last axis.

    Parameters
    ----------
    signal : (..., n_t) uniformly sampled signal.
    fs_hz : sampling frequency, Hz.
    low_hz, high_hz : -3 dB corners of the zero-phase response, Hz (None: no high-/low-pass).
    order : order of the one-way Butterworth design.

    Returns
    -------
    (..., n_t) filtered signal; the input unchanged (as float) when both corners are None.
    """
    y = np.asarray(signal, dtype=float)
    sections = butterworth_sections(fs_hz, low_hz=low_hz, high_hz=high_hz, order=order)
    corners = [c for c in (low_hz, high_hz) if c is not None]
    for sos, corner in zip(sections, corners, strict=True):
        y = sig.sosfiltfilt(sos, y, axis=-1, padlen=_padding(y.shape[-1], fs_hz, corner))
    return y


def _padding(n_t: int, fs_hz: float, corner_hz: float) -> int:
    """Odd-extension length: three periods of the corner (the filter's memory), at most n_t - 1.

    scipy's default (a few samples) leaves start-up transients of a 0.4 Hz high-pass
    in a 2-3 s record as large as the signal; three corner periods make them negligible.
    """
    return int(min(n_t - 1, np.ceil(3.0 * fs_hz / corner_hz)))


def zero_phase_gain(
    f_hz: ArrayLike, fs_hz: float, *, low_hz: float | None = None,
    high_hz: float | None = None, order: int = DEFAULT_ORDER,
) -> NDArray[np.float64]:
    """Amplitude gain of :func:`zero_phase_filter` at frequencies ``f_hz`` (shape of ``f_hz``)."""
    f = np.asarray(f_hz, dtype=float)
    gain = np.ones_like(f)
    for sos in butterworth_sections(fs_hz, low_hz=low_hz, high_hz=high_hz, order=order):
        _, h = sig.sosfreqz(sos, worN=f.ravel(), fs=fs_hz)
        gain *= (np.abs(h) ** 2).reshape(f.shape)
    return gain

"""Discrete Stockwell (S-) transform, FFT-based (REFERENCE section 7; seed eq. 24-25).

For a signal ``x[j]``, ``j = 0..N-1`` sampled at ``fs``, with ``X = FFT(x) / N``::

    S[n, j] = sum_m  Xa[m + n] * exp(-2 pi^2 m^2 gamma^2 / n^2) * exp(+i 2 pi m j / N),  n >= 1
    S[0, j] = mean(x)

row ``n`` at frequency ``n fs / N``, time ``j / fs``; ``m`` runs over the signed FFT
indices and ``m + n`` is taken modulo ``N`` (the transform is circular, as the FFT).

Normalisation: ``Xa`` is the spectrum of the **analytic signal** (positive
frequencies doubled, negative ones removed), so ``|S|`` at a tone's row equals
the tone's cosine amplitude; without it the S-transform reads half. The
Gaussian's width in time is ``gamma / f``; ``gamma = 1`` is Stockwell's original.
Rows are computed only where asked (a frequency band, a decimated set), so a
26 000-sample wheel-force record costs a few hundred FFTs, not a 13 000 x 26 000
matrix.

The PyPI package ``stockwell`` implements the same algorithm but is GPL-3
licensed (C core with FFTW): not suitable to bundle in a service, hence this
NumPy implementation.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.errors import InvalidModelError, ResourceLimitError

MAX_CELLS = 20_000_000  # resource guard: |S| cells of a full-resolution transform (~160 MB)
_BATCH_CELLS = 2_000_000  # rows are transformed in batches of about this many complex values


def analytic_spectrum(signal: ArrayLike) -> NDArray[np.complex128]:
    """(N,) spectrum ``FFT(x)/N`` of the analytic signal: ``2X`` for 0 < k < N/2, 0 above N/2."""
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1 or x.size < 4 or not np.all(np.isfinite(x)):
        raise InvalidModelError("the S-transform needs a finite 1D signal of at least 4 samples")
    n = x.size
    weight = np.zeros(n)
    weight[0] = 1.0
    weight[1:(n + 1) // 2] = 2.0
    if n % 2 == 0:
        weight[n // 2] = 1.0
    return np.fft.fft(x) / n * weight


def s_transform_rows(
    spectrum: NDArray[np.complex128], rows: NDArray[np.int64], gamma: float = 1.0,
) -> NDArray[np.complex128]:
    """Complex S-transform rows from an analytic spectrum.

    Parameters
    ----------
    spectrum : (N,) output of :func:`analytic_spectrum`.
    rows : (n_rows,) frequency indices 0..N//2 (row n at ``n fs / N``).
    gamma : window width factor (> 0).

    Returns
    -------
    (n_rows, N) complex S at every sample time.
    """
    n = spectrum.size
    m = np.fft.fftfreq(n, 1.0 / n)  # signed indices 0, 1, .., -1
    rows = np.asarray(rows, dtype=np.int64)
    safe = np.maximum(rows, 1)[:, None].astype(float)
    window = np.exp(-2.0 * np.pi**2 * (m[None, :] * gamma) ** 2 / safe**2)
    shifted = spectrum[(np.arange(n)[None, :] + rows[:, None]) % n]
    out = np.fft.ifft(shifted * window, axis=-1) * n
    out[rows == 0] = spectrum[0]
    return out


def _rows_in_band(n: int, fs_hz: float, f_min_hz: float, f_max_hz: float | None) -> NDArray:
    if not fs_hz > 0:
        raise InvalidModelError("fs_hz must be positive")
    f_max = fs_hz / 2.0 if f_max_hz is None else min(f_max_hz, fs_hz / 2.0)
    if not 0.0 <= f_min_hz <= f_max:
        raise InvalidModelError(f"frequency band [{f_min_hz}, {f_max_hz}] Hz is empty or invalid")
    rows = np.arange(int(np.ceil(f_min_hz * n / fs_hz)), int(np.floor(f_max * n / fs_hz)) + 1)
    rows = rows[rows <= n // 2]
    if rows.size == 0:
        raise InvalidModelError("no frequency row in the band: the record is too short")
    return rows


def _check_gamma(gamma: float) -> None:
    if not gamma > 0:
        raise InvalidModelError("gamma must be positive")


def stockwell(
    signal: ArrayLike, fs_hz: float, *, f_min_hz: float = 0.0, f_max_hz: float | None = None,
    gamma: float = 1.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Magnitude of the S-transform at full time resolution over a frequency band.

    Parameters
    ----------
    signal : (N,) uniformly sampled signal.
    fs_hz : sampling frequency, Hz.
    f_min_hz, f_max_hz : band of rows returned, Hz (``f_max_hz`` None: Nyquist).
    gamma : window width factor.

    Returns
    -------
    t_s : (N,) times, s, from 0.
    f_hz : (n_f,) row frequencies ``n fs / N``, Hz.
    magnitude : (n_f, N) ``|S|``, in the signal's unit (a tone reads its amplitude).

    Raises
    ------
    ResourceLimitError
        When ``n_f * N`` exceeds :data:`MAX_CELLS` (use :func:`decimated_s_transform`).
    """
    _check_gamma(gamma)
    spectrum = analytic_spectrum(signal)
    n = spectrum.size
    rows = _rows_in_band(n, fs_hz, f_min_hz, f_max_hz)
    if rows.size * n > MAX_CELLS:
        raise ResourceLimitError(
            f"S-transform of {rows.size} x {n} cells exceeds {MAX_CELLS}: narrow the band "
            "or use decimated_s_transform"
        )
    magnitude = np.concatenate([np.abs(s_transform_rows(spectrum, batch, gamma))
                                for batch in _batches(rows, n)])
    return np.arange(n) / fs_hz, rows * fs_hz / n, magnitude


def _batches(rows: NDArray[np.int64], n: int) -> list[NDArray[np.int64]]:
    size = max(1, _BATCH_CELLS // n)
    return [rows[i:i + size] for i in range(0, rows.size, size)]


def decimated_s_transform(
    signal: ArrayLike, fs_hz: float, *, max_times: int = 400, max_freqs: int = 200,
    f_min_hz: float = 0.0, f_max_hz: float | None = 500.0, gamma: float = 1.0,
    t0_s: float = 0.0,
) -> dict[str, object]:
    """S-transform magnitude decimated for output (JSON lists), with its axes.

    Rows: at most ``max_freqs`` rows spread evenly over the band (default 0-500 Hz, the
    range of the seed's Fig. 16/17/22; ``f_max_hz=None`` for Nyquist). Times: blocks of
    ``ceil(N / max_times)`` samples, each reported by its **peak** ``|S|`` (so a short
    burst, as at a rail kink, is not lost) at the block's mid time.

    Returns
    -------
    ``{"t_s": [n_t], "f_hz": [n_f], "magnitude": [[n_t] * n_f], "gamma", "normalisation"}``.
    """
    _check_gamma(gamma)
    if max_times < 1 or max_freqs < 1:
        raise InvalidModelError("max_times and max_freqs must be at least 1")
    spectrum = analytic_spectrum(signal)
    n = spectrum.size
    rows = _rows_in_band(n, fs_hz, f_min_hz, f_max_hz)
    if rows.size > max_freqs:
        rows = np.unique(np.round(np.linspace(rows[0], rows[-1], max_freqs)).astype(np.int64))
    block = int(np.ceil(n / max_times))
    starts = np.arange(0, n, block)
    mid = (starts + np.minimum(starts + block, n) - 1) / 2.0
    peaks = [np.maximum.reduceat(np.abs(s_transform_rows(spectrum, b, gamma)), starts, axis=-1)
             for b in _batches(rows, n)]
    return {
        "t_s": (t0_s + mid / fs_hz).tolist(),
        "f_hz": (rows * fs_hz / n).tolist(),
        "magnitude": np.concatenate(peaks).tolist(),
        "gamma": gamma,
        "normalisation": "analytic signal: a pure tone reads its cosine amplitude; "
                         "block peak over each output time step",
    }


def inverse_s_transform(s_rows: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Signal from the complex S-transform rows 0..N//2 (all of them, at full time resolution).

    Time-averaging row ``n`` returns the analytic spectrum ``Xa[n]`` (the window is 1 at
    ``m = 0``); undoing the analytic weighting and the Hermitian symmetry gives ``x``.

    Parameters
    ----------
    s_rows : (N//2 + 1, N) output of :func:`s_transform_rows` for ``rows = arange(N//2 + 1)``.
    """
    n_rows, n = s_rows.shape
    if n_rows != n // 2 + 1:
        raise InvalidModelError("the inverse needs every row 0..N//2")
    half = s_rows.mean(axis=1)
    half[1:(n + 1) // 2] /= 2.0
    spectrum = np.zeros(n, dtype=complex)
    spectrum[:n_rows] = half
    k = np.arange(1, (n + 1) // 2)
    spectrum[n - k] = np.conj(half[k])
    return np.real(np.fft.ifft(spectrum * n))

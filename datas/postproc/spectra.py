"""Spectra for the analysis: Welch estimates, peaks, and the baseline's von Karman model.

Thin layers over ``scipy.signal.welch``; the segment length is chosen from the record
length so that a 10-minute segment averages several windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal

__all__ = [
    "Spectrum",
    "welch_spectrum",
    "peak_frequency",
    "resample_uniform",
    "von_karman_u",
    "length_scale_u",
]


@dataclass(frozen=True)
class Spectrum:
    """A one-sided power spectral density ``Pxx`` (units^2/Hz) at ``f`` (Hz)."""

    f: NDArray[np.float64]
    Pxx: NDArray[np.float64]
    fs: float
    nperseg: int

    @property
    def bin_hz(self) -> float:
        return self.fs / self.nperseg


def resample_uniform(
    t_s: NDArray[np.float64], x: NDArray[np.float64], fs: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Linear interpolation of ``x(t)`` onto a uniform grid of rate ``fs`` (Hz)."""
    if len(t_s) < 2:
        return np.asarray(t_s, float), np.asarray(x, float)
    grid = np.arange(t_s[0], t_s[-1], 1.0 / fs)
    return grid, np.interp(grid, t_s, x)


def welch_spectrum(
    x: NDArray[np.float64], fs: float, window_s: float = 256.0, min_windows: int = 2
) -> Spectrum | None:
    """Welch PSD of ``x`` sampled at ``fs`` with Hann windows of about ``window_s``.

    The window shrinks for short records so that at least ``min_windows`` half-overlapping
    windows fit; returns None when the record is too short for that (under 32 samples a
    window).
    """
    n = len(x)
    nperseg = int(min(round(window_s * fs), n))
    if n < nperseg * (min_windows + 1) / 2:
        nperseg = int(2 * n / (min_windows + 1))
    if nperseg < 32:
        return None
    f, p = signal.welch(x, fs=fs, window="hann", nperseg=nperseg, detrend="linear")
    return Spectrum(f, p, fs, nperseg)


def peak_frequency(spec: Spectrum, f_lo: float, f_hi: float) -> float | None:
    """Frequency (Hz) of the largest PSD value in [f_lo, f_hi], refined by a parabola."""
    m = (spec.f >= f_lo) & (spec.f <= f_hi)
    idx = np.flatnonzero(m)
    if len(idx) == 0:
        return None
    k = int(idx[np.argmax(spec.Pxx[idx])])
    if 0 < k < len(spec.f) - 1:
        a, b, c = np.log(spec.Pxx[k - 1 : k + 2] + 1e-300)
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
        return float(spec.f[k] + np.clip(shift, -0.5, 0.5) * spec.bin_hz)
    return float(spec.f[k])


def length_scale_u(z_m: float, z0_m: float = 0.03) -> float:
    """L_u = 25 z^0.35 z0^-0.063 (ESDU 74031's form, baseline-model.md), m."""
    return 25.0 * max(z_m, 0.1) ** 0.35 * z0_m**-0.063


def von_karman_u(
    f: NDArray[np.float64], sigma_u: float, U: float, L_u: float
) -> NDArray[np.float64]:
    """One-sided along-wind von Karman spectrum S_u(f) (m^2/s^2/Hz), baseline-model.md."""
    n = f * L_u / U
    return 4.0 * sigma_u**2 * (L_u / U) / (1.0 + 70.8 * n**2) ** (5.0 / 6.0)

"""Wind: von Karman spectra, random-phase Fourier synthesis, direction meander."""

from __future__ import annotations

import math

import numpy as np

#: sample step of every synthesised turbulence series (s); the page asks for <= 0.05 s
DT_WIND = 0.025


def s_u(f: np.ndarray, sigma: float, L: float, U: float) -> np.ndarray:
    """One-sided von Karman along-wind spectrum (m^2/s^2/Hz)."""
    return 4.0 * sigma**2 * (L / U) / (1.0 + 70.8 * (f * L / U) ** 2) ** (5.0 / 6.0)


def s_v(f: np.ndarray, sigma: float, L: float, U: float) -> np.ndarray:
    """One-sided von Karman cross-wind (and vertical) spectrum."""
    n = f * L / U
    return 4.0 * sigma**2 * (L / U) * (1.0 + 755.2 * n**2) / (1.0 + 283.2 * n**2) ** (11.0 / 6.0)


def synthesize(
    rng: np.random.Generator,
    kind: str,
    sigma: float,
    L: float,
    U: float,
    duration: float,
    dt: float = DT_WIND,
) -> np.ndarray:
    """A zero-mean series at ``dt`` covering [0, duration] (plus two samples).

    Sum of cosines at f_k = k / P (k >= 1, the mean bin left empty) with amplitudes
    sqrt(2 S(f_k) df) and independent uniform phases, evaluated by an inverse real FFT;
    P, the period, is a power of two of samples at least twice the duration, so the series
    never repeats within a segment.
    """
    nsamp = int(math.ceil(duration / dt)) + 2
    if sigma <= 0.0:
        return np.zeros(nsamp)
    N = 1 << int(math.ceil(math.log2(max(2 * nsamp, 64))))
    df = 1.0 / (N * dt)
    f = np.arange(N // 2 + 1) * df
    S = s_u(f, sigma, L, U) if kind == "u" else s_v(f, sigma, L, U)
    amp = np.sqrt(2.0 * S * df)
    amp[0] = 0.0
    amp[-1] = 0.0
    phase = rng.uniform(0.0, 2.0 * math.pi, size=f.size)
    coef = amp * np.exp(1j * phase) * (N / 2.0)
    x = np.fft.irfft(coef, n=N)
    return x[:nsamp].copy()


def meander(
    rng: np.random.Generator, sigma_deg: float, tau: float, duration: float, dt: float = 0.1
) -> np.ndarray:
    """First-order Gauss-Markov direction offset (degrees), stationary from its first sample."""
    nsamp = int(math.ceil(duration / dt)) + 2
    out = np.empty(nsamp)
    a = math.exp(-dt / tau)
    b = sigma_deg * math.sqrt(1.0 - a * a)
    xi = rng.standard_normal(nsamp)
    out[0] = sigma_deg * xi[0]
    for k in range(1, nsamp):
        out[k] = a * out[k - 1] + b * xi[k]
    return out

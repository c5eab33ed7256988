"""The wind: mean power-law profile, von Karman turbulence, direction meander, anemometers.

As in MoorDyn's ``Waves``, the environment is asked, not computed by the objects: this module
turns the configuration and seeded generators into time series that the kernels interpolate
(baseline page, section "Wind"):

- mean wind ``U(z) = U_ref (z / z_ref)^m`` (eq. 1), z floored at ``z_min``;
- u'(t), v'(t) at the aerostat's mean height ``z_a`` (frozen there, functions of time only),
  von Karman spectra with ``sigma_u = I U_ref``, ``sigma_v = 0.78 sigma_u``,
  ``L_u = 25 z^0.35 z0^-0.063`` (ESDU 74031), ``L_v = 0.5 L_u``; w'(t) only for the
  ``vertical_gusts`` effect (spectrum of the form of S_v);
- synthesis by a random-phase Fourier series on a 0.05 s (or finer) grid, phases drawn from a
  seeded ``np.random.Generator``, periodic on the record (a longer period on request);
- the mean direction's meander (``wind_direction_meander``): a first-order Gauss-Markov
  process, one realisation for the flight;
- anemometers at 3, 5, 10 m: ``U(h) + u'_h(t)`` and the vane ``direction + atan2(v'_h,
  U(h) + u'_h)``, each height its own realisation with the 10 m intensity and its own L_u.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray
from scipy.fft import next_fast_len
from scipy.signal import lfilter

from datas.errors import SimulationError
from datas.sim.config import Resolved

__all__ = [
    "SIGMA_V_RATIO",
    "L_V_RATIO",
    "U_mean",
    "L_u_esdu",
    "S_u",
    "S_v",
    "random_phase_series",
    "series_length",
    "gauss_markov",
    "AnemometerRaw",
    "Streams",
    "wind_inputs",
    "meander_series",
    "anemometer_inputs",
]

SIGMA_V_RATIO = 0.78  # sigma_v / sigma_u
L_V_RATIO = 0.5  # L_v / L_u

FloatArray = NDArray[np.float64]


def U_mean(
    z: float | FloatArray, U_ref: float, m: float, z_ref: float = 10.0, z_min: float = 0.1
) -> float | FloatArray:
    """Mean wind speed of the power law, eq. 1 (m/s).

    Parameters
    ----------
    z : float or array
        Height above the ground (m); below ``z_min`` taken as ``z_min``.
    U_ref : float
        Mean wind at ``z_ref`` (m/s).
    m : float
        Shear exponent.
    """
    z = np.maximum(z, z_min)
    return U_ref * (z / z_ref) ** m


def L_u_esdu(z: float, z0: float = 0.03) -> float:
    """Along-wind integral length scale ``L_u = 25 z^0.35 z0^-0.063`` (m), ESDU 74031's form.

    Parameters
    ----------
    z : float
        Height (m).
    z0 : float
        Roughness length (m).
    """
    return 25.0 * z**0.35 * z0**-0.063


def S_u(f: FloatArray, sigma_u: float, L_u: float, U: float) -> FloatArray:
    """One-sided von Karman along-wind spectrum (m^2/s^2/Hz), f in Hz.

    ``S_u(f) = 4 sigma_u^2 (L_u / U) / (1 + 70.8 (f L_u / U)^2)^(5/6)``
    """
    n = np.asarray(f) * L_u / U
    return 4.0 * sigma_u**2 * (L_u / U) / (1.0 + 70.8 * n**2) ** (5.0 / 6.0)


def S_v(f: FloatArray, sigma_v: float, L_v: float, U: float) -> FloatArray:
    """One-sided von Karman cross-wind (and vertical) spectrum (m^2/s^2/Hz), f in Hz.

    ``S_v(f) = 4 sigma_v^2 (L_v / U) (1 + 755.2 n^2) / (1 + 283.2 n^2)^(11/6)``, n = f L_v / U.
    """
    n = np.asarray(f) * L_v / U
    return (
        4.0 * sigma_v**2 * (L_v / U) * (1.0 + 755.2 * n**2) / (1.0 + 283.2 * n**2) ** (11.0 / 6.0)
    )


def series_length(duration_s: float, dt_s: float) -> int:
    """Number of samples :func:`random_phase_series` returns: N + 1, N even, N dt >= duration."""
    N = int(np.ceil(duration_s / dt_s - 1e-9))
    return max(N + (N % 2), 4) + 1


PERIOD_FACTOR = 1.0
"""A random-phase series repeats after this many times the length it covers: 1, periodic on
the record, as the baseline page's independent implementation evidently is (its eq. 3 C_D
scatters 0.025 per flight; with a period of 8 records the tower's and the aerostat's
record means scatter as a stationary process's and the analysis's 8-flight checks of eq. 3
miss their 0.02). The default of ``WindParams.period_factor``."""


def random_phase_series(
    psd: Callable[[FloatArray], FloatArray],
    duration_s: float,
    dt_s: float,
    rng: np.random.Generator,
    period_factor: float = PERIOD_FACTOR,
) -> FloatArray:
    """A zero-mean Gaussian-like series of one-sided spectrum ``psd`` by random phases.

    ``x(t) = sum_k sqrt(2 S(f_k) df) cos(2 pi f_k t + phi_k)``, ``f_k = k df``, ``df = 1 / P``,
    k = 1 .. M/2 - 1 (no mean, no Nyquist term), phases uniform in [0, 2 pi); evaluated by an
    inverse real FFT of M samples on the period ``P = M dt_s >= period_factor * duration_s``,
    of which the first :func:`series_length` cover ``duration_s``.

    With ``period_factor`` > 1 the record's mean is not zero by construction: a window of
    length T of a stationary process has a mean of variance ``~ S(0) / (2 T)``, of which
    the discrete sum keeps the fraction ``1 - T / P``. The diagnosis's members are made so
    (``WindParams.period_factor``, :data:`datas.diagnose.simsource.RECORD_PERIOD_FACTOR`).

    Parameters
    ----------
    psd : callable
        One-sided spectrum of f (Hz), in units^2/Hz.
    duration_s : float
        Length to cover (s).
    dt_s : float
        Sample interval (s).
    rng : numpy.random.Generator
        Source of the phases.
    period_factor : float
        The period over the length covered (>= 1; 1 gives a series periodic on the record).

    Returns
    -------
    x : (series_length(duration_s, dt_s),) array
        Samples at t = k dt_s.
    """
    n = series_length(duration_s, dt_s)
    M = n - 1  # even; periodic on the record
    if period_factor > 1.0:
        M = next_fast_len(int(np.ceil(period_factor * M)), real=True)
        M += M % 2
    df = 1.0 / (M * dt_s)
    k = np.arange(1, M // 2)
    f = k * df
    amp = np.sqrt(2.0 * psd(f) * df)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=k.size)
    c = np.zeros(M // 2 + 1, dtype=complex)
    c[1 : M // 2] = 0.5 * M * amp * np.exp(1j * phase)
    x = np.fft.irfft(c, n=M)
    if M == n - 1:
        return np.append(x, x[0])  # periodic on the record: the last equals the first
    return x[:n].copy()  # not a view that keeps the whole period alive


def gauss_markov(
    sigma: float, tau_s: float, n_samples: int, dt_s: float, rng: np.random.Generator
) -> FloatArray:
    """A stationary first-order Gauss-Markov (Ornstein-Uhlenbeck) process, exact sampling.

    ``x_{k+1} = a x_k + sigma sqrt(1 - a^2) xi_k``, ``a = exp(-dt / tau)``, ``x_0 ~ N(0, sigma^2)``.

    Parameters
    ----------
    sigma : float
        Standard deviation (units of x).
    tau_s : float
        Time constant (s).
    n_samples : int
    dt_s : float
        Sample interval (s).
    rng : numpy.random.Generator
    """
    if sigma == 0.0:
        return np.zeros(n_samples)
    a = np.exp(-dt_s / tau_s)
    xi = rng.standard_normal(n_samples)
    drive = sigma * np.sqrt(1.0 - a * a) * xi
    drive[0] = sigma * xi[0]  # stationary start
    return lfilter([1.0], [1.0, -a], drive)  # x_k = a x_{k-1} + drive_k


@dataclass(frozen=True)
class AnemometerRaw:
    """What the simulated anemometers see, on the wind grid (before interval averaging).

    Attributes
    ----------
    t_s : (N,) array
        Times from the segment's start (s).
    heights_m : tuple of float
    speed_mps : (n_heights, N) array
        ``U(h) + u'_h(t)`` (m/s).
    direction_deg : (n_heights, N) array
        Where the wind blows from, degrees clockwise from north, unwrapped (not reduced to
        [0, 360)): the mean direction + the meander + ``atan2(v'_h, U(h) + u'_h)``.
    """

    t_s: FloatArray
    heights_m: tuple[float, ...]
    speed_mps: FloatArray
    direction_deg: FloatArray


def check_series(name: str, x: FloatArray) -> None:
    """Raise SimulationError if a synthesised series is not finite."""
    if not np.all(np.isfinite(x)):
        raise SimulationError(f"wind synthesis produced non-finite values in {name}")


@dataclass(frozen=True)
class Streams:
    """Independent random streams of a segment, all from its seed (common random numbers:
    switching an effect on does not change the other streams)."""

    u: np.random.Generator
    v: np.random.Generator
    w: np.random.Generator
    anemometers: tuple[tuple[np.random.Generator, np.random.Generator], ...]

    @classmethod
    def from_seed(cls, seed: int, n_heights: int) -> Streams:
        ss = np.random.SeedSequence(seed)
        kids = ss.spawn(3 + 2 * n_heights)
        g = [np.random.default_rng(k) for k in kids]
        anem = tuple((g[3 + 2 * i], g[4 + 2 * i]) for i in range(n_heights))
        return cls(u=g[0], v=g[1], w=g[2], anemometers=anem)


def meander_series(res: Resolved, t0_s: float, n: int, dtw: float, flight_seed: int) -> FloatArray:
    """The meander beta (rad) of the flight's one realisation, on the segment's grid.

    Generated from ``flight_seed`` over the flight from t = 0 to the segment's end, so that
    every segment of a flight (its start ``t0_s`` within the flight) sees the same process.
    """
    if res.sigma_theta_deg == 0.0:
        return np.zeros(n)
    rng = np.random.default_rng(np.random.SeedSequence(flight_seed).spawn(1)[0])
    k0 = t0_s / dtw
    n_fl = int(math.ceil(k0)) + n + 2
    beta_fl = gauss_markov(math.radians(res.sigma_theta_deg), res.tau_theta_s, n_fl, dtw, rng)
    t_fl = np.arange(n_fl) * dtw
    return np.interp(t0_s + np.arange(n) * dtw, t_fl, beta_fl)


def wind_inputs(
    res: Resolved,
    z_a: float,
    duration_s: float,
    dtw: float,
    streams: Streams,
    beta: FloatArray | None = None,
    turbulence: bool = True,
    period_factor: float = PERIOD_FACTOR,
) -> FloatArray:
    """The kernels' wind input W (4, N): u', v', w' at the aerostat (m/s) and beta (rad).

    Parameters
    ----------
    res : Resolved
    z_a : float
        The aerostat's mean height (m), where the turbulence is generated.
    duration_s, dtw : float
        Length covered and sample interval (s).
    streams : Streams
    beta : array, optional
        Meander on the same grid (rad); zeros if None.
    turbulence : bool
        False for u' = v' = w' = 0.
    period_factor : float
        The series' period over ``duration_s`` (:func:`random_phase_series`).
    """
    U_za = float(U_mean(z_a, res.U_ref, res.m_shear, res.z_ref, res.z_min))
    sigma_u = res.I * res.U_ref * res.sigma_u_ratio  # turbulence_intensity effect
    sigma_v = SIGMA_V_RATIO * sigma_u
    L_u = L_u_esdu(z_a, res.z0) * res.L_u_ratio  # turbulence_length_scale effect
    L_v = L_V_RATIO * L_u
    n = series_length(duration_s, dtw)
    W = np.zeros((4, n))
    if turbulence and sigma_u > 0 and U_za > 0:
        Su = partial(S_u, sigma_u=sigma_u, L_u=L_u, U=U_za)
        Sv = partial(S_v, sigma_v=sigma_v, L_v=L_v, U=U_za)
        W[0] = random_phase_series(Su, duration_s, dtw, streams.u, period_factor)
        W[1] = random_phase_series(Sv, duration_s, dtw, streams.v, period_factor)
    if turbulence and res.sigma_w > 0 and U_za > 0:  # vertical_gusts effect
        Sw = partial(S_v, sigma_v=res.sigma_w, L_v=res.L_w, U=U_za)
        W[2] = random_phase_series(Sw, duration_s, dtw, streams.w, period_factor)
    if beta is not None:
        W[3] = beta[:n]
    check_series("W", W)
    return W


def anemometer_inputs(
    res: Resolved,
    heights: tuple[float, ...],
    duration_s: float,
    dtw: float,
    streams: Streams,
    beta: FloatArray,
    direction_deg: float,
    turbulence: bool,
    period_factor: float = PERIOD_FACTOR,
) -> AnemometerRaw:
    """What the anemometers see at ``heights`` (m): ``U(h) + u'_h`` and the vane
    ``direction + beta + atan2(v'_h, U(h) + u'_h)``; each height its own realisation with the
    10 m intensity (no ``turbulence_intensity`` ratio), its own L_u(h) and the flight's
    shear exponent (not the ``wind_shear`` effect's)."""
    n = beta.size
    t = np.arange(n) * dtw
    speed = np.zeros((len(heights), n))
    direc = np.zeros((len(heights), n))
    sigma_u = res.I * res.U_ref  # anemometers keep the 10 m intensity and the formula's L_u
    for i, h in enumerate(heights):
        U_h = float(U_mean(h, res.U_ref, res.m_anemometer, res.z_ref, res.z_min))
        up = np.zeros(n)
        vp = np.zeros(n)
        if turbulence and sigma_u > 0 and U_h > 0:
            L_u = L_u_esdu(h, res.z0)
            ru, rv = streams.anemometers[i]
            Su = partial(S_u, sigma_u=sigma_u, L_u=L_u, U=U_h)
            Sv = partial(S_v, sigma_v=SIGMA_V_RATIO * sigma_u, L_v=L_V_RATIO * L_u, U=U_h)
            up = random_phase_series(Su, duration_s, dtw, ru, period_factor)[:n]
            vp = random_phase_series(Sv, duration_s, dtw, rv, period_factor)[:n]
        speed[i] = U_h + up
        direc[i] = direction_deg + np.degrees(beta) + np.degrees(np.arctan2(vp, U_h + up))
    return AnemometerRaw(t_s=t, heights_m=tuple(heights), speed_mps=speed, direction_deg=direc)

"""Simulated instruments: what the flight file records, from a :class:`SegmentResult`.

Plain numpy arrays with times from the segment's start (s); another part of datas writes them
to the flight file (``flight-format.md``). Positions are turned from the simulation frame
(x downwind, y transverse, z up) into east-north-up with the wind's direction
(``WindParams.direction_deg``, where the wind blows FROM, clockwise from north):
downwind = (-sin d, -cos d, 0), y = (cos d, -sin d, 0) in (east, north, up).

- :func:`rover_enu`: the GPS antenna (``r_A`` on the body axis) at 10 Hz, white noise of
  0.02 m per axis (``position_noise`` effect: its sigma), quality "simulated".
- :func:`loadcell_tension`: tension of element n at 5 Hz, noise 0.2 N; the
  ``tension_time_offset`` effect makes the stamp t carry the reading taken at t - offset.
- :func:`anemometers`: 5 Hz speed and 0.5 Hz direction per height, each an average over its
  interval (the sample stamped t averages (t - interval, t]).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from datas.errors import SimulationError
from datas.sim.run import SegmentResult

__all__ = [
    "RoverSeries",
    "TensionSeries",
    "AnemometerSeries",
    "sim_to_enu",
    "rover_enu",
    "loadcell_tension",
    "anemometers",
    "NOMINAL_POSITION_SIGMA_M",
    "TENSION_NOISE_N",
]

FloatArray = NDArray[np.float64]

NOMINAL_POSITION_SIGMA_M = 0.02  # what the recorded sigma_*_m say, whatever the noise
TENSION_NOISE_N = 0.2


@dataclass(frozen=True)
class RoverSeries:
    """Rover antenna positions relative to the base antenna (m), east-north-up.

    ``sigma_m`` is the nominal per-axis sigma the file records (0.02 m), even when the
    ``position_noise`` effect adds more.
    """

    t_s: FloatArray
    east_m: FloatArray
    north_m: FloatArray
    up_m: FloatArray
    sigma_m: float
    quality: str = "simulated"


@dataclass(frozen=True)
class TensionSeries:
    """Load-cell tension (N) at its stamps t_s (s)."""

    t_s: FloatArray
    tension_n: FloatArray


@dataclass(frozen=True)
class AnemometerSeries:
    """One anemometer: speed (m/s) and direction (deg from north, wind FROM, in [0, 360))."""

    height_m: float
    t_speed_s: FloatArray
    speed_mps: FloatArray
    t_direction_s: FloatArray
    direction_deg: FloatArray


def sim_to_enu(p: FloatArray, direction_deg: float) -> FloatArray:
    """Simulation-frame vectors (..., 3) to east-north-up for wind FROM ``direction_deg``."""
    d = np.radians(direction_deg)
    x_hat = np.array([-np.sin(d), -np.cos(d), 0.0])  # downwind
    y_hat = np.array([np.cos(d), -np.sin(d), 0.0])  # z x x_hat
    p = np.asarray(p, float)
    return p[..., :1] * x_hat + p[..., 1:2] * y_hat + p[..., 2:3] * np.array([0.0, 0.0, 1.0])


def _sample_times(duration_s: float, rate_hz: float, start_s: float = 0.0) -> FloatArray:
    n = int(np.floor((duration_s - start_s) * rate_hz + 1e-9)) + 1
    return start_s + np.arange(n) / rate_hz


def rover_enu(
    result: SegmentResult,
    rng: np.random.Generator,
    rate_hz: float = 10.0,
    winch_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> RoverSeries:
    """The rover antenna at ``rate_hz`` with white noise (``position_noise`` sigma per axis).

    Parameters
    ----------
    result : SegmentResult
    rng : numpy.random.Generator
        Source of the noise.
    rate_hz : float
        Output rate (Hz); the state is interpolated linearly from the recorded rate.
    winch_enu_m : (3,) tuple
        The winch relative to the base antenna (m), added to the positions.
    """
    t = _sample_times(result.duration_s, rate_hz)
    ant = np.stack([np.interp(t, result.t_s, result.antenna_m[:, k]) for k in range(3)], axis=1)
    enu = sim_to_enu(ant, result.config.wind.direction_deg) + np.asarray(winch_enu_m, float)
    sigma = result.config.effects.position_noise_sigma_m
    enu = enu + sigma * rng.standard_normal(enu.shape)
    return RoverSeries(
        t_s=t,
        east_m=enu[:, 0],
        north_m=enu[:, 1],
        up_m=enu[:, 2],
        sigma_m=NOMINAL_POSITION_SIGMA_M,
    )


def loadcell_tension(
    result: SegmentResult,
    rng: np.random.Generator,
    rate_hz: float = 5.0,
    noise_n: float = TENSION_NOISE_N,
) -> TensionSeries:
    """Tension of the top element at ``rate_hz`` with white noise ``noise_n`` (N).

    With the ``tension_time_offset`` effect the sample stamped t is the tension at
    t - offset (interpolated linearly); stamps whose reading falls outside the segment are
    left out.
    """
    offset = result.config.effects.tension_time_offset_s
    t = _sample_times(result.duration_s + max(offset, 0.0), rate_hz)
    t_read = t - offset
    keep = (t_read >= result.t_s[0] - 1e-9) & (t_read <= result.t_s[-1] + 1e-9)
    t, t_read = t[keep], t_read[keep]
    T = np.interp(t_read, result.t_s, result.tension_top_n)
    T = T + noise_n * rng.standard_normal(T.shape)
    return TensionSeries(t_s=t, tension_n=T)


def _interval_means(
    t_grid: FloatArray, x: FloatArray, t_end: FloatArray, width: float
) -> FloatArray:
    """Means of the piecewise-linear x(t) over (t_end - width, t_end] (exact, trapezoids)."""
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t_grid))])

    def integral(tq: FloatArray) -> FloatArray:
        i = np.clip(np.searchsorted(t_grid, tq, side="right") - 1, 0, t_grid.size - 2)
        dt = tq - t_grid[i]
        slope = (x[i + 1] - x[i]) / (t_grid[i + 1] - t_grid[i])
        return cum[i] + x[i] * dt + 0.5 * slope * dt * dt

    return (integral(t_end) - integral(t_end - width)) / width


def anemometers(
    result: SegmentResult, speed_rate_hz: float = 5.0, direction_rate_hz: float = 0.5
) -> list[AnemometerSeries]:
    """The anemometers' speed and direction series, each sample an interval average.

    Parameters
    ----------
    result : SegmentResult
    speed_rate_hz, direction_rate_hz : float
        Rates (Hz); the sample stamped t averages the interval (t - 1/rate, t].
    """
    raw = result.anemometers
    if raw.t_s.size < 2:
        raise SimulationError("anemometer series shorter than two samples")
    out = []
    for i, h in enumerate(raw.heights_m):
        ts = _sample_times(result.duration_s, speed_rate_hz, 1.0 / speed_rate_hz)
        td = _sample_times(result.duration_s, direction_rate_hz, 1.0 / direction_rate_hz)
        sp = _interval_means(raw.t_s, raw.speed_mps[i], ts, 1.0 / speed_rate_hz)
        di = _interval_means(raw.t_s, raw.direction_deg[i], td, 1.0 / direction_rate_hz)
        out.append(
            AnemometerSeries(
                height_m=float(h),
                t_speed_s=ts,
                speed_mps=sp,
                t_direction_s=td,
                direction_deg=np.mod(di, 360.0),
            )
        )
    return out

"""Host monotonic time -> GPST: the clock that stamps the load cell, the DAQ and the anemometers.

The load cell and the DAQ carry no time. The host stamps their bytes on arrival with its
monotonic clock (``time.monotonic_ns()``) and this module turns host time into GPST. It learns
the mapping from the GNSS logs: each log header carries the GPST of its epoch, and the log
arrives at the host some (never negative) latency later.

Time scales and units
---------------------
Every time is an integer number of nanoseconds.

* **host ns** (``host_ns``, ``arrival_ns``): ``time.monotonic_ns()`` of the recording host.
  Monotonic, so an NTP step of the wall clock does not touch it; it runs at the host crystal's
  rate (tens of ppm off).
* **GPST ns** (``gpst_ns``): GPS time since the GPS epoch (:mod:`datas.gpstime`).
* **host wall ns**: ``time.time_ns()`` (POSIX UTC as the host believes it), only for the
  flight file's ``publish_time``; :class:`HostWallClock` converts host ns to it.

Model, and what is observable
-----------------------------
A GNSS log of epoch ``g`` reaches the host, on path ``p`` (a serial port, or the SeriaLan
bridge), with the first byte of the log at host time

    h = H(g) + L_p + J,        J >= 0,

where ``H(g)`` is the host clock's reading at GPST ``g`` (``H(g) - g`` is the clock *offset*,
a straight line over a few minutes: offset and drift), ``L_p`` is the path's *minimum*
latency (the receiver's output delay plus the transport's fixed part) and ``J`` the jitter
(scheduling, USB latency timers, buffering in the bridge; bursts of frames released together
are large ``J``). The observable is ``y = h - g``; its lower envelope over host time is

    E_p(h) = offset(h) + L_p.

* From one path, only the sum ``offset + L_p`` is observable: a constant latency and a
  constant clock offset look the same. The minimum latency of the **reference path** (the
  base receiver on a direct serial port) is therefore a configured parameter,
  :attr:`ClockConfig.reference_min_latency_ms` (0 by default; measure it once, e.g. with a
  PPS, or take the receiver's documented output latency). If it is configured ``L_conf`` but
  truly ``L_true``, **every stamp is early by exactly** ``L_true - L_conf``
  (``stamp - truth = -(L_true - L_conf)``), constant in time; the scatter is unaffected.
* Between two paths, ``E_p - E_ref = L_p - L_ref`` **is** observable: the relative latency of
  a path (:meth:`GpstClock.path_latency`), e.g. how much later the rover's logs come through
  the SeriaLan bridge than the base's through its serial port. A device that shares path
  ``p`` (the load cell on the rover's bridge) is stamped ``gpst = host_to_gpst(h) - (L_p -
  L_ref)``: this assumes the two receivers have the same output delay, so that the whole
  relative latency is the bridge's (:attr:`ClockConfig.path_latency_ms` gives a measured
  value to use until it is learned).
* The drift is observable (the slope of the envelope), and so is the jitter's spread.
* The jitter of a host-stamped reading itself (the load cell's own bytes) is not: a reading's
  stamp is late by its own ``J``. The clock's uncertainty does not include it.

First byte of a frame
---------------------
A reader thread stamps a *chunk* of bytes when it arrives (``arrival_ns`` = the chunk's last
byte). A frame's first byte reached the host at least ``nbytes * bits_per_byte / baud``
earlier, ``nbytes`` counting from the frame's first byte to the end of that chunk (the bytes
went over a serial line at ``baud`` at some point, 10 bits a byte for 8N1): see
:func:`first_byte_ns`. Every method taking ``(arrival_ns, nbytes, baud)`` applies it; pass
``nbytes=0`` to give an already corrected host time. Frames that a bridge buffered and
released together arrive faster than the baud rate; the correction then removes too little,
never too much, so the corrected time is still an upper bound on the first byte's arrival
(a late point, which the lower envelope ignores).

Algorithm
---------
Per path, the points ``(x = first-byte host ns, y = x - gpst)`` of the last
:attr:`ClockConfig.window_s` seconds of host time are kept and their lower convex hull is
maintained incrementally (appends pop vertices; an expiring vertex re-chains only the points
up to the next vertex). The envelope is the linear-programming line of Moon, Skelly &
Towsley [1]_: the line below every point minimising the summed gaps, i.e. the hull edge above
the points' mean host time. Late points (jitter, bursts) never pull it; stalls only widen the
gaps; its slope is the drift (clamped to :attr:`ClockConfig.max_drift_ppm`, which then counts
as not locked).

For exponential jitter this line is the maximum-likelihood floor; being the highest line
under every point, it sits above the true floor by about ``KAPPA s`` on average (below), which
is subtracted.

The uncertainty at host time ``h`` is estimated from the density of points just above the
line (how sharply the floor is defined): with the residuals ``r`` sorted and ``k = n / 10``
(1 to 32), the gap scale ``s = 2 sum_{j=1..k} r_(j+2) / (k (k+1))`` (about mean jitter /
points for exponential jitter), and

    u(h)^2 = (A s)^2 + (B s (h - xbar) / sigma_x)^2 + (holdover * dist(h))^2 + u_min^2

with ``xbar``, ``sigma_x`` the mean and spread of the points' host times, ``dist(h)`` the
distance beyond the window's first or last point, ``holdover`` the assumed wander of the host
crystal's rate (:attr:`ClockConfig.holdover_ppm`). ``KAPPA = 1.8``, ``A = 2.5``, ``B = 1.6``
were calibrated on simulated windows of 20 to 1200 points so that ``u`` is about the RMS
error: the true error is within ``3 u`` in about 98 % of cases, for exponential, uniform or
half-normal jitter. The model assumes the jitter has a non-zero density at its floor (some
frames come through with almost no delay); for jitter that never comes near its floor the
stated uncertainty is optimistic, and a floor that itself moves (a latency that changes for
minutes) is taken for clock wander.

An outage of the reference logs longer than the window (every point would expire) closes the
fit: host times before the outage's end keep it, extrapolated with the holdover term
(:attr:`ClockStatus.gaps`), and a new fit starts.

Locked
------
The reference path's envelope is *locked* at host time ``h`` when its window holds at least
:attr:`ClockConfig.min_points` points spanning at least :attr:`ClockConfig.min_span_s`, its
drift is within bounds, ``u(h) <= max_uncertainty_ms``, and no step is under confirmation for
host times after the last point that agreed with the fit. :meth:`GpstClock.host_to_gpst`
raises :class:`ClockNotLockedError` otherwise; :meth:`GpstClock.estimate` always answers with
the best estimate and says whether it is locked, or *final* (it will not improve: the host
time belongs to a closed fit, or lies before the window of a locked one); :class:`HostStamper`
holds readings until their stamp is locked or final and never drops one, so a reading taken
during a quarantine (a burst being told from a step) waits for the next good log.

Steps
-----
A point whose residual from the envelope exceeds :attr:`ClockConfig.step_threshold_ms` (late
by more, or early by more, which latency alone cannot explain) is quarantined, not fitted.
A good point ends the quarantine (quarantined late points were a burst: they are fitted;
early ones were glitches: they are counted as rejected). When quarantined points on the same
side number :attr:`ClockConfig.step_confirm_points` and span
:attr:`ClockConfig.step_confirm_s` of host time, the envelope has stepped (a monotonic-clock
anomaly, or a receiver that rebooted into a cold-start time): the fit is reset from the
quarantined points, the event is counted (:attr:`ClockStatus.resets`, :class:`ResetEvent`),
and the old fit is kept for the host times before the step (the split is halfway between the
last good point and the first stepped one), so readings held across the step are stamped
with the fit of their own side. Feed only logs whose receiver time is valid (NovAtel time
status FINE or better): a receiver that reports a cold-start time is followed, after a reset,
until it steps back. A monotonic clock that jumps *back* cannot be told apart by host time
alone; host times after the split belong to the new fit.

A step of another path resets only that path's envelope. Its relative latency is held
meanwhile, and a learned value is not used if it is beyond
:attr:`ClockConfig.max_path_latency_ms`, or, within a window after the step, off the held
value by more than the step threshold (the rover reporting a cold-start time must not move
the load cell's stamps; :attr:`PathStatus.distrusted`).

Threads
-------
One :class:`threading.Lock` per :class:`GpstClock` guards all its state: any number of reader
threads may call :meth:`~GpstClock.observe`, :meth:`~GpstClock.host_to_gpst`,
:meth:`~GpstClock.estimate` and :meth:`~GpstClock.status` concurrently. A
:class:`HostStamper` has its own lock for its queue and takes the clock's lock inside it
(always in that order), so a stamper may be shared by threads too.

References
----------
.. [1] S. B. Moon, P. Skelly and D. Towsley, "Estimation and removal of clock skew from
   network delay measurements", Proc. IEEE INFOCOM 1999, pp. 227-234.

Examples
--------
A host whose monotonic clock reads 1000 s at GPST 1 400 000 000 s; 100-byte base logs at
115200 baud (8.680556 ms on the line) whose first byte arrives 20 ms after their epoch:

>>> from datas.clock import ClockConfig, GpstClock, HostStamper
>>> clock = GpstClock(ClockConfig(reference_min_latency_ms=20.0))
>>> stamper: HostStamper[str] = HostStamper(clock)
>>> stamper.stamp(1_000 * 10**9, "early reading")  # not locked yet: held
[]
>>> for k in range(100):  # 10 s of 10 Hz logs
...     g = 1_400_000_000 * 10**9 + k * 100_000_000
...     _ = clock.observe(g, g - 1_399_999_000 * 10**9 + 28_680_556, 100, 115200)
>>> clock.status().locked
True
>>> [(s.gpst_ns - 1_400_000_000 * 10**9, s.payload) for s in stamper.flush()]
[(0, 'early reading')]
"""

from __future__ import annotations

import bisect
import math
import operator
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Generic, NamedTuple, TypeVar

import numpy as np

from datas.errors import ConfigError, DatasError
from datas.gpstime import NS_PER_S

__all__ = [
    "ClockConfig",
    "ClockNotLockedError",
    "ClockStatus",
    "GpstClock",
    "GpstEstimate",
    "HostStamper",
    "HostWallClock",
    "Outcome",
    "PathLatency",
    "PathStatus",
    "ResetEvent",
    "Stamped",
    "WallSample",
    "first_byte_ns",
]

T = TypeVar("T")

_NS_PER_MS = 1_000_000

# Calibration of the envelope (module docstring), on simulated exponential jitter with 20-1200
# points: the LP line sits KAPPA * s above the true floor on average (it is the highest line
# under every point), and A, B make u the RMS error of the corrected line (|error| <= 3 u in
# 98 % of trials; tests/test_clock.py checks it on the full scenario).
_U_KAPPA = 1.8
_U_A = 2.5
_U_B = 1.6
# The slope's own RMS error is _U_M * s / sigma_x (same simulations).
_U_M = 1.95
# Residual order statistics used for the gap scale s: k = n // 10, at most _K_MAX.
_K_MAX = 32
# Closed (pre-step) segments kept for stamping held readings.
_MAX_CLOSED = 16


class ClockNotLockedError(DatasError):
    """The clock cannot stamp this host time yet (not locked, or a step is being confirmed)."""


class Outcome(Enum):
    """What :meth:`GpstClock.observe` did with a GNSS log."""

    #: Fitted into the path's envelope.
    ACCEPTED = "accepted"
    #: Quarantined: too far from the envelope; a possible step, or a burst.
    QUARANTINED = "quarantined"
    #: Confirmed a step: the path's fit was reset from the quarantined points.
    RESET = "reset"
    #: Older than the window; ignored.
    STALE = "stale"


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class ClockConfig:
    """How the clock learns host -> GPST. Built and checked once; immutable.

    Attributes
    ----------
    window_s : float, default 120.0
        Sliding window of host time over which the envelope is fitted, s. Longer averages the
        jitter better; shorter follows a wandering crystal. 60-300 s is sensible.
    min_points : int, default 20
        Points in the window needed to lock.
    min_span_s : float, default 5.0
        Host-time span of the window's points needed to lock, s.
    max_uncertainty_ms : float, default 1.0
        Largest uncertainty at which a stamp counts as locked, ms.
    reference_path : str, default "base"
        Name of the path that disciplines the clock (``path=None`` in every call).
    reference_min_latency_ms : float, default 0.0
        Minimum latency of the reference path, from the GNSS epoch to the log's first byte at
        the host, ms. Not observable (module docstring): a wrong value biases every stamp by
        the error.
    path_latency_ms : mapping of str to float, default empty
        Relative minimum latency of other paths (``L_p - L_ref``, ms), measured once; used for
        a path until its own envelope is locked. Stored as a sorted tuple of pairs.
    max_path_latency_ms : float, default 1000.0
        Largest plausible relative latency of a path, ms; a larger learned value is a receiver
        reporting a wrong time (a cold start), and is not used.
    step_threshold_ms : float, default 100.0
        A point this far above or below the envelope is quarantined as a possible step, ms.
        Must exceed the longest latency episode that is not a step.
    step_confirm_points : int, default 5
        Quarantined points (same side) needed to confirm a step.
    step_confirm_s : float, default 2.0
        Host-time span the quarantined points must cover to confirm a step, s (a burst of
        frames released together spans almost none).
    max_drift_ppm : float, default 500.0
        Largest plausible host-clock drift, ppm; a steeper envelope is clamped and not locked.
    holdover_ppm : float, default 1.0
        Assumed wander of the host clock's rate, ppm: the uncertainty grows by this much per
        second of extrapolation beyond the window's points.
    min_uncertainty_ms : float, default 0.001
        Floor of the stated uncertainty, ms.
    """

    window_s: float = 120.0
    min_points: int = 20
    min_span_s: float = 5.0
    max_uncertainty_ms: float = 1.0
    reference_path: str = "base"
    reference_min_latency_ms: float = 0.0
    path_latency_ms: Mapping[str, float] | tuple[tuple[str, float], ...] = field(default=())
    max_path_latency_ms: float = 1000.0
    step_threshold_ms: float = 100.0
    step_confirm_points: int = 5
    step_confirm_s: float = 2.0
    max_drift_ppm: float = 500.0
    holdover_ppm: float = 1.0
    min_uncertainty_ms: float = 0.001

    def __post_init__(self) -> None:
        def positive(name: str, value: object, *, zero: bool = False) -> None:
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            ok = ok and math.isfinite(value) and (value >= 0 if zero else value > 0)
            if not ok:
                need = ">= 0" if zero else "> 0"
                raise ConfigError(
                    f"ClockConfig.{name} must be a finite number {need}, got {value!r}"
                )

        for name in (
            "window_s",
            "max_uncertainty_ms",
            "step_threshold_ms",
            "max_drift_ppm",
            "max_path_latency_ms",
        ):
            positive(name, getattr(self, name))
        for name in ("min_span_s", "step_confirm_s", "holdover_ppm", "min_uncertainty_ms"):
            positive(name, getattr(self, name), zero=True)
        for name, low in (("min_points", 3), ("step_confirm_points", 1)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < low:
                raise ConfigError(f"ClockConfig.{name} must be an integer >= {low}, got {v!r}")
        lat = self.reference_min_latency_ms
        if not isinstance(lat, int | float) or isinstance(lat, bool) or not math.isfinite(lat):
            raise ConfigError(f"ClockConfig.reference_min_latency_ms must be finite, got {lat!r}")
        if not isinstance(self.reference_path, str) or not self.reference_path:
            raise ConfigError(
                "ClockConfig.reference_path must be a non-empty string, "
                f"got {self.reference_path!r}"
            )
        if self.min_span_s >= self.window_s:
            raise ConfigError(
                f"ClockConfig.min_span_s ({self.min_span_s}) must be shorter than window_s "
                f"({self.window_s})"
            )
        raw = self.path_latency_ms
        items = raw.items() if isinstance(raw, Mapping) else raw
        try:
            pairs = tuple(sorted((str(k), float(v)) for k, v in items))
        except (TypeError, ValueError):
            raise ConfigError(
                f"ClockConfig.path_latency_ms must map path names to ms, got {raw!r}"
            ) from None
        for name, ms in pairs:
            if not math.isfinite(ms):
                raise ConfigError(f"ClockConfig.path_latency_ms[{name!r}] must be finite, got {ms}")
            if name == self.reference_path:
                raise ConfigError(
                    f"ClockConfig.path_latency_ms has the reference path {name!r}; its latency "
                    "is reference_min_latency_ms"
                )
        object.__setattr__(self, "path_latency_ms", pairs)


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, slots=True)
class GpstEstimate:
    """The clock's answer for one host time.

    Attributes
    ----------
    gpst_ns : int
        Best estimate of the GPST, ns.
    uncertainty_ns : float
        Stated uncertainty (about one RMS error), ns; ``inf`` when it cannot be assessed.
    locked : bool
        Whether the estimate meets the lock criteria (:class:`ClockConfig`).
    final : bool
        The estimate will not improve: the host time belongs to a fit closed by a step or an
        outage, or lies before the window of a locked fit.
    """

    gpst_ns: int
    uncertainty_ns: float
    locked: bool
    final: bool


@dataclass(frozen=True, slots=True)
class PathLatency:
    """Minimum latency of a path relative to the reference path (``L_p - L_ref``).

    Attributes
    ----------
    path : str
        The path's name.
    relative_ns : int
        ``L_p - L_ref``, ns. The path's absolute minimum latency is this plus
        :attr:`ClockConfig.reference_min_latency_ms`.
    uncertainty_ns : float
        Stated uncertainty, ns (0 for a configured value, whose error is not known).
    source : str
        ``"learned"`` (from the two envelopes now), ``"held"`` (learned before, e.g. before
        the path's last step, while the new one is not locked or not trusted) or
        ``"configured"`` (:attr:`ClockConfig.path_latency_ms`).
    """

    path: str
    relative_ns: int
    uncertainty_ns: float
    source: str

    @property
    def relative_ms(self) -> float:
        """``relative_ns`` in ms."""
        return self.relative_ns / _NS_PER_MS


@dataclass(frozen=True, slots=True)
class ResetEvent:
    """A confirmed step of a path's envelope.

    Attributes
    ----------
    host_ns : int
        Host time of the first stepped point (first byte), ns.
    path : str
        Path whose envelope stepped.
    step_ns : int
        Residual of the first stepped point from the old envelope (positive: later), ns.
    split_host_ns : int
        Host time from which the new fit applies (reference path only; else equal to
        ``host_ns``).
    """

    host_ns: int
    path: str
    step_ns: int
    split_host_ns: int


@dataclass(frozen=True, slots=True)
class PathStatus:
    """Diagnostics of one non-reference path.

    Attributes
    ----------
    path : str
        Name.
    points : int
        Points in its window.
    resets : int
        Confirmed steps of its envelope.
    latency : PathLatency or None
        Its relative latency, if known.
    distrusted : int
        Times a learned relative latency was not used: beyond
        :attr:`ClockConfig.max_path_latency_ms`, or, within a window after a step, off the
        value from before the step by more than the step threshold (a receiver reporting a
        wrong time). The value from before is used meanwhile (``source == "held"``).
    """

    path: str
    points: int
    resets: int
    latency: PathLatency | None
    distrusted: int


@dataclass(frozen=True, slots=True)
class ClockStatus:
    """Diagnostics of the clock at one host time.

    Attributes
    ----------
    host_ns : int or None
        Host time the status is evaluated at (None before any data).
    locked : bool
        Whether a stamp at ``host_ns`` is locked.
    suspect : bool
        A possible step of the reference path is being confirmed.
    offset_ns : int or None
        Clock offset ``host - GPST`` at ``host_ns`` (reference minimum latency removed), ns.
    drift_ppm : float or None
        Host clock rate relative to GPST minus one, ppm (positive: the host runs fast).
    drift_uncertainty_ppm : float or None
        Stated uncertainty of ``drift_ppm`` (about one RMS error), ppm.
    uncertainty_ms : float or None
        Stated uncertainty of a stamp at ``host_ns``, ms.
    points : int
        Reference-path points in the window.
    span_s : float
        Host-time span of those points, s.
    resets : int
        Confirmed steps of the reference path (each reset the fit).
    gaps : int
        Reference-path outages longer than the window (the fit restarted; host times before
        the outage's end keep the old fit, extrapolated with a growing uncertainty).
    rejected : int
        Reference-path points discarded as impossible (early by more than the step threshold).
    last_reset : ResetEvent or None
        The last confirmed step of any path.
    paths : tuple of PathStatus
        The other paths, by name.
    """

    host_ns: int | None
    locked: bool
    suspect: bool
    offset_ns: int | None
    drift_ppm: float | None
    drift_uncertainty_ppm: float | None
    uncertainty_ms: float | None
    points: int
    span_s: float
    resets: int
    gaps: int
    rejected: int
    last_reset: ResetEvent | None
    paths: tuple[PathStatus, ...]

    @property
    def offset_ms(self) -> float | None:
        """``offset_ns`` in ms."""
        return None if self.offset_ns is None else self.offset_ns / _NS_PER_MS


class Stamped(NamedTuple, Generic[T]):
    """A reading released by :class:`HostStamper`: ``(gpst_ns, payload, uncertainty_ns)``."""

    gpst_ns: int
    payload: T
    uncertainty_ns: float


# --------------------------------------------------------------------------- helpers


def first_byte_ns(arrival_ns: int, nbytes: int, baud: float | None, bits_per_byte: int = 10) -> int:
    """Host time of a frame's first byte from the arrival of the chunk holding its last byte.

    Parameters
    ----------
    arrival_ns : int
        Host ns at which the chunk holding the frame's last byte arrived.
    nbytes : int
        Bytes from the frame's first byte to the end of that chunk (the frame's length when
        the chunk ends with the frame), >= 0.
    baud : float or None
        Serial line rate the bytes crossed, bit/s; may be None when ``nbytes == 0``.
    bits_per_byte : int, default 10
        Bits on the line per byte: 10 for 8N1 (start, 8 data, stop), 11 for 8N2 or 8E1.

    Returns
    -------
    int
        ``arrival_ns - nbytes * bits_per_byte / baud`` in ns (rounded; exact integer
        arithmetic for an integer baud).

    Examples
    --------
    >>> first_byte_ns(1_000_000_000, 100, 115200)  # 100 bytes at 115200 baud: 8.68 ms
    991319444
    """
    if nbytes == 0:
        return arrival_ns
    if nbytes < 0:
        raise ValueError(f"nbytes must be >= 0, got {nbytes!r}")
    if baud is None or not baud > 0:
        raise ValueError(f"baud must be > 0 when nbytes > 0, got {baud!r}")
    bits = nbytes * bits_per_byte
    if isinstance(baud, int):
        return arrival_ns - (2 * bits * NS_PER_S + baud) // (2 * baud)
    return arrival_ns - round(bits * NS_PER_S / baud)


def _push(hx: list[float], hy: list[float], x: float, y: float) -> None:
    """Append (x, y), x >= every hx, to a lower convex hull in place (monotone chain)."""
    if hx and hx[-1] == x:
        if y >= hy[-1]:
            return
        hx.pop()
        hy.pop()
    while len(hx) >= 2:
        x1 = hx[-1]
        y1 = hy[-1]
        if (x1 - hx[-2]) * (y - hy[-2]) - (y1 - hy[-2]) * (x - hx[-2]) > 0:
            break
        hx.pop()
        hy.pop()
    hx.append(x)
    hy.append(y)


def _lower_hull(xs: list[float], ys: list[float]) -> tuple[list[float], list[float]]:
    """Lower convex hull of points sorted by x (ties in any order)."""
    hx: list[float] = []
    hy: list[float] = []
    for x, y in zip(xs, ys, strict=True):
        _push(hx, hy, x, y)
    return hx, hy


class _Fit:
    """A frozen envelope fit: local line ``c + m * (h - x0)`` (+ ``y0``) and its uncertainty."""

    __slots__ = (
        "x0",
        "y0",
        "c",
        "m",
        "n",
        "xbar",
        "sx",
        "s",
        "xmin",
        "xmax",
        "lockable",
        "clamped",
        "_hold",
        "_umin2",
    )

    def __init__(
        self,
        x0: int,
        y0: int,
        c: float,
        m: float,
        n: int,
        xbar: float,
        sx: float,
        s: float,
        xmin: float,
        xmax: float,
        lockable: bool,
        clamped: bool,
    ) -> None:
        self.x0 = x0
        self.y0 = y0
        self.c = c
        self.m = m
        self.n = n
        self.xbar = xbar
        self.sx = sx
        self.s = s
        self.xmin = xmin
        self.xmax = xmax
        self.lockable = lockable
        self.clamped = clamped
        self._hold = 0.0
        self._umin2 = 0.0

    def set_model(self, hold: float, umin: float) -> None:
        """Holdover rate (dimensionless) and uncertainty floor (ns) of the model."""
        self._hold = hold
        self._umin2 = umin * umin

    def envelope(self, h: int) -> int:
        """E(h): the envelope of (arrival - gpst) at host ns h, ns."""
        return self.y0 + round(self.c + self.m * (h - self.x0))

    def slope_uncertainty(self) -> float:
        """Stated uncertainty of the slope m (dimensionless)."""
        if not math.isfinite(self.s) or self.sx <= 0.0:
            return math.inf
        return _U_M * self.s / self.sx

    def uncertainty(self, h: int) -> float:
        """Stated uncertainty of E(h), ns."""
        s = self.s
        if not math.isfinite(s) or self.sx <= 0.0:
            return math.inf
        xl = h - self.x0
        d = (xl - self.xbar) / self.sx
        out = xl - self.xmax if xl > self.xmax else (self.xmin - xl if xl < self.xmin else 0.0)
        ho = self._hold * out
        return math.sqrt(s * s * (_U_A * _U_A + _U_B * _U_B * d * d) + ho * ho + self._umin2)


class _Envelope:
    """Windowed lower envelope of one path's points, with step quarantine."""

    def __init__(self, cfg: ClockConfig, x0: int, y0: int) -> None:
        self.x0 = x0
        self.y0 = y0
        self._window = cfg.window_s * NS_PER_S
        self._thr = cfg.step_threshold_ms * _NS_PER_MS
        self._mmax = cfg.max_drift_ppm * 1e-6
        self._confirm_n = cfg.step_confirm_points
        self._confirm_span = cfg.step_confirm_s * NS_PER_S
        self._min_points = cfg.min_points
        self._min_span = cfg.min_span_s * NS_PER_S
        self._hold = cfg.holdover_ppm * 1e-6
        self._umin = cfg.min_uncertainty_ms * _NS_PER_MS
        self._xs = np.empty(512)
        self._ys = np.empty(512)
        self._head = 0
        self._tail = 0
        self._hx: list[float] = []
        self._hy: list[float] = []
        self._sum_x = 0.0
        self._line: tuple[float, float, bool] | None = None
        self._fit: _Fit | None = None
        # Quarantine: absolute (x, y, residual) of points off the envelope, all on one side.
        self.cands: list[tuple[int, int, float]] = []
        self._cand_sign = 0
        self._cand_xmin = 0
        self._cand_xmax = 0
        self.rejected = 0

    # ----------------------------------------------------------------- state

    @property
    def n(self) -> int:
        return self._tail - self._head

    @property
    def suspect(self) -> bool:
        return bool(self.cands)

    @property
    def last_x(self) -> int:
        """Absolute host ns of the latest fitted point."""
        return self.x0 + int(self._xs[self._tail - 1])

    @property
    def first_cand_x(self) -> int:
        return self._cand_xmin

    def after_gap(self, x: int, y: int) -> bool:
        """Whether (x, y) comes more than a window after the last point and agrees with the
        envelope (an outage, not a step): every point in the window would expire."""
        if self._tail == self._head or self.cands:
            return False
        xf = float(x - self.x0)
        if xf - self._xs[self._tail - 1] <= self._window:
            return False
        c, m, _ = self._get_line()
        r = float(y - self.y0) - (c + m * xf)
        return -self._thr <= r <= self._thr

    # ----------------------------------------------------------------- feeding

    def add(self, x: int, y: int) -> Outcome:
        xf = float(x - self.x0)
        yf = float(y - self.y0)
        if self._tail > self._head:
            if xf < self._xs[self._tail - 1] - self._window:
                return Outcome.STALE
            c, m, _ = self._get_line()
            r = yf - (c + m * xf)
            thr = self._thr
            if r > thr or r < -thr:
                return self._quarantine(x, y, r)
            if self.cands:
                self._end_quarantine()
        self._insert(xf, yf)
        return Outcome.ACCEPTED

    def seed(self, points: list[tuple[int, int, float]]) -> None:
        """Fill a fresh envelope with quarantined points (any order)."""
        for x, y, _ in sorted(points):
            self._insert(float(x - self.x0), float(y - self.y0))

    def _quarantine(self, x: int, y: int, r: float) -> Outcome:
        sign = 1 if r > 0 else -1
        if sign != self._cand_sign:
            if self.cands:
                self._end_quarantine()
            self._cand_sign = sign
            self._cand_xmin = self._cand_xmax = x
        self.cands.append((x, y, r))
        if x < self._cand_xmin:
            self._cand_xmin = x
        elif x > self._cand_xmax:
            self._cand_xmax = x
        if (
            len(self.cands) >= self._confirm_n
            and self._cand_xmax - self._cand_xmin >= self._confirm_span
        ):
            return Outcome.RESET
        return Outcome.QUARANTINED

    def _end_quarantine(self) -> None:
        """A point agreed with the envelope: late quarantined points were a burst, fit them;
        early ones were glitches, reject them."""
        cands = self.cands
        self.cands = []
        if self._cand_sign > 0:
            for x, y, _ in cands:
                xf = float(x - self.x0)
                if xf >= self._xs[self._tail - 1] - self._window:
                    self._insert(xf, float(y - self.y0))
        else:
            self.rejected += len(cands)
        self._cand_sign = 0

    def _insert(self, xf: float, yf: float) -> None:
        self._line = None
        self._fit = None
        head, tail = self._head, self._tail
        if tail == len(self._xs):
            self._make_room()
            head, tail = self._head, self._tail
        xs, ys = self._xs, self._ys
        if tail == head or xf >= xs[tail - 1]:
            xs[tail] = xf
            ys[tail] = yf
            self._tail = tail + 1
            self._sum_x += xf
            _push(self._hx, self._hy, xf, yf)
            self._expire(xf - self._window)
            return
        # Out of order (frames of two chunks released together): insert in place, then
        # re-chain the hull vertices plus the new point (a new point only removes vertices).
        pos = head + int(np.searchsorted(xs[head:tail], xf, side="right"))
        xs[pos + 1 : tail + 1] = xs[pos:tail].copy()
        ys[pos + 1 : tail + 1] = ys[pos:tail].copy()
        xs[pos] = xf
        ys[pos] = yf
        self._tail = tail + 1
        self._sum_x += xf
        j = bisect.bisect_right(self._hx, xf)
        px = self._hx[:j] + [xf] + self._hx[j:]
        py = self._hy[:j] + [yf] + self._hy[j:]
        self._hx, self._hy = _lower_hull(px, py)

    def _make_room(self) -> None:
        head, tail = self._head, self._tail
        n = tail - head
        cap = len(self._xs)
        if head >= cap // 2:
            self._xs[:n] = self._xs[head:tail]
            self._ys[:n] = self._ys[head:tail]
        else:
            cap *= 2
            xs = np.empty(cap)
            ys = np.empty(cap)
            xs[:n] = self._xs[head:tail]
            ys[:n] = self._ys[head:tail]
            self._xs, self._ys = xs, ys
        self._head, self._tail = 0, n
        self._sum_x = float(self._xs[:n].sum())

    def _expire(self, limit: float) -> None:
        xs = self._xs
        head = self._head
        if xs[head] >= limit:
            return
        tail = self._tail
        new_head = head + int(np.searchsorted(xs[head:tail], limit, side="left"))
        self._sum_x -= float(xs[head:new_head].sum())
        self._head = new_head
        hx, hy = self._hx, self._hy
        if hx[0] < limit:
            # Vertices before the window's start left: re-chain the points up to the first
            # surviving vertex, then the surviving vertices (points beyond it stay hidden).
            j = bisect.bisect_left(hx, limit)
            stop = new_head + int(np.searchsorted(xs[new_head:tail], hx[j], side="left"))
            nx, ny = _lower_hull(
                xs[new_head:stop].tolist() + hx[j:], self._ys[new_head:stop].tolist() + hy[j:]
            )
            self._hx, self._hy = nx, ny

    # ----------------------------------------------------------------- fitting

    def _get_line(self) -> tuple[float, float, bool]:
        """(c, m, clamped): the LP envelope in local coordinates, y = c + m x."""
        line = self._line
        if line is not None:
            return line
        hx, hy = self._hx, self._hy
        if len(hx) == 1:
            c, m = hy[0], 0.0
        else:
            xbar = self._sum_x / (self._tail - self._head)
            j = bisect.bisect_right(hx, xbar) - 1
            j = 0 if j < 0 else (len(hx) - 2 if j > len(hx) - 2 else j)
            m = (hy[j + 1] - hy[j]) / (hx[j + 1] - hx[j])
            c = hy[j] - m * hx[j]
        clamped = False
        if m > self._mmax or m < -self._mmax:
            m = math.copysign(self._mmax, m)
            c = min(y - m * x for x, y in zip(hx, hy, strict=True))
            clamped = True
        line = (c, m, clamped)
        self._line = line
        return line

    def fit(self) -> _Fit:
        """The current fit with its uncertainty model (cached until the next point)."""
        f = self._fit
        if f is not None:
            return f
        c, m, clamped = self._get_line()
        head, tail = self._head, self._tail
        n = tail - head
        xs = self._xs[head:tail]
        xmin = float(xs[0])
        xmax = float(xs[-1])
        xbar = float(xs.mean())
        sx = float(xs.std())
        k = max(1, min(_K_MAX, n // 10, n - 2))
        if n >= 3:
            r = self._ys[head:tail] - (c + m * xs)
            low = np.sort(np.partition(r, k + 1)[: k + 2])
            s = 2.0 * float(low[2:].sum()) / (k * (k + 1))
        else:
            s = math.inf
        lockable = (
            n >= self._min_points
            and xmax - xmin >= self._min_span
            and not clamped
            and math.isfinite(s)
        )
        cb = c - _U_KAPPA * s if math.isfinite(s) else c
        f = _Fit(self.x0, self.y0, cb, m, n, xbar, sx, s, xmin, xmax, lockable, clamped)
        f.set_model(self._hold, self._umin)
        self._fit = f
        return f


class _Segment(NamedTuple):
    split: int  # host ns from which the next segment applies
    fit: _Fit


class _Path:
    __slots__ = ("env", "resets", "held", "probation_until", "implausible")

    def __init__(self) -> None:
        self.env: _Envelope | None = None
        self.resets = 0
        self.held: tuple[int, float] | None = None
        # After a reset, a learned value that disagrees with the held one by more than the
        # step threshold is not trusted before this host time.
        self.probation_until: int | None = None
        self.implausible = 0


# --------------------------------------------------------------------------- the clock


class GpstClock:
    """Host monotonic ns -> GPST ns, learned from GNSS log arrivals (module docstring).

    Parameters
    ----------
    config : ClockConfig, optional
        Defaults to ``ClockConfig()``.

    Notes
    -----
    Thread-safe: one lock guards all state (module docstring, *Threads*).

    Examples
    --------
    Logs whose last byte arrives 30 ms after the epoch: the first byte 30 - 8.68 = 21.32 ms.
    With 20 ms configured as the minimum latency, the unobserved 1.32 ms makes stamps early:

    >>> clock = GpstClock(ClockConfig(reference_min_latency_ms=20.0))
    >>> for k in range(100):
    ...     g = 1_400_000_000 * 10**9 + k * 100_000_000
    ...     _ = clock.observe(g, g - 1_399_999_000 * 10**9 + 30_000_000, 100, 115200)
    >>> h = 1_005 * 10**9  # host ns at GPST 1_400_000_005 s
    >>> clock.host_to_gpst(h) - 1_400_000_005 * 10**9
    -1319444
    """

    def __init__(self, config: ClockConfig | None = None) -> None:
        cfg = ClockConfig() if config is None else config
        if not isinstance(cfg, ClockConfig):
            raise ConfigError(f"config must be a ClockConfig, got {type(cfg).__name__}")
        self._cfg = cfg
        self._lock = threading.Lock()
        self._ref_name = cfg.reference_path
        self._lmin = round(cfg.reference_min_latency_ms * _NS_PER_MS)
        self._umax = cfg.max_uncertainty_ms * _NS_PER_MS
        self._max_rel = cfg.max_path_latency_ms * _NS_PER_MS
        self._step_ns = cfg.step_threshold_ms * _NS_PER_MS
        self._window_ns = round(cfg.window_s * NS_PER_S)
        self._priors = {k: round(v * _NS_PER_MS) for k, v in cfg.path_latency_ms}  # type: ignore[union-attr]
        self._ref: _Envelope | None = None
        self._split: int | None = None
        self._closed: deque[_Segment] = deque(maxlen=_MAX_CLOSED)
        self._paths: dict[str, _Path] = {}
        self._resets = 0
        self._gaps = 0
        self._last_reset: ResetEvent | None = None
        self._last_host: int | None = None

    @property
    def config(self) -> ClockConfig:
        """The configuration."""
        return self._cfg

    # ----------------------------------------------------------------- feeding

    def observe(
        self,
        gpst_ns: int,
        arrival_ns: int,
        nbytes: int = 0,
        baud: float | None = None,
        *,
        path: str | None = None,
    ) -> Outcome:
        """Learn from one GNSS log: the GPST of its epoch and when it arrived.

        Parameters
        ----------
        gpst_ns : int
            GPST of the log's epoch (from its header), ns.
        arrival_ns : int
            Host monotonic ns of the chunk in which the log's last byte arrived.
        nbytes : int, default 0
            Bytes from the log's first byte to the end of that chunk; 0 when ``arrival_ns``
            is already the first byte's host time (:func:`first_byte_ns`).
        baud : float, optional
            Line rate of the log's serial line, bit/s (needed when ``nbytes > 0``).
        path : str, optional
            Path the log came by; None (or :attr:`ClockConfig.reference_path`) for the
            reference path, which disciplines the clock. Other paths only measure their
            relative latency.

        Returns
        -------
        Outcome
            What was done with it (a step confirmed returns ``Outcome.RESET``).
        """
        x = operator.index(arrival_ns)
        if nbytes:
            x = first_byte_ns(x, operator.index(nbytes), baud)
        y = x - operator.index(gpst_ns)
        name = self._ref_name if path is None else path
        with self._lock:
            if self._last_host is None or x > self._last_host:
                self._last_host = x
            if name == self._ref_name:
                return self._observe_ref(x, y)
            return self._observe_path(name, x, y)

    def _observe_ref(self, x: int, y: int) -> Outcome:
        env = self._ref
        if env is None:
            env = self._ref = _Envelope(self._cfg, x, y)
        elif env.after_gap(x, y):
            # An outage longer than the window: keep the old fit (holdover) for the host
            # times before this point, and start afresh from it.
            self._closed.append(_Segment(x, env.fit()))
            self._ref = _Envelope(self._cfg, x, y)
            self._split = x
            self._gaps += 1
            return self._ref.add(x, y)
        out = env.add(x, y)
        if out is Outcome.RESET:
            last_good = env.last_x
            first = env.first_cand_x
            split = (last_good + first) // 2 if first > last_good else first
            self._closed.append(_Segment(split, env.fit()))
            new = _Envelope(self._cfg, env.cands[0][0], env.cands[0][1])
            new.seed(env.cands)
            self._ref = new
            self._split = split
            self._resets += 1
            self._last_reset = ResetEvent(first, self._ref_name, round(env.cands[0][2]), split)
        return out

    def _observe_path(self, name: str, x: int, y: int) -> Outcome:
        ps = self._paths.get(name)
        if ps is None:
            ps = self._paths[name] = _Path()
        env = ps.env
        if env is None:
            env = ps.env = _Envelope(self._cfg, x, y)
        elif env.after_gap(x, y):
            self._path_latency(name)  # hold the value learned before the outage
            ps.probation_until = x + self._window_ns
        out = env.add(x, y)
        if out is Outcome.RESET:
            self._path_latency(name)  # hold the value learned before the step
            new = _Envelope(self._cfg, env.cands[0][0], env.cands[0][1])
            new.seed(env.cands)
            ps.env = new
            ps.probation_until = env.first_cand_x + self._window_ns
            ps.resets += 1
            first = env.first_cand_x
            self._last_reset = ResetEvent(first, name, round(env.cands[0][2]), first)
        return out

    # ----------------------------------------------------------------- querying

    def _estimate(self, h: int, name: str | None) -> tuple[int, float, bool, bool] | None:
        """(gpst_ns, uncertainty_ns, locked, final) at host ns h; lock held by the caller."""
        split = self._split
        if split is None or h >= split:
            env = self._ref
            if env is None:
                return None
            fit = env.fit()
            # Older than the window: extrapolated backwards, it will only get worse.
            final = fit.lockable and h < fit.x0 + fit.xmin
            blocked = bool(env.cands) and h > env.last_x
        else:
            closed = self._closed
            i = bisect.bisect_right([seg.split for seg in closed], h)
            fit = closed[i].fit if i < len(closed) else closed[-1].fit
            final = True
            blocked = False
        gpst = h - fit.envelope(h) + self._lmin
        u = fit.uncertainty(h)
        if not fit.lockable and final:
            u = math.inf
        locked = fit.lockable and not blocked and u <= self._umax
        if name is not None and name != self._ref_name:
            lat = self._path_latency(name)
            if lat is None:
                return gpst, math.inf, False, False
            gpst -= lat.relative_ns
            u = math.hypot(u, lat.uncertainty_ns)
            locked = locked and u <= self._umax
        return gpst, u, locked, final

    def host_to_gpst(self, host_ns: int, *, path: str | None = None) -> int:
        """GPST ns of a host monotonic instant, if the clock is locked there.

        Parameters
        ----------
        host_ns : int
            Host monotonic ns, already corrected to the first byte (:func:`first_byte_ns`).
        path : str, optional
            A non-reference path the reading came by: its relative latency
            (:meth:`path_latency`) is subtracted, i.e. ``host_to_gpst(h) - (L_p - L_ref)``.

        Returns
        -------
        int
            GPST ns. Early by the reference path's unobserved minimum latency error
            (module docstring).

        Raises
        ------
        ClockNotLockedError
            Not locked at ``host_ns`` (too few points, uncertainty above the limit, a step
            being confirmed, or the path's latency not known).
        """
        h = operator.index(host_ns)
        with self._lock:
            if self._last_host is None or h > self._last_host:
                self._last_host = h
            est = self._estimate(h, path)
            if est is not None and est[2]:
                return est[0]
            why = self._why_not_locked(h, est)
        raise ClockNotLockedError(f"clock not locked at host {h} ns: {why}")

    def _why_not_locked(self, h: int, est: tuple[int, float, bool, bool] | None) -> str:
        env = self._ref
        if est is None or env is None:
            return "no GNSS log yet"
        fit = env.fit()
        parts = [
            f"{fit.n} points over {(fit.xmax - fit.xmin) / NS_PER_S:.3g} s",
            f"uncertainty {est[1] / _NS_PER_MS:.3g} ms (limit {self._cfg.max_uncertainty_ms} ms)",
        ]
        if fit.clamped:
            parts.append(f"drift beyond {self._cfg.max_drift_ppm} ppm")
        if env.suspect:
            parts.append(f"a step is being confirmed ({len(env.cands)} points quarantined)")
        return ", ".join(parts)

    def stamp_frame(
        self,
        arrival_ns: int,
        nbytes: int = 0,
        baud: float | None = None,
        *,
        path: str | None = None,
    ) -> int:
        """GPST ns of a frame's first byte: ``host_to_gpst(first_byte_ns(...), path=path)``.

        The frame's last byte arrived in a chunk at ``arrival_ns``; ``nbytes`` count from its
        first byte to the end of that chunk.

        Parameters
        ----------
        arrival_ns, nbytes, baud
            As in :func:`first_byte_ns`.
        path : str, optional
            As in :meth:`host_to_gpst`.

        Returns
        -------
        int
            GPST ns.

        Raises
        ------
        ClockNotLockedError
            As :meth:`host_to_gpst`.
        """
        return self.host_to_gpst(first_byte_ns(arrival_ns, nbytes, baud), path=path)

    def estimate(self, host_ns: int, *, path: str | None = None) -> GpstEstimate | None:
        """The best GPST estimate of a host instant, locked or not.

        Parameters
        ----------
        host_ns : int
            Host monotonic ns (first byte).
        path : str, optional
            As in :meth:`host_to_gpst`.

        Returns
        -------
        GpstEstimate or None
            None before any reference-path log. ``uncertainty_ns`` is ``inf`` when the path's
            latency is unknown or the fit has too few points to assess it.
        """
        h = operator.index(host_ns)
        with self._lock:
            if self._last_host is None or h > self._last_host:
                self._last_host = h
            est = self._estimate(h, path)
        return None if est is None else GpstEstimate(*est)

    def _learned_rel(self, env: _Envelope) -> tuple[int, float] | None:
        """(L_p - L_ref, uncertainty) from a path's envelope and the reference's, if both lock
        and their windows overlap."""
        ref = self._ref
        if ref is None or env.n == 0 or ref.n == 0:
            return None
        fp = env.fit()
        fr = ref.fit()
        if not (fp.lockable and fr.lockable):
            return None
        lo = max(fp.x0 + round(fp.xmin), fr.x0 + round(fr.xmin))
        hi = min(fp.x0 + round(fp.xmax), fr.x0 + round(fr.xmax))
        if lo > hi:
            return None
        he = (lo + hi) // 2
        u = math.hypot(fp.uncertainty(he), fr.uncertainty(he))
        if u > self._umax:
            return None
        return fp.envelope(he) - fr.envelope(he), u

    def _path_latency(self, name: str) -> PathLatency | None:
        ps = self._paths.get(name)
        if ps is not None and ps.env is not None:
            rel = self._learned_rel(ps.env)
            if rel is not None and abs(rel[0]) > self._max_rel:
                rel = None  # a receiver reporting a wrong time, not a latency
                ps.implausible += 1
            held = ps.held
            if (
                rel is not None
                and held is not None
                and ps.probation_until is not None
                and abs(rel[0] - held[0]) > self._step_ns
            ):
                if self._last_host is not None and self._last_host < ps.probation_until:
                    rel = None  # just after a step: trust the value from before it, for now
                    ps.implausible += 1
                else:
                    ps.probation_until = None
            if rel is not None:
                ps.held = rel
                return PathLatency(name, rel[0], rel[1], "learned")
            if held is not None:
                return PathLatency(name, held[0], held[1], "held")
        prior = self._priors.get(name)
        if prior is not None:
            return PathLatency(name, prior, 0.0, "configured")
        return None

    def path_latency(self, path: str) -> PathLatency | None:
        """Minimum latency of a path relative to the reference path, ``L_p - L_ref``.

        Parameters
        ----------
        path : str
            A path fed to :meth:`observe`, or one in :attr:`ClockConfig.path_latency_ms`.

        Returns
        -------
        PathLatency or None
            Learned from the two envelopes when both are locked over overlapping host time;
            else the last learned value, else the configured one, else None. For the
            reference path itself, 0.
        """
        if path == self._ref_name:
            return PathLatency(path, 0, 0.0, "configured")
        with self._lock:
            return self._path_latency(path)

    def status(self, host_ns: int | None = None) -> ClockStatus:
        """Diagnostics of the clock.

        Parameters
        ----------
        host_ns : int, optional
            Host time to evaluate the offset, uncertainty and lock at (e.g.
            ``time.monotonic_ns()``); defaults to the latest host time observed or queried.

        Returns
        -------
        ClockStatus
        """
        with self._lock:
            h = self._last_host if host_ns is None else host_ns
            env = self._ref
            paths = []
            for name in sorted(self._paths):
                ps = self._paths[name]
                lat = self._path_latency(name)
                paths.append(
                    PathStatus(
                        name, 0 if ps.env is None else ps.env.n, ps.resets, lat, ps.implausible
                    )
                )
            if env is None or h is None:
                return ClockStatus(
                    host_ns=h,
                    locked=False,
                    suspect=False,
                    offset_ns=None,
                    drift_ppm=None,
                    drift_uncertainty_ppm=None,
                    uncertainty_ms=None,
                    points=0,
                    span_s=0.0,
                    resets=self._resets,
                    gaps=self._gaps,
                    rejected=0,
                    last_reset=self._last_reset,
                    paths=tuple(paths),
                )
            est = self._estimate(h, None)
            assert est is not None
            fit = env.fit()
            offset = h - est[0]
            m = fit.m
            return ClockStatus(
                host_ns=h,
                locked=est[2],
                suspect=env.suspect,
                offset_ns=offset,
                drift_ppm=m / (1.0 - m) * 1e6,
                drift_uncertainty_ppm=fit.slope_uncertainty() * 1e6,
                uncertainty_ms=est[1] / _NS_PER_MS,
                points=env.n,
                span_s=(fit.xmax - fit.xmin) / NS_PER_S,
                resets=self._resets,
                gaps=self._gaps,
                rejected=env.rejected,
                last_reset=self._last_reset,
                paths=tuple(paths),
            )


# --------------------------------------------------------------------------- holding readings


class HostStamper(Generic[T]):
    """Stamp host-time readings in GPST, holding them while the clock cannot.

    A reading taken before the clock locks (or while a step is being confirmed) is held and
    released, in order, with its correct stamp as soon as the clock can give one: never
    dropped.

    Parameters
    ----------
    clock : GpstClock
        The clock.
    path : str, optional
        A non-reference path the readings' bytes share (e.g. ``"rover"`` for the load cell on
        the rover's SeriaLan bridge): its relative latency ``L_p - L_ref`` is subtracted.
        None for a direct port, whose transport latency is taken as zero.
    device_latency_ns : int, default 0
        A further fixed latency of the device (from its sampling instant to its first byte
        on the line), subtracted from every stamp, ns.

    Notes
    -----
    Readings are released in the order given (FIFO): one that cannot be stamped yet holds
    back those after it. Readings are held while the path's relative latency is unknown (no
    logs on it yet and no configured value). At the end of a recording,
    ``flush(force=True)`` releases everything with the best estimate and its uncertainty.
    Thread-safe: its own lock, then the clock's (module docstring, *Threads*).
    """

    def __init__(self, clock: GpstClock, *, path: str | None = None, device_latency_ns: int = 0):
        if not isinstance(clock, GpstClock):
            raise TypeError(f"clock must be a GpstClock, got {type(clock).__name__}")
        self._clock = clock
        self._path = path
        self._dev = operator.index(device_latency_ns)
        self._pending: deque[tuple[int, T]] = deque()
        self._lock = threading.Lock()
        self._held_total = 0

    @property
    def pending(self) -> int:
        """Readings held now."""
        return len(self._pending)

    @property
    def held_total(self) -> int:
        """Readings that had to be held, since the start."""
        return self._held_total

    def stamp(self, host_ns: int, payload: T) -> list[Stamped[T]]:
        """Stamp one reading, or hold it.

        Parameters
        ----------
        host_ns : int
            Host monotonic ns of the reading's first byte (:func:`first_byte_ns`).
        payload : object
            The reading, returned untouched.

        Returns
        -------
        list of Stamped
            Every reading that can be released now, oldest first (possibly this one and held
            ones before it; possibly none).
        """
        with self._lock:
            if not self._pending:
                est = self._clock.estimate(host_ns, path=self._path)
                if est is not None and (est.locked or est.final):
                    return [Stamped(est.gpst_ns - self._dev, payload, est.uncertainty_ns)]
            self._pending.append((host_ns, payload))
            self._held_total += 1
            return self._release(force=False)

    def stamp_frame(
        self, arrival_ns: int, nbytes: int, baud: float | None, payload: T
    ) -> list[Stamped[T]]:
        """:meth:`stamp` a frame from the arrival of its chunk (:func:`first_byte_ns`)."""
        return self.stamp(first_byte_ns(arrival_ns, nbytes, baud), payload)

    def flush(self, *, force: bool = False) -> list[Stamped[T]]:
        """Release the held readings that can be stamped.

        Parameters
        ----------
        force : bool, default False
            Release all of them with the best estimate, locked or not (e.g. at the end of a
            recording); their ``uncertainty_ns`` says how good it is.

        Returns
        -------
        list of Stamped

        Raises
        ------
        ClockNotLockedError
            With ``force``, if the clock has no estimate at all (no reference log ever):
            nothing is released; :meth:`take_pending` gives the readings back.
        """
        with self._lock:
            return self._release(force=force)

    def take_pending(self) -> list[tuple[int, T]]:
        """Remove and return the held readings unstamped, as ``(host_ns, payload)``."""
        with self._lock:
            out = list(self._pending)
            self._pending.clear()
            return out

    def _release(self, *, force: bool) -> list[Stamped[T]]:
        out: list[Stamped[T]] = []
        pending = self._pending
        while pending:
            h, payload = pending[0]
            est = self._clock.estimate(h, path=self._path)
            if est is None:
                if force:
                    raise ClockNotLockedError(
                        f"no GNSS log yet: {len(pending)} held readings cannot be stamped"
                    )
                break
            if not (est.locked or est.final or force):
                break
            pending.popleft()
            out.append(Stamped(est.gpst_ns - self._dev, payload, est.uncertainty_ns))
        return out


# --------------------------------------------------------------------------- wall clock


@dataclass(frozen=True, slots=True)
class WallSample:
    """One reading of ``wall - monotonic``.

    Attributes
    ----------
    offset_ns : int
        ``time.time_ns() - time.monotonic_ns()`` at the sample, ns.
    monotonic_ns : int
        When it was taken, host monotonic ns.
    width_ns : int
        Monotonic time the reading took (its uncertainty bound), ns.
    """

    offset_ns: int
    monotonic_ns: int
    width_ns: int


class HostWallClock:
    """Host monotonic ns -> host wall ns (POSIX), for the flight file's ``publish_time``.

    The offset ``time.time_ns() - time.monotonic_ns()`` is sampled (best of ``tries``
    bracketed readings) at most every ``resample_s``; an NTP step or slew of the wall clock
    shows up at the next sample and is counted in :attr:`steps` when larger than
    ``step_threshold_ms``. It never affects :class:`GpstClock`, which uses monotonic time.

    Parameters
    ----------
    resample_s : float, default 1.0
        Longest age of the offset sample, s.
    step_threshold_ms : float, default 1.0
        Offset change counted as a wall-clock step, ms.
    tries : int, default 3
        Bracketed readings per sample; the narrowest is kept.
    wall_ns, monotonic_ns : callable, optional
        The clocks (``time.time_ns``, ``time.monotonic_ns``); injectable for tests.

    Notes
    -----
    Thread-safe (one lock).
    """

    def __init__(
        self,
        *,
        resample_s: float = 1.0,
        step_threshold_ms: float = 1.0,
        tries: int = 3,
        wall_ns: Callable[[], int] = time.time_ns,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not (resample_s >= 0 and math.isfinite(resample_s)):
            raise ConfigError(f"resample_s must be a finite number >= 0, got {resample_s!r}")
        if not tries >= 1:
            raise ConfigError(f"tries must be >= 1, got {tries!r}")
        self._resample = round(resample_s * NS_PER_S)
        self._step = step_threshold_ms * _NS_PER_MS
        self._tries = int(tries)
        self._wall = wall_ns
        self._mono = monotonic_ns
        self._lock = threading.Lock()
        self._sample: WallSample | None = None
        self.steps = 0

    def sample(self) -> WallSample:
        """Take a new sample of the offset now and return it."""
        with self._lock:
            return self._take()

    def _take(self) -> WallSample:
        best: WallSample | None = None
        for _ in range(self._tries):
            m1 = self._mono()
            w = self._wall()
            m2 = self._mono()
            s = WallSample(w - (m1 + m2) // 2, (m1 + m2) // 2, m2 - m1)
            if best is None or s.width_ns < best.width_ns:
                best = s
        assert best is not None
        old = self._sample
        if old is not None and abs(best.offset_ns - old.offset_ns) > self._step:
            self.steps += 1
        self._sample = best
        return best

    @property
    def offset_ns(self) -> int:
        """The latest ``wall - monotonic`` offset, ns (sampling now if none yet)."""
        with self._lock:
            s = self._sample or self._take()
            return s.offset_ns

    def to_wall(self, monotonic_ns: int) -> int:
        """Host wall ns (POSIX) of a host monotonic instant, with the current offset.

        Parameters
        ----------
        monotonic_ns : int
            Host monotonic ns (e.g. a chunk's arrival).

        Returns
        -------
        int
            ``monotonic_ns + offset``, the offset resampled when older than ``resample_s``.
        """
        with self._lock:
            s = self._sample
            if s is None or self._mono() - s.monotonic_ns >= self._resample:
                s = self._take()
            return monotonic_ns + s.offset_ns

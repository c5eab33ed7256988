"""R.M. Young 05103 wind monitor: raw DAQ voltages -> wind speed (5 Hz) and direction (0.5 Hz).

The DATAS tower (AIAA 2005-7390, Section II B) carried three 05103-10 at 3, 5 and 10 m, their
raw signals sampled at 300 Hz by a PMD-1208FS and decoded into wind speed at 5 Hz and wind
direction at 0.5 Hz. :class:`Young05103Decoder` does that decoding, streaming and pure
(``feed(first_index, volts) -> readings``: no thread, no clock); the encoder beside it
(:func:`encode_05103`) turns a wind series into the voltages the sensor would give, so a
simulated flight becomes fixture streams.

The sensor
----------
- **Speed**: the propeller turns a 6-pole magnet inside a coil: an AC sine of **3 cycles per
  revolution**; 0.098 m/s per Hz (R.M. Young; Campbell Scientific's 05103 manual: multiplier
  0.098 m/s per Hz, offset 0). Its amplitude grows with speed, about 80 mV peak-to-peak at
  100 rpm and 8 V at 10,000 rpm, i.e. proportional to rpm (``ac_vpp_per_rpm``, 0.8 mV/rpm:
  8 mV peak per Hz).
- **Direction**: a 10 kohm conductive-plastic potentiometer on the vane, excited by a
  reference voltage: ``direction = 355 deg x wiper / excitation``. The last 5 deg (355-360) are
  an open dead band; the -10 cable's 1 Mohm resistor pulls the wiper to 0 V there (Campbell),
  so a dead-band sample reads as 0 deg. The vane's 0 is aligned on site: ``vane_offset_deg``
  is the azimuth at which it reads 0, from magnetic north if ``declination_deg`` (east
  positive) is given, so that ``true = raw + vane_offset_deg + declination_deg``.

Speed decoding
--------------
Rising zero crossings of the AC signal (after removing a slowly tracked DC offset) with a
Schmitt trigger (``hysteresis_v``, or ``hysteresis_fraction`` of the previous interval's
amplitude if larger) so that noise and hum near zero do not count twice. Each crossing is
placed between its two samples with sub-sample interpolation: linear, refined by the exact
zero of a sine through the two samples at the locally measured frequency (``interpolation=
"sine"``: linear interpolation of a sine sampled at 2-3 samples per cycle, as at 300 Hz near
14 m/s, is off by up to 0.4 sample; the sine form is exact for a clean signal). The local
frequency (phase step per sample ``d``) comes from the last 16 crossings, or, below 3 samples
per cycle, from the samples themselves by linear prediction (``y[k-1] + y[k+1] = 2 cos(d)
y[k]`` over the 24 samples ending just after the crossing): near Nyquist the zero's place is
very sensitive to ``d``, and a ``d`` measured from crossings would feed their placement errors
back. Clean signals at 300 Hz then read within 0.002 m/s up to 14.5 m/s and 0.007 m/s at
14.6 m/s (99 % of the Nyquist speed).

The crossings give the propeller's phase (one cycle per crossing), interpolated linearly
between them. The speed of interval ``[t0, t1)`` (0.2 s) is
``0.098 x (phase(t1) - phase(t0)) / (t1 - t0)``: cycles *counted*, with the fractions at both
ends, so successive intervals add up exactly and a crossing that straddles two blocks is one
crossing. The reading for an interval is therefore ready once the first crossing after it has
arrived (a latency of one signal period), or ``max_period_s`` after the last crossing: a
propeller that makes no crossing for longer is taken as stopped (speed 0) from its last
crossing to its next, which starts the count again (the fraction of a cycle turned while
stopping and starting is not seen: at most one cycle, 0.29 m of wind).

Aliasing. At 300 Hz the speed signal aliases above 150 Hz (14.7 m/s,
:func:`nyquist_speed_mps`): a 200 Hz signal is counted as 100 Hz. Because the amplitude grows
with the true frequency, an amplitude too large for the frequency counted
(``> alias_ratio x expected + alias_min_excess_v``) flags the reading ``aliased``, counts it,
and warns once; :func:`datas_daq_config` with :data:`FAST_RATE_HZ` samples fast enough for
40 m/s. Just above the Nyquist speed the alias is close to the truth and the amplitude cannot
tell them apart: with the defaults the flag rises from about 17.5 m/s at 300 Hz.

Direction decoding
------------------
Every sample's ratio ``wiper / excitation`` (a constant ``excitation_v``, or the measured
``excitation_channel``) times 355 deg; a ratio below ``dead_band_ratio`` is the dead band
(``dead_band_policy``: "midpoint" takes it as 357.5 deg, "drop" leaves it out, "zero" keeps
0 deg). Offsets applied, the samples of each 2 s interval are averaged as unit vectors; the
reading carries the circular standard deviation ``sqrt(-2 ln R)`` (Mardia) and the fraction
of samples in the dead band.

Time
----
Intervals are aligned on sample indices: ``[origin + j T rate, origin + (j + 1) T rate)``
(``origin_index``, 0 by default: the scan's start). A reading gives its interval as fractional
sample indices (``start_index``, ``end_index``); the recorder stamps it at ``mid_index`` with
:func:`datas.drivers.daq.sample_time_ns` and the DAQ clock (or a
:class:`~datas.drivers.daq.PpsTimebase`). On a multiplexed DAQ a channel is sampled up to one
scan period after the scan's first (:meth:`~datas.drivers.daq.DaqBackend.channel_offsets`):
3.3 ms at 300 Hz, ignored here.

References
----------
R.M. Young Company, Wind Monitor Model 05103 manual (PN 05103-90). Campbell Scientific,
05103-L Wind Monitor instruction manual (wind speed 0.098 m/s per Hz; direction 355 deg
electrical, 5 deg open; 1 Mohm pull-down).
"""

from __future__ import annotations

import bisect
import math
import warnings
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from datas.drivers.daq import DaqChannel, DaqConfig
from datas.errors import ConfigError

__all__ = [
    "FAST_RATE_HZ",
    "DecoderStats",
    "Impairments",
    "WindDirectionReading",
    "WindReading",
    "WindSpeedReading",
    "Young05103Config",
    "Young05103Decoder",
    "Young05103Signals",
    "assemble_block",
    "datas_daq_config",
    "datas_tower",
    "encode_05103",
    "gust_series",
    "nyquist_speed_mps",
]

#: A DAQ rate whose Nyquist speed (49 m/s) covers 40 m/s winds (408 Hz signal).
FAST_RATE_HZ = 1000.0

_TWO_PI = 2.0 * math.pi
_HIST = 16  # crossings used to measure the local frequency for the sine interpolation
_LP_WINDOW = 24  # samples of the linear-prediction frequency estimate near Nyquist
_LP_PERIOD = 3.0  # below this many samples per cycle, the frequency comes from the samples
_MAX_D = 0.999 * math.pi  # largest phase step per sample the sine interpolation accepts


def _num(name: str, value: object, *, low: float | None = None, strict: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if strict else value >= low
    if not ok:
        bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
        raise ConfigError(f"Young05103Config.{name} must be a finite number{bound}, got {value!r}")
    return float(value)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class Young05103Config:
    """One 05103 on the tower: its DAQ rows, calibration and decoding parameters.

    Attributes
    ----------
    height_m : float
        Height above ground, m (the paper's 3, 5, 10).
    speed_channel, direction_channel : int
        Rows of the AC speed signal and of the vane's wiper in the DAQ blocks.
    excitation_channel : int, optional
        Row of the measured potentiometer excitation; None uses `excitation_v`.
    excitation_v : float, default 2.5
        Potentiometer excitation, V (when not measured).
    mps_per_hz : float, default 0.098
        Speed per Hz of the AC signal, m/s (0.294 m per revolution / 3 cycles).
    speed_offset_mps : float, default 0.0
        Added to non-zero speeds (some calibrations give one; the 05103's is 0).
    cycles_per_rev : int, default 3
        AC cycles per propeller revolution (for the amplitude law).
    ac_vpp_per_rpm : float, default 0.8e-3
        AC amplitude, V peak-to-peak per rpm (80 mV at 100 rpm).
    speed_interval_s : float, default 0.2
        Speed averaging interval, s (5 Hz output).
    direction_interval_s : float, default 2.0
        Direction averaging interval, s (0.5 Hz output).
    hysteresis_v : float, default 0.005
        Smallest Schmitt-trigger half-width, V.
    hysteresis_fraction : float, default 0.35
        Half-width as a fraction of the previous interval's amplitude, if larger (above mains
        hum up to a third of the signal); reduced near the Nyquist rate, where a half cycle's
        samples may all be small.
    max_period_s : float, default 1.0
        Longest time between crossings of a turning propeller (0.1 m/s); beyond it, stopped.
        Also the longest latency of a speed reading.
    interpolation : {"sine", "linear"}, default "sine"
        Sub-sample placement of the crossings (module docstring).
    dc_tau_s : float or None, default 10.0
        Time constant of the DC-offset tracking of the speed signal, s; None: no tracking.
    alias_ratio : float, default 1.3
        Amplitude over the amplitude expected at the counted frequency above which (plus
        `alias_min_excess_v`) the reading is flagged aliased.
    alias_min_excess_v : float, default 0.1
        Absolute excess of amplitude also required, V (so noise and hum at low speed do not
        raise the flag).
    direction_span_deg : float, default 355.0
        Electrical range of the potentiometer, deg.
    dead_band_ratio : float, default 0.001
        Wiper/excitation ratio below which a sample is taken as the dead band's 0 V (0.36 deg:
        a vane within that of its 0 reads as in the dead band).
    dead_band_policy : {"midpoint", "drop", "zero"}, default "midpoint"
        What a dead-band sample counts as: the band's middle (357.5 deg raw), nothing, or 0.
    vane_offset_deg : float, default 0.0
        Azimuth at which the vane reads 0, deg clockwise from north (magnetic if
        `declination_deg` is used).
    declination_deg : float, default 0.0
        Magnetic declination, deg, east positive (true = magnetic + declination).
    min_direction_fraction : float, default 0.5
        Fewest samples, as a fraction of the interval's, for a direction reading (after a gap).
    """

    height_m: float
    speed_channel: int
    direction_channel: int
    excitation_channel: int | None = None
    excitation_v: float = 2.5
    mps_per_hz: float = 0.098
    speed_offset_mps: float = 0.0
    cycles_per_rev: int = 3
    ac_vpp_per_rpm: float = 0.8e-3
    speed_interval_s: float = 0.2
    direction_interval_s: float = 2.0
    hysteresis_v: float = 0.005
    hysteresis_fraction: float = 0.35
    max_period_s: float = 1.0
    interpolation: Literal["sine", "linear"] = "sine"
    dc_tau_s: float | None = 10.0
    alias_ratio: float = 1.3
    alias_min_excess_v: float = 0.1
    direction_span_deg: float = 355.0
    dead_band_ratio: float = 0.001
    dead_band_policy: Literal["midpoint", "drop", "zero"] = "midpoint"
    vane_offset_deg: float = 0.0
    declination_deg: float = 0.0
    min_direction_fraction: float = 0.5

    def __post_init__(self) -> None:
        _num("height_m", self.height_m)
        rows = [
            ("speed_channel", self.speed_channel),
            ("direction_channel", self.direction_channel),
        ]
        if self.excitation_channel is not None:
            rows.append(("excitation_channel", self.excitation_channel))
        for name, v in rows:
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ConfigError(f"Young05103Config.{name} must be an integer >= 0, got {v!r}")
        if self.speed_channel == self.direction_channel:
            raise ConfigError("Young05103Config: speed_channel and direction_channel are the same")
        _num("excitation_v", self.excitation_v, low=0, strict=True)
        _num("mps_per_hz", self.mps_per_hz, low=0, strict=True)
        _num("speed_offset_mps", self.speed_offset_mps)
        c = self.cycles_per_rev
        if not isinstance(c, int) or isinstance(c, bool) or c < 1:
            raise ConfigError(f"Young05103Config.cycles_per_rev must be an integer >= 1, got {c!r}")
        _num("ac_vpp_per_rpm", self.ac_vpp_per_rpm, low=0, strict=True)
        _num("speed_interval_s", self.speed_interval_s, low=0, strict=True)
        _num("direction_interval_s", self.direction_interval_s, low=0, strict=True)
        _num("hysteresis_v", self.hysteresis_v, low=0)
        f = _num("hysteresis_fraction", self.hysteresis_fraction, low=0)
        if f >= 1:
            raise ConfigError(f"Young05103Config.hysteresis_fraction must be < 1, got {f}")
        _num("max_period_s", self.max_period_s, low=0, strict=True)
        if self.interpolation not in ("sine", "linear"):
            raise ConfigError(
                f"Young05103Config.interpolation must be 'sine' or 'linear', got "
                f"{self.interpolation!r}"
            )
        if self.dc_tau_s is not None:
            _num("dc_tau_s", self.dc_tau_s, low=0, strict=True)
        _num("alias_ratio", self.alias_ratio, low=1)
        _num("alias_min_excess_v", self.alias_min_excess_v, low=0)
        span = _num("direction_span_deg", self.direction_span_deg, low=0, strict=True)
        if span > 360:
            raise ConfigError(f"Young05103Config.direction_span_deg must be <= 360, got {span}")
        _num("dead_band_ratio", self.dead_band_ratio, low=0)
        if self.dead_band_policy not in ("midpoint", "drop", "zero"):
            raise ConfigError(
                "Young05103Config.dead_band_policy must be 'midpoint', 'drop' or 'zero', got "
                f"{self.dead_band_policy!r}"
            )
        _num("vane_offset_deg", self.vane_offset_deg)
        _num("declination_deg", self.declination_deg)
        m = _num("min_direction_fraction", self.min_direction_fraction, low=0)
        if m > 1:
            raise ConfigError(f"Young05103Config.min_direction_fraction must be <= 1, got {m}")

    @property
    def amplitude_v_per_hz(self) -> float:
        """Peak AC amplitude per Hz of signal, V: ``0.5 x Vpp/rpm x 60 / cycles_per_rev``."""
        return 0.5 * self.ac_vpp_per_rpm * 60.0 / self.cycles_per_rev

    @property
    def rows(self) -> tuple[int, ...]:
        """DAQ rows read: speed, direction (and excitation)."""
        r = (self.speed_channel, self.direction_channel)
        return r if self.excitation_channel is None else (*r, self.excitation_channel)


def nyquist_speed_mps(rate_hz: float, mps_per_hz: float = 0.098) -> float:
    """Highest wind speed a sample rate resolves without aliasing: ``rate / 2 x m/s per Hz``.

    >>> round(nyquist_speed_mps(300.0), 2)
    14.7
    """
    return 0.5 * rate_hz * mps_per_hz


def datas_tower(
    *, vane_offset_deg: float = 0.0, declination_deg: float = 0.0, excitation_v: float = 2.5
) -> tuple[Young05103Config, Young05103Config, Young05103Config]:
    """The paper's tower: 05103 at 3, 5, 10 m on the rows of :func:`datas_daq_config`.

    Rows: speed 0, 2, 4 and direction 1, 3, 5 (3, 5, 10 m). Adjust the vane offset and the
    declination to the site.
    """
    return tuple(  # type: ignore[return-value]
        Young05103Config(
            height_m=h,
            speed_channel=2 * i,
            direction_channel=2 * i + 1,
            excitation_v=excitation_v,
            vane_offset_deg=vane_offset_deg,
            declination_deg=declination_deg,
        )
        for i, h in enumerate((3.0, 5.0, 10.0))
    )


def datas_daq_config(rate_hz: float = 300.0, **kwargs: object) -> DaqConfig:
    """The tower's DAQ scan: six single-ended +/-10 V channels (USB-1208FS channels 0-5).

    Parameters
    ----------
    rate_hz : float, default 300.0
        Scans per second: the paper's 300 Hz (speeds up to 14.7 m/s), or
        :data:`FAST_RATE_HZ` to cover 40 m/s (6 kS/s in all, well within the 1208FS's 50 kS/s).
    **kwargs
        Other :class:`~datas.drivers.daq.DaqConfig` fields.

    Notes
    -----
    Single-ended +/-10 V is 11 bits (9.8 mV, 1.4 deg of a 2.5 V excitation); the 2 s average
    of 600 noisy samples resolves direction much finer. The AC speed signal stays within
    +/-10 V up to about 120 m/s.
    """
    names = ("ws_3m", "wd_3m", "ws_5m", "wd_5m", "ws_10m", "wd_10m")
    chans = tuple(DaqChannel(n, i, 10.0, "single_ended") for i, n in enumerate(names))
    return DaqConfig(chans, rate_hz, **kwargs)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- readings


@dataclass(frozen=True, slots=True)
class WindSpeedReading:
    """Wind speed over one speed interval (``datas.WindSpeed``).

    Attributes
    ----------
    height_m : float
        Anemometer height, m.
    speed_mps : float
        Mean horizontal wind speed over the interval, m/s.
    frequency_hz : float
        AC cycles counted per second.
    start_index, end_index : float
        The interval, fractional sample indices ``[start, end)``.
    cycles : float
        Cycles counted in the interval.
    amplitude_v : float
        Peak amplitude of the AC signal, ``sqrt(2) x RMS``, V.
    amplitude_speed_mps : float
        The speed the amplitude alone implies (coarse; above the Nyquist speed it is the only
        hint of the true speed).
    aliased : bool
        The amplitude is too large for the frequency counted: the signal is above Nyquist.
    stalled : bool
        No crossing for ``max_period_s``: the propeller is stopped (speed 0 or nearly).
    """

    height_m: float
    speed_mps: float
    frequency_hz: float
    start_index: float
    end_index: float
    cycles: float
    amplitude_v: float
    amplitude_speed_mps: float
    aliased: bool
    stalled: bool

    @property
    def mid_index(self) -> float:
        """Centre of the interval (the reading's time), fractional sample index."""
        return 0.5 * (self.start_index + self.end_index)

    @property
    def topic(self) -> str:
        """Flight-file topic: ``/wind/<h>m/speed``."""
        return f"/wind/{self.height_m:g}m/speed"

    def payload(self) -> dict[str, float]:
        """The ``datas.WindSpeed`` fields beyond ``gps_week``, ``tow_s``."""
        return {"speed_mps": self.speed_mps, "height_m": self.height_m}


@dataclass(frozen=True, slots=True)
class WindDirectionReading:
    """Wind direction over one direction interval (``datas.WindDirection``).

    Attributes
    ----------
    height_m : float
        Anemometer height, m.
    direction_deg : float
        Where the wind blows FROM, deg clockwise from true north, in [0, 360): the unit-vector
        mean.
    sigma_deg : float
        Circular standard deviation ``sqrt(-2 ln R)``, deg.
    resultant : float
        Mean resultant length ``R`` (1: steady; 0: no mean direction).
    start_index, end_index : float
        The interval, fractional sample indices ``[start, end)``.
    n_samples : int
        Samples averaged.
    dead_band_fraction : float
        Fraction of the interval's samples in the dead band (355-360 deg raw).
    dead_band : bool
        Any sample in the dead band.
    over_range : int
        Samples with ``wiper / excitation > 1.01`` (clamped to 355 deg raw).
    """

    height_m: float
    direction_deg: float
    sigma_deg: float
    resultant: float
    start_index: float
    end_index: float
    n_samples: int
    dead_band_fraction: float
    dead_band: bool
    over_range: int

    @property
    def mid_index(self) -> float:
        """Centre of the interval (the reading's time), fractional sample index."""
        return 0.5 * (self.start_index + self.end_index)

    @property
    def topic(self) -> str:
        """Flight-file topic: ``/wind/<h>m/direction``."""
        return f"/wind/{self.height_m:g}m/direction"

    def payload(self) -> dict[str, float]:
        """The ``datas.WindDirection`` fields beyond ``gps_week``, ``tow_s``."""
        return {"direction_deg": self.direction_deg, "height_m": self.height_m}


WindReading: TypeAlias = WindSpeedReading | WindDirectionReading


@dataclass(frozen=True, slots=True)
class DecoderStats:
    """Counters of a :class:`Young05103Decoder`.

    Attributes
    ----------
    samples : int
        Samples fed.
    speed_readings, direction_readings : int
        Readings produced.
    aliased : int
        Speed readings flagged aliased.
    skipped_speed, skipped_direction : int
        Intervals not reported (cut by a gap, or before the first crossing of a segment).
    gaps : int
        Jumps in the sample index.
    crossings : int
        Rising zero crossings counted.
    dead_band_samples, over_range_samples : int
        Direction samples in the dead band, above the potentiometer's range.
    """

    samples: int
    speed_readings: int
    direction_readings: int
    aliased: int
    skipped_speed: int
    skipped_direction: int
    gaps: int
    crossings: int
    dead_band_samples: int
    over_range_samples: int


# --------------------------------------------------------------------------- decoder


class Young05103Decoder:
    """Streaming decoder of one 05103's voltages; pure (module docstring).

    Parameters
    ----------
    config : Young05103Config
        The anemometer.
    rate_hz : float
        Scans per second of the DAQ (its actual rate, :attr:`DaqBackend.rate_hz`).
    origin_index : float, default 0.0
        A sample index on which interval boundaries fall.

    Examples
    --------
    >>> cfg = Young05103Config(height_m=10.0, speed_channel=0, direction_channel=1)
    >>> sig = encode_05103(np.full(3000, 5.0), np.full(3000, 90.0), 300.0, cfg)
    >>> dec = Young05103Decoder(cfg, 300.0)
    >>> readings = dec.feed(0, assemble_block([sig], [cfg]))
    >>> [round(r.speed_mps, 3) for r in readings if isinstance(r, WindSpeedReading)][:3]
    [5.0, 5.0, 5.0]
    >>> [round(r.direction_deg, 2) for r in readings if isinstance(r, WindDirectionReading)]
    [90.0, 90.0, 90.0, 90.0, 90.0]
    """

    def __init__(self, config: Young05103Config, rate_hz: float, *, origin_index: float = 0.0):
        if not isinstance(config, Young05103Config):
            raise ConfigError(f"config must be a Young05103Config, got {type(config).__name__}")
        if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
        self._cfg = c = config
        self._rate = float(rate_hz)
        self._origin = float(origin_index)
        self._ns = c.speed_interval_s * self._rate  # samples per speed interval
        self._nd = c.direction_interval_s * self._rate
        if self._ns < 4:
            raise ConfigError(f"speed_interval_s x rate_hz = {self._ns:g} samples; need at least 4")
        self._pmax = c.max_period_s * self._rate
        self._alpha = 1.0 if c.dc_tau_s is None else min(1.0, c.speed_interval_s / c.dc_tau_s)
        self._track_dc = c.dc_tau_s is not None
        self._dead_raw = c.direction_span_deg + 0.5 * (360.0 - c.direction_span_deg)
        self._rot = c.vane_offset_deg + c.declination_deg
        # stream
        self._next: int | None = None
        self._seg_start = 0.0  # index where the continuous data began
        self._now = 0  # end (exclusive) of the data processed
        # speed state
        self._armed = False
        self._tail = np.empty(0)  # raw samples since the last one <= 0, while armed
        self._recent = np.empty(0)  # the last _LP_WINDOW samples, DC removed (this segment)
        self._hist: deque[float] = deque(maxlen=_HIST)  # refined crossings, newest last
        self._kx: list[float] = []  # phase knots: index, cycles
        self._kp: list[float] = []
        self._ncyc = 0
        self._last_c: float | None = None
        self._dc = 0.0
        self._amp = 0.0
        self._js = 0  # next speed interval to report (set by the first block)
        self._sacc: dict[int, list[float]] = {}  # j -> [sum, sumsq, n]
        # direction state
        self._jd = 0  # next direction interval to report
        self._dacc: dict[int, list[float]] = {}  # j -> [sum cos, sum sin, n, dead, over]
        # counters
        self._samples = self._nspeed = self._ndir = self._naliased = 0
        self._skip_s = self._skip_d = self._gaps = self._ncross = 0
        self._ndead = self._nover = 0
        self._warned = False

    # ----------------------------------------------------------------- properties

    @property
    def config(self) -> Young05103Config:
        """The anemometer's configuration."""
        return self._cfg

    @property
    def rate_hz(self) -> float:
        """Scans per second."""
        return self._rate

    @property
    def stats(self) -> DecoderStats:
        """Counters so far."""
        return DecoderStats(
            self._samples,
            self._nspeed,
            self._ndir,
            self._naliased,
            self._skip_s,
            self._skip_d,
            self._gaps,
            self._ncross,
            self._ndead,
            self._nover,
        )

    def _bound(self, j: int, n: float) -> float:
        return self._origin + j * n

    # ----------------------------------------------------------------- feeding

    def feed(self, first_index: int, volts: ArrayLike) -> list[WindReading]:
        """Decode one DAQ block.

        Parameters
        ----------
        first_index : int
            Scan index of the block's first column; a jump from the previous block's end is
            a gap (counted; intervals it cuts are not reported).
        volts : array_like, shape (channels, n)
            The DAQ block (all rows; this anemometer reads its own).

        Returns
        -------
        list of WindSpeedReading and WindDirectionReading
            Readings completed by this block, in order of their interval's end.

        Raises
        ------
        ValueError
            A block that starts before the previous one ended, or has too few rows.
        """
        v = np.asarray(volts, dtype=np.float64)
        if v.ndim != 2 or v.shape[0] <= max(self._cfg.rows):
            raise ValueError(
                f"volts must be 2-D with at least {max(self._cfg.rows) + 1} rows, got {v.shape}"
            )
        first_index = int(first_index)
        n = v.shape[1]
        if self._next is None:
            self._seg_start = float(first_index)
            self._js = math.ceil((first_index - self._origin) / self._ns - 1e-9)
            self._jd = math.ceil((first_index - self._origin) / self._nd - 1e-9)
        elif first_index != self._next:
            if first_index < self._next:
                raise ValueError(
                    f"block starts at {first_index}, before the previous block's end {self._next}"
                )
            self._gap(first_index)
        self._next = first_index + n
        self._samples += n
        if n == 0:
            return []
        out: list[WindReading] = []
        out += self._feed_direction(first_index, v)
        x = v[self._cfg.speed_channel]
        # chunks split at speed-interval boundaries: one hysteresis per interval
        pos = 0
        while pos < n:
            g = first_index + pos
            j = math.floor((g - self._origin) / self._ns + 1e-9)
            end = min(n, math.ceil(self._bound(j + 1, self._ns) - 1e-9) - first_index)
            end = max(end, pos + 1)
            self._speed_chunk(g, x[pos:end], j)
            pos = end
            out += self._emit_speed()
        out.sort(key=lambda r: r.end_index)
        return out

    def _gap(self, first_index: int) -> None:
        self._gaps += 1
        self._seg_start = float(first_index)
        self._armed = False
        self._tail = np.empty(0)
        self._recent = np.empty(0)
        self._hist.clear()
        self._kx.clear()
        self._kp.clear()
        self._last_c = None
        # speed intervals not yet emitted that the gap cuts cannot be completed
        while self._bound(self._js, self._ns) < first_index:
            self._sacc.pop(self._js, None)
            self._js += 1
            self._skip_s += 1

    # ----------------------------------------------------------------- speed

    def _speed_chunk(self, g0: int, x: NDArray[np.float64], j: int) -> None:
        c = self._cfg
        n = x.size
        acc = self._sacc.setdefault(j, [0.0, 0.0, 0.0])
        acc[0] += float(x.sum())
        acc[1] += float(np.dot(x, x))
        acc[2] += n
        h = max(c.hysteresis_v, c.hysteresis_fraction * self._amp * self._nyquist_factor())
        nt = self._tail.size
        y = np.concatenate((self._tail, x)) - self._dc
        # the recent samples, DC removed, for the frequency estimate near Nyquist
        ext = np.concatenate((self._recent, y[nt:]))
        ext0 = g0 - self._recent.size  # global index of ext[0]
        self._recent = ext[-(_LP_WINDOW + max(2, int(self._pmax)) + 2) :]
        if nt:
            y[0] = min(y[0], 0.0)  # it was <= 0 against the previous DC estimate
        base = g0 - nt
        idx = np.arange(y.size)
        s = np.where(y > h, 1, np.where(y < -h, -1, 0))
        last = np.maximum.accumulate(np.where(s != 0, idx, -1))
        init = -1 if self._armed else 1
        sff = np.where(last >= 0, s[np.maximum(last, 0)], init)
        sprev = np.concatenate(([init], sff[:-1]))
        rising = np.flatnonzero((sff == 1) & (sprev == -1))
        rising = rising[rising >= 1]  # (k = 0 would need an empty tail while armed)
        lastnp = np.maximum.accumulate(np.where(y <= 0, idx, -1))
        if rising.size:
            jb = lastnp[rising - 1]
            ok = jb >= 0
            jb = jb[ok]
            y1 = y[jb]
            y2 = y[jb + 1]
            lin = np.clip(-y1 / (y2 - y1), 0.0, 1.0)
            cross = base + jb + lin
            if c.interpolation == "sine":
                cross = self._refine(base + jb, y1, y2, cross, ext, ext0)
            for ci in cross.tolist():
                self._add_crossing(ci)
        self._armed = bool(sff[-1] == -1) if y.size else self._armed
        if self._armed and lastnp[-1] >= 0:
            tail = y[lastnp[-1] :] + self._dc
            cap = max(2, int(self._pmax))
            self._tail = tail[-cap:]
        else:
            self._tail = np.empty(0)
        self._now = g0 + n
        # the interval is complete: its amplitude sets the next hysteresis, its mean the DC
        if g0 + n >= self._bound(j + 1, self._ns) - 1e-9:
            s0, s1, cnt = acc
            if cnt > 1:
                mean = s0 / cnt
                var = max(0.0, s1 / cnt - mean * mean)
                self._amp = math.sqrt(2.0 * var)
                if self._track_dc:
                    self._dc += self._alpha * (mean - self._dc)

    def _nyquist_factor(self) -> float:
        """Shrink of the hysteresis near Nyquist, where samples can all lie close to zero.

        With a phase step ``d`` per sample (``d < pi``), every half cycle holds a sample of
        magnitude at least ``A sin((pi - d) / 2)``; the hysteresis is kept below it.
        """
        h = self._hist
        if len(h) < 2:
            return 1.0
        per = (h[-1] - h[0]) / (len(h) - 1)
        if per <= 2.0:
            return 0.05
        d = _TWO_PI / per
        return min(1.0, math.sin(0.5 * (math.pi - d)) / math.sin(0.25 * math.pi))

    def _refine(
        self,
        jb: NDArray[np.float64],
        y1: NDArray[np.float64],
        y2: NDArray[np.float64],
        lin: NDArray[np.float64],
        ext: NDArray[np.float64],
        ext0: int,
    ) -> NDArray[np.float64]:
        """Sine-interpolated crossings: the zero of ``A sin`` through (y1, y2) at the local rate.

        The local rate (phase step per sample ``d``) comes from the previous crossings, or,
        below :data:`_LP_PERIOD` samples per cycle, from the samples themselves
        (:meth:`_lp_step`): there the zero's place between two samples is very sensitive to
        ``d`` (near Nyquist, 0.3 % of error in ``d`` moves a 0.2 s reading by 0.01 m/s), and
        crossings placed with a ``d`` measured from crossings feed their own errors back.
        """
        hist = np.fromiter(self._hist, dtype=np.float64, count=len(self._hist))
        nh = hist.size
        xs = np.concatenate((hist, lin))
        i = nh + np.arange(lin.size)
        m = np.minimum(_HIST, i)
        has = m >= 1
        if not has.any():
            return lin
        frac_lin = lin - jb
        frac = frac_lin
        d_lp: NDArray[np.float64] | None = None
        for _ in range(2):
            prev = xs[np.where(has, i - m, i)]
            per = np.where(has, (xs[i] - prev) / np.maximum(m, 1), np.inf)
            ok = has & (per > 1.0) & (per < self._pmax)
            d = _TWO_PI / np.where(ok, per, 1.0)
            fast = ok & (per < _LP_PERIOD)
            if fast.any():
                if d_lp is None:
                    d_lp = self._lp_step(jb, ext, ext0)
                d = np.where(fast & np.isfinite(d_lp), d_lp, d)
            ok &= (d > 0.02) & (d < _MAX_D)
            th = np.arctan2(-y1 * np.sin(d), y2 - y1 * np.cos(d))
            frac = np.where(ok, np.clip(th / d, 0.0, 1.0), frac_lin)
            xs[nh:] = jb + frac
        return jb + frac

    @staticmethod
    def _lp_step(
        jb: NDArray[np.float64], ext: NDArray[np.float64], ext0: int
    ) -> NDArray[np.float64]:
        """Phase step per sample, from the :data:`_LP_WINDOW` samples ending after each crossing.

        A sampled sine obeys ``y[k-1] + y[k+1] = 2 cos(d) y[k]`` exactly, whatever its amplitude
        and phase: ``cos d`` is the least-squares ratio over the window (linear prediction).
        Exact on a clean signal, unbiased by the crossings' own placement; the window ends at
        the sample after the crossing, so the estimate does not depend on how the stream was
        cut into blocks. NaN where fewer than 5 samples of the segment are there.
        """
        end = np.clip(jb.astype(np.int64) + 2 - ext0, 0, ext.size)  # exclusive end in ext
        start = np.maximum(0, end - _LP_WINDOW)
        out = np.full(jb.size, np.nan)
        good = end - start >= 5
        if ext.size < 5 or not good.any():
            return out
        mid = ext[1:-1]
        cp = np.concatenate(([0.0], np.cumsum(mid * (ext[:-2] + ext[2:]))))
        cq = np.concatenate(([0.0], np.cumsum(2.0 * mid * mid)))
        # products of the window's inner samples k = start + 1 .. end - 2 (mid[k - 1])
        a = np.where(good, start, 0)
        b = np.where(good, end - 2, 0)
        num = cp[b] - cp[a]
        den = cq[b] - cq[a]
        ok = good & (den > 0.0)
        cd = np.clip(np.where(ok, num / np.where(ok, den, 1.0), 1.0), -1.0, 1.0)
        out[ok] = np.arccos(cd[ok])
        return out

    def _add_crossing(self, ci: float) -> None:
        self._ncross += 1
        pm = self._pmax
        n = self._ncyc
        if self._last_c is None:
            # first crossing of a segment: after an observed silence the phase was flat
            # until here; otherwise it is unknown before here
            if ci - self._seg_start >= pm:
                self._knot(self._seg_start, n)
            self._knot(ci, n)
        elif ci - self._last_c > pm:
            self._knot(ci, n)  # the propeller had stopped: flat since the last crossing
        else:
            self._ncyc = n = n + 1
            self._knot(ci, n)
        self._last_c = ci
        self._hist.append(ci)

    def _knot(self, x: float, p: float) -> None:
        if self._kx and x <= self._kx[-1]:
            if x < self._kx[-1]:
                return
            self._kp[-1] = p
            return
        self._kx.append(x)
        self._kp.append(float(p))

    def _phase(self, b: float) -> tuple[str, float]:
        """("ok", cycles) | ("wait", nan) | ("unknown", nan) of the phase at index b."""
        kx = self._kx
        if kx and kx[0] <= b <= kx[-1]:
            k = bisect.bisect_right(kx, b) - 1
            if k >= len(kx) - 1:
                return "ok", self._kp[-1]
            x0, x1 = kx[k], kx[k + 1]
            p0, p1 = self._kp[k], self._kp[k + 1]
            return "ok", p0 + (p1 - p0) * (b - x0) / (x1 - x0)
        if kx and b < kx[0]:
            return "unknown", math.nan
        if b < self._seg_start:
            return "unknown", math.nan
        # after the last crossing (or none in this segment): flat once max_period has passed,
        # whenever the next crossing comes
        ref = kx[-1] if kx else self._seg_start
        if self._now - ref > self._pmax and b <= self._now:
            return "ok", float(self._ncyc)
        return "wait", math.nan

    def _emit_speed(self) -> list[WindReading]:
        c = self._cfg
        out: list[WindReading] = []
        while True:
            j = self._js
            b0 = self._bound(j, self._ns)
            b1 = self._bound(j + 1, self._ns)
            if b1 > self._now + 1e-9:
                break
            st1, p1 = self._phase(b1)
            if st1 == "wait":
                break
            st0, p0 = self._phase(b0)
            acc = self._sacc.pop(j, None)
            self._js += 1
            if st0 != "ok" or st1 != "ok" or acc is None or b0 < self._seg_start - 1e-9:
                self._skip_s += 1
                continue
            cycles = max(0.0, p1 - p0)
            dt = (b1 - b0) / self._rate
            f = cycles / dt
            speed = c.mps_per_hz * f + (c.speed_offset_mps if f > 0 else 0.0)
            s0, s1, cnt = acc
            mean = s0 / cnt
            amp = math.sqrt(2.0 * max(0.0, s1 / cnt - mean * mean))
            kv = c.amplitude_v_per_hz
            aliased = amp > c.alias_ratio * kv * f + c.alias_min_excess_v
            stalled = f * c.max_period_s < 1.0
            if aliased:
                self._naliased += 1
                if not self._warned:
                    self._warned = True
                    vmax = nyquist_speed_mps(self._rate, c.mps_per_hz)
                    warnings.warn(
                        f"05103 at {c.height_m:g} m: speed signal aliased (amplitude {amp:.2f} V "
                        f"for {f:.1f} Hz counted: the wind is above {vmax:.1f} m/s, the Nyquist "
                        f"speed at {self._rate:g} Hz): sample the speed channels faster",
                        RuntimeWarning,
                        stacklevel=4,
                    )
            self._nspeed += 1
            out.append(
                WindSpeedReading(
                    height_m=c.height_m,
                    speed_mps=speed,
                    frequency_hz=f,
                    start_index=b0,
                    end_index=b1,
                    cycles=cycles,
                    amplitude_v=amp,
                    amplitude_speed_mps=amp / kv * c.mps_per_hz,
                    aliased=bool(aliased),
                    stalled=bool(stalled),
                )
            )
        # drop knots no longer needed (keep one before the next interval's start)
        b = self._bound(self._js, self._ns)
        k = bisect.bisect_right(self._kx, b) - 1
        if k > 0:
            del self._kx[:k]
            del self._kp[:k]
        return out

    # ----------------------------------------------------------------- direction

    def _feed_direction(self, first: int, v: NDArray[np.float64]) -> list[WindReading]:
        c = self._cfg
        n = v.shape[1]
        # samples before the first interval reported are not needed
        s0 = min(n, max(0, math.ceil(self._bound(self._jd, self._nd) - 1e-9) - first))
        w = v[c.direction_channel, s0:]
        exc = v[c.excitation_channel, s0:] if c.excitation_channel is not None else c.excitation_v
        if w.size:
            with np.errstate(divide="ignore", invalid="ignore"):
                r = w / exc
            r = np.where(np.isfinite(r), r, 0.0)
            dead = r < c.dead_band_ratio
            over = r > 1.01
            raw = c.direction_span_deg * np.minimum(r, 1.0)
            if c.dead_band_policy == "midpoint":
                raw = np.where(dead, self._dead_raw, raw)
            elif c.dead_band_policy == "zero":
                raw = np.where(dead, 0.0, raw)
            keep = (~dead if c.dead_band_policy == "drop" else np.ones(w.size, bool)).astype(float)
            ang = np.deg2rad(raw + self._rot)
            k = first + s0 + np.arange(w.size)
            jd = np.floor((k - self._origin) / self._nd + 1e-9).astype(np.int64)
            j0 = int(jd[0])
            rel = jd - j0
            nb = int(rel[-1]) + 1
            sums = [
                np.bincount(rel, weights=keep * np.cos(ang), minlength=nb),
                np.bincount(rel, weights=keep * np.sin(ang), minlength=nb),
                np.bincount(rel, weights=keep, minlength=nb),
                np.bincount(rel, weights=dead.astype(float), minlength=nb),
                np.bincount(rel, weights=over.astype(float), minlength=nb),
                np.bincount(rel, minlength=nb).astype(float),
            ]
            self._ndead += int(dead.sum())
            self._nover += int(over.sum())
            for i in range(nb):
                acc = self._dacc.setdefault(j0 + i, [0.0] * 6)
                for q in range(6):
                    acc[q] += float(sums[q][i])
        out: list[WindReading] = []
        end = first + n
        while self._bound(self._jd + 1, self._nd) <= end + 1e-9:
            j = self._jd
            self._jd += 1
            a = self._dacc.pop(j, None)
            b0 = self._bound(j, self._nd)
            b1 = self._bound(j + 1, self._nd)
            expected = math.ceil(b1 - 1e-9) - math.ceil(b0 - 1e-9)
            if a is None or a[5] < c.min_direction_fraction * expected or a[2] == 0:
                self._skip_d += 1
                continue
            sc, ss, m, ndead, nover, total = a
            r_bar = min(1.0, math.hypot(sc, ss) / m)  # mean resultant length
            mean = math.degrees(math.atan2(ss, sc)) % 360.0
            sigma = math.degrees(math.sqrt(-2.0 * math.log(r_bar))) if r_bar > 0 else math.inf
            self._ndir += 1
            out.append(
                WindDirectionReading(
                    height_m=c.height_m,
                    direction_deg=mean if mean < 360.0 else 0.0,
                    sigma_deg=sigma,
                    resultant=r_bar,
                    start_index=b0,
                    end_index=b1,
                    n_samples=int(total),
                    dead_band_fraction=ndead / total,
                    dead_band=ndead > 0,
                    over_range=int(nover),
                )
            )
        return out


# --------------------------------------------------------------------------- encoder


@dataclass(frozen=True)
class Impairments:
    """What a real installation adds to the 05103's ideal voltages.

    Attributes
    ----------
    noise_v : float, default 0.0
        White Gaussian noise on every channel, V RMS.
    hum_v : float, default 0.0
        Mains hum on every channel, V peak.
    hum_hz : float, default 60.0
        Mains frequency, Hz.
    speed_offset_v : float, default 0.0
        DC offset of the speed channel (the DAQ's), V.
    lsb_v : float or None, default None
        Quantisation step of the DAQ, V (9.77 mV for the 1208FS's +/-10 V single-ended).
    dead_band : {"zero", "float"}, default "zero"
        The wiper in the dead band: pulled to 0 V (-10 cable), or floating (random in
        [0, excitation]).
    """

    noise_v: float = 0.0
    hum_v: float = 0.0
    hum_hz: float = 60.0
    speed_offset_v: float = 0.0
    lsb_v: float | None = None
    dead_band: Literal["zero", "float"] = "zero"


@dataclass(frozen=True, eq=False)
class Young05103Signals:
    """Voltages of one 05103 and the truth behind them.

    Attributes
    ----------
    rate_hz : float
        Samples per second.
    speed_v, direction_v : ndarray
        The AC speed signal and the wiper, V.
    excitation_v : ndarray
        The potentiometer's excitation, V (constant unless noisy).
    cycles : ndarray
        The propeller signal's phase, cycles (rising zero crossings at integers): the truth
        for the speed (:meth:`interval_speed`).
    speed_mps, direction_deg : ndarray
        The wind per sample (direction FROM, true north).
    """

    rate_hz: float
    speed_v: NDArray[np.float64]
    direction_v: NDArray[np.float64]
    excitation_v: NDArray[np.float64]
    cycles: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    direction_deg: NDArray[np.float64]

    def interval_speed(
        self, start_index: float, end_index: float, mps_per_hz: float = 0.098
    ) -> float:
        """True mean speed over ``[start, end)``: cycles run x m/s per Hz / duration."""
        k = np.arange(self.cycles.size)
        c0, c1 = np.interp([start_index, end_index], k, self.cycles)
        return float((c1 - c0) * mps_per_hz * self.rate_hz / (end_index - start_index))

    def interval_direction(self, start_index: float, end_index: float) -> float:
        """True unit-vector mean direction over the samples in ``[start, end)``, deg."""
        k0 = max(0, math.ceil(start_index - 1e-9))
        k1 = min(self.direction_deg.size, math.ceil(end_index - 1e-9))
        a = np.deg2rad(self.direction_deg[k0:k1])
        return float(np.degrees(np.arctan2(np.sin(a).mean(), np.cos(a).mean())) % 360.0)


def encode_05103(
    speed_mps: ArrayLike,
    direction_deg: ArrayLike,
    rate_hz: float,
    config: Young05103Config,
    *,
    impairments: Impairments | None = None,
    rng: np.random.Generator | None = None,
    phase0_cycles: float = 0.0,
) -> Young05103Signals:
    """The voltages a 05103 gives for a wind series (the inverse of the decoder).

    Parameters
    ----------
    speed_mps : array_like
        Horizontal wind speed per sample, m/s (>= 0).
    direction_deg : array_like or float
        Direction FROM, deg clockwise from true north, per sample.
    rate_hz : float
        Samples per second.
    config : Young05103Config
        Calibration (m/s per Hz, amplitude law), vane offset and declination, excitation.
    impairments : Impairments, optional
        Noise, mains hum, DC offset, quantisation, dead-band behaviour.
    rng : numpy.random.Generator, optional
        For the noise and a floating dead band (required when they are used).
    phase0_cycles : float, default 0.0
        Initial phase of the AC signal, cycles.

    Returns
    -------
    Young05103Signals
        Voltages and truth.

    Notes
    -----
    The AC signal is ``A(f) sin(2 pi phase)``, ``f = (speed - offset) / (m/s per Hz)``, its
    phase the trapezoidal integral of ``f``, ``A(f) = amplitude_v_per_hz x f``. It is sampled,
    not filtered: above the Nyquist rate it aliases as a real DAQ's samples do. The wiper is
    ``excitation x raw / 355`` with ``raw = true - vane_offset - declination`` (mod 360), or the
    dead band's output when ``raw >= 355``.
    """
    c = config
    imp = Impairments() if impairments is None else impairments
    spd = np.asarray(speed_mps, dtype=np.float64)
    if spd.ndim != 1:
        raise ValueError(f"speed_mps must be 1-D, got shape {spd.shape}")
    dirs = np.broadcast_to(np.asarray(direction_deg, dtype=np.float64), spd.shape).copy()
    if np.any(spd < 0) or not np.all(np.isfinite(spd)):
        raise ValueError("speed_mps must be finite and >= 0")
    needs_rng = imp.noise_v > 0 or imp.dead_band == "float"
    if needs_rng and rng is None:
        raise ValueError("rng is required for noise or a floating dead band")
    n = spd.size
    f = np.maximum(0.0, spd - c.speed_offset_mps) / c.mps_per_hz
    cycles = np.empty(n)
    if n:
        cycles[0] = phase0_cycles
        cycles[1:] = phase0_cycles + np.cumsum(0.5 * (f[1:] + f[:-1])) / rate_hz
    speed_v = c.amplitude_v_per_hz * f * np.sin(_TWO_PI * cycles) + imp.speed_offset_v
    raw = (dirs - c.vane_offset_deg - c.declination_deg) % 360.0
    exc = np.full(n, c.excitation_v)
    wiper = exc * raw / c.direction_span_deg
    in_dead = raw >= c.direction_span_deg
    if imp.dead_band == "zero":
        wiper = np.where(in_dead, 0.0, wiper)
    else:
        assert rng is not None
        wiper = np.where(in_dead, rng.uniform(0.0, 1.0, n) * exc, wiper)
    t = np.arange(n) / rate_hz
    chans = [speed_v, wiper]
    if imp.hum_v:
        hum = imp.hum_v * np.sin(_TWO_PI * imp.hum_hz * t)
        chans = [ch + hum for ch in chans]
    if imp.noise_v:
        assert rng is not None
        chans = [ch + rng.normal(0.0, imp.noise_v, n) for ch in chans]
    if imp.lsb_v:
        chans = [np.round(ch / imp.lsb_v) * imp.lsb_v for ch in chans]
    return Young05103Signals(rate_hz, chans[0], chans[1], exc, cycles, spd, dirs % 360.0)


def assemble_block(
    signals: Sequence[Young05103Signals],
    configs: Sequence[Young05103Config],
    n_rows: int | None = None,
) -> NDArray[np.float64]:
    """Put anemometers' voltages on their DAQ rows: a block for the decoders or a capture.

    Parameters
    ----------
    signals : sequence of Young05103Signals
        Same length each.
    configs : sequence of Young05103Config
        Their rows (speed, direction, excitation).
    n_rows : int, optional
        Rows of the block (default: the highest row used + 1); unused rows are 0.

    Returns
    -------
    ndarray, shape (n_rows, n)
    """
    if len(signals) != len(configs) or not signals:
        raise ValueError("one Young05103Signals per Young05103Config, at least one")
    n = signals[0].speed_v.size
    top = max(max(c.rows) for c in configs) + 1
    rows = top if n_rows is None else int(n_rows)
    if rows < top:
        raise ValueError(f"n_rows={rows} but row {top - 1} is used")
    block = np.zeros((rows, n))
    for s, c in zip(signals, configs, strict=True):
        if s.speed_v.size != n:
            raise ValueError("all signals must have the same length")
        block[c.speed_channel] = s.speed_v
        block[c.direction_channel] = s.direction_v
        if c.excitation_channel is not None:
            block[c.excitation_channel] = s.excitation_v
    return block


def gust_series(
    duration_s: float,
    rate_hz: float,
    mean_speed_mps: float,
    mean_direction_deg: float,
    rng: np.random.Generator,
    *,
    gust_mps: float = 1.0,
    gust_period_s: float = 5.0,
    direction_swing_deg: float = 10.0,
    components: int = 6,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A gusty wind: mean plus random-phase sinusoids around a gust period (a simple test wind).

    Parameters
    ----------
    duration_s, rate_hz : float
        Length and sampling.
    mean_speed_mps, mean_direction_deg : float
        Means.
    rng : numpy.random.Generator
        Phases and periods.
    gust_mps : float, default 1.0
        RMS of the speed fluctuation, m/s.
    gust_period_s : float, default 5.0
        Central period of the fluctuations, s (periods spread from half to twice it).
    direction_swing_deg : float, default 10.0
        RMS of the direction fluctuation, deg.
    components : int, default 6
        Sinusoids per series.

    Returns
    -------
    speed_mps, direction_deg : ndarray
        Per sample (speed clipped at 0).
    """
    n = round(duration_s * rate_hz)
    t = np.arange(n) / rate_hz

    def wiggle(rms: float) -> NDArray[np.float64]:
        per = gust_period_s * 2.0 ** rng.uniform(-1, 1, components)
        ph = rng.uniform(0, _TWO_PI, components)
        x = np.sin(_TWO_PI * t[:, None] / per + ph).sum(axis=1)
        return rms * x / math.sqrt(components / 2)

    speed = np.maximum(0.0, mean_speed_mps + wiggle(gust_mps))
    direction = (mean_direction_deg + wiggle(direction_swing_deg)) % 360.0
    return speed, direction

"""Analog DAQ backends behind one small interface, a fake that replays captures, and sample timing.

The DATAS anemometers (AIAA 2005-7390, Section II B: three R.M. Young 05103 at 3, 5 and 10 m)
were sampled as raw voltages at 300 Hz by a Measurement Computing PMD-1208FS. This module holds
what every DAQ backend shares:

- :class:`DaqChannel` and :class:`DaqConfig`: what to scan (channels, input mode, range, rate),
  frozen and checked once.
- :class:`DaqBackend`: the contract, shaped like pyserial's ``Serial`` (open, read, close)::

      daq = open_daq("pmd1208fs", config)       # or make_daq(name).open(config)
      daq.start_scan()
      while running:
          first_index, volts = daq.read_block(timeout=1.0)   # volts: [channels, n]
          ...
      daq.stop()
      daq.close()

  ``first_index`` counts scans (one sample of every channel) from the start of the scan; a
  jump in it means samples were lost (a dropped USB packet, a replay gap). ``volts`` is
  float64, one row per channel of :attr:`DaqConfig.channels`, in that order.
- :class:`FakeDaq`: plays a :class:`VoltageCapture` (arrays or a ``.npz`` written by
  :func:`save_capture`) at a chosen pace, with the same interface, for tests and replays.
- :func:`make_daq` / :func:`open_daq`: a backend by name: ``"fake"``, ``"pmd1208fs"``
  (:mod:`datas.drivers.pmd1208fs`, the original USB-1208FS over libusb), ``"uldaq"``
  (:mod:`datas.drivers.uldaq_backend`, MCC's library: USB-1208FS-Plus and later devices). The
  hardware modules are imported only when asked for, and each says plainly what is missing.

Sample times
------------
A DAQ stamps nothing: sample ``k`` of a scan was taken at ``t_scan + k / rate`` on the DAQ's own
crystal (:func:`sample_time_ns`). Two ways lead to GPST:

1. **Block arrivals** (always available). The newest data of a block reached the host no
   earlier than it was sampled, plus a minimum USB latency: the same model as the GNSS logs in
   :mod:`datas.clock` (``h = H(d) + L + J``, ``J >= 0``), with DAQ time ``d`` in the place of
   GPST. The recorder keeps a second :class:`datas.clock.GpstClock` for the DAQ path
   (e.g. ``GpstClock(ClockConfig(reference_path="daq"))``: its lower-envelope fit then
   estimates the DAQ crystal's offset and drift against the host clock) and feeds it one point
   per block::

       index, arrival_ns = daq.timing_point()          # newest sample, host monotonic ns
       daq_ns, host_ns = clock_observation(index, arrival_ns, daq.rate_hz)
       daq_clock.observe(daq_ns, host_ns)              # "gpst_ns" = DAQ time here

   and stamps a sample (or the centre of a decoded interval) with
   ``gpst_clock.host_to_gpst(daq_to_host_ns(daq_clock, sample_time_ns(k, rate), hint))``.
   Nothing here fits a clock: :func:`clock_observation` and :func:`daq_to_host_ns` only
   translate between sample indices and what :mod:`datas.clock` takes and answers.
2. **PPS** (optional). A receiver's pulse-per-second wired into a spare DAQ channel stamps the
   samples in GPST directly: :class:`PpsEdgeDetector` finds the pulses' edges with sub-sample
   interpolation, and :class:`PpsTimebase` maps sample index to GPST from the edges and the GPST
   of each pulse's second (from the GNSS stream; :func:`nearest_second_ns` rounds a host-clock
   estimate of the edge to it). Both are pure and tested on synthetic signals.

Threads
-------
A backend is used by one reader thread (the recorder's). A hardware backend may run its own
thread underneath (the PMD-1208FS backend reads USB packets into a bounded queue);
:meth:`DaqBackend.stop` joins it. Nothing in this module starts a thread.
"""

from __future__ import annotations

import abc
import importlib
import math
import os
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from datas.errors import ConfigError, DeviceError

__all__ = [
    "BACKENDS",
    "DaqBackend",
    "DaqChannel",
    "DaqConfig",
    "DaqStats",
    "EndOfCaptureError",
    "FakeDaq",
    "PpsConfig",
    "PpsEdgeDetector",
    "PpsTimebase",
    "VoltageCapture",
    "clock_observation",
    "daq_backend_names",
    "daq_to_host_ns",
    "load_capture",
    "make_daq",
    "nearest_second_ns",
    "open_daq",
    "sample_time_ns",
    "save_capture",
    "voltage_block_payload",
]

_NS_PER_S = 10**9

#: Backend name -> "module:class", imported on demand by :func:`make_daq`.
BACKENDS: Mapping[str, str] = {
    "fake": "datas.drivers.daq:FakeDaq",
    "pmd1208fs": "datas.drivers.pmd1208fs:Pmd1208fsDaq",
    "uldaq": "datas.drivers.uldaq_backend:UldaqDaq",
}

InputMode = Literal["single_ended", "differential"]
_MODES = ("single_ended", "differential")


def _finite(name: str, value: object, *, positive: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (positive and value <= 0):
        need = "a finite number > 0" if positive else "a finite number"
        raise ConfigError(f"{name} must be {need}, got {value!r}")
    return float(value)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class DaqChannel:
    """One analog input in the scan.

    Attributes
    ----------
    name : str
        Name of the signal, written into ``datas.VoltageBlock.channels`` (e.g. ``"ws_3m"``).
    channel : int
        Hardware channel number (0-7 single-ended, 0-3 differential on a USB-1208FS).
    range_v : float, default 10.0
        Input range, +/- V (the backend picks the matching gain; it refuses a range the device
        lacks).
    mode : {"single_ended", "differential"}, default "single_ended"
        Input mode.
    scale, offset_v : float, default 1.0, 0.0
        A user calibration applied by the hardware backends: ``v = scale * v_device +
        offset_v`` (the USB-1208FS backend otherwise converts with the nominal range).
    """

    name: str
    channel: int
    range_v: float = 10.0
    mode: InputMode = "single_ended"
    scale: float = 1.0
    offset_v: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"DaqChannel.name must be a non-empty string, got {self.name!r}")
        ch = self.channel
        if not isinstance(ch, int) or isinstance(ch, bool) or ch < 0:
            raise ConfigError(
                f"DaqChannel {self.name!r}: channel must be an integer >= 0, got {ch!r}"
            )
        _finite(f"DaqChannel {self.name!r}: range_v", self.range_v, positive=True)
        if self.mode not in _MODES:
            raise ConfigError(
                f"DaqChannel {self.name!r}: mode must be one of {_MODES}, got {self.mode!r}"
            )
        _finite(f"DaqChannel {self.name!r}: scale", self.scale)
        _finite(f"DaqChannel {self.name!r}: offset_v", self.offset_v)


@dataclass(frozen=True)
class DaqConfig:
    """What a DAQ scans: the channels, in block-row order, and the per-channel rate.

    Attributes
    ----------
    channels : tuple of DaqChannel
        The scan list; row ``i`` of every block is ``channels[i]``. Names must be unique.
    rate_hz : float, default 300.0
        Samples per second per channel (the paper's 300 Hz). The device may only approximate
        it: :attr:`DaqBackend.rate_hz` is the rate actually set.
    block_samples : int, optional
        Scans a :meth:`DaqBackend.read_block` waits for; default ``rate_hz / 10`` (0.1 s).
    queue_blocks : int, default 1024
        Bound of a backend's internal queue (packets or blocks); when full, new data are
        dropped and counted, and the next block's index jumps.
    device : str, optional
        Which device: a serial number or unique id (backend-specific); the first found if None.
    """

    channels: tuple[DaqChannel, ...]
    rate_hz: float = 300.0
    block_samples: int | None = None
    queue_blocks: int = 1024
    device: str | None = None

    def __post_init__(self) -> None:
        chans = tuple(self.channels)
        if not chans or not all(isinstance(c, DaqChannel) for c in chans):
            raise ConfigError(
                "DaqConfig.channels must be a non-empty sequence of DaqChannel, "
                f"got {self.channels!r}"
            )
        names = [c.name for c in chans]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"DaqConfig.channels: duplicate names {dup}")
        object.__setattr__(self, "channels", chans)
        _finite("DaqConfig.rate_hz", self.rate_hz, positive=True)
        if self.block_samples is not None:
            b = self.block_samples
            if not isinstance(b, int) or isinstance(b, bool) or b < 1:
                raise ConfigError(f"DaqConfig.block_samples must be an integer >= 1, got {b!r}")
        q = self.queue_blocks
        if not isinstance(q, int) or isinstance(q, bool) or q < 1:
            raise ConfigError(f"DaqConfig.queue_blocks must be an integer >= 1, got {q!r}")

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names, in row order."""
        return tuple(c.name for c in self.channels)

    @property
    def block_len(self) -> int:
        """Scans per block: :attr:`block_samples`, or ``rate_hz / 10`` rounded (at least 1)."""
        if self.block_samples is not None:
            return self.block_samples
        return max(1, round(self.rate_hz / 10))

    def index(self, name: str) -> int:
        """Row of the channel called `name`.

        Raises
        ------
        ConfigError
            No such channel.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise ConfigError(f"DaqConfig: no channel named {name!r} (have {self.names})") from None


@dataclass(frozen=True, slots=True)
class DaqStats:
    """Counters of a backend since it was opened.

    Attributes
    ----------
    blocks : int
        Non-empty blocks returned.
    samples : int
        Scans returned (one sample of every channel each).
    dropped : int
        Scans lost: the sum of the jumps in ``first_index`` between blocks.
    overruns : int
        Times the backend's queue or the device's buffer overflowed (data lost there are in
        `dropped` once the next block arrives).
    """

    blocks: int = 0
    samples: int = 0
    dropped: int = 0
    overruns: int = 0


class EndOfCaptureError(DeviceError):
    """A replayed capture has no more samples (:class:`FakeDaq` without ``loop``)."""


# --------------------------------------------------------------------------- the contract


class DaqBackend(abc.ABC):
    """A DAQ that scans a list of analog channels continuously.

    Subclasses implement ``_open``, ``_start``, ``_read``, ``_stop`` and ``_close``; the public
    methods check the life cycle (open -> start_scan -> read_block ... -> stop -> close) and keep
    the counters. A backend is a context manager (``close`` on exit).

    Attributes
    ----------
    name : str
        Backend name, as given to :func:`make_daq`.
    """

    name: ClassVar[str] = ""

    def __init__(self) -> None:
        self._config: DaqConfig | None = None
        self._rate_hz: float | None = None
        self._running = False
        self._next_index: int | None = None
        self._blocks = 0
        self._samples = 0
        self._dropped = 0
        self._overruns = 0
        self._timing: tuple[float, int] | None = None

    # ----------------------------------------------------------------- hooks

    @abc.abstractmethod
    def _open(self, config: DaqConfig) -> float:
        """Open and configure the device; return the rate actually set, Hz."""

    @abc.abstractmethod
    def _start(self) -> None:
        """Start the continuous scan."""

    @abc.abstractmethod
    def _read(
        self, timeout: float | None
    ) -> tuple[int, NDArray[np.float64], tuple[float, int] | None]:
        """Return ``(first_index, volts[channels, n], timing)``.

        ``timing`` is ``(index, arrival_ns)`` of the newest conversion returned (see
        :meth:`timing_point`), or None.
        """

    @abc.abstractmethod
    def _stop(self) -> None:
        """Stop the scan (idempotent)."""

    @abc.abstractmethod
    def _close(self) -> None:
        """Release the device (idempotent)."""

    # ----------------------------------------------------------------- life cycle

    @property
    def is_open(self) -> bool:
        """Whether :meth:`open` succeeded and :meth:`close` was not called."""
        return self._config is not None

    @property
    def is_running(self) -> bool:
        """Whether a scan is running."""
        return self._running

    @property
    def config(self) -> DaqConfig:
        """The configuration given to :meth:`open`."""
        if self._config is None:
            raise DeviceError(f"{self.name} DAQ is not open")
        return self._config

    @property
    def rate_hz(self) -> float:
        """Scans per second actually set on the device (close to :attr:`DaqConfig.rate_hz`)."""
        if self._rate_hz is None:
            raise DeviceError(f"{self.name} DAQ is not open")
        return self._rate_hz

    @property
    def stats(self) -> DaqStats:
        """Counters since :meth:`open`."""
        return DaqStats(self._blocks, self._samples, self._dropped, self._overruns)

    def channel_offsets(self) -> tuple[float, ...]:
        """When each row is sampled within a scan, in scan periods after the first row.

        A multiplexed DAQ converts the channels of a scan one after the other: row ``j`` of
        scan ``k`` is taken at ``(k + channel_offsets()[j]) / rate_hz``. Zeros unless the
        backend knows better (the USB-1208FS: ``j / channels``, its pacer timing each
        conversion). Pass the PPS row's value as :attr:`PpsConfig.channel_offset`.
        """
        return (0.0,) * len(self.config.channels)

    def timing_point(self) -> tuple[float, int] | None:
        """The newest sample returned and when it reached the host.

        Returns
        -------
        tuple of (float, int) or None
            ``(index, arrival_ns)``: the scan index (fractional when the device's packet ended
            inside a scan) of the newest conversion in the data returned so far, and the host
            monotonic ns at which it arrived; None before the first block, or when the backend
            cannot tell. Feed it to :func:`clock_observation`.
        """
        return self._timing

    def open(self, config: DaqConfig) -> DaqBackend:
        """Open the device and configure the scan.

        Parameters
        ----------
        config : DaqConfig
            Channels, ranges and rate.

        Returns
        -------
        DaqBackend
            self, so that ``daq = make_daq(name).open(config)`` works.

        Raises
        ------
        ConfigError
            The configuration does not suit the device (a range or channel it lacks).
        DeviceError
            The device, or the library the backend needs, is missing.
        """
        if not isinstance(config, DaqConfig):
            raise ConfigError(f"config must be a DaqConfig, got {type(config).__name__}")
        if self._config is not None:
            raise DeviceError(f"{self.name} DAQ is already open")
        rate = self._open(config)
        self._config = config
        self._rate_hz = float(rate)
        self._next_index = None
        self._blocks = self._samples = self._dropped = self._overruns = 0
        self._timing = None
        return self

    def start_scan(self) -> None:
        """Start the continuous scan; sample indices restart at 0."""
        if self._config is None:
            raise DeviceError(f"{self.name} DAQ is not open")
        if self._running:
            raise DeviceError(f"{self.name} DAQ scan already running")
        self._next_index = None
        self._start()
        self._running = True

    def read_block(self, timeout: float | None = 1.0) -> tuple[int, NDArray[np.float64]]:
        """The next block of samples.

        Waits until :attr:`DaqConfig.block_len` scans are available or `timeout` passes.

        Parameters
        ----------
        timeout : float or None, default 1.0
            Longest wait, s; None waits for a full block.

        Returns
        -------
        first_index : int
            Scan index of the block's first column (0 at the start of the scan). A jump from
            the previous block's end means lost samples (counted in :attr:`stats`).
        volts : ndarray of float64, shape (channels, n)
            Volts, rows in :attr:`DaqConfig.channels` order; ``n`` may be 0 on timeout (then
            ``first_index`` is the next expected index).

        Raises
        ------
        DeviceError
            The scan is not running, or the device failed (:class:`EndOfCaptureError` at the end
            of a replay).
        """
        if not self._running:
            raise DeviceError(f"{self.name} DAQ scan is not running")
        first, volts, timing = self._read(timeout)
        n = volts.shape[1]
        if n:
            if self._next_index is not None and first > self._next_index:
                self._dropped += first - self._next_index
            self._next_index = first + n
            self._blocks += 1
            self._samples += n
            if timing is not None:
                self._timing = (float(timing[0]), int(timing[1]))
        elif self._next_index is not None:
            first = self._next_index
        return first, volts

    def stop(self) -> None:
        """Stop the scan (and join any thread of the backend). Idempotent."""
        if self._running:
            self._running = False
            self._stop()

    def close(self) -> None:
        """Stop and release the device. Idempotent."""
        self.stop()
        if self._config is not None:
            try:
                self._close()
            finally:
                self._config = None

    def __enter__(self) -> DaqBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _count_overrun(self, n: int = 1) -> None:
        self._overruns += n


# --------------------------------------------------------------------------- factory


def daq_backend_names() -> tuple[str, ...]:
    """Names accepted by :func:`make_daq`."""
    return tuple(BACKENDS)


def make_daq(name: str, **kwargs: Any) -> DaqBackend:
    """A DAQ backend by name, not yet open.

    Parameters
    ----------
    name : {"fake", "pmd1208fs", "uldaq"}
        Backend name.
    **kwargs
        Passed to the backend's constructor (e.g. ``capture=``, ``pace=`` for the fake).

    Returns
    -------
    DaqBackend

    Raises
    ------
    ConfigError
        Unknown name.
    """
    target = BACKENDS.get(name)
    if target is None:
        raise ConfigError(f"unknown DAQ backend {name!r}; choose one of {', '.join(BACKENDS)}")
    module, cls = target.split(":")
    backend = getattr(importlib.import_module(module), cls)(**kwargs)
    return backend


def open_daq(name: str, config: DaqConfig, **kwargs: Any) -> DaqBackend:
    """``make_daq(name, **kwargs).open(config)``."""
    return make_daq(name, **kwargs).open(config)


# --------------------------------------------------------------------------- captures


@dataclass(frozen=True, eq=False)
class VoltageCapture:
    """Recorded (or synthesised) DAQ voltages.

    Attributes
    ----------
    rate_hz : float
        Scans per second.
    channels : tuple of str
        Channel names, one per row.
    volts : ndarray of float64, shape (channels, n)
        The samples (stored read-only).
    first_index : int, default 0
        Scan index of the first column.
    """

    rate_hz: float
    channels: tuple[str, ...]
    volts: NDArray[np.float64]
    first_index: int = 0

    def __post_init__(self) -> None:
        _finite("VoltageCapture.rate_hz", self.rate_hz, positive=True)
        v = np.array(self.volts, dtype=np.float64)
        if v.ndim != 2:
            raise ConfigError(
                f"VoltageCapture.volts must be 2-D (channels, n), got shape {v.shape}"
            )
        names = tuple(str(c) for c in self.channels)
        if len(names) != v.shape[0]:
            raise ConfigError(
                f"VoltageCapture: {len(names)} channel names for {v.shape[0]} rows of volts"
            )
        v.setflags(write=False)
        object.__setattr__(self, "volts", v)
        object.__setattr__(self, "channels", names)
        object.__setattr__(self, "first_index", int(self.first_index))

    @property
    def n(self) -> int:
        """Scans in the capture."""
        return int(self.volts.shape[1])


def save_capture(path: str | os.PathLike[str], capture: VoltageCapture) -> Path:
    """Write a capture as ``.npz`` (keys ``volts``, ``rate_hz``, ``channels``, ``first_index``).

    Returns
    -------
    Path
        The file written (numpy adds ``.npz`` if missing).
    """
    p = Path(path)
    if p.suffix != ".npz":
        p = p.with_name(p.name + ".npz")
    np.savez_compressed(
        p,
        volts=capture.volts,
        rate_hz=np.float64(capture.rate_hz),
        channels=np.array(capture.channels, dtype=str),
        first_index=np.int64(capture.first_index),
    )
    return p


def load_capture(path: str | os.PathLike[str]) -> VoltageCapture:
    """Read a capture written by :func:`save_capture`.

    Raises
    ------
    ConfigError
        Missing file, or not a capture (names the missing key).
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in ("volts", "rate_hz") if k not in z.files]
            if missing:
                raise ConfigError(f"{p}: not a voltage capture (no {', '.join(missing)})")
            volts = z["volts"]
            rate = float(z["rate_hz"])
            names = (
                tuple(str(s) for s in z["channels"])
                if "channels" in z.files
                else tuple(f"ch{i}" for i in range(volts.shape[0]))
            )
            first = int(z["first_index"]) if "first_index" in z.files else 0
    except OSError as e:
        raise ConfigError(f"{p}: cannot read voltage capture ({e})") from None
    except ValueError as e:
        raise ConfigError(f"{p}: not a voltage capture ({e})") from None
    return VoltageCapture(rate, names, volts, first)


def voltage_block_payload(
    rate_hz: float, channels: Sequence[str], volts: ArrayLike
) -> dict[str, Any]:
    """The fields of a ``datas.VoltageBlock`` message beyond ``gps_week`` and ``tow_s``.

    Parameters
    ----------
    rate_hz : float
        Scans per second.
    channels : sequence of str
        Names, one per row.
    volts : array_like, shape (channels, n)
        The block; the message is stamped with the GPST of its first sample.

    Returns
    -------
    dict
        ``{"rate_hz": ..., "channels": [...], "volts": [[...], ...]}``.
    """
    v = np.asarray(volts, dtype=np.float64)
    if v.ndim != 2 or v.shape[0] != len(channels):
        raise ValueError(f"volts must have shape ({len(channels)}, n), got {v.shape}")
    return {"rate_hz": float(rate_hz), "channels": list(channels), "volts": v.tolist()}


# --------------------------------------------------------------------------- the fake


class FakeDaq(DaqBackend):
    """Plays a voltage capture with the :class:`DaqBackend` interface.

    Parameters
    ----------
    capture : VoltageCapture, ndarray, path, or None
        What to play: a capture, an array ``[channels, n]`` (then `rate_hz` is the config's),
        a ``.npz`` from :func:`save_capture`, or None for endless zeros.
    pace : float or None, default None
        Speed of play: 1.0 delivers each block when a real DAQ would (real time), 10.0 ten
        times faster; None or 0 as fast as asked.
    loop : bool, default False
        Start again at the end (indices keep counting); otherwise :meth:`read_block` raises
        :class:`EndOfCaptureError` once all is played.
    gaps : sequence of (int, int), default ()
        ``(scan index, count)`` ranges to leave out, as if the device had lost them: the next
        block's index jumps over them.

    Notes
    -----
    Blocks carry the capture's own indices (from its ``first_index``), so a replayed excerpt
    keeps the indices it was recorded with; with ``loop`` they keep increasing.
    monotonic_ns, sleep : callables, optional
        The clock and sleep used for pacing (``time.monotonic_ns``, ``time.sleep``).

    Notes
    -----
    :meth:`open` checks the capture against the config: same number of channels, same names
    (when the capture has names other than ``ch0``...), same rate (to 1 ppm).
    """

    name: ClassVar[str] = "fake"

    def __init__(
        self,
        capture: VoltageCapture | NDArray[np.float64] | str | os.PathLike[str] | None = None,
        *,
        pace: float | None = None,
        loop: bool = False,
        gaps: Sequence[tuple[int, int]] = (),
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        super().__init__()
        if isinstance(capture, str | os.PathLike):
            capture = load_capture(capture)
        self._source = capture
        if pace is not None:
            _finite("FakeDaq pace", pace)
            if pace < 0:
                raise ConfigError(f"FakeDaq pace must be >= 0, got {pace}")
        self._pace = pace or None
        self._loop = bool(loop)
        self._gaps = tuple(sorted((int(a), int(n)) for a, n in gaps))
        if any(n <= 0 or a < 0 for a, n in self._gaps):
            raise ConfigError(f"FakeDaq gaps must be (index >= 0, count > 0) pairs, got {gaps!r}")
        self._now = monotonic_ns
        self._sleep = sleep
        self._volts: NDArray[np.float64] | None = None
        self._base = 0  # the capture's first_index
        self._pos = 0  # next column of the capture to play
        self._t0 = 0

    def _open(self, config: DaqConfig) -> float:
        src = self._source
        nch = len(config.channels)
        if src is None:
            self._volts = None
            return config.rate_hz
        if isinstance(src, VoltageCapture):
            cap = src
        else:
            arr = np.asarray(src, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[0] != nch:
                raise ConfigError(
                    f"FakeDaq: capture array must have shape ({nch}, n) for the config's "
                    f"{nch} channels, got {arr.shape}"
                )
            cap = VoltageCapture(config.rate_hz, config.names, arr)
        if cap.volts.shape[0] != nch:
            raise ConfigError(
                f"FakeDaq: capture has {cap.volts.shape[0]} channels, config has {nch}"
            )
        generic = all(c == f"ch{i}" for i, c in enumerate(cap.channels))
        if not generic and cap.channels != config.names:
            raise ConfigError(
                f"FakeDaq: capture channels {cap.channels} differ from config {config.names}"
            )
        if abs(cap.rate_hz - config.rate_hz) > 1e-6 * config.rate_hz:
            raise ConfigError(
                f"FakeDaq: capture rate {cap.rate_hz} Hz differs from config rate "
                f"{config.rate_hz} Hz"
            )
        if cap.n == 0:
            raise ConfigError("FakeDaq: the capture is empty")
        self._volts = np.asarray(cap.volts)
        self._base = cap.first_index
        return cap.rate_hz

    def _start(self) -> None:
        self._pos = 0
        self._t0 = self._now()

    def _due_ns(self, end_index: int) -> int:
        assert self._pace is not None and self._rate_hz is not None
        return self._t0 + round(end_index / (self._rate_hz * self._pace) * _NS_PER_S)

    def _read(
        self, timeout: float | None
    ) -> tuple[int, NDArray[np.float64], tuple[float, int] | None]:
        cfg = self.config
        nch = len(cfg.channels)
        gaps = [(a - self._base, n) for a, n in self._gaps]  # in capture columns
        for a, n in gaps:  # skip a gap that starts here
            if a <= self._pos < a + n:
                self._pos = a + n
        n_total = None if self._volts is None else self._volts.shape[1]
        if n_total is not None and not self._loop and self._pos >= n_total:
            raise EndOfCaptureError(f"fake DAQ: end of capture ({n_total} scans played)")
        want = cfg.block_len
        end = self._pos + want
        for a, _n in gaps:  # stop a block where a gap begins
            if self._pos < a < end:
                end = a
        if n_total is not None and not self._loop:
            end = min(end, n_total)
        if self._pace is not None:
            due = self._due_ns(end)
            now = self._now()
            if due > now:
                wait = (due - now) / _NS_PER_S
                if timeout is not None and wait > timeout:
                    self._sleep(timeout)
                    return self._base + self._pos, np.empty((nch, 0)), None
                self._sleep(wait)
            arrival = due  # when a real DAQ would have delivered it
        else:
            arrival = self._now()
        first = self._pos
        if self._volts is None:
            volts = np.zeros((nch, end - first))
        elif self._loop:
            idx = np.arange(first, end) % n_total  # type: ignore[operator]
            volts = self._volts[:, idx]
        else:
            volts = self._volts[:, first:end].copy()
        self._pos = end
        b = self._base
        return b + first, volts, (float(b + end - 1), int(arrival))

    def _stop(self) -> None:
        pass

    def _close(self) -> None:
        self._volts = None


# --------------------------------------------------------------------------- sample timing


def sample_time_ns(index: float, rate_hz: float) -> int:
    """DAQ time of a sample since the scan started, on the DAQ's nominal rate.

    Parameters
    ----------
    index : float
        Scan index (fractional for a time between samples, e.g. an interval's centre).
    rate_hz : float
        Scans per second (:attr:`DaqBackend.rate_hz`).

    Returns
    -------
    int
        ``round(index / rate_hz * 1e9)``, ns.
    """
    return round(index / rate_hz * _NS_PER_S)


def clock_observation(index: float, arrival_ns: int, rate_hz: float) -> tuple[int, int]:
    """A block arrival as a point for :meth:`datas.clock.GpstClock.observe` of the DAQ path.

    Parameters
    ----------
    index : float
        Scan index of the newest conversion that arrived (:meth:`DaqBackend.timing_point`).
    arrival_ns : int
        Host monotonic ns at which it arrived.
    rate_hz : float
        Scans per second.

    Returns
    -------
    tuple of int
        ``(daq_ns, arrival_ns)``: pass as ``daq_clock.observe(daq_ns, arrival_ns)`` (DAQ time
        in the place of GPST). The sample was taken no later than it arrived, so the clock's
        lower envelope is the DAQ-to-host offset plus the USB path's minimum latency, and its
        slope the DAQ crystal's drift against the host's.
    """
    return sample_time_ns(index, rate_hz), int(arrival_ns)


class _Estimator(Protocol):
    def estimate(self, host_ns: int) -> Any: ...


def daq_to_host_ns(daq_clock: _Estimator, daq_ns: int, host_hint_ns: int) -> int:
    """Invert the DAQ clock: the host monotonic ns at which DAQ time `daq_ns` was sampled.

    Parameters
    ----------
    daq_clock : datas.clock.GpstClock
        The clock fed with :func:`clock_observation` points (its ``estimate(h).gpst_ns`` is the
        DAQ time at host time ``h``).
    daq_ns : int
        DAQ time, ns (:func:`sample_time_ns`).
    host_hint_ns : int
        A host time near the answer (e.g. the block's arrival).

    Returns
    -------
    int
        Host monotonic ns; stamp it with the GPST clock (``host_to_gpst``). Late by the USB
        path's minimum latency (not observable from arrivals alone) unless the DAQ clock's
        ``ClockConfig.reference_min_latency_ms`` is set to it (a PPS measures it).

    Raises
    ------
    DeviceError
        The DAQ clock has no estimate yet.

    Notes
    -----
    The DAQ-to-host map is a line of slope ``1 + drift``; three fixed-point steps
    ``h <- h + (daq_ns - d(h))`` reach it to well below a nanosecond.
    """
    h = int(host_hint_ns)
    for _ in range(3):
        est = daq_clock.estimate(h)
        if est is None:
            raise DeviceError("DAQ clock has no estimate yet (no block arrival observed)")
        step = int(daq_ns) - int(est.gpst_ns)
        h += step
        if step == 0:
            break
    return h


# --------------------------------------------------------------------------- PPS


@dataclass(frozen=True)
class PpsConfig:
    """A receiver's PPS wired into a DAQ channel.

    Attributes
    ----------
    channel : int
        Row of the PPS signal in the blocks.
    threshold_v : float, default 1.5
        Level whose crossing is the edge (TTL: 1.5 V).
    hysteresis_v : float, default 0.5
        The signal must go below ``threshold - hysteresis`` to arm and above ``threshold +
        hysteresis`` to trigger.
    polarity : {"rising", "falling"}, default "rising"
        The edge that marks the second (NovAtel receivers can be set either way).
    edge_model : {"linear", "step"}, default "linear"
        "linear": interpolate the threshold crossing between the samples around it (for an
        edge slowed, e.g. by an RC, over a few samples). "step": the edge is sharp, so it lies
        anywhere between the last sample before it and the first after: take the midpoint
        (unbiased; :class:`PpsTimebase` averages the +/- half-sample error over many pulses).
    edge_delay_s : float, default 0.0
        Known delay from the true pulse to the detected crossing (RC shaping, receiver
        offset), s; subtracted.
    channel_offset : float, default 0.0
        When the PPS row is sampled within a scan, in scan periods
        (:meth:`DaqBackend.channel_offsets`); added, so that edges are on the scan's grid.
    min_interval_s : float, default 0.5
        An edge sooner than this after the previous one is a glitch and ignored.

    Notes
    -----
    The pulse must last at least two sample periods to be seen at all (6.7 ms at 300 Hz);
    a receiver's default 1 ms pulse is too short: lengthen it in the receiver or stretch it.
    """

    channel: int
    threshold_v: float = 1.5
    hysteresis_v: float = 0.5
    polarity: Literal["rising", "falling"] = "rising"
    edge_model: Literal["linear", "step"] = "linear"
    edge_delay_s: float = 0.0
    channel_offset: float = 0.0
    min_interval_s: float = 0.5

    def __post_init__(self) -> None:
        c = self.channel
        if not isinstance(c, int) or isinstance(c, bool) or c < 0:
            raise ConfigError(f"PpsConfig.channel must be an integer >= 0, got {c!r}")
        _finite("PpsConfig.threshold_v", self.threshold_v)
        h = _finite("PpsConfig.hysteresis_v", self.hysteresis_v)
        if h < 0:
            raise ConfigError(f"PpsConfig.hysteresis_v must be >= 0, got {h}")
        if self.polarity not in ("rising", "falling"):
            raise ConfigError(
                f"PpsConfig.polarity must be 'rising' or 'falling', got {self.polarity!r}"
            )
        if self.edge_model not in ("linear", "step"):
            raise ConfigError(
                f"PpsConfig.edge_model must be 'linear' or 'step', got {self.edge_model!r}"
            )
        _finite("PpsConfig.edge_delay_s", self.edge_delay_s)
        _finite("PpsConfig.channel_offset", self.channel_offset)
        m = _finite("PpsConfig.min_interval_s", self.min_interval_s)
        if m < 0:
            raise ConfigError(f"PpsConfig.min_interval_s must be >= 0, got {m}")


class PpsEdgeDetector:
    """Finds PPS edges in a DAQ channel, with sub-sample interpolation; pure and streaming.

    Parameters
    ----------
    config : PpsConfig
        Channel, levels, polarity.
    rate_hz : float
        Scans per second.

    Examples
    --------
    >>> det = PpsEdgeDetector(PpsConfig(channel=0), rate_hz=100.0)
    >>> x = np.zeros((1, 300)); x[0, 150:160] = 5.0; x[0, 250:260] = 5.0
    >>> det.feed(0, x[:, :200]) + det.feed(200, x[:, 200:])  # sharp edges, linear model
    [149.3, 249.3]
    """

    def __init__(self, config: PpsConfig, rate_hz: float) -> None:
        if not isinstance(config, PpsConfig):
            raise ConfigError(f"config must be a PpsConfig, got {type(config).__name__}")
        self._cfg = config
        self._rate = _finite("rate_hz", rate_hz, positive=True)
        self._sign = 1.0 if config.polarity == "rising" else -1.0
        self._armed = False
        # While armed: the samples from the last one below threshold to the block's end, so an
        # edge straddling two blocks is interpolated across them.
        self._tail = np.empty(0)
        self._last_edge: float | None = None
        self._next: int | None = None
        self.glitches = 0
        self.gaps = 0

    def feed(self, first_index: int, volts: ArrayLike) -> list[float]:
        """Edges in a block.

        Parameters
        ----------
        first_index : int
            Scan index of the block's first column.
        volts : array_like, shape (channels, n) or (n,)
            The block (all channels, or the PPS channel alone).

        Returns
        -------
        list of float
            Fractional scan indices of the edges found (delay removed), in order.
        """
        v = np.asarray(volts, dtype=np.float64)
        x = v[self._cfg.channel] if v.ndim == 2 else v
        first_index = int(first_index)
        if self._next is not None and first_index != self._next:
            if first_index < self._next:
                raise ValueError(f"block starts at {first_index}, before the expected {self._next}")
            self.gaps += 1
            self._tail = np.empty(0)
            self._armed = False
        self._next = first_index + x.size
        cfg = self._cfg
        thr = self._sign * cfg.threshold_v
        lo = thr - cfg.hysteresis_v
        hi = thr + cfg.hysteresis_v
        nt = self._tail.size
        y = np.concatenate((self._tail, self._sign * x))
        base = first_index - nt
        out: list[float] = []
        below = np.flatnonzero(y < thr)
        for k in np.flatnonzero((y > hi) | (y < lo)):
            if k < nt:
                continue
            if y[k] < lo:
                self._armed = True
                continue
            if not self._armed:
                continue
            self._armed = False
            j = int(below[np.searchsorted(below, k) - 1])  # exists: the arming sample is below
            y0, y1 = y[j], y[j + 1]
            frac = 0.5 if cfg.edge_model == "step" or y1 == y0 else (thr - y0) / (y1 - y0)
            edge = base + j + frac + cfg.channel_offset - cfg.edge_delay_s * self._rate
            if (
                self._last_edge is not None
                and edge - self._last_edge < cfg.min_interval_s * self._rate
            ):
                self.glitches += 1
                continue
            self._last_edge = float(edge)
            out.append(float(edge))
        if self._armed and below.size:
            tail = y[int(below[-1]) :]
            self._tail = tail[-max(2, int(self._rate)) :]
        else:
            self._tail = np.empty(0)
        return out


def nearest_second_ns(approx_gpst_ns: int, tolerance_s: float = 0.3) -> int | None:
    """The whole GPST second nearest to an estimate of a PPS edge's time.

    Parameters
    ----------
    approx_gpst_ns : int
        The edge's GPST from the host clock (e.g. via block arrivals), ns.
    tolerance_s : float, default 0.3
        Largest distance from a whole second accepted, s.

    Returns
    -------
    int or None
        GPST ns of that second, or None when the estimate is farther than `tolerance_s` from
        every whole second (the edge cannot be attributed safely).
    """
    s = round(approx_gpst_ns / _NS_PER_S)
    g = s * _NS_PER_S
    return g if abs(approx_gpst_ns - g) <= tolerance_s * _NS_PER_S else None


class PpsTimebase:
    """Sample index -> GPST from PPS edges; pure.

    Each accepted pulse pairs an edge (fractional scan index) with the GPST of its second. The
    map is the least-squares line ``index = a + b * (gpst - g_ref)`` through the last
    `window` pulses (``b`` is the DAQ's true rate in scans per GPST second); with one pulse, the
    nominal rate is used.

    Parameters
    ----------
    rate_hz : float
        Nominal scans per second.
    window : int, default 64
        Pulses in the fit.
    max_residual_samples : float, default 2.0
        A pulse farther than this from the current fit is rejected (a glitch, or a second
        attributed wrongly); after `reset_after` rejections in a row the fit restarts from
        them (the scan restarted).
    reset_after : int, default 3
        See `max_residual_samples`.

    Attributes
    ----------
    rejected : int
        Pulses rejected.
    resets : int
        Restarts of the fit.
    """

    def __init__(
        self,
        rate_hz: float,
        *,
        window: int = 64,
        max_residual_samples: float = 2.0,
        reset_after: int = 3,
    ) -> None:
        self._rate = _finite("rate_hz", rate_hz, positive=True)
        if not isinstance(window, int) or window < 2:
            raise ConfigError(f"PpsTimebase window must be an integer >= 2, got {window!r}")
        self._window = window
        self._maxres = _finite("max_residual_samples", max_residual_samples, positive=True)
        self._reset_after = int(reset_after)
        self._pulses: deque[tuple[float, int]] = deque(maxlen=window)
        self._pending: list[tuple[float, int]] = []
        self._fit: tuple[int, float, float] | None = None  # (g_ref ns, a, b)
        self.rejected = 0
        self.resets = 0

    @property
    def pulses(self) -> int:
        """Pulses in the fit."""
        return len(self._pulses)

    @property
    def rate_hz(self) -> float:
        """Scans per GPST second: measured with two pulses or more, else nominal."""
        return self._rate if self._fit is None else self._fit[2]

    def _refit(self) -> None:
        pts = list(self._pulses)
        g_ref = pts[-1][1]
        if len(pts) == 1:
            self._fit = (g_ref, pts[0][0], self._rate)
            return
        t = np.array([(g - g_ref) / _NS_PER_S for _, g in pts])
        e = np.array([i for i, _ in pts])
        b, a = np.polyfit(t, e, 1)
        self._fit = (g_ref, float(a), float(b))

    def residual_samples(self, edge_index: float, gpst_ns: int) -> float | None:
        """How far a pulse lies from the current fit, samples (None without a fit)."""
        if self._fit is None:
            return None
        g_ref, a, b = self._fit
        return float(edge_index - (a + b * (gpst_ns - g_ref) / _NS_PER_S))

    def add_pulse(self, edge_index: float, gpst_ns: int) -> bool:
        """Add a pulse: its edge and the GPST of its second.

        Returns
        -------
        bool
            Whether it was accepted into the fit.
        """
        if self._pulses and gpst_ns <= self._pulses[-1][1]:
            self.rejected += 1
            return False
        r = self.residual_samples(edge_index, gpst_ns)
        if r is not None and abs(r) > self._maxres:
            self.rejected += 1
            self._pending.append((float(edge_index), int(gpst_ns)))
            if len(self._pending) >= self._reset_after:
                self._pulses.clear()
                self._pulses.extend(self._pending)
                self._pending.clear()
                self.resets += 1
                self._refit()
            return False
        self._pending.clear()
        self._pulses.append((float(edge_index), int(gpst_ns)))
        self._refit()
        return True

    def index_to_gpst_ns(self, index: ArrayLike) -> Any:
        """GPST of scan indices.

        Parameters
        ----------
        index : float or array_like
            Scan indices (fractional allowed).

        Returns
        -------
        int or ndarray of int64
            GPST ns.

        Raises
        ------
        DeviceError
            No pulse yet.
        """
        if self._fit is None:
            raise DeviceError("PPS timebase has no pulse yet")
        g_ref, a, b = self._fit
        idx = np.asarray(index, dtype=np.float64)
        dt_ns = (idx - a) / b * _NS_PER_S
        out = g_ref + np.round(dt_ns).astype(np.int64)
        return int(out) if out.ndim == 0 else out

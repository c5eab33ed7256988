"""The reader thread of a ``daq`` device: a continuous scan, raw voltages, decoded wind.

:class:`DaqReader` runs the same link loop as the byte devices
(:class:`~datas.recorder.reader.LinkReader`: open, session, watchdog on silence, reopen with
back-off) on an analog DAQ (:mod:`datas.drivers.daq`: the PMD-1208FS over libusb, MCC's
uldaq, or the fake that plays a capture). A session is one continuous scan:

1. every block read goes to ``/daq/<device>/voltages`` (``datas.VoltageBlock``, stamped with
   its first sample's time), unless ``record_voltages`` is off;
2. each anemometer's :class:`~datas.drivers.young05103.Young05103Decoder` turns the blocks into
   wind speed (5 Hz) and direction (0.5 Hz) readings on ``/wind/<h>m/speed`` and
   ``/wind/<h>m/direction``, stamped at the centre of their interval;
3. sample times: sample ``k`` of the scan is at ``t_scan + k / rate`` on the DAQ's crystal.
   A :class:`~datas.clock.GpstClock` of its own (reference path ``"daq"``) learns the DAQ's
   offset and drift against the host clock from the block arrivals (the newest sample of a
   block reached the host no earlier than it was taken: the same lower envelope as the GNSS
   logs); a sample's host time then goes through the recorder's disciplined clock to GPST,
   like any host-stamped reading (:class:`~datas.clock.HostStamper`, key ``device:NAME``).
   So the DAQ's drift is measured against GPST, through the host clock.
4. With ``pps_channel`` configured, a receiver's PPS in a spare channel stamps the samples in
   GPST directly once two pulses are seen (:class:`~datas.drivers.daq.PpsTimebase`; each
   pulse's second from the disciplined clock's estimate of its edge).

A jump in the sample index (a lost USB packet) is a gap: the decoders skip the intervals it
cuts and the jump is counted (``bad_frames`` of the device's diagnostics). A device error (the
DAQ unplugged) or no block for ``watchdog_s`` ends the session; the next one is a new scan, with
a new DAQ clock and new decoders. The device's diagnostics count ``messages`` as wind readings
and ``bytes`` as the conversions' 2 bytes each (as the USB-1208FS's packets carry them).

Wind readings carry, beyond the contract's fields, ``interval_s`` (the interval averaged),
``scan_index`` (its centre, in samples of the scan: ``/daq/<device>/voltages`` blocks carry
their ``first_index``), and flags: ``aliased``, ``stalled`` (speed), ``sigma_deg`` (the
circular standard deviation) and ``dead_band_fraction`` (direction).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from datas.clock import ClockConfig, GpstClock, HostWallClock
from datas.drivers.daq import (
    DaqBackend,
    EndOfCaptureError,
    PpsEdgeDetector,
    PpsTimebase,
    clock_observation,
    daq_to_host_ns,
    make_daq,
    nearest_second_ns,
    sample_time_ns,
    voltage_block_payload,
)
from datas.drivers.young05103 import (
    WindDirectionReading,
    WindReading,
    WindSpeedReading,
    Young05103Decoder,
)
from datas.errors import DatasError, DeviceError
from datas.recorder.config import DeviceConfig, nyquist_note
from datas.recorder.items import Item, Outbox
from datas.recorder.reader import HostStallGuard, LinkReader
from datas.recorder.timesource import TimeSource

__all__ = ["DaqFactory", "DaqReader", "default_daq_factory"]

#: Makes a device's DAQ backend, not yet open: ``factory(cfg) -> DaqBackend``.
DaqFactory = Callable[[DeviceConfig], DaqBackend]

_NS = 1_000_000_000


def default_daq_factory(cfg: DeviceConfig) -> DaqBackend:
    """The backend a ``daq`` device names (``fake`` plays its ``capture`` at its ``pace``)."""
    d = cfg.daq
    if d is None:
        raise DatasError(f"devices.{cfg.name}: not a daq device")
    if d.backend == "fake":
        return make_daq("fake", capture=d.capture, pace=d.pace)
    return make_daq(d.backend)


def _daq_clock(usb_latency_ms: float) -> GpstClock:
    """The DAQ-time -> host-time clock of one scan (block arrivals are its "logs")."""
    return GpstClock(
        ClockConfig(
            reference_path="daq",
            reference_min_latency_ms=usb_latency_ms,
            window_s=60.0,
            min_points=10,
            min_span_s=1.0,
            step_threshold_ms=250.0,
        )
    )


@dataclass
class _Session:
    """One continuous scan."""

    daq: DaqBackend
    rate: float
    names: tuple[str, ...]
    decoders: list[Young05103Decoder]
    clock: GpstClock
    pps: PpsEdgeDetector | None
    timebase: PpsTimebase | None
    next_index: int | None = None
    readings: int = 0
    gaps: int = 0
    scans: int = 0


class DaqReader(LinkReader):
    """The reader thread of one ``daq`` device (module docstring).

    Parameters
    ----------
    cfg : DeviceConfig
        A ``daq`` device (``cfg.daq`` set).
    outbox : Outbox
        Its side of the writer queue.
    clock : GpstClock
        The recorder's disciplined clock (for PPS seconds; stamping is the writer's).
    wall : HostWallClock
        Host monotonic -> wall ns, for ``publish_time``.
    time_source : TimeSource
        Host clocks (scaled in replays): backends stamp arrivals on the real monotonic clock.
    log : logging.Logger
    factory : callable, optional
        ``factory(cfg) -> DaqBackend`` (default :func:`default_daq_factory`).
    """

    def __init__(
        self,
        cfg: DeviceConfig,
        outbox: Outbox,
        clock: GpstClock,
        wall: HostWallClock,
        *,
        time_source: TimeSource,
        log: logging.Logger,
        factory: DaqFactory | None = None,
    ) -> None:
        if cfg.daq is None:
            raise DatasError(f"devices.{cfg.name}: not a daq device")
        super().__init__(cfg, outbox, time_source=time_source, log=log)
        self._dcfg = cfg.daq
        self._scan_cfg = cfg.daq.daq_config()
        self._clock = clock
        self._wall = wall
        self._factory = factory or default_daq_factory
        self._key = f"device:{cfg.name}"
        self._latency_ns = round(cfg.device_latency_ms * 1e6)
        self._session_now: _Session | None = None
        self._readings_done = 0
        self._gaps_done = 0
        self._ended = False
        self.aliased = 0
        self.pps_stamped = 0

    # ---------------------------------------------------------------- counters

    def _counts(self) -> tuple[int, int]:
        s = self._session_now
        return (
            self._readings_done + (s.readings if s else 0),
            self._gaps_done + (s.gaps if s else 0),
        )

    def _end_session(self) -> None:
        s = self._session_now
        if s is None:
            return
        with self._lock:
            self._readings_done += s.readings
            self._gaps_done += s.gaps
            self._session_now = None

    def _finished(self) -> bool:
        return self._ended

    # ---------------------------------------------------------------- link

    def _connect(self) -> DaqBackend:
        daq = self._factory(self.cfg)
        try:
            daq.open(self._scan_cfg)
            daq.start_scan()
        except BaseException:
            daq.close()
            raise
        return daq

    def _disconnect(self, link: DaqBackend) -> None:
        try:
            link.close()
        except (DatasError, OSError) as e:
            self._log.warning("%s: closing the DAQ: %s", self.cfg.name, e)

    def _session(self, daq: DaqBackend) -> tuple[str | None, bool, int]:
        cfg = self.cfg
        d = self._dcfg
        rate = daq.rate_hz
        pps_cfg = d.pps()
        s = _Session(
            daq=daq,
            rate=rate,
            names=self._scan_cfg.names,
            decoders=[Young05103Decoder(c, rate) for c in d.decoders()],
            clock=_daq_clock(d.usb_latency_ms),
            pps=None if pps_cfg is None else PpsEdgeDetector(pps_cfg, rate),
            timebase=None if pps_cfg is None else PpsTimebase(rate),
        )
        with self._lock:
            self._session_now = s
        if self.sessions == 1:
            self._log.info("%s: scanning %s; %s", cfg.name, ", ".join(s.names),
                           nyquist_note(d))  # fmt: skip
        watchdog_ns = round(cfg.watchdog_s * _NS)
        # a read waits in real seconds: short enough for the watchdog and for stopping
        timeout = max(0.005, min(0.1, self._ts.real_s(cfg.watchdog_s) / 4))
        last_data = self._ts.monotonic_ns()
        got_data = False
        stop = self._stop
        host = HostStallGuard()
        while not stop.is_set():
            try:
                first, volts = daq.read_block(timeout=timeout)
            except EndOfCaptureError as e:
                self._ended = True
                return str(e), got_data, last_data
            except (DeviceError, OSError) as e:
                return str(e), got_data, last_data
            now = self._ts.monotonic_ns()
            running = host.turn()
            if volts.shape[1] == 0:
                if now - last_data > watchdog_ns and running:
                    return (
                        f"no samples for {(now - last_data) / _NS:.1f} s (watchdog)",
                        got_data,
                        last_data,
                    )
                self._outbox.drain()
                continue
            last_data = now
            got_data = True
            self._block(s, first, volts, now)
            self._outbox.drain()
        return None, got_data, last_data

    # ---------------------------------------------------------------- a block

    def _block(self, s: _Session, first: int, volts: NDArray[np.float64], now: int) -> None:
        n = volts.shape[1]
        if s.next_index is not None and first != s.next_index:
            lost = first - s.next_index
            with self._lock:
                s.gaps += 1
            self._log.warning(
                "%s: %d scans lost before scan %d (%.2f s)", self.cfg.name, lost, first,
                lost / s.rate,
            )  # fmt: skip
        s.next_index = first + n
        s.scans += n
        with self._lock:
            self._bytes += 2 * n * volts.shape[0]  # 12-bit conversions, 2 bytes each on USB
        tp = s.daq.timing_point()
        if tp is None:
            idx, arrival = float(first + n - 1), now
        else:
            idx, arrival = tp[0], self._ts.from_real(tp[1])
        arrival = min(arrival, now)
        s.clock.observe(*clock_observation(idx, arrival, s.rate))
        wall = self._wall.to_wall(arrival)

        def stamp(index: float) -> tuple[int, str | None]:
            """(time, stamper): GPST from the PPS once it has two pulses, else host ns."""
            tb = s.timebase
            if tb is not None and tb.pulses >= 2:
                self.pps_stamped += 1
                return int(tb.index_to_gpst_ns(index)) - self._latency_ns, None
            return daq_to_host_ns(s.clock, sample_time_ns(index, s.rate), arrival), self._key

        if s.pps is not None and s.timebase is not None:
            for edge in s.pps.feed(first, volts):
                host = daq_to_host_ns(s.clock, sample_time_ns(edge, s.rate), arrival)
                est = self._clock.estimate(host)
                if est is not None and est.locked:
                    sec = nearest_second_ns(est.gpst_ns)
                    if sec is not None:
                        s.timebase.add_pulse(edge, sec)
        if self._dcfg.record_voltages:
            t, key = stamp(float(first))
            payload = voltage_block_payload(s.rate, s.names, volts)
            payload["first_index"] = int(first)
            self._outbox.put(Item(self.cfg.topic, "datas.VoltageBlock", payload, t, wall, key))
        out: list[WindReading] = []
        for dec in s.decoders:
            out += dec.feed(first, volts)
        if not out:
            return
        out.sort(key=lambda r: r.end_index)
        summary = []
        for r in out:
            t, key = stamp(r.mid_index)
            payload: dict[str, Any] = r.payload()
            # the interval averaged, and where its centre lies in the scan (/daq blocks'
            # first_index): a reading can be related to the raw voltages, and decoded again
            payload["interval_s"] = (r.end_index - r.start_index) / s.rate
            payload["scan_index"] = r.mid_index
            if isinstance(r, WindSpeedReading):
                schema = "datas.WindSpeed"
                if r.aliased:
                    payload["aliased"] = True
                    self.aliased += 1
                    if self.aliased == 1:
                        self._log.warning(
                            "%s: %g m: wind speed aliased (%s): readings flagged 'aliased'; "
                            "sample faster (rate_hz)",
                            self.cfg.name,
                            r.height_m,
                            nyquist_note(self._dcfg),
                        )
                if r.stalled:
                    payload["stalled"] = True
                summary.append(f"{r.height_m:g} m {r.speed_mps:.1f} m/s")
            else:
                assert isinstance(r, WindDirectionReading)
                schema = "datas.WindDirection"
                if np.isfinite(r.sigma_deg):
                    payload["sigma_deg"] = r.sigma_deg
                if r.dead_band:
                    payload["dead_band_fraction"] = r.dead_band_fraction
            self._outbox.put(Item(r.topic, schema, payload, t, wall, key))
            with self._lock:
                s.readings += 1
            self._counted(now, None)
        if summary:
            with self._lock:
                self._last_value = ", ".join(summary)

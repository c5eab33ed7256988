"""The recorder daemon: one reader thread per device, one writer thread, a bounded queue.

:class:`Recorder` puts together what :mod:`datas.recorder.config` describes::

    devices --> reader threads --(Outbox)--> bounded queue --> WriterThread --> MCAP file
                     |   ^                                              |
                     |   '-- GNSS arrivals --> GpstClock --HostStamper--'
                     '-- /raw/<device>, positions, host-stamped readings, replies

* GNSS positions are stamped with the receiver's GPST; every GNSS log with a valid time
  teaches the clock (:class:`~datas.clock.GpstClock`) host -> GPST, per path.
* Byte devices (GNSS receivers, the SY016 load cell) have a
  :class:`~datas.recorder.reader.DeviceReader`; an analog DAQ (the anemometers) a
  :class:`~datas.recorder.daq_reader.DaqReader`: same link loop (watchdog, reconnection with
  back-off), its samples timed by the DAQ's own clock fitted to the block arrivals.
* Raw bytes, diagnostics, operator events and host-stamped readings are stamped by the clock
  (:class:`~datas.clock.HostStamper`): held until it locks, never dropped.
* ``/diagnostics/<device>`` every ``diagnostics_period_s`` (1 Hz), the ``datas.time`` record
  at the start (provisional) and at the end (method and uncertainty).
* The writer flushes and fsyncs a chunk at least every ``flush_interval_s``: a crash keeps
  every complete chunk (``datas recover``).
* The file is written through an :class:`~datas.recorder.output.OutputFile` that keeps room
  in reserve: when the disk fills up, the recording stops with one message naming the file,
  and the file is closed properly with everything written until then.
* A live view (``datas acquire --view``: :class:`~datas.view.live.LiveViewSink`) is given
  each message as the writer writes it; it never blocks the writer, and is closed at the end.
* Intervals, watchdogs and stamps use the monotonic clock; the host wall clock gives only the
  ``publish_time`` of messages. A step of the wall clock (NTP) is logged, and said in the
  final ``datas.time`` record.

The library never installs signal handlers: ``datas acquire`` (``datas.recorder.cli``) turns
SIGINT/SIGTERM into :meth:`Recorder.stop`, which closes the file cleanly.

Examples
--------
::

    cfg = load_config("FIELD.toml")
    with Recorder(cfg) as rec:        # start() ... stop()
        while not done:
            show(rec.status())
"""

from __future__ import annotations

import datetime as dt
import gc
import logging
import os
import queue
import shutil
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from datas.clock import ClockStatus, GpstClock, HostStamper, HostWallClock
from datas.drivers.transport import url_kind
from datas.errors import DatasError
from datas.flight import FlightInfo, FlightWriter, TimeInfo
from datas.gpstime import gpst_ns_to_utc, leap_seconds_at_gpst, utc_to_gpst_ns
from datas.recorder.config import RecorderConfig
from datas.recorder.daq_reader import DaqFactory, DaqReader
from datas.recorder.events import (
    SPOOL_NAME,
    EventSpool,
    OperatorEvent,
    make_event,
    remove_lock,
    write_lock,
)
from datas.recorder.items import HOST, STOP, Item, Outbox
from datas.recorder.latency import LatencySummary
from datas.recorder.output import Disk, OutputError, OutputFile
from datas.recorder.reader import DeviceReader, DeviceSnapshot, LinkReader, Opener
from datas.recorder.timesource import TimeSource
from datas.recorder.writer import StampStats, ViewSink, WriterThread

__all__ = ["Recorder", "RecorderResult", "RecorderStatus"]

_NS = 1_000_000_000
_LOW_DISK_BYTES = 200 * 1024**2
_WALL_STEP_NS = 50_000_000  # a change of the wall-monotonic offset this large is a clock step


@dataclass(frozen=True)
class RecorderStatus:
    """The recorder at one instant (for the status screen).

    Attributes
    ----------
    path : Path
        The flight file.
    elapsed_s : float
        Host seconds since the start.
    devices : tuple of DeviceSnapshot
    clock : ClockStatus
    clock_offset_ms : float or None
        Host wall clock minus the disciplined GPST clock's UTC, ms (how far the host's
        NTP-kept time is from GPS time); None before any GNSS log.
    queue_depth, queue_size : int
        Items in the writer queue, and its bound.
    held : int
        Items held until the clock can stamp them.
    written : int
        Messages written.
    disk_free_bytes : int or None
        Free space where the flight file is.
    slow_flushes : int
        Flushes that took longer than their interval.
    writer_error : str or None
        Why the writer stopped, if it did (the recording is then over).
    """

    path: Path
    elapsed_s: float
    devices: tuple[DeviceSnapshot, ...]
    clock: ClockStatus
    clock_offset_ms: float | None
    queue_depth: int
    queue_size: int
    held: int
    written: int
    disk_free_bytes: int | None
    slow_flushes: int
    writer_error: str | None


@dataclass(frozen=True)
class RecorderResult:
    """What a recording left.

    Attributes
    ----------
    path : Path
        The flight file.
    messages : int
        Messages written.
    devices : tuple of DeviceSnapshot
        Final counters.
    stamps : StampStats
        How host-time items were stamped.
    time_info : TimeInfo or None
        The final ``datas.time`` record.
    errors : tuple of str
        Reader or writer failures (empty when all went well).
    max_queue_depth : int
        Most items seen waiting in the writer queue.
    write_latency, disk_latency : LatencySummary or None
        Real time from a ``/raw`` chunk's arrival to its being written into the file, and to
        the fsync of its chunk (chunks arriving after the clock first locked).
    startup_hold_s : float
        Longest real time a chunk waited for the clock's first lock at the start.
    wall_steps : tuple of float
        Steps of the host wall clock seen, s.
    view : object or None
        The live view's final counters (:class:`~datas.view.live.LiveViewStats`), if any.
    """

    path: Path
    messages: int
    devices: tuple[DeviceSnapshot, ...]
    stamps: StampStats
    time_info: TimeInfo | None
    errors: tuple[str, ...]
    max_queue_depth: int = 0
    write_latency: LatencySummary | None = None
    disk_latency: LatencySummary | None = None
    wall_steps: tuple[float, ...] = ()
    view: object | None = None
    startup_hold_s: float = 0.0


class Recorder:
    """The acquisition daemon of one flight.

    Parameters
    ----------
    config : RecorderConfig
        The field set-up.
    output : Path, optional
        The flight file (default: ``config.output`` resolved at start).
    overwrite : bool
        Replace an existing file (else refuse: a flight is never overwritten by accident).
    time_source : TimeSource, optional
        Host clocks; default ``TimeSource(config.recorder.time_scale)``.
    opener : callable, optional
        ``opener(url, baud) -> Transport`` (default: pyserial URLs).
    daq_factory : callable, optional
        ``daq_factory(device_config) -> DaqBackend`` for ``daq`` devices (default: the backend
        the device names, :func:`datas.recorder.daq_reader.default_daq_factory`).
    log : logging.Logger, optional
        Default ``logging.getLogger("datas.recorder")``; no handler is installed.
    sink_factory : callable, optional
        ``sink_factory(stream, **metadata) -> FlightWriter``-like, for tests (a slow disk);
        `stream` is the :class:`~datas.recorder.output.OutputFile` on the flight file.
    view : ViewSink, optional
        A live view given every message written (never blocking: a
        :class:`~datas.view.live.LiveViewSink`); closed by :meth:`stop`.
    disk : Disk, optional
        The file system under the flight file (tests: one that fills up).
    """

    def __init__(
        self,
        config: RecorderConfig,
        *,
        output: str | os.PathLike[str] | None = None,
        overwrite: bool = False,
        time_source: TimeSource | None = None,
        opener: Opener | None = None,
        daq_factory: DaqFactory | None = None,
        log: logging.Logger | None = None,
        sink_factory: Callable[..., FlightWriter] | None = None,
        view: ViewSink | None = None,
        disk: Disk | None = None,
    ) -> None:
        self.config = config
        self._view = view
        self._disk = disk
        self._output: OutputFile | None = None
        self._wall_offset: int | None = None
        self._wall_steps: list[float] = []
        self._daq_factory = daq_factory
        self._ts = time_source or TimeSource(config.recorder.time_scale)
        self._log = log or logging.getLogger("datas.recorder")
        self._opener = opener
        self._overwrite = overwrite
        self._sink_factory = sink_factory or FlightWriter
        start = dt.datetime.fromtimestamp(self._ts.wall_ns() / _NS, dt.UTC)
        date = config.flight.date or start.date().isoformat()
        self.flight_info = FlightInfo(config.flight.name, date, "acquired", config.flight.notes)
        self.path = (
            Path(output)
            if output is not None
            else config.output.resolve(config.flight.name, date, start)
        )
        self._clock = GpstClock(config.clock)
        self._wall = HostWallClock(wall_ns=self._ts.wall_ns, monotonic_ns=self._ts.monotonic_ns)
        self._queue: queue.Queue[Item] = queue.Queue(maxsize=config.recorder.queue_size)
        self._stampers: dict[str, HostStamper[Item]] = {HOST: HostStamper(self._clock)}
        ref = config.clock.reference_path
        for d in config.devices:
            if d.type != "novatel":
                self._stampers[f"device:{d.name}"] = HostStamper(
                    self._clock,
                    path=None if d.clock_path == ref else d.clock_path,
                    device_latency_ns=round(d.device_latency_ms * 1e6),
                )
        self._readers: list[LinkReader] = []
        self._outboxes: list[Outbox] = []
        self._writer: WriterThread | None = None
        self._sink: FlightWriter | None = None
        self._spool: EventSpool | None = None
        self._events: deque[OperatorEvent | tuple[OperatorEvent, int]] = deque()
        self._started_host: int | None = None
        self._started = False
        self._stopped = False
        self._result: RecorderResult | None = None
        self._low_disk_warned = False
        self._time_info: TimeInfo | None = None
        self._lock = threading.Lock()

    # ---------------------------------------------------------------- life cycle

    def __enter__(self) -> Recorder:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def clock(self) -> GpstClock:
        """The shared GPST clock."""
        return self._clock

    @property
    def time_source(self) -> TimeSource:
        return self._ts

    @property
    def readers(self) -> tuple[LinkReader, ...]:
        return tuple(self._readers)

    def start(self) -> None:
        """Create the flight file and start the writer and reader threads.

        Raises
        ------
        DatasError
            The file exists (without ``overwrite``), its folder cannot be made, or another
            recorder runs in that folder.
        """
        if self._started:
            raise DatasError("the recorder is already started")
        cfg = self.config
        path = self.path
        if path.exists() and not self._overwrite:
            raise DatasError(f"{path}: exists; a flight is never overwritten (choose another name)")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise DatasError(
                f"{path.parent}: cannot create the flight folder: {e.strerror}"
            ) from None
        folder = path.parent
        spool = folder / SPOOL_NAME
        write_lock(folder, path, spool)
        try:
            self._spool = EventSpool(spool)
            leap = leap_seconds_at_gpst(utc_to_gpst_ns(self._ts.wall_ns()))
            self._output = OutputFile(path, reserve_bytes=cfg.output.reserve_bytes, disk=self._disk)
            if self._output.reserve_error is not None:
                self._log.warning(
                    "%s: no room to keep %.0f MB in reserve (%s): if the disk fills up, the "
                    "file will end at its last whole record (datas recover finishes it)",
                    path,
                    cfg.output.reserve_mb,
                    self._output.reserve_error,
                )
            self._sink = self._sink_factory(
                self._output,
                flight=self.flight_info,
                site=cfg.site,
                aerostat=cfg.aerostat,
                time_info=TimeInfo(
                    leap, "recording in progress: the final record is written at the end"
                ),
                chunk_size=cfg.output.chunk_size,
            )
        except BaseException:
            if self._output is not None:
                self._output.close()
            remove_lock(folder)
            raise
        self._sink.add_metadata("datas.recorder", self._recorder_record())
        self._started_host = self._ts.monotonic_ns()
        self._writer = WriterThread(
            self._sink,
            self._queue,
            self._stampers,
            self._wall,
            time_source=self._ts,
            flush_interval_s=cfg.output.flush_interval_s,
            diagnostics_period_s=cfg.recorder.diagnostics_period_s,
            max_hold_s=cfg.recorder.max_hold_s,
            max_uncertainty_ms=cfg.clock.max_uncertainty_ms,
            diagnostics=self._diagnostics,
            events=self._poll_events,
            finish=self._finish,
            log=self._log,
            view=self._view,
            output=self._output,
        )
        for d in cfg.devices:
            outbox = Outbox(self._queue, d.name, cfg.recorder.backlog_limit, self._log)
            self._outboxes.append(outbox)
            reader: LinkReader
            if d.type == "daq":
                reader = DaqReader(
                    d,
                    outbox,
                    self._clock,
                    self._wall,
                    time_source=self._ts,
                    log=self._log,
                    factory=self._daq_factory,
                )
            else:
                reader = DeviceReader(
                    d,
                    outbox,
                    self._clock,
                    self._wall,
                    reference_path=cfg.clock.reference_path,
                    time_source=self._ts,
                    log=self._log,
                    opener=self._opener,
                )
            self._readers.append(reader)
        # what the process holds before the recording (imports, and in a test run every
        # earlier test's objects) is left out of the cyclic collector: a full collection
        # holds the GIL for all of it, and 0.25 s over 440 000 objects stalls every reader
        # at once (5 s of fixture time in a replay at 20x). Undone by stop().
        gc.collect()
        gc.freeze()
        self._started = True
        self._writer.start()
        for r in self._readers:
            r.start()
        self._log.info(
            "recording %s: %s to %s",
            self.flight_info.name,
            ", ".join(f"{d.name} ({d.url})" for d in cfg.devices),
            path,
        )

    def stop(self, timeout: float = 30.0) -> RecorderResult:
        """Stop every thread, finish and close the flight file (idempotent).

        Returns
        -------
        RecorderResult
        """
        with self._lock:
            if self._result is not None:
                return self._result
            if not self._started:
                raise DatasError("the recorder was not started")
            gc.unfreeze()  # what start() froze
            errors: list[str] = []
            w = self._writer
            assert w is not None
            if w.failed is not None or not w.alive:  # nobody takes items: do not wait for room
                for ob in self._outboxes:
                    ob.abandon()
            for r in self._readers:
                r.request_stop()
            for r in self._readers:
                if not r.join(timeout):
                    errors.append(f"{r.cfg.name}: reader thread did not end within {timeout:g} s")
                if r.error is not None:
                    errors.append(
                        f"{r.cfg.name}: reader failed: {type(r.error).__name__}: {r.error}"
                    )
            if w.alive:
                try:
                    self._queue.put(STOP, timeout=timeout)
                except queue.Full:
                    errors.append("writer queue stayed full at shutdown")
            if not w.join(timeout):
                errors.append(f"writer thread did not end within {timeout:g} s")
            if isinstance(w.failed, OutputError):
                errors.append(str(w.failed))  # logged already, one line naming the file
            elif w.failed is not None:
                errors.append(f"writer failed: {type(w.failed).__name__}: {w.failed}")
            if self._output is not None and not w.alive:
                self._output.close()  # already closed by the writer, unless it failed
            view_stats = self._close_view()
            remove_lock(self.path.parent)
            self._stopped = True
            self._result = RecorderResult(
                path=self.path,
                messages=w.written,
                devices=tuple(r.snapshot() for r in self._readers),
                stamps=w.stamp_stats,
                time_info=self._time_info,
                errors=tuple(errors),
                max_queue_depth=w.max_queue,
                write_latency=w.write_latency.summary(),
                disk_latency=w.disk_latency.summary(),
                wall_steps=tuple(self._wall_steps),
                view=view_stats,
                startup_hold_s=w.startup_hold_s,
            )
            for e in errors:
                if not isinstance(w.failed, OutputError) or e != str(w.failed):
                    self._log.error("%s", e)
            self._log.info("recording stopped: %d messages in %s", w.written, self.path)
            return self._result

    def _close_view(self) -> object | None:
        """Close the live view (at most a few seconds: a stuck viewer is left behind)."""
        v = self._view
        if v is None:
            return None
        try:
            done = v.close(timeout_s=3.0)
        except Exception as e:  # noqa: BLE001 - the view never fails the recording
            self._log.warning("live view: could not close it: %s: %s", type(e).__name__, e)
            return None
        st = getattr(v, "stats", None)
        if st is not None:
            why = f"; last problem: {st.last_error}" if st.last_error else ""
            self._log.info(
                "live view: %d readings shown, %d view updates dropped (never data)%s%s",
                st.shown,
                st.dropped,
                why,
                "" if done else "; the viewer was still busy at the end",
            )
        return st

    @property
    def failed(self) -> str | None:
        """Why the writer stopped, if it did (the recording cannot go on)."""
        w = self._writer
        if w is None or w.failed is None:
            return None
        if isinstance(w.failed, OutputError):
            return str(w.failed)
        return f"{type(w.failed).__name__}: {w.failed}"

    # ---------------------------------------------------------------- operator events

    def add_event(
        self,
        kind: str,
        arg: str | float | None = None,
        text: str = "",
        *,
        host_ns: int | None = None,
    ) -> OperatorEvent:
        """Record an operator event now (or at host time `host_ns`), as ``datas event`` does.

        Raises
        ------
        ConfigError
            A bad kind or argument.
        """
        ev = make_event(kind, arg, text)
        self._events.append((ev, self._ts.monotonic_ns() if host_ns is None else host_ns))
        return ev

    def _poll_events(self) -> list[Item]:
        out: list[Item] = []
        now = self._ts.monotonic_ns()
        while self._events:
            entry = self._events.popleft()
            ev, host = entry if isinstance(entry, tuple) else (entry, now)
            out.append(self._event_item(ev, host))
        if self._spool is not None:
            events, problems = self._spool.poll()
            for p in problems:
                self._log.warning("%s", p)
            for ev in events:
                host = self._ts.from_real(ev.monotonic_ns) if ev.monotonic_ns else now
                if abs(host - now) > 3600 * _NS:
                    host = now  # typed on another host, or a clock from elsewhere
                out.append(self._event_item(ev, host))
        return out

    def _event_item(self, ev: OperatorEvent, host_ns: int) -> Item:
        what = " ".join(x for x in ("" if ev.value is None else f"{ev.value:g}", ev.text) if x)
        self._log.info("event %s %s", ev.kind, what)
        return Item(
            "/events", "datas.Event", ev.payload(), host_ns, self._wall.to_wall(host_ns), HOST
        )

    # ---------------------------------------------------------------- diagnostics

    def _clock_offset_ms(self, host_ns: int) -> float | None:
        est = self._clock.estimate(host_ns)
        if est is None:
            return None
        return (self._wall.to_wall(host_ns) - gpst_ns_to_utc(est.gpst_ns)) / 1e6

    def _check_wall_step(self) -> None:
        """Log a step of the host wall clock (NTP): publish times follow it, stamps do not."""
        off = self._wall.offset_ns
        last, self._wall_offset = self._wall_offset, off
        if last is None or abs(off - last) < _WALL_STEP_NS:
            return
        step = (off - last) / _NS
        self._wall_steps.append(step)
        self._log.warning(
            "the host wall clock stepped by %+.3f s (NTP?): GPST stamps come from the monotonic "
            "clock and are not affected; publish_time follows the wall clock",
            step,
        )

    def _diagnostics(self, final: bool) -> list[Item]:
        now = self._ts.monotonic_ns()
        wall = self._wall.to_wall(now)
        self._check_wall_step()
        st = self._clock.status(now)
        offset = self._clock_offset_ms(now)
        latency = {p.path: p.latency for p in st.paths}
        ref = self.config.clock.reference_path
        out = []
        for r in self._readers:
            s = r.snapshot()
            text = s.text if s.error is None else f"{s.text} [{s.error}]"
            if s.backlog:
                text += (
                    f" [writer queue full: {s.backlog} items waiting; the disk is not keeping up]"
                )
            payload: dict[str, object] = {
                "connected": s.connected,
                "bytes": s.bytes,
                "messages": s.messages,
                "bad_frames": s.bad_frames,
                "reconnects": s.reconnects,
                "dropped": s.dropped,
                "clock_offset_ms": offset,
                "text": text + (" (final)" if final else ""),
                "backlog": s.backlog,
                "command_failures": s.command_failures,
                "clock_locked": st.locked,
                "clock_uncertainty_ms": st.uncertainty_ms,
                "last_gap_s": s.last_gap_s,
                "gap_s": s.gap_s,
                "rate_hz": s.rate_hz,
                "invalid_time": s.invalid_time,
                "skipped_bytes": s.skipped_bytes,
            }
            path = r.cfg.clock_path
            if path != ref:
                lat = latency.get(path)
                payload["path_latency_ms"] = None if lat is None else lat.relative_ms
            out.append(
                Item(f"/diagnostics/{r.cfg.name}", "datas.Diagnostics", payload, now, wall, HOST)
            )
        self._check_disk()
        return out

    def _check_disk(self) -> None:
        free = self._disk_free()
        if free is not None and free < _LOW_DISK_BYTES and not self._low_disk_warned:
            self._low_disk_warned = True
            self._log.warning("%s: only %.0f MB left on the disk", self.path.parent, free / 1e6)

    def _disk_free(self) -> int | None:
        try:
            return shutil.disk_usage(self.path.parent).free
        except OSError:
            return None

    def status(self) -> RecorderStatus:
        """The recorder now (thread-safe)."""
        now = self._ts.monotonic_ns()
        w = self._writer
        return RecorderStatus(
            path=self.path,
            elapsed_s=0.0 if self._started_host is None else (now - self._started_host) / _NS,
            devices=tuple(r.snapshot() for r in self._readers),
            clock=self._clock.status(now),
            clock_offset_ms=self._clock_offset_ms(now),
            queue_depth=self._queue.qsize(),
            queue_size=self._queue.maxsize,
            held=0 if w is None else w.held,
            written=0 if w is None else w.written,
            disk_free_bytes=self._disk_free(),
            slow_flushes=0 if w is None else w.slow_flushes,
            writer_error=self.failed,
        )

    # ---------------------------------------------------------------- metadata

    def _recorder_record(self) -> dict[str, str]:
        cfg = self.config
        rec = {
            "config": "" if cfg.source is None else str(cfg.source),
            "devices": " ".join(cfg.device_names),
            "clock_reference": cfg.clock.reference_path,
            "time_scale": repr(self._ts.scale),
        }
        for d in cfg.devices:
            rec[f"{d.name}.type"] = d.type
            rec[f"{d.name}.url"] = d.url
            rec[f"{d.name}.kind"] = url_kind(d.url)
            rec[f"{d.name}.baud"] = str(d.baud)
            rec[f"{d.name}.topic"] = d.topic
            rec[f"{d.name}.clock_path"] = d.clock_path
            rec[f"{d.name}.nominal_period_s"] = repr(d.nominal_period_s)
            rec[f"{d.name}.commands"] = "\n".join(d.commands)
        return rec

    def _finish(self, stats: StampStats) -> None:
        now = self._ts.monotonic_ns()
        est = self._clock.estimate(now)
        gpst = est.gpst_ns if est is not None else utc_to_gpst_ns(self._wall.to_wall(now))
        leap = leap_seconds_at_gpst(gpst)
        cfg = self.config.clock
        if stats.locked == 0 and stats.forced == 0 and stats.wall:
            text = (
                "host wall clock (UTC + leap seconds): no GNSS log disciplined the clock; "
                "uncertainty unknown"
            )
        else:
            text = (
                f"gnss-envelope: host monotonic clock disciplined to GPST by the lower envelope "
                f"of {cfg.reference_path} log arrivals (datas.clock, reference minimum latency "
                f"{cfg.reference_min_latency_ms:g} ms)"
            )
            if stats.locked:
                text += (
                    f"; uncertainty {stats.mean_uncertainty_ms:.3g} ms "
                    f"(largest {stats.max_uncertainty_ms:.3g} ms) over {stats.locked} stamps"
                )
            if stats.forced:
                text += (
                    f"; {stats.forced} stamps beyond the lock limit (unlocked) "
                    f"(largest uncertainty {stats.max_forced_uncertainty_ms:.3g} ms)"
                )
            if stats.wall:
                text += f"; {stats.wall} stamps from the host wall clock"
        if self._wall_steps:
            text += (
                f"; the host wall clock stepped {len(self._wall_steps)} time(s) "
                f"({', '.join(f'{x:+.3f} s' for x in self._wall_steps)}): publish_time follows "
                "it, log times do not"
            )
        info = TimeInfo(leap, text)
        assert self._sink is not None
        self._sink.set_time_info(info)
        self._time_info = info

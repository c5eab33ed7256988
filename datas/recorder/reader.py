"""One reader thread per device: it owns the read loop, the link's life and the stamping.

The loop (:class:`DeviceReader`):

1. open the device's URL (:func:`datas.drivers.transport.open_transport`); on failure wait
   (back-off doubling from ``reconnect_min_s`` to ``reconnect_max_s``) and try again;
2. send the start-up commands one at a time, each followed by CR LF, and check each reply
   (``<OK``) within ``reply_timeout_s``, while recording whatever else arrives; failures go
   to the diagnostics text and the log, and recording goes on;
3. read: every chunk goes to ``/raw/<device>`` (stamped by the writer with the host arrival
   converted to GPST), then to the device's parser adapter; each decoded item gets the host
   time of its first byte: the arrival of the chunk holding that byte, back-dated by the
   bytes after it in the chunk at the line's baud rate (:func:`datas.clock.first_byte_ns`);
   GNSS positions are written with their receiver GPST (``publish_time`` = the chunk's
   arrival on the host wall clock) and every GNSS log with a valid time is fed to the clock;
   a position whose receiver time is not valid (time status below FINE: a receiver that
   rebooted, or cold-started, and has no GPS time yet) is not written, its bytes kept on
   ``/raw/<device>``; it is counted (``invalid_time`` in the diagnostics) and the log says
   when the receiver's time went and came back; host-stamped readings go to the writer to
   be stamped by the disciplined clock; bad frames are counted and, in bursts, logged;
4. a link error (unplugged, connection closed) or a silence longer than ``watchdog_s`` (a
   half-open WLAN link) ends the session: the link is closed, the gap starts, and step 1
   runs again; the gap and the reconnection are counted and logged.

An unexpected exception ends the thread but is kept (:attr:`DeviceReader.error`), logged with
its traceback, and shown in the device's diagnostics: it never dies quietly.
"""

from __future__ import annotations

import base64
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from datas.clock import GpstClock, HostWallClock, first_byte_ns
from datas.drivers.transport import LinkLostError, Transport, open_transport
from datas.errors import DatasError
from datas.recorder.config import DeviceConfig
from datas.recorder.devices import (
    DeviceAdapter,
    GnssFix,
    GnssLog,
    HostReading,
    Reply,
    make_adapter,
)
from datas.recorder.items import HOST, Item, Outbox
from datas.recorder.timesource import TimeSource

__all__ = ["DeviceReader", "DeviceSnapshot", "HostStallGuard", "LinkReader", "Opener"]

#: Opens a device: ``opener(url, baud) -> Transport``.
Opener = Callable[[str, int], Transport]

_NS = 1_000_000_000
_RATE_WINDOW_NS = 2 * _NS
#: A turn of a read loop that took this long (real s; reads wait 0.1 s at most) means this
#: host was not running the reader (a loaded machine, a suspended process), not that the
#: link was silent.
_HOST_STALL_S = 0.3


class HostStallGuard:
    """Whether a silence a read loop measured is the link's, or this host's own stall.

    After a turn of the loop longer than ``stall_s`` (real time) the watchdog waits until
    the loop has run ``stall_s`` again, reading the bytes that queued meanwhile: in a
    replay at 20x a 1 s stall of the host is 20 s of fixture time, past the watchdog, and
    on a loaded field laptop a stalled reader would otherwise drop a live link.
    """

    def __init__(self, stall_s: float = _HOST_STALL_S) -> None:
        self._stall_s = stall_s
        self._turn = self._awake = time.monotonic()

    def turn(self) -> bool:
        """End of a turn: True when the loop has run ``stall_s`` without a stall."""
        real = time.monotonic()
        if real - self._turn > self._stall_s:
            self._awake = real
        self._turn = real
        return real - self._awake > self._stall_s


def _default_opener(url: str, baud: int) -> Transport:
    return open_transport(url, baud=baud, timeout=0.05)


@dataclass(frozen=True)
class DeviceSnapshot:
    """A device's counters at one instant (for diagnostics and the status screen).

    Attributes
    ----------
    name, type, url : str
        The device.
    connected : bool
        A session is open.
    bytes : int
        Bytes read since the start.
    messages : int
        Readings decoded (positions, other logs, host-stamped readings).
    bad_frames : int
        Frames that failed (CRC, framing, cut off by a link loss), all sessions.
    reconnects : int
        Successful re-openings after a loss.
    dropped : int
        Items dropped because the writer could not keep up (counted, logged).
    backlog : int
        Items waiting in the reader for room in the writer queue.
    rate_hz : float
        Readings per second of host time over the last 2 s.
    last_value : str
        The last reading, short.
    text : str
        What happened last (connection, gap, command replies, errors).
    last_gap_s : float or None
        Length of the last outage, host s (None: none yet).
    gap_s : float or None
        Host s since the link was lost, while it is.
    command_failures : int
        Start-up commands refused or unanswered, all sessions.
    error : str or None
        The exception that ended the thread, if any.
    invalid_time : int
        GNSS positions not written because the receiver's time was not valid.
    skipped_bytes : int
        Bytes that were not frames (bad frames, garbage, prompts), all sessions.
    """

    name: str
    type: str
    url: str
    connected: bool
    bytes: int
    messages: int
    bad_frames: int
    reconnects: int
    dropped: int
    backlog: int
    rate_hz: float
    last_value: str
    text: str
    last_gap_s: float | None
    gap_s: float | None
    command_failures: int
    error: str | None
    invalid_time: int = 0
    skipped_bytes: int = 0


class _ChunkLog:
    """Arrival of recent chunks, to find the chunk holding a reading's first byte."""

    def __init__(self) -> None:
        self._chunks: deque[tuple[int, int, int, int]] = deque()  # start, end, host, wall
        self.end = 0

    def add(self, n: int, host_ns: int, wall_ns: int) -> None:
        self._chunks.append((self.end, self.end + n, host_ns, wall_ns))
        self.end += n
        if len(self._chunks) > 100_000:
            self._chunks.popleft()

    def find(self, offset: int) -> tuple[int, int, int]:
        """(end offset, host ns, wall ns) of the chunk holding byte `offset`.

        Offsets must come in non-decreasing order (parsers give readings in stream order):
        chunks wholly before `offset` are forgotten.
        """
        c = self._chunks
        while len(c) > 1 and c[0][1] <= offset:
            c.popleft()
        start, end, host, wall = c[0]
        return end, host, wall


class LinkReader:
    """The common part of a device's reader thread: the link's life, its counters, its snapshot.

    The loop (:meth:`_loop`) opens the device (:meth:`_connect`), runs a session on it
    (:meth:`_session`) until the link is lost, goes silent past ``watchdog_s`` or the reader
    is stopped, closes it, and opens it again after a back-off doubling from
    ``reconnect_min_s`` to ``reconnect_max_s`` (reset once a session brought data). Gaps and
    reconnections are counted, timed and logged. Subclasses: :class:`DeviceReader` (byte
    streams) and :class:`datas.recorder.daq_reader.DaqReader` (an analog DAQ).

    Parameters
    ----------
    cfg : DeviceConfig
        The device.
    outbox : Outbox
        Its side of the writer queue.
    time_source : TimeSource
        Host clocks (scaled in replays).
    log : logging.Logger
        Where connections, gaps and errors are logged.
    """

    def __init__(
        self,
        cfg: DeviceConfig,
        outbox: Outbox,
        *,
        time_source: TimeSource,
        log: logging.Logger,
    ) -> None:
        self.cfg = cfg
        self._outbox = outbox
        self._ts = time_source
        self._log = log
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"datas-reader-{cfg.name}")
        self._lock = threading.Lock()
        # counters (written by the thread, read by snapshot() under the lock)
        self._connected = False
        self._bytes = 0
        self._reconnects = 0
        self._last_value = ""
        self._text = "not opened yet"
        self._last_gap_ns: int | None = None
        self._lost_at: int | None = None
        self._command_failures = 0
        self._invalid_time = 0
        self._rate: deque[int] = deque()
        self.error: BaseException | None = None
        self.sessions = 0

    # ---------------------------------------------------------------- control

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def request_stop(self) -> None:
        """Ask the thread to end (it closes its link and hands over its backlog)."""
        self._stop.set()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the thread; True if it ended."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _counts(self) -> tuple[int, int]:
        """(messages, bad frames) of all sessions so far; called under the lock."""
        raise NotImplementedError

    def _skipped(self) -> int:
        """Bytes that were not frames, all sessions so far; called under the lock."""
        return 0

    def snapshot(self) -> DeviceSnapshot:
        """The device's counters now."""
        now = self._ts.monotonic_ns()
        with self._lock:
            messages, bad = self._counts()
            rate = self._rate
            while rate and rate[0] < now - _RATE_WINDOW_NS:
                rate.popleft()
            return DeviceSnapshot(
                name=self.cfg.name,
                type=self.cfg.type,
                url=self.cfg.url,
                connected=self._connected,
                bytes=self._bytes,
                messages=messages,
                bad_frames=bad,
                reconnects=self._reconnects,
                dropped=self._outbox.dropped,
                backlog=self._outbox.backlog,
                rate_hz=len(rate) / (_RATE_WINDOW_NS / _NS),
                last_value=self._last_value,
                text=self._text,
                last_gap_s=None if self._last_gap_ns is None else self._last_gap_ns / _NS,
                gap_s=None if self._lost_at is None else (now - self._lost_at) / _NS,
                command_failures=self._command_failures,
                error=None if self.error is None else f"{type(self.error).__name__}: {self.error}",
                invalid_time=self._invalid_time,
                skipped_bytes=self._skipped(),
            )

    # ---------------------------------------------------------------- the loop

    def _set(self, **kw: object) -> None:
        with self._lock:
            for k, v in kw.items():
                setattr(self, "_" + k, v)

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as e:  # noqa: BLE001 - kept, logged and reported, never lost
            self.error = e
            self._log.exception("%s: reader thread failed", self.cfg.name)
            self._set(connected=False, text=f"reader failed: {type(e).__name__}: {e}")
        finally:
            self._outbox.close(timeout=10.0)

    def _connect(self) -> Any:
        """Open the device; raise DatasError or OSError if it cannot be."""
        raise NotImplementedError

    def _disconnect(self, link: Any) -> None:
        """Close what :meth:`_connect` opened (idempotent)."""
        raise NotImplementedError

    def _session(self, link: Any) -> tuple[str | None, bool, int]:
        """Run one connection: (why it ended, None when stopped; data came; last data, host ns)."""
        raise NotImplementedError

    def _end_session(self) -> None:
        """Fold the session's counters into the totals."""

    def _finished(self) -> bool:
        """Whether there is nothing more to read (a replayed capture played out)."""
        return False

    def _loop(self) -> None:
        cfg = self.cfg
        backoff = cfg.reconnect_min_s
        self._lost_at = self._ts.monotonic_ns()
        first = True
        while not self._stop.is_set():
            try:
                link = self._connect()
            except (DatasError, OSError) as e:
                self._set(connected=False, text=str(e))
                if first:
                    self._log.warning("%s: %s", cfg.name, e)
                    first = False
                self._outbox.drain()
                if self._ts.sleep(backoff, self._stop):
                    break
                backoff = min(2 * backoff, cfg.reconnect_max_s)
                continue
            now = self._ts.monotonic_ns()
            gap_ns = now - self._lost_at if self._lost_at is not None else None
            self.sessions += 1
            if self.sessions > 1:
                with self._lock:
                    self._reconnects += 1
                    self._last_gap_ns = gap_ns
                text = f"reconnected after a {(gap_ns or 0) / _NS:.2f} s gap"
                self._log.warning("%s: %s (%s)", cfg.name, text, cfg.url)
            else:
                text = "connected"
                self._log.info("%s: connected to %s", cfg.name, cfg.url)
            self._set(connected=True, text=text, lost_at=None)
            first = True
            try:
                reason, got_data, last_data = self._session(link)
            finally:
                self._disconnect(link)
            self._end_session()
            if got_data:
                backoff = cfg.reconnect_min_s
            if reason is None:  # stopped
                self._set(connected=False)
                break
            # the gap runs from the last data read (a silent link was dead before the watchdog)
            lost = last_data if got_data else self._ts.monotonic_ns()
            self._set(connected=False, text=f"link lost: {reason}", lost_at=lost)
            if self._finished():
                self._log.info("%s: %s", cfg.name, reason)
                self._set(text=reason)
                self._stop.wait()
                break
            self._log.warning("%s: link lost: %s; reopening %s", cfg.name, reason, cfg.url)
            if self._ts.sleep(backoff, self._stop):
                break
            backoff = min(2 * backoff, cfg.reconnect_max_s)

    def _counted(self, now: int, summary: str | None) -> None:
        with self._lock:
            rate = self._rate
            rate.append(now)
            while rate[0] < now - _RATE_WINDOW_NS:
                rate.popleft()
            if summary is not None:
                self._last_value = summary


class DeviceReader(LinkReader):
    """The reader thread of one byte-stream device (serial port, TCP socket).

    Parameters
    ----------
    cfg : DeviceConfig
        The device.
    outbox : Outbox
        Its side of the writer queue.
    clock : GpstClock
        The shared clock, fed with this device's GNSS arrivals when ``cfg.discipline``.
    wall : HostWallClock
        Host monotonic -> wall ns, for ``publish_time``.
    reference_path : str
        The clock's reference path (arrivals on it are fed with ``path=None``).
    time_source : TimeSource
        Host clocks (scaled in replays).
    log : logging.Logger
        Where connections, gaps, command failures and errors are logged.
    opener : callable, optional
        ``opener(url, baud) -> Transport``; :func:`open_transport` by default.
    """

    def __init__(
        self,
        cfg: DeviceConfig,
        outbox: Outbox,
        clock: GpstClock,
        wall: HostWallClock,
        *,
        reference_path: str,
        time_source: TimeSource,
        log: logging.Logger,
        opener: Opener | None = None,
    ) -> None:
        super().__init__(cfg, outbox, time_source=time_source, log=log)
        self._clock = clock
        self._wall = wall
        self._path = None if cfg.clock_path == reference_path else cfg.clock_path
        self._open = opener or _default_opener
        self._raw_topic = f"/raw/{cfg.name}"
        self._host_key = f"device:{cfg.name}"
        self._messages_done = 0  # of finished sessions
        self._bad_done = 0
        self._skipped_done = 0
        self._adapter: DeviceAdapter | None = None
        # a receiver whose time is not valid: since when (host ns), positions not written
        self._bad_time_since: int | None = None
        self._bad_time_n = 0
        # bad frames: last logged totals, and when a burst's summary is due (host ns)
        self._bad_logged = (0, 0)
        self._bad_log_due: int | None = None
        self._bad_log_next = 0

    def _counts(self) -> tuple[int, int]:
        a = self._adapter
        return (
            self._messages_done + (a.messages if a else 0),
            self._bad_done + (a.bad_frames if a else 0),
        )

    def _connect(self) -> Transport:
        return self._open(self.cfg.url, self.cfg.baud)

    def _disconnect(self, link: Transport) -> None:
        link.close()

    def _skipped(self) -> int:
        a = self._adapter
        return self._skipped_done + (int(getattr(a, "skipped_bytes", 0)) if a else 0)

    def _end_session(self) -> None:
        a = self._adapter
        if a is None:
            return
        with self._lock:
            self._messages_done += a.messages
            self._bad_done += a.bad_frames
            self._skipped_done += int(getattr(a, "skipped_bytes", 0))
            self._adapter = None
        self._log_bad_frames(self._ts.monotonic_ns(), force=True)

    def _log_bad_frames(self, now: int, *, force: bool = False) -> None:
        """Log a burst of bad frames once it is over (1 s quiet), at most every 10 s."""
        with self._lock:
            _, bad = self._counts()
            skipped = self._skipped()
        if bad <= self._bad_logged[0]:
            return
        if self._bad_log_due is None:
            self._bad_log_due = max(now + _NS, self._bad_log_next)
        if not force and now < self._bad_log_due:
            return
        n, k = bad - self._bad_logged[0], skipped - self._bad_logged[1]
        what = (
            f"{n} bad frame(s) (failed CRC or framing) among {k} byte(s) that were not frames"
            if self.cfg.type == "novatel"
            else f"{n} bad line(s) (not a reading)"
        )
        self._log.warning(
            "%s: %s; decoding resumed at the next good one; every byte is on %s",
            self.cfg.name,
            what,
            self._raw_topic,
        )
        self._bad_logged = (bad, skipped)
        self._bad_log_due = None
        self._bad_log_next = now + 10 * _NS

    def _session(self, t: Transport) -> tuple[str | None, bool, int]:
        """Run one connection.

        Returns
        -------
        (why it ended, None when stopped; whether data came; host ns of the last byte read)
        """
        cfg = self.cfg
        adapter = make_adapter(cfg)
        chunks = _ChunkLog()
        with self._lock:
            self._adapter = adapter
        pending = deque(cfg.commands)
        outstanding: tuple[str, float] | None = None
        n_ok = 0
        failures: list[str] = []
        watchdog_ns = round(cfg.watchdog_s * _NS)
        last_data = self._ts.monotonic_ns()
        got_data = False
        stop = self._stop
        host = HostStallGuard()
        try:
            if not adapter.checks_replies and pending:
                t.write(b"".join(c.encode("ascii", "replace") + b"\r\n" for c in pending))
                pending.clear()
            while not stop.is_set():
                if outstanding is None and pending:
                    cmd = pending.popleft()
                    t.write(cmd.encode("ascii", "replace") + b"\r\n")
                    outstanding = (cmd, time.monotonic() + cfg.reply_timeout_s)
                data = t.read(cfg.read_size)
                now = self._ts.monotonic_ns()
                running = host.turn()
                if data:
                    last_data = now
                    got_data = True
                    if self._bad_log_due is not None and now >= self._bad_log_due:
                        self._log_bad_frames(now)
                    for reply in self._chunk(data, now, adapter, chunks):
                        if outstanding is None:
                            continue
                        cmd = outstanding[0]
                        outstanding = None
                        if reply.ok:
                            n_ok += 1
                        else:
                            failures.append(f"{cmd!r} -> {reply.text}")
                            self._command_failed(f"{cmd!r} refused: {reply.text}")
                        if not pending:
                            self._commands_done(n_ok, failures)
                elif self._bad_log_due is not None and now >= self._bad_log_due:
                    self._log_bad_frames(now)
                elif now - last_data > watchdog_ns and running:
                    return (
                        f"silent for {(now - last_data) / _NS:.1f} s (watchdog)",
                        got_data,
                        last_data,
                    )
                if outstanding is not None and time.monotonic() > outstanding[1]:
                    cmd = outstanding[0]
                    outstanding = None
                    failures.append(f"{cmd!r}: no reply")
                    self._command_failed(f"{cmd!r}: no reply within {cfg.reply_timeout_s:g} s")
                    if not pending:
                        self._commands_done(n_ok, failures)
                self._outbox.drain()
            return None, got_data, last_data
        except LinkLostError as e:
            return str(e), got_data, last_data
        finally:
            now = self._ts.monotonic_ns()
            for item in adapter.flush():
                if not isinstance(item, Reply):
                    self._decoded(item, chunks, now)

    def _time_not_valid(self, item: GnssFix, now: int) -> None:
        """A position without a valid receiver time: counted, not written (bytes on /raw)."""
        with self._lock:
            self._invalid_time += 1
        self._bad_time_n += 1
        week = item.payload.get("gps_week")
        tow = item.payload.get("tow_s")
        if self._bad_time_since is None:
            self._bad_time_since = now
            self._log.warning(
                "%s: the receiver's time is not valid (time status %s, GPS week %s, %s s): "
                "its positions are not written until it is (a reboot or a cold start?); their "
                "bytes are kept on %s",
                self.cfg.name,
                item.time_status or "?",
                week,
                tow,
                self._raw_topic,
            )
        self._set(
            text=f"receiver time not valid ({item.time_status or '?'}): "
            f"{self._bad_time_n} position(s) not written"
        )
        self._counted(now, f"{item.summary} [time {item.time_status or '?'}: not written]")

    def _time_valid_again(self, item: GnssFix, now: int) -> None:
        since = self._bad_time_since
        assert since is not None
        text = (
            f"receiver time valid again ({item.time_status}) after {(now - since) / _NS:.1f} s: "
            f"{self._bad_time_n} position(s) with an invalid time were not written"
        )
        self._log.warning("%s: %s", self.cfg.name, text)
        self._set(text=text)
        self._bad_time_since = None
        self._bad_time_n = 0

    def _command_failed(self, text: str) -> None:
        self._log.warning("%s: start-up command %s", self.cfg.name, text)
        with self._lock:
            self._command_failures += 1

    def _commands_done(self, n_ok: int, failures: list[str]) -> None:
        n = len(self.cfg.commands)
        text = f"{n_ok}/{n} start-up commands OK"
        if failures:
            text += ": " + "; ".join(failures)
        self._set(text=text)
        if not failures:
            self._log.info("%s: %s", self.cfg.name, text)

    def _chunk(
        self, data: bytes, host_ns: int, adapter: DeviceAdapter, chunks: _ChunkLog
    ) -> list[Reply]:
        wall_ns = self._wall.to_wall(host_ns)
        chunks.add(len(data), host_ns, wall_ns)
        with self._lock:
            self._bytes += len(data)
        self._outbox.put(
            Item(
                self._raw_topic,
                "datas.RawBytes",
                {"data_b64": base64.b64encode(data).decode("ascii")},
                host_ns,
                wall_ns,
                HOST,
            )
        )
        replies: list[Reply] = []
        bad = adapter.bad_frames
        for item in adapter.feed(data):
            if isinstance(item, Reply):
                replies.append(item)
            else:
                self._decoded(item, chunks, host_ns)
        if adapter.bad_frames > bad and self._bad_log_due is None:
            self._log_bad_frames(host_ns)  # schedules the burst's summary
        return replies

    def _decoded(self, item: GnssFix | GnssLog | HostReading, chunks: _ChunkLog, now: int) -> None:
        cfg = self.cfg
        end, host, wall = chunks.find(item.offset)
        first = first_byte_ns(host, max(0, end - item.offset), cfg.baud)
        if isinstance(item, GnssFix | GnssLog):
            if cfg.discipline and item.time_valid:
                self._clock.observe(item.gpst_ns, first, 0, path=self._path)
            if isinstance(item, GnssFix):
                if not item.time_valid:
                    self._time_not_valid(item, now)
                    return
                if self._bad_time_since is not None:
                    self._time_valid_again(item, now)
                self._outbox.put(Item(cfg.topic, "datas.GnssPosition", item.payload,
                                      item.gpst_ns, wall, None))  # fmt: skip
                self._counted(now, item.summary)
            else:
                self._counted(now, None)
        else:
            assert cfg.schema is not None
            self._outbox.put(Item(cfg.topic, cfg.schema, item.payload, first, wall,
                                  self._host_key))  # fmt: skip
            self._counted(now, item.summary)

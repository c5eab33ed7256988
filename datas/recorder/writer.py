"""The writer thread: it alone writes the flight file.

It takes items off the bounded queue, stamps host-time items with the disciplined clock
(:class:`~datas.clock.HostStamper`: held until the clock can stamp them, never dropped),
writes them, and on its own cadence:

* every ``diagnostics_period_s`` of host time, asks for the diagnostics items and writes them;
* every 0.2 s (real), asks for new operator events;
* every ``flush_interval_s`` (real), closes the chunk in progress and fsyncs it
  (:meth:`FlightWriter.flush`), so a crash or power cut loses at most about that much; a
  flush slower than its interval is logged (the disk is not keeping up).

At the end (the :data:`~datas.recorder.items.STOP` item, put after every reader ended) it
writes the last diagnostics, releases every held item (with the best stamp the clock can give,
or the host wall clock when the clock never saw a GNSS log), records ``datas.time`` and closes
the file.

After each message is written it is handed to the live view, if any (``view.submit(topic,
gpst_ns, payload)``: :class:`~datas.view.live.LiveViewSink`, which never blocks and drops view
updates, never data). The writer measures the latency of every ``/raw`` chunk from its arrival
to the file and to the disk (:mod:`datas.recorder.latency`), once the clock has first locked
(before, every chunk waits for it: counted apart, in :attr:`WriterThread.startup_hold_s`).

When the disk is full (:mod:`datas.recorder.output`), the writer stops: with the reserve it
closes the file properly, else the file ends at the last whole record; either way
:attr:`WriterThread.failed` is an :class:`~datas.recorder.output.OutputError` whose message
names the file and says what was kept, and the recorder stops.
"""

from __future__ import annotations

import errno
import logging
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from datas.clock import ClockNotLockedError, HostStamper, HostWallClock
from datas.errors import DatasError
from datas.gpstime import utc_to_gpst_ns
from datas.recorder.items import HOST, STOP, Item
from datas.recorder.latency import LatencyHistogram
from datas.recorder.output import OutputError, OutputFile
from datas.recorder.timesource import TimeSource

__all__ = ["FlightSink", "StampStats", "ViewSink", "WriterThread"]

_NS = 1_000_000_000


class FlightSink(Protocol):
    """What the writer thread needs of a :class:`~datas.flight.FlightWriter`."""

    def write(
        self,
        topic: str,
        schema: str,
        payload: Any,
        *,
        gpst_ns: int,
        publish_time_ns: int | None = None,
    ) -> None: ...

    def flush(self, fsync: bool = True) -> None: ...

    def close(self) -> None: ...


class ViewSink(Protocol):
    """What the writer needs of a live view (:class:`~datas.view.live.LiveViewSink`):
    ``submit`` must never block (it may drop, and count, what it cannot show)."""

    def submit(self, topic: str, gpst_ns: int, payload: Mapping[str, Any]) -> bool: ...

    def close(self, timeout_s: float = 2.0) -> bool: ...


@dataclass(frozen=True)
class StampStats:
    """How host-time items were stamped.

    Attributes
    ----------
    locked : int
        Stamped within the clock's lock limit (``max_uncertainty_ms``).
    forced : int
        Stamped beyond it: released with the clock's best estimate at the end or after
        ``max_hold_s``, or by a fit closed by a step before it could lock.
    wall : int
        Stamped from the host wall clock (UTC + leap seconds): the clock never had an estimate.
    max_uncertainty_ms : float or None
        Largest stated uncertainty among the locked stamps, ms.
    mean_uncertainty_ms : float or None
        Their mean, ms.
    max_forced_uncertainty_ms : float or None
        Largest stated uncertainty among the forced ones (``inf`` if unknown), ms.
    """

    locked: int
    forced: int
    wall: int
    max_uncertainty_ms: float | None
    mean_uncertainty_ms: float | None
    max_forced_uncertainty_ms: float | None


class WriterThread:
    """The thread that owns the flight file.

    Parameters
    ----------
    sink : FlightSink
        The open flight file.
    q : queue.Queue
        The reader -> writer queue.
    stampers : dict of str to HostStamper
        By :attr:`Item.stamper` key.
    wall : HostWallClock
        For the last-resort stamps (no GNSS log ever).
    time_source : TimeSource
        Host clocks (the diagnostics cadence is in host time).
    flush_interval_s : float
        Longest real time between fsynced chunk flushes.
    diagnostics_period_s : float
        Host seconds between calls of `diagnostics`.
    max_hold_s : float
        Host seconds after which items still held for the clock are released with its best
        (unlocked) estimate.
    max_uncertainty_ms : float
        The clock's lock limit: stamps within it count as locked in :attr:`stamp_stats`.
    diagnostics : callable
        ``diagnostics(final: bool) -> list[Item]``.
    events : callable, optional
        ``events() -> list[Item]``, polled every 0.2 s.
    finish : callable, optional
        ``finish(stats: StampStats)``, called before the file is closed (to record
        ``datas.time``).
    log : logging.Logger
    view : ViewSink, optional
        Given each message once it is written.
    output : OutputFile, optional
        The stream under `sink`, watched for the disk filling up.
    """

    def __init__(
        self,
        sink: FlightSink,
        q: queue.Queue[Item],
        stampers: dict[str, HostStamper[Item]],
        wall: HostWallClock,
        *,
        time_source: TimeSource,
        flush_interval_s: float,
        diagnostics_period_s: float,
        max_hold_s: float = 300.0,
        max_uncertainty_ms: float = 1.0,
        diagnostics: Callable[[bool], list[Item]],
        events: Callable[[], list[Item]] | None = None,
        finish: Callable[[StampStats], None] | None = None,
        log: logging.Logger,
        view: ViewSink | None = None,
        output: OutputFile | None = None,
    ) -> None:
        self._sink = sink
        self._view = view
        self._output = output
        self.view_errors = 0
        self.write_latency = LatencyHistogram()
        self.disk_latency = LatencyHistogram()
        self._unsynced: list[int] = []  # real arrival ns of /raw chunks written, not fsynced
        self._locked_real: int | None = None  # real ns the clock first stamped a chunk
        self.startup_hold_s = 0.0  # longest wait of a chunk for the clock's first lock
        self._q = q
        self._stampers = stampers
        self._wall = wall
        self._ts = time_source
        self._flush_s = float(flush_interval_s)
        self._diag_ns = round(diagnostics_period_s * _NS)
        self._diagnostics = diagnostics
        self._events = events
        self._finish = finish
        self._max_hold_ns = round(max_hold_s * _NS)
        self._u_lock = max_uncertainty_ms * 1e6
        self._held_since: dict[str, int] = {}
        self._log = log
        self._thread = threading.Thread(target=self._run, name="datas-writer")
        self.failed: BaseException | None = None
        self.written = 0
        self.write_errors = 0
        self.flushes = 0
        self.max_flush_s = 0.0
        self.slow_flushes = 0
        self.max_queue = 0
        self._n_locked = 0
        self._n_forced = 0
        self._n_wall = 0
        self._u_max = 0.0
        self._u_sum = 0.0
        self._uf_max = 0.0
        self.closed = threading.Event()

    # ---------------------------------------------------------------- control

    def start(self) -> None:
        self._thread.start()

    def join(self, timeout: float | None = None) -> bool:
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    @property
    def stamp_stats(self) -> StampStats:
        n = self._n_locked
        return StampStats(
            locked=n,
            forced=self._n_forced,
            wall=self._n_wall,
            max_uncertainty_ms=self._u_max / 1e6 if n else None,
            mean_uncertainty_ms=self._u_sum / n / 1e6 if n else None,
            max_forced_uncertainty_ms=self._uf_max / 1e6 if self._n_forced else None,
        )

    @property
    def held(self) -> int:
        """Items held until the clock can stamp them."""
        return sum(s.pending for s in self._stampers.values())

    # ---------------------------------------------------------------- the loop

    def _run(self) -> None:
        try:
            try:
                self._loop()
            except OSError as e:  # the file system refused a write (undone: see OutputFile)
                self._output_failed(e)
        except BaseException as e:  # noqa: BLE001 - reported through .failed
            self.failed = e
            self._log.exception("writer failed: the flight file cannot be written")
            try:
                self._sink.close()
            except Exception:  # noqa: BLE001
                pass
        finally:
            self.closed.set()

    def _loop(self) -> None:
        q = self._q
        real = time.monotonic
        next_flush = real() + self._flush_s
        next_poll = real() + 0.2
        next_diag = self._ts.monotonic_ns() + self._diag_ns
        stopping = False
        while True:
            timeout = max(0.0, min(next_flush - real(), 0.05))
            batch: list[Item] = []
            try:
                batch.append(q.get(timeout=timeout))
                depth = q.qsize()
                if depth > self.max_queue:
                    self.max_queue = depth
                while len(batch) < 2000:
                    batch.append(q.get_nowait())
            except queue.Empty:
                pass
            for item in batch:
                if item is STOP:
                    stopping = True
                    continue
                self._write_item(item)
            self._release(force=False)
            host = self._ts.monotonic_ns()
            if host >= next_diag:
                for item in self._diagnostics(False):
                    self._write_item(item)
                next_diag += self._diag_ns
                if next_diag <= host:
                    next_diag = host + self._diag_ns
            now = real()
            if self._events is not None and now >= next_poll:
                for item in self._events():
                    self._write_item(item)
                next_poll = now + 0.2
            if now >= next_flush:
                self._flush()
                next_flush = real() + self._flush_s
            if self._output is not None and self._output.full is not None:
                self._disk_full()
                return
            if stopping and q.empty():
                break
        if self._events is not None:
            for item in self._events():
                self._write_item(item)
        for item in self._diagnostics(True):
            self._write_item(item)
        self._release(force=True)
        if self._finish is not None:
            self._finish(self.stamp_stats)
        self._sink.close()
        self._close_output()
        self._synced()
        if self._output is not None and self._output.full is not None:
            self._disk_full(closed=True)
            return
        self._log.info("flight file closed: %d messages", self.written)

    # ---------------------------------------------------------------- the disk

    def _where(self) -> str:
        if self._output is not None:
            return str(self._output.path)
        return str(getattr(self._sink, "path", None) or "the flight file")

    def _close_output(self) -> None:
        if self._output is not None:
            self._output.close()

    def _size_mb(self) -> float:
        return (self._output.tell() if self._output is not None else 0) / 1e6

    def _disk_full(self, *, closed: bool = False) -> None:
        """The disk filled up and the reserve took the write: write what was already received
        (queued, or held for the clock: with its best stamp), close the file, stop."""
        assert self._output is not None and self._output.full is not None
        why = self._output.full.strerror or "no space left"
        done = closed
        if not done:
            try:
                for _ in range(self._q.qsize()):  # received before: kept (readers go on)
                    try:
                        item = self._q.get_nowait()
                    except queue.Empty:
                        break
                    if item is not STOP:
                        self._write_item(item)
                self._release(force=True)
                if self._finish is not None:
                    self._finish(self.stamp_stats)
                self._sink.close()
                done = True
            except OSError:
                done = False
            self._close_output()
        kept = (
            "the file is closed and holds everything received until then (the room kept in "
            "reserve closed it)"
            if done
            else "the file could not be finished: it ends at the last whole record "
            f"(datas recover {self._where()} makes a complete copy)"
        )
        msg = (
            f"{self._where()}: the disk is full ({why}): recording stopped after "
            f"{self._size_mb():.1f} MB and {self.written} messages; {kept}"
        )
        self._log.error("%s", msg)
        self.failed = OutputError(msg)

    def _output_failed(self, e: OSError) -> None:
        """A write failed for good: the file ends at the last whole record; stop."""
        try:
            self._sink.close()  # the stream refuses: only marks the writer closed
        except Exception:  # noqa: BLE001 - nothing more can be written
            pass
        self._close_output()
        why = e.strerror or str(e)
        full = e.errno in (errno.ENOSPC, errno.EDQUOT)
        first = "the disk is full" if full else "cannot write the flight file"
        msg = (
            f"{self._where()}: {first} ({why}): recording stopped after {self._size_mb():.1f} MB "
            f"and {self.written} messages; the file ends at the last whole record written "
            f"(read_flight reads it; datas recover {self._where()} makes a complete copy)"
        )
        self._log.error("%s", msg)
        self.failed = OutputError(msg)

    def _synced(self) -> None:
        if self._unsynced:
            t = time.monotonic_ns()
            for a in self._unsynced:
                self.disk_latency.add((t - a) / 1e9)
            self._unsynced.clear()

    def _flush(self) -> None:
        t0 = time.monotonic()
        self._sink.flush(fsync=True)
        self._synced()
        took = time.monotonic() - t0
        self.flushes += 1
        self.max_flush_s = max(self.max_flush_s, took)
        if took > self._flush_s:
            self.slow_flushes += 1
            if self.slow_flushes == 1 or self.slow_flushes % 30 == 0:
                self._log.warning(
                    "flushing the flight file took %.2f s (interval %.2f s): the disk is "
                    "not keeping up (%d slow flushes)",
                    took,
                    self._flush_s,
                    self.slow_flushes,
                )

    def _write_item(self, item: Item) -> None:
        if item.stamper is None:
            self._emit(item, item.time_ns)
            return
        stamper = self._stampers[item.stamper]
        for s in stamper.stamp(item.time_ns, item):
            if self._locked_real is None:
                self._locked_real = time.monotonic_ns()
            self._count(s.uncertainty_ns, forced=False)
            self._emit(s.payload, s.gpst_ns)

    def _release(self, *, force: bool) -> None:
        now = self._ts.monotonic_ns()
        for key, stamper in self._stampers.items():
            if not stamper.pending:
                self._held_since.pop(key, None)
                continue
            since = self._held_since.setdefault(key, now)
            overdue = now - since > self._max_hold_ns
            try:
                released = stamper.flush(force=force or overdue)
            except ClockNotLockedError:
                if not force:
                    continue  # no GNSS log at all yet: keep holding
                # the end, and no GNSS log ever: the host wall clock, as UTC, is all there is
                for host_ns, item in stamper.take_pending():
                    self._n_wall += 1
                    self._emit(item, utc_to_gpst_ns(self._wall.to_wall(host_ns)))
                continue
            if overdue and released:
                self._log.warning(
                    "%d item(s) held %.0f s for the clock to lock were written with its best "
                    "estimate (uncertainty up to %.3g ms)",
                    len(released),
                    (now - since) / _NS,
                    max(s.uncertainty_ns for s in released) / 1e6,
                )
            if released and self._locked_real is None and not (force or overdue):
                self._locked_real = time.monotonic_ns()
            for s in released:
                self._count(s.uncertainty_ns, forced=force or overdue)
                self._emit(s.payload, s.gpst_ns)
            if stamper.pending:
                if released:
                    self._held_since[key] = now
            else:
                self._held_since.pop(key, None)

    def _count(self, u_ns: float, *, forced: bool) -> None:
        if forced or not u_ns <= self._u_lock:
            self._n_forced += 1
            self._uf_max = max(self._uf_max, u_ns)
            return
        self._n_locked += 1
        self._u_max = max(self._u_max, u_ns)
        self._u_sum += u_ns

    def _emit(self, item: Item, gpst_ns: int) -> None:
        try:
            self._sink.write(
                item.topic, item.schema, item.payload, gpst_ns=gpst_ns,
                publish_time_ns=item.publish_ns,
            )  # fmt: skip
        except DatasError as e:
            self.write_errors += 1
            if self.write_errors <= 10:
                self._log.error("cannot write a message on %s: %s", item.topic, e)
            return
        self.written += 1
        if item.stamper == HOST and item.topic.startswith("/raw/"):
            arrival = self._ts.to_real(item.time_ns)
            now = time.monotonic_ns()
            if self._locked_real is not None and arrival >= self._locked_real:
                self.write_latency.add((now - arrival) / 1e9)
                self._unsynced.append(arrival)
            else:
                self.startup_hold_s = max(self.startup_hold_s, (now - arrival) / 1e9)
        v = self._view
        if v is not None:
            try:
                v.submit(item.topic, gpst_ns, item.payload)
            except Exception as e:  # noqa: BLE001 - the view must never stop the recording
                self.view_errors += 1
                if self.view_errors == 1:
                    self._log.error("live view: %s: %s (view updates dropped)",
                                    type(e).__name__, e)  # fmt: skip

"""What reader threads hand to the writer thread, and the bounded queue between them.

A reader never blocks on the queue: a device's bytes keep coming whatever the disk does, and
a reader that stopped reading would only move the loss into the operating system's buffers,
where nobody counts it. When the queue is full, the reader's :class:`Outbox` keeps items in
its own backlog, in order, and hands them over as soon as there is room; the backlog is
reported (diagnostics, status screen, log: "the disk is not keeping up"). Past
``backlog_limit`` items, the oldest are dropped and *counted* (``dropped`` on the device's
diagnostics) and logged. Nothing is dropped silently.
"""

from __future__ import annotations

import logging
import queue
import time
from collections import deque
from typing import Any, NamedTuple

__all__ = ["HOST", "Item", "Outbox", "STOP"]

#: Stamper key of host-time items stamped like the reference path (raw bytes, diagnostics,
#: events): the GPST of the host instant itself.
HOST = "host"


class Item(NamedTuple):
    """One message for the flight file.

    Attributes
    ----------
    topic, schema : str
        Where it goes.
    payload : dict
        The message (``gps_week``/``tow_s`` filled by the writer when absent).
    time_ns : int
        GPST ns when `stamper` is None (a GNSS reading: the receiver's time); else the host
        monotonic ns to stamp.
    publish_ns : int
        Host wall-clock ns of the bytes' arrival (``publish_time``).
    stamper : str or None
        None, or the key of the :class:`~datas.clock.HostStamper` that turns `time_ns` into
        GPST (:data:`HOST`, or ``"device:NAME"`` for a host-stamped device).
    """

    topic: str
    schema: str
    payload: dict[str, Any]
    time_ns: int
    publish_ns: int
    stamper: str | None


#: Put on the queue by the recorder after every reader has finished: the writer closes.
STOP = Item("", "", {}, 0, 0, None)


class Outbox:
    """A reader's side of the writer queue: never blocks, never drops silently.

    Parameters
    ----------
    q : queue.Queue
        The bounded writer queue (shared by all readers).
    name : str
        The device, for log lines.
    backlog_limit : int
        Items kept when the queue is full before the oldest are dropped (counted).
    log : logging.Logger
        Where "the disk is not keeping up" is said.

    Notes
    -----
    Used by one reader thread; the counters may be read from any thread.
    """

    def __init__(
        self, q: queue.Queue[Item], name: str, backlog_limit: int, log: logging.Logger
    ) -> None:
        self._q = q
        self._name = name
        self._limit = int(backlog_limit)
        self._log = log
        self._backlog: deque[Item] = deque()
        self._last_warning = -1e9
        self.abandoned = False
        self.dropped = 0
        self.peak_backlog = 0
        self.full_episodes = 0
        self._episode_start: float | None = None

    @property
    def backlog(self) -> int:
        """Items waiting in this reader for room in the queue."""
        return len(self._backlog)

    def put(self, item: Item) -> None:
        """Hand `item` to the writer, or keep it in the backlog when the queue is full."""
        if not self._backlog:
            try:
                self._q.put_nowait(item)
                return
            except queue.Full:
                self._start_episode()
        self._backlog.append(item)
        n = len(self._backlog)
        if n > self.peak_backlog:
            self.peak_backlog = n
        if n > self._limit:
            drop = n - self._limit
            for _ in range(drop):
                self._backlog.popleft()
            first = self.dropped == 0
            self.dropped += drop
            if first or self.dropped % 1000 < drop:
                self._log.error(
                    "%s: writer queue full and backlog limit (%d items) reached: "
                    "%d item(s) dropped so far",
                    self._name,
                    self._limit,
                    self.dropped,
                )
        self.drain()

    def drain(self) -> None:
        """Move backlog items into the queue while there is room."""
        b = self._backlog
        while b:
            try:
                self._q.put_nowait(b[0])
            except queue.Full:
                return
            b.popleft()
        if self._episode_start is not None:
            took = time.monotonic() - self._episode_start
            self._episode_start = None
            if took < 1.0:
                return
            self._log.warning(
                "%s: writer caught up after %.2f s (peak backlog %d items)",
                self._name,
                took,
                self.peak_backlog,
            )

    def abandon(self) -> None:
        """The writer is gone: :meth:`close` gives up at once (counting what it held)."""
        self.abandoned = True

    def close(self, timeout: float) -> int:
        """Hand over the whole backlog, waiting for room up to `timeout` s.

        Returns
        -------
        int
            Items that could not be handed over (dropped, counted in :attr:`dropped`).
        """
        deadline = time.monotonic() + (0.0 if self.abandoned else timeout)
        b = self._backlog
        while b:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                self._q.put(b[0], timeout=min(left, 0.1))
            except queue.Full:
                continue
            b.popleft()
        lost = len(b)
        if lost:
            self.dropped += lost
            b.clear()
            self._log.error(
                "%s: %d item(s) dropped at shutdown: the writer did not take them within %.1f s",
                self._name,
                lost,
                timeout,
            )
        self._episode_start = None
        return lost

    def _start_episode(self) -> None:
        if self._episode_start is None:
            now = time.monotonic()
            self._episode_start = now
            self.full_episodes += 1
            if now - self._last_warning < 10.0:
                return
            self._last_warning = now
            self._log.warning(
                "%s: writer queue full (%d items): the disk is not keeping up; holding items "
                "in memory",
                self._name,
                self._q.maxsize,
            )

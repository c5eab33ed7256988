"""The live view of ``datas acquire --view``: :class:`LiveViewSink`.

The recorder hands each reading to :meth:`LiveViewSink.submit` as it writes it.
``submit`` only puts the reading on a bounded queue (``put_nowait``: a lock and an
append) and returns; a thread of the sink's own drains the queue in batches, turns
each batch into a few ``send_columns`` calls per topic and flushes them to the viewer
with a timeout. The view is expendable, the recording is not:

- queue full (the drain thread is behind): the new reading is dropped, counted in
  ``dropped_full``;
- the viewer did not take a batch within ``viewer_timeout_s`` (slow, absent, closed):
  the sink stops sending, drops what it takes from the queue (``dropped_viewer``)
  and tries again every ``retry_s``; the SDK's own buffer thus holds at most about
  one batch per retry;
- a reading the view cannot draw (a malformed payload) is counted in ``errors``; the
  drain thread never dies of it.

Nothing here opens a port unless the target asks for it (``ViewTarget(serve=True)``
or a spawned viewer, on localhost by default); opening the target happens on the
drain thread, so a viewer that cannot be reached never delays the caller either.

Readings are time-stamped in GPST ns since the GPS epoch (``gpst_ns``, as the
recorder holds them); they go on the ``gpst`` timeline on the POSIX scale, as in the
flight file (``log_time = gpst_ns + 315964800 s``).

Notes
-----
``submit`` itself never waits on the viewer, the network or the drain thread's work.
As with any Python thread, it can still wait for the GIL while the drain thread runs
Python code (at most the interpreter's switch interval, 5 ms by default); batches are
kept small so that such stretches are short.
"""

from __future__ import annotations

import queue
import threading
import time
import uuid
from collections import defaultdict, deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from datas.errors import DatasError
from datas.flight import AerostatInfo, Flight, Site
from datas.gpstime import GPS_EPOCH_POSIX_NS
from datas.postproc.positions import AerostatTrack, aerostat_track
from datas.postproc.wind import WindSeries
from datas.view import paths
from datas.view._scene import RecordingLike, Scene
from datas.view.flight import quiet_wind_stats
from datas.view.options import LiveViewOptions, ViewTarget

__all__ = ["LiveViewSink", "LiveViewStats", "shown_topic"]

_STOP = object()
_WIND_EVERY_NS = 1_000_000_000  # the live mean wind is recomputed at most once a second of GPST


def shown_topic(topic: str) -> bool:
    """Whether the view draws readings of ``topic`` (raw bytes and DAQ blocks it does not)."""
    return not topic.startswith(("/raw/", "/daq/"))


@dataclass(frozen=True)
class LiveViewStats:
    """Counters of a :class:`LiveViewSink` (a snapshot).

    Attributes
    ----------
    submitted : int
        Calls of :meth:`LiveViewSink.submit`.
    accepted : int
        Readings put on the queue.
    ignored : int
        Readings of topics the view does not draw (``/raw/...``, ``/daq/...``).
    dropped_full : int
        Readings dropped because the queue was full (the drain thread was behind).
    dropped_viewer : int
        Readings taken from the queue but not sent: the viewer was slow, absent or
        closed (or the target could not be opened).
    dropped_closed : int
        Readings accepted but not sent because the sink was closing (still queued when
        the drain thread had to give up, or pushed out for the stop mark).
    refused_closed : int
        Readings submitted after :meth:`LiveViewSink.close`.
    queued : int
        Readings waiting in the queue now.
    shown : int
        Readings handed to the Rerun SDK.
    errors : int
        Readings that could not be drawn (malformed payloads).
    batches : int
        Batches sent.
    viewer_ok : bool
        The last batch reached the viewer in time.
    last_error : str or None
        The last problem met (viewer or payload), one line.
    """

    submitted: int
    accepted: int
    ignored: int
    dropped_full: int
    dropped_viewer: int
    dropped_closed: int
    refused_closed: int
    queued: int
    shown: int
    errors: int
    batches: int
    viewer_ok: bool
    last_error: str | None

    @property
    def dropped(self) -> int:
        """Every view update dropped, for whatever reason."""
        return self.dropped_full + self.dropped_viewer + self.dropped_closed + self.refused_closed

    @property
    def balanced(self) -> bool:
        """Every reading is accounted for (once the sink is closed and its thread done):
        submitted = accepted + ignored + dropped_full + refused_closed, and
        accepted = shown + errors + dropped_viewer + dropped_closed + queued."""
        into = self.accepted + self.ignored + self.dropped_full + self.refused_closed
        out = self.shown + self.errors + self.dropped_viewer + self.dropped_closed + self.queued
        return self.submitted == into and self.accepted == out


class LiveViewSink:
    """Stream readings to a Rerun viewer without ever blocking the caller.

    Parameters
    ----------
    recording : rerun.RecordingStream or RecordingLike, optional
        A stream already pointed at a viewer (the caller owns it and closes it).
    target : ViewTarget, optional
        Or where to open one (on the drain thread; the sink owns and closes it).
        Exactly one of ``recording`` and ``target``.
    site, aerostat : Site, AerostatInfo, optional
        ``datas.site`` and ``datas.aerostat`` of the flight being recorded: winch and
        tower placement, antenna offset, the sphere's size.
    name : str
        Recording name shown by the viewer.
    heights : tuple of float
        The anemometer heights (m), for the tower's markers.
    options : LiveViewOptions, optional
    blueprint : bool
        Send the live layout (:func:`datas.view.flight_blueprint` with ``live=True``).

    Examples
    --------
    >>> from datas.view import LiveViewSink, ViewTarget
    >>> sink = LiveViewSink(target=ViewTarget(connect="rerun+http://127.0.0.1:9876/proxy"))
    >>> sink.submit("/loadcell/tension", gpst_ns, {"tension_n": 160.0})  # doctest: +SKIP
    True
    >>> sink.close()  # doctest: +SKIP
    """

    def __init__(
        self,
        recording: RecordingLike | None = None,
        *,
        target: ViewTarget | None = None,
        site: Site | None = None,
        aerostat: AerostatInfo | None = None,
        name: str = "live",
        heights: tuple[float, ...] = (3.0, 5.0, 10.0),
        options: LiveViewOptions | None = None,
        blueprint: bool = True,
    ) -> None:
        if (recording is None) == (target is None):
            raise DatasError("LiveViewSink: give exactly one of recording and target")
        self.options = options or LiveViewOptions()
        self._recording = recording
        self._target = target
        self._site = site
        self._aerostat = aerostat
        self._name = name
        self._heights = heights
        self._blueprint = blueprint
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=self.options.queue_size)
        self._lock = threading.Lock()  # the callers' counters
        self._closed = False
        self._stop_at = float("inf")
        self._submitted = self._accepted = self._ignored = 0
        self._dropped_full = self._refused_closed = self._evicted = 0
        # written by the drain thread only
        self._dropped_viewer = self._dropped_closed = 0
        self._shown = self._errors = self._batches = 0
        self._viewer_ok = True
        self._last_error: str | None = None
        self._thread = threading.Thread(target=self._run, name="datas-live-view", daemon=True)
        self._thread.start()

    # -- the caller's side ------------------------------------------------------------

    def submit(self, topic: str, gpst_ns: int, payload: Mapping[str, Any]) -> bool:
        """Queue one reading for the view; never blocks.

        Parameters
        ----------
        topic : str
            Its flight-file topic (``/loadcell/tension``, ``/dgps/rover_enu``, ...).
        gpst_ns : int
            Its GPST, ns since the GPS epoch.
        payload : mapping
            Its payload as written to the flight file. It is kept by reference until
            drawn: do not change it after submitting.

        Returns
        -------
        bool
            True if queued; False if ignored (a topic not drawn) or dropped (counted).
        """
        with self._lock:
            self._submitted += 1
            if self._closed:
                self._refused_closed += 1
                return False
            if not shown_topic(topic):
                self._ignored += 1
                return False
            try:
                self._queue.put_nowait((topic, gpst_ns, payload))
            except queue.Full:
                self._dropped_full += 1
                return False
            self._accepted += 1
            return True

    @property
    def stats(self) -> LiveViewStats:
        """The counters now."""
        with self._lock:
            submitted, accepted, ignored = self._submitted, self._accepted, self._ignored
            full, refused, evicted = self._dropped_full, self._refused_closed, self._evicted
        return LiveViewStats(
            submitted=submitted,
            accepted=accepted,
            ignored=ignored,
            dropped_full=full,
            dropped_viewer=self._dropped_viewer,
            dropped_closed=evicted + self._dropped_closed,
            refused_closed=refused,
            queued=self._queue.qsize(),
            shown=self._shown,
            errors=self._errors,
            batches=self._batches,
            viewer_ok=self._viewer_ok,
            last_error=self._last_error,
        )

    def close(self, timeout_s: float = 2.0) -> bool:
        """Stop taking readings, send what is queued, close an owned stream.

        Waits at most ``timeout_s`` for the drain thread (which may be stuck in a slow
        viewer; it then ends on its own, counting what it could not send).

        Returns
        -------
        bool
            Whether the drain thread has finished.
        """
        with self._lock:
            if not self._closed:
                self._closed = True
                self._stop_at = time.monotonic() + timeout_s
                while True:
                    try:
                        self._queue.put_nowait(_STOP)
                        break
                    except queue.Full:  # make room for the stop mark: drop the oldest
                        try:
                            self._queue.get_nowait()
                            self._evicted += 1
                        except queue.Empty:
                            pass
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def __enter__(self) -> LiveViewSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the drain thread -------------------------------------------------------------

    def _fail(self, message: str) -> None:
        self._viewer_ok = False
        self._last_error = message.splitlines()[0] if message else "viewer error"

    def _take(self) -> tuple[list[tuple[str, int, Mapping[str, Any]]], bool]:
        """The next batch, and whether the stop mark was met."""
        opts = self.options
        items: list[tuple[str, int, Mapping[str, Any]]] = []
        try:
            first = self._queue.get(timeout=opts.batch_interval_s)
        except queue.Empty:
            return items, False
        if first is _STOP:
            return items, True
        items.append(first)
        deadline = time.monotonic() + opts.batch_interval_s
        while len(items) < opts.batch_size:
            wait = deadline - time.monotonic()
            try:
                item = self._queue.get_nowait() if wait <= 0 else self._queue.get(timeout=wait)
            except queue.Empty:
                break
            if item is _STOP:
                return items, True
            items.append(item)
        return items, False

    def _run(self) -> None:
        link = _Link(self)
        link.try_open()
        retry_at = check_at = time.monotonic() + self.options.retry_s
        stopping = False
        while True:
            items, stop = self._take()
            stopping = stopping or stop
            if items:
                now = time.monotonic()
                if link.ready and now >= check_at:  # a closed viewer: the SDK may not tell
                    check_at = now + self.options.retry_s
                    link.check()
                    retry_at = now + self.options.retry_s
                if stopping and now > self._stop_at:
                    self._dropped_closed += len(items)
                else:
                    if not link.ready and now >= retry_at:
                        link.try_open()
                        retry_at = now + self.options.retry_s
                    if link.ready:
                        self._send(link, items)
                        if not link.ready:
                            retry_at = time.monotonic() + self.options.retry_s
                    else:
                        self._dropped_viewer += len(items)
            if stopping and self._queue.empty():
                break
        link.close(max(0.2, self._stop_at - time.monotonic()))

    def _send(self, link: _Link, items: list[tuple[str, int, Mapping[str, Any]]]) -> None:
        state = link.state
        assert state is not None
        by_topic: dict[str, list[tuple[int, Mapping[str, Any]]]] = defaultdict(list)
        for topic, gpst_ns, payload in items:
            by_topic[topic].append((int(gpst_ns), payload))
        # the wind first: the positions of the batch then use its mean direction
        topics = sorted(by_topic, key=lambda t: not t.startswith("/wind/"))
        for k, topic in enumerate(topics):
            rows = by_topic[topic]
            rows.sort(key=lambda r: r[0])
            before = self._shown + self._errors
            try:
                self._draw(state, topic, rows)
            except _StreamError as e:  # the stream refused: the rest of the batch is lost
                link.ready = False
                self._fail(f"viewer: {e}")
                done = self._shown + self._errors - before  # rows of this topic already drawn
                self._dropped_viewer += sum(len(by_topic[t]) for t in topics[k:]) - done
                self._batches += 1
                return
            time.sleep(0)  # let a waiting submit() have the GIL between topics
        try:
            state.rec.flush(timeout_sec=self.options.viewer_timeout_s)
        except Exception as e:  # the SDK's RuntimeError: the viewer did not take it in time
            link.ready = False
            self._fail(f"viewer: {e}")
        else:
            self._viewer_ok = True
        self._batches += 1

    def _draw(
        self, state: _LiveState, topic: str, rows: list[tuple[int, Mapping[str, Any]]]
    ) -> None:
        """Draw a topic's rows at once; if that fails, one by one, counting the bad ones."""
        try:
            state.draw(topic, rows)
        except _StreamError:
            raise
        except Exception as e:  # a malformed payload must not end the view
            if len(rows) == 1:
                self._errors += 1
                self._last_error = f"{topic}: {type(e).__name__}: {e}"
                return
            for row in rows:
                self._draw(state, topic, [row])
            return
        self._shown += len(rows)


class _StreamError(Exception):
    """The recording stream itself failed (not the payload being drawn)."""


class _Guarded:
    """A recording stream whose failures are told apart from the drawing code's."""

    def __init__(self, rec: RecordingLike) -> None:
        self.inner = rec

    def log(self, entity_path: str, entity: Any, *extra: Any, static: bool = False) -> None:
        try:
            self.inner.log(entity_path, entity, *extra, static=static)
        except Exception as e:
            raise _StreamError(f"{type(e).__name__}: {e}") from e

    def send_columns(self, entity_path: str, indexes: Any, columns: Any) -> None:
        try:
            self.inner.send_columns(entity_path, indexes=indexes, columns=columns)
        except Exception as e:
            raise _StreamError(f"{type(e).__name__}: {e}") from e

    def flush(self, *, timeout_sec: float = 1e38) -> None:
        self.inner.flush(timeout_sec=timeout_sec)


class _Link:
    """The drain thread's stream to the viewer: opened, re-opened after a failure, closed.

    A stream given by the caller is only ever retried. A stream the sink opened to a
    viewer (``connect`` or ``spawn``) is re-opened, under the same recording id, once
    the viewer's port answers again; a file or a served stream is opened once.
    """

    def __init__(self, sink: LiveViewSink) -> None:
        self.sink = sink
        self.rec: RecordingLike | None = None
        self.state: _LiveState | None = None
        self.ready = False
        self.url: str | None = None
        self.spawned = False  # a viewer is spawned at most once; afterwards only reconnected
        self.recording_id = uuid.uuid4()

    def _blueprint(self) -> Any:
        from datas.view.blueprint import flight_blueprint

        sink = self.sink
        return flight_blueprint(live=True, options=sink.options.view) if sink._blueprint else None

    def _start(self, rec: RecordingLike) -> None:
        sink = self.sink
        guarded = _Guarded(rec)
        if self.state is None:
            self.state = _LiveState(sink, guarded)
        else:
            self.state.rebind(guarded)
        self.rec = rec
        try:
            self.state.scene.log_static()
        except Exception as e:  # a dead viewer may refuse even this
            sink._fail(f"viewer: {type(e).__name__}: {e}")
            return
        self.ready = True

    def try_open(self) -> None:
        """(Re)open the stream; on failure ``ready`` stays False and the error is noted."""
        from datas.view.target import (
            close_recording,
            open_recording,
            viewer_reachable,
            viewer_url,
        )

        sink = self.sink
        if sink._recording is not None:
            if self.state is None:
                send = getattr(sink._recording, "send_blueprint", None)
                bp = self._blueprint()
                if send is not None and bp is not None:
                    try:
                        send(bp)
                    except Exception as e:
                        sink._fail(f"viewer: {type(e).__name__}: {e}")
                self._start(sink._recording)
            else:
                self.ready = True  # try the caller's stream again
            return
        target = sink._target
        assert target is not None
        kind = target.kind
        if self.rec is not None and kind in ("save", "serve"):
            self.ready = True  # opened once: never re-created (a file would be overwritten)
            return
        if kind == "spawn" and self.spawned and self.url is None:
            self.url = viewer_url(target.bind, target.port)  # spawn once; then only reconnect
        self.spawned = self.spawned or kind == "spawn"
        url = self.url or target.connect
        if url is not None and not viewer_reachable(url, timeout_s=0.3):
            sink._fail(f"no viewer answers at {url}")
            return
        if self.rec is not None:  # a viewer that went away: drop the stale stream
            stale: Any = self.rec
            self.rec = None
            close_recording(stale, target, timeout_s=0.1, check=False)
        where = target if url is None else ViewTarget(connect=url)
        try:
            rec, url = open_recording(
                where, sink._name, self._blueprint(), sink.options.view, self.recording_id
            )
        except DatasError as e:
            sink._fail(str(e))
            return
        if kind in ("connect", "spawn"):
            self.url = url
        self._start(rec)

    def check(self) -> None:
        """Whether the viewer's port still answers (a stream the sink opened to a viewer)."""
        from datas.view.target import viewer_reachable

        if self.url is not None and not viewer_reachable(self.url, timeout_s=0.3):
            self.ready = False
            self.sink._fail(f"the viewer at {self.url} went away")

    def close(self, timeout_s: float) -> None:
        """Flush and close a stream the sink opened (the caller's own stays open)."""
        from datas.view.target import close_recording

        sink = self.sink
        if self.rec is None or sink._target is None:
            return
        stream: Any = self.rec
        self.rec = None
        try:
            close_recording(stream, sink._target, timeout_s=timeout_s, check=False)
        except Exception as e:
            sink._last_error = f"{type(e).__name__}: {e}"


def _columns(payloads: list[Mapping[str, Any]], names: tuple[str, ...]) -> dict[str, Any]:
    """The fields ``names`` present in any payload, one value per payload (None if absent)."""
    out: dict[str, Any] = {}
    for n in names:
        if any(n in p for p in payloads):
            out[n] = np.asarray([p.get(n) for p in payloads], dtype=object)
    return out


class _LiveState:
    """What the drain thread remembers between batches."""

    def __init__(self, sink: LiveViewSink, rec: RecordingLike) -> None:
        self.sink = sink
        self.rec = rec
        self.options = sink.options
        self.scene = Scene(rec, sink._site, sink._aerostat, sink.options.view, sink._heights)
        self.metadata = {} if sink._site is None else {Site.RECORD: sink._site.to_record()}
        self.baseline_seen = False
        self.wind: dict[float, dict[str, deque[tuple[float, float]]]] = defaultdict(
            lambda: {"speed": deque(), "direction": deque()}
        )
        self.direction_deg: float | None = None
        self.wind_at_ns = -_WIND_EVERY_NS  # log time of the last mean-wind update

    def rebind(self, rec: RecordingLike) -> None:
        """Continue on a new stream (the history of the trail and the wind is kept)."""
        self.rec = rec
        self.scene.rebind(rec)

    # positions go through the analyses' own conversion (antenna -> CG from the winch)
    def _track(
        self, topic: str, rows: list[tuple[int, Mapping[str, Any]]], names: tuple[str, ...]
    ) -> tuple[np.ndarray, AerostatTrack]:
        log_ns = np.asarray([t for t, _ in rows], np.int64) + GPS_EPOCH_POSIX_NS
        payloads = [p for _, p in rows]
        columns = {
            n: pd.to_numeric(pd.Series([p.get(n) for p in payloads]), errors="coerce").to_numpy()
            for n in names
        }
        df = pd.DataFrame(columns, index=pd.DatetimeIndex(log_ns.view("M8[ns]"), name="gpst"))
        flight = Flight(Path("live"), {topic: df}, {}, self.metadata)
        track = aerostat_track(flight)
        src_s = (log_ns - GPS_EPOCH_POSIX_NS) / 1e9
        idx = np.clip(np.searchsorted(src_s, track.t_s), 0, len(log_ns) - 1)
        return log_ns[idx], track

    def _positions(
        self, topic: str, rows: list[tuple[int, Mapping[str, Any]]], names: tuple[str, ...]
    ) -> None:
        t, track = self._track(topic, rows, names)
        d = None
        if self.direction_deg is not None:
            d = np.full(len(track), self.direction_deg)
        self.scene.positions(t, track.east_m, track.north_m, track.up_m, d)

    def _mean_wind(self, last_log_ns: int) -> None:
        if last_log_ns - self.wind_at_ns < _WIND_EVERY_NS:
            return
        self.wind_at_ns = last_log_ns
        horizon = (last_log_ns - GPS_EPOCH_POSIX_NS) / 1e9 - self.options.mean_wind_window_s
        series = []
        for h, buf in sorted(self.wind.items()):
            for q in buf.values():
                while q and q[0][0] < horizon:
                    q.popleft()
            sp = np.asarray(buf["speed"], float).reshape(-1, 2)
            dr = np.asarray(buf["direction"], float).reshape(-1, 2)
            if len(sp):
                series.append(WindSeries(h, sp[:, 0], sp[:, 1], dr[:, 0], dr[:, 1]))
        ws = quiet_wind_stats(series) if series else None
        if ws is None or ws.direction_deg is None:
            return
        self.direction_deg = ws.direction_deg
        label = f"last {self.options.mean_wind_window_s:g} s: U10 {ws.u10_mps:.2f} m/s"
        label += f" from {ws.direction_deg:.0f} deg"
        self.scene.mean_wind(
            np.asarray([last_log_ns], np.int64),
            np.asarray([ws.u10_mps]),
            np.asarray([ws.direction_deg]),
            [label],
        )

    def draw(self, topic: str, rows: list[tuple[int, Mapping[str, Any]]]) -> None:
        """Draw one topic's readings of a batch (in time order)."""
        scene = self.scene
        log_ns = np.asarray([t for t, _ in rows], np.int64) + GPS_EPOCH_POSIX_NS
        payloads = [p for _, p in rows]
        if topic == "/dgps/rover_enu":
            self.baseline_seen = True
            self._positions(topic, rows, ("east_m", "north_m", "up_m"))
            scene.dgps_quality(log_ns, [p.get("quality") for p in payloads])
        elif topic in ("/gnss/rover/position", "/gnss/base/position"):
            receiver = topic.split("/")[2]
            cols = _columns(payloads, ("position_type", "solution_status", "num_sats"))
            scene.gnss(receiver, log_ns, cols)
            if receiver == "rover" and not self.baseline_seen and self.sink._site is not None:
                self._positions(topic, rows, ("lat_deg", "lon_deg", "height_m"))
        elif topic == "/loadcell/tension":
            scene.tension(log_ns, [p.get("tension_n") for p in payloads])
        elif topic.startswith("/wind/"):
            parts = topic.split("/")
            if len(parts) != 4 or not parts[2].endswith("m"):
                return
            h = float(parts[2][:-1])
            kind = parts[3]
            field = {"speed": "speed_mps", "direction": "direction_deg", "vertical": "w_mps"}
            if kind not in field:
                return
            values = [p.get(field[kind]) for p in payloads]
            fn = {
                "speed": scene.wind_speed,
                "direction": scene.wind_direction,
                "vertical": scene.wind_vertical,
            }[kind]
            fn(h, log_ns, values)
            if kind in ("speed", "direction"):
                q = self.wind[h][kind]
                for t, v in zip(log_ns, values, strict=True):
                    if isinstance(v, int | float) and np.isfinite(v):
                        q.append(((int(t) - GPS_EPOCH_POSIX_NS) / 1e9, float(v)))
                self._mean_wind(int(log_ns[-1]))
        elif topic == "/events":
            scene.events(log_ns, _columns(payloads, ("kind", "value", "text")))
        elif topic.startswith("/diagnostics/"):
            device = topic.removeprefix("/diagnostics/")
            names = ("connected", "messages", "text", "clock_locked", *paths.DIAGNOSTIC_QUANTITIES)
            scene.diagnostics(device, log_ns, _columns(payloads, names))
        elif topic == "/sim/truth" or topic.startswith("/sim/truth/"):
            scene.sim_truth(log_ns, _columns(payloads, ("nodes_m", "cg_m", "tension_n")))

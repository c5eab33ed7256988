"""Fake devices: a scripted in-memory transport, and fixture streams served on ptys and sockets.

* :class:`ScriptedTransport` - a :class:`~datas.drivers.transport.Transport` that returns
  given chunks, answers writes, and then goes silent or loses its link: reader tests without
  any operating-system resource.
* :class:`PtyDevice` and :class:`TcpDevice` - a recorded device stream
  (:class:`~datas.fixtures_format.FixtureDevice`) served as the real thing would be: a serial
  device on a pseudo-terminal pair (``os.openpty``; the recorder opens the slave's path,
  through a symlink, with pyserial), a SeriaLan port on a TCP socket bound to 127.0.0.1 (never
  another address). Each answers the recorder's start-up commands (``<OK`` by default), then
  plays the bytes at their recorded pace, ``speed`` times faster, from a common start
  (:meth:`ReplayDevice.begin`).

Faults (:class:`Fault`, :func:`parse_faults`) are injected at stated times of the fixture:

* ``unplug`` (serial): the pty is closed, as a USB adapter pulled out, and after
  ``duration_s`` a new pty appears at the same path (the symlink is moved);
* ``drop`` (tcp): the connection is closed; the listening socket stays, so the recorder can
  reconnect at once;
* ``silence`` (tcp): the connection goes silent without closing, as a half-open WLAN link; it
  stays dead, and a new connection is served;
* ``corrupt``: one byte in the body of each of the next ``count`` frames is flipped (their
  CRC fails);
* ``reboot`` (a NovAtel receiver, serial or tcp): the receiver restarts, as after a power
  glitch, its link untouched: for the first third of ``duration_s`` it sends nothing (it
  boots; those bytes are lost), for the second third its logs carry a cold-start time (time
  status UNKNOWN, GPS week 0, seconds since power-up), for the last third a coarse time
  :data:`REBOOT_COARSE_ERROR_S` early (status COARSE), with no position (INSUFFICIENT_OBS,
  NONE); then its time is FINESTEERING and right again. The frames are the fixture's own,
  their header (and CRC) rewritten;
* ``garbage``: ``count`` random bytes (fixed seed; 65536 by default, a few false frame
  headers claiming impossible lengths among them) are sent between two reads of the stream,
  as from a line hit by noise or a device spewing a buffer.

Two faults are the host's, not a device's (device ``host``); the replay injects them into
the recorder (:mod:`datas.recorder.replay`):

* ``clockstep``: the host's wall clock steps by ``duration_s`` (signed: ``clockstep:host@40+2``,
  ``clockstep:host@80-2``), as an NTP correction; the monotonic clock does not move;
* ``diskfull``: from then on the flight file's disk has no more room (writes fail with
  ``ENOSPC``).

A fixture's analog DAQ (a voltage capture) is served by :class:`DaqReplayDevice` behind the
:class:`~datas.drivers.daq.DaqBackend` interface the recorder uses for the real PMD-1208FS;
its faults: ``unplug`` (a USB error, then the device is gone for ``duration_s``) and
``silence`` (the scan stops delivering).

Each fault's effect is recorded as an :class:`Outage`: when it started, when the stream
resumed (the recorder reconnected and its start-up commands were answered), and exactly which
byte ranges of the fixture stream were never delivered, or were corrupted. While the link is
down, the fixture's bytes are lost, as they would be in the field.
"""

from __future__ import annotations

import errno
import math
import os
import re
import select
import socket
import struct
import threading
import time
from array import array
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from datas.drivers.daq import DaqBackend, DaqConfig
from datas.drivers.transport import LinkLostError
from datas.errors import ConfigError, DeviceError
from datas.fixtures_format import FixtureDaq, FixtureDevice

__all__ = [
    "FAULT_KINDS",
    "HOST",
    "HOST_FAULTS",
    "REBOOT_COARSE_ERROR_S",
    "DaqReplayDevice",
    "Fault",
    "Outage",
    "PtyDevice",
    "ReplayDevice",
    "ScriptedTransport",
    "TcpDevice",
    "garbage_bytes",
    "garbage_of",
    "parse_faults",
    "random_faults",
    "retime_frame",
]

FAULT_KINDS = (
    "unplug", "drop", "silence", "corrupt", "reboot", "garbage", "clockstep", "diskfull"
)  # fmt: skip
#: The pseudo-device of the host's own faults.
HOST = "host"
#: Fault kinds of the host (device :data:`HOST`), injected into the recorder by the replay.
HOST_FAULTS = ("clockstep", "diskfull")
#: How early the time of a rebooted receiver is while its time status is COARSE, s.
REBOOT_COARSE_ERROR_S = 3.0
_DEFAULT_DURATION = {"unplug": 2.0, "reboot": 4.0, "clockstep": 2.0}
_DEFAULT_COUNT = {"corrupt": 3, "garbage": 65536}
_FAULT = re.compile(
    r"^(?P<kind>[a-z]+):(?P<dev>[A-Za-z][A-Za-z0-9_-]*)@(?P<at>\d+(?:\.\d*)?)"
    r"(?:(?P<sign>[+-])(?P<dur>\d+(?:\.\d*)?))?(?:x(?P<n>\d+))?$"
)
_POSITION_IDS = frozenset({42, 47, 141, 241, 243, 244})  # BESTPOS PSRPOS RTKPOS *XYZ: status first
_TIME_UNKNOWN, _TIME_COARSE = 20, 100  # NovAtel time status values
_INSUFFICIENT_OBS, _POS_NONE = 1, 0
_HANDSHAKE_QUIET_S = 0.3  # no command for this long after connecting: streaming resumes
_DRAIN_S = 0.2  # longest wait for the recorder to read what is in flight before an unplug


# --------------------------------------------------------------------------- scripted


class ScriptedTransport:
    """An in-memory transport: given chunks, then silence or a lost link.

    Parameters
    ----------
    chunks : iterable of bytes
        Returned by successive reads, one each: chunk ``k`` not before ``k * interval`` s
        after the first read (a steady pace, whatever the sleeps' overshoot).
    replies : dict of bytes to bytes, optional
        Written command (without its CR LF) -> bytes the next read returns first.
    then : {"silence", "lost"}
        After the last chunk: reads return ``b""`` (after `timeout`), or raise
        :class:`~datas.drivers.transport.LinkLostError`.
    interval, timeout : float
        Seconds a read waits before a chunk, and before returning nothing.

    Examples
    --------
    >>> t = ScriptedTransport([b"abc", b"def"], replies={b"LOG X": b"<OK\\r\\n"}, timeout=0)
    >>> t.write(b"LOG X\\r\\n"), t.read(), t.read(), t.read(), t.read()
    (7, b'<OK\\r\\n', b'abc', b'def', b'')
    >>> t.written
    [b'LOG X\\r\\n']
    """

    def __init__(
        self,
        chunks: Iterable[bytes],
        *,
        replies: dict[bytes, bytes] | None = None,
        then: str = "silence",
        interval: float = 0.0,
        timeout: float = 0.01,
    ) -> None:
        if then not in ("silence", "lost"):
            raise ValueError(f"then must be 'silence' or 'lost', got {then!r}")
        self._chunks = deque(bytes(c) for c in chunks)
        self._replies = dict(replies or {})
        self._then = then
        self._interval = interval
        self._timeout = timeout
        self._pending: deque[bytes] = deque()
        self._start: float | None = None
        self._k = 0
        self.written: list[bytes] = []
        self.closed = False

    def read(self, size: int = 4096) -> bytes:
        if self.closed:
            raise LinkLostError("transport is closed")
        if self._pending:
            return self._pending.popleft()
        if self._chunks:
            now = time.monotonic()
            if self._start is None:
                self._start = now
            wait = self._start + self._k * self._interval - now
            if wait > 0:
                time.sleep(wait)
            self._k += 1
            return self._chunks.popleft()
        if self._then == "lost":
            raise LinkLostError("scripted link lost")
        if self._timeout:
            time.sleep(self._timeout)
        return b""

    def write(self, data: bytes) -> int:
        if self.closed:
            raise LinkLostError("transport is closed")
        self.written.append(bytes(data))
        reply = self._replies.get(bytes(data).rstrip(b"\r\n"))
        if reply:
            self._pending.append(reply)
        return len(data)

    def close(self) -> None:
        self.closed = True


# --------------------------------------------------------------------------- faults


@dataclass(frozen=True)
class Fault:
    """A fault to inject into a replayed device stream.

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_KINDS` (module docstring).
    device : str
        The device, or :data:`HOST` for ``clockstep`` and ``diskfull``.
    at_s : float
        When, s of fixture time from the start.
    duration_s : float
        ``unplug``: how long the device stays away, s (default 2); ``reboot``: how long the
        receiver takes to have a valid time again, s (default 4); ``clockstep``: the step of
        the host's wall clock, s, signed (default +2). Not given (NaN): the kind's default.
    count : int
        ``corrupt``: frames corrupted (default 3); ``garbage``: bytes sent (default 65536).
        Not given (0): the kind's default.
    """

    kind: str
    device: str
    at_s: float
    duration_s: float = math.nan
    count: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(
                f"fault kind must be one of {', '.join(FAULT_KINDS)}, got {self.kind!r}"
            )
        if math.isnan(self.duration_s):
            object.__setattr__(self, "duration_s", _DEFAULT_DURATION.get(self.kind, 2.0))
        if self.count == 0:
            object.__setattr__(self, "count", _DEFAULT_COUNT.get(self.kind, 3))
        host = self.kind in HOST_FAULTS
        if host != (self.device == HOST):
            raise ConfigError(
                f"fault {self}: {self.kind} is a fault of the host, write {self.kind}:{HOST}@S"
                if host
                else f"fault {self}: {HOST} has only the faults {', '.join(HOST_FAULTS)}"
            )
        dur_ok = self.duration_s != 0 if self.kind == "clockstep" else self.duration_s >= 0
        if not (self.at_s >= 0 and math.isfinite(self.duration_s) and dur_ok and self.count >= 1):
            raise ConfigError(
                f"fault {self}: times must be >= 0 (a clock step not 0) and count >= 1"
            )

    def __str__(self) -> str:
        extra = f"+{self.duration_s:g}" if self.kind in ("unplug", "reboot") else ""
        extra += f"{self.duration_s:+g}" if self.kind == "clockstep" else ""
        extra += f"x{self.count}" if self.kind in ("corrupt", "garbage") else ""
        return f"{self.kind}:{self.device}@{self.at_s:g}{extra}"


def parse_faults(spec: str) -> tuple[Fault, ...]:
    """Faults from ``KIND:DEVICE@SECONDS[+DURATION][xCOUNT]``, comma-separated.

    Examples
    --------
    >>> [str(f) for f in parse_faults("unplug:base@40+2, drop:rover@70, corrupt:rover@95x4")]
    ['unplug:base@40+2', 'drop:rover@70', 'corrupt:rover@95x4']
    >>> [str(f) for f in parse_faults("reboot:rover@30+4,garbage:rover@50,clockstep:host@60-2")]
    ['reboot:rover@30+4', 'garbage:rover@50x65536', 'clockstep:host@60-2']

    Raises
    ------
    ConfigError
        A part that does not parse (one line naming it).
    """
    out = []
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        m = _FAULT.match(part)
        if m is None:
            raise ConfigError(
                f"fault {part!r}: expected KIND:DEVICE@SECONDS[+DURATION][xCOUNT], "
                "e.g. unplug:base@40+2, drop:rover@70, silence:rover@100, corrupt:rover@120x5, "
                "reboot:rover@30+4, garbage:rover@50x65536, clockstep:host@60-2, "
                "diskfull:host@90"
            )
        kw: dict[str, float | int] = {}
        if m.group("dur") is not None:
            if m.group("sign") == "-" and m.group("kind") != "clockstep":
                raise ConfigError(f"fault {part!r}: only a clock step can be negative")
            kw["duration_s"] = float(m.group("sign") + m.group("dur"))
        if m.group("n") is not None:
            kw["count"] = int(m.group("n"))
        out.append(Fault(m.group("kind"), m.group("dev"), float(m.group("at")), **kw))  # type: ignore[arg-type]
    return tuple(sorted(out, key=lambda f: f.at_s))


@dataclass
class Outage:
    """What a fault (or a disconnection) did to a replayed stream.

    Attributes
    ----------
    device, kind : str
        The device (:data:`HOST` for the host's faults); the fault's kind, or
        ``"disconnected"`` when the recorder went away.
    start_s : float
        Fixture time the outage began, s.
    end_s : float or None
        Fixture time the stream resumed, s (None: it never did).
    lost : list of (int, int)
        Fixture stream byte ranges ``[start, end)`` never delivered.
    corrupted : list of int
        Stream offsets of the frames corrupted (``corrupt``), or of the frame a ``garbage``
        burst was sent before (a frame straddling that offset is cut by the burst).
    altered : list of (int, int)
        Stream byte ranges delivered changed (``reboot``: frames with a cold-start time).
    returned_s : float or None
        Fixture time the device was back (plugged in again, its time valid again, the burst
        over...), s: recording should resume from then. None: as ``end_s``.
    injected : int
        Bytes sent that are not the fixture's (``garbage``).
    lost_from_s : float or None
        Every reading arriving from this fixture time on may be lost (``diskfull``: the
        recording stops), s.
    """

    device: str
    kind: str
    start_s: float
    end_s: float | None = None
    lost: list[tuple[int, int]] = field(default_factory=list)
    corrupted: list[int] = field(default_factory=list)
    altered: list[tuple[int, int]] = field(default_factory=list)
    returned_s: float | None = None
    injected: int = 0
    lost_from_s: float | None = None

    @property
    def resume_s(self) -> float | None:
        """Fixture seconds from the fault to the stream resuming."""
        return None if self.end_s is None else self.end_s - self.start_s

    @property
    def back_s(self) -> float | None:
        """Fixture time the device was back (``returned_s``, else ``end_s``)."""
        return self.returned_s if self.returned_s is not None else self.end_s

    def add_lost(self, start: int, end: int) -> None:
        if end <= start:
            return
        if self.lost and self.lost[-1][1] == start:
            self.lost[-1] = (self.lost[-1][0], end)
        else:
            self.lost.append((start, end))

    def hits(self, start: int, end: int) -> bool:
        """Whether stream bytes ``[start, end)`` were lost or corrupted."""
        if any(a < end and start < b for a, b in self.lost):
            return True
        if any(a < end and start < b for a, b in self.altered):
            return True
        return any(start <= c < end for c in self.corrupted)

    def hits_time(self, arrival_s: float) -> bool:
        """Whether a reading arriving at fixture time `arrival_s` may be lost (``diskfull``)."""
        return self.lost_from_s is not None and arrival_s >= self.lost_from_s


def _novatel_frames(data: bytes) -> list[tuple[int, int]]:
    """(start, length) of the binary NovAtel frames in `data` (sync AA 44 12)."""
    out = []
    i = data.find(b"\xaa\x44\x12")
    while i >= 0 and i + 10 <= len(data):
        hlen = data[i + 3]
        (mlen,) = struct.unpack_from("<H", data, i + 8)
        n = hlen + mlen + 4
        if hlen >= 28 and i + n <= len(data):
            out.append((i, n))
            i = data.find(b"\xaa\x44\x12", i + n)
        else:
            i = data.find(b"\xaa\x44\x12", i + 1)
    return out


def retime_frame(
    frame: bytes | bytearray,
    week: int,
    ms: int,
    time_status: int | None = None,
    *,
    no_position: bool = False,
) -> bytes:
    """A binary NovAtel frame with its header's GPS week and milliseconds (and, optionally, its
    time status) replaced, its CRC recomputed; ``no_position`` also makes a position log say
    INSUFFICIENT_OBS, NONE (a receiver that has no fix)."""
    from datas.drivers.novatel_encode import novatel_crc32

    b = bytearray(frame)
    while ms < 0:
        week, ms = week - 1, ms + 604_800_000
    while ms >= 604_800_000:
        week, ms = week + 1, ms - 604_800_000
    if time_status is not None:
        b[13] = time_status
    struct.pack_into("<HI", b, 14, max(0, week), ms)
    if no_position and struct.unpack_from("<H", b, 4)[0] in _POSITION_IDS:
        struct.pack_into("<II", b, b[3], _INSUFFICIENT_OBS, _POS_NONE)
    struct.pack_into("<I", b, len(b) - 4, novatel_crc32(bytes(b[:-4])))
    return bytes(b)


def garbage_bytes(n: int, seed: int) -> bytes:
    """`n` random bytes (seeded), with a false NovAtel frame header claiming an impossible
    length every 16 KiB (what a parser must resynchronise after)."""
    rng = np.random.default_rng(seed)
    g = bytearray(rng.integers(0, 256, n, dtype=np.uint8).tobytes())
    for i in range(1000, n - 12, 16384):
        g[i : i + 10] = b"\xaa\x44\x12\x1c" + bytes([1, 0, 0x40, 0]) + struct.pack("<H", 60000)
    return bytes(g)


def garbage_of(f: Fault) -> bytes:
    """The bytes a ``garbage`` fault sends (seeded by its device and time)."""
    return garbage_bytes(f.count, (sum(f.device.encode()) << 20) + round(f.at_s * 1000))


def random_faults(
    fixture: Any,
    seed: int,
    *,
    start_s: float = 20.0,
    end_s: float | None = None,
    mean_gap_s: float = 150.0,
    min_gap_s: float = 45.0,
    host: bool = True,
) -> tuple[Fault, ...]:
    """Faults at random times (fixed `seed`) for every device of a fixture, for soak tests.

    Per device, faults come ``min_gap_s`` plus an exponential time of mean ``mean_gap_s``
    apart, from ``start_s`` to ``end_s`` (default: 10 s before the fixture's end), of the
    kinds the device can have: a serial receiver is unplugged, corrupted, rebooted or sent
    garbage; a TCP one also drops and goes silent; a load cell drops, goes silent (TCP) or
    is unplugged (serial), or is sent garbage; a DAQ is unplugged or goes silent. With
    `host`, the host's wall clock steps too (by 0.5 to 3 s, either way); never ``diskfull``
    (it ends the recording).
    """
    rng = np.random.default_rng(seed)
    end = (fixture.duration_s - 10.0) if end_s is None else end_s
    out: list[Fault] = []

    def times() -> list[float]:
        t = start_s + float(rng.exponential(mean_gap_s))
        ts = []
        while t < end:
            ts.append(round(t, 1))
            t += min_gap_s + float(rng.exponential(mean_gap_s))
        return ts

    for d in fixture.devices:
        if d.type == "novatel":
            kinds = ["unplug", "corrupt", "reboot", "garbage"] if d.kind == "serial" else [
                "drop", "silence", "corrupt", "reboot", "garbage"]  # fmt: skip
        else:
            kinds = ["unplug", "garbage"] if d.kind == "serial" else ["drop", "silence", "garbage"]
        for t in times():
            k = str(rng.choice(kinds))
            if k in ("unplug", "reboot"):
                out.append(Fault(k, d.name, t, round(float(rng.uniform(2.0, 5.0)), 1)))
            elif k == "corrupt":
                out.append(Fault(k, d.name, t, count=int(rng.integers(1, 6))))
            elif k == "garbage":
                out.append(Fault(k, d.name, t, count=int(rng.integers(1024, 65537))))
            else:
                out.append(Fault(k, d.name, t))
    for q in fixture.daqs:
        for t in times():
            if rng.random() < 0.5:
                out.append(Fault("unplug", q.name, t, round(float(rng.uniform(1.0, 3.0)), 1)))
            else:
                out.append(Fault("silence", q.name, t))
    if host:
        for t in times():
            step = float(rng.uniform(0.5, 3.0)) * (1 if rng.random() < 0.5 else -1)
            out.append(Fault("clockstep", HOST, t, round(step, 2)))
    return tuple(sorted(out, key=lambda f: (f.at_s, f.device)))


# --------------------------------------------------------------------------- replay devices


class ReplayDevice:
    """A fixture device served to the recorder: the common part of pty and TCP devices.

    Parameters
    ----------
    device : FixtureDevice
        The stream and its start-up replies.
    speed : float
        Play this many times faster than recorded.
    faults : iterable of Fault
        This device's faults.

    Notes
    -----
    One thread per device (:meth:`start`, :meth:`stop`). Before :meth:`begin` it only
    answers commands; afterwards it plays the stream on its timeline. Everything it reports
    (:attr:`outages`, :attr:`delivered`) is in fixture stream offsets and fixture seconds.
    """

    kind = "base"

    def __init__(
        self, device: FixtureDevice, *, speed: float = 1.0, faults: Iterable[Fault] = ()
    ) -> None:
        if not speed > 0:
            raise ConfigError(f"speed must be > 0, got {speed!r}")
        self.device = device
        self.speed = float(speed)
        self.faults = tuple(
            sorted((f for f in faults if f.device == device.name), key=lambda f: f.at_s)
        )
        for f in self.faults:
            self._check_fault(f)
            if f.kind == "reboot" and device.type != "novatel":
                raise ConfigError(f"fault {f}: only a NovAtel receiver reboots into a cold start")
        self._thread = threading.Thread(target=self._run, name=f"datas-fake-{device.name}")
        self._stop = threading.Event()
        self._begun = threading.Event()
        self.ready = threading.Event()  # a client is connected and its commands answered
        self.done = threading.Event()  # every chunk was delivered or lost
        self.error: BaseException | None = None
        self._t0 = 0.0
        self._out: deque[list] = deque()  # [offset or None, bytes]
        self._rx = bytearray()
        self._session_cmds = 0
        self._last_rx = 0.0
        self._connected_at: float | None = None
        self._streaming = False
        self._outage: Outage | None = None
        self.outages: list[Outage] = []
        self.commands: list[str] = []
        # (real monotonic s, stream offset end) of each write: compact, for long replays
        self._delivered_t = array("d")
        self._delivered_end = array("q")
        self.written_total = 0  # bytes written to clients, replies included
        self.lost_in_flight = 0  # bytes written but lost in the OS buffers at an unplug
        self.connections = 0
        self._frames = (
            _novatel_frames(device.data)
            if any(f.kind in ("corrupt", "reboot") for f in self.faults)
            else []
        )
        self._corrupt_at: dict[int, int] = {}  # flip position -> frame start
        self._patches: deque[tuple[int, bytes]] = deque()  # (offset, bytes) to send instead
        self._muted: list[tuple[int, int, Outage]] = []  # stream ranges a reboot never sends

    @property
    def delivered(self) -> list[tuple[float, int]]:
        """(real monotonic s, stream offset end) of each write of fixture bytes."""
        return list(zip(self._delivered_t, self._delivered_end, strict=True))

    # ---------------------------------------------------------------- public

    @property
    def url(self) -> str:
        """The pyserial URL the recorder opens."""
        raise NotImplementedError

    def start(self) -> None:
        self._open()
        self._thread.start()

    def begin(self, t0: float) -> None:
        """Start the timeline: chunk k is due at real ``t0 + arrival_k / speed``."""
        self._t0 = t0
        self._begun.set()

    def fixture_time(self, real: float | None = None) -> float:
        """Fixture seconds at real monotonic time `real` (now by default)."""
        r = time.monotonic() if real is None else real
        return (r - self._t0) * self.speed

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout)
        self._close_all()

    # ---------------------------------------------------------------- the loop

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as e:  # noqa: BLE001 - reported through .error
            self.error = e
        finally:
            self.done.set()

    def _loop(self) -> None:
        dev = self.device
        chunks = list(dev.chunks())
        k = 0
        faults = deque(self.faults)
        pending_returns: list[tuple[float, Fault]] = []  # (fixture s, unplug) to plug back
        while not self._stop.is_set():
            now = time.monotonic()
            self._poll_link(now)
            if self._begun.is_set():
                ft = self.fixture_time(now)
                while faults and faults[0].at_s <= ft:
                    f = faults.popleft()
                    self._inject(f, k, chunks)
                    if f.kind == "unplug":
                        pending_returns.append((f.at_s + f.duration_s, f))
                for item in list(pending_returns):
                    if item[0] <= ft:
                        pending_returns.remove(item)
                        self._plug_back()
                while k < len(chunks) and self._t0 + chunks[k][0] / 1e9 / self.speed <= now:
                    _, off, data = chunks[k]
                    self._deliver_chunk(off, data)
                    k += 1
                if k >= len(chunks) and not self._out and not self.done.is_set():
                    self.done.set()
            self._flush_out()
            timeout = 0.05
            if self._begun.is_set() and k < len(chunks):
                due = self._t0 + chunks[k][0] / 1e9 / self.speed
                timeout = min(timeout, max(0.0, due - time.monotonic()))
            self._wait(timeout)

    def _deliver_chunk(self, off: int, data: bytes) -> None:
        if self._muted:
            for a, b, o in self._muted:
                if a <= off < b:  # a rebooting receiver sends nothing
                    o.add_lost(off, off + len(data))
                    return
            self._muted = [m for m in self._muted if m[1] > off]
        if self._patches:
            data = self._patch(off, data)
        if not self._streaming:
            o = self._outage
            if o is None:
                o = self._outage = Outage(self.device.name, "disconnected", self.fixture_time())
                self.outages.append(o)
            o.add_lost(off, off + len(data))
            return
        if self._corrupt_at:
            buf = bytearray(data)
            for pos in [p for p in self._corrupt_at if off <= p < off + len(data)]:
                buf[pos - off] ^= 0xFF
                del self._corrupt_at[pos]
            data = bytes(buf)
        self._out.append([off, data])

    def _patch(self, off: int, data: bytes) -> bytes:
        """`data` (stream bytes from `off`) with the patches that overlap it applied."""
        buf = bytearray(data)
        end = off + len(data)
        p = self._patches
        for s, new in p:
            if s >= end:
                break
            lo, hi = max(s, off), min(s + len(new), end)
            if hi > lo:
                buf[lo - off : hi - off] = new[lo - s : hi - s]
        while p and p[0][0] + len(p[0][1]) <= end:
            p.popleft()
        return bytes(buf)

    def _reply(self, data: bytes) -> None:
        if data:
            self._out.append([None, data])

    def _flush_out(self) -> None:
        while self._out:
            off, data = self._out[0]
            try:
                n = self._send(data)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self._link_lost("write failed")
                return
            if n <= 0:
                return
            self.written_total += n
            if off is not None:
                self._delivered_t.append(time.monotonic())
                self._delivered_end.append(off + n)
            if n < len(data):
                self._out[0] = [None if off is None else off + n, data[n:]]
                return
            self._out.popleft()

    def _drop_out(self) -> None:
        """The link went down: whatever was not written yet is lost."""
        o = self._outage
        for off, data in self._out:
            if off is not None and o is not None:
                o.add_lost(off, off + len(data))
        self._out.clear()

    def _handle_rx(self, data: bytes) -> None:
        self._rx += data
        self._last_rx = time.monotonic()
        while True:
            m = re.search(rb"\r\n|\r|\n", self._rx)
            if m is None:
                if len(self._rx) > 4096:
                    self._rx.clear()
                return
            line = bytes(self._rx[: m.start()]).decode("ascii", "replace").strip()
            del self._rx[: m.end()]
            if not line:
                continue
            self.commands.append(line)
            self._session_cmds += 1
            self._reply(self.device.reply_to(line))

    def _on_connect(self, now: float) -> None:
        self.connections += 1
        self._connected_at = now
        self._last_rx = now
        self._session_cmds = 0
        self._rx.clear()
        self._streaming = False

    def _check_handshake(self, now: float) -> None:
        if self._streaming or self._connected_at is None:
            return
        n = len(self.device.commands)
        quiet = now - max(self._last_rx, self._connected_at) > _HANDSHAKE_QUIET_S
        if (self._session_cmds >= n and not self._out) or quiet:
            self._streaming = True
            self.ready.set()
            if self._outage is not None:
                if self._begun.is_set():
                    self._outage.end_s = self.fixture_time(now)
                self._outage = None

    def _link_lost(self, why: str) -> None:
        """The recorder's side went away (not a fault we injected)."""
        self._streaming = False
        self._connected_at = None
        if self._outage is None and self._begun.is_set() and not self.done.is_set():
            self._outage = Outage(self.device.name, "disconnected", self.fixture_time())
            self.outages.append(self._outage)
        self._drop_out()
        self._disconnect()

    def _inject(self, f: Fault, k: int, chunks: list[tuple[int, int, bytes]]) -> None:
        ft = self.fixture_time()
        pos = chunks[k][1] if k < len(chunks) else len(self.device.data)
        if f.kind == "reboot":
            self._reboot(f, pos)
            return
        if f.kind == "garbage":
            o = Outage(self.device.name, "garbage", f.at_s, f.at_s, corrupted=[pos])
            o.returned_s = f.at_s
            if self._streaming:  # sent between two reads; with the link down, nobody hears it
                self._out.append([None, garbage_of(f)])
                o.injected = f.count
            self.outages.append(o)
            return
        if f.kind == "corrupt":
            o = Outage(self.device.name, "corrupt", f.at_s, f.at_s)
            frames = [fr for fr in self._frames if fr[0] >= pos][: f.count]
            if not frames:  # not a NovAtel stream: flip bytes 50 apart
                frames = [
                    (pos + 50 * i, 1)
                    for i in range(f.count)
                    if pos + 50 * i < len(self.device.data)
                ]
            for start, n in frames:
                flip = start + min(28 + max(0, (n - 32) // 2), n - 1)
                self._corrupt_at[flip] = start
                o.corrupted.append(start)
            self.outages.append(o)
            return
        o = Outage(self.device.name, f.kind, ft)
        # back at once after a drop or a silence (the port listens); an unplug, later
        o.returned_s = f.at_s + (f.duration_s if f.kind == "unplug" else 0.0)
        if self._outage is not None:  # already down: the new fault extends the outage
            self._outage.kind += f"+{f.kind}"
            return
        self._outage = o
        self.outages.append(o)
        self._streaming = False
        self._fault_down(f)

    def _reboot(self, f: Fault, pos: int) -> None:
        """Mute the receiver while it boots, then rewrite its frames' time (docstring)."""
        dev = self.device
        arr = dev.arrival_ns
        starts = dev.starts

        def offset_at(t_s: float) -> int:
            j = int(np.searchsorted(arr, round(t_s * 1e9), side="left"))
            return int(starts[j]) if j < len(arr) else len(dev.data)

        third = f.duration_s / 3
        boot_end = max(pos, offset_at(f.at_s + third))
        unknown_end = max(boot_end, offset_at(f.at_s + 2 * third))
        end = max(unknown_end, offset_at(f.at_s + f.duration_s))
        o = Outage(dev.name, "reboot", f.at_s, f.at_s + f.duration_s)
        o.returned_s = f.at_s + f.duration_s
        self._muted.append((pos, boot_end, o))
        for start, n in self._frames:
            if start < boot_end or start >= end:
                continue
            frame = dev.data[start : start + n]
            week, ms = struct.unpack_from("<HI", frame, 14)
            if start < unknown_end:  # no time at all: seconds since power-up, week 0
                since = dev.arrival_of(start) / 1e9 - f.at_s
                new = retime_frame(frame, 0, round(since * 1000), _TIME_UNKNOWN, no_position=True)
            else:  # a coarse time, early
                early = round(REBOOT_COARSE_ERROR_S * 1000)
                new = retime_frame(frame, week, ms - early, _TIME_COARSE, no_position=True)
            self._patches.append((start, new))
            o.altered.append((start, start + n))
        self.outages.append(o)

    # ---------------------------------------------------------------- backend

    def _check_fault(self, f: Fault) -> None:
        pass

    def _open(self) -> None:
        raise NotImplementedError

    def _poll_link(self, now: float) -> None:
        raise NotImplementedError

    def _send(self, data: bytes) -> int:
        raise NotImplementedError

    def _wait(self, timeout: float) -> None:
        raise NotImplementedError

    def _disconnect(self) -> None:
        raise NotImplementedError

    def _fault_down(self, f: Fault) -> None:
        raise NotImplementedError

    def _plug_back(self) -> None:
        pass

    def _close_all(self) -> None:
        raise NotImplementedError


class PtyDevice(ReplayDevice):
    """A serial device served on a pty pair, at a stable path (a symlink to the slave).

    Parameters
    ----------
    device : FixtureDevice
    link : Path
        The path the recorder opens (a symlink to the current pty's slave).
    speed, faults
        As in :class:`ReplayDevice`. Faults: ``unplug``, ``corrupt``, ``reboot``, ``garbage``.
    """

    kind = "serial"

    def __init__(self, device: FixtureDevice, link: str | os.PathLike[str], **kw: Any) -> None:
        self.link = Path(link)
        self._master: int | None = None
        self._slave_name = ""
        self._was_open = False
        super().__init__(device, **kw)

    def _check_fault(self, f: Fault) -> None:
        if f.kind not in ("unplug", "corrupt", "reboot", "garbage"):
            raise ConfigError(
                f"fault {f}: a serial device can be unplugged, corrupted, rebooted or sent "
                f"garbage, not {f.kind}"
            )

    @property
    def url(self) -> str:
        return str(self.link)

    def _open(self) -> None:
        m, s = os.openpty()
        import tty  # POSIX only: imported here so that the module loads everywhere

        tty.setraw(m)
        self._slave_name = os.ttyname(s)
        os.close(s)
        os.set_blocking(m, False)
        self._master = m
        self._was_open = False
        tmp = self.link.with_name(self.link.name + ".new")
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        os.symlink(self._slave_name, tmp)
        os.replace(tmp, self.link)

    def _slave_open(self) -> bool:
        m = self._master
        if m is None:
            return False
        p = select.poll()
        p.register(m, select.POLLHUP)
        return not any(ev & select.POLLHUP for _, ev in p.poll(0))

    def _poll_link(self, now: float) -> None:
        if self._master is None:
            return
        is_open = self._slave_open()
        if is_open and not self._was_open:
            self._on_connect(now)
        elif not is_open and self._was_open:
            self._link_lost("the recorder closed the port")
        self._was_open = is_open
        if is_open:
            try:
                while True:
                    data = os.read(self._master, 4096)
                    if not data:
                        break
                    self._handle_rx(data)
            except (BlockingIOError, InterruptedError):
                pass
            except OSError as e:
                if e.errno != errno.EIO:
                    raise
            self._check_handshake(now)

    def _send(self, data: bytes) -> int:
        if self._master is None or not self._was_open:
            raise BlockingIOError
        return os.write(self._master, data)

    def _wait(self, timeout: float) -> None:
        if self._master is None or not self._was_open:
            self._stop.wait(timeout)
            return
        want_w = [self._master] if self._out else []
        select.select([self._master], want_w, [], timeout)

    def _disconnect(self) -> None:
        self._was_open = False

    def _fault_down(self, f: Fault) -> None:
        # unplug: the path disappears, what is in flight is read or lost, the pty closes
        try:
            self.link.unlink()
        except FileNotFoundError:
            pass
        end = time.monotonic() + _DRAIN_S
        while self._out and time.monotonic() < end:
            self._flush_out()
            time.sleep(0.002)
        self._drop_out()
        unread = self._unread(end)
        if unread and self._outage is not None:
            last = self._delivered_end[-1] if self._delivered_end else 0
            self._outage.add_lost(max(0, last - unread), last)
            self.lost_in_flight += unread
        if self._master is not None:
            os.close(self._master)
            self._master = None
        self._was_open = False
        self._connected_at = None

    def _unread(self, deadline: float) -> int:
        """Bytes still waiting in the slave's input queue, after waiting up to `deadline`."""
        import fcntl
        import termios

        try:
            fd = os.open(self._slave_name, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return 0
        try:
            buf = struct.pack("i", 0)
            while True:
                n = struct.unpack("i", fcntl.ioctl(fd, termios.FIONREAD, buf))[0]
                if n == 0 or time.monotonic() >= deadline:
                    return n
                time.sleep(0.002)
        finally:
            os.close(fd)

    def _plug_back(self) -> None:
        self._open()

    def _close_all(self) -> None:
        if self._master is not None:
            os.close(self._master)
            self._master = None
        try:
            if self.link.is_symlink():
                self.link.unlink()
        except OSError:
            pass


class TcpDevice(ReplayDevice):
    """A SeriaLan port served on a TCP socket bound to 127.0.0.1.

    Parameters
    ----------
    device : FixtureDevice
    port : int
        0 picks a free one (see :attr:`port`).
    speed, faults
        As in :class:`ReplayDevice`. Faults: ``drop``, ``silence``, ``corrupt``, ``reboot``,
        ``garbage``.
    """

    kind = "tcp"

    def __init__(self, device: FixtureDevice, port: int = 0, **kw: Any) -> None:
        self._want_port = int(port)
        self._listen: socket.socket | None = None
        self._client: socket.socket | None = None
        self._dead: list[socket.socket] = []  # silenced connections, held open
        super().__init__(device, **kw)

    def _check_fault(self, f: Fault) -> None:
        if f.kind not in ("drop", "silence", "corrupt", "reboot", "garbage"):
            raise ConfigError(
                f"fault {f}: a TCP device can drop, go silent, be corrupted, reboot or be sent "
                f"garbage, not {f.kind}"
            )

    @property
    def port(self) -> int:
        assert self._listen is not None
        return int(self._listen.getsockname()[1])

    @property
    def url(self) -> str:
        return f"socket://127.0.0.1:{self.port}"

    def _open(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", self._want_port))
        s.listen(4)
        s.setblocking(False)
        self._listen = s

    def _poll_link(self, now: float) -> None:
        assert self._listen is not None
        try:
            c, _ = self._listen.accept()
        except (BlockingIOError, InterruptedError):
            c = None
        if c is not None:
            c.setblocking(False)
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if self._client is not None:  # a silenced link is replaced, or a second client
                self._dead.append(self._client)
                self._drop_out()
            self._client = c
            self._on_connect(now)
        for d in list(self._dead):  # discard what the dead links still send; notice closes
            try:
                if d.recv(4096) == b"":
                    self._dead.remove(d)
                    d.close()
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._dead.remove(d)
                d.close()
        if self._client is not None:
            try:
                while True:
                    data = self._client.recv(4096)
                    if not data:
                        self._link_lost("the recorder closed the connection")
                        return
                    self._handle_rx(data)
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._link_lost("connection reset")
                return
            self._check_handshake(now)

    def _send(self, data: bytes) -> int:
        if self._client is None or (not self._streaming and self._connected_at is None):
            raise BlockingIOError
        return self._client.send(data)

    def _wait(self, timeout: float) -> None:
        rs = [s for s in (self._listen, self._client, *self._dead) if s is not None]
        ws = [self._client] if self._client is not None and self._out else []
        select.select(rs, ws, [], timeout)

    def _disconnect(self) -> None:
        c, self._client = self._client, None
        if c is not None:
            try:
                c.close()
            except OSError:
                pass

    def _fault_down(self, f: Fault) -> None:
        self._drop_out()
        c, self._client = self._client, None
        self._connected_at = None
        if c is None:
            return
        if f.kind == "silence":
            self._dead.append(c)  # open, but nothing more is sent or answered
            return
        try:
            c.shutdown(socket.SHUT_WR)  # what was sent is delivered, then end of stream
        except OSError:
            pass
        self._dead.append(c)  # closed once the recorder closes its side

    def _close_all(self) -> None:
        for s in (self._client, *self._dead, self._listen):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self._client = None
        self._dead = []
        self._listen = None


# --------------------------------------------------------------------------- the DAQ


class DaqReplayDevice:
    """A fixture's voltage capture served as a DAQ: the device side of a replayed DAQ.

    The recorder gets its backends from :meth:`backend` (its ``daq_factory``): each one opened
    is the device plugged in, each scan started is a new scan, as on the real PMD-1208FS. Once
    :meth:`begin` set the timeline, capture column ``c`` is sampled at fixture time
    ``device.time_of(c)`` and its block is handed over when its last sample has been taken
    (real time ``t0 + time / speed``); a scan started later begins with the column due then
    (the wind went on blowing while the DAQ was away), its sample indices from 0.

    Faults (:class:`Fault`): ``unplug`` (the scan fails with a USB error at ``at_s`` and the
    device cannot be opened for ``duration_s``), ``silence`` (the running scan stops
    delivering, as a stalled USB pipe; a scan started afterwards works). Every column never
    handed over is in an :class:`Outage`'s ``lost`` ranges (capture columns, not bytes).

    Parameters
    ----------
    device : FixtureDaq
        The capture and its start.
    speed : float
        Play this many times faster than recorded.
    faults : iterable of Fault
        This device's faults.
    """

    kind = "daq"

    def __init__(
        self, device: FixtureDaq, *, speed: float = 1.0, faults: Iterable[Fault] = ()
    ) -> None:
        if not speed > 0:
            raise ConfigError(f"speed must be > 0, got {speed!r}")
        self.device = device
        self.speed = float(speed)
        self.faults = tuple(
            sorted((f for f in faults if f.device == device.name), key=lambda f: f.at_s)
        )
        for f in self.faults:
            if f.kind not in ("unplug", "silence"):
                raise ConfigError(f"fault {f}: a DAQ can be unplugged or go silent, not {f.kind}")
        self.ready = threading.Event()  # a scan is running
        self.done = threading.Event()  # every column was handed over or lost
        self.error: BaseException | None = None
        self._lock = threading.RLock()
        self._begun = threading.Event()
        self._t0 = 0.0
        self._fired = 0  # faults whose time has come
        self._session = 0  # id of the scan now allowed to run (a fault kills the current one)
        self._killed: dict[int, str] = {}  # scan id -> the fault that ended it
        self.next_column = 0  # first capture column not handed over yet
        self.outages: list[Outage] = []
        self._outage: Outage | None = None
        self.connections = 0
        self.scans = 0
        self.scan_starts: list[int] = []  # capture column of each scan's index 0
        self.rng = np.random.default_rng(sum(device.name.encode()))  # USB latencies

    @property
    def name(self) -> str:
        return self.device.name

    @property
    def url(self) -> str:
        return f"daq://fake/{self.device.name}"

    def start(self) -> None:
        """Nothing to start: the device acts when the recorder calls its backend."""

    def stop(self, timeout: float = 5.0) -> None:
        """Nothing runs; an outage still open never ended."""

    def begin(self, t0: float) -> None:
        """Start the timeline at real monotonic ``t0``."""
        with self._lock:
            self._t0 = t0
            self._begun.set()

    @property
    def begun(self) -> bool:
        return self._begun.is_set()

    def fixture_time(self, real: float | None = None) -> float:
        r = time.monotonic() if real is None else real
        return (r - self._t0) * self.speed

    def real_time(self, fixture_s: float) -> float:
        return self._t0 + fixture_s / self.speed

    def backend(self, *_: object) -> DaqBackend:
        """A new backend on this device (the recorder's ``daq_factory``)."""
        return _ReplayDaqBackend(self)

    # ---------------------------------------------------------------- state

    def _unplugged(self, ft: float) -> Fault | None:
        for f in self.faults:
            if f.kind == "unplug" and f.at_s <= ft < f.at_s + f.duration_s:
                return f
        return None

    def _fire(self, ft: float) -> None:
        """Apply the faults whose time has come (outages start; a silence kills the scan)."""
        while self._fired < len(self.faults) and self.faults[self._fired].at_s <= ft:
            f = self.faults[self._fired]
            self._fired += 1
            if self._outage is not None:  # already down: the fault extends the outage
                self._outage.kind += f"+{f.kind}"
            else:
                self._outage = Outage(self.device.name, f.kind, f.at_s)
                self._outage.returned_s = f.at_s + (f.duration_s if f.kind == "unplug" else 0.0)
                self.outages.append(self._outage)
            self._killed.setdefault(self._session, f.kind)
            self._session += 1  # the running scan is dead either way

    def _open(self) -> None:
        with self._lock:
            ft = self.fixture_time() if self.begun else 0.0
            self._fire(ft)
            f = self._unplugged(ft) if self.begun else None
            if f is not None:
                raise DeviceError(
                    f"fake DAQ {self.device.name}: not found (unplugged at {f.at_s:g} s)"
                )
            self.connections += 1

    def _start_scan(self) -> tuple[int, int]:
        """(scan id, first column) of a new scan."""
        with self._lock:
            self.scans += 1
            if not self.begun:
                c0 = self.next_column
            else:
                ft = self.fixture_time()
                self._fire(ft)
                c0 = max(self.next_column, math.ceil(self.device.column_at(ft) - 1e-9))
                c0 = min(c0, self.device.n)
            if c0 > self.next_column:
                o = self._outage
                if o is None:
                    o = self._outage = Outage(self.device.name, "disconnected", self.fixture_time())
                    self.outages.append(o)
                o.add_lost(self.next_column, c0)
                self.next_column = c0
            self.scan_starts.append(c0)
            self.ready.set()
            return self._session, c0

    def _take(self, scan: int, col: int, n: int) -> str | None:
        """Hand over columns [col, col + n) of scan `scan`: None, or why they cannot be."""
        with self._lock:
            if not self.begun:
                return "wait"
            ft_due = self.device.time_of(col + n - 1)
            self._fire(ft_due)
            if self._unplugged(ft_due) is not None:
                return "unplugged"
            if scan != self._session:
                return "unplugged" if self._killed.get(scan) == "unplug" else "silent"
            if self._outage is not None:
                self._outage.end_s = self.fixture_time()
                self._outage = None
            self.next_column = col + n
            if self.next_column >= self.device.n:
                self.done.set()
            return None

    def poll(self) -> None:
        """Apply the faults due; mark the capture played out once it was all handed over, or
        its end has passed while no scan was taking it."""
        with self._lock:
            if not self.begun or self.done.is_set():
                return
            ft = self.fixture_time()
            self._fire(ft)
            if ft > self.device.duration_s + 0.5 and self._outage is not None:
                self.finish()

    def finish(self) -> None:
        """The replay ends: columns not handed over yet are lost (an outage ``"end"``)."""
        with self._lock:
            if self.next_column < self.device.n:
                o = self._outage
                if o is None:
                    o = self._outage = Outage(self.device.name, "end", self.fixture_time())
                    self.outages.append(o)
                o.add_lost(self.next_column, self.device.n)
                self.next_column = self.device.n
            self.done.set()


class _ReplayDaqBackend(DaqBackend):
    """The recorder's side of a :class:`DaqReplayDevice` (a :class:`DaqBackend`)."""

    name: ClassVar[str] = "fake"

    def __init__(self, dev: DaqReplayDevice) -> None:
        super().__init__()
        self._dev = dev
        self._scan = -1
        self._c0 = 0  # capture column of this scan's index 0
        self._col = 0  # next column to hand over

    def _open(self, config: DaqConfig) -> float:
        cap = self._dev.device.capture
        if tuple(config.names) != tuple(cap.channels):
            raise ConfigError(
                f"fake DAQ {self._dev.name}: the capture's channels {cap.channels} are not the "
                f"configured scan {config.names}"
            )
        if abs(config.rate_hz - cap.rate_hz) > 1e-6 * cap.rate_hz:
            raise ConfigError(
                f"fake DAQ {self._dev.name}: the capture is at {cap.rate_hz:g} Hz, the "
                f"configuration asks {config.rate_hz:g} Hz"
            )
        self._dev._open()
        return float(cap.rate_hz)

    def _start(self) -> None:
        self._scan, self._c0 = self._dev._start_scan()
        self._col = self._c0

    def _read(
        self, timeout: float | None
    ) -> tuple[int, NDArray[np.float64], tuple[float, int] | None]:
        dev = self._dev
        cap = dev.device.capture
        nch = cap.volts.shape[0]
        empty = (self._col - self._c0, np.empty((nch, 0)), None)
        wait = 0.05 if timeout is None else float(timeout)
        n = min(self.config.block_len, cap.n - self._col)
        if not dev.begun or n <= 0:
            time.sleep(wait)
            return empty
        due = dev.real_time(dev.device.time_of(self._col + n - 1))
        left = due - time.monotonic()
        if left > wait:
            time.sleep(wait)
            return empty
        if left > 0:
            time.sleep(left)
        why = dev._take(self._scan, self._col, n)
        if why == "unplugged":
            raise DeviceError(f"fake DAQ {dev.name}: USB error (device unplugged)")
        if why is not None:
            time.sleep(wait)
            return empty
        first = self._col
        self._col += n
        volts = np.array(cap.volts[:, first : first + n])
        # when the block reached the host, as a real backend's USB thread stamps it: the last
        # sample's time plus a USB latency (0.5 ms + exponential 1 ms), however late the
        # recorder reads it
        lat = (0.0005 + dev.rng.exponential(0.001)) / dev.speed
        arrival = round((due + lat) * 1e9)
        return first - self._c0, volts, (float(first + n - 1 - self._c0), arrival)

    def _stop(self) -> None:
        pass

    def _close(self) -> None:
        pass

"""Parser adapters: what the reader thread needs of each device type, from its pure parser.

A reader thread feeds the bytes it reads to its device's adapter and gets back *decoded
items*, each with ``offset``, the stream position of its first byte (for stamping it with the
arrival of that byte):

* :class:`GnssFix` - a position log, stamped with the receiver's own GPST;
* :class:`GnssLog` - any other receiver log (RANGE, ephemerides): not decoded into the flight
  file (its bytes are on ``/raw/<device>``), but its arrival teaches the clock;
* :class:`HostReading` - a reading of a host-stamped instrument (load cell, anemometer), to be
  stamped by the disciplined host clock;
* :class:`Reply` - a reply to a start-up command (``<OK``, ``<ERROR:...``).

Adapters are pure like the parsers they wrap (no thread, no clock). Byte device types:
``novatel`` (:class:`NovatelAdapter`, on :class:`datas.drivers.novatel.NovatelParser`),
``sy016`` (:class:`Sy016Adapter`, the load cell's conditioner, on
:class:`datas.drivers.sy016.Sy016Parser`) and ``line`` (:class:`LineAdapter`, the example hook
for host-stamped instruments: one reading per text line, the first number in it scaled into
one payload field). Other instruments add their parser in ``datas/drivers/`` and an adapter
here, keyed in :func:`make_adapter`. (A ``daq`` device is no byte stream: its reader is
:mod:`datas.recorder.daq_reader`.)
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeAlias

from datas.drivers.novatel import NovatelMessage, NovatelParser, NovatelPosition, NovatelResponse
from datas.drivers.sy016 import Sy016Config, Sy016Parser, Sy016Reading
from datas.errors import ConfigError
from datas.gpstime import week_tow_to_gpst_ns
from datas.recorder.config import DeviceConfig

__all__ = [
    "DeviceAdapter",
    "Decoded",
    "GnssFix",
    "GnssLog",
    "HostReading",
    "LineAdapter",
    "LineParser",
    "NovatelAdapter",
    "Reply",
    "Sy016Adapter",
    "TextLine",
    "VALID_TIME_STATUS",
    "make_adapter",
]

#: NovAtel time statuses whose GPST is good enough to discipline the clock (FINE or better).
VALID_TIME_STATUS = frozenset({"FINE", "FINEBACKUPSTEERING", "FINESTEERING", "SATTIME"})


@dataclass(frozen=True, slots=True)
class GnssFix:
    """A position, stamped with the receiver's GPST.

    Attributes
    ----------
    offset : int
        Stream position of its first byte.
    gpst_ns : int
        GPST of the solution (header week and time of week), ns.
    time_valid : bool
        The header's time status is FINE or better (:data:`VALID_TIME_STATUS`).
    payload : dict
        The ``datas.GnssPosition`` payload (receiver's ``gps_week``, ``tow_s``).
    summary : str
        Short text for the status screen.
    time_status : str
        The header's time status (``"FINESTEERING"``, ``"UNKNOWN"``...).
    """

    offset: int
    gpst_ns: int
    time_valid: bool
    payload: dict[str, Any] = field(repr=False)
    summary: str = ""
    time_status: str = ""


@dataclass(frozen=True, slots=True)
class GnssLog:
    """Another receiver log: its arrival teaches the clock; its bytes are on ``/raw``.

    Attributes
    ----------
    offset : int
        Stream position of its first byte.
    gpst_ns : int
        GPST of its header, ns.
    time_valid : bool
        As in :class:`GnssFix`.
    name : str
        Log name (``"RANGE"``).
    """

    offset: int
    gpst_ns: int
    time_valid: bool
    name: str


@dataclass(frozen=True, slots=True)
class HostReading:
    """A reading of a host-stamped instrument.

    Attributes
    ----------
    offset : int
        Stream position of its first byte.
    payload : dict
        The message payload, without ``gps_week``/``tow_s`` (the writer fills them).
    summary : str
        Short text for the status screen.
    """

    offset: int
    payload: dict[str, Any] = field(repr=False)
    summary: str = ""


@dataclass(frozen=True, slots=True)
class Reply:
    """A reply to a command.

    Attributes
    ----------
    offset : int
        Stream position of its first byte.
    ok : bool
        ``<OK``.
    text : str
        The reply (``"OK"``, ``"ERROR:Invalid Message. Field = BESTGPSB"``).
    """

    offset: int
    ok: bool
    text: str


Decoded: TypeAlias = GnssFix | GnssLog | HostReading | Reply


class DeviceAdapter(Protocol):
    """What a reader thread needs of a device type."""

    #: Whether the device answers each start-up command (then replies are checked).
    checks_replies: bool

    def feed(self, data: bytes) -> list[Decoded]:
        """Decoded items completed by `data`, in stream order."""
        ...

    def flush(self) -> list[Decoded]:
        """End of stream (link lost): items still held; counts frames cut off."""
        ...

    @property
    def messages(self) -> int:
        """Readings decoded (replies excluded)."""
        ...

    @property
    def bad_frames(self) -> int:
        """Frames that failed (CRC, framing, cut off by the end of the stream)."""
        ...


# --------------------------------------------------------------------------- NovAtel


class NovatelAdapter:
    """A NovAtel receiver (:class:`~datas.drivers.novatel.NovatelParser`).

    Parameters
    ----------
    parser : NovatelParser, optional
        A new one by default.
    """

    checks_replies = True

    def __init__(self, parser: NovatelParser | None = None) -> None:
        self._parser = parser or NovatelParser()
        self._messages = 0

    @property
    def parser(self) -> NovatelParser:
        return self._parser

    def feed(self, data: bytes) -> list[Decoded]:
        return self._convert(self._parser.feed(data))

    def flush(self) -> list[Decoded]:
        return self._convert(self._parser.flush())

    @property
    def messages(self) -> int:
        return self._messages

    @property
    def bad_frames(self) -> int:
        s = self._parser.stats
        return s.bad_frames + s.truncated_frames

    @property
    def truncated_frames(self) -> int:
        return self._parser.stats.truncated_frames

    @property
    def skipped_bytes(self) -> int:
        """Bytes outside every frame (line ends, prompts, bad frames, garbage)."""
        return self._parser.stats.unknown_bytes

    def _convert(self, readings: list[Any]) -> list[Decoded]:
        out: list[Decoded] = []
        for r in readings:
            if isinstance(r, NovatelPosition):
                self._messages += 1
                out.append(
                    GnssFix(
                        r.offset,
                        week_tow_to_gpst_ns(r.gps_week, r.tow_s),
                        r.time_status in VALID_TIME_STATUS,
                        r.to_gnss_position(),
                        f"{r.lat_deg:.6f} {r.lon_deg:.6f} {r.height_m:.1f} m {r.position_type}",
                        r.time_status,
                    )
                )
            elif isinstance(r, NovatelMessage):
                self._messages += 1
                if r.gps_week > 0:
                    out.append(
                        GnssLog(
                            r.offset,
                            week_tow_to_gpst_ns(r.gps_week, r.tow_s),
                            r.time_status in VALID_TIME_STATUS,
                            r.message,
                        )
                    )
            elif isinstance(r, NovatelResponse) and r.kind == "response":
                out.append(Reply(r.offset, r.ok, r.text))
        return out


# --------------------------------------------------------------------------- text lines


@dataclass(frozen=True, slots=True)
class TextLine:
    """One line of a text stream: its first byte's stream position and its text (no EOL)."""

    offset: int
    text: str


class LineParser:
    """Split a byte stream into text lines (LF, CR LF or CR ends a line). Pure.

    Parameters
    ----------
    max_line : int
        A longer run without a line end is cut and counted in :attr:`overlong`.

    Examples
    --------
    >>> p = LineParser()
    >>> p.feed(b"+0160.5\\r\\n+01"), p.feed(b"61.0\\r\\n")
    ([TextLine(offset=0, text='+0160.5')], [TextLine(offset=9, text='+0161.0')])
    """

    def __init__(self, max_line: int = 1024) -> None:
        self._buf = bytearray()
        self._start = 0  # stream offset of _buf[0]
        self._max = int(max_line)
        self._skip_lf = False
        self.overlong = 0

    def feed(self, data: bytes) -> list[TextLine]:
        out: list[TextLine] = []
        for b in bytes(data):
            if self._skip_lf:
                self._skip_lf = False
                if b == 0x0A:
                    self._start += 1
                    continue
            if b in (0x0A, 0x0D):
                self._emit(out)
                self._start += 1  # the line end itself
                self._skip_lf = b == 0x0D
                continue
            self._buf.append(b)
            if len(self._buf) >= self._max:
                self.overlong += 1
                self._emit(out)
        return out

    def flush(self) -> list[TextLine]:
        out: list[TextLine] = []
        self._emit(out)
        return out

    def _emit(self, out: list[TextLine]) -> None:
        if self._buf:
            text = self._buf.decode("ascii", errors="replace").strip()
            if text:
                out.append(TextLine(self._start, text))
        self._start += len(self._buf)
        self._buf.clear()


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


class LineAdapter:
    """A host-stamped instrument sending one reading per line (the example parser hook).

    The first number in each line becomes ``payload[value_field] = scale * number + offset``;
    ``raw_field`` (if given) keeps the line as sent; ``constants`` are added. A line with no
    number counts as a bad frame.

    Parameters
    ----------
    value_field : str
        Payload field of the value (``"tension_n"``).
    scale, offset : float
        Linear calibration.
    raw_field : str, optional
        Payload field of the line's text (``"raw"``).
    constants : mapping, optional
        Fixed fields (``{"height_m": 10.0}``).

    Examples
    --------
    >>> a = LineAdapter("tension_n", scale=4.5, raw_field="raw")
    >>> [r.payload for r in a.feed(b"+036.0 LB\\r\\n")]
    [{'tension_n': 162.0, 'raw': '+036.0 LB'}]
    """

    checks_replies = False

    def __init__(
        self,
        value_field: str,
        *,
        scale: float = 1.0,
        offset: float = 0.0,
        raw_field: str | None = None,
        constants: dict[str, Any] | None = None,
    ) -> None:
        self._lines = LineParser()
        self._field = value_field
        self._scale = float(scale)
        self._offset = float(offset)
        self._raw = raw_field
        self._constants = dict(constants or {})
        self._messages = 0
        self._bad = 0

    def feed(self, data: bytes) -> list[Decoded]:
        return self._convert(self._lines.feed(data))

    def flush(self) -> list[Decoded]:
        return self._convert(self._lines.flush())

    @property
    def messages(self) -> int:
        return self._messages

    @property
    def bad_frames(self) -> int:
        return self._bad + self._lines.overlong

    def _convert(self, lines: list[TextLine]) -> list[Decoded]:
        out: list[Decoded] = []
        for ln in lines:
            m = _NUMBER.search(ln.text)
            if m is None:
                self._bad += 1
                continue
            value = self._scale * float(m.group()) + self._offset
            payload: dict[str, Any] = dict(self._constants)
            payload[self._field] = value
            if self._raw:
                payload[self._raw] = ln.text
            self._messages += 1
            out.append(HostReading(ln.offset, payload, f"{value:.6g}"))
        return out


# --------------------------------------------------------------------------- SY016


class Sy016Adapter:
    """The load cell's SY016 conditioner (:class:`~datas.drivers.sy016.Sy016Parser`).

    Each line read becomes a ``datas.Tension`` reading: ``tension_n`` (calibrated, in
    newtons), ``raw`` (the line as sent), and flags beyond the contract's fields:
    ``overload`` (above the cell's capacity: flagged, never clipped),
    ``beyond_safe_overload``, ``extrapolated`` (outside a calibration table). Lines that do
    not parse (or carry another unit), lines cut by a lost link, and a line that is the tail
    of a line (a connection's first, or the first after bytes that were no reading: noise,
    garbage; :meth:`_screen`) are counted in :attr:`bad_frames`; their bytes are on
    ``/raw/<device>`` like every other byte.

    Parameters
    ----------
    config : Sy016Config, optional
        Line format, unit, calibration and capacity.

    Examples
    --------
    >>> a = Sy016Adapter()  # connected in the middle of a line: its tail is no reading
    >>> [(r.payload["raw"], round(r.payload["tension_n"], 2))
    ...  for r in a.feed(b"7.10 lbf\\r\\n+0036.85 lbf\\r\\n+0090.")]
    [('+0036.85 lbf', 163.92)]
    >>> r = a.feed(b"00 lbf\\r\\nERR 7\\r\\n")  # over capacity: flagged; garbage: counted
    >>> round(r[0].payload["tension_n"], 2), r[0].payload["overload"], a.messages, a.bad_frames
    (400.34, True, 2, 2)
    >>> r = a.feed(b"\\x93\\x0e!\\r0\\r\\n+0036.85 lbf\\r\\n")  # noise, then "0": a tail
    >>> [x.payload["raw"] for x in r], a.messages, a.bad_frames
    (['+0036.85 lbf'], 3, 4)
    """

    checks_replies = False

    def __init__(self, config: Sy016Config | None = None) -> None:
        self._parser = Sy016Parser(config)
        self._held: Sy016Reading | None = None  # a line after a gap, until the next
        self._end: int | None = None  # stream offset after the last reading
        self._cut = 0

    @property
    def parser(self) -> Sy016Parser:
        return self._parser

    def feed(self, data: bytes) -> list[Decoded]:
        return self._convert(self._screen(self._parser.feed(data)))

    def flush(self) -> list[Decoded]:
        # the link was lost: a line without its end is cut, not a reading (counted bad)
        held = self._screen(self._parser.flush(parse=False))
        if self._held is not None:
            held.append(self._held)
            self._held = None
        return self._convert(held)

    def _screen(self, readings: list[Sy016Reading]) -> list[Sy016Reading]:
        """Hold a line after a gap until the next: shorter, it was cut, not a reading.

        A connection (a SeriaLan's TCP link reopened) may begin in the middle of a line, and
        noise or garbage on the line may end just before the tail of one: that tail
        (``7.10 lbf`` of ``+0037.10 lbf``, or a lone ``0``) parses, but is not the reading
        sent. The SY016's lines have a fixed width, so a line that does not follow the last
        reading directly (a connection's first, or one after bytes that were no reading) is
        kept only if its text (blanks and line end aside: a CR LF split between two reads
        ends a line at its CR) is not shorter than the next line's; otherwise it is counted
        as a bad line.
        """
        out: list[Sy016Reading] = []
        for r in readings:
            gap = self._end is None or r.offset != self._end
            self._end = r.end_offset
            if self._held is not None:
                h, self._held = self._held, None
                if len(h.raw.strip()) < len(r.raw.strip()):
                    self._cut += 1
                else:
                    out.append(h)
            if gap:
                self._held = r
            else:
                out.append(r)
        return out

    @property
    def messages(self) -> int:
        return self._parser.stats.readings - self._cut - (self._held is not None)

    @property
    def bad_frames(self) -> int:
        return self._parser.stats.bad_lines + self._cut

    @property
    def overloads(self) -> int:
        return self._parser.stats.overloads

    def _convert(self, readings: list[Any]) -> list[Decoded]:
        out: list[Decoded] = []
        for r in readings:
            payload: dict[str, Any] = r.payload()
            payload["overload"] = r.overload
            if r.beyond_safe_overload:
                payload["beyond_safe_overload"] = True
            if r.extrapolated:
                payload["extrapolated"] = True
            flag = " OVERLOAD" if r.overload else ""
            out.append(HostReading(r.offset, payload, f"{r.tension_n:.1f} N{flag}"))
        return out


def make_adapter(cfg: DeviceConfig) -> DeviceAdapter:
    """A new adapter for a device (one per connection: a reconnection restarts the stream).

    Raises
    ------
    ConfigError
        Unknown device type.
    """
    if cfg.type == "novatel":
        return NovatelAdapter()
    if cfg.type == "line":
        if not cfg.value_field:
            raise ConfigError(f"devices.{cfg.name}.value_field: is required for a line device")
        return LineAdapter(
            cfg.value_field,
            scale=cfg.scale,
            offset=cfg.offset,
            raw_field=cfg.raw_field,
            constants=dict(cfg.constants),
        )
    if cfg.type == "sy016":
        return Sy016Adapter(cfg.loadcell)
    raise ConfigError(f"devices.{cfg.name}.type: {cfg.type!r} is not a byte-stream device type")

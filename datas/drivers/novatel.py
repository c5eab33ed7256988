"""NovAtel OEM4-family receiver logs: a pure, incremental stream parser.

The DATAS receivers (AIAA 2005-7390: a DL-4 base and a FlexPak rover, OEM4 cards) send binary,
ASCII and abbreviated-ASCII logs on one port, mixed with the answers to the commands sent to them
(``<OK``, ``<ERROR:...``, ``[COM1]`` prompts, echoed command text). :class:`NovatelParser` turns
that byte stream into readings::

    parser = NovatelParser()
    for chunk in port_reads:                  # any chunking: 1 byte or 1 MB
        for reading in parser.feed(chunk):
            ...                               # NovatelPosition, NovatelMessage, NovatelResponse
    parser.flush()                            # end of stream: the last abbreviated log, if any

Framing and decoding are NovAtel's own, EDIE (``novatel_edie``): its ``Framer`` splits the
stream into frames and reports every byte it cannot frame, its ``Decoder`` decodes a frame with
the message database, and its ``RangeDecompressor`` expands RANGECMP. This module adds what EDIE
lacks:

- ASCII logs and abbreviated responses that end in a bare LF (logged through a program that
  strips CR, as in ``edie_BESTPOS.GPS``) come back from EDIE as unknown bytes; a bare LF that
  ends ``#...*xxxxxxxx``, ``%...*xxxxxxxx``, ``<OK`` or ``<ERROR:...`` gets its CR back before
  framing (:class:`_LineEndings`). Binary frames are left alone: the test needs a printable run
  back to the sync character.
- EDIE's framer drops a frame whose CRC fails into its unknown bytes without a word; the skipped
  bytes are searched for frame starts (binary sync ``AA 44 12``, an ASCII or abbreviated header)
  to count ``bad_frames``, and for ``[PORT]`` prompts, which become readings.
- EDIE's framer takes an abbreviated reply that lost its line end together with the frame
  after it (``<OK#BESTPOSA,...``, ``<OK<OK``), and gives up without a second look on a reply
  after a stray ``#``; such runs are framed again from the start inside them, so that the
  frame there is decoded. A decoder error of EDIE's C++ core on bad bytes (``IndexError``
  from a header cut short) is caught like EDIE's own exceptions: bad bytes never raise.
- EDIE's ``RangeDecompressor`` refuses RANGECMP whose header message-type byte has the
  reserved bits 0-4 set, which OEM4/OEMV firmware does (value 2 in the logs here); the parser
  clears them on a copy (and recomputes its CRC, with EDIE's CRC) before expanding.
- Field names differ between EDIE's definitions of one log; they are mapped in
  :mod:`datas.drivers._novatel_fields` only.
- Positions follow the flight file's ``datas.GnssPosition``: BESTPOS/PSRPOS/RTKPOS heights get
  the undulation added (ellipsoidal), BESTXYZ/PSRXYZ/RTKXYZ are converted from ECEF with
  ``pyproj`` (EPSG:4978 to EPSG:4979) and their sigmas rotated into north/east/up.

Every reading carries ``offset``, the position of its first byte in the stream as fed (before any
CR was put back), so the recorder can stamp it with the arrival time of that byte.

References
----------
NovAtel, OEM4 Family of Receivers, Firmware Reference Manual (OM-20000047): message formats
(binary header, ASCII and abbreviated ASCII), 32-bit CRC, logs BESTPOS, BESTXYZ, RANGE,
RANGECMP.
"""

from __future__ import annotations

import math
import re
import struct
import warnings
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, TypeAlias

import novatel_edie as ne
from novatel_edie import oem

from datas.drivers._novatel_fields import LLH_POSITION_LOGS, XYZ_POSITION_LOGS, pick

__all__ = [
    "NovatelMessage",
    "NovatelParser",
    "NovatelPosition",
    "NovatelReading",
    "NovatelResponse",
    "NovatelStats",
    "WeekResolver",
]

#: Turns the week in a header into a full GPS week (see ``NovatelParser(week_resolver=...)``).
WeekResolver: TypeAlias = Callable[[int], int]

_HF = ne.HEADER_FORMAT
#: What EDIE's decoders raise on bad bytes: its own exceptions, and C++ exceptions the binding
#: maps to Python's (``std::out_of_range`` from a header cut short is an ``IndexError``).
_EDIE_ERRORS = (ne.NovatelEdieException, IndexError, ValueError, RuntimeError, OverflowError)
_OEM4_HEADER = 28
_MSG_TYPE_BYTE = 6  # OEM4 binary header: message type; bits 0-4 reserved (later: sibling id)
_RANGECMP_NAMES = frozenset({"RANGECMP"})


# --------------------------------------------------------------------------------------------
# readings
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class NovatelPosition:
    """A position log (BESTPOS, PSRPOS, RTKPOS, BESTXYZ, PSRXYZ, RTKXYZ), as ``GnssPosition``.

    Attributes
    ----------
    offset : int
        Position of the frame's first byte in the stream, bytes from the first byte fed.
    message : str
        Log name, e.g. ``"BESTPOS"``.
    message_id : int
        NovAtel message id (42 for BESTPOS, 241 for BESTXYZ).
    format : str
        EDIE header format: ``"BINARY"``, ``"ASCII"``, ``"ABB_ASCII"``, ``"SHORT_BINARY"``...
    gps_week : int
        GPS week of the header (full week, counted from 1980; see ``week_resolver``).
    tow_s : float
        Seconds of week of the header, the time of the solution.
    time_status : str
        The header's time status (``"FINESTEERING"``, ``"COARSE"``, ``"UNKNOWN"``...).
    lat_deg, lon_deg : float
        Geodetic latitude and longitude, degrees (datum `datum`, WGS84 for the XYZ logs).
    height_m : float
        Ellipsoidal height, m: ``hgt + undulation`` for the geodetic logs.
    sigma_lat_m, sigma_lon_m, sigma_height_m : float
        Standard deviations north, east, up, m (rotated from X, Y, Z for the XYZ logs).
    solution_status : str
        Receiver's enum name, e.g. ``"SOL_COMPUTED"``, ``"INSUFFICIENT_OBS"``.
    position_type : str
        Receiver's enum name, e.g. ``"SINGLE"``, ``"NARROW_INT"``, ``"NONE"``.
    num_sats : int
        Satellites used in the solution (``#SVs in solution``).
    num_tracked : int
        Satellites tracked (``#SVs``).
    undulation_m : float or None
        Geoid above ellipsoid, m, as the receiver sent it; None for the XYZ logs.
    datum : str
        Datum of lat/lon (``"WGS84"``).
    fields : dict
        All decoded fields, EDIE's names, enums as their names.
    raw : bytes
        The frame's bytes as received.
    """

    offset: int
    message: str
    message_id: int
    format: str
    gps_week: int
    tow_s: float
    time_status: str
    lat_deg: float
    lon_deg: float
    height_m: float
    sigma_lat_m: float
    sigma_lon_m: float
    sigma_height_m: float
    solution_status: str
    position_type: str
    num_sats: int
    num_tracked: int
    undulation_m: float | None
    datum: str
    fields: dict[str, Any] = field(repr=False)
    raw: bytes = field(repr=False)

    def to_gnss_position(self) -> dict[str, Any]:
        """Return the payload of a ``datas.GnssPosition`` message (flight-format.md).

        Returns
        -------
        dict
            ``gps_week``, ``tow_s``, ``lat_deg``, ``lon_deg``, ``height_m``, ``sigma_lat_m``,
            ``sigma_lon_m``, ``sigma_height_m``, ``solution_status``, ``position_type``,
            ``num_sats``.
        """
        return {
            "gps_week": self.gps_week,
            "tow_s": self.tow_s,
            "lat_deg": self.lat_deg,
            "lon_deg": self.lon_deg,
            "height_m": self.height_m,
            "sigma_lat_m": self.sigma_lat_m,
            "sigma_lon_m": self.sigma_lon_m,
            "sigma_height_m": self.sigma_height_m,
            "solution_status": self.solution_status,
            "position_type": self.position_type,
            "num_sats": self.num_sats,
        }


@dataclass(frozen=True, slots=True)
class NovatelMessage:
    """Any other log (RANGE, RANGECMP, GPSEPHEM, VERSION, NMEA...).

    Attributes
    ----------
    offset : int
        Position of the frame's first byte in the stream.
    message : str
        Log name (``"RANGE"``); ``"ID<n>"`` when EDIE has no definition of message id n; the
        sentence address (``"GPGGA"``) for NMEA.
    message_id : int or None
        NovAtel message id; None for NMEA or a frame whose header did not decode.
    format : str
        EDIE header format (``"BINARY"``, ``"ASCII"``, ``"ABB_ASCII"``, ``"NMEA"``...).
    gps_week : int
        Header GPS week (0 where the frame has none).
    tow_s : float
        Header seconds of week.
    time_status : str
        Header time status.
    fields : dict or None
        The decoded fields (EDIE's names, enums as names, nested lists and dicts); None when
        EDIE could not decode the body.
    raw : bytes
        The frame's bytes as received.
    obs : list of dict or None
        For RANGE and RANGECMP, the observations in RANGE's layout (``sv_prn``, ``sv_freq``,
        ``psr``, ``sd_psr``, ``adr``, ``sd_adr``, ``dop``, ``C_No``, ``lock_time``,
        ``c_status``), RANGECMP's as expanded by EDIE; None for other logs.
    """

    offset: int
    message: str
    message_id: int | None
    format: str
    gps_week: int
    tow_s: float
    time_status: str
    fields: dict[str, Any] | None = field(repr=False)
    raw: bytes = field(repr=False)
    obs: list[dict[str, Any]] | None = field(default=None, repr=False)


@dataclass(frozen=True, slots=True)
class NovatelResponse:
    """A reply to a command: ``<OK``, ``<ERROR:...``, a binary/ASCII response, or a prompt.

    Attributes
    ----------
    offset : int
        Position of its first byte in the stream.
    kind : str
        ``"response"`` (a framed reply) or ``"prompt"`` (``[COM1]``, sent when the port is ready
        for a command).
    text : str
        The reply (``"OK"``, ``"ERROR:Invalid Message. Field = BESTGPSB"``) or the port named in
        the prompt (``"COM1"``).
    ok : bool
        True for ``OK`` and for prompts.
    response_id : int or None
        NovAtel response id (1 is OK); None for prompts.
    command : str or None
        The command answered, when the reply names it (binary and ASCII replies: ``"LOG"``).
    format : str
        EDIE header format, or ``"PROMPT"``.
    raw : bytes
        The bytes as received.
    """

    offset: int
    kind: str
    text: str
    ok: bool
    response_id: int | None
    command: str | None
    format: str
    raw: bytes = field(repr=False)


NovatelReading: TypeAlias = NovatelPosition | NovatelMessage | NovatelResponse


@dataclass(frozen=True, slots=True)
class NovatelStats:
    """Counters of one parser, from the first byte fed (a snapshot; see ``NovatelParser.stats``).

    Attributes
    ----------
    bytes : int
        Bytes fed.
    frames : int
        Frames EDIE framed (logs and replies; CRC checked where the format has one).
    messages : int
        Logs among them (positions included).
    positions : int
        Position readings.
    responses : int
        Replies and prompts.
    bad_frames : int
        Frame starts found among the skipped bytes: frames that failed their CRC, or claimed an
        impossible length, or were cut by a non-ASCII byte.
    truncated_frames : int
        A frame cut by the end of the stream (counted by :meth:`NovatelParser.flush`).
    undecoded : int
        Frames framed but not decoded (no definition, bad body): given as ``fields=None``.
    unknown_bytes : int
        Bytes outside every frame EDIE framed: line ends, prompts, echoed commands, bad frames.
    resyncs : int
        Runs of such bytes holding more than white space and prompts.
    by_name : dict of str to int
        Logs per name.
    """

    bytes: int
    frames: int
    messages: int
    positions: int
    responses: int
    bad_frames: int
    truncated_frames: int
    undecoded: int
    unknown_bytes: int
    resyncs: int
    by_name: dict[str, int]


# --------------------------------------------------------------------------------------------
# what EDIE lacks, part 1: bare-LF line ends
# --------------------------------------------------------------------------------------------

_HEX8 = re.compile(rb"[0-9A-Fa-f]{8}")
_PRINTABLE = re.compile(rb"[\x20-\x7e]*")
_MAX_ASCII = 32_768  # EDIE's MAX_ASCII_MESSAGE_LENGTH: no ASCII frame is longer
_MAX_REPLY = 512


def _needs_cr(buf: bytes, j: int) -> bool:
    """Whether the bare LF at ``buf[j]`` ends an ASCII log or an abbreviated reply."""
    if j >= 9 and buf[j - 9] == 0x2A and _HEX8.fullmatch(buf, j - 8, j):
        lo = max(0, j - _MAX_ASCII)
        k = max(buf.rfind(b"#", lo, j - 9), buf.rfind(b"%", lo, j - 9))
        if k >= 0 and _PRINTABLE.fullmatch(buf, k, j):
            return True
    k = buf.rfind(b"<", max(0, j - _MAX_REPLY), j)
    if k >= 0 and (buf.startswith(b"<OK", k) and j == k + 3 or buf.startswith(b"<ERROR", k)):
        return _PRINTABLE.fullmatch(buf, k, j) is not None
    return False


class _LineEndings:
    """Put back the CR of ASCII lines that end in a bare LF, so that EDIE frames them.

    The decision for each LF uses only the bytes before it, so it is the same however the
    stream is chunked.
    """

    def __init__(self) -> None:
        self._tail = bytearray()  # the last bytes seen, for context across chunks

    def push(self, data: bytes) -> tuple[bytes, list[int]]:
        """Return `data` with CRs put back, and the indices in `data` of the LFs that got one."""
        cuts: list[int] = []
        i = data.find(b"\n")
        if i >= 0:
            buf = bytes(self._tail) + data
            base = len(self._tail)
            while i >= 0:
                j = base + i
                if (j == 0 or buf[j - 1] != 0x0D) and _needs_cr(buf, j):
                    cuts.append(i)
                i = data.find(b"\n", i + 1)
        self._tail += data
        if len(self._tail) > 2 * (_MAX_ASCII + 16):
            del self._tail[: -(_MAX_ASCII + 16)]
        if not cuts:
            return data, cuts
        out = bytearray()
        prev = 0
        for c in cuts:
            out += data[prev:c]
            out += b"\r"
            prev = c
        out += data[prev:]
        return bytes(out), cuts


# --------------------------------------------------------------------------------------------
# what EDIE lacks, part 2: what the skipped bytes hold
# --------------------------------------------------------------------------------------------

_PROMPT = re.compile(rb"\[(?P<port>[A-Z][A-Z0-9_]{0,15})\]")
_MAX_PROMPT = 18  # longest match of _PROMPT
_BAD_START = re.compile(
    rb"\xaa\x44[\x12\x13]"  # binary sync, long or short header
    rb"|[#%][A-Z][A-Z0-9_]{0,39},[\x20-\x7e]{0,300}?;"  # ASCII header, up to its ';'
    rb"|<[A-Z][A-Z0-9_]{0,39} [A-Z][A-Z0-9_]* \d+ [\d.]+ [A-Z_]+ \d+ [\d.]+"  # abbreviated
    rb" [0-9a-fA-F]{8} [0-9a-fA-F]{4} \d+[ \r\n]"
)
_SCAN_WINDOW = 1024  # longer than any match of _BAD_START
_WHITE = b" \t\r\n"


class _Skipped:
    """The run of bytes EDIE could not frame since the last frame, searched as it grows.

    Positions are indices into `buf`; ``start`` is the stream offset of ``buf[0]``. Prompts are
    reported as soon as their ``]`` arrives; a frame start is counted once the bytes that
    decide it are in (or the run ends), so the counts do not depend on the chunking.
    """

    def __init__(self) -> None:
        self.buf = bytearray()
        self.start = 0
        self.open = False
        self.dirty = False  # holds more than white space and prompts
        self.prompt_pos = 0  # no prompt starts before this one is left to find
        self.junk_pos = 0  # bytes before this one are checked for junk
        self.bad_pos = 0  # frame starts before this one are counted

    def reset(self, start: int) -> None:
        self.buf.clear()
        self.start = start
        self.open = True
        self.dirty = False
        self.prompt_pos = self.junk_pos = self.bad_pos = 0


# --------------------------------------------------------------------------------------------
# the parser
# --------------------------------------------------------------------------------------------


class NovatelParser:
    """Incremental parser of a NovAtel receiver's byte stream (binary, ASCII, abbreviated).

    Pure: it holds no thread and reads no clock; give it bytes with :meth:`feed`, in any
    chunks, and it returns the readings completed by them, in stream order. Feeding a stream
    in pieces gives the same readings as feeding it whole. Bad bytes never raise: they are
    counted (:attr:`stats`) and decoding resumes at the next frame.

    Parameters
    ----------
    week_resolver : callable, optional
        Called with every header week, returns the full GPS week. OEM4 and later receivers
        send the full week in binary and ASCII headers, so the default keeps it as sent. For a
        source with a 10-bit week, pass e.g. ``lambda w: resolve_week(w, reference, bits=10)``
        (``datas.gpstime``).
    decompress_rangecmp : bool, default True
        Expand RANGECMP with EDIE's ``RangeDecompressor`` into ``NovatelMessage.obs``.
    normalise_line_ends : bool, default True
        Put back the CR of ASCII logs and abbreviated replies ending in a bare LF.
    message_db : novatel_edie.MessageDatabase, optional
        Message definitions; EDIE's built-in database by default.

    Examples
    --------
    >>> p = NovatelParser()
    >>> [(r.offset, r.kind, r.text) for r in p.feed(b"<OK\\r\\n[COM1]")]
    [(0, 'response', 'OK'), (5, 'prompt', 'COM1')]
    >>> p.stats.responses, p.stats.unknown_bytes
    (2, 6)
    """

    def __init__(
        self,
        *,
        week_resolver: WeekResolver | None = None,
        decompress_rangecmp: bool = True,
        normalise_line_ends: bool = True,
        message_db: ne.MessageDatabase | None = None,
    ) -> None:
        if week_resolver is not None and not callable(week_resolver):
            raise TypeError(f"week_resolver must be callable, got {week_resolver!r}")
        self._week_resolver = week_resolver
        self._decompress = bool(decompress_rangecmp)
        self._message_db = message_db
        self._decoder = oem.Decoder(message_db)
        self._range_decompressor: Any = None
        self._transformer: Any = None
        self._framer = self._new_framer()
        self._line_ends = _LineEndings() if normalise_line_ends else None
        # positions in the normalised stream (what EDIE sees) vs the stream as fed
        self._produced = 0  # normalised bytes produced so far
        self._npos = 0  # normalised position of the next byte EDIE will hand back
        self._inserted: deque[int] = deque()  # normalised positions of CRs put back, ahead
        self._inserted_behind = 0  # CRs put back before self._npos
        self._pending = bytearray()  # normalised bytes not yet in the framer
        self._skipped = _Skipped()
        self._truncated_at: set[int] = set()
        # counters
        self._bytes = 0
        self._frames = 0
        self._messages = 0
        self._positions = 0
        self._responses = 0
        self._bad_frames = 0
        self._truncated = 0
        self._undecoded = 0
        self._unknown_bytes = 0
        self._resyncs = 0
        self._by_name: Counter[str] = Counter()

    # ---------------------------------------------------------------- public

    def feed(self, data: bytes | bytearray | memoryview) -> list[NovatelReading]:
        """Parse the next bytes of the stream.

        Parameters
        ----------
        data : bytes-like
            The bytes as read from the port, any length (empty is fine).

        Returns
        -------
        list of NovatelPosition, NovatelMessage, NovatelResponse
            The readings whose last byte is in `data` (an abbreviated-ASCII log is only known
            to have ended when the next bytes arrive), in stream order.

        Raises
        ------
        TypeError
            If `data` is not bytes-like.
        """
        if not isinstance(data, bytes | bytearray | memoryview):
            raise TypeError(f"feed() takes bytes, got {type(data).__name__}")
        data = bytes(data)
        out: list[NovatelReading] = []
        if not data:
            return out
        self._bytes += len(data)
        if self._line_ends is not None:
            data, cuts = self._line_ends.push(data)
            for k, c in enumerate(cuts):
                self._inserted.append(self._produced + c + k)
        self._produced += len(data)
        self._pending += data
        self._pump(out)
        return out

    def flush(self) -> list[NovatelReading]:
        """End of stream: finish what the framer holds and close the run of skipped bytes.

        A complete abbreviated-ASCII log at the very end (which EDIE cannot know has ended) is
        decoded; any other frame left incomplete counts in ``truncated_frames`` and the bytes
        after its start are framed again. The parser can be fed again afterwards, offsets
        continuing.

        Returns
        -------
        list of NovatelPosition, NovatelMessage, NovatelResponse
            The readings this completed.
        """
        out: list[NovatelReading] = []
        self._pump(out)
        while True:
            rest = bytes(self._framer.flush())
            if not rest:
                break
            self._framer = self._new_framer()
            if rest.startswith(b"<") and (k := _embedded_start(rest)):
                self._on_frame(rest[:k], _HF.UNKNOWN, out)
                self._pending[0:0] = rest[k:]
                self._pump(out)
                continue
            if rest.startswith(b"<") and rest.endswith(b"\r\n") and self._try_abbrev(rest, out):
                continue
            if _is_frame_start(rest):
                self._truncated += 1
                self._truncated_at.add(self._npos - self._inserted_behind)
            self._on_frame(rest[:1], _HF.UNKNOWN, out)
            self._pending[0:0] = rest[1:]
            self._pump(out)
        self._close_skipped(out)
        self._truncated_at.clear()  # every byte after them is scanned now
        return out

    @property
    def stats(self) -> NovatelStats:
        """Counters since the parser was made (a copy: it does not change afterwards)."""
        return NovatelStats(
            bytes=self._bytes,
            frames=self._frames,
            messages=self._messages,
            positions=self._positions,
            responses=self._responses,
            bad_frames=self._bad_frames,
            truncated_frames=self._truncated,
            undecoded=self._undecoded,
            unknown_bytes=self._unknown_bytes,
            resyncs=self._resyncs,
            by_name=dict(self._by_name),
        )

    # ---------------------------------------------------------------- framing

    @staticmethod
    def _new_framer() -> Any:
        framer = oem.Framer()
        framer.report_unknown_bytes = True
        return framer

    def _pump(self, out: list[NovatelReading]) -> None:
        """Move pending bytes into the framer and take every frame it completes."""
        while True:
            written = 0
            if self._pending:
                space = self._framer.available_space
                if space:
                    written = self._framer.write(bytes(self._pending[:space]))
                    del self._pending[:written]
            before = self._npos
            self._drain(out)
            if not self._pending:
                return
            if written == 0 and self._npos == before:
                # the framer is full and frames nothing (cannot happen with EDIE's limits, but
                # never loop): skip one byte and frame again after it
                rest = bytes(self._framer.flush())
                self._framer = self._new_framer()
                if rest:
                    self._on_frame(rest[:1], _HF.UNKNOWN, out)
                    self._pending[0:0] = rest[1:]

    def _drain(self, out: list[NovatelReading]) -> None:
        framer = self._framer
        try:
            # iterating stops quietly at an empty or incomplete buffer (get_frame raises, and
            # raising costs five times as much per call)
            for frame, meta in framer:
                data = bytes(frame)
                if (meta.format in _ABBREV and (k := _embedded_start(data))) or (
                    meta.format == _HF.UNKNOWN and (k := _untried_start(data))
                ):
                    # an abbreviated line that lost its line end runs into the next frame, or
                    # EDIE gave up on bytes holding a start it did not try (a reply after a
                    # stray '#'): the bytes before it are skipped, the rest is framed again
                    rest = data[k:] + bytes(framer.flush())
                    self._framer = self._new_framer()
                    self._on_frame(data[:k], _HF.UNKNOWN, out)
                    self._pending[0:0] = rest
                    return
                self._on_frame(data, meta.format, out)
        except ne.NovatelEdieException:
            # e.g. BUFFER_FULL: restart framing one byte further on
            rest = bytes(framer.flush())
            self._framer = self._new_framer()
            if rest:
                self._on_frame(rest[:1], _HF.UNKNOWN, out)
                self._pending[0:0] = rest[1:]

    def _to_stream(self, frame: bytes) -> tuple[int, bytes]:
        """Offset in the stream as fed of the frame EDIE just handed back, and its raw bytes."""
        nstart = self._npos
        nend = nstart + len(frame)
        self._npos = nend
        offset = nstart - self._inserted_behind
        inside: list[int] = []
        while self._inserted and self._inserted[0] < nend:
            inside.append(self._inserted.popleft() - nstart)
        if not inside:
            return offset, frame
        self._inserted_behind += len(inside)
        raw = bytearray(frame)
        for i in reversed(inside):
            del raw[i]
        return offset, bytes(raw)

    def _on_frame(self, frame: bytes, fmt: Any, out: list[NovatelReading]) -> None:
        offset, raw = self._to_stream(frame)
        if fmt == _HF.UNKNOWN:
            self._add_skipped(offset, raw, out)
            return
        self._close_skipped(out)
        self._frames += 1
        reading = self._decode(frame, fmt, offset, raw)
        if isinstance(reading, NovatelResponse):
            self._responses += 1
        else:
            self._messages += 1
            self._by_name[reading.message] += 1
            if isinstance(reading, NovatelPosition):
                self._positions += 1
        out.append(reading)

    def _try_abbrev(self, rest: bytes, out: list[NovatelReading]) -> bool:
        """Decode an abbreviated log left at the end of the stream, if it is one."""
        try:
            msg = self._decoder.decode(rest)
        except _EDIE_ERRORS:
            return False
        if not isinstance(msg, oem.Message | oem.Response):
            return False
        self._on_frame(rest, _HF.ABB_ASCII, out)
        return True

    # ---------------------------------------------------------------- skipped bytes

    def _add_skipped(self, offset: int, raw: bytes, out: list[NovatelReading]) -> None:
        s = self._skipped
        if not s.open:
            s.reset(offset)
        s.buf += raw
        self._unknown_bytes += len(raw)
        self._scan_skipped(out, final=False)

    def _close_skipped(self, out: list[NovatelReading]) -> None:
        s = self._skipped
        if s.open:
            self._scan_skipped(out, final=True)
            self._resyncs += s.dirty
            s.open = False
            s.buf.clear()

    def _scan_skipped(self, out: list[NovatelReading], final: bool) -> None:
        """Report the prompts, count the frame starts, and drop the bytes fully handled."""
        s = self._skipped
        buf = bytes(s.buf)
        n = len(buf)
        for m in _PROMPT.finditer(buf, s.prompt_pos):  # a match found is final: ']' ends it
            if buf[s.junk_pos : m.start()].strip(_WHITE):
                s.dirty = True
            s.junk_pos = s.prompt_pos = m.end()
            self._responses += 1
            out.append(
                NovatelResponse(
                    offset=s.start + m.start(),
                    kind="prompt",
                    text=m.group("port").decode("ascii"),
                    ok=True,
                    response_id=None,
                    command=None,
                    format="PROMPT",
                    raw=m.group(),
                )
            )
        decided = n if final else n - _MAX_PROMPT  # no prompt left to find starts before it
        if decided > s.junk_pos:
            if buf[s.junk_pos : decided].strip(_WHITE):
                s.dirty = True
            s.junk_pos = decided
        s.prompt_pos = max(s.prompt_pos, decided)
        limit = n if final else n - _SCAN_WINDOW
        for m in _BAD_START.finditer(buf, s.bad_pos):
            if m.start() >= limit:
                break
            s.bad_pos = m.end()
            at = s.start + m.start()
            if at in self._truncated_at:
                self._truncated_at.discard(at)
            else:
                self._bad_frames += 1
        s.bad_pos = max(s.bad_pos, limit)
        keep = min(s.prompt_pos, s.junk_pos, s.bad_pos)
        if keep > 4 * _SCAN_WINDOW:
            del s.buf[:keep]
            s.start += keep
            s.prompt_pos -= keep
            s.junk_pos -= keep
            s.bad_pos -= keep

    # ---------------------------------------------------------------- decoding

    def _week(self, week: int) -> int:
        return int(self._week_resolver(week)) if self._week_resolver is not None else int(week)

    def _decode(self, frame: bytes, fmt: Any, offset: int, raw: bytes) -> NovatelReading:
        fmt_name = fmt.name
        if fmt == _HF.NMEA:
            address = frame[1:].split(b",", 1)[0].decode("ascii", "replace")
            return NovatelMessage(offset, address, None, fmt_name, 0, 0.0, "UNKNOWN", None, raw)
        try:
            msg = self._decoder.decode(frame)
        except _EDIE_ERRORS:
            msg = None
        if isinstance(msg, oem.Response):
            header = msg.header
            command = msg.name if header is not None and msg.name != "UNKNOWN" else None
            return NovatelResponse(
                offset=offset,
                kind="response",
                text=str(msg.response_string),
                ok=int(msg.response_id) == 1,
                response_id=int(msg.response_id),
                command=command,
                format=fmt_name,
                raw=raw,
            )
        if isinstance(msg, oem.Message):
            header = msg.header
            name = str(msg.name)
            fields = _plain(msg.to_dict(include_header=False))
            obs = None
            if name == "RANGE":
                obs = fields.get("obs")
            elif self._decompress and name in _RANGECMP_NAMES and fmt == _HF.BINARY:
                obs = self._expand_rangecmp(frame)
            week = self._week(header.week)
            tow = float(header.milliseconds) / 1000.0
            tstat = _enum_name(header.time_status)
            if name in LLH_POSITION_LOGS or name in XYZ_POSITION_LOGS:
                try:
                    return self._position(
                        name,
                        int(header.message_id),
                        fmt_name,
                        week,
                        tow,
                        tstat,
                        fields,
                        offset,
                        raw,
                    )
                except (TypeError, ValueError):  # a definition without the fields: keep it whole
                    pass
            return NovatelMessage(
                offset, name, int(header.message_id), fmt_name, week, tow, tstat, fields, raw, obs
            )
        # no definition (UnknownMessage) or a body EDIE could not decode: keep the header
        self._undecoded += 1
        header = msg.header if msg is not None else self._header(frame)
        if header is None:
            name = _message_name(frame, None)
            return NovatelMessage(offset, name, None, fmt_name, 0, 0.0, "UNKNOWN", None, raw)
        mid = int(header.message_id)
        name = _message_name(frame, mid)
        return NovatelMessage(
            offset,
            name,
            mid,
            fmt_name,
            self._week(header.week),
            float(header.milliseconds) / 1000.0,
            _enum_name(header.time_status),
            None,
            raw,
        )

    def _header(self, frame: bytes) -> Any:
        try:
            return self._decoder.decode_header(frame)
        except _EDIE_ERRORS:
            return None

    def _expand_rangecmp(self, frame: bytes) -> list[dict[str, Any]] | None:
        """RANGECMP -> RANGE observations with EDIE's RangeDecompressor; None if it fails."""
        if self._range_decompressor is None:
            with warnings.catch_warnings():  # "interface is currently unstable"
                warnings.simplefilter("ignore")
                self._range_decompressor = oem.RangeDecompressor(self._message_db)
        if len(frame) > _OEM4_HEADER + 4 and frame[_MSG_TYPE_BYTE] & 0x1F > 1:
            # OEM4/OEMV set reserved bits that EDIE reads as an antenna it does not know
            fixed = bytearray(frame)
            fixed[_MSG_TYPE_BYTE] &= 0xE0
            fixed[-4:] = struct.pack("<I", ne.calculate_crc(bytes(fixed[:-4])))
            frame = bytes(fixed)
        try:
            meta = oem.MetaData()
            self._decoder.decode_header(frame, meta)
            meta.length = len(frame)
            expanded = self._range_decompressor.decompress(frame, meta, ne.ENCODE_FORMAT.BINARY)
            msg = self._decoder.decode(bytes(expanded))
        except _EDIE_ERRORS:
            return None
        if not isinstance(msg, oem.Message):
            return None
        return _plain(msg.to_dict(include_header=False)).get("obs")

    def _position(
        self,
        name: str,
        message_id: int,
        fmt_name: str,
        week: int,
        tow: float,
        time_status: str,
        fields: dict[str, Any],
        offset: int,
        raw: bytes,
    ) -> NovatelPosition:
        status = str(pick(fields, "solution_status", "UNKNOWN"))
        ptype = str(pick(fields, "position_type", "NONE"))
        num_sats = int(pick(fields, "num_used", 0))
        num_tracked = int(pick(fields, "num_tracked", 0))
        if name in LLH_POSITION_LOGS:
            undulation = float(pick(fields, "undulation", 0.0))
            lat = float(pick(fields, "lat"))
            lon = float(pick(fields, "lon"))
            height = float(pick(fields, "hgt")) + undulation  # MSL + N = ellipsoidal
            s_lat = float(pick(fields, "sigma_lat"))
            s_lon = float(pick(fields, "sigma_lon"))
            s_hgt = float(pick(fields, "sigma_hgt"))
            datum = str(pick(fields, "datum", "WGS84"))
            und: float | None = undulation
        else:
            x, y, z = (float(pick(fields, k)) for k in ("x", "y", "z"))
            sx, sy, sz = (float(pick(fields, k)) for k in ("sigma_x", "sigma_y", "sigma_z"))
            lat, lon, height, s_lat, s_lon, s_hgt = self._ecef_to_geodetic(x, y, z, sx, sy, sz)
            datum = "WGS84"
            und = None
        return NovatelPosition(
            offset=offset,
            message=name,
            message_id=message_id,
            format=fmt_name,
            gps_week=week,
            tow_s=tow,
            time_status=time_status,
            lat_deg=lat,
            lon_deg=lon,
            height_m=height,
            sigma_lat_m=s_lat,
            sigma_lon_m=s_lon,
            sigma_height_m=s_hgt,
            solution_status=status,
            position_type=ptype,
            num_sats=num_sats,
            num_tracked=num_tracked,
            undulation_m=und,
            datum=datum,
            fields=fields,
            raw=raw,
        )

    def _ecef_to_geodetic(
        self, x: float, y: float, z: float, sx: float, sy: float, sz: float
    ) -> tuple[float, float, float, float, float, float]:
        """WGS84 ECEF (m) -> lat, lon (deg), ellipsoidal height (m), sigmas N, E, U (m).

        The receiver gives X, Y, Z sigmas without their correlations, so the covariance is
        taken diagonal, diag(sx², sy², sz²), and rotated into the local frame:
        C_neu = R C_xyz Rᵀ, sigma = sqrt(diag(C_neu)).
        """
        if x == 0.0 and y == 0.0 and z == 0.0:  # no solution: the receiver sends zeros
            return math.nan, math.nan, math.nan, math.nan, math.nan, math.nan
        if self._transformer is None:
            from pyproj import Transformer

            self._transformer = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)
        lon, lat, h = self._transformer.transform(x, y, z)
        phi, lam = math.radians(lat), math.radians(lon)
        sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
        vx, vy, vz = sx * sx, sy * sy, sz * sz
        s_n = math.sqrt(sp * sp * cl * cl * vx + sp * sp * sl * sl * vy + cp * cp * vz)
        s_e = math.sqrt(sl * sl * vx + cl * cl * vy)
        s_u = math.sqrt(cp * cp * cl * cl * vx + cp * cp * sl * sl * vy + sp * sp * vz)
        return float(lat), float(lon), float(h), s_n, s_e, s_u


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


_ABBREV = frozenset({_HF.ABB_ASCII, _HF.SHORT_ABB_ASCII})
#: A frame or prompt starting inside an abbreviated frame (a ``<`` not after a line end, where
#: an abbreviated log's own continuation lines start).
_EMBEDDED = re.compile(
    rb"[#%][A-Z]|(?<!\n)<[A-Z]|\$[A-Z]{2}|\[[A-Z][A-Z0-9_]{0,15}\]|\xaa\x44[\x12\x13]"
)


#: Frame starts EDIE's framer does not look for inside an ASCII frame it gives up on.
_UNTRIED = re.compile(rb"<[A-Z]|\$[A-Z]{2}")


def _untried_start(skipped: bytes) -> int:
    """Where a frame EDIE did not try starts inside bytes it could not frame (0: nowhere)."""
    m = _UNTRIED.search(skipped, 1)
    return m.start() if m else 0


def _embedded_start(frame: bytes) -> int:
    """Where another frame starts inside the abbreviated frame `frame` (0: nowhere)."""
    m = _EMBEDDED.search(frame, 1)
    return m.start() if m else 0


def _is_frame_start(data: bytes) -> bool:
    """Whether `data` starts like a NovAtel frame (what EDIE would wait on)."""
    return (
        data[:3] in (b"\xaa\x44\x12", b"\xaa\x44\x13", b"\xaa\x45\x12")
        or data[:1] in (b"#", b"%", b"$")
        or (data[:1] == b"<" and data[1:2].isalpha())
    )


def _enum_name(value: Any) -> str:
    return value.name if isinstance(value, Enum) else str(value)


_SCALARS = frozenset({int, float, str, bytes, bool})


def _plain(value: Any) -> Any:
    """EDIE's decoded values as plain Python: enums as names, lists and dicts all the way."""
    kind = type(value)
    if kind in _SCALARS or value is None:
        return value
    if isinstance(value, Enum):
        return value.name
    if kind is dict:
        return {k: _plain(v) for k, v in value.items()}
    if kind is list or kind is tuple:
        if value and type(value[0]) in _SCALARS:  # EDIE's arrays hold one type
            return list(value)
        return [_plain(v) for v in value]
    if isinstance(value, int | float | str | bytes | bool):
        return value
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return _plain(to_dict())
    try:
        return [_plain(v) for v in value]
    except TypeError:
        return str(value)


def _message_name(frame: bytes, message_id: int | None) -> str:
    """Name of a message EDIE framed but could not decode."""
    head = re.match(rb"([#%<])([A-Za-z0-9_]+)", frame)
    if head:
        name = head.group(2).decode("ascii")
        # ASCII names carry the format letter: BESTPOSA; abbreviated ones do not
        return name[:-1] if head.group(1) != b"<" and name.endswith("A") else name
    return "UNKNOWN" if message_id is None else f"ID{message_id}"

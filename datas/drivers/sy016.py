"""Synectic Design SY016 conditioner (MLP75 load cell): a pure line parser, and an encoder.

In DATAS (AIAA 2005-7390, Section II B) a Transducer Techniques MLP75 load cell (75 lbf, safe
overload 150 %) at the tether's confluence point fed an SY016 digital conditioner and amplifier,
which sent the tension on RS-232 at 5 Hz, through the DataHunter SeriaLan (serial to TCP, ports
at 115200 baud) to the ground. :class:`Sy016Parser` turns that byte stream into readings::

    parser = Sy016Parser(Sy016Config())          # the default line format, lbf
    for chunk in socket_reads:                   # any chunking; a SeriaLan burst is fine
        for r in parser.feed(chunk):
            r.tension_n, r.raw, r.overload, r.offset, r.nbytes

Line format
-----------
No public document gives the SY016's output format, so the format is configured. The default
is the usual one of such conditioners: one reading per line, a signed fixed-point decimal,
optionally followed by a unit, e.g. ``+0036.85 lbf``, lines ended by CR, LF or CR LF
(:data:`DEFAULT_PATTERN`). Another format is either a regular expression with a group named
``value`` (and optionally ``unit``), matched against the whole line, or fixed columns
(``value_columns``, ``unit_columns``). A line that does not parse is counted (``bad_lines``),
not returned: the caller keeps every byte in ``/raw`` anyway. At the end of a stream cut by a
lost link, ``flush(parse=False)`` counts the bytes held since the last line end as a cut line
(``truncated``) instead of reading ``+003`` of ``+0036.85`` as a value.

Calibration and units
---------------------
The number sent is calibrated into ``unit`` by ``scale`` and ``offset``
(``value = scale x number + offset``) or by a table of ``(number, value)`` pairs interpolated
linearly (extrapolated from the end segments, flagged); then converted to newtons
(:data:`UNIT_TO_N`). A unit in the line must be ``unit`` (a conditioner switched to another
unit mid-flight must not be misread): a line with another one is counted in
``unit_mismatch`` and not returned.

Readings beyond the load cell's capacity (75 lbf, 333.6 N) are *flagged* (``overload``), and
beyond its safe overload (150 %) flagged again (``beyond_safe_overload``); never clipped.

Time
----
A reading carries ``offset``, the position in the stream of its line's first byte, and
``nbytes``, the line's length with its end. The recorder stamps the chunk the line ended in
with its arrival, and takes the line's first byte back through the serial time of the bytes
from it to the chunk's end and through the bridge's latency:
``clock.stamp(arrival_ns, nbytes=chunk_end - r.offset, baud=115200, path=<bridge>)``
(:meth:`datas.clock.GpstClock.stamp`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from datas.errors import ConfigError

__all__ = [
    "DEFAULT_PATTERN",
    "LBF_N",
    "MLP75_CAPACITY_N",
    "UNIT_TO_N",
    "Sy016Config",
    "Sy016Parser",
    "Sy016Reading",
    "Sy016Stats",
    "encode_series",
    "encode_sy016",
    "encode_sy016_lines",
]

#: One pound-force, N (exact by definition: 0.45359237 kg x 9.80665 m/s^2).
LBF_N = 4.4482216152605
#: The MLP75's capacity, N (75 lbf).
MLP75_CAPACITY_N = 75.0 * LBF_N
#: Units a reading may be in, lower case, -> newtons per unit.
UNIT_TO_N: dict[str, float] = {
    "lbf": LBF_N,
    "lb": LBF_N,
    "lbs": LBF_N,
    "n": 1.0,
    "dan": 10.0,
    "kn": 1000.0,
    "kgf": 9.80665,
    "kg": 9.80665,
}
#: The default line: optional blanks, a signed decimal, optional blanks and a unit.
DEFAULT_PATTERN = (
    r"\s*(?P<value>[+-]?\s*(?:\d+(?:\.\d*)?|\.\d+))"  # +0036.85, -12, .5
    r"\s*(?P<unit>[A-Za-z][A-Za-z/%]*)?\s*"  # lbf, N, kgf
)

_EOL = re.compile(rb"\r\n|\r|\n")


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class Sy016Config:
    """How the SY016's lines are read and calibrated. Built and checked once.

    Attributes
    ----------
    unit : str, default "lbf"
        Unit of the calibrated value (a key of :data:`UNIT_TO_N`, any case).
    pattern : str, optional
        Regular expression matched against the whole line (terminator removed), with a group
        ``value`` and optionally ``unit``. Default :data:`DEFAULT_PATTERN`; ignored when
        `value_columns` is given.
    value_columns : (int, int), optional
        Fixed format: the number is ``line[a:b]`` (blanks stripped).
    unit_columns : (int, int), optional
        Fixed format: the unit is ``line[a:b]`` (blanks stripped; empty means none).
    scale, offset : float, default 1.0, 0.0
        Linear calibration, ``value = scale x number + offset`` (in `unit`).
    table : tuple of (float, float), optional
        Calibration table ``(number, value)``, numbers strictly increasing, at least two;
        replaces `scale` and `offset` (which must then be left at 1 and 0).
    capacity_n : float, default 75 lbf
        Rated capacity of the load cell, N; ``|tension| >`` it is flagged ``overload``.
    safe_overload : float, default 1.5
        Safe overload as a multiple of the capacity; beyond, ``beyond_safe_overload``.
    require_unit : bool, default False
        Lines without a unit are bad.
    max_line_bytes : int, default 80
        A longer run of bytes without a line end is garbage: discarded up to the next end,
        counted in ``overlong``.
    """

    unit: str = "lbf"
    pattern: str | None = None
    value_columns: tuple[int, int] | None = None
    unit_columns: tuple[int, int] | None = None
    scale: float = 1.0
    offset: float = 0.0
    table: tuple[tuple[float, float], ...] | None = None
    capacity_n: float = MLP75_CAPACITY_N
    safe_overload: float = 1.5
    require_unit: bool = False
    max_line_bytes: int = 80

    def __post_init__(self) -> None:
        if not isinstance(self.unit, str) or self.unit.lower() not in UNIT_TO_N:
            raise ConfigError(
                f"Sy016Config.unit must be one of {', '.join(UNIT_TO_N)}, got {self.unit!r}"
            )
        if self.value_columns is None:
            pat = DEFAULT_PATTERN if self.pattern is None else self.pattern
            try:
                rx = re.compile(pat)
            except (re.error, TypeError) as e:
                raise ConfigError(
                    f"Sy016Config.pattern {self.pattern!r} is not a regex: {e}"
                ) from None
            if "value" not in rx.groupindex:
                raise ConfigError(
                    f"Sy016Config.pattern {self.pattern!r} has no group named 'value'"
                )
        for name in ("value_columns", "unit_columns"):
            cols = getattr(self, name)
            if cols is None:
                continue
            ok = (
                isinstance(cols, tuple | list)
                and len(cols) == 2
                and all(isinstance(c, int) and not isinstance(c, bool) for c in cols)
                and 0 <= cols[0] < cols[1]
            )
            if not ok:
                raise ConfigError(
                    f"Sy016Config.{name} must be (start, end), 0 <= start < end, got {cols!r}"
                )
            object.__setattr__(self, name, (int(cols[0]), int(cols[1])))
        if self.unit_columns is not None and self.value_columns is None:
            raise ConfigError("Sy016Config.unit_columns needs value_columns (fixed format)")
        for name in ("scale", "offset", "capacity_n", "safe_overload"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)):
                raise ConfigError(f"Sy016Config.{name} must be a finite number, got {v!r}")
        if self.scale == 0:
            raise ConfigError("Sy016Config.scale must not be 0")
        if self.capacity_n <= 0 or self.safe_overload < 1:
            raise ConfigError(
                f"Sy016Config: capacity_n must be > 0 and safe_overload >= 1, got "
                f"{self.capacity_n}, {self.safe_overload}"
            )
        if self.table is not None:
            try:
                t = tuple((float(a), float(b)) for a, b in self.table)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"Sy016Config.table must be (number, value) pairs, got {self.table!r}"
                ) from None
            xs = [a for a, _ in t]
            if len(t) < 2 or any(b <= a for a, b in zip(xs, xs[1:], strict=False)):
                raise ConfigError(
                    "Sy016Config.table needs at least two pairs with strictly increasing "
                    f"numbers, got {self.table!r}"
                )
            if not all(math.isfinite(v) for p in t for v in p):
                raise ConfigError(f"Sy016Config.table values must be finite, got {self.table!r}")
            if self.scale != 1.0 or self.offset != 0.0:
                raise ConfigError("Sy016Config: give either a table or scale/offset, not both")
            object.__setattr__(self, "table", t)
        m = self.max_line_bytes
        if not isinstance(m, int) or isinstance(m, bool) or m < 4:
            raise ConfigError(f"Sy016Config.max_line_bytes must be an integer >= 4, got {m!r}")

    @property
    def n_per_unit(self) -> float:
        """Newtons per `unit`."""
        return UNIT_TO_N[self.unit.lower()]

    def calibrate(self, number: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Numbers as sent -> values in `unit`, and whether each was extrapolated from the table."""
        x = np.asarray(number, dtype=np.float64)
        if self.table is None:
            return self.scale * x + self.offset, np.zeros(x.shape, dtype=bool)
        xs = np.array([a for a, _ in self.table])
        ys = np.array([b for _, b in self.table])
        y = np.interp(x, xs, ys)
        lo = x < xs[0]
        hi = x > xs[-1]
        y = np.where(lo, ys[0] + (x - xs[0]) * (ys[1] - ys[0]) / (xs[1] - xs[0]), y)
        y = np.where(hi, ys[-1] + (x - xs[-1]) * (ys[-1] - ys[-2]) / (xs[-1] - xs[-2]), y)
        return y, lo | hi

    def uncalibrate(self, value: ArrayLike) -> NDArray[np.float64]:
        """Values in `unit` -> the numbers the conditioner would send (inverse of calibrate).

        Raises
        ------
        ConfigError
            A table whose values are not strictly monotonic (no inverse).
        """
        y = np.asarray(value, dtype=np.float64)
        if self.table is None:
            return (y - self.offset) / self.scale
        xs = np.array([a for a, _ in self.table])
        ys = np.array([b for _, b in self.table])
        d = np.diff(ys)
        if np.all(d > 0):
            pass
        elif np.all(d < 0):
            xs, ys = xs[::-1], ys[::-1]
        else:
            raise ConfigError("Sy016Config.table values are not monotonic: no inverse")
        x = np.interp(y, ys, xs)
        x = np.where(y < ys[0], xs[0] + (y - ys[0]) * (xs[1] - xs[0]) / (ys[1] - ys[0]), x)
        x = np.where(y > ys[-1], xs[-1] + (y - ys[-1]) * (xs[-1] - xs[-2]) / (ys[-1] - ys[-2]), x)
        return x


# --------------------------------------------------------------------------- readings


@dataclass(frozen=True, slots=True)
class Sy016Reading:
    """One tension reading (``datas.Tension``).

    Attributes
    ----------
    offset : int
        Position of the line's first byte in the stream, bytes from the first byte fed.
    nbytes : int
        Length of the line in bytes, its end (CR, LF or CR LF) included; a CR LF cut between
        two chunks counts its CR only (the line is returned before the LF arrives).
    raw : str
        The line as sent, without its end (``datas.Tension.raw``).
    value : float
        Calibrated value, in :attr:`unit`.
    unit : str
        The configured unit.
    tension_n : float
        Tension, N (``datas.Tension.tension_n``).
    overload : bool
        ``|tension| >`` the load cell's capacity.
    beyond_safe_overload : bool
        ``|tension| >`` capacity x safe overload (the cell may be damaged).
    extrapolated : bool
        The number lay outside the calibration table.
    """

    offset: int
    nbytes: int
    raw: str
    value: float
    unit: str
    tension_n: float
    overload: bool
    beyond_safe_overload: bool
    extrapolated: bool

    @property
    def end_offset(self) -> int:
        """Stream position just after the line's end."""
        return self.offset + self.nbytes

    def payload(self) -> dict[str, float | str]:
        """The ``datas.Tension`` fields beyond ``gps_week``, ``tow_s``."""
        return {"tension_n": self.tension_n, "raw": self.raw}


@dataclass(frozen=True, slots=True)
class Sy016Stats:
    """Counters of a :class:`Sy016Parser`.

    Attributes
    ----------
    bytes : int
        Bytes fed.
    lines : int
        Non-empty lines ended (and overlong runs discarded).
    readings : int
        Readings produced.
    bad_lines : int
        Lines not returned: unparseable, overlong or with the wrong unit.
    unit_mismatch : int
        Of which, lines with another unit than the configured one.
    overlong : int
        Of which, runs longer than ``max_line_bytes`` without a line end.
    overloads : int
        Readings flagged ``overload``.
    empty_lines : int
        Empty lines (e.g. CR CR); not counted as bad.
    truncated : int
        Of the bad lines, lines cut by the end of the stream (``flush(parse=False)``).
    """

    bytes: int
    lines: int
    readings: int
    bad_lines: int
    unit_mismatch: int
    overlong: int
    overloads: int
    empty_lines: int
    truncated: int = 0


# --------------------------------------------------------------------------- parser


class Sy016Parser:
    """Incremental parser of the SY016's line stream; pure (no thread, no clock).

    Parameters
    ----------
    config : Sy016Config, optional
        Line format and calibration; ``Sy016Config()`` by default.

    Examples
    --------
    >>> p = Sy016Parser()
    >>> [round(r.tension_n, 3) for r in p.feed(b"+0036.85 lbf\\r\\n+0037.")]
    [163.917]
    >>> [(r.raw, r.offset, r.nbytes) for r in p.feed(b"10 lbf\\r\\n")]
    [('+0037.10 lbf', 14, 14)]
    """

    def __init__(self, config: Sy016Config | None = None) -> None:
        cfg = Sy016Config() if config is None else config
        if not isinstance(cfg, Sy016Config):
            raise ConfigError(f"config must be a Sy016Config, got {type(cfg).__name__}")
        self._cfg = cfg
        self._rx = None
        if cfg.value_columns is None:
            self._rx = re.compile(DEFAULT_PATTERN if cfg.pattern is None else cfg.pattern)
        self._unit = cfg.unit.lower()
        self._npu = cfg.n_per_unit
        self._cap = cfg.capacity_n
        self._safe = cfg.capacity_n * cfg.safe_overload
        self._buf = bytearray()
        self._offset = 0  # bytes fed so far
        self._start = 0  # stream offset of the current line's first byte
        self._skip_lf = False  # the last chunk ended in CR: a leading LF belongs to it
        self._discard = False  # inside an overlong run
        self._n = dict.fromkeys(
            ("lines", "readings", "bad", "unit", "overlong", "overloads", "empty", "truncated"), 0
        )

    @property
    def config(self) -> Sy016Config:
        """The configuration."""
        return self._cfg

    @property
    def stats(self) -> Sy016Stats:
        """Counters so far."""
        n = self._n
        return Sy016Stats(
            self._offset,
            n["lines"],
            n["readings"],
            n["bad"],
            n["unit"],
            n["overlong"],
            n["overloads"],
            n["empty"],
            n["truncated"],
        )

    def feed(self, data: bytes | bytearray | memoryview) -> list[Sy016Reading]:
        """Parse a chunk of the stream.

        Parameters
        ----------
        data : bytes
            Bytes as read from the port or socket (any split, bursts of many lines).

        Returns
        -------
        list of Sy016Reading
            The readings of the lines ended in this chunk, in order.
        """
        data = bytes(data)
        out: list[Sy016Reading] = []
        base = self._offset
        pos = 0
        if self._skip_lf and data[:1] == b"\n":
            pos = 1
            self._start = base + 1
        self._skip_lf = False
        for m in _EOL.finditer(data, pos):
            end = m.end()
            if not self._discard:
                line = bytes(self._buf) + data[pos : m.start()]
                r = self._line(line, self._start, base + end - self._start)
                if r is not None:
                    out.append(r)
            else:
                self._discard = False
            self._buf.clear()
            pos = end
            self._start = base + end
            if m.group() == b"\r" and end == len(data):
                self._skip_lf = True
        rest = data[pos:]
        if not self._discard:
            self._buf += rest
            if len(self._buf) > self._cfg.max_line_bytes:
                self._buf.clear()
                self._discard = True
                self._n["lines"] += 1
                self._n["overlong"] += 1
                self._n["bad"] += 1
        self._offset = base + len(data)
        return out

    def flush(self, *, parse: bool = True) -> list[Sy016Reading]:
        """End of stream: parse a last line that has no line end, if any.

        Parameters
        ----------
        parse : bool, default True
            False when the stream was cut (a link lost): the bytes held since the last line
            end are the start of a line whose end never came (``+003`` of ``+0036.85``), so
            they are counted as a bad line instead of being read as a value.
        """
        out: list[Sy016Reading] = []
        if self._buf and not self._discard:
            if not parse:
                if self._buf.strip(b" \t\x00"):
                    self._n["lines"] += 1
                    self._n["truncated"] += 1
                    self._bad()
            else:
                r = self._line(bytes(self._buf), self._start, len(self._buf))
                if r is not None:
                    out.append(r)
        self._buf.clear()
        self._discard = False
        self._start = self._offset
        return out

    def _bad(self) -> None:
        self._n["bad"] += 1

    def _line(self, line: bytes, offset: int, nbytes: int) -> Sy016Reading | None:
        if not line.strip(b" \t\x00"):
            self._n["empty"] += 1
            return None
        self._n["lines"] += 1
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            self._bad()
            return None
        if not text.replace("\t", " ").isprintable():
            self._bad()
            return None
        cfg = self._cfg
        if self._rx is not None:
            m = self._rx.fullmatch(text)
            if m is None:
                self._bad()
                return None
            num = m.group("value")
            unit = m.groupdict().get("unit")
        else:
            a, b = cfg.value_columns  # type: ignore[misc]
            num = text[a:b]
            unit = None
            if cfg.unit_columns is not None:
                ua, ub = cfg.unit_columns
                unit = text[ua:ub].strip() or None
        try:
            number = float(num.replace(" ", ""))
        except ValueError:
            self._bad()
            return None
        if not math.isfinite(number):
            self._bad()
            return None
        if unit is None:
            if cfg.require_unit:
                self._bad()
                return None
        elif unit.lower() != self._unit:
            self._n["unit"] += 1
            self._bad()
            return None
        value_a, extra_a = cfg.calibrate(number)
        value = float(value_a)
        tension = value * self._npu
        over = abs(tension) > self._cap
        self._n["readings"] += 1
        self._n["overloads"] += int(over)
        return Sy016Reading(
            offset=offset,
            nbytes=nbytes,
            raw=text,
            value=value,
            unit=cfg.unit,
            tension_n=tension,
            overload=bool(over),
            beyond_safe_overload=bool(abs(tension) > self._safe),
            extrapolated=bool(extra_a),
        )


# --------------------------------------------------------------------------- encoder


def encode_sy016_lines(
    tension_n: ArrayLike,
    config: Sy016Config | None = None,
    *,
    decimals: int = 2,
    width: int = 8,
    unit_text: str | None = None,
    line_ending: Literal["\r\n", "\r", "\n"] = "\r\n",
) -> list[bytes]:
    """Tensions -> SY016 lines, one per value (the inverse of :class:`Sy016Parser`).

    Parameters
    ----------
    tension_n : array_like
        Tensions, N.
    config : Sy016Config, optional
        Unit and calibration to invert (``Sy016Config()`` by default). Only the default line
        format is written.
    decimals, width : int, default 2, 8
        The number as ``f"{x:+0{width}.{decimals}f}"``: ``+0036.85``.
    unit_text : str, optional
        Unit written after a blank; default the config's unit; ``""`` writes none.
    line_ending : {"\\r\\n", "\\r", "\\n"}, default "\\r\\n"
        Line end.

    Returns
    -------
    list of bytes
        One line per tension, its end included.
    """
    cfg = Sy016Config() if config is None else config
    if line_ending not in ("\r\n", "\r", "\n"):
        raise ValueError(f"line_ending must be CR LF, CR or LF, got {line_ending!r}")
    t = np.atleast_1d(np.asarray(tension_n, dtype=np.float64))
    if not np.all(np.isfinite(t)):
        raise ValueError("tension_n must be finite")
    numbers = cfg.uncalibrate(t / cfg.n_per_unit)
    unit = cfg.unit if unit_text is None else unit_text
    tail = (f" {unit}" if unit else "") + line_ending
    return [f"{x:+0{width}.{decimals}f}{tail}".encode("ascii") for x in numbers.tolist()]


def encode_sy016(
    tension_n: ArrayLike, config: Sy016Config | None = None, **kwargs: object
) -> bytes:
    """``b"".join(encode_sy016_lines(tension_n, config, **kwargs))``: a fixture stream."""
    return b"".join(encode_sy016_lines(tension_n, config, **kwargs))  # type: ignore[arg-type]


def encode_series(
    t_s: ArrayLike,
    tension_n: ArrayLike,
    config: Sy016Config | None = None,
    *,
    rate_hz: float = 5.0,
    start_s: float | None = None,
    **kwargs: object,
) -> tuple[NDArray[np.float64], list[bytes]]:
    """A tension time series -> the SY016's lines at its output rate (5 Hz).

    Parameters
    ----------
    t_s, tension_n : array_like
        Times (s, increasing) and tensions (N) of a simulated or recorded series.
    config : Sy016Config, optional
        Unit and calibration.
    rate_hz : float, default 5.0
        Output rate of the conditioner.
    start_s : float, optional
        Time of the first line; default the series' first time.
    **kwargs
        Passed to :func:`encode_sy016_lines` (decimals, width, unit_text, line_ending).

    Returns
    -------
    times : ndarray
        Time of each line (the conditioner's sample), s.
    lines : list of bytes
        The lines, tension linearly interpolated at those times.
    """
    t = np.asarray(t_s, dtype=np.float64)
    y = np.asarray(tension_n, dtype=np.float64)
    if t.ndim != 1 or t.shape != y.shape or t.size < 1:
        raise ValueError("t_s and tension_n must be 1-D of the same non-zero length")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t_s must be strictly increasing")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    t0 = float(t[0]) if start_s is None else float(start_s)
    n = int(math.floor((t[-1] - t0) * rate_hz + 1e-9)) + 1
    times = t0 + np.arange(max(0, n)) / rate_hz
    return times, encode_sy016_lines(np.interp(times, t, y), config, **kwargs)  # type: ignore[arg-type]

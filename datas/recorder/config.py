"""The recorder's configuration: ``FIELD.toml`` read with :mod:`tomllib` into frozen dataclasses.

Config is data. :func:`load_config` reads a file, :func:`parse_config` a mapping; both check
every key and value once and raise :class:`RecorderConfigError` listing *every* problem, one
line each, naming the key (``FIELD.toml: devices.rover.baud: must be an integer > 0, got -5``;
``FIELD.toml: devices.rover.watchdog: unknown key (did you mean watchdog_s?)``).
:func:`dump_config` writes a configuration back as TOML (the replay writes the one it
generates beside its output).

Layout (``examples/FIELD.toml`` is the paper's set-up)::

    [flight]    name, date (ISO; default: the UTC date at start), notes
    [output]    path (relative to the config file; {name}, {date}, {time} are filled in),
                flush_interval_s, chunk_size
    [site]      the datas.site record (flight-format.md): base_lat_deg, base_lon_deg, ...
    [aerostat]  the datas.aerostat record (default: the paper's aerostat, Table 3)
    [clock]     any field of datas.clock.ClockConfig (reference_path, path_latency_ms, ...)
    [recorder]  queue_size, backlog_limit, diagnostics_period_s, max_hold_s, time_scale
    [devices.NAME]  one table per device (keys: :class:`DeviceConfig`)

Device types: ``novatel`` (a NovAtel receiver: positions to ``/gnss/NAME/position``, stamped
with the receiver's GPST, its arrivals discipline the clock) and ``line`` (a host-stamped
instrument sending one reading per text line: the example parser hook of
:mod:`datas.recorder.devices`).
"""

from __future__ import annotations

import datetime as dt
import difflib
import math
import re
import string
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from datas.clock import ClockConfig
from datas.drivers.transport import DEFAULT_BAUD, KNOWN_SCHEMES
from datas.errors import ConfigError, DatasError
from datas.flight import PAPER_AEROSTAT, AerostatInfo, Site
from datas.flight.schemas import SCHEMA_NAMES, expected_schema

__all__ = [
    "DEVICE_TYPES",
    "DeviceConfig",
    "FlightSettings",
    "OutputConfig",
    "RecorderConfig",
    "RecorderConfigError",
    "RecorderSettings",
    "config_to_dict",
    "dump_config",
    "load_config",
    "parse_config",
    "toml_value",
]

#: Device types the recorder knows (each has a parser adapter in datas.recorder.devices).
DEVICE_TYPES = ("novatel", "line")

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")
_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")
_PLACEHOLDERS = ("name", "date", "time")


class RecorderConfigError(ConfigError):
    """One or more configuration errors; ``errors`` holds one line per problem."""

    def __init__(self, errors: list[str]) -> None:
        self.errors = tuple(errors)
        if len(errors) == 1:
            msg = errors[0]
        else:
            msg = f"{len(errors)} configuration errors:\n  " + "\n  ".join(errors)
        super().__init__(msg)


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class FlightSettings:
    """``[flight]``: the ``datas.flight`` record of the file (source ``"acquired"``).

    Attributes
    ----------
    name : str
        Flight name (also fills ``{name}`` in the output path).
    date : str or None
        ISO date; None takes the UTC date when the recording starts.
    notes : str
        Free text.
    """

    name: str
    date: str | None = None
    notes: str = ""


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: where and how the flight file is written.

    Attributes
    ----------
    path : str
        The flight file; relative paths are taken from `base_dir`. ``{name}``, ``{date}``
        (``YYYY-MM-DD``) and ``{time}`` (UTC ``HHMMSS`` at start) are filled in.
    flush_interval_s : float
        Longest time between chunk flushes (each fsynced), s: what a crash can lose.
    chunk_size : int
        Bytes of messages after which a chunk is closed anyway.
    base_dir : Path
        Folder relative paths are taken from (the config file's).
    """

    path: str = "{date}_{name}.mcap"
    flush_interval_s: float = 1.0
    chunk_size: int = 256 * 1024
    base_dir: Path = field(default=Path("."), compare=False)

    def resolve(self, name: str, date: str, start: dt.datetime) -> Path:
        """The flight file's path for a recording named `name` starting at `start` (UTC)."""
        text = self.path.format(name=name, date=date, time=start.strftime("%H%M%S"))
        p = Path(text).expanduser()
        return p if p.is_absolute() else self.base_dir / p


@dataclass(frozen=True)
class RecorderSettings:
    """``[recorder]``: queue and cadence of the daemon.

    Attributes
    ----------
    queue_size : int
        Items the reader -> writer queue holds. When it is full, readers keep items in a
        backlog (counted and reported: the disk is not keeping up).
    backlog_limit : int
        Items a reader may hold in its backlog before the oldest are dropped, counted in
        ``dropped`` and logged.
    diagnostics_period_s : float
        Period of ``/diagnostics/<device>``, s of host time.
    max_hold_s : float
        Longest time items wait for the clock to lock, host s: past it they are written with
        the clock's best estimate (its uncertainty goes into ``datas.time``), so that a clock
        that cannot lock does not hold a flight's raw bytes in memory (and lose them in a crash).
    time_scale : float
        Replays only: the host clock is taken to run this many times faster (a fixture played
        at ``--speed N`` keeps its own timing). 1 in the field.
    """

    queue_size: int = 10_000
    backlog_limit: int = 1_000_000
    diagnostics_period_s: float = 1.0
    max_hold_s: float = 300.0
    time_scale: float = 1.0


@dataclass(frozen=True)
class DeviceConfig:
    """``[devices.NAME]``: one instrument.

    Attributes
    ----------
    name : str
        Device name: ``/raw/NAME``, ``/diagnostics/NAME``.
    type : str
        ``"novatel"`` or ``"line"`` (:data:`DEVICE_TYPES`).
    url : str
        pyserial URL: a device path, ``socket://host:port``, ``rfc2217://``, ``loop://``.
    baud : int
        Serial line rate, bit/s; also the rate used to back-date a frame's first byte (for a
        ``socket://`` SeriaLan port: its serial side).
    commands : tuple of str
        Start-up commands sent at every (re)connection, each followed by CR LF; each reply is
        checked (``<OK``) for a ``novatel`` device.
    reply_timeout_s : float
        Longest wait for the reply to one command, s.
    nominal_period_s : float
        The device's message period, s (10 Hz rover: 0.1).
    watchdog_s : float
        Silence after which the link is taken as dead and reopened, s of host time
        (default: ``max(5 * nominal_period_s, 2)``).
    reconnect_min_s, reconnect_max_s : float
        Back-off between reopening attempts: doubles from min to max, s.
    clock_path : str
        The path the device's bytes come by, for the clock. Default: its name for a GNSS
        receiver; for a host-stamped device the reference path (a direct port), or the path
        of the receiver whose link it shares (``"rover"`` for the load cell on the SeriaLan).
    discipline : bool
        Feed this device's log arrivals to the clock (default: true for ``novatel``).
    topic : str
        Topic of its readings (``novatel``: ``/gnss/NAME/position``).
    schema : str or None
        ``line``: schema of its readings (``datas.Tension``).
    value_field : str or None
        ``line``: payload field of the number read from each line (``tension_n``).
    scale, offset : float
        ``line``: ``value = scale * number + offset``.
    raw_field : str or None
        ``line``: payload field holding the line as sent (``raw``), if any.
    constants : tuple of (str, value)
        ``line``: fields with a fixed value (``height_m = 10.0``).
    device_latency_ms : float
        ``line``: latency from the reading to its first byte on the line, subtracted, ms.
    read_size : int
        Largest read, bytes.
    enabled : bool
        False leaves the device out (placeholders).
    """

    name: str
    type: str
    url: str
    baud: int = DEFAULT_BAUD
    commands: tuple[str, ...] = ()
    reply_timeout_s: float = 2.0
    nominal_period_s: float = 1.0
    watchdog_s: float = 5.0
    reconnect_min_s: float = 0.5
    reconnect_max_s: float = 10.0
    clock_path: str = ""
    discipline: bool = False
    topic: str = ""
    schema: str | None = None
    value_field: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    raw_field: str | None = None
    constants: tuple[tuple[str, Any], ...] = ()
    device_latency_ms: float = 0.0
    read_size: int = 4096
    enabled: bool = True


@dataclass(frozen=True)
class RecorderConfig:
    """A whole ``FIELD.toml``.

    Attributes
    ----------
    flight : FlightSettings
    output : OutputConfig
    site : Site
    aerostat : AerostatInfo
    clock : ClockConfig
    recorder : RecorderSettings
    devices : tuple of DeviceConfig
        The enabled devices, in file order.
    source : Path or None
        The file it was read from.
    """

    flight: FlightSettings
    output: OutputConfig
    site: Site
    aerostat: AerostatInfo
    clock: ClockConfig
    recorder: RecorderSettings
    devices: tuple[DeviceConfig, ...]
    source: Path | None = field(default=None, compare=False)

    def device(self, name: str) -> DeviceConfig:
        """The device called `name`."""
        for d in self.devices:
            if d.name == name:
                return d
        raise ConfigError(f"no device {name!r}; devices: {', '.join(self.device_names)}")

    @property
    def device_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.devices)

    def with_output(self, path: str | Path) -> RecorderConfig:
        """The same configuration writing to `path` (no placeholders filled in)."""
        text = str(Path(path).absolute()).replace("{", "{{").replace("}", "}}")
        return replace(self, output=replace(self.output, path=text))


# --------------------------------------------------------------------------- checking


class _Checker:
    """Collects errors while reading a TOML mapping."""

    def __init__(self, where: str) -> None:
        self.where = where
        self.errors: list[str] = []

    def error(self, key: str, message: str) -> None:
        self.errors.append(f"{self.where}: {key}: {message}")

    def table(self, data: Mapping[str, Any], key: str, prefix: str = "") -> Mapping[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, Mapping):
            self.error(prefix + key, f"must be a table, got {_show(value)}")
            return {}
        return value

    def unknown(
        self, data: Mapping[str, Any], allowed: tuple[str, ...] | set[str], prefix: str
    ) -> None:
        for k in data:
            if k not in allowed:
                close = difflib.get_close_matches(k, list(allowed), n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]}?)" if close else ""
                known = "" if hint else f"; known keys: {', '.join(sorted(allowed))}"
                self.error(prefix + k, f"unknown key{hint}{known}")

    def get(
        self,
        data: Mapping[str, Any],
        key: str,
        kind: str,
        default: Any,
        prefix: str,
        *,
        required: bool = False,
        low: float | None = None,
        low_open: bool = False,
        high: float | None = None,
    ) -> Any:
        if key not in data:
            if required:
                self.error(prefix + key, "is required")
            return default
        v = data[key]
        full = prefix + key
        if kind == "str":
            if not isinstance(v, str):
                self.error(full, f"must be a string, got {_show(v)}")
                return default
            return v
        if kind == "bool":
            if not isinstance(v, bool):
                self.error(full, f"must be true or false, got {_show(v)}")
                return default
            return v
        if kind == "strs":
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                self.error(full, f"must be a list of strings, got {_show(v)}")
                return default
            return tuple(v)
        if kind in ("int", "float"):
            ok = isinstance(v, int) if kind == "int" else isinstance(v, int | float)
            if isinstance(v, bool) or not ok or (kind == "float" and not math.isfinite(v)):
                what = "an integer" if kind == "int" else "a number"
                self.error(full, f"must be {what}{_range(low, low_open, high)}, got {_show(v)}")
                return default
            bad = (low is not None and (v <= low if low_open else v < low)) or (
                high is not None and v > high
            )
            if bad:
                what = "an integer" if kind == "int" else "a number"
                self.error(full, f"must be {what}{_range(low, low_open, high)}, got {_show(v)}")
                return default
            return int(v) if kind == "int" else float(v)
        raise AssertionError(kind)


def _num_text(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _range(low: float | None, low_open: bool, high: float | None) -> str:
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {_num_text(low)}")
    if high is not None:
        parts.append(f"<= {_num_text(high)}")
    return (" " + " and ".join(parts)) if parts else ""


def _show(v: Any) -> str:
    if isinstance(v, Mapping):
        return "a table"
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


# --------------------------------------------------------------------------- sections


def _flight(c: _Checker, data: Mapping[str, Any]) -> FlightSettings:
    t = c.table(data, "flight")
    if "flight" not in data:
        c.error("flight", "the [flight] table is required (at least its name)")
    c.unknown(t, ("name", "date", "notes"), "flight.")
    name = c.get(t, "name", "str", "flight", "flight.", required="flight" in data)
    if "name" in t and isinstance(name, str) and not name.strip():
        c.error("flight.name", "must not be empty")
    date = c.get(t, "date", "str", None, "flight.")
    if date is not None:
        try:
            dt.date.fromisoformat(date)
        except ValueError:
            c.error("flight.date", f"must be an ISO date (YYYY-MM-DD), got {date!r}")
    notes = c.get(t, "notes", "str", "", "flight.")
    return FlightSettings(name, date, notes)


def _output(c: _Checker, data: Mapping[str, Any], base_dir: Path) -> OutputConfig:
    t = c.table(data, "output")
    c.unknown(t, ("path", "flush_interval_s", "chunk_size"), "output.")
    d = OutputConfig()
    path = c.get(t, "path", "str", d.path, "output.")
    try:
        names = [f for _, f, _, _ in string.Formatter().parse(path) if f is not None]
    except ValueError as e:
        c.error("output.path", f"bad placeholder in {path!r}: {e}")
        names = []
    for n in names:
        if n not in _PLACEHOLDERS:
            c.error(
                "output.path", f"unknown placeholder {{{n}}}; known: {{name}}, {{date}}, {{time}}"
            )
    if not path.strip():
        c.error("output.path", "must not be empty")
    elif not path.endswith(".mcap"):
        c.error("output.path", f"must name an .mcap file, got {path!r}")
    flush = c.get(t, "flush_interval_s", "float", d.flush_interval_s, "output.", low=0.05, high=10)
    chunk = c.get(t, "chunk_size", "int", d.chunk_size, "output.", low=1024)
    return OutputConfig(path, flush, chunk, base_dir)


def _site(c: _Checker, data: Mapping[str, Any]) -> Site:
    if "site" not in data:
        c.error("site", "the [site] table is required (base_lat_deg, base_lon_deg, base_height_m)")
    t = c.table(data, "site")
    names = tuple(f.name for f in fields(Site))
    c.unknown(t, names, "site.")
    kw: dict[str, float] = {}
    required = ("base_lat_deg", "base_lon_deg", "base_height_m")
    bounds = {"base_lat_deg": (-90.0, 90.0), "base_lon_deg": (-180.0, 360.0)}
    for n in names:
        lo, hi = bounds.get(n, (None, None))
        req = n in required and "site" in data
        v = c.get(t, n, "float", None, "site.", required=req, low=lo, high=hi)
        if v is not None:
            kw[n] = v
    try:
        return Site(**kw) if all(k in kw for k in required) else Site(0.0, 0.0, 0.0)
    except DatasError as e:
        m = re.match(r"datas\.site\.(\w+) = (.*)", str(e))
        if m:
            c.error(f"site.{m.group(1)}", f"= {m.group(2)}")
        else:
            c.error("site", str(e))
        return Site(0.0, 0.0, 0.0)


def _aerostat(c: _Checker, data: Mapping[str, Any]) -> AerostatInfo:
    if "aerostat" not in data:
        return PAPER_AEROSTAT
    t = c.table(data, "aerostat")
    main = ("diameter_m", "volume_m3", "net_lift_n", "free_lift_n", "mass_kg")
    kw: dict[str, float] = {}
    extra: dict[str, float] = {}
    for k in t:
        v = c.get(t, k, "float", None, "aerostat.")
        if v is not None:
            (kw if k in main else extra)[k] = v
    for k in main[:3]:
        if k not in t:
            c.error(f"aerostat.{k}", "is required in [aerostat]")
    try:
        return AerostatInfo(**kw, extra=extra) if all(k in kw for k in main[:3]) else PAPER_AEROSTAT
    except DatasError as e:
        c.error("aerostat", str(e).removeprefix("datas.aerostat."))
        return PAPER_AEROSTAT


def _clock(c: _Checker, data: Mapping[str, Any]) -> ClockConfig:
    t = c.table(data, "clock")
    names = tuple(f.name for f in fields(ClockConfig))
    c.unknown(t, names, "clock.")
    kw = {k: v for k, v in t.items() if k in names}
    if "path_latency_ms" in kw and not isinstance(kw["path_latency_ms"], Mapping):
        c.error("clock.path_latency_ms", "must be a table of path = ms")
        kw.pop("path_latency_ms")
    try:
        return ClockConfig(**kw)
    except DatasError as e:
        m = re.match(r"ClockConfig\.(\w+)(\[[^]]*\])? (.*)", str(e))
        if m:
            c.error(f"clock.{m.group(1)}", (m.group(2) or "") + m.group(3))
        else:
            c.error("clock", str(e).replace("ClockConfig.", ""))
        return ClockConfig()


def _recorder(c: _Checker, data: Mapping[str, Any]) -> RecorderSettings:
    t = c.table(data, "recorder")
    names = tuple(f.name for f in fields(RecorderSettings))
    c.unknown(t, names, "recorder.")
    d = RecorderSettings()
    p = "recorder."
    return RecorderSettings(
        queue_size=c.get(t, "queue_size", "int", d.queue_size, p, low=1),
        backlog_limit=c.get(t, "backlog_limit", "int", d.backlog_limit, p, low=0),
        diagnostics_period_s=c.get(
            t, "diagnostics_period_s", "float", d.diagnostics_period_s, p, low=0.01, high=60
        ),
        max_hold_s=c.get(t, "max_hold_s", "float", d.max_hold_s, p, low=1.0),
        time_scale=c.get(t, "time_scale", "float", d.time_scale, p, low=0, low_open=True, high=1e4),
    )


_COMMON_KEYS = (
    "type",
    "url",
    "baud",
    "commands",
    "reply_timeout_s",
    "nominal_period_s",
    "watchdog_s",
    "reconnect_min_s",
    "reconnect_max_s",
    "clock_path",
    "discipline",
    "topic",
    "read_size",
    "enabled",
)
_LINE_KEYS = (
    "schema",
    "value_field",
    "scale",
    "offset",
    "raw_field",
    "constants",
    "device_latency_ms",
)


def _check_url(c: _Checker, key: str, url: str) -> None:
    if not url.strip():
        c.error(key, "must not be empty")
        return
    m = _SCHEME.match(url)
    if m is not None and m.group(1).lower() not in KNOWN_SCHEMES:
        known = ", ".join(f"{s}://" for s in KNOWN_SCHEMES)
        c.error(
            key,
            f"unknown URL scheme {m.group(1)!r} in {url!r}; pyserial knows {known} "
            "or a device path",
        )
    elif m is not None and m.group(1).lower() in ("socket", "rfc2217"):
        hostport = url[m.end() :].split("?", 1)[0].rstrip("/")
        host, _, port = hostport.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            c.error(key, f"{url!r} must be {m.group(1)}://HOST:PORT")


def _device(c: _Checker, name: str, t: Mapping[str, Any]) -> DeviceConfig | None:
    p = f"devices.{name}."
    if not _NAME.match(name):
        c.error(f"devices.{name}", "device names are a letter then letters, digits, _ or -")
    dtype = c.get(t, "type", "str", None, p, required=True)
    if dtype is not None and dtype not in DEVICE_TYPES:
        close = difflib.get_close_matches(dtype, DEVICE_TYPES, n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        c.error(
            p + "type", f"unknown device type {dtype!r}{hint}; known: {', '.join(DEVICE_TYPES)}"
        )
        dtype = None
    allowed = _COMMON_KEYS + (_LINE_KEYS if dtype == "line" else ())
    if dtype is None:
        allowed = _COMMON_KEYS + _LINE_KEYS
    c.unknown(t, allowed, p)
    url = c.get(t, "url", "str", "", p, required=True)
    if "url" in t and isinstance(url, str):
        _check_url(c, p + "url", url)
    baud = c.get(t, "baud", "int", DEFAULT_BAUD, p, low=50, high=4_000_000)
    commands = c.get(t, "commands", "strs", (), p)
    for i, cmd in enumerate(commands):
        if not cmd.strip() or "\r" in cmd or "\n" in cmd:
            c.error(f"{p}commands[{i}]", f"must be one non-empty line, got {cmd!r}")
    reply = c.get(t, "reply_timeout_s", "float", 2.0, p, low=0, low_open=True, high=60)
    period = c.get(t, "nominal_period_s", "float", 1.0, p, low=0, low_open=True, high=3600)
    watchdog = c.get(t, "watchdog_s", "float", max(5 * period, 2.0), p, low=0, low_open=True)
    if watchdog < period and "watchdog_s" in t:
        c.error(
            p + "watchdog_s",
            f"must be longer than nominal_period_s ({period:g} s), got {watchdog:g}",
        )
    rmin = c.get(t, "reconnect_min_s", "float", 0.5, p, low=0, low_open=True, high=600)
    rmax = c.get(t, "reconnect_max_s", "float", max(10.0, rmin), p, low=0, low_open=True)
    if rmax < rmin:
        c.error(p + "reconnect_max_s", f"must be >= reconnect_min_s ({rmin:g}), got {rmax:g}")
    # a GNSS receiver's path is its own; a host-stamped device's is the reference path's (a
    # direct port) unless it shares another's link (the load cell on the rover's SeriaLan)
    clock_path = c.get(t, "clock_path", "str", name if dtype == "novatel" else "", p)
    if "clock_path" in t and not clock_path:
        c.error(p + "clock_path", "must not be empty")
    discipline = c.get(t, "discipline", "bool", dtype == "novatel", p)
    if discipline and dtype == "line":
        c.error(
            p + "discipline",
            "a line device carries no time of its own; it cannot discipline the clock",
        )
    read_size = c.get(t, "read_size", "int", 4096, p, low=1, high=1 << 20)
    enabled = c.get(t, "enabled", "bool", True, p)
    topic = c.get(t, "topic", "str", f"/gnss/{name}/position" if dtype == "novatel" else "", p,
                  required=dtype == "line")  # fmt: skip
    schema = value_field = raw_field = None
    scale, offset, latency = 1.0, 0.0, 0.0
    constants: tuple[tuple[str, Any], ...] = ()
    if dtype == "line":
        schema = c.get(t, "schema", "str", None, p, required=True)
        if schema is not None and not schema.startswith("datas.") and schema not in SCHEMA_NAMES:
            c.error(p + "schema", f"must be a datas.<Type> schema, got {schema!r}")
        value_field = c.get(t, "value_field", "str", None, p, required=True)
        scale = c.get(t, "scale", "float", 1.0, p)
        offset = c.get(t, "offset", "float", 0.0, p)
        raw_field = c.get(t, "raw_field", "str", None, p)
        latency = c.get(t, "device_latency_ms", "float", 0.0, p, low=0)
        ct = c.table(t, "constants", p)
        for k, v in ct.items():
            if isinstance(v, bool | str) or (isinstance(v, int | float) and math.isfinite(v)):
                continue
            c.error(f"{p}constants.{k}", f"must be a number, string or boolean, got {_show(v)}")
        constants = tuple(sorted(ct.items()))
    if topic:
        if not topic.startswith("/") or topic.endswith("/") or "//" in topic:
            c.error(p + "topic", f"must look like /a/b, got {topic!r}")
        rule = expected_schema(topic)
        want = "datas.GnssPosition" if dtype == "novatel" else schema
        if rule is not None and rule.schema is not None and want and rule.schema != want:
            c.error(
                p + "topic",
                f"{topic} carries {rule.schema} by the flight-file contract, not {want}",
            )
        if topic.startswith(("/raw/", "/diagnostics/")) or topic == "/events":
            c.error(p + "topic", f"{topic} is written by the recorder itself")
    if dtype is None:
        return None
    return DeviceConfig(
        name=name,
        type=dtype,
        url=url,
        baud=baud,
        commands=commands,
        reply_timeout_s=reply,
        nominal_period_s=period,
        watchdog_s=watchdog,
        reconnect_min_s=rmin,
        reconnect_max_s=rmax,
        clock_path=clock_path,
        discipline=discipline,
        topic=topic,
        schema=schema,
        value_field=value_field,
        scale=scale,
        offset=offset,
        raw_field=raw_field,
        constants=constants,
        device_latency_ms=latency,
        read_size=read_size,
        enabled=enabled,
    )


_SECTIONS = ("flight", "output", "site", "aerostat", "clock", "recorder", "devices")


def parse_config(
    data: Mapping[str, Any], *, where: str = "config", base_dir: Path | None = None
) -> RecorderConfig:
    """Check a configuration mapping (as :func:`tomllib.loads` gives) and build it.

    Parameters
    ----------
    data : mapping
        The TOML document.
    where : str
        What to call it in error lines (the file name).
    base_dir : Path, optional
        Folder relative output paths are taken from (default: the current folder).

    Returns
    -------
    RecorderConfig

    Raises
    ------
    RecorderConfigError
        Every problem found, one line each, naming the key.
    """
    c = _Checker(where)
    c.unknown(data, _SECTIONS, "")
    flight = _flight(c, data)
    output = _output(c, data, base_dir or Path("."))
    site = _site(c, data)
    aerostat = _aerostat(c, data)
    clock = _clock(c, data)
    recorder = _recorder(c, data)
    devs_t = c.table(data, "devices")
    if "devices" in data and not devs_t and isinstance(data.get("devices"), Mapping):
        c.error("devices", "no device: add at least one [devices.NAME] table")
    elif "devices" not in data:
        c.error("devices", "no device: add at least one [devices.NAME] table")
    devices: list[DeviceConfig] = []
    for name, t in devs_t.items():
        if not isinstance(t, Mapping):
            c.error(f"devices.{name}", f"must be a table, got {_show(t)}")
            continue
        d = _device(c, name, t)
        if d is not None and d.enabled:
            devices.append(d)
    topics: dict[str, str] = {}
    urls: dict[str, str] = {}
    for d in devices:
        if d.topic in topics:
            c.error(f"devices.{d.name}.topic", f"{d.topic} is already written by {topics[d.topic]}")
        topics.setdefault(d.topic, d.name)
        if d.url in urls and d.url != "loop://":
            c.error(f"devices.{d.name}.url", f"{d.url} is already opened by {urls[d.url]}")
        urls.setdefault(d.url, d.name)
    ref = clock.reference_path
    devices = [d if d.clock_path else replace(d, clock_path=ref) for d in devices]
    disciplining = [d for d in devices if d.discipline]
    known = {ref} | {d.clock_path for d in disciplining} | {k for k, _ in clock.path_latency_ms}
    for d in devices:
        if not d.discipline and d.clock_path not in known:
            c.error(
                f"devices.{d.name}.clock_path",
                f"{d.clock_path!r} is neither the reference path ({ref!r}), nor a GNSS device's "
                "path, nor in clock.path_latency_ms: its latency would never be known",
            )
    if disciplining and not any(d.clock_path == ref for d in disciplining):
        paths = ", ".join(sorted({d.clock_path for d in disciplining}))
        c.error(
            "clock.reference_path",
            f"{ref!r} is not the clock_path of any GNSS device that disciplines the clock "
            f"(they are: {paths})",
        )
    if c.errors:
        raise RecorderConfigError(c.errors)
    return RecorderConfig(flight, output, site, aerostat, clock, recorder, tuple(devices))


def load_config(path: str | Path) -> RecorderConfig:
    """Read and check a ``FIELD.toml``.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    RecorderConfig
        With ``source`` set and relative output paths taken from the file's folder.

    Raises
    ------
    ConfigError
        The file is missing or not TOML (one line).
    RecorderConfigError
        Every problem in it, one line each.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such configuration file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: cannot read: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
    cfg = parse_config(data, where=str(p), base_dir=p.parent)
    return replace(cfg, source=p)


# --------------------------------------------------------------------------- writing


def config_to_dict(cfg: RecorderConfig) -> dict[str, Any]:
    """The configuration as a TOML-shaped mapping (:func:`parse_config` reads it back)."""
    flight: dict[str, Any] = {"name": cfg.flight.name, "notes": cfg.flight.notes}
    if cfg.flight.date is not None:
        flight["date"] = cfg.flight.date
    site = {f.name: getattr(cfg.site, f.name) for f in fields(Site)}
    aer = cfg.aerostat
    aerostat: dict[str, Any] = {
        "diameter_m": aer.diameter_m,
        "volume_m3": aer.volume_m3,
        "net_lift_n": aer.net_lift_n,
    }
    if aer.free_lift_n is not None:
        aerostat["free_lift_n"] = aer.free_lift_n
    if aer.mass_kg is not None:
        aerostat["mass_kg"] = aer.mass_kg
    aerostat.update(aer.extra)
    clock: dict[str, Any] = {}
    default_clock = ClockConfig()
    for f in fields(ClockConfig):
        v = getattr(cfg.clock, f.name)
        if v != getattr(default_clock, f.name):
            clock[f.name] = dict(v) if f.name == "path_latency_ms" else v
    devices: dict[str, Any] = {}
    for d in cfg.devices:
        t: dict[str, Any] = {
            "type": d.type,
            "url": d.url,
            "baud": d.baud,
            "commands": list(d.commands),
            "reply_timeout_s": d.reply_timeout_s,
            "nominal_period_s": d.nominal_period_s,
            "watchdog_s": d.watchdog_s,
            "reconnect_min_s": d.reconnect_min_s,
            "reconnect_max_s": d.reconnect_max_s,
            "clock_path": d.clock_path,
            "discipline": d.discipline,
            "topic": d.topic,
            "read_size": d.read_size,
        }
        if d.type == "line":
            t.update(
                schema=d.schema,
                value_field=d.value_field,
                scale=d.scale,
                offset=d.offset,
                device_latency_ms=d.device_latency_ms,
                constants=dict(d.constants),
            )
            if d.raw_field is not None:
                t["raw_field"] = d.raw_field
        devices[d.name] = t
    return {
        "flight": flight,
        "output": {
            "path": cfg.output.path,
            "flush_interval_s": cfg.output.flush_interval_s,
            "chunk_size": cfg.output.chunk_size,
        },
        "site": {k: v for k, v in site.items() if v is not None},
        "aerostat": aerostat,
        "clock": clock,
        "recorder": {f.name: getattr(cfg.recorder, f.name) for f in fields(RecorderSettings)},
        "devices": devices,
    }


def toml_value(v: Any) -> str:
    """One TOML value (string, number, boolean, array or inline table) as text."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"TOML cannot hold {v!r} here")
        return repr(v)
    if isinstance(v, str):
        out = v.replace("\\", "\\\\").replace('"', '\\"')
        out = out.replace("\r", "\\r").replace("\n", "\\n").replace("\t", "\\t")
        return f'"{out}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else toml_value(k)


def _emit_table(lines: list[str], name: str, table: Mapping[str, Any]) -> None:
    lines.append(f"[{name}]")
    for k, v in table.items():
        if v is not None:
            lines.append(f"{_toml_key(k)} = {toml_value(v)}")
    lines.append("")


def dump_config(cfg: RecorderConfig | Mapping[str, Any], header: str = "") -> str:
    """A configuration (or its :func:`config_to_dict` mapping) as TOML text."""
    data = config_to_dict(cfg) if isinstance(cfg, RecorderConfig) else cfg
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    if lines:
        lines.append("")
    for name, table in data.items():
        if name == "devices":
            for dname, dt_ in table.items():
                _emit_table(lines, f"devices.{_toml_key(dname)}", dt_)
        else:
            _emit_table(lines, name, table)
    return "\n".join(lines).rstrip() + "\n"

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
                flush_interval_s, chunk_size, reserve_mb (room kept to close the file on a
                full disk)
    [site]      the datas.site record (flight-format.md): base_lat_deg, base_lon_deg, ...
    [aerostat]  the datas.aerostat record (default: the paper's aerostat, Table 3)
    [clock]     any field of datas.clock.ClockConfig (reference_path, path_latency_ms, ...)
    [recorder]  queue_size, backlog_limit, diagnostics_period_s, max_hold_s, time_scale
    [devices.NAME]  one table per device (keys: :class:`DeviceConfig`)

Device types:

* ``novatel``: a NovAtel receiver: positions to ``/gnss/NAME/position``, stamped with the
  receiver's GPST; its arrivals discipline the clock.
* ``sy016``: the MLP75 load cell's SY016 conditioner (a serial port, or ``socket://`` through
  the SeriaLan): ``datas.Tension`` on ``/loadcell/tension``, stamped by the disciplined host
  clock; its line format, unit, calibration and capacity (:class:`~datas.drivers.sy016.
  Sy016Config` keys: ``unit``, ``pattern``, ``value_columns``, ``scale``/``offset`` or
  ``table``, ``capacity_n``, ``safe_overload``...) are device keys.
* ``daq``: an analog DAQ (``backend`` = ``pmd1208fs``, ``uldaq`` or ``fake``) with R.M. Young
  05103 anemometers (``[[devices.NAME.anemometers]]``: ``height_m``, ``speed_channel``,
  ``direction_channel``, ``vane_offset_deg``, ``declination_deg``...): raw voltages to
  ``/daq/NAME/voltages``, wind to ``/wind/<h>m/speed`` and ``/direction``
  (:class:`DaqDeviceConfig`, read by :mod:`datas.recorder.daq_reader`).
* ``line``: a host-stamped instrument sending one reading per text line (the example parser
  hook of :mod:`datas.recorder.devices`).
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
from datas.drivers.daq import BACKENDS as DAQ_BACKENDS
from datas.drivers.daq import DaqChannel, DaqConfig, PpsConfig
from datas.drivers.sy016 import UNIT_TO_N, Sy016Config
from datas.drivers.transport import DEFAULT_BAUD, KNOWN_SCHEMES
from datas.drivers.young05103 import Young05103Config, nyquist_speed_mps
from datas.errors import ConfigError, DatasError
from datas.flight import PAPER_AEROSTAT, AerostatInfo, Site
from datas.flight.schemas import SCHEMA_NAMES, expected_schema

__all__ = [
    "DEVICE_TYPES",
    "AnemometerConfig",
    "DaqDeviceConfig",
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

#: Device types the recorder knows: byte devices (a parser adapter in datas.recorder.devices)
#: and ``daq`` (an analog DAQ read by datas.recorder.daq_reader).
DEVICE_TYPES = ("novatel", "line", "sy016", "daq")

#: Analog inputs and aggregate rate of the devices a ``daq`` backend drives (USB-1208FS:
#: 8 single-ended or 4 differential inputs, 50 kS/s in all).
_DAQ_INPUTS = {"single_ended": 8, "differential": 4}
_DAQ_MAX_AGGREGATE_HZ = 50_000.0

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")
_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")
_PLACEHOLDERS = ("name", "date", "time")


class RecorderConfigError(ConfigError):
    """One or more configuration errors; ``errors`` holds one line per problem."""

    def __init__(self, errors: list[str], where: str | None = None) -> None:
        self.errors = tuple(errors)
        if len(errors) == 1:
            msg = errors[0]
        else:  # one line, naming the file once: "FIELD.toml: 2 configuration errors: a; b"
            head = f"{where}: " if where else ""
            items = [e.removeprefix(head) for e in errors]
            msg = f"{head}{len(errors)} configuration errors: " + "; ".join(items)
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
    reserve_mb : float
        Disk space kept beside the flight file (``.NAME.mcap.reserve``) to close it properly
        if the disk fills up (:mod:`datas.recorder.output`), MB; 0 for none.
    """

    path: str = "{date}_{name}.mcap"
    flush_interval_s: float = 1.0
    chunk_size: int = 256 * 1024
    base_dir: Path = field(default=Path("."), compare=False)
    reserve_mb: float = 8.0

    @property
    def reserve_bytes(self) -> int:
        return round(self.reserve_mb * 1024 * 1024)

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
class AnemometerConfig:
    """One R.M. Young 05103 on a ``daq`` device: ``[[devices.NAME.anemometers]]``.

    Attributes
    ----------
    height_m : float
        Height above ground, m: its topics are ``/wind/<h>m/speed`` and ``/wind/<h>m/direction``.
    speed_channel, direction_channel : int
        DAQ input channels of the AC speed signal and of the vane's wiper.
    excitation_channel : int or None
        DAQ input channel of the potentiometer's excitation, if measured.
    excitation_v : float
        Potentiometer excitation, V (when not measured).
    vane_offset_deg : float
        Azimuth at which the vane reads 0, deg clockwise from north (magnetic if
        `declination_deg` is used).
    declination_deg : float
        Magnetic declination, deg, east positive: directions are from true north.
    mps_per_hz : float
        Speed per Hz of the AC signal (0.098 m/s per Hz).
    """

    height_m: float
    speed_channel: int
    direction_channel: int
    excitation_channel: int | None = None
    excitation_v: float = 2.5
    vane_offset_deg: float = 0.0
    declination_deg: float = 0.0
    mps_per_hz: float = 0.098

    @property
    def label(self) -> str:
        """``"3m"``: the height as written in topics and channel names."""
        return f"{self.height_m:g}m"


@dataclass(frozen=True)
class DaqDeviceConfig:
    """What a ``daq`` device scans and decodes (the anemometer tower on the PMD-1208FS).

    Attributes
    ----------
    backend : str
        ``"pmd1208fs"`` (the USB-1208FS over libusb), ``"uldaq"`` (MCC's library) or
        ``"fake"`` (plays a voltage capture: tests and replays).
    device : str or None
        A serial number or unique id; the first device found if None.
    rate_hz : float
        Scans per second (the paper's 300 Hz: speeds up to 14.7 m/s; 1000 Hz covers 40 m/s).
    block_s : float
        Length of a block read from the DAQ (and of a ``/daq/NAME/voltages`` message), s.
    range_v : float
        Input range, +/- V.
    mode : str
        ``"single_ended"`` or ``"differential"``.
    anemometers : tuple of AnemometerConfig
        The 05103s wired to it.
    pps_channel : int or None
        DAQ input channel carrying a GNSS receiver's PPS (then samples are stamped in GPST from
        its edges, once two are seen); None without.
    pps_threshold_v : float
        Level of the PPS edge, V.
    usb_latency_ms : float
        Minimum latency from a sample to its arrival at the host, ms (not observable from the
        arrivals: a PPS measures it); subtracted.
    record_voltages : bool
        Write the raw voltages to ``/daq/NAME/voltages``.
    capture : str or None
        ``fake``: the voltage capture played (``.npz`` from :func:`datas.drivers.daq.save_capture`;
        None: zeros, or what a replay serves).
    pace : float
        ``fake``: 1 plays the capture in real time, 10 ten times faster.
    """

    backend: str = "pmd1208fs"
    device: str | None = None
    rate_hz: float = 300.0
    block_s: float = 0.1
    range_v: float = 10.0
    mode: str = "single_ended"
    anemometers: tuple[AnemometerConfig, ...] = ()
    pps_channel: int | None = None
    pps_threshold_v: float = 1.5
    usb_latency_ms: float = 0.0
    record_voltages: bool = True
    capture: str | None = None
    pace: float = 1.0

    def channels(self) -> tuple[DaqChannel, ...]:
        """The scan list: per anemometer ``ws_<h>``, ``wd_<h>`` (and ``ex_<h>``), then ``pps``."""
        out = []
        for a in self.anemometers:
            out.append(DaqChannel(f"ws_{a.label}", a.speed_channel, self.range_v, self.mode))  # type: ignore[arg-type]
            out.append(DaqChannel(f"wd_{a.label}", a.direction_channel, self.range_v, self.mode))  # type: ignore[arg-type]
            if a.excitation_channel is not None:
                out.append(
                    DaqChannel(f"ex_{a.label}", a.excitation_channel, self.range_v, self.mode)  # type: ignore[arg-type]
                )
        if self.pps_channel is not None:
            out.append(DaqChannel("pps", self.pps_channel, self.range_v, self.mode))  # type: ignore[arg-type]
        return tuple(out)

    def daq_config(self) -> DaqConfig:
        """The :class:`~datas.drivers.daq.DaqConfig` of the scan."""
        return DaqConfig(
            self.channels(),
            self.rate_hz,
            block_samples=max(1, round(self.block_s * self.rate_hz)),
            device=self.device,
        )

    def decoders(self) -> tuple[Young05103Config, ...]:
        """One :class:`~datas.drivers.young05103.Young05103Config` per anemometer, on its rows."""
        names = [c.name for c in self.channels()]
        return tuple(
            Young05103Config(
                height_m=a.height_m,
                speed_channel=names.index(f"ws_{a.label}"),
                direction_channel=names.index(f"wd_{a.label}"),
                excitation_channel=(
                    names.index(f"ex_{a.label}") if a.excitation_channel is not None else None
                ),
                excitation_v=a.excitation_v,
                mps_per_hz=a.mps_per_hz,
                vane_offset_deg=a.vane_offset_deg,
                declination_deg=a.declination_deg,
            )
            for a in self.anemometers
        )

    def pps(self) -> PpsConfig | None:
        """The PPS input, on its row, or None."""
        if self.pps_channel is None:
            return None
        names = [c.name for c in self.channels()]
        return PpsConfig(channel=names.index("pps"), threshold_v=self.pps_threshold_v)


@dataclass(frozen=True)
class DeviceConfig:
    """``[devices.NAME]``: one instrument.

    Attributes
    ----------
    name : str
        Device name: ``/raw/NAME``, ``/diagnostics/NAME``.
    type : str
        ``"novatel"``, ``"line"``, ``"sy016"`` or ``"daq"`` (:data:`DEVICE_TYPES`).
    url : str
        pyserial URL: a device path, ``socket://host:port``, ``rfc2217://``, ``loop://``.
        A ``daq`` device has none in its table: ``daq://BACKEND[/DEVICE]`` names it.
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
        ``line``, ``sy016``, ``daq``: latency from the reading to its first byte on the line
        (to its sampling for a DAQ: its anti-alias filter's delay), subtracted, ms.
    read_size : int
        Largest read, bytes.
    enabled : bool
        False leaves the device out (placeholders).
    loadcell : Sy016Config or None
        ``sy016``: the conditioner's line format, unit and calibration, the cell's capacity.
    daq : DaqDeviceConfig or None
        ``daq``: backend, rate and the anemometers.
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
    loadcell: Sy016Config | None = None
    daq: DaqDeviceConfig | None = None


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
    c.unknown(t, ("path", "flush_interval_s", "chunk_size", "reserve_mb"), "output.")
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
    reserve = c.get(t, "reserve_mb", "float", d.reserve_mb, "output.", low=0, high=1024)
    return OutputConfig(path, flush, chunk, base_dir, reserve)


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
_SY016_KEYS = (
    "unit",
    "pattern",
    "value_columns",
    "unit_columns",
    "scale",
    "offset",
    "table",
    "capacity_n",
    "safe_overload",
    "require_unit",
    "max_line_bytes",
    "device_latency_ms",
)
#: Keys of a ``daq`` device (no URL, baud or start-up commands: it is not a byte stream).
_DAQ_KEYS = (
    "type",
    "backend",
    "device",
    "rate_hz",
    "block_s",
    "range_v",
    "mode",
    "anemometers",
    "vane_offset_deg",
    "declination_deg",
    "excitation_v",
    "pps_channel",
    "pps_threshold_v",
    "usb_latency_ms",
    "device_latency_ms",
    "record_voltages",
    "capture",
    "pace",
    "watchdog_s",
    "reconnect_min_s",
    "reconnect_max_s",
    "clock_path",
    "enabled",
)
_ANEMOMETER_KEYS = (
    "height_m",
    "speed_channel",
    "direction_channel",
    "excitation_channel",
    "excitation_v",
    "vane_offset_deg",
    "declination_deg",
    "mps_per_hz",
)
#: The paper's tower: 05103s at 3, 5 and 10 m on inputs 0-5 (speed, direction in turn).
DATAS_ANEMOMETERS = tuple(
    AnemometerConfig(h, 2 * i, 2 * i + 1) for i, h in enumerate((3.0, 5.0, 10.0))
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


def _optional_int(
    c: _Checker, t: Mapping[str, Any], key: str, prefix: str, *, high: int | None = None
) -> int | None:
    if key not in t:
        return None
    v = t[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < 0 or (high is not None and v > high):
        bound = f" <= {high}" if high is not None else ""
        c.error(prefix + key, f"must be an integer >= 0{bound}, got {_show(v)}")
        return None
    return int(v)


def _pair_list(c: _Checker, t: Mapping[str, Any], key: str, prefix: str) -> Any:
    """``[[a, b], ...]`` as a tuple of float pairs, or None (absent or bad: error recorded)."""
    if key not in t:
        return None
    v = t[key]
    ok = isinstance(v, list) and all(
        isinstance(p, list)
        and len(p) == 2
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in p)
        for p in v
    )
    if not ok:
        c.error(prefix + key, f"must be a list of [number, value] pairs, got {_show(v)}")
        return None
    return tuple((float(a), float(b)) for a, b in v)


def _columns(c: _Checker, t: Mapping[str, Any], key: str, prefix: str) -> Any:
    if key not in t:
        return None
    v = t[key]
    ok = (
        isinstance(v, list)
        and len(v) == 2
        and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
        and 0 <= v[0] < v[1]
    )
    if not ok:
        c.error(prefix + key, f"must be [start, end] with 0 <= start < end, got {_show(v)}")
        return None
    return (int(v[0]), int(v[1]))


def _loadcell(c: _Checker, t: Mapping[str, Any], p: str) -> Sy016Config | None:
    """The SY016's line format and calibration (:class:`~datas.drivers.sy016.Sy016Config`)."""
    d = Sy016Config()
    kw: dict[str, Any] = {}
    unit = c.get(t, "unit", "str", d.unit, p)
    if unit.lower() not in UNIT_TO_N:
        c.error(p + "unit", f"must be one of {', '.join(UNIT_TO_N)}, got {unit!r}")
        return None
    kw["unit"] = unit
    if "pattern" in t:
        kw["pattern"] = c.get(t, "pattern", "str", None, p)
    kw["value_columns"] = _columns(c, t, "value_columns", p)
    kw["unit_columns"] = _columns(c, t, "unit_columns", p)
    kw["scale"] = c.get(t, "scale", "float", 1.0, p)
    kw["offset"] = c.get(t, "offset", "float", 0.0, p)
    kw["table"] = _pair_list(c, t, "table", p)
    kw["capacity_n"] = c.get(t, "capacity_n", "float", d.capacity_n, p, low=0, low_open=True)
    kw["safe_overload"] = c.get(t, "safe_overload", "float", d.safe_overload, p, low=1.0)
    kw["require_unit"] = c.get(t, "require_unit", "bool", False, p)
    kw["max_line_bytes"] = c.get(t, "max_line_bytes", "int", d.max_line_bytes, p, low=4)
    if kw["unit_columns"] is not None and kw["value_columns"] is None:
        c.error(p + "unit_columns", "needs value_columns (a fixed-column format)")
        return None
    if kw["table"] is not None and ("scale" in t or "offset" in t):
        c.error(p + "table", "give either a calibration table or scale/offset, not both")
        return None
    try:
        return Sy016Config(**kw)
    except DatasError as e:
        m = re.match(r"Sy016Config(?:\.(\w+))?:? (.*)", str(e))
        key, text = (m.group(1), m.group(2)) if m else (None, str(e))
        c.error(p + (key or "table"), text)
        return None


def _anemometers(c: _Checker, t: Mapping[str, Any], p: str) -> tuple[AnemometerConfig, ...]:
    defaults = {
        "vane_offset_deg": c.get(t, "vane_offset_deg", "float", 0.0, p, low=-360, high=360),
        "declination_deg": c.get(t, "declination_deg", "float", 0.0, p, low=-180, high=180),
        "excitation_v": c.get(t, "excitation_v", "float", 2.5, p, low=0, low_open=True, high=10),
    }
    if "anemometers" not in t:
        return tuple(replace(a, **defaults) for a in DATAS_ANEMOMETERS)
    raw = t["anemometers"]
    if not isinstance(raw, list) or not raw or not all(isinstance(a, Mapping) for a in raw):
        c.error(
            p + "anemometers",
            "must be a non-empty list of tables (height_m, speed_channel, direction_channel), "
            f"got {_show(raw)}",
        )
        return ()
    out = []
    for i, a in enumerate(raw):
        q = f"{p}anemometers[{i}]."
        c.unknown(a, _ANEMOMETER_KEYS, q)
        h = c.get(a, "height_m", "float", None, q, required=True, low=0, low_open=True, high=1000)
        ws = c.get(a, "speed_channel", "int", None, q, required=True, low=0, high=63)
        wd = c.get(a, "direction_channel", "int", None, q, required=True, low=0, high=63)
        ex = _optional_int(c, a, "excitation_channel", q, high=63)
        kw = {
            "excitation_v": c.get(
                a, "excitation_v", "float", defaults["excitation_v"], q, low=0, low_open=True,
                high=10,
            ),
            "vane_offset_deg": c.get(
                a, "vane_offset_deg", "float", defaults["vane_offset_deg"], q, low=-360, high=360
            ),
            "declination_deg": c.get(
                a, "declination_deg", "float", defaults["declination_deg"], q, low=-180, high=180
            ),
            "mps_per_hz": c.get(a, "mps_per_hz", "float", 0.098, q, low=0, low_open=True, high=10),
        }  # fmt: skip
        if h is None or ws is None or wd is None:
            continue
        out.append(AnemometerConfig(h, ws, wd, ex, **kw))
    return tuple(out)


def _daq(c: _Checker, t: Mapping[str, Any], p: str) -> DaqDeviceConfig | None:
    n0 = len(c.errors)
    backend = c.get(t, "backend", "str", "pmd1208fs", p)
    if backend not in DAQ_BACKENDS:
        close = difflib.get_close_matches(backend, list(DAQ_BACKENDS), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        c.error(
            p + "backend",
            f"unknown DAQ backend {backend!r}{hint}; known: {', '.join(DAQ_BACKENDS)}",
        )
    device = c.get(t, "device", "str", "", p) or None
    rate = c.get(t, "rate_hz", "float", 300.0, p, low=0, low_open=True, high=_DAQ_MAX_AGGREGATE_HZ)
    block_s = c.get(t, "block_s", "float", 0.1, p, low=0.01, high=2.0)
    range_v = c.get(t, "range_v", "float", 10.0, p, low=0, low_open=True, high=20.0)
    mode = c.get(t, "mode", "str", "single_ended", p)
    if mode not in _DAQ_INPUTS:
        c.error(p + "mode", f"must be single_ended or differential, got {mode!r}")
        mode = "single_ended"
    anems = _anemometers(c, t, p)
    pps = _optional_int(c, t, "pps_channel", p, high=63)
    pps_v = c.get(t, "pps_threshold_v", "float", 1.5, p, low=-10, high=10)
    usb = c.get(t, "usb_latency_ms", "float", 0.0, p, low=0, high=1000)
    record = c.get(t, "record_voltages", "bool", True, p)
    capture = c.get(t, "capture", "str", "", p) or None
    pace = c.get(t, "pace", "float", 1.0, p, low=0, low_open=True, high=1000)
    if backend != "fake" and (capture is not None or "pace" in t):
        key = "capture" if capture is not None else "pace"
        c.error(p + key, f"only the fake backend plays a capture (backend is {backend!r})")
    # channels: each input once, within the device's inputs
    used: dict[int, str] = {}
    inputs = _DAQ_INPUTS[mode]
    heights: dict[float, int] = {}
    for i, a in enumerate(anems):
        q = f"{p}anemometers[{i}]."
        if a.height_m in heights:
            c.error(
                q + "height_m",
                f"{a.height_m:g} m is already anemometers[{heights[a.height_m]}] "
                f"(its topics would be written twice)",
            )
        heights.setdefault(a.height_m, i)
        for key in ("speed_channel", "direction_channel", "excitation_channel"):
            ch = getattr(a, key)
            if ch is None:
                continue
            if backend == "pmd1208fs" and ch >= inputs:
                c.error(
                    q + key,
                    f"input {ch} does not exist on a USB-1208FS in {mode} mode "
                    f"(inputs 0-{inputs - 1})",
                )
            if ch in used:
                c.error(q + key, f"input {ch} is already {used[ch]}")
            used.setdefault(ch, f"anemometers[{i}].{key}")
    if pps is not None:
        if pps in used:
            c.error(p + "pps_channel", f"input {pps} is already {used[pps]}")
        elif backend == "pmd1208fs" and pps >= inputs:
            c.error(p + "pps_channel", f"input {pps} does not exist (inputs 0-{inputs - 1})")
    n_ch = len(used) + (pps is not None)
    if n_ch and rate * n_ch > _DAQ_MAX_AGGREGATE_HZ:
        c.error(
            p + "rate_hz",
            f"{rate:g} Hz x {n_ch} channels = {rate * n_ch:g} S/s is beyond the DAQ's "
            f"{_DAQ_MAX_AGGREGATE_HZ:g} S/s (at most {_DAQ_MAX_AGGREGATE_HZ / n_ch:g} Hz)",
        )
    if anems and rate * 0.2 < 4:
        c.error(p + "rate_hz", f"must be >= 20 Hz to decode 5 Hz wind speeds, got {rate:g}")
    if block_s * rate < 1:
        c.error(p + "block_s", f"must hold at least one scan at {rate:g} Hz, got {block_s:g}")
    if len(c.errors) > n0:
        return None
    cfg = DaqDeviceConfig(
        backend=backend,
        device=device,
        rate_hz=rate,
        block_s=block_s,
        range_v=range_v,
        mode=mode,
        anemometers=anems,
        pps_channel=pps,
        pps_threshold_v=pps_v,
        usb_latency_ms=usb,
        record_voltages=record,
        capture=capture,
        pace=pace,
    )
    try:
        cfg.daq_config()
        cfg.decoders()
        cfg.pps()
    except DatasError as e:
        c.error(p.rstrip("."), str(e))
        return None
    return cfg


def nyquist_note(cfg: DaqDeviceConfig) -> str:
    """``"300 Hz resolves speeds up to 14.7 m/s"``: for the log and the status screen."""
    return f"{cfg.rate_hz:g} Hz resolves wind speeds up to {nyquist_speed_mps(cfg.rate_hz):.1f} m/s"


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
    if dtype == "daq":
        return _daq_device(c, name, t, p)
    extra = {"line": _LINE_KEYS, "sy016": _SY016_KEYS}.get(dtype or "", ())
    allowed: tuple[str, ...] = _COMMON_KEYS + extra
    if dtype is None:
        allowed = tuple(dict.fromkeys(_COMMON_KEYS + _LINE_KEYS + _SY016_KEYS + _DAQ_KEYS))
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
    default_period = 0.2 if dtype == "sy016" else 1.0
    period = c.get(t, "nominal_period_s", "float", default_period, p, low=0, low_open=True,
                   high=3600)  # fmt: skip
    watchdog = c.get(t, "watchdog_s", "float", max(5 * period, 2.0), p, low=0, low_open=True)
    if watchdog < period and "watchdog_s" in t:
        c.error(
            p + "watchdog_s",
            f"must be longer than nominal_period_s ({period:g} s), got {watchdog:g}",
        )
    rmin, rmax = _backoff(c, t, p)
    # a GNSS receiver's path is its own; a host-stamped device's is the reference path's (a
    # direct port) unless it shares another's link (the load cell on the rover's SeriaLan)
    clock_path = c.get(t, "clock_path", "str", name if dtype == "novatel" else "", p)
    if "clock_path" in t and not clock_path:
        c.error(p + "clock_path", "must not be empty")
    discipline = c.get(t, "discipline", "bool", dtype == "novatel", p)
    if discipline and dtype in ("line", "sy016"):
        c.error(
            p + "discipline",
            f"a {dtype} device carries no time of its own; it cannot discipline the clock",
        )
    read_size = c.get(t, "read_size", "int", 4096, p, low=1, high=1 << 20)
    enabled = c.get(t, "enabled", "bool", True, p)
    default_topic = {"novatel": f"/gnss/{name}/position", "sy016": "/loadcell/tension"}.get(
        dtype or "", ""
    )
    topic = c.get(t, "topic", "str", default_topic, p, required=dtype == "line")
    schema = value_field = raw_field = None
    scale, offset, latency = 1.0, 0.0, 0.0
    constants: tuple[tuple[str, Any], ...] = ()
    loadcell = None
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
    elif dtype == "sy016":
        schema = "datas.Tension"
        latency = c.get(t, "device_latency_ms", "float", 0.0, p, low=0, high=10_000)
        loadcell = _loadcell(c, t, p)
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
        if topic.startswith(("/raw/", "/diagnostics/", "/daq/")) or topic == "/events":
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
        loadcell=loadcell,
    )


def _backoff(c: _Checker, t: Mapping[str, Any], p: str) -> tuple[float, float]:
    rmin = c.get(t, "reconnect_min_s", "float", 0.5, p, low=0, low_open=True, high=600)
    rmax = c.get(t, "reconnect_max_s", "float", max(10.0, rmin), p, low=0, low_open=True)
    if rmax < rmin:
        c.error(p + "reconnect_max_s", f"must be >= reconnect_min_s ({rmin:g}), got {rmax:g}")
    return rmin, rmax


def daq_url(cfg: DaqDeviceConfig) -> str:
    """``daq://pmd1208fs`` or ``daq://pmd1208fs/SERIAL``: how a DAQ device is named."""
    return f"daq://{cfg.backend}" + (f"/{cfg.device}" if cfg.device else "")


def _daq_device(c: _Checker, name: str, t: Mapping[str, Any], p: str) -> DeviceConfig | None:
    c.unknown(t, _DAQ_KEYS, p)
    daq = _daq(c, t, p)
    block_s = daq.block_s if daq is not None else 0.1
    watchdog = c.get(t, "watchdog_s", "float", max(10 * block_s, 2.0), p, low=0, low_open=True)
    if "watchdog_s" in t and watchdog <= block_s:
        c.error(p + "watchdog_s", f"must be longer than block_s ({block_s:g} s), got {watchdog:g}")
    rmin, rmax = _backoff(c, t, p)
    clock_path = c.get(t, "clock_path", "str", "", p)
    if "clock_path" in t and not clock_path:
        c.error(p + "clock_path", "must not be empty")
    latency = c.get(t, "device_latency_ms", "float", 0.0, p, low=0, high=10_000)
    enabled = c.get(t, "enabled", "bool", True, p)
    if daq is None:
        return None
    return DeviceConfig(
        name=name,
        type="daq",
        url=daq_url(daq),
        nominal_period_s=block_s,
        watchdog_s=watchdog,
        reconnect_min_s=rmin,
        reconnect_max_s=rmax,
        clock_path=clock_path,
        topic=f"/daq/{name}/voltages",
        schema="datas.VoltageBlock",
        device_latency_ms=latency,
        enabled=enabled,
        daq=daq,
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
    broken_devices = 0  # a device in error says nothing about the clock's paths
    for name, t in devs_t.items():
        if not isinstance(t, Mapping):
            c.error(f"devices.{name}", f"must be a table, got {_show(t)}")
            continue
        before = len(c.errors)
        d = _device(c, name, t)
        broken_devices += len(c.errors) > before
        if d is not None and d.enabled:
            devices.append(d)
    topics: dict[str, str] = {}
    urls: dict[str, str] = {}
    for i, d in enumerate(devices):
        if d.topic in topics:
            c.error(f"devices.{d.name}.topic", f"{d.topic} is already written by {topics[d.topic]}")
        topics.setdefault(d.topic, d.name)
        if d.daq is not None:
            for k, a in enumerate(d.daq.anemometers):
                for kind in ("speed", "direction"):
                    topic = f"/wind/{a.label}/{kind}"
                    if topic in topics:
                        c.error(
                            f"devices.{d.name}.anemometers[{k}].height_m",
                            f"{topic} is already written by {topics[topic]}",
                        )
                    topics.setdefault(topic, d.name)
            cap = d.daq.capture
            if cap is not None:
                path = Path(cap).expanduser()
                path = path if path.is_absolute() else (base_dir or Path(".")) / path
                if not path.is_file():
                    c.error(f"devices.{d.name}.capture", f"{path}: no such voltage capture")
                daq = replace(d.daq, capture=str(path))
                devices[i] = d = replace(d, daq=daq)
        if d.url in urls and d.url != "loop://":
            c.error(f"devices.{d.name}.url", f"{d.url} is already opened by {urls[d.url]}")
        urls.setdefault(d.url, d.name)
    ref = clock.reference_path
    devices = [d if d.clock_path else replace(d, clock_path=ref) for d in devices]
    disciplining = [d for d in devices if d.discipline]
    known = {ref} | {d.clock_path for d in disciplining} | {k for k, _ in clock.path_latency_ms}
    for d in devices if not broken_devices else ():
        if not d.discipline and d.clock_path not in known:
            c.error(
                f"devices.{d.name}.clock_path",
                f"{d.clock_path!r} is neither the reference path ({ref!r}), nor a GNSS device's "
                "path, nor in clock.path_latency_ms: its latency would never be known",
            )
    if not broken_devices and disciplining and not any(d.clock_path == ref for d in disciplining):
        paths = ", ".join(sorted({d.clock_path for d in disciplining}))
        c.error(
            "clock.reference_path",
            f"{ref!r} is not the clock_path of any GNSS device that disciplines the clock "
            f"(they are: {paths})",
        )
    if c.errors:
        raise RecorderConfigError(c.errors, c.where)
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
        if d.daq is not None:
            devices[d.name] = _daq_to_dict(d)
            continue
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
        if d.loadcell is not None:
            t.update(_loadcell_to_dict(d.loadcell), device_latency_ms=d.device_latency_ms)
        devices[d.name] = t
    return {
        "flight": flight,
        "output": {
            "path": cfg.output.path,
            "flush_interval_s": cfg.output.flush_interval_s,
            "chunk_size": cfg.output.chunk_size,
            "reserve_mb": cfg.output.reserve_mb,
        },
        "site": {k: v for k, v in site.items() if v is not None},
        "aerostat": aerostat,
        "clock": clock,
        "recorder": {f.name: getattr(cfg.recorder, f.name) for f in fields(RecorderSettings)},
        "devices": devices,
    }


def _loadcell_to_dict(lc: Sy016Config) -> dict[str, Any]:
    d = Sy016Config()
    out: dict[str, Any] = {"unit": lc.unit}
    if lc.pattern is not None:
        out["pattern"] = lc.pattern
    if lc.value_columns is not None:
        out["value_columns"] = list(lc.value_columns)
    if lc.unit_columns is not None:
        out["unit_columns"] = list(lc.unit_columns)
    if lc.table is not None:
        out["table"] = [list(p) for p in lc.table]
    else:
        out.update(scale=lc.scale, offset=lc.offset)
    out.update(
        capacity_n=lc.capacity_n,
        safe_overload=lc.safe_overload,
        require_unit=lc.require_unit,
    )
    if lc.max_line_bytes != d.max_line_bytes:
        out["max_line_bytes"] = lc.max_line_bytes
    return out


def _daq_to_dict(d: DeviceConfig) -> dict[str, Any]:
    q = d.daq
    assert q is not None
    t: dict[str, Any] = {"type": "daq", "backend": q.backend}
    if q.device:
        t["device"] = q.device
    t.update(rate_hz=q.rate_hz, block_s=q.block_s, range_v=q.range_v, mode=q.mode)
    if q.pps_channel is not None:
        t.update(pps_channel=q.pps_channel, pps_threshold_v=q.pps_threshold_v)
    t.update(usb_latency_ms=q.usb_latency_ms, record_voltages=q.record_voltages)
    if q.capture is not None:
        t.update(capture=q.capture, pace=q.pace)
    t.update(
        watchdog_s=d.watchdog_s,
        reconnect_min_s=d.reconnect_min_s,
        reconnect_max_s=d.reconnect_max_s,
        clock_path=d.clock_path,
        device_latency_ms=d.device_latency_ms,
    )
    anems = []
    for a in q.anemometers:
        row: dict[str, Any] = {
            "height_m": a.height_m,
            "speed_channel": a.speed_channel,
            "direction_channel": a.direction_channel,
        }
        if a.excitation_channel is not None:
            row["excitation_channel"] = a.excitation_channel
        row.update(
            excitation_v=a.excitation_v,
            vane_offset_deg=a.vane_offset_deg,
            declination_deg=a.declination_deg,
            mps_per_hz=a.mps_per_hz,
        )
        anems.append(row)
    t["anemometers"] = anems
    return t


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

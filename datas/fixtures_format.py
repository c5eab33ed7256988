"""Fixture streams: what each device sent, byte for byte, and when each read arrived.

A fixture is a folder::

    fixture.toml        what is in it (below)
    <device>.bin        the device's bytes as read, concatenated
    <device>.csv        one row per read: ``arrival_ns,length`` (header line first); the
                        arrival of the read (host time of its last byte) in integer ns from
                        the fixture's start, non-decreasing; ``length`` bytes of the .bin, in
                        order (the lengths add up to the .bin's size)

``fixture.toml``::

    format = "datas-fixture-1"
    name = "gnss-demo"
    description = "..."
    arrival_origin_gpst_ns = 1_415_116_813_000_000_000   # optional truth: GPST of arrival 0

    [flight]     name, date, notes                       (the datas.flight record)
    [site]       base_lat_deg, base_lon_deg, ...         (the datas.site record)
    [aerostat]   optional                                (the datas.aerostat record)
    [clock]      optional ClockConfig keys for the recorder (reference_path = "base")

    [[events]]   operator events during the stream: at_s (from the start), kind, value, text

    [devices.base]
    kind = "serial"                 # how a replay serves it: "serial" (a pty) or "tcp"
    stream = "base.bin"             # default <name>.bin
    chunks = "base.csv"             # default <name>.csv
    default_response = "<OK\\r\\n[COM1]"   # the reply to a command not listed below
    responses = { "LOG COM1 FOO" = "<ERROR:Invalid Message\\r\\n[COM1]" }  # "" = no reply
    # any other key is a recorder device key (datas.recorder.config.DeviceConfig):
    type = "novatel"
    baud = 115200
    nominal_period_s = 1.0
    commands = ["LOG COM1 BESTPOSB ONTIME 1", "LOG COM1 RANGEB ONTIME 1"]

An analog DAQ (the anemometers on the PMD-1208FS) is a device of kind ``"daq"``: a voltage
capture played by the fake DAQ (:class:`datas.drivers.daq.FakeDaq`'s interface) instead of a
byte stream::

    [devices.tower]
    kind = "daq"
    capture = "tower.i16"           # int16 little-endian counts, one scan after the other
    lsb_v = 0.0048828125            # volts per count (a .npz capture holds volts instead)
    rate_hz = 300.0                 # scans per second
    channels = ["ws_3m", "wd_3m", "ws_5m", "wd_5m", "ws_10m", "wd_10m"]
    start_s = 1.0                   # fixture time of the first scan, s
    clock_ppm = 40.0                # the DAQ's crystal ran this fast (default 0)
    # recorder keys of a daq device (datas.recorder.config): type, anemometers, ...
    type = "daq"

``[truth]`` (optional) names files of the generator's truth (``wind = "truth_wind.csv"``), for
tests; the format gives them no meaning.

The ``/raw/<device>`` topics of a flight file are a fixture too (:func:`fixture_from_flight`):
the bytes are the messages' data, the arrivals their log time (the GPST of their arrival at
the host, from its monotonic clock: a step of the host's wall clock, in ``publish_time``,
neither reorders nor shifts them), the devices' type, kind and commands come from the
``datas.recorder`` metadata record the recorder writes.

:func:`looped` plays a fixture several times in a row (a long stream for soak tests), its
receivers' times moved on at each repetition; :func:`densified` makes every device send
``N`` times as often (a load test at ``N`` times the nominal rates, in real time).
"""

from __future__ import annotations

import base64
import io
import json
import math
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from datas.drivers.daq import VoltageCapture, load_capture, save_capture
from datas.errors import ConfigError, DatasError
from datas.flight import PAPER_AEROSTAT, AerostatInfo, Site

__all__ = [
    "FORMAT",
    "Fixture",
    "FixtureDaq",
    "FixtureDevice",
    "FixtureEvent",
    "excerpt",
    "fixture_from_flight",
    "densified",
    "load_fixture",
    "looped",
    "save_fixture",
]

FORMAT = "datas-fixture-1"
_DEVICE_KEYS = ("kind", "stream", "chunks", "responses", "default_response")
_DAQ_KEYS = ("kind", "capture", "lsb_v", "rate_hz", "channels", "start_s", "clock_ppm")
_KINDS = ("serial", "tcp")
DEFAULT_RESPONSE = "<OK\r\n[COM1]"


@dataclass(frozen=True)
class FixtureDevice:
    """One device's recorded stream.

    Attributes
    ----------
    name : str
        Device name.
    kind : str
        ``"serial"`` (served on a pty) or ``"tcp"`` (served on a local socket).
    data : bytes
        The bytes, as read.
    arrival_ns : ndarray of int64
        Arrival of each read, ns from the fixture's start.
    lengths : ndarray of int64
        Bytes of each read.
    commands : tuple of str
        The start-up commands the recorder sends.
    responses : tuple of (str, str)
        Reply to particular commands (``""``: none).
    default_response : str
        Reply to any other command.
    recorder : dict
        Recorder device keys (``type``, ``baud``, ``nominal_period_s``...).
    """

    name: str
    kind: str
    data: bytes = field(repr=False)
    arrival_ns: np.ndarray = field(repr=False)
    lengths: np.ndarray = field(repr=False)
    commands: tuple[str, ...] = ()
    responses: tuple[tuple[str, str], ...] = ()
    default_response: str = DEFAULT_RESPONSE
    recorder: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        a = np.asarray(self.arrival_ns, dtype=np.int64)
        n = np.asarray(self.lengths, dtype=np.int64)
        object.__setattr__(self, "arrival_ns", a)
        object.__setattr__(self, "lengths", n)
        where = f"fixture device {self.name}"
        if self.kind not in _KINDS:
            raise ConfigError(f"{where}: kind must be serial or tcp, got {self.kind!r}")
        if a.shape != n.shape or a.ndim != 1:
            raise ConfigError(f"{where}: {len(a)} arrivals for {len(n)} lengths")
        if len(n) and (n.min() <= 0 or a.min() < 0 or np.any(np.diff(a) < 0)):
            raise ConfigError(f"{where}: lengths must be > 0 and arrivals >= 0 and non-decreasing")
        if int(n.sum()) != len(self.data):
            raise ConfigError(
                f"{where}: the chunk lengths add up to {int(n.sum())} bytes, the stream has "
                f"{len(self.data)}"
            )

    @property
    def type(self) -> str:
        """The recorder's device type (``"novatel"`` unless the fixture says otherwise)."""
        return str(self.recorder.get("type", "novatel"))

    @property
    def baud(self) -> int:
        return int(self.recorder.get("baud", 115200))

    @property
    def starts(self) -> np.ndarray:
        """Stream offset of each read's first byte."""
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)

    @property
    def duration_s(self) -> float:
        return float(self.arrival_ns[-1]) / 1e9 if len(self.arrival_ns) else 0.0

    def chunks(self) -> Iterator[tuple[int, int, bytes]]:
        """``(arrival_ns, stream offset, bytes)`` of each read."""
        pos = 0
        for t, n in zip(self.arrival_ns.tolist(), self.lengths.tolist(), strict=True):
            yield t, pos, self.data[pos : pos + n]
            pos += n

    def reply_to(self, command: str) -> bytes:
        """The device's reply to `command` (``b""``: none)."""
        key = command.strip()
        for cmd, reply in self.responses:
            if cmd.strip().upper() == key.upper():
                return reply.encode("latin-1")
        return self.default_response.encode("latin-1")

    def arrival_of(self, offset: int) -> int:
        """Arrival (ns from the start) of the read holding stream byte `offset`."""
        ends = np.cumsum(self.lengths)
        k = int(np.searchsorted(ends, offset, side="right"))
        return int(self.arrival_ns[min(k, len(ends) - 1)])


@dataclass(frozen=True, eq=False)
class FixtureDaq:
    """One analog DAQ's capture: what it sampled, from fixture time ``start_s``.

    Attributes
    ----------
    name : str
        Device name.
    capture : VoltageCapture
        The voltages (``[channels, n]``), rate and channel names.
    start_s : float
        Fixture time of scan 0, s.
    lsb_v : float or None
        Volts per count when the capture is stored as int16 counts (a 12-bit DAQ's steps),
        None to store volts (``.npz``).
    recorder : dict
        Recorder device keys (``type = "daq"``, ``anemometers``...).
    clock_ppm : float
        How fast the DAQ's crystal ran, ppm: scan ``k`` was taken at ``start_s + k / (rate_hz
        (1 + clock_ppm 1e-6))`` (``rate_hz`` is the nominal rate the DAQ reports).
    """

    name: str
    capture: VoltageCapture
    start_s: float = 0.0
    lsb_v: float | None = None
    recorder: dict[str, Any] = field(default_factory=dict)
    clock_ppm: float = 0.0

    def __post_init__(self) -> None:
        where = f"fixture device {self.name}"
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise ConfigError(f"{where}: start_s must be >= 0, got {self.start_s!r}")
        if self.lsb_v is not None and not (math.isfinite(self.lsb_v) and self.lsb_v > 0):
            raise ConfigError(f"{where}: lsb_v must be > 0, got {self.lsb_v!r}")

    @property
    def kind(self) -> str:
        return "daq"

    @property
    def type(self) -> str:
        return str(self.recorder.get("type", "daq"))

    @property
    def rate_hz(self) -> float:
        return float(self.capture.rate_hz)

    @property
    def n(self) -> int:
        """Scans in the capture."""
        return self.capture.n

    def time_of(self, column: float) -> float:
        """Fixture time of capture column (scan) `column`, s (on the DAQ's true rate)."""
        return self.start_s + float(column) / (self.capture.rate_hz * (1 + 1e-6 * self.clock_ppm))

    def column_at(self, fixture_s: float) -> float:
        """The (fractional) capture column sampled at fixture time `fixture_s`."""
        return (fixture_s - self.start_s) * self.capture.rate_hz * (1 + 1e-6 * self.clock_ppm)

    @property
    def duration_s(self) -> float:
        """Fixture time of the last scan, s."""
        return self.time_of(max(0, self.n - 1))


@dataclass(frozen=True)
class FixtureEvent:
    """An operator event during the stream, ``at_s`` seconds from the start."""

    at_s: float
    kind: str
    value: float | None = None
    text: str = ""


@dataclass(frozen=True)
class Fixture:
    """A recorded stream per device and the flight's metadata.

    Attributes
    ----------
    name, description : str
    devices : tuple of FixtureDevice
    flight : dict
        ``name``, ``date``, ``notes``.
    site : Site
    aerostat : AerostatInfo
    clock : dict
        ClockConfig keys for the recorder.
    events : tuple of FixtureEvent
    arrival_origin_gpst_ns : int or None
        Truth, when the fixture was generated: the GPST of arrival 0.
    path : Path or None
        Where it was read from.
    daqs : tuple of FixtureDaq
        Analog DAQs (voltage captures), apart from the byte-stream devices.
    truth : dict of str to str
        Files of the generator's truth, relative to the fixture folder (``[truth]``).
    """

    name: str
    description: str
    devices: tuple[FixtureDevice, ...]
    flight: dict[str, str]
    site: Site
    aerostat: AerostatInfo = PAPER_AEROSTAT
    clock: dict[str, Any] = field(default_factory=dict)
    events: tuple[FixtureEvent, ...] = ()
    arrival_origin_gpst_ns: int | None = None
    path: Path | None = field(default=None, compare=False)
    daqs: tuple[FixtureDaq, ...] = ()
    truth: dict[str, str] = field(default_factory=dict)

    def device(self, name: str) -> FixtureDevice:
        for d in self.devices:
            if d.name == name:
                return d
        raise ConfigError(f"fixture {self.name}: no device {name!r}")

    def daq(self, name: str) -> FixtureDaq:
        for d in self.daqs:
            if d.name == name:
                return d
        raise ConfigError(f"fixture {self.name}: no DAQ {name!r}")

    @property
    def names(self) -> tuple[str, ...]:
        """Every device's name: byte streams, then DAQs."""
        return tuple(d.name for d in self.devices) + tuple(d.name for d in self.daqs)

    def truth_path(self, key: str) -> Path | None:
        """The truth file `key` (``"wind"``), if the fixture has one."""
        if key not in self.truth or self.path is None:
            return None
        folder = self.path if self.path.is_dir() else self.path.parent
        return folder / self.truth[key]

    @property
    def duration_s(self) -> float:
        return max(
            [d.duration_s for d in self.devices] + [d.duration_s for d in self.daqs], default=0.0
        )


def excerpt(fixture: Fixture, end_s: float) -> Fixture:
    """The fixture's first `end_s` seconds: reads arrived by then, scans taken by then, events.

    The excerpt keeps the fixture's ``path`` (its truth files stay where they are).

    Raises
    ------
    ConfigError
        `end_s` is not > 0.
    """
    if not (math.isfinite(end_s) and end_s > 0):
        raise ConfigError(f"excerpt: end_s must be > 0, got {end_s!r}")
    devices = []
    for d in fixture.devices:
        k = int(np.searchsorted(d.arrival_ns, round(end_s * 1e9), side="right"))
        n = int(d.lengths[:k].sum())
        devices.append(
            replace(d, data=d.data[:n], arrival_ns=d.arrival_ns[:k], lengths=d.lengths[:k])
        )
    daqs = []
    for q in fixture.daqs:
        k = max(1, min(q.n, int(math.floor(q.column_at(end_s))) + 1))
        cap = q.capture
        daqs.append(replace(q, capture=VoltageCapture(cap.rate_hz, cap.channels, cap.volts[:, :k])))
    return replace(
        fixture,
        name=f"{fixture.name}[:{end_s:g}s]",
        devices=tuple(devices),
        daqs=tuple(daqs),
        events=tuple(e for e in fixture.events if e.at_s <= end_s),
    )


# --------------------------------------------------------------------------- reading


def _read_chunks(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None
    lines = text.splitlines()
    if not lines or lines[0].strip().replace(" ", "") != "arrival_ns,length":
        raise ConfigError(f"{path}: must start with the header line 'arrival_ns,length'")
    if len(lines) == 1:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    try:
        arr = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", dtype=np.int64, ndmin=2)
    except ValueError as e:
        raise ConfigError(f"{path}: rows must be two integers arrival_ns,length ({e})") from None
    if arr.shape[1] != 2:
        raise ConfigError(f"{path}: rows must be two integers arrival_ns,length")
    return arr[:, 0].copy(), arr[:, 1].copy()


def load_fixture(path: str | Path) -> Fixture:
    """Read a fixture folder, or the ``/raw/*`` topics of a flight file.

    Parameters
    ----------
    path : str or Path
        A folder holding ``fixture.toml``, or an ``.mcap`` flight file.

    Returns
    -------
    Fixture

    Raises
    ------
    ConfigError
        A missing or malformed part (one line naming it).
    """
    p = Path(path)
    if p.is_file() and p.suffix == ".mcap":
        return fixture_from_flight(p)
    toml_path = p / "fixture.toml" if p.is_dir() else p
    if not toml_path.is_file():
        raise ConfigError(f"{p}: not a fixture (no fixture.toml) nor a flight file")
    try:
        doc = tomllib.loads(toml_path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"{toml_path}: cannot read: {e}") from None
    folder = toml_path.parent
    if doc.get("format") != FORMAT:
        raise ConfigError(f"{toml_path}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    site_t = doc.get("site")
    if not isinstance(site_t, dict):
        raise ConfigError(f"{toml_path}: the [site] table is required")
    try:
        site = Site(**{k: float(v) for k, v in site_t.items()})
        aer_t = doc.get("aerostat")
        if aer_t:
            main = {f.name for f in fields(AerostatInfo)} - {"extra"}
            aerostat = AerostatInfo(
                **{k: float(v) for k, v in aer_t.items() if k in main},
                extra={k: float(v) for k, v in aer_t.items() if k not in main},
            )
        else:
            aerostat = PAPER_AEROSTAT
    except (TypeError, ValueError, DatasError) as e:
        raise ConfigError(f"{toml_path}: bad [site] or [aerostat]: {e}") from None
    devices = []
    daqs = []
    for name, t in (doc.get("devices") or {}).items():
        if not isinstance(t, dict):
            raise ConfigError(f"{toml_path}: devices.{name} must be a table")
        if t.get("kind") == "daq":
            daqs.append(_load_daq(toml_path, name, t))
            continue
        stream = folder / str(t.get("stream", f"{name}.bin"))
        try:
            data = stream.read_bytes()
        except OSError as e:
            raise ConfigError(f"{stream}: cannot read: {e.strerror}") from None
        arrival, lengths = _read_chunks(folder / str(t.get("chunks", f"{name}.csv")))
        responses = t.get("responses", {})
        if not isinstance(responses, dict) or not all(
            isinstance(v, str) for v in responses.values()
        ):
            raise ConfigError(f"{toml_path}: devices.{name}.responses must map commands to text")
        recorder = {k: v for k, v in t.items() if k not in _DEVICE_KEYS}
        commands = recorder.get("commands", [])
        devices.append(
            FixtureDevice(
                name=name,
                kind=str(t.get("kind", "serial")),
                data=data,
                arrival_ns=arrival,
                lengths=lengths,
                commands=tuple(str(c) for c in commands),
                responses=tuple((str(k), v) for k, v in responses.items()),
                default_response=str(t.get("default_response", DEFAULT_RESPONSE)),
                recorder=recorder,
            )
        )
    if not devices and not daqs:
        raise ConfigError(f"{toml_path}: no [devices.NAME] table")
    truth = doc.get("truth") or {}
    if not isinstance(truth, dict) or not all(isinstance(v, str) for v in truth.values()):
        raise ConfigError(f"{toml_path}: [truth] must map names to file names")
    events = []
    for i, e in enumerate(doc.get("events", [])):
        try:
            events.append(
                FixtureEvent(
                    float(e["at_s"]),
                    str(e["kind"]),
                    None if e.get("value") is None else float(e["value"]),
                    str(e.get("text", "")),
                )
            )
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"{toml_path}: events[{i}] needs at_s and kind") from None
    flight = {k: str(v) for k, v in (doc.get("flight") or {}).items()}
    origin = doc.get("arrival_origin_gpst_ns")
    return Fixture(
        name=str(doc.get("name", folder.name)),
        description=str(doc.get("description", "")),
        devices=tuple(devices),
        flight=flight,
        site=site,
        aerostat=aerostat,
        clock=dict(doc.get("clock") or {}),
        events=tuple(events),
        arrival_origin_gpst_ns=None if origin is None else int(origin),
        path=folder,
        daqs=tuple(daqs),
        truth={str(k): str(v) for k, v in truth.items()},
    )


def _load_daq(toml_path: Path, name: str, t: dict[str, Any]) -> FixtureDaq:
    """A ``kind = "daq"`` device: its capture (int16 counts or a ``.npz`` of volts)."""
    where = f"{toml_path}: devices.{name}"
    file = toml_path.parent / str(t.get("capture", f"{name}.i16"))
    recorder = {k: v for k, v in t.items() if k not in _DAQ_KEYS}
    try:
        start_s = float(t.get("start_s", 0.0))
        ppm = float(t.get("clock_ppm", 0.0))
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: start_s and clock_ppm must be numbers") from None
    if file.suffix == ".npz":
        cap = load_capture(file)
        return FixtureDaq(name, cap, start_s, None, recorder, ppm)
    try:
        rate = float(t["rate_hz"])
        lsb = float(t["lsb_v"])
        channels = tuple(str(c) for c in t["channels"])
    except KeyError as e:
        raise ConfigError(f"{where}: an int16 capture needs {e.args[0]}") from None
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: rate_hz and lsb_v must be numbers, channels names") from None
    try:
        raw = file.read_bytes()
    except OSError as e:
        raise ConfigError(f"{file}: cannot read: {e.strerror}") from None
    nch = len(channels)
    if nch == 0 or len(raw) % (2 * nch):
        raise ConfigError(
            f"{file}: {len(raw)} bytes is not a whole number of {nch}-channel int16 scans"
        )
    counts = np.frombuffer(raw, dtype="<i2").reshape(-1, nch).T
    cap = VoltageCapture(rate, channels, counts.astype(np.float64) * lsb)
    return FixtureDaq(name, cap, start_s, lsb, recorder, ppm)


def fixture_from_flight(path: str | Path) -> Fixture:
    """A fixture from the ``/raw/<device>`` topics of a flight file.

    Raises
    ------
    ConfigError
        The file has no ``/raw/*`` topic.
    """
    from datas.flight import iter_raw_messages
    from datas.flight.reader import _ReadState

    p = Path(path)
    st = _ReadState()
    chunks: dict[str, list[tuple[int, bytes]]] = {}
    events: list[tuple[int, dict[str, Any]]] = []
    for m in iter_raw_messages(p, None, st):
        if m.topic.startswith("/raw/"):
            data = base64.b64decode(json.loads(m.data)["data_b64"])
            chunks.setdefault(m.topic[5:], []).append((m.log_time, data))
        elif m.topic == "/events":
            events.append((m.log_time, json.loads(m.data)))
    if not chunks:
        raise ConfigError(f"{p}: no /raw/<device> topic to replay")
    origin = min(t for c in chunks.values() for t, _ in c)
    meta = st.metadata.get("datas.recorder", {})
    devices = []
    for name, c in chunks.items():
        # in the order written (arrival order); a stamp a clock correction put a little
        # before the previous one keeps its place
        arr = np.maximum.accumulate(np.array([t - origin for t, _ in c], dtype=np.int64))
        kind = meta.get(f"{name}.kind", "serial")
        recorder: dict[str, Any] = {"type": meta.get(f"{name}.type", "novatel")}
        if f"{name}.baud" in meta:
            recorder["baud"] = int(meta[f"{name}.baud"])
        if f"{name}.nominal_period_s" in meta:
            recorder["nominal_period_s"] = float(meta[f"{name}.nominal_period_s"])
        for key in ("topic", "clock_path"):
            if meta.get(f"{name}.{key}"):
                recorder[key] = meta[f"{name}.{key}"]
        cmds = [x for x in meta.get(f"{name}.commands", "").split("\n") if x]
        recorder["commands"] = cmds
        devices.append(
            FixtureDevice(
                name=name,
                kind=kind if kind in _KINDS else "serial",
                data=b"".join(d for _, d in c),
                arrival_ns=arr,
                lengths=np.array([len(d) for _, d in c], dtype=np.int64),
                commands=tuple(cmds),
                recorder=recorder,
            )
        )
    md = st.metadata
    site = Site.from_record(md["datas.site"], str(p)) if "datas.site" in md else Site(0.0, 0.0, 0.0)
    aer = (
        AerostatInfo.from_record(md["datas.aerostat"], str(p))
        if "datas.aerostat" in md
        else PAPER_AEROSTAT
    )
    clock: dict[str, Any] = {}
    if meta.get("clock_reference"):
        clock["reference_path"] = meta["clock_reference"]
    flight = dict(md.get("datas.flight", {"name": p.stem, "date": "", "notes": ""}))
    flight.pop("source", None)
    evs = tuple(
        FixtureEvent(
            max(0.0, (t - origin) / 1e9),
            str(e.get("kind", "note")),
            None
            if e.get("value") is None or not math.isfinite(float(e["value"]))
            else float(e["value"]),
            str(e.get("text", "")),
        )
        for t, e in events
    )
    return Fixture(
        name=p.stem,
        description=f"the /raw topics of {p.name}",
        devices=tuple(devices),
        flight=flight,
        site=site,
        aerostat=aer,
        clock=clock,
        events=evs,
        path=p,
    )


def looped(fixture: Fixture, times: int, *, name: str | None = None) -> Fixture:
    """The fixture played `times` times in a row: a long stream from a short one.

    Repetition ``k`` starts ``k * P`` seconds later, ``P`` the fixture's duration rounded up
    to the second, plus one: its reads arrive ``k * P`` later, the binary NovAtel frames'
    header times are ``k * P`` later (their CRC recomputed: the receivers' GPST goes on),
    SY016 lines are repeated as they are, a DAQ capture is repeated scan after scan, and so
    are the events. The truth files are not (a looped fixture has no ``[truth]``).

    Raises
    ------
    ConfigError
        `times` is not >= 1.
    """
    from datas.drivers.fake import _novatel_frames, retime_frame

    if not (isinstance(times, int) and times >= 1):
        raise ConfigError(f"looped: times must be an integer >= 1, got {times!r}")
    period_s = math.ceil(fixture.duration_s) + 1
    period_ns = period_s * 1_000_000_000
    devices = []
    for d in fixture.devices:
        frames = _novatel_frames(d.data) if d.type == "novatel" else []
        parts = []
        for k in range(times):
            if not frames or k == 0:
                parts.append(d.data)
                continue
            buf = bytearray(d.data)
            for start, n in frames:
                frame = buf[start : start + n]
                week, ms = (
                    int.from_bytes(frame[14:16], "little"),
                    int.from_bytes(frame[16:20], "little"),
                )
                buf[start : start + n] = retime_frame(frame, week, ms + k * period_s * 1000)
            parts.append(bytes(buf))
        devices.append(
            replace(
                d,
                data=b"".join(parts),
                arrival_ns=np.concatenate([d.arrival_ns + k * period_ns for k in range(times)]),
                lengths=np.tile(d.lengths, times),
            )
        )
    daqs = []
    for q in fixture.daqs:
        cap = q.capture
        n = int(math.floor((times * period_s - q.start_s) * cap.rate_hz * (1 + 1e-6 * q.clock_ppm)))
        n = max(1, n)
        volts = np.tile(cap.volts, (1, -(-n // cap.n)))[:, :n]  # scan after scan
        daqs.append(replace(q, capture=VoltageCapture(cap.rate_hz, cap.channels, volts)))
    events = tuple(
        replace(e, at_s=e.at_s + k * period_s) for k in range(times) for e in fixture.events
    )
    return replace(
        fixture,
        name=name or f"{fixture.name}x{times}",
        description=f"{fixture.description} (played {times} times, every {period_s} s)",
        devices=tuple(devices),
        daqs=tuple(daqs),
        events=events,
        truth={},
    )


def densified(fixture: Fixture, factor: float) -> Fixture:
    """The fixture with every device sending `factor` times as often, in the same real time.

    The stream is compressed in time by `factor`: each read arrives at ``arrival / factor``,
    each binary NovAtel frame's GPST is moved to ``origin + (gpst - origin) / factor``
    (``origin`` the GPST of the fixture's first frame; its CRC recomputed), so that a 10 Hz
    receiver becomes a 200 Hz one whose times still agree with its arrivals; a DAQ capture
    is played at ``factor`` times its scan rate; nominal periods and events are divided by
    `factor`, line rates (baud) multiplied by it. For load tests: the readings' values are
    the fixture's (an anemometer's propeller then seems to turn `factor` times faster). The
    truth is dropped.

    Raises
    ------
    ConfigError
        `factor` is not > 0.
    """
    from datas.drivers.fake import _novatel_frames, retime_frame

    if not (math.isfinite(factor) and factor > 0):
        raise ConfigError(f"densified: factor must be > 0, got {factor!r}")
    origin_ms: int | None = None
    for d in fixture.devices:
        for start, _ in _novatel_frames(d.data)[:1] if d.type == "novatel" else []:
            week = int.from_bytes(d.data[start + 14 : start + 16], "little")
            ms = int.from_bytes(d.data[start + 16 : start + 20], "little")
            t = week * 604_800_000 + ms
            origin_ms = t if origin_ms is None else min(origin_ms, t)
    devices = []
    for d in fixture.devices:
        data = d.data
        if d.type == "novatel" and origin_ms is not None:
            buf = bytearray(data)
            for start, n in _novatel_frames(data):
                frame = buf[start : start + n]
                t = int.from_bytes(frame[14:16], "little") * 604_800_000
                t += int.from_bytes(frame[16:20], "little")
                t = origin_ms + round((t - origin_ms) / factor)
                buf[start : start + n] = retime_frame(frame, t // 604_800_000, t % 604_800_000)
            data = bytes(buf)
        rec = dict(d.recorder)
        if "nominal_period_s" in rec:
            rec["nominal_period_s"] = float(rec["nominal_period_s"]) / factor
        rec["baud"] = round(d.baud * factor)  # the line carries `factor` times the bytes
        devices.append(
            replace(
                d,
                data=data,
                arrival_ns=np.round(d.arrival_ns / factor).astype(np.int64),
                recorder=rec,
            )
        )
    daqs = [
        replace(
            q,
            capture=VoltageCapture(q.capture.rate_hz * factor, q.capture.channels, q.capture.volts),
            start_s=q.start_s / factor,
        )
        for q in fixture.daqs
    ]
    return replace(
        fixture,
        name=f"{fixture.name}@{factor:g}x",
        description=f"{fixture.description} (every device {factor:g} times as often)",
        devices=tuple(devices),
        daqs=tuple(daqs),
        events=tuple(replace(e, at_s=e.at_s / factor) for e in fixture.events),
        truth={},
    )


# --------------------------------------------------------------------------- writing


def _toml(v: Any) -> str:
    from datas.recorder.config import toml_value  # the recorder's TOML writer

    return toml_value(v)


def save_fixture(fixture: Fixture, folder: str | Path) -> Path:
    """Write a fixture folder (``fixture.toml``, ``<device>.bin``, ``<device>.csv``).

    Returns
    -------
    Path
        The ``fixture.toml`` written.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        f"format = {_toml(FORMAT)}",
        f"name = {_toml(fixture.name)}",
        f"description = {_toml(fixture.description)}",
    ]
    if fixture.arrival_origin_gpst_ns is not None:
        lines.append(f"arrival_origin_gpst_ns = {fixture.arrival_origin_gpst_ns}")
    lines += ["", "[flight]"] + [f"{k} = {_toml(v)}" for k, v in fixture.flight.items()]
    lines += ["", "[site]"] + [
        f"{f.name} = {_toml(float(getattr(fixture.site, f.name)))}"
        for f in fields(Site)
        if getattr(fixture.site, f.name) is not None
    ]
    if fixture.aerostat != PAPER_AEROSTAT:
        rec = fixture.aerostat.to_record()
        lines += ["", "[aerostat]"] + [f"{k} = {float(v)!r}" for k, v in rec.items()]
    if fixture.clock:
        lines += ["", "[clock]"] + [f"{k} = {_toml(v)}" for k, v in fixture.clock.items()]
    for e in fixture.events:
        lines += ["", "[[events]]", f"at_s = {e.at_s!r}", f"kind = {_toml(e.kind)}"]
        if e.value is not None:
            lines.append(f"value = {e.value!r}")
        if e.text:
            lines.append(f"text = {_toml(e.text)}")
    if fixture.truth:
        lines += ["", "[truth]"] + [f"{k} = {_toml(v)}" for k, v in fixture.truth.items()]
    for d in fixture.devices:
        (out / f"{d.name}.bin").write_bytes(d.data)
        rows = "\n".join(
            f"{t},{n}" for t, n in zip(d.arrival_ns.tolist(), d.lengths.tolist(), strict=True)
        )
        (out / f"{d.name}.csv").write_text("arrival_ns,length\n" + rows + ("\n" if rows else ""))
        lines += [
            "",
            f"[devices.{d.name}]",
            f"kind = {_toml(d.kind)}",
            f"stream = {_toml(d.name + '.bin')}",
            f"chunks = {_toml(d.name + '.csv')}",
            f"default_response = {_toml(d.default_response)}",
        ]
        rec = dict(d.recorder)
        rec.setdefault("commands", list(d.commands))
        for k, v in rec.items():
            lines.append(f"{k} = {_toml(list(v) if isinstance(v, tuple) else v)}")
        if d.responses:
            lines.append(f"responses = {_toml(dict(d.responses))}")
    for q in fixture.daqs:
        lines += ["", f"[devices.{q.name}]", 'kind = "daq"']
        cap = q.capture
        if q.lsb_v is not None:
            counts = np.round(cap.volts / q.lsb_v)
            if np.abs(counts).max(initial=0) > 32767:
                raise ConfigError(f"fixture device {q.name}: counts beyond int16 at lsb_v")
            (out / f"{q.name}.i16").write_bytes(counts.T.astype("<i2").tobytes())
            lines += [
                f"capture = {_toml(q.name + '.i16')}",
                f"lsb_v = {q.lsb_v!r}",
                f"rate_hz = {float(cap.rate_hz)!r}",
                f"channels = {_toml(list(cap.channels))}",
            ]
        else:
            save_capture(out / f"{q.name}.npz", cap)
            lines.append(f"capture = {_toml(q.name + '.npz')}")
        lines.append(f"start_s = {float(q.start_s)!r}")
        if q.clock_ppm:
            lines.append(f"clock_ppm = {float(q.clock_ppm)!r}")
        for k, v in q.recorder.items():
            lines.append(f"{k} = {_toml(list(v) if isinstance(v, tuple) else v)}")
    path = out / "fixture.toml"
    path.write_text("\n".join(lines) + "\n")
    return path

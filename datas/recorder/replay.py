"""``datas replay``: play a fixture to the real recorder, and check what it recorded.

:func:`replay` serves each device of a fixture (:mod:`datas.fixtures_format`) as the real
thing: a serial device on a pty pair (the recorder opens a symlink to its slave with
pyserial, as it would ``/dev/ttyUSB0``), a TCP device on a socket bound to 127.0.0.1 (as the
SeriaLan). The fakes (:mod:`datas.drivers.fake`) answer the start-up commands, then play
the bytes at their recorded pace, ``speed`` times faster, with the faults asked for. The
recorder is the same :class:`~datas.recorder.daemon.Recorder` as ``datas acquire``, given a
generated configuration (:func:`replay_config`, also written beside the output as TOML) whose
host clock runs ``speed`` times fast (:class:`~datas.recorder.timesource.TimeSource`), so
that stamps, watchdogs and back-off keep the fixture's own timing.

A fixture's analog DAQ (the anemometers' voltage capture) is served by
:class:`~datas.drivers.fake.DaqReplayDevice` behind the recorder's DAQ backend interface (the
recorder's ``daq_factory``), on the same timeline.

Afterwards, :func:`compare` reads the flight file and matches it against the fixture's own
frames: every GNSS position of the fixture must be in it, stamped with its receiver GPST,
except those whose bytes were lost or corrupted by an injected fault (each
:class:`~datas.drivers.fake.Outage` lists the exact byte ranges). Likewise every SY016 line
of a load cell (:func:`compare_tension`), and the anemometers' wind readings must cover the
capture except inside the outages (:func:`compare_wind`); with the generator's truth in the
fixture (``[truth]``), stamps and values are checked against it too. :func:`outage_effects`
says, for each outage, what it lost and how soon recording resumed after the device was back.

Two faults are the host's (device ``host``): ``clockstep`` steps the recorder's wall clock
(its :class:`~datas.recorder.timesource.TimeSource`), ``diskfull`` fills the flight file's
disk (an :class:`~datas.recorder.output.EmulatedDisk`): the recording then stops, and every
reading from then on counts as lost by that outage.

A live view (``datas replay --view``) is given to the recorder like ``datas acquire``'s.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from datas.drivers.fake import (
    HOST,
    HOST_FAULTS,
    DaqReplayDevice,
    Fault,
    Outage,
    PtyDevice,
    ReplayDevice,
    TcpDevice,
)
from datas.drivers.novatel import NovatelParser, NovatelPosition
from datas.drivers.sy016 import Sy016Config, Sy016Parser, Sy016Reading
from datas.errors import ConfigError, DatasError
from datas.fixtures_format import Fixture, FixtureDaq, FixtureDevice, load_fixture
from datas.flight import check_flight, iter_raw_messages, read_flight
from datas.gpstime import GPS_EPOCH_POSIX_NS, week_tow_to_gpst_ns
from datas.recorder._constants import DEFAULT_FAULTS
from datas.recorder.config import RecorderConfig, dump_config, parse_config
from datas.recorder.daemon import Recorder, RecorderResult, RecorderStatus
from datas.recorder.output import EmulatedDisk
from datas.recorder.timesource import TimeSource
from datas.recorder.writer import ViewSink

__all__ = [
    "DEFAULT_FAULTS",
    "DeviceComparison",
    "OutageEffect",
    "ReplayResult",
    "TensionComparison",
    "WindComparison",
    "compare",
    "compare_tension",
    "compare_wind",
    "daq_stamp_errors_ms",
    "expected_lines",
    "expected_positions",
    "outage_effects",
    "replay",
    "replay_config",
    "start_devices",
]


@dataclass(frozen=True)
class DeviceComparison:
    """One device's GNSS positions: fixture vs flight file.

    Attributes
    ----------
    device : str
    topic : str
    expected : int
        Positions in the fixture's stream.
    recorded : int
        Positions on the device's topic in the flight file.
    affected : int
        Fixture positions whose bytes a fault lost or corrupted.
    missing : int
        Fixture positions not in the flight file.
    missing_outside_outages : int
        Of those, positions no fault touched (must be 0).
    recorded_affected : int
        Affected positions recorded all the same (bytes lost in the OS buffers are counted
        as affected, but may have been read).
    extra : int
        Recorded positions that are not in the fixture.
    stamp_errors : int
        Recorded positions whose log time is not their receiver GPST.
    bad_frames, reconnects, dropped : int
        From the device's last diagnostics.
    """

    device: str
    topic: str
    expected: int
    recorded: int
    affected: int
    missing: int
    missing_outside_outages: int
    recorded_affected: int
    extra: int
    stamp_errors: int
    bad_frames: int
    reconnects: int
    dropped: int

    @property
    def ok(self) -> bool:
        return self.missing_outside_outages == 0 and self.extra == 0 and self.stamp_errors == 0


@dataclass(frozen=True)
class TensionComparison:
    """A load cell's readings: the fixture's SY016 lines vs the flight file.

    Attributes
    ----------
    device, topic : str
    expected : int
        Readings in the fixture's stream (lines that parse).
    recorded : int
        Readings on the topic in the flight file.
    affected : int
        Fixture readings whose bytes a fault lost.
    missing, missing_outside_outages : int
        Fixture readings not recorded; of those, readings no fault touched (must be 0).
    extra : int
        Recorded readings that are not lines of the fixture (must be 0).
    bad_lines : int
        The device's bad frames (unparseable lines, lines cut by a lost link).
    overloads : int
        Recorded readings flagged over the cell's capacity.
    reconnects : int
    stamp_error_ms : tuple of float or None
        Recorded stamp minus the truth (the conditioner's sample), ms: median, 95th
        percentile and largest of the absolute error (None without truth).
    late_ms : float or None
        Largest lateness (stamp - truth), ms: lines held in a WLAN stall and released in a
        burst are stamped late by the stall (their arrival is all the host sees).
    value_error_n : float or None
        Largest ``|tension_n - truth|``, N (the SY016's 0.01 lbf steps: 0.022 N at most).
    """

    device: str
    topic: str
    expected: int
    recorded: int
    affected: int
    missing: int
    missing_outside_outages: int
    extra: int
    bad_lines: int
    overloads: int
    reconnects: int
    stamp_error_ms: tuple[float, float, float] | None = None
    late_ms: float | None = None
    value_error_n: float | None = None

    @property
    def ok(self) -> bool:
        return self.missing_outside_outages == 0 and self.extra == 0


@dataclass(frozen=True)
class WindComparison:
    """One anemometer's readings vs the capture: coverage, and errors against the truth.

    A reading covers its interval (0.2 s of speed, 2 s of direction) around its stamp. The
    capture's span (less two intervals at each end: the decoder's start and its lookahead)
    must be covered except near the outages (the columns a fault lost, widened by two
    intervals).

    Attributes
    ----------
    device : str
    height_m : float
    speeds, directions : int
        Readings recorded.
    speed_gap_s, direction_gap_s : float
        Fixture time of the span not covered.
    speed_gap_outside_s, direction_gap_outside_s : float
        Of it, time away from every outage (must be 0).
    speed_error_mps, direction_error_deg : float or None
        Largest error against the fixture's truth (interval means), None without truth.
    stamp_error_ms : tuple of float or None
        Speed readings' stamps minus the truth of their interval's centre, ms: median, 95th
        percentile and largest of the absolute error.
    """

    device: str
    height_m: float
    speeds: int
    directions: int
    speed_gap_s: float
    speed_gap_outside_s: float
    direction_gap_s: float
    direction_gap_outside_s: float
    speed_error_mps: float | None = None
    direction_error_deg: float | None = None
    stamp_error_ms: tuple[float, float, float] | None = None

    @property
    def ok(self) -> bool:
        return (
            self.speed_gap_outside_s < 1e-6
            and self.direction_gap_outside_s < 1e-6
            and self.speeds > 0
            and self.directions > 0
        )

    @property
    def speeds_lost(self) -> int:
        """Speed readings (0.2 s) the gaps amount to."""
        return round(self.speed_gap_s / 0.2)

    @property
    def directions_lost(self) -> int:
        """Direction readings (2 s) the gaps amount to."""
        return round(self.direction_gap_s / 2.0)


@dataclass(frozen=True)
class OutageEffect:
    """What one outage did to one topic.

    Attributes
    ----------
    outage : Outage
    device, topic : str
        The readings concerned (a host outage has one effect per device's topic).
    hit : int
        Readings whose bytes (or samples) the outage touched.
    lost : int
        Of those, readings not in the flight file.
    resume_s : float or None
        Fixture seconds from the device's return (:attr:`Outage.back_s`) to the arrival of
        the first reading recorded after it; None if none was (or the device never came
        back).
    """

    outage: Outage
    device: str
    topic: str
    hit: int
    lost: int
    resume_s: float | None

    def __str__(self) -> str:
        o = self.outage
        r = "never" if self.resume_s is None else f"{self.resume_s:.2f} s after the return"
        return (
            f"{o.kind} on {o.device} at {o.start_s:.1f} s: {self.topic}: {self.lost} of "
            f"{self.hit} readings hit lost; recording resumed {r}"
        )


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`replay` did.

    Attributes
    ----------
    flight : Path
    config_path : Path
        The generated recorder configuration (TOML).
    fixture : str
    speed : float
    devices : tuple of DeviceComparison
    outages : tuple of Outage
    check_ok : bool
        ``check_flight(flight).ok``.
    violations : tuple of str
        ``datas check``'s contract violations.
    recorder : RecorderResult
    wall_s : float
        Real seconds the replay took.
    tension : tuple of TensionComparison
        The load cells (``sy016`` devices).
    wind : tuple of WindComparison
        The anemometers of the DAQs.
    effects : tuple of OutageEffect
        Per outage and topic: what was lost, how soon recording resumed.
    """

    flight: Path
    config_path: Path
    fixture: str
    speed: float
    devices: tuple[DeviceComparison, ...]
    outages: tuple[Outage, ...]
    check_ok: bool
    violations: tuple[str, ...]
    recorder: RecorderResult
    wall_s: float
    tension: tuple[TensionComparison, ...] = ()
    wind: tuple[WindComparison, ...] = ()
    effects: tuple[OutageEffect, ...] = ()

    @property
    def ok(self) -> bool:
        return (
            self.check_ok
            and all(d.ok for d in (*self.devices, *self.tension, *self.wind))
            and not self.recorder.errors
        )


def expected_positions(dev: FixtureDevice) -> list[NovatelPosition]:
    """The GNSS positions in a fixture device's stream (its own frames, decoded)."""
    if dev.type != "novatel":
        return []
    p = NovatelParser()
    out = [r for r in p.feed(dev.data) if isinstance(r, NovatelPosition)]
    out += [r for r in p.flush() if isinstance(r, NovatelPosition)]
    return out


def _max_gap_s(dev: FixtureDevice) -> float:
    a = dev.arrival_ns
    return float(np.diff(a).max()) / 1e9 if len(a) > 1 else 0.0


def replay_config(
    fixture: Fixture, urls: dict[str, str], output: Path, *, speed: float = 1.0
) -> RecorderConfig:
    """The recorder configuration of a replay.

    Watchdogs are at least three times the fixture's longest silence (its bursts are not
    outages) and half a real second (a busy test machine is not a dead link).
    """
    devices: dict[str, Any] = {}
    for d in fixture.devices:
        t = {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.recorder.items()}
        t.setdefault("type", "novatel")
        t["url"] = urls[d.name]
        t["commands"] = list(d.commands)
        period = float(t.get("nominal_period_s", 1.0))
        t["nominal_period_s"] = period
        floor = max(
            float(t.get("watchdog_s", max(5 * period, 2.0))), 3 * _max_gap_s(d), 0.5 * speed
        )
        t["watchdog_s"] = floor
        t.setdefault("reconnect_min_s", 0.5)
        t.setdefault("reconnect_max_s", 4.0)
        devices[d.name] = t
    for q in fixture.daqs:
        t = {k: (list(v) if isinstance(v, tuple) else v) for k, v in q.recorder.items()}
        t["type"] = "daq"
        t["backend"] = "fake"  # what the replay serves (datas.drivers.fake.DaqReplayDevice)
        t.pop("capture", None)
        t.pop("device", None)
        t["rate_hz"] = q.rate_hz
        block = float(t.get("block_s", 0.1))
        t["watchdog_s"] = max(float(t.get("watchdog_s", max(10 * block, 2.0))), 0.5 * speed)
        t.setdefault("reconnect_min_s", 0.5)
        t.setdefault("reconnect_max_s", 4.0)
        devices[q.name] = t
    doc = {
        "flight": {
            "name": fixture.flight.get("name", fixture.name),
            "notes": f"replay of fixture {fixture.name} at {speed:g}x "
            + fixture.flight.get("notes", ""),
        },
        "output": {"path": str(Path(output).absolute()).replace("{", "{{").replace("}", "}}")},
        "site": {k: v for k, v in vars(fixture.site).items() if v is not None},
        "aerostat": {
            "diameter_m": fixture.aerostat.diameter_m,
            "volume_m3": fixture.aerostat.volume_m3,
            "net_lift_n": fixture.aerostat.net_lift_n,
            **(
                {"free_lift_n": fixture.aerostat.free_lift_n}
                if fixture.aerostat.free_lift_n
                else {}
            ),
            **({"mass_kg": fixture.aerostat.mass_kg} if fixture.aerostat.mass_kg else {}),
            **fixture.aerostat.extra,
        },
        "clock": dict(fixture.clock),
        "recorder": {"time_scale": float(speed)},
        "devices": devices,
    }
    if fixture.flight.get("date"):
        doc["flight"]["date"] = fixture.flight["date"]
    if "reference_path" not in doc["clock"]:
        serial = [d.name for d in fixture.devices if d.kind == "serial" and d.type == "novatel"]
        gnss = [d.name for d in fixture.devices if d.type == "novatel"]
        if serial or gnss:
            doc["clock"]["reference_path"] = (serial or gnss)[0]
    return parse_config(doc, where=f"replay of {fixture.name}", base_dir=Path.cwd())


def start_devices(
    fixture: Fixture,
    workdir: Path,
    *,
    speed: float = 1.0,
    faults: Iterable[Fault] = (),
) -> dict[str, ReplayDevice | DaqReplayDevice]:
    """Serve every device of a fixture (started; not yet playing: see ``ReplayDevice.begin``).

    Raises
    ------
    ConfigError
        A fault names an unknown device, or one that cannot have it.
    """
    faults = tuple(faults)
    names = set(fixture.names)
    for f in faults:
        if f.device == HOST and f.kind in HOST_FAULTS:
            continue  # the replay injects them into the recorder
        if f.device not in names:
            raise ConfigError(
                f"fault {f}: the fixture has no device {f.device!r} ({', '.join(sorted(names))})"
            )
    out: dict[str, ReplayDevice | DaqReplayDevice] = {}
    try:
        for q in fixture.daqs:
            out[q.name] = DaqReplayDevice(q, speed=speed, faults=faults)
        for d in fixture.devices:
            dev: ReplayDevice
            if d.kind == "serial":
                dev = PtyDevice(d, workdir / f"{d.name}.tty", speed=speed, faults=faults)
            else:
                dev = TcpDevice(d, 0, speed=speed, faults=faults)
            dev.start()
            out[d.name] = dev
    except BaseException:
        for dev in out.values():
            dev.stop()
        raise
    return out


def replay(
    fixture_path: str | Path | Fixture,
    output: str | Path,
    *,
    speed: float = 1.0,
    faults: Iterable[Fault] = (),
    log: logging.Logger | None = None,
    on_start: Callable[[float], None] | None = None,
    on_status: Callable[[RecorderStatus], None] | None = None,
    stop: threading.Event | None = None,
    status_interval_s: float = 0.5,
    connect_timeout_s: float = 15.0,
    view: ViewSink | Callable[[RecorderConfig], ViewSink | None] | None = None,
) -> ReplayResult:
    """Play a fixture to the recorder and compare the flight file with the fixture.

    Parameters
    ----------
    fixture_path : str, Path or Fixture
        A fixture folder, or a flight file whose ``/raw/*`` topics to replay (or a fixture
        already read, e.g. an :func:`~datas.fixtures_format.excerpt`).
    output : str or Path
        The flight file to write (replaced if it exists); the generated configuration goes
        beside it (``NAME.replay.toml``).
    speed : float
        Play this many times faster than recorded.
    faults : iterable of Fault
        Faults to inject (:func:`datas.drivers.fake.parse_faults`).
    log : logging.Logger, optional
        The recorder's log.
    on_start : callable, optional
        Called with the host wall-clock time (POSIX s) at which the streams start.
    on_status : callable, optional
        Called every `status_interval_s` with the recorder's status.
    stop : threading.Event, optional
        Set it to end the replay early (the flight file is still closed cleanly).
    connect_timeout_s : float
        Longest wait for the recorder to connect to every device, s.
    view : ViewSink or callable, optional
        A live view for the recorder (``datas replay --view``), or a function of the
        generated configuration that makes one (or returns None).

    Returns
    -------
    ReplayResult

    Raises
    ------
    ConfigError
        A bad fixture, speed or fault.
    DatasError
        The recorder did not connect to a device.
    """
    if not (speed > 0 and speed <= 1000):
        raise ConfigError(f"--speed must be > 0 and <= 1000, got {speed!r}")
    t_start = time.monotonic()
    fixture = fixture_path if isinstance(fixture_path, Fixture) else load_fixture(fixture_path)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="datas-replay-"))
    stop = stop or threading.Event()
    faults = tuple(faults)
    host_faults = sorted((f for f in faults if f.device == HOST), key=lambda f: f.at_s)
    host_outages: list[Outage] = []
    disk = EmulatedDisk() if any(f.kind == "diskfull" for f in host_faults) else None
    devices: dict[str, ReplayDevice | DaqReplayDevice] = {}
    recorder: Recorder | None = None
    sink: ViewSink | None = None
    started = False
    try:
        devices = start_devices(fixture, workdir, speed=speed, faults=faults)
        cfg = replay_config(fixture, {n: d.url for n, d in devices.items()}, output, speed=speed)
        config_path = output.with_name(output.stem + ".replay.toml")
        config_path.write_text(
            dump_config(cfg, header=f"generated by datas replay {fixture.name} --speed {speed:g}")
        )
        daqs = {n: d for n, d in devices.items() if isinstance(d, DaqReplayDevice)}

        def daq_factory(dcfg: Any) -> Any:
            return daqs[dcfg.name].backend()

        ts = TimeSource(cfg.recorder.time_scale)
        sink = _view_sink(view, cfg)
        recorder = Recorder(cfg, output=output, overwrite=True, log=log, daq_factory=daq_factory,
                            time_source=ts, disk=disk, view=sink)  # fmt: skip
        recorder.start()
        started = True
        deadline = time.monotonic() + connect_timeout_s
        for name, dev in devices.items():
            while not dev.ready.wait(0.05):
                if stop.is_set():
                    break
                if time.monotonic() > deadline or dev.error is not None:
                    why = f" ({dev.error})" if dev.error is not None else ""
                    raise DatasError(
                        f"replay: the recorder did not connect to {name} ({dev.url}) within "
                        f"{connect_timeout_s:g} s{why}"
                    )
        t0 = time.monotonic() + 0.05
        ts = recorder.time_source
        for dev in devices.values():
            dev.begin(t0)
        if on_start is not None:
            on_start(time.time() + (t0 - time.monotonic()))
        events = sorted(fixture.events, key=lambda e: e.at_s)
        next_status = 0.0
        bytes_done_at: float | None = None
        while not stop.is_set():
            now = time.monotonic()
            while host_faults and t0 + host_faults[0].at_s / speed <= now:
                host_outages.append(_host_fault(host_faults.pop(0), ts, disk, speed))
            if recorder.failed is not None:  # the disk is full: the recording is over
                break
            while events and t0 + events[0].at_s / speed <= now:
                e = events.pop(0)
                host = ts.from_real(round((t0 + e.at_s / speed) * 1e9))
                arg: str | float | None = e.value if e.value is not None else (e.text or None)
                recorder.add_event(e.kind, arg, e.text if e.value is not None else "", host_ns=host)
            if on_status is not None and now >= next_status:
                on_status(recorder.status())
                next_status = now + status_interval_s
            for q in daqs.values():
                q.poll()
            streams_done = all(
                d.done.is_set() for d in devices.values() if not isinstance(d, DaqReplayDevice)
            )
            if streams_done and bytes_done_at is None:
                bytes_done_at = now
            if bytes_done_at is not None and now - bytes_done_at > 0.4:
                for q in daqs.values():  # a DAQ reader behind by more is cut off (counted)
                    q.finish()
            if all(d.done.is_set() for d in devices.values()) and not events:
                break
            stop.wait(0.02)
        if recorder.failed is None:
            _wait_read(recorder, devices, stop)
        result = recorder.stop()
        recorder = None
    finally:
        if recorder is not None:
            if started:
                recorder.stop()
            elif sink is not None:
                sink.close()
        for dev in devices.values():
            dev.stop()
        shutil.rmtree(workdir, ignore_errors=True)
    for name, dev in devices.items():
        if dev.error is not None:
            raise DatasError(f"replay: fake device {name} failed: {dev.error}")
    outages = tuple(o for d in devices.values() for o in d.outages) + tuple(host_outages)
    gnss = _gnss_match(output, fixture)
    cells = _tension_match(output, fixture)
    comparisons = compare(output, fixture, outages, result, _matched=gnss)
    tension = compare_tension(output, fixture, outages, result, _matched=cells)
    scans = {n: tuple(d.scan_starts) for n, d in daqs.items()}
    wind = compare_wind(output, fixture, outages, scans)
    effects = outage_effects(output, fixture, outages, _gnss=gnss, _cells=cells)
    report = check_flight(output)
    return ReplayResult(
        flight=output,
        config_path=config_path,
        fixture=fixture.name,
        speed=speed,
        devices=comparisons,
        outages=outages,
        check_ok=report.ok,
        violations=tuple(report.violations),
        recorder=result,
        wall_s=time.monotonic() - t_start,
        tension=tension,
        wind=wind,
        effects=effects,
    )


def _view_sink(
    view: ViewSink | Callable[[RecorderConfig], ViewSink | None] | None, cfg: RecorderConfig
) -> ViewSink | None:
    if view is None or hasattr(view, "submit"):
        return view  # type: ignore[return-value]
    return view(cfg)  # type: ignore[operator]


#: Readings that arrived this long before the disk filled may still have been in the
#: recorder (held for the clock to stamp them, or queued): fixture s, at least; and
#: :data:`_IN_FLIGHT_REAL_S` of real time.
_IN_FLIGHT_S = 2.0
_IN_FLIGHT_REAL_S = 0.5


def _host_fault(f: Fault, ts: TimeSource, disk: EmulatedDisk | None, speed: float) -> Outage:
    """Inject a host fault into the recorder; what it did."""
    if f.kind == "clockstep":
        ts.step_wall(round(f.duration_s * 1e9))
        return Outage(HOST, "clockstep", f.at_s, f.at_s, returned_s=f.at_s)
    assert f.kind == "diskfull" and disk is not None
    disk.fill()
    # what had not been written yet is lost with what comes after
    margin = max(_IN_FLIGHT_S, _IN_FLIGHT_REAL_S * speed)
    return Outage(HOST, "diskfull", f.at_s, None, lost_from_s=max(0.0, f.at_s - margin))


def _wait_read(
    recorder: Recorder,
    devices: dict[str, ReplayDevice | DaqReplayDevice],
    stop: threading.Event,
) -> None:
    """Wait until the recorder has read what the fakes wrote (at most 5 s)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not stop.is_set():
        snaps = {s.name: s for s in recorder.status().devices}
        if all(
            snaps[n].bytes >= d.written_total - d.lost_in_flight
            for n, d in devices.items()
            if n in snaps and isinstance(d, ReplayDevice)
        ):
            break
        time.sleep(0.02)
    time.sleep(0.1)


def _recorded(path: Path, topics: set[str]) -> dict[str, list[tuple[int, int]]]:
    """Per topic: (payload GPST ns, log-time GPST ns) of each message."""
    out: dict[str, list[tuple[int, int]]] = {t: [] for t in topics}
    for m in iter_raw_messages(path, topics):
        p = json.loads(m.data)
        out[m.topic].append(
            (
                week_tow_to_gpst_ns(int(p["gps_week"]), float(p["tow_s"])),
                m.log_time - GPS_EPOCH_POSIX_NS,
            )
        )
    return out


def _last_diagnostics(path: Path, names: Iterable[str]) -> dict[str, dict[str, Any]]:
    topics = {f"/diagnostics/{n}" for n in names}
    out: dict[str, dict[str, Any]] = {}
    for m in iter_raw_messages(path, topics):
        out[m.topic.rsplit("/", 1)[1]] = json.loads(m.data)
    return out


@dataclass
class _Matched:
    """A device's expected readings matched with the flight file's."""

    topic: str
    keys: list[Any]  # per expected reading: GPST ns (positions), raw text (tension lines)
    starts: np.ndarray  # stream offset of each expected reading's first byte
    ends: np.ndarray  # and of the byte after its last
    arrival_s: np.ndarray  # fixture time its last byte arrived
    recorded: np.ndarray  # bool: in the flight file
    rec: list[Any]  # the flight file's readings (per type)
    pairs: list[tuple[int, int]]  # (expected index, recorded index)


def _arrivals_s(dev: FixtureDevice, ends: np.ndarray) -> np.ndarray:
    """Fixture time the read holding byte ``end - 1`` arrived, for each end offset."""
    if not len(ends):
        return np.zeros(0)
    cum = np.cumsum(dev.lengths)
    k = np.searchsorted(cum, np.maximum(ends - 1, 0), side="right")
    return dev.arrival_ns[np.clip(k, 0, len(cum) - 1)] / 1e9


def _affected(mt: _Matched, outages: Iterable[Outage], device: str | None = None) -> np.ndarray:
    """Whether each expected reading of a device was touched by one of the outages (its own,
    and the host's; all of them when `device` is None): :meth:`Outage.hits`, vectorised."""
    a, b, t = mt.starts, mt.ends, mt.arrival_s
    out = np.zeros(len(a), dtype=bool)
    for o in outages:
        if device is not None and o.device not in (device, HOST):
            continue
        for lo, hi in (*o.lost, *o.altered):
            out |= (a < hi) & (b > lo)
        for c in o.corrupted:
            out |= (a <= c) & (c < b)
        if o.lost_from_s is not None:
            out |= t >= o.lost_from_s
    return out


def _gnss_match(path: Path, fixture: Fixture) -> dict[str, _Matched]:
    """Each GNSS receiver's positions: the fixture's own frames vs the flight file's."""
    gnss = [d for d in fixture.devices if d.type == "novatel"]
    topic_of = {d.name: str(d.recorder.get("topic", f"/gnss/{d.name}/position")) for d in gnss}
    recorded = _recorded(path, set(topic_of.values()))
    out = {}
    for d in gnss:
        exp = expected_positions(d)
        rec = recorded[topic_of[d.name]]
        rec_set = {g for g, _ in rec}
        keys = [week_tow_to_gpst_ns(r.gps_week, r.tow_s) for r in exp]
        starts = np.array([r.offset for r in exp], dtype=np.int64)
        ends = np.array([r.offset + len(r.raw) for r in exp], dtype=np.int64)
        out[d.name] = _Matched(
            topic_of[d.name], keys, starts, ends, _arrivals_s(d, ends),
            np.array([g in rec_set for g in keys], dtype=bool), rec, [],
        )  # fmt: skip
    return out


def _tension_match(path: Path, fixture: Fixture) -> dict[str, _Matched]:
    """Each load cell's lines: the fixture's vs the flight file's, aligned in stream order.

    The flight file's readings are taken in file order, which is the order they arrived in
    (their reader's, kept by the writer). Neither time orders them: a burst of lines queued
    by a stalled host is back-dated at the line's baud rate to before the chunk that came
    ahead of it, and a step of the wall clock moves ``publish_time``. They are then aligned
    with the fixture's lines by their text (``raw``): with the fixture's GPST origin, in
    order and each near the time it arrived (:func:`_match_in_time`; a looped fixture
    repeats its lines), else as the longest common subsequence
    (:class:`difflib.SequenceMatcher`).
    """
    cells = [d for d in fixture.devices if d.type == "sy016"]
    if not cells:
        return {}
    cfg = _device_configs(fixture)
    out = {}
    for d in cells:
        dc = cfg.device(d.name)
        exp = expected_lines(d, dc.loadcell)
        rec = []
        for m in iter_raw_messages(path, {dc.topic}):
            p = json.loads(m.data)
            rec.append((m.publish_time, m.log_time - GPS_EPOCH_POSIX_NS, p))
        ends = np.array([r.end_offset for r in exp], dtype=np.int64)
        arrival = _arrivals_s(d, ends)
        origin = fixture.arrival_origin_gpst_ns
        if origin is not None:
            pairs = _match_in_time(
                [r.raw for r in exp], arrival,
                [str(p["raw"]) for _, _, p in rec], [(g - origin) / 1e9 for _, g, _ in rec],
                _match_window_s(path),
            )  # fmt: skip
        else:
            sm = difflib.SequenceMatcher(
                None, [r.raw for r in exp], [str(p["raw"]) for _, _, p in rec], autojunk=False
            )
            pairs = [(b.a + k, b.b + k) for b in sm.get_matching_blocks() for k in range(b.size)]
        got = np.zeros(len(exp), dtype=bool)
        for i, _ in pairs:
            got[i] = True
        out[d.name] = _Matched(
            dc.topic, [r.raw for r in exp], np.array([r.offset for r in exp], dtype=np.int64),
            ends, arrival, got, rec, pairs,
        )  # fmt: skip
    return out


#: A recorded reading is matched with a fixture line of its text that arrived near its stamp
#: (fixture s): stamps are good to tens of ms and a reading is never stamped before it
#: arrived, so this much early is generous.
_MATCH_EARLY_S = 10.0
#: ... and late by this much (bursts after a reconnect are late by well under a second)
_MATCH_WINDOW_S = 10.0
#: A host stalled this long (wall s; a loaded CI machine, or a process stopped and resumed)
#: delays the stamps of the lines that queued meanwhile by that times the replay's speed in
#: fixture time: 20 s at 25x was seen, 30 s at 20x with a 1.5 s stop.
_REPLAY_STALL_S = 3.0


def _match_window_s(path: Path) -> float:
    """How late (fixture s) a reading of the flight at ``path`` may be stamped and still be
    matched: :data:`_MATCH_WINDOW_S`, widened for a replay that ran faster than real time
    (its recorder's ``time_scale``)."""
    rec = read_flight(path, topics=["/events"]).metadata.get("datas.recorder", {})
    try:
        scale = float(rec.get("time_scale", "1"))
    except ValueError:
        scale = 1.0
    return max(_MATCH_WINDOW_S, _REPLAY_STALL_S * scale)


def _match_in_time(
    exp_keys: list[str],
    exp_t: np.ndarray,
    rec_keys: list[str],
    rec_t: list[float],
    window_s: float = _MATCH_WINDOW_S,
) -> list[tuple[int, int]]:
    """(expected, recorded) pairs, in stream order: the most recorded readings matched with
    expected ones of the same key (text), each stamped at most ``window_s`` after the
    expected one arrived and :data:`_MATCH_EARLY_S` before (after the median offset of a
    first, nearest-in-time pass), both in order; among as many pairs, those nearest in time.

    Order is what makes a burst of late stamps safe: a reading stamped 20 s late is nearer
    in time to a later line of its text (lost in an outage, or one of a looped fixture's
    repeats) than to its own, but a line before it in the stream cannot be matched after
    it. Both must be in arrival order (the recorded ones in file order, not stamp order).
    """
    by_key: dict[str, list[int]] = {}
    for i, k in enumerate(exp_keys):
        by_key.setdefault(k, []).append(i)  # in arrival order

    def candidates(offset: float) -> list[tuple[int, int, float]]:
        """(i, j, |dt|) of each recorded reading j and the expected ones i it may be."""
        out = []
        for j, (k, t) in enumerate(zip(rec_keys, rec_t, strict=True)):
            cand = by_key.get(k)
            if not cand:
                continue
            want = t + offset
            times = exp_t[cand]
            lo = int(np.searchsorted(times, want - window_s, side="left"))
            hi = int(np.searchsorted(times, want + _MATCH_EARLY_S, side="right"))
            out.extend((cand[c], j, abs(float(times[c]) - want)) for c in range(lo, hi))
        return out

    first = candidates(0.0)
    if not first:
        return []
    nearest: dict[int, tuple[float, int]] = {}
    for i, j, dt in first:
        if j not in nearest or dt < nearest[j][0]:
            nearest[j] = (dt, i)
    offset = float(np.median([exp_t[i] - rec_t[j] for j, (_, i) in nearest.items()]))
    return _longest_chain(candidates(offset), len(exp_keys), window_s + _MATCH_EARLY_S)


def _longest_chain(
    points: list[tuple[int, int, float]], n: int, span_s: float
) -> list[tuple[int, int]]:
    """The chain of (i, j) points increasing in both that has the most points and, among
    those, the least total |dt| (a sparse longest common subsequence: a Fenwick tree of
    prefix maxima over i, points taken in j order)."""
    if not points:
        return []
    lam = 1.0 / (2.0 * (len(points) + 1) * max(span_s, 1e-9))  # total |dt| never outweighs a pair
    points = sorted(points, key=lambda p: (p[1], -p[0]))  # equal j: larger i first, never chained
    tree_v = [0.0] * (n + 1)
    tree_p = [-1] * (n + 1)
    pred = [-1] * len(points)
    score = [0.0] * len(points)
    for q, (i, _, dt) in enumerate(points):
        best, arg = 0.0, -1
        k = i  # prefix max over expected indices < i (tree positions 1..i)
        while k > 0:
            if tree_v[k] > best:
                best, arg = tree_v[k], tree_p[k]
            k -= k & -k
        score[q] = best + 1.0 - lam * dt
        pred[q] = arg
        k = i + 1
        while k <= n:
            if score[q] > tree_v[k]:
                tree_v[k], tree_p[k] = score[q], q
            k += k & -k
    q = max(range(len(points)), key=score.__getitem__)
    chain = []
    while q >= 0:
        chain.append((points[q][0], points[q][1]))
        q = pred[q]
    return chain[::-1]


def compare(
    flight: str | Path,
    fixture: Fixture,
    outages: Iterable[Outage] = (),
    result: RecorderResult | None = None,
    *,
    _matched: dict[str, _Matched] | None = None,
) -> tuple[DeviceComparison, ...]:
    """Match the GNSS positions of a flight file with a fixture's own frames.

    Parameters
    ----------
    flight : str or Path
        The flight file of the replay.
    fixture : Fixture
    outages : iterable of Outage
        What the faults did (byte ranges lost or corrupted).
    result : RecorderResult, optional
        The recorder's final counters (else the last diagnostics in the file).

    Returns
    -------
    tuple of DeviceComparison
    """
    path = Path(flight)
    outages = tuple(outages)
    matched = _matched if _matched is not None else _gnss_match(path, fixture)
    diags = _last_diagnostics(path, list(matched))
    snaps = {s.name: s for s in result.devices} if result is not None else {}
    out = []
    for d in fixture.devices:
        if d.name not in matched:
            continue
        mt = matched[d.name]
        rec = mt.rec
        rec_set = {g for g, _ in rec}
        stamp_errors = sum(1 for g, lt in rec if g != lt)
        exp_g = mt.keys
        affected = _affected(mt, outages, d.name).tolist()
        missing = [not r for r in mt.recorded]
        s = snaps.get(d.name)
        dg = diags.get(d.name, {})
        out.append(
            DeviceComparison(
                device=d.name,
                topic=mt.topic,
                expected=len(exp_g),
                recorded=len(rec),
                affected=sum(affected),
                missing=sum(missing),
                missing_outside_outages=sum(
                    m and not a for m, a in zip(missing, affected, strict=True)
                ),
                recorded_affected=sum(a and not m for m, a in zip(missing, affected, strict=True)),
                extra=len(rec_set - set(exp_g)) + (len(rec) - len(rec_set)),
                stamp_errors=stamp_errors,
                bad_frames=s.bad_frames if s is not None else int(dg.get("bad_frames", 0)),
                reconnects=s.reconnects if s is not None else int(dg.get("reconnects", 0)),
                dropped=s.dropped if s is not None else int(dg.get("dropped", 0)),
            )
        )
    return tuple(out)


# --------------------------------------------------------------------------- load cells


def _device_configs(fixture: Fixture) -> RecorderConfig:
    """The recorder configuration of the fixture's devices (for their parsers' settings)."""
    urls = {n: "loop://" for n in fixture.names}
    return replay_config(fixture, urls, Path("replay.mcap"))


def expected_lines(dev: FixtureDevice, config: Sy016Config | None = None) -> list[Sy016Reading]:
    """The readings in a fixture load cell's stream (its own lines, parsed)."""
    p = Sy016Parser(config)
    return p.feed(dev.data) + p.flush()


def _truth_table(path: Path | None) -> dict[str, np.ndarray] | None:
    """A truth CSV (a header line of names, then numbers) as columns, or None."""
    if path is None or not path.is_file():
        return None
    with path.open() as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}


def compare_tension(
    flight: str | Path,
    fixture: Fixture,
    outages: Iterable[Outage] = (),
    result: RecorderResult | None = None,
    *,
    _matched: dict[str, _Matched] | None = None,
) -> tuple[TensionComparison, ...]:
    """Match a flight file's tension readings with the fixture's SY016 lines.

    Recorded readings are aligned with the fixture's lines in stream order by their text
    (``raw``); a fixture line whose bytes a fault lost may be missing, any other must be
    there. With the fixture's truth (``[truth] tension``: one row per reading, ``t_s`` of its
    sample and ``tension_n``), stamps and values are checked against it.
    """
    cells = [d for d in fixture.devices if d.type == "sy016"]
    if not cells:
        return ()
    path = Path(flight)
    outages = tuple(outages)
    matched = _matched if _matched is not None else _tension_match(path, fixture)
    snaps = {s.name: s for s in result.devices} if result is not None else {}
    diags = _last_diagnostics(path, [d.name for d in cells])
    truth = _truth_table(fixture.truth_path("tension"))
    origin = fixture.arrival_origin_gpst_ns
    out = []
    for d in cells:
        mt = matched[d.name]
        exp, rec, pairs = mt.keys, mt.rec, mt.pairs
        affected = _affected(mt, outages, d.name).tolist()
        missing = [not r for r in mt.recorded]
        stamp_err = late = value_err = None
        # the truth has a row per reading of the generated stream (an excerpt's are the first)
        if truth is not None and origin is not None and len(truth["t_s"]) >= len(exp) and pairs:
            e_ms = np.array([(rec[j][1] - origin) / 1e6 - truth["t_s"][i] * 1e3 for i, j in pairs])
            a = np.abs(e_ms)
            stamp_err = (float(np.median(a)), float(np.percentile(a, 95)), float(a.max()))
            late = float(e_ms.max())
            value_err = float(
                max(abs(float(rec[j][2]["tension_n"]) - truth["tension_n"][i]) for i, j in pairs)
            )
        s = snaps.get(d.name)
        dg = diags.get(d.name, {})
        out.append(
            TensionComparison(
                device=d.name,
                topic=mt.topic,
                expected=len(exp),
                recorded=len(rec),
                affected=sum(affected),
                missing=sum(missing),
                missing_outside_outages=sum(
                    m and not a for m, a in zip(missing, affected, strict=True)
                ),
                extra=len(rec) - len(pairs),
                bad_lines=s.bad_frames if s is not None else int(dg.get("bad_frames", 0)),
                overloads=sum(bool(p.get("overload")) for _, _, p in rec),
                reconnects=s.reconnects if s is not None else int(dg.get("reconnects", 0)),
                stamp_error_ms=stamp_err,
                late_ms=late,
                value_error_n=value_err,
            )
        )
    return tuple(out)


# --------------------------------------------------------------------------- anemometers


def _uncovered(
    stamps: np.ndarray, width: float, lo: float, hi: float, tol: float
) -> list[tuple[float, float]]:
    """Parts of [lo, hi] outside every [t - width/2 - tol, t + width/2 + tol]."""
    gaps = []
    pos = lo
    for t in np.sort(stamps):
        a, b = t - width / 2 - tol, t + width / 2 + tol
        if a > pos:
            gaps.append((pos, min(a, hi)))
        pos = max(pos, b)
        if pos >= hi:
            break
    if pos < hi:
        gaps.append((pos, hi))
    return [(a, b) for a, b in gaps if b > a]


def _outside(gaps: list[tuple[float, float]], windows: list[tuple[float, float]]) -> float:
    """Length of `gaps` outside every window."""
    total = 0.0
    for a, b in gaps:
        cuts = sorted((max(a, w0), min(b, w1)) for w0, w1 in windows if w0 < b and w1 > a)
        inside = 0.0
        pos = a
        for c0, c1 in cuts:
            c0 = max(c0, pos)
            if c1 > c0:
                inside += c1 - c0
                pos = c1
        total += (b - a) - inside
    return total


def _wind_truth(
    truth: dict[str, np.ndarray], label: str, kind: str, stamps: np.ndarray, width: float
) -> np.ndarray:
    """Interval means of the truth around each stamp (speed: mean; direction: unit vectors)."""
    t = truth["t_s"]
    x = truth[f"{kind}_{label}"]
    k = np.linspace(-0.5, 0.5, 301)[None, :] * width + stamps[:, None]
    v = np.interp(k, t, x)
    if kind == "speed":
        return v.mean(axis=1)
    a = np.radians(v)
    return np.degrees(np.arctan2(np.sin(a).mean(axis=1), np.cos(a).mean(axis=1))) % 360.0


def _reading_columns(
    stamps_s: np.ndarray, scan_index: np.ndarray, q: FixtureDaq, scans: tuple[int, ...]
) -> np.ndarray:
    """Capture column of each reading's centre: its scan's start column plus its scan index.

    A reading belongs to the last scan that started (by the truth) before its stamp, less
    a second (stamps are good to far better than that; scans are seconds apart).
    """
    if not scans:
        scans = (0,)
    starts = np.array([q.time_of(c) for c in scans])
    k = np.searchsorted(starts, stamps_s + 1.0, side="right") - 1
    return np.array(scans)[np.clip(k, 0, len(scans) - 1)] + scan_index


def compare_wind(
    flight: str | Path,
    fixture: Fixture,
    outages: Iterable[Outage] = (),
    scans: dict[str, tuple[int, ...]] | None = None,
) -> tuple[WindComparison, ...]:
    """Check each anemometer's readings against its DAQ's capture (coverage; truth if any).

    Each reading's interval is placed on the capture by its ``scan_index`` and the column its
    scan started at (`scans`, from the replayed DAQ; a scan from column 0 if not given), so
    coverage and values do not depend on the clock; its stamp is then compared with the
    truth of that place. With the fixture's truth (``[truth] wind``: ``t_s``, then
    ``speed_<h>m`` and ``direction_<h>m`` per anemometer, what was encoded into the capture),
    each reading is compared with the mean of the truth over its interval.
    """
    if not fixture.daqs:
        return ()
    path = Path(flight)
    outages = tuple(outages)
    scans = scans or {}
    cfg = _device_configs(fixture)
    truth = _truth_table(fixture.truth_path("wind"))
    origin = fixture.arrival_origin_gpst_ns or 0
    out = []
    for q in fixture.daqs:
        dq = cfg.device(q.name).daq
        assert dq is not None
        lost = [(a, b) for o in outages if o.device == q.name for a, b in o.lost]
        lost_from = [o.lost_from_s for o in outages if o.lost_from_s is not None]
        for a in dq.anemometers:
            res: dict[str, Any] = {}
            for kind, width in (("speed", 0.2), ("direction", 2.0)):
                stamps, index, vals = [], [], []
                field_ = "speed_mps" if kind == "speed" else "direction_deg"
                for m in iter_raw_messages(path, {f"/wind/{a.label}/{kind}"}):
                    p = json.loads(m.data)
                    stamps.append((m.log_time - GPS_EPOCH_POSIX_NS - origin) / 1e9)
                    index.append(float(p.get("scan_index", math.nan)))
                    vals.append(float(p[field_]))
                ts, vs = np.array(stamps), np.array(vals)
                cols = _reading_columns(ts, np.array(index), q, scans.get(q.name, ()))
                known = np.isfinite(cols)
                centre = np.where(known, [q.time_of(c) for c in np.nan_to_num(cols)], ts)
                lo, hi = q.start_s + 2 * width, q.duration_s - 2 * width
                windows = [(q.time_of(x) - 2 * width, q.time_of(y) + 2 * width) for x, y in lost]
                windows += [(t - 2 * width, math.inf) for t in lost_from]
                gaps = _uncovered(centre, width, lo, hi, 0.02 * width)
                res[f"{kind}_n"] = int(ts.size)
                res[f"{kind}_gap"] = float(sum(b - a for a, b in gaps))
                res[f"{kind}_outside"] = _outside(gaps, windows)
                if ts.size and known.any():
                    e = np.abs(ts - centre)[known] * 1e3
                    res[f"{kind}_stamp"] = (
                        float(np.median(e)),
                        float(np.percentile(e, 95)),
                        float(e.max()),
                    )
                if truth is not None and f"{kind}_{a.label}" in truth and ts.size:
                    err = vs - _wind_truth(truth, a.label, kind, centre, width)
                    if kind == "direction":
                        err = (err + 180.0) % 360.0 - 180.0
                    res[f"{kind}_err"] = float(np.abs(err).max())
            out.append(
                WindComparison(
                    device=q.name,
                    height_m=a.height_m,
                    speeds=res["speed_n"],
                    directions=res["direction_n"],
                    speed_gap_s=res["speed_gap"],
                    speed_gap_outside_s=res["speed_outside"],
                    direction_gap_s=res["direction_gap"],
                    direction_gap_outside_s=res["direction_outside"],
                    speed_error_mps=res.get("speed_err"),
                    direction_error_deg=res.get("direction_err"),
                    stamp_error_ms=res.get("speed_stamp"),
                )
            )
    return tuple(out)


# --------------------------------------------------------------------------- outages


def outage_effects(
    flight: str | Path,
    fixture: Fixture,
    outages: Iterable[Outage],
    *,
    _gnss: dict[str, _Matched] | None = None,
    _cells: dict[str, _Matched] | None = None,
) -> tuple[OutageEffect, ...]:
    """What each outage lost, and how soon recording resumed after the device was back.

    For a byte device, a reading is *hit* by an outage when its bytes were lost, corrupted
    or altered by it (or it arrived after a ``diskfull``), *lost* when it is also missing
    from the flight file; recording *resumed* at the arrival of the first reading recorded
    after the device's return (:attr:`Outage.back_s`). For a DAQ, the readings are its wind
    speeds (0.2 s each): those the lost scans amount to, and the first speed recorded after
    the return (by its stamp, with the fixture's ``arrival_origin_gpst_ns``).
    """
    path = Path(flight)
    outages = tuple(outages)
    gnss = _gnss if _gnss is not None else _gnss_match(path, fixture)
    cells = _cells if _cells is not None else _tension_match(path, fixture)
    matched = {**gnss, **cells}
    origin = fixture.arrival_origin_gpst_ns
    out: list[OutageEffect] = []
    wind_t: dict[str, np.ndarray] = {}
    for o in outages:
        names = [o.device] if o.device != HOST else list(fixture.names)
        for name in names:
            if name in matched:
                mt = matched[name]
                hit = _affected(mt, (o,))
                lost = int((hit & ~mt.recorded).sum())
                resume = None
                back = o.back_s
                if back is not None:
                    after = mt.arrival_s[mt.recorded & (mt.arrival_s >= back - 1e-9)]
                    resume = float(after.min() - back) if len(after) else None
                out.append(OutageEffect(o, name, mt.topic, int(hit.sum()), lost, resume))
                continue
            q = next((x for x in fixture.daqs if x.name == name), None)
            if q is None or origin is None:
                continue
            dq = _device_configs(fixture).device(name).daq
            if dq is None or not dq.anemometers:
                continue
            topic = f"/wind/{dq.anemometers[0].label}/speed"
            if topic not in wind_t:
                wind_t[topic] = np.array(
                    [(m.log_time - GPS_EPOCH_POSIX_NS - origin) / 1e9
                     for m in iter_raw_messages(path, {topic})]
                )  # fmt: skip
            t = wind_t[topic]
            if o.lost_from_s is not None:
                hit_n = int(max(0.0, q.duration_s - o.lost_from_s) / 0.2)
                lost_n = max(0, hit_n - int((t >= o.lost_from_s).sum()))
            else:
                cols = sum(b - a for a, b in o.lost)
                hit_n = lost_n = round(cols / (q.rate_hz * 0.2))
            back = o.back_s
            resume = None
            if back is not None:
                after = t[t >= back - 0.1]
                resume = max(0.0, float(after.min() - back)) if len(after) else None
            out.append(OutageEffect(o, name, topic, hit_n, lost_n, resume))
    return tuple(out)


def daq_stamp_errors_ms(
    flight: str | Path, fixture: Fixture, device: str, first_scan_only: bool = True
) -> np.ndarray:
    """``/daq/<device>/voltages`` stamps minus the truth of their first sample, ms.

    Only the blocks of the first scan (``first_index`` counts from the capture's column 0
    when the scan started before the stream, as in a replay without faults).
    """
    q = fixture.daq(device)
    origin = fixture.arrival_origin_gpst_ns or 0
    out = []
    prev = -1
    for m in iter_raw_messages(Path(flight), {f"/daq/{device}/voltages"}):
        p = json.loads(m.data)
        k = int(p.get("first_index", -1))
        if first_scan_only and k <= prev:
            break
        prev = k
        out.append((m.log_time - GPS_EPOCH_POSIX_NS - origin) / 1e6 - q.time_of(k) * 1e3)
    return np.array(out)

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

Afterwards, :func:`compare` reads the flight file and matches it against the fixture's own
frames: every GNSS position of the fixture must be in it, stamped with its receiver GPST,
except those whose bytes were lost or corrupted by an injected fault (each
:class:`~datas.drivers.fake.Outage` lists the exact byte ranges).
"""

from __future__ import annotations

import json
import logging
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from datas.drivers.fake import Fault, Outage, PtyDevice, ReplayDevice, TcpDevice
from datas.drivers.novatel import NovatelParser, NovatelPosition
from datas.errors import ConfigError, DatasError
from datas.fixtures_format import Fixture, FixtureDevice, load_fixture
from datas.flight import check_flight, iter_raw_messages
from datas.gpstime import GPS_EPOCH_POSIX_NS, week_tow_to_gpst_ns
from datas.recorder._constants import DEFAULT_FAULTS
from datas.recorder.config import RecorderConfig, dump_config, parse_config
from datas.recorder.daemon import Recorder, RecorderResult, RecorderStatus

__all__ = [
    "DEFAULT_FAULTS",
    "DeviceComparison",
    "ReplayResult",
    "compare",
    "expected_positions",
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

    @property
    def ok(self) -> bool:
        return self.check_ok and all(d.ok for d in self.devices) and not self.recorder.errors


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
) -> dict[str, ReplayDevice]:
    """Serve every device of a fixture (started; not yet playing: see ``ReplayDevice.begin``).

    Raises
    ------
    ConfigError
        A fault names an unknown device, or one that cannot have it.
    """
    faults = tuple(faults)
    names = {d.name for d in fixture.devices}
    for f in faults:
        if f.device not in names:
            raise ConfigError(
                f"fault {f}: the fixture has no device {f.device!r} ({', '.join(sorted(names))})"
            )
    out: dict[str, ReplayDevice] = {}
    try:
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
    fixture_path: str | Path,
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
) -> ReplayResult:
    """Play a fixture to the recorder and compare the flight file with the fixture.

    Parameters
    ----------
    fixture_path : str or Path
        A fixture folder, or a flight file whose ``/raw/*`` topics to replay.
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
    fixture = load_fixture(fixture_path)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="datas-replay-"))
    stop = stop or threading.Event()
    devices: dict[str, ReplayDevice] = {}
    recorder: Recorder | None = None
    try:
        devices = start_devices(fixture, workdir, speed=speed, faults=faults)
        cfg = replay_config(fixture, {n: d.url for n, d in devices.items()}, output, speed=speed)
        config_path = output.with_name(output.stem + ".replay.toml")
        config_path.write_text(
            dump_config(cfg, header=f"generated by datas replay {fixture.name} --speed {speed:g}")
        )
        recorder = Recorder(cfg, output=output, overwrite=True, log=log)
        recorder.start()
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
        while not stop.is_set():
            now = time.monotonic()
            while events and t0 + events[0].at_s / speed <= now:
                e = events.pop(0)
                host = ts.from_real(round((t0 + e.at_s / speed) * 1e9))
                arg: str | float | None = e.value if e.value is not None else (e.text or None)
                recorder.add_event(e.kind, arg, e.text if e.value is not None else "", host_ns=host)
            if on_status is not None and now >= next_status:
                on_status(recorder.status())
                next_status = now + status_interval_s
            if all(d.done.is_set() for d in devices.values()) and not events:
                break
            stop.wait(0.02)
        _wait_read(recorder, devices, stop)
        result = recorder.stop()
        recorder = None
    finally:
        if recorder is not None:
            recorder.stop()
        for dev in devices.values():
            dev.stop()
        shutil.rmtree(workdir, ignore_errors=True)
    for name, dev in devices.items():
        if dev.error is not None:
            raise DatasError(f"replay: fake device {name} failed: {dev.error}")
    outages = tuple(o for d in devices.values() for o in d.outages)
    comparisons = compare(output, fixture, outages, result)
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
    )


def _wait_read(recorder: Recorder, devices: dict[str, ReplayDevice], stop: threading.Event) -> None:
    """Wait until the recorder has read what the fakes wrote (at most 5 s)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not stop.is_set():
        snaps = {s.name: s for s in recorder.status().devices}
        if all(
            snaps[n].bytes >= d.written_total - d.lost_in_flight
            for n, d in devices.items()
            if n in snaps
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


def compare(
    flight: str | Path,
    fixture: Fixture,
    outages: Iterable[Outage] = (),
    result: RecorderResult | None = None,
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
    gnss = [d for d in fixture.devices if d.type == "novatel"]
    topic_of = {d.name: str(d.recorder.get("topic", f"/gnss/{d.name}/position")) for d in gnss}
    recorded = _recorded(path, set(topic_of.values()))
    diags = _last_diagnostics(path, [d.name for d in gnss])
    snaps = {s.name: s for s in result.devices} if result is not None else {}
    out = []
    for d in gnss:
        exp = expected_positions(d)
        mine = [o for o in outages if o.device == d.name]
        rec = recorded[topic_of[d.name]]
        rec_set = {g for g, _ in rec}
        stamp_errors = sum(1 for g, lt in rec if g != lt)
        exp_g = [week_tow_to_gpst_ns(r.gps_week, r.tow_s) for r in exp]
        affected = [any(o.hits(r.offset, r.offset + len(r.raw)) for o in mine) for r in exp]
        missing = [g not in rec_set for g in exp_g]
        s = snaps.get(d.name)
        dg = diags.get(d.name, {})
        out.append(
            DeviceComparison(
                device=d.name,
                topic=topic_of[d.name],
                expected=len(exp),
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

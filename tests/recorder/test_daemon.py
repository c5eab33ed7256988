"""The recorder as a whole: host-stamped devices, the time record, a failing disk."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from datas.drivers.fake import ScriptedTransport
from datas.drivers.novatel_encode import encode_bestpos
from datas.flight import FlightWriter, check_flight, iter_raw_messages, read_flight
from datas.gpstime import GPS_EPOCH_POSIX_NS, week_tow_to_gpst_ns
from datas.recorder.config import parse_config
from datas.recorder.daemon import Recorder
from datas.recorder.timesource import TimeSource

SCALE = 10.0  # host time runs 10x: a frame every 10 ms real is the rover's 10 Hz


def config(tmp_path, **clock):
    return parse_config(
        {
            "flight": {"name": "d", "date": "2004-11-04"},
            "site": {"base_lat_deg": 45.4, "base_lon_deg": -73.9, "base_height_m": 30.0},
            "output": {"path": str(tmp_path / "d.mcap")},
            "clock": {"min_points": 10, "min_span_s": 1.0, "max_uncertainty_ms": 50.0, **clock},
            "recorder": {"diagnostics_period_s": 0.5, "time_scale": SCALE},
            "devices": {
                "base": {"type": "novatel", "url": "socket://127.0.0.1:1", "watchdog_s": 60.0},
                "cell": {
                    "type": "line",
                    "url": "socket://127.0.0.1:2",
                    "topic": "/loadcell/tension",
                    "schema": "datas.Tension",
                    "value_field": "tension_n",
                    "scale": 4.4482216,
                    "raw_field": "raw",
                    "watchdog_s": 60.0,
                },
            },
        }
    )


def gnss(n):
    g0 = week_tow_to_gpst_ns(1295, 399613.0)
    return g0, [
        encode_bestpos(1295, 399613.0 + 0.1 * k, 45.4, -73.9, 30.0, 1.0, 0.8, 1.9, num_sats=8)
        for k in range(n)
    ]


def test_host_stamped_readings_get_gpst_from_the_disciplined_clock(tmp_path):
    """A line instrument beside a GNSS receiver: its readings are held until the clock locks
    on the receiver's arrivals, then stamped in GPST; the file passes `datas check` but for
    the rover position it does not have."""
    g0, frames = gnss(60)
    base = ScriptedTransport(frames, interval=0.1 / SCALE)
    cell = ScriptedTransport([f"+{36 + k * 0.1:06.2f} LB\r\n".encode() for k in range(25)],
                             interval=0.2 / SCALE)  # fmt: skip
    links = {"socket://127.0.0.1:1": base, "socket://127.0.0.1:2": cell}
    rec = Recorder(
        config(tmp_path), opener=lambda url, baud: links[url], time_source=TimeSource(SCALE)
    )
    rec.start()
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            st = rec.status()
            if all(d.messages >= (60 if d.name == "base" else 25) for d in st.devices):
                break
            time.sleep(0.02)
        time.sleep(0.1)
    finally:
        result = rec.stop()
    assert not result.errors
    assert result.stamps.locked > 0 and result.stamps.wall == 0
    tension = [(m.log_time - GPS_EPOCH_POSIX_NS, json.loads(m.data))
               for m in iter_raw_messages(rec.path, {"/loadcell/tension"})]  # fmt: skip
    assert len(tension) == 25
    t = np.array([g for g, _ in tension])
    # a reading every 0.2 s (a few are late by their own read's jitter, 10x here)
    assert np.median(np.diff(t)) / 1e9 == pytest.approx(0.2, abs=0.01)
    # stamped inside the receiver's time line (the first reading came with the first frame)
    assert g0 - 500_000_000 < t[0] < g0 + 500_000_000
    assert (t[-1] - t[0]) / 1e9 == pytest.approx(24 * 0.2, abs=0.3)
    p = tension[3][1]
    assert p["raw"] == "+036.30 LB" and abs(p["tension_n"] - 36.3 * 4.4482216) < 1e-9
    assert week_tow_to_gpst_ns(p["gps_week"], p["tow_s"]) == tension[3][0]
    report = check_flight(rec.path)
    assert report.violations == [
        "no aerostat position: neither /dgps/rover_enu nor /gnss/rover/position"
    ]
    f = read_flight(rec.path)
    assert "uncertainty" in f.metadata["datas.time"]["clock"]
    assert set(f.topics) >= {"/raw/base", "/raw/cell", "/diagnostics/cell", "/gnss/base/position"}


class FullDisk(FlightWriter):
    """A disk that fills up after a few messages."""

    def write(self, *a, **kw):
        if self.messages_written >= 20:
            raise OSError(28, "No space left on device")
        super().write(*a, **kw)


def test_a_failing_disk_stops_the_recording_with_a_reason(tmp_path):
    _, frames = gnss(200)
    t = ScriptedTransport(frames)
    cfg = parse_config(
        {
            "flight": {"name": "full"},
            "site": {"base_lat_deg": 45.4, "base_lon_deg": -73.9, "base_height_m": 30.0},
            "output": {"path": str(tmp_path / "full.mcap")},
            "recorder": {"queue_size": 8},
            "devices": {"base": {"type": "novatel", "url": "loop://", "watchdog_s": 60.0}},
        }
    )
    rec = Recorder(cfg, opener=lambda url, baud: t, sink_factory=FullDisk)
    rec.start()
    deadline = time.monotonic() + 5
    while rec.failed is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert "No space left on device" in rec.failed
    t0 = time.monotonic()
    result = rec.stop()
    assert time.monotonic() - t0 < 3
    # one line naming the file and what was kept
    (err,) = result.errors
    assert err.startswith(f"{rec.path}: the disk is full (No space left on device)"), err
    assert "recording stopped" in err and "datas recover" in err
    assert result.devices[0].dropped > 0  # what could not be written is counted


def test_items_held_too_long_are_written_with_the_best_estimate(tmp_path, caplog):
    """A clock that cannot lock must not keep the raw bytes in memory until the end."""
    _, frames = gnss(30)
    t = ScriptedTransport(frames)  # all at once: no usable drift, the clock never locks
    cfg = parse_config(
        {
            "flight": {"name": "hold"},
            "site": {"base_lat_deg": 45.4, "base_lon_deg": -73.9, "base_height_m": 30.0},
            "output": {"path": str(tmp_path / "hold.mcap")},
            "recorder": {"max_hold_s": 1.0, "diagnostics_period_s": 0.2},
            "devices": {"base": {"type": "novatel", "url": "loop://", "watchdog_s": 60.0}},
        }
    )
    rec = Recorder(cfg, opener=lambda url, baud: t)
    with caplog.at_level("WARNING", logger="datas.recorder"):
        rec.start()
        try:
            time.sleep(0.3)
            assert rec.status().held > 0
            deadline = time.monotonic() + 5
            while rec.status().held and time.monotonic() < deadline:
                time.sleep(0.05)
            assert rec.status().held == 0 or rec.status().held < 5  # the last diagnostics
        finally:
            result = rec.stop()
    assert "held 1 s for the clock to lock" in caplog.text or "held 2 s" in caplog.text
    assert result.stamps.forced > 0 and result.stamps.locked == 0
    raw = list(iter_raw_messages(rec.path, {"/raw/base"}))
    assert raw and "(unlocked)" in read_flight(rec.path).metadata["datas.time"]["clock"]

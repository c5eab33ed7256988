"""Acquisition faults in replays over real ptys and sockets (issue 9): a receiver that reboots
into a cold start, a burst of garbage, a step of the host's wall clock, the disk filling up.

For each: only what was inside the outage is lost, recording resumes within 5 s of the
device's return, and the diagnostics and the log say what happened. Each test prints its
figures (what was lost, how soon recording resumed) for the README's table.
"""

from __future__ import annotations

import base64
import errno
import json
import logging
import subprocess
import sys
import time

import numpy as np
import pytest

from datas.drivers.fake import Fault, ScriptedTransport, garbage_of, parse_faults
from datas.drivers.novatel_encode import encode_bestpos
from datas.fixtures_format import excerpt, load_fixture
from datas.flight import check_flight, iter_raw_messages, read_flight, recover_flight
from datas.gpstime import GPS_EPOCH_POSIX_NS
from datas.recorder.config import parse_config
from datas.recorder.daemon import Recorder
from datas.recorder.output import EmulatedDisk, OutputFile
from datas.recorder.replay import _tension_match, replay
from tests.recorder.conftest import GNSS_DEMO, ROOT, paced

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="ptys")

SPEED = paced(10.0)  # a 0.1 s stall of the host is 1 s of fixture time (at 10x)
#: One replay of the bundled fixture (141 s) with every fault below, apart in time.
FAULTS = (
    "reboot:rover@30+4,clockstep:host@42+2,reboot:base@50+4,garbage:rover@70,"
    "garbage:loadcell@75x8192,garbage:base@90x16384,clockstep:host@110-2"
)
RESUME_WITHIN_S = 5.0  # recording resumes within 5 s of the device's return


class Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(f"{record.levelname} {record.getMessage()}")

    def having(self, *words: str) -> list[str]:
        return [ln for ln in self.lines if all(w in ln for w in words)]


def logger(name: str) -> tuple[logging.Logger, Lines]:
    log = logging.getLogger(f"datas.recorder.test.{name}")
    log.handlers.clear()
    h = Lines()
    log.addHandler(h)
    log.setLevel(logging.INFO)
    log.propagate = False
    return log, h


@pytest.fixture(scope="module")
def faulted(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults") / "faults.mcap"
    log, lines = logger("faults")
    res = replay(GNSS_DEMO, out, speed=SPEED, faults=parse_faults(FAULTS), log=log)
    return res, lines


def effects(res, kind, device):
    return [e for e in res.effects if e.outage.kind == kind and e.outage.device == device]


def test_nothing_is_lost_outside_the_outages(faulted):
    res, _ = faulted
    assert res.ok, (res.devices, res.tension, res.wind, res.recorder.errors)
    assert res.check_ok, res.violations
    for d in (*res.devices, *res.tension):
        assert d.missing_outside_outages == 0 and d.extra == 0, d
    assert all(d.stamp_errors == 0 and d.dropped == 0 for d in res.devices)
    for w in res.wind:
        assert w.speed_gap_s == 0 and w.direction_gap_s == 0, w  # the DAQ had no fault


def test_a_receiver_reboot_writes_nothing_with_a_bogus_gpst(faulted, gnss_demo):
    """The rover and the base restart into a cold start (silent, then time status UNKNOWN with
    GPS week 0, then COARSE a few seconds early): nothing of it is written as a position, the
    clock is not disturbed, recording resumes with the first valid time."""
    res, lines = faulted
    flight = read_flight(res.flight)
    for name, period in (("rover", 0.1), ("base", 1.0)):
        (o,) = [o for o in res.outages if o.device == name and o.kind == "reboot"]
        (e,) = effects(res, "reboot", name)
        # every position inside the 4 s reboot is lost (muted or with an invalid time), none else
        assert e.lost == e.hit and 4.0 / period - 2 <= e.hit <= 4.0 / period + 2, e
        assert e.resume_s is not None and e.resume_s < RESUME_WITHIN_S, e
        print(f"reboot {name}: {e.lost} positions lost; resumed {e.resume_s:.2f} s after the "
              f"time was valid; {len(o.altered)} frames had a cold-start time")  # fmt: skip
        pos = flight.topics[f"/gnss/{name}/position"]
        assert set(pos["gps_week"]) == {1295}  # no week 0, and no COARSE time (3 s early)
        # the log says when the receiver's time went and came back; the diagnostics count
        went = lines.having(f"{name}: the receiver's time is not valid (time status UNKNOWN")
        back = lines.having(f"{name}: receiver time valid again (FINESTEERING)")
        assert len(went) == 1 and len(back) == 1, lines.lines
        diag = flight.topics[f"/diagnostics/{name}"].iloc[-1]
        n_bad = int(diag["invalid_time"])
        assert n_bad > 0 and f"{n_bad} position(s) with an invalid time were not written" in back[0]
        assert diag["reconnects"] == 0  # the link itself stayed up
    # no position anywhere near the COARSE time's epochs is an extra (checked by compare), and
    # the clock: the load cell (on the rover's path) and the anemometers are stamped as well
    # as without the fault
    (cell,) = res.tension
    med, p95, _ = cell.stamp_error_ms
    print(f"reboots: load cell stamps {med:.1f} ms median, {p95:.0f} ms at 95 % from the truth")
    assert med < 100 and p95 < 500, cell  # a bogus GPST would be seconds off (20x, busy)
    for w in res.wind:
        assert w.stamp_error_ms[0] < 25, w


def test_a_burst_of_garbage_loses_at_most_the_frame_it_cut(faulted):
    res, lines = faulted
    flight = read_flight(res.flight)
    for name, size in (("rover", 65536), ("base", 16384), ("loadcell", 8192)):
        (o,) = [o for o in res.outages if o.device == name and o.kind == "garbage"]
        assert o.injected == size
        (e,) = effects(res, "garbage", name)
        assert e.lost <= 1 and e.hit <= 1, e  # the frame the burst was sent into, if any
        assert e.resume_s is not None and e.resume_s < RESUME_WITHIN_S, e
        print(f"garbage {size} B into {name}: {e.lost} reading lost (of {e.hit} hit); next "
              f"reading recorded {e.resume_s:.2f} s after the burst")  # fmt: skip
        # /raw keeps the bytes, the garbage included, in order
        raw = b"".join(base64.b64decode(json.loads(m.data)["data_b64"])
                       for m in iter_raw_messages(res.flight, {f"/raw/{name}"}))  # fmt: skip
        f = Fault("garbage", name, o.start_s, count=size)
        assert garbage_of(f) in raw
        diag = flight.topics[f"/diagnostics/{name}"].iloc[-1]
        assert diag["bad_frames"] >= 1
        assert lines.having(f"{name}: ", "bad ", "every byte is on /raw/")
    rover = flight.topics["/diagnostics/rover"].iloc[-1]
    assert rover["bad_frames"] >= 4 and rover["skipped_bytes"] >= 65536  # 4 false headers
    assert lines.having("rover: ", "bad frame(s) (failed CRC or framing) among")


def test_a_host_clock_step_leaves_the_stamps_right(faulted, gnss_demo):
    """NTP steps the host's wall clock by +2 s, then -2 s: stamps (from the monotonic clock)
    do not move; publish_time follows the wall clock; the log and datas.time say so."""
    res, lines = faulted
    assert res.recorder.wall_steps == pytest.approx((2.0, -2.0), abs=0.01)
    assert len(lines.having("WARNING the host wall clock stepped by +2.000 s")) == 1
    assert len(lines.having("WARNING the host wall clock stepped by -2.000 s")) == 1
    flight = read_flight(res.flight)
    assert "stepped 2 time(s) (+2.000 s, -2.000 s)" in flight.metadata["datas.time"]["clock"]
    steps = effects(res, "clockstep", "host")
    assert steps and all(e.lost == 0 for e in steps), steps
    # publish_time jumps with the wall clock; log time (GPST) does not
    raw = list(iter_raw_messages(res.flight, {"/raw/rover"}))
    pub = np.array([m.publish_time for m in raw])
    log_t = np.array([m.log_time for m in raw])
    assert np.diff(log_t).min() > -50e6  # in order, whatever the wall clock did
    jumps = np.diff(pub - log_t) / 1e9  # publish_time - log time: steps with the wall clock
    big = jumps[np.abs(jumps) > 1.0]
    assert big == pytest.approx([2.0, -2.0], abs=0.2), big
    # stamps stay right: positions carry their receiver GPST (checked by compare), the load
    # cell and the anemometers are stamped against the truth as without a step
    origin = gnss_demo.arrival_origin_gpst_ns
    truth = np.loadtxt(gnss_demo.truth_path("tension"), delimiter=",", skiprows=1)
    mt = _tension_match(res.flight, gnss_demo)["loadcell"]
    err = np.array([(mt.rec[j][1] - origin) / 1e9 - truth[i, 0] for i, j in mt.pairs])
    t = truth[[i for i, _ in mt.pairs], 0]
    medians = []
    for lo, hi in ((0, 42), (42.5, 110), (110.5, 1e9)):  # before, between and after the steps
        e_ms = err[(t > lo) & (t < hi)] * 1e3
        medians.append(np.median(e_ms))
        p95 = np.percentile(np.abs(e_ms), 95)
        print(f"clock step: load cell stamps {lo:g}-{min(hi, 141):g} s: {medians[-1]:+.1f} ms "
              f"median, {p95:.0f} ms at 95 % from the truth")  # fmt: skip
    # a stamp that followed the wall clock would move by 2000 ms at each step; at 20x a ms of
    # scheduling delay on a busy machine is 20 ms of fixture time, so the stamps' own scatter
    # (tens to a few hundred ms) is the load's, and only the shift between windows is the step's
    assert max(abs(m) for m in medians) < 1000, medians
    assert abs(medians[1] - medians[0]) < 500 and abs(medians[2] - medians[1]) < 500, medians
    # a flight file's /raw topics are still a fixture, in order (log time, not publish time)
    fx = load_fixture(res.flight)
    assert all(np.all(np.diff(d.arrival_ns) >= 0) for d in fx.devices)
    assert fx.device("rover").data.endswith(gnss_demo.device("rover").data[-5000:])


def test_link_faults_resume_within_5_s_of_the_devices_return(tmp_path, gnss_demo):
    """The faults of the default set, at 4x: there, the replay's watchdog floor (half a real
    second) is the rover's and the load cell's own watchdog (2 s), so that resuming after a
    silent link takes what it would in the field."""
    spec = ("unplug:base@8+2,drop:rover@12,silence:loadcell@16,unplug:tower@20+2,"
            "silence:rover@26,corrupt:rover@34x3,drop:loadcell@38")  # fmt: skip
    log, lines = logger("links")
    res = replay(excerpt(gnss_demo, 45.0), tmp_path / "links.mcap", speed=4.0,
                 faults=parse_faults(spec), log=log)  # fmt: skip
    assert res.ok, (res.devices, res.tension, res.wind, res.recorder.errors)
    for e in res.effects:
        if not e.hit:
            continue
        print(f"{e.outage.kind} {e.device} at {e.outage.start_s:.0f} s: {e.lost} of {e.hit} "
              f"lost on {e.topic}; resumed {e.resume_s:.2f} s after the return")  # fmt: skip
        assert e.resume_s is not None and e.resume_s < RESUME_WITHIN_S, e
    assert lines.having("WARNING rover: link lost: silent for")
    assert lines.having("WARNING base: reconnected after a")


def test_the_disk_filling_up_stops_cleanly_and_keeps_what_was_written(tmp_path, gnss_demo):
    """Writes fail with ENOSPC from 40 s on: one message naming the file, the file closed
    properly with the room kept in reserve, everything written before it kept (what was still
    in the recorder, held for the clock or queued, is lost with what came after)."""
    out = tmp_path / "full.mcap"
    log, lines = logger("full")
    res = replay(excerpt(gnss_demo, 60.0), out, speed=SPEED,
                 faults=parse_faults("diskfull:host@40"), log=log)  # fmt: skip
    (err,) = res.recorder.errors
    assert err.startswith(f"{out}: the disk is full (No space left on device): recording stopped")
    assert "the file is closed and holds everything received until then" in err
    assert len(lines.having("ERROR", "the disk is full")) == 1
    assert not any("Traceback" in ln for ln in lines.lines)
    report = check_flight(out)
    assert report.ok and not report.truncated, report.violations
    assert not (tmp_path / ".full.mcap.reserve").exists()
    flight = read_flight(out)
    assert "uncertainty" in flight.metadata["datas.time"]["clock"]  # closed properly
    # what was written before is kept: nothing missing that arrived before the disk filled
    for d in (*res.devices, *res.tension):
        assert d.missing_outside_outages == 0 and d.extra == 0, d
    (full,) = [o for o in res.outages if o.kind == "diskfull"]
    kept = []
    for d in gnss_demo.devices:
        if d.type != "novatel":
            continue
        (e,) = [e for e in res.effects if e.outage is full and e.device == d.name]
        assert e.resume_s is None  # recording does not resume: it stopped
        got = flight.topics[f"/gnss/{d.name}/position"]
        t_last = (got.index.asi8[-1] - GPS_EPOCH_POSIX_NS - gnss_demo.arrival_origin_gpst_ns) / 1e9
        kept.append(t_last - 40.0)
    print(
        f"disk full at 40 s: positions kept up to {min(kept):+.2f} s of it; "
        f"{flight.topics['/gnss/rover/position'].shape[0]} rover positions in the file"
    )
    assert min(kept) > -3.0  # only what was still in the recorder (held, queued) is lost


def gnss_frames(n: int) -> list[bytes]:
    return [
        encode_bestpos(1295, 399613.0 + 0.1 * k, 45.4, -73.9, 40.0, 1.1, 0.9, 2.2, num_sats=8)
        for k in range(n)
    ]


def test_a_full_disk_without_reserve_leaves_a_readable_file(tmp_path):
    """No room in reserve (reserve_mb = 0): the write that fails is undone, the file ends at
    its last whole record: read_flight reads it, datas recover completes it."""
    t = ScriptedTransport(gnss_frames(3000), interval=0.0005)
    cfg = parse_config(
        {
            "flight": {"name": "full"},
            "site": {"base_lat_deg": 45.4, "base_lon_deg": -73.9, "base_height_m": 30.0},
            "output": {
                "path": str(tmp_path / "full.mcap"),
                "reserve_mb": 0,
                "flush_interval_s": 0.05,
                "chunk_size": 4096,
            },  # fmt: skip
            "clock": {"reference_path": "rover"},
            "devices": {"rover": {"type": "novatel", "url": "loop://", "watchdog_s": 60.0}},
        }
    )
    disk = EmulatedDisk(capacity=20_000)
    log, lines = logger("noreserve")
    rec = Recorder(cfg, opener=lambda url, baud: t, disk=disk, log=log)
    rec.start()
    deadline = time.monotonic() + 20
    while rec.failed is None and time.monotonic() < deadline:
        time.sleep(0.02)
    result = rec.stop()
    (err,) = result.errors
    assert "the disk is full (No space left on device): recording stopped" in err
    assert f"datas recover {rec.path}" in err and disk.refused >= 1
    assert len(lines.having("ERROR", "the disk is full")) == 1
    assert rec.path.stat().st_size <= 20_000
    f = read_flight(rec.path)
    assert f.truncated and len(f.topics["/gnss/rover/position"]) > 20
    fixed = tmp_path / "fixed.mcap"
    r = recover_flight(rec.path, fixed)
    assert r.messages > 0 and check_flight(fixed).ok
    assert len(read_flight(fixed).topics["/gnss/rover/position"]) == len(
        f.topics["/gnss/rover/position"]
    )
    print(f"disk full without reserve: {len(f.topics['/gnss/rover/position'])} positions kept")


def test_output_file_undoes_a_partial_write(tmp_path):
    disk = EmulatedDisk(capacity=100)
    out = OutputFile(tmp_path / "x.mcap", reserve_bytes=40, disk=disk)  # 60 bytes of room
    assert out.write(b"a" * 50) == 50
    assert out.write(b"b" * 30) == 30 and out.full is not None  # the reserve took it
    assert out.full.errno == errno.ENOSPC and not out.reserved
    with pytest.raises(OSError) as e:
        out.write(b"c" * 100)  # 20 bytes would fit: none is kept
    assert e.value.errno == errno.ENOSPC
    out.close()
    assert (tmp_path / "x.mcap").read_bytes() == b"a" * 50 + b"b" * 30


def test_datas_replay_says_the_disk_is_full_in_one_line(tmp_path):
    out = tmp_path / "cli.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "datas.recorder", "replay", str(GNSS_DEMO), "--speed", "25",
         "--faults", "diskfull:host@20", "-o", str(out), "--no-status"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith(f"datas: error: {out}: the disk is full (No space left on device)")
    assert "Traceback" not in r.stderr
    assert check_flight(out).ok

"""The load cell over TCP and the anemometers on the DAQ, through the real reader threads.

Real sockets (the SeriaLan served by :class:`~datas.drivers.fake.TcpDevice` on 127.0.0.1), the
real reader threads and the DAQ backend interface (the fake DAQ, or a replayed capture), and
at the end the whole recorder on an excerpt of the bundled fixture with faults on the load
cell's link and on the DAQ.
"""

from __future__ import annotations

import math
import os
import queue
import time

import numpy as np
import pytest

from datas.clock import ClockConfig, GpstClock, HostWallClock
from datas.drivers.daq import FakeDaq, VoltageCapture, save_capture
from datas.drivers.fake import DaqReplayDevice, Fault, TcpDevice, parse_faults
from datas.drivers.sy016 import LBF_N, Sy016Config, encode_sy016_lines
from datas.drivers.young05103 import Young05103Config, assemble_block, encode_05103
from datas.fixtures_format import FixtureDaq, FixtureDevice, excerpt
from datas.recorder.config import parse_config
from datas.recorder.daq_reader import DaqReader
from datas.recorder.devices import Sy016Adapter
from datas.recorder.items import Item, Outbox
from datas.recorder.replay import replay
from datas.recorder.timesource import TimeSource
from tests.recorder.conftest import GNSS_DEMO, paced
from tests.recorder.test_reader import LOG, run_reader

pytestmark = pytest.mark.skipif(os.name != "posix", reason="sockets and select")

BYTE_NS = 10 * 10**9 / 115200


def site_doc(**devices) -> dict:
    return {
        "flight": {"name": "t"},
        "site": {"base_lat_deg": 45.0, "base_lon_deg": -73.0, "base_height_m": 30.0},
        "devices": {"base": {"type": "novatel", "url": "/dev/ttyS0"}, **devices},
    }


# --------------------------------------------------------------------------- the load cell


class TestSy016Adapter:
    def test_readings_flags_and_bad_lines(self):
        a = Sy016Adapter(Sy016Config(capacity_n=75 * LBF_N))
        lines = encode_sy016_lines([160.0, 350.0, 520.0, -12.0])
        out = a.feed(b"".join(lines[:2]) + b"SY016 V1.04\r\n" + b"".join(lines[2:]) + b"+00")
        p = [r.payload for r in out]
        assert [round(x["tension_n"], 1) for x in p] == [160.0, 350.0, 520.0, -12.0]
        assert [x["overload"] for x in p] == [False, True, True, False]  # flagged, not clipped
        assert [x.get("beyond_safe_overload", False) for x in p] == [False, False, True, False]
        assert [x["raw"] for x in p] == [ln.decode().strip() for ln in lines]
        assert a.messages == 4 and a.bad_frames == 1 and a.overloads == 2
        assert a.flush() == [] and a.bad_frames == 2  # "+00": a line cut by the lost link

    def test_a_connection_that_begins_mid_line(self):
        a = Sy016Adapter()
        assert a.feed(b"6.85 lbf\r\n") == []  # held until the next line tells
        out = a.feed(b"+0037.10 lbf\r\n+0037.50 lbf\r\n")
        assert [r.payload["raw"] for r in out] == ["+0037.10 lbf", "+0037.50 lbf"]
        assert (a.messages, a.bad_frames) == (2, 1)
        b = Sy016Adapter()  # a whole first line is kept
        assert [r.payload["raw"] for r in b.feed(b"+0036.85 lbf\r\n+0037.10 lbf\r\n")] == [
            "+0036.85 lbf",
            "+0037.10 lbf",
        ]
        c = Sy016Adapter()  # a single line before the link is lost is kept
        assert c.feed(b"+0036.85 lbf\r\n") == [] and len(c.flush()) == 1


def cell_config(url: str, **kw):
    doc = site_doc(cell={"type": "sy016", "url": url, "reconnect_min_s": 0.05,
                         "reconnect_max_s": 0.2, **kw})  # fmt: skip
    return parse_config(doc).device("cell")


class TestLoadCellOverTcp:
    def test_bursts_are_read_whole_and_back_dated_line_by_line(self):
        """A SeriaLan releasing 5 lines at once (a WLAN stall): every line is a reading; each is
        stamped with its own first byte's arrival, the serial time of the bytes after it in
        the burst taken off; the garbage line is counted, and on /raw like every byte."""
        tension = 150.0 + 10.0 * np.sin(np.arange(40) / 3.0)
        tension[17] = 400.0  # over the MLP75's 75 lbf
        lines = encode_sy016_lines(tension)
        lines.insert(23, b"+00#1.00 lbf\r\n")
        bursts = [b"".join(lines[i : i + 5]) for i in range(0, len(lines), 5)]
        dev = FixtureDevice("cell", "tcp", b"".join(bursts), np.arange(len(bursts)) * 100_000_000,
                            [len(b) for b in bursts])  # fmt: skip
        fake = TcpDevice(dev)
        fake.start()
        try:
            began = []

            def until(r):
                if fake.ready.is_set() and not began:
                    fake.begin(time.monotonic())
                    began.append(1)
                return fake.done.is_set() and r.snapshot().messages >= 40

            cfg = cell_config(fake.url, watchdog_s=5.0)
            r, items, _ = run_reader(cfg, None, until=until)
        finally:
            fake.stop()
        s = r.snapshot()
        assert s.messages == 40 and s.bad_frames == 1 and s.reconnects == 0
        got = [i for i in items if i.topic == "/loadcell/tension"]
        raw = [i for i in items if i.topic == "/raw/cell"]
        assert b"".join(__import__("base64").b64decode(i.payload["data_b64"]) for i in raw) == (
            dev.data
        )
        np.testing.assert_allclose([i.payload["tension_n"] for i in got], tension, atol=0.023)
        assert [i.payload["overload"] for i in got] == [k == 17 for k in range(40)]
        assert all(i.schema == "datas.Tension" and i.stamper == "device:cell" for i in got)
        # lines of one read: 14 bytes apart on the serial line, whatever the burst
        for a, b in zip(got, got[1:], strict=False):
            if a.publish_ns == b.publish_ns:  # same read
                gap = b.time_ns - a.time_ns
                assert gap == pytest.approx(14 * BYTE_NS, abs=2) or gap == pytest.approx(
                    28 * BYTE_NS, abs=2
                )  # (after the garbage line)
        by_read: dict[int, list[Item]] = {}
        for i in got:
            by_read.setdefault(i.publish_ns, []).append(i)
        assert max(len(v) for v in by_read.values()) >= 4  # the bursts came through as such

    def test_silent_half_open_link_and_dropped_link(self):
        """The watchdog closes a silent link and the reader reconnects; a dropped link is
        reopened at once. Only the lines sent while the link was down are missing."""
        lines = encode_sy016_lines(150.0 + np.arange(60) * 0.1)
        dev = FixtureDevice("cell", "tcp", b"".join(lines), np.arange(60) * 50_000_000,
                            [len(x) for x in lines])  # fmt: skip
        fake = TcpDevice(dev, faults=[Fault("silence", "cell", 0.6), Fault("drop", "cell", 1.9)])
        fake.start()
        try:
            began = []

            def until(r):
                if fake.ready.is_set() and not began:
                    fake.begin(time.monotonic())
                    began.append(1)
                return fake.done.is_set() and r.snapshot().reconnects >= 2

            r, items, _ = run_reader(cell_config(fake.url, watchdog_s=0.3), None, until=until,
                                     timeout=10)  # fmt: skip
        finally:
            fake.stop()
        s = r.snapshot()
        silence, drop = fake.outages
        assert (silence.kind, drop.kind) == ("silence", "drop")
        assert 0.3 < silence.resume_s < 3.0 and drop.resume_s < 1.0
        assert s.reconnects == 2
        got = {round(i.payload["tension_n"] / LBF_N, 2) for i in items
               if i.topic == "/loadcell/tension"}  # fmt: skip
        lost = {k for k in range(60)
                if any(o.hits(14 * k, 14 * (k + 1)) for o in fake.outages)}  # fmt: skip
        sent = {round((150.0 + k * 0.1) / LBF_N, 2): k for k in range(60)}
        assert {sent[v] for v in got} == set(range(60)) - lost
        assert 0 < len(lost) < 30


# --------------------------------------------------------------------------- the DAQ


def tower_capture(seconds: float, rate: float = 300.0, pps: bool = False, seed: int = 0):
    """Three 05103s at 5, 6, 7 m/s from 80, 90, 100 deg (and a PPS row at each whole s)."""
    n = round(seconds * rate)
    rng = np.random.default_rng(seed)
    cfgs = [Young05103Config(height_m=h, speed_channel=2 * k, direction_channel=2 * k + 1)
            for k, h in enumerate((3.0, 5.0, 10.0))]  # fmt: skip
    sigs = [encode_05103(np.full(n, 5.0 + k), np.full(n, 80.0 + 10 * k), rate, c,
                         phase0_cycles=rng.uniform()) for k, c in enumerate(cfgs)]  # fmt: skip
    volts = assemble_block(sigs, cfgs)
    names = ["ws_3m", "wd_3m", "ws_5m", "wd_5m", "ws_10m", "wd_10m"]
    if pps:
        t = np.arange(n) / rate
        volts = np.vstack([volts, np.where((t % 1.0) < 0.1, 5.0, 0.0)])
        names.append("pps")
    return VoltageCapture(rate, tuple(names), volts)


def run_daq(cfg, factory, *, until, clock=None, scale=1.0, timeout=10.0):
    q: queue.Queue[Item] = queue.Queue()
    ts = TimeSource(scale)
    r = DaqReader(
        cfg,
        Outbox(q, cfg.name, 100_000, LOG),
        clock or GpstClock(ClockConfig()),
        HostWallClock(wall_ns=ts.wall_ns, monotonic_ns=ts.monotonic_ns),
        time_source=ts,
        log=LOG,
        factory=factory,
    )
    r.start()
    deadline = time.monotonic() + timeout
    try:
        while not until(r) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        r.request_stop()
        assert r.join(5)
    items = []
    while not q.empty():
        items.append(q.get())
    return r, items


def tower_config(**kw):
    return parse_config(site_doc(tower={"type": "daq", "reconnect_min_s": 0.1,
                                        "reconnect_max_s": 0.4, **kw})).device("tower")  # fmt: skip


class TestDaqReader:
    def test_sample_times_follow_the_daqs_own_crystal(self):
        """A DAQ whose crystal runs 400 ppm fast: its samples' host times come from the block
        arrivals' lower envelope, drift included (1.2 ms over 3 s if it were ignored)."""
        pace = 1.0004
        cap = tower_capture(3.0)
        daqs: list[FakeDaq] = []

        def factory(cfg):
            daqs.append(FakeDaq(cap, pace=pace))
            return daqs[-1]

        cfg = tower_config(backend="fake")
        r, items = run_daq(cfg, factory, until=lambda r: "end of capture" in r.snapshot().text)
        blocks = [i for i in items if i.topic == "/daq/tower/voltages"]
        assert len(blocks) == 30 and blocks[0].payload["first_index"] == 0
        t0 = daqs[0]._t0  # the fake's scan start, host (= real) ns
        # a block's newest sample arrives with it; sample k is taken at t0 + (k + 1) / rate'
        want = [t0 + (b.payload["first_index"] + 1) / (300.0 * pace) * 1e9 for b in blocks]
        err = np.array([b.time_ns for b in blocks]) - np.array(want)
        assert np.abs(err[20:]).max() < 50_000  # 0.05 ms, once the drift is seen
        speeds = [i for i in items if i.topic == "/wind/5m/speed"]
        assert speeds and all(abs(i.payload["speed_mps"] - 6.0) < 0.01 for i in speeds)
        dirs = [i for i in items if i.topic == "/wind/10m/direction"]
        assert all(abs(i.payload["direction_deg"] - 100.0) < 0.01 for i in dirs)
        mid = [i.payload["scan_index"] for i in speeds]
        assert np.diff(mid) == pytest.approx(60.0) and speeds[0].payload["interval_s"] == 0.2
        s = r.snapshot()
        assert s.connected is False and s.reconnects == 0 and s.bytes > 0 and "5 m" in s.last_value

    def test_the_pps_stamps_the_samples_in_gpst(self):
        """With a receiver's PPS on a spare input, once two pulses are seen, samples are
        stamped with the GPST of the pulses' seconds directly (no host clock on the way)."""
        cap = tower_capture(3.0, pps=True)  # a pulse at every whole second of the scan
        clock = GpstClock(ClockConfig(min_span_s=1.0))
        g0 = 1_400_000_000 * 10**9

        class Daq(FakeDaq):
            def _start(self) -> None:
                super()._start()
                # the receiver's logs: GPST g0 + s at host t0 + s (+ 20 ms), around the scan
                for k in range(-40, 60):
                    clock.observe(g0 + k * 10**8, self._t0 + k * 10**8 + 20_000_000)

        anems = [{"height_m": h, "speed_channel": 2 * k, "direction_channel": 2 * k + 1}
                 for k, h in enumerate((3.0, 5.0, 10.0))]  # fmt: skip
        cfg = tower_config(backend="fake", anemometers=anems, pps_channel=6)
        r, items = run_daq(
            cfg,
            lambda c: Daq(cap, pace=1.0),
            clock=clock,
            until=lambda r: "end of capture" in r.snapshot().text,
        )
        assert r.pps_stamped > 0
        blocks = [i for i in items if i.topic == "/daq/tower/voltages"]
        assert blocks[0].stamper == "device:tower"  # before two pulses: the host clock
        gpst = [b for b in blocks if b.stamper is None]
        assert len(gpst) >= 10 and all(b.payload["channels"][-1] == "pps" for b in gpst)
        for b in gpst:  # sample k at g0 + k / rate, to the edge's interpolation (a sample)
            want = g0 + round(b.payload["first_index"] / 300.0 * 1e9)
            assert abs(b.time_ns - want) < 3_400_000
        late = [i for i in items if i.topic == "/wind/3m/speed" and i.stamper is None]
        assert late and all(abs(i.payload["speed_mps"] - 5.0) < 0.01 for i in late)

    def test_unplugged_and_silent_daq_resume(self):
        """A DAQ unplugged for 2 s (a USB error, then not found) and a scan that stalls: the
        reader reopens it with back-off; each new scan restarts its indices and its decoders;
        only the samples of the outages are missing."""
        cap = tower_capture(12.0)
        q = FixtureDaq("tower", cap, start_s=0.0)
        speed = 10.0
        dev = DaqReplayDevice(
            q, speed=speed, faults=parse_faults("unplug:tower@3+2,silence:tower@8")
        )
        cfg = tower_config(backend="fake", watchdog_s=1.0)
        began = []

        def until(r):
            if dev.ready.is_set() and not began:
                dev.begin(time.monotonic())
                began.append(1)
            dev.poll()
            return began and dev.fixture_time() > 12.5

        r, items = run_daq(cfg, dev.backend, until=until, scale=speed)
        s = r.snapshot()
        unplug, silence = dev.outages
        assert (unplug.kind, silence.kind) == ("unplug", "silence")
        assert 2.0 <= unplug.resume_s < 5.0 and 1.0 < silence.resume_s < 5.0
        assert s.reconnects == 2 and dev.scans == 3 and len(dev.scan_starts) == 3
        lost = [(a, b) for o in dev.outages for a, b in o.lost]
        speeds = [i for i in items if i.topic == "/wind/3m/speed"]
        assert all(abs(i.payload["speed_mps"] - 5.0) < 0.01 for i in speeds)
        # each scan's readings: the scan's start column + its index; none inside an outage
        starts = np.array(dev.scan_starts)
        idx = np.array([i.payload["scan_index"] for i in speeds])
        scan = np.cumsum(np.concatenate([[0], np.diff(idx) < 0]))
        cols = starts[scan] + idx
        assert not any(a - 30 < c < b + 30 for c in cols for a, b in lost)
        covered = 60 * len(speeds)
        total = cap.n - sum(b - a for a, b in lost)
        assert covered > total - 60 * 8  # at most ~4 readings per scan edge

    def test_the_end_of_a_capture_is_not_a_fault(self, tmp_path):
        """``backend = "fake"`` plays a capture file; at its end the reader stops quietly."""
        path = save_capture(tmp_path / "tower.npz", tower_capture(1.0))
        doc = site_doc(tower={"type": "daq", "backend": "fake", "capture": str(path),
                              "pace": 20.0})  # fmt: skip
        cfg = parse_config(doc).device("tower")
        r, items = run_daq(cfg, None, until=lambda r: "end of capture" in r.snapshot().text)
        s = r.snapshot()
        assert "end of capture" in s.text and s.error is None and s.reconnects == 0
        assert sum(i.topic == "/daq/tower/voltages" for i in items) == 10
        assert sum(i.topic == "/wind/3m/speed" for i in items) >= 3


# --------------------------------------------------------------------------- the recorder


def test_loadcell_and_daq_faults_lose_only_the_outages_and_resume_within_5_s(tmp_path, gnss_demo):
    """The bundled fixture's first 50 s through the real recorder at 5x: the load cell's
    SeriaLan link goes silent (half-open) then drops; the DAQ is unplugged for 2 s, then its
    scan stalls. Every other reading is recorded, stamped in GPST, each outage resumes within
    5 s, and the readings lost are those inside the outages."""
    fx = excerpt(gnss_demo, 50.0)
    faults = parse_faults("silence:loadcell@22,unplug:tower@28+2,drop:loadcell@35,"
                          "silence:tower@40")  # fmt: skip
    res = replay(fx, tmp_path / "faults.mcap", speed=paced(5.0), faults=faults)
    assert res.ok and res.check_ok, (res.violations, res.tension, res.wind)
    kinds = {(o.device, o.kind): o for o in res.outages}
    assert set(kinds) == {("loadcell", "silence"), ("loadcell", "drop"), ("tower", "unplug"),
                          ("tower", "silence")}  # fmt: skip
    for o in res.outages:
        assert o.resume_s is not None and o.resume_s < 5.0, o
        print(f"{o.device} {o.kind} at {o.start_s:.1f} s: resumed after {o.resume_s:.2f} s")
    (cell,) = res.tension
    assert cell.missing_outside_outages == 0 and cell.extra == 0 and cell.reconnects == 2
    assert cell.missing == cell.affected
    # the lines lost: 5 Hz over the outages (the watchdog's 2.5 s, the reopening)
    down = kinds[("loadcell", "silence")].resume_s + kinds[("loadcell", "drop")].resume_s
    assert abs(cell.missing - 5 * down) <= 4, (cell.missing, down)
    assert cell.value_error_n < 0.023 and cell.stamp_error_ms[0] < 40
    for w in res.wind:
        assert w.speed_gap_outside_s == 0 and w.direction_gap_outside_s == 0, w
        gap = kinds[("tower", "unplug")].resume_s + kinds[("tower", "silence")].resume_s
        assert w.speed_gap_s < gap + 4 * 0.2 and w.direction_gap_s < gap + 4 * 2.0, w
        assert w.speed_error_mps < 0.1 and w.direction_error_deg < 2.0
        assert w.stamp_error_ms[0] < 10
    print(f"load cell: {cell.missing} lines lost; wind: {res.wind[0].speeds_lost} speeds, "
          f"{res.wind[0].directions_lost} directions lost")  # fmt: skip


def test_the_bundled_fixture_has_every_device():
    assert (GNSS_DEMO / "tower.i16").is_file() and (GNSS_DEMO / "loadcell.bin").is_file()
    assert math.isclose(os.path.getsize(GNSS_DEMO / "tower.i16"), 2 * 6 * 42301)

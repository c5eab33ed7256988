"""Reader threads: stamping from chunk arrivals, the start-up handshake, the watchdog."""

from __future__ import annotations

import logging
import queue
import time

import numpy as np
import pytest

from datas.clock import ClockConfig, GpstClock, HostWallClock, first_byte_ns
from datas.drivers.fake import Fault, PtyDevice, ScriptedTransport, TcpDevice
from datas.drivers.novatel_encode import encode_bestpos
from datas.fixtures_format import FixtureDevice
from datas.gpstime import week_tow_to_gpst_ns
from datas.recorder.config import DeviceConfig
from datas.recorder.items import HOST, Item, Outbox
from datas.recorder.reader import DeviceReader
from datas.recorder.timesource import TimeSource

LOG = logging.getLogger("datas.recorder.test")


def bestpos(k: int) -> bytes:
    return encode_bestpos(1295, 399613.0 + 0.1 * k, 45.4, -73.9, 40.0 + k, 1.1, 0.9, 2.2,
                          num_sats=8)  # fmt: skip


def device(**kw) -> DeviceConfig:
    base = dict(
        name="base",
        type="novatel",
        url="fake://",
        topic="/gnss/base/position",
        clock_path="base",
        discipline=True,
        reconnect_min_s=0.05,
        reconnect_max_s=0.2,
        watchdog_s=5.0,
    )
    base.update(kw)
    return DeviceConfig(**base)


class RecordingClock(GpstClock):
    """A GpstClock that also keeps what it was fed."""

    def __init__(self) -> None:
        super().__init__(ClockConfig())
        self.fed: list[tuple[int, int, str | None]] = []

    def observe(self, gpst_ns, arrival_ns, nbytes=0, baud=None, *, path=None):
        self.fed.append((gpst_ns, first_byte_ns(arrival_ns, nbytes, baud), path))
        return super().observe(gpst_ns, arrival_ns, nbytes, baud, path=path)


def run_reader(cfg, opener, *, until, timeout=5.0, clock=None):
    q: queue.Queue[Item] = queue.Queue()
    clock = clock or RecordingClock()
    ts = TimeSource()
    r = DeviceReader(
        cfg,
        Outbox(q, cfg.name, 10_000, LOG),
        clock,
        HostWallClock(wall_ns=ts.wall_ns, monotonic_ns=ts.monotonic_ns),
        reference_path="base",
        time_source=ts,
        log=LOG,
        opener=opener,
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
    return r, items, clock


class TestStamping:
    def test_first_byte_time_from_the_chunk_holding_it(self):
        f = [bestpos(k) for k in range(3)]
        chunks = [f[0][:50], f[0][50:] + f[1][:10], f[1][10:] + f[2]]
        t = ScriptedTransport(chunks, interval=0.02)
        r, items, clock = run_reader(
            device(), lambda url, baud: t, until=lambda r: r.snapshot().messages >= 3
        )
        raw = [i for i in items if i.topic == "/raw/base"]
        gnss = [i for i in items if i.topic == "/gnss/base/position"]
        assert [i.stamper for i in raw] == [HOST] * 3 and b"".join(
            __import__("base64").b64decode(i.payload["data_b64"]) for i in raw
        ) == b"".join(chunks)
        h = [i.time_ns for i in raw]
        assert h == sorted(h)
        # frame k starts in chunk k; bytes from its start to the end of that chunk: 50, 10, 104
        expect_host = [first_byte_ns(h[0], 50, 115200), first_byte_ns(h[1], 10, 115200),
                       first_byte_ns(h[2], 104, 115200)]  # fmt: skip
        assert [x[1] for x in clock.fed] == expect_host
        assert [x[2] for x in clock.fed] == [None] * 3  # the reference path
        # GNSS readings: the receiver's GPST; publish time = the first byte's chunk arrival
        assert [i.time_ns for i in gnss] == [
            week_tow_to_gpst_ns(1295, 399613.0 + 0.1 * k) for k in range(3)
        ]
        assert [i.publish_ns for i in gnss] == [raw[k].publish_ns for k in range(3)]
        assert all(i.stamper is None for i in gnss)
        assert gnss[2].payload["height_m"] == pytest.approx(42.0)

    def test_other_paths_are_fed_by_name(self):
        t = ScriptedTransport([bestpos(0)])
        cfg = device(name="rover", clock_path="rover", topic="/gnss/rover/position")
        _, _, clock = run_reader(
            cfg, lambda url, baud: t, until=lambda r: r.snapshot().messages >= 1
        )
        assert [x[2] for x in clock.fed] == ["rover"]


class TestHandshake:
    def test_scripted_replies(self):
        replies = {b"A": b"<OK\r\n[COM1]", b"B": b"<ERROR:Invalid Message. Field = BB\r\n[COM1]"}
        t = ScriptedTransport([bestpos(k) for k in range(20)], replies=replies, interval=0.02)
        cfg = device(commands=("A", "B", "C", "D"), reply_timeout_s=0.15)
        r, items, _ = run_reader(
            cfg, lambda url, baud: t, until=lambda r: "start-up" in r.snapshot().text
        )
        s = r.snapshot()
        assert t.written == [b"A\r\n", b"B\r\n", b"C\r\n", b"D\r\n"]
        assert s.text.startswith("1/4 start-up commands OK: 'B' -> ERROR:Invalid Message")
        assert "'C': no reply" in s.text and "'D': no reply" in s.text
        assert s.command_failures == 3
        assert s.messages > 0  # recording went on

    def test_pty_handshake(self, tmp_path):
        """The recorder opens a pty slave with pyserial, sends its start-up commands, checks
        each reply, and records all the while."""
        frames = [bestpos(k) for k in range(30)]
        dev = FixtureDevice(
            "base",
            "serial",
            b"".join(frames),
            np.arange(30) * 20_000_000,
            [len(f) for f in frames],
            commands=("UNLOGALL COM1", "LOG COM1 BESTPOSB ONTIME 1", "LOG COM1 NOSUCHB ONTIME 1"),
            responses=(
                ("LOG COM1 NOSUCHB ONTIME 1", "<ERROR:Invalid Message. Field = NOSUCHB\r\n[COM1]"),
            ),
        )
        fake = PtyDevice(dev, tmp_path / "base.tty")
        fake.start()
        try:
            cfg = device(url=str(tmp_path / "base.tty"), commands=dev.commands)
            began = []

            def until(r):
                if fake.ready.is_set() and not began:
                    fake.begin(time.monotonic())
                    began.append(1)
                return fake.done.is_set() and r.snapshot().messages >= 30

            r, items, _ = run_reader(cfg, None, until=until)
        finally:
            fake.stop()
        s = r.snapshot()
        assert fake.commands == list(dev.commands)
        assert s.text == (
            "2/3 start-up commands OK: 'LOG COM1 NOSUCHB ONTIME 1' -> "
            "ERROR:Invalid Message. Field = NOSUCHB"
        )
        assert s.command_failures == 1 and s.connected is False and s.bad_frames == 0
        assert s.messages == 30
        assert sum(i.topic == "/gnss/base/position" for i in items) == 30


class TestWatchdog:
    def test_a_silent_tcp_link_is_reopened(self):
        """A half-open WLAN link: the connection stays open but nothing comes. The watchdog
        closes it after watchdog_s and the reader reconnects; the gap is counted."""
        n = 40
        frames = [bestpos(k) for k in range(n)]
        dev = FixtureDevice("rover", "tcp", b"".join(frames), np.arange(n) * 50_000_000,
                            [len(f) for f in frames])  # fmt: skip
        fake = TcpDevice(dev, faults=[Fault("silence", "rover", 0.5)])
        fake.start()
        cfg = device(name="rover", url=fake.url, clock_path="rover", topic="/gnss/rover/position",
                     nominal_period_s=0.05, watchdog_s=0.3, reconnect_min_s=0.05)  # fmt: skip
        try:
            began = []

            def until(r):
                if fake.ready.is_set() and not began:
                    fake.begin(time.monotonic())
                    began.append(1)
                return fake.done.is_set() and r.snapshot().reconnects >= 1

            r, items, _ = run_reader(cfg, None, until=until, timeout=10)
        finally:
            fake.stop()
        s = r.snapshot()
        (o,) = fake.outages
        assert o.kind == "silence" and o.end_s is not None
        # silence -> watchdog (0.3 s) -> close (pyserial waits 0.3 s) -> back-off 0.05 s
        assert 0.3 < o.resume_s < 3.0
        assert s.reconnects == 1 and 0.3 < s.last_gap_s < 3.0
        got = {round(i.payload["tow_s"], 1) for i in items if i.topic.startswith("/gnss")}
        lost = {round(399613.0 + 0.1 * k, 1) for k in range(n)
                if o.hits(k * len(frames[0]), (k + 1) * len(frames[0]))}  # fmt: skip
        assert got == {round(399613.0 + 0.1 * k, 1) for k in range(n)} - lost
        assert 0 < len(lost) < n

    def test_a_stall_of_this_host_is_not_a_silent_link(self):
        """The reader was not run for 0.6 s (a loaded laptop, a suspended process) while the
        link kept sending: its read returns nothing, late, and the bytes that queued come on
        the next. That is not a silent link: no reconnect, nothing lost. A link silent for
        as long afterwards is still closed."""

        class StallOnce(ScriptedTransport):
            def __init__(self, chunks):
                super().__init__(chunks, timeout=0.01)
                self.reads = 0

            def read(self, size: int = 4096) -> bytes:
                self.reads += 1
                if self.reads == 3:
                    time.sleep(0.6)  # the host stalls inside the read: it returns nothing
                    return b""
                return super().read(size)

        frames = [bestpos(k) for k in range(6)]
        opened = []

        def opener(url, baud):
            opened.append(StallOnce(frames if not opened else []))
            return opened[-1]

        cfg = device(watchdog_s=0.3)
        r, items, _ = run_reader(
            cfg, opener, until=lambda r: r.snapshot().reconnects >= 1, timeout=5
        )
        got = [i for i in items if i.topic == "/gnss/base/position"]
        assert len(got) == 6  # the stall did not end the session before the last frames
        assert opened[0].reads > 6  # the session read on past the stall, then went silent
        assert r.snapshot().reconnects == 1  # ... and the watchdog closed it then

"""Transports (pyserial URLs), parser adapters and the fake devices."""

from __future__ import annotations

import os
import socket
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datas.drivers.fake import Fault, PtyDevice, ScriptedTransport, TcpDevice, parse_faults
from datas.drivers.novatel_encode import encode_bestpos
from datas.drivers.transport import (
    LinkLostError,
    SerialTransport,
    Transport,
    open_transport,
    url_kind,
)
from datas.errors import ConfigError, DeviceError
from datas.fixtures_format import FixtureDevice, load_fixture, save_fixture
from datas.recorder.devices import GnssFix, LineAdapter, LineParser, NovatelAdapter, Reply
from tests.recorder.conftest import GNSS_DEMO

pytestmark = pytest.mark.skipif(os.name != "posix", reason="ptys and select on sockets")


class TestTransport:
    def test_loop_url(self):
        t = open_transport("loop://", timeout=0.01)
        assert isinstance(t, Transport)
        assert t.write(b"LOG COM1 BESTPOSB ONTIME 0.1\r\n") == 30
        assert t.read() == b"LOG COM1 BESTPOSB ONTIME 0.1\r\n"
        assert t.read() == b""
        t.close()
        t.close()
        with pytest.raises(LinkLostError):
            t.read()

    def test_socket_read_returns_what_is_there_at_once(self):
        with socket.create_server(("127.0.0.1", 0)) as srv:
            t = open_transport(f"socket://127.0.0.1:{srv.getsockname()[1]}", timeout=1.0)
            c, _ = srv.accept()
            with c:
                c.sendall(b"x" * 10)
                t0 = time.monotonic()
                assert t.read(4096) == b"x" * 10  # not after the 1 s timeout
                assert time.monotonic() - t0 < 0.5
                c.shutdown(socket.SHUT_WR)
                with pytest.raises(LinkLostError, match="disconnected"):
                    t.read()
            t.close()

    def test_socket_keeps_what_arrives_while_it_opens(self, monkeypatch):
        """pyserial empties the input once connected; a SeriaLan streaming from the first
        moment would lose its first bytes (here the opening is slowed to make it certain)."""
        import threading

        from serial.urlhandler import protocol_socket

        slow = protocol_socket.Serial._reconfigure_port

        def reconfigure(self, *a, **kw):
            time.sleep(0.2)  # the server's bytes arrive meanwhile
            return slow(self, *a, **kw)

        monkeypatch.setattr(protocol_socket.Serial, "_reconfigure_port", reconfigure)
        with socket.create_server(("127.0.0.1", 0)) as srv:

            def serve():
                c, _ = srv.accept()
                with c:
                    c.sendall(b"+0036.85 lbf\r\n")
                    time.sleep(0.5)

            th = threading.Thread(target=serve)
            th.start()
            t = open_transport(f"socket://127.0.0.1:{srv.getsockname()[1]}", timeout=1.0)
            try:
                assert t.read(4096) == b"+0036.85 lbf\r\n"
            finally:
                t.close()
                th.join()

    def test_pty_slave_as_a_serial_port(self, tmp_path):
        m, s = os.openpty()
        name = os.ttyname(s)
        os.close(s)
        try:
            t = open_transport(name, baud=115200)
            os.write(m, b"\xaa\x44\x12")
            deadline = time.monotonic() + 2
            got = b""
            while len(got) < 3 and time.monotonic() < deadline:
                got += t.read()
            assert got == b"\xaa\x44\x12"
        finally:
            os.close(m)
        with pytest.raises(LinkLostError):
            for _ in range(50):
                t.read()
        t.close()

    def test_open_errors_name_the_url(self, tmp_path):
        with pytest.raises(DeviceError, match=r"nope\.tty: cannot open: No such file"):
            open_transport(str(tmp_path / "nope.tty"))
        with socket.create_server(("127.0.0.1", 0)) as srv:
            port = srv.getsockname()[1]
        with pytest.raises(DeviceError, match=rf"127\.0\.0\.1:{port}: cannot open"):
            open_transport(f"socket://127.0.0.1:{port}")

    def test_url_kind(self):
        assert url_kind("/dev/ttyUSB0") == "serial"
        assert url_kind("socket://10.0.0.1:10001") == "tcp"
        assert url_kind("rfc2217://10.0.0.1:2217") == "serial"
        assert url_kind("loop://") == "loop"

    def test_scripted_transport(self):
        t = ScriptedTransport([b"a", b"b"], replies={b"X": b"<OK\r\n"}, then="lost", timeout=0)
        t.write(b"X\r\n")
        assert [t.read(), t.read(), t.read()] == [b"<OK\r\n", b"a", b"b"]
        with pytest.raises(LinkLostError):
            t.read()
        assert isinstance(SerialTransport, type)


class TestAdapters:
    @settings(max_examples=40, deadline=None)
    @given(cuts=st.lists(st.integers(0, 60), max_size=8))
    def test_lines_do_not_depend_on_the_chunking(self, cuts):
        data = b"+0160.5 LB\r\n+0161.0 LB\r\n\r\nERR\n+0159.9 LB\r+1e2\r\n"
        whole = LineParser().feed(data)
        p = LineParser()
        got = []
        prev = 0
        for c in sorted(cuts) + [len(data)]:
            got += p.feed(data[prev:c])
            prev = max(prev, c)
        got += p.flush()
        assert got == whole
        assert [(x.offset, data[x.offset : x.offset + 3]) for x in whole] == [
            (0, b"+01"),
            (12, b"+01"),
            (26, b"ERR"),
            (30, b"+01"),
            (41, b"+1e"),
        ]

    def test_line_adapter_counts_lines_without_a_number(self):
        a = LineAdapter("tension_n", scale=2.0, offset=1.0, raw_field="raw", constants={"k": 1})
        out = a.feed(b"+10\r\nnonsense\r\n-2.5e0 lbf\r\n")
        assert [r.payload for r in out] == [
            {"k": 1, "tension_n": 21.0, "raw": "+10"},
            {"k": 1, "tension_n": -4.0, "raw": "-2.5e0 lbf"},
        ]
        assert (a.messages, a.bad_frames) == (2, 1)
        assert not a.checks_replies

    def test_novatel_adapter(self):
        frame = encode_bestpos(1295, 399613.1, 45.4, -73.9, 40.0, 1.1, 0.9, 2.2, num_sats=8,
                               undulation_m=-32.0)  # fmt: skip
        a = NovatelAdapter()
        out = a.feed(b"<OK\r\n[COM1]" + frame + b"<ERROR:Invalid Message. Field = FOOB\r\n")
        assert [type(x) for x in out] == [Reply, GnssFix, Reply]
        assert out[0].ok and not out[2].ok and "Invalid Message" in out[2].text
        fix = out[1]
        assert fix.offset == 11 and fix.time_valid
        assert fix.gpst_ns == (1295 * 604800 + 399613) * 10**9 + 100_000_000
        assert fix.payload["height_m"] == pytest.approx(40.0)
        corrupt = bytearray(frame)
        corrupt[50] ^= 0xFF
        out = a.feed(bytes(corrupt) + frame)  # the bad frame is known once the next one starts
        assert [type(x) for x in out] == [GnssFix] and a.bad_frames == 1
        a.feed(frame[:40])
        a.flush()
        assert a.bad_frames == 2 and a.messages == 2  # a frame cut by the end counts as bad


class TestFixtureFormat:
    def test_the_bundled_fixture(self, gnss_demo):
        fx = gnss_demo
        assert fx.name == "gnss-demo" and fx.arrival_origin_gpst_ns is not None
        base, rover, cell = fx.device("base"), fx.device("rover"), fx.device("loadcell")
        assert (base.kind, rover.kind, cell.kind) == ("serial", "tcp", "tcp")
        assert (base.type, rover.type, cell.type) == ("novatel", "novatel", "sy016")
        assert base.baud == cell.baud == 115200 and cell.recorder["clock_path"] == "rover"
        assert rover.commands[1] == "LOG COM1 BESTPOSB ONTIME 0.1"
        assert rover.reply_to("LOG COM1 BESTPOSB ONTIME 0.1") == b"<OK\r\n[COM1]"
        assert cell.data.startswith(b"SY016 ") and cell.data.count(b"\r\n") == 707
        (tower,) = fx.daqs
        assert tower.name == "tower" and tower.type == "daq" and tower.rate_hz == 300.0
        assert tower.capture.channels == ("ws_3m", "wd_3m", "ws_5m", "wd_5m", "ws_10m", "wd_10m")
        assert tower.capture.volts.shape == (6, 42301) and tower.lsb_v == 20 / 2048
        assert [a["height_m"] for a in tower.recorder["anemometers"]] == [3.0, 5.0, 10.0]
        assert 140.0 < fx.duration_s < 142.0
        assert set(fx.truth) == {"wind", "tension"} and fx.truth_path("wind").is_file()
        size = sum(p.stat().st_size for p in GNSS_DEMO.iterdir())
        assert size < 3_000_000
        assert [e.kind for e in fx.events][:3] == ["tether_length", "winch", "tether_length"]

    def test_the_fixture_is_one_simulated_flight(self, gnss_demo):
        """Positions, tension and wind come from the same simulated flight (Flight 9)."""
        import json

        truth = np.loadtxt(gnss_demo.truth_path("tension"), delimiter=",", skiprows=1)
        t, tension = truth[:, 0], truth[:, 1]
        for a, b in ((1.0, 41.0), (51.0, 91.0), (101.0, 141.0)):
            k = (t > a) & (t < b)
            assert 140.0 < tension[k].mean() < 180.0  # near the net lift (136.5 N) plus drag
        wind = np.loadtxt(gnss_demo.truth_path("wind"), delimiter=",", skiprows=1)
        speeds = wind[:, 1::2].mean(axis=0)  # 3, 5, 10 m
        assert 3.0 < speeds[0] < speeds[2] < 5.5  # sheared, U10 about 4.55 m/s
        assert abs(wind[:, 2::2].mean() - 76.95) < 10.0  # from ENE, Table 1
        # the rover's frames: the aerostat downwind of the winch (wind from 77 deg: west)
        from datas.recorder.replay import expected_positions

        pos = expected_positions(gnss_demo.device("rover"))
        lon = np.array([p.lon_deg for p in pos])
        assert (lon[-100:].mean() - gnss_demo.site.base_lon_deg) * 78_000 < -10.0
        assert json.dumps(gnss_demo.device("loadcell").recorder)

    def test_save_and_load_round_trip(self, tmp_path, gnss_demo):
        save_fixture(gnss_demo, tmp_path / "copy")
        again = load_fixture(tmp_path / "copy")
        for a, b in zip(gnss_demo.devices, again.devices, strict=True):
            assert a.data == b.data and (a.arrival_ns == b.arrival_ns).all()
            assert a.recorder == b.recorder and a.commands == b.commands
        for a, b in zip(gnss_demo.daqs, again.daqs, strict=True):
            assert (a.capture.volts == b.capture.volts).all() and a.recorder == b.recorder
            assert (a.start_s, a.lsb_v, a.clock_ppm) == (b.start_s, b.lsb_v, b.clock_ppm)
        assert again.site == gnss_demo.site and again.events == gnss_demo.events
        assert again.clock == gnss_demo.clock and again.truth == gnss_demo.truth

    def test_an_excerpt(self, gnss_demo):
        from datas.fixtures_format import excerpt

        ex = excerpt(gnss_demo, 20.0)
        for a, b in zip(gnss_demo.devices, ex.devices, strict=True):
            assert b.arrival_ns.max() <= 20e9 and a.data.startswith(b.data)
            assert len(b.data) == int(b.lengths.sum()) > 0
        (q,) = ex.daqs
        assert q.duration_s <= 20.0 < q.duration_s + 1 / 300
        assert all(e.at_s <= 20.0 for e in ex.events) and ex.truth_path("wind").is_file()
        with pytest.raises(ConfigError, match="end_s"):
            excerpt(gnss_demo, 0.0)

    def test_bad_chunks_are_named(self, tmp_path, gnss_demo):
        save_fixture(gnss_demo, tmp_path)
        (tmp_path / "base.csv").write_text("arrival_ns,length\n0,5\n")
        with pytest.raises(ConfigError, match="chunk lengths add up to 5 bytes"):
            load_fixture(tmp_path)
        (tmp_path / "base.csv").write_text("t,n\n")
        with pytest.raises(ConfigError, match="header line"):
            load_fixture(tmp_path)
        with pytest.raises(ConfigError, match="not a fixture"):
            load_fixture(tmp_path / "nothing")

    def test_the_generator_makes_the_bundled_fixture(self, tmp_path):
        import importlib.util

        spec = importlib.util.spec_from_file_location(
            "make_gnss_fixture", GNSS_DEMO.parent / "make_gnss_fixture.py"
        )
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mod.make(tmp_path)
        names = sorted(p.name for p in GNSS_DEMO.iterdir())
        assert names == sorted(p.name for p in tmp_path.iterdir())
        assert {"loadcell.bin", "tower.i16", "truth_wind.csv", "truth_tension.csv"} <= set(names)
        for name in names:  # deterministic: the simulator, the noise, the timing are seeded
            assert (tmp_path / name).read_bytes() == (GNSS_DEMO / name).read_bytes(), name


class TestFaults:
    def test_parse(self):
        f = parse_faults("drop:rover@70, unplug:base@40+2.5,corrupt:rover@95x4")
        assert [str(x) for x in f] == ["unplug:base@40+2.5", "drop:rover@70", "corrupt:rover@95x4"]
        assert f[0] == Fault("unplug", "base", 40.0, duration_s=2.5)
        for bad in ("unplug:base", "fry:base@3", "drop:rover@-1"):
            with pytest.raises(ConfigError):
                parse_faults(bad)

    def test_faults_must_suit_the_link(self, tmp_path):
        dev = FixtureDevice("x", "serial", b"ab", [0, 1], [1, 1])
        with pytest.raises(ConfigError, match="serial device can be unplugged"):
            PtyDevice(dev, tmp_path / "x.tty", faults=[Fault("drop", "x", 1.0)])
        with pytest.raises(ConfigError, match="TCP device can drop"):
            TcpDevice(dev, faults=[Fault("unplug", "x", 1.0)])

    def test_tcp_device_answers_commands_then_plays(self):
        dev = FixtureDevice(
            "r", "tcp", b"hello world", [0, 10_000_000], [5, 6], commands=("A", "B"),
            responses=(("B", "<ERROR:no\r\n"),),
        )  # fmt: skip
        fake = TcpDevice(dev, speed=2.0)
        fake.start()
        try:
            t = open_transport(fake.url, timeout=0.5)
            t.write(b"A\r\n")
            assert t.read() == b"<OK\r\n[COM1]"
            t.write(b"B\r\n")
            assert t.read() == b"<ERROR:no\r\n"
            assert fake.ready.wait(2)
            fake.begin(time.monotonic())
            got = b""
            while len(got) < 11:
                got += t.read()
            assert got == b"hello world" and fake.done.wait(2)
            assert fake.commands == ["A", "B"]
            t.close()
        finally:
            fake.stop()

"""DAQ interface, fake backend, PMD-1208FS protocol, uldaq backend, PPS and sample timing.

The hardware backends run here against stand-ins of ``usb1`` and ``uldaq`` put in
``sys.modules``: their open/scan/read/stop logic, the reader thread and the packet assembly are
exercised without a device. Tests on a real device are marked ``hardware`` and skipped unless
``DATAS_HARDWARE=1``.
"""

from __future__ import annotations

import ctypes
import enum
import os
import sys
import threading
import time
import types
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from datas.drivers import pmd1208fs as pmd
from datas.drivers.daq import (
    DaqChannel,
    DaqConfig,
    EndOfCaptureError,
    FakeDaq,
    PpsConfig,
    PpsEdgeDetector,
    PpsTimebase,
    VoltageCapture,
    clock_observation,
    daq_backend_names,
    daq_to_host_ns,
    load_capture,
    make_daq,
    nearest_second_ns,
    open_daq,
    sample_time_ns,
    save_capture,
    voltage_block_payload,
)
from datas.errors import ConfigError, DeviceError


def hardware(test: Callable[..., None]) -> Callable[..., None]:
    """Mark a test as needing the device (``hardware``), skipped unless DATAS_HARDWARE=1."""
    skip = pytest.mark.skipif(
        os.environ.get("DATAS_HARDWARE") != "1", reason="needs a USB-1208FS; set DATAS_HARDWARE=1"
    )
    return pytest.mark.hardware(skip(test))


def _cfg(n: int = 3, rate: float = 300.0, **kw: object) -> DaqConfig:
    chans = tuple(DaqChannel(f"ch{i}", i) for i in range(n))
    return DaqConfig(chans, rate, **kw)  # type: ignore[arg-type]


@pytest.fixture(autouse=True)
def no_thread_left() -> Iterator[None]:
    """Fail a test that leaves a thread running (a backend not stopped)."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        extra = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not extra:
            return
        time.sleep(0.01)
    pytest.fail(f"threads left running: {extra}")


# --------------------------------------------------------------------------- config


class TestConfig:
    def test_defaults(self) -> None:
        cfg = _cfg()
        assert cfg.block_len == 30 and cfg.names == ("ch0", "ch1", "ch2")
        assert cfg.index("ch2") == 2
        with pytest.raises(ConfigError, match="no channel named"):
            cfg.index("x")

    @pytest.mark.parametrize(
        ("make", "match"),
        [
            (lambda: DaqChannel("", 0), "name"),
            (lambda: DaqChannel("a", -1), "channel"),
            (lambda: DaqChannel("a", 0, range_v=0.0), "range_v"),
            (lambda: DaqChannel("a", 0, mode="pseudo"), "mode"),
            (lambda: DaqConfig(()), "non-empty"),
            (lambda: DaqConfig((DaqChannel("a", 0), DaqChannel("a", 1))), "duplicate"),
            (lambda: _cfg(rate=0.0), "rate_hz"),
            (lambda: _cfg(block_samples=0), "block_samples"),
        ],
    )
    def test_bad(self, make, match: str) -> None:
        with pytest.raises(ConfigError, match=match):
            make()

    def test_factory(self) -> None:
        assert daq_backend_names() == ("fake", "pmd1208fs", "uldaq")
        assert isinstance(make_daq("fake"), FakeDaq)
        with pytest.raises(ConfigError, match="unknown DAQ backend 'nidaq'"):
            make_daq("nidaq")

    def test_payload(self) -> None:
        p = voltage_block_payload(300.0, ["a", "b"], np.arange(6.0).reshape(2, 3))
        assert p == {"rate_hz": 300.0, "channels": ["a", "b"], "volts": [[0, 1, 2], [3, 4, 5]]}
        with pytest.raises(ValueError):
            voltage_block_payload(300.0, ["a"], np.zeros((2, 3)))


# --------------------------------------------------------------------------- fake backend


class TestFakeDaq:
    def test_round_trip(self) -> None:
        v = np.random.default_rng(0).normal(size=(3, 1000))
        daq = open_daq("fake", _cfg(block_samples=64), capture=v)
        daq.start_scan()
        blocks = []
        with pytest.raises(EndOfCaptureError, match="end of capture"):
            while True:
                blocks.append(daq.read_block())
        daq.close()
        firsts = [f for f, _ in blocks]
        assert firsts == list(range(0, 1000, 64))
        np.testing.assert_array_equal(np.concatenate([b for _, b in blocks], axis=1), v)
        s = daq.stats
        assert (s.blocks, s.samples, s.dropped) == (16, 1000, 0)

    def test_npz_capture(self, tmp_path: Path) -> None:
        cap = VoltageCapture(300.0, ("ch0", "ch1", "ch2"), np.ones((3, 90)), first_index=0)
        path = save_capture(tmp_path / "cap", cap)
        assert path.suffix == ".npz"
        back = load_capture(path)
        assert back.channels == cap.channels and back.rate_hz == 300.0
        np.testing.assert_array_equal(back.volts, cap.volts)
        with FakeDaq(path).open(_cfg()) as daq:
            daq.start_scan()
            first, v = daq.read_block()
            assert first == 0 and v.shape == (3, 30)

    def test_capture_indices_kept(self) -> None:
        cap = VoltageCapture(300.0, ("ch0", "ch1", "ch2"), np.ones((3, 90)), first_index=5000)
        daq = FakeDaq(cap, gaps=[(5030, 30)]).open(_cfg())
        daq.start_scan()
        assert daq.read_block()[0] == 5000
        assert daq.read_block()[0] == 5060 and daq.stats.dropped == 30
        assert daq.timing_point() == (5089.0, pytest.approx(daq.timing_point()[1]))
        daq.close()

    def test_bad_capture_file(self, tmp_path: Path) -> None:
        np.savez(tmp_path / "x.npz", other=np.zeros(3))
        with pytest.raises(ConfigError, match="not a voltage capture"):
            load_capture(tmp_path / "x.npz")
        with pytest.raises(ConfigError, match="cannot read"):
            load_capture(tmp_path / "missing.npz")

    @pytest.mark.parametrize(
        ("capture", "match"),
        [
            (np.zeros((2, 10)), "shape"),
            (VoltageCapture(300.0, ("a", "b", "c"), np.zeros((3, 10))), "differ"),
            (VoltageCapture(250.0, ("ch0", "ch1", "ch2"), np.zeros((3, 10))), "rate"),
        ],
    )
    def test_capture_must_match(self, capture: object, match: str) -> None:
        with pytest.raises(ConfigError, match=match):
            FakeDaq(capture).open(_cfg())  # type: ignore[arg-type]

    def test_gaps_and_loop(self) -> None:
        v = np.arange(300.0)[None, :].repeat(3, axis=0)
        daq = FakeDaq(v, gaps=[(100, 31)], loop=True).open(_cfg())
        daq.start_scan()
        got = [daq.read_block() for _ in range(12)]
        daq.close()
        firsts = [f for f, _ in got]
        assert 100 in [f + b.shape[1] for f, b in got] and 131 in firsts
        assert daq.stats.dropped == 31
        last_first, last = got[-1]
        np.testing.assert_array_equal(last[0], np.arange(last_first, last_first + 30) % 300)

    def test_silence_and_life_cycle(self) -> None:
        daq = make_daq("fake")
        with pytest.raises(DeviceError, match="not open"):
            daq.start_scan()
        daq.open(_cfg())
        with pytest.raises(DeviceError, match="already open"):
            daq.open(_cfg())
        with pytest.raises(DeviceError, match="not running"):
            daq.read_block()
        daq.start_scan()
        first, v = daq.read_block()
        assert first == 0 and not v.any() and v.shape == (3, 30)
        daq.stop()
        daq.stop()
        daq.close()
        daq.close()
        assert not daq.is_open

    def test_pace(self) -> None:
        now = [0]
        sleeps: list[float] = []

        def sleep(s: float) -> None:
            sleeps.append(s)
            now[0] += round(s * 1e9)

        daq = FakeDaq(None, pace=1.0, monotonic_ns=lambda: now[0], sleep=sleep).open(_cfg())
        daq.start_scan()
        daq.read_block()
        assert sleeps == [pytest.approx(0.1)]
        assert daq.timing_point() == (29.0, 100_000_000)
        # a timeout shorter than the wait gives an empty block at the next index
        first, v = daq.read_block(timeout=0.01)
        assert first == 30 and v.shape == (3, 0)
        first, v = daq.read_block(timeout=1.0)
        assert first == 30 and v.shape == (3, 30)
        assert daq.timing_point() == (59.0, 200_000_000)
        daq.close()


# --------------------------------------------------------------------------- PMD protocol


class TestPmdProtocol:
    def test_packet_layout(self) -> None:
        counts = np.arange(-15, 16)
        pkt = pmd.encode_packet(7, counts)
        assert len(pkt) == 64 and pkt[62:] == b"\x07\x00"
        assert pkt[:2] == ((-15 << 4) & 0xFFFF).to_bytes(2, "little")
        seq, raw = pmd.decode_packet(pkt)
        assert seq == 7
        np.testing.assert_array_equal(pmd.raw_to_counts(raw, False), counts)
        with pytest.raises(DeviceError, match="64"):
            pmd.decode_packet(pkt[:63])

    def test_differential_codes(self) -> None:
        raw = np.array([0x7FF0, 0x8000, 0x0010, 0x0000, 0xFFF0], dtype=np.uint16)
        assert pmd.raw_to_counts(raw, False).tolist() == [2047, -2048, 1, 0, -1]

    def test_single_ended_codes(self) -> None:
        # usbAInScan_USB1208FS_SE: > 0x7ff0 -> 0, > 0x7fe0 -> 0xfff, else (u >> 3) & 0xfff
        raw = np.array([0x7FF0, 0x7FE0, 0x4000, 0x0000, 0xFFF0, 0x8000], dtype=np.uint16)
        counts = pmd.raw_to_counts(raw, True)
        assert counts.tolist() == [2047, 2044, 0, -2048, -2048, -2048]
        np.testing.assert_allclose(pmd.counts_to_volts(counts, 10.0)[[0, 2]], [10.0, 0.0])

    @pytest.mark.parametrize("rng_v", list(pmd.DIFFERENTIAL_GAINS))
    def test_gain_to_volts(self, rng_v: float) -> None:
        v = pmd.counts_to_volts(np.array([2047, 0, -2047, 1024]), rng_v)
        np.testing.assert_allclose(v, [rng_v, 0.0, -rng_v, rng_v * 1024 / 2047])
        back = pmd.volts_to_counts(v, rng_v, False)
        assert back.tolist() == [2047, 0, -2047, 1024]

    def test_se_round_trip_11_bits(self) -> None:
        v = np.linspace(-10, 10, 31)
        counts = pmd.volts_to_counts(v, 10.0, True)
        _, raw = pmd.decode_packet(pmd.encode_packet(0, counts, True))
        back = pmd.counts_to_volts(pmd.raw_to_counts(raw, True), 10.0)
        assert np.abs(back - v).max() <= 10.0 / 2047 + 1e-12  # half an 11-bit step (4.9 mV)

    def test_timer(self) -> None:
        assert pmd.timer_settings(1800.0) == (0, 5555, pytest.approx(1800.18, abs=0.01))
        pre, load, actual = pmd.timer_settings(0.7)
        assert pre == 8 and actual == pytest.approx(0.7, rel=1e-4)
        for bad in (0.5, 60_000.0):
            with pytest.raises(ConfigError, match="conversion rate"):
                pmd.timer_settings(bad)

    def test_reports(self) -> None:
        r = pmd.ain_scan_report(8, 13, 0, 0, 5555, pmd.AIN_GAIN_QUEUE)
        assert r == bytes([0x11, 8, 13, 0, 0, 0, 0, 0, 0xB3, 0x15, 0x10])
        q = pmd.load_queue_report([(8, 0), (1, 4)])
        assert q[:6] == bytes([0x13, 2, 8, 0, 1, 4]) and len(q) == 18 and not any(q[6:])

    def test_queue_entries(self) -> None:
        cfg = DaqConfig((DaqChannel("a", 5), DaqChannel("b", 1, 2.5, "differential")))
        assert pmd.queue_entries(cfg) == [(13, 0), (1, 4)]
        for chans, match in (
            ((DaqChannel("a", 0, 5.0),), "single-ended range"),
            ((DaqChannel("a", 8),), "single-ended channels"),
            ((DaqChannel("a", 4, 5.0, "differential"),), "differential channels"),
            ((DaqChannel("a", 0, 3.0, "differential"),), "differential ranges"),
            (tuple(DaqChannel(f"c{i}", i % 8) for i in range(9)), "at most 8"),
        ):
            with pytest.raises(ConfigError, match=match):
                pmd.queue_entries(DaqConfig(chans))


def _packets(volts: np.ndarray, se: bool = True, rng_v: float = 10.0) -> list[bytes]:
    """Interleave [channels, scans] volts into 31-sample packets, as the device sends them.

    The last packet is padded with zeros (see :func:`_padded`).
    """
    flat = volts.T.reshape(-1)
    flat = np.concatenate((flat, np.zeros((-flat.size) % 31)))
    counts = pmd.volts_to_counts(flat, rng_v, se)
    return [pmd.encode_packet(i, counts[31 * i : 31 * i + 31], se) for i in range(flat.size // 31)]


def _padded(volts: np.ndarray) -> np.ndarray:
    """The scans the packets of `volts` hold: the zero padding makes complete scans too."""
    nch, n = volts.shape
    total = -(-(nch * n) // 31) * 31 // nch
    return np.concatenate((volts, np.zeros((nch, total - n))), axis=1)


class TestPacketAssembler:
    def _volts(self, nch: int = 6, scans: int = 200) -> np.ndarray:
        k = np.arange(scans)
        return np.array([np.sin(0.05 * k + c) * (c + 1) for c in range(nch)])

    def test_interleave_across_packets(self) -> None:
        v = self._volts()
        asm = pmd.PacketAssembler([True] * 6, [10.0] * 6)
        blocks = [b for p in _packets(v) for b in asm.feed(p)]
        firsts = [f for f, _ in blocks]
        got = np.concatenate([b for _, b in blocks], axis=1)
        assert firsts[0] == 0 and got.shape[1] == 201  # 39 packets: 1209 conversions
        assert all(f2 == f1 + b.shape[1] for (f1, b), f2 in zip(blocks, firsts[1:], strict=False))
        np.testing.assert_allclose(got, _padded(v), atol=10.0 / 2047)
        assert asm.stats.scans == 201 and asm.stats.dropped_packets == 0
        assert asm.last_conversion_index == pytest.approx((39 * 31 - 1) / 6)

    def test_dropped_packet(self) -> None:
        v = _padded(self._volts())
        pk = _packets(v)
        asm = pmd.PacketAssembler([True] * 6, [10.0] * 6)
        blocks = [b for i, p in enumerate(pk) if i != 4 for b in asm.feed(p)]
        assert asm.stats.dropped_packets == 1
        firsts = [f for f, _ in blocks]
        ends = [f + b.shape[1] for f, b in blocks]
        # packet 4 held conversions 124-154: scans 20 (partly) to 25 (partly) are lost
        assert 20 in ends and 26 in firsts
        for f, b in blocks:
            np.testing.assert_allclose(b, v[:, f : f + b.shape[1]], atol=10.0 / 2047)

    def test_sequence_wrap_duplicates_stale(self) -> None:
        v = self._volts(nch=2, scans=62)
        pk = _packets(v, se=False)  # 4 packets, renumbered around the 16-bit wrap
        seqs = [65534, 65535, 0, 1]
        pk = [p[:62] + s.to_bytes(2, "little") for p, s in zip(pk, seqs, strict=True)]
        asm = pmd.PacketAssembler([False, False], [10.0, 10.0])
        out = asm.feed(pk[0]) + asm.feed(pk[1]) + asm.feed(pk[1]) + asm.feed(pk[0])
        out += asm.feed(pk[2]) + asm.feed(pk[3])
        s = asm.stats
        assert (s.duplicates, s.stale, s.dropped_packets) == (1, 1, 0)
        got = np.concatenate([b for _, b in out], axis=1)
        # the first packet's seqno (65534) is where this assembler's count starts
        assert out[0][0] == 65534 * 31 // 2
        np.testing.assert_allclose(got, v, atol=10.0 / 2047)

    def test_gain_per_channel(self) -> None:
        v = np.array([[1.0] * 31, [-0.5] * 31])
        flat = v.T.reshape(-1)
        counts = np.empty(62, dtype=np.int64)
        counts[0::2] = pmd.volts_to_counts(flat[0::2], 2.5, False)
        counts[1::2] = pmd.volts_to_counts(flat[1::2], 1.0, False)
        asm = pmd.PacketAssembler([False, False], [2.5, 1.0], scale=[2.0, 1.0], offset_v=[0, 0.1])
        out = asm.feed(pmd.encode_packet(0, counts[:31])) + asm.feed(
            pmd.encode_packet(1, counts[31:])
        )
        got = np.concatenate([b for _, b in out], axis=1)
        np.testing.assert_allclose(got[0], 2.0, atol=2 * 2.5 / 2047)
        np.testing.assert_allclose(got[1], -0.4, atol=1.0 / 2047)


# --------------------------------------------------------------------------- fake usb1


class _Usb1:
    """A stand-in for python-libusb1 serving USB-1208FS scan packets."""

    class USBError(Exception):
        pass

    class USBErrorTimeout(USBError):  # noqa: N818 (python-libusb1's names)
        pass

    class USBErrorAccess(USBError):  # noqa: N818
        pass

    def __init__(self, packets: list[bytes] | None = None, *, present: bool = True) -> None:
        self.packets = packets or []
        self.present = present
        self.reports: list[bytes] = []
        self.endpoints: list[int] = []
        self.claimed: set[int] = set()
        self.streaming = False
        self.closed = False
        outer = self

        class Handle:
            def setAutoDetachKernelDriver(self, on: bool) -> None:
                pass

            def claimInterface(self, i: int) -> None:
                outer.claimed.add(i)

            def releaseInterface(self, i: int) -> None:
                outer.claimed.discard(i)

            def controlWrite(self, rt, req, value, index, data, timeout=0) -> None:
                assert (rt, req, value, index) == (0x21, 0x09, 0x200 | data[0], 0)
                outer.reports.append(bytes(data))
                if data[0] == pmd.AIN_SCAN:
                    outer.streaming = True
                elif data[0] == pmd.AIN_STOP:
                    outer.streaming = False

            def interruptRead(self, ep: int, n: int, timeout: int = 0) -> bytes:
                time.sleep(0.0005)
                if not outer.streaming or not outer.packets:
                    raise outer.USBErrorTimeout("timeout")
                outer.endpoints.append(ep)
                return outer.packets.pop(0)

            def getSerialNumber(self) -> str:
                return "00012345"

            def close(self) -> None:
                outer.closed = True

        class Device:
            def getVendorID(self) -> int:
                return 0x09DB

            def getProductID(self) -> int:
                return 0x0082

            def open(self) -> Handle:
                return Handle()

        class Context:
            def getDeviceIterator(self, skip_on_error: bool = False):
                return iter([Device()] if outer.present else [])

            def close(self) -> None:
                pass

        self.USBContext = Context


@pytest.fixture
def usb1(monkeypatch: pytest.MonkeyPatch):
    def install(fake: _Usb1) -> _Usb1:
        monkeypatch.setitem(sys.modules, "usb1", fake)
        return fake

    return install


class TestPmdBackend:
    def test_libusb_missing(self, monkeypatch: pytest.MonkeyPatch) -> None:
        monkeypatch.setitem(sys.modules, "usb1", None)
        with pytest.raises(DeviceError) as e:
            open_daq("pmd1208fs", _cfg())
        assert str(e.value) == (
            "libusb1 (pip) / libusb-1.0 (Debian libusb-1.0-0) is not installed: the PMD-1208FS "
            "backend is unavailable; use --daq fake"
        )

    def test_not_found(self, usb1) -> None:
        usb1(_Usb1(present=False))
        with pytest.raises(DeviceError, match=r"^PMD-1208FS \(USB 09db:0082\) not found$"):
            open_daq("pmd1208fs", _cfg())
        with pytest.raises(DeviceError, match="with serial 99 not found"):
            open_daq("pmd1208fs", _cfg(device="99"))

    def test_config_checked_before_usb(self, usb1) -> None:
        usb1(_Usb1())
        bad = DaqConfig((DaqChannel("a", 0, 5.0),))
        with pytest.raises(ConfigError, match="single-ended range"):
            open_daq("pmd1208fs", bad)

    def test_scan(self, usb1) -> None:
        rate = 300.0
        k = np.arange(600)
        v = np.array([np.sin(0.05 * k + c) for c in range(3)])
        pk = _packets(v)
        v = _padded(v)
        n_packets = len(pk)
        pk = pk[:10] + pk[11:]  # one packet lost on the bus
        fake = usb1(_Usb1(pk))
        daq = open_daq("pmd1208fs", _cfg(3, rate, device="00012345"))
        assert daq.rate_hz == pytest.approx(10e6 / 11111 / 3)
        assert daq.channel_offsets() == (0.0, 1 / 3, 2 / 3)
        assert fake.claimed == {0, 1, 2, 3}
        assert fake.reports[0] == bytes([pmd.AIN_STOP])
        assert fake.reports[1] == bytes([pmd.SET_SYNC, 0])
        assert fake.reports[2][:8] == bytes([pmd.ALOAD_QUEUE, 3, 8, 0, 9, 0, 10, 0])
        daq.start_scan()
        assert fake.reports[-1] == pmd.ain_scan_report(8, 10, 0, 0, 11111, pmd.AIN_GAIN_QUEUE)
        blocks = []
        deadline = time.monotonic() + 10
        while sum(b.shape[1] for _, b in blocks) < 580 and time.monotonic() < deadline:
            f, b = daq.read_block(timeout=0.2)
            if b.shape[1]:
                blocks.append((f, b))
        tp = daq.timing_point()
        daq.stop()
        assert not fake.streaming and fake.reports[-1] == bytes([pmd.AIN_STOP])
        daq.close()
        assert fake.claimed == set() and fake.closed
        assert fake.endpoints[:4] == [0x83, 0x84, 0x85, 0x83]
        for f, b in blocks:
            np.testing.assert_allclose(b, v[:, f : f + b.shape[1]], atol=10.0 / 2047)
        lost = daq.stats.dropped
        assert 10 <= lost <= 12  # 31 conversions of 3 channels: 10-11 scans and a cut one
        # the newest conversion: the last of the last packet, as a fractional scan index
        assert tp is not None and tp[0] == pytest.approx((n_packets * 31 - 1) / 3)

    def test_usb_error_reaches_the_reader(self, usb1) -> None:
        fake = usb1(_Usb1([]))
        daq = open_daq("pmd1208fs", _cfg())
        daq.start_scan()

        def broken(*a, **k):
            raise fake.USBError("LIBUSB_ERROR_NO_DEVICE")

        daq._handle.interruptRead = broken  # the device is unplugged
        with pytest.raises(DeviceError, match="scan read failed: LIBUSB_ERROR_NO_DEVICE"):
            for _ in range(50):
                daq.read_block(timeout=0.05)
        daq.close()

    @hardware
    def test_real_device(self) -> None:  # pragma: no cover
        with open_daq("pmd1208fs", _cfg(2)) as daq:
            daq.start_scan()
            f, v = daq.read_block(timeout=2.0)
            assert v.shape[0] == 2 and v.shape[1] > 0
            daq.stop()


# --------------------------------------------------------------------------- fake uldaq


def _uldaq(present: bool = True, step: int = 7):
    ul = types.SimpleNamespace()
    ul.ULException = type("ULException", (Exception,), {})
    ul.InterfaceType = enum.Enum("InterfaceType", "ANY USB")
    ul.AiInputMode = enum.Enum("AiInputMode", "SINGLE_ENDED DIFFERENTIAL")
    ul.Range = enum.Enum("Range", "BIP10VOLTS BIP5VOLTS BIP1VOLTS")
    ul.ScanOption = enum.Enum("ScanOption", "CONTINUOUS")
    ul.AInScanFlag = enum.Enum("AInScanFlag", "DEFAULT")
    ul.ScanStatus = enum.Enum("ScanStatus", "IDLE RUNNING")
    ul.AiQueueElement = types.SimpleNamespace
    ul.create_float_buffer = lambda nch, spc: (ctypes.c_double * (nch * spc))()
    state = types.SimpleNamespace(total=0, step=step, queue=None, scan=None, connected=False)
    ul.state = state

    class Info:
        def has_pacer(self) -> bool:
            return True

        def get_ranges(self, mode):
            return [ul.Range.BIP10VOLTS, ul.Range.BIP5VOLTS]

        def get_num_chans_by_mode(self, mode) -> int:
            return 8

        def get_queue_types(self):
            return [1]

    class Ai:
        def get_info(self) -> Info:
            return Info()

        def a_in_load_queue(self, q) -> None:
            state.queue = q

        def a_in_scan(self, low, high, mode, rng, spc, rate, opt, flags, buf) -> float:
            state.scan = (spc, buf, len(state.queue))
            return rate * 1.0001

        def get_scan_status(self):
            spc, buf, nch = state.scan
            for s in range(state.total, state.total + state.step):
                for c in range(nch):
                    buf[(s % spc) * nch + c] = c + 0.001 * s
            state.total += state.step
            return ul.ScanStatus.RUNNING, types.SimpleNamespace(current_scan_count=state.total)

        def scan_stop(self) -> None:
            state.scan = None

    class Device:
        def __init__(self, descriptor) -> None:
            self.descriptor = descriptor

        def get_ai_device(self) -> Ai:
            return Ai()

        def connect(self) -> None:
            state.connected = True

        def is_connected(self) -> bool:
            return state.connected

        def disconnect(self) -> None:
            state.connected = False

        def release(self) -> None:
            pass

    d = types.SimpleNamespace(product_name="USB-1208FS-Plus", unique_id="01ABCDEF")
    ul.get_daq_device_inventory = lambda interface: [d] if present else []
    ul.DaqDevice = Device
    return ul


class TestUldaqBackend:
    def test_missing(self, monkeypatch: pytest.MonkeyPatch) -> None:
        monkeypatch.setitem(sys.modules, "uldaq", None)
        with pytest.raises(DeviceError, match=r"^uldaq \(pip\) / libuldaq .* use --daq fake"):
            open_daq("uldaq", _cfg())

    def test_not_found(self, monkeypatch: pytest.MonkeyPatch) -> None:
        monkeypatch.setitem(sys.modules, "uldaq", _uldaq(present=False))
        with pytest.raises(DeviceError, match="not found"):
            open_daq("uldaq", _cfg())
        monkeypatch.setitem(sys.modules, "uldaq", _uldaq())
        with pytest.raises(DeviceError, match="'USB-2020' not found"):
            open_daq("uldaq", _cfg(device="USB-2020"))

    def test_range_checked(self, monkeypatch: pytest.MonkeyPatch) -> None:
        monkeypatch.setitem(sys.modules, "uldaq", _uldaq())
        with pytest.raises(ConfigError, match=r"no \+/-2.5 V range"):
            open_daq("uldaq", DaqConfig((DaqChannel("a", 0, 2.5),)))

    def test_scan_and_overrun(self, monkeypatch: pytest.MonkeyPatch) -> None:
        ul = _uldaq()
        monkeypatch.setitem(sys.modules, "uldaq", ul)
        daq = open_daq("uldaq", _cfg(2, 100.0, device="1208FS-Plus"), buffer_s=1.0, poll_s=0)
        assert [e.channel for e in ul.state.queue] == [0, 1]
        daq.start_scan()
        assert daq.rate_hz == pytest.approx(100.01)
        got = [daq.read_block(timeout=1.0) for _ in range(5)]
        for f, b in got:
            k = np.arange(f, f + b.shape[1])
            np.testing.assert_allclose(b, [0.001 * k, 1 + 0.001 * k])
        assert [f for f, _ in got] == [0, 14, 28, 42, 56]
        ul.state.step = 250  # the reader fell behind the 100-scan buffer
        f, b = daq.read_block(timeout=1.0)
        assert daq.stats.overruns == 1 and daq.stats.dropped > 0
        k = np.arange(f, f + b.shape[1])
        np.testing.assert_allclose(b[0], 0.001 * k)
        daq.close()
        assert not ul.state.connected


# --------------------------------------------------------------------------- PPS and timing


def _pps(n: int, rate: float, edges_s: np.ndarray, tau_s: float = 0.0, width_s: float = 0.1):
    """A 0/5 V pulse train sampled at `rate`, edges at `edges_s`, RC-shaped with `tau_s`."""
    t = np.arange(n) / rate
    x = np.zeros(n)
    for e in edges_s:
        on = (t >= e) & (t < e + width_s)
        if tau_s:
            x[on] = 5.0 * (1 - np.exp(-(t[on] - e) / tau_s))
        else:
            x[on] = 5.0
    return x


class TestPps:
    RATE = 300.0

    def test_rc_edges_subsample(self) -> None:
        tau = 0.004  # an RC spreading the edge over a few samples
        edges = 0.5 + np.arange(10) + np.random.default_rng(1).uniform(0, 1 / self.RATE, 10)
        x = _pps(round(11 * self.RATE), self.RATE, edges, tau_s=tau)
        delay = -tau * np.log(1 - 1.5 / 5.0)  # when the RC output reaches 1.5 V
        det = PpsEdgeDetector(PpsConfig(channel=0, edge_delay_s=delay), self.RATE)
        got = []
        for i in range(0, x.size, 37):  # edges straddle blocks
            got += det.feed(i, x[None, i : i + 37])
        err_samples = np.array(got) - edges * self.RATE
        # linear interpolation on the exponential rise: within an eighth of a sample (0.4 ms)
        assert len(got) == 10 and np.abs(err_samples).max() < 0.125

    def test_falling_edge_glitch_and_channel_offset(self) -> None:
        x = 5.0 - _pps(3000, self.RATE, np.array([1.0, 1.2, 3.0]), width_s=0.05)
        cfg = PpsConfig(channel=1, polarity="falling", edge_model="step", channel_offset=0.5)
        det = PpsEdgeDetector(cfg, self.RATE)
        got = det.feed(0, np.vstack([np.zeros(3000), x]))
        assert got == pytest.approx([299.5 + 0.5, 899.5 + 0.5])
        assert det.glitches == 1

    def test_timebase_from_sharp_edges(self) -> None:
        # a DAQ running 50 ppm fast, sharp PPS edges: each edge is +/- half a sample, the fit
        # over a minute of pulses is much better
        true_rate = self.RATE * (1 + 50e-6)
        g0 = 1_400_000_000 * 10**9
        start = 0.3172  # GPST s of the scan start after g0
        seconds = np.arange(1, 61)
        edges_daq_s = (seconds - start) * true_rate / self.RATE
        x = _pps(round(62 * self.RATE), self.RATE, edges_daq_s, width_s=0.05)
        det = PpsEdgeDetector(PpsConfig(channel=0, edge_model="step"), self.RATE)
        tb = PpsTimebase(self.RATE)
        for e, s in zip(det.feed(0, x), seconds, strict=True):
            assert tb.add_pulse(e, g0 + s * 10**9)
        k = np.arange(0, 60 * 300, 997.0)
        truth = g0 + np.round((k / true_rate + start) * 1e9).astype(np.int64)
        err_ms = (tb.index_to_gpst_ns(k) - truth) / 1e6
        assert np.abs(err_ms).max() < 0.3  # a tenth of a sample period
        assert tb.rate_hz == pytest.approx(true_rate, rel=2e-5)

    def test_timebase_outliers_and_reset(self) -> None:
        tb = PpsTimebase(100.0)
        with pytest.raises(DeviceError, match="no pulse"):
            tb.index_to_gpst_ns(0)
        g = 10**9
        assert tb.add_pulse(50.0, 5 * g)
        assert tb.index_to_gpst_ns(150.0) == 6 * g  # one pulse: the nominal rate
        assert tb.add_pulse(150.0, 6 * g) and tb.add_pulse(250.0, 7 * g)
        assert not tb.add_pulse(400.0, 8 * g)  # 50 samples off: a wrong second
        assert not tb.add_pulse(200.0, 7 * g)  # not after the last
        assert tb.add_pulse(350.0, 8 * g) and tb.rejected == 2
        for i in range(3):  # the scan restarted: three consistent pulses reset the fit
            tb.add_pulse(10.0 + 100 * i, (20 + i) * g)
        assert tb.resets == 1 and tb.index_to_gpst_ns(110.0) == 21 * g

    def test_nearest_second(self) -> None:
        assert nearest_second_ns(12 * 10**9 + 250_000_000) == 12 * 10**9
        assert nearest_second_ns(12 * 10**9 + 800_000_000) == 13 * 10**9
        assert nearest_second_ns(12 * 10**9 + 450_000_000) is None


class TestSampleTiming:
    def test_sample_time(self) -> None:
        assert sample_time_ns(300, 300.0) == 10**9
        assert clock_observation(299.5, 123, 300.0) == (998_333_333, 123)

    def test_inverse_with_a_stub(self) -> None:
        # a DAQ clock: DAQ ns = (host - 5 s) / (1 + 80 ppm)
        class Est:
            def __init__(self, g: int) -> None:
                self.gpst_ns = g

        class Stub:
            def estimate(self, h: int) -> Est:
                return Est(round((h - 5 * 10**9) / (1 + 80e-6)))

        d = 3600 * 10**9
        h = daq_to_host_ns(Stub(), d, host_hint_ns=d)
        assert abs(Stub().estimate(h).gpst_ns - d) <= 1

        class Empty:
            def estimate(self, h: int) -> None:
                return None

        with pytest.raises(DeviceError, match="no estimate"):
            daq_to_host_ns(Empty(), d, 0)

    def test_with_the_project_clock(self) -> None:
        # the recorder's use: a GpstClock for the DAQ path, fed block arrivals
        from datas.clock import ClockConfig, GpstClock

        rate = 300.0
        drift = 40e-6  # the DAQ's crystal is 40 ppm slow against the host's
        h0 = 7_000 * 10**9
        clock = GpstClock(ClockConfig(reference_path="daq", max_uncertainty_ms=2.0))
        rng = np.random.default_rng(0)
        daq = FakeDaq(None).open(_cfg(1, rate))
        daq.start_scan()
        host_hint = h0
        for _ in range(600):  # 60 s of 0.1 s blocks
            first, v = daq.read_block()
            last = first + v.shape[1] - 1
            sampled = h0 + round(sample_time_ns(last, rate) * (1 + drift))
            arrival = sampled + 2_000_000 + round(rng.exponential(3e6))  # USB: 2 ms + jitter
            d_ns, h_ns = clock_observation(last, arrival, rate)
            clock.observe(d_ns, h_ns)
            host_hint = arrival
        daq.close()
        k = 9000.5
        h = daq_to_host_ns(clock, sample_time_ns(k, rate), host_hint)
        truth = h0 + round(sample_time_ns(k, rate) * (1 + drift)) + 2_000_000
        assert abs(h - truth) < 300_000  # 0.3 ms, the minimum latency being unobservable

"""Measurement Computing PMD-1208FS / USB-1208FS (USB 09db:0082) over libusb.

The DATAS digitiser (AIAA 2005-7390, Section II B). MCC's own ``uldaq`` library does not
support this original model (only its successor, the USB-1208FS-Plus:
:mod:`datas.drivers.uldaq_backend`), so this backend speaks the device's USB protocol itself,
through ``libusb1`` (python-libusb1, on the C library libusb-1.0).

Protocol
--------
As implemented by Warren J. Jasper's Linux driver (``mcc-libusb``: ``usb-1208FS.c``,
``usb-1208FS.h``, LGPL, github.com/wjasper/Linux_Drivers) and Mark Colclough's
``libpmd1208fs``, after MCC's USB-1208FS protocol description. The device is a HID device
with four interfaces:

- **Commands** are HID output reports sent on the control endpoint: ``bmRequestType`` 0x21
  (class, interface, out), ``bRequest`` 0x09 (SET_REPORT), ``wValue`` ``0x0200 | report_id``,
  ``wIndex`` 0; the data start with the report id. Used here: ``AIN_STOP`` (0x12),
  ``SET_SYNC`` (0x43, 0 = master: internal pacer), ``ALOAD_QUEUE`` (0x13: count, then
  channel/gain pairs, at most 8) and ``AIN_SCAN`` (0x11: low channel, high channel, count
  (4 bytes, little-endian; unused when continuous), timer prescale, timer preload (2 bytes),
  options). Options: bit 0 single execution (0 = continuous), bit 1 immediate transfer (0 =
  block transfer: a packet when 31 samples are ready), bit 2 external trigger, bit 3 debug
  (counting data), bit 4 use the channel/gain queue.
- **Pacer**: a 16-bit timer at 10 MHz; ``rate = 10 MHz / (2**prescale * preload)``,
  prescale 0-8 (:func:`timer_settings`). It paces each *conversion* (Colclough: the timer is
  the sample interval divided by the channel count), so a scan of ``n`` channels at ``r``
  scans/s runs the timer at ``n r`` (at most 50 kS/s aggregate). The channels of a scan are
  therefore converted one after another, ``1 / (n r)`` apart
  (:meth:`Pmd1208fsDaq.channel_offsets`).
- **Scan data** arrive as 64-byte interrupt-IN packets on endpoints 0x83, 0x84, 0x85
  (interfaces 1-3) in turn: 31 samples (little-endian 16-bit) then a 16-bit packet sequence
  number (:func:`decode_packet`). Samples run through the scan list in order, across packets
  (31 is not a multiple of the channel count): conversion ``s`` of the scan is sample
  ``s mod 31`` of packet ``s // 31``, channel ``s mod n``.
- **Sample codes**: differential, a 12-bit two's-complement value left-justified in 16 bits
  (``code = int16 >> 4``, -2048..2047); single-ended, 11 bits, decoded as Jasper does
  (``u > 0x7ff0 -> 0``, ``u > 0x7fe0 -> 0xfff``, else ``(u >> 3) & 0xfff``, minus 0x800).
  Volts ``= code * range / 2047`` (:func:`counts_to_volts`).
- **Gains** (``ALOAD_QUEUE`` codes): differential +/-20, 10, 5, 4, 2.5, 2, 1.25, 1 V = 0..7;
  single-ended +/-10 V only, addressed as channels 8-15 with gain 0.
- **Calibration**: neither driver applies a host-side calibration (they convert with the
  nominal range); the EEPROM calibration addresses (0x1F00 offsets, 0x1F50/0x1F60 gains) are
  commented out in ``usb-1208FS.h``. This backend does the same, plus the user calibration of
  :class:`~datas.drivers.daq.DaqChannel` (``scale``, ``offset_v``).

Unverified without hardware: the gain-queue semantics together with the low/high channel
fields, the per-conversion pacing (Jasper's code passes the frequency unchanged: if a scan runs
``n`` times slow, use ``pacing="scan"``), the sequence number's wrap at 65536, and the
single-ended code layout. The pure parts (packets, codes, queue, timer) are unit-tested on
packets built by :func:`encode_packet`.

Threads
-------
:meth:`Pmd1208fsDaq.start_scan` starts one reader thread that reads the three endpoints in
turn (synchronous transfers release the GIL) and puts ``(arrival_ns, packet)`` into a queue
bounded by :attr:`~datas.drivers.daq.DaqConfig.queue_blocks` packets; a full queue drops the
packet (counted: the sequence gap then shows as lost samples). :meth:`read_block` decodes
packets in the caller's thread with :class:`PacketAssembler`. A USB error ends the thread and
is raised, as a :class:`~datas.errors.DeviceError`, by the next :meth:`read_block`.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from datas.drivers.daq import DaqBackend, DaqConfig
from datas.errors import ConfigError, DeviceError

__all__ = [
    "AIN_DEBUG",
    "AIN_EXECUTION",
    "AIN_GAIN_QUEUE",
    "AIN_TRANSFER_MODE",
    "AIN_TRIGGER",
    "DIFFERENTIAL_GAINS",
    "PRODUCT_ID",
    "SAMPLES_PER_PACKET",
    "VENDOR_ID",
    "AssemblerStats",
    "PacketAssembler",
    "Pmd1208fsDaq",
    "ain_scan_report",
    "counts_to_volts",
    "decode_packet",
    "encode_packet",
    "load_queue_report",
    "queue_entries",
    "raw_to_counts",
    "timer_settings",
    "volts_to_counts",
]

VENDOR_ID = 0x09DB
PRODUCT_ID = 0x0082

# report ids (usb-1208FS.h)
AIN_SCAN = 0x11
AIN_STOP = 0x12
ALOAD_QUEUE = 0x13
SET_SYNC = 0x43

# AIN_SCAN options
AIN_EXECUTION = 0x01  # 1 = single execution, 0 = continuous
AIN_TRANSFER_MODE = 0x02  # 1 = immediate transfer, 0 = block transfer
AIN_TRIGGER = 0x04  # 1 = external trigger
AIN_DEBUG = 0x08  # 1 = counting data instead of samples
AIN_GAIN_QUEUE = 0x10  # 1 = use the channel/gain queue

#: Differential range (+/- V) -> gain code of ALOAD_QUEUE / AIN.
DIFFERENTIAL_GAINS: dict[float, int] = {
    20.0: 0,
    10.0: 1,
    5.0: 2,
    4.0: 3,
    2.5: 4,
    2.0: 5,
    1.25: 6,
    1.0: 7,
}
SINGLE_ENDED_RANGE_V = 10.0
SAMPLES_PER_PACKET = 31
PACKET_BYTES = 64
SCAN_ENDPOINTS = (0x83, 0x84, 0x85)
_SEQ_MOD = 1 << 16
_TIMER_HZ = 10e6
_MAX_AGGREGATE_HZ = 50_000.0
_MIN_AGGREGATE_HZ = 0.596
_MAX_QUEUE = 8
_HID_SET_REPORT = (0x21, 0x09)  # bmRequestType, bRequest

_MISSING = (
    "libusb1 (pip) / libusb-1.0 (Debian libusb-1.0-0) is not installed: the PMD-1208FS backend "
    "is unavailable; use --daq fake"
)


# --------------------------------------------------------------------------- pure protocol


def queue_entries(config: DaqConfig) -> list[tuple[int, int]]:
    """The ALOAD_QUEUE channel/gain pairs of a configuration.

    Parameters
    ----------
    config : DaqConfig
        Its channels, in scan order.

    Returns
    -------
    list of (int, int)
        ``(device channel, gain code)``: single-ended channel ``c`` is ``(c + 8, 0)``.

    Raises
    ------
    ConfigError
        More than 8 channels, a channel the device lacks (0-7 single-ended, 0-3
        differential) or a range it lacks.
    """
    if len(config.channels) > _MAX_QUEUE:
        raise ConfigError(
            f"USB-1208FS scans at most {_MAX_QUEUE} channels, config has {len(config.channels)}"
        )
    out = []
    for ch in config.channels:
        if ch.mode == "single_ended":
            if not 0 <= ch.channel <= 7:
                raise ConfigError(
                    f"{ch.name}: USB-1208FS single-ended channels are 0-7, got {ch.channel}"
                )
            if not math.isclose(ch.range_v, SINGLE_ENDED_RANGE_V):
                raise ConfigError(
                    f"{ch.name}: USB-1208FS single-ended range is +/-10 V only, got "
                    f"+/-{ch.range_v} V"
                )
            out.append((ch.channel + 8, 0))
        else:
            if not 0 <= ch.channel <= 3:
                raise ConfigError(
                    f"{ch.name}: USB-1208FS differential channels are 0-3, got {ch.channel}"
                )
            code = next(
                (c for r, c in DIFFERENTIAL_GAINS.items() if math.isclose(r, ch.range_v)), None
            )
            if code is None:
                ranges = ", ".join(f"{r:g}" for r in DIFFERENTIAL_GAINS)
                raise ConfigError(
                    f"{ch.name}: USB-1208FS differential ranges are +/-{{{ranges}}} V, got "
                    f"+/-{ch.range_v} V"
                )
            out.append((ch.channel, code))
    return out


def timer_settings(rate_hz: float) -> tuple[int, int, float]:
    """Pacer prescale and preload for a conversion rate (as ``usbAInScan_USB1208FS``).

    Parameters
    ----------
    rate_hz : float
        Wanted timer rate, Hz (0.596 - 50,000).

    Returns
    -------
    prescale : int
        0-8; the timer runs at ``10 MHz / 2**prescale``.
    preload : int
        1-65535; ``int(10 MHz / (rate * 2**prescale))``.
    actual_hz : float
        ``10 MHz / (2**prescale * preload)``.

    Raises
    ------
    ConfigError
        Rate out of range.
    """
    if not (_MIN_AGGREGATE_HZ < rate_hz <= _MAX_AGGREGATE_HZ):
        raise ConfigError(
            f"USB-1208FS conversion rate must be in ({_MIN_AGGREGATE_HZ}, "
            f"{_MAX_AGGREGATE_HZ:.0f}] Hz (all channels together), got {rate_hz:g} Hz"
        )
    for prescale in range(9):
        preload = int(_TIMER_HZ / (rate_hz * (1 << prescale)))
        if preload <= 0xFFFF:
            if preload == 0:
                break
            return prescale, preload, _TIMER_HZ / ((1 << prescale) * preload)
    raise ConfigError(f"USB-1208FS cannot pace {rate_hz:g} Hz")


def ain_scan_report(
    low: int, high: int, count: int, prescale: int, preload: int, options: int
) -> bytes:
    """The 11-byte AIN_SCAN report."""
    return bytes(
        [AIN_SCAN, low & 0xFF, high & 0xFF]
        + list(int(count).to_bytes(4, "little"))
        + [prescale & 0xFF]
        + list(int(preload).to_bytes(2, "little"))
        + [options & 0xFF]
    )


def load_queue_report(entries: Sequence[tuple[int, int]]) -> bytes:
    """The 18-byte ALOAD_QUEUE report: id, count, 8 channel/gain pairs (unused ones zero)."""
    if not 1 <= len(entries) <= _MAX_QUEUE:
        raise ConfigError(f"ALOAD_QUEUE takes 1-{_MAX_QUEUE} entries, got {len(entries)}")
    body = [b for ch, g in entries for b in (ch & 0xFF, g & 0x07)]
    body += [0] * (2 * _MAX_QUEUE - len(body))
    return bytes([ALOAD_QUEUE, len(entries)] + body)


def decode_packet(packet: bytes | bytearray | memoryview) -> tuple[int, NDArray[np.uint16]]:
    """Split a scan packet into its sequence number and raw sample words.

    Parameters
    ----------
    packet : bytes
        64 bytes from a scan endpoint.

    Returns
    -------
    seqno : int
        Packet sequence number (16 bits, 0 for the scan's first packet).
    raw : ndarray of uint16, shape (31,)
        The sample words as sent.

    Raises
    ------
    DeviceError
        Not 64 bytes.
    """
    if len(packet) != PACKET_BYTES:
        raise DeviceError(f"USB-1208FS scan packet of {len(packet)} bytes, expected 64")
    words = np.frombuffer(bytes(packet), dtype="<u2")
    return int(words[SAMPLES_PER_PACKET]), words[:SAMPLES_PER_PACKET].copy()


def raw_to_counts(raw: ArrayLike, single_ended: ArrayLike) -> NDArray[np.int16]:
    """Sample words -> signed codes (-2048..2047), per sample's input mode.

    Parameters
    ----------
    raw : array_like of uint16
        Words as sent.
    single_ended : bool or array_like of bool
        Whether each word is a single-ended sample (broadcast).

    Returns
    -------
    ndarray of int16
        Differential: ``int16(raw) >> 4``. Single-ended: Jasper's 11-bit decoding (module
        docstring).
    """
    u = np.asarray(raw, dtype=np.uint16)
    se = np.broadcast_to(np.asarray(single_ended, dtype=bool), u.shape)
    de = (u.view(np.int16) >> 4).astype(np.int16)
    s = ((u >> 3) & 0x0FFF).astype(np.int32)
    s = np.where(u > 0x7FF0, 0, np.where(u > 0x7FE0, 0x0FFF, s)) - 0x800
    return np.where(se, s, de).astype(np.int16)


def counts_to_volts(counts: ArrayLike, range_v: ArrayLike) -> NDArray[np.float64]:
    """Codes -> volts: ``code * range / 2047`` (Jasper's ``volts_FS``, ``volts_SE``)."""
    return np.asarray(counts, dtype=np.float64) * np.asarray(range_v, dtype=np.float64) / 0x7FF


def volts_to_counts(
    volts: ArrayLike, range_v: ArrayLike, single_ended: ArrayLike
) -> NDArray[np.int16]:
    """Volts -> the codes the device would send (rounded, clipped; single-ended: 11 bits).

    The inverse of :func:`counts_to_volts` on the device's grid, for synthetic packets.
    """
    v = np.asarray(volts, dtype=np.float64)
    se = np.broadcast_to(np.asarray(single_ended, dtype=bool), v.shape)
    x = v / np.asarray(range_v, dtype=np.float64) * 0x7FF
    c = np.clip(np.rint(x), -2048, 2047)
    # single-ended codes are 2 * u11 - 2048 (u11 = 0..2047), and 2047 at full scale
    u11 = np.clip(np.rint((x + 2048) / 2), 0, 2047)
    cse = np.where(u11 == 2047, 2047, 2 * u11 - 2048)
    return np.where(se, cse, c).astype(np.int16)


def encode_packet(seqno: int, counts: ArrayLike, single_ended: ArrayLike = False) -> bytes:
    """Build a 64-byte scan packet (the inverse of :func:`decode_packet` + :func:`raw_to_counts`).

    Parameters
    ----------
    seqno : int
        Sequence number (taken modulo 65536).
    counts : array_like of int, 31 values
        Codes, -2048..2047 (single-ended: as :func:`volts_to_counts` makes them).
    single_ended : bool or array_like of bool
        Input mode of each sample.

    Returns
    -------
    bytes
    """
    c = np.asarray(counts, dtype=np.int64)
    if c.shape != (SAMPLES_PER_PACKET,):
        raise ValueError(f"a packet holds {SAMPLES_PER_PACKET} samples, got shape {c.shape}")
    if np.any((c < -2048) | (c > 2047)):
        raise ValueError("codes must be in -2048..2047")
    se = np.broadcast_to(np.asarray(single_ended, dtype=bool), c.shape)
    de_raw = (c << 4) & 0xFFFF
    u11 = np.where(c >= 2047, 2047, (c + 2048) // 2)
    se_raw = u11 << 4
    words = np.where(se, se_raw, de_raw).astype("<u2")
    return words.tobytes() + int(seqno % _SEQ_MOD).to_bytes(2, "little")


@dataclass(frozen=True, slots=True)
class AssemblerStats:
    """Counters of a :class:`PacketAssembler`.

    Attributes
    ----------
    packets : int
        Packets decoded.
    dropped_packets : int
        Packets missing (sequence gaps).
    duplicates : int
        Packets with the sequence number of the previous one (ignored).
    stale : int
        Packets older than the previous one (ignored).
    scans : int
        Complete scans produced.
    """

    packets: int
    dropped_packets: int
    duplicates: int
    stale: int
    scans: int


class PacketAssembler:
    """Scan packets -> blocks of complete scans in volts; pure.

    Parameters
    ----------
    single_ended : sequence of bool
        Input mode of each channel of the scan list.
    ranges_v : sequence of float
        Range of each channel, +/- V.
    scale, offset_v : sequence of float, optional
        User calibration per channel (``v = scale * v + offset``).

    Notes
    -----
    Sequence numbers are unwrapped modulo 65536 (a step of 1-32767 is forward). A gap
    discards the scan that the missing packet cut and resumes at the next complete scan: the
    returned block then starts at a later index, which is how the loss reaches the caller.
    """

    def __init__(
        self,
        single_ended: Sequence[bool],
        ranges_v: Sequence[float],
        scale: Sequence[float] | None = None,
        offset_v: Sequence[float] | None = None,
    ) -> None:
        n = len(single_ended)
        if n < 1 or len(ranges_v) != n:
            raise ValueError("single_ended and ranges_v must have one entry per channel")
        self._n = n
        self._se = np.asarray(single_ended, dtype=bool)
        self._range = np.asarray(ranges_v, dtype=np.float64)
        self._scale = np.ones(n) if scale is None else np.asarray(scale, dtype=np.float64)
        self._offset = np.zeros(n) if offset_v is None else np.asarray(offset_v, dtype=np.float64)
        self._last16: int | None = None
        self._useq = -1
        self._partial = np.empty(0)
        self._partial_start = 0  # flat conversion index of _partial[0]
        self._packets = self._dropped = self._dups = self._stale = self._scans = 0

    @property
    def channels(self) -> int:
        """Channels per scan."""
        return self._n

    @property
    def stats(self) -> AssemblerStats:
        """Counters so far."""
        return AssemblerStats(self._packets, self._dropped, self._dups, self._stale, self._scans)

    @property
    def last_conversion_index(self) -> float:
        """Scan index (fractional) of the last conversion of the newest packet; -1 before any."""
        if self._useq < 0:
            return -1.0
        return ((self._useq + 1) * SAMPLES_PER_PACKET - 1) / self._n

    def feed(self, packet: bytes | bytearray | memoryview) -> list[tuple[int, NDArray[np.float64]]]:
        """Decode one packet.

        Parameters
        ----------
        packet : bytes
            64 bytes from a scan endpoint.

        Returns
        -------
        list of (int, ndarray)
            Zero or one ``(first scan index, volts[channels, scans])``; successive blocks are
            contiguous unless packets were lost.
        """
        seq16, raw = decode_packet(packet)
        if self._last16 is None:
            useq = seq16
        else:
            d = (seq16 - self._last16) % _SEQ_MOD
            if d == 0:
                self._dups += 1
                return []
            if d >= _SEQ_MOD // 2:
                self._stale += 1
                return []
            useq = self._useq + d
        self._packets += 1
        expected = self._useq + 1
        if self._last16 is not None and useq != expected:
            self._dropped += useq - expected
        self._last16 = seq16
        self._useq = useq
        n = self._n
        flat0 = useq * SAMPLES_PER_PACKET
        pos = (flat0 + np.arange(SAMPLES_PER_PACKET)) % n
        counts = raw_to_counts(raw, self._se[pos])
        volts = counts_to_volts(counts, self._range[pos]) * self._scale[pos] + self._offset[pos]
        if self._partial.size and self._partial_start + self._partial.size == flat0:
            data = np.concatenate((self._partial, volts))
            start = self._partial_start
        else:
            data, start = volts, flat0
        skip = (-start) % n
        data = data[skip:]
        start += skip
        m = (data.size // n) * n
        self._partial = data[m:]
        self._partial_start = start + m
        if m == 0:
            return []
        self._scans += m // n
        return [(start // n, np.ascontiguousarray(data[:m].reshape(-1, n).T))]


# --------------------------------------------------------------------------- the backend


def _import_usb1() -> Any:
    try:
        import usb1  # lazy: optional; importing it loads libusb-1.0, which may be missing
    except (ImportError, OSError):
        raise DeviceError(_MISSING) from None
    return usb1


class Pmd1208fsDaq(DaqBackend):
    """The USB-1208FS (PMD-1208FS) as a :class:`~datas.drivers.daq.DaqBackend`.

    Parameters
    ----------
    pacing : {"conversion", "scan"}, default "conversion"
        What the pacer times (module docstring): each conversion (timer at ``rate x
        channels``), or each scan (timer at ``rate``).
    usb_timeout_ms : int, default 500
        Timeout of each USB read, ms (a timeout is retried; only errors end the scan).

    Notes
    -----
    :attr:`DaqConfig.device` selects a device by USB serial number; the first 09db:0082
    found otherwise. The device is claimed (all four interfaces, the kernel's HID driver
    detached) from :meth:`open` to :meth:`close`.
    """

    name: ClassVar[str] = "pmd1208fs"

    def __init__(
        self, *, pacing: Literal["conversion", "scan"] = "conversion", usb_timeout_ms: int = 500
    ) -> None:
        super().__init__()
        if pacing not in ("conversion", "scan"):
            raise ConfigError(f"pacing must be 'conversion' or 'scan', got {pacing!r}")
        self._pacing = pacing
        self._timeout_ms = int(usb_timeout_ms)
        self._usb1: Any = None
        self._ctx: Any = None
        self._handle: Any = None
        self._claimed: list[int] = []
        self._entries: list[tuple[int, int]] = []
        self._timer: tuple[int, int] = (0, 0)
        self._assembler: PacketAssembler | None = None
        self._queue: queue.Queue[tuple[int, bytes]] | None = None
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._error: BaseException | None = None
        self._pending: list[tuple[int, NDArray[np.float64], tuple[float, int]]] = []

    # ----------------------------------------------------------------- device access

    def _send(self, report: bytes) -> None:
        rt, req = _HID_SET_REPORT
        try:
            self._handle.controlWrite(rt, req, 0x0200 | report[0], 0, report, timeout=5000)
        except self._usb1.USBError as e:
            raise DeviceError(f"USB-1208FS: command 0x{report[0]:02x} failed: {e}") from None

    def _find(self, serial: str | None) -> Any:
        usb1 = self._usb1
        for dev in self._ctx.getDeviceIterator(skip_on_error=True):
            if (dev.getVendorID(), dev.getProductID()) != (VENDOR_ID, PRODUCT_ID):
                continue
            try:
                handle = dev.open()
            except usb1.USBErrorAccess:
                raise DeviceError(
                    "PMD-1208FS (USB 09db:0082) found but permission denied: add a udev rule "
                    '(SUBSYSTEM=="usb", ATTR{idVendor}=="09db", MODE="0666") or run as root'
                ) from None
            except usb1.USBError as e:
                raise DeviceError(f"PMD-1208FS (USB 09db:0082) cannot be opened: {e}") from None
            if serial is None:
                return handle
            try:
                sn = handle.getSerialNumber()
            except usb1.USBError:
                sn = None
            if sn == serial:
                return handle
            handle.close()
        which = "" if serial is None else f" with serial {serial}"
        raise DeviceError(f"PMD-1208FS (USB 09db:0082){which} not found")

    def _open(self, config: DaqConfig) -> float:
        entries = queue_entries(config)
        n = len(entries)
        per = n if self._pacing == "conversion" else 1
        prescale, preload, actual = timer_settings(config.rate_hz * per)
        self._usb1 = _import_usb1()
        try:
            self._ctx = self._usb1.USBContext()
            if hasattr(self._ctx, "open"):
                self._ctx.open()
            self._handle = self._find(config.device)
            try:
                self._handle.setAutoDetachKernelDriver(True)
            except self._usb1.USBError:
                pass  # not supported on this platform
            for i in range(4):
                try:
                    self._handle.claimInterface(i)
                except self._usb1.USBError as e:
                    raise DeviceError(f"USB-1208FS: cannot claim interface {i}: {e}") from None
                self._claimed.append(i)
            self._send(bytes([AIN_STOP]))
            self._send(bytes([SET_SYNC, 0]))  # master: internal pacer
            self._send(load_queue_report(entries))
        except BaseException:
            self._release()
            raise
        self._entries = entries
        self._timer = (prescale, preload)
        return actual / per

    def channel_offsets(self) -> tuple[float, ...]:
        """Row ``j`` is converted ``j / channels`` of a scan period after row 0 (unverified)."""
        n = len(self.config.channels)
        if self._pacing == "scan":
            return (0.0,) * n
        return tuple(j / n for j in range(n))

    def _start(self) -> None:
        cfg = self.config
        self._assembler = PacketAssembler(
            [c.mode == "single_ended" for c in cfg.channels],
            [c.range_v for c in cfg.channels],
            [c.scale for c in cfg.channels],
            [c.offset_v for c in cfg.channels],
        )
        self._queue = queue.Queue(maxsize=cfg.queue_blocks)
        self._pending = []
        self._error = None
        self._halt.clear()
        chans = [ch for ch, _ in self._entries]
        self._send(ain_scan_report(min(chans), max(chans), 0, *self._timer, options=AIN_GAIN_QUEUE))
        self._thread = threading.Thread(target=self._reader, name="pmd1208fs-reader", daemon=True)
        self._thread.start()

    def _reader(self) -> None:
        usb1 = self._usb1
        q = self._queue
        assert q is not None
        k = 0
        while not self._halt.is_set():
            ep = SCAN_ENDPOINTS[k % 3]
            try:
                data = self._handle.interruptRead(ep, PACKET_BYTES, timeout=self._timeout_ms)
            except usb1.USBErrorTimeout:
                continue
            except usb1.USBError as e:
                if not self._halt.is_set():
                    self._error = e
                break
            arrival = time.monotonic_ns()
            k += 1
            try:
                q.put_nowait((arrival, bytes(data)))
            except queue.Full:
                self._count_overrun()

    def _contiguous(self) -> tuple[int, bool]:
        """Scans pending from the first piece on without a gap, and whether a gap follows."""
        total = 0
        nxt = None
        for first, v, _ in self._pending:
            if nxt is not None and first != nxt:
                return total, True
            total += v.shape[1]
            nxt = first + v.shape[1]
        return total, False

    def _read(
        self, timeout: float | None
    ) -> tuple[int, NDArray[np.float64], tuple[float, int] | None]:
        cfg = self.config
        q = self._queue
        asm = self._assembler
        assert q is not None and asm is not None
        deadline = None if timeout is None else time.monotonic() + timeout
        want = cfg.block_len

        while True:
            avail, gap = self._contiguous()
            if avail >= want or gap:
                break  # a full block, or a gap: return what precedes it now
            if self._error is not None and q.empty():
                e, self._error = self._error, None
                raise DeviceError(f"USB-1208FS: scan read failed: {e}")
            try:
                if deadline is None:
                    arrival, packet = q.get()
                else:
                    arrival, packet = q.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            for first, volts in asm.feed(packet):
                self._pending.append((first, volts, (asm.last_conversion_index, arrival)))
        if not self._pending:
            return 0, np.empty((len(cfg.channels), 0)), None
        parts = [self._pending.pop(0)]
        while self._pending and self._pending[0][0] == parts[-1][0] + parts[-1][1].shape[1]:
            parts.append(self._pending.pop(0))
        volts = np.concatenate([p[1] for p in parts], axis=1)
        return parts[0][0], volts, parts[-1][2]

    def _stop(self) -> None:
        self._halt.set()
        try:
            if self._handle is not None:
                self._send(bytes([AIN_STOP]))
        finally:
            if self._thread is not None:
                self._thread.join(timeout=2 * self._timeout_ms / 1000 + 1.0)
                self._thread = None

    def _release(self) -> None:
        if self._handle is not None:
            for i in reversed(self._claimed):
                with contextlib.suppress(Exception):  # best effort on the way out
                    self._handle.releaseInterface(i)
            self._claimed = []
            with contextlib.suppress(Exception):
                self._handle.close()
            self._handle = None
        if self._ctx is not None:
            close = getattr(self._ctx, "close", None) or getattr(self._ctx, "exit", None)
            if close is not None:
                close()
            self._ctx = None

    def _close(self) -> None:
        self._release()

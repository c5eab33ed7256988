"""MCC devices through Measurement Computing's ``uldaq`` (USB-1208FS-Plus, USB-1608G, ...).

MCC's Universal Library for Linux (``uldaq``: the C library ``libuldaq`` and its Python
binding, pip ``uldaq``) drives most current MCC devices, including the USB-1208FS-Plus, the
successor of the DATAS PMD-1208FS. It does **not** drive the original USB-1208FS (09db:0082):
use :mod:`datas.drivers.pmd1208fs` for that one.

How the scan is run
-------------------
``open`` finds the device (``get_daq_device_inventory``; :attr:`DaqConfig.device` matches a
unique id, i.e. the serial number, or a product-name substring), connects it, loads the
channel list into the AI queue (``a_in_load_queue``: one ``AiQueueElement`` per channel, with
its input mode and range) and allocates a circular buffer of ``buffer_s`` seconds.
``start_scan`` runs ``a_in_scan`` with ``ScanOption.CONTINUOUS`` (the library fills the buffer
from its own thread); :meth:`read_block` polls ``get_scan_status`` and copies the new scans
out (``TransferStatus.current_scan_count`` counts scans since the start). A reader that falls
more than the buffer behind loses data: the block index then jumps, and it is counted as an
overrun. No thread is started here.

Unverified without hardware: that loading a queue makes ``a_in_scan`` ignore its channel,
mode and range arguments (MCC's documentation says so for queue-capable devices), and the
inter-channel timing (:meth:`UldaqDaq.channel_offsets` assumes evenly spread conversions).
"""

from __future__ import annotations

import math
import time
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from datas.drivers.daq import DaqBackend, DaqConfig
from datas.errors import ConfigError, DeviceError

__all__ = ["RANGE_NAMES", "UldaqDaq"]

_MISSING = (
    "uldaq (pip) / libuldaq (MCC's Universal Library for Linux, github.com/mccdaq/uldaq) is not "
    "installed: the uldaq backend is unavailable; use --daq fake (or --daq pmd1208fs for the "
    "original USB-1208FS)"
)

#: +/- range, V -> name of the ``uldaq.Range`` member.
RANGE_NAMES: dict[float, str] = {
    60.0: "BIP60VOLTS",
    30.0: "BIP30VOLTS",
    20.0: "BIP20VOLTS",
    15.0: "BIP15VOLTS",
    10.0: "BIP10VOLTS",
    5.0: "BIP5VOLTS",
    4.0: "BIP4VOLTS",
    2.5: "BIP2PT5VOLTS",
    2.0: "BIP2VOLTS",
    1.25: "BIP1PT25VOLTS",
    1.0: "BIP1VOLTS",
    0.625: "BIPPT625VOLTS",
    0.5: "BIPPT5VOLTS",
    0.25: "BIPPT25VOLTS",
    0.2: "BIPPT2VOLTS",
    0.1: "BIPPT1VOLTS",
}


def _import_uldaq() -> Any:
    try:
        import uldaq  # lazy: optional; importing it loads libuldaq, which may be missing
    except (ImportError, OSError):
        raise DeviceError(_MISSING) from None
    return uldaq


class UldaqDaq(DaqBackend):
    """An MCC device through ``uldaq`` as a :class:`~datas.drivers.daq.DaqBackend`.

    Parameters
    ----------
    buffer_s : float, default 10.0
        Length of the circular scan buffer, s.
    poll_s : float, default 0.005
        Polling interval of :meth:`read_block` while waiting, s.
    """

    name: ClassVar[str] = "uldaq"

    def __init__(self, *, buffer_s: float = 10.0, poll_s: float = 0.005) -> None:
        super().__init__()
        if not (isinstance(buffer_s, int | float) and math.isfinite(buffer_s) and buffer_s > 0):
            raise ConfigError(f"buffer_s must be a finite number > 0, got {buffer_s!r}")
        self._buffer_s = float(buffer_s)
        self._poll_s = float(poll_s)
        self._ul: Any = None
        self._device: Any = None
        self._ai: Any = None
        self._buf: Any = None
        self._spc = 0
        self._consumed = 0
        self._queue: list[Any] = []

    def _find(self, want: str | None) -> Any:
        ul = self._ul
        try:
            inventory = ul.get_daq_device_inventory(ul.InterfaceType.ANY)
        except ul.ULException as e:
            raise DeviceError(f"uldaq: cannot list devices: {e}") from None
        for d in inventory:
            if want is None or want == d.unique_id or want.lower() in d.product_name.lower():
                return d
        which = "an MCC DAQ device" if want is None else f"MCC DAQ device {want!r}"
        found = ", ".join(f"{d.product_name} ({d.unique_id})" for d in inventory) or "none"
        raise DeviceError(f"uldaq: {which} not found (found: {found})")

    def _open(self, config: DaqConfig) -> float:
        self._ul = ul = _import_uldaq()
        descriptor = self._find(config.device)
        try:
            self._device = ul.DaqDevice(descriptor)
            self._ai = self._device.get_ai_device()
            if self._ai is None:
                raise DeviceError(f"uldaq: {descriptor.product_name} has no analog input")
            info = self._ai.get_info()
            if not info.has_pacer():
                raise DeviceError(f"uldaq: {descriptor.product_name} has no hardware pacer")
            self._device.connect()
            elements = []
            for ch in config.channels:
                mode = (
                    ul.AiInputMode.SINGLE_ENDED
                    if ch.mode == "single_ended"
                    else ul.AiInputMode.DIFFERENTIAL
                )
                rname = next(
                    (n for r, n in RANGE_NAMES.items() if math.isclose(r, ch.range_v)), None
                )
                rng = getattr(ul.Range, rname, None) if rname else None
                if rng is None or rng not in info.get_ranges(mode):
                    have = ", ".join(r.name for r in info.get_ranges(mode))
                    raise ConfigError(
                        f"{ch.name}: {descriptor.product_name} has no +/-{ch.range_v} V range in "
                        f"{ch.mode} mode (has {have})"
                    )
                if ch.channel >= info.get_num_chans_by_mode(mode):
                    raise ConfigError(
                        f"{ch.name}: {descriptor.product_name} has no {ch.mode} channel "
                        f"{ch.channel}"
                    )
                e = ul.AiQueueElement()
                e.channel = ch.channel
                e.input_mode = mode
                e.range = rng
                elements.append(e)
            if info.get_queue_types():
                self._ai.a_in_load_queue(elements)
            else:
                chans = [c.channel for c in config.channels]
                contiguous = chans == list(range(chans[0], chans[0] + len(chans)))
                if not contiguous or len({(c.mode, c.range_v) for c in config.channels}) > 1:
                    raise ConfigError(
                        f"{descriptor.product_name} has no channel queue: the channels must be "
                        "contiguous, with one mode and range"
                    )
            self._queue = elements
        except ul.ULException as e:
            self._release()
            raise DeviceError(f"uldaq: {descriptor.product_name}: {e}") from None
        except BaseException:
            self._release()
            raise
        self._spc = max(2 * config.block_len, round(self._buffer_s * config.rate_hz))
        self._buf = ul.create_float_buffer(len(config.channels), self._spc)
        return config.rate_hz  # the actual rate is known once the scan starts

    def channel_offsets(self) -> tuple[float, ...]:
        """Assumed ``j / channels`` (conversions spread evenly over the scan; unverified)."""
        n = len(self.config.channels)
        return tuple(j / n for j in range(n))

    def _start(self) -> None:
        ul = self._ul
        cfg = self.config
        first = self._queue[0]
        try:
            rate = self._ai.a_in_scan(
                cfg.channels[0].channel,
                cfg.channels[-1].channel,
                first.input_mode,
                first.range,
                self._spc,
                cfg.rate_hz,
                ul.ScanOption.CONTINUOUS,
                ul.AInScanFlag.DEFAULT,
                self._buf,
            )
        except ul.ULException as e:
            raise DeviceError(f"uldaq: scan start failed: {e}") from None
        self._rate_hz = float(rate)
        self._consumed = 0

    def _read(
        self, timeout: float | None
    ) -> tuple[int, NDArray[np.float64], tuple[float, int] | None]:
        ul = self._ul
        cfg = self.config
        nch = len(cfg.channels)
        want = cfg.block_len
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                status, xfer = self._ai.get_scan_status()
            except ul.ULException as e:
                raise DeviceError(f"uldaq: scan status failed: {e}") from None
            arrival = time.monotonic_ns()
            total = int(xfer.current_scan_count)
            if total - self._consumed >= want:
                break
            if status != ul.ScanStatus.RUNNING:
                raise DeviceError("uldaq: the scan stopped (device error or disconnect)")
            if deadline is not None and time.monotonic() >= deadline:
                break
            time.sleep(self._poll_s)
        new = total - self._consumed
        if new <= 0:
            return self._consumed, np.empty((nch, 0)), None
        if new > self._spc:  # overwritten before we read it
            self._count_overrun()
            self._consumed = total - self._spc + 1
            new = total - self._consumed
        start = self._consumed
        idx = (np.arange(start, total) % self._spc)[:, None] * nch + np.arange(nch)
        flat = np.ctypeslib.as_array(self._buf)
        volts = flat[idx].T.astype(np.float64)
        scale = np.array([c.scale for c in cfg.channels])[:, None]
        offset = np.array([c.offset_v for c in cfg.channels])[:, None]
        self._consumed = total
        return start, volts * scale + offset, (float(total - 1), arrival)

    def _stop(self) -> None:
        if self._ai is not None:
            try:
                self._ai.scan_stop()
            except self._ul.ULException as e:
                raise DeviceError(f"uldaq: scan stop failed: {e}") from None

    def _release(self) -> None:
        dev = self._device
        self._device = self._ai = None
        if dev is not None:
            try:
                if dev.is_connected():
                    dev.disconnect()
            finally:
                dev.release()

    def _close(self) -> None:
        self._release()

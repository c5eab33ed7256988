"""Byte sources behind one small shape: ``read`` / ``write`` / ``close``.

Serial ports and TCP links are opened with pyserial's own URLs (:func:`serial.serial_for_url`):
a device path (``/dev/ttyS0``, opened 8N1 at the configured baud, 115200 by default),
``socket://host:port`` (a SeriaLan port), ``rfc2217://host:port``, ``loop://`` (in memory,
for tests), ``spy://`` (wraps a port and logs its traffic). This module adds only what pyserial
lacks for a recorder:

* :meth:`SerialTransport.read` returns as soon as *any* bytes are there (up to ``size``),
  waiting at most ``timeout`` for the first one. pyserial's ``read(n)`` waits until ``n``
  bytes came or the timeout ran out, which would stamp every chunk up to a timeout late;
  reading byte by byte is too slow at 115200 baud.
* A link that went away (USB unplugged, TCP connection closed, pty master closed) raises
  :class:`LinkLostError` from ``read`` or ``write``, one exception type whatever the backend.
* ``socket://`` keeps the bytes that arrive while the connection is being opened: pyserial's
  own ``open`` empties the input buffer once connected, which throws away what a SeriaLan
  (or the load cell behind it, which streams as soon as the link is up) sent in that moment.

A silent link (a half-open WLAN connection) cannot be told from a quiet one here: the
recorder's watchdog decides that.

Examples
--------
>>> t = open_transport("loop://", timeout=0.01)
>>> t.write(b"LOG COM1 BESTPOSB ONTIME 0.1\\r\\n")
30
>>> t.read(4096)
b'LOG COM1 BESTPOSB ONTIME 0.1\\r\\n'
>>> t.read(4096)
b''
>>> t.close()
"""

from __future__ import annotations

import re
import select
from typing import Any, Protocol, runtime_checkable

import serial
from serial.urlhandler.protocol_socket import Serial as _PyserialSocket

from datas.errors import DeviceError

__all__ = [
    "DEFAULT_BAUD",
    "KNOWN_SCHEMES",
    "LinkLostError",
    "SerialTransport",
    "Transport",
    "open_transport",
    "url_kind",
]

#: Baud rate of the DATAS receivers and the SeriaLan ports (paper, Section II.B).
DEFAULT_BAUD = 115200

#: URL schemes pyserial knows (``serial.protocol_handler_packages``: ``serial.urlhandler``).
KNOWN_SCHEMES = ("socket", "rfc2217", "loop", "spy", "alt", "hwgrep", "cp2110")

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")


class LinkLostError(DeviceError):
    """The byte source went away (unplugged, connection closed, port error)."""


@runtime_checkable
class Transport(Protocol):
    """What the recorder needs of a byte source.

    ``read(size)`` returns the bytes available now (at most ``size``), waiting up to the
    transport's timeout for the first one, and ``b""`` when none came; ``write(data)`` sends
    bytes and returns how many; ``close()`` is idempotent. ``read`` and ``write`` raise
    :class:`LinkLostError` when the source is gone.
    """

    def read(self, size: int = 4096) -> bytes: ...

    def write(self, data: bytes) -> int: ...

    def close(self) -> None: ...


def url_kind(url: str) -> str:
    """What kind of link a pyserial URL names.

    Parameters
    ----------
    url : str
        A device path or ``scheme://...``.

    Returns
    -------
    str
        ``"serial"`` for a device path (or ``rfc2217://``, a serial port on a network),
        ``"tcp"`` for ``socket://``, else the scheme (``"loop"``, ``"spy"``...).

    Examples
    --------
    >>> url_kind("/dev/ttyS0"), url_kind("socket://10.0.0.2:10001"), url_kind("loop://")
    ('serial', 'tcp', 'loop')
    """
    m = _SCHEME.match(url)
    if m is None:
        return "serial"
    scheme = m.group(1).lower()
    return {"socket": "tcp", "rfc2217": "serial"}.get(scheme, scheme)


class SerialTransport:
    """A pyserial port as a :class:`Transport`.

    Parameters
    ----------
    port : serial.SerialBase
        An open pyserial port (any URL handler). Its ``timeout`` is set to 0: waiting is done
        here, with ``select`` on its file descriptor when it has one.
    timeout : float
        Longest wait of :meth:`read` for the first byte, s.
    """

    def __init__(self, port: Any, timeout: float = 0.05) -> None:
        if not timeout >= 0:
            raise ValueError(f"timeout must be >= 0 s, got {timeout!r}")
        self._port = port
        self._timeout = float(timeout)
        self._fd: int | None
        try:
            self._fd = int(port.fileno())
        except (AttributeError, OSError, ValueError, TypeError, serial.SerialException):
            self._fd = None
        if self._fd is not None:
            port.timeout = 0  # non-blocking reads; select() waits
        else:
            port.timeout = self._timeout
        self._closed = False

    @property
    def port(self) -> Any:
        """The pyserial port."""
        return self._port

    def read(self, size: int = 4096) -> bytes:
        """The bytes available now, at most `size`, waiting up to the timeout for the first.

        Raises
        ------
        LinkLostError
            The port or connection is gone.
        """
        if self._closed:
            raise LinkLostError("transport is closed")
        try:
            if self._fd is not None:
                ready, _, _ = select.select([self._fd], [], [], self._timeout)
                if not ready:
                    return b""
                return bytes(self._port.read(size))
            first = bytes(self._port.read(1))
            if not first:
                return b""
            n = min(int(self._port.in_waiting), size - 1)
            return first + bytes(self._port.read(n)) if n > 0 else first
        except (serial.SerialException, OSError, ValueError) as e:
            raise LinkLostError(str(e) or type(e).__name__) from None

    def write(self, data: bytes) -> int:
        """Send `data`; return the number of bytes written.

        Raises
        ------
        LinkLostError
            The port or connection is gone, or the write timed out.
        """
        if self._closed:
            raise LinkLostError("transport is closed")
        try:
            n = self._port.write(bytes(data))
            return len(data) if n is None else int(n)
        except (serial.SerialException, OSError, ValueError) as e:
            raise LinkLostError(str(e) or type(e).__name__) from None

    def close(self) -> None:
        """Close the port (idempotent, never raises)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._port.close()
        except Exception:  # noqa: BLE001 - a port that is already gone may fail to close
            pass

    def __enter__(self) -> SerialTransport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _KeepingSocket(_PyserialSocket):
    """pyserial's ``socket://`` port, without the input flush at the end of ``open``: the
    bytes a device sends as soon as the connection is up are not thrown away."""

    _opening = False

    def open(self) -> None:
        self._opening = True
        try:
            super().open()
        finally:
            self._opening = False

    def reset_input_buffer(self) -> None:
        if not self._opening:
            super().reset_input_buffer()


def _serial_for_url(url: str, **kwargs: Any) -> Any:
    if url.lower().startswith("socket://"):
        kwargs.pop("exclusive", None)
        return _KeepingSocket(url, **kwargs)
    return serial.serial_for_url(url, **kwargs)


def open_transport(
    url: str,
    *,
    baud: int = DEFAULT_BAUD,
    timeout: float = 0.05,
    write_timeout: float = 1.0,
    exclusive: bool = True,
) -> SerialTransport:
    """Open a byte source by its pyserial URL.

    Parameters
    ----------
    url : str
        A device path (opened 8N1 at `baud`), ``socket://host:port``, ``rfc2217://host:port``,
        ``loop://``... (:data:`KNOWN_SCHEMES`).
    baud : int
        Line rate of a serial port, bit/s (ignored by ``socket://``).
    timeout : float
        Longest wait of a read for its first byte, s.
    write_timeout : float
        Longest wait of a write, s.
    exclusive : bool
        Lock a device path against a second opener (POSIX ``flock``).

    Returns
    -------
    SerialTransport

    Raises
    ------
    DeviceError
        The URL cannot be opened (one line naming it and the reason).
    """
    if not isinstance(url, str) or not url:
        raise DeviceError(f"not a port or URL: {url!r}")
    kwargs: dict[str, Any] = {
        "baudrate": int(baud),
        "bytesize": serial.EIGHTBITS,
        "parity": serial.PARITY_NONE,
        "stopbits": serial.STOPBITS_ONE,
        "timeout": timeout,
        "write_timeout": write_timeout,
    }
    if _SCHEME.match(url) is None and exclusive:
        kwargs["exclusive"] = True
    try:
        port = _serial_for_url(url, **kwargs)
    except (serial.SerialException, OSError, ValueError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        reason = re.sub(
            r"^could not open port .*?: (\[Errno \d+\] )?", "", reason, flags=re.IGNORECASE
        )
        reason = re.sub(r": '[^']*'$", "", reason)
        raise DeviceError(f"{url}: cannot open: {reason}") from None
    return SerialTransport(port, timeout=timeout)

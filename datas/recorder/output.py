"""The flight file's bytes on the disk: a stream that survives the disk filling up.

The recorder writes its flight file through an :class:`OutputFile` (the stream under
:class:`~datas.flight.FlightWriter`), which:

* keeps a *reserve* beside the file (``.NAME.mcap.reserve``, ``output.reserve_mb``, 8 MB by
  default), allocated when recording starts. When a write fails because the disk is full
  (``ENOSPC``, or ``EDQUOT``: over quota), the reserve is deleted and the write tried again:
  it then succeeds, :attr:`OutputFile.full` says why, and the writer thread stops recording
  and closes the file properly (the chunk in progress, the summary and the footer fit in the
  reserve): ``datas check`` passes and everything written before is kept;
* if a write still fails (no reserve, or not enough), undoes the part of that write that
  reached the disk, so that the file ends at the last whole record: ``read_flight`` reads it
  (``truncated``) and ``datas recover`` gives a complete copy; the stream refuses any further
  write;
* fsyncs on :meth:`OutputFile.flush` (the writer flushes a chunk every ``flush_interval_s``).

The file system is behind :class:`Disk`, so that a test (or ``datas replay --faults
diskfull:host@S``) can fill it up: :class:`EmulatedDisk`.
"""

from __future__ import annotations

import errno
import os
import threading
from pathlib import Path

from datas.errors import DatasError

__all__ = ["DEFAULT_RESERVE_BYTES", "Disk", "EmulatedDisk", "OutputError", "OutputFile"]

#: Room kept beside the flight file to close it when the disk fills up.
DEFAULT_RESERVE_BYTES = 8 * 1024 * 1024
_FULL = (errno.ENOSPC, errno.EDQUOT)


class OutputError(DatasError):
    """The flight file could not be written (the disk is full, or failed): recording stopped."""


class Disk:
    """The file system under a flight file: the few calls :class:`OutputFile` makes."""

    def open(self, path: Path) -> int:
        return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)

    def write(self, fd: int, data: memoryview) -> int:
        return os.write(fd, data)

    def reserve(self, path: Path, nbytes: int) -> None:
        """Create `path` holding `nbytes` of disk space."""
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            try:
                os.posix_fallocate(fd, 0, nbytes)
            except (AttributeError, OSError) as e:  # no fallocate here: write zeros
                if isinstance(e, OSError) and e.errno in _FULL:
                    raise
                block = bytes(1024 * 1024)
                left = nbytes
                while left > 0:
                    left -= os.write(fd, block[: min(left, len(block))])
            os.fsync(fd)
        finally:
            os.close(fd)

    def release(self, path: Path, nbytes: int) -> None:
        """Give back a reserve (delete it)."""
        path.unlink(missing_ok=True)


class EmulatedDisk(Disk):
    """A disk that fills up: writes beyond ``capacity`` bytes fail with ``ENOSPC``.

    Bytes written through it (and reserves) count against the capacity; a released reserve
    gives its room back. ``capacity=None`` is unlimited until :meth:`fill` (what ``datas
    replay --faults diskfull:host@S`` does at S).

    Examples
    --------
    >>> import tempfile
    >>> d = EmulatedDisk(capacity=10)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = OutputFile(Path(tmp) / "x.mcap", reserve_bytes=0, disk=d)
    ...     out.write(b"12345678")
    ...     try:
    ...         out.write(b"abcd")  # 2 bytes fit: undone, the file ends at the last write
    ...     except OSError as e:
    ...         print(errno.errorcode[e.errno], out.tell(), (Path(tmp) / "x.mcap").stat().st_size)
    ...     out.close()
    8
    ENOSPC 8 8
    """

    def __init__(self, capacity: int | None = None) -> None:
        self.capacity = capacity
        self.used = 0
        self.refused = 0  # writes refused for lack of room
        self._lock = threading.Lock()

    def fill(self) -> None:
        """The disk is full from now on: no room beyond what is used."""
        with self._lock:
            self.capacity = self.used

    def _room(self) -> int | None:
        return None if self.capacity is None else max(0, self.capacity - self.used)

    def write(self, fd: int, data: memoryview) -> int:
        with self._lock:
            room = self._room()
            n = len(data) if room is None else min(len(data), room)
            if n == 0 and len(data):
                self.refused += 1
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            n = os.write(fd, data[:n])
            self.used += n
            return n

    def reserve(self, path: Path, nbytes: int) -> None:
        with self._lock:
            room = self._room()
            if room is not None and room < nbytes:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            self.used += nbytes
        path.write_bytes(b"")  # the room is accounted here, not taken on the real disk

    def release(self, path: Path, nbytes: int) -> None:
        path.unlink(missing_ok=True)
        with self._lock:
            self.used -= nbytes


class OutputFile:
    """A binary stream on a file that keeps a reserve for closing it when the disk is full.

    Parameters
    ----------
    path : Path
        The flight file (created, or emptied).
    reserve_bytes : int
        Room to keep beside it (0: none).
    disk : Disk, optional
        The file system (default: the real one).

    Attributes
    ----------
    full : OSError or None
        The error of the write that found the disk full (the reserve was then used).
    reserve_error : str or None
        Why no reserve could be made at the start (the disk was already full), if so.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        reserve_bytes: int = DEFAULT_RESERVE_BYTES,
        disk: Disk | None = None,
    ) -> None:
        self.path = Path(path)
        self._disk = disk or Disk()
        try:
            self._fd: int | None = self._disk.open(self.path)
        except OSError as e:
            raise OutputError(f"{self.path}: cannot create the flight file: {e.strerror}") from None
        self._pos = 0
        self._broken: OSError | None = None
        self.full: OSError | None = None
        self.reserve_error: str | None = None
        self._reserve: Path | None = None
        self._reserve_bytes = int(reserve_bytes)
        if self._reserve_bytes > 0:
            r = self.path.with_name(f".{self.path.name}.reserve")
            try:
                self._disk.reserve(r, self._reserve_bytes)
                self._reserve = r
            except OSError as e:
                r.unlink(missing_ok=True)
                self.reserve_error = e.strerror or str(e)

    @property
    def reserved(self) -> bool:
        """Whether the reserve is still held."""
        return self._reserve is not None

    def _release(self) -> bool:
        r, self._reserve = self._reserve, None
        if r is None:
            return False
        try:
            self._disk.release(r, self._reserve_bytes)
        except OSError:
            return False
        return True

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Write all of `data`, or raise ``OSError`` having written none of it."""
        if self._broken is not None:
            raise OSError(self._broken.errno, f"the flight file is unusable: {self._broken}")
        if self._fd is None:
            raise ValueError("write to a closed OutputFile")
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            try:
                done += self._disk.write(self._fd, view[done:])
            except InterruptedError:
                continue
            except OSError as e:
                if e.errno in _FULL and self._release():
                    self.full = self.full or e
                    continue
                if done:  # undo the part written: the file ends at the last whole write
                    try:
                        os.ftruncate(self._fd, self._pos)
                        os.lseek(self._fd, self._pos, os.SEEK_SET)
                    except OSError:
                        pass
                self._broken = e
                raise
        self._pos += len(view)
        return len(view)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Push what was written to the disk (fsync)."""
        if self._fd is not None and self._broken is None:
            os.fsync(self._fd)

    def fileno(self) -> int:
        if self._fd is None:
            raise ValueError("closed OutputFile")
        return self._fd

    @property
    def closed(self) -> bool:
        return self._fd is None

    def close(self) -> None:
        """Close the file and give back the reserve (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                if self._broken is None:
                    os.fsync(fd)
            except OSError:
                pass
            os.close(fd)
        self._release()

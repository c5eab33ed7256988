"""Operator events: ``datas event tether_length 30`` from another shell, into ``/events``.

Nothing listens on a network port. A running recorder keeps, in its flight's folder:

* ``datas-recorder.json`` - who is recording there: pid, flight file, spool file, start;
* ``datas-events.spool`` - the event spool: one JSON object per line, appended by
  :func:`send_event` with a single ``O_APPEND`` write (atomic for lines this short), read by
  the recorder (:class:`EventSpool`) from where it was when the recording started.

Each line holds the event and when it was typed, on the host's wall clock and its monotonic
clock (``CLOCK_MONOTONIC`` is one clock for every process of the host): the recorder stamps
the event at that instant with the disciplined clock, like any host-stamped reading.

Event kinds (flight-format.md): ``tether_length`` (value: metres, > 0), ``winch`` (text:
``in``, ``out`` or ``stop``), ``note`` (text); any other lower-case kind with an optional
number or text.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from datas.errors import ConfigError, DatasError

__all__ = [
    "LOCK_NAME",
    "SPOOL_NAME",
    "EventSpool",
    "OperatorEvent",
    "RecorderLock",
    "find_recorder",
    "make_event",
    "remove_lock",
    "send_event",
    "write_lock",
]

SPOOL_NAME = "datas-events.spool"
LOCK_NAME = "datas-recorder.json"
_KIND = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
_WINCH = ("in", "out", "stop")


@dataclass(frozen=True)
class OperatorEvent:
    """One operator event.

    Attributes
    ----------
    kind : str
        ``tether_length``, ``winch``, ``note``...
    value : float or None
        A number (metres for ``tether_length``).
    text : str
        Text (``in``/``out``/``stop`` for ``winch``).
    wall_ns : int
        Host wall clock when it was typed, POSIX ns.
    monotonic_ns : int
        Host ``CLOCK_MONOTONIC`` when it was typed, ns.
    """

    kind: str
    value: float | None
    text: str
    wall_ns: int
    monotonic_ns: int

    def payload(self) -> dict[str, Any]:
        """The ``datas.Event`` payload."""
        return {"kind": self.kind, "value": self.value, "text": self.text}


def make_event(
    kind: str, arg: str | float | None = None, text: str = "", *, now: bool = True
) -> OperatorEvent:
    """Check an event as an operator typed it and stamp it with the host clocks now.

    Parameters
    ----------
    kind : str
        Event kind.
    arg : str or float, optional
        ``tether_length``: the length, m; ``winch``: ``in``, ``out`` or ``stop``; other
        kinds: a number (value) or a word (text).
    text : str
        Extra text.
    now : bool
        Stamp with ``time.time_ns()`` and ``time.monotonic_ns()`` (else zeros).

    Returns
    -------
    OperatorEvent

    Raises
    ------
    ConfigError
        A bad kind or argument (one line).

    Examples
    --------
    >>> e = make_event("tether_length", "30")
    >>> e.kind, e.value, e.text
    ('tether_length', 30.0, '')
    >>> make_event("winch", "out").payload()
    {'kind': 'winch', 'value': None, 'text': 'out'}
    """
    if not isinstance(kind, str) or not _KIND.match(kind):
        raise ConfigError(
            f"event kind must be a lower-case word (tether_length, winch, note), got {kind!r}"
        )
    value: float | None = None
    words = text
    if kind == "tether_length":
        try:
            value = float(arg)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ConfigError(f"tether_length needs a length in metres, got {arg!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"tether_length must be a length > 0 m, got {arg!r}")
    elif kind == "winch":
        if arg not in _WINCH:
            raise ConfigError(f"winch needs in, out or stop, got {arg!r}")
        words = str(arg) if not text else f"{arg} {text}"
    elif arg is not None:
        try:
            value = float(arg)
            if not math.isfinite(value):
                raise ValueError
        except (TypeError, ValueError):
            value = None
            words = str(arg) if not text else f"{arg} {text}"
    wall, mono = (time.time_ns(), time.monotonic_ns()) if now else (0, 0)
    return OperatorEvent(kind, value, words, wall, mono)


@dataclass(frozen=True)
class RecorderLock:
    """``datas-recorder.json``: the recorder running in a folder."""

    pid: int
    flight: str
    spool: str
    started_wall_ns: int

    @property
    def alive(self) -> bool:
        """Whether its process still runs."""
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


def write_lock(folder: Path, flight: Path, spool: Path) -> Path:
    """Record the running recorder in `folder`; refuse if a live one is there.

    Raises
    ------
    DatasError
        Another recorder writes in this folder.
    """
    existing = find_recorder(folder)
    if existing is not None and existing.alive and existing.pid != os.getpid():
        raise DatasError(
            f"{folder}: a recorder already runs here (pid {existing.pid}, {existing.flight})"
        )
    lock = RecorderLock(os.getpid(), str(flight), str(spool), time.time_ns())
    path = folder / LOCK_NAME
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(asdict(lock)) + "\n")
    os.replace(tmp, path)
    return path


def remove_lock(folder: Path) -> None:
    """Remove the lock file if it is this process's."""
    lock = find_recorder(folder)
    if lock is not None and lock.pid == os.getpid():
        try:
            (folder / LOCK_NAME).unlink()
        except FileNotFoundError:
            pass


def find_recorder(folder: Path) -> RecorderLock | None:
    """The recorder that wrote `folder`'s lock file, if any (alive or not)."""
    try:
        data = json.loads((Path(folder) / LOCK_NAME).read_text())
        return RecorderLock(
            int(data["pid"]), str(data["flight"]), str(data["spool"]), int(data["started_wall_ns"])
        )
    except (OSError, ValueError, KeyError, TypeError):
        return None


def send_event(folder: str | os.PathLike[str], event: OperatorEvent) -> RecorderLock:
    """Append an event to the spool of the recorder running in `folder`.

    Returns
    -------
    RecorderLock
        The recorder that will record it.

    Raises
    ------
    DatasError
        No live recorder in `folder`, or the spool cannot be written.
    """
    folder = Path(folder)
    lock = find_recorder(folder)
    if lock is None:
        raise DatasError(f"{folder}: no recorder is running here (no {LOCK_NAME})")
    if not lock.alive:
        raise DatasError(f"{folder}: the recorder (pid {lock.pid}) is not running any more")
    line = (json.dumps(asdict(event), allow_nan=False) + "\n").encode()
    try:
        fd = os.open(lock.spool, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
        finally:
            os.close(fd)
    except OSError as e:
        raise DatasError(f"{lock.spool}: cannot append the event: {e.strerror}") from None
    return lock


class EventSpool:
    """The recorder's side of the spool: new complete lines since it was opened.

    Parameters
    ----------
    path : Path
        The spool file (created if absent).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.touch(exist_ok=True)
        self._offset = self.path.stat().st_size
        self._partial = b""
        self.bad_lines = 0

    def poll(self) -> tuple[list[OperatorEvent], list[str]]:
        """Events appended since the last call, and one problem line per bad spool line."""
        try:
            with open(self.path, "rb") as f:
                f.seek(self._offset)
                data = f.read()
        except OSError as e:
            return [], [f"{self.path}: cannot read: {e.strerror}"]
        if not data:
            return [], []
        self._offset += len(data)
        data = self._partial + data
        lines = data.split(b"\n")
        self._partial = lines.pop()
        events: list[OperatorEvent] = []
        problems: list[str] = []
        for raw in lines:
            if not raw.strip():
                continue
            try:
                d = json.loads(raw)
                ev = OperatorEvent(
                    str(d["kind"]),
                    None if d.get("value") is None else float(d["value"]),
                    str(d.get("text", "")),
                    int(d.get("wall_ns", 0)),
                    int(d.get("monotonic_ns", 0)),
                )
            except (ValueError, KeyError, TypeError):
                self.bad_lines += 1
                problems.append(f"{self.path}: not an event: {raw[:80]!r}")
                continue
            events.append(ev)
        return events, problems

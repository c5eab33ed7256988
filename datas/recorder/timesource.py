"""The host clocks the recorder reads, injectable (and scalable, for replays).

In the field the recorder stamps arrivals with ``time.monotonic_ns()`` and publishes them with
``time.time_ns()``. A fixture replayed ``N`` times faster than it was recorded would look to
the clock discipline like a host clock running ``N`` times fast (and the watchdogs would
fire ``N`` times late), so a replay gives the daemon a :class:`TimeSource` whose host time
runs ``N`` times faster than the real one: everything the daemon measures in host time
(stamps, watchdogs, back-off, the 1 Hz diagnostics) then keeps the fixture's own pace.
Disk flushes and command-reply timeouts stay in real time: they are about the machine, not
the recording.

The wall clock can be stepped (:meth:`TimeSource.step_wall`), as NTP steps a host's clock: the
replay's ``clockstep`` fault. Nothing the recorder times or stamps uses the wall clock (only
the flight file's ``publish_time`` does): intervals, watchdogs and the GPST clock are on the
monotonic clock.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

__all__ = ["TimeSource"]


@dataclass(frozen=True)
class TimeSource:
    """Host monotonic and wall clocks, optionally running `scale` times faster than real.

    Parameters
    ----------
    scale : float, default 1.0
        Host seconds per real second. 1 is the real clock, unchanged.

    Examples
    --------
    >>> ts = TimeSource()
    >>> abs(ts.monotonic_ns() - time.monotonic_ns()) < 10**8
    True
    >>> fast = TimeSource(scale=10.0)
    >>> fast.real_s(1.0)  # one host second passes in 0.1 real seconds
    0.1
    >>> w = ts.wall_ns(); ts.step_wall(2_000_000_000); 1.9e9 < ts.wall_ns() - w < 2.1e9
    True
    """

    scale: float = 1.0
    _real0: int = field(default_factory=time.monotonic_ns, repr=False, compare=False)
    _wall0: int = field(default_factory=time.time_ns, repr=False, compare=False)
    _wall_step: list[int] = field(default_factory=lambda: [0], repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (self.scale > 0 and self.scale < float("inf")):
            raise ValueError(f"scale must be a finite number > 0, got {self.scale!r}")

    @property
    def scaled(self) -> bool:
        """Whether host time runs faster than real time."""
        return self.scale != 1.0

    def from_real(self, real_monotonic_ns: int) -> int:
        """Host ns of a real ``time.monotonic_ns()`` reading (e.g. from another process)."""
        if self.scale == 1.0:
            return real_monotonic_ns
        return self._real0 + round((real_monotonic_ns - self._real0) * self.scale)

    def to_real(self, host_ns: int) -> int:
        """Real ``time.monotonic_ns()`` of a host monotonic instant (inverse of from_real)."""
        if self.scale == 1.0:
            return host_ns
        return self._real0 + round((host_ns - self._real0) / self.scale)

    def monotonic_ns(self) -> int:
        """Host monotonic ns now."""
        return self.from_real(time.monotonic_ns())

    def wall_ns(self) -> int:
        """Host wall-clock ns (POSIX UTC) now, on the same scale (with any step)."""
        if self.scale == 1.0:
            return time.time_ns() + self._wall_step[0]
        return (
            self._wall0
            + round((time.monotonic_ns() - self._real0) * self.scale)
            + self._wall_step[0]
        )

    def step_wall(self, step_ns: int) -> None:
        """Step the wall clock by `step_ns` (an NTP step; the monotonic clock does not move)."""
        self._wall_step[0] += int(step_ns)

    def real_s(self, host_s: float) -> float:
        """Real seconds that `host_s` host seconds take."""
        return host_s / self.scale

    def sleep(self, host_s: float, stop: threading.Event | None = None) -> bool:
        """Wait `host_s` host seconds, or until `stop` is set; True if `stop` was set."""
        wait = max(0.0, self.real_s(host_s))
        if stop is None:
            time.sleep(wait)
            return False
        return stop.wait(wait)

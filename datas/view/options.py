"""Options of the Rerun view: what is drawn (:class:`ViewOptions`), how the live sink
queues and batches (:class:`LiveViewOptions`), and where a recording goes
(:class:`ViewTarget`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from datas.errors import ConfigError

__all__ = ["ViewOptions", "LiveViewOptions", "ViewTarget", "DEFAULT_PORT", "LOCALHOST"]

#: The Rerun viewer's usual gRPC port.
DEFAULT_PORT = 9876
#: Where a served or spawned viewer listens unless told otherwise.
LOCALHOST = "127.0.0.1"


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"view option {name} = {value!r}; expected a positive number")


@dataclass(frozen=True)
class ViewOptions:
    """What the view draws.

    Parameters
    ----------
    trail_s : float
        Length of the trail of recent CG positions behind the aerostat (s).
    trail_points : int
        At most this many points per trail (the trail is decimated to it).
    wind_arrow_scale_s : float
        Length of the mean-wind arrow per m/s of U10 (m per m/s, i.e. seconds).
    tower_height_m : float
        Height of the anemometer tower drawn (m); the paper's is 10 m.
    live_window_s : float
        Time span the time-series views show in the live view (s); 0 shows everything.
    application_id : str
        Rerun application id (viewers group recordings by it).
    """

    trail_s: float = 30.0
    trail_points: int = 60
    wind_arrow_scale_s: float = 2.0
    tower_height_m: float = 10.0
    live_window_s: float = 300.0
    application_id: str = "datas"

    def __post_init__(self) -> None:
        _positive("trail_s", self.trail_s)
        _positive("wind_arrow_scale_s", self.wind_arrow_scale_s)
        _positive("tower_height_m", self.tower_height_m)
        if not (isinstance(self.trail_points, int) and self.trail_points >= 2):
            raise ConfigError(
                f"view option trail_points = {self.trail_points!r}; expected an integer >= 2"
            )
        if not (math.isfinite(self.live_window_s) and self.live_window_s >= 0):
            raise ConfigError(
                f"view option live_window_s = {self.live_window_s!r}; expected >= 0 s"
            )
        if not self.application_id:
            raise ConfigError("view option application_id is empty")


@dataclass(frozen=True)
class LiveViewOptions:
    """How :class:`~datas.view.live.LiveViewSink` queues, batches and gives up on a viewer.

    Parameters
    ----------
    queue_size : int
        Readings the sink holds before it drops new ones (counted as ``dropped_full``).
    batch_size : int
        At most this many readings go into one batch of Rerun calls.
    batch_interval_s : float
        The drain thread waits this long for more readings before sending a batch (s).
    viewer_timeout_s : float
        A batch the viewer has not taken within this time marks it slow or absent (s);
        the sink then drops view updates (``dropped_viewer``) until it catches up.
    retry_s : float
        How often a slow or absent viewer is tried again (s).
    mean_wind_window_s : float
        The live mean wind (arrow, wind frame of x, y, z) is the vector mean over this
        trailing window (s).
    view : ViewOptions
        What is drawn.
    """

    queue_size: int = 8192
    batch_size: int = 1024
    batch_interval_s: float = 0.2
    viewer_timeout_s: float = 1.0
    retry_s: float = 2.0
    mean_wind_window_s: float = 600.0
    view: ViewOptions = field(default_factory=ViewOptions)

    def __post_init__(self) -> None:
        for name in ("queue_size", "batch_size"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"live view option {name} = {value!r}; expected an integer >= 1")
        for name in ("batch_interval_s", "viewer_timeout_s", "retry_s", "mean_wind_window_s"):
            _positive(name, getattr(self, name))


@dataclass(frozen=True)
class ViewTarget:
    """Where a recording goes.

    Exactly one of:

    - ``save``: an ``.rrd`` file, no display, nothing listening (what CI uses);
    - ``connect``: a viewer already running elsewhere (``rerun+http://HOST:PORT/proxy``);
    - ``serve``: host a gRPC server that viewers connect to, on ``bind``:``port``;
    - none of them: spawn a local viewer listening on ``bind``:``port``.

    ``bind`` defaults to localhost: nothing listens on the field network unless asked.
    """

    save: Path | None = None
    connect: str | None = None
    serve: bool = False
    bind: str = LOCALHOST
    port: int = DEFAULT_PORT
    memory_limit: str = "75%"

    def __post_init__(self) -> None:
        chosen = [n for n, v in (("save", self.save), ("connect", self.connect)) if v]
        if self.serve:
            chosen.append("serve")
        if len(chosen) > 1:
            raise ConfigError(f"view target: choose one of {', '.join(chosen)}")
        if not (isinstance(self.port, int) and 0 < self.port <= 65535):
            raise ConfigError(f"view target port = {self.port!r}; expected 1 to 65535")
        if self.connect is not None and not self.connect.startswith(
            ("rerun://", "rerun+http://", "rerun+https://")
        ):
            raise ConfigError(f"viewer URL {self.connect!r}; expected rerun+http://HOST:PORT/proxy")

    @property
    def kind(self) -> str:
        """``"save"``, ``"connect"``, ``"serve"`` or ``"spawn"``."""
        if self.save is not None:
            return "save"
        if self.connect is not None:
            return "connect"
        return "serve" if self.serve else "spawn"

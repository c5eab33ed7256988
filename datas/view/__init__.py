"""The Rerun view of a flight: ``datas view`` and the live view of ``datas acquire --view``.

- :func:`view_flight` / :func:`log_flight`: a flight file (recorded or simulated) to a
  Rerun recording (an ``.rrd`` file, a spawned or remote viewer, or a served stream).
- :class:`LiveViewSink`: readings as they arrive, from the recorder's queue, to a viewer;
  ``submit`` never blocks; a slow, absent or closed viewer drops view updates (counted).
- :func:`flight_blueprint`: the layout; :mod:`datas.view.paths`: the entity paths.

Every temporal row is on the ``gpst`` timeline: GPST on the POSIX scale, the flight
file's log time (the viewer's clock reads GPST, not UTC).

``rerun-sdk`` is an optional dependency (``pip install datas[view]``): this package
imports it only when one of these names is used, so that ``datas --help`` works
without it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from datas.view.blueprint import flight_blueprint
    from datas.view.flight import ViewSummary, log_flight, view_flight
    from datas.view.live import LiveViewSink, LiveViewStats
    from datas.view.options import LiveViewOptions, ViewOptions, ViewTarget
    from datas.view.target import ViewerError, close_recording, new_recording, open_recording

__all__ = [
    "LiveViewOptions",
    "LiveViewSink",
    "LiveViewStats",
    "ViewOptions",
    "ViewSummary",
    "ViewTarget",
    "ViewerError",
    "close_recording",
    "flight_blueprint",
    "log_flight",
    "new_recording",
    "open_recording",
    "view_flight",
]

_WHERE = {
    "flight_blueprint": "blueprint",
    "ViewSummary": "flight",
    "log_flight": "flight",
    "view_flight": "flight",
    "LiveViewSink": "live",
    "LiveViewStats": "live",
    "LiveViewOptions": "options",
    "ViewOptions": "options",
    "ViewTarget": "options",
    "ViewerError": "target",
    "close_recording": "target",
    "new_recording": "target",
    "open_recording": "target",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'datas.view' has no attribute {name!r}")
    return getattr(importlib.import_module(f"datas.view.{module}"), name)

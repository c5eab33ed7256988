"""The layout of the view: everything on one screen for a new user.

::

    +-----------------------------+---------------------------+----------------------+
    | 3-D: aerostat at the winch  | position x, y, z (wind)   | GNSS / device states |
    |  (sphere, tether, trail,    | tether tension            | satellites           |
    |   tower, mean wind arrow,   | wind speed (3, 5, 10 m)   | diagnostics (tabs:   |
    |   simulated tether)         | wind direction            |  rate, clock, gaps)  |
    +-----------------------------+                           | about this recording |
    | events and segments (log)   |                           |                      |
    +-----------------------------+---------------------------+----------------------+
    | time panel on the gpst timeline                                                 |

A recorded flight's time series each show the whole flight (each zooms on its own: Rerun's
linked x axis ignores a view range and opens on a short window instead). In the live view
they share one time axis (zooming one zooms all), show the last ``live_window_s`` seconds
before the time cursor, and the time panel follows the newest data.

The 3-D camera looks across the flight's mean wind (the wind blowing from the right), at
the box holding the winch, tower and aerostat track, when :func:`scene_eye` is given
them; otherwise from a fixed point south-west of the winch.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import rerun.blueprint as rrb
from numpy.typing import ArrayLike

from datas.view import paths
from datas.view.options import ViewOptions

__all__ = ["flight_blueprint", "scene_eye", "DEFAULT_EYE"]

#: The camera without a known scene: (position, look target), m from the winch.
DEFAULT_EYE = ((-45.0, -70.0, 35.0), (0.0, 0.0, 15.0))
#: The camera stands this far (deg) off the crosswind line, downwind: a little depth to
#: the along-wind motion without hiding the blow-down.
_EYE_YAW_DEG = 25.0
#: ... and this far down (deg) onto the scene.
_EYE_PITCH_DEG = 18.0


def _finite_rows(a: ArrayLike) -> np.ndarray:
    p = np.asarray(a, dtype=float).reshape(-1, 3)
    return p[np.all(np.isfinite(p), axis=1)]


def scene_eye(
    points_m: ArrayLike,
    wind_from_deg: float | None = None,
    *,
    fixed_m: ArrayLike = (),
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A camera (position, look target; m east, north, up from the winch) for a scene.

    Parameters
    ----------
    points_m : array_like, shape (n, 3)
        The aerostat's positions: their 1st to 99th percentile box is framed, so that a
        stray fix does not shrink the rest (rows with a NaN are ignored).
    wind_from_deg : float, optional
        The mean wind direction (from, deg true). The camera stands crosswind, so the
        wind blows from the right of the picture; without it, south-west of the scene.
    fixed_m : array_like, shape (k, 3)
        Points framed as they are, e.g. the tower's foot and top. The winch (the origin)
        always is.

    Returns
    -------
    ((float, float, float), (float, float, float))
        :data:`DEFAULT_EYE` when no position is finite.
    """
    p = _finite_rows(points_m)
    if len(p) == 0:
        return DEFAULT_EYE
    fixed = np.vstack([np.zeros((1, 3)), _finite_rows(fixed_m)])
    lo = np.minimum(np.percentile(p, 1, axis=0), fixed.min(axis=0))
    hi = np.maximum(np.percentile(p, 99, axis=0), fixed.max(axis=0))
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 10.0)
    if wind_from_deg is not None and math.isfinite(wind_from_deg):
        bearing = wind_from_deg + 90.0 + _EYE_YAW_DEG  # the wind's left, a little downwind
    else:
        bearing = 225.0
    distance = 1.6 * radius  # the box fills most of the view (field of view about 60 deg)
    b, e = math.radians(bearing), math.radians(_EYE_PITCH_DEG)
    offset = distance * np.array(
        [math.sin(b) * math.cos(e), math.cos(b) * math.cos(e), math.sin(e)]
    )
    position = tuple(round(float(v), 2) for v in centre + offset)
    target = tuple(round(float(v), 2) for v in centre)
    return position, target  # type: ignore[return-value]


#: The x axis of a recorded flight's time series: the whole flight (a linked axis would
#: ignore the range and open on a short window about the time cursor).
_WHOLE_FLIGHT = rrb.TimeAxis(
    link=rrb.components.LinkAxis.Independent,
    view_range=rrb.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    ),
)
#: The x axis of the live view: shared by every time series (zooming one zooms all); what
#: it shows is the last ``live_window_s`` (the views' visible time range).
_LINKED = rrb.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal)


def _series(name: str, origin: str, live_range: rrb.VisibleTimeRange | None, **kw: object):
    return rrb.TimeSeriesView(
        name=name,
        origin=origin,
        axis_x=_LINKED if live_range is not None else _WHOLE_FLIGHT,
        plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop),
        time_ranges=live_range,
        **kw,  # type: ignore[arg-type]
    )


def flight_blueprint(
    *,
    live: bool = False,
    options: ViewOptions | None = None,
    eye: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
) -> rrb.Blueprint:
    """The view's layout (see the module's docstring).

    Parameters
    ----------
    live : bool
        Follow the newest data and show only the last ``options.live_window_s``
        seconds in the time series (the live view of ``datas acquire --view``).
    options : ViewOptions, optional
    eye : ((float, float, float), (float, float, float)), optional
        The 3-D camera's position and look target (m from the winch), e.g. from
        :func:`scene_eye`; :data:`DEFAULT_EYE` if not given.

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    opts = options or ViewOptions()
    position, look_target = eye or DEFAULT_EYE
    live_range = None
    if live and opts.live_window_s > 0:
        live_range = rrb.VisibleTimeRange(
            paths.TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-opts.live_window_s),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
    scene = rrb.Spatial3DView(
        name="Aerostat at the winch (east, north, up from the winch; m)",
        origin=paths.WORLD,
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, position=position, look_target=look_target
        ),
    )
    log = rrb.TextLogView(name="Events, segments and device messages", origin=paths.LOG)
    plots = rrb.Vertical(
        _series(
            "Position in the wind frame (m): x into the wind, y transverse, z up",
            paths.POSITION,
            live_range,
        ),
        _series("Tether tension (N)", "/plots/tension", live_range),
        _series("Wind speed (m/s)", paths.WIND_SPEED, live_range),
        _series("Wind direction, from (deg, true north)", paths.WIND_DIRECTION, live_range),
        row_shares=[1.3, 1.0, 1.0, 1.0],
    )
    d = paths.DIAGNOSTICS
    diagnostics = rrb.Tabs(
        _series("Message rate (Hz)", f"{d}/rate_hz", live_range),
        _series(
            "Clock offset and uncertainty (ms)",
            d,
            live_range,
            contents=[f"{d}/clock_offset_ms/**", f"{d}/clock_uncertainty_ms/**"],
        ),
        _series("Gaps (s)", d, live_range, contents=[f"{d}/gap_s/**", f"{d}/last_gap_s/**"]),
        _series(
            "Gaps and errors (count)",
            d,
            live_range,
            contents=[
                f"{d}/{q}/**" for q in ("gaps", "bad_frames", "reconnects", "dropped", "backlog")
            ],
        ),
        name="Device diagnostics",
    )
    status = rrb.Vertical(
        rrb.StateTimelineView(
            name="GNSS solution, DGPS quality, devices, clock",
            origin=paths.STATUS,
            time_ranges=live_range,
        ),
        _series("GNSS satellites", paths.GNSS_SATS, live_range),
        diagnostics,
        rrb.TextDocumentView(name="About this recording", origin=paths.ABOUT),
        row_shares=[1.2, 0.8, 1.0, 1.0],
    )
    layout = rrb.Horizontal(
        rrb.Vertical(scene, log, row_shares=[3.0, 1.0]),
        plots,
        status,
        column_shares=[2.2, 2.0, 1.4],
    )
    return rrb.Blueprint(
        layout,
        _time_panel(live),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )


def _time_panel(live: bool) -> rrb.TimePanel:
    """The time panel, open on GPST, following new data when live.

    rerun-sdk changed this panel's arguments between releases: up to 0.2x it took ``expanded``
    and ``play_state``; from 0.46 it takes ``state`` and no play state (the viewer follows a
    live stream by itself).
    """
    params = inspect.signature(rrb.TimePanel.__init__).parameters
    kw: dict[str, object] = {"timeline": paths.TIMELINE}
    if "expanded" in params:
        kw["expanded"] = True
    elif "state" in params:
        kw["state"] = "expanded"
    if "play_state" in params and live:
        kw["play_state"] = "following"
    return rrb.TimePanel(**kw)

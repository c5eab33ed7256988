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

Every time-series view shares one time axis (zooming one zooms all). In the live view
the time series show the last ``live_window_s`` seconds before the time cursor and the
time panel follows the newest data.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from datas.view import paths
from datas.view.options import ViewOptions

__all__ = ["flight_blueprint"]


def _series(name: str, origin: str, live_range: rrb.VisibleTimeRange | None, **kw: object):
    return rrb.TimeSeriesView(
        name=name,
        origin=origin,
        axis_x=rrb.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal),
        plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop),
        time_ranges=live_range,
        **kw,  # type: ignore[arg-type]
    )


def flight_blueprint(*, live: bool = False, options: ViewOptions | None = None) -> rrb.Blueprint:
    """The view's layout (see the module's docstring).

    Parameters
    ----------
    live : bool
        Follow the newest data and show only the last ``options.live_window_s``
        seconds in the time series (the live view of ``datas acquire --view``).
    options : ViewOptions, optional

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    opts = options or ViewOptions()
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
            kind=rrb.Eye3DKind.Orbital, position=(-45.0, -70.0, 35.0), look_target=(0, 0, 15)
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
        rrb.TimePanel(
            timeline=paths.TIMELINE,
            expanded=True,
            play_state="following" if live else None,
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )

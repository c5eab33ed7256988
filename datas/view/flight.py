"""A recorded or simulated flight file in Rerun: :func:`log_flight`, :func:`view_flight`.

The positions are the analyses' (:func:`datas.postproc.positions.aerostat_track`: the
CG from the winch), rotated into the wind frame of each segment
(:func:`datas.postproc.segments.flight_segments`, the segment's mean direction from
:func:`datas.postproc.wind.wind_stats`; outside segments the flight's mean direction),
as in the paper's tables.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from datas.errors import FlightFormatError
from datas.flight import Flight, read_flight
from datas.gpstime import GPS_EPOCH_POSIX_NS
from datas.postproc.positions import AerostatTrack, aerostat_track
from datas.postproc.segments import Segment, flight_segments, segments_from_events
from datas.postproc.wind import WindSeries, WindStats, wind_series, wind_stats
from datas.view._scene import RecordingLike, Scene
from datas.view.blueprint import flight_blueprint, scene_eye
from datas.view.options import ViewOptions, ViewTarget
from datas.view.target import close_recording, open_recording

__all__ = ["ViewSummary", "flight_eye", "log_flight", "view_flight"]


@dataclass(frozen=True)
class ViewSummary:
    """What :func:`log_flight` sent.

    Attributes
    ----------
    rows : dict of str to int
        Temporal rows per entity path (static rows not counted).
    segments : tuple of Segment
        The segments shown.
    position_source : str or None
        The topic the aerostat positions came from, None without positions.
    span_gpst_s : (float, float) or None
        First and last GPST (s since the GPS epoch) of the flight.
    notes : tuple of str
        What could not be shown and why.
    url : str or None
        Where a served or spawned viewer listens, if any.
    """

    rows: dict[str, int]
    segments: tuple[Segment, ...] = ()
    position_source: str | None = None
    span_gpst_s: tuple[float, float] | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    url: str | None = None


def _log_ns(df: pd.DataFrame) -> NDArray[np.int64]:
    return np.asarray(df.index.asi8, dtype=np.int64)


def _track_log_ns(flight: Flight, track: AerostatTrack) -> NDArray[np.int64]:
    """Exact log times (ns) of the track's rows, found in its source topic."""
    src = _log_ns(flight.topics[track.source])
    src_s = (src - GPS_EPOCH_POSIX_NS) / 1e9
    idx = np.clip(np.searchsorted(src_s, track.t_s), 0, len(src) - 1)
    return src[idx]


def _s_to_log_ns(t_s: float) -> int:
    return int(round(t_s * 1e9)) + GPS_EPOCH_POSIX_NS


def quiet_wind_stats(
    series: list[WindSeries], t0: float = -np.inf, t1: float = np.inf
) -> WindStats | None:
    """:func:`datas.postproc.wind.wind_stats`, quiet about a vane that never moved (the
    circular standard deviation of identical directions is NaN; only the mean is used)."""
    with np.errstate(invalid="ignore"):
        return wind_stats(series, t0, t1)


def _gpst_text(t_s: float) -> str:
    """GPST seconds since the GPS epoch as a GPST calendar time (no leap seconds)."""
    t = np.datetime64(_s_to_log_ns(t_s), "ns").astype("datetime64[ms]")
    return str(t).replace("T", " ") + " GPST"


def _wind_label(ws: WindStats, where: str) -> str:
    d = "-" if ws.direction_deg is None else f"{ws.direction_deg:.0f} deg"
    return f"{where}: U10 {ws.u10_mps:.2f} m/s from {d}"


def _directions(
    track: AerostatTrack,
    segments: list[Segment],
    series: list[WindSeries],
    overall: WindStats | None,
) -> NDArray[np.float64]:
    """Per track row, the mean wind direction of its segment (else of the flight)."""
    d = np.full(len(track), np.nan)
    if overall is not None and overall.direction_deg is not None:
        d[:] = overall.direction_deg
    for seg in segments:
        ws = quiet_wind_stats(series, seg.start_s, seg.end_s)
        if ws is not None and ws.direction_deg is not None:
            d[(track.t_s >= seg.start_s) & (track.t_s < seg.end_s)] = ws.direction_deg
    return d


def _about(
    flight: Flight,
    segments: list[Segment],
    overall: WindStats | None,
    source: str | None,
    notes: list[str],
) -> str:
    info = flight.flight_info
    time_info = flight.time_info
    lines = [f"# {info.name if info else flight.path.stem}", ""]
    if info is not None:
        lines.append(f"{info.date}, {info.source}" + (f": {info.notes}" if info.notes else ""))
        lines.append("")
    leap = f"{time_info.leap_seconds} s" if time_info else "GPST - UTC"
    lines += [
        "**Time is GPST**, not UTC: the `gpst` timeline is GPS time laid on the POSIX scale "
        "(the flight file's log time). The clock the viewer shows runs "
        f"{leap} ahead of UTC, whatever zone it is labelled with.",
        "",
        "**3-D scene**: east, north, up (m) from the winch. Aerostat CG "
        f"(from `{source or 'no position topic'}`), tether from the winch to the confluence "
        "point, trail of the recent CG positions, anemometer tower, mean wind (arrow "
        "downwind at the tower top).",
        "",
        "**Position**: x into the mean wind of each segment (where it blows from), "
        "y transverse, z up.",
        "",
    ]
    if overall is not None:
        lines.append(_wind_label(overall, "Flight") + ".")
        lines.append("")
    if segments:
        lines.append("| tether (m) | start (GPST) | duration (s) | from |")
        lines.append("|---:|---|---:|---|")
        for s in segments:
            start = _gpst_text(s.start_s)
            lines.append(f"| {s.length_m:g} | {start} | {s.duration_s:.0f} | {s.source} |")
        lines.append("")
    for n in notes:
        lines.append(f"- note: {n}")
    return "\n".join(lines)


def log_flight(
    flight: Flight, rec: RecordingLike, options: ViewOptions | None = None
) -> ViewSummary:
    """Log a flight to a recording stream: scene, time series, states, events.

    Parameters
    ----------
    flight : Flight
        From :func:`datas.flight.read_flight`.
    rec : rerun.RecordingStream or RecordingLike
        Where to log (never the global recording). The blueprint is not sent here:
        see :func:`datas.view.flight_blueprint`.
    options : ViewOptions, optional

    Returns
    -------
    ViewSummary
    """
    opts = options or ViewOptions()
    notes: list[str] = []
    heights = flight.wind_heights()
    scene = Scene(rec, flight.site, flight.aerostat, opts, heights)
    scene.log_static()

    series = wind_series(flight)
    overall = quiet_wind_stats(series)
    track: AerostatTrack | None
    try:
        track = aerostat_track(flight)
    except FlightFormatError as e:
        track = None
        notes.append(str(e).removeprefix(f"{flight.path}: "))
    segments: list[Segment]
    if track is not None and len(track):
        confluence = scene.confluence_m if scene.confluence_m is not None else 3.66
        segments = flight_segments(flight, track, confluence_m=confluence)
        directions = _directions(track, segments, series, overall)
        if not np.isfinite(directions).any():
            notes.append("no wind direction: no x, y, z in the wind frame")
        scene.positions(
            _track_log_ns(flight, track), track.east_m, track.north_m, track.up_m, directions
        )
    else:
        span = flight.span_ns
        end_s = span[1] / 1e9 if span else 0.0
        segments = segments_from_events(flight, end_s)

    for receiver in ("rover", "base"):
        topic = f"/gnss/{receiver}/position"
        if topic in flight:
            df = flight.topics[topic]
            scene.gnss(receiver, _log_ns(df), {c: df[c].to_numpy() for c in df.columns})
    if "/dgps/rover_enu" in flight and "quality" in flight.topics["/dgps/rover_enu"]:
        df = flight.topics["/dgps/rover_enu"]
        scene.dgps_quality(_log_ns(df), list(df["quality"]))
    if "/loadcell/tension" in flight:
        df = flight.topics["/loadcell/tension"]
        if "tension_n" in df:
            scene.tension(_log_ns(df), df["tension_n"].to_numpy())
    for h in heights:
        for kind, column, fn in (
            ("speed", "speed_mps", scene.wind_speed),
            ("direction", "direction_deg", scene.wind_direction),
            ("vertical", "w_mps", scene.wind_vertical),
        ):
            topic = f"/wind/{h:g}m/{kind}"
            if topic in flight and column in flight.topics[topic]:
                df = flight.topics[topic]
                fn(h, _log_ns(df), df[column].to_numpy())

    # the mean wind: the flight's from its start, each segment's from the segment's start
    arrows: list[tuple[int, float, float, str]] = []
    span = flight.span_ns
    if overall is not None and overall.direction_deg is not None and span is not None:
        label = _wind_label(overall, "flight")
        arrows.append((span[0] + GPS_EPOCH_POSIX_NS, overall.u10_mps, overall.direction_deg, label))
    for seg in segments:
        ws = quiet_wind_stats(series, seg.start_s, seg.end_s)
        if ws is not None and ws.direction_deg is not None:
            label = _wind_label(ws, f"L = {seg.length_m:g} m")
            arrows.append((_s_to_log_ns(seg.start_s), ws.u10_mps, ws.direction_deg, label))
    if arrows:
        arrows.sort(key=lambda a: a[0])
        scene.mean_wind(
            np.asarray([a[0] for a in arrows], np.int64),
            np.asarray([a[1] for a in arrows]),
            np.asarray([a[2] for a in arrows]),
            [a[3] for a in arrows],
        )

    if "/events" in flight:
        df = flight.topics["/events"]
        scene.events(_log_ns(df), {c: df[c].to_numpy() for c in df.columns})
    if segments:
        t = np.asarray([_s_to_log_ns(s.start_s) for s in segments], np.int64)
        scene.segment_lines(
            t,
            [f"segment L = {s.length_m:g} m: {s.duration_s:.0f} s ({s.source})" for s in segments],
        )
        detected = [i for i, s in enumerate(segments) if s.source != "events"]
        if detected:
            scene.segment_markers(t[detected], np.asarray([segments[i].length_m for i in detected]))

    for topic in sorted(flight.topics):
        df = flight.topics[topic]
        if not len(df):
            continue
        if topic.startswith("/diagnostics/"):
            device = topic.removeprefix("/diagnostics/")
            scene.diagnostics(device, _log_ns(df), {c: df[c].to_numpy() for c in df.columns})
        elif topic == "/sim/truth" or topic.startswith("/sim/truth/"):
            scene.sim_truth(_log_ns(df), {c: df[c].to_numpy() for c in df.columns})

    if flight.truncated:
        notes.append("the flight file is truncated; everything before the cut is shown")
    scene.about(_about(flight, segments, overall, track.source if track else None, notes))
    return ViewSummary(
        rows=dict(scene.rows),
        segments=tuple(segments),
        position_source=track.source if track is not None else None,
        span_gpst_s=None if span is None else (span[0] / 1e9, span[1] / 1e9),
        notes=tuple(notes),
    )


def flight_eye(
    flight: Flight,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The 3-D camera for ``flight`` (:func:`datas.view.blueprint.scene_eye`): framing the
    winch, the tower and the aerostat's track, across the flight's mean wind."""
    fixed = np.empty((0, 3))
    site = flight.site
    if site is not None and site.tower_east_m is not None and site.tower_north_m is not None:
        te, tn = site.tower_east_m - site.winch_east_m, site.tower_north_m - site.winch_north_m
        fixed = np.array([[te, tn, 0.0], [te, tn, ViewOptions().tower_height_m]])
    try:
        track = aerostat_track(flight)
        points = np.column_stack([track.east_m, track.north_m, track.up_m])
    except FlightFormatError:
        points = fixed  # no positions: the winch and the tower
    overall = quiet_wind_stats(wind_series(flight))
    direction = None if overall is None else overall.direction_deg
    return scene_eye(points, direction, fixed_m=fixed)


def view_flight(
    path: str | os.PathLike[str],
    target: ViewTarget,
    options: ViewOptions | None = None,
    *,
    keep_open: bool = False,
) -> tuple[ViewSummary, object | None]:
    """Read a flight file and send it to ``target`` (a file, a viewer, a server).

    Parameters
    ----------
    path : path-like
        The MCAP flight file.
    target : ViewTarget
    options : ViewOptions, optional
    keep_open : bool
        Return the recording stream still open (a served recording lives as long as
        its stream: the caller waits, then calls
        :func:`datas.view.target.close_recording`). Otherwise it is flushed and
        closed here and None is returned in its place.

    Returns
    -------
    (ViewSummary, RecordingStream or None)

    Raises
    ------
    FlightFormatError
        The flight file cannot be read.
    ConfigError, DatasError
        The target cannot be opened, or a viewer did not take the data.
    """
    opts = options or ViewOptions()
    flight = read_flight(Path(path))
    info = flight.flight_info
    name = info.name if info is not None else Path(path).stem
    blueprint = flight_blueprint(options=opts, eye=flight_eye(flight))
    rec, url = open_recording(target, name, blueprint, opts)
    try:
        summary = log_flight(flight, rec, opts)
    except BaseException:
        close_recording(rec, target, timeout_s=1.0, check=False)
        raise
    summary = replace(summary, url=url)
    if keep_open:
        return summary, rec
    close_recording(rec, target)
    return summary, None

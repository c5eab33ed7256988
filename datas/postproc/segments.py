"""Segments of constant tether length: from ``/events``, or found in the data.

A segment is the time between a ``tether_length`` event and the next ``tether_length``
or ``winch`` event (flight-format.md). With no events, segments are found where the
distance from the winch to the aerostat stays nearly constant for long enough.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter

from datas.flight import Flight, gpst_seconds
from datas.postproc.positions import AerostatTrack

__all__ = ["Segment", "segments_from_events", "detect_segments", "flight_segments"]


@dataclass(frozen=True)
class Segment:
    """A constant-length segment: tether length (m) and its GPST start and end (s)."""

    length_m: float
    start_s: float
    end_s: float
    source: str  # "events" or "detected"

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def segments_from_events(flight: Flight, end_s: float) -> list[Segment]:
    """Segments marked by ``tether_length`` events, each ending at the next event."""
    if "/events" not in flight:
        return []
    ev = flight["/events"]
    t = gpst_seconds(ev)
    kinds = ev["kind"].to_numpy()
    values = ev["value"].to_numpy() if "value" in ev else np.full(len(ev), np.nan)
    out = []
    for i, kind in enumerate(kinds):
        if kind != "tether_length":
            continue
        try:
            length = float(values[i])
        except (TypeError, ValueError):
            continue
        if not np.isfinite(length) or length <= 0:
            continue
        later = [t[j] for j in range(i + 1, len(kinds)) if kinds[j] in ("tether_length", "winch")]
        stop = later[0] if later else end_s
        if stop > t[i]:
            out.append(Segment(length, float(t[i]), float(stop), "events"))
    return out


def detect_segments(
    track: AerostatTrack,
    confluence_m: float = 3.66,
    window_s: float = 20.0,
    tolerance_m: float = 0.6,
    min_duration_s: float = 60.0,
    trim_s: float = 5.0,
) -> list[Segment]:
    """Find constant-length segments from the distance between winch and CG.

    The distance, median-filtered over ``window_s``, is steady where it changes by less
    than ``tolerance_m`` across one window; runs of steadiness longer than
    ``min_duration_s`` are segments, trimmed by ``trim_s`` at both ends. The tether
    length is estimated as the median distance less ``confluence_m`` (the confluence
    point's distance below the CG), rounded to 0.5 m.
    """
    if len(track) < 10:
        return []
    t = track.t_s
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return []
    w = max(3, int(round(window_s / dt)) | 1)
    r = median_filter(track.distance_m, size=w, mode="nearest")
    half = w // 2
    change = np.full(len(r), np.inf)
    change[half:-half] = np.abs(r[2 * half :] - r[: -2 * half])
    # a gap in the data also ends a segment
    gaps = np.diff(t) > max(5 * dt, 2.0)
    steady = change < tolerance_m
    steady[1:][gaps] = False
    out = []
    i = 0
    n = len(t)
    while i < n:
        if not steady[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and steady[j + 1]:
            j += 1
        t0, t1 = t[i] - half * dt + trim_s, t[j] + half * dt - trim_s
        if t1 - t0 >= min_duration_s:
            sel = (t >= t0) & (t <= t1)
            length = float(np.median(track.distance_m[sel])) - confluence_m
            if length > 0.5:  # a CG nearer the winch than the confluence point is no flight
                out.append(Segment(round(2 * length) / 2, float(t0), float(t1), "detected"))
        i = j + 1
    return out


def flight_segments(
    flight: Flight, track: AerostatTrack, confluence_m: float = 3.66
) -> list[Segment]:
    """The flight's segments: from its events when it has them, else detected."""
    end_s = float(track.t_s[-1]) if len(track) else 0.0
    segs = segments_from_events(flight, end_s)
    return segs if segs else detect_segments(track, confluence_m=confluence_m)

"""Readings to Rerun calls: the code shared by the flight view and the live sink.

A :class:`Scene` owns nothing but the recording stream it is given and a little state
(the trail's recent positions, the last state of each status lane, the last message
count of each device), so that the same calls work on a whole flight at once or on
the batches of a live recording, in time order. Temporal data go in with
``send_columns`` on the ``gpst`` timeline (GPST on the POSIX scale, integer ns);
styles and fixed geometry are logged static. No ``log_time``/``log_tick`` timelines are
added: every temporal row is a ``send_columns`` row.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from datas.flight import AerostatInfo, Site
from datas.postproc.positions import AerostatTrack, direction_unit, wind_frame
from datas.view import paths
from datas.view.options import ViewOptions

__all__ = ["RecordingLike", "Scene", "time_column"]

FloatArray = NDArray[np.float64]

# colours (RGBA)
_AEROSTAT = (215, 225, 255, 150)
_TETHER = (250, 200, 60, 255)
_TRAIL = (90, 170, 255, 255)
_TOWER = (160, 160, 160, 255)
_ANEMOMETER = (255, 140, 0, 255)
_WIND = (60, 210, 255, 255)
_WINCH = (255, 255, 255, 255)
_SIM = (255, 90, 90, 255)
_AXES = {"x": (230, 80, 80, 255), "y": (80, 190, 80, 255), "z": (90, 130, 235, 255)}
_HEIGHTS = [(150, 210, 255, 255), (70, 150, 235, 255), (25, 70, 170, 255), (180, 90, 220, 255)]
_DIAG_LABELS = {
    "clock_offset_ms": "offset",
    "clock_uncertainty_ms": "uncertainty",
    "gap_s": "gap",
    "last_gap_s": "last gap",
    "bad_frames": "bad frames",
}
_AXIS_NAMES = {"x": "x into the wind", "y": "y transverse", "z": "z up"}


class RecordingLike(Protocol):
    """What the view needs of a :class:`rerun.RecordingStream` (tests pass stubs)."""

    def log(self, entity_path: str, entity: Any, *extra: Any, static: bool = False) -> None: ...

    def send_columns(
        self, entity_path: str, indexes: Iterable[Any], columns: Iterable[Any]
    ) -> None: ...

    def flush(self, *, timeout_sec: float = ...) -> None: ...


def time_column(log_ns: NDArray[np.int64]) -> rr.TimeColumn:
    """The ``gpst`` index column of integer POSIX-scale GPST nanoseconds (exact, no float)."""
    return rr.TimeColumn(
        paths.TIMELINE, timestamp=np.asarray(log_ns, dtype=np.int64).view("M8[ns]")
    )


def _f(values: Any) -> FloatArray:
    """A float array; None and non-numbers become NaN."""
    arr = np.asarray(values)
    if arr.dtype.kind in "fiub":
        return arr.astype(float)
    out = np.full(len(arr), np.nan)
    for i, v in enumerate(arr):
        if isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_):
            out[i] = float(v)
    return out


def _flag(value: Any) -> bool | None:
    """A JSON boolean as read (bool, numpy bool, None, NaN for a missing value)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return bool(value)


def _height_colour(height_m: float, heights: Sequence[float]) -> tuple[int, int, int, int]:
    known = sorted(heights) if height_m in heights else sorted([*heights, height_m])
    return _HEIGHTS[known.index(height_m) % len(_HEIGHTS)]


class Scene:
    """Log readings of one flight (or one live recording) to a Rerun recording stream.

    Parameters
    ----------
    rec : RecordingLike
        The recording stream (never the global one).
    site, aerostat : Site, AerostatInfo or None
        ``datas.site`` and ``datas.aerostat``: winch and tower placement, the sphere's
        diameter and the confluence point's distance from the CG.
    options : ViewOptions
    heights : sequence of float
        Anemometer heights (m), for the tower's markers and the series colours.

    Attributes
    ----------
    rows : Counter
        Temporal rows sent per entity path.
    """

    def __init__(
        self,
        rec: RecordingLike,
        site: Site | None,
        aerostat: AerostatInfo | None,
        options: ViewOptions,
        heights: Sequence[float] = (3.0, 5.0, 10.0),
    ) -> None:
        self.rec = rec
        self.site = site
        self.aerostat = aerostat
        self.options = options
        self.heights = sorted(float(h) for h in heights)
        self.rows: Counter[str] = Counter()
        self.radius_m = 0.5 * (aerostat.diameter_m if aerostat is not None else 3.5)
        confluence = None if aerostat is None else aerostat.extra.get("confluence_from_cg_m")
        #: distance from the CG to the confluence point (m), or None: tether to the CG
        self.confluence_m = None if confluence is None else abs(float(confluence))
        if site is not None and site.tower_east_m is not None and site.tower_north_m is not None:
            self.tower_en: tuple[float, float] | None = (
                site.tower_east_m - site.winch_east_m,
                site.tower_north_m - site.winch_north_m,
            )
        else:
            self.tower_en = None
        self._styled: set[str] = set()
        self._trail_t = np.empty(0, dtype=np.int64)
        self._trail_p = np.empty((0, 3))
        self._last_state: dict[str, str] = {}
        self._last_text: dict[str, str] = {}
        self._last_count: dict[str, tuple[int, float]] = {}
        self._stalls: Counter[str] = Counter()

    def rebind(self, rec: RecordingLike) -> None:
        """Continue on a new stream (a reconnected viewer): static data are sent again."""
        self.rec = rec
        self._styled.clear()

    # -- plumbing ---------------------------------------------------------------------

    def _send(self, path: str, log_ns: NDArray[np.int64], columns: Any) -> None:
        n = len(log_ns)
        if n == 0:
            return
        self.rec.send_columns(path, indexes=[time_column(log_ns)], columns=columns)
        self.rows[path] += n

    def _style(self, path: str, style: Any) -> None:
        if path not in self._styled:
            self._styled.add(path)
            self.rec.log(path, style, static=True)

    def _series(
        self,
        path: str,
        log_ns: NDArray[np.int64],
        values: Any,
        name: str,
        colour: tuple[int, int, int, int] | None = None,
        points: bool = False,
    ) -> None:
        v = _f(values)
        ok = np.isfinite(v)
        if not ok.any():
            return
        kw: dict[str, Any] = {} if colour is None else {"colors": [colour]}
        style: Any = (
            rr.SeriesPoints(names=[name], markers=["diamond"], marker_sizes=[3.0], **kw)
            if points
            else rr.SeriesLines(names=[name], widths=[1.5], **kw)
        )
        self._style(path, style)
        self._send(path, np.asarray(log_ns)[ok], rr.Scalars.columns(scalars=v[ok]))

    def _states(self, path: str, log_ns: NDArray[np.int64], values: Sequence[Any]) -> None:
        """A status lane: one ``StateChange`` row per change of value (None is skipped)."""
        keep_t, keep_v = [], []
        last = self._last_state.get(path)
        for t, v in zip(log_ns, values, strict=True):
            if v is None or (isinstance(v, float) and math.isnan(v)):
                continue
            s = str(v)
            if s != last:
                keep_t.append(int(t))
                keep_v.append(s)
                last = s
        if last is not None:
            self._last_state[path] = last
        if keep_t:
            self._send(path, np.asarray(keep_t, np.int64), rr.StateChange.columns(state=keep_v))

    # -- the fixed scene --------------------------------------------------------------

    def log_static(self) -> None:
        """The frame, winch, base antenna, aerostat's sphere, tower and anemometers."""
        rec = self.rec
        rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            paths.WINCH,
            rr.Points3D([[0.0, 0.0, 0.0]], radii=[0.4], colors=[_WINCH], labels=["winch"]),
            static=True,
        )
        if self.site is not None:
            s = self.site
            rec.log(
                paths.BASE_ANTENNA,
                rr.Points3D(
                    [[-s.winch_east_m, -s.winch_north_m, -s.winch_up_m]],
                    radii=[0.3],
                    colors=[(200, 200, 200, 255)],
                    labels=["base antenna"],
                    show_labels=False,  # a few metres from the winch: the labels would overlap
                ),
                static=True,
            )
        r = self.radius_m
        rec.log(
            paths.AEROSTAT,
            rr.Ellipsoids3D(
                half_sizes=[[r, r, r]],
                colors=[_AEROSTAT],
                fill_mode=rr.components.FillMode.Solid,
                labels=[f"aerostat, {2 * r:g} m"],
                show_labels=False,
            ),
            static=True,
        )
        rec.log(
            paths.TETHER, rr.LineStrips3D.from_fields(radii=[0.05], colors=[_TETHER]), static=True
        )
        rec.log(
            paths.TRAIL, rr.LineStrips3D.from_fields(radii=[0.04], colors=[_TRAIL]), static=True
        )
        if self.tower_en is not None:
            te, tn = self.tower_en
            # the tower stands on the ground at the winch's level
            h = self.options.tower_height_m
            at = ", ".join(f"{z:g}" for z in self.heights)
            rec.log(
                paths.TOWER,
                rr.LineStrips3D(
                    [[[te, tn, 0.0], [te, tn, h]]],
                    radii=[0.08],
                    colors=[_TOWER],
                    labels=[f"tower, anemometers at {at} m" if at else "tower"],
                ),
                static=True,
            )
            if self.heights:
                rec.log(
                    paths.ANEMOMETERS,
                    rr.Points3D(
                        [[te, tn, z] for z in self.heights],
                        radii=[0.35],
                        colors=[_ANEMOMETER],
                        labels=[f"{z:g} m" for z in self.heights],
                        show_labels=False,  # a metre or two apart: the tower's label says them
                    ),
                    static=True,
                )

    def about(self, markdown: str) -> None:
        """The text panel describing the recording (static)."""
        self.rec.log(
            paths.ABOUT, rr.TextDocument(markdown, media_type="text/markdown"), static=True
        )

    # -- positions --------------------------------------------------------------------

    def positions(
        self,
        log_ns: NDArray[np.int64],
        east_m: FloatArray,
        north_m: FloatArray,
        up_m: FloatArray,
        direction_deg: FloatArray | None,
    ) -> None:
        """CG positions from the winch: sphere, tether, trail, and x, y, z in the wind frame.

        ``direction_deg`` is the mean wind direction (from) to rotate each row by, NaN
        where none is known (those rows get no x, y, z), or None.
        """
        t = np.asarray(log_ns, dtype=np.int64)
        p = np.column_stack([east_m, north_m, up_m]).astype(float)
        ok = np.all(np.isfinite(p), axis=1)
        t, p = t[ok], p[ok]
        if len(t) == 0:
            return
        order = np.argsort(t, kind="stable")
        t, p = t[order], p[order]
        self._send(paths.AEROSTAT, t, rr.Ellipsoids3D.columns(centers=p))
        self._send(paths.TETHER, t, rr.LineStrips3D.columns(strips=self._tether(p)))
        self._send(paths.TRAIL, t, rr.LineStrips3D.columns(strips=self._trail(t, p)))
        if direction_deg is None:
            return
        d = np.asarray(direction_deg, dtype=float)[ok][order]
        for value in np.unique(d[np.isfinite(d)]):
            m = d == value
            track = AerostatTrack(t[m] / 1e9, p[m, 0], p[m, 1], p[m, 2], "view")
            for axis, series in zip(
                paths.POSITION_AXES, wind_frame(track, float(value)), strict=True
            ):
                self._series(
                    paths.position_axis(axis), t[m], series, _AXIS_NAMES[axis], _AXES[axis]
                )

    def _tether(self, p: FloatArray) -> NDArray[np.float64]:
        """Winch-to-confluence segments, one strip of two points per row.

        The confluence point is taken on the straight line from the CG to the winch,
        ``confluence_m`` from the CG (the bridle in line with the tether); with no
        ``confluence_from_cg_m`` in ``datas.aerostat`` the line ends at the CG.
        """
        end = p.copy()
        if self.confluence_m:
            dist = np.linalg.norm(p, axis=1)
            scale = np.where(dist > self.confluence_m, 1.0 - self.confluence_m / dist, 1.0)
            end = p * scale[:, None]
        return np.stack([np.zeros_like(end), end], axis=1)

    def _trail(self, t: NDArray[np.int64], p: FloatArray) -> list[FloatArray]:
        """Per row, the CG positions of the last ``trail_s`` seconds, decimated."""
        window = int(round(self.options.trail_s * 1e9))
        tt = np.concatenate([self._trail_t, t])
        pp = np.concatenate([self._trail_p, p])
        off = len(self._trail_t)
        starts = np.searchsorted(tt, tt[off:] - window, side="left")
        n_max = self.options.trail_points
        strips = []
        for k, i in enumerate(range(off, len(tt))):
            s = int(min(starts[k], i))
            step = max(1, math.ceil((i - s + 1) / n_max))
            strips.append(pp[np.arange(i, s - 1, -step)[::-1]])
        keep = tt >= tt[-1] - window
        self._trail_t, self._trail_p = tt[keep], pp[keep]
        return strips

    # -- instruments ------------------------------------------------------------------

    def tension(self, log_ns: NDArray[np.int64], tension_n: Any) -> None:
        """The load cell's tension (N)."""
        self._series(paths.TENSION, log_ns, tension_n, "load cell", _TETHER)

    def wind_speed(self, height_m: float, log_ns: NDArray[np.int64], speed_mps: Any) -> None:
        """Horizontal wind speed (m/s) of the anemometer at ``height_m``."""
        c = _height_colour(height_m, self.heights)
        self._series(paths.wind_speed(height_m), log_ns, speed_mps, f"{height_m:g} m", c)

    def wind_vertical(self, height_m: float, log_ns: NDArray[np.int64], w_mps: Any) -> None:
        """Vertical wind (m/s, up positive) at ``height_m``."""
        c = _height_colour(height_m, self.heights)
        self._series(paths.wind_vertical(height_m), log_ns, w_mps, f"w {height_m:g} m", c)

    def wind_direction(self, height_m: float, log_ns: NDArray[np.int64], deg: Any) -> None:
        """Wind direction (degrees from, true north) at ``height_m``."""
        c = _height_colour(height_m, self.heights)
        self._series(paths.wind_direction(height_m), log_ns, deg, f"{height_m:g} m", c, points=True)

    def mean_wind(
        self,
        log_ns: NDArray[np.int64],
        u10_mps: FloatArray,
        direction_deg: FloatArray,
        labels: Sequence[str],
    ) -> None:
        """The mean wind as an arrow at the tower's top, pointing downwind.

        Its length is U10 times ``wind_arrow_scale_s``.
        """
        u, d = np.asarray(u10_mps, float), np.asarray(direction_deg, float)
        ok = np.isfinite(u) & np.isfinite(d)
        if not ok.any():
            return
        te, tn = self.tower_en if self.tower_en is not None else (0.0, 0.0)
        origin = [te, tn, self.options.tower_height_m]
        vectors = []
        for ui, di in zip(u[ok], d[ok], strict=True):
            e, n = -direction_unit(float(di)) * ui * self.options.wind_arrow_scale_s
            vectors.append([e, n, 0.0])
        self._style(paths.MEAN_WIND, rr.Arrows3D.from_fields(colors=[_WIND], radii=[0.12]))
        self._send(
            paths.MEAN_WIND,
            np.asarray(log_ns)[ok],
            rr.Arrows3D.columns(
                vectors=np.asarray(vectors),
                origins=np.tile(origin, (int(ok.sum()), 1)),
                labels=[lab for lab, k in zip(labels, ok, strict=True) if k],
            ),
        )

    def gnss(self, receiver: str, log_ns: NDArray[np.int64], cols: Mapping[str, Any]) -> None:
        """A receiver's solution type and status (status lanes) and satellite count."""
        if "position_type" in cols:
            self._states(paths.gnss_position_type(receiver), log_ns, list(cols["position_type"]))
        if "solution_status" in cols:
            self._states(
                paths.gnss_solution_status(receiver), log_ns, list(cols["solution_status"])
            )
        if "num_sats" in cols:
            self._series(paths.gnss_sats(receiver), log_ns, cols["num_sats"], receiver)

    def dgps_quality(self, log_ns: NDArray[np.int64], quality: Sequence[Any]) -> None:
        """The baseline's quality (fixed, float, dgps, single, simulated) as a status lane."""
        self._states(paths.DGPS_QUALITY, log_ns, list(quality))

    def diagnostics(self, device: str, log_ns: NDArray[np.int64], cols: Mapping[str, Any]) -> None:
        """A device's ``/diagnostics/<device>`` messages.

        Plotted per device: ``rate_hz`` (the payload's own, else from the ``messages``
        counter between two diagnostics), ``clock_offset_ms`` and
        ``clock_uncertainty_ms``, ``gap_s`` and ``last_gap_s`` (s), ``gaps`` (the
        payload's own count, else the running count of diagnostics intervals in which
        the device delivered no message), ``bad_frames``, ``reconnects``, ``dropped``,
        ``backlog``; status lanes for ``connected`` and ``clock_locked``; the ``text``
        in the log when it changes (a warning while disconnected).
        """
        t = np.asarray(log_ns, dtype=np.int64)
        if len(t) == 0:
            return
        if "messages" in cols:
            m = _f(cols["messages"])
            prev = self._last_count.get(device)
            tt = np.concatenate([[prev[0]] if prev else [t[0]], t])
            mm = np.concatenate([[prev[1]] if prev else [np.nan], m])
            dt = np.diff(tt) / 1e9
            dm = np.diff(mm)
            if "rate_hz" not in cols:
                with np.errstate(invalid="ignore", divide="ignore"):
                    rate = np.where((dt > 0) & (dm >= 0), dm / dt, np.nan)
                self._series(paths.diagnostic("rate_hz", device), t, rate, device)
            if "gaps" not in cols:
                valid = np.isfinite(dm)  # the very first message has no interval
                gaps = self._stalls[device] + np.cumsum(valid & (dm == 0))
                if len(gaps):
                    self._stalls[device] = int(gaps[-1])
                self._series(
                    paths.diagnostic("gaps", device),
                    t,
                    np.where(valid, gaps, np.nan),
                    f"{device} intervals with no message",
                )
            last = np.flatnonzero(np.isfinite(m))
            if len(last):
                self._last_count[device] = (int(t[last[-1]]), float(m[last[-1]]))
        for q in paths.DIAGNOSTIC_QUANTITIES:
            if q in cols:
                name = device if q == "rate_hz" else f"{device} {_DIAG_LABELS.get(q, q)}"
                self._series(paths.diagnostic(q, device), t, cols[q], name)
        connected = [_flag(c) for c in cols["connected"]] if "connected" in cols else None
        if connected is not None:
            states = [
                None if c is None else ("connected" if c else "disconnected") for c in connected
            ]
            self._states(paths.device_state(device), t, states)
        if "clock_locked" in cols:
            locked = [_flag(c) for c in cols["clock_locked"]]
            self._states(
                paths.CLOCK_STATE,
                t,
                [None if c is None else ("locked" if c else "not locked") for c in locked],
            )
        if "text" in cols:
            keep_t, keep_s, keep_l = [], [], []
            last = self._last_text.get(device)
            for i, (ti, s) in enumerate(zip(t, cols["text"], strict=True)):
                if not isinstance(s, str) or s == last:
                    continue
                last = s
                bad = connected is not None and connected[i] is False
                keep_t.append(int(ti))
                keep_s.append(f"{device}: {s}" if s else f"{device}: (no text)")
                keep_l.append("WARN" if bad else "INFO")
            if last is not None:
                self._last_text[device] = last
            if keep_t:
                self._send(
                    paths.diagnostic_text(device),
                    np.asarray(keep_t, np.int64),
                    rr.TextLog.columns(text=keep_s, level=keep_l),
                )

    # -- events and segments ----------------------------------------------------------

    def events(self, log_ns: NDArray[np.int64], cols: Mapping[str, Any]) -> None:
        """``/events`` in the log, with markers in the position plot.

        A ``tether_length`` event is a diamond at its length (m) on the position plot;
        a ``winch`` event a marker at 0.
        """
        t = np.asarray(log_ns, dtype=np.int64)
        n = len(t)
        kinds = list(cols.get("kind", [""] * n))
        values = _f(cols["value"]) if "value" in cols else np.full(n, np.nan)
        texts = list(cols.get("text", [""] * n))
        lines = []
        for k, v, s in zip(kinds, values, texts, strict=True):
            parts = [str(k)]
            if np.isfinite(v):
                parts.append(f"{v:g} m" if k == "tether_length" else f"{v:g}")
            if isinstance(s, str) and s:
                parts.append(s)
            lines.append(" ".join(parts))
        self._send(paths.EVENTS, t, rr.TextLog.columns(text=lines, level=["INFO"] * n))
        k_arr = np.asarray(kinds, dtype=object)
        length = (k_arr == "tether_length") & np.isfinite(values)
        self._series(
            paths.SEGMENT_MARKERS, t[length], values[length], "tether length event (m)", points=True
        )
        winch = k_arr == "winch"
        self._series(
            paths.WINCH_MARKERS, t[winch], np.zeros(int(winch.sum())), "winch event", points=True
        )

    def segment_lines(self, log_ns: NDArray[np.int64], lines: Sequence[str]) -> None:
        """One log line per segment, at its start."""
        n = len(log_ns)
        self._send(paths.SEGMENTS, log_ns, rr.TextLog.columns(text=list(lines), level=["INFO"] * n))

    def segment_markers(self, log_ns: NDArray[np.int64], lengths_m: FloatArray) -> None:
        """Markers at detected segments' starts (events draw their own)."""
        self._series(
            paths.SEGMENT_MARKERS, log_ns, lengths_m, "tether length event (m)", points=True
        )

    # -- simulator truth --------------------------------------------------------------

    def sim_truth(self, log_ns: NDArray[np.int64], cols: Mapping[str, Any]) -> None:
        """A simulator's state: the tether's nodes as a line strip, its CG, its tension.

        ``nodes_m`` and ``cg_m`` are east, north, up from the winch (``datas.SimTruth``);
        the strip starts at the winch unless the first node is already there.
        """
        t = np.asarray(log_ns, dtype=np.int64)
        if "nodes_m" in cols:
            keep, strips = [], []
            for ti, nodes in zip(t, cols["nodes_m"], strict=True):
                try:
                    a = np.asarray(nodes, dtype=float).reshape(-1, 3)
                except (TypeError, ValueError):
                    continue
                if len(a) == 0 or not np.all(np.isfinite(a)):
                    continue
                if np.linalg.norm(a[0]) > 1e-3:
                    a = np.vstack([[0.0, 0.0, 0.0], a])
                keep.append(int(ti))
                strips.append(a)
            if keep:
                self._style(
                    paths.SIM_TETHER, rr.LineStrips3D.from_fields(radii=[0.06], colors=[_SIM])
                )
                self._send(
                    paths.SIM_TETHER,
                    np.asarray(keep, np.int64),
                    rr.LineStrips3D.columns(strips=strips),
                )
        if "cg_m" in cols:
            keep, pts = [], []
            for ti, cg in zip(t, cols["cg_m"], strict=True):
                try:
                    a = np.asarray(cg, dtype=float).reshape(3)
                except (TypeError, ValueError):
                    continue
                if np.all(np.isfinite(a)):
                    keep.append(int(ti))
                    pts.append(a)
            if keep:
                self._style(
                    paths.SIM_CG,
                    rr.Points3D.from_fields(
                        radii=[0.25], colors=[_SIM], labels=["sim CG"], show_labels=False
                    ),  # inside the sphere: its label would hide it
                )
                self._send(
                    paths.SIM_CG, np.asarray(keep, np.int64), rr.Points3D.columns(positions=pts)
                )
        if "tension_n" in cols:
            self._series(paths.SIM_TENSION, t, cols["tension_n"], "sim truth", _SIM)

"""Phase-free summary statistics of a flight, per segment and channel (diagnosis-notes.md).

Recordings are stochastic (turbulence only partly measured), so recording and simulation
are compared through statistics that ignore phase: log band powers of x, y, z (CG in the
segment's wind frame) and tension, means, coherences and lags between tension and the
geometry (the lags as the coherency's quadrature part, which is smooth in the data),
L-kurtosis, the direction vanes' spread, and how the vanes' and the aerostat's
slow swings agree, and how far apart the segments' mean directions are (a wandering
direction moves them all). Every statistic is transformed to
be roughly Gaussian across realisations (log powers, Fisher-z coherences and
correlations), so that an ensemble's mean and spread describe it.

The same function reads recorded and simulated flights: it uses the flight file only.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import signal, stats

from datas.flight import Flight, gpst_seconds
from datas.postproc.positions import aerostat_track, wind_frame
from datas.postproc.segments import Segment, flight_segments
from datas.postproc.wind import WindSeries, circular_mean_deg, wind_series, wind_stats

__all__ = [
    "SummaryConfig",
    "POSITION_BANDS_HZ",
    "TENSION_BANDS_HZ",
    "COHERENCE_BANDS_HZ",
    "QUADRATURE_BANDS_HZ",
    "segment_summaries",
    "flight_summaries",
    "DirectionOffsetsTest",
    "direction_offsets_test",
    "summary_key",
]

#: Bands for log band powers of positions (10 Hz) and tension (5 Hz), Hz.
POSITION_BANDS_HZ: tuple[tuple[float, float], ...] = (
    (0.004, 0.02),
    (0.02, 0.05),
    (0.05, 0.1),
    (0.1, 0.2),
    (0.2, 0.5),
    (0.5, 1.0),
    (1.0, 2.0),
    (2.0, 4.5),
)
TENSION_BANDS_HZ: tuple[tuple[float, float], ...] = (
    (0.004, 0.02),
    (0.02, 0.05),
    (0.05, 0.1),
    (0.1, 0.2),
    (0.2, 0.5),
    (0.5, 1.0),
    (1.0, 2.4),
)
COHERENCE_BANDS_HZ: tuple[tuple[float, float], ...] = ((0.02, 0.1), (0.1, 0.3), (0.3, 1.0))
#: Bands of the quadrature coherency (the lag of tension behind the geometry), Hz: a tension
#: time offset tau turns it by 2 pi f tau, most in the highest band below the 5 Hz
#: tension's Nyquist frequency.
QUADRATURE_BANDS_HZ: tuple[tuple[float, float], ...] = (*COHERENCE_BANDS_HZ, (1.0, 2.0))


@dataclass(frozen=True)
class SummaryConfig:
    """Choices of the summaries: Welch window, segment trimming, slow blocks."""

    window_s: float = 100.0
    settle_s: float = 0.0
    block_s: float = 10.0


def summary_key(
    segment_m: float, channel: str, statistic: str, band: tuple[float, float] | None
) -> str:
    b = "" if band is None else f"[{band[0]:g},{band[1]:g}]"
    return f"{segment_m:g}m/{channel}/{statistic}{b}"


def _sample_rate_hz(t: NDArray[np.float64]) -> float:
    """The nominal rate of stamps ``t`` (s), to 1 mHz.

    Stamps are float GPS seconds (about 1.4e9 in 2024), good to a few 1e-7 s, so the
    median interval of a 10 Hz topic reads 0.0999998 or 0.1000002 depending on the date;
    unrounded, the Welch bins would then fall on either side of a band edge that sits on
    a bin (0.1 Hz with 100 s windows) and a statistic would depend on the date.
    """
    return round(1.0 / float(np.median(np.diff(t))), 3)


def _band_mask(f: NDArray[np.float64], lo: float, hi: float) -> NDArray[np.bool_]:
    """Welch bins in the band (lo, hi]: a bin on an edge goes to the band below it whatever
    the rounding of ``f`` (half a bin of tolerance). Below, not above: the bin at 0.1 Hz
    carries the leakage of the 15 m pendulum line (0.092 Hz), which would swamp the
    0.1-0.2 Hz band (tried: a blind case of position noise lost its rank)."""
    half = 0.5 * (f[1] - f[0])
    return (f >= lo + half) & (f < hi + half)


def _uniform(t: NDArray[np.float64], x: NDArray[np.float64], fs: float) -> NDArray[np.float64]:
    grid = np.arange(t[0], t[-1], 1.0 / fs)
    return np.interp(grid, t, x)


def _onto_grid(
    grid: NDArray[np.float64], t0: float, xu: NDArray[np.float64], fs: float, fs_grid: float
) -> NDArray[np.float64]:
    """``xu`` (uniform at ``fs`` from ``t0``) at the times ``grid`` (spaced 1 / ``fs_grid``),
    low-passed first (zero phase, below 0.4 ``fs_grid``) where ``fs`` is the faster rate.

    Interpolating white position noise at another instrument's sample times averages it by
    an amount that depends on the two clocks' phase (none at coincident samples, half at
    midway ones), and sub-sampling folds the noise above the slower rate's Nyquist
    frequency into its band: the coherences would then depend on when the load cell
    happens to sample, which no page states. Filtered first, only the noise in the band is
    left, whatever the phase."""
    if fs > 1.25 * fs_grid and len(xu) > 30:
        sos = signal.butter(4, 0.4 * fs_grid, fs=fs, output="sos")
        xu = signal.sosfiltfilt(sos, xu)
    return np.interp(grid, t0 + np.arange(len(xu)) / fs, xu)


def _l_kurtosis(x: NDArray[np.float64]) -> float | None:
    """The L-kurtosis tau_4 = lambda_4 / lambda_2 (Hosking 1990: 0.123 for a Gaussian, -0.079
    for a sinusoid), or None for a record too flat to have one.

    Not the moment kurtosis: that one is dominated by the fourth power of a record's largest
    excursion, so one gust of 30 s in 10 min sets it (a tension kurtosis of 5.8 where the
    ensemble's members average 1.2 +- 1.1, skewness +1.9), and an ensemble of 8 then puts a
    ninth member beyond 6 of its sd 1 % of the time, 13 times a Gaussian statistic's rate
    (64 members at 30 m). tau_4, linear in the order statistics, measures the same shape
    with a near-Gaussian spread: 0.08 % there, and that gust 2.5 sd out, not 4.1."""
    if len(x) < 4 or not np.std(x) > 1e-9 * (np.abs(np.mean(x)) + 1.0):
        return None
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(stats.lmoment(x, order=4, standardize=True))


def _nperseg(n: int, fs: float, window_s: float, min_windows: int = 4) -> int:
    """Welch window: about ``window_s``, short enough for ``min_windows`` half-overlapping ones."""
    return int(min(round(window_s * fs), 2 * n // (min_windows + 1)))


def _band_powers(
    x: NDArray[np.float64], fs: float, bands: tuple[tuple[float, float], ...], window_s: float
) -> list[float | None]:
    nperseg = _nperseg(len(x), fs, window_s, min_windows=2)
    if nperseg < 64:
        return [None] * len(bands)
    f, p = signal.welch(x, fs=fs, nperseg=nperseg, detrend="linear")
    df = f[1] - f[0]
    out: list[float | None] = []
    for lo, hi in bands:
        m = _band_mask(f, lo, hi)
        if hi > fs / 2 or not m.any():
            out.append(None)
        else:
            out.append(float(np.log10(np.sum(p[m]) * df + 1e-30)))
    return out


Spectra = tuple[
    NDArray[np.float64], NDArray[np.complex128], NDArray[np.float64], NDArray[np.float64]
]


def _cross_spectra(
    a: NDArray[np.float64], b: NDArray[np.float64], fs: float, window_s: float
) -> Spectra | None:
    """Welch spectra (f, P_ab, P_aa, P_bb) of ``a`` and ``b``, once for both the coherences
    and the quadrature coherencies; None where the record is too short for them."""
    nperseg = _nperseg(len(a), fs, window_s)
    if nperseg < 64:
        return None
    kw = {"fs": fs, "nperseg": nperseg, "detrend": "linear"}
    f, pab = signal.csd(a, b, **kw)
    _, paa = signal.welch(a, **kw)
    _, pbb = signal.welch(b, **kw)
    return f, pab, paa, pbb


def _quadrature_coherencies(spectra: Spectra | None, fs: float) -> list[float | None]:
    """The imaginary part of the band-averaged coherency of ``a`` against ``b``, per band.

    It carries the lag between them (a(t) = b(t - tau) turns the coherency by 2 pi f tau)
    as a smooth function of the data: a lag taken from a cross-correlation peak or a phase
    slope jumps where the peak changes side or the phase unwraps across a gap, and its
    ensemble mean then jumps with the parameters a fit varies."""
    if spectra is None:
        return [None] * len(QUADRATURE_BANDS_HZ)
    f, pab, paa, pbb = spectra
    out: list[float | None] = []
    for lo, hi in QUADRATURE_BANDS_HZ:
        m = _band_mask(f, lo, hi)
        den = math.sqrt(float(np.sum(paa[m])) * float(np.sum(pbb[m]))) if m.any() else 0.0
        out.append(None if hi > fs / 2 or den <= 0 else float(np.imag(np.sum(pab[m])) / den))
    return out


def _coherences(spectra: Spectra | None, fs: float) -> list[float | None]:
    """Fisher z of the mean magnitude-squared coherence |P_ab|^2 / (P_aa P_bb), per band."""
    if spectra is None:
        return [None] * len(COHERENCE_BANDS_HZ)
    f, pab, paa, pbb = spectra
    coh = np.abs(pab) ** 2 / paa / pbb  # as scipy.signal.coherence
    out: list[float | None] = []
    for lo, hi in COHERENCE_BANDS_HZ:
        m = _band_mask(f, lo, hi)
        if not m.any() or hi > fs / 2:
            out.append(None)
        else:
            c = float(np.clip(np.mean(coh[m]), 1e-6, 1 - 1e-6))
            out.append(float(np.arctanh(np.sqrt(c))))  # Fisher z of the coherence magnitude
    return out


def _row(
    segment_m: float,
    channel: str,
    statistic: str,
    value: float,
    band: tuple[float, float] | None = None,
) -> dict:
    """One statistic as a row of :func:`flight_summaries`' table."""
    return {
        "segment_m": segment_m,
        "channel": channel,
        "statistic": statistic,
        "band_lo": None if band is None else band[0],
        "band_hi": None if band is None else band[1],
        "value": float(value),
        "key": summary_key(segment_m, channel, statistic, band),
    }


def segment_summaries(
    flight: Flight,
    seg: Segment,
    direction_deg: float,
    cfg: SummaryConfig,
) -> list[dict]:
    """The summary statistics of one segment, as rows (segment, channel, statistic, band)."""
    rows: list[dict] = []

    def add(
        channel: str, statistic: str, value: float | None, band: tuple[float, float] | None = None
    ) -> None:
        if value is not None and np.isfinite(value):
            rows.append(_row(seg.length_m, channel, statistic, value, band))

    t0 = seg.start_s + cfg.settle_s
    track = aerostat_track(flight).between(t0, seg.end_s)
    if len(track) < 100:
        return rows
    x, y, z = wind_frame(track, direction_deg)
    fs = _sample_rate_hz(track.t_s)
    xu, yu, zu = (_uniform(track.t_s, c, fs) for c in (x, y, z))
    horizontal = np.hypot(track.east_m, track.north_m)
    add("geometry", "mean_angle_rad", float(np.mean(np.arctan2(horizontal, track.up_m))))
    for name, c, cu in (("x", x, xu), ("y", y, yu), ("z", z, zu)):
        add(name, "mean_m", float(np.mean(c)))
        add(name, "log_sigma", float(np.log10(np.std(c, ddof=1) + 1e-12)))
        for band, v in zip(
            POSITION_BANDS_HZ, _band_powers(cu, fs, POSITION_BANDS_HZ, cfg.window_s), strict=True
        ):
            add(name, "log_power", v, band)
    add("z", "l_kurtosis", _l_kurtosis(zu))
    add("y", "l_kurtosis", _l_kurtosis(yu))
    if "/loadcell/tension" in flight:
        df = flight["/loadcell/tension"]
        tt = gpst_seconds(df)
        T = df["tension_n"].to_numpy(float)
        m = (tt >= t0) & (tt < seg.end_s) & np.isfinite(T)
        tt, T = tt[m], T[m]
        if len(T) >= 100:
            fs_t = _sample_rate_hz(tt)
            grid = np.arange(tt[0], tt[-1], 1.0 / fs_t)
            Tu = np.interp(grid, tt, T)
            zt = _onto_grid(grid, float(track.t_s[0]), zu, fs, fs_t)
            xt = _onto_grid(grid, float(track.t_s[0]), xu, fs, fs_t)
            add("tension", "mean_n", float(np.mean(T)))
            add("tension", "log_sigma", float(np.log10(np.std(T, ddof=1) + 1e-12)))
            add("tension", "l_kurtosis", _l_kurtosis(Tu))
            for band, v in zip(
                TENSION_BANDS_HZ,
                _band_powers(Tu, fs_t, TENSION_BANDS_HZ, cfg.window_s),
                strict=True,
            ):
                add("tension", "log_power", v, band)
            for other, c in (("z", zt), ("x", xt)):
                spectra = _cross_spectra(Tu, c, fs_t, cfg.window_s)
                for band, v in zip(COHERENCE_BANDS_HZ, _coherences(spectra, fs_t), strict=True):
                    add(f"tension~{other}", "coherence_z", v, band)
                for band, v in zip(
                    QUADRATURE_BANDS_HZ, _quadrature_coherencies(spectra, fs_t), strict=True
                ):
                    add(f"tension~{other}", "coherency_im", v, band)
    # the vanes: spread and slow wander of the direction (meander)
    vane_logs = []
    vane_blocks = []
    edges = _block_edges(t0, seg.end_s, cfg.block_s)
    for s in wind_series(flight):
        m = (s.t_dir_s >= t0) & (s.t_dir_s < seg.end_s)
        d = s.direction_deg[m]
        if len(d) >= 20:
            dev = (d - circular_mean_deg(d) + 180.0) % 360.0 - 180.0
            v = float(np.log10(np.std(dev, ddof=1) + 1e-6))
            vane_logs.append(v)
            add(f"vane_{s.height_m:g}m", "log_sigma", v)
            vane_blocks.append(_block_means(s.t_dir_s[m], dev, edges))
    if len(vane_logs) >= 2:
        # a wandering mean direction moves every vane alike, each one's own turbulence does
        # not: their mean is the sharper statistic of it
        add("vanes", "mean_log_sigma", float(np.mean(vane_logs)))
        # ... and it makes the vanes' slow swings agree, where each height's own
        # turbulence is independent of the others' (baseline-model.md): near 0 in the
        # baseline, the common wander's share of the variance under a meander
        pairs = [
            _block_corr_z(vane_blocks[i], vane_blocks[j])
            for i in range(len(vane_blocks))
            for j in range(i + 1, len(vane_blocks))
        ]
        pairs = [p for p in pairs if p is not None]
        if pairs:
            add("vanes~vanes", "block_corr_z", float(np.mean(pairs)))
    if vane_blocks:
        # the aerostat follows the wander: its transverse position swings with the vanes
        # (the baseline's aerostat turbulence is independent of every vane's)
        with warnings.catch_warnings():  # a block no vane saw stays NaN, silently
            warnings.simplefilter("ignore", RuntimeWarning)
            vanes_mean = np.nanmean(np.vstack(vane_blocks), axis=0)
        add("y~vanes", "block_corr_z", _block_corr_z(_block_means(track.t_s, y, edges), vanes_mean))
    return rows


def _block_edges(t0: float, t1: float, block_s: float) -> NDArray[np.float64]:
    n = int((t1 - t0) // block_s)
    return t0 + block_s * np.arange(n + 1)


def _block_means(
    t: NDArray[np.float64], x: NDArray[np.float64], edges: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Means of ``x`` over the blocks between ``edges`` (NaN for an empty block)."""
    if len(edges) < 2:
        return np.empty(0)
    k = np.searchsorted(edges, t, side="right") - 1
    ok = (k >= 0) & (k < len(edges) - 1) & np.isfinite(x)
    sums = np.bincount(k[ok], weights=x[ok], minlength=len(edges) - 1)
    counts = np.bincount(k[ok], minlength=len(edges) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def _block_corr_z(a: NDArray[np.float64], b: NDArray[np.float64]) -> float | None:
    """Fisher z of the correlation of two block-mean series (None for fewer than 6 blocks)."""
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 6:
        return None
    a, b = a[ok] - a[ok].mean(), b[ok] - b[ok].mean()
    den = math.sqrt(float(np.sum(a * a) * np.sum(b * b)))
    if not den > 0:
        return None
    r = float(np.clip(np.sum(a * b) / den, -0.999999, 0.999999))
    return float(np.arctanh(r))


def _block_directions(s: WindSeries, edges: Sequence[NDArray[np.float64]]) -> list[float] | None:
    """A vane's circular mean direction over each block between ``edges`` (one array of
    edges a segment), deg; None if any block has fewer than 20 readings."""
    out = []
    for e in edges:
        for a, b in zip(e[:-1], e[1:], strict=True):
            m = (s.t_dir_s >= a) & (s.t_dir_s < b)
            if m.sum() < 20:
                return None
            out.append(circular_mean_deg(s.direction_deg[m]))
    return out


def _direction_offsets_t(
    series: Sequence[WindSeries], segs: Sequence[Segment], block_s: float | None = None
) -> dict[float, float]:
    """How far each segment's mean direction strays from the flight's, against the vanes'
    own sampling errors: per segment, the cube root of the mean square of t-ratios over
    its blocks of about ``block_s`` (None: one block, the segment: (t^2)^(1/3)).

    The vanes' block means form a two-way layout (vane x block, deg). Its residual (what
    neither a vane's own bias nor the block's common offset explains) is each vane's own
    sampling error, so each block's offset from the flight's mean over its standard error
    (a t-ratio) does not depend on how large those errors are: not on how the turbulence
    was made, nor on the blocks' length, and a vane set a few degrees off does not count.
    Empty for fewer than two vanes seen in every block, or two blocks.

    Whole segments: over 12 simulated 3 x 5 min flights with a meander of the blind
    harness's sizes, the second largest of the three reads a median 8 null sd's high
    (36 segments without one: at most 2.1), against 4.4 with 100 s blocks, whose residual
    has 16 degrees of freedom against 4 but whose means carry more turbulence."""
    layout = _offset_t_ratios(series, segs, block_s)
    if layout is None:
        return {}
    t, per_segment, _ = layout
    out, k = {}, 0
    for seg, n in zip(segs, per_segment, strict=True):
        out[seg.length_m] = float(np.mean(t[k : k + n] ** 2) ** (1.0 / 3.0))
        k += n
    return out


def _offset_t_ratios(
    series: Sequence[WindSeries], segs: Sequence[Segment], block_s: float | None
) -> tuple[NDArray[np.float64], list[int], int] | None:
    """The two-way layout's t-ratios, one a block; the blocks of each segment; the vanes."""
    edges = []
    for seg in segs:
        dur = seg.end_s - seg.start_s
        n = 1 if block_s is None else max(1, int(dur // block_s))
        edges.append(np.linspace(seg.start_s, seg.end_s, n + 1))
    rows = [r for r in (_block_directions(s, edges) for s in series) if r is not None]
    n_blocks = sum(len(e) - 1 for e in edges)
    if len(rows) < 2 or n_blocks < 2:
        return None
    x = np.array(rows)
    x = (x - circular_mean_deg(x.ravel()) + 180.0) % 360.0 - 180.0
    V, J = x.shape
    block_mean = x.mean(axis=0)
    resid = x - block_mean[None, :] - x.mean(axis=1)[:, None] + x.mean()
    ms_resid = float(np.sum(resid**2)) / ((V - 1) * (J - 1))
    if not ms_resid > 0.0:
        return None
    t = (block_mean - block_mean.mean()) / math.sqrt(ms_resid / V)
    return t, [len(e) - 1 for e in edges], V


@dataclass(frozen=True)
class DirectionOffsetsTest:
    """Whether one mean direction holds for the whole flight, judged by the vanes alone:
    the two-way layout's F for the segments (vane x segment means), ``F`` on ``dof``
    degrees of freedom, and its p-value. Under a constant mean direction it is F(S - 1,
    (V - 1)(S - 1)) distributed however large the vanes' errors are (each height's
    turbulence its own, so the residual is theirs and nothing else), which no ensemble
    has to estimate."""

    F: float
    dof: tuple[int, int]
    p: float


def direction_offsets_test(flight: Flight) -> DirectionOffsetsTest | None:
    """The flight's :class:`DirectionOffsetsTest` (None without two vanes and segments)."""
    segs = flight_segments(flight, aerostat_track(flight))
    layout = _offset_t_ratios(wind_series(flight), segs, None)
    if layout is None:
        return None
    t, _, V = layout
    S = len(t)
    F = float(np.sum(t**2)) / (S - 1)  # sum of t^2 = SS_segments / MS_residual
    dof = (S - 1, (V - 1) * (S - 1))
    return DirectionOffsetsTest(F=F, dof=dof, p=float(stats.f.sf(F, *dof)))


def flight_summaries(flight: Flight, cfg: SummaryConfig | None = None) -> pd.DataFrame:
    """Summary statistics of every segment of ``flight`` (one row per statistic)."""
    cfg = cfg or SummaryConfig()
    track = aerostat_track(flight)
    segs = flight_segments(flight, track)
    series = wind_series(flight)
    fw = wind_stats(series) if series else None
    rows: list[dict] = []
    offsets = _direction_offsets_t(series, segs)
    for seg in segs:
        sw = wind_stats(series, seg.start_s, seg.end_s) if series else None
        if sw is not None and sw.direction_deg is not None:
            direction = sw.direction_deg
        elif fw is not None and fw.direction_deg is not None:
            direction = fw.direction_deg
        else:
            tr = track.between(seg.start_s, seg.end_s)
            direction = float(
                np.degrees(np.arctan2(-np.mean(tr.east_m), -np.mean(tr.north_m))) % 360
            )
        rows.extend(segment_summaries(flight, seg, direction, cfg))
        if seg.length_m in offsets:
            # the baseline's mean direction is one for the whole flight, so the vanes'
            # segment means differ from the flight's only by the vanes' own sampling
            # errors; a wandering direction moves them together (by several degrees
            # where its time scale is a minute or more). (t^2)^(1/3): nearer Gaussian,
            # as Wilson-Hilferty's cube root of a chi-square
            rows.append(_row(seg.length_m, "vanes", "offset_t2_cbrt", offsets[seg.length_m]))
    return pd.DataFrame(
        rows, columns=["segment_m", "channel", "statistic", "band_lo", "band_hi", "value", "key"]
    )

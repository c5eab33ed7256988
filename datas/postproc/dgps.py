"""`datas dgps`: the rover antenna relative to the base antenna, post-processed with RTKLIB.

The paper (AIAA 2005-7390) post-processed the rover FlexPak against the base DL-4 with GrafNav
for about 5 cm at 10 Hz; here the same carrier-phase baseline comes from RTKLIB 2.4.3 (through
``pyrtklib``): kinematic mode, L1+L2, fix-and-hold ambiguity resolution, 15 degree elevation
mask, Saastamoinen troposphere at both ends (the aerostat flies up to ~100 m above the base),
the base fixed at a known position. The result is written as ``/dgps/rover_enu``
(``datas.Baseline``, flight-format.md) into a copy of the flight, with RINEX and RTKLIB's
``.pos`` solution file on request.

Inputs
------
- a flight file (:func:`dgps_flight`): the rover's and base's bytes from ``/raw/<device>``, the
  base position from ``datas.site``;
- two NovAtel log files (:func:`dgps_logs`);
- RINEX observation files and navigation data (:func:`dgps_rinex`).

The pipeline
------------
1. The raw NovAtel bytes go to RINEX observations through RTKLIB's converter (``convrnx``,
   OEM4 decoder: RANGEB, RANGECMPB; corrupt frames fail their CRC and are skipped) and, if the
   receivers logged RAWEPHEMB, RINEX navigation data.
2. GPSEPHEM, which the DATAS receivers log and RTKLIB's OEM4 decoder does not read, is decoded
   with NovAtel EDIE (``NovatelParser``), mapped into RTKLIB's ``eph_t`` and written as RINEX
   navigation data by RTKLIB's writer (:mod:`datas.postproc._rinex`).
3. RTKLIB reads the RINEX files (``readrnxt``, ``sortobs``, ``uniqnav``) and its kinematic
   filter (``rtkinit``, ``rtkpos``) runs over every rover epoch; RTKLIB's ``outsol`` writes the
   ``.pos`` file (:mod:`datas.postproc._rtklib`).
4. The ECEF solutions become east/north/up of the base with RTKLIB's ``xyz2enu`` rotation and
   the ENU sigmas from RTKLIB's full covariance.

What is written by hand, and why
--------------------------------
- The GPSEPHEM -> ``eph_t`` mapping (field names, toe week across a rollover, the URA index):
  RTKLIB 2.4.3's ``novatel.c`` has no GPSEPHEM decoder.
- The epoch loop of postpos.c's ``procpos``/``inputobs`` (pair each rover epoch with the last
  base epoch at or before it, drop satellites of unused systems, call ``rtkpos``): calling
  ``postpos`` itself would give the same solutions (the tests check that it does), but it
  holds the interpreter for the whole run with no progress hook and hands its solutions back
  only as a text file.
- ``avepos`` and the RINEX-header base of postpos.c (static functions pyrtklib cannot reach):
  the mean of RTKLIB ``pntpos`` solutions at 1 Hz, and APPROX POSITION plus ANTENNA DELTA.
- The copy of the flight file, message by message through :class:`datas.flight.FlightWriter`.

No positioning, ephemeris, troposphere or ambiguity mathematics is written here.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from datas.errors import ConfigError, FlightFormatError
from datas.flight import FlightInfo, FlightWriter, TimeInfo, iter_raw_messages
from datas.flight.reader import _ReadState
from datas.gpstime import (
    GPS_EPOCH_POSIX_NS,
    gpst_ns_to_utc_datetime,
    gpst_ns_to_week_tow,
    leap_seconds_at_gpst,
)
from datas.postproc import _rinex, _rtklib
from datas.postproc._rtklib import DgpsError

__all__ = [
    "BASELINE_TOPIC",
    "BasePosition",
    "DgpsError",
    "DgpsOptions",
    "DgpsResult",
    "Progress",
    "average_base_position",
    "default_output",
    "dgps_flight",
    "dgps_logs",
    "dgps_rinex",
    "write_baseline_flight",
]

#: The topic :func:`dgps_flight` writes (flight-format.md).
BASELINE_TOPIC = "/dgps/rover_enu"
BASELINE_SCHEMA = "datas.Baseline"
#: Metadata record describing how the baseline was made.
DGPS_RECORD = "datas.dgps"

#: ``progress(stage, done, total)``; ``total`` is 0 when unknown.
Progress = Callable[[str, int, int], None]

_AR_MODES = tuple(_rtklib.AR_MODES)
_SYSTEMS = tuple(_rtklib.SYSTEMS)
_RINEX_VERSIONS = ("3.03", "2.11")
_MAX_AGE_NS = 30 * 10**9  # RTKLIB's maxtdiff: a base epoch older than this is not used
_SITE_WARN_M = 20.0  # note when the base given is this far from the base's own solution


# --------------------------------------------------------------------------------------------
# options and results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DgpsOptions:
    """How the baseline is computed.

    Attributes
    ----------
    elevation_mask_deg : float
        Satellites below this elevation are not used (RTKLIB ``elmin``).
    ar_mode : str
        Integer ambiguity resolution: ``"fix-and-hold"`` (default), ``"continuous"``,
        ``"instantaneous"`` or ``"off"`` (float only).
    ar_ratio : float
        Ratio-test threshold for accepting a fix (RTKLIB ``thresar[0]``).
    frequencies : int
        1 (L1) or 2 (L1+L2).
    systems : tuple of str
        GNSS used: any of ``"GPS"``, ``"GLONASS"``, ``"Galileo"``, ``"QZSS"``, ``"BeiDou"``,
        ``"SBAS"``.
    troposphere : str
        ``"saastamoinen"`` (default) or ``"off"``.
    interpolate_base : bool
        Interpolate the base observations to the rover epoch (RTKLIB ``intpref``) instead of
        using the last base epoch at or before it.
    base_position : (lat_deg, lon_deg, height_m) or None
        The base antenna (WGS84, ellipsoidal height). None: from the flight's ``datas.site``,
        the RINEX header, or the base's own solution (see ``base_average``).
    base_average : bool
        Average the base receiver's own position solutions (BESTPOS/BESTXYZ; RTKLIB
        single-point positions where there are none) rather than use ``datas.site`` or the
        RINEX header.
    rinex_version : str
        ``"3.03"`` or ``"2.11"`` for the RINEX files written.
    """

    elevation_mask_deg: float = 15.0
    ar_mode: str = "fix-and-hold"
    ar_ratio: float = 3.0
    frequencies: int = 2
    systems: tuple[str, ...] = ("GPS",)
    troposphere: str = "saastamoinen"
    interpolate_base: bool = False
    base_position: tuple[float, float, float] | None = None
    base_average: bool = False
    rinex_version: str = "3.03"

    def __post_init__(self) -> None:
        if not 0.0 <= self.elevation_mask_deg < 90.0:
            raise ConfigError(
                f"elevation mask = {self.elevation_mask_deg} deg; expected 0 to 90 (exclusive)"
            )
        if self.ar_mode not in _AR_MODES:
            raise ConfigError(f"ar mode {self.ar_mode!r}; expected one of {', '.join(_AR_MODES)}")
        if not self.ar_ratio >= 1.0:
            raise ConfigError(f"ar ratio = {self.ar_ratio}; expected >= 1")
        if self.frequencies not in (1, 2):
            raise ConfigError(f"frequencies = {self.frequencies}; expected 1 (L1) or 2 (L1+L2)")
        bad = [s for s in self.systems if s not in _SYSTEMS]
        if bad or not self.systems:
            raise ConfigError(
                f"systems {', '.join(bad) or '(none)'}; expected some of {', '.join(_SYSTEMS)}"
            )
        if self.troposphere not in _rtklib.TROPOSPHERE:
            raise ConfigError(f"troposphere {self.troposphere!r}; expected saastamoinen or off")
        if self.rinex_version not in _RINEX_VERSIONS:
            raise ConfigError(
                f"RINEX version {self.rinex_version!r}; expected {' or '.join(_RINEX_VERSIONS)}"
            )
        if self.base_position is not None:
            lat, lon, h = (float(x) for x in self.base_position)
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 360.0 and -1e4 < h < 1e5):
                raise ConfigError(
                    f"base position {lat}, {lon}, {h}: expected latitude -90 to 90 deg, "
                    "longitude -180 to 360 deg, ellipsoidal height in m"
                )
            if self.base_average:
                raise ConfigError("give either a base position or base averaging, not both")

    def describe(self) -> str:
        """One line: ``kinematic, fix-and-hold, L1+L2, GPS, elevation mask 15 deg``."""
        freq = "L1" if self.frequencies == 1 else "L1+L2"
        return (
            f"kinematic, {self.ar_mode}, {freq}, {'+'.join(self.systems)}, "
            f"elevation mask {self.elevation_mask_deg:g} deg, troposphere {self.troposphere}"
        )


@dataclass(frozen=True)
class BasePosition:
    """The base antenna used for the baseline (WGS84) and where it came from."""

    lat_deg: float
    lon_deg: float
    height_m: float
    source: str  # "given", "datas.site", "RINEX header", "own solution", "single-point"
    detail: str = ""

    @property
    def ecef(self) -> tuple[float, float, float]:
        x, y, z = _rtklib.geodetic_to_ecef(self.lat_deg, self.lon_deg, self.height_m)
        return x, y, z

    @classmethod
    def from_ecef(cls, xyz: Sequence[float], source: str, detail: str = "") -> BasePosition:
        lat, lon, h = _rtklib.ecef_to_geodetic(xyz)
        return cls(lat, lon, h, source, detail)

    def describe(self) -> str:
        what = f"{self.source}: {self.detail}" if self.detail else self.source
        return f"{self.lat_deg:.8f}, {self.lon_deg:.8f}, {self.height_m:.3f} m ({what})"


@dataclass(frozen=True, eq=False)
class DgpsResult:
    """The baseline of every rover epoch RTKLIB solved, and how it went.

    Attributes
    ----------
    gpst_ns : ndarray of int64
        Rover observation epoch (its time tag), GPST ns.
    east_m, north_m, up_m : ndarray
        Rover antenna minus base antenna, in the base's local east-north-up frame.
    sigma_east_m, sigma_north_m, sigma_up_m : ndarray
        RTKLIB's standard deviations, rotated into east-north-up.
    quality : ndarray of str
        ``"fixed"``, ``"float"``, ``"dgps"`` or ``"single"`` per epoch.
    num_sats : ndarray of int
        Satellites in the solution.
    ratio : ndarray
        Ambiguity ratio test (0 when RTKLIB did not try to fix).
    rover_epochs : int
        Rover epochs with observations (solved or not).
    base : BasePosition
    options : DgpsOptions
    run_time_s : float
        Wall time of the whole run.
    baseline_time_s : float
        Wall time of RTKLIB's filter alone.
    output : Path or None
        The flight file written.
    pos_file : Path or None
        RTKLIB's solution file written.
    rinex_files : tuple of Path
        RINEX files written (with ``rinex_dir``).
    notes : tuple of str
        What a user should know (corrupt frames skipped, a base far from its own solution...).
    """

    gpst_ns: NDArray[np.int64]
    east_m: NDArray[np.float64]
    north_m: NDArray[np.float64]
    up_m: NDArray[np.float64]
    sigma_east_m: NDArray[np.float64]
    sigma_north_m: NDArray[np.float64]
    sigma_up_m: NDArray[np.float64]
    quality: NDArray[np.str_]
    num_sats: NDArray[np.int64]
    ratio: NDArray[np.float64]
    rover_epochs: int
    base: BasePosition
    options: DgpsOptions
    run_time_s: float = 0.0
    baseline_time_s: float = 0.0
    output: Path | None = None
    pos_file: Path | None = None
    rinex_files: tuple[Path, ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def epochs(self) -> int:
        """Epochs with a solution."""
        return len(self.gpst_ns)

    @property
    def counts(self) -> dict[str, int]:
        """Epochs per quality."""
        return dict(Counter(self.quality.tolist()))

    @property
    def fixed(self) -> int:
        return int(np.count_nonzero(self.quality == "fixed"))

    @property
    def fix_rate(self) -> float:
        """Fixed epochs over solved epochs, as RTKLIB counts ("543 of 545 fixed")."""
        return self.fixed / self.epochs if self.epochs else 0.0

    @property
    def solved_rate(self) -> float:
        """Solved epochs over rover epochs (those with observations)."""
        return self.epochs / self.rover_epochs if self.rover_epochs else 0.0

    @property
    def length_m(self) -> NDArray[np.float64]:
        """Baseline length per epoch."""
        return np.sqrt(self.east_m**2 + self.north_m**2 + self.up_m**2)

    def _fixed_length(self) -> NDArray[np.float64]:
        return self.length_m[self.quality == "fixed"]

    @property
    def length_mean_m(self) -> float:
        """Mean baseline length over fixed epochs (NaN without any)."""
        x = self._fixed_length()
        return float(x.mean()) if len(x) else math.nan

    @property
    def length_scatter_m(self) -> float:
        """Standard deviation of the baseline length over fixed epochs (NaN without two)."""
        x = self._fixed_length()
        return float(x.std(ddof=1)) if len(x) > 1 else math.nan

    @property
    def length_range_m(self) -> tuple[float, float]:
        """Shortest and longest fixed baseline (NaN without any)."""
        x = self._fixed_length()
        return (float(x.min()), float(x.max())) if len(x) else (math.nan, math.nan)

    @property
    def epochs_per_s(self) -> float:
        """Rover epochs per second of RTKLIB's filter."""
        return self.rover_epochs / self.baseline_time_s if self.baseline_time_s > 0 else math.inf

    def payloads(self) -> Iterator[tuple[int, dict[str, Any]]]:
        """``(gpst_ns, datas.Baseline payload)`` per epoch, in time order."""
        cols = (
            self.east_m.tolist(),
            self.north_m.tolist(),
            self.up_m.tolist(),
            self.sigma_east_m.tolist(),
            self.sigma_north_m.tolist(),
            self.sigma_up_m.tolist(),
        )
        for i, g in enumerate(self.gpst_ns.tolist()):
            week, tow = gpst_ns_to_week_tow(g)
            yield (
                g,
                {
                    "gps_week": week,
                    "tow_s": tow,
                    "east_m": cols[0][i],
                    "north_m": cols[1][i],
                    "up_m": cols[2][i],
                    "sigma_east_m": cols[3][i],
                    "sigma_north_m": cols[4][i],
                    "sigma_up_m": cols[5][i],
                    "quality": str(self.quality[i]),
                    "num_sats": int(self.num_sats[i]),
                    "ar_ratio": float(self.ratio[i]),
                },
            )

    def record(self) -> dict[str, str]:
        """The ``datas.dgps`` metadata record (strings)."""
        lo, hi = self.length_range_m
        out = {
            "engine": _rtklib.rtklib_version(),
            "processing": self.options.describe(),
            "base_lat_deg": repr(self.base.lat_deg),
            "base_lon_deg": repr(self.base.lon_deg),
            "base_height_m": repr(self.base.height_m),
            "base_source": self.base.source,
            "base_detail": self.base.detail,
            "rover_epochs": str(self.rover_epochs),
            "solutions": str(self.epochs),
            "fixed": str(self.fixed),
            "fix_rate": f"{self.fix_rate:.4f}",
            "solved_rate": f"{self.solved_rate:.4f}",
            "length_mean_m": f"{self.length_mean_m:.4f}",
            "length_scatter_m": f"{self.length_scatter_m:.4f}",
            "length_min_m": f"{lo:.4f}",
            "length_max_m": f"{hi:.4f}",
        }
        if self.notes:
            out["notes"] = "; ".join(self.notes)
        return out

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready summary (no per-epoch arrays)."""
        lo, hi = self.length_range_m
        return {
            "rover_epochs": self.rover_epochs,
            "solutions": self.epochs,
            "counts": self.counts,
            "fix_rate": self.fix_rate,
            "solved_rate": self.solved_rate,
            "length_mean_m": _finite(self.length_mean_m),
            "length_scatter_m": _finite(self.length_scatter_m),
            "length_min_m": _finite(lo),
            "length_max_m": _finite(hi),
            "base": asdict(self.base),
            "options": asdict(self.options),
            "engine": _rtklib.rtklib_version(),
            "run_time_s": self.run_time_s,
            "baseline_time_s": self.baseline_time_s,
            "output": None if self.output is None else str(self.output),
            "pos_file": None if self.pos_file is None else str(self.pos_file),
            "rinex_files": [str(p) for p in self.rinex_files],
            "notes": list(self.notes),
        }


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _report(progress: Progress | None, stage: str) -> Callable[[int, int], None] | None:
    if progress is None:
        return None
    return lambda done, total: progress(stage, done, total)


@contextmanager
def _workdir(rinex_dir: os.PathLike[str] | str | None) -> Iterator[tuple[Path, bool]]:
    """The folder for RINEX and .pos files: ``rinex_dir`` (kept) or a temporary one."""
    if rinex_dir is not None:
        d = Path(rinex_dir)
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"{d}: cannot create the RINEX folder: {e.strerror}") from None
        yield d, True
    else:
        with tempfile.TemporaryDirectory(prefix="datas-dgps-") as t:
            yield Path(t), False


def average_base_position(
    scan_or_log: _rinex.LogScan | os.PathLike[str] | str,
) -> BasePosition | None:
    """The mean of a base receiver's own solutions (SOL_COMPUTED BESTPOS/BESTXYZ/...), ECEF.

    Parameters
    ----------
    scan_or_log : LogScan or path
        A NovAtel log (or its scan). None when it holds no computed solution.
    """
    scan = (
        scan_or_log if isinstance(scan_or_log, _rinex.LogScan) else _rinex.scan_novatel(scan_or_log)
    )
    xyz = scan.positions_ecef
    if len(xyz) == 0:
        return None
    mean = xyz.mean(axis=0)
    spread = float(np.sqrt(((xyz - mean) ** 2).sum(axis=1).mean()))
    logs = ", ".join(f"{n} {name}" for name, n in scan.position_logs.most_common())
    return BasePosition.from_ecef(
        mean, "own solution", f"mean of {logs} solutions, {spread:.2f} m rms scatter"
    )


def _check_inputs(data: _rtklib.RinexData, rover: str, base: str) -> None:
    for label, n in ((rover, data.rover_obs), (base, data.base_obs)):
        if n == 0:
            raise DgpsError(f"{label}: no observations RTKLIB can read")
    if data.ephemerides == 0:
        raise DgpsError(
            f"no GPS ephemerides in {rover} or {base} (GPSEPHEM or RAWEPHEM logs, "
            "or a RINEX navigation file, are needed)"
        )
    r, b = data.span(1), data.span(2)
    if r is not None and b is not None and (r[1] < b[0] - _MAX_AGE_NS or b[1] < r[0]):
        raise DgpsError(f"{rover} ({_span(r)}) and {base} ({_span(b)}) have no time in common")


def _span(span: tuple[int, int]) -> str:
    a, b = (gpst_ns_to_utc_datetime(x) for x in span)
    return f"{a:%Y-%m-%d %H:%M:%S} to {b:%H:%M:%S} UTC"


def _solve(
    data: _rtklib.RinexData,
    base: BasePosition,
    options: DgpsOptions,
    *,
    pos_file: Path | None,
    inputs: Sequence[str],
    progress: Progress | None,
    notes: list[str],
) -> DgpsResult:
    """RTKLIB's kinematic filter over ``data`` against ``base``: the result without output."""
    base_ecef = base.ecef
    holder, opt = _rtklib.processing_options(
        base_ecef=base_ecef,
        elevation_mask_deg=options.elevation_mask_deg,
        ar_mode=options.ar_mode,
        ar_ratio=options.ar_ratio,
        frequencies=options.frequencies,
        systems=options.systems,
        troposphere=options.troposphere,
        interpolate_base=options.interpolate_base,
    )
    header = [f"program   : datas dgps ({_rtklib.rtklib_version()})"]
    header += [f"inp file  : {f}" for f in inputs]
    header.append(f"base      : {base.describe()}")
    t0 = time.perf_counter()
    sol = _rtklib.kinematic(
        data, opt, pos_file=pos_file, pos_header=header, progress=_report(progress, "baseline")
    )
    elapsed = time.perf_counter() - t0
    del holder
    enu, sig = _rtklib.enu_baseline(sol, base_ecef)
    ok = np.isfinite(enu).all(axis=1) & np.isfinite(sig).all(axis=1)
    if not ok.all():
        notes.append(f"{int((~ok).sum())} epoch(s) with a non-finite solution were dropped")
    quality = np.array([_rtklib.QUALITY.get(int(s), "single") for s in sol.stat], dtype=str)
    if sol.rover_epochs and not len(sol.gpst_ns):
        notes.append("RTKLIB solved no epoch")
    return DgpsResult(
        gpst_ns=sol.gpst_ns[ok],
        east_m=enu[ok, 0],
        north_m=enu[ok, 1],
        up_m=enu[ok, 2],
        sigma_east_m=sig[ok, 0],
        sigma_north_m=sig[ok, 1],
        sigma_up_m=sig[ok, 2],
        quality=quality[ok] if len(quality) else np.array([], dtype=str),
        num_sats=sol.ns[ok],
        ratio=sol.ratio[ok],
        rover_epochs=sol.rover_epochs,
        base=base,
        options=options,
        baseline_time_s=elapsed,
        pos_file=pos_file,
        notes=tuple(notes),
    )


def _given_base(options: DgpsOptions) -> BasePosition | None:
    if options.base_position is None:
        return None
    lat, lon, h = (float(x) for x in options.base_position)
    return BasePosition(lat, lon, h, "given")


def _single_point_base(data: _rtklib.RinexData, options: DgpsOptions) -> BasePosition:
    holder, opt = _rtklib.processing_options(
        base_ecef=(0.0, 0.0, 0.0),
        elevation_mask_deg=options.elevation_mask_deg,
        ar_mode=options.ar_mode,
        ar_ratio=options.ar_ratio,
        frequencies=options.frequencies,
        systems=options.systems,
        troposphere=options.troposphere,
        interpolate_base=options.interpolate_base,
    )
    opt.mode = _rtklib.rtklib().PMODE_SINGLE
    xyz, n = _rtklib.average_single_position(data, opt, rcv=2)
    del holder
    return BasePosition.from_ecef(xyz, "single-point", f"mean of {n} RTKLIB single-point fixes")


# --------------------------------------------------------------------------------------------
# RINEX inputs
# --------------------------------------------------------------------------------------------


def _paths(x: os.PathLike[str] | str | Sequence[os.PathLike[str] | str]) -> list[Path]:
    if isinstance(x, (str, os.PathLike)):
        return [Path(x)]
    return [Path(p) for p in x]


def dgps_rinex(
    rover_obs: os.PathLike[str] | str | Sequence[os.PathLike[str] | str],
    base_obs: os.PathLike[str] | str | Sequence[os.PathLike[str] | str],
    nav: os.PathLike[str] | str | Sequence[os.PathLike[str] | str],
    output: os.PathLike[str] | str | None = None,
    *,
    options: DgpsOptions = DgpsOptions(),
    rinex_dir: os.PathLike[str] | str | None = None,
    progress: Progress | None = None,
) -> DgpsResult:
    """The kinematic baseline of RINEX observation files (the same engine as the others).

    Parameters
    ----------
    rover_obs, base_obs : path or paths
        RINEX observation files of the rover and of the base.
    nav : path or paths
        RINEX navigation files.
    output : path, optional
        Write a flight file holding ``/dgps/rover_enu`` there.
    options : DgpsOptions
        The base is ``options.base_position``, else the base file's header position (APPROX
        POSITION + ANTENNA DELTA), or with ``base_average`` the mean of RTKLIB single-point
        positions of the base.
    rinex_dir : path, optional
        Write RTKLIB's solution file ``ROVER.pos`` there.
    """
    t0 = time.perf_counter()
    rovers, bases, navs = _paths(rover_obs), _paths(base_obs), _paths(nav)
    for p in (*rovers, *bases, *navs):
        if not p.is_file():
            raise DgpsError(f"{p}: no such RINEX file")
    notes: list[str] = []
    with _workdir(rinex_dir) as (work, keep), _rtklib.RinexData(rovers, bases, navs) as data:
        _check_inputs(data, str(rovers[0]), str(bases[0]))
        base = _given_base(options)
        if base is None and options.base_average:
            base = _single_point_base(data, options)
        if base is None:
            xyz = _rtklib.header_position(data.base_sta)
            if xyz is None:
                raise DgpsError(
                    f"{bases[0]}: the RINEX header gives no APPROX POSITION; give the base "
                    "position (--base-position LAT,LON,H) or average it (--base-average)"
                )
            base = BasePosition.from_ecef(xyz, "RINEX header", f"APPROX POSITION of {bases[0]}")
        pos = work / f"{rovers[0].stem}.pos" if keep else None
        result = _solve(
            data,
            base,
            options,
            pos_file=pos,
            inputs=[str(p) for p in (*rovers, *bases, *navs)],
            progress=progress,
            notes=notes,
        )
    if output is not None:
        result = write_baseline_flight(result, output, name=rovers[0].stem, progress=progress)
    return replace(result, run_time_s=time.perf_counter() - t0)


# --------------------------------------------------------------------------------------------
# NovAtel logs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Raw:
    """A receiver's bytes as a file, and what it is called in messages."""

    path: Path
    label: str  # "/raw/rover" or the log's path
    marker: str  # RINEX MARKER NAME


def _from_raw(
    rover: _Raw,
    base: _Raw,
    *,
    options: DgpsOptions,
    site_base: BasePosition | None,
    extra_nav: Sequence[Path],
    work: Path,
    keep: bool,
    name: str,
    progress: Progress | None,
    notes: list[str],
) -> tuple[DgpsResult, tuple[Path, ...]]:
    """Raw NovAtel bytes of both receivers to the baseline (RINEX in ``work``)."""
    scans = {}
    for role, raw in (("rover", rover), ("base", base)):
        scans[role] = _rinex.scan_novatel(raw.path, _report(progress, f"decoding {role}"))
        s = scans[role]
        if s.bad_frames:
            notes.append(
                f"{raw.label}: {s.bad_frames} corrupt or cut frame(s) skipped "
                "(what they held is missing; the rest is processed)"
            )
    own = average_base_position(scans["base"])
    base_pos = _given_base(options)
    if base_pos is None:
        # averaging (asked for, or without a site): None here means RTKLIB single-point below
        base_pos = own if options.base_average or site_base is None else site_base
    if base_pos is not None and own is not None and base_pos.source != "own solution":
        d = math.dist(base_pos.ecef, own.ecef)
        if d > _SITE_WARN_M:
            notes.append(
                f"the base position ({base_pos.source}) is {d:.0f} m from the base receiver's "
                "own mean solution; RTKLIB's filter rejects the epochs when the base is more "
                "than about 30 m off (check it, or use --base-average)"
            )

    if progress is not None:
        progress("RINEX", 0, 3)
    ver = options.rinex_version
    files: list[Path] = []
    obs: dict[str, Path] = {}
    navs: list[Path] = []
    for i, (role, raw) in enumerate((("rover", rover), ("base", base))):
        approx = base_pos.ecef if role == "base" and base_pos is not None else None
        o, n = _rinex.obs_to_rinex(
            raw.path,
            work / f"{name}-{role}.obs",
            work / f"{name}-{role}-rawephem.nav",
            marker=raw.marker,
            version=ver,
            approx_ecef=approx,
        )
        if o is None:
            raise DgpsError(
                f"{raw.label}: no observations RTKLIB can read (RANGEB or RANGECMPB logs are "
                "needed for a baseline)"
            )
        obs[role] = o
        files.append(o)
        if n is not None:
            navs.append(n)
            files.append(n)
        if progress is not None:
            progress("RINEX", i + 1, 3)
    ephs = scans["rover"].ephemerides + scans["base"].ephemerides
    if ephs:
        nav = work / f"{name}.nav"
        written, bad = _rinex.write_nav(nav, ephs, version=ver)
        if bad:
            notes.append(f"{bad} GPSEPHEM log(s) could not be converted and were skipped")
        if written:
            navs.append(nav)
            files.append(nav)
    if progress is not None:
        progress("RINEX", 3, 3)
    navs += list(extra_nav)
    with _rtklib.RinexData([obs["rover"]], [obs["base"]], navs) as data:
        _check_inputs(data, rover.label, base.label)
        if base_pos is None:
            base_pos = _single_point_base(data, options)
            notes.append(
                f"{base.label} holds no position solution of its own: the base was placed by "
                "RTKLIB single-point positioning (metres; give the surveyed position)"
            )
        pos = work / f"{name}.pos" if keep else None
        result = _solve(
            data,
            base_pos,
            options,
            pos_file=pos,
            inputs=[rover.label, base.label],
            progress=progress,
            notes=notes,
        )
    if pos is not None:
        files.append(pos)
    return result, tuple(files) if keep else ()


def dgps_logs(
    rover_log: os.PathLike[str] | str,
    base_log: os.PathLike[str] | str,
    output: os.PathLike[str] | str | None = None,
    *,
    options: DgpsOptions = DgpsOptions(),
    nav: Sequence[os.PathLike[str] | str] = (),
    rinex_dir: os.PathLike[str] | str | None = None,
    progress: Progress | None = None,
) -> DgpsResult:
    """The kinematic baseline of two NovAtel log files (binary or ASCII, as recorded).

    Parameters
    ----------
    rover_log, base_log : path
        The receivers' logs: RANGEB or RANGECMPB, and GPSEPHEM or RAWEPHEMB.
    output : path, optional
        Write a flight file holding ``/dgps/rover_enu`` there.
    options : DgpsOptions
        The base is ``options.base_position``, else the mean of the base log's own position
        solutions (BESTPOS/BESTXYZ), else the mean of RTKLIB single-point positions.
    nav : paths
        More RINEX navigation files.
    rinex_dir : path, optional
        Keep the RINEX files (rover and base observations, navigation) and RTKLIB's ``.pos``
        file there.
    """
    t0 = time.perf_counter()
    rover_p, base_p = Path(rover_log), Path(base_log)
    for p in (rover_p, base_p, *map(Path, nav)):
        if not p.is_file():
            raise DgpsError(f"{p}: no such file")
    notes: list[str] = []
    with _workdir(rinex_dir) as (work, keep):
        result, files = _from_raw(
            _Raw(rover_p, str(rover_p), "rover"),
            _Raw(base_p, str(base_p), "base"),
            options=options,
            site_base=None,
            extra_nav=[Path(n) for n in nav],
            work=work,
            keep=keep,
            name=rover_p.stem,
            progress=progress,
            notes=notes,
        )
    result = replace(result, rinex_files=files)
    if output is not None:
        result = write_baseline_flight(result, output, name=rover_p.stem, progress=progress)
    return replace(result, run_time_s=time.perf_counter() - t0)


# --------------------------------------------------------------------------------------------
# flight files
# --------------------------------------------------------------------------------------------


def default_output(flight: os.PathLike[str] | str) -> Path:
    """``NAME.dgps.mcap`` beside ``NAME.mcap``."""
    p = Path(flight)
    return p.with_name(p.stem + ".dgps.mcap")


def _site_base(metadata: dict[str, dict[str, str]], where: str) -> BasePosition | None:
    rec = metadata.get("datas.site")
    if rec is None:
        return None
    try:
        lat, lon, h = (float(rec[k]) for k in ("base_lat_deg", "base_lon_deg", "base_height_m"))
    except (KeyError, ValueError):
        raise FlightFormatError(
            f"{where}: metadata datas.site has no usable base_lat_deg, base_lon_deg, "
            "base_height_m (give --base-position or --base-average)"
        ) from None
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(h)):
        raise FlightFormatError(f"{where}: metadata datas.site's base position is not finite")
    return BasePosition(lat, lon, h, "datas.site")


def _extract_raw(
    flight: Path,
    topics: dict[str, Path],
    progress: Progress | None,
) -> tuple[_ReadState, Counter, list[str]]:
    """Write the bytes of each ``/raw/<device>`` topic in ``topics`` to its file (file order)."""
    st = _ReadState()
    counts: Counter[str] = Counter()
    bad: Counter[str] = Counter()
    handles = {t: open(p, "wb") for t, p in topics.items()}  # noqa: SIM115 - closed below
    n = 0
    if progress is not None:
        progress("reading flight", 0, 0)
    try:
        for m in iter_raw_messages(flight, None, st):
            counts[m.topic] += 1
            n += 1
            fh = handles.get(m.topic)
            if fh is not None:
                try:
                    payload = json.loads(m.data)
                    fh.write(base64.b64decode(payload["data_b64"], validate=True))
                except (ValueError, KeyError, TypeError, binascii.Error, UnicodeDecodeError):
                    bad[m.topic] += 1
            if progress is not None and n % 5000 == 0:
                progress("reading flight", n, 0)
    finally:
        for fh in handles.values():
            fh.close()
    notes = [f"{t}: {n} message(s) without decodable data_b64 skipped" for t, n in bad.items()]
    return st, counts, notes


def dgps_flight(
    flight: os.PathLike[str] | str,
    output: os.PathLike[str] | str | None = None,
    *,
    rover_device: str = "rover",
    base_device: str = "base",
    options: DgpsOptions = DgpsOptions(),
    nav: Sequence[os.PathLike[str] | str] = (),
    rinex_dir: os.PathLike[str] | str | None = None,
    progress: Progress | None = None,
) -> DgpsResult:
    """Compute ``/dgps/rover_enu`` from a flight's raw receiver bytes; write a new flight.

    Parameters
    ----------
    flight : path
        The flight file, with ``/raw/<rover_device>`` and ``/raw/<base_device>``
        (``datas.RawBytes``: the NovAtel bytes as read).
    output : path, optional
        The new flight file (default ``NAME.dgps.mcap`` beside the input): every message and
        metadata record of the input, ``/dgps/rover_enu`` (replacing any the input had) and a
        ``datas.dgps`` record saying how it was made.
    rover_device, base_device : str
        Device names of the receivers' ``/raw`` topics.
    options : DgpsOptions
        The base is ``options.base_position``, else the flight's ``datas.site`` (or with
        ``base_average``, or without a site, the mean of the base's own solutions).
    nav : paths
        More RINEX navigation files (when the receivers logged no ephemerides).
    rinex_dir : path, optional
        Keep the RINEX files and RTKLIB's ``.pos`` file there.
    progress : callable, optional
        ``progress(stage, done, total)``.

    Raises
    ------
    FlightFormatError
        The file is not a flight, or lacks a receiver's ``/raw`` topic.
    DgpsError
        No observations, no ephemerides, no common epochs.
    """
    t0 = time.perf_counter()
    src = Path(flight)
    out = Path(output) if output is not None else default_output(src)
    if src.exists() and out.exists() and src.resolve() == out.resolve():
        raise ConfigError(f"{out}: the output must not overwrite the input flight")
    for p in map(Path, nav):
        if not p.is_file():
            raise DgpsError(f"{p}: no such file")
    rover_topic, base_topic = f"/raw/{rover_device}", f"/raw/{base_device}"
    if rover_topic == base_topic:
        raise ConfigError(f"the rover and the base are the same device ({rover_device!r})")
    notes: list[str] = []
    with (
        _workdir(rinex_dir) as (work, keep),
        tempfile.TemporaryDirectory(prefix="datas-dgps-raw-") as rawdir,
    ):
        raw_files = {
            rover_topic: Path(rawdir) / f"{src.stem}-{rover_device}.raw",
            base_topic: Path(rawdir) / f"{src.stem}-{base_device}.raw",
        }
        st, counts, bad = _extract_raw(src, raw_files, progress)
        notes += bad
        if st.truncated:
            notes.append(f"{src} is truncated ({'; '.join(st.problems)}); what was read is used")
        raws = sorted(t for t in counts if t.startswith("/raw/"))
        for topic, role in ((base_topic, "base"), (rover_topic, "rover")):
            if counts.get(topic, 0) == 0:
                have = f"; the flight has {', '.join(raws)}" if raws else ""
                raise FlightFormatError(
                    f"{src}: no {topic} topic (the {role} receiver's bytes are needed for a "
                    f"baseline{have})"
                )
        site = _site_base(st.metadata, str(src))
        result, files = _from_raw(
            _Raw(raw_files[rover_topic], rover_topic, rover_device),
            _Raw(raw_files[base_topic], base_topic, base_device),
            options=options,
            site_base=site,
            extra_nav=[Path(n) for n in nav],
            work=work,
            keep=keep,
            name=src.stem,
            progress=progress,
            notes=notes,
        )
    result = replace(result, rinex_files=files)
    result = write_baseline_flight(result, out, source=src, metadata=st.metadata, progress=progress)
    return replace(result, run_time_s=time.perf_counter() - t0)


def write_baseline_flight(
    result: DgpsResult,
    path: os.PathLike[str] | str,
    *,
    source: os.PathLike[str] | str | None = None,
    metadata: dict[str, dict[str, str]] | None = None,
    name: str | None = None,
    progress: Progress | None = None,
) -> DgpsResult:
    """Write ``/dgps/rover_enu`` into a flight file; the result with ``output`` set.

    With ``source``, every message of that flight is copied first (its own
    ``/dgps/rover_enu`` excepted), with ``metadata`` (or the source's records); without, the
    file holds the baseline, a ``datas.flight`` (source "imported") and a ``datas.time``
    record. Both get a ``datas.dgps`` record.
    """
    out = Path(path)
    notes = list(result.notes)
    dgps = list(result.payloads())
    if source is not None and metadata is None:
        st = _ReadState()
        for _ in iter_raw_messages(source, [], st):
            pass
        metadata = st.metadata
    with FlightWriter(out) as w:
        if source is None:
            first = int(result.gpst_ns[0]) if len(result.gpst_ns) else 0
            date = gpst_ns_to_utc_datetime(first).date().isoformat() if first else ""
            w.add_metadata(
                FlightInfo.RECORD,
                FlightInfo(name or out.stem, date, "imported", "datas dgps baseline").to_record(),
            )
            w.add_metadata(
                TimeInfo.RECORD,
                TimeInfo(leap_seconds_at_gpst(first), "receiver GPST").to_record(),
            )
        else:
            for rec_name, rec in (metadata or {}).items():
                if rec_name != DGPS_RECORD:
                    w.add_metadata(rec_name, rec)
        w.add_metadata(DGPS_RECORD, replace(result, notes=tuple(notes)).record())
        i = 0
        if source is not None:
            replaced, skipped = 0, Counter()
            n = 0
            if progress is not None:
                progress("writing flight", 0, 0)
            for m in iter_raw_messages(source):
                while i < len(dgps) and dgps[i][0] + GPS_EPOCH_POSIX_NS <= m.log_time:
                    w.write(BASELINE_TOPIC, BASELINE_SCHEMA, dgps[i][1], gpst_ns=dgps[i][0])
                    i += 1
                if m.topic == BASELINE_TOPIC:
                    replaced += 1
                    continue
                try:
                    payload = json.loads(m.data) if m.encoding == "json" else None
                    if not isinstance(payload, dict):
                        raise ValueError
                    w.write(
                        m.topic,
                        m.schema,
                        payload,
                        gpst_ns=m.gpst_ns,
                        publish_time_ns=m.publish_time,
                    )
                except (ValueError, UnicodeDecodeError, FlightFormatError):
                    skipped[m.topic] += 1
                n += 1
                if progress is not None and n % 5000 == 0:
                    progress("writing flight", n, 0)
            if replaced:
                notes.append(f"the input's {replaced} {BASELINE_TOPIC} message(s) were replaced")
            for topic, k in skipped.items():
                notes.append(f"{topic}: {k} message(s) could not be copied (not JSON objects)")
        for g, payload in dgps[i:]:
            w.write(BASELINE_TOPIC, BASELINE_SCHEMA, payload, gpst_ns=g)
    return replace(result, output=out, notes=tuple(notes))

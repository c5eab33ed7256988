"""RTKLIB through pyrtklib, for `datas dgps` (private).

pyrtklib (a pybind11 binding of RTKLIB 2.4.3 b34) exposes RTKLIB's C structures and functions
one for one. This module keeps its C style in one place:

- :func:`rtklib` imports it, or says in one line how to install it (it is the optional
  ``dgps`` extra of datas).
- :func:`copy_struct` copies a C structure (``prcopt_default`` and ``solopt_default`` are single
  module-level objects shared by every caller: they are copied, never changed).
- :func:`processing_options` fills a copy of ``prcopt_default`` for a kinematic baseline.
- :class:`RinexData` reads RINEX files with RTKLIB's ``readrnxt`` (then ``sortobs`` and
  ``uniqnav``), as ``postpos`` does, and frees them again.
- :func:`kinematic` is RTKLIB's ``procpos`` (postpos.c, forward solution) written out in
  Python: the rover/base epoch pairing of its ``inputobs`` and the satellite screening of
  ``procpos``, then ``rtkinit``/``rtkpos`` per epoch and ``outsol`` for the ``.pos`` file. It
  is written out, not called through ``postpos``, for two reasons: ``postpos`` holds the GIL
  for the whole run and has no progress hook (pyrtklib defines ``showmsg``/``settime`` as
  no-ops), and its solutions are only available from the file it writes. The loop gives the
  same solutions as ``postpos`` (tests compare them epoch by epoch).
- :func:`average_single_position` is ``avepos`` of postpos.c (RTKLIB's "average of single
  position" base, ``pntpos`` at 1 Hz), and :func:`header_position` its "RINEX header"
  base (``antpos``), neither of which pyrtklib exports.

pyrtklib's arrays (``Arr1D*``) have no bounds checks and are never freed by Python; this
module creates a handful of them per run and indexes them only within their length.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from datas.errors import ConfigError, DatasError

__all__ = [
    "DgpsError",
    "GPST0_POSIX_S",
    "QUALITY",
    "RinexData",
    "Solutions",
    "average_single_position",
    "copy_struct",
    "ecef_to_geodetic",
    "enu_baseline",
    "geodetic_to_ecef",
    "gtime_to_gpst_ns",
    "header_position",
    "kinematic",
    "processing_options",
    "rtklib",
    "rtklib_version",
    "set_chars",
]

#: 1980-01-06T00:00:00 as RTKLIB's ``gtime_t.time`` counts it (GPST laid on time_t).
GPST0_POSIX_S = 315_964_800

#: RTKLIB solution quality (``SOLQ_*``) -> ``datas.Baseline.quality``.
QUALITY: dict[int, str] = {
    1: "fixed",  # SOLQ_FIX
    2: "float",  # SOLQ_FLOAT
    3: "dgps",  # SOLQ_SBAS
    4: "dgps",  # SOLQ_DGPS
    5: "single",  # SOLQ_SINGLE
    6: "float",  # SOLQ_PPP (not produced by a kinematic baseline)
    7: "single",  # SOLQ_DR
}

#: GNSS names of the ``systems`` option -> RTKLIB ``SYS_*`` attribute names.
SYSTEMS = {
    "GPS": "SYS_GPS",
    "GLONASS": "SYS_GLO",
    "Galileo": "SYS_GAL",
    "QZSS": "SYS_QZS",
    "BeiDou": "SYS_CMP",
    "SBAS": "SYS_SBS",
}

#: Ambiguity resolution modes -> RTKLIB ``ARMODE_*`` attribute names.
AR_MODES = {
    "off": "ARMODE_OFF",
    "continuous": "ARMODE_CONT",
    "instantaneous": "ARMODE_INST",
    "fix-and-hold": "ARMODE_FIXHOLD",
}

#: Troposphere models -> RTKLIB ``TROPOPT_*`` attribute names.
TROPOSPHERE = {"off": "TROPOPT_OFF", "saastamoinen": "TROPOPT_SAAS"}


class DgpsError(DatasError):
    """The baseline cannot be computed: missing streams, no observations, no ephemerides."""


def rtklib() -> ModuleType:
    """The ``pyrtklib`` module, or a one-line :class:`DgpsError` saying how to install it."""
    try:
        import pyrtklib
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise DgpsError(
            f"pyrtklib is not installed ({e}); install datas with its dgps extra: "
            "pip install 'datas[dgps]'"
        ) from None
    return pyrtklib


def rtklib_version() -> str:
    """``"RTKLIB 2.4.3 b34 (pyrtklib 0.2.7)"``."""
    p = rtklib()
    try:
        from importlib.metadata import version

        binding = version("pyrtklib")
    except Exception:  # pragma: no cover - metadata missing
        binding = "?"
    return f"RTKLIB {p.VER_RTKLIB} {p.PATCH_LEVEL} (pyrtklib {binding})"


def copy_struct(obj: Any, array_type: Any) -> tuple[Any, Any]:
    """A copy of the C structure ``obj``, as (owning array, the copy).

    pybind11 cannot copy RTKLIB's structures, but ``Arr1D<T>.__setitem__`` assigns a whole
    ``T``: the copy lives in a one-element array, which must be kept while the copy is used.
    """
    holder = array_type(1)
    holder[0] = obj
    return holder, holder[0]


def set_chars(arr: Any, text: str, size: int) -> None:
    """Write ``text`` (truncated to ``size - 1`` characters) and a NUL into a char array."""
    data = text.encode("ascii", "replace")[: size - 1].decode("ascii")
    for i, c in enumerate(data):
        arr[i] = c
    arr[len(data)] = "\0"


def gtime_to_gpst_ns(t: Any) -> int:
    """RTKLIB ``gtime_t`` (GPST) to integer GPST nanoseconds."""
    return (int(t.time) - GPST0_POSIX_S) * 10**9 + int(round(float(t.sec) * 1e9))


def _vec(p: ModuleType, values: Sequence[float]) -> Any:
    a = p.Arr1Ddouble(len(values))
    for i, v in enumerate(values):
        a[i] = float(v)
    return a


def geodetic_to_ecef(lat_deg: float, lon_deg: float, height_m: float) -> tuple[float, ...]:
    """WGS84 latitude, longitude (deg), ellipsoidal height (m) to ECEF (m), RTKLIB ``pos2ecef``."""
    p = rtklib()
    r = p.Arr1Ddouble(3)
    p.pos2ecef(_vec(p, (math.radians(lat_deg), math.radians(lon_deg), height_m)), r)
    return tuple(float(r[i]) for i in range(3))


def ecef_to_geodetic(xyz: Sequence[float]) -> tuple[float, float, float]:
    """ECEF (m) to WGS84 latitude, longitude (deg), ellipsoidal height (m), RTKLIB ``ecef2pos``."""
    p = rtklib()
    pos = p.Arr1Ddouble(3)
    p.ecef2pos(_vec(p, xyz), pos)
    return math.degrees(pos[0]), math.degrees(pos[1]), float(pos[2])


def processing_options(
    *,
    base_ecef: Sequence[float],
    elevation_mask_deg: float,
    ar_mode: str,
    ar_ratio: float,
    frequencies: int,
    systems: Sequence[str],
    troposphere: str,
    interpolate_base: bool,
) -> tuple[Any, Any]:
    """A copy of ``prcopt_default`` set for a kinematic baseline against a fixed base.

    Returns (holder, prcopt); keep the holder while the options are used.
    """
    p = rtklib()
    holder, opt = copy_struct(p.prcopt_default, p.Arr1Dprcopt_t)
    try:
        navsys = 0
        for s in systems:
            navsys |= getattr(p, SYSTEMS[s])
        armode = getattr(p, AR_MODES[ar_mode])
        tropopt = getattr(p, TROPOSPHERE[troposphere])
    except KeyError as e:
        raise ConfigError(f"unknown dgps option value {e.args[0]!r}") from None
    opt.mode = p.PMODE_KINEMA
    opt.soltype = 0  # forward: fix-and-hold is a forward filter
    opt.nf = int(frequencies)
    opt.navsys = navsys
    opt.elmin = math.radians(elevation_mask_deg)
    opt.modear = armode
    opt.thresar[0] = float(ar_ratio)
    opt.ionoopt = p.IONOOPT_BRDC  # only seeds the single-point solution of each epoch
    opt.tropopt = tropopt  # the rover flies up to ~100 m above the base: model the difference
    opt.intpref = 1 if interpolate_base else 0
    opt.sateph = p.EPHOPT_BRDC
    opt.refpos = p.POSOPT_POS
    for i in range(3):
        opt.rb[i] = float(base_ecef[i])
    return holder, opt


class RinexData:
    """RINEX observation and navigation files read by RTKLIB (rover rcv 1, base rcv 2).

    Reads like postpos.c's ``readobsnav``: ``readrnxt`` per file, then ``sortobs`` and
    ``uniqnav``. Use as a context manager to free the C arrays.
    """

    def __init__(
        self,
        rover: Sequence[os.PathLike[str] | str],
        base: Sequence[os.PathLike[str] | str],
        nav: Sequence[os.PathLike[str] | str],
    ) -> None:
        p = rtklib()
        self._p = p
        self.obs = p.obs_t()
        self.nav = p.nav_t()
        self.rover_sta = p.sta_t()
        self.base_sta = p.sta_t()
        self._scratch_sta = p.sta_t()
        ts, te = p.gtime_t(), p.gtime_t()
        counts: dict[int, int] = {1: 0, 2: 0}
        for rcv, files in ((1, rover), (2, base), (0, nav)):
            for f in files:
                path = Path(f)
                if not path.is_file():
                    raise DgpsError(f"{path}: no such RINEX file")
                before = self.obs.n
                sta = {1: self.rover_sta, 2: self.base_sta}.get(rcv, self._scratch_sta)
                if p.readrnxt(str(path), max(rcv, 1), ts, te, 0.0, "", self.obs, self.nav, sta) < 0:
                    raise DgpsError(f"{path}: RTKLIB could not read it (out of memory)")
                if rcv:
                    counts[rcv] += self.obs.n - before
        self.epochs = p.sortobs(self.obs)
        p.uniqnav(self.nav)
        self.rover_obs = counts[1]
        self.base_obs = counts[2]
        self._times: tuple[NDArray[np.float64], NDArray[np.int64]] | None = None

    def __enter__(self) -> RinexData:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Free the observations and ephemerides (idempotent)."""
        if self.obs is not None:
            self._p.freeobs(self.obs)
            self._p.freenav(self.nav, 0xFF)
            self.obs = None  # type: ignore[assignment]

    @property
    def ephemerides(self) -> int:
        """GPS/Galileo/QZSS/BeiDou plus GLONASS ephemerides read."""
        return int(self.nav.n) + int(self.nav.ng)

    def times_and_receivers(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Time (s of GPST since 1970 as RTKLIB counts it) and receiver (1, 2) of each obs."""
        if self._times is None:
            n = int(self.obs.n)
            t = np.empty(n)
            rcv = np.empty(n, dtype=np.int64)
            if n:
                for i, d in enumerate(self.obs.data[0:n]):
                    t[i] = d.time.time + d.time.sec
                    rcv[i] = d.rcv
            self._times = (t, rcv)
        return self._times

    def span(self, rcv: int) -> tuple[int, int] | None:
        """First and last epoch of a receiver, GPST ns (None without observations)."""
        t, rx = self.times_and_receivers()
        sel = t[rx == rcv]
        if not len(sel):
            return None
        return (
            int(round((sel.min() - GPST0_POSIX_S) * 1e9)),
            int(round((sel.max() - GPST0_POSIX_S) * 1e9)),
        )


def header_position(sta: Any) -> tuple[float, float, float] | None:
    """The antenna position of a RINEX header (APPROX POSITION + ANTENNA DELTA), ECEF m.

    As postpos.c ``antpos`` with ``POSOPT_RINEX``; None when the header gives no position.
    """
    p = rtklib()
    pos = [float(sta.pos[i]) for i in range(3)]
    if math.sqrt(sum(x * x for x in pos)) <= 0.0:
        return None
    if sta.deltype == 0:  # antenna delta as east, north, up (+ antenna height)
        enu = [float(getattr(sta, "del")[i]) for i in range(3)]
        enu[2] += float(sta.hgt)
        geo = p.Arr1Ddouble(3)
        p.ecef2pos(_vec(p, pos), geo)
        dr = p.Arr1Ddouble(3)
        p.enu2ecef(geo, _vec(p, enu), dr)
        delta = [float(dr[i]) for i in range(3)]
    else:
        delta = [float(getattr(sta, "del")[i]) for i in range(3)]
    return pos[0] + delta[0], pos[1] + delta[1], pos[2] + delta[2]


def _epochs(t: NDArray[np.float64], rcv: NDArray[np.int64], which: int, dttol: float) -> list:
    """(first index, count) of each epoch of receiver ``which`` (obs sorted by time, rcv)."""
    out = []
    n = len(t)
    i = 0
    while i < n:
        if rcv[i] != which:
            i += 1
            continue
        k = 1
        while i + k < n and rcv[i + k] == which and t[i + k] - t[i] <= dttol:
            k += 1
        out.append((i, k))
        i += k
    return out


def average_single_position(data: RinexData, opt: Any, rcv: int = 2) -> tuple[tuple, int]:
    """Mean of RTKLIB single-point positions of one receiver at 1 Hz (postpos.c ``avepos``).

    Returns (ECEF m, number of epochs averaged); raises :class:`DgpsError` when none solves.
    """
    p = rtklib()
    t, rx = data.times_and_receivers()
    sysmask = _system_mask(p, opt.navsys)
    obsdata = data.obs.data
    work = p.Arr1Dobsd_t(p.MAXOBS)
    azel = p.Arr1Ddouble(p.MAXOBS * 2)
    msg = p.Arr1Dchar(128)
    sol = p.sol_t()
    total = np.zeros(3)
    n = 0
    last = None
    for i, k in _epochs(t, rx, rcv, p.DTTOL):
        m = 0
        for j in range(i, i + min(k, p.MAXOBS)):
            d = obsdata[j]
            if sysmask[d.sat]:
                work[m] = d
                m += 1
        if m == 0:
            continue
        if last is not None and t[i] - last < 1.0 - p.DTTOL:
            continue  # only 1 Hz, as RTKLIB
        if not p.pntpos(work[0], m, data.nav, opt, sol, azel, None, msg):
            continue
        last = t[i]
        total += [sol.rr[0], sol.rr[1], sol.rr[2]]
        n += 1
    if n == 0:
        raise DgpsError("RTKLIB could not compute a single-point position of the base")
    mean = total / n
    return (float(mean[0]), float(mean[1]), float(mean[2])), n


def _system_mask(p: ModuleType, navsys: int) -> list[bool]:
    """Per satellite number (1..MAXSAT), whether its system is in ``navsys``."""
    prn = p.Arr1Dint(1)
    return [False] + [bool(p.satsys(s, prn) & navsys) for s in range(1, p.MAXSAT + 1)]


@dataclass(frozen=True, eq=False)
class Solutions:
    """RTKLIB's solution of each rover epoch it could solve (ECEF, covariance, quality).

    ``gpst_ns`` is the rover's observation time tag; ``stat`` RTKLIB's ``SOLQ_*``; ``qr`` its
    covariance (xx, yy, zz, xy, yz, zx; m^2).
    """

    gpst_ns: NDArray[np.int64]
    rr: NDArray[np.float64]  # (n, 3)
    qr: NDArray[np.float64]  # (n, 6)
    stat: NDArray[np.int64]
    ns: NDArray[np.int64]
    ratio: NDArray[np.float64]
    age_s: NDArray[np.float64]
    rover_epochs: int


def kinematic(
    data: RinexData,
    opt: Any,
    *,
    pos_file: os.PathLike[str] | str | None = None,
    pos_header: Sequence[str] = (),
    progress: Callable[[int, int], None] | None = None,
    progress_every: int = 200,
) -> Solutions:
    """Run RTKLIB's kinematic filter over every rover epoch (postpos.c ``procpos``, forward).

    Parameters
    ----------
    data : RinexData
        Rover (receiver 1) and base (receiver 2) observations and the ephemerides.
    opt : prcopt_t
        From :func:`processing_options`.
    pos_file : path, optional
        Also write RTKLIB's solution file (``outsolhead``/``outsol``, latitude, longitude,
        height and sigmas) there, after the comment lines ``pos_header``.
    progress : callable, optional
        Called as ``progress(done, total)`` every ``progress_every`` rover epochs and at the end.
    """
    p = rtklib()
    t, rx = data.times_and_receivers()
    rover = _epochs(t, rx, 1, p.DTTOL)
    base = _epochs(t, rx, 2, p.DTTOL)
    sysmask = _system_mask(p, opt.navsys)
    obsdata = data.obs.data
    work = p.Arr1Dobsd_t(p.MAXOBS * 2)
    rtk = p.rtk_t()
    p.rtkinit(rtk, opt)
    fw = sopt = sopt_holder = None
    if pos_file is not None:
        fw, sopt_holder, sopt = _open_pos(p, Path(pos_file), pos_header, opt)
    rows_t: list[int] = []
    rows: list[tuple] = []
    ib = -1  # current base epoch (index into `base`)
    total = len(rover)
    try:
        for ie, (iu, nu) in enumerate(rover):
            tu = t[iu]
            # base epoch: postpos.c inputobs (forward); the last at or before the rover's
            # (within DTTOL), or with interpolation the first not before it
            use_base = True
            if opt.intpref:
                while ib + 1 < len(base) and (ib < 0 or t[base[ib][0]] - tu <= -p.DTTOL):
                    ib += 1
                use_base = ib >= 0 and t[base[ib][0]] - tu > -p.DTTOL
            else:
                while ib + 1 < len(base) and t[base[ib + 1][0]] - tu <= p.DTTOL:
                    ib += 1
                if ib < 0 and base:
                    ib = 0
            n = 0
            for j in range(iu, iu + nu):
                d = obsdata[j]
                if sysmask[d.sat] and n < p.MAXOBS * 2:
                    work[n] = d
                    n += 1
            if use_base and ib >= 0:
                i0, nr = base[ib]
                for j in range(i0, i0 + nr):
                    d = obsdata[j]
                    if sysmask[d.sat] and n < p.MAXOBS * 2:
                        work[n] = d
                        n += 1
            if progress is not None and ie % progress_every == 0:
                progress(ie, total)
            if n <= 0 or not p.rtkpos(rtk, work[0], n, data.nav):
                continue
            sol = rtk.sol
            if sol.stat == 0:
                continue
            if fw is not None:
                p.outsol(fw, sol, rtk.rb, sopt)
            rr, qr = sol.rr, sol.qr
            rows_t.append(gtime_to_gpst_ns(obsdata[iu].time))
            rows.append((*rr[0:3], *qr[0:6], sol.stat, sol.ns, sol.ratio, sol.age))
    finally:
        p.rtkfree(rtk)
        del fw, sopt_holder  # closes the .pos file
    if progress is not None:
        progress(total, total)
    a = np.asarray(rows, dtype=float).reshape(-1, 13)
    return Solutions(
        gpst_ns=np.asarray(rows_t, dtype=np.int64),
        rr=a[:, 0:3].copy(),
        qr=a[:, 3:9].copy(),
        stat=a[:, 9].astype(np.int64),
        ns=a[:, 10].astype(np.int64),
        ratio=a[:, 11].copy(),
        age_s=a[:, 12].copy(),
        rover_epochs=total,
    )


def _open_pos(p: ModuleType, path: Path, header: Sequence[str], opt: Any) -> tuple[Any, Any, Any]:
    """Write the .pos header (comments, RTKLIB's options and column line); open for outsol."""
    holder, sopt = copy_struct(p.solopt_default, p.Arr1Dsolopt_t)
    sopt.posf = p.SOLF_LLH
    sopt.times = p.TIMES_GPST
    sopt.timef = 1
    sopt.timeu = 3
    sopt.outhead = 1
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        for line in header:
            f.write(f"% {line}\n")
    fw = p.FileWrapper(str(path), "a")
    p.outprcopt(fw, opt)
    del fw
    lat, lon, h = ecef_to_geodetic([opt.rb[0], opt.rb[1], opt.rb[2]])
    with open(path, "a") as f:
        f.write(f"% ref pos   :{lat:13.9f} {lon:14.9f} {h:10.4f}\n%\n")
    fw = p.FileWrapper(str(path), "a")
    p.outsolhead(fw, sopt)
    return fw, holder, sopt


def enu_baseline(
    sol: Solutions, base_ecef: Sequence[float]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rover minus base in the base's local east, north, up (m), and the ENU sigmas (m).

    The rotation is RTKLIB's (``ecef2pos`` and ``xyz2enu`` at the base); covariances are
    rotated as RTKLIB's ``covenu`` does, with the full ECEF covariance of each epoch.
    """
    p = rtklib()
    geo = p.Arr1Ddouble(3)
    p.ecef2pos(_vec(p, base_ecef), geo)
    e = p.Arr1Ddouble(9)
    p.xyz2enu(geo, e)
    E = np.array([e[i] for i in range(9)]).reshape(3, 3, order="F")  # RTKLIB: column-major
    d = sol.rr - np.asarray(base_ecef, dtype=float)
    enu = d @ E.T
    q = sol.qr
    P = np.empty((len(q), 3, 3))
    P[:, 0, 0], P[:, 1, 1], P[:, 2, 2] = q[:, 0], q[:, 1], q[:, 2]
    P[:, 0, 1] = P[:, 1, 0] = q[:, 3]
    P[:, 1, 2] = P[:, 2, 1] = q[:, 4]
    P[:, 0, 2] = P[:, 2, 0] = q[:, 5]
    Q = E @ P @ E.T
    sig = np.sqrt(np.clip(np.diagonal(Q, axis1=1, axis2=2), 0.0, None))
    return enu, sig

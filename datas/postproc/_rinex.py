"""NovAtel logs to RINEX for `datas dgps` (private).

- Observations: RTKLIB's own converter, ``convrnx`` with its OEM4 decoder (RANGEB, RANGECMPB;
  RAWEPHEMB becomes navigation data in the same pass; frames failing their CRC are skipped).
- Navigation data: RTKLIB's OEM4 decoder has no GPSEPHEM (message 7), the log the DATAS
  receivers record, so GPSEPHEM is decoded with NovAtel EDIE (through
  :class:`datas.drivers.novatel.NovatelParser`), its fields put into RTKLIB's ``eph_t`` by
  :func:`gpsephem_to_eph` (written here: the field mapping, the week of ``toe`` and the URA
  index), and the file written by RTKLIB's own RINEX writer (``outrnxnavh``/``outrnxnavb``).
- The same pass over a log collects the receiver's own position solutions (BESTPOS, BESTXYZ,
  ...), which can place the base.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from datas.drivers.novatel import NovatelMessage, NovatelParser, NovatelPosition
from datas.postproc._rtklib import DgpsError, geodetic_to_ecef, rtklib, set_chars

__all__ = [
    "LogScan",
    "gpsephem_to_eph",
    "obs_to_rinex",
    "scan_novatel",
    "ura_index",
    "write_nav",
]

#: GPSEPHEM field -> the names EDIE's definitions of it use (database.json, two layouts).
_GPSEPHEM_FIELDS: dict[str, tuple[str, ...]] = {
    "prn": ("prn", "satellite_id"),
    "health": ("health6", "health7", "health"),
}

#: GPS ICD URA index upper bounds (m), as RTKLIB's ``uraindex`` (rcvraw.c).
_URA_M = tuple(
    float(x) for x in "2.4 3.4 4.85 6.85 9.65 13.65 24 48 96 192 384 768 1536 3072 6144".split()
)

_CHUNK = 1 << 20


def ura_index(ura_m: float) -> int:
    """URA index (0-15) of a user range accuracy in metres."""
    for i, bound in enumerate(_URA_M):
        if bound >= ura_m:
            return i
    return 15


def _field(fields: dict[str, Any], name: str) -> Any:
    for alias in _GPSEPHEM_FIELDS.get(name, (name,)):
        if alias in fields:
            return fields[alias]
    raise KeyError(name)


def gpsephem_to_eph(fields: dict[str, Any]) -> Any:
    """A GPSEPHEM log's decoded fields as RTKLIB's ``eph_t`` (GPS broadcast ephemeris).

    Layout (OEM4 Firmware Reference Manual, GPSEPHEM): PRN, tow (time of subframe 1), health,
    IODE1, IODE2, week (of toe), Z-count week, toe, A, delta n, M0, e, omega, cuc, cus, crc,
    crs, cic, cis, i0, IDOT, OMEGA0, OMEGA dot, IODC, toc, TGD, af0, af1, af2, AS, N, URA
    (a variance, m^2). The week of toe is moved by one when toe and the transmission time are
    more than half a week apart (a week rollover between them), as RTKLIB's other decoders do.

    Raises
    ------
    KeyError
        A field is missing (a layout EDIE decodes differently).
    """
    p = rtklib()
    e = p.eph_t()
    prn = int(_field(fields, "prn"))
    e.sat = p.satno(p.SYS_GPS, prn)
    if e.sat == 0:
        raise KeyError(f"prn {prn}")
    e.svh = int(_field(fields, "health"))
    e.iode = int(fields["iode1"])
    e.iodc = int(fields["iodc"])
    ttr = p.gpst2time(int(fields["zwn"]), float(fields["tow"]))
    week = int(fields["wn"])
    e.toes = float(fields["toe"])
    dt = p.timediff(p.gpst2time(week, e.toes), ttr)
    if dt < -302400.0:
        week += 1
    elif dt > 302400.0:
        week -= 1
    e.week = week
    e.toe = p.gpst2time(week, e.toes)
    e.toc = p.gpst2time(week, float(fields["toc"]))
    e.ttr = ttr
    e.A = float(fields["a"])
    e.deln = float(fields["delta_n"])
    e.M0 = float(fields["m0"])
    e.e = float(fields["ecc"])
    e.omg = float(fields["omega"])
    e.cuc = float(fields["cuc"])
    e.cus = float(fields["cus"])
    e.crc = float(fields["crc"])
    e.crs = float(fields["crs"])
    e.cic = float(fields["cic"])
    e.cis = float(fields["cis"])
    e.i0 = float(fields["i0"])
    e.idot = float(fields["i_dot"])
    e.OMG0 = float(fields["omega0"])
    e.OMGd = float(fields["omega_dot"])
    e.tgd[0] = float(fields["tgd"])
    e.f0 = float(fields["af0"])
    e.f1 = float(fields["af1"])
    e.f2 = float(fields["af2"])
    e.sva = ura_index(math.sqrt(max(float(fields["eph_var"]), 0.0)))
    e.code = 1  # codes on L2: P
    e.fit = 4.0  # hours (curve fit interval flag 0)
    return e


@dataclass(frozen=True, eq=False)
class LogScan:
    """What one pass of EDIE over a NovAtel log found.

    Attributes
    ----------
    path : Path
    bytes : int
    messages : Counter
        Logs per name.
    ephemerides : list of dict
        Decoded GPSEPHEM fields (see :func:`gpsephem_to_eph`).
    positions_ecef : ndarray, shape (n, 3)
        The receiver's own solutions with status SOL_COMPUTED, ECEF m.
    position_logs : Counter
        Which logs those solutions came from.
    bad_frames : int
        Frames that failed their CRC or were cut.
    """

    path: Path
    bytes: int
    messages: Counter
    ephemerides: list[dict[str, Any]] = field(repr=False)
    positions_ecef: NDArray[np.float64] = field(repr=False)
    position_logs: Counter
    bad_frames: int

    @property
    def observations(self) -> int:
        """RANGE and RANGECMP logs."""
        return self.messages.get("RANGE", 0) + self.messages.get("RANGECMP", 0)


def scan_novatel(
    path: os.PathLike[str] | str,
    progress: Callable[[int, int], None] | None = None,
) -> LogScan:
    """Read a NovAtel log with EDIE: its GPSEPHEM logs and its own position solutions."""
    src = Path(path)
    size = src.stat().st_size
    parser = NovatelParser(decompress_rangecmp=False)
    ephs: list[dict[str, Any]] = []
    pos: list[tuple[float, float, float]] = []
    pos_logs: Counter[str] = Counter()
    done = 0

    def take(readings: Iterable[Any]) -> None:
        for r in readings:
            if isinstance(r, NovatelMessage):
                if r.message == "GPSEPHEM" and r.fields:
                    ephs.append(dict(r.fields))
            elif isinstance(r, NovatelPosition) and r.solution_status == "SOL_COMPUTED":
                if all(math.isfinite(v) for v in (r.lat_deg, r.lon_deg, r.height_m)):
                    pos.append((r.lat_deg, r.lon_deg, r.height_m))
                    pos_logs[r.message] += 1

    with open(src, "rb") as f:
        while chunk := f.read(_CHUNK):
            take(parser.feed(chunk))
            done += len(chunk)
            if progress is not None:
                progress(done, size)
    take(parser.flush())
    xyz = np.array([geodetic_to_ecef(*q) for q in pos], dtype=float).reshape(-1, 3)
    st = parser.stats
    return LogScan(
        path=src,
        bytes=st.bytes,
        messages=Counter(st.by_name),
        ephemerides=ephs,
        positions_ecef=xyz,
        position_logs=pos_logs,
        bad_frames=st.bad_frames + st.truncated_frames,
    )


def _rnxopt(version: str, program: str) -> tuple[Any, Any]:
    p = rtklib()
    opt = p.rnxopt_t()
    opt.rnxver = {"2.11": 211, "3.03": 303}[version]
    opt.navsys = p.SYS_GPS | p.SYS_GLO | p.SYS_GAL | p.SYS_QZS | p.SYS_CMP | p.SYS_SBS
    opt.obstype = p.OBSTYPE_PR | p.OBSTYPE_CP | p.OBSTYPE_DOP | p.OBSTYPE_SNR
    opt.freqtype = p.FREQTYPE_L1 | p.FREQTYPE_L2 | p.FREQTYPE_L3
    rows, cols = opt.mask.__len__()
    mask = opt.mask
    for i in range(rows):
        for j in range(cols):
            mask[i, j] = "1"
    set_chars(opt.prog, program, 32)
    return opt, mask


def write_nav(
    path: os.PathLike[str] | str,
    ephemerides: Sequence[dict[str, Any]],
    *,
    version: str = "3.03",
    program: str = "datas dgps",
) -> tuple[int, int]:
    """Write GPSEPHEM logs as a RINEX navigation file with RTKLIB's writer.

    Duplicates (the same satellite, IODE and toe, as both receivers log them) are written once,
    sorted by satellite and toe.

    Returns
    -------
    (written, undecodable) : tuple of int
    """
    p = rtklib()
    opt, _ = _rnxopt(version, program)
    opt.navsys = p.SYS_GPS
    ephs = {}
    bad = 0
    for fields in ephemerides:
        try:
            e = gpsephem_to_eph(fields)
        except (KeyError, TypeError, ValueError):
            bad += 1
            continue
        ephs.setdefault((e.sat, e.toe.time, e.iode), e)
    nav = p.nav_t()
    fw = p.FileWrapper(str(path), "w")
    try:
        p.outrnxnavh(fw, opt, nav)
        for key in sorted(ephs):
            p.outrnxnavb(fw, opt, ephs[key])
    finally:
        del fw
    return len(ephs), bad


def obs_to_rinex(
    raw: os.PathLike[str] | str,
    obs_path: os.PathLike[str] | str,
    nav_path: os.PathLike[str] | str,
    *,
    marker: str,
    version: str = "3.03",
    approx_ecef: Sequence[float] | None = None,
    program: str = "datas dgps",
) -> tuple[Path | None, Path | None]:
    """Convert a NovAtel OEM4-family log to RINEX with RTKLIB's ``convrnx``.

    Returns the observation file and the navigation file (from RAWEPHEM), each None when the
    log held none (RTKLIB removes empty outputs).
    """
    p = rtklib()
    opt, _ = _rnxopt(version, program)
    set_chars(opt.marker, marker, 64)
    if approx_ecef is not None:
        for i in range(3):
            opt.apppos[i] = float(approx_ecef[i])
    files = [str(obs_path), str(nav_path)] + [""] * 7
    if not Path(raw).is_file():
        raise DgpsError(f"{raw}: no such file")
    status = p.convrnx(p.STRFMT_OEM4, opt, str(raw), files)
    if status < 0:
        raise DgpsError(f"{raw}: RTKLIB could not convert it to RINEX")
    obs, nav = Path(obs_path), Path(nav_path)
    return (obs if obs.is_file() else None), (nav if nav.is_file() else None)

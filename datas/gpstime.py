"""GPS time (GPST) and UTC: leap seconds, GPS week/time-of-week, week rollover. No I/O.

Time scales and units
---------------------
Every time is an integer number of nanoseconds; nothing passes through a float except a
time-of-week given or returned in seconds, which is converted exactly to/from integer ns.

* **GPST ns** (``gpst_ns``): nanoseconds of GPS time since the GPS epoch,
  1980-01-06T00:00:00 (GPST = UTC at that instant). GPST is continuous: no leap seconds.
* **POSIX UTC ns** (``posix_utc_ns``): nanoseconds of UTC on the POSIX scale (every day has
  exactly 86 400 s, so a leap second has no representation), as ``time.time_ns()`` gives.
* **POSIX log time** (``log_time``): the flight file's clock, ``gpst_ns + GPS_EPOCH_POSIX_NS``,
  i.e. GPST laid on the POSIX scale (the reading of a clock that counted GPST from
  1970-01-01 without leap seconds). It is *not* UTC: it runs ahead of UTC by GPST-UTC.

Leap-second table
-----------------
:data:`LEAP_SECONDS` lists, for every leap second since the GPS epoch, the UTC date on which
the new offset takes effect (at 00:00:00 UTC, right after the inserted second 23:59:60 of the
previous day) and GPST-UTC in whole seconds from then on. GPST-UTC is 0 from 1980-01-06 until
the first entry (1981-07-01); it was 13 s from 1999-01-01 to 2005-12-31, 14 s from 2006-01-01,
and has been 18 s since 2017-01-01.

Source: IERS Bulletin C (https://hpiers.obspm.fr/iers/bul/bulc/bulletinc.dat) as tabulated
in the IETF/NIST ``leap-seconds.list`` (https://hpiers.obspm.fr/iers/bul/bulc/ntp/leap-seconds.list,
also https://data.iana.org/time-zones/tzdb/leap-seconds.list), which gives TAI-UTC per NTP
timestamp; GPST-UTC = TAI-UTC - 19 s (TAI-GPST is a constant 19 s). The copy used
was "updated through IERS Bulletin C" 70 (last update 2025-07-07, NTP 3960835200) and
expires on 2026-06-28 (NTP 3991593600): :data:`LEAP_SECONDS_VALID_UNTIL`. Bulletin C 70
(July 2025) announced no leap second at the end of December 2025, and Bulletin C 71
(January 2026; reported in the project's issue, not in that copy of the file) none at the
end of June 2026, which moves the expiry of the list issued with it six months on (to
2026-12-28); no leap second is scheduled as of 2026.
The table stays correct until the IERS announces a new leap second (at least six months
ahead, in a Bulletin C); after :data:`LEAP_SECONDS_VALID_UNTIL` the functions keep applying
the last offset (18 s). To update, append one :class:`LeapSecond` and move the date.

The table is also RTKLIB's (``leaps`` in ``rtkcmn.c``); ``tests/test_gpstime.py`` checks it
against RTKLIB through ``pyrtklib`` and against the system's ``leap-seconds.list`` if present.

Before 1981-07-01 the offset is 0, including before the GPS epoch (GPST is not defined
there; negative ``gpst_ns`` are extrapolated with GPST-UTC = 0, not with the 1972-1979
leap seconds).

Inside a leap second
--------------------
When a second is inserted at the end of UTC day D, with GPST-UTC going from n to n+1, and
``T`` is the POSIX time of midnight D+1:

* POSIX UTC -> GPST is a total, strictly increasing map: ``t < T`` gets offset n,
  ``t >= T`` gets n+1, so GPST jumps by 2 s between POSIX ``T - 1 s`` and ``T``. Every POSIX
  value is read as the one non-leap instant it names (a POSIX clock that repeated
  23:59:59 during the leap second is not undone: that information is not in the value).
* The GPST second ``[T + n s, T + (n+1) s)`` is the inserted UTC second 23:59:60, which has
  no POSIX representation. **Every instant inside it maps to the next midnight, ``T``**
  (the first POSIX instant not before it): GPST -> POSIX UTC is then monotone
  non-decreasing (sorted GPST stays sorted in UTC), at the cost of sub-second detail
  during that one second. :func:`gpst_in_leap_second` tells such instants apart.
* :func:`leap_seconds_at_gpst` steps from n to n+1 at GPST ``T + (n+1) s`` (UTC midnight):
  the inserted second still belongs to day D and still reports n. Hence
  ``leap_seconds_at_gpst(utc_to_gpst_ns(t)) == leap_seconds_at_utc(t)`` for every ``t``.
* Round trips: ``gpst_ns_to_utc(utc_to_gpst_ns(t)) == t`` for every POSIX ``t``, and
  ``utc_to_gpst_ns(gpst_ns_to_utc(g)) == g`` for every ``g`` not inside a leap second.
"""

from __future__ import annotations

import bisect
import datetime as _dt
import math
import operator
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = [
    "NS_PER_S",
    "SECONDS_PER_DAY",
    "SECONDS_PER_WEEK",
    "NS_PER_WEEK",
    "GPS_EPOCH_POSIX_NS",
    "LeapSecond",
    "LEAP_SECONDS",
    "LEAP_SECONDS_VALID_UNTIL",
    "leap_seconds_at_utc",
    "leap_seconds_at_gpst",
    "gpst_in_leap_second",
    "utc_to_gpst_ns",
    "gpst_ns_to_utc",
    "utc_datetime_to_gpst_ns",
    "gpst_ns_to_utc_datetime",
    "week_tow_to_gpst_ns",
    "gpst_ns_to_week_tow",
    "resolve_week",
    "gpst_ns_to_posix_log_time",
    "posix_log_time_to_gpst_ns",
    "utc_to_gpst_ns_array",
    "gpst_ns_to_utc_array",
]

NS_PER_S = 10**9
SECONDS_PER_DAY = 86_400
SECONDS_PER_WEEK = 604_800
NS_PER_WEEK = SECONDS_PER_WEEK * NS_PER_S

#: 1980-01-06T00:00:00 (the GPS epoch) on the POSIX scale, in ns.
GPS_EPOCH_POSIX_NS = 315_964_800 * NS_PER_S

_POSIX_EPOCH_DATE = _dt.date(1970, 1, 1)
_POSIX_EPOCH_DT = _dt.datetime(1970, 1, 1, tzinfo=_dt.UTC)


class LeapSecond(NamedTuple):
    """One entry of the leap-second table.

    Attributes
    ----------
    effective_utc : datetime.date
        UTC date whose 00:00:00 is the first instant of the new offset; the inserted second
        is 23:59:60 UTC of the day before.
    gpst_minus_utc_s : int
        GPST - UTC in seconds from that instant on (TAI - UTC - 19).
    """

    effective_utc: _dt.date
    gpst_minus_utc_s: int

    @property
    def posix_utc_ns(self) -> int:
        """POSIX UTC ns of 00:00:00 UTC on ``effective_utc`` (``T``)."""
        return (self.effective_utc - _POSIX_EPOCH_DATE).days * SECONDS_PER_DAY * NS_PER_S

    @property
    def gpst_ns(self) -> int:
        """GPST ns of that same instant: the end of the inserted second."""
        return self.posix_utc_ns - GPS_EPOCH_POSIX_NS + self.gpst_minus_utc_s * NS_PER_S


#: Leap seconds since the GPS epoch (IERS Bulletin C / leap-seconds.list), oldest first.
LEAP_SECONDS: tuple[LeapSecond, ...] = (
    LeapSecond(_dt.date(1981, 7, 1), 1),
    LeapSecond(_dt.date(1982, 7, 1), 2),
    LeapSecond(_dt.date(1983, 7, 1), 3),
    LeapSecond(_dt.date(1985, 7, 1), 4),
    LeapSecond(_dt.date(1988, 1, 1), 5),
    LeapSecond(_dt.date(1990, 1, 1), 6),
    LeapSecond(_dt.date(1991, 1, 1), 7),
    LeapSecond(_dt.date(1992, 7, 1), 8),
    LeapSecond(_dt.date(1993, 7, 1), 9),
    LeapSecond(_dt.date(1994, 7, 1), 10),
    LeapSecond(_dt.date(1996, 1, 1), 11),
    LeapSecond(_dt.date(1997, 7, 1), 12),
    LeapSecond(_dt.date(1999, 1, 1), 13),
    LeapSecond(_dt.date(2006, 1, 1), 14),
    LeapSecond(_dt.date(2009, 1, 1), 15),
    LeapSecond(_dt.date(2012, 7, 1), 16),
    LeapSecond(_dt.date(2015, 7, 1), 17),
    LeapSecond(_dt.date(2017, 1, 1), 18),
)

#: Expiry of the leap-seconds.list the table was checked against (28 June 2026). The table is
#: right until a new leap second is announced; none is scheduled as of 2026.
LEAP_SECONDS_VALID_UNTIL = _dt.date(2026, 6, 28)

# Derived lookup tuples (immutable). _OFFSETS[i] is the offset in force after i entries.
_EFFECT_POSIX_NS: tuple[int, ...] = tuple(e.posix_utc_ns for e in LEAP_SECONDS)
_EFFECT_GPST_NS: tuple[int, ...] = tuple(e.gpst_ns for e in LEAP_SECONDS)
_OFFSETS_S: tuple[int, ...] = (0, *(e.gpst_minus_utc_s for e in LEAP_SECONDS))


def _readonly(values: tuple[int, ...]) -> np.ndarray:
    arr = np.array(values, dtype=np.int64)
    arr.flags.writeable = False
    return arr


_EFFECT_POSIX_NS_ARR = _readonly(_EFFECT_POSIX_NS)
_EFFECT_GPST_NS_ARR = _readonly(_EFFECT_GPST_NS)
_OFFSETS_NS_ARR = _readonly(tuple(s * NS_PER_S for s in _OFFSETS_S))
# POSIX ns of the next leap's midnight for each interval (int64 max after the last one).
_NEXT_EFFECT_POSIX_NS_ARR = _readonly((*_EFFECT_POSIX_NS, int(np.iinfo(np.int64).max)))


# --------------------------------------------------------------------------- validation


def _as_int(value: object, name: str) -> int:
    """Return ``value`` as a Python int; integers only (numpy integers accepted, bool not)."""
    if isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be an integer, got bool {value!r}")
    try:
        return operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise TypeError(
            f"{name} must be an integer (nanoseconds), got {type(value).__name__} {value!r}"
        ) from None


def _as_int64_array(values: npt.ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.size == 0 and arr.dtype.kind not in "iu":
        arr = arr.astype(np.int64)
    if arr.dtype.kind not in "iu":
        raise TypeError(f"{name} must be an integer array (nanoseconds), got dtype {arr.dtype}")
    if arr.dtype.kind == "u" and arr.size and int(arr.max()) > np.iinfo(np.int64).max:
        raise ValueError(f"{name} has a value above the int64 range: {int(arr.max())}")
    return arr.astype(np.int64, copy=False)


# --------------------------------------------------------------------------- leap seconds


def leap_seconds_at_utc(posix_utc_ns: int) -> int:
    """GPST - UTC, in whole seconds, in force at a POSIX UTC instant.

    Parameters
    ----------
    posix_utc_ns : int
        UTC on the POSIX scale, ns since 1970-01-01T00:00:00.

    Returns
    -------
    int
        0 before 1981-07-01, ..., 13 in 1999-2005, ..., 18 since 2017-01-01. The new value
        applies from 00:00:00 UTC of the entry's date on.
    """
    t = _as_int(posix_utc_ns, "posix_utc_ns")
    return _OFFSETS_S[bisect.bisect_right(_EFFECT_POSIX_NS, t)]


def leap_seconds_at_gpst(gpst_ns: int) -> int:
    """GPST - UTC, in whole seconds, in force at a GPST instant.

    Parameters
    ----------
    gpst_ns : int
        GPST, ns since the GPS epoch.

    Returns
    -------
    int
        The offset of the UTC day the instant falls in. It steps from n to n+1 at the GPST
        instant of 00:00:00 UTC after the inserted second, so an instant inside the inserted
        second (23:59:60 UTC) still reports n.
    """
    g = _as_int(gpst_ns, "gpst_ns")
    return _OFFSETS_S[bisect.bisect_right(_EFFECT_GPST_NS, g)]


def gpst_in_leap_second(gpst_ns: int) -> bool:
    """Whether a GPST instant falls inside an inserted UTC second (23:59:60).

    Parameters
    ----------
    gpst_ns : int
        GPST, ns since the GPS epoch.

    Returns
    -------
    bool
        True for ``g`` in ``[E - 1 s, E)`` where ``E`` is an entry's :attr:`LeapSecond.gpst_ns`.
        Such instants have no POSIX UTC representation; :func:`gpst_ns_to_utc` maps them to
        the following midnight.
    """
    g = _as_int(gpst_ns, "gpst_ns")
    i = bisect.bisect_right(_EFFECT_GPST_NS, g)
    return i < len(_EFFECT_GPST_NS) and g >= _EFFECT_GPST_NS[i] - NS_PER_S


# --------------------------------------------------------------------------- scalar conversions


def utc_to_gpst_ns(posix_utc_ns: int) -> int:
    """Convert POSIX UTC ns to GPST ns.

    Parameters
    ----------
    posix_utc_ns : int
        UTC on the POSIX scale, ns since 1970-01-01T00:00:00.

    Returns
    -------
    int
        GPST ns since the GPS epoch: ``posix_utc_ns - GPS_EPOCH_POSIX_NS + offset``. Strictly
        increasing; it skips the GPST second of each inserted leap second.
    """
    t = _as_int(posix_utc_ns, "posix_utc_ns")
    offset_s = _OFFSETS_S[bisect.bisect_right(_EFFECT_POSIX_NS, t)]
    return t - GPS_EPOCH_POSIX_NS + offset_s * NS_PER_S


def gpst_ns_to_utc(gpst_ns: int) -> int:
    """Convert GPST ns to POSIX UTC ns.

    Parameters
    ----------
    gpst_ns : int
        GPST, ns since the GPS epoch.

    Returns
    -------
    int
        UTC on the POSIX scale, ns since 1970-01-01. An instant inside an inserted leap second
        (UTC 23:59:60.x, no POSIX representation) maps to the following midnight 00:00:00, so
        the map is monotone non-decreasing. Inverse of :func:`utc_to_gpst_ns` everywhere else.
    """
    g = _as_int(gpst_ns, "gpst_ns")
    i = bisect.bisect_right(_EFFECT_GPST_NS, g)
    posix = g + GPS_EPOCH_POSIX_NS - _OFFSETS_S[i] * NS_PER_S
    if i < len(_EFFECT_POSIX_NS):
        posix = min(posix, _EFFECT_POSIX_NS[i])
    return posix


def utc_datetime_to_gpst_ns(dt: _dt.datetime) -> int:
    """Convert a UTC :class:`datetime.datetime` to GPST ns.

    Parameters
    ----------
    dt : datetime.datetime
        An aware datetime (any time zone), or a naive one taken as UTC. Microsecond resolution.

    Returns
    -------
    int
        GPST ns since the GPS epoch.
    """
    if not isinstance(dt, _dt.datetime):
        raise TypeError(f"dt must be a datetime.datetime, got {type(dt).__name__} {dt!r}")
    aware = dt.replace(tzinfo=_dt.UTC) if dt.tzinfo is None else dt
    delta = aware - _POSIX_EPOCH_DT
    posix_ns = (delta.days * SECONDS_PER_DAY + delta.seconds) * NS_PER_S
    posix_ns += delta.microseconds * 1_000
    return utc_to_gpst_ns(posix_ns)


def gpst_ns_to_utc_datetime(gpst_ns: int) -> _dt.datetime:
    """Convert GPST ns to an aware UTC :class:`datetime.datetime`.

    Parameters
    ----------
    gpst_ns : int
        GPST, ns since the GPS epoch.

    Returns
    -------
    datetime.datetime
        Aware (``tzinfo=datetime.UTC``), truncated (floored) to the microsecond. Inside a leap
        second it is the following midnight, as in :func:`gpst_ns_to_utc`.
    """
    posix_ns = gpst_ns_to_utc(gpst_ns)
    return _POSIX_EPOCH_DT + _dt.timedelta(microseconds=posix_ns // 1_000)


# --------------------------------------------------------------------------- GPS week / tow


def week_tow_to_gpst_ns(week: int, tow_s: float) -> int:
    """Convert a full GPS week number and time of week to GPST ns.

    Parameters
    ----------
    week : int
        Full GPS week (no rollover; resolve a truncated one with :func:`resolve_week`), >= 0.
    tow_s : float
        Time of week in seconds since Sunday 00:00:00 GPST, in ``[0, 604800]``
        (604800 is accepted as the start of the next week).

    Returns
    -------
    int
        GPST ns; ``tow_s`` is rounded to the nearest ns.

    Raises
    ------
    ValueError
        If ``week`` is negative or ``tow_s`` is not finite or outside ``[0, 604800]``.
    """
    w = _as_int(week, "week")
    if w < 0:
        raise ValueError(f"GPS week must be >= 0, got {w}")
    if isinstance(tow_s, bool) or not isinstance(tow_s, int | float | np.integer | np.floating):
        raise TypeError(f"tow_s must be a number of seconds, got {type(tow_s).__name__} {tow_s!r}")
    if isinstance(tow_s, int | np.integer):
        tow_int = int(tow_s)
        if not 0 <= tow_int <= SECONDS_PER_WEEK:
            raise ValueError(
                f"time of week must be in [0, {SECONDS_PER_WEEK}] s, got tow_s={tow_s!r}"
            )
        tow_ns = tow_int * NS_PER_S
    else:
        tow = float(tow_s)
        if not (math.isfinite(tow) and 0.0 <= tow <= SECONDS_PER_WEEK):
            raise ValueError(
                f"time of week must be finite and in [0, {SECONDS_PER_WEEK}] s, got tow_s={tow_s!r}"
            )
        whole = math.floor(tow)
        # tow - whole is exact for 0 <= tow < 2**52, so only the fraction is rounded.
        tow_ns = whole * NS_PER_S + round((tow - whole) * NS_PER_S)
    return w * NS_PER_WEEK + tow_ns


def gpst_ns_to_week_tow(gpst_ns: int) -> tuple[int, float]:
    """Convert GPST ns to the full GPS week number and time of week.

    Parameters
    ----------
    gpst_ns : int
        GPST, ns since the GPS epoch, >= 0.

    Returns
    -------
    week : int
        Full week number (no rollover).
    tow_s : float
        Seconds since Sunday 00:00:00 GPST, in ``[0, 604800)``. A float64 resolves 0.12 ns at
        the end of a week, so :func:`week_tow_to_gpst_ns` recovers ``gpst_ns`` exactly.

    Raises
    ------
    ValueError
        If ``gpst_ns`` is before the GPS epoch.
    """
    g = _as_int(gpst_ns, "gpst_ns")
    if g < 0:
        raise ValueError(f"gpst_ns is before the GPS epoch (week < 0): {g}")
    week, tow_ns = divmod(g, NS_PER_WEEK)
    return week, tow_ns / NS_PER_S


def resolve_week(
    week_mod: int, reference_gpst_ns_or_datetime: int | _dt.datetime, bits: int = 10
) -> int:
    """Resolve a truncated GPS week number to the full week nearest a reference time.

    Parameters
    ----------
    week_mod : int
        Week number modulo ``2**bits`` as broadcast (10 bits: legacy L1 C/A navigation
        message, rolls over every 1024 weeks, e.g. 1999-08-22 and 2019-04-07; 13 bits: CNAV),
        in ``[0, 2**bits)``.
    reference_gpst_ns_or_datetime : int or datetime.datetime
        A rough time the data belongs to: GPST ns, or a UTC datetime (naive taken as UTC).
        It has to be within ``2**(bits-1)`` weeks (~9.8 years for 10 bits) of the truth.
    bits : int, default 10
        Width of the broadcast week number, 1 to 32.

    Returns
    -------
    int
        The full week ``w >= 0`` with ``w % 2**bits == week_mod`` nearest the reference's week;
        a tie (exactly half a cycle away) goes to the earlier week.

    Raises
    ------
    ValueError
        If ``bits`` or ``week_mod`` is out of range.
    """
    b = _as_int(bits, "bits")
    if not 1 <= b <= 32:
        raise ValueError(f"bits must be in [1, 32], got {b}")
    modulus = 1 << b
    wm = _as_int(week_mod, "week_mod")
    if not 0 <= wm < modulus:
        raise ValueError(f"week_mod must be in [0, {modulus}) for bits={b}, got {wm}")
    ref = reference_gpst_ns_or_datetime
    if isinstance(ref, _dt.datetime):
        ref_ns = utc_datetime_to_gpst_ns(ref)
    else:
        ref_ns = _as_int(ref, "reference_gpst_ns_or_datetime")
    ref_week = ref_ns // NS_PER_WEEK
    below = ref_week - (ref_week - wm) % modulus  # largest candidate <= ref_week
    above = below + modulus
    if below < 0 or above - ref_week < ref_week - below:
        return above
    return below


# --------------------------------------------------------------------------- flight file


def gpst_ns_to_posix_log_time(gpst_ns: int) -> int:
    """GPST ns to the flight file's ``log_time`` (GPST on the POSIX scale, no leap seconds).

    Parameters
    ----------
    gpst_ns : int
        GPST, ns since the GPS epoch.

    Returns
    -------
    int
        ``gpst_ns + GPS_EPOCH_POSIX_NS``.
    """
    return _as_int(gpst_ns, "gpst_ns") + GPS_EPOCH_POSIX_NS


def posix_log_time_to_gpst_ns(log_time: int) -> int:
    """The flight file's ``log_time`` (GPST on the POSIX scale) to GPST ns.

    Parameters
    ----------
    log_time : int
        ns, ``gpst_ns + GPS_EPOCH_POSIX_NS``.

    Returns
    -------
    int
        ``log_time - GPS_EPOCH_POSIX_NS``.
    """
    return _as_int(log_time, "log_time") - GPS_EPOCH_POSIX_NS


# --------------------------------------------------------------------------- vectorised


def utc_to_gpst_ns_array(posix_utc_ns: npt.ArrayLike) -> np.ndarray:
    """Vectorised :func:`utc_to_gpst_ns`.

    Parameters
    ----------
    posix_utc_ns : array_like of int
        POSIX UTC ns; any shape, integer dtype.

    Returns
    -------
    numpy.ndarray of int64
        GPST ns, same shape, equal element by element to :func:`utc_to_gpst_ns`.
    """
    t = _as_int64_array(posix_utc_ns, "posix_utc_ns")
    idx = np.searchsorted(_EFFECT_POSIX_NS_ARR, t, side="right")
    return t - np.int64(GPS_EPOCH_POSIX_NS) + _OFFSETS_NS_ARR[idx]


def gpst_ns_to_utc_array(gpst_ns: npt.ArrayLike) -> np.ndarray:
    """Vectorised :func:`gpst_ns_to_utc` (leap-second instants go to the next midnight).

    Parameters
    ----------
    gpst_ns : array_like of int
        GPST ns; any shape, integer dtype.

    Returns
    -------
    numpy.ndarray of int64
        POSIX UTC ns, same shape, equal element by element to :func:`gpst_ns_to_utc`.
    """
    g = _as_int64_array(gpst_ns, "gpst_ns")
    idx = np.searchsorted(_EFFECT_GPST_NS_ARR, g, side="right")
    posix = g + np.int64(GPS_EPOCH_POSIX_NS) - _OFFSETS_NS_ARR[idx]
    return np.minimum(posix, _NEXT_EFFECT_POSIX_NS_ARR[idx])

"""Tests of datas.gpstime against published GPST/UTC pairs, RTKLIB and leap-seconds.list."""

from __future__ import annotations

import datetime as dt
import pathlib
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from datas import gpstime as gt

S = gt.NS_PER_S
UTC = dt.UTC


def posix_ns(*args: int) -> int:
    """POSIX ns of a UTC calendar time given as (year, month, day[, h, m, s])."""
    return int(dt.datetime(*args, tzinfo=UTC).timestamp()) * S


def gpst_calendar_ns(*args: int) -> int:
    """GPST ns of a calendar time read on the GPST scale (not UTC)."""
    return (dt.datetime(*args) - dt.datetime(1980, 1, 6)) // dt.timedelta(microseconds=1) * 1000


# --------------------------------------------------------------------------- constants, table


def test_gps_epoch_constant() -> None:
    assert gt.GPS_EPOCH_POSIX_NS == 315_964_800 * 10**9
    assert gt.GPS_EPOCH_POSIX_NS == posix_ns(1980, 1, 6)


def test_table_shape() -> None:
    dates = [e.effective_utc for e in gt.LEAP_SECONDS]
    assert dates == sorted(dates)
    assert [e.gpst_minus_utc_s for e in gt.LEAP_SECONDS] == list(range(1, 19))
    assert all(d.day == 1 and d.month in (1, 7) for d in dates)
    assert gt.LEAP_SECONDS[-1] == gt.LeapSecond(dt.date(2017, 1, 1), 18)
    assert gt.LEAP_SECONDS_VALID_UNTIL >= dt.date(2026, 6, 28)
    e = gt.LEAP_SECONDS[0]
    assert e.posix_utc_ns == posix_ns(1981, 7, 1)
    assert e.gpst_ns == posix_ns(1981, 7, 1) - gt.GPS_EPOCH_POSIX_NS + 1 * S


# --------------------------------------------------------------------------- published pairs


def test_gps_epoch() -> None:
    t = posix_ns(1980, 1, 6)
    assert gt.utc_to_gpst_ns(t) == 0
    assert gt.gpst_ns_to_utc(0) == t
    assert gt.gpst_ns_to_week_tow(0) == (0, 0.0)
    assert gt.week_tow_to_gpst_ns(0, 0.0) == 0
    assert gt.utc_datetime_to_gpst_ns(dt.datetime(1980, 1, 6)) == 0
    assert gt.gpst_ns_to_utc_datetime(0) == dt.datetime(1980, 1, 6, tzinfo=UTC)
    assert gt.leap_seconds_at_utc(t) == 0
    assert gt.leap_seconds_at_gpst(0) == 0


def test_flight_9_date() -> None:
    # 2004-11-04 is a Thursday: 1295 weeks after 1980-01-06 the week began on Sunday 10-31;
    # tow = 4 days + 13 s (GPST-UTC in 2004).
    t = posix_ns(2004, 11, 4)
    assert gt.leap_seconds_at_utc(t) == 13
    g = gt.utc_to_gpst_ns(t)
    assert g == gpst_calendar_ns(2004, 11, 4, 0, 0, 13)
    assert gt.gpst_ns_to_week_tow(g) == (1295, 345613.0)
    assert gt.week_tow_to_gpst_ns(1295, 345613.0) == g
    assert gt.gpst_ns_to_utc(gt.week_tow_to_gpst_ns(1295, 345613)) == t
    assert gt.utc_datetime_to_gpst_ns(dt.datetime(2004, 11, 4, tzinfo=UTC)) == g
    assert gt.resolve_week(1295 % 1024, dt.datetime(2004, 11, 1)) == 1295
    assert gt.gpst_ns_to_posix_log_time(g) == t + 13 * S
    assert gt.posix_log_time_to_gpst_ns(t + 13 * S) == g


def test_offsets_around_the_1999_2006_span() -> None:
    assert gt.leap_seconds_at_utc(posix_ns(1998, 12, 31, 23, 59, 59)) == 12
    assert gt.leap_seconds_at_utc(posix_ns(1999, 1, 1)) == 13
    assert gt.leap_seconds_at_utc(posix_ns(2005, 12, 31, 23, 59, 59)) == 13
    assert gt.leap_seconds_at_utc(posix_ns(2006, 1, 1)) == 14


@pytest.mark.parametrize(
    "args",
    [(2017, 1, 1), (2020, 6, 30, 23, 59, 59), (2026, 1, 1), (2026, 5, 10, 12), (2026, 12, 31)],
)
def test_18_s_since_2017(args: tuple[int, ...]) -> None:
    t = posix_ns(*args)
    assert gt.leap_seconds_at_utc(t) == 18
    g = gt.utc_to_gpst_ns(t)
    assert g - (t - gt.GPS_EPOCH_POSIX_NS) == 18 * S
    assert gt.leap_seconds_at_gpst(g) == 18


def test_datetime_helpers() -> None:
    paris = dt.timezone(dt.timedelta(hours=2))
    aware = dt.datetime(2026, 5, 10, 14, 0, 0, 123456, tzinfo=paris)
    naive = dt.datetime(2026, 5, 10, 12, 0, 0, 123456)
    g = gt.utc_datetime_to_gpst_ns(aware)
    assert g == gt.utc_datetime_to_gpst_ns(naive)
    assert g == gpst_calendar_ns(2026, 5, 10, 12, 0, 18) + 123_456_000
    back = gt.gpst_ns_to_utc_datetime(g + 999)  # sub-microsecond part is floored
    assert back == naive.replace(tzinfo=UTC)
    assert back.tzinfo is UTC


# --------------------------------------------------------------------------- week rollover


def test_week_rollovers() -> None:
    g1024 = gpst_calendar_ns(1999, 8, 22)
    g2048 = gpst_calendar_ns(2019, 4, 7)
    assert gt.gpst_ns_to_week_tow(g1024) == (1024, 0.0)
    assert gt.gpst_ns_to_week_tow(g2048) == (2048, 0.0)
    assert gt.week_tow_to_gpst_ns(1024, 0) == g1024
    assert gt.week_tow_to_gpst_ns(2048, 0) == g2048
    # 1999-08-22T00:00:00 GPST was 1999-08-21T23:59:47 UTC (GPST-UTC = 13 s).
    assert gt.gpst_ns_to_utc_datetime(g1024) == dt.datetime(1999, 8, 21, 23, 59, 47, tzinfo=UTC)
    assert gt.gpst_ns_to_utc_datetime(g2048) == dt.datetime(2019, 4, 6, 23, 59, 42, tzinfo=UTC)
    assert gt.week_tow_to_gpst_ns(1023, 604800) == g1024


@pytest.mark.parametrize(
    ("week_mod", "reference", "bits", "expected"),
    [
        (0, dt.datetime(1999, 9, 15), 10, 1024),
        (0, dt.datetime(2019, 5, 15), 10, 2048),
        (1023, dt.datetime(1999, 8, 21), 10, 1023),
        (1023, dt.datetime(1999, 9, 15), 10, 1023),
        (1023, dt.datetime(2019, 4, 6), 10, 2047),
        (1023, dt.datetime(2019, 5, 15), 10, 2047),
        (0, dt.datetime(1980, 1, 6), 10, 0),
        (1023, dt.datetime(1980, 1, 6), 10, 1023),  # never a negative week
        (2048, dt.datetime(2019, 5, 15), 13, 2048),
        (2047, dt.datetime(2019, 5, 15), 13, 2047),
        (2405 % 1024, dt.datetime(2026, 2, 1), 10, 2405),
    ],
)
def test_resolve_week(week_mod: int, reference: dt.datetime, bits: int, expected: int) -> None:
    assert gt.resolve_week(week_mod, reference, bits=bits) == expected
    ref_ns = gt.utc_datetime_to_gpst_ns(reference)
    assert gt.resolve_week(week_mod, ref_ns, bits) == expected


@given(
    week=st.integers(0, 8000),
    bits=st.sampled_from([10, 13]),
    shift=st.integers(-300, 300),
)
def test_resolve_week_recovers_full_week(week: int, bits: int, shift: int) -> None:
    ref_week = max(week + shift, 0)
    ref = gt.week_tow_to_gpst_ns(ref_week, 302400.0)
    assert gt.resolve_week(week % (1 << bits), ref, bits) == week


# --------------------------------------------------------------------------- leap seconds


@pytest.mark.parametrize("entry", gt.LEAP_SECONDS, ids=lambda e: e.effective_utc.isoformat())
def test_each_leap_second(entry: gt.LeapSecond) -> None:
    n = entry.gpst_minus_utc_s - 1
    midnight = posix_ns(*entry.effective_utc.timetuple()[:3])  # T: 00:00:00 after 23:59:60
    assert entry.posix_utc_ns == midnight
    base = midnight - gt.GPS_EPOCH_POSIX_NS  # T on the GPST axis, without any offset

    # UTC side: 23:59:59 has n, 00:00:00 has n+1; GPST jumps 2 s over that 1 POSIX second.
    assert gt.leap_seconds_at_utc(midnight - S) == n
    assert gt.leap_seconds_at_utc(midnight - 1) == n
    assert gt.leap_seconds_at_utc(midnight) == n + 1
    assert gt.utc_to_gpst_ns(midnight - S) == base - S + n * S
    assert gt.utc_to_gpst_ns(midnight) == base + (n + 1) * S
    assert gt.utc_to_gpst_ns(midnight) - gt.utc_to_gpst_ns(midnight - S) == 2 * S

    # GPST side: the second before, the inserted second 23:59:60, the second after.
    before = base + (n - 1) * S  # 23:59:59 UTC
    inserted = base + n * S  # 23:59:60 UTC
    after = base + (n + 1) * S  # 00:00:00 UTC = entry.gpst_ns
    assert after == entry.gpst_ns
    for g, offset, utc, in_leap in [
        (before, n, midnight - S, False),
        (before + S // 2, n, midnight - S // 2, False),
        (inserted, n, midnight, True),
        (inserted + S // 2, n, midnight, True),
        (after - 1, n, midnight, True),
        (after, n + 1, midnight, False),
        (after + S, n + 1, midnight + S, False),
    ]:
        assert gt.leap_seconds_at_gpst(g) == offset, g
        assert gt.gpst_ns_to_utc(g) == utc, g
        assert gt.gpst_in_leap_second(g) is in_leap, g
    assert gt.gpst_in_leap_second(inserted - 1) is False
    # Week/tow of the inserted second is continuous (GPST has no leap seconds).
    week, tow = gt.gpst_ns_to_week_tow(inserted)
    assert gt.week_tow_to_gpst_ns(week, tow) == inserted
    # Datetime view of the inserted second: the next midnight.
    assert gt.gpst_ns_to_utc_datetime(inserted + S // 2) == dt.datetime(
        *entry.effective_utc.timetuple()[:3], tzinfo=UTC
    )
    # Array variants agree at the same instants.
    gs = np.array([before, inserted, inserted + S // 2, after - 1, after], dtype=np.int64)
    assert gt.gpst_ns_to_utc_array(gs).tolist() == [gt.gpst_ns_to_utc(int(g)) for g in gs]


def test_offset_before_first_leap_and_before_epoch() -> None:
    assert gt.leap_seconds_at_utc(posix_ns(1981, 6, 30, 23, 59, 59)) == 0
    assert gt.leap_seconds_at_utc(posix_ns(1975, 1, 1)) == 0
    assert gt.utc_to_gpst_ns(posix_ns(1980, 1, 5)) == -86400 * S
    assert gt.gpst_ns_to_utc(-86400 * S) == posix_ns(1980, 1, 5)


# --------------------------------------------------------------------------- independent sources


def test_table_against_rtklib() -> None:
    prl = pytest.importorskip("pyrtklib", reason="pyrtklib (RTKLIB bindings) is not installed")

    def rtklib_offset(t_posix_s: int) -> float:
        ep = prl.Arr1Ddouble(6)
        d = dt.datetime.fromtimestamp(t_posix_s, UTC)
        for i, v in enumerate((d.year, d.month, d.day, d.hour, d.minute, d.second)):
            ep[i] = v
        t = prl.epoch2time(ep)
        assert t.time == t_posix_s
        return prl.timediff(prl.utc2gpst(t), t)

    day = 86400
    for entry in gt.LEAP_SECONDS:
        midnight = entry.posix_utc_ns // S
        for probe in (midnight - day, midnight + day):
            assert rtklib_offset(probe) == gt.leap_seconds_at_utc(probe * S), entry
        # GPST -> UTC through RTKLIB at the GPST instant one day after the step.
        week, tow = gt.gpst_ns_to_week_tow(entry.gpst_ns + day * S)
        u = prl.gpst2utc(prl.gpst2time(week, tow))
        assert u.time * S + round(u.sec * S) == gt.gpst_ns_to_utc(entry.gpst_ns + day * S)
    # Completeness: same offset on the 1st of every month 1980-02 .. 2026-12 (no entry missing).
    for year in range(1980, 2027):
        for month in range(1, 13):
            if (year, month) < (1980, 2):
                continue
            probe = posix_ns(year, month, 1) // S
            assert rtklib_offset(probe) == gt.leap_seconds_at_utc(probe * S), (year, month)


_LEAP_SECONDS_LIST = pathlib.Path("/usr/share/zoneinfo/leap-seconds.list")


def test_table_against_system_leap_seconds_list() -> None:
    if not _LEAP_SECONDS_LIST.is_file():
        pytest.skip(f"{_LEAP_SECONDS_LIST} not present")
    ntp_to_posix = 2_208_988_800  # seconds from 1900-01-01 to 1970-01-01
    rows = []
    for line in _LEAP_SECONDS_LIST.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            ntp, tai_utc = line.split()[:2]
            rows.append((int(ntp) - ntp_to_posix, int(tai_utc) - 19))
    since_gps = [(t, off) for t, off in rows if t > posix_ns(1980, 1, 6) // S]
    assert since_gps == [(e.posix_utc_ns // S, e.gpst_minus_utc_s) for e in gt.LEAP_SECONDS]


# --------------------------------------------------------------------------- round trips

_T_MIN = posix_ns(1980, 1, 6)
_T_MAX = posix_ns(2100, 1, 1)
_near_leap = st.builds(
    lambda e, d: e.posix_utc_ns + d,
    st.sampled_from(gt.LEAP_SECONDS),
    st.integers(-3 * S, 3 * S),
)
_posix = st.one_of(st.integers(_T_MIN, _T_MAX), _near_leap)
_gpst = st.one_of(
    st.integers(0, _T_MAX - _T_MIN),
    st.builds(
        lambda e, d: e.gpst_ns + d, st.sampled_from(gt.LEAP_SECONDS), st.integers(-3 * S, 3 * S)
    ),
)


@given(_posix)
def test_utc_gpst_utc_round_trip(t: int) -> None:
    g = gt.utc_to_gpst_ns(t)
    assert gt.gpst_ns_to_utc(g) == t
    assert not gt.gpst_in_leap_second(g)
    assert gt.leap_seconds_at_gpst(g) == gt.leap_seconds_at_utc(t)


@given(_gpst)
def test_gpst_utc_gpst_round_trip(g: int) -> None:
    u = gt.gpst_ns_to_utc(g)
    if gt.gpst_in_leap_second(g):
        assert gt.utc_to_gpst_ns(u) > g  # the next midnight, after the inserted second
        assert u % (86400 * S) == 0
    else:
        assert gt.utc_to_gpst_ns(u) == g


@given(_gpst, _gpst)
def test_gpst_to_utc_is_monotone(a: int, b: int) -> None:
    lo, hi = sorted((a, b))
    assert gt.gpst_ns_to_utc(lo) <= gt.gpst_ns_to_utc(hi)


@given(st.integers(0, 10_000 * gt.NS_PER_WEEK))
def test_week_tow_round_trip(g: int) -> None:
    week, tow = gt.gpst_ns_to_week_tow(g)
    assert isinstance(week, int)
    assert 0.0 <= tow < 604800.0
    assert gt.week_tow_to_gpst_ns(week, tow) == g


@given(st.integers(0, 5000), st.integers(0, 604_800_000) | st.just(0))
def test_week_tow_from_milliseconds(week: int, tow_ms: int) -> None:
    g = gt.week_tow_to_gpst_ns(week, tow_ms / 1000)
    assert g == week * gt.NS_PER_WEEK + tow_ms * 1_000_000


@given(st.lists(_posix, max_size=20))
def test_utc_array_matches_scalar(ts: list[int]) -> None:
    arr = np.array(ts, dtype=np.int64)
    out = gt.utc_to_gpst_ns_array(arr)
    assert out.dtype == np.int64
    assert out.tolist() == [gt.utc_to_gpst_ns(t) for t in ts]


@given(st.lists(_gpst, max_size=20))
def test_gpst_array_matches_scalar(gs: list[int]) -> None:
    arr = np.array(gs, dtype=np.int64)
    out = gt.gpst_ns_to_utc_array(arr)
    assert out.dtype == np.int64
    assert out.tolist() == [gt.gpst_ns_to_utc(g) for g in gs]


def test_array_variants_shape_and_empty() -> None:
    t = np.full((2, 3), posix_ns(2026, 1, 1), dtype=np.int64)
    assert gt.utc_to_gpst_ns_array(t).shape == (2, 3)
    assert gt.gpst_ns_to_utc_array(gt.utc_to_gpst_ns_array(t)).tolist() == t.tolist()
    assert gt.utc_to_gpst_ns_array([]).shape == (0,)
    assert gt.gpst_ns_to_utc_array(np.array([], dtype=np.int64)).dtype == np.int64


# --------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    ("call", "needle"),
    [
        (lambda: gt.week_tow_to_gpst_ns(-1, 0.0), "-1"),
        (lambda: gt.week_tow_to_gpst_ns(100, -0.5), "-0.5"),
        (lambda: gt.week_tow_to_gpst_ns(100, 604800.5), "604800.5"),
        (lambda: gt.week_tow_to_gpst_ns(100, 604801), "604801"),
        (lambda: gt.week_tow_to_gpst_ns(100, float("nan")), "nan"),
        (lambda: gt.week_tow_to_gpst_ns(100, float("inf")), "inf"),
        (lambda: gt.gpst_ns_to_week_tow(-5), "-5"),
        (lambda: gt.resolve_week(1024, 0), "1024"),
        (lambda: gt.resolve_week(-1, 0), "-1"),
        (lambda: gt.resolve_week(8192, 0, bits=13), "8192"),
        (lambda: gt.resolve_week(0, 0, bits=0), "bits"),
    ],
)
def test_bad_values_raise_value_error(call: Callable[[], object], needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        call()


@pytest.mark.parametrize(
    "call",
    [
        lambda: gt.utc_to_gpst_ns(1.5e18),
        lambda: gt.gpst_ns_to_utc("0"),
        lambda: gt.leap_seconds_at_utc(True),
        lambda: gt.week_tow_to_gpst_ns(1.0, 0.0),
        lambda: gt.utc_datetime_to_gpst_ns(dt.date(2026, 1, 1)),
        lambda: gt.utc_to_gpst_ns_array(np.array([1.5e18])),
    ],
)
def test_wrong_types_raise_type_error(call: Callable[[], object]) -> None:
    with pytest.raises(TypeError):
        call()


def test_numpy_integers_accepted() -> None:
    t = np.int64(posix_ns(2026, 1, 1))
    assert gt.utc_to_gpst_ns(t) == gt.utc_to_gpst_ns(int(t))
    assert (
        gt.week_tow_to_gpst_ns(np.int32(2400), np.float64(1.5))
        == 2400 * gt.NS_PER_WEEK + 15 * S // 10
    )

"""SY016 line parser and encoder: formats, calibration, overloads, garbage, any chunking."""

from __future__ import annotations

import numpy as np
import pytest

from datas.drivers.sy016 import (
    LBF_N,
    MLP75_CAPACITY_N,
    Sy016Config,
    Sy016Parser,
    Sy016Reading,
    encode_series,
    encode_sy016,
    encode_sy016_lines,
)
from datas.errors import ConfigError


def _feed_all(parser: Sy016Parser, chunks: list[bytes]) -> list[Sy016Reading]:
    out: list[Sy016Reading] = []
    for c in chunks:
        out += parser.feed(c)
    return out


def _split(data: bytes, rng: np.random.Generator, max_len: int = 9) -> list[bytes]:
    out, i = [], 0
    while i < len(data):
        n = int(rng.integers(1, max_len + 1))
        out.append(data[i : i + n])
        i += n
    return out


class TestDefaultFormat:
    def test_one_line(self) -> None:
        (r,) = Sy016Parser().feed(b"+0036.85 lbf\r\n")
        assert r.raw == "+0036.85 lbf"
        assert r.value == pytest.approx(36.85)
        assert r.tension_n == pytest.approx(36.85 * LBF_N)
        assert r.unit == "lbf"
        assert (r.offset, r.nbytes, r.end_offset) == (0, 14, 14)
        assert not (r.overload or r.beyond_safe_overload or r.extrapolated)

    @pytest.mark.parametrize("eol", [b"\r\n", b"\r", b"\n"])
    def test_line_ends(self, eol: bytes) -> None:
        data = eol.join([b"+0001.00 lbf", b"-0002.50 lbf", b"+0010.25"]) + eol
        p = Sy016Parser()
        rs = p.feed(data)
        assert [r.value for r in rs] == [1.0, -2.5, 10.25]
        w = 12 + len(eol)
        assert [r.offset for r in rs] == [0, w, 2 * w]
        assert p.stats.bad_lines == 0 and p.stats.empty_lines == 0

    def test_values_without_unit_or_padding(self) -> None:
        rs = Sy016Parser().feed(b"36.85\r\n  -0.5 LBF \r\n+.25\n")
        assert [r.value for r in rs] == [36.85, -0.5, 0.25]

    def test_crlf_split_across_chunks(self) -> None:
        p = Sy016Parser()
        a = p.feed(b"+0001.00 lbf\r")
        b = p.feed(b"\n+0002.00 lbf\r\n")
        assert [r.value for r in a + b] == [1.0, 2.0]
        assert b[0].offset == 14  # after the LF that completed the first line's end
        assert p.stats.empty_lines == 0

    def test_every_split_gives_the_same_readings(self) -> None:
        data = encode_sy016(np.linspace(-50, 300, 40))
        whole = Sy016Parser().feed(data)
        rng = np.random.default_rng(0)
        for max_len in (1, 3, 17):
            got = _feed_all(Sy016Parser(), _split(data, rng, max_len))
            assert [(r.offset, r.raw) for r in got] == [(r.offset, r.raw) for r in whole]
            # a CR LF cut between chunks counts the CR only: the LF had not arrived
            assert all(r.nbytes in (13, 14) for r in got)
        bytewise = _feed_all(Sy016Parser(), [data[i : i + 1] for i in range(len(data))])
        assert [r.raw for r in bytewise] == [r.raw for r in whole]

    def test_serialan_burst(self) -> None:
        # the bridge buffers and releases many lines in one TCP segment
        tensions = np.linspace(100.0, 200.0, 250)
        data = encode_sy016(tensions)
        p = Sy016Parser()
        rs = p.feed(data)
        assert len(rs) == 250
        np.testing.assert_allclose([r.tension_n for r in rs], tensions, atol=0.005 * LBF_N)
        assert [r.offset for r in rs] == list(range(0, len(data), 14))
        assert p.stats.readings == 250 and p.stats.bytes == len(data)

    def test_flush_last_line(self) -> None:
        p = Sy016Parser()
        assert [r.value for r in p.feed(b"+0001.00 lbf\r\n+0002.00")] == [1.0]
        (r,) = p.flush()
        assert r.value == 2.0 and r.nbytes == 8
        assert p.flush() == []

    def test_a_line_cut_by_a_lost_link_is_no_reading(self) -> None:
        p = Sy016Parser()
        assert len(p.feed(b"+0036.85 lbf\r\n+003")) == 1
        assert p.flush(parse=False) == []  # "+003": the start of a line whose end never came
        s = p.stats
        assert (s.readings, s.bad_lines, s.truncated, s.lines) == (1, 1, 1, 2)
        assert p.flush(parse=False) == [] and p.stats.bad_lines == 1  # nothing held any more
        assert [r.raw for r in p.feed(b"+0037.10 lbf\r\n")] == ["+0037.10 lbf"]


class TestGarbage:
    def test_garbage_counted_not_returned(self) -> None:
        data = (
            b"\x00\xff\xfe\r\n"  # non-ASCII noise at power-up
            b"+0010.00 lbf\r\n"
            b"ERR 07\r\n"  # not a number
            b"+00\x0712.00 lbf\r\n"  # a control byte in the line
            b"+0011.00 lbf\r\n"
            b"1.2.3\r\n"
        )
        p = Sy016Parser()
        rs = p.feed(data)
        assert [r.value for r in rs] == [10.0, 11.0]
        assert rs[0].offset == 5
        assert data[rs[1].offset : rs[1].end_offset] == b"+0011.00 lbf\r\n"
        s = p.stats
        assert s.bad_lines == 4 and s.readings == 2 and s.lines == 6

    def test_overlong_run_discarded(self) -> None:
        p = Sy016Parser(Sy016Config(max_line_bytes=20))
        rs = p.feed(b"x" * 50)
        rs += p.feed(b"y" * 50 + b"\r\n+0003.00 lbf\r\n")
        assert [r.value for r in rs] == [3.0]
        assert p.stats.overlong == 1 and p.stats.bad_lines == 1

    def test_empty_lines_are_not_bad(self) -> None:
        p = Sy016Parser()
        rs = p.feed(b"\r\r\n\n+0001.00\r\n\r\n")
        assert [r.value for r in rs] == [1.0]
        assert p.stats.bad_lines == 0 and p.stats.empty_lines >= 2

    def test_unit_mismatch(self) -> None:
        p = Sy016Parser()
        rs = p.feed(b"+0036.85 N\r\n+0036.85 lbf\r\n")
        assert len(rs) == 1
        assert p.stats.unit_mismatch == 1 and p.stats.bad_lines == 1

    def test_require_unit(self) -> None:
        p = Sy016Parser(Sy016Config(require_unit=True))
        assert [r.value for r in p.feed(b"+0001.00\r\n+0002.00 lbf\r\n")] == [2.0]
        assert p.stats.bad_lines == 1


class TestOtherFormats:
    def test_custom_regex(self) -> None:
        cfg = Sy016Config(unit="N", pattern=r"T=\s*(?P<value>[-+]?\d+\.\d+)\s*(?P<unit>N)?")
        p = Sy016Parser(cfg)
        rs = p.feed(b"T= 163.92N\rT=-1.00\rX=3.00N\r")
        assert [r.tension_n for r in rs] == [163.92, -1.0]
        assert p.stats.bad_lines == 1

    def test_fixed_columns(self) -> None:
        cfg = Sy016Config(unit="kgf", value_columns=(3, 11), unit_columns=(12, 15))
        p = Sy016Parser(cfg)
        rs = p.feed(b"ST,+0016.50,kgf\r\nST,+0001.00,   \r\nST,+0001.00,lbf\r\nST,garbage!,kgf\r\n")
        assert [r.tension_n for r in rs] == pytest.approx([16.5 * 9.80665, 9.80665])
        assert p.stats.unit_mismatch == 1 and p.stats.bad_lines == 2

    def test_scale_offset(self) -> None:
        # a conditioner showing mV/V, scaled to lbf: 2 mV/V full scale = 75 lbf
        cfg = Sy016Config(scale=37.5, offset=-0.3, pattern=r"(?P<value>[-+]?\d+\.\d+)")
        (r,) = Sy016Parser(cfg).feed(b"+1.0000\r\n")
        assert r.value == pytest.approx(37.2)

    def test_table(self) -> None:
        cfg = Sy016Config(table=((0.0, 0.0), (1.0, 40.0), (2.0, 75.0)), pattern=r"(?P<value>\S+)")
        rs = Sy016Parser(cfg).feed(b"0.5\r1.0\r1.5\r2.4\r-0.1\r")
        assert [r.value for r in rs] == pytest.approx([20.0, 40.0, 57.5, 89.0, -4.0])
        assert [r.extrapolated for r in rs] == [False, False, False, True, True]


class TestOverload:
    def test_flagged_not_clipped(self) -> None:
        rs = Sy016Parser().feed(b"+0074.99\r+0080.00\r+0112.60\r-0080.00\r")
        assert [r.overload for r in rs] == [False, True, True, True]
        assert [r.beyond_safe_overload for r in rs] == [False, False, True, False]
        assert rs[2].tension_n == pytest.approx(112.6 * LBF_N)  # not clipped at 75 lbf
        assert MLP75_CAPACITY_N == pytest.approx(333.6, abs=0.05)

    def test_counted(self) -> None:
        p = Sy016Parser()
        p.feed(encode_sy016([100.0, 400.0, 350.0]))
        assert p.stats.overloads == 2


class TestEncoder:
    def test_round_trip(self) -> None:
        t = np.array([0.0, 1.0, 163.9, 333.6, 500.0, -12.3])
        lines = encode_sy016_lines(t)
        assert lines[2] == b"+0036.85 lbf\r\n"
        rs = Sy016Parser().feed(b"".join(lines))
        np.testing.assert_allclose([r.tension_n for r in rs], t, atol=0.005 * LBF_N)

    def test_round_trip_with_table_and_cr(self) -> None:
        cfg = Sy016Config(table=((-1.0, -40.0), (0.0, 0.0), (2.0, 75.0)), unit="lbf")
        t = np.linspace(-100, 400, 11)
        data = encode_sy016(t, cfg, decimals=5, width=10, line_ending="\r")
        rs = Sy016Parser(cfg).feed(data)
        np.testing.assert_allclose([r.tension_n for r in rs], t, atol=1e-3)

    def test_units_and_no_unit(self) -> None:
        assert encode_sy016_lines([9.80665], Sy016Config(unit="kgf")) == [b"+0001.00 kgf\r\n"]
        assert encode_sy016_lines([LBF_N], unit_text="", line_ending="\n") == [b"+0001.00\n"]

    def test_series_at_5hz(self) -> None:
        t = np.linspace(0.0, 10.0, 1001)
        times, lines = encode_series(t, 150.0 + 10.0 * np.sin(t))
        assert len(lines) == 51
        np.testing.assert_allclose(np.diff(times), 0.2)
        rs = Sy016Parser().feed(b"".join(lines))
        np.testing.assert_allclose(
            [r.tension_n for r in rs], 150.0 + 10.0 * np.sin(times), atol=0.01 * LBF_N
        )


class TestConfig:
    @pytest.mark.parametrize(
        ("kw", "match"),
        [
            ({"unit": "furlong"}, "unit"),
            ({"pattern": r"(\d+)"}, "value"),
            ({"pattern": r"("}, "not a regex"),
            ({"table": ((1.0, 0.0), (0.0, 1.0))}, "increasing"),
            ({"table": ((0.0, 0.0), (1.0, 1.0)), "scale": 2.0}, "not both"),
            ({"value_columns": (5, 2)}, "value_columns"),
            ({"unit_columns": (0, 3)}, "needs value_columns"),
            ({"scale": 0.0}, "scale"),
            ({"safe_overload": 0.5}, "safe_overload"),
        ],
    )
    def test_bad(self, kw: dict, match: str) -> None:
        with pytest.raises(ConfigError, match=match):
            Sy016Config(**kw)

    def test_table_without_inverse(self) -> None:
        cfg = Sy016Config(table=((0.0, 0.0), (1.0, 5.0), (2.0, 1.0)))
        with pytest.raises(ConfigError, match="monotonic"):
            encode_sy016([1.0], cfg)


def test_payload() -> None:
    (r,) = Sy016Parser().feed(b"+0010.00 lbf\n")
    assert r.payload() == {"tension_n": pytest.approx(10 * LBF_N), "raw": "+0010.00 lbf"}

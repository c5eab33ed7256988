"""Fuzzing the SY016 load-cell line parser (Sy016Parser.feed/flush).

Streams of real lines (:func:`datas.drivers.sy016.encode_sy016_lines`, any of the three line
ends) with garbage lines between them, fed in random chunks. Whatever the bytes:

- nothing raises, every byte is counted, and the readings do not depend on the chunking;
- every good line is read back, at its own offset, with its own value;
- every garbage line is one bad line, however long (an overlong run is discarded once).
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from datas.drivers.sy016 import LBF_N, Sy016Config, Sy016Parser, encode_sy016_lines
from tests.fuzz._budget import fuzz_settings

pytestmark = pytest.mark.fuzz

ENDS = (b"\r\n", b"\r", b"\n")
#: Garbage line bytes: no line end, and each line holds a byte no reading can hold.
GARBAGE_BYTES = bytes(b for b in range(256) if b not in b"\r\n")
POISON = [b"\xff", b"\x01", b"\x7f", b"\x80"]


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in zip(points, points[1:], strict=False)]


def parse(chunks: list[bytes], config: Sy016Config | None = None):
    p = Sy016Parser(config)
    out = []
    for c in chunks:
        out += p.feed(c)
    out += p.flush()
    return out, p.stats


def key(r) -> tuple:
    return (r.offset, r.raw, r.value, r.tension_n, r.overload)


@st.composite
def line_streams(draw: st.DrawFn) -> tuple[list[tuple[bytes, float | None]], bytes]:
    """(line with its end, tension or None for garbage) pairs, and the stream."""
    lines: list[tuple[bytes, float | None]] = []
    for _ in range(draw(st.integers(1, 12))):
        if draw(st.integers(0, 2)) == 0:
            body = draw(st.binary(max_size=200)).translate(bytes.maketrans(b"\r\n", b"  ")) + draw(
                st.sampled_from(POISON)
            )
            pos = draw(st.integers(0, len(body) - 1))
            body = body[pos:] + body[:pos]  # the poison anywhere in the line
            lines.append((body + draw(st.sampled_from(ENDS)), None))
        else:
            tension = draw(st.floats(-1500.0, 1500.0, allow_nan=False))
            end = draw(st.sampled_from(ENDS)).decode()
            (line,) = encode_sy016_lines([tension], line_ending=end)
            lines.append((line, tension))
    return lines, b"".join(line for line, _ in lines)


CUTS = st.lists(st.integers(0, 10_000), max_size=12)


@fuzz_settings(300)
@given(stream=line_streams(), cuts=CUTS)
def test_good_lines_among_garbage(stream, cuts):
    lines, data = stream
    whole, stats = parse([data])
    pieces, pieces_stats = parse(chunked(data, cuts))
    assert [key(r) for r in pieces] == [key(r) for r in whole]
    assert stats.bytes == pieces_stats.bytes == len(data)
    good = [(i, t) for i, (_, t) in enumerate(lines) if t is not None]
    assert len(whole) == len(good)
    offsets = [0]
    for line, _ in lines:
        offsets.append(offsets[-1] + len(line))
    for r, (i, t) in zip(whole, good, strict=True):
        assert r.offset == offsets[i]
        assert r.raw.encode() == lines[i][0].rstrip(b"\r\n")
        assert r.tension_n == pytest.approx(round(t / LBF_N, 2) * LBF_N, abs=1e-9)
        assert math.isfinite(r.tension_n)
        assert r.overload == (abs(r.tension_n) > Sy016Config().capacity_n)
    bad = len(lines) - len(good)
    assert stats.bad_lines == pieces_stats.bad_lines == bad
    assert stats.readings == len(good)


@fuzz_settings(200)
@given(data=st.binary(max_size=2000), cuts=CUTS)
def test_random_bytes_never_raise(data, cuts):
    whole, stats = parse([data])
    pieces, pieces_stats = parse(chunked(data, cuts))
    assert [key(r) for r in pieces] == [key(r) for r in whole]
    assert stats.bytes == len(data)
    assert stats.readings == pieces_stats.readings == len(whole)
    for r in whole:
        assert math.isfinite(r.tension_n)
        assert data[r.offset : r.offset + len(r.raw)] == r.raw.encode()


@fuzz_settings(100)
@given(
    data=st.lists(
        st.sampled_from([b"+0036.85 lbf", b"-12", b".5 LBF", b"1e5", b"nan", b"inf", b"+", b" "])
        | st.binary(max_size=20),
        max_size=30,
    ),
    ends=st.lists(st.sampled_from(ENDS), min_size=30, max_size=30),
    cuts=CUTS,
)
def test_near_miss_lines(data, ends, cuts):
    """Lines close to real ones (no number, infinities, exponents) never give a bad value."""
    stream = b"".join(d + e for d, e in zip(data, ends, strict=False))
    whole, stats = parse([stream])
    pieces, _ = parse(chunked(stream, cuts))
    assert [key(r) for r in pieces] == [key(r) for r in whole]
    for r in whole:
        assert math.isfinite(r.tension_n)

"""Fuzzing the NovAtel framing (NovatelParser.feed/flush) with real frames and bad bytes.

Streams are built from real frames made by :mod:`datas.drivers.novatel_encode` (binary and
ASCII BESTPOS/BESTXYZ, command replies), some of them corrupted (a byte changed, bytes
deleted or inserted, the frame cut short), with garbage between them, and fed in random
chunks. Whatever the bytes:

- nothing raises, and every byte is counted;
- the readings and counters do not depend on the chunking;
- every frame left intact is decoded, at its own offset, with its own bytes;
- with garbage that cannot start a frame, ``bad_frames + truncated_frames`` lies between the
  number of damaged binary frames whose sync survived and the number of damaged frames (one
  more when a damaged frame comes after the last intact one: it may leave a lone start
  character that nothing closes).

Two bugs these found, fixed in datas/drivers/novatel.py: ``<OK<OK\r\n`` (a reply that lost
its line end) raised an IndexError out of EDIE's decoder; ``<OK#BESTPOSA...`` and
``#<OK\r\n`` lost the frame after the bad bytes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import pytest
from hypothesis import given
from hypothesis import strategies as st

from datas.drivers.novatel import NovatelParser, NovatelResponse
from datas.drivers.novatel_encode import encode_bestpos, encode_bestxyz
from tests.fuzz._budget import fuzz_settings

pytestmark = pytest.mark.fuzz

_SYNC = (b"\xaa\x44\x12", b"\xaa\x44\x13", b"\xaa\x45\x12")
#: Bytes that can start or end a frame or a prompt (binary sync, ASCII, abbreviated, NMEA,
#: JSON, prompt, ASCII CRC): garbage made without them cannot hide a frame start.
_STARTERS = frozenset(b"\xaa#%<${[*")
SAFE = bytes(b for b in range(256) if b not in _STARTERS)


def _starts(data: bytes) -> int:
    """Frame starts in `data` (a sync, or a start character and a letter), parser aside."""
    return sum(data.count(s) for s in _SYNC) + len(re.findall(rb"[#%<$][A-Z]", data))


def _pool() -> list[tuple[str, bytes]]:
    frames: list[tuple[str, bytes]] = []
    for k in range(6):
        tow = 317_655.0 + 0.1 * k
        lat, lon, h = 45.4290 + 1e-6 * k, -73.9390 - 1e-6 * k, 30.0 + 0.01 * k
        frames.append(
            ("binary", encode_bestpos(1293, tow, lat, lon, h, 0.02, 0.02, 0.04, num_sats=9))
        )
        frames.append(
            (
                "ascii",
                encode_bestpos(1293, tow + 0.05, lat, lon, h, 0.5, 0.5, 0.9, fmt="ascii"),
            )
        )
        frames.append(
            ("binary", encode_bestxyz(1293, tow + 0.07, lat, lon, h, 0.03, 0.03, 0.05, num_sats=7))
        )
    frames.append(("reply", b"<OK\r\n"))
    frames.append(("reply", b"<ERROR:Invalid Message. Field = BESTGPSB\r\n"))
    for kind, f in frames:  # each frame holds exactly one start, its own
        assert _starts(f) == 1, (kind, f)
    return frames


POOL = _pool()


@dataclass(frozen=True)
class Piece:
    data: bytes
    frame: int | None  # index in POOL, None for garbage
    damaged: bool = False


def _garbage(safe: bool) -> st.SearchStrategy[bytes]:
    if safe:
        return st.binary(max_size=40).map(lambda b: bytes(SAFE[x % len(SAFE)] for x in b))
    return st.one_of(
        st.binary(max_size=60),
        # garbage that looks like the start of a frame
        st.sampled_from([b"\xaa\x44\x12", b"\xaa\x44\x12\x1c\x2a\x00", b"#BESTPOSA,", b"<OK"]),
    )


@st.composite
def _damage(draw: st.DrawFn, frame: bytes, safe: bool) -> bytes:
    byte = st.integers(0, len(SAFE) - 1).map(lambda i: SAFE[i]) if safe else st.integers(0, 255)
    kind = draw(st.sampled_from(["change", "delete", "insert", "cut"]))
    i = draw(st.integers(0, len(frame) - 1))
    if kind == "change":
        b = draw(byte.filter(lambda b: b != frame[i]))
        return frame[:i] + bytes([b]) + frame[i + 1 :]
    if kind == "delete":
        n = draw(st.integers(1, 4))
        return frame[:i] + frame[i + n :]
    if kind == "insert":  # inside the frame, not after its last byte
        extra = bytes(draw(st.lists(byte, min_size=1, max_size=8)))
        j = 1 + i % (len(frame) - 1)
        return frame[:j] + extra + frame[j:]
    return frame[: max(1, i)]


@st.composite
def streams(draw: st.DrawFn, safe: bool) -> list[Piece]:
    pieces: list[Piece] = []
    for _ in range(draw(st.integers(1, 8))):
        if draw(st.booleans()):
            junk = draw(_garbage(safe))
            if junk:
                pieces.append(Piece(junk, None))
        k = draw(st.integers(0, len(POOL) - 1))
        frame = POOL[k][1]
        if draw(st.integers(0, 3)) == 0:
            bad = draw(_damage(frame, safe))
            pieces.append(Piece(bad, k, damaged=bad != frame))
        else:
            pieces.append(Piece(frame, k))
    if draw(st.booleans()) and (junk := draw(_garbage(safe))):
        pieces.append(Piece(junk, None))
    return pieces


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in zip(points, points[1:], strict=False)]


def parse(chunks: list[bytes]):
    p = NovatelParser()
    out = []
    for c in chunks:
        out += p.feed(c)
    out += p.flush()
    return out, p.stats


def key(r) -> tuple:
    return (type(r).__name__, r.offset, r.raw, getattr(r, "message", getattr(r, "text", None)))


def check_stream(pieces: list[Piece], cuts: list[int], safe: bool) -> None:
    data = b"".join(p.data for p in pieces)
    whole, stats = parse([data])
    pieces_out, pieces_stats = parse(chunked(data, cuts))
    assert [key(r) for r in pieces_out] == [key(r) for r in whole]
    assert pieces_stats == stats
    assert stats.bytes == len(data)
    got = {(r.offset, r.raw) for r in whole}
    at = 0
    intact = damaged = damaged_binary = 0
    for i, p in enumerate(pieces):
        if p.frame is not None and not p.damaged:
            intact += 1
            assert (at, p.data) in got, f"intact frame {i} at {at} not decoded"
        elif p.damaged:
            damaged += 1
            kind = POOL[p.frame][0]
            damaged_binary += kind == "binary" and p.data[:3] == POOL[p.frame][1][:3]
        at += len(p.data)
    for r in whole:  # every reading's bytes are where it says
        assert data[r.offset : r.offset + len(r.raw)] == r.raw
    if safe:
        frames = [r for r in whole if not isinstance(r, NovatelResponse) or r.kind != "prompt"]
        assert intact <= len(frames) <= intact + damaged
        lost = stats.bad_frames + stats.truncated_frames
        # a damaged frame after the last intact one may leave a lone start character ('#' of
        # a float in a binary body) with nothing after it to close it: one more frame cut
        # by the end of the stream
        frames_at = [i for i, p in enumerate(pieces) if p.frame is not None and not p.damaged]
        damaged_at = [i for i, p in enumerate(pieces) if p.damaged]
        tail = 1 if damaged_at and damaged_at[-1] > max(frames_at, default=-1) else 0
        assert damaged_binary <= lost <= damaged + tail, (damaged_binary, lost, damaged, stats)
        if damaged == 0:
            assert stats.bad_frames == stats.truncated_frames == stats.undecoded == 0


CUTS = st.lists(st.integers(0, 10_000), max_size=12)


@fuzz_settings(400)
@given(pieces=streams(safe=True), cuts=CUTS)
def test_frames_among_safe_garbage(pieces, cuts):
    check_stream(pieces, cuts, safe=True)


@fuzz_settings(400)
@given(pieces=streams(safe=False), cuts=CUTS)
def test_frames_among_any_garbage(pieces, cuts):
    check_stream(pieces, cuts, safe=False)


@fuzz_settings(300)
@given(data=st.binary(max_size=4096), cuts=CUTS)
def test_random_bytes_never_raise(data, cuts):
    out, stats = parse(chunked(data, cuts))
    whole, whole_stats = parse([data])
    assert [key(r) for r in out] == [key(r) for r in whole] and stats == whole_stats
    assert stats.bytes == len(data)
    assert stats.unknown_bytes <= len(data)


def test_the_pool_decodes_back_to_itself():
    """The fuzzers' premise: every frame of the pool alone is one reading of its bytes."""
    for kind, frame in POOL:
        out, stats = parse([frame])
        assert [(r.offset, r.raw) for r in out] == [(0, frame)], kind
        assert stats.bad_frames == stats.truncated_frames == 0


@pytest.mark.parametrize(
    "junk, after",
    [
        (b"<OK<OK\r\n", "ascii"),  # raised IndexError out of EDIE's decoder
        (b"<OK", "ascii"),  # the ASCII log was swallowed into the reply
        (b"<ERROR:Invalid Message", "ascii"),
        (b"#<OK\r\n", "binary"),  # the reply after a stray '#' was lost
        (b"$GP<OK\r\n", "binary"),
    ],
)
def test_replies_that_lost_their_line_end(junk, after):
    """Regressions found by the fuzzers: the frames after such bytes are all decoded."""
    frame = next(f for kind, f in POOL if kind == after)
    out, stats = parse([junk + frame + junk + frame])
    at = {r.offset: r.raw for r in out}
    assert at.get(len(junk)) == frame and at.get(2 * len(junk) + len(frame)) == frame
    if b"<OK\r\n" in junk:  # the reply whose line end survived is a reading too
        assert sum(r.text == "OK" for r in out if isinstance(r, NovatelResponse)) == 2
    chunks = [bytes([b]) for b in junk + frame + junk + frame]
    assert [key(r) for r in parse(chunks)[0]] == [key(r) for r in out]

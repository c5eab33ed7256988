"""Fuzzing the flight-file reader (read_flight, check_flight, recover_flight).

A real small flight is written with FlightWriter (small chunks, so that it has many), then
cut, flipped or spliced with garbage. Whatever the bytes, each of the three either returns
or raises a :class:`datas.errors.DatasError` with a one-line message naming the file, never
anything else; and what it returns keeps every chunk the damage did not reach:

- cut: every chunk that ends before the cut, ``truncated`` set when the cut is before the
  end of the data;
- bytes changed or garbage spliced in: every chunk before the first damaged byte, and (a
  chunk's CRC guards its messages) nothing that was not written;
- damage inside one chunk's compressed bytes: every other chunk, and a problem naming it.
"""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from datas.errors import DatasError
from datas.flight import (
    PAPER_AEROSTAT,
    FlightInfo,
    FlightWriter,
    Site,
    TimeInfo,
    check_flight,
    read_flight,
    recover_flight,
)
from datas.flight.reader import _ReadState, iter_raw_messages
from tests.fuzz._budget import fuzz_settings

pytestmark = pytest.mark.fuzz

T0 = 1_415_000_000 * 10**9
_OP_CHUNK, _OP_METADATA, _OP_DATA_END = 0x06, 0x0C, 0x0F


@dataclass(frozen=True)
class Layout:
    data: bytes
    #: (start, end, start of the compressed bytes, messages as (channel id, log time)) of
    #: each chunk record
    chunks: tuple[tuple[int, int, int, frozenset[tuple[int, int]]], ...]
    #: (end, name) of each metadata record of the data section
    metadata: tuple[tuple[int, str], ...]
    data_end: int  # offset of the DataEnd record


def _write() -> bytes:
    buf = io.BytesIO()
    site = Site(45.43, -73.94, 30.0, winch_east_m=4.0, winch_north_m=-3.0, winch_up_m=-1.0)
    with FlightWriter(
        buf,
        flight=FlightInfo("fuzz", "2004-11-04", "simulated"),
        site=site,
        aerostat=PAPER_AEROSTAT,
        time_info=TimeInfo(13, "exact"),
        chunk_size=1500,
    ) as w:
        n = 200
        t = T0 + np.arange(n, dtype=np.int64) * 100_000_000
        w.write("/events", "datas.Event", {"kind": "tether_length", "value": 15.0, "text": ""},
                gpst_ns=T0)  # fmt: skip
        w.write_columns(
            "/dgps/rover_enu",
            "datas.Baseline",
            t,
            {
                "east_m": -6.0 + 0.01 * np.arange(n),
                "north_m": np.full(n, 0.5),
                "up_m": np.full(n, 16.0),
                "sigma_east_m": np.full(n, 0.02),
                "sigma_north_m": np.full(n, 0.02),
                "sigma_up_m": np.full(n, 0.02),
            },
            constants={"quality": "simulated"},
        )
        w.write_columns(
            "/wind/10m/speed", "datas.WindSpeed", t[::2], {"speed_mps": np.full(n // 2, 4.5)},
            constants={"height_m": 10.0},
        )  # fmt: skip
        w.write_columns(
            "/loadcell/tension", "datas.Tension", t[::2], {"tension_n": np.full(n // 2, 160.0)},
            constants={"raw": "+0036.00 lbf"},
        )  # fmt: skip
    return buf.getvalue()


def _records(data: bytes, pos: int, end: int):
    """The records of data[pos:end] as (opcode, start, end) by their length fields."""
    while pos + 9 <= end:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        yield op, pos, pos + 9 + length
        pos += 9 + length


@cache
def layout() -> Layout:
    data = _write()
    chunks, metadata = [], []
    data_end = -1
    for op, start, end in _records(data, 8, len(data)):
        if op == _OP_CHUNK:
            rec = next(
                r
                for r in StreamReader(
                    io.BytesIO(data[:8] + data[start:end]), emit_chunks=True
                ).records
                if isinstance(r, Chunk)
            )
            # the record's fixed fields (times, sizes, CRC, compression, data length) come
            # before its compressed bytes
            msgs = frozenset(
                (r.channel_id, r.log_time) for r in breakup_chunk(rec) if isinstance(r, Message)
            )
            chunks.append((start, end, end - len(rec.data), msgs))
        elif op == _OP_METADATA:
            (n,) = struct.unpack_from("<I", data, start + 9)
            metadata.append((end, data[start + 13 : start + 13 + n].decode()))
        elif op == _OP_DATA_END:
            data_end = start
            break
    assert len(chunks) >= 8 and data_end > 0 and len(metadata) == 4
    return Layout(data, tuple(chunks), tuple(metadata), data_end)


@cache
def original_messages(tmp: str) -> tuple[frozenset, dict[tuple[int, int], tuple[str, int]]]:
    """Every (topic, log_time, data) of the flight, and channel ids -> topic."""
    p = Path(tmp) / "original.mcap"
    p.write_bytes(layout().data)
    st_ = _ReadState()
    msgs = frozenset((m.topic, m.log_time, m.data) for m in iter_raw_messages(p, None, st_))
    topic_of = {cid: ch.topic for cid, ch in st_.channels.items()}
    return msgs, topic_of


def chunk_messages(tmp: str, i: int) -> set[tuple[str, int]]:
    _, topic_of = original_messages(tmp)
    return {(topic_of[c], t) for c, t in layout().chunks[i][3]}


def outcome(path: Path):
    """read_flight, check_flight and recover_flight of a damaged file, or the DatasError."""
    results = {}
    for name, fn in (
        ("read", lambda: read_flight(path)),
        ("check", lambda: check_flight(path)),
        ("recover", lambda: recover_flight(path, path.with_suffix(".recovered.mcap"))),
    ):
        try:
            results[name] = fn()
        except DatasError as e:
            msg = str(e)
            assert "\n" not in msg and str(path) in msg, msg
            results[name] = e
    return results


def kept(flight) -> set[tuple[str, int]]:
    out = set()
    for topic, df in flight.topics.items():
        out |= {(topic, int(t)) for t in df.index.asi8}
    return out


def consistent(path: Path, res: dict, tmp: str) -> set[tuple[str, int]]:
    """What was read, after checking that the three functions agree and invent nothing."""
    f = res["read"]
    if isinstance(f, DatasError):
        assert all(isinstance(r, DatasError) for r in res.values()), res
        return set()
    msgs, _ = original_messages(tmp)
    st_ = _ReadState()
    raw = {(m.topic, m.log_time, m.data) for m in iter_raw_messages(path, None, st_)}
    assert raw <= msgs  # nothing that was not written
    got = kept(f)
    assert got == {(t, lt) for t, lt, _ in raw}
    assert f.truncated == st_.truncated
    rep, rec = res["check"], res["recover"]
    assert not isinstance(rep, DatasError) and rep.truncated == f.truncated
    assert sum(t.count for t in rep.topics) == len(raw)
    if f.truncated:
        assert not rep.ok
    if isinstance(rec, DatasError):
        assert not raw  # recover refuses only a file it can save nothing from
    else:
        assert rec.messages == len(raw)
        again = read_flight(path.with_suffix(".recovered.mcap"))
        assert not again.truncated and kept(again) == got
        for topic, df in f.topics.items():  # the payloads come back as they were read
            if len(df):
                pd_equal(again.topics[topic], df)
    return got


def pd_equal(a, b) -> None:
    import pandas.testing as pdt

    pdt.assert_frame_equal(a, b, check_dtype=False)


def before(offset: int, tmp: str) -> set[tuple[str, int]]:
    """The messages of every chunk that ends at or before `offset`."""
    out: set[tuple[str, int]] = set()
    for i, (_, end, _, _) in enumerate(layout().chunks):
        if end <= offset:
            out |= chunk_messages(tmp, i)
    return out


@pytest.fixture(scope="module")
def tmp(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("fuzz-flight"))


_counter = iter(range(10**9))


def damaged_file(tmp: str, data: bytes) -> Path:
    p = Path(tmp) / f"damaged-{next(_counter)}.mcap"
    p.write_bytes(data)
    return p


@fuzz_settings(100)
@given(cut=st.integers(0, 100_000))
def test_cut_anywhere(tmp, cut):
    data = layout().data
    cut %= len(data) + 1
    path = damaged_file(tmp, data[:cut])
    res = outcome(path)
    got = consistent(path, res, tmp)
    if cut >= 8:  # the magic is whole: the file is an MCAP file cut short
        f = res["read"]
        assert not isinstance(f, DatasError), f
        assert before(cut, tmp) <= got
        if cut < layout().data_end:
            assert f.truncated
        for end, name in layout().metadata:  # metadata come first: they survive a late cut
            assert (name in f.metadata) == (end <= cut) or end > cut
    elif cut > 0:
        assert isinstance(res["read"], DatasError)
    path.unlink()


@fuzz_settings(100)
@given(
    flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 255)), min_size=1, max_size=6)
)
def test_bytes_changed_anywhere(tmp, flips):
    data = bytearray(layout().data)
    first = len(data)
    for at, x in flips:
        at %= len(data)
        data[at] ^= x
        first = min(first, at)
    path = damaged_file(tmp, bytes(data))
    res = outcome(path)
    got = consistent(path, res, tmp)
    if first >= 8:
        assert not isinstance(res["read"], DatasError)
        assert before(first, tmp) <= got
    path.unlink()


@fuzz_settings(100)
@given(
    at=st.integers(0, 10**6),
    garbage=st.binary(min_size=1, max_size=300),
    replace=st.integers(0, 50),
)
def test_garbage_spliced_in(tmp, at, garbage, replace):
    data = layout().data
    at %= len(data)
    spliced = data[:at] + garbage + data[at + replace :]
    path = damaged_file(tmp, spliced)
    res = outcome(path)
    got = consistent(path, res, tmp)
    if at >= 8:
        assert not isinstance(res["read"], DatasError)
        assert before(at, tmp) <= got
    path.unlink()


@fuzz_settings(60)
@given(
    victim=st.integers(0, 10**6),
    where=st.floats(0.0, 1.0, exclude_max=True),
    flips=st.lists(st.integers(1, 255), min_size=1, max_size=4),
)
def test_one_corrupt_chunk_loses_only_itself(tmp, victim, where, flips):
    chunks = layout().chunks
    i = victim % len(chunks)
    _, end, content, _ = chunks[i]
    data = bytearray(layout().data)
    at = content + int(where * (end - content - len(flips)))
    for k, x in enumerate(flips):
        data[at + k] ^= x
    path = damaged_file(tmp, bytes(data))
    res = outcome(path)
    got = consistent(path, res, tmp)
    f = res["read"]
    everything = before(len(data), tmp)
    assert got == everything - chunk_messages(tmp, i)
    assert any(f"chunk {i + 1} is corrupt" in p for p in f.problems), f.problems
    assert not f.truncated  # a skipped chunk is reported, the file is not cut
    rep = res["check"]
    assert any("corrupt" in p for p in rep.problems)
    path.unlink()


def test_the_layout_is_what_the_fuzzers_assume(tmp):
    """Premises: many chunks, each message in one of them, the whole file reads cleanly."""
    lay = layout()
    msgs, _ = original_messages(tmp)
    per_chunk = [chunk_messages(tmp, i) for i in range(len(lay.chunks))]
    assert sum(len(c) for c in per_chunk) == len(msgs) == 401
    assert set().union(*per_chunk) == {(t, lt) for t, lt, _ in msgs}
    path = damaged_file(tmp, lay.data)
    f = read_flight(path)
    assert not f.truncated and not f.problems and kept(f) == before(len(lay.data), tmp)
    assert json.loads(next(iter(msgs))[2])  # payloads are JSON

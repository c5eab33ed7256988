"""Read flight files (flight-format.md) into one pandas DataFrame per topic.

The reader walks the file's records in order, so that a file cut off mid-chunk (a
crash, a power cut) still gives every complete chunk before the cut, and says that it
was truncated. Each topic becomes a DataFrame indexed by GPST (a ``DatetimeIndex``
named ``gpst`` holding the MCAP log time, i.e. GPST on the POSIX scale) with one
column per payload field and ``publish_time_ns`` (the host's arrival time).
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from datas.errors import FlightFormatError
from datas.flight.metadata import AerostatInfo, FlightInfo, Site, TimeInfo
from datas.gpstime import GPS_EPOCH_POSIX_NS

__all__ = ["Flight", "RawMessage", "read_flight", "iter_raw_messages", "gpst_seconds"]

_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class RawMessage:
    """One message as stored: topic, schema name, times (ns) and the JSON bytes."""

    topic: str
    schema: str
    encoding: str
    log_time: int
    publish_time: int
    data: bytes

    @property
    def gpst_ns(self) -> int:
        return self.log_time - GPS_EPOCH_POSIX_NS


@dataclass
class _ReadState:
    truncated: bool = False
    problems: list[str] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    summary_seen: bool = False
    #: schemas and channels repeated in the summary section (when it is intact): they stand
    #: in for definitions lost with a corrupt chunk
    summary_schemas: dict[int, Schema] = field(default_factory=dict)
    summary_channels: dict[int, Channel] = field(default_factory=dict)


def _open_checked(path: Path) -> bytes:
    if not path.exists():
        raise FlightFormatError(f"{path}: no such file")
    if path.is_dir():
        raise FlightFormatError(f"{path}: is a folder, not a flight file")
    try:
        with open(path, "rb") as f:
            head = f.read(len(_MAGIC))
    except OSError as e:
        raise FlightFormatError(f"{path}: cannot read: {e.strerror}") from None
    if not head:
        raise FlightFormatError(f"{path}: empty file (expected an MCAP flight file)")
    if head != _MAGIC[: len(head)] or len(head) < len(_MAGIC):
        raise FlightFormatError(f"{path}: not an MCAP file (no MCAP magic at its start)")
    return head


def iter_raw_messages(
    path: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
    state: _ReadState | None = None,
) -> Iterator[RawMessage]:
    """Yield the messages of a flight file in file order, with no decoding.

    A record cut off by the end of the file ends the walk and sets
    ``state.truncated``; a chunk whose compressed data is corrupt is skipped and noted
    in ``state.problems``; both keep everything read before them.
    """
    p = Path(path)
    _open_checked(p)
    st = state if state is not None else _ReadState()
    wanted = None if topics is None else set(topics)
    size = p.stat().st_size
    with open(p, "rb") as f:
        st.summary_schemas, st.summary_channels = _summary_definitions(f, size)
        f.seek(0)
        reader = StreamReader(f, emit_chunks=True, record_size_limit=size)
        records = reader.records
        offset_chunk = 0
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as e:  # McapError, EOFError, struct.error, OverflowError...
                st.truncated = True
                at = f.tell()
                if at >= size:
                    st.problems.append(f"file ends inside a record ({type(e).__name__})")
                else:
                    st.problems.append(
                        f"a damaged record near byte {at} ({type(e).__name__}): "
                        "nothing after it is read"
                    )
                break
            if isinstance(record, Chunk):
                offset_chunk += 1
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as e:  # zstd, CRC or framing errors inside one chunk
                    st.problems.append(f"chunk {offset_chunk} is corrupt and was skipped ({e})")
                    continue
                for rec in inner:
                    yield from _handle(rec, st, wanted)
            else:
                if isinstance(record, DataEnd | Footer):
                    st.summary_seen = True
                yield from _handle(record, st, wanted)
    if not st.summary_seen and not st.truncated:
        st.truncated = True
        st.problems.append("file has no summary (not closed cleanly)")


_FOOTER = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


def _summary_definitions(f: Any, size: int) -> tuple[dict[int, Schema], dict[int, Channel]]:
    """The schemas and channels of the summary section, when the footer and its CRC are whole.

    A writer defines each channel in the chunk where it is first used, so a corrupt chunk
    would take the definition of its channels with it; the summary repeats them.
    """
    try:
        if size < 2 * len(_MAGIC) + _FOOTER:
            return {}, {}
        f.seek(size - len(_MAGIC) - _FOOTER)
        tail = f.read(_FOOTER + len(_MAGIC))
        if tail[-len(_MAGIC) :] != _MAGIC or tail[0] != 0x02:
            return {}, {}
        start, _, crc = struct.unpack_from("<QQI", tail, 9)
        end = size - len(_MAGIC) - _FOOTER
        if not len(_MAGIC) <= start < end or crc == 0:
            return {}, {}
        f.seek(start)
        body = f.read(end - start)
        if zlib.crc32(body + tail[: _FOOTER - 4]) != crc:
            return {}, {}
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        records = StreamReader(io.BytesIO(body), skip_magic=True).records
        while True:
            try:
                record = next(records)
            except (StopIteration, McapError, EOFError):  # the body ends without a footer
                break
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
        return schemas, channels
    except Exception:  # a summary that does not parse is simply not used
        return {}, {}


def _handle(record: Any, st: _ReadState, wanted: set[str] | None) -> Iterator[RawMessage]:
    if isinstance(record, Schema):
        st.schemas[record.id] = record
    elif isinstance(record, Channel):
        st.channels[record.id] = record
    elif isinstance(record, Metadata):
        st.metadata[record.name] = dict(record.metadata)
    elif isinstance(record, Message):
        ch = st.channels.get(record.channel_id) or st.summary_channels.get(record.channel_id)
        if ch is None:
            st.problems.append(f"message on unknown channel {record.channel_id}")
            return
        if wanted is not None and ch.topic not in wanted:
            return
        schema = st.schemas.get(ch.schema_id) or st.summary_schemas.get(ch.schema_id)
        yield RawMessage(
            topic=ch.topic,
            schema=schema.name if schema is not None else "",
            encoding=ch.message_encoding,
            log_time=record.log_time,
            publish_time=record.publish_time,
            data=record.data,
        )


@dataclass
class Flight:
    """A flight file read into memory.

    Attributes
    ----------
    path : Path
    topics : dict of str to DataFrame
        One DataFrame per topic, indexed by GPST (``gpst``), sorted by time.
    schemas : dict of str to str
        Schema name of each topic.
    metadata : dict of str to dict
        Every metadata record, as strings (the last record of each name).
    truncated : bool
        The file was cut off (or not closed); everything before the cut is here.
    problems : list of str
        What the reader had to skip or could not decode.
    """

    path: Path
    topics: dict[str, pd.DataFrame]
    schemas: dict[str, str]
    metadata: dict[str, dict[str, str]]
    truncated: bool = False
    problems: list[str] = field(default_factory=list)

    # -- typed metadata ---------------------------------------------------------------

    @property
    def flight_info(self) -> FlightInfo | None:
        rec = self.metadata.get(FlightInfo.RECORD)
        return None if rec is None else FlightInfo.from_record(rec, str(self.path))

    @property
    def site(self) -> Site | None:
        rec = self.metadata.get(Site.RECORD)
        return None if rec is None else Site.from_record(rec, str(self.path))

    @property
    def aerostat(self) -> AerostatInfo | None:
        rec = self.metadata.get(AerostatInfo.RECORD)
        return None if rec is None else AerostatInfo.from_record(rec, str(self.path))

    @property
    def time_info(self) -> TimeInfo | None:
        rec = self.metadata.get(TimeInfo.RECORD)
        return None if rec is None else TimeInfo.from_record(rec, str(self.path))

    # -- access -----------------------------------------------------------------------

    def __contains__(self, topic: str) -> bool:
        return topic in self.topics and len(self.topics[topic]) > 0

    def __getitem__(self, topic: str) -> pd.DataFrame:
        return self.require(topic)

    def require(self, *topics: str, purpose: str = "") -> pd.DataFrame:
        """The first of ``topics`` present, or a one-line error naming them all."""
        for t in topics:
            if t in self:
                return self.topics[t]
        why = f" (needed for {purpose})" if purpose else ""
        names = " or ".join(topics)
        raise FlightFormatError(f"{self.path}: no {names} topic{why}")

    def require_metadata(self, name: str, purpose: str = "") -> dict[str, str]:
        """A metadata record, or a one-line error naming it."""
        if name not in self.metadata:
            why = f" (needed for {purpose})" if purpose else ""
            raise FlightFormatError(f"{self.path}: no metadata record {name}{why}")
        return self.metadata[name]

    def wind_heights(self) -> list[float]:
        """Heights (m) of the ``/wind/<h>m/speed`` topics present, ascending."""
        out = []
        for t in self.topics:
            if t.startswith("/wind/") and t.endswith("m/speed"):
                out.append(float(t.split("/")[2][:-1]))
        return sorted(out)

    @property
    def span_ns(self) -> tuple[int, int] | None:
        """First and last GPST (ns) over all topics, or None for an empty flight."""
        lo, hi = None, None
        for df in self.topics.values():
            if len(df):
                a = int(df.index.asi8[0]) - GPS_EPOCH_POSIX_NS
                b = int(df.index.asi8[-1]) - GPS_EPOCH_POSIX_NS
                lo = a if lo is None else min(lo, a)
                hi = b if hi is None else max(hi, b)
        return None if lo is None else (lo, hi)


def gpst_seconds(df: pd.DataFrame) -> np.ndarray:
    """Seconds of GPST since the GPS epoch for each row of a topic's DataFrame."""
    return (df.index.asi8 - GPS_EPOCH_POSIX_NS) / 1e9


def _frame(rows: list[dict[str, Any]], log: list[int], pub: list[int]) -> pd.DataFrame:
    df = pd.DataFrame.from_records(rows) if rows else pd.DataFrame()
    return finish_frame(df, log, pub)


def finish_frame(
    df: pd.DataFrame, log: list[int] | np.ndarray, pub: list[int] | np.ndarray
) -> pd.DataFrame:
    """A topic's DataFrame as :func:`read_flight` gives it, from its decoded payload fields
    (one row per message, in file order), log times and publish times."""
    df["publish_time_ns"] = np.asarray(pub, dtype=np.int64)
    idx = pd.DatetimeIndex(np.asarray(log, dtype="datetime64[ns]"), name="gpst")
    df.index = idx
    for col in df.columns:
        if df[col].dtype == object:
            # JSON null stands for NaN in numeric fields: make such columns float.
            vals = df[col]
            nonnull = vals.dropna()
            if len(nonnull) and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in nonnull
            ):
                df[col] = pd.to_numeric(vals, errors="coerce")
    if not df.index.is_monotonic_increasing:
        df = df.sort_index(kind="stable")
    return df


def read_flight(
    path: str | os.PathLike[str],
    topics: Iterable[str] | None = None,
) -> Flight:
    """Read a flight file.

    Parameters
    ----------
    path : path-like
        The MCAP flight file.
    topics : iterable of str, optional
        Only these topics (all when None).

    Returns
    -------
    Flight

    Raises
    ------
    FlightFormatError
        The file is missing, empty or not MCAP. A truncated file does not raise: the
        result has ``truncated=True`` and everything before the cut.
    """
    p = Path(path)
    st = _ReadState()
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    logs: dict[str, list[int]] = defaultdict(list)
    pubs: dict[str, list[int]] = defaultdict(list)
    schemas: dict[str, str] = {}
    bad_json: dict[str, int] = defaultdict(int)
    for m in iter_raw_messages(p, topics, st):
        schemas.setdefault(m.topic, m.schema)
        if m.encoding != "json":
            bad_json[m.topic] += 1
            continue
        try:
            payload = json.loads(m.data)
        except (ValueError, UnicodeDecodeError):
            bad_json[m.topic] += 1
            continue
        if not isinstance(payload, dict):
            bad_json[m.topic] += 1
            continue
        rows[m.topic].append(payload)
        logs[m.topic].append(m.log_time)
        pubs[m.topic].append(m.publish_time)
    for topic, n in bad_json.items():
        st.problems.append(f"{topic}: {n} message(s) are not JSON objects and were skipped")
    # Topics with a channel but no message still appear, empty.
    for ch in (st.summary_channels | st.channels).values():
        if topics is None or ch.topic in set(topics):
            sch = st.schemas.get(ch.schema_id) or st.summary_schemas.get(ch.schema_id)
            schemas.setdefault(ch.topic, sch.name if sch else "")
    frames = {t: _frame(rows.get(t, []), logs.get(t, []), pubs.get(t, [])) for t in schemas}
    return Flight(
        path=p,
        topics=frames,
        schemas=schemas,
        metadata=st.metadata,
        truncated=st.truncated,
        problems=st.problems,
    )

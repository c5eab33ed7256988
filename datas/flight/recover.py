"""`datas recover`: rebuild a cut-off flight file from its complete chunks."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType, Writer

from datas.errors import FlightFormatError
from datas.flight.reader import _open_checked, _ReadState, iter_raw_messages
from datas.flight.schemas import SCHEMA_NAMES, schema_bytes
from datas.flight.writer import PROFILE

__all__ = ["RecoverResult", "recover_flight"]


def _schema_data(name: str, st: _ReadState) -> bytes:
    """The schema bytes the broken file holds for `name`, else the contract's, else none."""
    for schema in (*st.schemas.values(), *st.summary_schemas.values()):
        if schema.name == name and schema.data:
            return schema.data
    return schema_bytes(name) if name in SCHEMA_NAMES else b"{}"


@dataclass(frozen=True)
class RecoverResult:
    """What :func:`recover_flight` kept."""

    messages: int
    topics: int
    metadata: int
    truncated: bool
    problems: tuple[str, ...]
    first_gpst_s: float | None
    last_gpst_s: float | None


def recover_flight(broken: str | os.PathLike[str], fixed: str | os.PathLike[str]) -> RecoverResult:
    """Copy every message and metadata record that can be read from ``broken`` to ``fixed``.

    The copy is a complete MCAP file with a summary and indexes. Messages keep their
    log and publish times, channels and schemas.

    Raises
    ------
    FlightFormatError
        ``broken`` is missing, empty or not MCAP, or so damaged that not one message can
        be read from it (nothing is written then); ``fixed`` is ``broken`` or cannot be
        created.
    """
    src, dst = Path(broken), Path(fixed)
    if src.resolve() == dst.resolve():
        raise FlightFormatError(f"{dst}: the recovered file must not overwrite the broken one")
    _open_checked(src)  # missing, empty or not MCAP: say so before creating anything
    st = _ReadState()
    try:
        out = open(dst, "wb")  # noqa: SIM115
    except OSError as e:
        raise FlightFormatError(f"{dst}: cannot create: {e.strerror}") from None
    n = 0
    first = last = None
    channel_ids: dict[str, int] = {}
    try:
        with out:
            w = Writer(out, compression=CompressionType.ZSTD)
            w.start(profile=PROFILE, library="datas recover")
            schema_ids: dict[str, int] = {}
            for m in iter_raw_messages(src, None, st):
                if m.topic not in channel_ids:
                    if m.schema not in schema_ids:
                        schema_ids[m.schema] = w.register_schema(
                            m.schema, "jsonschema", _schema_data(m.schema, st)
                        )
                    channel_ids[m.topic] = w.register_channel(
                        m.topic, m.encoding, schema_ids[m.schema]
                    )
                w.add_message(channel_ids[m.topic], m.log_time, m.data, m.publish_time)
                n += 1
                g = m.gpst_ns / 1e9
                first = g if first is None else min(first, g)
                last = g if last is None else max(last, g)
            for name, record in st.metadata.items():
                w.add_metadata(name, record)
            w.finish()
        if n == 0 and (st.truncated or st.problems):
            raise FlightFormatError(
                f"{src}: no message could be recovered ({'; '.join(st.problems)}); "
                f"{dst} was not written"
            )
    except BaseException:
        dst.unlink(missing_ok=True)  # no half-written copy is left behind
        raise
    return RecoverResult(
        messages=n,
        topics=len(channel_ids),
        metadata=len(st.metadata),
        truncated=st.truncated,
        problems=tuple(st.problems),
        first_gpst_s=first,
        last_gpst_s=last,
    )

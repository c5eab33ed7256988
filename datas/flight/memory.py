"""A flight assembled in memory, as it would be read back from its file.

:class:`FlightBuilder` takes the calls of a :class:`~datas.flight.FlightWriter` (metadata,
``write``, ``write_columns``) and gives the :class:`~datas.flight.Flight` that
:func:`~datas.flight.read_flight` would return for the file those calls write: the same
topics in the same order, the same columns, dtypes and values (JSON's null for NaN and
infinity included), without encoding and decoding every message. The diagnosis's ensemble
members take this path, so that each member is analysed exactly as its flight file would be,
without the file's 15 % of a member's time; ``tests/flight/test_memory.py`` holds the two
paths to equality.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from datas.flight.metadata import AerostatInfo, FlightInfo, Site, TimeInfo
from datas.flight.reader import Flight, finish_frame
from datas.flight.writer import (
    _json_default,
    _nan_to_none,
    check_columns,
    check_metadata,
    check_schema,
    encode_message,
)
from datas.gpstime import GPS_EPOCH_POSIX_NS, NS_PER_S, NS_PER_WEEK

__all__ = ["FlightBuilder"]


class FlightBuilder:
    """The flight a :class:`~datas.flight.FlightWriter` would write, built in memory.

    Parameters
    ----------
    name : str or Path
        What the flight's ``path`` says (error messages name it).
    flight, site, aerostat, time_info : metadata records
        As for the writer.
    **_writer_options
        The writer's file options (``chunk_size``...), accepted and ignored.

    Examples
    --------
    >>> from datas.flight.memory import FlightBuilder
    >>> with FlightBuilder("member") as b:
    ...     b.write_columns("/loadcell/tension", "datas.Tension", [10**18, 10**18 + 2 * 10**8],
    ...                     {"tension_n": [160.0, float("nan")], "raw": ["+36.0 lbf", ""]})
    >>> b.flight().topics["/loadcell/tension"]["tension_n"].isna().tolist()
    [False, True]
    """

    def __init__(
        self,
        name: str | Path = "<memory>",
        *,
        flight: FlightInfo | None = None,
        site: Site | None = None,
        aerostat: AerostatInfo | None = None,
        time_info: TimeInfo | None = None,
        **_writer_options: Any,
    ) -> None:
        self.path = Path(name)
        self._metadata: dict[str, dict[str, str]] = {}
        self._schemas: dict[str, str] = {}  # topic -> schema, in the order first written
        self._blocks: dict[str, list[tuple[pd.DataFrame, np.ndarray, np.ndarray]]] = {}
        self.messages_written = 0
        for record in (flight, site, aerostat, time_info):
            if record is not None:
                self.add_metadata(record.RECORD, record.to_record())

    def __enter__(self) -> FlightBuilder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Nothing to close (the writer's interface)."""

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A metadata record (values must be strings); the last of a name wins, as read."""
        check_metadata(name, data)
        self._metadata[name] = dict(data)

    def set_time_info(self, time_info: TimeInfo) -> None:
        self.add_metadata(time_info.RECORD, time_info.to_record())

    def write(
        self,
        topic: str,
        schema: str,
        payload: Mapping[str, Any],
        *,
        gpst_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """One message, through the file's own JSON encoding (exactly as read back)."""
        self._channel(topic, schema)
        fields = json.loads(encode_message(topic, schema, payload, gpst_ns))
        log = np.array([int(gpst_ns) + GPS_EPOCH_POSIX_NS], dtype=np.int64)
        pub = log if publish_time_ns is None else np.array([publish_time_ns], dtype=np.int64)
        self._blocks[topic].append((pd.DataFrame.from_records([fields]), log, pub))
        self.messages_written += 1

    def write_columns(
        self,
        topic: str,
        schema: str,
        gpst_ns: Iterable[int] | np.ndarray,
        columns: Mapping[str, Iterable[Any] | np.ndarray],
        constants: Mapping[str, Any] | None = None,
        publish_time_ns: Iterable[int] | np.ndarray | None = None,
    ) -> None:
        """Many messages of one topic from columns, as the writer's ``write_columns``."""
        t, cols = check_columns(topic, gpst_ns, columns)
        n = len(t)
        if n == 0:  # no message: the writer registers no channel either
            return
        self._channel(topic, schema)
        if np.any(t < 0):
            raise ValueError(f"gpst_ns is before the GPS epoch (week < 0): {int(t.min())}")
        fields: dict[str, Any] = {}
        given = set(constants or {}) | set(cols)
        if not {"gps_week", "tow_s"} <= given:  # as encode_message fills them
            fields["gps_week"] = t // NS_PER_WEEK
            fields["tow_s"] = (t % NS_PER_WEEK) / NS_PER_S
        for k, v in (constants or {}).items():
            fields[k] = _as_read([v] * n)
        for k, v in cols.items():
            fields[k] = _as_read(v)
        log = t + GPS_EPOCH_POSIX_NS
        pub = log if publish_time_ns is None else np.asarray(publish_time_ns, dtype=np.int64)
        self._blocks[topic].append((pd.DataFrame(fields), log, pub))
        self.messages_written += n

    def flight(self) -> Flight:
        """The flight as :func:`~datas.flight.read_flight` would read its file."""
        frames = {}
        for topic in self._schemas:
            blocks = self._blocks[topic]
            if not blocks:
                frames[topic] = finish_frame(pd.DataFrame(), [], [])
                continue
            df = blocks[0][0] if len(blocks) == 1 else _concat([b[0] for b in blocks])
            log = np.concatenate([b[1] for b in blocks])
            pub = np.concatenate([b[2] for b in blocks])
            frames[topic] = finish_frame(df.reset_index(drop=True), log, pub)
        return Flight(
            path=self.path,
            topics=frames,
            schemas=dict(self._schemas),
            metadata={k: dict(v) for k, v in self._metadata.items()},
        )

    def _channel(self, topic: str, schema: str) -> None:
        check_schema(topic, schema, self._schemas.get(topic))
        if topic not in self._schemas:
            self._schemas[topic] = schema
            self._blocks[topic] = []


def _as_read(values: Any) -> Any:
    """A column of values as JSON and the reader's DataFrame give it back."""
    a = np.asarray(values)
    if a.ndim == 1 and a.dtype.kind == "f":
        a = a.astype(np.float64)
        finite = np.isfinite(a)
        if finite.all():
            return a
        if not finite.any():  # every one null: the reader's column holds None
            return np.full(len(a), None, dtype=object)
        return np.where(finite, a, np.nan)  # null among numbers: NaN
    if a.ndim == 1 and a.dtype.kind in "iu":
        return a.astype(np.int64)
    if a.ndim == 1 and a.dtype.kind in "bU":
        return a.tolist()
    # objects, vectors: through JSON itself
    items = a.tolist() if isinstance(values, np.ndarray) else list(values)
    try:
        text = json.dumps(items, default=_json_default, allow_nan=False)
    except ValueError:
        text = json.dumps(_nan_to_none(items), default=_json_default)
    return json.loads(text)


def _concat(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """Blocks of one topic as one frame of rows (columns in first-seen order), the way the
    reader's records would build it: a column's type is inferred over all its rows."""
    first = frames[0]
    if all(
        list(df.columns) == list(first.columns) and (df.dtypes == first.dtypes).all()
        for df in frames[1:]
    ):
        return pd.concat(frames, ignore_index=True)
    rows: list[dict[str, Any]] = []
    for df in frames:
        rows.extend(df.to_dict("records"))
    return pd.DataFrame.from_records(rows)

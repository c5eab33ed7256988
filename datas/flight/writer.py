"""Write flight files to the contract of flight-format.md.

One :class:`FlightWriter` owns one MCAP file: JSON messages with JSON Schemas named
``datas.<Type>``, zstd-compressed chunks, log time = GPST on the POSIX scale. It is
thread-safe (one lock around the MCAP writer), so reader threads may call
:meth:`FlightWriter.write` directly, although the recorder gives it one writer thread.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from datas.errors import FlightFormatError
from datas.flight.metadata import AerostatInfo, FlightInfo, Site, TimeInfo
from datas.flight.schemas import SCHEMA_NAMES, expected_schema, schema_bytes, validator
from datas.gpstime import GPS_EPOCH_POSIX_NS, gpst_ns_to_week_tow

__all__ = [
    "FlightWriter",
    "PROFILE",
    "check_columns",
    "check_metadata",
    "check_schema",
    "encode_message",
]

#: The MCAP profile string of datas flight files.
PROFILE = "datas"

_NS_PER_WEEK = 604_800 * 10**9


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


class FlightWriter:
    """A flight file being written.

    Parameters
    ----------
    output : str, Path or binary stream
        Where to write. A path is created (its folder must exist).
    flight, site, aerostat, time_info : metadata records
        Written at the start of the file, so that a file cut off later still has them.
        ``time_info`` may also be given (again) with :meth:`set_time_info` before closing;
        readers take the last record of a name.
    chunk_size : int
        Bytes of uncompressed messages after which a chunk is closed.
    validate : bool
        Check every message against its JSON Schema before writing (slow; for tests
        and importers).

    Examples
    --------
    >>> import io
    >>> from datas.flight import FlightWriter, FlightInfo
    >>> buf = io.BytesIO()
    >>> with FlightWriter(buf, flight=FlightInfo("t", "2004-11-04", "simulated")) as w:
    ...     w.write("/loadcell/tension", "datas.Tension", {"tension_n": 160.0, "raw": ""},
    ...             gpst_ns=1_415_000_000 * 10**9)
    """

    def __init__(
        self,
        output: str | os.PathLike[str] | IO[bytes],
        *,
        flight: FlightInfo | None = None,
        site: Site | None = None,
        aerostat: AerostatInfo | None = None,
        time_info: TimeInfo | None = None,
        chunk_size: int = 256 * 1024,
        validate: bool = False,
    ) -> None:
        self._lock = threading.Lock()
        self._owns_stream = isinstance(output, (str, os.PathLike))
        self.path: Path | None = Path(output) if self._owns_stream else None
        if self._owns_stream:
            try:
                self._stream: IO[bytes] = open(output, "wb")  # noqa: SIM115 - closed in close()
            except OSError as e:
                raise FlightFormatError(
                    f"{output}: cannot create flight file: {e.strerror}"
                ) from None
        else:
            self._stream = output  # type: ignore[assignment]
        self._mcap = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._mcap.start(profile=PROFILE, library="datas")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._channel_schema: dict[str, str] = {}
        self._validate = validate
        self._closed = False
        self.messages_written = 0
        for record in (flight, site, aerostat, time_info):
            if record is not None:
                self.add_metadata(record.RECORD, record.to_record())

    # -- life cycle -------------------------------------------------------------------

    def __enter__(self) -> FlightWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._mcap.finish()
            finally:
                if self._owns_stream:
                    self._stream.close()

    def flush(self, fsync: bool = True) -> None:
        """Close the chunk in progress and push it to the disk.

        After this returns (with ``fsync``), a crash loses nothing written before the call.
        """
        with self._lock:
            self._check_open()
            self._mcap.flush()
            if fsync and self._owns_stream:
                os.fsync(self._stream.fileno())

    # -- records ----------------------------------------------------------------------

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (values must be strings)."""
        check_metadata(name, data)
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(name, dict(data))

    def set_time_info(self, time_info: TimeInfo) -> None:
        """Record (again) the ``datas.time`` record, e.g. with the final clock uncertainty."""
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
        """Write one message.

        ``gps_week`` and ``tow_s`` are filled from ``gpst_ns`` when the payload lacks
        them (a host-stamped reading); a GNSS log passes the receiver's own.
        """
        data = self._encode(topic, schema, payload, gpst_ns)
        log_time = int(gpst_ns) + GPS_EPOCH_POSIX_NS
        pub = log_time if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            self._check_open()
            channel = self._channel(topic, schema)
            self._mcap.add_message(channel, log_time=log_time, data=data, publish_time=pub)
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
        """Write many messages of one topic from columns (one value per message each).

        ``constants`` are fields with the same value in every message (``height_m``).
        """
        t, cols = check_columns(topic, gpst_ns, columns)
        const = dict(constants or {})
        pub = None if publish_time_ns is None else np.asarray(publish_time_ns, dtype=np.int64)
        names = list(cols)
        values = [cols[k].tolist() for k in names]
        for i in range(len(t)):
            payload = dict(const)
            for k, v in zip(names, values, strict=True):
                payload[k] = v[i]
            self.write(
                topic,
                schema,
                payload,
                gpst_ns=int(t[i]),
                publish_time_ns=None if pub is None else int(pub[i]),
            )

    # -- internals --------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise FlightFormatError("flight file is closed")

    def _encode(self, topic: str, schema: str, payload: Mapping[str, Any], gpst_ns: int) -> bytes:
        return encode_message(topic, schema, payload, gpst_ns, validate=self._validate)

    def _channel(self, topic: str, schema: str) -> int:
        channel = self._channels.get(topic)
        if channel is not None:
            check_schema(topic, schema, self._channel_schema[topic])
            return channel
        check_schema(topic, schema, None)
        schema_id = self._schemas.get(schema)
        if schema_id is None:
            if schema in SCHEMA_NAMES:
                data = schema_bytes(schema)
            else:
                data = json.dumps({"title": schema, "type": "object"}).encode()
            schema_id = self._mcap.register_schema(name=schema, encoding="jsonschema", data=data)
            self._schemas[schema] = schema_id
        channel = self._mcap.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id
        )
        self._channels[topic] = channel
        self._channel_schema[topic] = schema
        return channel


def check_metadata(name: str, data: Mapping[str, str]) -> None:
    """A metadata record's values must be strings."""
    bad = [k for k, v in data.items() if not isinstance(v, str)]
    if bad:
        raise FlightFormatError(f"metadata {name}: values of {', '.join(bad)} are not strings")


def check_columns(
    topic: str, gpst_ns: Iterable[int] | np.ndarray, columns: Mapping[str, Any]
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The times and columns of ``write_columns`` as arrays, one value per time each."""
    t = np.asarray(gpst_ns, dtype=np.int64)
    cols = {k: np.asarray(v) for k, v in columns.items()}
    for k, v in cols.items():
        if len(v) != len(t):
            raise FlightFormatError(f"{topic}: column {k} has {len(v)} values for {len(t)} times")
    return t, cols


def check_schema(topic: str, schema: str, written: str | None) -> None:
    """``topic`` may carry ``schema``: the schema it was written with so far (``written``),
    and the one the contract gives it, if any."""
    if written is not None and written != schema:
        raise FlightFormatError(f"{topic}: already written with schema {written}, not {schema}")
    rule = expected_schema(topic)
    if rule is not None and rule.schema is not None and rule.schema != schema:
        given = rule.schema
        raise FlightFormatError(f"{topic}: the contract gives it schema {given}, not {schema}")


def encode_message(
    topic: str, schema: str, payload: Mapping[str, Any], gpst_ns: int, *, validate: bool = False
) -> bytes:
    """The JSON bytes of one message as a flight file holds them.

    ``gps_week`` and ``tow_s`` are filled from ``gpst_ns`` when the payload lacks them; NaN
    and infinity, which JSON lacks, are written as null.
    """
    if "gps_week" not in payload or "tow_s" not in payload:
        week, tow = gpst_ns_to_week_tow(int(gpst_ns))
        payload = {"gps_week": week, "tow_s": tow, **payload}
    if validate and schema in SCHEMA_NAMES:
        errors = sorted(validator(schema).iter_errors(payload), key=str)
        if errors:
            raise FlightFormatError(
                f"{topic}: message is not a valid {schema}: {errors[0].message}"
            )
    try:
        return json.dumps(payload, default=_json_default, allow_nan=False).encode()
    except ValueError:
        # NaN or infinity: JSON has no such numbers, so they are written as null.
        return json.dumps(_nan_to_none(payload), default=_json_default).encode()


def _nan_to_none(o: Any) -> Any:
    if isinstance(o, float | np.floating):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, Mapping):
        return {k: _nan_to_none(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_nan_to_none(v) for v in o]
    if isinstance(o, np.ndarray):
        return _nan_to_none(o.tolist())
    return o

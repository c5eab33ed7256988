"""A flight-format.md MCAP file written with the ``mcap`` library alone."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

GPS_TO_POSIX_NS = 315_964_800 * 10**9
WEEK_NS = 604_800 * 10**9

_NUM = {"type": "number"}
_COMMON = {"gps_week": {"type": "integer", "minimum": 0}, "tow_s": {"type": "number"}}


def _schema(title: str, props: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": title,
        "type": "object",
        "properties": {**_COMMON, **props},
        "required": ["gps_week", "tow_s", *required],
    }


SCHEMAS: dict[str, dict[str, Any]] = {
    "datas.Baseline": _schema(
        "datas.Baseline",
        {
            "east_m": _NUM,
            "north_m": _NUM,
            "up_m": _NUM,
            "sigma_east_m": _NUM,
            "sigma_north_m": _NUM,
            "sigma_up_m": _NUM,
            "quality": {
                "type": "string",
                "enum": ["fixed", "float", "dgps", "single", "simulated"],
            },
        },
        ["east_m", "north_m", "up_m", "sigma_east_m", "sigma_north_m", "sigma_up_m", "quality"],
    ),
    "datas.Tension": _schema(
        "datas.Tension", {"tension_n": _NUM, "raw": {"type": "string"}}, ["tension_n", "raw"]
    ),
    "datas.WindSpeed": _schema(
        "datas.WindSpeed", {"speed_mps": _NUM, "height_m": _NUM}, ["speed_mps", "height_m"]
    ),
    "datas.WindDirection": _schema(
        "datas.WindDirection",
        {"direction_deg": _NUM, "height_m": _NUM},
        ["direction_deg", "height_m"],
    ),
    "datas.Event": _schema(
        "datas.Event",
        {
            "kind": {"type": "string"},
            "value": {"type": ["number", "null"]},
            "text": {"type": "string"},
        },
        ["kind", "value", "text"],
    ),
}


def week_tow(gpst_ns: int) -> tuple[int, float]:
    week = gpst_ns // WEEK_NS
    return int(week), (gpst_ns - week * WEEK_NS) / 1e9


class FlightFile:
    """Collects messages, then writes them in log-time order on :meth:`close`."""

    def __init__(self, path: str | Path, leap_seconds: int = 18):
        self.path = Path(path)
        self.leap_ns = leap_seconds * 10**9
        self._channels: dict[str, tuple[str, int]] = {}
        self._msgs: list[tuple[int, int, str, bytes, int]] = []
        self._metadata: list[tuple[str, dict[str, str]]] = []

    def add(
        self, topic: str, schema: str, gpst_ns: int, fields: dict[str, Any], latency_ns: int = 0
    ) -> None:
        """One reading stamped ``gpst_ns`` (GPST ns since 1980-01-06) that reached the host
        ``latency_ns`` later; gps_week and tow_s are added here."""
        if topic not in self._channels:
            self._channels[topic] = (schema, len(self._channels))
        week, tow = week_tow(gpst_ns)
        payload = {"gps_week": week, "tow_s": round(tow, 6), **fields}
        data = json.dumps(payload, separators=(",", ":")).encode()
        log_time = gpst_ns + GPS_TO_POSIX_NS
        publish = log_time - self.leap_ns + latency_ns
        self._msgs.append((log_time, len(self._msgs), topic, data, publish))

    def metadata(self, name: str, record: dict[str, Any]) -> None:
        self._metadata.append((name, {k: str(v) for k, v in record.items()}))

    def close(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "wb") as fh:
            w = Writer(fh, chunk_size=512 * 1024, compression=CompressionType.ZSTD)
            w.start(profile="", library="bench.pageflight")
            schema_ids: dict[str, int] = {}
            chan_ids: dict[str, int] = {}
            for topic, (schema, _) in sorted(self._channels.items(), key=lambda kv: kv[1][1]):
                if schema not in schema_ids:
                    schema_ids[schema] = w.register_schema(
                        name=schema,
                        encoding="jsonschema",
                        data=json.dumps(SCHEMAS[schema]).encode(),
                    )
                chan_ids[topic] = w.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema_ids[schema]
                )
            self._msgs.sort(key=lambda m: (m[0], m[1]))
            seq: dict[str, int] = {}
            for log_time, _, topic, data, publish in self._msgs:
                s = seq.get(topic, 0)
                seq[topic] = s + 1
                w.add_message(
                    channel_id=chan_ids[topic],
                    log_time=log_time,
                    data=data,
                    publish_time=publish,
                    sequence=s,
                )
            for name, rec in self._metadata:
                w.add_metadata(name, rec)
            w.finish()

"""`datas check`: what a flight file holds, and where it breaks the contract.

One pass over the file's messages: per topic the schema, count, rate, time span and
gaps; every message validated against its JSON Schema; the metadata records and keys
checked; the payload's ``gps_week``/``tow_s`` compared with the log time.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from datas.errors import FlightFormatError
from datas.flight.metadata import AerostatInfo, FlightInfo, Site, TimeInfo
from datas.flight.reader import _ReadState, iter_raw_messages
from datas.flight.schemas import METADATA_KEYS, SCHEMA_NAMES, expected_schema, validator
from datas.gpstime import GPS_EPOCH_POSIX_NS, week_tow_to_gpst_ns

__all__ = ["TopicSummary", "CheckReport", "check_flight"]

#: A gap is an interval longer than this many median intervals (and 0.5 s).
GAP_FACTOR = 3.0
#: Payload week/tow may differ from the log time by this much (ns).
WEEK_TOW_TOLERANCE_NS = 1_000_000


@dataclass
class TopicSummary:
    """Per-topic figures of `datas check`."""

    topic: str
    schema: str
    count: int
    first_gpst_s: float | None
    last_gpst_s: float | None
    rate_hz: float | None
    nominal_rate_hz: float | None
    gaps: int
    longest_gap_s: float
    invalid: int


@dataclass
class CheckReport:
    """The result of :func:`check_flight`."""

    path: str
    topics: list[TopicSummary]
    metadata: dict[str, dict[str, str]]
    violations: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    truncated: bool = False

    @property
    def ok(self) -> bool:
        return not self.violations and not self.truncated

    @property
    def span_s(self) -> tuple[float, float] | None:
        firsts = [t.first_gpst_s for t in self.topics if t.first_gpst_s is not None]
        lasts = [t.last_gpst_s for t in self.topics if t.last_gpst_s is not None]
        if not firsts:
            return None
        return min(firsts), max(lasts)

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["ok"] = self.ok
        out["span_gpst_s"] = self.span_s
        return out


def _rate(times_ns: np.ndarray) -> tuple[float | None, int, float]:
    """Median rate (Hz), number of gaps and the longest gap (s)."""
    if len(times_ns) < 2:
        return None, 0, 0.0
    t = np.sort(times_ns)
    dt = np.diff(t) / 1e9
    positive = dt[dt > 0]
    if len(positive) == 0:
        return None, 0, 0.0
    med = float(np.median(positive))
    threshold = max(GAP_FACTOR * med, 0.5)
    gaps = dt[dt > threshold]
    return 1.0 / med, len(gaps), float(gaps.max()) if len(gaps) else 0.0


def _check_metadata(metadata: dict[str, dict[str, str]], where: str) -> list[str]:
    out = []
    types = {
        FlightInfo.RECORD: FlightInfo,
        Site.RECORD: Site,
        AerostatInfo.RECORD: AerostatInfo,
        TimeInfo.RECORD: TimeInfo,
    }
    for name in METADATA_KEYS:
        if name not in metadata:
            out.append(f"metadata record {name} is missing")
            continue
        try:
            types[name].from_record(metadata[name], where)
        except FlightFormatError as e:
            out.append(str(e).removeprefix(f"{where}: "))
    return out


def check_flight(path: str | os.PathLike[str], max_examples: int = 3) -> CheckReport:
    """Summarise a flight file and list its contract violations.

    Raises
    ------
    FlightFormatError
        The file is missing, empty or not MCAP (one line). Truncation and contract
        violations are reported, not raised.
    """
    p = Path(path)
    st = _ReadState()
    times: dict[str, list[int]] = defaultdict(list)
    schema_of: dict[str, str] = {}
    invalid: dict[str, int] = defaultdict(int)
    examples: list[str] = []
    week_tow_bad: dict[str, int] = defaultdict(int)
    encodings: dict[str, str] = {}
    for m in iter_raw_messages(p, None, st):
        times[m.topic].append(m.log_time)
        schema_of.setdefault(m.topic, m.schema)
        encodings.setdefault(m.topic, m.encoding)
        try:
            payload = json.loads(m.data)
        except (ValueError, UnicodeDecodeError):
            invalid[m.topic] += 1
            if len(examples) < max_examples:
                examples.append(f"{m.topic}: a message is not JSON")
            continue
        if m.schema in SCHEMA_NAMES:
            err = next(iter(validator(m.schema).iter_errors(payload)), None)
            if err is not None:
                invalid[m.topic] += 1
                loc = "/".join(str(x) for x in err.absolute_path) or "message"
                example = f"{m.topic}: e.g. {loc}: {err.message}"
                if len(examples) < max_examples and example not in examples:
                    examples.append(example)
                continue
        if isinstance(payload, dict) and "gps_week" in payload and "tow_s" in payload:
            try:
                g = week_tow_to_gpst_ns(int(payload["gps_week"]), float(payload["tow_s"]))
            except (TypeError, ValueError):
                week_tow_bad[m.topic] += 1
            else:
                if abs(g + GPS_EPOCH_POSIX_NS - m.log_time) > WEEK_TOW_TOLERANCE_NS:
                    week_tow_bad[m.topic] += 1
    for ch in (st.summary_channels | st.channels).values():
        if ch.topic not in schema_of:
            sch = st.schemas.get(ch.schema_id) or st.summary_schemas.get(ch.schema_id)
            schema_of[ch.topic] = sch.name if sch else ""
            encodings[ch.topic] = ch.message_encoding

    violations: list[str] = []
    summaries = []
    for topic in sorted(schema_of):
        t = np.asarray(times.get(topic, []), dtype=np.int64)
        rule = expected_schema(topic)
        if rule is not None and rule.schema is not None and schema_of[topic] != rule.schema:
            violations.append(
                f"{topic} has schema {schema_of[topic] or '(none)'}; "
                f"the contract says {rule.schema}"
            )
        if encodings.get(topic, "json") != "json":
            violations.append(f"{topic} has message encoding {encodings[topic]!r}; expected json")
        if invalid.get(topic):
            violations.append(
                f"{topic}: {invalid[topic]} message(s) do not match {schema_of[topic]}"
            )
        if week_tow_bad.get(topic):
            violations.append(
                f"{topic}: {week_tow_bad[topic]} message(s) whose gps_week/tow_s disagree "
                "with the log time (log_time must be GPST on the POSIX scale)"
            )
        rate, gaps, longest = _rate(t)
        summaries.append(
            TopicSummary(
                topic=topic,
                schema=schema_of[topic],
                count=len(t),
                first_gpst_s=(int(t.min()) - GPS_EPOCH_POSIX_NS) / 1e9 if len(t) else None,
                last_gpst_s=(int(t.max()) - GPS_EPOCH_POSIX_NS) / 1e9 if len(t) else None,
                rate_hz=rate,
                nominal_rate_hz=rule.nominal_rate_hz if rule else None,
                gaps=gaps,
                longest_gap_s=longest,
                invalid=invalid.get(topic, 0),
            )
        )
    if not any(
        s.topic in ("/dgps/rover_enu", "/gnss/rover/position") and s.count for s in summaries
    ):
        violations.append("no aerostat position: neither /dgps/rover_enu nor /gnss/rover/position")
    violations.extend(_check_metadata(st.metadata, str(p)))
    violations.extend(examples)
    if st.truncated:
        violations.append("the file is truncated: " + "; ".join(st.problems))
    return CheckReport(
        path=str(p),
        topics=summaries,
        metadata=st.metadata,
        violations=violations,
        problems=list(st.problems),
        truncated=st.truncated,
    )

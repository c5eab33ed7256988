"""The message schemas and topic table of the flight-file contract (flight-format.md).

The JSON Schemas live as files in ``datas/flight/schemas/`` (one per message type,
named ``datas.<Type>``); this module loads them, says which schema each topic must
carry, and which metadata records and keys the contract defines.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import jsonschema

__all__ = [
    "SCHEMA_NAMES",
    "TOPIC_SCHEMAS",
    "METADATA_KEYS",
    "schema_json",
    "schema_bytes",
    "validator",
    "expected_schema",
    "TopicRule",
]

#: Message types of the contract; each is a file ``schemas/<Type>.json``.
SCHEMA_NAMES: tuple[str, ...] = (
    "datas.GnssPosition",
    "datas.Baseline",
    "datas.Tension",
    "datas.WindSpeed",
    "datas.WindDirection",
    "datas.WindVertical",
    "datas.VoltageBlock",
    "datas.RawBytes",
    "datas.Event",
    "datas.Diagnostics",
    "datas.SimTruth",
)


@dataclass(frozen=True)
class TopicRule:
    """A topic pattern of the contract and the schema its messages must have."""

    pattern: str
    schema: str | None  # None: any schema is allowed (``/sim/truth/...``)
    nominal_rate_hz: float | None

    def matches(self, topic: str) -> bool:
        return re.fullmatch(self.pattern, topic) is not None


#: The topic table of flight-format.md, in its order.
TOPIC_SCHEMAS: tuple[TopicRule, ...] = (
    TopicRule(r"/gnss/rover/position", "datas.GnssPosition", 10.0),
    TopicRule(r"/gnss/base/position", "datas.GnssPosition", 1.0),
    TopicRule(r"/dgps/rover_enu", "datas.Baseline", 10.0),
    TopicRule(r"/loadcell/tension", "datas.Tension", 5.0),
    TopicRule(r"/wind/[0-9]+(\.[0-9]+)?m/speed", "datas.WindSpeed", 5.0),
    TopicRule(r"/wind/[0-9]+(\.[0-9]+)?m/direction", "datas.WindDirection", 0.5),
    TopicRule(r"/wind/[0-9]+(\.[0-9]+)?m/vertical", "datas.WindVertical", None),
    TopicRule(r"/daq/[^/]+/voltages", "datas.VoltageBlock", None),
    TopicRule(r"/raw/[^/]+", "datas.RawBytes", None),
    TopicRule(r"/events", "datas.Event", None),
    TopicRule(r"/diagnostics/[^/]+", "datas.Diagnostics", 1.0),
    TopicRule(r"/sim/truth(/.*)?", None, None),
)

#: Metadata records of the contract: name -> (required keys, optional keys).
METADATA_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "datas.flight": (("name", "date", "source"), ("notes",)),
    "datas.site": (
        (
            "base_lat_deg",
            "base_lon_deg",
            "base_height_m",
            "winch_east_m",
            "winch_north_m",
            "winch_up_m",
            "antenna_to_cg_m",
        ),
        ("tower_east_m", "tower_north_m"),
    ),
    "datas.aerostat": (
        ("diameter_m", "volume_m3", "net_lift_n"),
        ("free_lift_n", "mass_kg"),
    ),
    "datas.time": (("leap_seconds", "clock"), ()),
}


def expected_schema(topic: str) -> TopicRule | None:
    """The contract's rule for ``topic``, or None for a topic the contract does not name."""
    for rule in TOPIC_SCHEMAS:
        if rule.matches(topic):
            return rule
    return None


@cache
def schema_json(name: str) -> dict[str, Any]:
    """The JSON Schema of message type ``name`` (e.g. ``"datas.Tension"``)."""
    if name not in SCHEMA_NAMES:
        raise KeyError(f"unknown message type {name!r}; known: {', '.join(SCHEMA_NAMES)}")
    short = name.removeprefix("datas.")
    text = resources.files("datas.flight").joinpath("schemas", f"{short}.json").read_text()
    return json.loads(text)


def schema_bytes(name: str) -> bytes:
    """The schema as the bytes stored in an MCAP Schema record."""
    return json.dumps(schema_json(name), separators=(",", ":")).encode()


@cache
def validator(name: str) -> jsonschema.protocols.Validator:
    """A compiled validator for message type ``name``."""
    schema = schema_json(name)
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema)

"""The flight file: the contract of flight-format.md (schemas, writer, reader, check).

Only this package imports ``mcap``; everything else reads and writes flights through it.
"""

from datas.flight.check import CheckReport, TopicSummary, check_flight
from datas.flight.metadata import PAPER_AEROSTAT, AerostatInfo, FlightInfo, Site, TimeInfo
from datas.flight.reader import Flight, RawMessage, gpst_seconds, iter_raw_messages, read_flight
from datas.flight.recover import RecoverResult, recover_flight
from datas.flight.schemas import SCHEMA_NAMES, TOPIC_SCHEMAS, expected_schema, schema_json
from datas.flight.screen import FieldProblem, field_problems, screen_for_analysis
from datas.flight.writer import FlightWriter

__all__ = [
    "PAPER_AEROSTAT",
    "SCHEMA_NAMES",
    "TOPIC_SCHEMAS",
    "AerostatInfo",
    "CheckReport",
    "FieldProblem",
    "Flight",
    "FlightInfo",
    "FlightWriter",
    "RawMessage",
    "RecoverResult",
    "Site",
    "TimeInfo",
    "TopicSummary",
    "check_flight",
    "expected_schema",
    "field_problems",
    "gpst_seconds",
    "iter_raw_messages",
    "read_flight",
    "recover_flight",
    "schema_json",
    "screen_for_analysis",
]

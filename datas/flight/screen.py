"""Screen a flight's values before an analysis: NaN, missing fields, values out of range.

The reader keeps whatever a file holds; an analysis should not. :func:`field_problems`
lists, per topic and numeric field of the contract's schemas, the values that are NaN or
null, not numbers, or outside the schema's range (``tow_s`` 0 to 604800, ``lat_deg`` -90 to
90...). :func:`screen_for_analysis` turns them into one-line errors for what an analysis
cannot do without (a position topic with finite values, the ``datas.site`` record, values
in range on the topics it uses) and notes for the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from datas.errors import FlightFormatError
from datas.flight.reader import Flight
from datas.flight.schemas import SCHEMA_NAMES, expected_schema, schema_json

__all__ = ["FieldProblem", "field_problems", "screen_for_analysis", "POSITION_TOPICS"]

#: The aerostat's position, in the order an analysis takes them (flight-format.md).
POSITION_TOPICS = ("/dgps/rover_enu", "/gnss/rover/position")
_POSITION_FIELDS = {
    "/dgps/rover_enu": ("east_m", "north_m", "up_m"),
    "/gnss/rover/position": ("lat_deg", "lon_deg", "height_m"),
}
#: Topics an analysis reads: a value out of range on them is an error, elsewhere a note.
_ANALYSED = ("/dgps/rover_enu", "/gnss/rover/position", "/loadcell/tension", "/events")
_ANALYSED_PREFIX = "/wind/"


@dataclass(frozen=True)
class FieldProblem:
    """Values of one numeric field of one topic that an analysis cannot use.

    Attributes
    ----------
    topic, field : str
    kind : str
        ``"missing"`` (no message has the field), ``"nan"`` (NaN or null),
        ``"type"`` (not a number, e.g. a string) or ``"range"`` (outside the schema's range).
    count, total : int
        Values with the problem, and messages on the topic.
    expected : str
        What the contract expects (``">= 0"``, ``"-90 to 90"``, ``"a number"``).
    example : object
        One of the bad values.
    """

    topic: str
    field: str
    kind: str
    count: int
    total: int
    expected: str
    example: Any = None

    def describe(self) -> str:
        """The problem in one line, without the file name."""
        where = f"{self.topic}: {self.field}"
        if self.kind == "missing":
            return f"{where} is missing from all {self.total} messages (expected {self.expected})"
        if self.kind == "nan":
            return f"{where} is NaN or null in {self.count} of {self.total} messages"
        if self.kind == "type":
            return (
                f"{where} is not a number in {self.count} of {self.total} messages "
                f"(e.g. {self.example!r}; expected {self.expected})"
            )
        return (
            f"{where} is out of range in {self.count} of {self.total} messages "
            f"(e.g. {_show(self.example)}; expected {self.expected})"
        )

    @property
    def analysed(self) -> bool:
        """On a topic an analysis reads."""
        return self.topic in _ANALYSED or self.topic.startswith(_ANALYSED_PREFIX)


def _show(x: Any) -> str:
    return f"{x:g}" if isinstance(x, float) else repr(x)


def _range(spec: dict[str, Any]) -> tuple[float, float, bool, bool, str] | None:
    lo = spec.get("minimum", spec.get("exclusiveMinimum"))
    hi = spec.get("maximum", spec.get("exclusiveMaximum"))
    if lo is None and hi is None:
        return None
    lo_open = "exclusiveMinimum" in spec
    hi_open = "exclusiveMaximum" in spec
    if lo is not None and hi is not None:
        text = f"{lo:g} to {hi:g}"
    elif lo is not None:
        text = f"{'>' if lo_open else '>='} {lo:g}"
    else:
        text = f"{'<' if hi_open else '<='} {hi:g}"
    return (
        -math.inf if lo is None else float(lo),
        math.inf if hi is None else float(hi),
        lo_open,
        hi_open,
        text,
    )


def _numeric_fields(schema: str) -> list[tuple[str, dict[str, Any], bool]]:
    """(field, its schema, required and not nullable) of the numeric fields of `schema`."""
    doc = schema_json(schema)
    required = set(doc.get("required", ()))
    out = []
    for name, spec in doc.get("properties", {}).items():
        kind = spec.get("type")
        kinds = set(kind) if isinstance(kind, list) else {kind}
        if not kinds & {"number", "integer"}:
            continue
        out.append((name, spec, name in required and "null" not in kinds))
    return out


def field_problems(flight: Flight) -> list[FieldProblem]:
    """Every NaN, missing, non-numeric or out-of-range value of the contract's numeric fields.

    Only topics the contract names are screened, against the schema the contract gives them;
    a field that the schema lets be null is not counted when null.
    """
    out: list[FieldProblem] = []
    for topic in sorted(flight.topics):
        df = flight.topics[topic]
        rule = expected_schema(topic)
        schema = flight.schemas.get(topic, "")
        if rule is None or rule.schema is None or schema != rule.schema:
            continue
        if schema not in SCHEMA_NAMES or not len(df):
            continue
        n = len(df)
        for name, spec, required in _numeric_fields(schema):
            if name not in df.columns:
                if required:
                    out.append(FieldProblem(topic, name, "missing", n, n, "a number"))
                continue
            col = df[name]
            is_null = col.isna().to_numpy()
            values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
            not_number = np.isnan(values) & ~is_null
            if col.dtype == object:  # True/False are not numbers either
                not_number |= col.map(lambda v: isinstance(v, bool)).to_numpy(dtype=bool)
                values = np.where(not_number, np.nan, values)
            if not_number.any():
                example = col[not_number].iloc[0]
                out.append(
                    FieldProblem(topic, name, "type", int(not_number.sum()), n, "a number", example)
                )
            nan = is_null | (np.isnan(values) & ~not_number)
            if required and nan.any():
                out.append(FieldProblem(topic, name, "nan", int(nan.sum()), n, "a number"))
            rng = _range(spec)
            if rng is None:
                continue
            lo, hi, lo_open, hi_open, text = rng
            finite = np.isfinite(values)
            with np.errstate(invalid="ignore"):
                below = (values <= lo) if lo_open else (values < lo)
                above = (values >= hi) if hi_open else (values > hi)
            bad = finite & (below | above)
            inf = np.isinf(values)
            bad |= inf
            if bad.any():
                example = float(values[bad][0])
                out.append(FieldProblem(topic, name, "range", int(bad.sum()), n, text, example))
    return out


def screen_for_analysis(
    flight: Flight,
    *,
    purpose: str = "the analysis",
    need_wind: bool = False,
) -> list[str]:
    """Check that an analysis can use `flight`; the notes it should print.

    Raises
    ------
    FlightFormatError
        One line naming the file and the first thing missing or unusable: a metadata
        record that does not parse; no ``datas.site`` record (the winch is placed from it);
        no position topic, or one without a finite position; a field missing or not a
        number, or a value out of the contract's range, on a topic the analysis reads;
        with `need_wind`, no anemometer with a finite speed.

    Returns
    -------
    list of str
        Notes: truncation, what the reader skipped, NaN values (left out by the analysis),
        problems on topics the analysis does not read.
    """
    where = str(flight.path)
    # typed metadata: each raises a one-line FlightFormatError on a bad value
    _ = (flight.flight_info, flight.site, flight.aerostat, flight.time_info)
    if flight.site is None:
        raise FlightFormatError(
            f"{where}: no metadata record datas.site (needed for {purpose}: positions are "
            "taken from the winch, placed by datas.site; see flight-format.md)"
        )
    position = next((t for t in POSITION_TOPICS if t in flight), None)
    if position is None:
        raise FlightFormatError(
            f"{where}: no {' or '.join(POSITION_TOPICS)} topic with messages (needed for {purpose})"
        )
    problems = field_problems(flight)
    notes: list[str] = []
    if flight.truncated:
        notes.append(
            f"the file is truncated ({'; '.join(flight.problems) or 'cut off'}): "
            "everything before the cut is used"
        )
    else:
        notes.extend(flight.problems)
    errors: list[str] = []
    for p in problems:
        fatal = p.analysed and p.kind in ("missing", "type", "range")
        (errors if fatal else notes).append(p.describe())
    df = flight.topics[position]
    fields = _POSITION_FIELDS[position]
    if all(c in df.columns for c in fields):
        ok = np.ones(len(df), dtype=bool)
        for c in fields:
            ok &= np.isfinite(pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float))
        if not ok.any():
            errors.insert(
                0,
                f"{position} has no finite position ({', '.join(fields)} NaN or null in all "
                f"{len(df)} messages)",
            )
    if need_wind and not errors:
        speeds = [
            t
            for t in flight.topics
            if t.startswith("/wind/")
            and t.endswith("/speed")
            and t in flight
            and "speed_mps" in flight.topics[t].columns
            and np.isfinite(
                pd.to_numeric(flight.topics[t]["speed_mps"], errors="coerce").to_numpy(float)
            ).any()
        ]
        if not speeds:
            errors.append(
                f"no /wind/<h>m/speed topic with a finite speed_mps (needed for {purpose})"
            )
    if errors:
        more = f" (and {len(errors) - 1} more: see datas check)" if len(errors) > 1 else ""
        raise FlightFormatError(f"{where}: {errors[0]}{more}")
    return notes

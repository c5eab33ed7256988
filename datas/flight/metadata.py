"""Typed forms of the flight file's metadata records (flight-format.md, "Metadata records").

MCAP metadata values are strings; these dataclasses hold them as numbers and turn
them back into strings (decimal, ``repr`` precision) for writing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from datas.errors import FlightFormatError

__all__ = ["FlightInfo", "Site", "AerostatInfo", "TimeInfo", "PAPER_AEROSTAT"]


def _num(record: str, key: str, value: str, where: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise FlightFormatError(
            f"{where}: metadata {record}.{key} = {value!r} is not a number"
        ) from None
    if not math.isfinite(x):
        raise FlightFormatError(f"{where}: metadata {record}.{key} = {value!r} is not finite")
    return x


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return repr(x)
    return str(x)


def _require(record: str, data: dict[str, str], keys: tuple[str, ...], where: str) -> None:
    missing = [k for k in keys if k not in data]
    if missing:
        raise FlightFormatError(f"{where}: metadata {record} lacks {', '.join(missing)}")


@dataclass(frozen=True)
class FlightInfo:
    """``datas.flight``: name, ISO date, source (acquired, simulated, imported), notes."""

    name: str
    date: str
    source: str
    notes: str = ""

    RECORD = "datas.flight"
    SOURCES = ("acquired", "simulated", "imported")

    def __post_init__(self) -> None:
        if self.source not in self.SOURCES:
            raise FlightFormatError(
                f"datas.flight.source = {self.source!r}; expected one of {', '.join(self.SOURCES)}"
            )

    def to_record(self) -> dict[str, str]:
        return {"name": self.name, "date": self.date, "source": self.source, "notes": self.notes}

    @classmethod
    def from_record(cls, data: dict[str, str], where: str = "flight") -> FlightInfo:
        _require(cls.RECORD, data, ("name", "date", "source"), where)
        try:
            return cls(data["name"], data["date"], data["source"], data.get("notes", ""))
        except FlightFormatError as e:
            raise FlightFormatError(f"{where}: {e}") from None


@dataclass(frozen=True)
class Site:
    """``datas.site``: base antenna, winch and tower placement.

    The winch and tower are east/north/up from the base antenna in metres;
    ``antenna_to_cg_m`` is the rover antenna along the aerostat's body axis from its
    CG, up positive (the paper's aerostat: -1.23 m).
    """

    base_lat_deg: float
    base_lon_deg: float
    base_height_m: float
    winch_east_m: float = 0.0
    winch_north_m: float = 0.0
    winch_up_m: float = 0.0
    antenna_to_cg_m: float = -1.23
    tower_east_m: float | None = None
    tower_north_m: float | None = None

    RECORD = "datas.site"
    REQUIRED = (
        "base_lat_deg",
        "base_lon_deg",
        "base_height_m",
        "winch_east_m",
        "winch_north_m",
        "winch_up_m",
        "antenna_to_cg_m",
    )

    def __post_init__(self) -> None:
        if not -90.0 <= self.base_lat_deg <= 90.0:
            raise FlightFormatError(
                f"datas.site.base_lat_deg = {self.base_lat_deg}; expected -90 to 90"
            )
        if not -180.0 <= self.base_lon_deg <= 360.0:
            raise FlightFormatError(
                f"datas.site.base_lon_deg = {self.base_lon_deg}; expected -180 to 360"
            )

    def to_record(self) -> dict[str, str]:
        return {
            f.name: _fmt(getattr(self, f.name))
            for f in fields(self)
            if getattr(self, f.name) is not None
        }

    @classmethod
    def from_record(cls, data: dict[str, str], where: str = "flight") -> Site:
        _require(cls.RECORD, data, cls.REQUIRED, where)
        kw: dict[str, float] = {}
        for f in fields(cls):
            if f.name in data:
                kw[f.name] = _num(cls.RECORD, f.name, data[f.name], where)
        try:
            return cls(**kw)
        except FlightFormatError as e:
            raise FlightFormatError(f"{where}: {e}") from None


@dataclass(frozen=True)
class AerostatInfo:
    """``datas.aerostat``: diameter, volume, lifts, mass, and any Table 3 parameter.

    Extra keys (names as in ``paper-data.toml``) are kept in ``extra`` as numbers.
    """

    diameter_m: float
    volume_m3: float
    net_lift_n: float
    free_lift_n: float | None = None
    mass_kg: float | None = None
    extra: dict[str, float] = field(default_factory=dict)

    RECORD = "datas.aerostat"

    def __post_init__(self) -> None:
        for name in ("diameter_m", "volume_m3", "net_lift_n"):
            value = getattr(self, name)
            if not value > 0:
                raise FlightFormatError(f"datas.aerostat.{name} = {value}; expected > 0")

    def to_record(self) -> dict[str, str]:
        out = {
            "diameter_m": _fmt(self.diameter_m),
            "volume_m3": _fmt(self.volume_m3),
            "net_lift_n": _fmt(self.net_lift_n),
        }
        if self.free_lift_n is not None:
            out["free_lift_n"] = _fmt(self.free_lift_n)
        if self.mass_kg is not None:
            out["mass_kg"] = _fmt(self.mass_kg)
        out.update({k: _fmt(float(v)) for k, v in self.extra.items()})
        return out

    @classmethod
    def from_record(cls, data: dict[str, str], where: str = "flight") -> AerostatInfo:
        _require(cls.RECORD, data, ("diameter_m", "volume_m3", "net_lift_n"), where)
        main = ("diameter_m", "volume_m3", "net_lift_n", "free_lift_n", "mass_kg")
        kw = {k: _num(cls.RECORD, k, data[k], where) for k in main if k in data}
        extra = {}
        for k, v in data.items():
            if k in main:
                continue
            try:
                extra[k] = float(v)
            except ValueError:
                continue  # a descriptive string (e.g. a material) is not a parameter
        try:
            return cls(**kw, extra=extra)
        except FlightFormatError as e:
            raise FlightFormatError(f"{where}: {e}") from None


@dataclass(frozen=True)
class TimeInfo:
    """``datas.time``: GPST - UTC in force, and how host stamps were turned into GPST."""

    leap_seconds: int
    clock: str

    RECORD = "datas.time"

    def to_record(self) -> dict[str, str]:
        return {"leap_seconds": str(self.leap_seconds), "clock": self.clock}

    @classmethod
    def from_record(cls, data: dict[str, str], where: str = "flight") -> TimeInfo:
        _require(cls.RECORD, data, ("leap_seconds", "clock"), where)
        try:
            leap = int(data["leap_seconds"])
        except ValueError:
            raise FlightFormatError(
                f"{where}: metadata datas.time.leap_seconds = {data['leap_seconds']!r} "
                "is not an integer"
            ) from None
        return cls(leap, data["clock"])


#: The paper's aerostat (Table 3, Section II.A) as a metadata record.
PAPER_AEROSTAT = AerostatInfo(
    diameter_m=3.5,
    volume_m3=22.45,
    net_lift_n=136.5,
    free_lift_n=172.7,
    mass_kg=13.68,
    extra={
        "platform_mass_kg": 3.69,
        "helium_density_kg_m3": 0.169,
        "air_density_kg_m3": 1.229,
        "drag_coefficient": 0.56,
        "ixx_kg_m2": 25.64,
        "iyy_kg_m2": 25.64,
        "izz_kg_m2": 16.44,
        "confluence_from_cg_m": -3.66,
        "buoyancy_and_pressure_centre_from_cg_m": 0.52,
        "cg_from_bottom_m": 1.23,
    },
)

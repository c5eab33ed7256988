"""Entity paths of the Rerun view: the one place that names them.

The 3-D scene lives under ``/world`` (east, north, up in metres from the winch, z up);
time series under ``/plots/<quantity>/...`` so that one time-series view per quantity
shows every series of it; discrete states (GNSS solution, device connection) under
``/status``; text logs under ``/log``; the description of the recording at ``/about``.
Every temporal row is on the ``gpst`` timeline (:data:`TIMELINE`).
"""

from __future__ import annotations

import rerun as rr

__all__ = [
    "TIMELINE",
    "WORLD",
    "WINCH",
    "BASE_ANTENNA",
    "AEROSTAT",
    "TETHER",
    "TRAIL",
    "TOWER",
    "ANEMOMETERS",
    "MEAN_WIND",
    "SIM_TETHER",
    "SIM_CG",
    "POSITION",
    "POSITION_AXES",
    "SEGMENT_MARKERS",
    "WINCH_MARKERS",
    "TENSION",
    "SIM_TENSION",
    "WIND_SPEED",
    "WIND_DIRECTION",
    "GNSS_SATS",
    "STATUS",
    "DGPS_QUALITY",
    "DIAGNOSTICS",
    "DIAGNOSTIC_QUANTITIES",
    "CLOCK_STATE",
    "LOG",
    "EVENTS",
    "SEGMENTS",
    "ABOUT",
    "position_axis",
    "wind_speed",
    "wind_vertical",
    "wind_direction",
    "gnss_sats",
    "gnss_position_type",
    "gnss_solution_status",
    "device_state",
    "diagnostic",
    "diagnostic_text",
]

#: The timeline of every temporal row: GPST on the POSIX scale (the flight file's log time).
TIMELINE = "gpst"

WORLD = "/world"
WINCH = "/world/winch"
BASE_ANTENNA = "/world/base_antenna"
AEROSTAT = "/world/aerostat"
TETHER = "/world/tether"
TRAIL = "/world/trail"
TOWER = "/world/tower"
ANEMOMETERS = "/world/tower/anemometers"
MEAN_WIND = "/world/mean_wind"
SIM_TETHER = "/world/sim/tether"
SIM_CG = "/world/sim/cg"

POSITION = "/plots/position"
#: The wind-frame axes (x into the wind, y transverse, z up).
POSITION_AXES = ("x", "y", "z")
SEGMENT_MARKERS = "/plots/position/segment_start"
WINCH_MARKERS = "/plots/position/winch_event"
TENSION = "/plots/tension/loadcell"
SIM_TENSION = "/plots/tension/sim_truth"
WIND_SPEED = "/plots/wind_speed"
WIND_DIRECTION = "/plots/wind_direction"
GNSS_SATS = "/plots/gnss_sats"

STATUS = "/status"
DGPS_QUALITY = "/status/dgps/quality"

DIAGNOSTICS = "/plots/diagnostics"
#: Quantities plotted per device from ``/diagnostics/<device>``.
DIAGNOSTIC_QUANTITIES = (
    "rate_hz",
    "clock_offset_ms",
    "clock_uncertainty_ms",
    "gap_s",
    "last_gap_s",
    "gaps",
    "bad_frames",
    "reconnects",
    "dropped",
    "backlog",
)
#: The host clock's lock to GPST (from the diagnostics' ``clock_locked``).
CLOCK_STATE = "/status/clock"

LOG = "/log"
EVENTS = "/log/events"
SEGMENTS = "/log/segments"
ABOUT = "/about"


def _part(name: str) -> str:
    return rr.escape_entity_path_part(name)


def position_axis(axis: str) -> str:
    """``/plots/position/<axis>`` for ``axis`` in :data:`POSITION_AXES`."""
    return f"{POSITION}/{axis}"


def _height(height_m: float) -> str:
    return _part(f"{height_m:g}m")


def wind_speed(height_m: float) -> str:
    """``/plots/wind_speed/<h>m``: horizontal speed of the anemometer at ``height_m``."""
    return f"{WIND_SPEED}/{_height(height_m)}"


def wind_vertical(height_m: float) -> str:
    """``/plots/wind_speed/w_<h>m``: vertical wind at ``height_m`` (optional topic)."""
    return f"{WIND_SPEED}/" + _part(f"w_{height_m:g}m")


def wind_direction(height_m: float) -> str:
    """``/plots/wind_direction/<h>m``: direction the wind blows from at ``height_m``."""
    return f"{WIND_DIRECTION}/{_height(height_m)}"


def gnss_sats(receiver: str) -> str:
    """``/plots/gnss_sats/<receiver>`` (``rover`` or ``base``)."""
    return f"{GNSS_SATS}/{_part(receiver)}"


def gnss_position_type(receiver: str) -> str:
    """``/status/gnss/<receiver>/position_type``: the receiver's solution type."""
    return f"{STATUS}/gnss/{_part(receiver)}/position_type"


def gnss_solution_status(receiver: str) -> str:
    """``/status/gnss/<receiver>/solution_status``."""
    return f"{STATUS}/gnss/{_part(receiver)}/solution_status"


def device_state(device: str) -> str:
    """``/status/devices/<device>``: connected or disconnected."""
    return f"{STATUS}/devices/{_part(device)}"


def diagnostic(quantity: str, device: str) -> str:
    """``/plots/diagnostics/<quantity>/<device>``, ``quantity`` in :data:`DIAGNOSTIC_QUANTITIES`."""
    return f"{DIAGNOSTICS}/{_part(quantity)}/{_part(device)}"


def diagnostic_text(device: str) -> str:
    """``/log/diagnostics/<device>``: the device's status text when it changes."""
    return f"{LOG}/diagnostics/{_part(device)}"

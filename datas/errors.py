"""The one error family of datas.

Every error a user can cause (a bad file, a bad option, a missing device) is a
:class:`DatasError` whose message names the thing and the value. ``datas.cli``
catches it once and prints one line; anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

__all__ = [
    "DatasError",
    "ConfigError",
    "FlightFormatError",
    "TruncatedFlightError",
    "DeviceError",
    "SimulationError",
]


class DatasError(Exception):
    """Base class of the errors datas reports to a user in one line."""


class ConfigError(DatasError):
    """A configuration key or command-line value is missing, misspelt or impossible."""


class FlightFormatError(DatasError):
    """A flight file is missing, not MCAP, or breaks the contract of flight-format.md."""


class TruncatedFlightError(FlightFormatError):
    """A flight file ends mid-record; what came before the cut is still readable."""


class DeviceError(DatasError):
    """A device could not be opened, configured or read."""


class SimulationError(DatasError):
    """The simulator met impossible parameters or a non-finite state."""

"""datas: acquisition, post-processing, simulation and diagnosis of tethered-aerostat flights.

Re-implements and extends the DATAS system of Coulombe-Pontbriand & Nahon (AIAA 2005-7390).
Subpackages: ``drivers`` (instruments), ``recorder`` (the acquisition daemon), ``flight``
(the flight-file contract), ``postproc`` (analysis), ``sim`` (the simulator), ``diagnose``
(model-discrepancy diagnosis), ``view`` (Rerun viewer).
"""

from datas.errors import (
    ConfigError,
    DatasError,
    DeviceError,
    FlightFormatError,
    SimulationError,
    TruncatedFlightError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DatasError",
    "DeviceError",
    "FlightFormatError",
    "SimulationError",
    "TruncatedFlightError",
    "__version__",
]

"""datas.recorder: the acquisition daemon (AIAA 2005-7390's DATAS, Section II.B).

One reader thread per device (:mod:`~datas.recorder.reader` for byte streams: the GNSS
receivers, the SY016 load cell; :mod:`~datas.recorder.daq_reader` for the anemometers' DAQ),
one writer thread owning the flight file (:mod:`~datas.recorder.writer`), a bounded queue
between them that never drops silently (:mod:`~datas.recorder.items`), GNSS readings stamped
with the receivers' GPST and everything else with the host clock disciplined to GPST
(:mod:`datas.clock`). The flight file is written through :mod:`~datas.recorder.output`
(room kept in reserve to close it when the disk fills up); the writer measures latencies
(:mod:`~datas.recorder.latency`) and feeds a live view if asked. Configured by a
``FIELD.toml`` (:mod:`~datas.recorder.config`), tested by replaying fixture streams
(:mod:`~datas.recorder.replay`), with faults (:mod:`datas.drivers.fake`). Command-line
handlers in :mod:`~datas.recorder.cli`.

The names below are imported on first use, so that ``datas --help`` (which imports
:mod:`datas.recorder.cli`) stays quick.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DEVICE_TYPES": "config",
    "AnemometerConfig": "config",
    "DaqDeviceConfig": "config",
    "DeviceConfig": "config",
    "FlightSettings": "config",
    "OutputConfig": "config",
    "RecorderConfig": "config",
    "RecorderConfigError": "config",
    "RecorderSettings": "config",
    "dump_config": "config",
    "load_config": "config",
    "parse_config": "config",
    "Recorder": "daemon",
    "RecorderResult": "daemon",
    "RecorderStatus": "daemon",
    "DaqReader": "daq_reader",
    "LineAdapter": "devices",
    "LineParser": "devices",
    "NovatelAdapter": "devices",
    "Sy016Adapter": "devices",
    "make_adapter": "devices",
    "OperatorEvent": "events",
    "make_event": "events",
    "send_event": "events",
    "LatencyHistogram": "latency",
    "LatencySummary": "latency",
    "EmulatedDisk": "output",
    "OutputError": "output",
    "OutputFile": "output",
    "DeviceReader": "reader",
    "DeviceSnapshot": "reader",
    "OutageEffect": "replay",
    "ReplayResult": "replay",
    "compare": "replay",
    "compare_tension": "replay",
    "compare_wind": "replay",
    "outage_effects": "replay",
    "replay_config": "replay",
    "TimeSource": "timesource",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'datas.recorder' has no attribute {name!r}")
    return getattr(importlib.import_module(f"datas.recorder.{module}"), name)


def __dir__() -> list[str]:
    return __all__

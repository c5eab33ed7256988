"""The one place that knows how NovAtel EDIE names the fields of the position logs.

EDIE's message database (``novatel_edie/database.json``) holds several definitions of each log,
one per receiver generation, told apart by the message-definition CRC in the header; the same
byte of a BESTPOS body is called ``height`` in one and ``orthometric_height`` in another, and the
byte after ``num_soln_multi_svs`` is ``char_as_int``, ``measurement_source`` or
``extended_solution_status2``. The decoder (:mod:`datas.drivers.novatel`) and the encoder
(:mod:`datas.drivers.novatel_encode`) look names up here, never in the database directly.

Layouts (OEM4 Family Firmware Reference Manual, OM-20000047, logs BESTPOS/PSRPOS/RTKPOS and
BESTXYZ/PSRXYZ/RTKXYZ; unchanged through OEMV, OEM6 and OEM7):

- ``*POS``: sol status (enum, 4), pos type (enum, 4), lat, lon, hgt (double, degrees and metres
  above mean sea level), undulation (float, geoid above ellipsoid), datum id (enum), lat sigma,
  lon sigma, hgt sigma (float, m), base station id (char[4]), diff age, sol age (float, s),
  #SVs tracked, #SVs in solution, #L1, #multi-frequency (uchar), reserved/ext sol stat (uchar),
  extended solution status, Galileo/BeiDou mask, GPS/GLONASS mask (uchar): 72 bytes.
- ``*XYZ``: P-sol status, pos type, P-X, P-Y, P-Z (double, ECEF m), sigmas (float),
  V-sol status, vel type, V-X, V-Y, V-Z (double, m/s), sigmas (float), base id, V-latency,
  diff age, sol age (float), then the same six uchars: 112 bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = [
    "FIELD_NAMES",
    "LLH_POSITION_LOGS",
    "XYZ_POSITION_LOGS",
    "edie_name",
    "pick",
]

#: Logs whose body starts with a geodetic position (lat, lon, height above MSL, undulation).
LLH_POSITION_LOGS: frozenset[str] = frozenset({"BESTPOS", "PSRPOS", "RTKPOS"})

#: Logs whose body starts with an ECEF position (X, Y, Z and their sigmas).
XYZ_POSITION_LOGS: frozenset[str] = frozenset({"BESTXYZ", "PSRXYZ", "RTKXYZ"})

#: canonical name -> the names EDIE's definitions (and older manuals) give the same field, in
#: order of preference. Keep every alias here: nothing else in datas spells an EDIE field name.
FIELD_NAMES: dict[str, tuple[str, ...]] = {
    # both kinds
    "solution_status": ("solution_status", "sol_status", "p_sol_status", "pos_sol_status"),
    "position_type": ("position_type", "pos_type", "solution_type"),
    "base_id": ("base_id", "stn_id", "station_id"),
    "diff_age": ("diff_age", "differential_age"),
    "solution_age": ("solution_age", "sol_age"),
    "num_tracked": ("num_svs", "num_sats_tracked", "sats_tracked"),
    "num_used": ("num_soln_svs", "num_sats_used", "sats_in_solution"),
    "num_l1": ("num_soln_L1_svs", "num_soln_l1_svs", "num_gg_l1"),
    "num_multi": ("num_soln_multi_svs", "num_gg_l1_l2"),
    "ext_sol_stat": ("ext_sol_stat", "extended_solution_status"),
    # geodetic logs
    "lat": ("latitude", "lat"),
    "lon": ("longitude", "lon"),
    "hgt": ("orthometric_height", "height", "hgt"),
    "undulation": ("undulation", "undulation_m"),
    "datum": ("datum_id", "datum"),
    "sigma_lat": ("latitude_std_dev", "lat_std_dev", "lat_sigma", "sigma_lat"),
    "sigma_lon": ("longitude_std_dev", "lon_std_dev", "lon_sigma", "sigma_lon"),
    "sigma_hgt": ("height_std_dev", "hgt_std_dev", "hgt_sigma", "sigma_height"),
    # ECEF logs
    "x": ("x", "p_x", "pos_x"),
    "y": ("y", "p_y", "pos_y"),
    "z": ("z", "p_z", "pos_z"),
    "sigma_x": ("x_std_dev", "p_x_std_dev", "pos_x_std_dev", "x_sigma"),
    "sigma_y": ("y_std_dev", "p_y_std_dev", "pos_y_std_dev", "y_sigma"),
    "sigma_z": ("z_std_dev", "p_z_std_dev", "pos_z_std_dev", "z_sigma"),
    "vel_status": ("velocity_status", "status", "v_sol_status"),
    "vel_type": ("velocity_type", "type", "vel_type"),
    "vx": ("x_1", "v_x", "vel_x"),
    "vy": ("y_1", "v_y", "vel_y"),
    "vz": ("z_1", "v_z", "vel_z"),
    "sigma_vx": ("x_std_dev_1", "v_x_std_dev", "vel_x_std_dev"),
    "sigma_vy": ("y_std_dev_1", "v_y_std_dev", "vel_y_std_dev"),
    "sigma_vz": ("z_std_dev_1", "v_z_std_dev", "vel_z_std_dev"),
    "latency": ("latency", "v_latency"),
}


def pick(fields: Mapping[str, Any], name: str, default: Any = None) -> Any:
    """Return the value of canonical field `name`, whatever the definition called it.

    Parameters
    ----------
    fields : Mapping[str, Any]
        Decoded fields of one message, as EDIE names them.
    name : str
        A key of :data:`FIELD_NAMES`.
    default : Any, optional
        Returned when no alias of `name` is present.

    Returns
    -------
    Any
        The first alias found in `fields`, or `default`.

    Raises
    ------
    KeyError
        If `name` is not a canonical field name (a bug in the caller).
    """
    for alias in FIELD_NAMES[name]:
        if alias in fields:
            return fields[alias]
    return default


def edie_name(canonical: str, available: frozenset[str] | set[str]) -> str | None:
    """Return the alias of `canonical` that a message class accepts, or None.

    Parameters
    ----------
    canonical : str
        A key of :data:`FIELD_NAMES`.
    available : set of str
        The field names of one EDIE message definition.

    Returns
    -------
    str or None
        The first alias of `canonical` found in `available`.
    """
    for alias in FIELD_NAMES[canonical]:
        if alias in available:
            return alias
    return None

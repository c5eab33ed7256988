"""Build real NovAtel frames (BESTPOSB, BESTXYZB, their ASCII forms, any log EDIE defines).

The encoder beside :mod:`datas.drivers.novatel`: a simulated trajectory becomes the byte stream
a receiver would have sent, so the recorder and every analysis can be run on it unchanged.

Encoding is EDIE's own (``novatel_edie``): a message class of ``novatel_edie.oem.messages``
(one per definition in EDIE's database) is filled and turned into bytes by its ``to_binary``,
``to_ascii`` or ``to_abbrev_ascii``, which write the OEM4 binary header (sync ``AA 44 12``,
28 bytes), the body in the OEM4 layout and the CRC-32 (reflected polynomial 0xEDB88320, init 0,
no final xor). Re-encoding a decoded real frame gives its bytes back, byte for byte.

This module adds the ``datas`` side of it: ``GnssPosition`` quantities (ellipsoidal height,
sigmas north/east/up, names of the receiver's enums), geodetic to ECEF for BESTXYZ (WGS84,
closed form, as EPSG:4979 to EPSG:4978), and the header's message-definition CRC when a
caller wants one that EDIE has no class for (written into the header, CRC recomputed with
EDIE's).

References
----------
NovAtel, OEM4 Family Firmware Reference Manual (OM-20000047): binary header, 32-bit CRC, BESTPOS
(id 42, 72-byte body) and BESTXYZ (id 241, 112-byte body).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from enum import Enum
from typing import Any

import novatel_edie as ne
from novatel_edie import oem
from novatel_edie.oem import get_builtin_database
from novatel_edie.oem import messages as _messages

from datas.drivers._novatel_fields import FIELD_NAMES, edie_name

__all__ = [
    "ecef_sigmas",
    "encode_bestpos",
    "encode_bestxyz",
    "encode_bestxyz_ecef",
    "encode_message",
    "geodetic_to_ecef",
    "novatel_crc32",
]

_FORMATS = ("binary", "ascii", "abbrev")
_MSG_DEF_CRC_OFFSET = 24  # OEM4 binary header: 2 bytes after the receiver status


def novatel_crc32(data: bytes) -> int:
    """NovAtel's 32-bit CRC of `data` (EDIE's ``calculate_crc``).

    Parameters
    ----------
    data : bytes
        Binary frame from its first sync byte to the end of the body, or the characters of an
        ASCII log between ``#`` and ``*``.

    Returns
    -------
    int
        The CRC as an unsigned 32-bit integer (little-endian after a binary frame, eight hex
        digits after ``*`` in ASCII).
    """
    return int(ne.calculate_crc(bytes(data)))


def encode_message(
    name: str,
    fields: Mapping[str, Any],
    *,
    gps_week: int,
    tow_s: float,
    fmt: str = "binary",
    time_status: str = "FINESTEERING",
    port: int = 0x20,
    sequence: int = 0,
    idle_time: int = 0,
    receiver_status: int = 0,
    sw_version: int = 0,
    msg_def_crc: int | None = None,
    message_type_bits: int = 0,
) -> bytes:
    """Encode one log with EDIE.

    Parameters
    ----------
    name : str
        Log name, e.g. ``"BESTPOS"``.
    fields : Mapping[str, Any]
        Body fields, by EDIE's names or the canonical names of
        :data:`datas.drivers._novatel_fields.FIELD_NAMES`; enums as members or names
        (``"SOL_COMPUTED"``). Fields left out are zero.
    gps_week : int
        Header GPS week (full week).
    tow_s : float
        Header seconds of week (kept to the millisecond).
    fmt : {"binary", "ascii", "abbrev"}
        Binary (``...B``), ASCII (``#...A``) or abbreviated ASCII.
    time_status : str
        Header time status name (``"FINESTEERING"``, ``"COARSE"``, ``"UNKNOWN"``...).
    port : int
        Header port address byte (0x20 COM1, 0x40 COM2, 0x60 COM3).
    sequence, idle_time, receiver_status, sw_version : int
        The other header fields, as in the binary header (idle time in half percent).
    msg_def_crc : int, optional
        Header message-definition CRC. By default EDIE's latest definition of `name`; a value
        naming another of EDIE's definitions selects it; any other value is written as is.
    message_type_bits : int
        Bits 0-4 of the binary header's message-type byte: reserved on OEM4 (the OEMV logs here
        hold 2 in them), the antenna on OEM7. Binary only: EDIE names ASCII logs after them.

    Returns
    -------
    bytes
        The frame, with its CRC (and CR LF for the ASCII forms).

    Raises
    ------
    ValueError
        If `name`, `fmt`, `time_status`, a field name or an enum name is unknown.
    """
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {_FORMATS}, got {fmt!r}")
    cls, patch_crc = _message_class(name, msg_def_crc)
    try:
        tstat = ne.TIME_STATUS[time_status]
    except KeyError:
        raise ValueError(f"unknown time status {time_status!r}") from None
    if not 0 <= int(gps_week) <= 0xFFFF:
        raise ValueError(f"gps_week must fit 16 bits, got {gps_week!r}")
    bits = int(message_type_bits) & 0x1F if fmt == "binary" else 0
    header = oem.Header(
        message_type=oem.MessageType(bits),
        port_address=int(port),
        sequence=int(sequence),
        idle_time=int(idle_time),
        time_status=tstat,
        week=int(gps_week),
        milliseconds=float(round(tow_s * 1000.0)),
        receiver_status=int(receiver_status),
        receiver_sw_version=int(sw_version),
    )
    blank = cls(header=header)
    names = set(blank.get_field_names())
    kwargs: dict[str, Any] = {}
    for key, value in fields.items():
        edie_key = key if key in names else _canonical_to_edie(key, names)
        if edie_key is None:
            raise ValueError(f"{name} has no field {key!r}; it has {sorted(names)}")
        if edie_key.endswith("_length") and edie_key[: -len("_length")] in names:
            continue  # an array's length: EDIE sets it from the array
        kwargs[edie_key] = _as_field_value(blank, edie_key, value, name)
    _build_arrays(cls, kwargs)
    msg = cls(header=header, **kwargs)
    if fmt == "binary":
        frame = bytes(msg.to_binary().message)
        if patch_crc is not None:
            frame = _patch_binary_msg_def_crc(frame, patch_crc)
    elif fmt == "ascii":
        frame = bytes(msg.to_ascii().message)
        if patch_crc is not None:
            frame = _patch_ascii_msg_def_crc(frame, patch_crc)
    else:
        frame = bytes(msg.to_abbrev_ascii().message)
    return frame


def encode_bestpos(
    gps_week: int,
    tow_s: float,
    lat_deg: float,
    lon_deg: float,
    height_m: float,
    sigma_lat_m: float,
    sigma_lon_m: float,
    sigma_height_m: float,
    solution_status: str = "SOL_COMPUTED",
    position_type: str = "SINGLE",
    num_sats: int = 0,
    *,
    undulation_m: float = 0.0,
    num_tracked: int | None = None,
    datum: str = "WGS84",
    fields: Mapping[str, Any] | None = None,
    **header: Any,
) -> bytes:
    """A BESTPOS frame from ``GnssPosition`` quantities.

    Parameters
    ----------
    gps_week : int
        GPS week.
    tow_s : float
        Seconds of week, s.
    lat_deg, lon_deg : float
        Latitude and longitude, degrees.
    height_m : float
        Ellipsoidal height, m; the log's ``hgt`` is ``height_m - undulation_m`` (above MSL).
    sigma_lat_m, sigma_lon_m, sigma_height_m : float
        Standard deviations north, east, up, m.
    solution_status : str
        ``SolStatus`` name (``"SOL_COMPUTED"``, ``"INSUFFICIENT_OBS"``...).
    position_type : str
        ``SolType`` name (``"SINGLE"``, ``"PSRDIFF"``, ``"NARROW_INT"``...).
    num_sats : int
        Satellites in the solution.
    undulation_m : float
        Geoid above ellipsoid, m (a float32 in the log).
    num_tracked : int, optional
        Satellites tracked; `num_sats` by default.
    datum : str
        ``Datum`` name.
    fields : Mapping, optional
        Any other body field (``base_id``, ``diff_age``, ``ext_sol_stat``...), EDIE or canonical
        names; they override the arguments above.
    **header
        Header arguments of :func:`encode_message` (``fmt``, ``time_status``, ``port``,
        ``idle_time``, ``receiver_status``, ``sw_version``, ``msg_def_crc``...).

    Returns
    -------
    bytes
        The frame (binary by default).

    Examples
    --------
    >>> frame = encode_bestpos(1761, 317655.0, 32.6, -85.3, 170.0, 1.2, 1.1, 2.4, num_sats=9)
    >>> frame[:3].hex(), len(frame)
    ('aa4412', 104)
    """
    body: dict[str, Any] = {
        "solution_status": solution_status,
        "position_type": position_type,
        "lat": float(lat_deg),
        "lon": float(lon_deg),
        "hgt": float(height_m) - float(undulation_m),
        "undulation": float(undulation_m),
        "datum": datum,
        "sigma_lat": float(sigma_lat_m),
        "sigma_lon": float(sigma_lon_m),
        "sigma_hgt": float(sigma_height_m),
        "num_tracked": int(num_sats if num_tracked is None else num_tracked),
        "num_used": int(num_sats),
    }
    body.update(fields or {})
    return encode_message("BESTPOS", body, gps_week=gps_week, tow_s=tow_s, **header)


def encode_bestxyz_ecef(
    gps_week: int,
    tow_s: float,
    x_m: float,
    y_m: float,
    z_m: float,
    sigma_x_m: float,
    sigma_y_m: float,
    sigma_z_m: float,
    solution_status: str = "SOL_COMPUTED",
    position_type: str = "SINGLE",
    num_sats: int = 0,
    *,
    num_tracked: int | None = None,
    fields: Mapping[str, Any] | None = None,
    **header: Any,
) -> bytes:
    """A BESTXYZ frame from an ECEF position (WGS84, m) and its X, Y, Z sigmas.

    The velocity half of the log is zero with status ``SOL_COMPUTED``, type `position_type`,
    unless `fields` gives it (``vx``, ``vy``, ``vz``, ``sigma_vx``..., ``vel_status``).
    Other parameters as in :func:`encode_bestpos`.

    Returns
    -------
    bytes
        The frame (binary by default).
    """
    body: dict[str, Any] = {
        "solution_status": solution_status,
        "position_type": position_type,
        "x": float(x_m),
        "y": float(y_m),
        "z": float(z_m),
        "sigma_x": float(sigma_x_m),
        "sigma_y": float(sigma_y_m),
        "sigma_z": float(sigma_z_m),
        "vel_status": "SOL_COMPUTED",
        "vel_type": position_type,
        "num_tracked": int(num_sats if num_tracked is None else num_tracked),
        "num_used": int(num_sats),
    }
    body.update(fields or {})
    return encode_message("BESTXYZ", body, gps_week=gps_week, tow_s=tow_s, **header)


def encode_bestxyz(
    gps_week: int,
    tow_s: float,
    lat_deg: float,
    lon_deg: float,
    height_m: float,
    sigma_lat_m: float,
    sigma_lon_m: float,
    sigma_height_m: float,
    solution_status: str = "SOL_COMPUTED",
    position_type: str = "SINGLE",
    num_sats: int = 0,
    **kwargs: Any,
) -> bytes:
    """A BESTXYZ frame from ``GnssPosition`` quantities (geodetic WGS84, ellipsoidal height).

    The position goes to ECEF by :func:`geodetic_to_ecef`; the north/east/up sigmas become
    X/Y/Z sigmas by :func:`ecef_sigmas`. Other parameters as in :func:`encode_bestpos`;
    `kwargs` go to :func:`encode_bestxyz_ecef`.

    Returns
    -------
    bytes
        The frame (binary by default).
    """
    x, y, z = geodetic_to_ecef(lat_deg, lon_deg, height_m)
    sx, sy, sz = ecef_sigmas(lat_deg, lon_deg, sigma_lat_m, sigma_lon_m, sigma_height_m)
    return encode_bestxyz_ecef(
        gps_week, tow_s, x, y, z, sx, sy, sz, solution_status, position_type, num_sats, **kwargs
    )


_WGS84_A = 6_378_137.0  # semi-major axis, m
_WGS84_F = 1.0 / 298.257_223_563  # flattening


def geodetic_to_ecef(lat_deg: float, lon_deg: float, height_m: float) -> tuple[float, float, float]:
    """WGS84 geodetic (ellipsoidal height) to ECEF, closed form (EPSG:4979 to EPSG:4978).

    x = (N + h) cos φ cos λ, y = (N + h) cos φ sin λ, z = (N (1 - e²) + h) sin φ, with
    N = a / sqrt(1 - e² sin² φ). The same as pyproj's transformation, without building one
    per frame.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Latitude and longitude, degrees.
    height_m : float
        Ellipsoidal height, m.

    Returns
    -------
    tuple of float
        X, Y, Z, m.
    """
    e2 = _WGS84_F * (2.0 - _WGS84_F)
    phi, lam = math.radians(lat_deg), math.radians(lon_deg)
    sp = math.sin(phi)
    n = _WGS84_A / math.sqrt(1.0 - e2 * sp * sp)
    r = (n + height_m) * math.cos(phi)
    return r * math.cos(lam), r * math.sin(lam), (n * (1.0 - e2) + height_m) * sp


def ecef_sigmas(
    lat_deg: float, lon_deg: float, sigma_n_m: float, sigma_e_m: float, sigma_u_m: float
) -> tuple[float, float, float]:
    """X, Y, Z standard deviations of a north/east/up diagonal covariance.

    C_xyz = Rᵀ diag(σn², σe², σu²) R, with R the rows n, e, u of the local frame in ECEF;
    the log has room for the diagonal only, so the correlations are dropped (and a round trip
    through BESTXYZ gives back σn, σe, σu exactly only on the axes).

    Parameters
    ----------
    lat_deg, lon_deg : float
        Where, degrees.
    sigma_n_m, sigma_e_m, sigma_u_m : float
        Standard deviations north, east, up, m.

    Returns
    -------
    tuple of float
        σx, σy, σz, m.
    """
    phi, lam = math.radians(lat_deg), math.radians(lon_deg)
    sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
    n = (-sp * cl, -sp * sl, cp)
    e = (-sl, cl, 0.0)
    u = (cp * cl, cp * sl, sp)
    vn, ve, vu = sigma_n_m**2, sigma_e_m**2, sigma_u_m**2
    return tuple(  # type: ignore[return-value]
        math.sqrt(n[i] ** 2 * vn + e[i] ** 2 * ve + u[i] ** 2 * vu) for i in range(3)
    )


# --------------------------------------------------------------------------------------------


def _message_class(name: str, msg_def_crc: int | None) -> tuple[Any, int | None]:
    """EDIE's class for `name` (and the CRC to write if no class has it)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"not a log name: {name!r}")
    latest = getattr(_messages, name, None)
    if latest is None or not isinstance(latest, type):
        raise ValueError(f"EDIE has no definition of log {name!r}")
    if msg_def_crc is None:
        return latest, None
    crc = int(msg_def_crc) & 0xFFFF
    exact = getattr(_messages, f"{name}_{crc:04X}", None)
    if isinstance(exact, type):
        return exact, None
    return latest, crc


def _canonical_to_edie(key: str, names: set[str]) -> str | None:
    return edie_name(key, names) if key in FIELD_NAMES else None


def _as_field_value(blank: Any, key: str, value: Any, name: str) -> Any:
    """`value` as the field wants it: an enum member for an enum field given by name."""
    current = getattr(blank, key)
    if isinstance(current, Enum) and not isinstance(value, Enum):
        enum_cls = type(current)
        if isinstance(value, str):
            try:
                return enum_cls[value]
            except KeyError:
                raise ValueError(
                    f"{name}.{key}: {value!r} is not a {enum_cls.__name__} name"
                ) from None
        return enum_cls(int(value))
    return value


def _build_arrays(cls: type, kwargs: dict[str, Any]) -> None:
    """Turn lists of dicts (decoded field arrays) into EDIE's field objects, in place."""
    name, _, crc_hex = cls.__name__.rpartition("_")
    try:
        crc = int(crc_hex, 16)
    except ValueError:
        name, crc = cls.__name__, None
    for key, value in kwargs.items():
        if isinstance(value, list) and value and isinstance(value[0], Mapping):
            kwargs[key] = _field_array(name, [key], value, crc)


def _field_array(
    name: str, path: list[str], items: list[Mapping[str, Any]], crc: int | None
) -> list[Any]:
    db = get_builtin_database()
    element = db.get_field_type(name, path if len(path) > 1 else path[0], crc)
    blank = element()
    out = []
    for item in items:
        values = {}
        for key, value in item.items():
            if key.endswith("_length") and key[: -len("_length")] in item:
                continue
            if isinstance(value, list) and value and isinstance(value[0], Mapping):
                value = _field_array(name, [*path, key], value, crc)
            values[key] = _as_field_value(blank, key, value, name)
        out.append(element(**values))
    return out


def _patch_binary_msg_def_crc(frame: bytes, crc: int) -> bytes:
    out = bytearray(frame)
    struct.pack_into("<H", out, _MSG_DEF_CRC_OFFSET, crc)
    struct.pack_into("<I", out, len(out) - 4, novatel_crc32(bytes(out[:-4])))
    return bytes(out)


def _patch_ascii_msg_def_crc(frame: bytes, crc: int) -> bytes:
    star = frame.rindex(b"*")
    header, _, body = frame[1:star].partition(b";")
    parts = header.split(b",")
    parts[8] = b"%04x" % crc  # NAME,port,seq,idle,time status,week,seconds,rx status,CRC,sw
    text = b",".join(parts) + b";" + body
    return b"#" + text + b"*%08x\r\n" % novatel_crc32(text)

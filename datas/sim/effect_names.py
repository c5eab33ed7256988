"""The baseline page's effect ids and parameter names, mapped onto :class:`Effects`.

The page's last table (``baseline-model.md``, "What the diagnosis may add") names each effect by
an id and its parameters by short names in the page's units (``sigma_theta`` in degrees,
``tau`` and ``offset`` in seconds, ``sigma`` in metres...). :class:`Effects` names its fields
``<id>_<parameter>`` with a unit suffix where one helps (``wind_direction_meander_tau_s``).
This module is the one place that maps one onto the other, for ``datas sim --effect`` and for
the diagnosis.

Example
-------
>>> e = effects_from_page_params({"wind_direction_meander": {"sigma_theta": 10, "tau": 120}})
>>> e.wind_direction_meander_sigma_theta_deg, e.wind_direction_meander_tau_s
(10.0, 120.0)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields

from datas.errors import ConfigError
from datas.sim.config import EFFECT_IDS, EFFECT_PARAMETERS, Effects

__all__ = [
    "PAGE_PARAMETERS",
    "effects_from_page_params",
    "page_params_from_effects",
    "parse_effect_option",
    "format_page_params",
]

#: {effect id: {page parameter name: Effects field}}, in the page's order ("none": no parameter).
PAGE_PARAMETERS: dict[str, dict[str, str]] = {
    "vertical_gusts": {"sigma_w": "vertical_gusts_sigma_w", "L_w": "vertical_gusts_L_w"},
    "wind_direction_meander": {
        "sigma_theta": "wind_direction_meander_sigma_theta_deg",
        "tau": "wind_direction_meander_tau_s",
    },
    "lateral_forcing": {"gain": "lateral_forcing_gain"},
    "turbulence_intensity": {"ratio": "turbulence_intensity_ratio"},
    "turbulence_length_scale": {"ratio": "turbulence_length_scale_ratio"},
    "wind_shear": {"m": "wind_shear_m"},
    "drag_coefficient": {"C_D": "drag_coefficient_C_D"},
    "tether_stiffness": {"EA": "tether_stiffness_EA"},
    "added_mass": {"C_a": "added_mass_C_a"},
    "tension_time_offset": {"offset": "tension_time_offset_s"},
    "position_noise": {"sigma": "position_noise_sigma_m"},
    "none": {},
}

# The table above must cover exactly the fields config.py declares for each id.
assert tuple(PAGE_PARAMETERS) == EFFECT_IDS
assert all(tuple(PAGE_PARAMETERS[k].values()) == EFFECT_PARAMETERS[k] for k in EFFECT_IDS)


def _valid_ids() -> str:
    return ", ".join(EFFECT_IDS)


def _valid_params(effect_id: str) -> str:
    names = PAGE_PARAMETERS[effect_id]
    return ", ".join(names) if names else "none"


def _number(effect_id: str, name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"effect {effect_id}: {name} must be a number, got {value!r}")
    return float(value)


def effects_from_page_params(
    mapping: Mapping[str, Mapping[str, float]], base: Effects | None = None
) -> Effects:
    """:class:`Effects` from the page's ids and parameter names.

    Parameters
    ----------
    mapping : dict
        ``{effect id: {page parameter name: value}}`` in the page's units, e.g.
        ``{"vertical_gusts": {"sigma_w": 0.5, "L_w": 20}, "lateral_forcing": {"gain": 2}}``.
        Parameters not given keep their value in ``base``; ``"none"`` takes no parameter.
    base : Effects, optional
        Starting point (default: the baseline, every effect off).

    Returns
    -------
    Effects

    Raises
    ------
    ConfigError
        An unknown id or parameter (the message lists the valid ones), or a value that
        :class:`Effects` rejects.
    """
    kw: dict[str, float] = {}
    for effect_id, params in mapping.items():
        if effect_id not in PAGE_PARAMETERS:
            raise ConfigError(f"unknown effect {effect_id!r}; valid ids: {_valid_ids()}")
        names = PAGE_PARAMETERS[effect_id]
        for name, value in params.items():
            if name not in names:
                raise ConfigError(
                    f"effect {effect_id} has no parameter {name!r}; "
                    f"valid: {_valid_params(effect_id)}"
                )
            kw[names[name]] = _number(effect_id, name, value)
    start = Effects() if base is None else base
    values = {f.name: getattr(start, f.name) for f in fields(Effects)}
    values.update(kw)
    try:
        return Effects(**values)
    except ConfigError as exc:
        given = format_page_params(mapping)
        raise ConfigError(f"effects {given}: {exc}") from None


def page_params_from_effects(
    effects: Effects, active_only: bool = True
) -> dict[str, dict[str, float]]:
    """The inverse of :func:`effects_from_page_params`.

    Parameters
    ----------
    effects : Effects
    active_only : bool
        Only the effects :meth:`Effects.active` names (each with all its parameters); with
        False every id but ``"none"``, baseline values included (``None`` fields, "the
        params' value", are left out), so that the round trip is exact.

    Returns
    -------
    dict
        ``{effect id: {page parameter name: value}}``.
    """
    ids = effects.active() if active_only else tuple(k for k in EFFECT_IDS if k != "none")
    out: dict[str, dict[str, float]] = {}
    for effect_id in ids:
        params = {
            name: float(getattr(effects, field))
            for name, field in PAGE_PARAMETERS[effect_id].items()
            if getattr(effects, field) is not None
        }
        if params:
            out[effect_id] = params
    return out


def parse_effect_option(text: str) -> tuple[str, dict[str, float]]:
    """One ``--effect`` value, ``ID:param=value[,param=value...]`` (``none`` alone).

    Returns
    -------
    effect_id : str
    params : dict
        Page parameter names to values.

    Raises
    ------
    ConfigError
        Bad syntax, an unknown id or parameter, or a value that is not a number.
    """
    head, sep, tail = text.strip().partition(":")
    effect_id = head.strip()
    if effect_id not in PAGE_PARAMETERS:
        raise ConfigError(
            f"--effect {text!r}: unknown effect {effect_id!r}; valid ids: {_valid_ids()}"
        )
    names = PAGE_PARAMETERS[effect_id]
    params: dict[str, float] = {}
    items = [p.strip() for p in tail.split(",") if p.strip()] if sep else []
    if not items and names:
        raise ConfigError(
            f"--effect {text!r}: give {effect_id}:PARAM=VALUE[,PARAM=VALUE]; "
            f"parameters: {_valid_params(effect_id)}"
        )
    for item in items:
        name, eq, value = (s.strip() for s in item.partition("="))
        if name not in names:
            raise ConfigError(
                f"--effect {text!r}: effect {effect_id} has no parameter {name!r}; "
                f"valid: {_valid_params(effect_id)}"
            )
        try:
            if not eq:
                raise ValueError
            params[name] = float(value)
        except ValueError:
            raise ConfigError(
                f"--effect {text!r}: {effect_id}:{name} needs a number, as {name}=VALUE"
            ) from None
    return effect_id, params


def format_page_params(mapping: Mapping[str, Mapping[str, float]]) -> str:
    """``id:param=value,...; id:...`` (the ``--effect`` syntax), or ``"none"``."""
    parts = []
    for effect_id, params in mapping.items():
        kv = ",".join(f"{k}={v:g}" for k, v in params.items())
        parts.append(f"{effect_id}:{kv}" if kv else effect_id)
    return "; ".join(parts) if parts else "none"

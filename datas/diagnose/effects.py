"""The candidate missing physics: the effects of baseline-model.md's last table.

Each effect has the page's id and parameter names (in the page's units), the baseline
value of each parameter, and how the diagnosis moves it: a secant step for signatures
(common random numbers), in a coordinate in which the summaries respond about linearly.
Effects that enter as a variance (gusts, meander, position noise) have zero derivative
at zero, so they are stepped in their variance (diagnosis-notes.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["EffectSpec", "EFFECTS", "effect", "ordered_ids"]


@dataclass(frozen=True)
class EffectSpec:
    """How one candidate effect is parameterised, stepped and bounded.

    ``primary`` is the parameter the diagnosis fits; ``coordinate`` says how the fitted
    scalar ``a`` maps onto it: ``"linear"``: primary = base + a; ``"variance"``:
    primary = sqrt(base^2 + a) (a is a change of variance); ``"log"``:
    primary = base exp(a). ``step`` is the secant step in ``a``; ``secondary`` are the
    other parameters with the values used while the effect is on; the fit holds them, and
    the stated uncertainty of the primary allows for each over its ``held_range``.
    """

    id: str
    primary: str
    baseline: float
    coordinate: str
    step: float
    a_bounds: tuple[float, float]
    secondary: dict[str, float] = field(default_factory=dict)
    physics: str = ""
    #: the least value the primary may take (the shear exponent: 0), whatever the baseline
    floor: float | None = None
    #: each held secondary parameter's plausible range (log-uniform about its held value),
    #: over which the stated uncertainty of the primary is marginalised
    held_range: dict[str, tuple[float, float]] = field(default_factory=dict)

    def bounds(self, baseline: float | None = None) -> tuple[float, float]:
        """``a_bounds``, narrowed where the baseline would put the primary below ``floor``
        (a flight's own shear exponent is the baseline of ``wind_shear``)."""
        lo, hi = self.a_bounds
        if self.floor is not None:
            lo = min(max(lo, self.coordinate_of(self.floor, baseline)), hi)
        return lo, hi

    def value(self, a: float, baseline: float | None = None) -> float:
        """The primary parameter's value at coordinate ``a``."""
        b = self.baseline if baseline is None else baseline
        if self.coordinate == "linear":
            return b + a
        if self.coordinate == "variance":
            return math.sqrt(max(b * b + a, 0.0))
        if self.coordinate == "log":
            return b * math.exp(a)
        raise ValueError(f"unknown coordinate {self.coordinate!r}")

    def coordinate_of(self, value: float, baseline: float | None = None) -> float:
        """Inverse of :meth:`value`."""
        b = self.baseline if baseline is None else baseline
        if self.coordinate == "linear":
            return value - b
        if self.coordinate == "variance":
            return value * value - b * b
        return math.log(value / b)

    def params(self, a: float, baseline: float | None = None) -> dict[str, float]:
        """All parameters of the effect at coordinate ``a`` (page names and units)."""
        out = {self.primary: self.value(a, baseline)}
        out.update(self.secondary)
        return out


EFFECTS: dict[str, EffectSpec] = {
    e.id: e
    for e in (
        EffectSpec(
            "vertical_gusts",
            "sigma_w",
            0.0,
            "variance",
            0.36,
            (0.0, 9.0),
            secondary={"L_w": 20.0},
            held_range={"L_w": (10.0, 40.0)},  # about the aerostat's height (15-45 m)
            physics="vertical gusts w' at the aerostat, which the cup anemometers do not "
            "record: they heave the aerostat and load the tether in spikes",
        ),
        EffectSpec(
            "wind_direction_meander",
            "sigma_theta",
            0.0,
            "variance",
            150.0,
            (0.0, 3600.0),
            secondary={"tau": 120.0},
            held_range={"tau": (60.0, 240.0)},
            physics="a slowly wandering mean wind direction, which swings the blown-down "
            "aerostat sideways and along the wind at low frequency",
        ),
        EffectSpec(
            "lateral_forcing",
            "gain",
            1.0,
            "linear",
            0.5,
            (-0.9, 4.0),
            physics="a movement-induced lateral (vortex) force stronger or weaker than "
            "Govardhan & Williamson's, driving the transverse pendulum mode",
        ),
        EffectSpec(
            "turbulence_intensity",
            "ratio",
            1.0,
            "linear",
            0.3,
            (-0.8, 2.0),
            physics="more (or less) turbulence at the aerostat's height than the 10 m "
            "intensity implies",
        ),
        EffectSpec(
            "turbulence_length_scale",
            "ratio",
            1.0,
            "log",
            0.5,
            (-1.6, 1.6),
            physics="gusts of another size at the aerostat than ESDU's length scale",
        ),
        EffectSpec(
            "wind_shear",
            "m",
            0.11,
            "linear",
            0.06,
            (-0.2, 0.4),
            physics="a different wind profile above the anemometer tower than the power law "
            "fitted to 3, 5 and 10 m",
            floor=0.0,
        ),
        EffectSpec(
            "drag_coefficient",
            "C_D",
            0.56,
            "linear",
            0.1,
            (-0.4, 0.8),
            physics="a different drag coefficient of the tethered sphere",
        ),
        EffectSpec(
            "tether_stiffness",
            "EA",
            6.55e4,
            "log",
            -0.7,
            (-3.0, 1.5),
            physics="a different axial stiffness of the tether (its axial spring mode)",
        ),
        EffectSpec(
            "added_mass",
            "C_a",
            0.5,
            "linear",
            0.4,
            (-0.45, 2.0),
            physics="a different added mass of the sphere, which moves the natural frequencies",
        ),
        EffectSpec(
            "tension_time_offset",
            "offset",
            0.0,
            "linear",
            0.2,
            (-2.0, 2.0),
            physics="load-cell time stamps late or early against the GPS positions",
        ),
        EffectSpec(
            "position_noise",
            "sigma",
            0.02,
            "variance",
            0.01,
            (-0.0004, 0.25),
            physics="more white noise in the DGPS positions than their stated 2 cm",
        ),
    )
}


def effect(effect_id: str) -> EffectSpec:
    """The spec of ``effect_id``, or a KeyError naming the known ids."""
    try:
        return EFFECTS[effect_id]
    except KeyError:
        raise KeyError(f"unknown effect {effect_id!r}; known: {', '.join(EFFECTS)}") from None


def ordered_ids() -> list[str]:
    return list(EFFECTS)

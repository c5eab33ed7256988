"""The paper itself as a recording: Flight 9's Table 4 moments (`datas diagnose --paper`).

Table 4 gives, per tether length, the mean and standard deviation of the aerostat's
position in the wind frame, the mean tether angle, and the tension's mean and standard
deviation. Those are the statistics compared; the other summaries (spectra, coherences)
have no recorded counterpart. The paper's positions are the GPS antenna's relative to the
winch; as the flight-file contract reads positions, the CG is taken 1.23 m above it.

The experiment's sigma_z at 45 m is printed as 6.22 m in Table 4 but 2.49 m in Table 2,
whose positions Table 4 otherwise repeats (paper-data.toml); 2.49 is used unless asked.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from datas.errors import ConfigError

__all__ = ["PaperCase", "paper_data_path", "load_paper_case"]

#: Flight 9's conditions (Table 1; shear exponent from Section III A).
FLIGHT9 = {"U_ref": 4.55, "I": 0.22, "m": 0.11, "direction_deg": 76.95}


def paper_data_path() -> Path:
    """``paper-data.toml`` in ``../shared/paper`` beside the repository."""
    root = Path(__file__).resolve().parents[2]
    return root.parent / "shared" / "paper" / "paper-data.toml"


@dataclass(frozen=True)
class PaperCase:
    """The recorded statistics (summary keys) and the conditions to simulate."""

    recorded: pd.Series
    lengths_m: tuple[float, ...]
    duration_s: float
    conditions: dict[str, float]
    notes: tuple[str, ...]


def load_paper_case(
    path: Path | None = None, sigma_z_45_as_printed: bool = False, antenna_to_cg_m: float = -1.23
) -> PaperCase:
    """Flight 9's Table 4 experiment column as a recording of summary statistics."""
    p = path or paper_data_path()
    if not p.exists():
        raise ConfigError(
            f"{p}: paper-data.toml not found (expected ../shared/paper beside the repo)"
        )
    data = tomllib.loads(p.read_text())
    exp = data["table4_flight9"]["exp"]
    rows: dict[str, float] = {}
    notes = [
        "Table 4's positions are the GPS antenna's; the CG is taken 1.23 m above (contract), "
        "and the mean angle is converted to that CG (tan theta scaled by z / (z + 1.23)).",
        "Table 4's mean y is left out: it depends on the vane's direction error, which a "
        "table of moments does not give.",
    ]
    lengths = []
    for name, v in exp.items():
        L = float(name.removeprefix("L"))
        lengths.append(L)
        sz = v["sz"]
        if L == 45.0 and not sigma_z_45_as_printed:
            sz = data["table2_flight9"]["L45"]["sz"]
            notes.append(
                f"sigma_z at 45 m: {sz} m from Table 2, not Table 4's printed "
                f"{v['sz']} m (a probable transcription error, paper-data.toml)."
            )
        k = f"{L:g}m"
        rows[f"{k}/x/mean_m"] = v["x"]
        rows[f"{k}/z/mean_m"] = v["z"] - antenna_to_cg_m
        rows[f"{k}/x/log_sigma"] = math.log10(v["sx"])
        rows[f"{k}/y/log_sigma"] = math.log10(v["sy"])
        rows[f"{k}/z/log_sigma"] = math.log10(sz)
        # the angle seen from the CG 1.23 m above the antenna: tan scales by z / (z + 1.23)
        z_cg = v["z"] - antenna_to_cg_m
        rows[f"{k}/geometry/mean_angle_rad"] = math.atan(math.tan(v["theta_rad"]) * v["z"] / z_cg)
        rows[f"{k}/tension/mean_n"] = v["t_n"]
        rows[f"{k}/tension/log_sigma"] = math.log10(v["st_n"])
    flight = next(f for f in data["flights"] if f["id"] == 9)
    cond = {
        "U_ref": flight["u10_mps"],
        "I": flight["intensity"],
        "m": flight.get("shear_exponent", 0.11),
        "direction_deg": flight["direction_deg"],
    }
    return PaperCase(pd.Series(rows), tuple(sorted(lengths)), 600.0, cond, tuple(notes))

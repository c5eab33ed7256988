"""Flight 9 against the paper's Table 4 and the baseline page (``datas validate --paper``).

:func:`validate_paper` simulates Flight 9 (U_ref 4.55 m/s, I 0.22, m 0.11) at 15, 30 and 45 m,
``minutes`` per segment after the 120 s start, one segment per (seed, length) on a process
pool, and sets the ensemble beside three columns per length: the paper's experiment
(Table 4, Exp.), the paper's simulation (Table 4, Sim.) and the baseline page's reference
figures (mean and spread across 8 seeds). Ours is judged against the page only, with the
page's tolerances: ensemble means of the mean statistics (x, z, theta, T) within 3 %, of the
standard deviations (sigma_x, sigma_y, sigma_z, sigma_T) within 10 %.

The paper's own simulation differs from the page in the mean blow-down; :class:`BlowDown`
recomputes the page's explanation (a static drag balance) so that the output can say why.

Sources: ``paper-data.toml`` and ``baseline-model.md`` in ``../shared`` beside the repository
when present (their tables parsed), otherwise the same figures built in here.
Nothing here prints; :func:`datas.sim.cli.run_validate_paper` does.
"""

from __future__ import annotations

import math
import re
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from datas.errors import ConfigError, DatasError
from datas.sim import kernels as kn
from datas.sim.config import SimConfig, flight9, resolve
from datas.sim.reference_check import MEAN_TOL, PAGE_FLIGHT9, STD_TOL
from datas.sim.run import simulate_segment
from datas.sim.stats import STAT_NAMES, SegmentStats, segment_stats

__all__ = [
    "TABLE4_STATS",
    "PAPER_TABLE4",
    "PAPER_TABLE2",
    "PaperValidationError",
    "Cell",
    "BlowDown",
    "PaperValidation",
    "shared_path",
    "load_page_reference",
    "load_paper_tables",
    "blow_down",
    "validate_paper",
    "format_value",
]

LENGTHS: tuple[int, ...] = (15, 30, 45)
SPINUP_S = 120.0  # the page's start, dropped

#: Table 4's rows in its order (our statistic names; A_star restates sigma_y, eq. 4).
TABLE4_STATS: tuple[str, ...] = (
    "x",
    "y",
    "z",
    "sigma_x",
    "sigma_y",
    "sigma_z",
    "A_star",
    "theta",
    "T",
    "sigma_T",
)
_TOML_KEYS = {
    "x": "x",
    "y": "y",
    "z": "z",
    "sx": "sigma_x",
    "sy": "sigma_y",
    "sz": "sigma_z",
    "a_star": "A_star",
    "theta_rad": "theta",
    "t_n": "T",
    "st_n": "sigma_T",
}

#: Table 4 of the paper, Flight 9 (paper-data.toml [table4_flight9]): {"exp"|"sim": {L: {stat}}}.
PAPER_TABLE4: dict[str, dict[int, dict[str, float]]] = {
    "exp": {
        15: dict(
            x=-6.6,
            y=0.09,
            z=16.34,
            sigma_x=2.71,
            sigma_y=4.31,
            sigma_z=1.53,
            A_star=1.8,
            theta=0.44,
            T=164.1,
            sigma_T=40.06,
        ),
        30: dict(
            x=-13.35,
            y=0.09,
            z=29.26,
            sigma_x=5.02,
            sigma_y=6.72,
            sigma_z=2.83,
            A_star=2.72,
            theta=0.47,
            T=180.0,
            sigma_T=48.0,
        ),
        45: dict(
            x=-21.6,
            y=-0.39,
            z=40.81,
            sigma_x=7.51,
            sigma_y=9.19,
            sigma_z=6.22,
            A_star=3.71,
            theta=0.51,
            T=169.5,
            sigma_T=38.48,
        ),
    },
    "sim": {
        15: dict(
            x=-7.91,
            y=0.33,
            z=16.39,
            sigma_x=2.61,
            sigma_y=3.07,
            sigma_z=1.23,
            A_star=1.24,
            theta=0.41,
            T=153.4,
            sigma_T=23.3,
        ),
        30: dict(
            x=-14.48,
            y=0.69,
            z=29.17,
            sigma_x=4.41,
            sigma_y=4.63,
            sigma_z=2.29,
            A_star=1.89,
            theta=0.44,
            T=153.03,
            sigma_T=22.45,
        ),
        45: dict(
            x=-23.82,
            y=1.21,
            z=41.81,
            sigma_x=4.46,
            sigma_y=5.91,
            sigma_z=2.49,
            A_star=2.44,
            theta=0.47,
            T=154.3,
            sigma_T=19.53,
        ),
    },
}
#: Table 2, Flight 9: mean height z (m) and mean tether angle alpha (rad) per length.
PAPER_TABLE2: dict[int, dict[str, float]] = {
    15: {"z": 16.34, "sz": 1.53, "alpha_rad": 0.45},
    30: {"z": 29.26, "sz": 2.83, "alpha_rad": 0.47},
    45: {"z": 40.81, "sz": 2.49, "alpha_rad": 0.52},
}


class PaperValidationError(DatasError):
    """Our Flight 9 ensemble is outside the baseline page's tolerances somewhere."""


def shared_path(*parts: str) -> Path:
    """A path in ``../shared`` beside the repository (``shared_path("docs", "x.md")``)."""
    return Path(__file__).resolve().parents[2].parent.joinpath("shared", *parts)


_ROW = re.compile(r"^\|\s*(\d+)\s*\|(.*)\|\s*$")
_CELL = re.compile(r"^\s*(-?[\d.]+)\s*\(\s*([\d.]+)\s*\)\s*$")


def load_page_reference(
    path: Path | None = None,
) -> tuple[dict[int, dict[str, tuple[float, float]]], str]:
    """The page's Flight 9 table ``{L: {stat: (mean, sd across seeds)}}`` and its source.

    Parsed from ``baseline-model.md`` when the file is there and its table has the expected
    header; otherwise the figures of :data:`datas.sim.reference_check.PAGE_FLIGHT9` (the same
    table, copied from the page).
    """
    p = shared_path("docs", "baseline-model.md") if path is None else path
    builtin = {L: dict(v) for L, v in PAGE_FLIGHT9.items()}
    if not p.is_file():
        return builtin, "built in (datas.sim.reference_check, from baseline-model.md)"
    lines = p.read_text(encoding="utf-8").splitlines()
    header = next((i for i, ln in enumerate(lines) if ln.strip().startswith("| L (m) |")), None)
    if header is None:
        return builtin, f"built in ({p}: no Flight 9 table found)"
    names = [re.sub(r"\s*\(.*\)$", "", c.strip()) for c in lines[header].strip("| ").split("|")]
    if names[1:] != list(STAT_NAMES):
        return builtin, f"built in ({p}: unexpected columns {names[1:]})"
    out: dict[int, dict[str, tuple[float, float]]] = {}
    for ln in lines[header + 2 :]:
        m = _ROW.match(ln.strip())
        if not m:
            break
        cells = [_CELL.match(c) for c in m.group(2).split("|")]
        if len(cells) != len(STAT_NAMES) or not all(cells):
            return builtin, f"built in ({p}: cannot read the row {ln.strip()!r})"
        out[int(m.group(1))] = {
            nm: (float(c.group(1)), float(c.group(2)))  # type: ignore[union-attr]
            for nm, c in zip(STAT_NAMES, cells, strict=True)
        }
    if set(out) != set(LENGTHS):
        return builtin, f"built in ({p}: lengths {sorted(out)})"
    return out, str(p)


def load_paper_tables(
    path: Path | None = None,
) -> tuple[dict[str, dict[int, dict[str, float]]], dict[int, dict[str, float]], str]:
    """Tables 4 and 2 of the paper for Flight 9, and their source.

    From ``paper-data.toml`` when present, else :data:`PAPER_TABLE4` and :data:`PAPER_TABLE2`.
    """
    p = shared_path("paper", "paper-data.toml") if path is None else path
    if not p.is_file():
        return PAPER_TABLE4, PAPER_TABLE2, "built in (from paper-data.toml)"
    data = tomllib.loads(p.read_text(encoding="utf-8"))
    try:
        t4 = {
            col: {
                int(key[1:]): {_TOML_KEYS[k]: float(v) for k, v in row.items()}
                for key, row in data["table4_flight9"][col].items()
            }
            for col in ("exp", "sim")
        }
        t2 = {
            int(key[1:]): {k: float(row[k]) for k in ("z", "sz", "alpha_rad")}
            for key, row in data["table2_flight9"].items()
        }
    except (KeyError, ValueError) as exc:
        raise ConfigError(f"{p}: cannot read Tables 2 and 4 of Flight 9 ({exc})") from None
    return t4, t2, str(p)


@dataclass(frozen=True)
class Cell:
    """One statistic at one length: the three references and ours.

    ``rel_diff`` is (ours - page) / |page| of the ensemble means; ``passed`` is None where
    the page gives no figure (y, A*).
    """

    L: int
    stat: str
    paper_exp: float | None
    paper_sim: float | None
    page_mean: float | None
    page_sd: float | None
    ours_mean: float
    ours_sd: float
    rel_diff: float | None
    tol: float | None
    passed: bool | None


@dataclass(frozen=True)
class BlowDown:
    """The page's static explanation of the paper's smaller simulated blow-down (at L m).

    The mean drag at the aerostat with the page's C_D, ``0.5 rho A C_D (U(z)^2 + sigma_u^2)``
    (the mean of the square of the turbulent wind), and ``tan(theta) = drag / F_L``, against
    the angle of the paper's simulation; Flight 9's quasi-static C_D from Table 2's angles
    (eqs. 2-3: ``F_D = F_L tan(alpha)``, ``C_D = F_D / (0.5 rho A U(z)^2)``).
    """

    L: int
    z: float
    U_z: float
    sigma_u: float
    C_D: float
    drag_n: float
    tan_theta: float
    page_theta: float
    page_T: float
    paper_theta: float
    paper_T: float
    paper_tan: float
    drag_ratio: float
    implied_C_D: float
    flight9_C_D: dict[int, float]

    @property
    def flight9_C_D_mean(self) -> float:
        return float(np.mean(list(self.flight9_C_D.values())))

    def text(self) -> str:
        """The explanation in a few sentences, with the numbers."""
        cds = ", ".join(f"{v:.2f}" for v in self.flight9_C_D.values())
        return (
            f"Why the paper's simulated blow-down differs from the page's: at {self.L} m the "
            f"paper's simulation has theta {self.paper_theta:.2f} rad and T {self.paper_T:.0f} N "
            f"where the page has {self.page_theta:.2f} rad and {self.page_T:.0f} N. The static "
            f"balance explains it: with C_D = {self.C_D:.2f} and the power-law wind at the "
            f"aerostat ({self.U_z:.1f} m/s at {self.z:.0f} m, sigma_u {self.sigma_u:.2f} m/s) "
            f"the mean drag is {self.drag_n:.0f} N and tan(theta) = {self.tan_theta:.2f}; the "
            f"paper's theta implies tan(theta) = {self.paper_tan:.2f}, "
            f"{100 * (1 - self.drag_ratio):.0f} % less drag (C_D ~ {self.implied_C_D:.2f}). "
            f"The paper does not say what made the difference; Flight 9's own quasi-static "
            f"C_D from Table 2's angles is {self.flight9_C_D_mean:.2f} ({cds} at "
            f"{', '.join(str(k) for k in self.flight9_C_D)} m), below the all-flight 0.56. "
            "This is a finding about the paper, not a defect of the simulator."
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "L_m": self.L,
            "z_m": self.z,
            "U_z_mps": self.U_z,
            "sigma_u_mps": self.sigma_u,
            "C_D": self.C_D,
            "mean_drag_n": self.drag_n,
            "tan_theta_static": self.tan_theta,
            "page_theta_rad": self.page_theta,
            "page_T_n": self.page_T,
            "paper_sim_theta_rad": self.paper_theta,
            "paper_sim_T_n": self.paper_T,
            "paper_sim_tan_theta": self.paper_tan,
            "drag_ratio_paper_over_page": self.drag_ratio,
            "paper_implied_C_D": self.implied_C_D,
            "flight9_quasi_static_C_D": {str(k): v for k, v in self.flight9_C_D.items()},
            "flight9_quasi_static_C_D_mean": self.flight9_C_D_mean,
            "text": self.text(),
        }


def blow_down(
    page: Mapping[int, Mapping[str, tuple[float, float]]],
    table4: Mapping[str, Mapping[int, Mapping[str, float]]],
    table2: Mapping[int, Mapping[str, float]],
    config: SimConfig | None = None,
    L: int = 45,
) -> BlowDown:
    """The static drag balance at length L (m) under ``config`` (default Flight 9)."""
    cfg = flight9() if config is None else config
    res = resolve(cfg, float(L))

    def U(z: float) -> float:
        return float(kn.U_mean(z, res.U_ref, res.m_shear, res.z_ref, res.z_min))

    z = page[L]["z"][0]
    sigma_u = res.I * res.U_ref * res.sigma_u_ratio
    q_A = 0.5 * res.rho * res.A  # N / (m/s)^2
    drag = q_A * res.C_D * (U(z) ** 2 + sigma_u**2)
    tan_theta = drag / res.F_L
    paper_theta = table4["sim"][L]["theta"]
    paper_tan = math.tan(paper_theta)
    ratio = paper_tan / tan_theta
    cd = {
        k: res.F_L * math.tan(v["alpha_rad"]) / (q_A * U(v["z"]) ** 2)  # eqs. 2-3
        for k, v in sorted(table2.items())
    }
    return BlowDown(
        L=int(L),
        z=float(z),
        U_z=U(z),
        sigma_u=float(sigma_u),
        C_D=res.C_D,
        drag_n=float(drag),
        tan_theta=float(tan_theta),
        page_theta=page[L]["theta"][0],
        page_T=page[L]["T"][0],
        paper_theta=float(paper_theta),
        paper_T=float(table4["sim"][L]["T"]),
        paper_tan=float(paper_tan),
        drag_ratio=float(ratio),
        implied_C_D=float(res.C_D * ratio),
        flight9_C_D={int(k): float(v) for k, v in cd.items()},
    )


@dataclass(frozen=True)
class PaperValidation:
    """Result of :func:`validate_paper`.

    Attributes
    ----------
    seeds : tuple of int
    minutes : float
        Recorded minutes per segment (after the 120 s start).
    workers : int
    lengths : tuple of int
    cells : tuple of Cell
        One per (length, statistic of :data:`TABLE4_STATS`).
    per_seed : dict
        ``{L: (SegmentStats per seed, in seed order)}``.
    blowdown : BlowDown
    notes : tuple of str
    page_source, paper_source : str
    wall_s : float
    conditions : dict
        U_ref (m/s), I, shear exponent m, C_D of the configuration simulated.
    """

    seeds: tuple[int, ...]
    minutes: float
    workers: int
    lengths: tuple[int, ...]
    cells: tuple[Cell, ...]
    per_seed: Mapping[int, tuple[SegmentStats, ...]]
    blowdown: BlowDown
    notes: tuple[str, ...]
    page_source: str
    paper_source: str
    wall_s: float
    conditions: Mapping[str, float]

    def cell(self, L: int, stat: str) -> Cell:
        return next(c for c in self.cells if c.L == L and c.stat == stat)

    @property
    def checked(self) -> tuple[Cell, ...]:
        return tuple(c for c in self.cells if c.passed is not None)

    @property
    def failures(self) -> tuple[Cell, ...]:
        return tuple(c for c in self.cells if c.passed is False)

    @property
    def passed(self) -> bool:
        return not self.failures

    def summary(self) -> str:
        """The PASS/FAIL line."""
        n, k = len(self.checked), len(self.failures)
        what = (
            f"{len(self.seeds)} seeds, {60 * self.minutes:g} s per segment after the "
            f"{SPINUP_S:g} s start"
        )
        if not k:
            return (
                f"PASS: ours is within the page's tolerances in all {n} cells "
                f"(means 3 %, standard deviations 10 %; {what})"
            )
        bad = ", ".join(f"{c.stat}@{c.L}m {100 * (c.rel_diff or 0):+.1f}%" for c in self.failures)
        return f"FAIL: {k} of {n} cells outside the page's tolerances ({bad}; {what})"

    def to_json(self) -> dict[str, Any]:
        """All the numbers."""

        def f(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        return {
            "flight": 9,
            "conditions": dict(self.conditions),
            "seeds": list(self.seeds),
            "minutes_per_segment": self.minutes,
            "spinup_s": SPINUP_S,
            "workers": self.workers,
            "lengths_m": list(self.lengths),
            "tolerances": {"means": MEAN_TOL, "standard_deviations": STD_TOL},
            "sources": {"page": self.page_source, "paper": self.paper_source},
            "cells": [
                {
                    "L_m": c.L,
                    "stat": c.stat,
                    "paper_exp": f(c.paper_exp),
                    "paper_sim": f(c.paper_sim),
                    "page_mean": f(c.page_mean),
                    "page_sd": f(c.page_sd),
                    "ours_mean": f(c.ours_mean),
                    "ours_sd": f(c.ours_sd),
                    "rel_diff": f(c.rel_diff),
                    "tolerance": f(c.tol),
                    "passed": c.passed,
                }
                for c in self.cells
            ],
            "per_seed": {
                str(L): [
                    s.as_dict() | {"seed": seed} for seed, s in zip(self.seeds, st, strict=True)
                ]
                for L, st in self.per_seed.items()
            },
            "blow_down": self.blowdown.to_json(),
            "notes": list(self.notes),
            "passed": self.passed,
            "summary": self.summary(),
            "wall_s": self.wall_s,
        }

    def to_markdown(self) -> str:
        """The comparison as a markdown document (one table row per length and statistic)."""
        out = [
            "# Flight 9: the paper's Table 4, the baseline page and ours",
            "",
            f"{len(self.seeds)} seeds ({self.seeds[0]}..{self.seeds[-1]}), "
            f"{60 * self.minutes:g} s per segment after the {SPINUP_S:g} s start; ours is mean "
            "(standard deviation across seeds) and is judged against the page only: means "
            f"within {100 * MEAN_TOL:g} %, standard deviations within {100 * STD_TOL:g} %.",
            "",
            "| L (m) | stat | paper exp. | paper sim. | page | ours | ours - page | tol. "
            "| result |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for c in self.cells:
            out.append(
                "| "
                + " | ".join(
                    [
                        str(c.L),
                        c.stat,
                        format_value(c.paper_exp),
                        format_value(c.paper_sim),
                        "-"
                        if c.page_mean is None
                        else f"{format_value(c.page_mean)} ({format_value(c.page_sd)})",
                        f"{format_value(c.ours_mean)} ({format_value(c.ours_sd)})",
                        "-" if c.rel_diff is None else f"{100 * c.rel_diff:+.1f} %",
                        "-" if c.tol is None else f"{100 * c.tol:g} %",
                        {True: "pass", False: "**FAIL**", None: "-"}[c.passed],
                    ]
                )
                + " |"
            )
        out += ["", f"**{self.summary()}**", "", "## Notes", ""]
        out += [f"- {n}" for n in self.notes]
        out += ["", f"Sources: page {self.page_source}; paper {self.paper_source}.", ""]
        return "\n".join(out)


def format_value(x: float | None) -> str:
    """A figure of the tables with three significant digits or so ("-" for none)."""
    if x is None or not math.isfinite(x):
        return "-"
    a = abs(x)
    return f"{x:.1f}" if a >= 100 else f"{x:.2f}" if a >= 1 else f"{x:.3f}"


def _segment_task(task: tuple[SimConfig, int, float, int]) -> tuple[int, int, SegmentStats]:
    """One (seed, length) segment: simulate and take the page's statistics (a pool task)."""
    config, L, duration_s, seed = task
    r = simulate_segment(config, float(L), duration_s, seed)
    return seed, L, segment_stats(r, t_drop_s=SPINUP_S)


#: Progress callback of :func:`validate_paper`: (segments done, segments in total).
Progress = Callable[[int, int], None]


def validate_paper(
    seeds: int = 8,
    minutes: float = 10.0,
    workers: int = 2,
    progress: Progress | None = None,
    config: SimConfig | None = None,
    lengths: Sequence[int] = LENGTHS,
    cluster: str | None = None,
) -> PaperValidation:
    """Simulate the Flight 9 ensemble and compare it with Table 4 and the page.

    Parameters
    ----------
    seeds : int
        Seeds 0 .. seeds - 1 per length (at least 2; the page's figures are for 8).
    minutes : float
        Recorded minutes per segment, after the 120 s start (10 on the page).
    workers : int
        Processes (1: in this process).
    progress : callable, optional
        ``progress(done, total)`` after each segment.
    config : SimConfig, optional
        Default :func:`datas.sim.config.flight9`.
    lengths : sequence of int
        Tether lengths (m), among 15, 30, 45.
    cluster : str, optional
        Where the segments run (:func:`datas.ensemble.make_executor`: a Dask scheduler
        ``tcp://HOST:PORT`` or ``local:N``); local processes by default.

    Returns
    -------
    PaperValidation
    """
    if not (isinstance(seeds, int) and seeds >= 2):
        raise ConfigError(f"seeds must be an integer >= 2, got {seeds!r}")
    if not (isinstance(minutes, int | float) and math.isfinite(minutes) and minutes > 0):
        raise ConfigError(f"minutes must be a number > 0, got {minutes!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    lengths = tuple(int(L) for L in lengths)
    bad = [L for L in lengths if L not in LENGTHS]
    if bad or not lengths:
        raise ConfigError(f"lengths must be among {LENGTHS} m, got {lengths}")
    cfg = flight9() if config is None else config
    page, page_src = load_page_reference()
    t4, t2, paper_src = load_paper_tables()
    wall0 = time.perf_counter()
    duration = SPINUP_S + 60.0 * minutes
    tasks = [(cfg, L, duration, s) for L in lengths for s in range(seeds)]
    results: dict[tuple[int, int], SegmentStats] = {}
    total = len(tasks)
    if progress is not None:
        progress(0, total)
    from datas.ensemble import make_executor

    with make_executor(workers, cluster) as ex:
        futures = [ex.submit(_segment_task, t) for t in tasks]
        for fut in futures:
            seed, L, st = fut.result()
            results[(L, seed)] = st
            if progress is not None:
                progress(len(results), total)
    per_seed = {L: tuple(results[(L, s)] for s in range(seeds)) for L in lengths}
    cells = []
    for L in lengths:
        for stat in TABLE4_STATS:
            v = np.array([getattr(s, stat) for s in per_seed[L]])
            m, sd = float(np.mean(v)), float(np.std(v, ddof=1))
            ref = page.get(L, {}).get(stat)
            if ref is None:
                rel = tol = ok = None
                pm = ps = None
            else:
                pm, ps = ref
                rel = (m - pm) / abs(pm)
                tol = STD_TOL if stat.startswith("sigma") else MEAN_TOL
                ok = bool(abs(rel) <= tol)
            cells.append(
                Cell(
                    L=L,
                    stat=stat,
                    paper_exp=t4["exp"].get(L, {}).get(stat),
                    paper_sim=t4["sim"].get(L, {}).get(stat),
                    page_mean=pm,
                    page_sd=ps,
                    ours_mean=m,
                    ours_sd=sd,
                    rel_diff=rel,
                    tol=tol,
                    passed=ok,
                )
            )
    bd = blow_down(page, t4, t2, cfg, 45)
    sz_exp, sz_t2 = t4["exp"][45]["sigma_z"], t2[45]["sz"]
    notes = (
        bd.text(),
        f"Suspect cell: the paper's experimental sigma_z at 45 m is {sz_exp:g} m in Table 4 but "
        f"{sz_t2:g} m in Table 2, whose positions Table 4's experiment column otherwise repeats "
        f"(same z and sigma_z at 15 and 30 m); {sz_t2:g} is also the simulated value beside it. "
        f"{sz_exp:g} is probably a transcription error.",
        "The page's standard deviations agree better with the paper's simulation than its "
        "means do (sigma_y 2.6 / 4.2 / 5.5 m on the page against the paper's simulated "
        "3.1 / 4.6 / 5.9 m).",
        "Positions are the CG's relative to the winch with x into the wind, theta the mean "
        "angle of the winch-to-CG line from the vertical, T the top element's tension; y and "
        "A* (sqrt(2) sigma_y / D, which restates sigma_y) have no page figure and are not "
        "judged.",
    )
    return PaperValidation(
        seeds=tuple(range(seeds)),
        minutes=float(minutes),
        workers=workers,
        lengths=lengths,
        cells=tuple(cells),
        per_seed=per_seed,
        blowdown=bd,
        notes=notes,
        page_source=page_src,
        paper_source=paper_src,
        wall_s=time.perf_counter() - wall0,
        conditions={
            "U_ref_mps": cfg.wind.U_ref,
            "I": cfg.wind.I,
            "shear_exponent": cfg.wind.m,
            "C_D": resolve(cfg, 45.0).C_D,
        },
    )

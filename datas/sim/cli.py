"""The simulator's commands: ``datas sim``, ``datas modes`` and ``datas validate --paper``.

:func:`add_sim` and :func:`add_modes` register their subcommands on the subparsers of
``datas.cli``; :func:`run_validate_paper` is the body of ``datas validate --paper``. This is
the only module of ``datas.sim`` that prints: results to stdout, progress to stderr, and
failures as one-line :class:`datas.errors.DatasError` for ``datas.cli`` to report.

Examples
--------
::

    datas sim --flight 9 --minutes 10 --seed 1            # sim-flight9-seed1.mcap
    datas sim --flight 7 --lengths 45 --effect vertical_gusts:sigma_w=0.5,L_w=20 \\
        --hide-effects -o blind.mcap
    datas modes --length 45 --wind 1 --out modes/ --json modes/modes.json
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from datas.errors import ConfigError
from datas.sim.effect_names import (
    PAGE_PARAMETERS,
    effects_from_page_params,
    format_page_params,
    page_params_from_effects,
    parse_effect_option,
)

if TYPE_CHECKING:  # the heavy modules are imported when a command runs
    from datas.sim.modes import LinearCheck, ModalReport
    from datas.sim.validate_paper import PaperValidation

__all__ = [
    "TABLE1",
    "FlightConditions",
    "flight_conditions",
    "effects_from_page_params",
    "page_params_from_effects",
    "add_sim",
    "add_modes",
    "run_validate_paper",
]

#: The paper's Table 1 (paper-data.toml [[flights]]): id -> (date, U10 m/s, sigma_U / U10,
#: mean direction deg from true north or None where not printed, shear exponent or None).
TABLE1: dict[int, tuple[str, float, float, float | None, float | None]] = {
    1: ("2004-10-18", 3.01, 0.30, None, None),
    2: ("2004-10-18", 3.44, 0.29, None, None),
    3: ("2004-10-18", 3.60, 0.34, None, None),
    4: ("2004-10-27", 1.98, 0.28, 225.1, None),
    5: ("2004-10-27", 2.40, 0.31, 247.0, None),
    6: ("2004-10-29", 3.26, 0.24, 95.32, None),
    7: ("2004-11-03", 5.74, 0.21, 300.6, None),
    8: ("2004-11-03", 5.64, 0.22, 288.8, None),
    9: ("2004-11-04", 4.55, 0.22, 76.95, 0.11),
}
DEFAULT_SHEAR = 0.11  # Section III A: 0.11-0.14 over the days, 0.11 fitted for Flight 9


@dataclass(frozen=True)
class FlightConditions:
    """Wind conditions of a simulated flight and where they came from.

    Attributes
    ----------
    flight : int or None
        Table 1 flight they start from (None: none named).
    U_ref, I, m, direction_deg : float
        Mean wind at 10 m (m/s), turbulence intensity, shear exponent, mean direction
        (deg from true north, the wind blowing from).
    date : str
        ISO date the flight file is stamped with.
    notes : tuple of str
        What was assumed (a direction or exponent Table 1 does not give, overrides).
    """

    flight: int | None
    U_ref: float
    I: float
    m: float
    direction_deg: float
    date: str
    notes: tuple[str, ...]

    @property
    def tag(self) -> str:
        """``flight9`` or ``custom`` (for the default file name)."""
        return f"flight{self.flight}" if self.flight is not None else "custom"

    @property
    def label(self) -> str:
        """``Flight 9`` or ``custom conditions``."""
        return f"Flight {self.flight}" if self.flight is not None else "custom conditions"

    def describe(self) -> str:
        """The conditions in one line."""
        src = f"{self.label} (paper Table 1)" if self.flight is not None else self.label
        return (
            f"{src}: U_ref {self.U_ref:g} m/s at 10 m, I {self.I:g}, shear exponent {self.m:g}, "
            f"direction {self.direction_deg:g} deg"
        )


def flight_conditions(
    flight: int | None = 9,
    wind: float | None = None,
    intensity: float | None = None,
    shear: float | None = None,
    direction: float | None = None,
) -> FlightConditions:
    """The conditions of Table 1's ``flight`` with any of them overridden.

    Flights 1-3 have no direction in Table 1 (0 deg is used and said); flights other than 9
    have no fitted exponent (0.11). With ``flight=None`` the unset values are Flight 9's.

    Raises
    ------
    ConfigError
        A flight not in Table 1.
    """
    notes: list[str] = []
    base = 9 if flight is None else flight
    if base not in TABLE1:
        raise ConfigError(f"--flight {flight!r}: Table 1 has flights {', '.join(map(str, TABLE1))}")
    date, u10, i10, d10, m10 = TABLE1[base]
    if flight is None:
        notes.append("conditions not set take Flight 9's")
    if direction is None and d10 is None:
        notes.append(f"Table 1 gives no wind direction for flight {base}: 0 deg (north) used")
        d10 = 0.0
    if shear is None and m10 is None:
        notes.append(f"Table 1 gives no shear exponent for flight {base}: {DEFAULT_SHEAR} used")
        m10 = DEFAULT_SHEAR
    for name, value in (
        ("wind", wind),
        ("intensity", intensity),
        ("shear", shear),
        ("direction", direction),
    ):
        if value is not None and flight is not None:
            notes.append(f"--{name} {value:g} overrides Table 1")
    return FlightConditions(
        flight=flight,
        U_ref=float(u10 if wind is None else wind),
        I=float(i10 if intensity is None else intensity),
        m=float(m10 if shear is None else shear),
        direction_deg=float(d10 if direction is None else direction),
        date=date,
        notes=tuple(notes),
    )


# ---- helpers --------------------------------------------------------------------------
def _lengths(text: str) -> tuple[float, ...]:
    try:
        out = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(
            f"--lengths {text!r}: expected metres, comma-separated (15,30,45)"
        ) from None
    if not out or not all(math.isfinite(x) and x > 0 for x in out):
        raise ConfigError(f"--lengths {text!r}: expected lengths > 0 m, comma-separated")
    return out


def _effects_mapping(options: Sequence[str]) -> dict[str, dict[str, float]]:
    mapping: dict[str, dict[str, float]] = {}
    for text in options:
        effect_id, params = parse_effect_option(text)
        mapping.setdefault(effect_id, {}).update(params)
    mapping.pop("none", None)
    return mapping


@contextmanager
def _progress(
    label: str, unit: str, enabled: bool = True
) -> Iterator[Callable[[float, float], None]]:
    """A rich progress bar on stderr; yields ``update(done, total)``."""
    if not enabled:
        yield lambda done, total: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn(label),
        BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} " + unit),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True)) as bar:
        task = bar.add_task(label, total=1.0)

        def update(done: float, total: float) -> None:
            bar.update(task, completed=done, total=total)

        yield update


def _write_json(doc: dict[str, Any], where: str) -> None:
    text = json.dumps(doc, indent=2)
    if where == "-":
        print(text)
    else:
        Path(where).parent.mkdir(parents=True, exist_ok=True)
        Path(where).write_text(text + "\n")


# ---- datas sim --------------------------------------------------------------------------
LONG_RUN_S = 300.0  # simulated seconds from which the progress bar is shown


def _cmd_sim(args: argparse.Namespace) -> int:
    from datas.sim.config import SimConfig, WindParams
    from datas.sim.output import FlightSpec, simulate_flight, write_flight

    overrides = (args.wind, args.intensity, args.shear, args.direction)
    flight = args.flight
    if flight is None and all(x is None for x in overrides):
        flight = 9  # the default flight
    cond = flight_conditions(flight, *overrides)
    lengths = _lengths(args.lengths)
    if not (math.isfinite(args.minutes) and args.minutes > 0):
        raise ConfigError(f"--minutes {args.minutes:g}: expected a number of minutes > 0")
    if args.seed < 0:
        raise ConfigError(f"--seed {args.seed}: expected an integer >= 0")
    if not (math.isfinite(cond.direction_deg) and 0.0 <= cond.direction_deg <= 360.0):
        raise ConfigError(
            f"--direction {cond.direction_deg:g}: expected 0 to 360 degrees from true north"
        )
    mapping = _effects_mapping(args.effect or [])
    effects = effects_from_page_params(mapping)
    wind = replace(
        WindParams(), U_ref=cond.U_ref, I=cond.I, m=cond.m, direction_deg=cond.direction_deg
    )
    config = SimConfig(wind=wind, effects=effects, scheme=args.scheme)
    start = dt.datetime.fromisoformat(cond.date).replace(hour=15, tzinfo=dt.UTC)
    seg_s = 60.0 * args.minutes
    spec = FlightSpec(
        lengths_m=lengths,
        segment_s=seg_s,
        start_utc=start,
        name=f"simulated {cond.label}, seed {args.seed}",
    )
    out = args.output or Path(f"sim-{cond.tag}-seed{args.seed}.mcap")
    if not out.parent.is_dir():  # found out now, not after the simulation
        raise ConfigError(f"{out}: folder {out.parent} does not exist")
    if out.is_dir():
        raise ConfigError(f"{out}: is a folder; expected a flight file name")
    shown = format_page_params(page_params_from_effects(effects))
    notes = [
        f"datas sim: {cond.describe()}",
        f"lengths {', '.join(f'{x:g}' for x in lengths)} m, {seg_s:g} s per segment after a "
        f"{spec.spinup_s:g} s start (not recorded)",
        f"seed {args.seed}, scheme {args.scheme}",
        "effects: not disclosed" if args.hide_effects else f"effects: {shown}",
        *cond.notes,
    ]
    total = sum(spec.spinup_s + d for d in spec.durations())
    with _progress("simulating", "simulated s", enabled=total >= LONG_RUN_S) as update:
        flight = simulate_flight(config, spec, args.seed, progress=update, record_nodes=args.nodes)
    path = write_flight(out, flight, notes="; ".join(notes), truth=not args.no_truth)
    print(f"wrote {path}: {len(lengths)} segment(s) of {seg_s:g} s, {cond.describe()}")
    for note in cond.notes:
        print(f"  note: {note}")
    print(
        f"  seed {args.seed}, scheme {args.scheme}"
        + (", tether nodes in /sim/truth" if args.nodes else "")
    )
    if args.hide_effects:
        print("  effects: not named in the file (--hide-effects)")
    else:
        print(f"  effects: {shown}")
    if args.no_truth:
        print("  no /sim/truth topics (--no-truth)")
    return 0


def _effect_help() -> str:
    parts = [f"{k}:{','.join(f'{p}=V' for p in v)}" if v else k for k, v in PAGE_PARAMETERS.items()]
    return "; ".join(parts)


def add_sim(sub: argparse._SubParsersAction) -> None:
    """Register ``datas sim`` on the subparsers of ``datas.cli``."""
    p = sub.add_parser(
        "sim",
        help="simulate a flight (the baseline model, optionally with effects) into a flight file",
        description="Simulate a flight of the tethered sphere under the baseline model "
        "(baseline-model.md) and write it as a flight file to the contract: the topics of an "
        "acquired flight plus /sim/truth/*. Conditions come from the paper's Table 1 "
        "(--flight) or the options. Each segment starts from its static equilibrium; the "
        "first 120 s are simulated but not recorded.",
        epilog=f"Effects (the page's ids and parameters): {_effect_help()}",
    )
    p.add_argument(
        "--flight",
        type=int,
        default=None,
        metavar="N",
        help="Table 1 flight whose conditions to use (default 9)",
    )
    p.add_argument("--wind", type=float, metavar="U10", help="mean wind at 10 m, m/s")
    p.add_argument("--intensity", type=float, metavar="I", help="turbulence intensity at 10 m")
    p.add_argument("--shear", type=float, metavar="M", help="power-law shear exponent")
    p.add_argument(
        "--direction",
        type=float,
        metavar="DEG",
        help="mean wind direction, degrees from true north (blowing from)",
    )
    p.add_argument(
        "--lengths",
        default="15,30,45",
        metavar="L1,L2,...",
        help="tether length of each segment, m (default 15,30,45)",
    )
    p.add_argument(
        "--minutes", type=float, default=10.0, help="recorded minutes per segment (default 10)"
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the realisation (default 1)")
    p.add_argument(
        "--effect",
        action="append",
        metavar="ID:PARAM=VALUE[,...]",
        help="add an effect of the page's last table (repeatable), e.g. "
        "vertical_gusts:sigma_w=0.5,L_w=20",
    )
    p.add_argument(
        "--hide-effects",
        action="store_true",
        help="do not name the effects in the flight's notes (blind tests)",
    )
    p.add_argument(
        "--no-truth",
        action="store_true",
        help="leave out the /sim/truth topics (the truth wind would show gusts)",
    )
    p.add_argument(
        "--scheme",
        choices=("imex", "rk4"),
        default="imex",
        help="time scheme (default imex; rk4 is the paper's, slower)",
    )
    p.add_argument("--nodes", action="store_true", help="record the tether nodes in /sim/truth")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="FILE",
        help="flight file (default sim-flight9-seed1.mcap in the current folder)",
    )
    p.set_defaults(handler=_cmd_sim)


# ---- datas modes ------------------------------------------------------------------------
def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{digits}g}"


def _verdict(ok: bool | None) -> str:
    return {True: "PASS", False: "FAIL", None: "-"}[ok]


def _print_modes(report: ModalReport, check: LinearCheck | None, out: TextIO) -> None:
    from datas.sim.modes import PAPER_ORDERS

    sub = report.subsystems
    w = out.write
    w(
        f"Linear model about the static equilibrium: L = {report.L:g} m, U = {report.U:g} m/s "
        f"at 10 m (shear exponent {report.shear:g}), n = {report.n}; no turbulence, no "
        "lateral force\n"
    )
    w(
        f"equilibrium: CG height {report.z_a:.2f} m, angle {report.theta:.4f} rad, top tension "
        f"{report.T_top:.2f} N (mean {report.T_mean:.2f} N), U at the aerostat "
        f"{report.U_za:.3g} m/s, m_e {report.m_e:.2f} kg\n\n"
    )
    lo, la = sub.orders
    w(
        f"subsystems: longitudinal {lo} states (x, z of {report.n - 1} nodes and their rates; "
        f"aerostat x, z, theta, u, w, q), lateral {la} (y of the nodes and its rate; y, phi, psi, "
        f"v, p, r); paper {PAPER_ORDERS[0]} and {PAPER_ORDERS[1]} for n = 10\n"
    )
    w(
        f"  cross blocks: max |A_ij| = {sub.cross_max:.3g} 1/s (max |A| {sub.A_max:.3g} 1/s); "
        f"longitudinal {len(sub.long_modes)} oscillatory pairs + {sub.long_real.size} real, "
        f"lateral {len(sub.lat_modes)} + {sub.lat_real.size} real\n"
    )
    lin = report.lin
    w(
        f"  eigenvalues {lin.eigenvalues.size}: {len(lin.oscillatory)} oscillatory pairs, "
        f"{lin.real.size} real ({', '.join(f'{x:.2g}' for x in lin.real)}); largest real part "
        f"{lin.max_real_part():.3g} 1/s\n\n"
    )
    hdr = (
        f"{'Table 5 (rad/s; damping ratios)':36} {'subsystem':12} {'ours':>8} {'paper sim':>9} "
        f"{'paper an.':>9} {'analytic':>8}  {'formula':38} {'target (page)':23} check"
    )
    w(hdr + "\n" + "-" * len(hdr) + "\n")
    for r in report.rows:
        w(
            f"{r.name:36} {r.subsystem:12} {_fmt(r.ours):>8} {_fmt(r.paper_sim):>9} "
            f"{_fmt(r.paper_analytic):>9} {_fmt(r.analytic):>8}  {r.analytic_formula:38} "
            f"{r.target:23} {_verdict(r.passed)}\n"
        )
    if not report.table5_case:
        w(
            "  (the paper's and the page's figures are for L = 45 m, U = 1 m/s uniform, n = 10: "
            "not checked here)\n"
        )
    w("\nlowest modes (omega rad/s, zeta):\n")
    for label, ms in (("longitudinal", sub.long_modes), ("lateral", sub.lat_modes)):
        txt = ", ".join(
            f"{m.omega:.4g} ({m.zeta:.3g}{'; ' + report.name_of(m) if report.name_of(m) else ''})"
            for m in ms[:6]
        )
        w(f"  {label:12}: {txt}\n")
    w("\nchecks:\n")
    for c in report.checks:
        v = c.value if isinstance(c.value, int | str) else f"{c.value:.4g}"
        w(f"  {_verdict(c.passed)}  {c.name}: {v} (target {c.target})\n")
    if check is not None:
        w(
            f"\nlinear vs nonlinear ({check.scheme}, {check.periods:g} pendulum periods = "
            f"{check.duration_s:.1f} s; relative RMS difference, tolerance "
            f"{100 * check.tolerance:g} %):\n"
        )
        for r in check.responses:
            unit, f = ("mm", 1e3) if r.state in ("x", "y", "z") else ("mrad", 1e3)
            w(
                f"  {_verdict(r.rel_rms <= check.tolerance)}  d{r.state}(0) = {f * r.size:.3g} "
                f"{unit}: {100 * r.rel_rms:.3f} %\n"
            )


def _cmd_modes(args: argparse.Namespace) -> int:
    from datas.sim.modes import (
        ModesCheckError,
        linear_vs_nonlinear,
        modal_analysis,
        plot_linear_vs_nonlinear,
        plot_mode_shapes,
    )

    if not (math.isfinite(args.length) and args.length > 0):
        raise ConfigError(f"--length {args.length:g}: expected a tether length > 0 m")
    if not 2 <= args.elements <= 200:
        raise ConfigError(f"--elements {args.elements}: expected 2..200")
    for name, value in (("--wind", args.wind), ("--shear", args.shear)):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"{name} {value:g}: expected a finite number >= 0")
    if args.out is not None:  # made now, so that a bad folder fails before the analysis
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"--out {args.out}: cannot create the folder: {e.strerror}") from None
    report = modal_analysis(args.length, args.wind, args.elements, args.shear)
    check = None
    if not args.no_nonlinear:
        check = linear_vs_nonlinear(
            args.length, args.wind, args.elements, args.shear, lin=report.lin
        )
    doc = report.to_json()
    if check is not None:
        doc["linear_vs_nonlinear"] = check.to_json()
    doc["passed"] = report.passed and (check is None or check.passed)
    files = []
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        files.append(plot_mode_shapes(report, args.out / "mode_shapes.png"))
        if check is not None:
            files.append(plot_linear_vs_nonlinear(check, args.out / "linear_vs_nonlinear.png"))
    to_stdout = args.json == "-"
    if args.json:
        _write_json(doc, args.json)
    human = sys.stderr if to_stdout else sys.stdout
    _print_modes(report, check, human)
    for f in files:
        human.write(f"wrote {f}\n")
    if args.json and not to_stdout:
        human.write(f"wrote {args.json}\n")
    n_bad = sum(not c.passed for c in report.checks) + (0 if check is None or check.passed else 1)
    n_all = len(report.checks) + (0 if check is None else 1)
    human.write(
        f"\nPASS: all {n_all} checks\n" if not n_bad else f"\nFAIL: {n_bad} of {n_all} checks\n"
    )
    if n_bad:
        raise ModesCheckError(f"modes: {n_bad} check(s) failed (see the list above)")
    return 0


def add_modes(sub: argparse._SubParsersAction) -> None:
    """Register ``datas modes`` on the subparsers of ``datas.cli``."""
    p = sub.add_parser(
        "modes",
        help="linear model about the equilibrium: modes, Table 5, Fig. 15 (paper Section V)",
        description="Linearise the model about its static equilibrium (finite differences), "
        "split it into the longitudinal and lateral subsystems, and list the modes, "
        "frequencies and damping ratios beside the paper's Table 5, the closed forms and the "
        "baseline page; check the linear response against the nonlinear simulation. "
        "Exits 1 when a check fails.",
    )
    p.add_argument("--length", type=float, default=45.0, help="tether length, m (default 45)")
    p.add_argument(
        "--wind", type=float, default=1.0, help="mean wind at 10 m, m/s (default 1, as Table 5)"
    )
    p.add_argument(
        "--shear", type=float, default=0.0, help="shear exponent (default 0: uniform, as Table 5)"
    )
    p.add_argument("--elements", type=int, default=10, help="tether elements n (default 10)")
    p.add_argument("--json", metavar="FILE", help="write every figure as JSON ('-' for stdout)")
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="write mode_shapes.png (Fig. 15) and linear_vs_nonlinear.png here",
    )
    p.add_argument(
        "--no-nonlinear",
        action="store_true",
        help="skip the linear-vs-nonlinear check (six short simulations)",
    )
    p.set_defaults(handler=_cmd_modes)


# ---- datas validate --paper ---------------------------------------------------------------
def _print_validation(v: PaperValidation, out: TextIO) -> None:
    from datas.sim.validate_paper import format_value

    w = out.write
    w(
        f"Flight 9 (U_ref {v.conditions['U_ref_mps']:g} m/s, I {v.conditions['I']:g}, "
        f"m {v.conditions['shear_exponent']:g}), {len(v.seeds)} seeds, {60 * v.minutes:g} s per "
        f"segment after the 120 s start, {v.workers} process(es), {v.wall_s:.0f} s wall\n"
    )
    w(
        "Table 4 layout: exp = paper's experiment, sim = paper's simulation, page = baseline "
        "page's reference mean (sd across 8 seeds), ours = mean (sd across our seeds); "
        "! = outside the page's tolerance\n\n"
    )
    col = 48
    head = f"{'':8}" + "".join(f"{f'L = {L} m':^{col}}" for L in v.lengths)
    sub = f"{'':8}" + "".join(
        f"{'exp':>7} {'sim':>7} {'page':>15} {'ours':>16} " for _ in v.lengths
    )
    w(head + "\n" + sub + "\n" + "-" * len(sub) + "\n")
    for stat in ("x", "y", "z", "sigma_x", "sigma_y", "sigma_z", "A_star", "theta", "T", "sigma_T"):
        line = f"{stat:8}"
        for L in v.lengths:
            c = v.cell(L, stat)
            fv = format_value
            page = "-" if c.page_mean is None else f"{fv(c.page_mean)} ({fv(c.page_sd)})"
            ours = f"{fv(c.ours_mean)} ({fv(c.ours_sd)})"
            flag = "!" if c.passed is False else " "
            line += f"{fv(c.paper_exp):>7} {fv(c.paper_sim):>7} {page:>15} {ours:>15}{flag} "
        w(line.rstrip() + "\n")
    w("\nours against the page (difference of the ensemble means / tolerance):\n")
    for L in v.lengths:
        parts = []
        for stat in ("x", "z", "sigma_x", "sigma_y", "sigma_z", "theta", "T", "sigma_T"):
            c = v.cell(L, stat)
            if c.rel_diff is not None and c.tol is not None:
                parts.append(f"{stat} {100 * c.rel_diff:+.1f}%{'!' if not c.passed else ''}")
        w(f"  L = {L} m: " + ", ".join(parts) + "\n")
    w("\nnotes:\n")
    for n in v.notes:
        w(f"  - {n}\n")
    w(f"\n{v.summary()}\n")


def run_validate_paper(
    seeds: int = 8,
    minutes: float = 10.0,
    workers: int = 2,
    out: Path | None = None,
    json_path: str | None = None,
    cluster: str | None = None,
) -> int:
    """``datas validate --paper``: Flight 9 against Table 4 and the baseline page.

    Parameters
    ----------
    seeds : int
        Seeds per length (at least 8 for the page's comparison; 2 for a quick look).
    minutes : float
        Recorded minutes per segment after the 120 s start.
    workers : int
        Processes.
    out : Path, optional
        Folder for ``validate_paper.json`` and ``validate_paper.md``.
    json_path : str, optional
        Also write the JSON here; ``'-'`` prints it on stdout (the table then goes to stderr).

    Returns
    -------
    int
        0 when ours is within the page's tolerances everywhere.

    Raises
    ------
    PaperValidationError
        Some cell is outside the tolerances (after printing and writing everything).
    """
    from datas.sim.validate_paper import PaperValidationError, validate_paper

    with _progress("validate --paper", "segments") as update:
        v = validate_paper(
            seeds=seeds, minutes=minutes, workers=workers, progress=update, cluster=cluster
        )
    to_stdout = json_path == "-"
    human = sys.stderr if to_stdout else sys.stdout
    _print_validation(v, human)
    doc = v.to_json()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "validate_paper.json").write_text(json.dumps(doc, indent=2) + "\n")
        (out / "validate_paper.md").write_text(v.to_markdown())
        human.write(f"wrote {out / 'validate_paper.json'} and {out / 'validate_paper.md'}\n")
    if json_path:
        _write_json(doc, json_path)
        if not to_stdout:
            human.write(f"wrote {json_path}\n")
    human.flush()
    if not v.passed:
        raise PaperValidationError(
            f"validate --paper: {len(v.failures)} of {len(v.checked)} cells outside the "
            "baseline page's tolerances (see the table)"
        )
    return 0

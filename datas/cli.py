"""The `datas` command: the only place that prints or exits.

Exit status: 0 on success, 2 on bad usage (argparse, one line ``datas CMD: error: ...``), 1 on
failure with one line ``datas: error: <message>`` on stderr (a :class:`DatasError`, or an
``OSError`` on a file the user named). ``--debug`` also shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from datas.errors import DatasError

__all__ = ["main", "build_parser", "write_json"]

Handler = Callable[[argparse.Namespace], int]


def write_json(doc: object, dest: str) -> None:
    """Write ``doc`` as indented JSON to the file ``dest``, or to stdout when it is ``-``."""
    text = json.dumps(doc, indent=2, default=float)
    if dest == "-":
        print(text)
    else:
        Path(dest).write_text(text + "\n")


def _fmt_s(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


# -- check ------------------------------------------------------------------------------


def _cmd_check(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from datas.flight import check_flight
    from datas.gpstime import gpst_ns_to_utc_datetime

    report = check_flight(args.flight)
    if args.json:
        write_json(report.to_json(), args.json)
    out = Console(highlight=False, width=None if sys.stdout.isatty() else 140)
    if args.json != "-":
        table = Table(title=f"{report.path}", title_justify="left")
        for col in (
            "topic",
            "schema",
            "count",
            "rate Hz",
            "nominal",
            "span s",
            "gaps",
            "longest gap s",
        ):
            table.add_column(col, justify="left" if col in ("topic", "schema") else "right")
        for t in report.topics:
            span = None if t.first_gpst_s is None else (t.last_gpst_s or 0.0) - t.first_gpst_s
            table.add_row(
                t.topic,
                t.schema,
                str(t.count),
                "-" if t.rate_hz is None else f"{t.rate_hz:.3g}",
                "-" if t.nominal_rate_hz is None else f"{t.nominal_rate_hz:g}",
                "-" if span is None else f"{span:.1f}",
                str(t.gaps),
                f"{t.longest_gap_s:.2f}" if t.gaps else "-",
            )
        out.print(table)
        span = report.span_s
        if span is not None:
            start = gpst_ns_to_utc_datetime(int(span[0] * 1e9))
            out.print(
                f"time span: GPST {span[0]:.3f} to {span[1]:.3f} s "
                f"({span[1] - span[0]:.1f} s; starts {start:%Y-%m-%d %H:%M:%S} UTC)"
            )
        for name, record in sorted(report.metadata.items()):
            out.print(f"metadata {name}: " + ", ".join(f"{k}={v}" for k, v in record.items()))
        if report.violations:
            out.print(f"[bold red]{len(report.violations)} contract violation(s):[/]")
            for v in report.violations:
                out.print(f"  - {v}")
        else:
            out.print("[green]contract: ok[/]")
    if not report.ok:
        raise DatasError(f"{report.path}: {len(report.violations)} contract violation(s)")
    return 0


def _add_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check",
        help="topics, counts, rates, time span, gaps and contract violations of a flight file",
        description="Summarise a flight file and check it against the flight-file contract. "
        "Exits 1 when the file breaks the contract or is truncated.",
    )
    p.add_argument("flight", type=Path, help="the MCAP flight file")
    p.add_argument("--json", metavar="FILE", help="also write the report as JSON ('-' for stdout)")
    p.set_defaults(handler=_cmd_check)


# -- recover ----------------------------------------------------------------------------


def _cmd_recover(args: argparse.Namespace) -> int:
    from datas.flight import recover_flight

    out = args.output or args.flight.with_name(args.flight.stem + ".recovered.mcap")
    r = recover_flight(args.flight, out)
    state = "was truncated" if r.truncated else "was complete"
    print(
        f"{out}: {r.messages} messages on {r.topics} topics and {r.metadata} metadata records "
        f"kept (GPST {_fmt_s(r.first_gpst_s)} to {_fmt_s(r.last_gpst_s)} s); the input {state}"
    )
    for p in r.problems:
        print(f"  note: {p}")
    return 0


def _add_recover(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "recover",
        help="rebuild a cut-off flight file from its complete chunks",
        description="Copy every readable message and metadata record of a broken flight file "
        "into a new, complete one.",
    )
    p.add_argument("flight", type=Path, help="the broken MCAP flight file")
    p.add_argument(
        "-o", "--output", type=Path, help="the rebuilt file (default: NAME.recovered.mcap)"
    )
    p.set_defaults(handler=_cmd_recover)


# -- analyze ----------------------------------------------------------------------------


def _default_report_dir(flights: list[Path]) -> Path:
    first = flights[0]
    if len(flights) == 1:
        return first.with_name(first.stem + "-report")
    return first.with_name("flights-report")


def _cmd_analyze(args: argparse.Namespace) -> int:
    from datas.flight import read_flight, screen_for_analysis
    from datas.postproc import AnalysisConfig
    from datas.postproc.analysis import analyze_flight
    from datas.postproc.report import write_multi_report, write_report

    cfg = AnalysisConfig(
        polynomial_order=args.polynomial_order,
        temperature_c=args.temperature,
        settle_s=args.settle,
    )
    out = args.out or _default_report_dir(args.flights)
    analyses = []
    notes: list[list[str]] = []
    for i, path in enumerate(args.flights, 1):
        if sys.stderr.isatty():  # progress for a person; a log gets the results only
            print(f"[{i}/{len(args.flights)}] analysing {path}", file=sys.stderr, flush=True)
        flight = read_flight(path)
        notes.append(screen_for_analysis(flight, purpose="datas analyze"))
        analyses.append(analyze_flight(flight, cfg))
    if args.json:
        doc = (
            analyses[0].to_json()
            if len(analyses) == 1
            else {"flights": [a.to_json() for a in analyses]}
        )
        write_json(doc, args.json)
        if args.json != "-":
            print(f"wrote {args.json}")
            for a, screened in zip(analyses, notes, strict=True):
                for note in screened:
                    print(f"{a.flight}: note: {note}")
        if not args.out:
            return 0
    if len(analyses) == 1:
        files = write_report(analyses[0], out)
    else:
        for a in analyses:
            write_report(a, out / a.path.stem)
        files = write_multi_report(analyses, out)
    for a in analyses:
        for s in a.segments:
            cd = "-" if s.cd is None else f"{s.cd:.3f}"
            cdc = "-" if s.cd_corrected is None else f"{s.cd_corrected:.3f}"
            print(
                f"{a.flight}: L = {s.tether_length_m:g} m, {s.duration_s:.0f} s: "
                f"alpha {s.tether_angle_rad:.3f} rad, C_D {cd} (corrected {cdc}), "
                f"A* {s.a_star:.2f}, sigma_y {s.sigma_y_m:.2f} m"
            )
        for note in a.skipped:
            print(f"{a.flight}: note: {note}")
    for a, screened in zip(analyses, notes, strict=True):
        for note in screened:
            print(f"{a.flight}: note: {note}")
    print(f"report: {files['html']}")
    return 0


def _add_analyze(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="wind, tether angle, drag coefficient, A*, spectra of flight files (paper Sec. III)",
        description="Analyse one or more flight files as in the paper's Section III and write a "
        "report folder (report.html, report.md, analysis.json, PNG plots).",
    )
    p.add_argument("flights", type=Path, nargs="+", help="MCAP flight file(s)")
    p.add_argument("--out", type=Path, help="report folder (default: NAME-report beside the input)")
    p.add_argument("--json", metavar="FILE", help="write the JSON alone ('-' for stdout)")
    p.add_argument("--polynomial-order", type=int, default=10, help="U10(t) smoothing order")
    p.add_argument("--temperature", type=float, default=15.0, help="air temperature, deg C")
    p.add_argument("--settle", type=float, default=0.0, help="seconds dropped per segment start")
    p.set_defaults(handler=_cmd_analyze)


# -- demo -------------------------------------------------------------------------------


def _cmd_demo(args: argparse.Namespace) -> int:
    from datas.demo import run_demo

    return run_demo(out_dir=args.out, fixture=args.fixture, quick=args.quick)


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the main job on the bundled fixture flight",
        description="Run the whole chain on the bundled fixture flight and write a report.",
    )
    p.add_argument(
        "--out", type=Path, default=Path("out/demo"), help="report folder (default out/demo)"
    )
    p.add_argument("--fixture", type=Path, default=None, help="another flight file to use")
    p.add_argument("--quick", action="store_true", help="small ensembles (a CI-sized run)")
    p.set_defaults(handler=_cmd_demo)


# -- main -------------------------------------------------------------------------------


#: Subcommands registered by other packages, imported only when the parser is built:
#: (module, its add_* functions) in the order they appear in ``datas --help``.
_LAZY_COMMANDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("datas.recorder.cli", ("add_acquire", "add_replay", "add_event")),
    ("datas.sim.cli", ("add_sim", "add_modes")),
    ("datas.diagnose.cli", ("add_validate", "add_diagnose")),
    ("datas.batch", ("add_batch",)),
    ("datas.postproc.dgps_cli", ("add_dgps",)),
    ("datas.view.cli", ("add_view",)),
)


def _lazy(module: str, names: tuple[str, ...]) -> Callable[[argparse._SubParsersAction], None]:
    def add(sub: argparse._SubParsersAction) -> None:
        mod = importlib.import_module(module)
        for name in names:
            getattr(mod, name)(sub)

    return add


_COMMANDS = (
    _add_demo,
    _lazy(*_LAZY_COMMANDS[0]),
    _add_check,
    _add_analyze,
    *(_lazy(m, n) for m, n in _LAZY_COMMANDS[1:]),
    _add_recover,
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit status 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of `datas` with all its subcommands."""
    from datas import __version__

    parser = _Parser(
        prog="datas",
        description="Acquisition, analysis, simulation and diagnosis of tethered-aerostat flights.",
    )
    parser.add_argument("--version", action="version", version=f"datas {__version__}")
    parser.add_argument("--debug", action="store_true", help="show a traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run `datas` with ``argv`` (default ``sys.argv[1:]``) and return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except DatasError as e:
        if args.debug:
            traceback.print_exc()
        print(f"datas: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # the system refused a file the user named: no room, no folder...
        if args.debug:
            traceback.print_exc()
        where = f"{e.filename}: " if e.filename else ""
        print(f"datas: error: {where}{e.strerror or e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("datas: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

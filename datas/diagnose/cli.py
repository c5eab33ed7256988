"""Command-line faces of the diagnosis: `datas diagnose` and `datas validate`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from datas.cli import write_json
from datas.errors import ConfigError

__all__ = ["add_diagnose", "add_validate"]


def _progress_bar():
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = _stderr_console()
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        transient=False,
        console=console,
        disable=not console.is_terminal,  # a bar in a log is noise before the error line
    )


def _check_inputs(args: argparse.Namespace, purpose: str, min_seeds: int) -> None:
    """Reject bad options and an unusable flight before any simulation starts."""
    from datas.ensemble import resolve_cluster
    from datas.flight import read_flight, screen_for_analysis

    if args.seeds < min_seeds:
        raise ConfigError(f"--seeds = {args.seeds}; at least {min_seeds} are needed for a spread")
    if args.workers < 1:
        raise ConfigError(f"--workers = {args.workers}; expected >= 1")
    resolve_cluster(args.cluster)
    if args.flight is not None and not args.paper:
        screen_for_analysis(read_flight(args.flight), purpose=purpose, need_wind=True)


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True, highlight=False)


def _cmd_diagnose(args: argparse.Namespace) -> int:
    from datas.diagnose.report import result_json, write_diagnosis_report
    from datas.diagnose.run import DiagnoseOptions, diagnose_flight, diagnose_paper

    if args.flight is None and not args.paper:
        raise ConfigError("give a flight file, or --paper for the paper's Table 4")
    _check_inputs(args, "datas diagnose", min_seeds=3)
    opt = DiagnoseOptions(
        seeds=args.seeds, workers=args.workers, quick=args.quick, cluster=args.cluster
    )
    with _progress_bar() as bar:
        task = bar.add_task("diagnosis", total=1.0)

        def progress(msg: str, frac: float) -> None:
            bar.update(task, completed=frac, description=msg)

        if args.paper:
            res, ctx = diagnose_paper(opt, progress, args.sigma_z_45_as_printed)
            default_out = Path("paper-diagnosis")
        else:
            res, ctx = diagnose_flight(args.flight, opt, progress)
            default_out = args.flight.with_name(args.flight.stem + "-diagnosis")
    doc = result_json(res, ctx)
    if args.json:
        write_json(doc, args.json)
    out = args.out or default_out
    files = write_diagnosis_report(res, out, ctx)
    if args.json != "-":
        print(doc["explanation"])
        for c in doc["candidates"][:5]:
            print(f"  candidate {c['effect']}: score {c['score']:.2f}")
        failed = ctx.get("failed_members", [])
        if failed:
            print(
                f"{len(failed)} simulated flight(s) failed and were left out of their "
                f"ensembles (first: {failed[0]})"
            )
        print(
            f"verdict: {res.verdict}; {res.simulations} simulated flights in "
            f"{ctx['wall_time_s']:.0f} s; report: {files['html']}"
        )
    return 0


def add_diagnose(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "diagnose",
        help="find the physics the model left out, model it, and check the fit on held-out data",
        description="Compare a flight with baseline simulations on phase-free statistics, "
        "locate the mismatch, rank the candidate effects of the baseline page, fit the "
        "chosen ones and check them on a segment left out.",
    )
    p.add_argument("flight", type=Path, nargs="?", help="the MCAP flight file")
    p.add_argument("--paper", action="store_true", help="diagnose the paper's Flight 9 (Table 4)")
    p.add_argument(
        "--sigma-z-45-as-printed",
        action="store_true",
        help="with --paper: use Table 4's sigma_z at 45 m (6.22) instead of Table 2's",
    )
    p.add_argument("--out", type=Path, help="report folder (default: NAME-diagnosis beside it)")
    p.add_argument("--json", metavar="FILE", help="write the JSON ('-' for stdout)")
    p.add_argument("--seeds", type=int, default=12, help="ensemble size (default 12)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--quick", action="store_true", help="small ensembles, for CI-sized runs")
    _add_cluster(p)
    p.set_defaults(handler=_cmd_diagnose)


def _add_cluster(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cluster",
        metavar="URL",
        default=None,
        help="run the ensembles on a Dask scheduler (tcp://HOST:PORT) or a local "
        "cluster (local:N); default local processes, or $DATAS_DASK_SCHEDULER",
    )


def _cmd_validate(args: argparse.Namespace) -> int:
    if not (args.minutes > 0 and args.minutes < float("inf")):
        raise ConfigError(f"--minutes {args.minutes:g}: expected a number of minutes > 0")
    if args.paper or args.flight is not None:
        _check_inputs(args, "datas validate", min_seeds=2)
    if args.paper:
        from datas.sim.cli import run_validate_paper

        return run_validate_paper(
            seeds=args.seeds,
            minutes=args.minutes,
            workers=args.workers,
            out=args.out,
            json_path=args.json,
            cluster=args.cluster,
        )
    if args.flight is None:
        raise ConfigError("give a flight file, or --paper for the paper's Flight 9")
    from datas.diagnose.run import validate_flight

    with _progress_bar() as bar:
        task = bar.add_task("validation", total=1.0)
        rows, ctx = validate_flight(
            args.flight,
            seeds=args.seeds,
            workers=args.workers,
            progress=lambda m, f: bar.update(task, completed=f, description=m),
            cluster=args.cluster,
        )
    doc = {"flight": str(args.flight), **ctx, "rows": [r.__dict__ for r in rows]}
    if args.json:
        write_json(doc, args.json)
        if args.json == "-":
            return 0
    print(
        f"{'L (m)':>6} {'statistic':<20} {'recorded':>10} {'ensemble':>10} {'spread':>9} {'z':>6}"
    )
    for r in rows:

        def f(x: float | None, nd: int = 3) -> str:
            return "-" if x is None else f"{x:.{nd}f}"

        flag = " *" if r.z is not None and abs(r.z) > 3 else ""
        print(
            f"{r.segment_m:>6g} {r.statistic:<20} {f(r.recorded):>10} {f(r.mean):>10} "
            f"{f(r.sd):>9} {f(r.z, 1):>6}{flag}"
        )
    print(
        f"conditions from the recording: {ctx['conditions']}; {ctx['seeds']} seeds; "
        "* marks |z| > 3",
        file=sys.stderr,
    )
    return 0


def add_validate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="compare a flight (or the paper's Flight 9) with an ensemble of baseline simulations",
        description="Configure the baseline simulation from a recorded flight and compare every "
        "statistic of `datas analyze` with an ensemble; --paper reproduces Table 4.",
    )
    p.add_argument("flight", type=Path, nargs="?", help="the MCAP flight file")
    p.add_argument("--paper", action="store_true", help="Flight 9 at 15, 30, 45 m (Table 4)")
    p.add_argument("--seeds", type=int, default=8, help="ensemble size (default 8)")
    p.add_argument("--minutes", type=float, default=10.0, help="with --paper: minutes a segment")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--out", type=Path, help="with --paper: folder for the table and JSON")
    p.add_argument("--json", metavar="FILE", help="write the JSON ('-' for stdout)")
    _add_cluster(p)
    p.set_defaults(handler=_cmd_validate)

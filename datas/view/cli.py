"""``datas view``: the subcommand (wired into ``datas.cli`` with :func:`add_view`).

This module is the only one of ``datas.view`` that prints. It imports the Rerun SDK
only when the command runs, so that ``datas --help`` works without it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from datas.errors import ConfigError
from datas.view.options import DEFAULT_PORT, LOCALHOST, ViewOptions, ViewTarget

__all__ = ["add_view"]


def _target(args: argparse.Namespace) -> ViewTarget:
    return ViewTarget(
        save=args.save,
        connect=args.connect,
        serve=args.serve,
        bind=args.bind,
        port=args.port if args.port is not None else DEFAULT_PORT,
        memory_limit=args.memory_limit,
    )


def _screen(flight: Path) -> list:
    """The flight's value problems the viewer shows; a field it cannot draw is an error."""
    from datas.errors import FlightFormatError
    from datas.flight import field_problems, read_flight

    problems = field_problems(read_flight(flight))
    for p in problems:
        if p.analysed and p.kind in ("missing", "type"):
            raise FlightFormatError(f"{flight}: {p.describe()}")
    return problems


def _cmd_view(args: argparse.Namespace) -> int:
    try:
        import rerun  # noqa: F401
    except ImportError:
        raise ConfigError(
            "datas view needs the Rerun SDK: pip install 'datas[view]' (rerun-sdk)"
        ) from None
    from datas.view.flight import view_flight
    from datas.view.target import close_recording

    target = _target(args)
    options = ViewOptions(trail_s=args.trail)
    shown = _screen(args.flight)
    serving = target.kind == "serve"
    summary, rec = view_flight(args.flight, target, options, keep_open=serving)
    rows = sum(summary.rows.values())
    where = {
        "save": f"wrote {target.save}",
        "connect": f"sent to {summary.url}",
        "spawn": f"sent to the viewer at {summary.url}",
        "serve": f"serving at {summary.url}",
    }[target.kind]
    print(
        f"{args.flight}: {where} ({len(summary.rows)} entities, {rows} rows, "
        f"{len(summary.segments)} segments; timeline gpst = GPST)"
    )
    for note in summary.notes:
        print(f"  note: {note}")
    for problem in shown:  # NaN and out-of-range values are shown as they are: say so
        print(f"  note: {problem.describe()}")
    if serving and rec is not None:
        print(f"connect a viewer with: rerun --connect {summary.url}   (Ctrl-C stops)")
        sys.stdout.flush()
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            close_recording(rec, target, timeout_s=1.0, check=False)
    return 0


def add_view(sub: argparse._SubParsersAction) -> None:
    """Register ``datas view`` on the subparsers of ``datas.cli``."""
    p = sub.add_parser(
        "view",
        help="show a recorded or simulated flight in the Rerun viewer (or save an .rrd)",
        description="Show a flight file in Rerun: the aerostat, tether, tower and mean wind "
        "in 3-D at the winch, the position in the wind frame, tension, wind, GNSS solution, "
        "device diagnostics and segment events on the gpst timeline (GPS time, not UTC). "
        "By default a local viewer is spawned, listening on localhost only.",
    )
    p.add_argument("flight", type=Path, help="the MCAP flight file")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--save", type=Path, metavar="FILE.rrd", help="write a Rerun recording, no display"
    )
    where.add_argument(
        "--connect",
        metavar="URL",
        help="send to a viewer already running, e.g. rerun+http://192.168.1.20:9876/proxy",
    )
    where.add_argument(
        "--serve",
        action="store_true",
        help="host the recording for viewers to connect to (on --bind, localhost by default)",
    )
    p.add_argument(
        "--bind",
        default=LOCALHOST,
        metavar="IP",
        help=f"address a spawned or served viewer listens on (default {LOCALHOST}; "
        "0.0.0.0 opens it to the field network)",
    )
    p.add_argument(
        "--port", type=int, default=None, help=f"viewer or server port (default {DEFAULT_PORT})"
    )
    p.add_argument(
        "--memory-limit", default="75%", help="memory limit of a spawned viewer (default 75%%)"
    )
    p.add_argument(
        "--trail", type=float, default=30.0, metavar="S", help="trail length, s (default 30)"
    )
    p.set_defaults(handler=_cmd_view)

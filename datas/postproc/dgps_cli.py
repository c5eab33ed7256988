"""The `datas dgps` subcommand: :func:`add_dgps` registers it on `datas`' subparsers.

Three forms::

    datas dgps FLIGHT.mcap [-o OUT.mcap] [--rover-device rover --base-device base]
    datas dgps --rover ROVER.log --base BASE.log [-o OUT.mcap]
    datas dgps --rover-rinex ROVER.obs --base-rinex BASE.obs --nav NAV [NAV ...] [-o OUT.mcap]

Progress goes to stderr, the summary to stdout; failures are one-line
:class:`datas.errors.DatasError`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TextIO

from datas.errors import ConfigError

__all__ = ["add_dgps"]


def _base_position(text: str) -> tuple[float, float, float]:
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        lat, lon, h = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected LAT,LON,H (degrees, degrees, ellipsoidal metres)"
        ) from None
    return lat, lon, h


_SYSTEMS = ("GPS", "GLONASS", "Galileo", "QZSS", "BeiDou", "SBAS")


def _systems(text: str) -> tuple[str, ...]:
    names = {s.lower(): s for s in _SYSTEMS}
    out = []
    for part in text.split(","):
        name = names.get(part.strip().lower())
        if name is None:
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r}: expected some of {', '.join(_SYSTEMS)}, comma-separated"
            )
        out.append(name)
    return tuple(dict.fromkeys(out))


class _Progress:
    """Stage progress on stderr: one rewritten line on a terminal, a line every 5 s elsewhere."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.every = 0.2 if self.tty else 5.0
        self.stage = ""
        self.last = 0.0
        self.dirty = False

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.monotonic()
        if stage != self.stage:
            self.end()
            self.stage, self.last = stage, -math.inf
        finished = bool(total) and done >= total
        if not finished and now - self.last < self.every:
            return
        self.last = now
        what = f"{100 * done / total:3.0f} % ({done:,}/{total:,})" if total else f"{done:,}"
        if self.tty:
            self.stream.write(f"\rdgps: {stage}: {what}\x1b[K")
            self.dirty = True
        else:
            self.stream.write(f"dgps: {stage}: {what}\n")
        self.stream.flush()

    def end(self) -> None:
        if self.dirty:
            self.stream.write("\n")
            self.stream.flush()
            self.dirty = False


def _cmd_dgps(args: argparse.Namespace) -> int:
    from datas.postproc.dgps import (
        DgpsOptions,
        default_output,
        dgps_flight,
        dgps_logs,
        dgps_rinex,
    )

    forms = [
        args.flight is not None,
        args.rover is not None or args.base is not None,
        args.rover_rinex is not None or args.base_rinex is not None,
    ]
    if sum(forms) != 1:
        raise ConfigError(
            "give one input: a FLIGHT file, or --rover and --base log files, or --rover-rinex "
            "and --base-rinex with --nav"
        )
    options = DgpsOptions(
        elevation_mask_deg=args.elevation_mask,
        ar_mode=args.ar_mode,
        ar_ratio=args.ar_ratio,
        frequencies=args.frequencies,
        systems=tuple(args.systems),
        troposphere=args.troposphere,
        interpolate_base=args.interpolate_base,
        base_position=args.base_position,
        base_average=args.base_average,
        rinex_version=args.rinex_version,
    )
    progress = None if args.quiet else _Progress(sys.stderr)
    common = {"options": options, "rinex_dir": args.rinex_dir, "progress": progress}
    try:
        if args.flight is not None:
            out = args.output or default_output(args.flight)
            r = dgps_flight(
                args.flight,
                out,
                rover_device=args.rover_device,
                base_device=args.base_device,
                nav=args.nav or (),
                **common,
            )
        elif forms[1]:
            if args.rover is None or args.base is None:
                raise ConfigError("give both --rover and --base (NovAtel log files)")
            out = args.output or default_output(args.rover)
            r = dgps_logs(args.rover, args.base, out, nav=args.nav or (), **common)
        else:
            if args.rover_rinex is None or args.base_rinex is None or not args.nav:
                raise ConfigError(
                    "give --rover-rinex, --base-rinex and --nav (RINEX observation and "
                    "navigation files)"
                )
            out = args.output or default_output(args.rover_rinex)
            r = dgps_rinex(args.rover_rinex, args.base_rinex, args.nav, out, **common)
    finally:
        if progress is not None:
            progress.end()
    if args.json:
        text = json.dumps(r.to_json(), indent=2)
        if args.json == "-":
            print(text)
            return 0
        Path(args.json).write_text(text + "\n")
    counts = ", ".join(f"{n} {q}" for q, n in sorted(r.counts.items(), key=lambda x: -x[1]))
    print(
        f"{r.output}: {r.fixed}/{r.epochs} epochs fixed ({100 * r.fix_rate:.1f} %; "
        f"{counts or 'no solution'}), {r.epochs} of {r.rover_epochs} rover epochs solved"
    )
    if r.fixed:
        lo, hi = r.length_range_m
        print(
            f"  baseline (fixed): {r.length_mean_m:.4f} m mean, {1e3 * r.length_scatter_m:.1f} mm "
            f"scatter, {lo:.4f} to {hi:.4f} m"
        )
    print(f"  base: {r.base.describe()}")
    print(f"  RTKLIB: {options.describe()}; {r.epochs_per_s:,.0f} epochs/s, {r.run_time_s:.1f} s")
    for f in r.rinex_files or ((r.pos_file,) if r.pos_file else ()):
        print(f"  wrote {f}")
    for note in r.notes:
        print(f"  note: {note}")
    return 0


def add_dgps(sub: argparse._SubParsersAction) -> None:
    """Register ``datas dgps`` on the subparsers of ``datas``' argument parser."""
    p = sub.add_parser(
        "dgps",
        help="post-process the rover/base carrier-phase baseline (RTKLIB) into /dgps/rover_enu",
        description="Compute the rover antenna's position relative to the base antenna with "
        "RTKLIB's kinematic filter (fix-and-hold by default) from the receivers' raw NovAtel "
        "bytes in a flight file (/raw/<device>), from two NovAtel log files, or from RINEX, "
        "and write /dgps/rover_enu into a copy of the flight (NAME.dgps.mcap).",
    )
    p.add_argument("flight", type=Path, nargs="?", help="the MCAP flight file")
    p.add_argument(
        "-o", "--output", type=Path, help="the flight file written (default: NAME.dgps.mcap)"
    )
    src = p.add_argument_group("inputs other than a flight's /raw topics")
    src.add_argument(
        "--rover-device", default="rover", metavar="NAME", help="rover's /raw/NAME (rover)"
    )
    src.add_argument(
        "--base-device", default="base", metavar="NAME", help="base's /raw/NAME (base)"
    )
    src.add_argument("--rover", type=Path, metavar="FILE", help="rover NovAtel log file")
    src.add_argument("--base", type=Path, metavar="FILE", help="base NovAtel log file")
    src.add_argument("--rover-rinex", type=Path, metavar="FILE", help="rover RINEX observations")
    src.add_argument("--base-rinex", type=Path, metavar="FILE", help="base RINEX observations")
    src.add_argument(
        "--nav",
        type=Path,
        action="append",
        metavar="FILE",
        help="RINEX navigation file (repeat for more); needed with --rover-rinex",
    )
    b = p.add_argument_group("base position (default: datas.site, or the RINEX header)")
    b.add_argument(
        "--base-position",
        type=_base_position,
        metavar="LAT,LON,H",
        help="the base antenna, WGS84 degrees and ellipsoidal metres",
    )
    b.add_argument(
        "--base-average",
        action="store_true",
        help="average the base receiver's own solutions (BESTPOS/BESTXYZ, else RTKLIB's)",
    )
    o = p.add_argument_group("processing")
    o.add_argument("--elevation-mask", type=float, default=15.0, metavar="DEG", help="degrees (15)")
    o.add_argument(
        "--ar-mode",
        choices=("fix-and-hold", "continuous", "instantaneous", "off"),
        default="fix-and-hold",
        help="integer ambiguity resolution (default fix-and-hold)",
    )
    o.add_argument(
        "--ar-ratio", type=float, default=3.0, metavar="R", help="ratio-test threshold (3)"
    )
    o.add_argument("--frequencies", type=int, choices=(1, 2), default=2, help="L1 or L1+L2 (2)")
    o.add_argument(
        "--systems",
        type=_systems,
        default=("GPS",),
        metavar="SYS,...",
        help=f"GNSS used, comma-separated: {', '.join(_SYSTEMS)} (GPS)",
    )
    o.add_argument(
        "--troposphere",
        choices=("saastamoinen", "off"),
        default="saastamoinen",
        help="troposphere model at both antennas (saastamoinen)",
    )
    o.add_argument(
        "--interpolate-base",
        action="store_true",
        help="interpolate base observations to the rover epochs",
    )
    w = p.add_argument_group("outputs")
    w.add_argument(
        "--rinex-dir",
        type=Path,
        metavar="DIR",
        help="also keep the RINEX files (observations, navigation) and RTKLIB's .pos here",
    )
    w.add_argument(
        "--rinex-version", choices=("3.03", "2.11"), default="3.03", help="of the files kept"
    )
    w.add_argument("--json", metavar="FILE", help="also write the summary as JSON ('-': stdout)")
    w.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=_cmd_dgps)

"""``python -m bench.pageflight OUT.mcap --lengths 15 30 45 --minutes 5 --seed 3
--effect vertical_gusts:sigma_w=0.8,L_w=20``"""

from __future__ import annotations

import argparse
import json
import sys
import time

from bench.pageflight.flight import write_page_flight
from bench.pageflight.params import parse_effect_option


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m bench.pageflight",
        description="Write a flight file simulated from docs/baseline-model.md alone.",
    )
    ap.add_argument("out", help="the MCAP file to write")
    ap.add_argument("--lengths", type=float, nargs="+", default=[15.0, 30.0, 45.0])
    ap.add_argument("--minutes", type=float, default=5.0, help="kept minutes per segment")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--u-ref", type=float, default=4.55, help="mean wind at 10 m (m/s)")
    ap.add_argument("--intensity", type=float, default=0.22, help="sigma_u / U_ref at 10 m")
    ap.add_argument("--shear", type=float, default=0.11, help="power-law exponent m")
    ap.add_argument("--direction", type=float, default=247.3, help="wind FROM, deg from north")
    ap.add_argument("--gap", type=float, default=75.0, help="seconds between segments")
    ap.add_argument(
        "--effect",
        action="append",
        default=[],
        metavar="ID:K=V,...",
        help="an effect of the page's last table, e.g. vertical_gusts:sigma_w=0.8,L_w=20",
    )
    ap.add_argument("--summary", help="write the truth summary as JSON here")
    args = ap.parse_args(argv)
    effects = dict(parse_effect_option(e) for e in args.effect)
    t0 = time.perf_counter()
    summary = write_page_flight(
        args.out,
        lengths=tuple(args.lengths),
        minutes=args.minutes,
        U_ref=args.u_ref,
        I=args.intensity,
        m=args.shear,
        seed=args.seed,
        effects=effects,
        direction_from_deg=args.direction,
        gap_s=args.gap,
    )
    for s in summary["segments"]:
        st = s["stats"]
        print(
            f"L {s['L']:g} m: dt {s['dt']:.3e} s, {s['sim_per_wall']:.0f}x real time; "
            f"x {st['x']:.2f} z {st['z']:.2f} sx {st['sigma_x']:.2f} sy {st['sigma_y']:.2f} "
            f"sz {st['sigma_z']:.2f} theta {st['theta']:.3f} T {st['T']:.1f} sT {st['sigma_T']:.1f}"
        )
    print(f"wrote {args.out} in {time.perf_counter() - t0:.0f} s")
    if args.summary:
        with open(args.summary, "w") as fh:
            json.dump(summary, fh, indent=2, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Check against the page's Flight 9 table (ensemble of seeds, truth statistics).

``python -m bench.pageflight.validate --lengths 45 15 --seeds 8 [--dt-factor 0.6]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from bench.pageflight import params as prm
from bench.pageflight.segment import paper_stats, simulate_segment

#: the page's table: L -> statistic -> (ensemble mean, ensemble sd)
REFERENCE: dict[int, dict[str, tuple[float, float]]] = {
    15: {
        "x": (-9.23, 0.23),
        "z": (15.83, 0.13),
        "sigma_x": (2.25, 0.08),
        "sigma_y": (2.59, 0.10),
        "sigma_z": (1.32, 0.09),
        "theta": (0.546, 0.013),
        "T": (163.3, 1.5),
        "sigma_T": (18.8, 1.3),
    },
    30: {
        "x": (-18.33, 0.41),
        "z": (27.65, 0.27),
        "sigma_x": (3.67, 0.16),
        "sigma_y": (4.22, 0.19),
        "sigma_z": (2.44, 0.15),
        "theta": (0.598, 0.014),
        "T": (168.4, 1.8),
        "sigma_T": (19.5, 1.4),
    },
    45: {
        "x": (-27.99, 0.58),
        "z": (39.09, 0.41),
        "sigma_x": (4.89, 0.20),
        "sigma_y": (5.51, 0.29),
        "sigma_z": (3.52, 0.20),
        "theta": (0.631, 0.014),
        "T": (171.9, 2.1),
        "sigma_T": (20.1, 1.5),
    },
}
MEANS = ("x", "z", "theta", "T")


def ensemble(
    L: float, seeds: list[int], dt_factor: float = 0.6, window: float = 600.0
) -> tuple[dict[str, np.ndarray], float, float]:
    ph = prm.Effects().physics(float(L), 4.55, 0.11, 0.22)
    rows: dict[str, list[float]] = {}
    wall = 0.0
    dt = 0.0
    for s in seeds:
        rng = np.random.default_rng(np.random.SeedSequence([s, 9, int(L)]))
        seg = simulate_segment(ph, window, rng, dt_factor=dt_factor)
        wall += seg.wall_s
        dt = seg.dt
        for k, v in paper_stats(seg, window).items():
            rows.setdefault(k, []).append(v)
    return {k: np.array(v) for k, v in rows.items()}, wall, dt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.pageflight.validate")
    ap.add_argument("--lengths", type=int, nargs="+", default=[45, 15])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--dt-factor", type=float, default=0.6)
    ap.add_argument("--dump", help="write every seed's statistics as JSON here")
    args = ap.parse_args(argv)
    dump: dict[str, dict[str, list[float]]] = {}
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    bad = 0
    for L in args.lengths:
        t0 = time.perf_counter()
        st, wall, dt = ensemble(L, seeds, args.dt_factor)
        dump[str(L)] = {k: v.tolist() for k, v in st.items()}
        sim_s = len(seeds) * (120.0 + 600.0 + 2.0)
        print(
            f"L = {L} m: {len(seeds)} seeds, dt {dt:.3e} s, {sim_s / wall:.0f} simulated s per "
            f"wall s ({time.perf_counter() - t0:.0f} s)"
        )
        print(f"  {'stat':8s} {'page':>16s} {'this':>16s} {'diff':>8s} {'tol':>5s}")
        for k, (ref, rsd) in REFERENCE[L].items():
            v = st[k]
            tol = 0.03 if k in MEANS else 0.10
            d = (v.mean() - ref) / abs(ref)
            ok = abs(d) <= tol
            bad += not ok
            print(
                f"  {k:8s} {ref:9.3f} ({rsd:5.3f}) {v.mean():9.3f} ({v.std(ddof=1):5.3f})"
                f" {100 * d:+7.1f}% {int(tol * 100):4d}% {'ok' if ok else 'OUT'}"
            )
        for k in ("y", "theta_of_mean", "F_lat_mean"):
            print(f"  {k:14s} {st[k].mean():9.3f} ({st[k].std(ddof=1):5.3f})")
        sys.stdout.flush()
    if args.dump:
        with open(args.dump, "w") as fh:
            json.dump({"seeds": seeds, "dt_factor": args.dt_factor, "stats": dump}, fh, indent=1)
    print("all within tolerance" if not bad else f"{bad} statistic(s) out of tolerance")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())

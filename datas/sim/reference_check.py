"""Check the simulator against the baseline page's reference figures.

Run as ``python -m datas.sim.reference_check`` (see ``--help``). By default: the Flight 9
table (8 seeds per length, 720 s segments, first 120 s dropped, ensembles on 2 processes),
the RK4 stable steps, and the linear model of Table 5. Options add the scheme comparison
(IMEX against RK4 on the same seeds) and the step-halving check of RK4.

Tolerances (baseline page): the ensemble mean of each statistic within 3 % of the page's for
the means (x, z, theta, T) and within 10 % for the standard deviations (sigma_x, sigma_y,
sigma_z, sigma_T). The across-seed spread is printed for information.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from datas.sim.config import SimConfig, resolve
from datas.sim.integrator import rk4_stable_step
from datas.sim.linear import linearize, rk4_stable_step_jacobian
from datas.sim.run import simulate_segment
from datas.sim.stats import STAT_NAMES, SegmentStats, ensemble_stats, segment_stats

__all__ = ["PAGE_FLIGHT9", "PAGE_STABLE_STEPS", "run_ensemble", "main"]

#: The page's Flight 9 table: {L: {stat: (mean, std across 8 seeds)}}.
PAGE_FLIGHT9: dict[int, dict[str, tuple[float, float]]] = {
    15: dict(
        zip(
            STAT_NAMES,
            [
                (-9.23, 0.23),
                (15.83, 0.13),
                (2.25, 0.08),
                (2.59, 0.10),
                (1.32, 0.09),
                (0.546, 0.013),
                (163.3, 1.5),
                (18.8, 1.3),
            ],
            strict=True,
        )
    ),
    30: dict(
        zip(
            STAT_NAMES,
            [
                (-18.33, 0.41),
                (27.65, 0.27),
                (3.67, 0.16),
                (4.22, 0.19),
                (2.44, 0.15),
                (0.598, 0.014),
                (168.4, 1.8),
                (19.5, 1.4),
            ],
            strict=True,
        )
    ),
    45: dict(
        zip(
            STAT_NAMES,
            [
                (-27.99, 0.58),
                (39.09, 0.41),
                (4.89, 0.20),
                (5.51, 0.29),
                (3.52, 0.20),
                (0.631, 0.014),
                (171.9, 2.1),
                (20.1, 1.5),
            ],
            strict=True,
        )
    ),
}

#: The page's RK4 stable steps (s) for Flight 9, n = 10.
PAGE_STABLE_STEPS: dict[int, float] = {15: 8.5e-5, 30: 6.4e-4, 45: 9.2e-4}

MEAN_TOL = 0.03
STD_TOL = 0.10


def _one(args: tuple[SimConfig, float, float, int]) -> SegmentStats:
    config, L, duration_s, seed = args
    return segment_stats(simulate_segment(config, L, duration_s, seed))


def run_ensemble(
    config: SimConfig,
    L: float,
    seeds: Sequence[int],
    duration_s: float = 720.0,
    jobs: int = 2,
) -> list[SegmentStats]:
    """Statistics of one segment per seed, on ``jobs`` processes (same order as seeds)."""
    work = [(config, L, duration_s, int(s)) for s in seeds]
    if jobs <= 1:
        return [_one(w) for w in work]
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        return list(ex.map(_one, work))


def _is_std(name: str) -> bool:
    return name.startswith("sigma")


def check_table(
    config: SimConfig, lengths: Sequence[int], seeds: Sequence[int], jobs: int
) -> tuple[bool, dict[int, list[SegmentStats]]]:
    """Print ours against the page per cell with PASS/FAIL; True if all pass."""
    ok = True
    all_stats = {}
    print(
        f"Flight 9 table: scheme {config.scheme}, {len(seeds)} seeds "
        f"({seeds[0]}..{seeds[-1]}), 720 s with the first 120 s dropped"
    )
    print(
        f"{'L':>3} {'stat':8} {'ours mean (sd)':>20} {'page mean (sd)':>20} "
        f"{'diff':>7} {'tol':>5} {'sd ratio':>8}  result"
    )
    for L in lengths:
        t0 = time.perf_counter()
        stats = run_ensemble(config, L, seeds, jobs=jobs)
        all_stats[L] = stats
        ens = ensemble_stats(stats)
        for name in STAT_NAMES:
            m, s = ens[name]
            pm, ps = PAGE_FLIGHT9[L][name]
            rel = (m - pm) / abs(pm)
            tol = STD_TOL if _is_std(name) else MEAN_TOL
            passed = abs(rel) <= tol
            ok &= passed
            print(
                f"{L:>3} {name:8} {m:>11.3f} ({s:6.3f}) {pm:>11.3f} ({ps:6.3f}) "
                f"{100 * rel:>+6.1f}% {100 * tol:>4.0f}% {s / ps:>8.2f}  "
                f"{'PASS' if passed else 'FAIL'}"
            )
        print(f"    ({time.perf_counter() - t0:.1f} s wall for L = {L} m)")
    return ok, all_stats


def check_steps(lengths: Sequence[int]) -> bool:
    """RK4 stable steps, analytic and from the Jacobian, against the page (within 3 %)."""
    ok = True
    print("RK4 stable step (Flight 9, n = 10): analytic axial chain | Jacobian eigenvalues | page")
    for L in lengths:
        h_a = rk4_stable_step(resolve(SimConfig(), L))
        h_j = rk4_stable_step_jacobian(SimConfig(), L)
        page = PAGE_STABLE_STEPS[L]
        passed = abs(h_j / page - 1) <= 0.03 and abs(h_a / page - 1) <= 0.03
        ok &= passed
        verdict = "PASS" if passed else "FAIL"
        print(f"  L = {L:2d} m: {h_a:.3e} s | {h_j:.3e} s | {page:.1e} s  {verdict}")
    return ok


def check_linear() -> bool:
    """Table 5 at L = 45 m, U = 1 m/s (the page's figures and tolerances)."""
    lin = linearize()
    px, py = lin.pendulum()
    axial = lin.axial()
    strings = lin.string_modes(2)
    rock = lin.rocking()
    n_osc = len(lin.oscillatory)
    n_real = lin.real.size
    checks = [
        ("eigenvalues", lin.eigenvalues.size, 66, lin.eigenvalues.size == 66),
        ("oscillatory pairs", n_osc, 32, n_osc == 32),
        ("real eigenvalues", n_real, 2, n_real == 2),
        ("max real part (1/s)", lin.max_real_part(), "<= 1e-6", lin.max_real_part() <= 1e-6),
        (
            "axial mode (rad/s)",
            axial.omega,
            "7.28-7.31 +-3%",
            7.28 * 0.97 <= axial.omega <= 7.31 * 1.03,
        ),
        (
            "string fundamental (rad/s)",
            strings[0].omega,
            "21.05-21.14 +-3%",
            21.05 * 0.97 <= strings[0].omega <= 21.14 * 1.03,
        ),
        (
            "string 2nd harmonic (rad/s)",
            strings[1].omega,
            "41.45-42.28 +-3%",
            41.45 * 0.97 <= strings[1].omega <= 42.28 * 1.03,
        ),
        ("pendulum omega (rad/s)", px.omega, "0.322 +-0.02", abs(px.omega - 0.322) <= 0.02),
        ("pendulum zeta_x", px.zeta, "0.383 +-0.02", abs(px.zeta - 0.383) <= 0.02),
        ("pendulum zeta_y", py.zeta, "0.191 +-0.02", abs(py.zeta - 0.191) <= 0.02),
        (
            "rocking omega (rad/s)",
            rock[0].omega if rock else float("nan"),
            "5.13, zeta < 0.01",
            bool(rock) and abs(rock[0].omega - 5.13) <= 0.05 and all(m.zeta < 0.01 for m in rock),
        ),
    ]
    print("Linear model, Table 5 (L = 45 m, U = 1 m/s uniform, n = 10):")
    ok = True
    for name, value, want, passed in checks:
        ok &= bool(passed)
        v = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {name:28} {v:>10}   page {want:18} {'PASS' if passed else 'FAIL'}")
    return ok


def _max_rel(a: list[SegmentStats], b: list[SegmentStats], name: str) -> float:
    va = np.array([getattr(s, name) for s in a])
    vb = np.array([getattr(s, name) for s in b])
    return float(np.max(np.abs(va - vb) / np.abs(vb)))


def check_schemes(
    lengths: Sequence[int],
    seeds: Sequence[int],
    jobs: int,
    fast: dict[int, list[SegmentStats]] | None = None,
) -> bool:
    """IMEX against RK4 (0.6 of its limit) on the same seeds: every statistic within 1 %."""
    ok = True
    print(f"IMEX against RK4 on seeds {list(seeds)}: largest relative difference per statistic")
    for L in lengths:
        a = (fast or {}).get(L) or run_ensemble(SimConfig(scheme="imex"), L, seeds, jobs=jobs)
        a = a[: len(seeds)]
        t0 = time.perf_counter()
        b = run_ensemble(SimConfig(scheme="rk4"), L, seeds, jobs=jobs)
        diffs = {nm: _max_rel(a, b, nm) for nm in STAT_NAMES}
        passed = max(diffs.values()) < 0.01
        ok &= passed
        txt = " ".join(f"{nm} {100 * d:.3f}%" for nm, d in diffs.items())
        print(
            f"  L = {L:2d} m: {txt}  {'PASS' if passed else 'FAIL'} "
            f"(RK4 {time.perf_counter() - t0:.0f} s wall)"
        )
    return ok


def check_halving(lengths: Sequence[int], seeds: Sequence[int], jobs: int) -> bool:
    """RK4 at 0.6 and at 0.3 of its stable step: every statistic within 1 %."""
    ok = True
    print(f"RK4 step halving (0.6 -> 0.3 of the limit) on seeds {list(seeds)}")
    for L in lengths:
        a = run_ensemble(SimConfig(scheme="rk4", rk4_step_fraction=0.6), L, seeds, jobs=jobs)
        b = run_ensemble(SimConfig(scheme="rk4", rk4_step_fraction=0.3), L, seeds, jobs=jobs)
        diffs = {nm: _max_rel(a, b, nm) for nm in STAT_NAMES}
        passed = max(diffs.values()) < 0.01
        ok &= passed
        txt = " ".join(f"{nm} {100 * d:.4f}%" for nm, d in diffs.items())
        print(f"  L = {L:2d} m: {txt}  {'PASS' if passed else 'FAIL'}")
    return ok


def main(argv: Sequence[str] | None = None) -> int:
    """Run the checks; exit status 0 if all pass."""
    p = argparse.ArgumentParser(
        prog="python -m datas.sim.reference_check",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seeds", type=int, default=8, help="seeds per length (0..N-1), default 8")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--scheme", default="imex", choices=["imex", "rk4"])
    p.add_argument("--lengths", default="15,30,45")
    p.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    p.add_argument("--no-table", action="store_true", help="skip the Flight 9 table")
    p.add_argument(
        "--schemes",
        type=int,
        default=0,
        metavar="K",
        help="also compare IMEX with RK4 on the first K seeds",
    )
    p.add_argument(
        "--halving",
        type=int,
        default=0,
        metavar="K",
        help="also halve RK4's step on the first K seeds (slow at 15 m)",
    )
    a = p.parse_args(argv)
    lengths = [int(x) for x in a.lengths.split(",")]
    seeds = list(range(a.first_seed, a.first_seed + a.seeds))
    ok = True
    ok &= check_steps(lengths)
    print()
    ok &= check_linear()
    print()
    fast = None
    if not a.no_table:
        passed, fast = check_table(replace(SimConfig(), scheme=a.scheme), lengths, seeds, a.jobs)
        ok &= passed
        print()
        if a.scheme != "imex":
            fast = None
    if a.schemes:
        ok &= check_schemes(lengths, seeds[: a.schemes], a.jobs, fast)
        print()
    if a.halving:
        ok &= check_halving(lengths, seeds[: a.halving], a.jobs)
        print()
    print("ALL PASS" if ok else "SOME CHECKS FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

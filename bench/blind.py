"""The blind harness (`make blind`): concealed effects, diagnosed without being told.

A secret seed draws, for each case, one effect of the baseline page's last table (or two,
or none) and a moderate size for it, simulates a three-segment flight with it hidden,
writes it to a flight file that does not name it, and runs `datas diagnose` on it. At the
end it prints the confusion matrix, the parameter errors (|fitted - true| / |true -
baseline|, as the page defines), the false-alarm rate on the `none` cases and the held-out
improvement, against the issue's targets (90 % named, parameters within 25 %, no false
alarm).

Usage: ``python -m bench.blind [--cases 22] [--minutes 7.5] [--seed SECRET] [--seeds 8]
[--out out/blind] [--generator pageflight] [--only 0,9]``, or ``--summary
out/blind/truth.json`` for the figures of a finished run (the diagnoses' time only). The
secret defaults to the environment's DATAS_BLIND_SEED or a fixed value; the cases' truths
are written to ``truth.json`` only after the diagnoses. With ``--generator pageflight`` the
case flights come from :mod:`bench.pageflight`, an independent implementation of the
baseline page (the same draws, another program's files). ``--only`` diagnoses a subset of
the same run's cases (to re-check some after a change). ``--flights-only`` writes the case
flights and stops; ``--reuse-flights`` then diagnoses them as they are (a note beside each,
``caseNN.made.json``, checks that it is the flight this secret, generator and segment
length make):
the independent generator can run apart from the diagnoses, and a changed diagnosis
can be judged on the same files.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from datas.diagnose.effects import EFFECTS
from datas.diagnose.run import DiagnoseOptions, diagnose_flight
from datas.diagnose.simsource import effects_from_settings
from datas.sim.config import SimConfig
from datas.sim.output import FlightSpec, simulate_flight, write_flight

#: Moderate sizes: (low, high) of the primary parameter, and secondary parameter ranges.
SIZES: dict[str, tuple[tuple[float, float], dict[str, tuple[float, float]]]] = {
    "vertical_gusts": ((0.5, 1.0), {"L_w": (15.0, 30.0)}),
    "wind_direction_meander": ((8.0, 16.0), {"tau": (80.0, 200.0)}),
    "lateral_forcing": ((1.6, 2.4), {}),
    "turbulence_intensity": ((1.3, 1.6), {}),
    "turbulence_length_scale": ((2.0, 3.0), {}),
    "wind_shear": ((0.19, 0.25), {}),
    "drag_coefficient": ((0.70, 0.80), {}),
    "tether_stiffness": ((1.5e4, 2.5e4), {}),
    "added_mass": ((0.9, 1.2), {}),
    "tension_time_offset": ((0.15, 0.4), {}),
    "position_noise": ((0.12, 0.25), {}),
}
HARD = ("tension_time_offset", "vertical_gusts")  # hard to see: no variance / under turbulence


def draw_cases(rng: np.random.Generator, n: int) -> list[dict[str, dict[str, float]]]:
    """At least 3 `none`, every effect once, two two-effect cases, the rest random (for n >= 16;
    a smaller n takes a random subset of those)."""
    ids = list(SIZES)
    cases: list[list[str]] = [[] for _ in range(3)] + [[e] for e in ids]
    cases += [["vertical_gusts", "lateral_forcing"], ["tension_time_offset", "drag_coefficient"]]
    while len(cases) < n:
        cases.append([str(rng.choice(ids))])
    order = rng.permutation(len(cases))
    out = []
    for k in order[:n]:  # fewer than the full set: a random subset of it
        settings = {}
        for eid in cases[k]:
            (lo, hi), secondary = SIZES[eid]
            params = {EFFECTS[eid].primary: float(rng.uniform(lo, hi))}
            params.update({p: float(rng.uniform(a, b)) for p, (a, b) in secondary.items()})
            settings[eid] = params
        out.append(settings)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.blind", description=__doc__)
    ap.add_argument("--cases", type=int, default=22)
    ap.add_argument("--minutes", type=float, default=7.5, help="minutes a segment")
    ap.add_argument("--seed", type=int, default=int(os.environ.get("DATAS_BLIND_SEED", 20051228)))
    ap.add_argument("--seeds", type=int, default=8, help="ensemble size of each diagnosis")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/blind"))
    ap.add_argument(
        "--generator",
        choices=("datas", "pageflight"),
        default="datas",
        help="who writes the case flights: the project's simulator, or bench.pageflight (an "
        "independent implementation of the baseline page that imports nothing from datas)",
    )
    ap.add_argument(
        "--only",
        type=lambda s: {int(k) for k in s.split(",")},
        metavar="I,J,...",
        help="diagnose only these cases (the draws, flights and seeds are those of the full run)",
    )
    ap.add_argument(
        "--summary", type=Path, metavar="TRUTH_JSON", help="print the figures of a finished run"
    )
    ap.add_argument("--flights-only", action="store_true", help="write the case flights, stop")
    ap.add_argument(
        "--reuse-flights",
        action="store_true",
        help="diagnose the case flights --flights-only wrote in --out (same secret, generator, "
        "minutes) instead of writing them again",
    )
    args = ap.parse_args(argv)
    if args.summary is not None:  # the figures of a finished run, again
        records = json.loads(args.summary.read_text())
        _summary(records, sum(r["seconds"] for r in records))
        return 0
    rng = np.random.default_rng(args.seed)
    cases = draw_cases(rng, args.cases)
    args.out.mkdir(parents=True, exist_ok=True)
    spec = FlightSpec(segment_s=args.minutes * 60.0, name="blind case", truth_rate_hz=0.0)
    made_by = {"seed": args.seed, "generator": args.generator, "minutes": args.minutes}
    records = []
    t_all = time.perf_counter()
    for i, truth in enumerate(cases):
        path = args.out / f"case{i:02d}.mcap"
        seed = int(rng.integers(1 << 30))
        if args.only is not None and i not in args.only:
            continue
        manifest = path.with_suffix(".made.json")  # who wrote the case's flight, how
        if args.reuse_flights:
            written = json.loads(manifest.read_text()) if manifest.exists() else None
            if written != dict(made_by, case=i) or not path.exists():
                print(
                    f"blind: {path}: expected the flight --flights-only writes with {made_by}, "
                    f"found {'no flight' if not path.exists() else written}",
                    file=sys.stderr,
                )
                return 2
        else:
            manifest.unlink(missing_ok=True)
            if args.generator == "pageflight":
                from bench.pageflight import write_page_flight

                write_page_flight(path, minutes=args.minutes, seed=seed, effects=truth)
            else:
                cfg = SimConfig(effects=effects_from_settings(truth))
                write_flight(path, simulate_flight(cfg, spec, seed), notes="", truth=False)
            manifest.write_text(json.dumps(dict(made_by, case=i)) + "\n")
        if args.flights_only:
            print(f"case {i:2d}: written ({path})", flush=True)
            continue
        t0 = time.perf_counter()
        res, ctx = diagnose_flight(path, DiagnoseOptions(seeds=args.seeds, workers=args.workers))
        chosen = {c.effect: c.params for c in res.chosen}
        rec = {
            "case": i,
            "truth": truth,
            "verdict": res.verdict,
            "chosen": chosen,
            "uncertainty": {c.effect: c.uncertainty for c in res.chosen},
            "held": {c.effect: c.held for c in res.chosen if c.held},
            "fit": res.fit,
            "at_range_end": res.at_range_end,
            "stopped_at_range_end": res.stopped_at_range_end,
            "seconds": time.perf_counter() - t0,
            "simulations": res.simulations,
            "top": [c.effect for c in res.candidates[:3]],
        }
        records.append(rec)
        named = sorted(chosen) or ["none"]
        print(
            f"case {i:2d}: {', '.join(sorted(truth)) or 'none':45s} -> {', '.join(named):45s}"
            f" {rec['seconds']:5.0f} s, {rec['simulations']:3d} flights",
            flush=True,
        )
    if args.flights_only:
        return 0
    (args.out / "truth.json").write_text(json.dumps(records, indent=2, default=float) + "\n")
    _summary(records, time.perf_counter() - t_all)
    return 0


def _summary(records: list[dict], wall_s: float) -> None:
    confusion: Counter[tuple[str, str]] = Counter()
    effects_total = effects_named = 0
    errors: list[tuple[str, str, float]] = []
    covered: list[bool] = []  # the truth within two stated uncertainties of the fit
    none_cases = false_alarms = 0
    extras: list[tuple[int, str]] = []  # effects named that the case did not have
    held = []
    for r in records:
        truth, chosen = r["truth"], r["chosen"]
        if truth:
            extras += [(r["case"], e) for e in sorted(chosen) if e not in truth]
        if not truth:
            none_cases += 1
            false_alarms += bool(chosen)
            confusion[("none", ",".join(sorted(chosen)) or "none")] += 1
            continue
        for eid, params in truth.items():
            effects_total += 1
            hit = eid in chosen
            effects_named += hit
            confusion[(eid, eid if hit else (",".join(sorted(chosen)) or "none"))] += 1
            if hit:
                spec = EFFECTS[eid]
                base = spec.baseline
                for p, v in params.items():
                    if p in chosen[eid]:
                        b = base if p == spec.primary else None
                        if b is None:
                            continue  # secondary parameters are held, not fitted
                        errors.append((eid, p, abs(chosen[eid][p] - v) / abs(v - b)))
                        u = r.get("uncertainty", {}).get(eid, {}).get(p)
                        if u is not None:
                            covered.append(abs(chosen[eid][p] - v) <= 2 * u)
        f = r["fit"]
        if f.get("heldout_before"):
            held.append(1 - f["heldout_after"] / f["heldout_before"])
    print("\nconfusion (truth -> named):")
    for (t, n), c in sorted(confusion.items()):
        print(f"  {t:26s} -> {n:40s} {c}")
    rate = effects_named / max(effects_total, 1)
    within = [e for e in errors if e[2] <= 0.25]
    print(
        f"\neffects named correctly: {effects_named}/{effects_total} = {100 * rate:.0f} % "
        "(target >= 90 %)"
    )
    print(
        f"parameters within 25 %: {len(within)}/{len(errors)}; errors: "
        + ", ".join(f"{e}:{p} {100 * x:.0f} %" for e, p, x in errors)
    )
    if covered:
        print(
            f"truth within 2 stated uncertainties of the fit: {sum(covered)}/{len(covered)} "
            "(about 95 % expected where the uncertainty is honest)"
        )
    print(
        f"extra effects named beside the true ones: {len(extras)} in "
        f"{len({c for c, _ in extras})} of {len(records) - none_cases} cases"
        + (": " + ", ".join(f"case {c} {e}" for c, e in extras) if extras else "")
    )
    print(f"false alarms on none: {false_alarms}/{none_cases} (target 0)")
    if held:
        print(
            f"held-out loss reduction: median {100 * float(np.median(held)):.0f} % over "
            f"{len(held)} fitted cases"
        )
    sims = sum(r.get("simulations", 0) for r in records)
    print(
        f"wall time: {wall_s / 60:.1f} min for {len(records)} cases"
        + (f" ({sims} simulated flights)" if sims else "")
    )


if __name__ == "__main__":
    sys.exit(main())

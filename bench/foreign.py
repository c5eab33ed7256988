"""Diagnose flights written by another program: bench.pageflight, built from the page alone.

Writes a few page flights (15, 30 and 45 m, ``--minutes`` each): two baselines with different
seeds and one per chosen effect of the page's last table, then runs
``datas diagnose FILE --json J --out DIR --workers 2 [--quick]`` on each and prints: case, truth,
verdict, chosen effects with their parameters (and the error against the truth, as the page
defines it), held-out loss before and after, wall times.

Run: ``python -m bench.foreign [--out DIR] [--cases baseline_a,vertical_gusts] [--quick]
[--minutes 5]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench.pageflight import EFFECT_PARAMS, write_page_flight

ROOT = Path(__file__).resolve().parents[1]
PYTHON = ROOT / ".venv" / "bin" / "python"

#: name -> (seed, effects)
CASES: dict[str, tuple[int, dict[str, dict[str, float]]]] = {
    "baseline_a": (101, {}),
    "baseline_b": (202, {}),
    "vertical_gusts": (303, {"vertical_gusts": {"sigma_w": 0.8, "L_w": 20.0}}),
    "drag_coefficient": (404, {"drag_coefficient": {"C_D": 0.75}}),
    "tension_time_offset": (505, {"tension_time_offset": {"offset": 0.25}}),
    "lateral_forcing": (606, {"lateral_forcing": {"gain": 2.0}}),
    "wind_direction_meander": (707, {"wind_direction_meander": {"sigma_theta": 12, "tau": 120}}),
}


def _fmt(params: dict[str, Any]) -> str:
    return ",".join(f"{k}={v:.3g}" for k, v in params.items())


def truth_text(effects: dict[str, dict[str, float]]) -> str:
    if not effects:
        return "none"
    return "; ".join(f"{e}:{_fmt(p)}" for e, p in effects.items())


def param_errors(
    effects: dict[str, dict[str, float]], chosen: list[dict[str, Any]]
) -> dict[str, float]:
    """|fitted - true| / |true - baseline| per parameter of a correctly chosen effect."""
    out: dict[str, float] = {}
    for c in chosen:
        true = effects.get(c["effect"])
        if not true:
            continue
        for k, v in c.get("params", {}).items():
            if k not in true:
                continue
            base = EFFECT_PARAMS[c["effect"]].get(k)
            base = 0.0 if base is None else base
            den = abs(true[k] - base)
            if den > 0:
                out[f"{c['effect']}.{k}"] = abs(float(v) - true[k]) / den
    return out


def run_case(name: str, out: Path, minutes: float, quick: bool, workers: int) -> dict[str, Any]:
    seed, effects = CASES[name]
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.mcap"
    t0 = time.perf_counter()
    summary = write_page_flight(
        path, lengths=(15.0, 30.0, 45.0), minutes=minutes, seed=seed, effects=effects
    )
    t_write = time.perf_counter() - t0
    jpath = out / f"{name}.diagnosis.json"
    cmd = [
        str(PYTHON),
        "-m",
        "datas",
        "diagnose",
        str(path),
        "--json",
        str(jpath),
        "--out",
        str(out / f"{name}-diagnosis"),
        "--workers",
        str(workers),
    ]
    if quick:
        cmd.append("--quick")
    t1 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    t_diag = time.perf_counter() - t1
    row: dict[str, Any] = {
        "case": name,
        "truth": truth_text(effects),
        "write_s": t_write,
        "diagnose_s": t_diag,
        "returncode": proc.returncode,
        "segments": [
            {"L": s["L"], **{k: s["stats"][k] for k in ("x", "sigma_y", "theta", "T")}}
            for s in summary["segments"]
        ],
    }
    (out / f"{name}.log").write_text(proc.stdout + "\n--- stderr ---\n" + proc.stderr)
    if proc.returncode != 0 or not jpath.exists():
        row["error"] = (proc.stderr.strip().splitlines() or ["(no stderr)"])[-1]
        return row
    doc = json.loads(jpath.read_text())
    row["verdict"] = doc.get("verdict")
    row["chosen"] = doc.get("chosen", [])
    row["candidates"] = [(c["effect"], c["score"]) for c in doc.get("candidates", [])[:3]]
    fit = doc.get("fit", {})
    row["heldout"] = (
        fit.get("heldout_segment_m"),
        fit.get("heldout_before"),
        fit.get("heldout_after"),
    )
    row["param_error"] = param_errors(effects, row["chosen"])
    want = set(effects) or {"none"}
    got = {c["effect"] for c in row["chosen"]} or {"none"}
    row["correct"] = bool(want & got) if effects else got == {"none"}
    return row


def print_table(rows: list[dict[str, Any]]) -> None:
    print(
        f"{'case':24s} {'truth':40s} {'verdict':12s} {'chosen (params)':44s} "
        f"{'held-out before/after':22s} {'ok':3s} {'write/diag s':>12s}"
    )
    for r in rows:
        if "error" in r:
            print(f"{r['case']:24s} {r['truth']:40s} ERROR: {r['error']}")
            continue
        ch = "; ".join(f"{c['effect']}({_fmt(c.get('params', {}))})" for c in r["chosen"])
        h, b, a = r["heldout"]
        ho = "-" if b is None else f"{h:g} m: {b:.1f} -> {a:.1f}"
        print(
            f"{r['case']:24s} {r['truth']:40s} {str(r['verdict']):12s} {ch or 'none':44s} "
            f"{ho:22s} {'yes' if r['correct'] else 'NO':3s} "
            f"{r['write_s']:5.0f}/{r['diagnose_s']:.0f}"
        )
        if r["param_error"]:
            print(
                f"{'':24s} parameter error: "
                + ", ".join(f"{k} {v:.2f}" for k, v in r["param_error"].items())
            )
        print(f"{'':24s} top candidates: " + ", ".join(f"{e} {s:.2f}" for e, s in r["candidates"]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.foreign", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/foreign"))
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ",".join(CASES))
    ap.add_argument("--quick", action="store_true", help="datas diagnose --quick")
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    names = [c.strip() for c in args.cases.split(",") if c.strip()]
    for n in names:
        if n not in CASES:
            ap.error(f"unknown case {n!r}; known: {', '.join(CASES)}")
    rows = []
    for n in names:
        print(f"== {n} ==", flush=True)
        rows.append(run_case(n, args.out, args.minutes, args.quick, args.workers))
        print_table(rows[-1:])
        sys.stdout.flush()
    print()
    print_table(rows)
    (args.out / "foreign.json").write_text(json.dumps(rows, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())

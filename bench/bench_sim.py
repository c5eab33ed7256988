"""Benchmark of the simulator: simulated seconds per wall second, one core.

For one 10-minute segment (Flight 9, n = 10) at L = 15, 30, 45 m: ``datas.sim`` with its fast
IMEX scheme and with the reference RK4 (0.6 of the stable step), and as a named reference
the same tether alone in MoorDyn (the ``moordyn`` package: the line in air above the water
surface, both ends fixed at our static equilibrium, same n, RK4 at the same step as our RK4).

Run: ``python bench/bench_sim.py [--duration 600] [--lengths 15,30,45] [--no-moordyn]``.
Targets: >= 300x real time at 45 m and >= 150x at 15 m (the IMEX scheme).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from datas.sim.config import SimConfig, resolve
from datas.sim.integrator import Model, choose_step, static_equilibrium
from datas.sim.run import simulate_segment

TARGETS = {45: 300.0, 15: 150.0}

MOORDYN_TEMPLATE = """--------------------- MoorDyn Input File ------------------------------------
datas benchmark: the aerostat's tether alone, in air (above the water surface z = 0)
----------------------- LINE TYPES ------------------------------------------
TypeName   Diam    Mass/m     EA     BA/-zeta    EI   Cd     Ca    CdAx    CaAx
(name)     (m)     (kg/m)     (N)    (N-s/-)     (-)  (-)    (-)   (-)     (-)
tether     {d}  {mu}    {EA}  {BA}        0     {C_dn}    0     0       0
---------------------- POINTS --------------------------------
ID   Attachment  X      Y     Z      Mass   Volume  CdA   Ca
(#)   (-)        (m)   (m)   (m)    (kg)   (m^3)  (m^2)  (-)
1     Fixed      0     0     {z0}    0      0      0      0
2     Fixed      {xt}  {yt}  {zt}   0      0      0      0
---------------------- LINES --------------------------------------
ID  LineType  AttachA  AttachB  UnstrLen  NumSegs   Outputs
(#)   (name)   (#)      (#)       (m)       (-)      (-)
1   tether    1        2        {L}        {n}        -
---------------------- OPTIONS -----------------------------------------
{dt}   dtM     - time step to use in mooring integration (s)
rk4      tScheme
{rho}    WtrDnsty
50       WtrDpth
{g}     g
0        TmaxIC
--------------------- need this line -------------------------------------
"""


@contextlib.contextmanager
def _quiet_fd1():
    """Silence the C library's stdout (MoorDyn prints every step it is called for)."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(null)
        os.close(saved)


def bench_ours(L: float, scheme: str, duration_s: float) -> tuple[float, float]:
    """(simulated s per wall s, dt) of one segment of our simulator."""
    cfg = SimConfig(scheme=scheme)
    t0 = time.perf_counter()
    r = simulate_segment(cfg, L, duration_s, seed=0)
    wall = time.perf_counter() - t0
    return duration_s / wall, r.dt_s


def bench_moordyn(L: float, dt: float, duration_s: float) -> float:
    """Simulated s per wall s of the tether alone in MoorDyn, RK4 at dt."""
    import moordyn

    res = resolve(SimConfig(), L)
    X0 = static_equilibrium(Model(res))
    nf = res.n - 1
    iA = 6 * nf
    # the confluence point of our equilibrium: CG + r_T along the body axis
    phi, theta = X0[iA + 3], X0[iA + 4]
    ez = np.array([np.cos(phi) * np.sin(theta), -np.sin(phi), np.cos(phi) * np.cos(theta)])
    top = X0[iA : iA + 3] + res.r_Tz * ez
    z_off = 1.0  # keep the winch above the water surface
    text = MOORDYN_TEMPLATE.format(
        d=res.d,
        mu=res.mu,
        EA=res.EA,
        BA=res.BA,
        C_dn=res.C_dn,
        z0=z_off,
        xt=f"{top[0]:.6f}",
        yt=f"{top[1]:.6f}",
        zt=f"{top[2] + z_off:.6f}",
        L=res.L,
        n=res.n,
        dt=f"{dt:.9g}",
        rho=res.rho,
        g=res.g,
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "tether.txt"
        path.write_text(text)
        with _quiet_fd1():
            system = moordyn.Create(str(path))
            moordyn.Init(system, [], [])
            chunk = 10.0
            t = 0.0
            t0 = time.perf_counter()
            while t < duration_s - 1e-9:
                moordyn.Step(system, [], [], t, chunk)
                t += chunk
            wall = time.perf_counter() - t0
            moordyn.Close(system)
    return duration_s / wall


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=600.0, help="simulated seconds (600)")
    p.add_argument("--lengths", default="15,30,45")
    p.add_argument("--no-moordyn", action="store_true")
    p.add_argument("--no-rk4", action="store_true")
    a = p.parse_args()
    lengths = [float(x) for x in a.lengths.split(",")]
    simulate_segment(SimConfig(), 45.0, 5.0, seed=0)  # compile / load the numba cache
    simulate_segment(SimConfig(scheme="rk4"), 45.0, 1.0, seed=0)
    print(
        f"one {a.duration:.0f} s segment, n = 10, one core; x = simulated s per wall s\n"
        f"{'L (m)':>5} {'dt imex':>9} {'imex x':>8} {'dt rk4':>9} {'rk4 x':>8} "
        f"{'MoorDyn x':>10} {'imex/MD':>8} {'rk4/MD':>7}  target (imex)"
    )
    ok = True
    for L in lengths:
        x_imex, dt_imex = bench_ours(L, "imex", a.duration)
        res = resolve(SimConfig(scheme="rk4"), L)
        dt_rk4 = choose_step(SimConfig(scheme="rk4"), res, 0.02)[0]
        x_rk4 = float("nan") if a.no_rk4 else bench_ours(L, "rk4", a.duration)[0]
        x_md = float("nan") if a.no_moordyn else bench_moordyn(L, dt_rk4, a.duration)
        target = TARGETS.get(int(L))
        if target is not None:
            passed = x_imex >= target
            ok &= passed
            tgt = f">= {target:.0f}x {'PASS' if passed else 'FAIL'}"
        else:
            tgt = ""
        print(
            f"{L:5.0f} {dt_imex:9.2e} {x_imex:8.0f} {dt_rk4:9.2e} {x_rk4:8.1f} "
            f"{x_md:10.1f} {x_imex / x_md:8.1f} {x_rk4 / x_md:7.2f}  {tgt}",
            flush=True,
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

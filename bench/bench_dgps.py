"""`datas dgps` on the real pairs, against RTKLIB's own figures (../shared/data/novatel/README.md).

For each pair: fixed epochs, baseline length (mean, range) and scatter over fixed epochs, RTKLIB
filter speed (rover epochs per second) and the run time of the whole pipeline, beside the
reference: the GAVLab pair (NovAtel logs, 1 Hz, 1.70 m) "543 of 545 at 1.698-1.705 m", the
2005 RINEX pair (30 s, 3.3 km) "115 of 115 at 3335.39 m, 4 mm". The GAVLab RANGECMP pair
(test2) has no reference and is shown for its speed.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "novatel"


def _line(name: str, r, reference: str) -> str:
    lo, hi = r.length_range_m
    return (
        f"{name}: {r.fixed}/{r.epochs} fixed ({100 * r.fix_rate:.1f} %, "
        f"{r.epochs}/{r.rover_epochs} rover epochs solved), length {r.length_mean_m:.4f} m "
        f"({lo:.4f}-{hi:.4f}), scatter {1e3 * r.length_scatter_m:.1f} mm; "
        f"{r.epochs_per_s:,.0f} epochs/s in RTKLIB, {r.run_time_s:.2f} s in all\n"
        f"    reference (RTKLIB): {reference}"
    )


def main() -> None:
    try:
        import pyrtklib  # noqa: F401
    except ImportError:
        print("skipped: pyrtklib (the dgps extra) is not installed")
        return
    if not DATA.is_dir():
        print(f"skipped: real NovAtel logs not found at {DATA}")
        return
    from datas.postproc.dgps import dgps_logs, dgps_rinex

    g = DATA / "gavlab"
    x = DATA / "rtklib"
    with tempfile.TemporaryDirectory() as d:
        r = dgps_logs(g / "test1_rcvr1.dat", g / "test1_rcvr2.dat", Path(d) / "gavlab.mcap")
        print(_line("GAVLab test1 (RANGEB, logs -> flight)", r, "543/545 fixed, 1.698-1.705 m"))
        r = dgps_rinex(
            x / "rtklib_30400920.05o",
            x / "rtklib_07590920.05o",
            x / "rtklib_07590920.05n",
            Path(d) / "rinex.mcap",
        )
        print(_line("RTKLIB 2005 RINEX pair", r, "115/115 fixed, 3335.39 m, 4 mm scatter"))
        r = dgps_logs(g / "test2_rcvr1.dat", g / "test2_rcvr2.dat", Path(d) / "gavlab2.mcap")
        print(_line("GAVLab test2 (RANGECMPB)", r, "none published"))


if __name__ == "__main__":
    main()

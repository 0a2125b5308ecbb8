#!/usr/bin/env python3
"""The rotating-Earth dynamic network from 35 deg N to a 250 km circular orbit at inclinations 35 (due east), 50,
70, 90 and 98 deg (not a test).

    python bench/rotating_bench.py                      # both grids, every inclination
    python bench/rotating_bench.py --grids explorer     # the explorer preset only (DynamicModel.interactive)
    python bench/rotating_bench.py --inclinations 35,70 --pass descending

Each case is the default vehicle with [model] dynamics = "rotating" and [final] inclination set, solved with
solver.solve (verdict on, re-simulation on) after a small warm-up solve (the Numba compile is not timed).
Reported per case: status, margin (stage-2 propellant left), V and gamma errors (inertial), the inclination
error of the network's trajectory and of its solve_ivp re-flight, the launch azimuth and its trim, the
sweep time (solve_time_s) and the whole call's wall time (verdict included). Run with NUMBA_NUM_THREADS=2 to
match the documented figures. Results: bench/results/rotating_bench.json.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import write_results  # noqa: E402

INCLINATIONS = (35.0, 50.0, 70.0, 90.0, 98.0)


def case(inclination: float, orbit_pass: str, grid: str) -> dict:
    from solver import default_problem, mode_class, solve
    dyn = dict(mode_class("dynamic").interactive["dynamic"]) if grid == "explorer" else {}
    p = default_problem(model={"dynamics": "rotating"}, dynamic=dyn,
                        mission={"inclination": math.radians(inclination), "orbit_pass": orbit_pass})
    t = time.perf_counter()
    sol = solve(p)
    wall = time.perf_counter() - t
    s, r = sol.summary, sol.resim
    keys = ("stage2_propellant_left_kg", "dV_rel", "dV_m_s", "dgamma_deg", "final_inclination_deg",
            "inclination_error_deg", "launch_azimuth_deg", "untrimmed_launch_azimuth_deg", "azimuth_trim_deg",
            "final_V_inertial_m_s", "final_V_relative_m_s", "max_pitch_rate_deg_s", "max_q_alpha_total",
            "max_sideslip_deg", "solve_time_s", "arcs_evaluated", "refined", "flight_time_s")
    row = dict(inclination_deg=inclination, orbit_pass=orbit_pass, grid=grid, status=sol.status, message=sol.message,
               wall_s=wall, **{k: s.get(k) for k in keys},
               resim_status=r.get("status"), resim_final_dV_m_s=r.get("final_dV_m_s"),
               resim_final_dh_m=r.get("final_dh_m"), resim_inclination_error_deg=r.get("inclination_error_deg"))
    if sol.status == "unreachable":
        row["binding"] = sol.verdict.get("binding")
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="explorer,documented", help="explorer and/or documented (comma-separated)")
    ap.add_argument("--inclinations", default=",".join(f"{i:g}" for i in INCLINATIONS))
    ap.add_argument("--pass", dest="orbit_pass", default="ascending", choices=("ascending", "descending"))
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "rotating_bench.json"))
    a = ap.parse_args(argv)
    from solver import default_problem, solve
    load = os.getloadavg()
    solve(default_problem(model={"dynamics": "rotating"}, dynamic=dict(layers=5)), verdict=False)   # compile
    rows = []
    for grid in a.grids.split(","):
        for inc in (float(x) for x in a.inclinations.split(",")):
            row = case(inc, a.orbit_pass, grid)
            rows.append(row)
            print(f"{grid:10s} i={inc:5.1f}  {row['status']:17s} margin {row['stage2_propellant_left_kg']:7.1f} kg  "
                  f"dV {100 * row['dV_rel']:+.3f} %  dgamma {row['dgamma_deg']:+.3f} deg  "
                  f"inc err {row['inclination_error_deg']:+.4f} (resim {row['resim_inclination_error_deg']:+.4f}) deg  "
                  f"Az {row['launch_azimuth_deg']:.3f} (trim {row['azimuth_trim_deg']:+.3f})  "
                  f"sweep {row['solve_time_s']:.2f} s  wall {row['wall_s']:.2f} s", flush=True)
    write_results(Path(a.out), load, threads=os.environ.get("NUMBA_NUM_THREADS", "default"), rows=rows)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

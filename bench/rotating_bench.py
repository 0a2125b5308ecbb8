#!/usr/bin/env python3
"""The rotating-Earth dynamic network from 35 deg N to a 250 km circular orbit at inclinations 35 (due east), 50,
70, 90 and 98 deg (not a test).

    python bench/rotating_bench.py                      # both grids, every inclination
    python bench/rotating_bench.py --grids explorer     # the explorer preset only (DynamicModel.interactive)
    python bench/rotating_bench.py --inclinations 35,70 --pass descending

Each case is assets/vehicles/rotating_example.toml (the default vehicle, [model] dynamics = "rotating", its
[dynamic] table the documented 3-D grid) with [final] inclination set, solved with
solver.solve (verdict on, re-simulation on) after a small warm-up solve (the Numba compile is not timed).
Reported per case: status, margin (last-stage propellant left), V and gamma errors (inertial), the inclination
error of the network's trajectory and of its solve_ivp re-flight, the launch azimuth and its trim, the
sweep time (solve_time_s), the whole call's wall time (verdict included) and the time the explorer waits for a
result: the call without its margin polish and re-simulation (solve(..., polish=False), which the explorer
finishes after showing it). Run with NUMBA_NUM_THREADS=2 to
match the documented figures. Results: bench/results/rotating_bench.json (and .md) and its section of
docs/BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import add_docs_flag, fmt, md_table, publish, timed, write_results  # noqa: E402

INCLINATIONS = (35.0, 50.0, 70.0, 90.0, 98.0)


def problem_for(inclination: float, orbit_pass: str, grid: str):
    """The rotating example vehicle (its [dynamic] table is the documented 3-D grid) at an inclination; on the
    explorer's preset (the rotating arc model's `interactive`) for grid "explorer"."""
    from solver import load_problem, mode_of
    from solver.model.resources import VEHICLES_DIR
    p = load_problem(VEHICLES_DIR / "rotating_example.toml",
                     mission={"inclination": math.radians(inclination), "orbit_pass": orbit_pass})
    if grid == "explorer":
        p = p.replace(dynamic=dict(mode_of(p).interactive["dynamic"]))
    return p


def case(inclination: float, orbit_pass: str, grid: str, repeats: int, collocation: bool) -> dict:
    from solver import solve
    p = problem_for(inclination, orbit_pass, grid)
    times, sol = timed(lambda: solve(p, certify=False), repeats)
    s, r = sol.summary, sol.resim
    keys = ("propellant_left_kg", "dV_rel", "dV_m_s", "dgamma_deg", "final_inclination_deg",
            "inclination_error_deg", "launch_azimuth_deg", "inertial_azimuth_deg", "untrimmed_launch_azimuth_deg",
            "azimuth_trim_deg", "final_V_inertial_m_s", "final_V_relative_m_s", "liftoff_V_inertial_m_s",
            "max_pitch_rate_deg_s", "max_q_alpha_total", "max_sideslip_deg", "solve_time_s", "arcs_evaluated",
            "refined", "flight_time_s")
    row = dict(inclination_deg=inclination, orbit_pass=orbit_pass, grid=grid, status=sol.status, message=sol.message,
               wall_s=statistics.median(times), times_s=times, **{k: s.get(k) for k in keys},
               resim_status=r.get("status"), resim_final_dV_m_s=r.get("final_dV_m_s"),
               resim_final_dh_m=r.get("final_dh_m"), resim_inclination_error_deg=r.get("inclination_error_deg"))
    if sol.status == "unreachable":
        row["binding"] = sol.verdict.get("binding")
    # What the explorer waits for before it shows a result: the solve without its polish and re-simulation
    # (explorer.app.solve_robust; it polishes and re-simulates once the network's path is on screen).
    first = p.replace(options={"resimulate": False})
    ftimes, fsol = timed(lambda: solve(first, polish=False, certify=False), repeats)
    row.update(first_result_s=statistics.median(ftimes), first_result_times_s=ftimes,
               first_result_margin_kg=fsol.summary.get("propellant_left_kg"))
    if collocation:
        from solver.baselines.collocation_rotating import solve_collocation_rotating
        t = time.perf_counter()
        c = solve_collocation_rotating(p, network=sol)
        row["collocation"] = dict(status=c.status, success=bool(c.success), margin_kg=c.summary.get("propellant_left_kg"),
                                  t_f=c.summary.get("final_time_s"), inclination_deg=c.summary.get("final_inclination_deg"),
                                  wall_s=time.perf_counter() - t)
        if c.success and sol.status == "optimal" and row["collocation"]["margin_kg"]:
            row["network_over_collocation_pct"] = 100 * s["propellant_left_kg"] / row["collocation"]["margin_kg"]
    return row


def markdown(rows: list) -> str:
    """The table, ratio first: the network's margin as a share of the 3-D collocation optimum's."""
    out = []
    for r in rows:
        vE = r["liftoff_V_inertial_m_s"] * math.sin(math.radians(r["inertial_azimuth_deg"]))
        c = r.get("collocation") or {}
        cm = fmt(c["margin_kg"], ".1f") if c.get("success") and c.get("margin_kg") is not None else (c.get("status") or "")
        margin = fmt(r["propellant_left_kg"], ".1f") if r["status"] == "optimal" else ""
        out.append([r["grid"], f"{r['inclination_deg']:g}", fmt(r.get("network_over_collocation_pct"), ".1f", ""),
                    margin, cm, fmt(r["first_result_s"], ".2f"), fmt(r["wall_s"], ".2f"), fmt(r["solve_time_s"], ".2f"),
                    r["status"], fmt(r["launch_azimuth_deg"], ".1f"), f"{vE:.0f}", fmt(100 * r["dV_rel"], "+.3f"),
                    fmt(r["dgamma_deg"], "+.3f"), fmt(r["inclination_error_deg"], "+.4f")])
    return md_table(["grid", "i (deg)", "network / collocation (%)", "margin (kg)", "3-D collocation (kg)",
                     "before the polish, median (s)", "solve call, median (s)", "sweep (s)", "status", "Az (deg)",
                     "v_E sin Az_i (m/s)", "dV (%)", "dγ (deg)", "inclination error (deg)"], out)


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md, from its results JSON."""
    note = ("The default vehicle from 35 deg N to a 250 km circular orbit, ascending pass "
            f"(`assets/vehicles/rotating_example.toml`), Numba threads: {data.get('threads', 'default')}, median of "
            f"{data.get('repeats', '?')} calls. \"documented\" is that file's `[dynamic]` grid, \"explorer\" the "
            "explorer's preset (`RotatingModel.interactive`). \"before the polish\" is what the explorer waits for: "
            "the solve without its margin polish and re-simulation; \"solve call\" is the whole call with the "
            "verdict, the polish and the re-simulation; \"sweep\" is the network's layer sweep. The 3-D collocation "
            "starts from the documented grid's answer, once per inclination, and serves both grids. v_E sin Az_i is "
            "the pad's inertial speed along the inertial launch azimuth.")
    return ("rotating_bench", "The dynamic network over the rotating Earth (`python bench/rotating_bench.py --collocation`)",
            markdown(data["rows"]) + "\n\n" + note)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="documented,explorer", help="documented and/or explorer (comma-separated)")
    ap.add_argument("--inclinations", default=",".join(f"{i:g}" for i in INCLINATIONS))
    ap.add_argument("--pass", dest="orbit_pass", default="ascending", choices=("ascending", "descending"))
    ap.add_argument("--repeats", type=int, default=3, help="solve calls per case; the median wall time is reported")
    ap.add_argument("--collocation", action="store_true", help="also solve the 3-D collocation from the network's guess")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "rotating_bench.json"))
    add_docs_flag(ap)
    a = ap.parse_args(argv)
    from solver import solve
    load = os.getloadavg()
    solve(problem_for(50.0, "ascending", "explorer").replace(dynamic=dict(layers=5)), verdict=False, certify=False)   # compile
    rows = []
    for grid in a.grids.split(","):
        for inc in (float(x) for x in a.inclinations.split(",")):
            # The collocation optimum does not depend on the network's grid (its guess): solved once per inclination,
            # on the documented grid's network answer, and shared by both rows.
            row = case(inc, a.orbit_pass, grid, a.repeats, a.collocation and grid == "documented")
            rows.append(row)
            print(f"{grid:10s} i={inc:5.1f}  {row['status']:17s} margin {row['propellant_left_kg']:7.1f} kg  "
                  f"dV {100 * row['dV_rel']:+.3f} %  dgamma {row['dgamma_deg']:+.3f} deg  "
                  f"inc err {row['inclination_error_deg']:+.4f} (resim {row['resim_inclination_error_deg']:+.4f}) deg  "
                  f"Az {row['launch_azimuth_deg']:.3f} (trim {row['azimuth_trim_deg']:+.3f})  "
                  f"sweep {row['solve_time_s']:.2f} s  before the polish {row['first_result_s']:.2f} s  wall {row['wall_s']:.2f} s",
                  flush=True)
    for r in rows:
        twin = next((q for q in rows if q["grid"] == "documented" and q["inclination_deg"] == r["inclination_deg"]
                     and q.get("collocation")), None)
        if twin is not None and "collocation" not in r:
            r["collocation"] = dict(twin["collocation"], from_grid="documented")
            c = r["collocation"]
            if c.get("success") and r["status"] == "optimal" and c.get("margin_kg"):
                r["network_over_collocation_pct"] = 100 * r["propellant_left_kg"] / c["margin_kg"]
    write_results(Path(a.out), load, threads=os.environ.get("NUMBA_NUM_THREADS", "default"), repeats=a.repeats,
                  rows=rows)
    from results_io import atomic_write
    md = markdown(rows)
    atomic_write(Path(a.out).with_suffix(".md"), f"# Rotating Earth (`python bench/rotating_bench.py`)\n\n{md}\n")
    print(md)
    print(f"wrote {a.out} and its .md")
    publish(section, Path(a.out), load, a.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

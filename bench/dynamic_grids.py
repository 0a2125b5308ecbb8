#!/usr/bin/env python3
"""The dynamic mode's network sizes against solution quality (not a test).

    python bench/dynamic_grids.py                  # every grid, 3 warm solves each (median time)
    python bench/dynamic_grids.py --cases explorer,default --repeats 1

Each grid solves the default problem with re-simulation off, on the default Numba threads. The margin is
the last-stage propellant left, also as a share of the collocation optimum's (bench/results/compare_bench.json,
`python bench/compare_bench.py`; solved here with --collocation). Results: a markdown table on stdout,
bench/results/dynamic_grids.json and its section of docs/BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import add_docs_flag, fmt, md_table, publish, timed, write_results  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "dynamic_grids.json"
COMPARE = ROOT / "bench" / "results" / "compare_bench.json"


def grids() -> dict[str, dict]:
    """Grid name -> dynamic settings over the default problem's."""
    from solver import mode_class
    return {
        "explorer": dict(mode_class("dynamic").interactive["dynamic"]),
        "default": {},
        "fewer bins": dict(gamma_bins=128),
        "fine speed": dict(speed_bin=25.0),
        "fine": dict(layers=150, n_controls=41),
        "linear layers": dict(altitude_spacing="linear"),
    }


def collocation_margin_kg(run: bool) -> float | None:
    """The collocation optimum's margin under the same limits: solved here (seeded by the network) with
    run, else read from compare_bench.json (which may predate the pitch-rate limit)."""
    if run:
        from solver import default_problem, solve
        from solver.baselines.collocation import solve_collocation
        prob = default_problem()
        co = solve_collocation(prob, guesses=("network",), network=solve(prob))
        print(f"collocation: {co.status}, {co.summary['propellant_left_kg']:.2f} kg, "
              f"{co.wall_time_s:.1f} s", file=sys.stderr)
        return co.summary["propellant_left_kg"] if co.success else None
    try:
        cases = json.loads(COMPARE.read_text())["cases"]
    except (OSError, ValueError, KeyError):
        return None
    return next((c.get("propellant_left_kg") for c in cases if c.get("method") == "collocation"), None)


def run_case(settings: dict, repeats: int) -> dict:
    from solver import default_problem, solve
    prob = default_problem(options={"resimulate": False}, dynamic=settings)
    solve(prob, certify=False)   # loads the Numba cache
    times, sol = timed(lambda: solve(prob, certify=False), repeats)
    s, d = sol.summary, prob.dynamic
    return dict(layers=d.layers, spacing=d.altitude_spacing, gamma_bins=d.gamma_bins, speed_bin=prob.speed_bin,
                controls=d.n_controls, dt_max=d.dt_max, dt_max_high=d.dt_max_high, status=sol.status,
                refined=bool(s["refined"]), dV_pct=100 * s["dV_rel"], dgamma_deg=s["dgamma_deg"],
                t_f=s["final_time_s"], margin_kg=s["propellant_left_kg"], arcs=s["arcs_evaluated"],
                solve_s=statistics.median(times), times_s=times, arcs_per_s=s["arcs_evaluated"] / statistics.median(times))


def table(rows: dict[str, dict], ref_kg: float | None) -> str:
    """Ratios first: the margin as a share of the collocation optimum's, the solve time against the default grid's;
    then the grid and the absolute figures."""
    base = (rows.get("default") or {}).get("solve_s")
    out = []
    for name, r in rows.items():
        share = fmt(100 * r["margin_kg"] / ref_kg, ".1f") if ref_kg else "n/a"
        x = fmt(r["solve_s"] / base, ".2f") if base else "n/a"
        out.append([name, share, x, fmt(r["margin_kg"], ".1f"), fmt(r["solve_s"], ".2f"), f"{r['layers']} {r['spacing']}",
                    r["gamma_bins"], f"{r['speed_bin']:.4g}", r["controls"], f"{r['dt_max']:g} / {r['dt_max_high']:g}",
                    r["status"], r["refined"], fmt(r["dV_pct"], ".3f"), fmt(r["dgamma_deg"], ".3f"), fmt(r["t_f"], ".2f"),
                    f"{r['arcs']:,}", fmt(r["arcs_per_s"] / 1e6, ".2f") + " M"])
    return md_table(["grid", "% of collocation", "solve time x default", "margin kg", "solve s", "layers", "gamma bins",
                     "speed bin m/s", "controls", "RK4 step s", "status", "refined", "dV %", "dgamma deg", "t_f s",
                     "arcs", "arcs/s"], out)


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md, from its results JSON."""
    ref = data.get("collocation_margin_kg")
    note = (f"Each grid solves the default problem, median of {data.get('repeats', '?')} warm solves, re-simulation "
            "off, margin polish on; \"solve s\" is the sweep. The margin is the last-stage propellant left, "
            + (f"as a share of the collocation optimum's {ref:.2f} kg under the same limits (pitch rate included). "
               if ref else "with no collocation reference in this run. ")
            + "\"RK4 step\" is the largest step in the atmosphere / above `dynamic.high_altitude`; \"refined\" marks a "
            "solve whose closest top label needed the terminal refinement.")
    return ("dynamic_grids", "The dynamic mode's grids (`python bench/dynamic_grids.py --collocation`)",
            table(data["grids"], ref) + "\n\n" + note)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    all_grids = grids()
    ap.add_argument("--cases", default=None, help="comma-separated subset of: " + ", ".join(all_grids))
    ap.add_argument("--repeats", type=int, default=3, help="warm solves per grid (median reported)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--collocation", action="store_true",
                    help="solve the collocation reference here (same limits, network guess) for the %% column")
    add_docs_flag(ap)
    a = ap.parse_args(argv)
    names = list(all_grids) if a.cases is None else [c.strip() for c in a.cases.split(",")]
    unknown = [n for n in names if n not in all_grids]
    if unknown:
        ap.error(f"unknown case(s) {', '.join(unknown)}; choose from {', '.join(all_grids)}")
    load = os.getloadavg()
    rows = {}
    for n in names:
        rows[n] = run_case(all_grids[n], max(1, a.repeats))
        print(f"{n}: {rows[n]['solve_s']:.2f} s, {rows[n]['margin_kg']:.1f} kg", file=sys.stderr, flush=True)
    ref = collocation_margin_kg(a.collocation)
    print(table(rows, ref))
    write_results(a.out, load, repeats=a.repeats, collocation_margin_kg=ref, grids=rows)
    print(f"results: {a.out}", file=sys.stderr)
    publish(section, a.out, load, a.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Benchmark (not a test): the methods' wall times side by side, in one run, on one problem and machine.

    python bench/compare_bench.py                  # default problem; network paper + dynamic, GA 50 x 100, collocation
    python bench/compare_bench.py --repeats 3      # median of 3 timed runs per method
    python bench/compare_bench.py --ga-population 20 --ga-generations 20 --skip paper

Each method is timed on its own computation, without the continuous re-simulation check:
  network-<mode>  solver.solve with options.resimulate = False (one untimed warm-up loads the Numba cache)
  GA              solver.baselines.ga.run_ga: pymoo's GA, each flight a Numba RK4 (an untimed flight compiles it)
  collocation     solver.baselines.collocation.solve_collocation from the crude "linear" guess only:
                  building the NLPs, the q*alpha continuation (4x, 2x, 1x) and the exact-aero polish
"method s" is that computation; "call s" the whole call (the GA's includes a compile check and its
re-simulation, the collocation's its re-simulation). Ratios (of "method s") are to the network's dynamic mode (and to its paper mode) from the same run; absolute times sit next
to them. The machine load (os.getloadavg) is recorded before and after: other processes on a 2-core machine
inflate every number. Results: a table on stdout, bench/results/compare_bench.json and its section of
docs/BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import add_docs_flag, fmt, md_table, publish, timed, write_results  # noqa: E402
RESULTS = ROOT / "bench" / "results" / "compare_bench.json"


def case(prob, entry: dict, times: list, method_times: list, **extra) -> dict:
    """The report's row of a method (solver.compare.method_row: status, errors, margin, evaluations, ...)
    with the timings: wall_s per call, method_s the method's own clock (without compile and re-simulation)."""
    from solver.compare import method_row
    entry = dict(entry, available=True, wall_total_s=statistics.median(times))
    return dict(method_row(prob, entry), wall_s=times, wall_median_s=statistics.median(times), method_s=method_times,
                method_median_s=statistics.median(method_times), **extra)


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md, from its results JSON: the wall-time
    ratios first, then the times and what each method reached."""
    rows = []
    for c in data.get("cases", []):
        margin = c.get("propellant_margin_kg")
        qa, lim = c.get("max_q_alpha"), c.get("q_alpha_limit")
        over = qa / lim if qa is not None and lim else None
        qa = fmt(qa, ".0f") + (f" ({over:.2f}x the limit)" if over is not None and over > 1.001 else "")
        rows.append([c["method"], fmt(c.get("x_network_dynamic"), ".2f"), fmt(c.get("x_network_paper"), ".2f"),
                     fmt(c.get("method_median_s"), ".2f"), fmt(c.get("wall_median_s"), ".2f"), c.get("status", "?"),
                     "none" if margin is None else fmt(margin, ".1f"), fmt(c.get("dV_pct"), "+.2f"),
                     fmt(c.get("dgamma_deg"), "+.2f"), qa, f"{c['evaluations']:,} {c['evaluations_kind']}"
                     if c.get("evaluations") is not None else "n/a"])
    note = (f"The default problem, median of {data.get('repeats', '?')} run(s) a method. \"method s\" is the method's own "
            "computation (the network's sweep and backtracking, the GA's optimisation, the collocation's NLP build, "
            "continuation and polish from the linear guess), without the re-simulation check; \"call s\" is the "
            "whole call. The ratios are of \"method s\" to the network's dynamic and paper modes in the same run. "
            "The margin is the last-stage propellant left when the method's own final state is within the terminal "
            "tolerances (0.5 % in V, 0.5 deg in gamma).")
    return ("compare_bench", "Network, GA and collocation side by side (`python bench/compare_bench.py`)",
            md_table(["method", "x network-dynamic", "x network-paper", "method s", "call s", "status", "margin kg",
                      "dV %", "dgamma deg", "max |q alpha| Pa rad", "evaluations"], rows)
            + "\n\n" + note)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--ga-population", type=int, default=50)
    ap.add_argument("--ga-generations", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--skip", nargs="*", default=[], choices=["paper", "dynamic", "ga", "collocation"])
    ap.add_argument("--out", type=Path, default=RESULTS)
    add_docs_flag(ap)
    a = ap.parse_args(argv)

    from solver import default_problem, solve
    prob = default_problem()
    load0 = os.getloadavg()
    cases = []

    for mode in ("paper", "dynamic"):
        if mode in a.skip:
            continue
        p = prob.replace(options={"mode": mode, "resimulate": False})
        solve(p, certify=False)   # warm-up: Numba cache
        times, sol = timed(lambda: solve(p, certify=False), a.repeats)
        cases.append(case(p, dict(method=f"network-{mode}", kind="network", solution=sol), times, times,
                          sweep_s=sol.summary["solve_time_s"]))
        print(f"network-{mode}: {statistics.median(times):.2f} s", flush=True)

    if "ga" not in a.skip:
        from solver.baselines.ga import run_ga
        own = []

        def one_ga():
            g = run_ga(prob, a.ga_population, a.ga_generations, a.seed)
            own.append(g.wall_time_s)   # run_ga's own clock: the optimisation, without compile and re-simulation
            return g
        times, ga = timed(one_ga, a.repeats)
        cases.append(case(prob, dict(method="GA", kind="ga", result=ga), times, own,
                          population=a.ga_population, generations=a.ga_generations))
        print(f"GA: {statistics.median(times):.2f} s (optimisation {ga.wall_time_s:.2f} s)", flush=True)

    if "collocation" not in a.skip:
        from solver.baselines.collocation import solve_collocation
        own = []

        def one_co():
            c = solve_collocation(prob, guesses=("linear",))
            own.append(c.wall_time_s)   # build + continuation + polish, without the re-simulation
            return c
        times, co = timed(one_co, a.repeats)
        cases.append(case(prob, dict(method="collocation", kind="collocation", result=co), times, own,
                          build_s=co.build_time_s))
        print(f"collocation: {statistics.median(times):.2f} s ({co.status})", flush=True)

    ref = {c["method"]: c.get("method_median_s") for c in cases}
    dyn, pap = ref.get("network-dynamic"), ref.get("network-paper")
    for c in cases:
        w = c.get("method_median_s")
        c["x_network_dynamic"] = w / dyn if w and dyn else None
        c["x_network_paper"] = w / pap if w and pap else None

    print()
    print(f"{'method':<18} {'method s':>9} {'call s':>8} {'x dynamic':>10} {'x paper':>9}  {'evaluations':>22}  status")
    for c in cases:
        f = lambda v, fmt: "n/a" if v is None else format(v, fmt)
        print(f"{c['method']:<18} {c['method_median_s']:9.2f} {c['wall_median_s']:8.2f} {f(c['x_network_dynamic'], '10.2f')} "
              f"{f(c['x_network_paper'], '9.2f')}  {c['evaluations']:>12,} {c['evaluations_kind']:<17}  {c['status']}")
    write_results(a.out, load0, repeats=a.repeats, problem=prob.source, cases=cases)
    print(f"\nwrote {a.out}")
    publish(section, a.out, load0, a.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

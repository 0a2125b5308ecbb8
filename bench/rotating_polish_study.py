#!/usr/bin/env python3
"""How the 3-D margin polish searches, measured over grids x inclinations (not a test).

    python bench/rotating_polish_study.py                  # every variant below, 6 grids x 5 inclinations
    python bench/rotating_polish_study.py --variants default,step-1e-4

Each case is the rotating example (bench/rotating_bench.py's problem: 35 deg N to 250 km at 35 / 50 / 70 / 90 /
98 deg) on the documented 3-D grid and on five neighbours of it (64+16k gamma bins, 13 controls). The network is
solved once per case with its polish left pending (solve(..., polish=False)); then every variant polishes the same
path (RotatingModel.polish), so the variants differ only in the search. A variant sets the finite-difference step
(rotating.POLISH_FD_STEP_3D) and how best_commands searches (rotating.POLISH_SEARCH_3D). Reported: the margin as a
percentage of the 3-D collocation margin of bench/results/rotating_bench.json (the documented grid's run), whether
the polish kept anything, and its wall time. Results: bench/results/rotating_polish_study.json (and .md) and its
section of docs/BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import add_docs_flag, fmt, md_table, publish, write_results  # noqa: E402
from rotating_bench import INCLINATIONS, problem_for  # noqa: E402

GRIDS = ({}, {"gamma_bins": 80}, {"gamma_bins": 112}, {"gamma_bins": 128}, {"gamma_bins": 160}, {"n_controls": 13})
VARIANTS = {   # name: (finite-difference step on a hat weight, best_commands' search options)
    "step-1e-4": (1e-4, dict(scaled=False, restore="trf")),   # the planar polish's search, flown in 3-D
    "step-1e-5": (1e-5, dict(scaled=False, restore="trf")),
    "step-1e-5+dogbox": (1e-5, dict(scaled=False, restore="dogbox")),
    "default": (1e-5, dict(scaled=True, restore="dogbox")),   # step-1e-5+dogbox+scaled: POLISH_*_3D's values
    "step-1e-6+scaled+dogbox": (1e-6, dict(scaled=True, restore="dogbox")),
}


def search_text(t: dict) -> str:
    """A variant's search in words, from its recorded settings."""
    return (f"step {t['fd_step']:g}, {'scaled' if t['scaled'] else 'unscaled'} weights, "
            f"{t['restore']} restoration")


def table_md(summary: dict, default: dict | None = None) -> str:
    """One row a search, ratios (shares of the 3-D collocation margin) first; the default search marked."""
    rows = []
    for name, t in summary.items():
        mark = " (default)" if default and all(t.get(k) == v for k, v in default.items()) else ""
        rows.append([search_text(t) + mark, fmt(t["min_pct"], ".1f"), fmt(t["median_pct"], ".1f"),
                     fmt(t["mean_pct"], ".1f"), t["under_95"], f"{t['kept']}/{t['cases']}", fmt(t["median_s"], ".2f")])
    return md_table(["search", "lowest % of collocation", "median %", "mean %", "cases under 95 %", "polish kept a gain",
                     "polish, median (s)"], rows)


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md, from its results JSON."""
    default = data.get("default_search")
    if default is None and "shipped" in data.get("summary", {}):    # a results file without default_search
        t = data["summary"]["shipped"]
        default = dict(fd_step=t["fd_step"], scaled=t["scaled"], restore=t["restore"])
    grids = ", ".join(json.dumps(g) if g else "documented" for g in data.get("grids", []))
    note = ("The rotating example (35 deg N to 250 km) at 35, 50, 70, 90 and 98 deg on the documented 3-D grid and "
            f"its neighbours ({grids}); each network path is solved once and every search polishes the same path. "
            "The margin is a share of the 3-D collocation margin of `bench/results/rotating_bench.json` at that "
            "inclination. Cases whose network solve is unreachable on its top layer are left out.")
    return ("rotating_polish_study", "The 3-D margin polish's search (`python bench/rotating_polish_study.py`)",
            table_md(data["summary"], default) + "\n\n" + note)


def references() -> dict:
    """inclination -> the 3-D collocation margin (kg) of the last bench/rotating_bench.py --collocation run."""
    rows = json.loads((ROOT / "bench" / "results" / "rotating_bench.json").read_text())["rows"]
    return {r["inclination_deg"]: r["collocation"]["margin_kg"] for r in rows
            if r.get("grid") == "documented" and (r.get("collocation") or {}).get("success")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names: " + ", ".join(VARIANTS))
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "rotating_polish_study.json"))
    add_docs_flag(ap)
    a = ap.parse_args(argv)
    from solver import solve
    from solver.network.modes import rotating
    from solver.network.solve import make_model
    ref = references()
    default = dict(fd_step=rotating.POLISH_FD_STEP_3D, **rotating.POLISH_SEARCH_3D)
    load = os.getloadavg()
    cases = []
    for over in GRIDS:
        for inc in INCLINATIONS:
            p = problem_for(inc, "ascending", "documented")
            p = p.replace(dynamic=dict(p.dynamic.__dict__, **over))
            sol = solve(p, polish=False, verdict=False, certify=False)
            cases.append(dict(grid=over, inclination_deg=inc, problem=p, status=sol.status,
                              unpolished_kg=sol.summary.get("propellant_left_kg"),
                              pending=sol.pending_polish))
            print(f"network {json.dumps(over):24s} i={inc:4.0f}: {sol.status}", flush=True)
    rows, table = [], {}
    for name in a.variants.split(","):
        step, search = VARIANTS[name]
        rotating.POLISH_FD_STEP_3D, rotating.POLISH_SEARCH_3D = step, search
        pct, times = [], []
        for c in cases:
            if c["pending"] is None:
                continue
            m = make_model(c["problem"])
            m.set_azimuth(c["pending"]["azimuth"])
            t = time.perf_counter()
            out = m.polish(c["pending"]["states"])
            wall = time.perf_counter() - t
            margin = c["unpolished_kg"] + (out[1]["gain_kg"] if out is not None else 0.0)
            share = 100 * margin / ref[c["inclination_deg"]]
            pct.append(share)
            times.append(wall)
            rows.append(dict(variant=name, grid=c["grid"], inclination_deg=c["inclination_deg"], margin_kg=margin,
                             collocation_pct=share, kept=out is not None, polish_s=wall))
        kept = sum(r["kept"] for r in rows if r["variant"] == name)
        table[name] = dict(cases=len(pct), kept=kept, min_pct=min(pct), median_pct=statistics.median(pct),
                           mean_pct=statistics.fmean(pct), under_95=sum(x < 95 for x in pct),
                           median_s=statistics.median(times), max_s=max(times), fd_step=step, **search)
        print(f"{name:28s} kept {kept}/{len(pct)}  min {min(pct):.2f} %  median {statistics.median(pct):.2f} %  "
              f"under 95 %: {table[name]['under_95']}  polish median {statistics.median(times):.2f} s", flush=True)
    write_results(Path(a.out), load, threads=os.environ.get("NUMBA_NUM_THREADS", "default"), references_kg=ref,
                  grids=list(GRIDS), default_search=default, summary=table, rows=rows)
    from results_io import atomic_write
    md = table_md(table, default)
    atomic_write(Path(a.out).with_suffix(".md"),
                 "# The 3-D margin polish's search (`python bench/rotating_polish_study.py`)\n\n" + md + "\n")
    print(md)
    publish(section, Path(a.out), load, a.no_docs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

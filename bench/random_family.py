#!/usr/bin/env python3
"""Random problems around the default, solved by the network and by collocation (`bench/family.py --random`).

    python bench/family.py --random 12 --seed 1 --seed 2 --seed 3     # 3 seeds x 12 draws
    python bench/random_family.py --random 12 --seed 1 --workers 2    # the same, run directly

Each draw changes 2 or 3 fields of assets/vehicles/default.toml, picked at random, to values drawn uniformly over
wide ranges (DRAW_RANGES): upper mass, q*alpha limit, alpha_max, launch latitude, target altitude, stage-1 thrust
and stage-2 Isp. A draw depends only on its seed and index, so a table can be re-run and extended.

For each draw:
- the network's own answer: solver.solve(problem, certify=False) (the documented grid, the margin polish on);
- the certified answer: the same network answer checked by solver.certify.certify_solution (what the CLI and the
  API give);
- the reference: direct collocation on the smooth model (solver.baselines.collocation, 120 + 180 intervals, the
  same limits) from three initial guesses, the network's path, the eq 9 program and a linear guess, each
  approaching the q*alpha limit by continuation (x4, x2, x1). Its best run whose solve_ivp re-flight meets the
  terminal tolerances is the optimum the two answers are measured against.
The margin is the last-stage propellant left. A draw the reference does not solve has no ratio; a draw the reference
solves and an answer calls `unreachable` is a false `unreachable`.

    python bench/family.py --random 12 --seed 1 --seed 2 --seed 3 --reuse-reference

solves each draw with the network and certifies it again, but takes the reference of a draw with the same values
from the results file (bench/results/family_random.json) instead of solving it again (about 90 % of the run's
time). The section then names the commit the reference rows come from. Use it for changes that leave the
collocation alone.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import add_docs_flag, md_table, publish, write_results  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "family_random.json"
#: key -> (low, high, how): "abs" draws the value itself, "rel" a factor on the default value.
DRAW_RANGES = {
    "vehicle.upper_mass": (80.0, 250.0, "abs"),              # kg
    "constraints.q_alpha_max": (4000.0, 12000.0, "abs"),     # Pa rad
    "constraints.alpha_max": (12.0, 40.0, "abs"),            # deg
    "initial.launch_latitude": (0.0, 70.0, "abs"),           # deg
    "final.altitude": (200e3, 420e3, "abs"),                 # m
    "stage.1.vacuum_thrust": (0.90, 1.10, "rel"),            # x default
    "stage.2.vacuum_isp": (0.95, 1.05, "rel"),               # x default
}
FIELDS_CHANGED = (2, 3)          # a draw changes this many fields (uniformly either)
REFERENCE_MESH = (120, 180)      # collocation intervals of the reference
REFERENCE_CONTINUATION = (4.0, 2.0, 1.0)
REFERENCE_CPU_S = 40.0           # s, IPOPT's limit on one solve of the reference (a failed step ends its chain)


def draw(seed: int, index: int) -> dict:
    """{key: value in the schema's unit} of draw `index` of `seed` (numpy's generator seeded by both)."""
    import numpy as np
    from solver import default_problem, flat_values
    rng = np.random.default_rng([seed, index])
    base = flat_values(default_problem())
    keys = list(DRAW_RANGES)
    n = int(rng.choice(FIELDS_CHANGED))
    out = {}
    for k in sorted(rng.choice(len(keys), size=n, replace=False)):
        key = keys[int(k)]
        lo, hi, how = DRAW_RANGES[key]
        x = float(rng.uniform(lo, hi))
        out[key] = round(x * base[key] if how == "rel" else x, 6)
    return out


def _margin(sol) -> float | None:
    m = sol.summary.get("propellant_left_kg")
    return float(m) if sol.status == "optimal" and m is not None and math.isfinite(m) else None


def reference(problem, network_sol) -> dict:
    """The collocation optimum from three guesses, each by continuation: {runs, margin_kg, guess}."""
    from solver.baselines.collocation import solve_collocation
    opts = {"ipopt.max_cpu_time": REFERENCE_CPU_S}
    runs = {}
    guesses = [("network", dict(guesses=("network",), network=network_sol,
                                network_continuation=REFERENCE_CONTINUATION)),
               ("program", dict(guesses=("program",), continuation=REFERENCE_CONTINUATION)),
               ("linear", dict(guesses=("linear",), continuation=REFERENCE_CONTINUATION))]
    for name, kw in guesses:
        if name == "network" and len(network_sol.trajectory.get("t", ())) < 2:
            continue
        t = time.perf_counter()
        try:
            co = solve_collocation(problem, *REFERENCE_MESH, polish=False, ipopt_options=opts, abandon_failed=True, **kw)
        except Exception as e:   # noqa: BLE001 -- a guess that cannot start is a row
            runs[name] = dict(status=f"error: {type(e).__name__}", margin_kg=None, wall_time_s=time.perf_counter() - t)
            continue
        ok = co.success and bool(co.reflight.get("within_tolerance"))
        runs[name] = dict(status=co.status, converged=bool(co.success), flight_within_tolerance=ok,
                          margin_kg=float(co.reflight["propellant_left_kg"]) if ok else None,
                          wall_time_s=time.perf_counter() - t)
    good = [(r["margin_kg"], g) for g, r in runs.items() if r.get("margin_kg") is not None]
    best = max(good) if good else (None, None)
    return dict(runs=runs, margin_kg=best[0], guess=best[1])


def draw_key(seed: int, index: int, values: dict) -> tuple:
    """What identifies a draw's problem: its seed, index and values (a reference is reused only for the same)."""
    return seed, index, json.dumps(values, sort_keys=True)


def reused_references(path: Path) -> tuple[dict, str | None]:
    """({draw_key: reference row} of a results file's draws; the commit it measured)."""
    if not path.exists():
        return {}, None
    data = json.loads(path.read_text())
    refs = {draw_key(r["seed"], r["index"], r["values"]): r["reference"] for r in data.get("rows", []) if "reference" in r}
    return refs, data.get("reference_commit") or data.get("commit")


def run_draw(seed: int, index: int, reuse: dict | None = None) -> dict:
    import numba
    numba.set_num_threads(1)      # one draw a core
    from solver import default_problem, build_problem
    from solver.certify import certify_solution
    from solver.network.solve import solve as network_solve
    values = draw(seed, index)
    row = dict(seed=seed, index=index, values=values)
    try:
        prob = build_problem(values, base=default_problem())
    except Exception as e:   # noqa: BLE001 -- a draw outside a field's cross-field range is a row
        row.update(status="invalid", message=str(e))
        return row
    t = time.perf_counter()
    net = network_solve(prob)
    t_net = time.perf_counter() - t
    t = time.perf_counter()
    cert = certify_solution(net)
    t_cert = time.perf_counter() - t + t_net
    known = (reuse or {}).get(draw_key(seed, index, values))
    ref = dict(known, reused=True) if known is not None else reference(prob, net)
    c = cert.summary.get("certificate", {})
    row.update(network=dict(status=net.status, margin_kg=_margin(net), time_s=t_net, message=net.message[:300]),
               certified=dict(status=cert.status, margin_kg=_margin(cert), source=cert.summary.get("source"),
                              certificate=c.get("status"), time_s=t_cert, message=cert.message[-300:]),
               reference=ref)
    for who in ("network", "certified"):
        m, r = row[who]["margin_kg"], ref["margin_kg"]
        row[who]["pct_of_reference"] = 100 * m / r if m is not None and r else None
    return row


def summarise(rows: list[dict]) -> dict:
    solved = [r for r in rows if r.get("reference", {}).get("margin_kg") is not None]
    out = dict(draws=len(rows), reference_solved=len(solved))
    for who in ("network", "certified"):
        pct = [r[who]["pct_of_reference"] for r in solved if r[who]["pct_of_reference"] is not None]
        out[who] = dict(optimal=sum(r[who]["status"] == "optimal" for r in solved),
                        false_unreachable=sum(r[who]["status"] == "unreachable" for r in solved),
                        undecided=sum(r[who]["status"] == "undecided" for r in solved),
                        min_pct=min(pct) if pct else None, median_pct=statistics.median(pct) if pct else None,
                        under_97=sum(p < 97 for p in pct), under_99_5=sum(p < 99.5 for p in pct),
                        median_time_s=statistics.median(r[who]["time_s"] for r in rows if who in r) if solved else None)
    return out


def _f(x, fmt):
    return "n/a" if x is None else format(x, fmt)


def _changes(values: dict) -> str:
    return ", ".join(f"{k.split('.', 1)[1] if k.startswith(('vehicle', 'constraints', 'initial', 'final')) else k}"
                     f" {v:g}" for k, v in values.items())


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md."""
    s = data["summary"]
    head = ["answer", "% of the collocation optimum: min", "median", "under 97 %", "under 99.5 %", "optimal",
            "false unreachable", "undecided", "time, median (s)"]
    body = [[who, _f(s[who]["min_pct"], ".1f"), _f(s[who]["median_pct"], ".1f"), s[who]["under_97"],
             s[who]["under_99_5"], f"{s[who]['optimal']}/{s['reference_solved']}", s[who]["false_unreachable"],
             s[who]["undecided"], _f(s[who]["median_time_s"], ".2f")] for who in ("network", "certified")]
    rows = []
    for r in data["rows"]:
        if "network" not in r:
            rows.append([f"{r['seed']}/{r['index']}", _changes(r["values"]), r.get("status", ""), "", "", "", ""])
            continue
        ref = r["reference"]
        rows.append([f"{r['seed']}/{r['index']}", _changes(r["values"]),
                     f"{r['network']['status']} {_f(r['network']['margin_kg'], '.1f')}",
                     f"{r['certified']['status']} {_f(r['certified']['margin_kg'], '.1f')} ({r['certified']['source']})",
                     f"{_f(ref['margin_kg'], '.1f')} ({ref['guess'] or ', '.join(v['status'] for v in ref['runs'].values())})",
                     _f(r["network"]["pct_of_reference"], ".1f"), _f(r["certified"]["pct_of_reference"], ".1f")])
    text = (f"{s['draws']} draws (seeds {', '.join(map(str, data['seeds']))}, {data['per_seed']} each; "
            f"{len(DRAW_RANGES)} fields, {FIELDS_CHANGED[0]}-{FIELDS_CHANGED[-1]} changed a draw); the reference "
            f"collocation ({REFERENCE_MESH[0]} + {REFERENCE_MESH[1]} intervals, three guesses by continuation) "
            f"solves {s['reference_solved']}. Percentages are of the reference's margin, over the draws it solves."
            + (f" The reference rows of {data['references_reused']} draws come from the run of commit "
               f"`{data['reference_commit']}` (`--reuse-reference`); the network and certified answers are this "
               f"commit's." if data.get("references_reused") else "") + "\n\n"
            + md_table(head, body) + "\n\n"
            + md_table(["draw", "changes", "network (kg)", "certified (kg, source)", "reference kg (guess)",
                        "network %", "certified %"], rows))
    return "family_random", "Random problems against collocation (`python bench/family.py --random`)", text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--random", type=int, default=12, metavar="N", help="draws per seed (default 12)")
    ap.add_argument("--seed", type=int, action="append", default=None, help="a seed (repeatable; default 1, 2, 3)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: one per core)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--reuse-reference", action="store_true",
                    help="take each draw's reference from the results file (--out) instead of solving it again")
    add_docs_flag(ap)
    a = ap.parse_args(argv)
    seeds = a.seed or [1, 2, 3]
    jobs = [(s, i) for s in seeds for i in range(a.random)]
    reuse, ref_commit = reused_references(a.out) if a.reuse_reference else ({}, None)
    load = os.getloadavg()
    rows = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, a.workers)) as ex:
        for row in ex.map(run_draw, *zip(*jobs), [reuse] * len(jobs)):
            rows.append(row)
            n, c, ref = row.get("network", {}), row.get("certified", {}), row.get("reference", {})
            print(f"[{len(rows)}/{len(jobs)}] {row['seed']}/{row['index']} {_changes(row['values'])}: network "
                  f"{n.get('status')} {_f(n.get('margin_kg'), '.1f')}, certified {c.get('status')} "
                  f"{_f(c.get('margin_kg'), '.1f')}, reference {_f(ref.get('margin_kg'), '.1f')}",
                  file=sys.stderr, flush=True)
    summary = summarise(rows)
    reused = sum(bool(r.get("reference", {}).get("reused")) for r in rows)
    extra = dict(reference_commit=ref_commit, references_reused=reused) if reused else {}
    write_results(a.out, load, seeds=seeds, per_seed=a.random, workers=a.workers, wall_time_s=time.perf_counter() - t0,
                  summary=summary, rows=rows, **extra)
    name, title, md = section(dict(seeds=seeds, per_seed=a.random, summary=summary, rows=rows, **extra))
    print(md)
    publish(section, a.out, load, a.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

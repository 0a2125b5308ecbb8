#!/usr/bin/env python3
"""Study throughput on 1 and 2 local Dask workers: the same study, one run each, in one process (not a test).

    python bench/study_bench.py                      # 40 samples of assets/studies/dispersion_default.toml
    python bench/study_bench.py --samples 20 --workers 1,2,3

Each worker count runs the whole study from a fresh LocalCluster (solver.study.run_study, one thread a
worker, one Numba thread a solve). Throughput is samples per second of the solving phase (first task
submitted to last result); the end-to-end wall time, which adds the cluster's start and the workers'
warm-up, is recorded too, and so are the CPU seconds a sample took and the cores the workers kept busy
(CPU seconds / solving time): on a machine shared with other work, fewer than the workers. The tables of
every run are checked to be identical (solver.study.deterministic).
Results: bench/results/study_bench.json and its section of docs/BENCHMARKS.md. The target is a 2-worker
throughput >= 1.7x the 1-worker one.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import tomllib
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import add_docs_flag, fmt, md_table, publish, write_results  # noqa: E402

SPEC = ROOT / "assets" / "studies" / "dispersion_default.toml"
RESULTS = ROOT / "bench" / "results" / "study_bench.json"
TARGET = 1.7


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md, from its results JSON: the throughput
    ratios to one worker first, then the times."""
    rows = [[r["workers"], fmt(r.get("speedup"), ".2f"), fmt(r.get("speedup_end_to_end"), ".2f"),
             fmt(r["samples_per_s"], ".3f"), fmt(r["solve_s"], ".1f"), fmt(r["startup_s"], ".1f"), fmt(r["wall_s"], ".1f"),
             fmt(r["cpu_s_per_sample"], ".2f"), fmt(r["cores_used"], ".2f"),
             ", ".join(f"{k} {v}" for k, v in sorted(r.get("statuses", {}).items()))] for r in data.get("runs", [])]
    note = (f"{data.get('samples', '?')} samples of `{data.get('spec', '?')}`, each worker count from a fresh "
            "LocalCluster (one thread a worker, one Numba thread a solve). Throughput: samples per second of the "
            "solving phase; end to end adds the cluster's start and the workers' warm-up. \"cores busy\" is CPU "
            "seconds over the solving time. Tables identical across worker counts: "
            f"{str(data.get('tables_identical')).lower()}. Target: 2 workers >= {data.get('target_speedup', 1.7)}x "
            "the 1-worker throughput.")
    return ("study_bench", "Study throughput on local Dask workers (`python bench/study_bench.py`)",
            md_table(["workers", "throughput x 1 worker", "end to end x 1 worker", "samples/s", "solving s",
                      "start + warm-up s", "wall s", "CPU s a sample", "cores busy", "statuses"], rows) + "\n\n" + note)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", type=Path, default=SPEC, help="study spec (default: the default dispersion)")
    ap.add_argument("--samples", type=int, default=40, help="Monte Carlo samples (replaces the spec's)")
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts (default 1,2)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    add_docs_flag(ap)
    a = ap.parse_args(argv)
    from solver.study import deterministic, parse_spec, run_study
    doc = tomllib.loads(a.spec.read_text())
    doc["study"]["samples"] = a.samples
    spec = parse_spec(doc, a.spec)
    counts = [int(x) for x in a.workers.split(",")]
    load = os.getloadavg()
    runs, tables = [], []
    for n in counts:
        with tempfile.TemporaryDirectory(prefix="study_bench_") as tmp:
            la = os.getloadavg()
            res = run_study(spec, tmp, workers=n, progress=False)
        tables.append(deterministic(res.table))
        cpu = sum(x for x in res.table.column("cpu_time_s").to_pylist() if x is not None)
        runs.append(dict(workers=n, samples=res.computed, wall_s=round(res.wall_time_s, 2),
                         startup_s=round(res.startup_s, 2), solve_s=round(res.solve_s, 2),
                         samples_per_s=round(res.computed / res.solve_s, 3),
                         samples_per_s_end_to_end=round(res.computed / res.wall_time_s, 3),
                         cpu_s_per_sample=round(cpu / res.computed, 3), cores_used=round(cpu / res.solve_s, 2),
                         statuses=dict(Counter(res.table.column("status").to_pylist())),
                         loadavg_before=la, loadavg_after=os.getloadavg()))
        r = runs[-1]
        print(f"{n} worker(s): {r['samples']} samples, solving {r['solve_s']:.1f} s ({r['samples_per_s']:.3f} "
              f"samples/s), start + warm-up {r['startup_s']:.1f} s, wall {r['wall_s']:.1f} s; {r['cpu_s_per_sample']:.2f} "
              f"CPU s a sample, {r['cores_used']:.2f} cores busy; {r['statuses']}",
              flush=True)
    one = next((r for r in runs if r["workers"] == 1), runs[0])
    for r in runs:
        r["speedup"] = round(r["samples_per_s"] / one["samples_per_s"], 3)
        r["speedup_end_to_end"] = round(r["samples_per_s_end_to_end"] / one["samples_per_s_end_to_end"], 3)
    same = all(t.equals(tables[0]) for t in tables[1:])
    two = next((r for r in runs if r["workers"] == 2), None)
    if two is not None:
        print(f"2 workers / 1 worker: {two['speedup']:.2f}x solving throughput ({two['speedup_end_to_end']:.2f}x end "
              f"to end); target >= {TARGET}x: {'met' if two['speedup'] >= TARGET else 'NOT met'}")
    print(f"tables identical across worker counts: {same}")
    write_results(a.out, load, spec=str(a.spec.relative_to(ROOT) if a.spec.is_relative_to(ROOT) else a.spec),
                  samples=a.samples, runs=runs, tables_identical=same, target_speedup=TARGET,
                  speedup_2_workers=two["speedup"] if two else None)
    print(f"wrote {a.out}")
    publish(section, a.out, load, a.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

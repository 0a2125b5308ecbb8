#!/usr/bin/env python3
"""Benchmark of the solver core (not a test): solve time, arcs evaluated per second, peak memory, Numba compile.

    python bench/solve_bench.py                 # all cases, 3 warm solves each
    python bench/solve_bench.py --quick         # skip the paper grid (4000 x 200, K = 300)
    python bench/solve_bench.py --no-compile    # skip the cold-cache compile measurement
    python bench/solve_bench.py --cases interactive --repeats 5

Cases: (a) `paper_grid`: mode paper, m = 4000, n = 200, K = 300 (the paper's grid); (b) `interactive`: mode paper,
m = 600, n = 60, K = 60, and `interactive_1t`, the same with one Numba thread; (c) `dynamic`: the dynamic mode's default network.
Every case runs in a fresh subprocess, so its peak RSS (ru_maxrss) is its own. A first solve loads the Numba
cache; then `--repeats` warm solves are timed and the median is reported. tracemalloc's peak (numpy and Python
allocations; Numba's own allocations inside kernels are not traced) comes from one extra solve, apart from the
timed ones. Re-simulation is off: this measures the network solve.

Compile time is measured apart, on a tiny grid per mode, in fresh subprocesses: first call with NUMBA_CACHE_DIR
pointed at an empty temp dir (compiles every kernel), first call with the project's cache (loads it), and a warm
call. Results: a table on stdout, bench/results/solve_bench.json and its section of docs/BENCHMARKS.md. The machine
load (os.getloadavg) is recorded: other processes on a 2-core machine slow down the 2-thread prange layers.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import add_docs_flag, fmt, md_table, publish, timed, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results" / "solve_bench.json"

CASES = {
    # The paper grid and PaperModel.interactive, written out: importing the solver here would import it before
    # child_compile times that import.
    "paper_grid": dict(mode="paper", grid=dict(m=4000, n=200, K=300)),
    "interactive": dict(mode="paper", grid=dict(m=600, n=60, K=60)),
    "interactive_1t": dict(mode="paper", grid=dict(m=600, n=60, K=60), threads=1),   # same, one Numba thread
    "dynamic": dict(mode="dynamic", grid=None),
}
TINY = {
    "paper": dict(grid=dict(m=50, n=10, K=10), dynamic=None),
    "dynamic": dict(grid=None, dynamic=dict(layers=6)),
}


def _problem(mode: str, grid: dict | None, dynamic: dict | None = None):
    from solver import default_problem
    return default_problem(options={"mode": mode, "resimulate": False}, grid=grid or {}, dynamic=dynamic or {})


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux


# ------------------------------------------------------------------------------------------- children

def child_case(name: str, repeats: int) -> dict:
    import tracemalloc

    import numba
    from solver import solve
    spec = CASES[name]
    rss_import = _maxrss_mb()
    prob = _problem(spec["mode"], spec["grid"])
    t = time.perf_counter()
    first = solve(prob, certify=False)
    t_first = time.perf_counter() - t
    sweeps = []

    def one():
        out = solve(prob, certify=False)
        sweeps.append(out.summary["solve_time_s"])
        return out
    walls, sol = timed(one, repeats)
    tracemalloc.start()
    solve(prob)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    s = sol.summary
    arcs = int(s["arcs_evaluated"])
    t_med = statistics.median(sweeps)
    from solver import mode_of
    size = mode_of(prob).describe(prob)
    return dict(case=name, mode=spec["mode"], size=size, repeats=repeats, first_call_s=t_first,
                solve_s=sweeps, solve_median_s=t_med, wall_median_s=statistics.median(walls),
                arcs_evaluated=arcs, arcs_feasible=int(s["arcs_feasible"]), labels_reached=int(s["labels_reached"]),
                arcs_per_s=arcs / t_med if t_med > 0 else float("nan"), status=sol.status,
                first_status=first.status, tracemalloc_peak_mb=traced_peak / 2 ** 20, maxrss_mb=_maxrss_mb(),
                maxrss_after_import_mb=rss_import, numba_threads=numba.get_num_threads(),
                threading_layer=_threading_layer())


def _threading_layer() -> str:
    import numba
    try:
        return numba.threading_layer()
    except ValueError:
        return "not initialised"


def child_compile(mode: str) -> dict:
    t = time.perf_counter()
    from solver import solve
    t_import = time.perf_counter() - t
    spec = TINY[mode]
    prob = _problem(mode, spec["grid"], spec["dynamic"])
    t = time.perf_counter()
    solve(prob)
    t_first = time.perf_counter() - t
    warm, _ = timed(lambda: solve(prob), 3)
    return dict(mode=mode, import_s=t_import, first_call_s=t_first, warm_call_s=statistics.median(warm))


# ------------------------------------------------------------------------------------------- parent

def run_child(args: list[str], env_extra: dict | None = None, timeout: float = 3600.0) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    if env_extra:
        env.update(env_extra)
    r = subprocess.run([sys.executable, str(Path(__file__).resolve()), *args], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        return dict(error=f"exit {r.returncode}: {tail}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def compile_times(mode: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cold:
        cold_run = run_child(["--child-compile", mode], {"NUMBA_CACHE_DIR": cold})
    cached_run = run_child(["--child-compile", mode])
    if "error" in cold_run or "error" in cached_run:
        return dict(mode=mode, error=cold_run.get("error") or cached_run.get("error"))
    return dict(mode=mode, import_s=cached_run["import_s"], cold_first_call_s=cold_run["first_call_s"],
                cached_first_call_s=cached_run["first_call_s"], warm_call_s=cached_run["warm_call_s"],
                compile_s=cold_run["first_call_s"] - cold_run["warm_call_s"],
                cache_load_s=cached_run["first_call_s"] - cached_run["warm_call_s"])


def fmt_table(cases: list[dict], comp: list[dict]) -> str:
    lines = []
    hdr = f"{'case':<15} {'mode':<8} {'thr':>3} {'size':<38} {'solve med s':>11} {'first s':>8} {'arcs':>12} " \
          f"{'arcs/s':>9} {'RSS MB':>7} {'traced MB':>9}  status"
    lines += [hdr, "-" * len(hdr)]
    for c in cases:
        if "error" in c:
            lines.append(f"{c['case']:<15} error: {c['error']}")
            continue
        size = c["size"]
        lines.append(f"{c['case']:<15} {c['mode']:<8} {c['numba_threads']:>3} {size:<38} {c['solve_median_s']:>11.3f} "
                     f"{c['first_call_s']:>8.2f} "
                     f"{c['arcs_evaluated']:>12,d} {c['arcs_per_s'] / 1e6:>7.2f} M {c['maxrss_mb']:>7.0f} "
                     f"{c['tracemalloc_peak_mb']:>9.1f}  {c['status']}")
    lines.append("")
    hdr2 = f"{'Numba':<8} {'import s':>9} {'cold first call s':>18} {'cached first call s':>20} {'warm call s':>12} " \
           f"{'compile s':>10} {'cache load s':>13}"
    lines += [hdr2, "-" * len(hdr2)]
    for c in comp:
        if "error" in c:
            lines.append(f"{c['mode']:<8} error: {c['error']}")
            continue
        lines.append(f"{c['mode']:<8} {c['import_s']:>9.2f} {c['cold_first_call_s']:>18.2f} {c['cached_first_call_s']:>20.2f} "
                     f"{c['warm_call_s']:>12.4f} {c['compile_s']:>10.2f} {c['cache_load_s']:>13.2f}")
    return "\n".join(lines)


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md, from its results JSON."""
    rows = []
    for c in data.get("cases", []):
        if "error" in c:
            rows.append([c.get("case", "?"), "error: " + c["error"]] + [""] * 8)
            continue
        rows.append([c["case"], c["size"], c["numba_threads"], fmt(c["solve_median_s"], ".3f"), fmt(c["first_call_s"], ".2f"),
                     f"{c['arcs_evaluated']:,}", fmt(c["arcs_per_s"] / 1e6, ".1f") + " M", fmt(c["maxrss_mb"], ".0f"),
                     fmt(c["tracemalloc_peak_mb"], ".1f"), c["status"]])
    body = [md_table(["case", "network", "Numba threads", "solve, median (s)", "first call (s)", "arcs", "arcs/s",
                      "peak RSS (MB)", "traced peak (MB)", "status"], rows)]
    comp = [c for c in data.get("compile", []) if "error" not in c]
    if comp:
        body.append(md_table(["Numba, tiny grid", "import (s)", "compile (s)", "cache load (s)", "warm call (s)"],
                             [[c["mode"], fmt(c["import_s"], ".2f"), fmt(c["compile_s"], ".1f"),
                               fmt(c["cache_load_s"], ".2f"), fmt(c["warm_call_s"], ".4f")] for c in comp]))
    body.append(f"Median of {data.get('repeats', '?')} warm solves per case, each case in a fresh process, re-simulation "
                "off: the solve time is the sweep (`summary['solve_time_s']`)."
                + (" Compile: the first call with an empty Numba cache minus a warm call; cache load: the first call "
                   "with the cache filled minus a warm call." if comp else ""))
    return "solve_bench", "Solver core (`python bench/solve_bench.py`)", "\n\n".join(body)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default=None, help="comma-separated subset of " + ", ".join(CASES))
    ap.add_argument("--quick", action="store_true", help="skip the paper grid")
    ap.add_argument("--repeats", type=int, default=3, help="warm solves per case (median reported)")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time measurement")
    ap.add_argument("--out", type=Path, default=RESULTS)
    add_docs_flag(ap)
    ap.add_argument("--child-case", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child-compile", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child_case:
        print(json.dumps(child_case(args.child_case, args.repeats)))
        return 0
    if args.child_compile:
        print(json.dumps(child_compile(args.child_compile)))
        return 0

    names = args.cases.split(",") if args.cases else list(CASES)
    names = [n for n in names if not (n == "paper_grid" and args.quick)]
    load0 = os.getloadavg()
    comp = [] if args.no_compile else [compile_times(m) for m in ("paper", "dynamic")]
    cases = []
    for name in names:
        print(f"... {name}", file=sys.stderr, flush=True)
        threads = CASES[name].get("threads")
        res = run_child(["--child-case", name, "--repeats", str(args.repeats)],
                        {"NUMBA_NUM_THREADS": str(threads)} if threads else None)
        res.setdefault("case", name)
        cases.append(res)
    load1 = os.getloadavg()
    table = fmt_table(cases, comp)
    print(table)
    print(f"\nload average (1 min) before / after: {load0[0]:.2f} / {load1[0]:.2f} on {os.cpu_count()} CPUs")
    write_results(args.out, load0, repeats=args.repeats, cases=cases, compile=comp,
                  note="re-simulation off; solve_s = summary['solve_time_s'] (the sweep)")
    print(f"wrote {args.out.relative_to(ROOT) if args.out.is_relative_to(ROOT) else args.out}")
    publish(section, args.out, load0, args.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

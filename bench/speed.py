#!/usr/bin/env python3
"""Speed side by side with a baseline tree (not a test): the same rows timed in this tree and in a git worktree of
an earlier commit, alternately, so the ratios hold while the machine's speed drifts.

    python bench/speed.py                          # every row, against BASELINE, 3 rounds
    python bench/speed.py --baseline v0.1 --rounds 5 --rows api_network,cli
    python bench/speed.py --no-docs                # a trial run: docs/BENCHMARKS.md left alone

Rows (each a fresh child process per tree and round: one untimed call loads the Numba cache, then `repeats`
timed calls; the median counts):
- api_network: `solve(default_problem())`, the network's answer without re-simulation (certify=False);
- api_answer: the same with the re-simulation, the answer `solve --no-certify` prints;
- api_certified: the certified answer (`solver.solve`, certify on), where the tree has it;
- paper_grid: paper mode on the paper's grid, m = 4000, n = 200, K = 300, no re-simulation;
- delta3: the Delta III benchmark (assets/vehicles/delta3.toml), the energy network's answer re-simulated, not
  certified (what `launch.py solve --vehicle assets/vehicles/delta3.toml` computes);
- cli: `python launch.py solve` as a whole process (imports included), `--no-certify` where the tree has it;
- explorer rows: bench/explorer_latency.py in each tree (headless Chromium, the solver pinned to one core), on the
  planar default (W_t moved) and on the 3-D preset (the inclination moved 50 <-> 90 deg): the websocket frame with
  the new trajectory, the page's DOM showing it, and for the 3-D preset the polished answer (the whole background
  solve). One browser run per tree, round and start problem gives all of its rows.

The ratio is the baseline's median over this tree's: above 1, this tree is faster. Both trees' margins
(last-stage propellant left) and statuses stand beside the times. The baseline worktree is made under
~/.cache/ascent-network/baseline/ ($XDG_CACHE_HOME) on first use. Results: bench/results/speed.json and its
section of docs/BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import add_docs_flag, fmt, md_table, publish, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results" / "speed.json"
BASELINE = "ef7d69a"   #: any vehicle and orbit with the two-start margin polish, before the lazy imports
#: where the baseline worktrees live: outside the repository, so nothing that scans the tree sees old files
BASELINE_DIR = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ascent-network" / "baseline"

#: row -> (title, timed calls per child (slider changes for an explorer row), goal)
ROWS = {
    "api_network": ("API default, network answer, no re-simulation", 5, ">= 2.5x"),
    "api_answer": ("API default, network answer re-simulated (`solve --no-certify`)", 3, ""),
    "api_certified": ("API default, certified answer", 2, "<= 2 s"),
    "paper_grid": ("Paper grid 4000 x 200, K 300", 2, ">= 2x"),
    "delta3": ("Delta III, energy network, re-simulated", 2, "<= 2 s"),
    "cli": ("`launch.py solve`, whole process", 3, "<= 0.8 s"),
    "explorer_frame": ("Explorer, planar default, slider -> new trajectory's frame in the browser", 6, "<= 0.08 s"),
    "explorer_dom": ("Explorer, planar default, slider -> the page's DOM shows it", 6, "<= 0.3 s"),
    "explorer_3d_frame": ("Explorer, 3-D preset, inclination -> new trajectory's frame", 6, "<= 0.2 s"),
    "explorer_3d_polished": ("Explorer, 3-D preset, inclination -> polished answer", 6, "<= 0.5 s"),
    "explorer_3d_dom": ("Explorer, 3-D preset, inclination -> the page's DOM shows it", 6, "<= 0.3 s"),
}
#: explorer row -> (start problem, the explorer_latency field timed)
BROWSER_ROWS = {
    "explorer_frame": ("planar", "arrived_s"), "explorer_dom": ("planar", "dom_s"),
    "explorer_3d_frame": ("3d", "arrived_s"), "explorer_3d_polished": ("3d", "final_answer_s"),
    "explorer_3d_dom": ("3d", "dom_s"),
}
#: start problem -> bench/explorer_latency.py arguments
BROWSER_ARGS = {
    "planar": [],
    "3d": ["--vehicle", "assets/vehicles/rotating_example.toml", "--slider", "final.inclination", "--values", "50", "90"],
}

CHILD = r"""
import json, sys, time
row, repeats = sys.argv[1], int(sys.argv[2])
import solver
from solver import default_problem
from pathlib import Path
from solver.network.solve import solve as network_solve   # the network's answer, in every tree
# An editable install elsewhere can still answer for modules this tree lacks: ask the tree's own files.
here = Path(solver.__file__).resolve().parent
assert here.parent == Path.cwd().resolve(), f"solver imported from {here}, not from the tree"
certifies = (here / "certify.py").exists()
if certifies:
    from solver.certify import solve as full_solve

def call():
    if row == "api_network":
        return network_solve(default_problem(options={"resimulate": False}))
    if row == "api_answer":
        return network_solve(default_problem())
    if row == "api_certified":
        return full_solve(default_problem())
    if row == "paper_grid":
        return network_solve(default_problem(options={"mode": "paper", "resimulate": False},
                                             grid={"m": 4000, "n": 200, "K": 300}))
    if row == "delta3":
        return network_solve(solver.load_problem("assets/vehicles/delta3.toml"))
    raise SystemExit(f"unknown row {row}")

if row == "api_certified" and not certifies:
    print(json.dumps(dict(times=None, status="n/a", margin_kg=None)))
    raise SystemExit(0)
call()
times = []
for _ in range(repeats):
    t = time.perf_counter()
    sol = call()
    times.append(time.perf_counter() - t)
m = sol.summary.get("propellant_left_kg", sol.summary.get("stage2_propellant_left_kg"))   # the baseline tree's older name
print(json.dumps(dict(times=times, status=sol.status, margin_kg=m if sol.status == "optimal" else None)))
"""


def baseline_tree(rev: str) -> Path:
    """A git worktree of rev under BASELINE_DIR (made once, detached)."""
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, capture_output=True, text=True, check=True)
    path = BASELINE_DIR / sha.stdout.strip()
    if not (path / "solver").is_dir():
        path.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "worktree", "add", "--detach", "--force", str(path), rev], cwd=ROOT, check=True,
                       capture_output=True)
    return path


def _env(tree: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(tree), "RERUN_ANALYTICS": "0"}


def run_child(tree: Path, row: str, repeats: int, browser_runs: dict | None = None) -> dict:
    """One child's {times, status, margin_kg}, or {error}. browser_runs caches an explorer run by start problem."""
    if row == "cli":
        return run_cli(tree, repeats)
    if row in BROWSER_ROWS:
        start, field = BROWSER_ROWS[row]
        runs = browser_runs if browser_runs is not None else {}
        if start not in runs:
            runs[start] = run_explorer(tree, start, repeats)
        res = runs[start]
        return res if "error" in res else dict(times=res[field], status="shown", margin_kg=None)
    p = subprocess.run([sys.executable, "-c", CHILD, row, str(repeats)], cwd=tree, env=_env(tree),
                       capture_output=True, text=True)
    lines = [x for x in p.stdout.splitlines() if x.startswith("{")]
    if p.returncode != 0 or not lines:
        return dict(error=(p.stderr.strip().splitlines() or ["no output"])[-1])
    return json.loads(lines[-1])


def run_cli(tree: Path, repeats: int) -> dict:
    help_text = subprocess.run([sys.executable, "launch.py", "solve", "--help"], cwd=tree, env=_env(tree),
                               capture_output=True, text=True).stdout
    cmd = [sys.executable, "launch.py", "solve"] + (["--no-certify"] if "--no-certify" in help_text else [])
    subprocess.run(cmd, cwd=tree, env=_env(tree), capture_output=True)   # the Numba cache, warm
    times, code = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        code = subprocess.run(cmd, cwd=tree, env=_env(tree), capture_output=True).returncode
        times.append(time.perf_counter() - t)
    return dict(times=times, status="optimal" if code == 0 else f"exit {code}", margin_kg=None)


def run_explorer(tree: Path, start: str, trials: int) -> dict:
    """bench/explorer_latency.py of tree on a start problem: its results (the per-change lists), or {error}."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "latency.json"
        p = subprocess.run([sys.executable, "bench/explorer_latency.py", "--trials", str(trials), "--no-docs",
                            "--out", str(out), *BROWSER_ARGS[start]], cwd=tree, env=_env(tree), capture_output=True,
                           text=True)
        if p.returncode != 0 or not out.exists():
            return dict(error=(p.stderr.strip().splitlines() or ["no output"])[-1])
        return json.loads(out.read_text())


def measure(rows: list[str], base: Path, rounds: int) -> dict:
    out = {r: {"baseline": [], "current": []} for r in rows}
    for k in range(rounds):
        browser_runs = {"baseline": {}, "current": {}}
        for r in rows:
            for who, tree in (("baseline", base), ("current", ROOT)):
                res = run_child(tree, r, ROWS[r][1], browser_runs[who])
                out[r][who].append(res)
                t = res.get("times")
                print(f"round {k + 1}/{rounds} {r} {who}: "
                      f"{res.get('error') or (fmt(statistics.median(t), '.3f') + ' s' if t else res.get('status'))}",
                      file=sys.stderr, flush=True)
    return out


def _median(runs: list[dict]) -> float | None:
    t = [x for r in runs for x in (r.get("times") or []) if x is not None and x == x]   # a lost frame is nan
    return statistics.median(t) if t else None


def summarise(raw: dict) -> list[dict]:
    rows = []
    for r, both in raw.items():
        b, c = _median(both["baseline"]), _median(both["current"])
        last = {who: next((x for x in reversed(both[who]) if "error" not in x), both[who][-1]) for who in both}
        rows.append(dict(row=r, title=ROWS[r][0], goal=ROWS[r][2], baseline_s=b, current_s=c,
                         speedup=b / c if b and c else None,
                         baseline_status=last["baseline"].get("status", last["baseline"].get("error")),
                         current_status=last["current"].get("status", last["current"].get("error")),
                         baseline_margin_kg=last["baseline"].get("margin_kg"),
                         current_margin_kg=last["current"].get("margin_kg")))
    return rows


def section(data: dict) -> tuple[str, str, str]:
    head = ["what", "speed-up (baseline / this tree)", "this tree (s)", "baseline (s)", "goal",
            "margin, this tree (kg)", "margin, baseline (kg)"]
    body = [[r["title"], fmt(r["speedup"], ".2f") + "x" if r["speedup"] else "n/a", fmt(r["current_s"], ".3f"),
             fmt(r["baseline_s"], ".3f"), r.get("goal") or "",
             fmt(r["current_margin_kg"], ".2f", r["current_status"] or "n/a"),
             fmt(r["baseline_margin_kg"], ".2f", r["baseline_status"] or "n/a")] for r in data["rows"]]
    md = (f"Baseline: commit `{data['baseline']}`; {data['rounds']} round(s), the trees alternating in each; the "
          f"median of every timed call. `python bench/speed.py` re-runs it.\n\n" + md_table(head, body))
    return "speed", "Speed against a baseline tree (bench/speed.py)", md


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"the commit to compare with (default {BASELINE})")
    ap.add_argument("--rounds", type=int, default=3, help="rounds, each timing both trees (default 3)")
    ap.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated rows (default all: {', '.join(ROWS)})")
    ap.add_argument("--out", type=Path, default=RESULTS)
    add_docs_flag(ap)
    a = ap.parse_args(argv)
    rows = [r.strip() for r in a.rows.split(",") if r.strip()]
    bad = [r for r in rows if r not in ROWS]
    if bad:
        ap.error(f"--rows: unknown {', '.join(bad)} (known: {', '.join(ROWS)})")
    base = baseline_tree(a.baseline)
    load = os.getloadavg()
    t0 = time.perf_counter()
    raw = measure(rows, base, max(1, a.rounds))
    data = dict(baseline=a.baseline, rounds=a.rounds, rows=summarise(raw), raw=raw,
                wall_time_s=time.perf_counter() - t0)
    write_results(a.out, load, **data)
    print(section(data)[2])
    publish(section, a.out, load, a.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

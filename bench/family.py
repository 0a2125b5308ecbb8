#!/usr/bin/env python3
"""The problem family (assets/vehicles/family/) on the documented grid, against collocation (not a test).

    python bench/family.py                              # every member: network (median of 3) + 3 collocation guesses
    python bench/family.py --members 00_default,04_*    # names or globs of the member files
    python bench/family.py --quick --members 00_default # small collocation mesh, one network solve
    python bench/family.py --no-collocation             # the network only
    python bench/family.py --reuse-collocation bench/results/family.json   # the network; collocation rows from a run
    python bench/family.py --random 12 --seed 1 --seed 2 --seed 3   # random problems instead (bench/random_family.py)

The collocation rows of a previous run can be reused (--reuse-collocation): they do not depend on the network's
code except through the "network" guess, and the best margin is the reference. The JSON then records the file,
the time of the run the rows came from and the members whose file changed since (their rows are not reused).

Each member file is solved as it is by the network (solver.solve(load_problem(path), certify=False): the default
grid, re-simulation on),
then by direct collocation (solver.baselines.collocation) from each initial guess: "linear", "program" and
"network" (the network's Solution as the guess, where the collocation module supports it). A guess runs as
its own solve_collocation call, so its status, wall time (NLP build included) and margin are its own. The
margin is the last-stage propellant left at the goal. Collocation imposes the same limits as the network (q*alpha,
alpha_max and, in the collocation module's attitude formulation, the pitch-rate limit; the JSON records which
formulation ran), so its best margin is the reference the network's margin is measured against.
Results: bench/results/family.json, a markdown table in bench/results/family.md (also on stdout) and its
section of docs/BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import fnmatch
import hashlib
import inspect
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from results_io import add_docs_flag, md_table, publish, timed, write_results  # noqa: E402

FAMILY = ROOT / "assets" / "vehicles" / "family"
RESULTS = ROOT / "bench" / "results" / "family.json"
GUESSES = ("linear", "program", "network")
QUICK_MESH = (30, 45)        # collocation intervals (phase 1, phase 2) for --quick
TIE_KG = 0.01                # kg; collocation margins this close are the same optimum (collocation's TIE_S is 1 ms)


def members(patterns: str | None) -> list[Path]:
    """The family's TOML files matching comma-separated names or globs (stem or file name); all without."""
    files = sorted(FAMILY.glob("*.toml"))
    if not patterns:
        return files
    out = []
    for pat in (p.strip() for p in patterns.split(",") if p.strip()):
        hit = [f for f in files if fnmatch.fnmatch(f.stem, pat) or fnmatch.fnmatch(f.name, pat)]
        if not hit:
            raise SystemExit(f"error: --members: no family file matches {pat!r} (files: "
                             f"{', '.join(f.stem for f in files)})")
        out += [f for f in hit if f not in out]
    return out


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None


def reason(sol) -> str:
    """One line on why a solve did not reach the goal: the message and, if the message lacks it, the verdict's
    diagnosis (the binding limits)."""
    text = sol.message
    diag = sol.verdict.get("binding")
    if not diag and sol.verdict.get("diagnosis"):
        d = sol.verdict["diagnosis"]
        diag = "; ".join(str(r.get("label", r.get("limit", r))) + (f" x{r['factor']:g}" if r.get("factor") else "")
                         for r in d if isinstance(r, dict) and r.get("binding")) if isinstance(d, list) else str(d)
        diag = diag or "no single limit binds"
    if diag and diag not in text:
        text += f" [diagnosis: {diag}]"
    return " ".join(text.split())


def run_network(path: Path, repeats: int) -> tuple[dict, object]:
    from solver import load_problem, solve
    prob = load_problem(path)
    times, sol = timed(lambda: solve(prob, certify=False), repeats)
    s = sol.summary
    row = dict(status=sol.status, message=sol.message, refined=bool(s.get("refined")), polished=bool(s.get("polished")),
               polish_gain_kg=_num((s.get("polish") or {}).get("gain_kg")),
               margin_kg=_num(s["propellant_left_kg"]), dV_pct=_num(100 * abs(s["dV_rel"])),
               dgamma_deg=_num(abs(s["dgamma_deg"])), t_f=_num(s["final_time_s"]),
               max_q_alpha=_num(s["max_q_alpha"]), max_pitch_rate_deg_s=_num(s.get("max_pitch_rate_deg_s")),
               pitch_rate_limit_deg_s=_num(s.get("pitch_rate_limit_deg_s")),
               solve_s=statistics.median(times), times_s=times, sweep_s=_num(s.get("solve_time_s")),
               arcs=s.get("arcs_evaluated"), resim_status=sol.resim.get("status"),
               reason=reason(sol) if sol.status != "optimal" else "")
    if "diagnosis" in sol.verdict:
        row["diagnosis"] = sol.verdict["diagnosis"]
    env = sol.verdict.get("envelope") or {}
    row["envelope"] = {k: env.get(k) for k in ("inside", "speed_gap_m_s", "gamma_gap_deg") if k in env}
    return row, (prob, sol)


def file_sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def reused_collocation(path: Path) -> tuple[dict, str, list]:
    """({member: row}, the run's date, [members re-run]) of an earlier family.json."""
    data = json.loads(path.read_text())
    # A file that itself reused its collocation rows names the run they came from.
    return data["members"], data.get("collocation_reused_run", data.get("when", "?")), []


def network_guess_supported() -> bool:
    from solver.baselines.collocation import solve_collocation
    return "network" in inspect.signature(solve_collocation).parameters


def run_collocation(prob, sol, mesh: tuple[int, int] | None) -> dict:
    """Each guess through solve_collocation on its own: {guess: status, success, wall time, margin}."""
    from solver.baselines.collocation import solve_collocation
    kw = {} if mesh is None else dict(n1=mesh[0], n2=mesh[1])
    out = {}
    for g in GUESSES:
        extra = {}
        if g == "network":
            if not network_guess_supported():
                print("  network guess: not available", file=sys.stderr, flush=True)
                out[g] = dict(status="not available", success=False, wall_time_s=None, margin_kg=None)
                continue
            extra = dict(network=sol)
        t = time.perf_counter()
        try:
            r = solve_collocation(prob, guesses=(g,), **kw, **extra)
        except Exception as e:    # a guess that cannot start (or a solver error) is a row, not the end of the bench
            out[g] = dict(status=f"error: {type(e).__name__}: {e}", success=False,
                          wall_time_s=time.perf_counter() - t, margin_kg=None)
            print(f"  collocation [{g}]: {out[g]['status']}", file=sys.stderr, flush=True)
            continue
        s = r.summary
        ok = bool(r.success and s.get("within_tolerance"))
        out[g] = dict(status=r.status, success=bool(r.success), within_tolerance=bool(s.get("within_tolerance")),
                      wall_time_s=r.wall_time_s, build_time_s=r.build_time_s, iterations=r.iterations, t_f=r.t_f,
                      margin_kg=_num(s["propellant_left_kg"]) if ok else None,
                      q_alpha_violation=_num(s.get("q_alpha_violation")), n_intervals=list(r.n_intervals),
                      formulation=getattr(r, "formulation", None),
                      max_pitch_rate_deg_s=_num(s.get("max_pitch_rate_deg_s", math.nan)))
        m = out[g]["margin_kg"]
        print(f"  collocation [{g}]: {r.status}, {r.wall_time_s:.1f} s, margin "
              f"{'n/a' if m is None else f'{m:.1f} kg'}", file=sys.stderr, flush=True)
    return out


def best_collocation(col: dict) -> tuple[float | None, str | None]:
    """The largest margin among the runs on target, and its guess (ties within TIE_KG: the earliest in GUESSES)."""
    ok = [(r["margin_kg"], g) for g, r in col.items() if r.get("margin_kg") is not None]
    if not ok:
        return None, None
    best = max(m for m, _ in ok)
    return next((m, g) for m, g in ok if m >= best - TIE_KG)


def _f(x, fmt: str) -> str:
    return "n/a" if x is None else format(x, fmt)


def table(rows: dict[str, dict], collocation: bool) -> str:
    """One row a member; the ratio to the best collocation margin first, then the network's and collocation's
    figures and, for a member the network does not reach, its reason."""
    head = ["member"] + (["network / collocation %"] if collocation else []) + [
        "status", "margin kg", "|dV| %", "|dgamma| deg", "max pitch rate deg/s", "solve s"]
    if collocation:
        head += ["best collocation kg (guess)"] + [f"{g} status, s" for g in GUESSES]
    head += ["reason (not optimal)"]
    out = []
    for name, r in rows.items():
        n = r["network"]
        how = ", ".join(w for w, on in (("refined", n.get("refined")), ("polished", n.get("polished"))) if on)
        line = [name] + ([_f(r.get("network_over_collocation_pct"), ".1f")] if collocation else []) + [
            f"{n['status']}{f' ({how})' if how else ''}", _f(n["margin_kg"], ".1f"), _f(n["dV_pct"], ".3f"),
            _f(n["dgamma_deg"], ".3f"), _f(n["max_pitch_rate_deg_s"], ".2f"), f"{n['solve_s']:.2f}"]
        if collocation:
            c = r.get("collocation", {})
            best, guess = r.get("best_collocation_kg"), r.get("best_collocation_guess")
            line.append(f"{_f(best, '.1f')}{f' ({guess})' if guess else ''}")
            line += [f"{c.get(g, {}).get('status', 'n/a')}, {_f(c.get(g, {}).get('wall_time_s'), '.1f')}" for g in GUESSES]
        line.append(n["reason"].replace("|", "/"))
        out.append(line)
    return md_table(head, out)


def note(repeats: int, collocation: bool, mesh, reused_from: str | None = None, rerun: list | None = None) -> str:
    return (f"Network: the documented default grid, median of {repeats} solve(s), re-simulation on. "
            + (f"Collocation: {'quick mesh %d/%d' % tuple(mesh) if mesh else 'default mesh'}, one call per guess "
               "(wall time includes building the NLP)"
               + (f"; its rows reused from an earlier run of this bench (`{reused_from}`; re-run for: "
                  f"{', '.join(rerun or []) or 'none'}). " if reused_from else ". ")
               if collocation else "Collocation not run. ")
            + "Margin: last-stage propellant left (kg); n/a for a collocation run that failed or missed the tolerances.")


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of this bench's section of docs/BENCHMARKS.md, from its results JSON."""
    collocation = bool(data.get("collocation", True))
    mesh = data.get("collocation_mesh")
    text = note(data.get("repeats", "?"), collocation, mesh if isinstance(mesh, list) else None,
                data.get("collocation_reused_from"), data.get("collocation_rerun"))
    return ("family", "The problem family against collocation (`python bench/family.py`)",
            text + "\n\n" + table(data["members"], collocation))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(x == "--random" or x.startswith("--random=") for x in argv):   # random draws: bench/random_family.py
        import random_family
        return random_family.main(argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--members", default=None, help="comma-separated member names or globs (default: all)")
    ap.add_argument("--quick", action="store_true",
                    help=f"small collocation mesh {QUICK_MESH[0]}/{QUICK_MESH[1]} and one network solve (testing)")
    ap.add_argument("--no-collocation", action="store_true", help="the network only")
    ap.add_argument("--repeats", type=int, default=None, help="network solves per member (median; default 3, "
                                                              "1 with --quick)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="JSON file; the markdown table goes beside it (.md)")
    ap.add_argument("--reuse-collocation", type=Path, default=None, metavar="JSON",
                    help="take the collocation rows from this earlier family.json instead of running them")
    add_docs_flag(ap)
    a = ap.parse_args(argv)
    reused = reused_collocation(a.reuse_collocation) if a.reuse_collocation else None
    files = members(a.members)
    repeats = max(1, a.repeats if a.repeats is not None else (1 if a.quick else 3))
    mesh = QUICK_MESH if a.quick else None
    collocation = not a.no_collocation
    from solver import load_problem, solve
    from solver.network.solution import atomic_write, jsonable
    load = os.getloadavg()
    print(f"{len(files)} members; warming up the Numba cache", file=sys.stderr, flush=True)
    solve(load_problem(files[0]), certify=False)
    rows = {}
    for i, f in enumerate(files, 1):
        net, (prob, sol) = run_network(f, repeats)
        print(f"[{i}/{len(files)}] {f.stem}: {net['status']}, margin {_f(net['margin_kg'], '.1f')} kg, "
              f"{net['solve_s']:.2f} s" + (f" -- {net['reason']}" if net["reason"] else ""),
              file=sys.stderr, flush=True)
        row = dict(file=f"assets/vehicles/family/{f.name}", file_sha=file_sha(f), network=net)
        if collocation:
            col = reused[0].get(f.stem, {}).get("collocation") if reused else None
            if reused and (col is None or reused[0][f.stem].get("file_sha") not in (None, file_sha(f))):
                reused[2].append(f.stem)
                col = None
            col = col if col is not None else run_collocation(prob, sol, mesh)
            best, guess = best_collocation(col)
            row.update(collocation=col, best_collocation_kg=best, best_collocation_guess=guess,
                       network_over_collocation_pct=(100 * net["margin_kg"] / best
                                                     if best and net["status"] == "optimal"
                                                     and net["margin_kg"] is not None else None))
        rows[f.stem] = row
    md = table(rows, collocation)
    text = note(repeats, collocation, mesh, str(a.reuse_collocation) if reused else None, reused[2] if reused else None)
    print(md)
    if reused:
        extra = dict(collocation_reused_from=str(a.reuse_collocation), collocation_reused_run=reused[1],
                     collocation_rerun=reused[2])
    else:
        extra = {}
    write_results(a.out, load, repeats=repeats, quick=a.quick, collocation=collocation, **extra,
                  collocation_mesh=list(mesh) if mesh else "default", network_guess=network_guess_supported(),
                  members=jsonable(rows))
    atomic_write(a.out.with_suffix(".md"), f"# Problem family (`python bench/family.py`)\n\n{text}\n\n{md}\n")
    print(f"results: {a.out}, {a.out.with_suffix('.md')}", file=sys.stderr)
    publish(section, a.out, load, a.no_docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())

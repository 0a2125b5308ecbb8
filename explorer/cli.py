"""Command line: `explore` (the default), `solve`, `compare`, `study` and `cache`.

Exit codes of `solve` (the README's table): one per status, so a script can tell them apart.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from solver import ProblemError, __version__, certify_solution, mode_of, solve, summary_rows
from solver.certify import certifiable

from .problem_args import add_budget_args, add_problem_args, budget_from_args, cost_text, problem_from_args, refusal


EXIT_OK = 0
EXIT_BAD_INPUT = 2            #: a one-line error naming the field, its range and the value
EXIT_NO_VIEWER = 6            #: --connect: no Rerun viewer listening
EXIT_INTERRUPTED = 130        #: Ctrl+C (128 + SIGINT)
#: `solve`: the exit code of each status.
STATUS_EXIT = {"optimal": EXIT_OK, "unreachable": 1, "tolerance_not_met": 3, "infeasible": 4, "undecided": 5,
               "cancelled": EXIT_INTERRUPTED}
EXIT_STUDY_ALL_FAILED = 1     #: `study`: no sample got an answer (every one invalid or an error)
STUDY_FAILED = ("invalid", "error")

log = logging.getLogger("explorer.cli")


def print_summary(sol, file=sys.stdout) -> None:
    rows = summary_rows(sol)
    w = max(len(k) for k, _ in rows)
    print("-" * (w + 40), file=file)
    for k, v in rows:
        print(f"{k:<{w}}  {v}", file=file)
    print(f"{'message':<{w}}  {sol.message}", file=file)
    print("-" * (w + 40), file=file)


def check_budget(prob, args) -> int | None:
    """Print the request's estimate (stderr) and go on; over the budget without --yes, a one-line refusal
    (no standard input to ask on: a script or CI gets the exit code)."""
    from solver import estimate
    cost = estimate(prob)
    if not args.quiet:
        print(f"estimate: {cost_text(cost)}", file=sys.stderr)
    why = refusal(cost, budget_from_args(args))
    if why is not None and not args.yes:
        print(f"error: over the budget: {why}, or pass --yes", file=sys.stderr)
        return EXIT_BAD_INPUT
    return None


def cmd_solve(args) -> int:
    from tqdm import tqdm
    prob = problem_from_args(args)
    if (code := check_budget(prob, args)) is not None:
        return code
    mode = mode_of(prob)
    recorder = None
    if (args.rrd is not None or args.connect is not None) and not getattr(mode, "recordable", True):
        print(f"recording: not written: the Rerun recording does not draw the {mode.network} network's solve yet",
              file=sys.stderr)
    elif args.rrd is not None or args.connect is not None:
        from .recording import SolveRecorder
        recorder = SolveRecorder(prob, path=args.rrd, connect=args.connect, max_points=args.rrd_max_points)
    n = mode.layers(prob)
    bar = tqdm(total=n - 1, desc=f"{prob.options.mode} sweep", unit="layer", disable=args.quiet,
               file=sys.stderr)

    def on_layer(j, p, reached, state):
        if j > 0:
            bar.update(1)
            bar.set_postfix(reached=int(reached.sum()), refresh=False)
        if recorder is not None:
            recorder.on_layer(j, p, reached, state)
    sol = solve(prob, on_layer=on_layer, certify=False)
    bar.close()
    if not args.no_certify:
        why = certifiable(prob)
        if why is None and not args.quiet:
            print("certifying: direct collocation (CasADi + IPOPT) seeded by the network's path ...", file=sys.stderr,
                  flush=True)
        sol = certify_solution(sol)
    print_summary(sol)
    if args.out is not None:
        paths = sol.save(args.out)
        for kind, p in paths.items():
            print(f"wrote {kind.upper():4s} {p}")
    if recorder is not None:
        where = recorder.finish(sol)
        print(f"wrote RRD  {where}" if args.rrd else f"sent recording to {where}")
    if args.json:
        print(json.dumps({k: v for k, v in sol.to_json_dict().items() if k in ("status", "message", "summary", "resim")},
                         indent=1))
    if args.polish:
        polish(prob, sol, args.polish_mesh, args.out)
    return STATUS_EXIT.get(sol.status, 1)


def _mesh(text: str) -> tuple[int, int]:
    """--polish-mesh N1,N2: collocation intervals of phase 1 and phase 2."""
    try:
        n1, n2 = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N1,N2 (two integers >= 2), got {text!r}") from None
    if n1 < 2 or n2 < 2:
        raise argparse.ArgumentTypeError(f"expected N1,N2 (two integers >= 2), got {text!r}")
    return n1, n2


def polish(prob, sol, mesh, out, file=None):
    """Direct collocation seeded by the network solution: print its local optimum next to the network's and
    write polished.json / polished.csv into `out`. Failures are one line; returns the result or None."""
    file = sys.stdout if file is None else file
    try:
        import casadi  # noqa: F401
    except ImportError as e:
        print(f"polish: not run: casadi is not importable ({e}); `python -m pip install casadi`", file=file)
        return None
    from solver.baselines.collocation import N1_DEFAULT, N2_DEFAULT, solve_collocation
    mesh = mesh or (N1_DEFAULT, N2_DEFAULT)
    t = sol.trajectory.get("t")
    if t is None or len(t) < 2:
        print(f"polish: not run: the network ({sol.status}) has no trajectory to start from", file=file)
        return None
    print(f"polish: direct collocation (CasADi + IPOPT, {mesh[0]} + {mesh[1]} intervals) from the network "
          f"solution ...", file=file, flush=True)
    try:
        co = solve_collocation(prob, mesh[0], mesh[1], guesses=("network",), network=sol)
    except Exception as e:   # IPOPT or CasADi errors: one line, the network result stands
        print(f"polish: collocation failed: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
              file=file)
        return None
    _print_polish(prob, sol, co, file)
    if not co.success:
        print(f"polish: collocation did not converge (IPOPT: {co.status}); the column shows its last iterate",
              file=file)
    if out is not None:
        for kind, p in _save_polish(prob, co, Path(out)).items():
            print(f"wrote {kind.upper():4s} {p}", file=file)
    return co


def _print_polish(prob, sol, co, file) -> None:
    import math

    def f(v, fmt):
        return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)
    sn, sc, rn, rc = sol.summary, co.summary, sol.resim, co.resim
    lim = prob.constraints.pitch_rate_max
    rows = [
        ("", "network", "polished (collocation)"),
        ("status", sol.status, f"{co.status} ({co.formulation})"),
        ("last-stage propellant left", f(sn.get("propellant_left_kg"), ".1f") + " kg",
         f(sc["propellant_left_kg"], ".1f") + " kg"),
        ("flight time t_f", f(sn.get("flight_time_s"), ".3f") + " s", f(sc["flight_time_s"], ".3f") + " s"),
        ("h error (h - h_f)", f(sn.get("final_altitude_m", math.nan) - prob.target_altitude, ".3f") + " m",
         f(sc["dh_m"], ".3f") + " m"),
        ("V error (V - V_f)", f(sn.get("dV_m_s"), ".3f") + " m/s", f(sc["dV_m_s"], ".3f") + " m/s"),
        ("gamma error", f(sn.get("dgamma_deg"), ".4f") + " deg", f(sc["dgamma_deg"], ".4f") + " deg"),
        ("max |q alpha|", f(sn.get("max_q_alpha"), ".0f") + " Pa rad", f(sc["max_q_alpha"], ".0f") + " Pa rad"),
        ("max |d theta/dt|", f(sn.get("max_pitch_rate_deg_s"), ".3f") + " deg/s",
         f(sc["max_pitch_rate_deg_s"], ".3f") + " deg/s"
         + (f" (limit {math.degrees(lim):.3g})" if lim is not None else " (no limit)")),
        ("re-sim final dh / dV", f(rn.get("final_dh_m"), ".2f") + " m / " + f(rn.get("final_dV_m_s"), ".3f") + " m/s",
         f(rc.get("final_dh_m"), ".2f") + " m / " + f(rc.get("final_dV_m_s"), ".3f") + " m/s"),
        ("wall time", f(sn.get("total_time_s"), ".2f") + " s",
         f(co.wall_time_s, ".1f") + f" s ({co.iterations} IPOPT iterations)"),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print("-" * (w0 + w1 + 30), file=file)
    for a, b, c in rows:
        print(f"{a:<{w0}}  {b:<{w1}}  {c}", file=file)
    gain = sc["propellant_left_kg"] - sn.get("propellant_left_kg", math.nan)
    print(f"{'polished - network':<{w0}}  {f(gain, '+.1f')} kg of last-stage propellant", file=file)
    print("-" * (w0 + w1 + 30), file=file)


def _save_polish(prob, co, out: Path) -> dict:
    """polished.json (status, summary, runs, re-simulation, control history) and polished.csv (trajectory)."""
    from solver.model.trajectory import TRAJECTORY_COLUMNS, UNITS
    from solver.network.solution import atomic_write, jsonable, trajectory_csv

    res = {k: v for k, v in co.resim.items() if k != "flight"}
    data = dict(status=co.status, success=co.success, guess=co.guess, formulation=co.formulation, t_f=co.t_f,
                wall_time_s=co.wall_time_s, iterations=co.iterations, n_intervals=co.n_intervals,
                summary=co.summary, resim=res, reflight=co.reflight, model_check=co.model_check,
                runs=[dict(guess=r.guess, success=r.success, status=r.status, t_f=r.t_f, wall_time_s=r.wall_time_s,
                           iterations=r.iterations, stages=r.stages) for r in co.runs],
                knots=co.knots, theta=co.theta, pitch_rate=co.pitch_rate, alpha=co.alpha, units=UNITS,
                trajectory={k: co.trajectory[k] for k in TRAJECTORY_COLUMNS if k in co.trajectory})
    return dict(json=atomic_write(out / "polished.json", json.dumps(jsonable(data), indent=1)),
                csv=atomic_write(out / "polished.csv", trajectory_csv(co.trajectory)))


def cmd_explore(args) -> int:
    from .app import run
    return run(args)


def cmd_compare(args) -> int:
    from .report import run_compare
    if (code := check_budget(problem_from_args(args), args)) is not None:   # the network solve's
        return code
    return run_compare(args)


def cmd_study(args) -> int:
    from solver.study import StudyError, load_spec, run_study
    from solver.study.report import REACHED, reach_statement
    out = args.out
    try:
        spec = load_spec(args.spec, batch_size=args.batch_size)
        out = out if out is not None else Path("out") / spec.name
        res = run_study(spec, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                        progress=not args.quiet)
    except StudyError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"interrupted: the finished samples are in {out}; `--resume` continues the study", file=sys.stderr)
        return EXIT_INTERRUPTED
    n = res.table.num_rows
    rate = f" ({res.computed / res.wall_time_s:.2f} samples/s)" if res.computed and res.wall_time_s > 0 else ""
    print(f"study {spec.name}: {n} samples ({res.computed} run now) in {res.wall_time_s:.1f} s"
          + (f" on {res.workers} worker thread(s)" if res.workers else "") + rate)
    print("status: " + ", ".join(f"{k} {v}" for k, v in sorted(res.counts.items())))
    if spec.disperse:
        solved = n - res.counts.get("invalid", 0)
        print(f"the vehicle {reach_statement(res.counts.get(REACHED, 0), solved)}")
    print(f"wrote {', '.join(sorted(p.name for p in res.paths.values()))}, results.parquet, results.csv in {out}")
    if n and sum(res.counts.get(k, 0) for k in STUDY_FAILED) == n:
        print(f"error: every sample failed ({', '.join(f'{k} {res.counts[k]}' for k in STUDY_FAILED if k in res.counts)}); "
              f"see the message column of {out / 'results.csv'}", file=sys.stderr)
        return EXIT_STUDY_ALL_FAILED
    return EXIT_OK


def cmd_cache(args) -> int:
    """Where the compiled kernels live; --prune removes other versions' folders unused for --max-age-days."""
    from solver.model import jitcache
    import os
    if os.environ.get("NUMBA_CACHE_DIR"):
        print(f"NUMBA_CACHE_DIR is set: Numba keeps every kernel in {os.environ['NUMBA_CACHE_DIR']}")
        return EXIT_OK
    here = jitcache.cache_dir()
    size = sum(p.stat().st_size for p in here.rglob("*") if p.is_file()) if here.is_dir() else 0
    others = sorted(d for d in here.parent.glob("?" * jitcache.KEY_LENGTH) if d.is_dir() and d != here) \
        if here.parent.is_dir() else []
    print(f"kernel cache: {here} ({size / 1e6:.1f} MB{'' if here.is_dir() else ', not built yet'}); "
          f"{len(others)} other version(s) beside it (${jitcache.CACHE_ROOT_ENV} moves them)")
    if args.prune:
        gone = jitcache.prune(here, args.max_age_days)
        print(f"pruned {len(gone)} folder(s) unused for {args.max_age_days:g} days" +
              "".join(f"\n  {d}" for d in gone))
    return EXIT_OK


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return n


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage of ~70 flags would bury the message) and no abbreviations."""

    def __init__(self, *a, **kw):
        kw.setdefault("allow_abbrev", False)
        super().__init__(*a, **kw)

    def error(self, message: str):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def _log_flags() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_mutually_exclusive_group()
    g.add_argument("--verbose", "-v", action="store_true", help="log the solver's and the baselines' progress")
    g.add_argument("--quiet", "-q", action="store_true", help="no progress bar; log errors only")
    return common


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog="ascent-network", description="Launch-vehicle ascent trajectories on a layered network.")
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    common = _log_flags()
    sub = ap.add_subparsers(dest="command", parser_class=Parser)
    ex = sub.add_parser("explore", help="open the 3D explorer in the browser (the default)", parents=[common])
    ex.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1; 0.0.0.0 exposes it)")
    ex.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 picks a free one)")
    ex.add_argument("--out", type=Path, default=Path("out"), help="folder for saved results and recordings")
    ex.add_argument("--data-dir", type=Path, action="append", default=[], metavar="DIR",
                    help="offer the CSV files in DIR in the GUI's data-file dropdowns (repeatable); the GUI reads no "
                         "other data file but the packaged tables and those in the folders of the files the start-up "
                         "vehicle file and flags name")
    add_problem_args(ex)
    add_budget_args(ex, confirm=False)
    ex.set_defaults(func=cmd_explore)
    so = sub.add_parser("solve", help="solve headless and print the summary", parents=[common])
    add_problem_args(so)
    so.add_argument("--out", type=Path, default=Path("out"), help="write solution.json/.npz/.csv here")
    so.add_argument("--rrd", type=Path, default=None, help="write a Rerun recording to this .rrd file")
    so.add_argument("--connect", nargs="?", const="rerun+http://127.0.0.1:9876/proxy", default=None,
                    help="send the recording to a running Rerun viewer (loopback)")
    so.add_argument("--rrd-max-points", type=int, default=4000, metavar="N",
                    help="recording: at most N labels and grid nodes per layer, evenly decimated (0: all; default 4000)")
    so.add_argument("--json", action="store_true", help="also print the summary as JSON")
    so.add_argument("--no-certify", action="store_true",
                    help="the network's answer only: skip its check by collocation seeded with the network's path "
                         "(which may improve it, or find a flight where the network found none)")
    so.add_argument("--polish", action="store_true",
                    help="then run direct collocation (CasADi + IPOPT) from the network solution and print its "
                         "local optimum next to the network's; writes polished.json/.csv into --out")
    so.add_argument("--polish-mesh", type=_mesh, default=None, metavar="N1,N2",
                    help="collocation intervals of stage 1 and stage 2 for --polish (default 120,180)")
    add_budget_args(so, confirm=True)
    so.set_defaults(func=cmd_solve)
    co = sub.add_parser("compare", help="network vs GA vs collocation report", parents=[common])
    add_problem_args(co)
    co.add_argument("--out", type=Path, default=Path("out/compare"), help="report folder")
    co.add_argument("--ga-generations", type=int, default=100)
    co.add_argument("--ga-population", type=int, default=50)
    co.add_argument("--seed", type=int, default=1)
    add_budget_args(co, confirm=True)
    co.set_defaults(func=cmd_compare)
    st = sub.add_parser("study", help="a trade study and/or Monte Carlo dispersion on Dask (docs/STUDIES.md)",
                        parents=[common])
    st.add_argument("spec", type=Path, metavar="SPEC.toml", help="the study spec (assets/studies/*.toml)")
    st.add_argument("--out", type=Path, default=None,
                    help="folder for results.parquet/.csv and report.md (default out/<spec name>)")
    st.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                    help="local worker processes (default: one per core)")
    st.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786, instead of a local one")
    st.add_argument("--resume", action="store_true", help="continue the study in --out: skip its finished samples")
    st.add_argument("--batch-size", type=_positive_int, default=None, metavar="N",
                    help="samples per Dask task (default: sized to about 10 s of solving)")
    st.set_defaults(func=cmd_study)
    ca = sub.add_parser("cache", help="where the compiled Numba kernels live; --prune removes old versions' folders",
                        parents=[common])
    ca.add_argument("--prune", action="store_true", help="remove other versions' kernel folders unused for a while")
    ca.add_argument("--max-age-days", type=float, default=30.0, metavar="DAYS",
                    help="--prune: folders untouched this long (default 30)")
    ca.set_defaults(func=cmd_cache)
    return ap


def configure_logging(verbose: bool = False, quiet: bool = False) -> None:
    """The command line's logging: warnings by default, the progress of the solver and the baselines with
    --verbose, errors only with --quiet. Library code only logs; this is the one place that sets levels."""
    level = logging.DEBUG if verbose else logging.ERROR if quiet else logging.WARNING
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    for name in ("solver", "explorer"):
        lg = logging.getLogger(name)
        lg.handlers[:] = [handler]
        lg.setLevel(level)
        lg.propagate = False


def main(argv=None) -> int:
    ap = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version"):
        argv = ["explore", *argv]
    args = ap.parse_args(argv)
    if args.command is None:
        ap.print_help()
        return EXIT_OK
    configure_logging(args.verbose, args.quiet)
    try:
        return args.func(args)
    except ProblemError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:        # the output was piped into a reader that stopped (head)
        return EXIT_OK
    except ConnectionError as e:   # --connect: no Rerun viewer listening
        print(f"error: {e}", file=sys.stderr)
        return EXIT_NO_VIEWER
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())

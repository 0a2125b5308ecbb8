"""Command line: `explore` (the default), `solve` and `compare`."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from solver import ProblemError, mode_of, solve, summary_rows

from .problem_args import add_problem_args, problem_from_args


def print_summary(sol, file=sys.stdout) -> None:
    rows = summary_rows(sol)
    w = max(len(k) for k, _ in rows)
    print("-" * (w + 40), file=file)
    for k, v in rows:
        print(f"{k:<{w}}  {v}", file=file)
    print(f"{'message':<{w}}  {sol.message}", file=file)
    print("-" * (w + 40), file=file)


def cmd_solve(args) -> int:
    from tqdm import tqdm
    prob = problem_from_args(args)
    n = mode_of(prob).layers(prob)
    bar = tqdm(total=n - 1, desc=f"{prob.options.mode} sweep", unit="layer", disable=args.quiet,
               file=sys.stderr)
    recorder = None
    if args.rrd is not None or args.connect is not None:
        from .recording import SolveRecorder
        recorder = SolveRecorder(prob, path=args.rrd, connect=args.connect, max_points=args.rrd_max_points)

    def on_layer(j, p, reached, state):
        if j > 0:
            bar.update(1)
            bar.set_postfix(reached=int(reached.sum()), refresh=False)
        if recorder is not None:
            recorder.on_layer(j, p, reached, state)
    sol = solve(prob, on_layer=on_layer)
    bar.close()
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
    return 0 if sol.status in ("optimal", "tolerance_not_met") else 1


def cmd_explore(args) -> int:
    from .app import run
    return run(args)


def cmd_compare(args) -> int:
    from .report import run_compare
    return run_compare(args)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage of ~70 flags would bury the message) and no abbreviations."""

    def __init__(self, *a, **kw):
        kw.setdefault("allow_abbrev", False)
        super().__init__(*a, **kw)

    def error(self, message: str):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog="ascent-network", description="Launch-vehicle ascent trajectories on a layered network.")
    sub = ap.add_subparsers(dest="command", parser_class=Parser)
    ex = sub.add_parser("explore", help="open the 3D explorer in the browser (the default)")
    ex.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1; 0.0.0.0 exposes it)")
    ex.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 picks a free one)")
    ex.add_argument("--out", type=Path, default=Path("out"), help="folder for saved results and recordings")
    add_problem_args(ex)
    ex.set_defaults(func=cmd_explore)
    so = sub.add_parser("solve", help="solve headless and print the summary")
    add_problem_args(so)
    so.add_argument("--out", type=Path, default=Path("out"), help="write solution.json/.npz/.csv here")
    so.add_argument("--rrd", type=Path, default=None, help="write a Rerun recording to this .rrd file")
    so.add_argument("--connect", nargs="?", const="rerun+http://127.0.0.1:9876/proxy", default=None,
                    help="send the recording to a running Rerun viewer (loopback)")
    so.add_argument("--rrd-max-points", type=int, default=4000, metavar="N",
                    help="recording: at most N labels and grid nodes per layer, evenly decimated (0: all; default 4000)")
    so.add_argument("--json", action="store_true", help="also print the summary as JSON")
    so.add_argument("--quiet", action="store_true", help="no progress bar")
    so.set_defaults(func=cmd_solve)
    co = sub.add_parser("compare", help="network vs GA vs collocation report")
    add_problem_args(co)
    co.add_argument("--out", type=Path, default=Path("out/compare"), help="report folder")
    co.add_argument("--ga-generations", type=int, default=100)
    co.add_argument("--ga-population", type=int, default=50)
    co.add_argument("--seed", type=int, default=1)
    co.set_defaults(func=cmd_compare)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help"):
        argv = ["explore", *argv]
    args = ap.parse_args(argv)
    if args.command is None:
        ap.print_help()
        return 0
    try:
        return args.func(args)
    except ProblemError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:        # the output was piped into a reader that stopped (head)
        return 0
    except ConnectionError as e:   # --connect: no Rerun viewer listening
        print(f"error: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Rebuild docs/BENCHMARKS.md's sections from the benches' JSON results in bench/results/ (not a test).

    python bench/render_benchmarks.py --from-json                 # every section whose JSON exists
    python bench/render_benchmarks.py --from-json --only family,study_bench
    python bench/render_benchmarks.py --list                      # the sections and their JSON files

Each bench's `section(data)` renders its table from its JSON, the same function the bench calls at the end of
a run, so a rendered section and a fresh run's agree in form. The header line of a rendered section gives the
machine, load, commit and time recorded in that JSON (results_io.json_header), not this machine's. Nothing is
solved and the solver is not imported.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH))
from results_io import BENCHMARKS, INTRO, atomic_write, json_header, replace_section, section_text  # noqa: E402

RESULTS = BENCH / "results"

#: (results file, the bench module whose section() renders it), in the order of docs/BENCHMARKS.md.
SOURCES = (
    ("speed.json", "speed"),
    ("dynamic_grids.json", "dynamic_grids"),
    ("compare_bench.json", "compare_bench"),
    ("solve_bench.json", "solve_bench"),
    ("explorer_latency_paper.json", "explorer_latency"),
    ("explorer_latency_dynamic.json", "explorer_latency"),
    ("explorer_latency_rotating.json", "explorer_latency"),
    ("rotating_bench.json", "rotating_bench"),
    ("rotating_polish_study.json", "rotating_polish_study"),
    ("family.json", "family"),
    ("family_random.json", "random_family"),
    ("study_bench.json", "study_bench"),
)


def render(json_path: Path, module: str) -> tuple[str, str]:
    """(section name, section text) of one results file."""
    data = json.loads(json_path.read_text())
    name, title, markdown = importlib.import_module(module).section(data)
    return name, section_text(name, title, markdown, json_header(data, json_path))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from-json", action="store_true", help="rebuild the sections from bench/results/*.json")
    ap.add_argument("--only", default=None, help="comma-separated results files or section names (default: all)")
    ap.add_argument("--list", action="store_true", help="list the sections and their results files")
    ap.add_argument("--out", type=Path, default=BENCHMARKS, help="the benchmarks page (default docs/BENCHMARKS.md)")
    ap.add_argument("--results", type=Path, default=RESULTS, help="the results folder (default bench/results)")
    a = ap.parse_args(argv)
    if a.list:
        for file, module in SOURCES:
            there = (a.results / file).exists()
            print(f"{file:34s} bench/{module}.py{'' if there else '  (no results file)'}")
        return 0
    if not a.from_json:
        ap.error("nothing to do: pass --from-json (or --list)")
    only = None if a.only is None else {x.strip() for x in a.only.split(",") if x.strip()}
    doc = a.out.read_text() if a.out.exists() else INTRO
    done = []
    for file, module in SOURCES:
        path = a.results / file
        if not path.exists():
            print(f"skipped {file}: no such file", file=sys.stderr)
            continue
        name, text = render(path, module)
        if only is not None and not ({file, Path(file).stem, name} & only):
            continue
        doc = replace_section(doc, name, text)
        done.append(name)
    atomic_write(a.out, doc)
    print(f"wrote {len(done)} section(s) of {a.out}: {', '.join(done)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Shared by the benchmarks: timing a call, the machine description every results file starts with, writing
it, and writing a bench's table into docs/BENCHMARKS.md.

docs/BENCHMARKS.md is made of sections, one a bench (or a bench's configuration), each between
`<!-- bench:NAME:start -->` and `<!-- bench:NAME:end -->`. A bench rewrites its own section at the end of a
run (`write_benchmarks_section`); bench/render_benchmarks.py rebuilds them from the JSON files in
bench/results/. Each section opens with its title and one line naming the machine (CPU model, cores), the
load average before and after the run, the commit measured and an ISO time stamp.
"""
from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "docs" / "BENCHMARKS.md"
MACHINE_PREFIX = "Machine"      #: every section's header line starts with this word (tests/test_docs.py relies on it)

INTRO = """# Benchmarks

Measured speed and quality of the solver, the explorer and the studies. Every section below is written by
the bench named in its title, at the end of a run (`bench/results_io.write_benchmarks_section`), or rebuilt
from that bench's JSON in `bench/results/` with `python bench/render_benchmarks.py --from-json`. Edit the
benches, not this file: a run replaces its section.

Each section opens with the machine it ran on (CPU model and cores, when recorded), the 1-minute load
average before and after the run, the commit measured (with "+ local changes" when the work tree differed
from it) and the time. Wall times scale with the machine and with what else runs on it; where a bench
compares methods, grids or worker counts, the ratios come first, measured within one run, and travel
between machines better than the seconds beside them.
"""


def timed(fn, repeats: int):
    """(wall times in s, the last result) of `repeats` calls of fn()."""
    times, out = [], None
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return times, out


def atomic_write(path: Path, text: str) -> Path:
    """Write text through a temp file in the same folder, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def cpu_model() -> str:
    """The CPU's "model name" from /proc/cpuinfo (platform.processor() or the architecture elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def git_commit() -> str:
    """`git rev-parse --short HEAD` of the repository, "+ local changes" when `git status --porcelain` lists
    anything; "unknown" outside a git work tree."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30)
    try:
        head = git("rev-parse", "--short", "HEAD")
        if head.returncode != 0:
            return "unknown"
        dirty = git("status", "--porcelain").stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head.stdout.strip() + (" + local changes" if dirty else "")


def now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def write_results(path: Path, load_before, **fields) -> Path:
    """Write fields as JSON, after the time, Python, machine, CPU model and count, the commit and the load average
    before/after."""
    head = dict(when=now_iso(), python=platform.python_version(), machine=platform.machine(),
                cpu_model=cpu_model(), cpus=os.cpu_count(), commit=git_commit(),
                loadavg_before=load_before, loadavg_after=os.getloadavg())
    atomic_write(Path(path), json.dumps({**head, **fields}, indent=1))
    return Path(path)


def _load(x) -> str:
    return "n/a" if not x else f"{float(x[0]):.2f}"


def machine_header(load_before, load_after=None, *, cpu: str | None = None, cores: int | None = None,
                   commit: str | None = None, when: str | None = None) -> str:
    """The header line of a section measured now, on this machine (each argument left out is read here)."""
    load_after = os.getloadavg() if load_after is None else load_after
    return (f"{MACHINE_PREFIX}: {cpu or cpu_model()}, {cores or os.cpu_count()} cores; load average "
            f"{_load(load_before)} before, {_load(load_after)} after; commit {commit or git_commit()}; "
            f"{when or now_iso()}.")


def json_header(data: dict, json_path: Path) -> str:
    """The header line of a section rendered from a results file: the machine, load, commit and time that file
    recorded (write_results' head)."""
    rel = json_path.relative_to(ROOT) if json_path.is_relative_to(ROOT) else json_path
    cpu = data.get("cpu_model") or data.get("machine") or "machine not recorded"
    cores = data.get("cpus")
    return (f"{MACHINE_PREFIX} (as recorded in `{rel}`): {cpu}, {cores if cores else '?'} cores; load average "
            f"{_load(data.get('loadavg_before'))} before, {_load(data.get('loadavg_after'))} after; commit "
            f"{data.get('commit') or 'not recorded'}; {data.get('when', 'time not recorded')}.")


def _markers(name: str) -> tuple[str, str]:
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise ValueError(f"bench section name {name!r}: letters, digits, '_', '.', '-' only")
    return f"<!-- bench:{name}:start -->", f"<!-- bench:{name}:end -->"


def section_text(name: str, title: str, markdown: str, header: str) -> str:
    start, end = _markers(name)
    return f"{start}\n## {title}\n\n{header}\n\n{markdown.strip()}\n{end}"


def replace_section(doc: str, name: str, text: str) -> str:
    """doc with the section `name` replaced by text (appended at the end when it has none)."""
    start, end = _markers(name)
    i, j = doc.find(start), doc.find(end)
    if i >= 0 and j > i:
        return doc[:i] + text + doc[j + len(end):]
    return doc.rstrip("\n") + "\n\n" + text + "\n"


def write_benchmarks_section(name: str, title: str, markdown: str, *, load_before=None, header: str | None = None,
                             path: Path = BENCHMARKS) -> Path:
    """Rewrite the section `name` of docs/BENCHMARKS.md (created, with its introduction, if missing): its title,
    the header line (by default the machine, load, commit and time of a run on this machine now) and the table."""
    path = Path(path)
    doc = path.read_text() if path.exists() else INTRO
    text = section_text(name, title, markdown, header if header is not None else machine_header(load_before))
    atomic_write(path, replace_section(doc, name, text))
    return path


def fmt(x, spec: str, missing: str = "n/a") -> str:
    """x formatted by spec, or `missing` for None / NaN."""
    if x is None:
        return missing
    try:
        if x != x:     # NaN
            return missing
    except TypeError:
        pass
    return format(x, spec)


def md_table(head: list[str], rows: list[list[str]]) -> str:
    """A markdown table; "|" inside a cell is escaped."""
    cell = lambda x: str(x).replace("|", "\\|")
    out = ["| " + " | ".join(cell(h) for h in head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def add_docs_flag(ap) -> None:
    """--no-docs: leave docs/BENCHMARKS.md alone (a trial run)."""
    ap.add_argument("--no-docs", action="store_true",
                    help="do not rewrite this bench's section of docs/BENCHMARKS.md")


def publish(section, json_path: Path, load_before, skip: bool = False) -> None:
    """Rewrite a bench's section of docs/BENCHMARKS.md from the JSON it just wrote: `section(data)` gives
    (name, title, markdown), the same function bench/render_benchmarks.py calls on that JSON."""
    if skip:
        return
    data = json.loads(Path(json_path).read_text())
    name, title, markdown = section(data)
    path = write_benchmarks_section(name, title, markdown, load_before=load_before)
    print(f"rewrote the section {name!r} of {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")

"""The user's guide and the docs: the README's size, its configuration reference against the schema, its commands
against the command line, the benchmarks page's sections, and no narration of how the code came to be in the
docs, docstrings and comments (what it does and why, not when or by whom)."""
from __future__ import annotations

import ast
import io
import json
import re
import shlex
import sys
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
BENCHMARKS = ROOT / "docs" / "BENCHMARKS.md"
START, END = "<!-- config-reference:start -->", "<!-- config-reference:end -->"

#: Narration of the code's history: dates, clock times of runs, tracker numbers, who measured on which machine.
NARRATION = [re.compile(p) for p in (
    r"\b20\d\d-\d\d-\d\d",                      # a date
    r"\bUTC\b",
    r"\b[Ii]ssues?\s+#?\d",                     # a tracker number
    r"\bthis\s+session\b",
    r"\bslow(er)?\s+machine\b",
    r"\b(slow|slower|faster)\s+moment\b",
    r"\bprevious\s+release\b",
    r"\b[0-2]?\d:[0-5]\d\s+(run|UTC)\b",       # the time of a run
)]


def _import_from(folder: str, module: str):
    """A module of the repository's scripts/ or bench/ folder (not packages), imported without leaving the
    folder on sys.path."""
    import importlib
    sys.path.insert(0, str(ROOT / folder))
    try:
        return importlib.import_module(module)
    finally:
        sys.path.remove(str(ROOT / folder))


def readme_block() -> str:
    text = README.read_text()
    i, j = text.index(START), text.index(END)
    return text[i + len(START) + 1:j]


def narration(text: str) -> str | None:
    """The first narration pattern text matches, with the match; None if none does."""
    for p in NARRATION:
        m = p.search(text)
        if m:
            return f"{p.pattern!r} matches {m.group(0)!r}"
    return None


# ------------------------------------------------------------------------------------------------ README

def test_readme_is_under_250_lines():
    n = len(README.read_text().splitlines())
    assert n < 250, f"README.md has {n} lines; the user's guide must stay under 250 (measurements: docs/BENCHMARKS.md)"


def test_config_reference_block_is_the_schema_rendering():
    """The block is exactly config_reference_markdown(): edit the schema or the default vehicle, then run
    python scripts/config_reference.py."""
    from solver.model.reference import config_reference_markdown
    assert readme_block() == config_reference_markdown(), \
        "the README's configuration reference is stale: run python scripts/config_reference.py"


def test_every_schema_key_is_in_the_config_reference():
    from solver.model import schema
    block = readme_block()
    rows = {m.group(1) for m in re.finditer(r"^\| `([^`]+)` \|", block, flags=re.M)}
    missing = []
    for key in schema.all_keys():
        it = schema.item_of(key)
        shown = f"{it[0]}.N.{key.split('.')[2]}" if it is not None else key
        if shown not in rows:
            missing.append(shown)
    assert not missing, f"keys missing from the configuration reference: {missing}"
    assert len(rows) == len(schema.SPECS), "one row a spec, stage fields once"


def test_config_reference_shows_units_ranges_and_both_stages_defaults():
    block = readme_block()
    assert "| `final.altitude` | m | (0, 2e+06] | 250000 |" in block
    assert "| `constraints.alpha_max` | deg | (0, 90] | 20 |" in block          # degrees, not the API's radians
    assert "| `stage.N.vacuum_isp` | s | (0, 1000], or 'auto' | 275 / 295 |" in block     # stage 1 / stage 2
    assert "| `options.speed_tolerance` |  | [1e-09, 1], or 'off' (or 0) | 0.005 |" in block


def test_config_reference_script_checks_and_rewrites(tmp_path):
    config_reference = _import_from("scripts", "config_reference")
    stale = tmp_path / "README.md"
    stale.write_text(f"# x\n\n{START}\n| old |\n{END}\n\nafter\n")
    assert config_reference.main(["--check", "--readme", str(stale)]) == 1
    assert "| old |" in stale.read_text()                                    # --check writes nothing
    assert config_reference.main(["--readme", str(stale)]) == 0
    assert config_reference.main(["--check", "--readme", str(stale)]) == 0
    text = stale.read_text()
    assert "| old |" not in text and "`final.altitude`" in text and text.endswith(f"{END}\n\nafter\n")
    broken = tmp_path / "no_block.md"
    broken.write_text("# no markers\n")
    assert config_reference.main(["--check", "--readme", str(broken)]) == 2


def test_readme_gives_the_setup_and_test_commands_and_sections():
    text = README.read_text()
    for needle in ("bash scripts/explore.sh", "bash scripts/test.sh", "scripts/test_latest.sh", "requirements.lock",
                   ".venv/bin/ascent-network", "ascent-network --version", "ascent-network cache --prune",
                   "ASCENT_NUMBA_CACHE", "NUMBA_CACHE_DIR", "playwright install", "/usr/bin/chromium",
                   "http://127.0.0.1:8080"):
        assert needle in text, needle
    headings = re.findall(r"^## (.+)$", text, flags=re.M)
    for h in ("Install", "Quick start", "Configuration reference", "Python API", "Exit codes",
              "Exposing the explorer", "Troubleshooting", "How fast, how good", "Citation"):
        assert h in headings, h
    exposing = text.split("## Exposing the explorer", 1)[1].split("\n## ", 1)[0]
    assert "127.0.0.1" in exposing


def test_readme_exit_codes_are_the_command_lines():
    """The listed codes are those explorer.cli returns for each status."""
    from explorer.cli import STATUS_EXIT
    text = README.read_text()
    section = text[text.index("## Exit codes"):text.index("## Exposing the explorer")]
    rows = dict(re.findall(r"(\d+) `([a-z_]+)`", section))
    for status in ("optimal", "unreachable", "tolerance_not_met", "infeasible", "undecided"):
        code = next((int(c) for c, s in rows.items() if s == status), None)
        assert code == STATUS_EXIT[status], (status, code)


def test_readme_commands_parse():
    """Every command line of the README's code blocks names a subcommand and flags that exist."""
    from explorer.cli import build_parser
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
    lines = [ln.split("#", 1)[0].strip() for b in blocks for ln in b.splitlines()]
    checked = 0
    for ln in lines:
        words = shlex.split(ln)
        if not words or "--help" in words:
            continue
        if words[0] == "bash" and words[1] == "scripts/explore.sh":
            argv = ["explore", *words[2:]]
        elif words[0] in (".venv/bin/ascent-network", "ascent-network"):
            argv = words[1:]
        else:
            continue
        if argv and argv[0] == "cache":
            continue
        try:
            build_parser().parse_args(argv)
        except SystemExit as e:
            pytest.fail(f"README command does not parse ({e.code}): {ln}")
        checked += 1
    assert checked >= 8


def test_readme_links_every_doc_and_the_links_resolve():
    text = README.read_text()
    links = set(re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text))
    for link in links:
        if "://" not in link:
            assert (ROOT / link).exists(), f"README links a missing file: {link}"
    for doc in sorted((ROOT / "docs").glob("*.md")):
        assert f"docs/{doc.name}" in links, f"README does not link docs/{doc.name}"
    fast = text.split("## How fast, how good", 1)[1].split("\n## ", 1)[0]
    assert "docs/BENCHMARKS.md" in fast
    assert 4 <= len([ln for ln in fast.splitlines() if ln.startswith("| ") and "---" not in ln]) - 1 <= 6


def test_readme_cites_the_paper():
    text = " ".join(README.read_text().replace("\n>", " ").split())
    assert "Zardashti, R. and Rahimi, S. (2020)" in text
    assert "Trajectory optimisation of satellite launch vehicles using network flow-based algorithm" in text


# ------------------------------------------------------------------------------------------------ narration

def prose_of_python(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every comment and docstring of a Python file."""
    src = path.read_text()
    out = [(t.start[0], t.string) for t in tokenize.generate_tokens(io.StringIO(src).readline)
           if t.type == tokenize.COMMENT]
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                out.append((node.body[0].lineno, doc))
    return out


def prose_of_markdown(path: Path) -> list[tuple[int, str]]:
    """(line, text) of a markdown file; in docs/BENCHMARKS.md the sections' machine header lines, which carry
    the run's ISO time stamp, are left out."""
    lines = path.read_text().splitlines()
    skip = path == BENCHMARKS
    return [(i, ln) for i, ln in enumerate(lines, 1) if not (skip and ln.startswith("Machine"))]


def narration_hits() -> list[str]:
    files = [README, *sorted((ROOT / "docs").glob("*.md"))]          # docs/studies/ holds generated reports
    py = [p for d in ("solver", "explorer", "tests", "bench", "scripts") for p in sorted((ROOT / d).rglob("*.py"))]
    hits = []
    for path in files + py:
        for line, text in (prose_of_markdown(path) if path.suffix == ".md" else prose_of_python(path)):
            why = narration(text)
            if why:
                hits.append(f"{path.relative_to(ROOT)}:{line}: {why}")
    return hits


def test_no_narration_in_docs_docstrings_and_comments():
    hits = narration_hits()
    assert not hits, "say what the code does and why, not when or by whom it was measured:\n" + "\n".join(hits)


@pytest.mark.parametrize("text", ["the run of 2026-12-15 13:07", "at 10:45 UTC", "see issue 12", "Issue 11's target",
                                  "in this session", "on a slow machine", "a faster moment of it",
                                  "than the previous release", "the 13:07 run"])
def test_the_narration_patterns_catch(text):
    assert narration(text)


@pytest.mark.parametrize("text", ["seed = 2026", "K <= m", "1:1 aspect", "t = 13.07 s", "issues a warning",
                                  "the previous layer", "an ISO 8601 time ending in Z"])
def test_the_narration_patterns_leave_technical_text(text):
    assert narration(text) is None


def test_prose_of_python_reads_comments_and_docstrings(tmp_path):
    f = tmp_path / "m.py"
    f.write_text('"""Module doc."""\n# a comment\nX = "a string, not prose"\n\ndef g():\n    """G doc."""\n')
    texts = [t for _, t in prose_of_python(f)]
    assert texts == ["# a comment", "Module doc.", "G doc."]


# ------------------------------------------------------------------------------------------------ benchmarks

def bench_io():
    results_io = _import_from("bench", "results_io")
    return results_io


def test_benchmarks_page_sections_open_with_their_machine():
    text = BENCHMARKS.read_text()
    names = re.findall(r"<!-- bench:([A-Za-z0-9_.-]+):start -->", text)
    assert names and len(names) == len(set(names))
    for name in names:
        body = text.split(f"<!-- bench:{name}:start -->", 1)[1].split(f"<!-- bench:{name}:end -->", 1)[0]
        lines = [ln for ln in body.splitlines() if ln.strip()]
        assert lines[0].startswith("## "), name
        assert lines[1].startswith("Machine") and "cores" in lines[1] and "load average" in lines[1] \
            and "commit" in lines[1], name
        assert any(ln.startswith("|---") for ln in lines), f"{name}: no table"


def test_write_benchmarks_section_creates_replaces_and_keeps_the_others(tmp_path):
    io_ = bench_io()
    page = tmp_path / "BENCHMARKS.md"
    io_.write_benchmarks_section("a", "First", "| x |\n|---|\n| 1 |", load_before=(0.5, 0.5, 0.5), path=page)
    io_.write_benchmarks_section("b", "Second", "| y |\n|---|\n| 2 |", load_before=(0.5, 0.5, 0.5), path=page)
    io_.write_benchmarks_section("a", "First", "| x |\n|---|\n| 3 |", load_before=(0.5, 0.5, 0.5), path=page)
    text = page.read_text()
    assert text.startswith("# Benchmarks")
    assert text.count("<!-- bench:a:start -->") == 1 and "| 3 |" in text and "| 1 |" not in text and "| 2 |" in text
    assert text.index("bench:a:start") < text.index("bench:b:start")          # replaced in place
    header = text.split("## First\n\n", 1)[1].splitlines()[0]
    assert header.startswith("Machine: ") and "cores" in header and "load average 0.50 before" in header
    assert "commit " in header and re.search(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d", header)
    with pytest.raises(ValueError):
        io_.write_benchmarks_section("bad name", "x", "y", path=page)


def test_render_benchmarks_from_json_names_the_recorded_machine(tmp_path):
    render_benchmarks = _import_from("bench", "render_benchmarks")
    out = tmp_path / "BENCHMARKS.md"
    assert render_benchmarks.main(["--from-json", "--only", "study_bench,dynamic_grids", "--out", str(out)]) == 0
    text = out.read_text()
    assert "<!-- bench:study_bench:start -->" in text and "<!-- bench:dynamic_grids:start -->" in text
    assert "<!-- bench:family:start -->" not in text
    assert "Machine (as recorded in `bench/results/study_bench.json`)" in text
    first = text.split("| workers |", 1)[1].splitlines()[0]
    assert first.split("|")[0].strip() == "throughput x 1 worker"              # ratios first


def test_the_random_bench_reuses_a_reference_only_for_the_same_draw(tmp_path):
    random_family = _import_from("bench", "random_family")
    results = tmp_path / "family_random.json"
    ref = dict(runs={}, margin_kg=150.0, guess="program")
    results.write_text(json.dumps(dict(commit="abc1234", rows=[
        dict(seed=1, index=0, values=random_family.draw(1, 0), reference=ref),
        dict(seed=1, index=1, values={"final.altitude": 1.0}, reference=ref),   # values unlike draw 1/1's
        dict(seed=1, index=2, values={}, status="invalid")])))
    refs, commit = random_family.reused_references(results)
    assert commit == "abc1234"
    key = lambda s, i: (s, i, json.dumps(random_family.draw(s, i), sort_keys=True))
    assert refs[key(1, 0)] == ref
    assert key(1, 1) not in refs and key(2, 0) not in refs
    assert random_family.reused_references(tmp_path / "none.json") == ({}, None)

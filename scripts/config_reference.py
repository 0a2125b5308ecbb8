#!/usr/bin/env python3
"""Rewrite the README's configuration reference from the schema (solver.model.reference).

    python scripts/config_reference.py            # rewrite the block in README.md
    python scripts/config_reference.py --check    # exit 1 if the block is stale (nothing written)

The block is everything between the lines `<!-- config-reference:start -->` and `<!-- config-reference:end -->`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

START, END = "<!-- config-reference:start -->", "<!-- config-reference:end -->"


def block(text: str) -> tuple[int, int]:
    """(start, end) offsets of the block's contents in text (after the start marker's line, up to the end
    marker); ValueError when the markers are missing or out of order."""
    i, j = text.find(START), text.find(END)
    if i < 0 or j < 0 or j < i:
        raise ValueError(f"no {START} ... {END} block")
    return i + len(START) + 1, j


def with_reference(text: str, table: str) -> str:
    i, j = block(text)
    return text[:i] + table + text[j:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the README's block differs; write nothing")
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    a = ap.parse_args(argv)
    from solver.model.reference import config_reference_markdown
    text = a.readme.read_text()
    try:
        new = with_reference(text, config_reference_markdown())
    except ValueError as e:
        print(f"error: {a.readme}: {e}", file=sys.stderr)
        return 2
    if a.check:
        if new != text:
            print(f"{a.readme}: the configuration reference is stale; run python scripts/config_reference.py",
                  file=sys.stderr)
            return 1
        print(f"{a.readme}: the configuration reference is up to date")
        return 0
    if new != text:
        a.readme.write_text(new)
        print(f"rewrote the configuration reference in {a.readme}")
    else:
        print(f"{a.readme}: already up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())

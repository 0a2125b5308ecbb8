"""Reading the files a user names: vehicle and study TOML, data CSV, saved solutions, a study's journal.

An error names the file, the line (and column) where one applies and what was expected, and never quotes
the file: the explorer shows errors to whoever is connected, and a log should not keep a copy of a file that
was named by mistake (a path mistyped as /etc/shadow).
"""
from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .schema import Described, ProblemError

#: tomllib's position suffix: "(at line 3, column 7)" or "(at end of document)".
TOML_POSITION = re.compile(r"\s*\(at (?:line (\d+), column (\d+)|end of document)\)\s*$")
#: tomllib messages that name a key or quote a character of the file, and the fixed words that replace them.
TOML_QUOTING = (("Cannot declare", "a table declared twice"),
                ("Cannot mutate immutable namespace", "a key of an inline table or array set again"),
                ("Cannot redefine namespace", "a table defined twice"),
                ("Duplicate inline table key", "a key given twice in an inline table"),
                ("Found invalid character", "a character not allowed there"),
                ("Illegal character", "a character not allowed in a string"))
QUOTED_TEXT = re.compile(r"'[^']{4,}'|\"[^\"]{4,}\"")   # a quoted run longer than tomllib's own "'='" or "']]'"
UNREADABLE = "a document the parser cannot read (nested too deeply, or a number too long)"


class FileError(ProblemError):
    """A file that is not what it should be: the message names it, the line and what was expected."""

    def __init__(self, path, expected: str, got: str, line: int | None = None, column: int | None = None):
        self.path, self.line, self.column = str(path), line, column
        super().__init__(str(path), expected, Described(got),
                         f"{where(path, line, column)}: must be {expected}, got {got}")

    def redacted(self) -> str:
        return str(self)


def where(path, line: int | None = None, column: int | None = None) -> str:
    """'path, line L, column C' (the parts that apply)."""
    return (f"{path}" + (f", line {line}" if line is not None else "")
            + (f", column {column}" if column is not None else ""))


def line_at(data: bytes | str, offset: int) -> int:
    """The 1-based line of a byte (or character) offset."""
    return data.count(b"\n" if isinstance(data, bytes) else "\n", 0, offset) + 1


def read_bytes(path, expected: str) -> bytes:
    """The file's bytes; a missing file, a folder or an unreadable one is a FileError."""
    p = Path(path)
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise FileError(p, expected, "no such file") from None
    except IsADirectoryError:
        raise FileError(p, expected, "a folder") from None
    except PermissionError:
        raise FileError(p, expected, "a file this process may not read") from None
    except OSError as e:
        raise FileError(p, expected, f"a read error ({e.strerror or type(e).__name__})") from None


def decode(data: bytes, path, expected: str) -> str:
    """UTF-8 text of a file's bytes; a byte that is not UTF-8 is a FileError naming its line."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise FileError(path, expected, "a byte that is not UTF-8 text (a binary file?)", line=line_at(data, e.start)) \
            from None


def read_text(path, expected: str) -> str:
    """The file's UTF-8 text (FileError: missing, a folder, unreadable, binary)."""
    return decode(read_bytes(path, expected), path, expected)


def parse_toml(text: str, path, expected: str = "valid TOML") -> dict:
    """tomllib.loads(text); a parse error is a FileError with tomllib's line, column and reason, minus any
    quoted text of the file."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = TOML_POSITION.search(msg)
        reason = msg[:m.start()] if m else "a syntax error"
        reason = next((words for prefix, words in TOML_QUOTING if reason.startswith(prefix)), reason)
        reason = QUOTED_TEXT.sub("...", reason)
        line, col = (int(m.group(1)), int(m.group(2))) if m and m.group(1) else (None, None)
        at_end = " at the end of the file" if m and m.group(1) is None else ""
        raise FileError(path, expected, f"a parse error ({reason}{at_end})", line, col) from None
    except (RecursionError, ValueError, MemoryError):
        raise FileError(path, expected, UNREADABLE) from None


def parse_json(text: str, path, expected: str) -> Any:
    """json.loads(text); a parse error is a FileError with the line, column and json's reason."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise FileError(path, expected, f"a JSON error ({e.msg})", e.lineno, e.colno) from None
    except (RecursionError, ValueError, MemoryError):
        raise FileError(path, expected, UNREADABLE) from None


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]")
_PART = r"""(?:"[^"]*"|'[^']*'|[A-Za-z0-9_\-]+)"""
_KEY = re.compile(rf"^\s*({_PART}(?:\s*\.\s*{_PART})*)\s*=")


def toml_line(text: str, key: str) -> int | None:
    """The line that sets a dotted key (stage.N.field: in the N-th [[stage]]) or opens a table, or None."""
    table = ""
    counts: dict[str, int] = {}
    for i, raw in enumerate(text.split("\n"), 1):
        h = _HEADER.match(raw)
        if h:
            name = re.sub(r"[\"'\s]", "", h.group(2))
            if h.group(1) == "[[":
                counts[name] = counts.get(name, 0) + 1
                table = f"{name}.{counts[name]}"
            else:
                table = name
            if key in (name, table):
                return i
            continue
        k = _KEY.match(raw)
        if k:
            name = ".".join(part.strip().strip("\"'") for part in re.findall(_PART, k.group(1)))
            full = f"{table}.{name}" if table else name
            if full == key or key.startswith(full + "."):   # a dotted key sets a table: its first key
                return i
    return None


def read_csv(path, ncols: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """The rows of a numeric CSV (a header line first; blank and # lines skipped) as an (n, ncols) array,
    and each row's line number."""
    text = read_text(path, f"a CSV file ({what})")
    expected = f"a row of {ncols} comma-separated finite numbers ({what})"
    rows, lines, header = [], [], False
    for i, raw in enumerate(text.split("\n"), 1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if not header:      # the column names: not read
            header = True
            continue
        fields = s.split(",")
        if len(fields) != ncols:
            raise FileError(path, expected, f"{len(fields)} field{'s' if len(fields) != 1 else ''}", line=i)
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            raise FileError(path, expected, "a field that is not a number", line=i) from None
        if not all(math.isfinite(v) for v in vals):
            raise FileError(path, expected, "a value that is not finite", line=i)
        rows.append(vals)
        lines.append(i)
    if len(rows) < 2:
        raise FileError(path, f"a CSV with a header line and at least 2 rows of {ncols} numbers ({what})",
                        f"{len(rows)} row{'s' if len(rows) != 1 else ''}")
    return np.array(rows, float), np.array(lines, np.int64)


def check_column(path, data: np.ndarray, lines: np.ndarray, col: int, rule: str, what: str) -> None:
    """FileError at the first row whose column col breaks `rule`: "increasing" (strictly, down the file) or
    "positive"."""
    x = data[:, col]
    if rule == "increasing":
        bad = np.flatnonzero(np.diff(x) <= 0) + 1
        expected = f"strictly increasing values in column {col + 1} ({what})"
    else:
        bad = np.flatnonzero(x <= 0)
        expected = f"positive values in column {col + 1} ({what})"
    if bad.size:
        raise FileError(path, expected, "a row that breaks it", line=int(lines[bad[0]]))

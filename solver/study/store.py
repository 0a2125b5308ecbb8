"""A study's results on disk, never lost: every finished batch is appended to a journal at once, and the full
table is rewritten atomically as results.parquet and results.csv.

Files in the output folder:
- study.json: the spec as run and its fingerprint (a resume checks it is the same study);
- results.journal.jsonl: one line of rows per finished batch, appended, flushed and fsynced as it arrives
  (a line cut off by a kill is ignored); removed once the final table is written;
- results.parquet and results.csv: every finished row, sorted by sample id, each written to a temp file and
  renamed into place (os.replace), after a batch at most every few tenths of a second, and at the end.
A resume reads the parquet and the journal, so only the samples in flight when the driver died run again.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from ..model import schema
from ..model.files import FileError, decode, parse_json, read_text
from ..network.solution import RENAMED, atomic_write, jsonable, write_atomically
from .spec import StudyError, StudySpec

PARQUET, CSV, JOURNAL, META = "results.parquet", "results.csv", "results.journal.jsonl", "study.json"
#: Rewrite the table at most this often, relative to the time one rewrite took (the journal has every row).
REWRITE_EVERY_X = 10.0
#: A sample's task failed (its worker died or the connection dropped): a resume runs it again.
TASK_FAILED = "task failed"

#: The result columns after the sample's id, trade index, Monte Carlo index and input values, with their types.
RESULT_COLUMNS: tuple[tuple[str, pa.DataType], ...] = (
    ("status", pa.string()),                     # a Solution status, or "invalid" / "error"
    ("message", pa.string()),
    ("propellant_left_kg", pa.float64()),  # the margin
    ("final_mass_kg", pa.float64()),
    ("flight_time_s", pa.float64()),
    ("dV_rel", pa.float64()),
    ("dgamma_deg", pa.float64()),
    ("max_q_pa", pa.float64()),
    ("max_q_alpha", pa.float64()),
    ("max_pitch_rate_deg_s", pa.float64()),
    ("refined", pa.bool_()),
    ("source", pa.string()),                     # whose flight the answer is: "network" or "collocation"
    ("certificate", pa.string()),                # solver.certify's verdict on it ("certified", "improved", ...)
    ("collocation_margin_kg", pa.float64()),     # the certifying collocation's margin
    ("envelope_inside", pa.bool_()),
    ("speed_gap_m_s", pa.float64()),
    ("gamma_gap_deg", pa.float64()),
    ("binding", pa.string()),
    ("resim_status", pa.string()),
    ("resim_final_dh_m", pa.float64()),
    ("resim_final_dV_m_s", pa.float64()),
    ("solve_time_s", pa.float64()),
    ("wall_time_s", pa.float64()),              # the sample's build, solve and verdict
    ("cpu_time_s", pa.float64()),               # CPU seconds of the worker process over that time
    ("worker", pa.string()),
    ("run_id", pa.string()),
    ("finished_at", pa.string()),
)
#: Columns that record how and when a row was computed; every other column is a function of the spec alone.
RUN_COLUMNS = ("solve_time_s", "wall_time_s", "cpu_time_s", "worker", "run_id", "finished_at")
ID_COLUMNS = (("sample_id", pa.int64()), ("trade_index", pa.int64()), ("mc_index", pa.int64()))


def input_type(key: str) -> pa.DataType:
    kind = schema.spec(key).kind
    return {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_()}.get(kind, pa.string())


def table_schema(input_keys: list[str]) -> pa.Schema:
    return pa.schema([*ID_COLUMNS, *((k, input_type(k)) for k in input_keys), *RESULT_COLUMNS])


def _clean(v):
    """A row value as stored: non-finite floats as null."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def to_table(rows: list[dict], input_keys: list[str]) -> pa.Table:
    sch = table_schema(input_keys)
    rows = sorted(rows, key=lambda r: r["sample_id"])
    cols = [pa.array([_clean(r.get(f.name)) for r in rows], type=f.type) for f in sch]
    return pa.Table.from_arrays(cols, schema=sch)


def deterministic(table: pa.Table) -> pa.Table:
    """The table without the columns that say how and when a row ran: equal for any worker count."""
    return table.drop_columns([c for c in RUN_COLUMNS if c in table.column_names])


class ResultStore:
    """The rows of one study's output folder, in memory and on disk."""

    def __init__(self, out_dir: str | Path, spec: StudySpec, resume: bool = False):
        self.out = Path(out_dir)
        self.keys = spec.input_keys
        self.rows: dict[int, dict] = {}
        self._last_write = 0.0
        self._write_cost = 0.0
        fp = spec.fingerprint()
        meta_path, has = self.out / META, (self.out / PARQUET).exists() or (self.out / JOURNAL).exists()
        if has and not resume:
            raise StudyError(f"--out {self.out}: holds the results of a study already ({PARQUET}); --resume "
                             f"continues it, or choose another folder")
        if has:
            if read_meta(meta_path).get("fingerprint") != fp:
                raise StudyError(f"--resume: the results in {self.out} are of another study (their fingerprint is not "
                                 f"this spec's {fp!r}: the vehicle, overrides, [[vary]], [[disperse]], seed or samples "
                                 f"differ); choose another --out")
            self._read()
        self.out.mkdir(parents=True, exist_ok=True)
        for stale in self.out.glob(".results.*.tmp"):   # a rewrite cut off by a kill
            stale.unlink(missing_ok=True)
        journal = self.out / JOURNAL
        if journal.exists() and journal.stat().st_size:   # end a line cut off by a kill, so appends start afresh
            with open(journal, "rb+") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    f.write(b"\n")
        atomic_write(meta_path, json.dumps(jsonable(dict(spec=spec.to_dict(), fingerprint=fp,
                                                         samples=spec.n_samples, input_keys=self.keys)), indent=1))

    # ------------------------------------------------------------------ reading
    def _read(self) -> None:
        try:
            rows = finished_rows(self.out)
        except (OSError, pa.ArrowException) as e:   # names the file, not its bytes
            raise StudyError(f"--resume: cannot read {self.out / PARQUET} ({type(e).__name__}); it is not a "
                             f"results table this program wrote") from None
        # a task that failed (not its sample) runs again
        self.rows = {i: r for i, r in rows.items()
                     if not (r.get("status") == "error" and str(r.get("message") or "").startswith(TASK_FAILED))}

    @property
    def done(self) -> set[int]:
        return set(self.rows)

    # ------------------------------------------------------------------ writing
    def add(self, rows: list[dict]) -> None:
        """Record finished rows: appended to the journal at once, the table rewritten when it is due."""
        if not rows:
            return
        line = json.dumps(jsonable(rows)) + "\n"
        with open(self.out / JOURNAL, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        for r in rows:
            self.rows[int(r["sample_id"])] = r
        if time.monotonic() - self._last_write >= REWRITE_EVERY_X * self._write_cost:
            self.write()

    def table(self) -> pa.Table:
        return to_table(list(self.rows.values()), self.keys)

    def write(self, final: bool = False) -> pa.Table:
        """Rewrite results.parquet and results.csv atomically; `final` also drops the journal."""
        t0 = time.monotonic()
        table = self.table()
        write_atomically(self.out / PARQUET, lambda p: pq.write_table(table, p), fsync=True)
        write_atomically(self.out / CSV, lambda p: pacsv.write_csv(table, p), fsync=True)
        if final and (self.out / JOURNAL).exists():
            os.unlink(self.out / JOURNAL)
        self._last_write = time.monotonic()
        self._write_cost = self._last_write - t0
        return table


def read_meta(path: Path) -> dict:
    """study.json's object; {} when it is missing or not one (a resume then refuses the folder as another study's)."""
    try:
        meta = parse_json(read_text(path, "a study's study.json"), path, "a study's study.json")
    except FileError:
        return {}
    return meta if isinstance(meta, dict) else {}


def _sample_id(row, where: str) -> int:
    """A result row's sample id; a row without one is a StudyError naming where it is (not what it holds)."""
    sid = row.get("sample_id") if isinstance(row, dict) else None
    if not isinstance(sid, int) or isinstance(sid, bool) or sid < 0:
        raise StudyError(f"{where}: must be a result row with a sample_id (an integer >= 0), got "
                         f"{'a row without one' if isinstance(row, dict) else 'no row'}; the folder was not written "
                         f"by this program, or was damaged")
    return sid


def finished_rows(out_dir: str | Path) -> dict[int, dict]:
    """{sample id: row} of every finished sample in a study folder: the parquet's rows and the journal's."""
    out, rows = Path(out_dir), {}
    if (out / PARQUET).exists():
        for i, r in enumerate(read_table(out).to_pylist(), 1):
            rows[_sample_id(r, f"{out / PARQUET}, row {i}")] = r
    journal = out / JOURNAL
    if journal.exists():
        for i, line in enumerate(journal.read_bytes().split(b"\n"), 1):
            if not line.strip():
                continue
            try:
                batch = parse_json(decode(line, journal, "a journal line"), journal, "a journal line")
            except FileError:      # a line cut off by a kill: its samples run again
                continue
            for r in batch if isinstance(batch, list) else [batch]:
                r = {RENAMED.get(k, k): v for k, v in r.items()} if isinstance(r, dict) else r
                rows[_sample_id(r, f"{journal}, line {i}")] = r
    return rows


def read_table(out_dir: str | Path) -> pa.Table:
    """results.parquet of a study folder, its columns under their current names (RENAMED)."""
    t = pq.read_table(Path(out_dir) / PARQUET)
    return t.rename_columns([RENAMED.get(c, c) for c in t.column_names])

"""Run a study on Dask distributed: a LocalCluster of processes started and closed here, or an existing
cluster (`scheduler=ADDRESS`), or a Client the caller owns.

The samples go out in batches (one task each) of about TASK_S seconds, sized from the first samples' wall
times, with at most IN_FLIGHT_PER_SLOT tasks per worker thread in flight, so a killed driver loses only
those. Each worker loads the Numba cache once (a tiny solve) before the first batch. A sample that raises
becomes a row with status "error"; a value outside its field's range, a row with status "invalid".
"""
from __future__ import annotations

import logging
import os
import socket
import sys
import time
import uuid
from collections import Counter, deque
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from ..model.problem import Problem, ProblemError, build_problem
from ..certify import solve
from .spec import Sample, StudyError, StudySpec, load_spec
from .store import TASK_FAILED, ResultStore

TASK_S = 10.0               # s of solving a task aims at: long enough that Dask's per-task cost is noise
IN_FLIGHT_PER_SLOT = 2      # tasks queued per worker thread: it never waits for the driver, and a kill loses little
SAMPLE_THREADS = 1          # Numba threads per solve: the study's parallelism is across samples, one per core
CONNECT_TIMEOUT_S = 30.0    # connecting to --scheduler
WORKER_WAIT_S = 120.0       # for the first worker to join an existing cluster
MESSAGE_MAX = 400           # characters of a row's message
#: Test hook: comma-separated sample ids whose solve raises (the worker reads it; tests/test_study.py sets it).
RAISE_ENV = "ASCENT_STUDY_TEST_RAISE"
#: A tiny grid for the warm-up solve: it loads the kernels of the base problem's mode, not its answer.
WARM_GRID = {"dynamic.layers": 4, "dynamic.gamma_bins": 8, "dynamic.n_controls": 3, "grid.m": 20, "grid.n": 4,
             "grid.K": 5}


# ---------------------------------------------------------------------------------------------
# On the worker

def _short(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= MESSAGE_MAX else text[:MESSAGE_MAX - 3] + "..."


def _set_threads() -> None:
    try:
        import numba
        numba.set_num_threads(min(SAMPLE_THREADS, numba.config.NUMBA_NUM_THREADS))
    except (ImportError, ValueError):
        pass


def solution_row(sol) -> dict:
    """The result columns of a Solution (solver.study.store.RESULT_COLUMNS)."""
    s, r, v = sol.summary, sol.resim or {}, sol.verdict or {}
    env = v.get("envelope") or {}
    return dict(status=sol.status, message=_short(sol.message),
                propellant_left_kg=s.get("propellant_left_kg"), final_mass_kg=s.get("final_mass_kg"),
                flight_time_s=s.get("flight_time_s"), dV_rel=s.get("dV_rel"), dgamma_deg=s.get("dgamma_deg"),
                max_q_pa=s.get("max_q_pa"), max_q_alpha=s.get("max_q_alpha"),
                max_pitch_rate_deg_s=s.get("max_pitch_rate_deg_s"), refined=bool(s.get("refined", False)),
                source=s.get("source"), certificate=(s.get("certificate") or {}).get("status"),
                collocation_margin_kg=(s.get("certificate") or {}).get("collocation_margin_kg"),
                envelope_inside=env.get("inside"), speed_gap_m_s=env.get("speed_gap_m_s"),
                gamma_gap_deg=env.get("gamma_gap_deg"), binding=v.get("binding"), resim_status=r.get("status"),
                resim_final_dh_m=r.get("final_dh_m"), resim_final_dV_m_s=r.get("final_dV_m_s"),
                solve_time_s=s.get("solve_time_s"))


def _id_row(s: Sample) -> dict:
    return dict(sample_id=s.id, trade_index=s.trade_index, mc_index=s.mc_index, **s.values)


def _stamp(row: dict, run_id: str, t0: tuple[float, float] | None = None) -> dict:
    """Add how and when the row was computed; t0: (perf_counter, process_time) at the sample's start."""
    now = time.time()
    row.update(run_id=run_id, worker=f"{socket.gethostname()}:{os.getpid()}",
               finished_at=time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now)) + f".{int(now % 1 * 1e3):03d}Z")
    if t0 is not None:
        row["wall_time_s"] = time.perf_counter() - t0[0]
        row["cpu_time_s"] = time.process_time() - t0[1]
    return row


def run_sample(base: Problem, sample: Sample, verdict: bool, run_id: str) -> dict:
    """One sample's row; never raises for a bad value or a failing solve."""
    t0 = (time.perf_counter(), time.process_time())
    row = _id_row(sample)
    try:
        prob = build_problem(sample.values, base=base)
    except ProblemError as e:
        row.update(status="invalid", message=_short(str(e)))
        return _stamp(row, run_id, t0)
    try:
        if str(sample.id) in os.environ.get(RAISE_ENV, "").split(","):
            raise RuntimeError(f"injected failure of sample {sample.id} ({RAISE_ENV})")
        row.update(solution_row(solve(prob, verdict=verdict, certify=verdict)))
    except Exception as e:   # any failure of one solve is that sample's result, never the study's end
        row.update(status="error", message=_short(f"{type(e).__name__}: {e}"))
    return _stamp(row, run_id, t0)


def run_batch(base: Problem, samples: list[Sample], verdict: bool, run_id: str) -> list[dict]:
    """A task: the rows of a batch of samples, solved one after the other."""
    _set_threads()
    return [run_sample(base, s, verdict, run_id) for s in samples]


def _ignore_sigint() -> None:
    """In a local worker process: leave Ctrl-C to the driver, which closes the cluster (no worker tracebacks)."""
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def warm(base: Problem) -> float:
    """A tiny solve of the base problem's mode: loads (or compiles) the Numba cache. Returns its seconds."""
    t0 = time.perf_counter()
    _set_threads()
    try:
        solve(build_problem(WARM_GRID, base=base), verdict=False, certify=False)
    except Exception:   # the study's own samples report any real problem
        pass
    return time.perf_counter() - t0


# ---------------------------------------------------------------------------------------------
# On the driver

class Batcher:
    """Hands out the pending samples in id order, in batches of about TASK_S seconds (or a fixed size)."""

    def __init__(self, samples: list[Sample], slots: int, fixed: int | None = None):
        self.queue = deque(samples)
        self.slots = max(1, slots)
        self.fixed = fixed
        self.times: list[float] = []

    def observe(self, rows: list[dict]) -> None:
        self.times += [r["wall_time_s"] for r in rows if r.get("wall_time_s") is not None]

    def size(self) -> int:
        if self.fixed:
            return self.fixed
        if not self.times:      # the first wave: one sample a task, to time them
            return 1
        per = sum(self.times) / len(self.times)
        # and no more than a fair share of what is left, so the last tasks end together
        share = max(1, len(self.queue) // (self.slots * IN_FLIGHT_PER_SLOT))
        return max(1, min(int(round(TASK_S / max(per, 1e-3))), share))

    def next(self) -> list[Sample]:
        n = min(self.size(), len(self.queue))
        return [self.queue.popleft() for _ in range(n)]

    def __bool__(self) -> bool:
        return bool(self.queue)


@dataclass
class StudyResult:
    out_dir: Path
    table: object                       #: pyarrow.Table, sorted by sample_id
    counts: dict                        #: {status: rows}
    computed: int                       #: samples solved by this call (the rest were in the folder already)
    wall_time_s: float
    workers: int                        #: worker threads used (0 when nothing was left to solve)
    startup_s: float = 0.0              #: starting or joining the cluster and warming its workers
    solve_s: float = 0.0                #: from the first task submitted to the last result
    paths: dict = field(default_factory=dict)


@contextmanager
def _client(client, scheduler: str | None, workers: int | None) -> Iterator:
    """The caller's client, a client of `scheduler`, or a LocalCluster of processes on loopback."""
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            c = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as e:
            raise StudyError(f"--scheduler {scheduler}: cannot connect ({type(e).__name__}: {e})") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    c = Client(cluster)
    try:
        c.run(_ignore_sigint)
        yield c
    finally:
        # the workers' last heartbeats race the shutdown; their errors then are noise
        quiet = [logging.getLogger(n) for n in ("distributed", "tornado")]
        levels = [lg.level for lg in quiet]
        for lg in quiet:
            lg.setLevel(logging.CRITICAL)
        try:
            c.close()
            cluster.close()
        finally:
            for lg, lv in zip(quiet, levels):
                lg.setLevel(lv)


def _dashboard(client) -> str:
    import importlib.util
    if importlib.util.find_spec("bokeh") is None:   # distributed serves its dashboard with bokeh only
        return "none (python -m pip install bokeh for one)"
    return client.dashboard_link or "none"


def _slots(client) -> int:
    """Worker threads in the cluster now."""
    return sum(client.nthreads().values())


def run_study(spec: StudySpec | str | Path, out_dir: str | Path, client=None, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, progress: bool = True,
              batch_size: int | None = None) -> StudyResult:
    """Run every sample of `spec` (a StudySpec or a spec file) not yet in `out_dir` and write the table
    (results.parquet, results.csv) and the report (report.md and PNGs) there.

    client: a distributed.Client to use (left open); else scheduler: the address of an existing Dask
    scheduler; else a LocalCluster of `workers` processes (default: one per core), one thread each, on
    127.0.0.1, closed at the end. resume: continue the study already in out_dir. batch_size: samples per
    task (default: the spec's, else sized to about TASK_S seconds).
    """
    from tqdm import tqdm

    from .report import write_report
    t_start = time.perf_counter()
    if not isinstance(spec, StudySpec):
        spec = load_spec(spec, batch_size=batch_size)
    fixed = batch_size or spec.batch_size
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise StudyError(f"--workers: must be an integer >= 1, got {workers!r}")
    if workers is not None and (scheduler or client is not None):
        raise StudyError("--workers: sizes the local cluster; with --scheduler the cluster's own workers run the study")
    if scheduler and client is not None:
        raise StudyError("--scheduler: give a scheduler address or a client, not both")
    store = ResultStore(out_dir, spec, resume=resume)
    run_id = uuid.uuid4().hex[:12]
    samples = spec.build_samples()
    todo = [s for s in samples if s.id not in store.done]
    bar = tqdm(total=len(samples), initial=len(samples) - len(todo), unit="sample", desc=spec.name,
               disable=not progress, file=sys.stderr, dynamic_ncols=True, smoothing=0.05)
    counts = Counter(r["status"] for r in store.rows.values())

    def record(rows: list[dict]) -> None:
        store.add(rows)
        counts.update(r["status"] for r in rows)
        bar.set_postfix({k: counts[k] for k in sorted(counts)}, refresh=False)
        bar.update(len(rows))

    def log(text: str) -> None:
        if progress:
            bar.write(f"study: {text}", file=sys.stderr)

    invalid = [s for s in todo if s.invalid]
    if invalid:
        record([_stamp(dict(_id_row(s), status="invalid", message=_short(s.invalid)), run_id) for s in invalid])
    pending = [s for s in todo if not s.invalid]
    phase = dict(slots=0, startup_s=0.0, solve_s=0.0)
    try:
        if pending:
            with _client(client, scheduler, workers) as c:
                log(f"cluster ready in {time.perf_counter() - t_start:.1f} s; dashboard: {_dashboard(c)}")
                phase = _run_pending(c, spec, pending, fixed, run_id, record, log, t_start)
    finally:
        bar.close()
        table = store.write(final=not pending or len(store.rows) == len(samples))
    wall = time.perf_counter() - t_start
    timing = (f"{phase['startup_s']:.1f} s to start and warm the workers, {phase['solve_s']:.1f} s solving "
              f"({len(pending) / phase['solve_s']:.2f} samples/s)" if pending and phase["solve_s"] > 0 else "")
    paths = write_report(out_dir, spec, table, wall_time_s=wall, workers=phase["slots"], timing=timing)
    return StudyResult(out_dir=Path(out_dir), table=table, counts=dict(Counter(table.column("status").to_pylist())),
                       computed=len(todo), wall_time_s=time.perf_counter() - t_start, workers=phase["slots"],
                       startup_s=phase["startup_s"], solve_s=phase["solve_s"], paths=paths)


def _run_pending(c, spec: StudySpec, pending: list[Sample], fixed: int | None, run_id: str, record, log,
                 t_start: float) -> dict:
    """Submit the pending samples in batches and record each batch's rows as it finishes. Returns the worker
    threads (slots), the seconds from t_start to the first task (startup_s) and from there to the last result."""
    from distributed import as_completed
    try:
        c.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError:
        raise StudyError(f"no Dask worker joined the scheduler within {WORKER_WAIT_S:.0f} s") from None
    slots = max(1, _slots(c))
    t0 = time.perf_counter()
    warmed = c.run(warm, spec.base)
    log(f"{len(warmed)} worker(s), {slots} thread(s); warm-up {time.perf_counter() - t0:.1f} s "
        f"(slowest worker's solve {max(warmed.values()):.1f} s)")
    base = c.scatter(spec.base, broadcast=True, hash=False)
    batcher = Batcher(pending, slots, fixed)
    t_solve = time.perf_counter()
    ac = as_completed()
    batches = {}

    def submit() -> None:
        while batcher and ac.count() < slots * IN_FLIGHT_PER_SLOT:
            batch = batcher.next()
            f = c.submit(run_batch, base, batch, spec.verdict, run_id, pure=False,
                         key=f"study-{run_id}-{batch[0].id}-{batch[-1].id}")
            batches[f.key] = batch
            ac.add(f)

    submit()
    try:
        for fut in ac:
            batch = batches.pop(fut.key)
            if fut.status == "finished":
                rows = fut.result()
            else:   # the task itself failed (its worker died, the connection dropped): a resume runs it again
                exc = fut.exception() if fut.status == "error" else None
                why = f"{type(exc).__name__}: {exc}" if exc is not None else fut.status
                text = _short(f"{TASK_FAILED}: {why}")
                rows = [_stamp(dict(_id_row(s), status="error", message=text), run_id) for s in batch]
            fut.release()
            record(rows)
            batcher.observe(rows)
            submit()
    except BaseException:
        for f in list(ac.futures):
            f.cancel()
        raise
    return dict(slots=slots, startup_s=t_solve - t_start, solve_s=time.perf_counter() - t_solve)

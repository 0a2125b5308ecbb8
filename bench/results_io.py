"""Shared by the benchmarks: timing a call, the machine description every results file starts with, and
writing it."""
import json
import os
import platform
import time
from pathlib import Path


def timed(fn, repeats: int):
    """(wall times in s, the last result) of `repeats` calls of fn()."""
    times, out = [], None
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return times, out


def write_results(path: Path, load_before, **fields) -> Path:
    """Write fields as JSON, after the time, Python, machine, CPU count and load average before/after."""
    from solver.network.solution import atomic_write
    head = dict(when=time.strftime("%Y-%m-%dT%H:%M:%S%z"), python=platform.python_version(),
                machine=platform.machine(), cpus=os.cpu_count(), loadavg_before=load_before,
                loadavg_after=os.getloadavg())
    atomic_write(Path(path), json.dumps({**head, **fields}, indent=1))
    return Path(path)

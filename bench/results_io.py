"""Shared by the benchmarks: the machine description every results file starts with, and writing it."""
import json
import os
import platform
import time
from pathlib import Path


def write_results(path: Path, load_before, **fields) -> Path:
    """Write fields as JSON, after the time, Python, machine, CPU count and load average before/after."""
    head = dict(when=time.strftime("%Y-%m-%dT%H:%M:%S%z"), python=platform.python_version(),
                machine=platform.machine(), cpus=os.cpu_count(), loadavg_before=load_before,
                loadavg_after=os.getloadavg())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**head, **fields}, indent=1))
    return path

"""Explorer latency: a GUI slider change -> the new trajectory's result showing in a real browser.

Starts the explorer in-process on a free loopback port, opens it in headless Chromium (Playwright), then
repeatedly moves the W_t slider from Python (the same callback path as a drag in the browser; a lone
change after a quiet spell is not debounced) and times: the result pushed with no browser connected;
the websocket frame carrying that request's result (its status line, pushed in the same server.atomic()
flush as the new trajectory) arriving in the browser; and the browser's DOM showing it (which adds the
page's own render time: software WebGL here).

    python bench/explorer_latency.py                      # the explorer's default start problem
    python bench/explorer_latency.py --mode paper         # paper mode on its interactive grid
    python bench/explorer_latency.py --screenshot docs/explorer.png
    python bench/explorer_latency.py --out bench/results/explorer_latency_dynamic.json
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from explorer.app import SOLVER_THREADS, ExplorerApp, start_problem  # noqa: E402
from explorer.cli import build_parser  # noqa: E402
from solver import mode_of  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking"]
TARGET_S = 0.5


def pin_cores() -> str:
    """Run the explorer on core 0 and the browser on the other cores; return the browser executable.

    Headless Chromium draws WebGL in software and redraws continuously, taking most of a core; on a 2-core
    machine it would otherwise slow the solver it is timing. A user's browser draws on a GPU.
    """
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2 or shutil.which("taskset") is None:
        return CHROMIUM
    os.sched_setaffinity(0, {cores[0]})     # before any thread starts: they inherit it
    wrapper = Path(tempfile.mkdtemp(prefix="chromium-pinned-")) / "chromium"
    wrapper.write_text(f"#!/bin/sh\nexec taskset -c {','.join(map(str, cores[1:]))} {CHROMIUM} \"$@\"\n")
    wrapper.chmod(0o755)
    return str(wrapper)


def pin_children(pid: int) -> None:
    """Move the Playwright driver (a Node process this one spawned) to the browser's cores.

    It relays every websocket frame and DOM poll between the browser and this script: it belongs to the
    measuring instrument, not to the explorer, so it must not take the solver's core.
    """
    cores = sorted(os.sched_getaffinity(0))
    others = sorted(set(range(os.cpu_count() or 1)) - set(cores))
    if not others:
        return
    for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
        for tid in os.listdir(f"/proc/{child}/task"):
            try:
                os.sched_setaffinity(int(tid), others)
            except OSError:
                pass


def frame_has(payload, key: bytes) -> bool:
    """Whether a viser websocket frame's msgpack (zstd, after a 16-byte size header) contains key."""
    import zstandard
    if not isinstance(payload, (bytes, bytearray)) or len(payload) < 16:
        return False
    size, csize = int.from_bytes(payload[:8], "little"), int.from_bytes(payload[8:16], "little")
    try:
        inner = zstandard.ZstdDecompressor().decompress(bytes(payload[16:16 + csize]), max_output_size=size)
    except zstandard.ZstdError:
        return False
    return key in inner


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--mode", choices=("paper", "dynamic"), default=None, help="default: the explorer's own")
    ap.add_argument("--screenshot", type=Path, default=None, help="also save a screenshot of the page here")
    ap.add_argument("--size", default="960x600", help="browser viewport, WxH")
    ap.add_argument("--no-pin", action="store_true",
                    help="do not pin the browser and the explorer to separate cores (see pin_cores)")
    ap.add_argument("--out", type=Path, default=None, help="also write the figures as JSON here")
    a = ap.parse_args()
    load = os.getloadavg()
    chromium = CHROMIUM if a.no_pin else pin_cores()
    from playwright.sync_api import sync_playwright

    argv = ["explore", "--port", "0", "--out", str(ROOT / "out" / "bench")]
    if a.mode:
        argv += ["--mode", a.mode]
    app = ExplorerApp(start_problem(build_parser().parse_args(argv)), port=0, out=ROOT / "out" / "bench").start()
    w, h = (int(x) for x in a.size.split("x"))
    try:
        assert app.wait_idle(300), "the first solve did not finish"
        prob = app.last_solution.problem
        print(f"problem: {mode_of(prob).describe(prob)}; first solve {app.last_solution.summary['total_time_s']:.2f} s "
              "(includes JIT loading)")
        alone = server_only(app, a.trials)
        with sync_playwright() as p:
            pin_children(os.getpid())
            browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": w, "height": h})
            frames: list = []
            page.on("websocket", lambda ws: ws.on("framereceived",
                                                  lambda data: frames.append((time.perf_counter(), data))))
            page.goto(app.url)
            page.wait_for_selector("tr:has-text('flight time')", timeout=120_000)
            time.sleep(2.0)
            lat, wire, server, solve_t = [], [], [], []
            for i in range(a.trials + 1):
                n0 = len(frames)
                rid, t0 = move_slider(app, (0.30, 0.70)[i % 2])
                wait_shown(page, rid, polling=10)
                dt = time.perf_counter() - t0
                app.wait_idle(60)
                if i == 0:
                    continue                               # warm-up: the first change after page load
                lat.append(dt)
                key = f"(solve #{rid},".encode()
                wire.append(next((t - t0 for t, d in frames[n0:] if frame_has(d, key)), math.nan))
                server.append(pushed_after(app, rid, t0))
                solve_t.append(app.last_solution.summary["total_time_s"])
            if a.screenshot is not None:
                rid, _ = move_slider(app, prob.weights.W_t)   # back to the start problem for the picture
                wait_shown(page, rid, polling=50)
                time.sleep(3.0)
                page.evaluate("() => document.querySelectorAll('.mantine-Notification-root button')"
                              ".forEach(b => b.click())")
                time.sleep(1.0)
                a.screenshot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(a.screenshot))
                print(f"screenshot: {a.screenshot}")
            browser.close()
    finally:
        app.stop()
    med = statistics.median(wire)
    print(f"{len(lat)} slider changes, {mode_of(prob).describe(prob)}, viewport {a.size}, solver threads "
          f"{SOLVER_THREADS}, {'one shared set of cores' if a.no_pin else 'browser pinned to its own core(s)'}:")
    print(f"  no browser connected: pushed      median {statistics.median(alone):.3f} s, max {max(alone):.3f} s")
    print(f"  server pushed the result after   median {statistics.median(server):.3f} s "
          f"(solve median {statistics.median(solve_t):.3f} s; a lone change skips the "
          f"{app.worker.debounce_s:.2f} s debounce)")
    print(f"  new trajectory arrived in browser median {med:.3f} s, max {max(wire):.3f} s  "
          f"(target <= {TARGET_S} s: {'met' if med <= TARGET_S else 'NOT met'})")
    print(f"  shown in the page's DOM           median {statistics.median(lat):.3f} s, max {max(lat):.3f} s")
    if a.out is not None:
        from results_io import write_results
        write_results(a.out, load, problem=mode_of(prob).describe(prob), viewport=a.size, solver_threads=SOLVER_THREADS,
                      pinned=not a.no_pin, target_s=TARGET_S, no_browser_s=alone, server_pushed_s=server,
                      solve_s=solve_t, arrived_s=wire, dom_s=lat, arrived_median_s=med,
                      met=bool(med <= TARGET_S))
        print(f"results: {a.out}")
    return 0


def server_only(app, trials: int) -> list[float]:
    """Slider change -> result pushed, with no browser connected (the solver has the machine)."""
    out = []
    for i in range(trials):
        rid, t0 = move_slider(app, (0.35, 0.65)[i % 2])
        app.wait_idle(60)
        out.append(pushed_after(app, rid, t0))
    return out


def move_slider(app, value: float) -> tuple[int, float]:
    """Set the W_t slider (its on_update callback runs, as for a drag); (request id, the time it was set)."""
    t0 = time.perf_counter()
    app.controls.fields["weights.W_t"].handle.value = value
    return app.last_request_id, t0


def wait_shown(page, rid: int, polling: int) -> None:
    """Wait until the page's status line names request rid."""
    page.wait_for_function("id => document.body.innerText.includes(`(solve #${id},`)", arg=rid, polling=polling,
                           timeout=120_000)


def pushed_after(app, rid: int, t0: float) -> float:
    """Seconds from t0 to the app pushing request rid's result (nan if another request's was pushed last)."""
    done_id, done_t = app.done_at
    return done_t - t0 if done_id == rid else math.nan


if __name__ == "__main__":
    sys.exit(main())

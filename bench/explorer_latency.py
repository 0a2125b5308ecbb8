"""Explorer latency: a GUI slider change -> the new trajectory's result showing in a real browser.

Starts the explorer in-process on a free loopback port, opens it in headless Chromium (Playwright), then
repeatedly moves the W_t slider from Python (the same callback path as a drag in the browser; a lone
change after a quiet spell is not debounced) and times: the result pushed with no browser connected;
the websocket frame carrying that request's result (its status line, pushed in the same server.atomic()
flush as the new trajectory) arriving in the browser; and the browser's DOM showing it (which adds the
page's own render time: software WebGL here).

    python bench/explorer_latency.py                      # the explorer's default start problem
    python bench/explorer_latency.py --mode paper         # paper mode on its interactive grid
    python bench/explorer_latency.py --vehicle assets/vehicles/rotating_example.toml --slider final.inclination \
        --values 50 90 --out bench/results/explorer_latency_rotating.json   # the 3-D preset, moving the inclination
    python bench/explorer_latency.py --screenshot docs/explorer.png
    python bench/explorer_latency.py --out bench/results/explorer_latency_dynamic.json
    python bench/explorer_latency.py --slider alpha_program.alpha_max --values 3 7   # A1 (deg): also times
                                                          # the eq 9 program flight that follows the result

Each run rewrites its section of docs/BENCHMARKS.md (explorer_latency_paper, _dynamic or _rotating, by the start
problem; --no-docs leaves it).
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

from results_io import add_docs_flag, fmt, md_table, write_benchmarks_section  # noqa: E402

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


def _finite(xs) -> list[float]:
    return [x for x in (xs or []) if x is not None and math.isfinite(x)]


def _median(xs) -> float | None:
    xs = _finite(xs)
    return statistics.median(xs) if xs else None


def label_of(data: dict) -> str:
    """paper, dynamic or rotating: which start problem the results are of."""
    if data.get("label"):
        return data["label"]
    problem = data.get("problem", "")
    return "rotating" if "rotating" in problem else (problem.split() or ["dynamic"])[0]


def section(data: dict) -> tuple[str, str, str]:
    """(name, title, markdown) of one start problem's section of docs/BENCHMARKS.md, from its results (the JSON
    --out writes, or the same fields in memory)."""
    label = label_of(data)
    target, arrived = data.get("target_s", TARGET_S), _median(data.get("arrived_s"))
    wire = _finite(data.get("arrived_s"))
    row = [data.get("problem", "?"), data.get("slider", "weights.W_t"),
           fmt(arrived / target if arrived is not None and target else None, ".2f"), fmt(arrived, ".2f"),
           fmt(max(wire) if wire else None, ".2f"), fmt(_median(data.get("no_browser_s")), ".2f"),
           fmt(_median(data.get("server_pushed_s")), ".2f"), fmt(_median(data.get("solve_s")), ".2f"),
           fmt(_median(data.get("final_answer_s")), ".2f"),
           fmt(_median(data.get("dom_s")), ".2f"), fmt(_median(data.get("program_shown_s")), ".2f", "not re-flown")]
    n = len(data.get("arrived_s") or [])
    note = (f"{n} changes of the slider, medians. \"arrived\" is the websocket frame with the new trajectory reaching "
            f"headless Chromium, against the {target:g} s target; \"no browser\" is the result pushed with no page "
            "connected; \"sweep\" the network's sweep, which the first push waits for; \"final answer\" the whole "
            "solve the background work ends with (the polish, the re-simulation and, where the mode has one, the "
            "certification); "
            "\"DOM\" the page showing it, which adds software WebGL rendering. Solver threads: "
            f"{data.get('solver_threads', '?')}; browser {'pinned to its own core(s)' if data.get('pinned') else 'sharing the cores'}; "
            f"viewport {data.get('viewport', '?')}.")
    table = md_table(["start problem", "slider", "arrived / target", "arrived, median (s)", "arrived, max (s)",
                      "no browser (s)", "server pushed (s)", "sweep (s)", "final answer (s)", "DOM (s)",
                      "eq 9 program shown (s)"], [row])
    return (f"explorer_latency_{label}", f"Explorer latency, {label} start problem (`python bench/explorer_latency.py`)",
            table + "\n\n" + note)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--mode", choices=("paper", "dynamic"), default=None, help="default: the explorer's own")
    ap.add_argument("--vehicle", type=Path, default=None, help="a vehicle file (default: the explorer's default problem)")
    ap.add_argument("--screenshot", type=Path, default=None, help="also save a screenshot of the page here")
    ap.add_argument("--size", default="960x600", help="browser viewport, WxH")
    ap.add_argument("--no-pin", action="store_true",
                    help="do not pin the browser and the explorer to separate cores (see pin_cores)")
    ap.add_argument("--out", type=Path, default=None, help="also write the figures as JSON here")
    ap.add_argument("--slider", default="weights.W_t", help="the schema key of the slider moved (default W_t)")
    ap.add_argument("--values", type=float, nargs=2, default=None, metavar=("A", "B"),
                    help="the two values it alternates between, in the field's unit (default 0.30 0.70; the "
                         "no-browser run uses points 1/8 of the way in from each)")
    add_docs_flag(ap)
    a = ap.parse_args()
    global SLIDER
    SLIDER = a.slider
    va, vb = a.values if a.values is not None else (0.30, 0.70)
    vs = (va + (vb - va) / 8, vb - (vb - va) / 8)
    load = os.getloadavg()
    chromium = CHROMIUM if a.no_pin else pin_cores()
    from playwright.sync_api import sync_playwright

    from explorer.app import SOLVER_THREADS, ExplorerApp, start_problem
    from explorer.cli import build_parser
    from solver import mode_of

    argv = ["explore", "--port", "0", "--out", str(ROOT / "out" / "bench")]
    if a.mode:
        argv += ["--mode", a.mode]
    if a.vehicle:
        argv += ["--vehicle", str(a.vehicle)]
    app = ExplorerApp(start_problem(build_parser().parse_args(argv)), port=0, out=ROOT / "out" / "bench").start()
    w, h = (int(x) for x in a.size.split("x"))
    try:
        assert app.wait_idle(300), "the first solve did not finish"
        prob = app.last_solution.problem
        print(f"problem: {mode_of(prob).describe(prob)}; first solve {app.last_solution.summary['total_time_s']:.2f} s "
              "(includes JIT loading)")
        alone, alone_prog = server_only(app, a.trials, vs)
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
            lat, wire, server, solve_t, final_t, prog_t = [], [], [], [], [], []
            for i in range(a.trials + 1):
                n0 = len(frames)
                p0 = app.program_at
                rid, t0 = move_slider(app, (va, vb)[i % 2])
                wait_shown(page, rid, polling=10)
                dt = time.perf_counter() - t0
                app.wait_idle(60)
                if i == 0:
                    continue                               # warm-up: the first change after page load
                lat.append(dt)
                key = f"(solve #{rid},".encode()
                wire.append(next((t - t0 for t, d in frames[n0:] if frame_has(d, key)), math.nan))
                server.append(pushed_after(app, rid, t0))
                # The sweep the first push waited for, and the whole answer the background work ends with (the
                # polish, the re-simulation and, where on, the certification).
                solve_t.append(app.last_solution.summary["solve_time_s"])
                final_t.append(app.last_solution.summary["total_time_s"])
                prog_t.append(app.program_at - t0 if app.program_at != p0 else math.nan)
            if a.screenshot is not None:
                rid, _ = move_slider(app, app.controls.fields[SLIDER].spec.from_si(start_value(prob)))  # the start problem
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
          f"(sweep median {statistics.median(solve_t):.3f} s; a lone change skips the "
          f"{app.worker.debounce_s:.2f} s debounce)")
    print(f"  new trajectory arrived in browser median {med:.3f} s, max {max(wire):.3f} s  "
          f"(target <= {TARGET_S} s: {'met' if med <= TARGET_S else 'NOT met'})")
    print(f"  shown in the page's DOM           median {statistics.median(lat):.3f} s, max {max(lat):.3f} s")
    flown = [x for x in prog_t if math.isfinite(x)]
    if flown:
        print(f"  eq 9 program shown after          median {statistics.median(flown):.3f} s, max {max(flown):.3f} s "
              f"({len(flown)} of {len(prog_t)} changes re-flew it; no browser: median "
              f"{statistics.median([x for x in alone_prog if math.isfinite(x)] or [math.nan]):.3f} s)")
    else:
        print(f"  eq 9 program: not re-flown ({SLIDER} does not change its inputs)")
    fields = dict(problem=mode_of(prob).describe(prob),
                  label="rotating" if prob.model.dynamics == "rotating" else prob.options.mode, viewport=a.size,
                  solver_threads=SOLVER_THREADS, pinned=not a.no_pin, target_s=TARGET_S, slider=SLIDER, values=[va, vb],
                  no_browser_s=alone, server_pushed_s=server, solve_s=solve_t, final_answer_s=final_t, arrived_s=wire, dom_s=lat,
                  program_shown_s=prog_t, program_no_browser_s=alone_prog, arrived_median_s=med,
                  met=bool(med <= TARGET_S))
    if a.out is not None:
        from results_io import write_results
        write_results(a.out, load, **fields)
        print(f"results: {a.out}")
    if not a.no_docs:
        path = write_benchmarks_section(*section(fields), load_before=load)
        print(f"rewrote its section of {path}")
    return 0


SLIDER = "weights.W_t"    #: the schema key of the slider moved (--slider)


def start_value(prob):
    """The start problem's SI value of the slider's field."""
    from solver.model import schema
    spec = next(s for s in schema.all_specs() if s.key == SLIDER)
    return getattr(getattr(prob, spec.section), spec.attr)


def server_only(app, trials: int, values) -> tuple[list[float], list[float]]:
    """Slider change -> result pushed, and -> eq 9 program shown (nan: not re-flown), with no browser connected
    (the solver has the machine)."""
    out, prog = [], []
    for i in range(trials):
        p0 = app.program_at
        rid, t0 = move_slider(app, values[i % 2])
        app.wait_idle(60)
        out.append(pushed_after(app, rid, t0))
        prog.append(app.program_at - t0 if app.program_at != p0 else math.nan)
    return out, prog


def move_slider(app, value: float) -> tuple[int, float]:
    """Set the slider (its on_update callback runs, as for a drag); (request id, the time it was set)."""
    t0 = time.perf_counter()
    app.controls.fields[SLIDER].handle.value = value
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

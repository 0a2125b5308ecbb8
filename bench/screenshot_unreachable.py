"""Screenshots of the explorer for docs/: a target the network cannot reach, and the default problem.

Starts the explorer in-process on a free loopback port for each case, waits for its solve and the eq 9
program flight, opens it in headless Chromium (Playwright) and saves the page:

    python bench/screenshot_unreachable.py              # docs/explorer_unreachable.png and docs/explorer.png
    python bench/screenshot_unreachable.py --only unreachable
    python bench/screenshot_unreachable.py --case "--constraints.q_alpha_max 3000" --unreachable-png /tmp/u.png

The unreachable case is the default vehicle with (q alpha)_max = 3000 Pa rad (the default is 5000): no
top-layer label gets near the target's flight-path angle. The picture shows the reachable-envelope plot
(V against gamma at the top layer, the target marked) and the verdict in the Summary folder.
"""
from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from explorer.app import ExplorerApp, start_problem  # noqa: E402
from explorer.cli import build_parser  # noqa: E402
from solver import mode_of  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking"]
UNREACHABLE_CASE = "--constraints.q_alpha_max 3000"
SETTLE_S = 4.0          # s, for software WebGL to draw the textured Earth, the labels and the lines


def shoot(browser, flags: list[str], png: Path, size: tuple[int, int], ready: str = "tr:has-text('eq 9 program: V error')",
          settle_s: float = SETTLE_S, report=None) -> dict:
    """Serve the explorer on `flags`, screenshot it into png once `ready` (a selector) and the verdict show;
    return report(app, sol) (default: what the page showed)."""
    out = Path(tempfile.mkdtemp(prefix="explorer-shot-"))
    argv = ["explore", "--port", "0", "--out", str(out), *flags]
    app = ExplorerApp(start_problem(build_parser().parse_args(argv)), port=0, out=out).start()
    try:
        assert app.wait_idle(900), "the solve did not finish"
        sol = app.last_solution
        page = browser.new_page(viewport={"width": size[0], "height": size[1]})
        page.goto(app.url)
        page.wait_for_selector(ready, timeout=120_000)
        page.wait_for_function("() => document.body.innerText.includes('verdict')", timeout=60_000)
        time.sleep(settle_s)
        page.evaluate("() => document.querySelectorAll('.mantine-Notification-root button').forEach(b => b.click())")
        time.sleep(1.0)
        png.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(png))
        page.close()
        if report is not None:
            return report(app, sol)
        return dict(problem=mode_of(sol.problem).describe(sol.problem), status=sol.status, message=sol.message,
                    verdict=app.panels.verdict.content, program=(app.program or {}).get("message"))
    finally:
        app.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=("unreachable", "default"), default=None)
    ap.add_argument("--case", default=UNREACHABLE_CASE,
                    help=f"explorer flags of the unreachable case ({UNREACHABLE_CASE!r})")
    ap.add_argument("--unreachable-png", type=Path, default=ROOT / "docs" / "explorer_unreachable.png")
    ap.add_argument("--default-png", type=Path, default=ROOT / "docs" / "explorer.png")
    ap.add_argument("--size", default="1600x1000", help="browser viewport, WxH")
    a = ap.parse_args()
    size = tuple(int(x) for x in a.size.split("x"))
    shots = []
    if a.only in (None, "unreachable"):
        shots.append(("unreachable", shlex.split(a.case), a.unreachable_png))
    if a.only in (None, "default"):
        shots.append(("default", [], a.default_png))
    from playwright.sync_api import sync_playwright
    rc = 0
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            for name, flags, png in shots:
                info = shoot(browser, flags, png, size)
                print(f"{name}: {png}\n  {info['problem']}; status {info['status']}\n  {info['message']}\n"
                      f"  eq 9 program: {info['program']}\n  {info['verdict']}".replace("**", ""))
                if name == "unreachable" and info["status"] != "unreachable":
                    print(f"  note: the status reads {info['status']!r}, not 'unreachable'", file=sys.stderr)
                    rc = 1
        finally:
            browser.close()
    return rc


if __name__ == "__main__":
    sys.exit(main())

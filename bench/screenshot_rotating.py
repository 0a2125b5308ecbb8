"""Screenshot of the explorer on a rotating-Earth problem, for docs/: the globe, the ground track, the inertial
ascent, the label field and the target orbit ring.

Starts the explorer in-process on a free loopback port (the default vehicle, model.dynamics = "rotating",
final.inclination 50 deg, the interactive dynamic network), waits for its solve, opens it in headless Chromium
(Playwright) and saves the page:

    python bench/screenshot_rotating.py                       # docs/explorer_rotating.png
    python bench/screenshot_rotating.py --inclination 98 --png /tmp/sso.png
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from screenshot_unreachable import CHROMIUM, CHROMIUM_ARGS, shoot as serve_and_shoot  # noqa: E402
from solver import mode_of  # noqa: E402

SETTLE_S = 5.0          # s, for software WebGL to draw the textured Earth, the labels and the lines


def shoot(browser, inclination: float, png: Path, size: tuple[int, int]) -> dict:
    """Serve the explorer on a rotating problem at `inclination` (deg), screenshot it into png."""
    def report(app, sol):
        s = sol.summary
        return dict(problem=mode_of(sol.problem).describe(sol.problem), status=sol.status, message=sol.message,
                    azimuth=s.get("launch_azimuth_deg"), inclination=s.get("final_inclination_deg"),
                    raan=s.get("final_raan_deg"), margin=s.get("propellant_left_kg"),
                    time=s.get("total_time_s"), track_points=len(app.scene.ground_track.points) + 1)
    flags = ["--model.dynamics", "rotating", "--final.inclination", str(inclination)]
    return serve_and_shoot(browser, flags, png, size, ready="tr:has-text('launch azimuth')", settle_s=SETTLE_S,
                           report=report)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--inclination", type=float, default=50.0, help="final.inclination, deg (default 50)")
    ap.add_argument("--png", type=Path, default=ROOT / "docs" / "explorer_rotating.png")
    ap.add_argument("--size", default="1600x1000", help="browser viewport, WxH")
    a = ap.parse_args()
    size = tuple(int(x) for x in a.size.split("x"))
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            info = shoot(browser, a.inclination, a.png, size)
        finally:
            browser.close()
    print(f"{a.png}\n  {info['problem']}; status {info['status']} ({info['time']:.1f} s)\n  {info['message']}\n"
          f"  launch azimuth {info['azimuth']:.2f} deg, inclination {info['inclination']:.3f} deg, "
          f"node {info['raan']:.2f} deg, margin {info['margin']:.1f} kg; ground track {info['track_points']} points")
    return 0 if info["status"] in ("optimal", "tolerance_not_met", "unreachable") else 1


if __name__ == "__main__":
    sys.exit(main())

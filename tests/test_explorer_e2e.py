"""The explorer in real headless Chromium: the 3D canvas draws, a dragged weight slider re-solves, a dragged
alpha-program slider re-flies the eq 9 program (default mode)."""
from __future__ import annotations

import io
import math
import re
import time
import urllib.request
from pathlib import Path

import pytest
from browser_drag import drag_slider

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip("Debian chromium is not installed at /usr/bin/chromium", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api")
Image = pytest.importorskip("PIL.Image")

from explorer.app import ExplorerApp, start_problem  # noqa: E402
from explorer.cli import build_parser  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "artifacts"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking"]


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("explorer_out")
    args = build_parser().parse_args(["explore", "--port", "0", "--mode", "paper", "--out", str(out)])
    a = ExplorerApp(start_problem(args), port=0, out=out).start()
    assert a.wait_idle(120)
    yield a
    a.stop()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


def open_page(browser, app):
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(app.url)
    page.wait_for_selector("tr:has-text('flight time')", timeout=60_000)
    return page


@pytest.fixture
def page(browser, app):
    pg = open_page(browser, app)
    yield pg
    pg.close()


def shown_flight_time(page) -> str:
    """The summary table's flight time cell, e.g. '265.77 s'."""
    text = page.locator("tr", has_text="flight time").first.inner_text()
    m = re.search(r"flight time\s+(\S+ s)", text)
    assert m, text
    return m.group(1)


def close_notifications(page) -> None:
    """Close notifications (e.g. viser's 'software WebGL' one) so the screenshot shows the scene."""
    page.evaluate("() => document.querySelectorAll('.mantine-Notification-root button').forEach(b => b.click())")


def test_page_loads_and_canvas_is_not_blank(page, app):
    time.sleep(3.0)   # let software WebGL draw the textured Earth and the label field
    close_notifications(page)
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "explorer_e2e.png"))
    canvas = page.locator("canvas").first
    img = Image.open(io.BytesIO(canvas.screenshot(timeout=120_000))).convert("RGB").resize((400, 250))
    colours = img.getcolors(maxcolors=400 * 250)
    assert colours is not None and len(colours) > 200, "the 3D canvas is (nearly) one colour"
    top = max(colours)[0] / (400 * 250)
    assert top < 0.9, f"{top:.0%} of the canvas is one colour"


def test_dragging_a_weight_slider_resolves_and_updates_the_summary(page, app):
    before = shown_flight_time(page)
    req0 = app.last_request_id
    w_t0 = app.last_solution.problem.weights.W_t
    uid = page.locator("label", has_text="W_t, time weight").first.get_attribute("for")
    root = page.locator(f'[id="{uid}"]')
    root.evaluate("e => e.scrollIntoView({block: 'center'})")   # instant; Playwright's own waits for calm frames
    thumb = root.locator("[role=slider]").bounding_box()
    track = root.bounding_box()
    target = 0.95 if w_t0 < 0.5 else 0.05
    page.mouse.move(thumb["x"] + thumb["width"] / 2, thumb["y"] + thumb["height"] / 2)
    page.mouse.down()
    page.mouse.move(track["x"] + target * track["width"], thumb["y"] + thumb["height"] / 2, steps=4)
    page.mouse.up()
    slider = root.locator("[role=slider]")
    t_end = time.monotonic() + 30
    while True:   # until the drag's last value has reached the server and nothing newer follows
        final = float(slider.get_attribute("aria-valuenow"))
        while app.last_request_id == req0 or abs(app.controls.fields["weights.W_t"].handle.value - final) > 1e-9:
            assert time.monotonic() < t_end, "the slider drag did not reach the server"
            time.sleep(0.05)
        rid = app.last_request_id
        time.sleep(0.5)
        if app.last_request_id == rid and float(slider.get_attribute("aria-valuenow")) == final:
            break
    assert app.wait_idle(60)
    sol = app.last_solution
    assert sol.problem is app.last_requested and abs(sol.problem.weights.W_t - w_t0) > 0.1
    want = f"{sol.summary['flight_time_s']:.2f} s"
    page.wait_for_function("want => [...document.querySelectorAll('tr')].some("
                           "r => r.innerText.includes('flight time') && r.innerText.includes(want))", arg=want,
                           polling=100, timeout=30_000)
    assert shown_flight_time(page) == want != before


def test_two_tabs_and_a_tab_closed_mid_solve(browser, app):
    stay, leave = open_page(browser, app), open_page(browser, app)   # one server, several tabs
    keys = ("grid.m", "grid.n", "grid.K")
    grid = {k: app.controls.fields[k].value for k in keys}
    app.controls.set_values({"grid.m": 2000, "grid.n": 100, "grid.K": 200})
    req = app.request_solve()
    t_end = time.monotonic() + 30
    while app.active_request is not req:
        assert time.monotonic() < t_end
        time.sleep(0.02)
    leave.close()                                 # a tab goes away while layers stream in
    app.controls.set_values(grid)
    app.request_solve()                           # ...and a newer request cancels that solve
    assert app.wait_idle(120)
    with urllib.request.urlopen(app.url, timeout=5) as r:
        assert r.status == 200
    want = f"{app.last_solution.summary['flight_time_s']:.2f} s"
    stay.wait_for_function("want => [...document.querySelectorAll('tr')].some("
                           "r => r.innerText.includes('flight time') && r.innerText.includes(want))", arg=want,
                           polling=100, timeout=30_000)
    fresh = open_page(browser, app)               # a new tab gets the current state
    assert shown_flight_time(fresh) == shown_flight_time(stay) == want
    fresh.close()
    stay.close()


# ------------------------------------------------------------------ the default (dynamic) mode: the eq 9 program
@pytest.fixture(scope="module")
def dyn_app(tmp_path_factory):
    out = tmp_path_factory.mktemp("explorer_dyn_out")
    args = build_parser().parse_args(["explore", "--port", "0", "--out", str(out)])   # the default mode
    a = ExplorerApp(start_problem(args), port=0, out=out).start()
    assert a.wait_idle(300)
    yield a
    a.stop()


def summary_cell(page, row: str) -> str:
    """The value cell of the summary row named `row`."""
    return page.locator("tr", has_text=row).first.locator("td").nth(1).inner_text()


def test_dragging_an_alpha_program_slider_reflies_the_eq9_program(browser, dyn_app):
    app = dyn_app
    assert app.last_solution.problem.options.mode == "dynamic" and app.program is not None
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    try:
        page.goto(app.url)
        page.wait_for_selector("tr:has-text('eq 9 program: gamma error')", timeout=60_000)
        before = summary_cell(page, "eq 9 program: gamma error")
        assert before == f"{app.program['figures']['dgamma_deg']:.2f} deg"
        prog0, a1_0 = app.program, app.controls.fields["alpha_program.alpha_max"].handle.value
        page.get_by_text("Alpha program (eq 9)", exact=True).first.click()   # the folder opens collapsed
        drag_slider(page, "A1, stage-1 amplitude", 0.6)
        t_end = time.monotonic() + 60
        while abs(app.controls.fields["alpha_program.alpha_max"].handle.value - a1_0) < 1.0:
            assert time.monotonic() < t_end, "the slider drag did not reach the server"
            time.sleep(0.05)
        time.sleep(0.5)                                # the drag's last value, then its solve and program flight
        assert app.wait_idle(120)
        prog = app.program
        assert prog is not prog0 and app.last_solution.problem.alpha_program.alpha_max == pytest.approx(
            math.radians(app.controls.fields["alpha_program.alpha_max"].handle.value))
        assert f"{prog['figures']['dgamma_deg']:.2f} deg" != before
        # The page shows the program flight the app holds now (a trailing drag event may have flown one more:
        # compare against the app's current flight, both cells from the same reading).
        t_end = time.monotonic() + 30
        while True:
            prog = app.program
            want = (f"{prog['figures']['dgamma_deg']:.2f} deg",
                    f"{prog['figures']['dV_m_s']:.1f} m/s ({100 * prog['figures']['dV_rel']:.2f} %)")
            got = (summary_cell(page, "eq 9 program: gamma error"), summary_cell(page, "eq 9 program: V error"))
            if got == want:
                break
            assert time.monotonic() < t_end, f"summary shows {got}, the app's program flight {want}"
            time.sleep(0.1)
    finally:
        page.close()


def test_the_record_button_writes_a_recording_rerun_verifies(page, app):
    """Clicking "Record to Rerun" in the page writes the solution on screen to an .rrd that `rerun rrd verify`
    accepts, and the page says where it went."""
    import os
    import shutil
    import subprocess
    import sys
    before = set(app.out.glob("*.rrd"))
    page.get_by_role("button", name="Record to Rerun").click()
    page.wait_for_function("() => document.body.innerText.includes('Recording written')", polling=100,
                           timeout=60_000)
    (new,) = set(app.out.glob("*.rrd")) - before
    assert new.name in page.inner_text("body")
    cli = shutil.which("rerun")
    cmd = [cli] if cli else [sys.executable, "-m", "rerun"]
    res = subprocess.run([*cmd, "rrd", "verify", str(new)], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "RERUN_ANALYTICS": "0"})
    assert res.returncode == 0, res.stdout + res.stderr

"""The explorer is safe to expose: the GUI reads no file but the packaged tables and the --data-dir folders'
CSVs (a data file is a dropdown; a tampered client's path is refused without quoting the file), every request
is held to the work budget before it starts, viser's public share tunnel cannot be asked for, and binding
beyond loopback warns."""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest
import viser
from viser_client import RawClient, wait_for

from explorer.app import ExplorerApp, exposure_warning, is_loopback, start_problem
from explorer.cli import build_parser
from explorer.controls import PACKAGED_TABLE
from solver import Budget, ProblemError, build_problem, default_problem, estimate_arcs
from solver.model.resources import DEFAULT_AXIAL

SMALL = ["--mode", "paper", "--grid.m", "200", "--grid.n", "30", "--grid.K", "30"]
DATA_KEYS = ("data.aero_axial", "data.aero_normal_slope", "data.atmosphere")
PASSWD = Path("/etc/passwd")
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking"]
FRAGMENT = 6


def passwd_lines() -> list[str]:
    """The lines of a file no one may read through the GUI (this machine's /etc/passwd, or a stand-in)."""
    text = PASSWD.read_text() if PASSWD.is_file() else "root:x:0:0:root:/root:/bin/bash\n"
    return [ln for ln in text.split("\n") if len(ln) >= FRAGMENT]


def quotes_none(text: str, lines: list[str]) -> bool:
    """No line, nor any 6-character piece of one, in text (the path itself aside)."""
    rest = text.replace(str(PASSWD), "<path>")
    return not any(ln[i:i + FRAGMENT] in rest for ln in lines for i in range(len(ln) - FRAGMENT + 1))


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("tables")
    shutil.copy(DEFAULT_AXIAL, d / "ca_owner.csv")
    (d / "notes.txt").write_text("not offered: only *.csv files are\n")
    return d


@pytest.fixture(scope="module")
def app(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("out")
    args = build_parser().parse_args(["explore", "--port", "0", "--out", str(out), *SMALL])
    a = ExplorerApp(start_problem(args), port=0, out=out, data_dirs=[data_dir]).start()
    assert a.wait_idle(120)
    yield a
    a.stop()


# ------------------------------------------------------------------ data files

def test_data_fields_are_dropdowns_of_the_packaged_and_data_dir_tables(app, data_dir):
    for key in DATA_KEYS:
        h = app.controls.fields[key].handle
        assert isinstance(h, viser.GuiDropdownHandle), key   # no free text
        assert tuple(h.options) == (PACKAGED_TABLE, f"{data_dir.name}/ca_owner.csv"), h.options
    h = app.controls.fields["data.aero_axial"].handle
    h.value = f"{data_dir.name}/ca_owner.csv"
    assert app.wait_idle(60)
    assert app.last_solution.problem.data.aero_axial == str((data_dir / "ca_owner.csv").resolve())
    h.value = PACKAGED_TABLE
    assert app.wait_idle(60) and app.last_solution.problem.data.aero_axial == ""


def test_a_path_from_a_tampered_client_is_refused_quoting_nothing(app):
    lines = passwd_lines()
    req, status0 = app.last_request_id, app.panels.status.content
    client = RawClient(app)
    try:
        for key in DATA_KEYS:
            h = app.controls.fields[key].handle
            for updates in ({"value": str(PASSWD)},):
                client.set(h, **updates)
                assert wait_for(lambda: h.value == str(PASSWD) and "invalid input" in app.panels.status.content)
                status = app.panels.status.content
                assert f"{key}: must be a packaged table or a CSV in --data-dir folders (packaged, " in status
                assert f"got '{PASSWD}'" in status and quotes_none(status, lines), status
                assert app.last_request_id == req                  # nothing was solved
                h.value = PACKAGED_TABLE                           # the server puts it back
                assert app.wait_idle(60)
                req = app.last_request_id
        client.set(app.controls.vehicle, value=str(PASSWD))       # the vehicle dropdown too
        time.sleep(0.5)
        assert app.last_request_id == req
        with pytest.raises(ProblemError, match="^vehicle file: must be one of"):
            app.controls.base_problem()
        app.controls.vehicle.value = next(iter(app.controls.vehicles))
    finally:
        client.close()
    assert app.wait_idle(60) and status0


def test_a_huge_number_from_a_client_is_refused_and_the_other_tabs_stay(app):
    """viser casts a client's value to the handle's type and sends it on to the other tabs: an integer field's
    box holds a float, so 1e300 stays a number msgpack can send (as a 301-digit int it broke every tab's link)."""
    sender, other = RawClient(app), RawClient(app)
    try:
        n = len(app.server.get_clients())
        h = app.controls.fields["grid.m"].handle
        app.answer = None
        sender.set(h, value=1e300)
        assert wait_for(lambda: app.answer is not None)
        assert app.answer[0] == "invalid" and app.answer[1].startswith("grid.m: must be an integer in [2, 100000]")
        time.sleep(0.5)
        assert len(app.server.get_clients()) == n and other._reader.is_alive()   # no tab was dropped
    finally:
        sender.close()
        other.close()
    app.controls.fields["grid.m"].handle.value = 200
    assert app.wait_idle(60)


def test_the_api_refuses_a_path_outside_the_data_folders(data_dir):
    base = default_problem()
    for bad in (str(PASSWD), str(data_dir / ".." / "x.csv"), str(data_dir / "sub" / "t.csv")):
        with pytest.raises(ProblemError, match=r"^data.atmosphere: must be a packaged table or a CSV in --data-dir "
                                               r"folders \(packaged, "):
            build_problem({"data.atmosphere": bad}, base=base, data_dirs=(data_dir,))
    link = data_dir / "link.csv"   # a link in an allowed folder to a file outside it
    link.symlink_to(PASSWD)
    try:
        with pytest.raises(ProblemError, match="^data.atmosphere: must be"):
            build_problem({"data.atmosphere": str(link)}, base=base, data_dirs=(data_dir,))
    finally:
        link.unlink()
    p = build_problem({"data.aero_axial": str(data_dir / "ca_owner.csv")}, base=base, data_dirs=(data_dir,))
    assert p.data.aero_axial.endswith("ca_owner.csv")


def test_a_start_up_file_outside_the_data_dirs_is_offered(tmp_path, data_dir):
    """The owner named it: its folder is allowed too."""
    own = tmp_path / "own"
    own.mkdir()
    shutil.copy(DEFAULT_AXIAL, own / "mine.csv")
    args = build_parser().parse_args(["explore", "--port", "0", "--out", str(tmp_path / "o"), *SMALL,
                                      "--data.aero_axial", str(own / "mine.csv")])
    a = ExplorerApp(start_problem(args), port=0, out=tmp_path / "o", data_dirs=[data_dir]).start()
    try:
        assert a.wait_idle(120)
        h = a.controls.fields["data.aero_axial"].handle
        assert h.value == "own/mine.csv" and "own/mine.csv" in h.options
        assert a.last_solution.problem.data.aero_axial == str((own / "mine.csv").resolve())
    finally:
        a.stop()


# ------------------------------------------------------------------ the work budget

def test_the_4000_cubed_paper_grid_is_refused_with_its_estimate(app):
    shown, points = app.shown_solution, app.scene.traj_line.points.copy()
    req = app.last_request_id
    app.controls.set_values({"grid.m": 4000, "grid.n": 4000})   # no change event: one request follows
    app.controls.fields["grid.K"].handle.value = 4000           # as a browser's edit: its callbacks run
    status = app.panels.status.content
    assert ("**refused**: about 3.2e10 arcs (budget 1e9, --max-arcs); lower grid.m, grid.n or grid.K. Nothing was "
            "solved; the last result stays.") == status, status
    assert app.last_request_id == req and app.worker.wait_idle(0.1)   # the sweep never started
    assert app.shown_solution is shown and (app.scene.traj_line.points == points).all()
    app.controls.set_values({"grid.m": 200, "grid.n": 30, "grid.K": 30})
    app.request_solve()
    assert app.wait_idle(60) and app.refused is None and app.last_request_id > req


def test_the_budget_is_the_server_owners(tmp_path):
    """A lower --max-arcs refuses the start-up problem itself; nothing is solved until a request fits."""
    args = build_parser().parse_args(["explore", "--port", "0", "--out", str(tmp_path), *SMALL, "--max-arcs", "1e5"])
    a = ExplorerApp(start_problem(args), port=0, out=tmp_path, budget=Budget(max_arcs=args.max_arcs)).start()
    try:
        assert a.wait_idle(30) and a.last_solution is None
        assert a.refused == f"about {estimate_arcs(a.start_problem) / 1e5:.1f}e5 arcs (budget 1e5, --max-arcs); " \
                            f"lower grid.m, grid.n or grid.K"
        a.controls.set_values({"grid.m": 40, "grid.n": 10, "grid.K": 10})
        assert a.request_solve() is not None and a.wait_idle(60) and a.last_solution is not None
    finally:
        a.stop()


# ------------------------------------------------------------------ viser's share tunnel, the bind address

def test_a_client_cannot_open_the_public_share_tunnel(app):
    client = RawClient(app)
    try:
        client.send("ShareUrlRequest")
        time.sleep(1.0)
        assert app.server._share_tunnel is None
    finally:
        client.close()


def test_binding_beyond_loopback_warns():
    for host in ("127.0.0.1", "127.0.0.2", "::1", "localhost"):
        assert is_loopback(host) and exposure_warning(host, 8080, Budget()) is None
    for host in ("0.0.0.0", "::", "192.168.1.5", "explorer.example.org"):
        w = exposure_warning(host, 8080, Budget())
        assert w is not None and w.startswith(f"bound to {host}: anyone who can reach port 8080 can drive the solver")
        assert "--max-arcs 1e9" in w and "reverse proxy" in w


# ------------------------------------------------------------------ in a real browser

@pytest.mark.browser
@pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed at /usr/bin/chromium")
def test_browser_data_file_is_a_dropdown_and_a_sent_path_is_refused(app):
    sync_api = pytest.importorskip("playwright.sync_api")
    lines = passwd_lines()
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(app.url)
            page.wait_for_selector("tr:has-text('flight time')", timeout=60_000)
            page.get_by_text("Data files and dispersion factors", exact=True).first.click()
            label = page.locator("label", has_text="C_A(Mach) table").first
            label.wait_for(timeout=10_000)
            box = page.locator(f'[id="{label.get_attribute("for")}"]')
            box.scroll_into_view_if_needed()
            assert box.get_attribute("role") == "combobox"
            box.click()                                        # opens its list: the entries are the allowed files
            options = page.locator(f'[id="{box.get_attribute("aria-controls")}"] [role=option]')
            options.first.wait_for(timeout=10_000)
            assert options.all_inner_texts() == list(app.controls.fields["data.aero_axial"].handle.options)
            page.keyboard.type(str(PASSWD))                    # typing filters the list; it cannot enter a path
            page.keyboard.press("Enter")
            page.keyboard.press("Escape")
            time.sleep(0.5)
            assert app.controls.fields["data.aero_axial"].handle.value == PACKAGED_TABLE
            # what a tampered page could send instead: the path, through the same websocket protocol
            client = RawClient(app)
            try:
                client.set(app.controls.fields["data.aero_axial"].handle, value=str(PASSWD))
                page.wait_for_function("() => document.body.innerText.includes('must be a packaged table')",
                                       timeout=30_000)
            finally:
                client.close()
            shown = page.get_by_text("must be a packaged table").all_inner_texts()   # the status line, the notice
            assert len(shown) >= 2 and all("data.aero_axial: must be a packaged table or a CSV in --data-dir folders"
                                           in t for t in shown), shown
            assert all(quotes_none(t, lines) for t in shown), f"the page shows a piece of /etc/passwd: {shown}"
        finally:
            browser.close()
    app.controls.fields["data.aero_axial"].handle.value = PACKAGED_TABLE
    assert app.wait_idle(60)

"""The explorer on a rotating-Earth problem (model.dynamics = "rotating"): the 3D geometry (labels, ECI flight,
ground track, target ring) against the solver's own frames, the GUI controls (dynamics, inclination slider,
launch azimuth), the Rerun recording, and in headless Chromium a dragged inclination slider that re-solves and
moves the ground track."""
from __future__ import annotations

import io
import math
import time
from pathlib import Path

import numpy as np
import pytest
from browser_drag import drag_slider

from explorer.app import ExplorerApp, start_problem
from explorer.cli import build_parser
from explorer.scene import (GROUND_LIFT_M, POINT_BUDGET, LabelField, RotatingFrame, flight_raan, orbit_normal,
                            ring, scale_altitude)
from solver import default_problem
from solver.model import rotating

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking"]
ARTIFACTS = Path(__file__).resolve().parent.parent / "artifacts"
START_INCLINATION = 50.0   # deg; the site (default vehicle) is at 35 deg N: 35-145 deg are reachable


def rotating_problem(inclination_deg: float = START_INCLINATION):
    return default_problem(model={"dynamics": "rotating"}, mission={"inclination": math.radians(inclination_deg)})


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    out = tmp_path_factory.mktemp("explorer_rot_out")
    args = build_parser().parse_args(["explore", "--port", "0", "--out", str(out), "--model.dynamics", "rotating",
                                      "--final.inclination", str(START_INCLINATION)])
    a = ExplorerApp(start_problem(args), port=0, out=out).start()
    assert a.wait_idle(600), "the first rotating solve did not finish"
    yield a
    a.stop()


def field(a: ExplorerApp, key: str):
    return a.controls.fields[key].handle


def wait_solved(a: ExplorerApp, timeout: float = 300.0):
    assert a.wait_idle(timeout)
    return a.last_solution


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ------------------------------------------------------------------ geometry, no server
def test_label_positions_match_the_solvers_decode():
    """RotatingFrame.labels_xyz places a label row where kernels_rotating.decode puts its ECI position."""
    from solver.network.layout import S_BETA, S_R, S_T, S_XTRACK
    from solver.network.modes.rotating import RotatingModel
    prob = rotating_problem()
    model = RotatingModel(prob)
    frame = RotatingFrame.from_problem(prob)
    assert frame.azimuth == pytest.approx(model.azimuth0)
    rng = np.random.default_rng(3)
    site = rotating.radial(prob.mission.latitude, prob.mission.longitude)
    for _ in range(5):
        r = (prob.mission.R0 + rng.uniform(0, 300e3)) * unit(site + rng.normal(0, 0.05, 3))
        y = np.concatenate([r, rng.normal(0, 3e3, 3), [5e3]])
        t = prob.mission.t0 + rng.uniform(0, 400)
        row = model.encode_state(t, y)
        xyz = frame.labels_xyz([row[S_R]], [row[S_BETA]], [row[S_XTRACK]], [row[S_T]])[0]
        assert np.allclose(xyz, model.decode_state(row)[:3], rtol=0, atol=5.0)   # m (float32 at Earth scale)


def test_frame_ring_and_node():
    prob = rotating_problem(70.0)
    frame = RotatingFrame.from_problem(prob)
    assert RotatingFrame.from_problem(default_problem()) is None
    az, az_i = rotating.launch_azimuths(prob.mission)
    assert (frame.azimuth, frame.azimuth_inertial) == (az, az_i)
    # Before a flight, the ring's plane holds the site and leaves it at the inertial azimuth: inclination 70.
    n = frame.predicted_normal
    assert math.degrees(math.acos(n[2])) == pytest.approx(70.0, abs=1e-9)
    assert abs(n @ frame.plane.site) < 1e-12
    for inc, raan in ((0.9, 0.3), (1.7, 4.0)):
        pts = ring(orbit_normal(inc, raan), 7e6)
        assert np.allclose(np.linalg.norm(pts, axis=1), 7e6)
        assert np.abs(pts @ orbit_normal(inc, raan)).max() < 1e-6
        assert pts[0] == pytest.approx(7e6 * np.array([math.cos(raan), math.sin(raan), 0.0]))   # ascending node
        assert pts[5, 2] > 0
        # flight_raan reads a node back from an orbit's r x v
        r, v = pts[40], 7.7e3 * unit(pts[41] - pts[39])
        tr = dict(x=[r[0]], y=[r[1]], z=[r[2]], vx=[v[0]], vy=[v[1]], vz=[v[2]])
        assert flight_raan(tr) == pytest.approx(raan, abs=1e-9)
    assert flight_raan({}, {"final_raan_deg": 17.5}) == pytest.approx(math.radians(17.5))
    assert flight_raan({}) is None
    pts = scale_altitude([[7e6, 0, 0]], 6e6, 3.0)
    assert pts[0, 0] == pytest.approx(9e6)


# ------------------------------------------------------------------ the server, in process
@pytest.mark.browser
def test_browser_inclination_slider_resolves_and_moves_the_ground_track(app):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed at /usr/bin/chromium")
    sync_api = pytest.importorskip("playwright.sync_api")
    Image = pytest.importorskip("PIL.Image")
    sol0 = app.last_solution
    assert sol0.problem.model.dynamics == "rotating"
    track0 = app.scene.ground_track.points.copy()
    inc0 = field(app, "final.inclination").value
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(app.url)
            page.wait_for_selector("tr:has-text('launch azimuth')", timeout=120_000)
            before = page.locator("tr", has_text="launch azimuth").first.locator("td").nth(1).inner_text()
            assert before.startswith(f"{sol0.summary['launch_azimuth_deg']:.2f} deg")
            time.sleep(2.0)   # software WebGL: the textured globe, the labels, the lines
            page.evaluate("() => document.querySelectorAll('.mantine-Notification-root button').forEach(b => b.click())")
            canvas = page.locator("canvas").first
            img = Image.open(io.BytesIO(canvas.screenshot(timeout=120_000))).convert("RGB").resize((400, 250))
            colours = img.getcolors(maxcolors=400 * 250)
            assert colours is not None and len(colours) > 200, "the 3D canvas is (nearly) one colour"
            drag_slider(page, "orbit inclination (deg)", 0.42)   # ~75 deg
            t_end = time.monotonic() + 60
            while abs(field(app, "final.inclination").value - inc0) < 5.0:
                assert time.monotonic() < t_end, "the slider drag did not reach the server"
                time.sleep(0.05)
            time.sleep(0.5)   # the drag's last value, then its solve
            sol = wait_solved(app)
            inc = field(app, "final.inclination").value
            assert sol.problem.mission.inclination == pytest.approx(math.radians(inc))
            assert sol.summary["target_inclination_deg"] == pytest.approx(inc)
            want = f"{sol.summary['launch_azimuth_deg']:.2f} deg"
            page.wait_for_function(
                "want => [...document.querySelectorAll('tr')].some(r => r.innerText.includes('launch azimuth')"
                " && r.innerText.includes(want))", arg=want, polling=100, timeout=30_000)
            assert not before.startswith(want)
            page.wait_for_function("t => document.body.innerText.includes(t)", arg=f"i = {inc:.1f} deg", timeout=30_000)
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "explorer_rotating_e2e.png"))
            page.close()
        finally:
            browser.close()
    # The scene's ground track moved with the new launch azimuth (a more northerly one: it ends further north).
    track1 = app.scene.ground_track.points
    assert track1.shape != track0.shape or not np.allclose(track1, track0)
    tr0, tr1 = sol0.trajectory, app.last_solution.trajectory
    assert tr1["lat"][-1] > tr0["lat"][-1] + math.radians(1.0)


def test_scene_draws_the_rotating_flight(app):
    sol, sc = wait_solved(app), app.scene
    assert sol.status in ("optimal", "tolerance_not_met", "unreachable")
    tr, mi, k = sol.trajectory, sol.problem.mission, sc.k
    # The flight in ECI, altitude exaggerated by k.
    xyz = np.stack([tr["x"], tr["y"], tr["z"]], -1)
    want = xyz * ((mi.R0 + k * (np.linalg.norm(xyz, axis=1) - mi.R0)) / np.linalg.norm(xyz, axis=1))[:, None]
    pts = sc.traj_line.points.astype(float)
    assert pts.shape == (len(xyz) - 1, 2, 3)
    assert np.allclose(pts[:, 0], want[:-1], rtol=1e-6) and np.allclose(pts[-1, 1], want[-1], rtol=1e-6)
    # The ground track: the flight's lat/lon on the globe, from the launch site.
    assert sc.ground_track.visible
    g = sc.ground_track.points.astype(float)
    lat, lon = rotating.lat_lon(g[:, 0])
    assert np.allclose(lat, tr["lat"][:-1], atol=1e-6) and np.allclose(lon, tr["lon"][:-1], atol=1e-6)
    assert np.linalg.norm(g[0, 0]) == pytest.approx(mi.R0 + GROUND_LIFT_M, rel=1e-6)
    assert lat[0] == pytest.approx(mi.latitude, abs=1e-6)
    # The target ring: radius R0 + k h_f, the target inclination, through the flight's final node.
    o = sc.orbit.points.astype(float)[:, 0]
    assert np.allclose(np.linalg.norm(o, axis=1), mi.R0 + k * sol.problem.target_altitude, rtol=1e-6)
    n = np.cross(o[0], o[90])
    n /= np.linalg.norm(n)
    assert math.degrees(math.acos(n[2])) == pytest.approx(sol.summary["target_inclination_deg"], abs=1e-3)
    assert math.degrees(math.atan2(n[0], -n[1])) % 360 == pytest.approx(sol.summary["final_raan_deg"], abs=1e-3)
    if sol.status == "optimal":   # trimmed to the inclination: the flight ends in the ring's plane
        assert abs(unit(xyz[-1]) @ n) < math.radians(0.1), (sol.summary["inclination_error_deg"], sol.message)
    assert "target orbit" in sc.orbit_label.text and sc.orbit_label.visible
    # The label field: every reached label (below the budget), from the streamed rows (exact ECI positions).
    f = sc.field
    assert f.rotating and not f.approximate
    if sol.summary["labels_reached"] <= POINT_BUDGET:
        assert len(sc.labels.points) == sol.summary["labels_reached"]
    r = np.linalg.norm(sc.labels.points.astype(float), axis=1)
    assert r.min() >= mi.R0 - 1e3 and r.max() <= mi.R0 + k * sol.problem.target_altitude * 1.01
    # The camera frames it: the goal is in front of the camera.
    pos, look, up = sc.camera_pose()
    assert (want[-1] - pos) @ (look - pos) > 0


def test_label_field_from_a_solution_is_close_to_the_streamed_one(app):
    """A rotating Solution's positions hold (r, beta, xtrack, t) (RotatingModel.position_columns): from_solution
    places its labels where the streamed field did (float32 display positions)."""
    sol = wait_solved(app)
    assert sol.positions.shape[-1] == 4
    exact = app.scene.field
    rebuilt = LabelField.from_solution(sol)
    assert rebuilt.rotating and not rebuilt.approximate and rebuilt.shown == exact.shown
    a, e = rebuilt.xyz(app.scene.plane, 1.0), exact.xyz(app.scene.plane, 1.0)
    d = np.linalg.norm(a.astype(float) - e.astype(float), axis=1)
    assert d.max() < 10.0   # m


def test_summary_rows_and_orbit_note(app):
    sol = wait_solved(app)
    text = app.panels.summary.content
    s = sol.summary
    assert f"| launch azimuth | {s['launch_azimuth_deg']:.2f} deg from north" in text
    assert f"| inclination | {s['final_inclination_deg']:.3f} deg (target {s['target_inclination_deg']:.2f}" in text
    assert "| orbit node (RAAN) |" in text and "| final V inertial / relative |" in text
    note = app.controls.orbit_note.content
    az, _ = rotating.launch_azimuths(sol.problem.mission)
    assert f"launch azimuth **{math.degrees(az):.2f} deg**" in note and "inclinations 35.0-145.0 deg" in note


def test_an_unreachable_inclination_is_a_message_not_a_crash(app):
    good = wait_solved(app)
    n_req = app.last_request_id
    inc = field(app, "final.inclination")
    before = inc.value
    inc.value = 20.0        # below the site's 35 deg latitude: no dog-legs
    assert "invalid input" in app.panels.status.content and "final.inclination" in app.panels.status.content
    assert "invalid" in app.controls.orbit_note.content
    assert app.last_request_id == n_req and app.last_solution is good
    assert app.scene.ground_track.visible
    inc.value = before
    wait_solved(app)


def test_the_auto_box_and_a_user_moved_slider():
    """A user moving an optional's slider unticks its 'auto' box; a value set from code does not."""
    from explorer.controls import FieldInput
    from solver.model import schema

    class Handle:
        def __init__(self, v):
            self.value, self.cbs = v, []

        def on_update(self, cb):
            self.cbs.append(cb)

        def fire(self, client):
            for cb in self.cbs:
                cb(type("E", (), {"client": client, "target": self})())

    class Gui:
        def add_checkbox(self, label, value, hint=""):
            return Handle(value)

        def add_slider(self, label, initial_value, hint="", **kw):
            self.slider_kw = kw
            return Handle(initial_value)

        add_number = add_slider

    spec = next(s for s in schema.all_specs() if s.key == "final.inclination")
    seen = []
    g = Gui()
    fi = FieldInput(g, spec, None, (), lambda e: seen.append(fi.value), slider=True, none_value=35.0)
    assert fi.none_box.value and fi.handle.value == 35.0 and fi.value is None and g.slider_kw["max"] == 180
    fi.handle.value = 60.0
    fi.handle.fire(None)            # from code: stays auto
    assert fi.value is None
    fi.handle.fire(object())        # from a browser
    assert not fi.none_box.value and fi.value == 60.0 and seen[-1] == 60.0


def test_switching_to_planar_and_back(app):
    sol_rot = wait_solved(app)
    sc = app.scene
    field(app, "model.dynamics").value = "planar"
    sol = wait_solved(app)
    assert sol.problem.model.dynamics == "planar" and sol.status in ("optimal", "tolerance_not_met")
    assert not sc.ground_track.visible and not sc.orbit_label.visible and sc.rot is None
    # The planar view as it was: the flight in its plane, the orbit ring in that plane.
    tr = sol.trajectory
    xyz = sc.plane.xyz(sol.problem.mission.R0 + np.asarray(tr["h"]), tr["beta"], sc.k)
    assert np.allclose(sc.traj_line.points[:, 0], xyz[:-1])
    assert np.abs(sc.orbit.points.astype(float)[:, 0] @ sc.plane.normal).max() < 1.0
    assert "planar model" in app.controls.orbit_note.content
    field(app, "model.dynamics").value = "rotating"
    sol = wait_solved(app)
    assert sol.problem.model.dynamics == "rotating" and sc.ground_track.visible
    assert sol.summary["target_inclination_deg"] == pytest.approx(sol_rot.summary["target_inclination_deg"])


def test_record_has_the_ground_track_and_the_ring(app, tmp_path):
    from rerun.chunk import RrdReader

    from explorer.recording import KM, record_solution
    sol = wait_solved(app)
    path = record_solution(sol, tmp_path / "rot.rrd", max_points=500)
    chunks = RrdReader(path).stream().to_chunks()
    ents = {c.entity_path for c in chunks}
    assert {"/world/ground_track", "/world/target_orbit", "/world/trajectory", "/world/labels"} <= ents

    def strips(entity):
        for c in chunks:
            if c.entity_path == entity and c.is_static:
                rb = c.to_record_batch()
                for name in rb.schema.names:
                    if name.endswith("LineStrips3D:strips"):
                        vals = [v for v in rb.column(rb.schema.names.index(name)).to_pylist() if v]
                        if vals:
                            return np.asarray(vals[-1][0], float)
        return None
    mi, tr = sol.problem.mission, sol.trajectory
    g = strips("/world/ground_track")
    assert g is not None and len(g) == len(tr["lat"])
    assert np.allclose(np.linalg.norm(g, axis=1), (mi.R0 + GROUND_LIFT_M) / KM, rtol=1e-5)
    traj = strips("/world/trajectory")
    assert np.allclose(traj[-1], [tr["x"][-1] / KM, tr["y"][-1] / KM, tr["z"][-1] / KM], rtol=1e-5)
    o = strips("/world/target_orbit")
    n = unit(np.cross(o[0], o[180]))
    assert math.degrees(math.acos(n[2])) == pytest.approx(sol.summary["target_inclination_deg"], abs=1e-3)


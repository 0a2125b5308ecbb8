"""The explorer server in-process on a free port: scene and GUI exist, solves reach the scene, latest wins."""
from __future__ import annotations

import math
import random
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from explorer import app as app_mod
from explorer.app import ExplorerApp, run, start_problem
from explorer.cli import build_parser
from explorer.scene import POINT_BUDGET, LabelField, Plane
from explorer.worker import DEBOUNCE_S, SolveWorker
from solver import default_problem, mode_class

ROOT = Path(__file__).resolve().parent.parent
SMALL = ["--mode", "paper", "--grid.m", "200", "--grid.n", "30", "--grid.K", "30"]


def args_for(tmp_path, *extra):
    return build_parser().parse_args(["explore", "--port", "0", "--out", str(tmp_path), *extra])


@pytest.fixture
def app(tmp_path):
    a = ExplorerApp(start_problem(args_for(tmp_path, *SMALL)), port=0, out=tmp_path).start()
    assert a.wait_idle(120), "the first solve did not finish"
    yield a
    a.stop()


def responsive(a: ExplorerApp) -> bool:
    with urllib.request.urlopen(a.url, timeout=5) as r:
        return r.status == 200


def drawn(a: ExplorerApp, sol) -> bool:
    """Whether the trajectory handle shows `sol`'s trajectory."""
    tr, sc = sol.trajectory, a.scene
    xyz = sc.plane.xyz(sol.problem.mission.R0 + np.asarray(tr["h"]), tr["beta"], sc.k)
    pts = sc.traj_line.points
    return pts.shape == (len(xyz) - 1, 2, 3) and np.allclose(pts[:, 0], xyz[:-1]) and np.allclose(pts[-1, 1], xyz[-1])


def field(a: ExplorerApp, key: str):
    """The GUI handle of a schema field."""
    return a.controls.fields[key].handle


def preset(a: ExplorerApp, mode: str, kind: str):
    return next(b for b, m, k in a.controls.presets if m.name == mode and k == kind)


def press(button) -> None:
    """A programmatic click (the handlers get an event without a client)."""
    button.value = True


def test_scene_and_gui_exist_and_a_solve_draws_the_trajectory(app):
    sc, c, sol = app.scene, app.controls, app.last_solution
    assert sol is not None and sol.status in ("optimal", "tolerance_not_met")
    for h in (sc.earth, sc.labels, sc.orbit, sc.track, sc.site, sc.traj_line, sc.goal, sc.staging):
        assert h is not None
    keys = ("weights.W_t", "weights.W_V", "weights.W_gamma", "grid.m", "grid.n", "grid.K", "options.mode",
            "alpha_program.vertical_time", "constraints.q_alpha_max", "options.speed_tolerance")
    for h in (*(c.fields[k].handle for k in keys), c.vehicle, c.exaggeration,
              c.solve_btn, c.cancel_btn, c.save_btn, c.record_btn, app.panels.progress):
        assert h is not None
    n_pts = len(sol.trajectory["t"])
    assert sc.traj_line.visible and sc.traj_line.points.shape == (n_pts - 1, 2, 3)
    assert sc.labels.points.dtype == np.float32   # float16 is kilometres off at Earth scale
    assert app.panels.progress.value == pytest.approx(100.0)
    assert "flight time" in app.panels.summary.content
    # The displayed end point is the solution's final state, at the shown exaggeration.
    R0 = sol.problem.mission.R0
    r_end = np.linalg.norm(sc.traj_line.points[-1, 1].astype(float))
    assert r_end == pytest.approx(R0 + sc.k * sol.trajectory["h"][-1], rel=1e-5)


def test_slider_change_resolves_and_updates_trajectory(app):
    before = app.scene.traj_line.points.copy()
    first = app.last_solution
    field(app, "weights.W_t").value = 0.9
    field(app, "weights.W_V").value = 0.05
    assert app.wait_idle(60)
    sol = app.last_solution
    assert sol is not first and sol.problem is app.last_requested
    assert sol.problem.weights.W_t == pytest.approx(0.9 / (0.9 + 0.05 + first.problem.weights.W_gamma))
    assert f"solve #{app.last_request_id}" in app.panels.status.content
    assert drawn(app, sol)
    assert not drawn(app, first) or np.array_equal(before, app.scene.traj_line.points)


def test_bad_value_is_rejected_with_a_message(app):
    req = app.last_requested
    field(app, "grid.K").value = 500          # K > m = 200: ProblemError
    assert app.last_requested is req    # nothing was queued
    assert "invalid input" in app.panels.status.content and "grid.K" in app.panels.status.content
    field(app, "grid.K").value = 20
    assert app.wait_idle(60) and app.last_solution.problem.grid.K == 20
    assert responsive(app)


def test_fifty_random_slider_changes_latest_wins(app):
    rng = random.Random(4)
    c = app.controls
    sliders = [(field(app, k), lo, hi) for k, lo, hi in (("weights.W_t", 0.0, 1.0), ("weights.W_V", 0.05, 1.0),
               ("weights.W_gamma", 0.05, 1.0), ("alpha_program.vertical_time", 0.0, 20.0), ("grid.K", 5, 30))]
    done_before, started_before = app.worker.completed, app.worker.started
    gaps = np.array([rng.uniform(0.0, 1.0) for _ in range(50)])
    gaps *= 4.5 / gaps.sum()                  # 50 changes spread over 4.5 s, some in quick bursts
    stamps = []
    for gap in gaps:
        h, lo, hi = rng.choice(sliders)
        v = rng.uniform(lo, hi)
        h.value = int(round(v)) if h.precision == 0 else round(v, 2)   # an integer field's box: whole numbers
        stamps.append(time.monotonic())
        time.sleep(gap)
    assert responsive(app)                    # the server answered while solves were being replaced
    assert app.wait_idle(60)
    sol = app.last_solution
    assert sol.problem is app.last_requested  # the newest request's result is the one on screen
    assert sol.problem.to_dict() == c.problem().to_dict()
    assert f"solve #{app.last_request_id}" in app.panels.status.content
    if sol.status in ("optimal", "tolerance_not_met"):
        assert app.shown_solution is sol and drawn(app, sol)
    else:                                     # e.g. infeasible: said so, and the last good one stays, grey
        assert sol.status in app.panels.status.content and app.shown_solution is not sol
    # Debounce: a solve starts only on a change after a quiet spell (leading edge) or after the last change of a
    # burst (trailing edge), so at most two starts per pause of DEBOUNCE_S or longer between changes.
    pauses = int(np.sum(np.diff(stamps) >= DEBOUNCE_S)) + 1
    started = app.worker.started - started_before
    assert started <= 2 * pauses, (started, pauses)
    assert app.worker.completed - done_before <= started    # superseded requests never reached the screen


def test_cancel_keeps_last_good_trajectory_grey(app):
    good = app.shown_solution
    app.controls.set_values({"grid.m": 2000, "grid.n": 100, "grid.K": 300})      # ~55 M arcs: warns, and takes long enough to cancel
    req = app.request_solve()
    t_end = time.monotonic() + 30
    while app.active_request is not req or app._field.layers_done < 3:
        assert time.monotonic() < t_end
        time.sleep(0.01)
    assert app.panels.warning.visible and "M arcs" in app.panels.warning.content
    press(app.controls.cancel_btn)
    assert app.wait_idle(60)
    assert app.last_solution.status == "cancelled"
    assert app.shown_solution is good
    assert "cancelled" in app.panels.status.content
    assert tuple(app.scene.traj_line.colors.reshape(-1)[:3]) == (150, 150, 150)   # greyed, still drawn
    assert app.scene.traj_line.visible


def test_missing_mode_is_a_notification_not_a_crash(app, monkeypatch):
    real = app_mod.solve

    def fake(problem, on_layer=None, cancel=None, **kw):
        if problem.options.mode == "dynamic":
            raise ModuleNotFoundError("No module named 'solver.network.modes.dynamic'")
        return real(problem, on_layer=on_layer, cancel=cancel, **kw)
    monkeypatch.setattr(app_mod, "solve", fake)
    good = app.shown_solution
    field(app, "options.mode").value = "dynamic"
    assert app.wait_idle(60)
    assert "error" in app.panels.status.content and "modes.dynamic" in app.panels.status.content
    assert app.shown_solution is good and app.scene.traj_line.visible
    field(app, "options.mode").value = "paper"
    assert app.wait_idle(60) and app.last_solution.problem.options.mode == "paper"


def test_exaggeration_scales_display_only(app):
    sol = app.last_solution
    h_f = sol.problem.target_altitude
    R0 = sol.problem.mission.R0
    for k in (1.0, 20.0):
        app.controls.exaggeration.value = k
        r_orbit = np.linalg.norm(app.scene.orbit.points[0, 0].astype(float))
        assert r_orbit == pytest.approx(R0 + k * h_f, rel=1e-6)
        r_goal = np.linalg.norm(app.scene.traj_line.points[-1, 1].astype(float))
        assert r_goal == pytest.approx(R0 + k * sol.trajectory["h"][-1], rel=1e-5)
    assert app.last_solution is sol     # no re-solve


def test_save_and_record(app, tmp_path):
    press(app.controls.save_btn)
    saved = sorted(tmp_path.glob("solution-*"))
    assert {p.suffix for p in saved} >= {".json", ".npz", ".csv"}
    assert str(saved[0].parent) in app.panels.paths.content
    press(app.controls.record_btn)
    rrd = list(tmp_path.glob("solution-*.rrd"))
    assert rrd and rrd[0].stat().st_size > 0 and str(rrd[0]) in app.panels.paths.content


def test_resim_overlay_toggle(app):
    sol = app.shown_solution
    app.controls.show_resim.value = True
    has_flight = len(sol.resim.get("flight", {}).get("t", ())) >= 2
    assert app.scene.resim_line.visible == has_flight
    n_series = len(app.panels.plots["h"].series)
    has_program = app.program is not None and "trajectory" in app.program   # the eq 9 program's curve
    assert n_series == 2 + has_flight + has_program
    app.controls.show_resim.value = False
    assert not app.scene.resim_line.visible and len(app.panels.plots["h"].series) == 2 + has_program


def test_the_shown_solution_is_polished_and_re_simulated_after_the_network_path(app):
    """The explorer shows the network's path first (solve(..., polish=False)), then the finish stage polishes and
    re-simulates it: what stays on screen carries neither a pending polish nor a pending re-simulation."""
    assert app.wait_idle(120)
    sol = app.shown_solution
    assert sol.pending_polish is None and sol.summary.get("polish", {}).get("status") != "pending"
    assert not str(sol.resim.get("status", "")).startswith("pending")
    if sol.summary.get("polished"):
        assert "margin polish" in app.panels.summary.content


# ---------------------------------------------------------------------------------------------- units
def test_busy_port_gives_a_clear_message(tmp_path, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        args = build_parser().parse_args(["explore", "--port", str(port), "--out", str(tmp_path), *SMALL])
        assert run(args) == 1
        err = capsys.readouterr().err
        assert f"port {port}" in err and "in use" in err and "Traceback" not in err
        p = subprocess.run([sys.executable, "launch.py", "--port", str(port)], cwd=ROOT, capture_output=True,
                           text=True, timeout=120)
        assert p.returncode == 1 and "in use" in p.stderr and "Traceback" not in p.stderr


def test_worker_latest_wins_and_cancels():
    started, done = [], []

    def slow_solve(problem, on_layer, cancel):
        for j in range(50):
            if cancel.is_set():
                return ("cancelled", problem)
            time.sleep(0.01)
        return ("done", problem)
    w = SolveWorker(slow_solve, on_start=lambda r: started.append(r.problem),
                    on_done=lambda r, s, e: done.append(s), debounce_s=0.05)
    w.start()
    try:
        for i in range(20):
            w.submit(i)
            time.sleep(0.03)
        assert w.wait_idle(10)
        assert done == [("done", 19)]            # superseded results were dropped
        assert len(started) < 20                 # debounced requests never started
        w.submit("x", debounce=False)
        time.sleep(0.1)
        assert w.cancel()
        assert w.wait_idle(10) and done[-1] == ("cancelled", "x")
    finally:
        w.stop()


def test_worker_survives_solver_exceptions():
    out = []

    def bad(problem, on_layer, cancel):
        if problem == "bad":
            raise RuntimeError("boom")
    w = SolveWorker(bad, on_done=lambda r, s, e: out.append((r.problem, type(e).__name__ if e else None)),
                    debounce_s=0.0)
    w.start()
    try:
        w.submit("bad")
        assert w.wait_idle(5)
        w.submit("good")
        assert w.wait_idle(5)
        assert out == [("bad", "RuntimeError"), ("good", None)]
    finally:
        w.stop()


def test_plane_geometry():
    mi = default_problem().mission
    pl = Plane.from_mission(mi)
    assert np.linalg.norm(pl.site) == pytest.approx(1) and np.linalg.norm(pl.down) == pytest.approx(1)
    assert pl.site @ pl.down == pytest.approx(0, abs=1e-12)
    assert math.degrees(math.asin(pl.site[2])) == pytest.approx(math.degrees(mi.latitude))
    if mi.azimuth == pytest.approx(math.pi / 2):   # due east: downrange is horizontal, no north component
        assert pl.down[2] == pytest.approx(0, abs=1e-12)
    p = pl.xyz([mi.R0 + 1e5], [0.0], k=10.0)[0]
    assert p.dtype == np.float32
    assert np.linalg.norm(p.astype(float)) == pytest.approx(mi.R0 + 1e6, rel=1e-6)


def test_paper_grid_is_decimated_and_warned():
    prob = default_problem(options={"mode": "paper"}, grid=dict(m=4000, n=200, K=300))
    f = LabelField(prob)
    assert f.total == 800_000 and f.shown <= POINT_BUDGET and f.stride == 4
    est = mode_class("paper").estimate_arcs
    assert est(prob) > 150e6
    assert est(default_problem(options={"mode": "paper"}, grid=dict(m=600, n=60, K=60))) < 5e6


def test_dynamic_field_is_decimated_only_above_the_budget():
    class Sol:   # a stand-in with the fields LabelField reads
        problem = default_problem(options={"mode": "dynamic"})
        labels = np.full((5, 100_000), np.inf)
        positions = np.zeros((5, 100_000, 2))
    Sol.labels[:, :1000] = 1.0                     # 5,000 labels in a wide, padded field: all shown
    f = LabelField.from_solution(Sol)
    assert f.shown == 5000 and f.stride == 1
    Sol.labels[:, :] = 1.0                          # 500,000 labels: decimated to the budget
    f = LabelField.from_solution(Sol)
    assert f.total == 500_000 and POINT_BUDGET // 2 < f.shown <= POINT_BUDGET and f.stride == 3


def test_start_problem_uses_an_interactive_grid_unless_flags_say_otherwise(tmp_path):
    p = start_problem(args_for(tmp_path, "--mode", "paper"))
    assert (p.grid.m, p.grid.n, p.grid.K) == (600, 60, 60)
    p = start_problem(args_for(tmp_path, "--mode", "paper", "--grid.m", "40"))
    assert (p.grid.m, p.grid.K) == (40, 40)
    p = start_problem(args_for(tmp_path, "--mode", "paper", "--grid.m", "4000", "--grid.n", "200", "--grid.K", "300"))
    assert (p.grid.m, p.grid.n, p.grid.K) == (4000, 200, 300)


def test_dynamic_start_problem_and_gui_carry_the_rk4_steps(tmp_path):
    """The explorer's dynamic start problem uses its interactive RK4 steps, a flag wins, and the GUI's step
    sliders reach the solved Problem."""
    want = mode_class("dynamic").interactive["dynamic"]
    p = start_problem(args_for(tmp_path, "--mode", "dynamic"))
    assert (p.dynamic.dt_max, p.dynamic.dt_max_high) == (want["dt_max"], want["dt_max_high"])
    p = start_problem(args_for(tmp_path, "--mode", "dynamic", "--dynamic.dt_max", "0.25", "--dynamic.dt_max_high", "1.5"))
    assert (p.dynamic.dt_max, p.dynamic.dt_max_high) == (0.25, 1.5)
    small = ["--mode", "dynamic", "--dynamic.layers", "12", "--dynamic.gamma_bins", "16", "--dynamic.n_controls", "3"]
    a = ExplorerApp(start_problem(args_for(tmp_path, *small)), port=0, out=tmp_path).start()
    try:
        assert a.wait_idle(120)
        assert a.last_solution.problem.dynamic.dt_max == want["dt_max"]
        field(a, "dynamic.dt_max").value = 0.3
        field(a, "dynamic.dt_max_high").value = 2.5
        assert a.wait_idle(60)
        d = a.last_solution.problem.dynamic
        assert (d.dt_max, d.dt_max_high) == pytest.approx((0.3, 2.5))
        # The presets: the vehicle file's own network, then the interactive one again.
        field(a, "options.resimulate").value = False
        assert a.wait_idle(60)
        press(preset(a, "dynamic", "file"))
        assert a.wait_idle(120)
        from solver import load_problem
        from solver.model.resources import DEFAULT_VEHICLE
        assert a.last_solution.problem.dynamic == load_problem(DEFAULT_VEHICLE).dynamic
        assert a.last_solution.problem.dynamic.layers == 100
        press(preset(a, "dynamic", "interactive"))
        assert a.wait_idle(60)
        d = a.last_solution.problem.dynamic
        assert {k: getattr(d, k) for k in want} == pytest.approx(want)
    finally:
        a.stop()


# ---------------------------------------------------------------------------------------------- eq 9 program
def program_row(a: ExplorerApp, name: str) -> str:
    """The value cell of an "eq 9 program: name" summary row."""
    for line in a.panels.summary.content.splitlines():
        if line.startswith(f"| eq 9 program: {name} |"):
            return line.split("|")[2].strip()
    raise AssertionError(f"no 'eq 9 program: {name}' row in the summary")


def test_eq9_program_is_flown_drawn_and_summarised(app):
    prog = app.program
    assert prog is not None and prog["status"] in ("target_altitude", "burnout"), prog
    tr = prog["trajectory"]
    assert {"theta", "theta_dot"} <= set(tr)
    sc = app.scene
    assert sc.program_line.visible and sc.program_line.points.shape == (len(tr["t"]) - 1, 2, 3)
    assert "eq 9 program" in sc.program_label.text and sc.program_label.visible
    for name in ("V error", "gamma error", "margin", "max pitch rate"):
        assert program_row(app, name) != ""
    assert f"{prog['figures']['dV_m_s']:.1f} m/s" in program_row(app, "V error")
    # the plots carry its curve; the 3D line and the curve hide together
    assert any(s["label"] == "eq 9 program" for s in app.panels.plots["alpha"].series)
    app.controls.show_program.value = False
    assert not sc.program_line.visible and not any(s["label"] == "eq 9 program" for s in app.panels.plots["alpha"].series)
    app.controls.show_program.value = True
    assert sc.program_line.visible


def test_an_alpha_program_slider_reflies_the_program_and_a_weight_does_not(app):
    first = app.program
    before = app.scene.program_line.points.copy()
    field(app, "alpha_program.alpha_max").value = 2.0            # deg: A1
    assert app.wait_idle(60)
    prog = app.program
    assert prog is not first and app.last_solution.problem.alpha_program.alpha_max == pytest.approx(math.radians(2.0))
    assert prog["figures"]["final_gamma_deg"] != pytest.approx(first["figures"]["final_gamma_deg"])
    assert not np.array_equal(before, app.scene.program_line.points)
    assert f"{prog['figures']['dgamma_deg']:.2f} deg" == program_row(app, "gamma error")
    field(app, "weights.W_t").value = 0.3                        # the program does not depend on the weights
    assert app.wait_idle(60) and app.program is prog
    # With auto re-solve off an alpha-program slider still re-flies the program, without a solve.
    app.controls.auto.value = False
    req = app.last_request_id
    field(app, "alpha_program.time_constant").value = 30.0
    assert app.wait_idle(60)
    assert app.last_request_id == req and app.program is not prog
    assert app.program["figures"]["final_time_s"] != pytest.approx(prog["figures"]["final_time_s"])
    app.controls.auto.value = True


def test_a_failing_program_flight_is_a_summary_row_not_a_crash(app, monkeypatch):
    def boom(problem, on_layer=None, cancel=None):
        raise RuntimeError("integrator exploded")
    monkeypatch.setattr(app.program_worker, "_solve_fn", boom)
    field(app, "alpha_program.vertical_time").value = 7.0
    assert app.wait_idle(60)
    assert "not flown: RuntimeError: integrator exploded" in app.panels.summary.content
    assert not app.scene.program_line.visible
    assert app.last_solution.status in ("optimal", "tolerance_not_met", "unreachable") and responsive(app)
    monkeypatch.undo()
    field(app, "alpha_program.vertical_time").value = 5.0
    assert app.wait_idle(60) and "trajectory" in app.program and app.scene.program_line.visible


def test_pitch_plots_with_and_without_the_limit(app):
    sol = app.shown_solution
    th, rate = app.panels.plots["theta"], app.panels.plots["theta_dot"]
    np.testing.assert_allclose(th.data[1], np.degrees(sol.trajectory["theta"]))
    np.testing.assert_allclose(rate.data[1], np.degrees(sol.trajectory["theta_dot"]))
    lim = math.degrees(sol.problem.constraints.pitch_rate_max)
    limits = [d for d, s in zip(rate.data, rate.series) if "limit" in s["label"]]
    assert len(limits) == 2 and sorted(float(d[0]) for d in limits) == pytest.approx([-lim, lim])
    app.controls.fields["constraints.pitch_rate_max"].set(None)    # off: no limit lines
    assert app.request_solve() is not None and app.wait_idle(60)
    assert app.shown_solution.problem.constraints.pitch_rate_max is None
    assert not any("limit" in s["label"] for s in app.panels.plots["theta_dot"].series)


def test_verdict_and_envelope_plot(app):
    sol = app.last_solution
    env = sol.verdict["envelope"]
    assert "verdict" in app.panels.verdict.content and sol.status in app.panels.verdict.content
    x, vmax, vmin = (np.asarray(d) for d in app.panels.envelope.data[:3])
    assert np.all(np.diff(x) >= 0) and np.nanmax(vmax) == pytest.approx(max(env["V_max"]))
    assert np.nanmin(vmin) == pytest.approx(min(env["V_min"]))
    tgt = np.asarray(app.panels.envelope.data[4])
    assert np.nanmax(tgt) == pytest.approx(env["target_V"]) and x[np.nanargmax(tgt)] == pytest.approx(env["target_gamma_deg"])
    y0, y1 = app.panels.envelope.scales["y"]["range"]
    assert y0 < min(env["V_min"]) and y1 > env["target_V"]


def test_verdict_shapes_never_crash():
    """Odd or missing verdict keys (an older file, a new diagnosis shape) are shown, not raised."""
    from explorer.panels import diagnosis_text, envelope_plot, envelope_text
    assert envelope_text(None) == "no reachable envelope in this result"
    assert "outside" in envelope_text({"inside": False}) and "inside" in envelope_text({"inside": True, "labels": 3})
    assert diagnosis_text(None) == diagnosis_text([]) == ""
    d = [{"limit": "q_alpha_max", "label": "q*alpha limit", "binding": True, "factor": 3.0, "value": "9000 Pa rad"},
         {"limit": "pitch_rate_max", "label": "pitch-rate limit", "binding": False, "tried": [2.0, 4.0]}, "plain"]
    assert diagnosis_text(d) == ("q*alpha limit x3 (9000 Pa rad): reachable; pitch-rate limit: not binding "
                                 "(tried x2, x4); plain")
    assert diagnosis_text({"a": 1}) == "a: 1"
    for env in (None, {}, {"gamma_deg": [1.0, 2.0], "V_min": [5.0], "V_max": [6.0, None]},
                {"gamma_deg": [], "target_V": 7.0e3, "target_gamma_deg": 0.0}):
        data, series, scales = envelope_plot(env, env)
        assert len(data) == len(series) and len({len(d) for d in data}) == 1
        assert all(math.isfinite(v) for v in (*scales["x"]["range"], *scales["y"]["range"]))


def test_fly_program_rk4_matches_solve_ivp():
    """solver.model.program: the Numba RK4 flight against the solve_ivp reference (rtol 1e-10)."""
    from solver.model.program import fly_program
    prob = default_problem()
    a, b = fly_program(prob), fly_program(prob, method="solve_ivp")
    assert a["status"] == b["status"] == "target_altitude"
    fa, fb = a["figures"], b["figures"]
    assert fa["final_V_m_s"] == pytest.approx(fb["final_V_m_s"], abs=0.05)
    assert fa["final_gamma_deg"] == pytest.approx(fb["final_gamma_deg"], abs=1e-3)
    assert fa["final_time_s"] == pytest.approx(fb["final_time_s"], abs=1e-3)
    assert fa["propellant_left_kg"] == pytest.approx(fb["propellant_left_kg"], abs=0.05)
    assert fa["final_altitude_m"] == pytest.approx(prob.target_altitude, abs=1e-3)
    # eq 9 restarts at 0 at t1: the attitude steps there, doubled point, rate from the neighbours
    t1 = prob.mission.t0 + prob.vehicle.t1
    for r in (a, b):
        tr = r["trajectory"]
        k = np.flatnonzero(tr["t"] == t1)
        assert k.size == 2 and tr["m"][k[0]] - tr["m"][k[1]] == pytest.approx(prob.vehicle.stages[0].inert_mass)
        assert r["figures"]["staging_attitude_step_deg"] == pytest.approx(fa["staging_attitude_step_deg"], abs=1e-6)
        assert np.all(np.isfinite(tr["theta_dot"]))
    ap = prob.alpha_program
    e1 = math.exp(-(t1 - ap.vertical_time) / ap.time_constant)
    assert fa["staging_attitude_step_deg"] == pytest.approx(math.degrees(4 * ap.alpha_max * e1 * (1 - e1)), rel=1e-5)
    # the largest rate, at t0 where eq 9 starts: d alpha/dt = -4 A1 / tau (gamma is still 90 deg)
    assert fa["max_pitch_rate_deg_s"] == pytest.approx(math.degrees(4 * ap.alpha_max / ap.time_constant), rel=0.01)
    # burnout below a target it cannot reach
    low = fly_program(prob.replace(mission={"h_f": 2.0e6}))
    assert low["status"] == "burnout" and low["figures"]["final_time_s"] == pytest.approx(prob.mission.t0 + prob.vehicle.t2)


def test_the_finish_stage_stops_for_a_newer_change():
    """finish_solution (the worker's second stage) polishes and re-simulates; when a newer change already waits
    (superseded() True) it stops the polish at once and skips the re-simulation: that result is not shown."""
    from solver import default_problem
    prob = default_problem(dynamic={"layers": 30, "gamma_bins": 64, "n_controls": 7})
    sol = app_mod.solve_robust(prob)
    assert sol.summary["polish"] == {"status": "pending"} and sol.resim["status"] == app_mod.RESIM_PENDING
    stale = app_mod.finish_solution(sol, lambda: True)
    assert not stale.summary["polished"] and stale.resim["status"] == app_mod.RESIM_PENDING
    full = app_mod.finish_solution(sol, lambda: False)
    assert full.pending_polish is None and full.summary["polish"].get("status") != "pending"
    assert full.resim["status"] == "ok"


def test_a_refined_optimum_says_so_in_its_verdict(app):
    """An optimal result the terminal refinement made is not reported as a miss: the verdict names the
    refinement before the top layer's envelope (which alone missed the tolerances)."""
    assert app.wait_idle(120)
    sol = app.shown_solution
    text = app.panels.verdict.content
    if sol.status == "optimal" and sol.summary.get("refined"):
        assert text.startswith(f"**verdict** (optimal") and "the terminal refinement met the tolerances" in text
    else:
        assert "terminal refinement" not in text

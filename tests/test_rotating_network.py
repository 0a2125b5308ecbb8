"""The dynamic network over the rotating Earth: mode dispatch, the 3-DOF arcs against the
planar network at omega_E = 0, the goal, the inclination (azimuth trim) and its re-simulation, the pitch-rate
limit, the files, and the paper mode's refusal. Small grids: seconds each."""
from __future__ import annotations

import math

import numpy as np
import pytest

from solver import MODES, ProblemError, Solution, default_problem, mode_class, mode_of
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.network.modes.rotating import RotatingModel
from solver.network.solve import make_model, resimulate_solution
from solver.model.trajectory import ROTATING_EXTRA_COLUMNS, TRAJECTORY_COLUMNS

DEG = math.pi / 180.0
SMALL = dict(layers=30, gamma_bins=64, n_controls=7, max_labels=100, dt_max=0.75, dt_max_high=4.0)
KEYS = ("final_inclination_deg", "launch_azimuth_deg", "final_V_inertial_m_s", "final_V_relative_m_s",
        "propellant_left_kg", "dV_rel", "dgamma_deg", "max_pitch_rate_deg_s", "solve_time_s")

# The 3-D collocation optimum of rotating_example.toml at 50 deg (solver.baselines.collocation_rotating seeded by the
# documented grid's answer; `python bench/rotating_bench.py --collocation --inclinations 50`): a fixed reference, so
# a bench run cannot move the test's threshold.
COLLOCATION_MARGIN_50_DEG_KG = 130.36


def rotating(inclination=None, orbit_pass="ascending", dynamic=SMALL, **mission):
    return default_problem(model={"dynamics": "rotating"}, dynamic=dynamic,
                           mission={"inclination": None if inclination is None else inclination * DEG,
                                    "orbit_pass": orbit_pass, **mission})


@pytest.fixture(scope="module")
def due_east():
    return solve(rotating())


def test_the_dynamic_mode_picks_the_rotating_arcs():
    p = rotating(50.0)
    assert p.options.mode == "dynamic" and mode_of(p) is RotatingModel
    assert mode_of(default_problem()) is mode_class("dynamic") and set(MODES) == {"dynamic", "paper"}
    assert isinstance(make_model(p), RotatingModel)


def test_a_rotating_problem_in_paper_mode_is_refused():
    p = rotating(50.0).replace(options={"mode": "paper"})
    with pytest.raises(ProblemError) as e:
        solve(p)
    assert str(e.value) == "model.dynamics: the paper mode flies 'planar' arcs only so far, got 'rotating'"


def test_labels_keep_the_3dof_state_exactly():
    m = make_model(rotating(70.0))
    y = m.decode_state(m.first_layer().state[0])
    y2 = y + np.array([3e3, -2e3, 5e3, 700.0, -300.0, 900.0, -1e3])
    row = m.encode_state(40.0, y2)
    assert np.allclose(m.decode_state(row), y2, rtol=0, atol=1e-8)
    # At the pad: at rest on the ground (v = omega_E z x r, 381 m/s due east at 35 N), on the site.
    mi = m.problem.mission
    assert np.linalg.norm(y[3:6]) == pytest.approx(mi.omega_e * (mi.R0 + mi.h0) * math.cos(mi.latitude), rel=1e-12)


def test_due_east_ends_optimal_or_unreachable_with_a_verdict(due_east):
    sol = due_east
    s = sol.summary
    # Measured on SMALL: optimal (the whole-ascent refinement meets the tolerances), margin ~110 kg.
    assert sol.status == "optimal", sol.message
    for k in KEYS:
        assert k in s and s[k] is not None, k
    assert abs(s["dV_rel"]) <= 0.005 and abs(s["dgamma_deg"]) <= 0.5
    assert s["final_V_inertial_m_s"] == pytest.approx(s["final_V_m_s"])
    # Due east the inertial speed exceeds the relative one by about the pad's 381 m/s.
    assert 300 < s["final_V_inertial_m_s"] - s["final_V_relative_m_s"] < 450
    assert abs(s["inclination_error_deg"]) < 0.05 and s["launch_azimuth_deg"] == pytest.approx(90.0, abs=1e-9)
    assert s["propellant_left_kg"] > 0


def test_the_trajectory_keeps_the_pitch_rate_limit_and_starts_at_rest(due_east):
    tr, p = due_east.trajectory, due_east.problem
    for c in TRAJECTORY_COLUMNS + ROTATING_EXTRA_COLUMNS:
        assert c in tr and len(tr[c]) == len(tr["t"]), c
    assert np.max(np.abs(tr["theta_dot"])) <= p.constraints.pitch_rate_max * (1 + 1e-9)
    assert due_east.summary["max_pitch_rate_deg_s"] <= math.degrees(p.constraints.pitch_rate_max) + 1e-9
    assert tr["V_rel"][0] == pytest.approx(0.0, abs=1e-9) and tr["h"][0] == pytest.approx(0.0, abs=1e-6)
    assert tr["theta"][0] == pytest.approx(90 * DEG)
    # The limits hold on the total angle of attack (pitch and sideslip), to the kernel's slack.
    lim = np.minimum(p.constraints.alpha_max, p.constraints.q_alpha_max / np.maximum(tr["q"], 1e-9))
    assert np.all(tr["alpha_total"] <= lim * (1 + 2e-3))


def test_the_resimulation_flies_the_same_flight_and_inclination(due_east):
    r, s = due_east.resim, due_east.summary
    assert r["status"] == "ok" and r["reached_end"]
    # Measured: RK4 (0.75 s / 4 s steps) against DOP853: ~1 m, ~5e-3 m/s at the end.
    assert abs(r["final_dV_m_s"]) < 0.5 and abs(r["final_dh_m"]) < 50 and abs(r["max_dgamma_deg"]) < 0.01
    assert r["final_inclination_deg"] == pytest.approx(s["final_inclination_deg"], abs=1e-3)


def test_the_azimuth_trim_meets_the_inclination():
    # Polar on the explorer preset (optimal there, measured).
    sol = solve(rotating(90.0, dynamic=mode_class("dynamic").interactive["dynamic"]))
    s = sol.summary
    assert sol.status == "optimal", sol.message
    # Untrimmed, the corrected azimuth leaves ~+0.1 deg (docs/MODEL.md, section 12); the trim removes it.
    assert s["azimuth_trim"]["initial_error_deg"] > 0.03
    # The trim stops at 0.005 deg; a refinement after it (V or gamma left the tolerances) moves the
    # inclination again (measured on the plane bins: -0.011 deg). The issue asks for 0.1 deg.
    assert abs(s["inclination_error_deg"]) < 0.02
    assert abs(sol.resim["inclination_error_deg"]) < 0.02
    assert s["launch_azimuth_deg"] == pytest.approx(s["untrimmed_launch_azimuth_deg"] + s["azimuth_trim_deg"])
    assert abs(s["dV_rel"]) <= 0.005 and abs(s["dgamma_deg"]) <= 0.5


def test_omega_zero_matches_the_planar_network():
    # The same slow vertical start in both, no Earth rotation. The planar arcs stall below 1 m/s, and from a
    # few m/s the near-rest flight amplifies the two integrators' differences (measured at 2 m/s: 0.9 m/s,
    # 1 m); at 20 m/s they stay at the integrators' own level.
    # The polish is off: the planar and the 3-D polish search differently (their starts and bases), and this
    # compares the arcs.
    mission = dict(omega_e=0.0, v0=20.0)
    planar = default_problem(dynamic=dict(SMALL, polish_knots=0), mission=mission, options=dict(resimulate=False))
    rot = planar.replace(model={"dynamics": "rotating"})
    a, b = solve(planar, verdict=False), solve(rot, verdict=False)
    assert a.status == b.status
    ta, tb = a.trajectory, b.trajectory
    # The same arcs (the same commands, layer by layer) in other coordinates: RK4 on (r, v) against RK4 on
    # (V, gamma, r, beta). Measured: 4e-4 s, 0.04 m/s, 1.2e-6 rad, 0.22 m; the margin within 1e-10 kg.
    assert len(ta["t"]) == len(tb["t"]) and np.array_equal(ta["alpha_cmd"], tb["alpha_cmd"])
    assert np.max(np.abs(ta["t"] - tb["t"])) < 5e-3
    assert np.max(np.abs(ta["V"] - tb["V"])) < 0.2
    assert np.max(np.abs(ta["gamma"] - tb["gamma"])) < 1e-5
    assert np.max(np.abs(ta["h"] - tb["h"])) < 1.0
    assert b.summary["propellant_left_kg"] == pytest.approx(a.summary["propellant_left_kg"], abs=0.5)
    assert abs(b.summary["inclination_error_deg"]) < 1e-6 and b.summary["max_sideslip_deg"] < 1e-8


def test_files_and_a_later_resimulation(tmp_path, due_east):
    off = solve(rotating().replace(options=dict(resimulate=False)), verdict=False)
    assert off.resim == {"status": "off"}
    again = resimulate_solution(off)
    assert again.resim["status"] == "ok" and abs(again.resim["final_dV_m_s"]) < 0.5
    paths = due_east.save(tmp_path)
    npz = Solution.from_npz(paths["npz"])
    for c in ("lat", "lon", "V_rel", "x"):
        assert np.array_equal(npz.trajectory[c], due_east.trajectory[c])
    js = Solution.from_json(paths["json"])
    assert js.problem.model.dynamics == "rotating" and js.status == due_east.status
    assert np.allclose(js.trajectory["V"], due_east.trajectory["V"])
    # JSON and CSV carry the ground track and the ECI state too, with their units.
    assert np.allclose(js.trajectory["lat"], due_east.trajectory["lat"])
    head = paths["csv"].read_text().splitlines()[0].split(",")
    assert "lat [rad]" in head and "lon [rad]" in head and "vz [m/s]" in head and head[0] == "t [s]"


def test_retrograde_keeps_labels_and_never_pitches_past_vertical():
    # 98 deg from 35 N (azimuth ~347 deg): the ground's 381 m/s eastward is most of every pad label's inertial
    # velocity, so inertial bins kept one label a layer and it pitched backwards (all gone by layer 3 to the
    # backward prune). The pitch cap and the plane bins keep the network spread (measured: ~50 labels at layer 6).
    from solver.network.layout import S_THETA
    from solver.network.sweep import run_sweep
    p = rotating(98.0)
    m = make_model(p)
    res = run_sweep(m, p.dynamic.layers)
    assert all(lay.state.shape[0] > 0 for lay in res.layers)
    assert res.layers[6].state.shape[0] >= 10
    assert max(float(np.max(lay.state[:, S_THETA])) for lay in res.layers) <= 0.5 * math.pi + 1e-12


def test_every_inclination_is_optimal_and_the_margin_falls_with_it():
    # The five orbits from 35 N on the explorer's preset: each optimal within the tolerances and 0.1 deg
    # of inclination, and the margin falls as the inclination rises (less of the ground's 381 m/s eastward
    # helps). Measured: 112.0, 111.0, 66.3, 39.7, 17.5 kg.
    margins = []
    for inc in (35.0, 50.0, 70.0, 90.0, 98.0):
        p = rotating(inc, dynamic=RotatingModel.interactive["dynamic"]).replace(options={"resimulate": False})
        sol = solve(p, verdict=False)
        s = sol.summary
        assert sol.status == "optimal", (inc, sol.message)
        assert abs(s["dV_rel"]) <= 0.005 and abs(s["dgamma_deg"]) <= 0.5
        assert abs(s["inclination_error_deg"]) <= 0.1
        margins.append(s["propellant_left_kg"])
    assert all(a > b for a, b in zip(margins, margins[1:])), margins


def test_the_refinement_corrects_the_whole_ascent_smoothly(due_east):
    # The correction is REFINE_KNOTS hat functions in time over every arc after the vertical rise (here most
    # of SMALL's 29 arcs); dynamic.refine_arcs = 0 turns it off.
    from solver.network.modes.rotating import REFINE_KNOTS
    info = due_east.summary["refinement"]
    assert info["knots"] == REFINE_KNOTS and info["arcs"] > 20
    off = rotating().replace(dynamic={**SMALL, "refine_arcs": 0}, options={"resimulate": False})
    assert solve(off, verdict=False).summary["refinement"] == {}


def test_the_two_stage_polish_and_its_stop():
    """Over the rotating Earth the polish runs a second, finer stage (2x the knots, evenly in arcs) from the
    first's commands; it keeps the end on the orbit and never loses margin. A stop() that is True ends it at once
    (the explorer's finish stage, when a newer change waits): the network's path then stands."""
    from solver import polish_solution
    p = rotating(50.0, dynamic=RotatingModel.interactive["dynamic"]).replace(options={"resimulate": False})
    first = solve(p, polish=False)
    assert first.status == "optimal" and first.summary["polish"] == {"status": "pending"}
    stopped = polish_solution(first, stop=lambda: True)
    assert not stopped.summary["polished"] and stopped.pending_polish is None
    assert stopped.summary["propellant_left_kg"] == first.summary["propellant_left_kg"]
    done = polish_solution(first)
    info = done.summary["polish"]
    assert done.summary["polished"] and info["fine_knots"] == 2 * info["knots"]
    assert done.summary["propellant_left_kg"] > first.summary["propellant_left_kg"]
    assert abs(done.summary["dV_rel"]) < 1e-5 and abs(done.summary["dgamma_deg"]) <= 0.02 * 0.5
    assert abs(done.summary["inclination_error_deg"]) <= 0.1


def test_the_3d_polish_search_comes_near_the_collocation_optimum():
    """The 3-D polish searches in scaled weights with a dogbox restoration (rotating.POLISH_SEARCH_3D; docs/MODES.md,
    "How both stages search"). On the explorer preset at 50 deg it keeps >= 97 % of the 3-D collocation optimum's
    margin. The unscaled search with trf kept 95.4 % there."""
    from solver import load_problem, polish_solution
    from solver.model.resources import VEHICLES_DIR
    ref = COLLOCATION_MARGIN_50_DEG_KG
    p = load_problem(VEHICLES_DIR / "rotating_example.toml", mission={"inclination": math.radians(50.0)})
    p = p.replace(dynamic=dict(RotatingModel.interactive["dynamic"]), options={"resimulate": False})
    done = polish_solution(solve(p, polish=False))
    assert done.status == "optimal" and done.summary["polished"]
    assert done.summary["propellant_left_kg"] >= 0.97 * ref
    assert abs(done.summary["dgamma_deg"]) <= 0.02 * 0.5 and abs(done.summary["inclination_error_deg"]) <= 0.1

"""The `dynamic` mode: brute-force equality on a tiny network, the default target, and flyability."""
import itertools
import math

import numpy as np
import pytest

from solver import default_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.network.modes.kernels_dynamic import ARC_LANDED, fly_arc
from solver.network.layout import NS, S_BETA, S_GAMMA, S_M, S_R, S_T, S_THETA, S_V
from solver.network.modes.dynamic import DynamicModel

DEG = math.pi / 180


def tiny_problem(layers=4, controls=3):
    # Bins so fine that no two distinct flights share one: the sweep then keeps every label.
    return default_problem(
        options=dict(mode="dynamic", speed_tolerance=None, gamma_tolerance=None, resimulate=False),
        mission=dict(h_f=3000.0),
        dynamic=dict(layers=layers, n_controls=controls, control_span=10 * DEG, gamma_bins=10_000_000,
                     speed_bin=1e-6, altitude_spacing="linear"))


def brute_force(prob):
    """Every control sequence flown arc by arc; the goal chosen with the model's own rules."""
    model = DynamicModel(prob)
    first = model.first_layer().state[0]
    finals, costs = [], []
    for seq in itertools.product(range(model.controls.size), repeat=DynamicModel.layers(prob) - 1):
        s = (first[S_T], first[S_V], first[S_GAMMA], first[S_M], first[S_R], first[S_BETA], first[S_THETA])
        p = model.first_layer().p[:1]
        ok = True
        for j, c in enumerate(seq, start=1):
            res = fly_arc(*s, model.controls[c], model.radii[j], model.P, *model.arc_tables, np.zeros((0, 8)))
            if res[0] != ARC_LANDED:
                ok = False
                break
            s = res[1:8]
            row = np.zeros((1, NS))
            row[0, :6] = s[:6]
            p = model.arc_key(p, row, np.array([True]), 1)
        if ok:
            finals.append(s)
            costs.append(p[0])
    return model, np.array(finals), np.array(costs)


@pytest.mark.parametrize("layers,controls", [(3, 3), (4, 3)])
def test_sweep_equals_brute_force(layers, controls):
    prob = tiny_problem(layers, controls)
    model, finals, costs = brute_force(prob)
    sol = solve(prob)
    top = np.isfinite(sol.labels[-1])
    # Every distinct flight survives (saturated duplicates fly identical arcs and share a bin).
    distinct = np.unique(np.round(finals[:, :3], 9), axis=0).shape[0]
    assert top.sum() == distinct
    # The same goal rule over the brute-force set picks the same flight.
    from solver.network.sweep import Layer
    lay = Layer(p=costs, parent=np.zeros(costs.size, np.int64), state=np.zeros((costs.size, NS)))
    lay.state[:, :6] = finals[:, :6]
    key = model.goal_key(lay, np.ones(costs.size, bool))
    best = finals[np.argmin(key)]
    assert sol.trajectory["t"][-1] == pytest.approx(best[0], abs=1e-9)
    assert sol.trajectory["V"][-1] == pytest.approx(best[1], abs=1e-9)
    assert sol.trajectory["gamma"][-1] == pytest.approx(best[2], abs=1e-12)
    assert sol.summary["goal_cost"] == pytest.approx(costs[np.argmin(key)], rel=1e-12)


@pytest.fixture(scope="module")
def default_dynamic():
    """The documented default grid: 100 quadratic layers, 256 gamma bins x 45 m/s, 21 controls in +-20 deg."""
    prob = default_problem()
    assert prob.options.mode == "dynamic"
    return solve(prob)


def test_default_reaches_target(default_dynamic):
    sol = default_dynamic
    s = sol.summary
    assert sol.status == "optimal"
    assert abs(s["final_altitude_m"] - 250e3) < 1.0
    assert abs(s["dV_rel"]) <= 0.005
    assert abs(s["dgamma_deg"]) <= 0.5
    assert s["max_q_alpha"] <= sol.problem.constraints.q_alpha_max * (1 + 1e-9)
    assert np.all(np.abs(sol.trajectory["alpha"]) <= sol.problem.constraints.alpha_max + 1e-12)
    assert s["propellant_left_kg"] > 0


def test_default_pitch_rate_holds_everywhere(default_dynamic, tmp_path):
    """|d theta/dt| <= 2 deg/s between every pair of points of the trajectory CSV (every RK4 step of every arc)."""
    path = default_dynamic.to_csv(tmp_path / "t.csv")
    data = np.genfromtxt(path, delimiter=",", names=True)
    t, theta = data["t_s"], data["theta_rad"]
    dt = np.diff(t)
    rate = np.abs(np.diff(theta)[dt > 0] / dt[dt > 0])
    lim = default_dynamic.problem.constraints.pitch_rate_max
    assert lim == pytest.approx(2 * DEG)
    assert rate.max() <= lim * (1 + 1e-9)
    assert np.all(np.abs(np.diff(theta)[dt == 0]) < 1e-12)   # no jump at an instant (staging)
    assert default_dynamic.summary["max_pitch_rate_deg_s"] <= 2.0 * (1 + 1e-9)
    # theta = gamma + alpha at every point
    assert np.allclose(data["theta_rad"], data["gamma_rad"] + data["alpha_rad"], atol=1e-12)


def test_default_flies(default_dynamic):
    r = default_dynamic.resim
    assert r["reached_end"]
    assert abs(r["final_dV_rel"]) <= 0.005
    assert abs(r["final_dgamma_deg"]) <= 0.1
    assert abs(r["final_dh_m"]) <= 100.0
    # Mass follows the staging schedule exactly.
    assert abs(r["final_dm_kg"]) <= 1e-3


def test_trajectory_is_continuous_flight(default_dynamic):
    tr = default_dynamic.trajectory
    assert np.all(np.diff(tr["t"]) > 0)
    assert np.all(np.diff(tr["m"]) <= 1e-9)
    t1 = default_dynamic.problem.vehicle.t1
    k = np.searchsorted(tr["t"], t1)
    drop = tr["m"][k - 1] - tr["m"][k + 1]
    assert drop > default_dynamic.problem.vehicle.stages[0].inert_mass


# Pinned because it refines: on this grid the closest top label misses both tolerances (V by +1.79 %, gamma by
# +0.71 deg) and refining its last 10 arcs meets them (dV_rel +0.00145, dgamma +0.234 deg, largest
# change 4.97 deg); ~1.2 s for both solves. Chosen over the explorer's interactive grid (50 layers, 96 bins, 11 controls,
# steps 0.75 s / 4 s), which refines too but misses unrefined by only 0.014 deg of gamma, and stops refining
# at 92 gamma bins; this one still refines at 60 or 68 bins and at dt_max 0.45 or 0.55 s.
REFINING_GRID = dict(layers=40, gamma_bins=64, n_controls=9)


def test_terminal_refinement_on_a_coarse_grid():
    """A coarse network whose closest top label misses: refining its last arcs meets the tolerances."""
    from solver.network.modes.dynamic import REFINE_GOOD_ENOUGH, REFINE_MAX_EVALUATIONS
    prob = default_problem(dynamic=REFINING_GRID)
    sol = solve(prob)
    s = sol.summary
    assert s["refined"] is True, "the pinned grid no longer refines: " + sol.message
    assert sol.status == "optimal"
    assert "refining" in sol.message
    assert abs(s["dV_rel"]) <= 0.005 and abs(s["dgamma_deg"]) <= 0.5
    assert 0 < s["refinement"]["arcs"] <= prob.dynamic.refine_arcs
    assert s["refinement"]["max_change_deg"] <= 20.0
    # It stops once both errors are inside half their tolerances, not at the least-squares optimum.
    assert s["refinement"]["evaluations"] < REFINE_MAX_EVALUATIONS
    assert abs(s["dV_rel"]) <= REFINE_GOOD_ENOUGH * 0.005 and abs(s["dgamma_deg"]) <= REFINE_GOOD_ENOUGH * 0.5
    # The refined trajectory is still flight: the re-simulation agrees, and the q*alpha limit holds.
    r = sol.resim
    assert r["reached_end"]
    assert abs(r["final_dV_m_s"]) <= 0.1 and abs(r["final_dV_rel"]) <= 0.005
    assert abs(r["final_dgamma_deg"]) <= 0.01 and abs(r["final_dh_m"]) <= 10.0
    assert s["max_q_alpha"] <= prob.constraints.q_alpha_max * (1 + 1e-9)
    # Without the refinement (and the polish's whole-ascent correction) the same grid misses: the refinement is
    # what met the tolerances.
    off = solve(prob.replace(dynamic={"refine_arcs": 0, "polish_knots": 0}))
    assert off.status == "tolerance_not_met"
    assert off.summary["refined"] is False
    assert abs(off.summary["dV_rel"]) > 0.005 or abs(off.summary["dgamma_deg"]) > 0.5


def test_program_offset_controls_follow_the_alpha_program():
    """With offsets around eq 9, the commanded alpha of every arc is the program at its start plus a control."""
    from solver.network.modes.dynamic import control_set
    from solver.model.physics import alpha_program
    prob = default_problem(options=dict(resimulate=False, speed_tolerance=None, gamma_tolerance=None),
                           dynamic=dict(layers=30, control_set="program_offset", control_span=4 * DEG, n_controls=5,
                                        refine_arcs=0))
    sol = solve(prob)
    assert sol.status == "optimal"
    model = DynamicModel(prob)
    offsets = control_set(prob)
    tr = sol.trajectory
    starts = np.flatnonzero(np.r_[True, np.diff(tr["alpha_cmd"]) != 0])
    for k in starts[:-1]:
        base = alpha_program(tr["t"][k], model.P)
        assert np.min(np.abs(tr["alpha_cmd"][k] - base - offsets)) < 1e-12
    # A different program steers a different search.
    other = solve(prob.replace(alpha_program={"alpha_max": 10 * DEG}))
    assert other.trajectory["t"][-1] != tr["t"][-1]


def test_resimulate_solution_matches_the_inline_resimulation():
    from solver import resimulate_solution
    prob = default_problem(dynamic=dict(layers=30, gamma_bins=64, n_controls=7))
    full = solve(prob)
    late = resimulate_solution(solve(prob.replace(options={"resimulate": False})))
    for k in ("final_dV_m_s", "final_dh_m", "max_dV_m_s"):
        assert late.resim[k] == pytest.approx(full.resim[k], rel=1e-12, abs=1e-12)


def test_the_compiled_attitude_right_hand_side_is_the_python_one(monkeypatch):
    """The re-simulation flies a piecewise-linear attitude through one compiled call per evaluation
    (simulate.PiecewiseAttitude.rhs): the re-flight must be the one the Python right-hand side gives, bit for bit."""
    import solver.model.simulate as sim
    sol = solve(default_problem(dynamic=DynamicModel.interactive["dynamic"], options={"resimulate": False}))
    compiled = sim.resimulate(sol.problem, sol.trajectory, "attitude")
    monkeypatch.delattr(sim.PiecewiseAttitude, "rhs")
    python = sim.resimulate(sol.problem, sol.trajectory, "attitude")
    assert compiled["status"] == python["status"] == "ok"
    for key in ("final_dh_m", "final_dV_m_s", "final_dgamma_deg", "final_dm_kg", "max_dh_m"):
        assert compiled[key] == python[key], key
    assert np.array_equal(compiled["flight"]["t"], python["flight"]["t"])
    assert np.array_equal(compiled["flight"]["V"], python["flight"]["V"])

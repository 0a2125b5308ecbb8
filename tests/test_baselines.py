"""Baselines: the GA (reproducible, its fast RK4 agrees with solve_ivp) and the collocation reference optimum."""
import math

import numpy as np
import pytest

from solver import default_problem
from solver.baselines.common import initial_state, resimulate_baseline
from solver.model.constants import DEFAULT_GAMMA_TOLERANCE_RAD as TOL_GAMMA_RAD
from solver.model.constants import DEFAULT_SPEED_TOLERANCE as TOL_V_REL
from solver.baselines.fastsim import NR, R_M, R_R, R_STATUS, R_T, R_V, ST_TARGET, core_tables, rk4_program
from solver.baselines.ga import bounds, fast_flight, fitness, run_ga
from solver.model.params import pack
from solver.model.simulate import ProgramAlpha, fly

DEG = math.pi / 180


@pytest.fixture(scope="module")
def prob():
    return default_problem()


@pytest.fixture(scope="module")
def ga7(prob):
    """The tiny seeded GA run both GA tests look at."""
    return run_ga(prob, pop_size=6, n_gen=3, seed=7)


def test_ga_tiny_budget_is_reproducible(prob, ga7):
    a = ga7
    b = run_ga(prob, pop_size=6, n_gen=3, seed=7)
    assert a.fitness == b.fitness
    np.testing.assert_array_equal(a.x, b.x)
    assert a.n_evals == b.n_evals == a.archive["F"].size
    assert 6 <= a.n_evals <= 18
    lo, hi = bounds(prob)
    assert np.all(a.x >= lo) and np.all(a.x <= hi)
    # The reported best is the archive's best, and its fitness recomputes from its own flight.
    assert a.fitness == pytest.approx(float(a.archive["F"].min()))
    r, *_ = fast_flight(prob, a.x)
    assert fitness(prob, r[None, :])[0] == pytest.approx(a.fitness, rel=1e-12)
    # A different seed explores differently.
    c = run_ga(prob, pop_size=6, n_gen=3, seed=8)
    assert not np.array_equal(a.archive["X"], c.archive["X"])


def test_ga_reports_its_violations_honestly(prob, ga7):
    a = ga7
    s = a.summary
    assert s["max_q_alpha"] == pytest.approx(float(np.max(np.abs(a.trajectory["q_alpha"]))))
    assert s["q_alpha_violation"] == pytest.approx(max(s["max_q_alpha"] - prob.constraints.q_alpha_max, 0.0))
    if not s["within_tolerance"]:
        assert s["propellant_margin_kg"] is None


def test_fast_rk4_matches_solve_ivp(prob):
    """The GA's fixed-step RK4 against solver.model.simulate.fly at rtol 1e-10, on a program that crosses t1."""
    x = np.array([8.0, 6.0 * DEG, 30.0, -3.0 * DEG])
    r, t, y, alpha, p2, P, tab = fast_flight(prob, x, dt=0.2)
    fl = fly(p2, ProgramAlpha(P), 0.0, initial_state(p2), float(P[5]), stop_altitude=p2.target_altitude, P=P, tab=tab)
    assert fl.status in ("target_altitude", "ok")
    if int(r[R_STATUS]) == ST_TARGET:
        assert fl.status == "target_altitude"
        assert r[R_T] == pytest.approx(fl.t[-1], abs=0.02)
        assert r[R_V] == pytest.approx(fl.y[-1, 0], abs=1.0)
    resim, refl, _ = resimulate_baseline(p2, t, y, ProgramAlpha(P), float(t[-1]), P=P, tab=tab)
    assert abs(resim["final_dV_m_s"]) < 0.5
    assert abs(resim["final_dgamma_deg"]) < 0.01
    assert abs(resim["max_dh_m"]) < 50.0
    # The mass drop at t1 is applied once, exactly.
    s1 = prob.vehicle.stages[0]
    assert y[-1, 2] == pytest.approx(prob.vehicle.liftoff_mass - s1.propellant_mass - s1.inert_mass
                                     - prob.vehicle.stages[1].mass_flow * (t[-1] - prob.vehicle.t1), abs=1e-6)


def test_fast_rk4_stops_at_burnout_below_target(prob):
    """A target beyond reach: the flight ends at t2 (status burnout) and the fitness counts the shortfall."""
    p2 = prob.replace(mission={"h_f": 1_900_000.0})
    P, tab = pack(p2)
    res = np.empty(NR)
    rk4_program(P, initial_state(p2), 0.0, 0.2, p2.target_altitude, *core_tables(tab), np.empty(0), np.empty((0, 5)),
                res)
    assert int(res[R_STATUS]) == 1
    assert res[R_T] == pytest.approx(P[5])
    assert res[R_M] == pytest.approx(p2.vehicle.upper_mass + p2.vehicle.stages[1].inert_mass, abs=1e-6)
    f = fitness(p2, res[None, :])[0]
    assert f > 100.0 * (p2.target_altitude - (res[R_R] - p2.mission.R0)) / 1000.0


@pytest.mark.slow
def test_collocation_converges_on_the_default_problem(prob):
    from solver.baselines.collocation import solve_collocation
    co = solve_collocation(prob, guesses=("linear",))
    assert co.success, co.status
    assert co.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert all(st["success"] for st in co.runs[0].stages)
    s = co.summary
    mi = prob.mission
    # The terminal state meets the constraints (on the collocation's own trajectory).
    assert abs(s["final_altitude_m"] - prob.target_altitude) < 1e-3
    assert abs(s["final_V_m_s"] - mi.v_f) < 1e-3
    assert abs(s["final_gamma_deg"]) < 1e-6
    assert s["within_tolerance"]
    assert s["max_abs_alpha_deg"] <= math.degrees(prob.constraints.alpha_max) + 1e-6
    # |q alpha| <= limit at the collocation points (the smooth atmosphere differs from the exact one by < 0.1 %)
    assert s["max_q_alpha"] <= prob.constraints.q_alpha_max * 1.001
    # No coast: t_f <= t2, the margin is (t2 - t_f) * mdot2, and it is positive.
    t2 = mi.t0 + prob.vehicle.t2
    assert co.t_f < t2
    assert s["propellant_margin_kg"] == pytest.approx((t2 - co.t_f) * prob.vehicle.stages[1].mass_flow, rel=1e-6)
    assert s["propellant_margin_kg"] > 0
    # Re-flown with the exact model, the alpha history lands on the target.
    r = co.resim
    assert abs(r["final_dV_m_s"]) < TOL_V_REL * mi.v_f
    assert abs(r["final_dgamma_deg"]) < math.degrees(TOL_GAMMA_RAD)
    assert abs(r["final_dh_m"]) < 1000.0
    assert co.reflight["within_tolerance"]


@pytest.mark.slow
def test_compare_report_end_to_end(prob, tmp_path):
    """The report folder from every method on a small paper grid: table rows, JSON, figures."""
    import json

    from explorer.report import write_report
    from solver.compare import run_all
    p = prob.replace(grid={"m": 200, "n": 30, "K": 30})
    entries = run_all(p, ga_population=6, ga_generations=3, seed=3, collocation_guesses=("linear",), log=lambda *a: None)
    rows = write_report(p, entries, tmp_path)
    names = [r["method"] for r in rows]
    from solver import MODES
    assert names == [f"network-{m}" for m in MODES] + ["GA", "collocation"]
    for f in ("report.md", "comparison.json", "comparison.md", "trajectories.npz", "fig_h.png", "fig_V.png", "fig_m.png",
              "fig_alpha.png", "fig_q_alpha.png", "fig_2-6.png", "fig_resim.png"):
        assert (tmp_path / f).stat().st_size > 0, f
    data = json.loads((tmp_path / "comparison.json").read_text())
    co = next(r for r in data["rows"] if r["method"] == "collocation")
    assert co["within_tolerance"] and co["propellant_margin_kg"] > 0
    ga = next(r for r in data["rows"] if r["method"] == "GA")
    assert ga["max_q_alpha"] > 0 and ga["evaluations"] > 0
    md = (tmp_path / "report.md").read_text()
    assert "| collocation |" in md and "fig_2-6.png" in md

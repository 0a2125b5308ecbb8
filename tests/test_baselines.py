"""Baselines: the GA (reproducible, its fast RK4 agrees with solve_ivp) and the collocation reference optimum."""
import math

import numpy as np
import pytest

from solver import default_problem
from solver.baselines.common import resimulate_baseline
from solver.model.simulate import initial_state
from solver.model.constants import DEFAULT_GAMMA_TOLERANCE_RAD as TOL_GAMMA_RAD
from solver.model.constants import DEFAULT_SPEED_TOLERANCE as TOL_V_REL
from solver.baselines.fastsim import NR, R_M, R_R, R_STATUS, R_T, R_V, ST_TARGET, core_tables, rk4_program
from solver.baselines.ga import bounds, fast_flight, fitness, run_ga
from solver.model.params import P_T2, pack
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
    fl = fly(p2, ProgramAlpha(P), 0.0, initial_state(p2), float(P[P_T2]), stop_altitude=p2.target_altitude, P=P, tab=tab)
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
    assert res[R_T] == pytest.approx(P[P_T2])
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
    entries = run_all(p, ga_population=6, ga_generations=3, seed=3, collocation_guesses=("network",), log=lambda *a: None)
    assert entries[-1]["result"].guess == "network"   # seeded by the dynamic network's optimal solution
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


# ---- collocation with the pitch-rate limit, the network guess, `solve --polish` (small meshes: seconds)

SMALL_MESH = (20, 30)


@pytest.fixture(scope="module")
def co_small(prob):
    """The rate-limited collocation on a small mesh, from the crude guess at the actual limits."""
    pytest.importorskip("casadi")
    from solver.baselines.collocation import solve_collocation
    return solve_collocation(prob, *SMALL_MESH, guesses=("linear",), continuation=(1.0,))


def test_collocation_honours_the_pitch_rate_limit(prob, co_small):
    co, lim = co_small, prob.constraints.pitch_rate_max
    assert lim is not None and co.formulation == "attitude"
    assert co.success, co.status
    tr = co.trajectory
    # The attitude is one continuous line: equal at repeated times (interval ends, staging), rate within the limit.
    same = np.diff(tr["t"]) == 0
    assert same.sum() >= sum(SMALL_MESH)
    np.testing.assert_allclose(np.diff(tr["theta"])[same], 0.0, atol=1e-12)
    assert np.max(np.abs(tr["theta_dot"])) <= lim * (1 + 1e-6)
    assert np.max(np.abs(co.pitch_rate)) <= lim * (1 + 1e-6)
    assert co.summary["max_pitch_rate_deg_s"] <= math.degrees(lim) * (1 + 1e-6)
    assert co.summary["max_attitude_jump_deg"] == 0.0
    assert co.summary["pitch_rate_limit_deg_s"] == pytest.approx(math.degrees(lim))
    # alpha = 0 at lift-off (the network's start), and the other path constraints hold.
    assert tr["theta"][0] == pytest.approx(prob.mission.gamma0)
    assert co.summary["max_abs_alpha_deg"] <= math.degrees(prob.constraints.alpha_max) + 1e-6
    assert co.summary["max_q_alpha"] <= prob.constraints.q_alpha_max * 1.001
    assert co.summary["within_tolerance"] and co.summary["propellant_margin_kg"] > 0
    # The knots carry the same attitude, and the re-flight (PiecewiseAttitude) flies it: rate within the limit,
    # landing on the collocation's final state.
    np.testing.assert_allclose(np.interp(co.knots, tr["t"], tr["theta"]), co.theta, atol=1e-12)
    np.testing.assert_allclose(np.diff(co.theta) / np.diff(co.knots), co.pitch_rate, rtol=1e-9, atol=1e-12)
    assert co.reflight["max_pitch_rate_deg_s"] <= math.degrees(lim) * (1 + 1e-6)
    assert abs(co.resim["final_dV_m_s"]) < 0.5 and abs(co.resim["final_dgamma_deg"]) < 0.01
    assert co.reflight["within_tolerance"]


def test_collocation_without_the_limit_reports_the_attitude_jumps(prob):
    """pitch_rate_max None: piecewise-constant alpha, whose attitude jumps at the interval ends (infinite rate)."""
    pytest.importorskip("casadi")
    from solver.baselines.collocation import solve_collocation
    co = solve_collocation(prob.replace(constraints={"pitch_rate_max": None}), 10, 15, guesses=("linear",),
                           continuation=(1.0,), polish=False)
    assert co.formulation == "alpha" and co.theta is None and co.alpha.size == co.knots.size - 1
    assert co.summary["max_attitude_jump_deg"] > 0.01
    assert co.summary["max_pitch_rate_deg_s"] == math.inf
    assert math.isnan(co.summary["pitch_rate_limit_deg_s"])


def _flight_dict(prob):
    """A trajectory dict shaped as Solution.trajectory (t, V, gamma, m, h, beta, alpha, theta): the problem's
    eq 9 program flown to h_f, standing in for a network solution."""
    P, tab = pack(prob)
    fl = fly(prob, ProgramAlpha(P), 0.0, initial_state(prob), float(P[P_T2]), stop_altitude=prob.target_altitude,
             P=P, tab=tab, max_step=1.0)
    return dict(t=fl.t, V=fl.y[:, 0], gamma=fl.y[:, 1], m=fl.y[:, 2], h=fl.h, beta=fl.y[:, 4], alpha=fl.alpha,
                theta=fl.y[:, 1] + fl.alpha)


def test_network_guess_from_a_trajectory_dict(prob):
    pytest.importorskip("casadi")
    from solver.baselines.collocation import DEGREE, RATE_SCALE, SCALE, _NLP, guess_network, solve_collocation
    traj = _flight_dict(prob)
    nlp = _NLP(prob, 8, 12)
    g = guess_network(nlp, traj)
    assert g["tf"] == pytest.approx(min(max(traj["t"][-1], nlp.t1 + 20.0), nlp.t2))
    for ph, n in enumerate(nlp.n):
        assert g["X"][ph].shape == (6, n * (DEGREE + 1) + 1) and g["U"][ph].shape == (n,)
        assert np.all(np.abs(g["U"][ph]) * RATE_SCALE <= prob.constraints.pitch_rate_max * (1 + 1e-12))
    assert g["X"][0][5, 0] == pytest.approx(prob.mission.gamma0)            # alpha = 0 at lift-off
    assert g["X"][1][5, 0] == pytest.approx(g["X"][0][5, -1])               # theta continuous at staging
    s1 = prob.vehicle.stages[0]
    assert g["X"][1][2, 0] * SCALE[2] == pytest.approx(g["X"][0][2, -1] * SCALE[2] - s1.inert_mass)
    # A Solution-like object (its .trajectory) is read the same way; bad input is a clear error.
    from types import SimpleNamespace
    g2 = guess_network(nlp, SimpleNamespace(trajectory=traj))
    np.testing.assert_array_equal(g2["X"][1], g["X"][1])
    with pytest.raises(ValueError, match="lacks column"):
        guess_network(nlp, {k: v for k, v in traj.items() if k != "m"})
    with pytest.raises(ValueError, match="network="):
        solve_collocation(prob, 8, 12, guesses=("network",))
    with pytest.raises(ValueError, match="unknown initial guess"):
        solve_collocation(prob, 8, 12, guesses=("nework",), network=traj)
    # The whole path: the collocation from that guess converges.
    co = solve_collocation(prob, 10, 15, guesses=("network",), network=traj, polish=False)
    assert co.success and co.guess == "network", co.status
    assert [st["q_alpha_factor"] for st in co.runs[0].stages] == [1.0]
    assert co.summary["max_pitch_rate_deg_s"] <= math.degrees(prob.constraints.pitch_rate_max) * (1 + 1e-6)


def test_cli_solve_polish_prints_both_margins(tmp_path, capsys):
    pytest.importorskip("casadi")
    import json

    from explorer.cli import main
    rc = main(["solve", "--quiet", "--no-resim", "--polish", "--polish-mesh", "10,15", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    table = out[out.index("polished (collocation)"):]
    line = next(ln for ln in table.splitlines() if ln.startswith("last-stage propellant left"))
    assert line.count(" kg") == 2, line          # the network's margin and the polished one
    assert "polished (collocation)" in out and "max |d theta/dt|" in out and "polished - network" in out
    data = json.loads((tmp_path / "polished.json").read_text())
    assert data["guess"] == "network" and data["summary"]["propellant_left_kg"] > 0
    assert data["summary"]["max_pitch_rate_deg_s"] <= 2.0 * (1 + 1e-6)
    head = (tmp_path / "polished.csv").read_text().splitlines()[0]
    assert head.startswith("t [s],") and "theta_dot [rad/s]" in head


def test_cli_polish_failures_are_one_line(prob, tmp_path, monkeypatch):
    """No casadi, or a collocation that raises: one line each, no traceback, no files."""
    import io
    import sys
    from types import SimpleNamespace

    from explorer import cli
    sol = SimpleNamespace(status="optimal", trajectory=_flight_dict(prob), summary={}, resim={})
    monkeypatch.setitem(sys.modules, "casadi", None)      # import casadi -> ImportError
    buf = io.StringIO()
    assert cli.polish(prob, sol, (10, 15), tmp_path, file=buf) is None
    assert buf.getvalue().count("\n") == 1 and "casadi is not importable" in buf.getvalue()
    monkeypatch.delitem(sys.modules, "casadi")
    pytest.importorskip("casadi")
    import solver.baselines.collocation as colloc

    def boom(*a, **k):
        raise RuntimeError("Error in Opti::solve [OptiNode] at .../casadi/core/optistack.cpp:217:\nmore")
    monkeypatch.setattr(colloc, "solve_collocation", boom)
    buf = io.StringIO()
    assert cli.polish(prob, sol, (10, 15), tmp_path, file=buf) is None
    lines = buf.getvalue().splitlines()
    assert lines[-1].startswith("polish: collocation failed: RuntimeError: Error in Opti::solve") and len(lines) == 2
    assert not (tmp_path / "polished.json").exists()

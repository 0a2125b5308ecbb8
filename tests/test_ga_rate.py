"""The GA's flights under the pitch-rate limit: a rate-limited attitude that follows the eq 9 program."""
import math

import numpy as np
import pytest

from solver import default_problem
from solver.baselines.common import resimulate_baseline
from solver.model.simulate import initial_state
from solver.baselines.fastsim import R_MAXALPHA, R_MAXQA, R_MAXRATE, R_STATUS, R_T, R_V, ST_TARGET
from solver.baselines.ga import flight, run_ga
from solver.model.physics import alpha_program_v
from solver.model.params import P_T2
from solver.model.simulate import ProgramAlpha, fly

DEG = math.pi / 180
RATE_SLACK = 1e-9   # relative: theta + w dt - theta over dt rounds to within a few ulp of w
#: A pitch-over far faster than 2 deg/s (a 5 s time constant), so the limit binds through the stage-1 hump.
AGGRESSIVE = np.array([5.0, 15.0 * DEG, 5.0, -15.0 * DEG])
#: The design test_baselines.py flies: a gentle hump that crosses t1.
GENTLE = np.array([8.0, 6.0 * DEG, 30.0, -3.0 * DEG])


@pytest.fixture(scope="module")
def prob():
    return default_problem()


@pytest.fixture(scope="module")
def prob_off(prob):
    return prob.replace(constraints={"pitch_rate_max": None})


def _rates(t, theta):
    """Finite differences of theta over the flight's own points (rows at the same time skipped)."""
    dt, dth = np.diff(t), np.diff(theta)
    ok = dt > 0
    return dth[ok] / dt[ok]


@pytest.mark.parametrize("limit_deg", [2.0, 0.5])
def test_flight_under_the_limit_never_exceeds_it(prob, limit_deg):
    lim = limit_deg * DEG
    p = prob.replace(constraints={"pitch_rate_max": lim})
    fl = flight(p, AGGRESSIVE)
    rates = _rates(fl.t, fl.theta)
    assert np.max(np.abs(rates)) <= lim * (1 + RATE_SLACK)
    assert np.max(np.abs(rates)) == pytest.approx(lim, rel=1e-9)   # the limit binds: the test means something
    assert fl.res[R_MAXRATE] <= lim
    # The attitude is continuous across staging: the two rows at t1 have one theta.
    assert not fl.jumps
    traj = fl.trajectory()
    assert np.max(np.abs(traj["theta_dot"])) <= lim * (1 + RATE_SLACK)
    np.testing.assert_array_equal(traj["theta"], fl.theta)
    # The aerodynamics see alpha = theta - gamma, which lags the program while the rate is saturated.
    np.testing.assert_allclose(traj["alpha"], fl.theta - fl.y[:, 1], rtol=0, atol=1e-15)
    assert np.max(np.abs(fl.alpha - alpha_program_v(fl.t, fl.P))) > 1.0 * DEG
    assert fl.res[R_MAXQA] == pytest.approx(float(np.max(np.abs(traj["q_alpha"]))), rel=1e-9)
    assert fl.res[R_MAXALPHA] == pytest.approx(float(np.max(np.abs(fl.alpha))), rel=1e-12)


def test_attitude_reflown_with_solve_ivp_agrees(prob):
    """The RK4 flight's own attitude (PiecewiseAttitude on its theta) re-flown at rtol 1e-10."""
    fl = flight(prob, AGGRESSIVE)
    resim, refl, rt = resimulate_baseline(fl.problem, fl.t, fl.y, fl.control(), float(fl.t[-1]), P=fl.P, tab=fl.tab)
    assert abs(resim["max_dh_m"]) < 1.0
    assert abs(resim["final_dV_m_s"]) < 0.01
    assert abs(resim["final_dgamma_deg"]) < 1e-3
    assert np.max(np.abs(_rates(rt["t"], rt["theta"]))) <= prob.constraints.pitch_rate_max * (1 + 1e-6)


def test_limit_off_reproduces_the_alpha_program_flight(prob_off):
    """With the limit off the attitude is the program's: the same flight as before the attitude existed,
    i.e. eq 9 flown directly (solve_ivp at rtol 1e-10), to the RK4's accuracy."""
    for x in (GENTLE, AGGRESSIVE):
        fl = flight(prob_off, x)
        P, p2 = fl.P, fl.problem
        assert fl.jumps       # eq 9's jump at t1 is flown as a jump, as the program does
        after = np.ones(fl.t.size, bool)
        after[np.flatnonzero(np.diff(fl.t) == 0) + 1] = False   # alpha_program_v(t1) is the left-hand value
        assert np.max(np.abs(fl.alpha - alpha_program_v(fl.t, P))[after]) < 0.05 * DEG
        ref = fly(p2, ProgramAlpha(P), 0.0, initial_state(p2), float(P[P_T2]), stop_altitude=p2.target_altitude,
                  P=P, tab=fl.tab)
        assert int(fl.res[R_STATUS]) == ST_TARGET and ref.status == "target_altitude"
        assert fl.res[R_T] == pytest.approx(ref.t[-1], abs=0.02)
        assert fl.res[R_V] == pytest.approx(ref.y[-1, 0], abs=0.5)
        resim, _, _ = resimulate_baseline(p2, fl.t, fl.y, ProgramAlpha(P), float(fl.t[-1]), P=P, tab=fl.tab)
        assert abs(resim["final_dV_m_s"]) < 0.1
        assert abs(resim["final_dgamma_deg"]) < 0.005
        assert abs(resim["max_dh_m"]) < 10.0
    # Against the RK4 of the plain program (before the attitude, commit 9518f9c) on GENTLE:
    # h_f at 141.10645 s, V 3239.2222 m/s, gamma 62.6082 deg, m 3716.628 kg.
    r = flight(prob_off, GENTLE).res
    assert r[R_T] == pytest.approx(141.10645, abs=0.01)
    assert r[R_V] == pytest.approx(3239.2222, abs=0.5)
    assert math.degrees(r[R_V + 1]) == pytest.approx(62.6082, abs=0.01)
    assert r[R_V + 2] == pytest.approx(3716.628, abs=0.5)


def test_tiny_ga_returns_a_rate_respecting_best(prob):
    lim = prob.constraints.pitch_rate_max
    ga = run_ga(prob, pop_size=6, n_gen=3, seed=7)
    assert np.all(ga.archive["R"][:, R_MAXRATE] <= lim)
    tr = ga.trajectory
    assert np.max(np.abs(_rates(tr["t"], tr["theta"]))) <= lim * (1 + RATE_SLACK)
    assert np.max(np.abs(tr["theta_dot"])) <= lim * (1 + RATE_SLACK)
    s = ga.summary
    assert s["max_pitch_rate_deg_s"] <= math.degrees(lim) * (1 + RATE_SLACK)
    assert s["pitch_rate_limit_deg_s"] == pytest.approx(math.degrees(lim))
    assert s["max_attitude_jump_deg"] == 0.0
    assert ga.fast["max_pitch_rate_deg_s"] <= math.degrees(lim) * (1 + RATE_SLACK)
    # The re-flight flies the same attitude and lands where the RK4 did.
    assert ga.reflight["max_pitch_rate_deg_s"] <= math.degrees(lim) * (1 + 1e-6)
    assert abs(ga.resim["final_dh_m"]) < 1.0 and abs(ga.resim["final_dV_m_s"]) < 0.01

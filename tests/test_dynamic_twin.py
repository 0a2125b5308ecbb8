"""An independent twin of one dynamic-mode arc: fly_arc (fixed-step RK4, fast atmosphere table) against
scipy's DOP853 on the same eqs 1-5, attitude, staging and landing rule.

fly_arc flies a pitch attitude theta(t) that is linear over each of its steps (rate-limited, aimed at the
commanded alpha inside the alpha and q*alpha limits). The twin takes that attitude history from fly_arc's
step record and checks the rest independently: alpha = theta(t) - gamma in eqs 1-5 (solver.model.physics.eom,
with the exact U.S. 1976 atmosphere `atmosphere` instead of the 25 m log-linear table `atmosphere_fast`
that fly_arc reads), the integration split at t1 (stage-1 inert mass dropped) and t2 (burnout), and a
terminal event at r = r_next. The attitude law itself is checked against the Problem's limits: every step's
rate within the pitch-rate limit and the flown alpha within min(alpha_max, (q alpha)_max / q).

What the comparison tolerates:
- RK4's truncation error at dt_max = 0.5 s (below dynamic.high_altitude) and dt_max_high = 2.0 s (above it).
  It dominates every multi-step case: halving both caps cuts it 14x on the smooth burnout arc (dt^4) and
  1.3-40x elsewhere (the bilinear aero table's Mach kinks and the saturation and stage kinks cost orders);
- the fast atmosphere table's interpolation error (~2e-6 relative in rho and p, params.py): flying the twin
  on the table instead moves the landed V by 5e-6 m/s on the lift-off arcs (all of the 1-step first arc's
  6e-8 m/s), by < 2e-7 m/s above 20 km and not at all above 86 km, inside the RK4 error;
- fly_arc's landing acceptance |r - r_next| <= LAND_TOL_M = 1 mm. It is checked on its own, then fly_arc's
  landed state is moved onto r_next by one Euler step of the twin's right-hand side over (r_next - r) / rdot
  (< 3e-6 s; the remainder is ~1e-10 or less), so the asserts see the integration error alone.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from solver import default_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.model.params import P_MU, pack
from solver.model.physics import atmosphere, eom, phase_at
from solver.network.modes.dynamic import DynamicModel
from solver.network.modes.kernels_dynamic import (ARC_LANDED, FA_BETA, FA_GAMMA, FA_M, FA_QA_MAX, FA_R, FA_SAT_DOWN,
                                                   FA_SAT_UP, FA_STATUS, FA_STEPS, FA_T, FA_THETA, FA_V, LAND_TOL_M,
                                                   LIMIT_SLACK, N_REC, REC_GAMMA, REC_R, REC_T, REC_THETA, REC_V,
                                                   fly_arc)

DEG = math.pi / 180
# DOP853 settings of the twin. rtol 1e-10 alone is not enough on the staging arc (41 evaluations, and itself
# off by 1.4e-5 m/s, 25x the RK4 error there); 1e-12 with a 0.25 s step cap agrees with rtol 1e-13 and a
# 0.1 s cap to < 1e-7 m/s, 1e-10 rad and 1e-8 kg on every case here.
TWIN_RTOL = 1e-12
TWIN_ATOL = np.array([1e-9, 1e-13, 1e-9, 1e-7, 1e-15])   # V m/s, gamma rad, m kg, r m, beta rad
TWIN_MAX_STEP = 0.25   # s


# ------------------------------------------------------------------------------------------------ the twin

class Twin:
    """Eqs 1-5 of one arc, integrated by solve_ivp, with the arc kernel's rules re-implemented."""

    def __init__(self, problem, *, theta_offset=0.0, drop_inert=True, mu_scale=1.0):
        self.problem = problem
        self.P, self.tab = pack(problem)
        self.P[P_MU] *= mu_scale   # 1 but in the gravity perturbation below
        mi, v, c = problem.mission, problem.vehicle, problem.constraints
        self.R0 = mi.R0
        self.t1, self.t2 = mi.t0 + v.t1, mi.t0 + v.t2         # absolute stage times, from the Problem
        self.alpha_max, self.qa_max = c.alpha_max, c.q_alpha_max
        self.drop = v.stages[0].inert_mass   # from the Problem, not the phase table the kernels read
        self.theta_offset, self.drop_inert = theta_offset, drop_inert

    def q(self, V, r):
        t = self.tab
        rho = atmosphere(r - self.R0, t.atm_h, t.atm_t, t.atm_logp, t.atm_logrho)[0]
        return 0.5 * rho * V * V

    def limit(self, V, r):
        """min(alpha_max, (q alpha)_max / q)."""
        q = self.q(V, r)
        return self.alpha_max if q * self.alpha_max <= self.qa_max else self.qa_max / q

    def rhs(self, theta, stage):
        def f(t, y):
            a = theta(t) + self.theta_offset - y[1]
            return eom(t, y[0], y[1], y[2], y[3], a, stage, self.P, *self.tab)
        return f

    def fly(self, start, theta, r_next):
        """(t, V, gamma, m, r, beta) where r first reaches r_next (climbing)."""
        t, V, g, m, r, b = start
        y = np.array([V, g, m, r, b], float)

        def land(_, yy):
            return yy[3] - r_next
        land.terminal, land.direction = True, 1
        ends = [x for x in (self.t1, self.t2) if x > t] + [t + 2000.0]
        for te in ends:
            stage = phase_at(0.5 * (t + te), self.P)
            out = solve_ivp(self.rhs(theta, stage), (t, te), y, method="DOP853", rtol=TWIN_RTOL, atol=TWIN_ATOL,
                            max_step=TWIN_MAX_STEP, events=land)
            assert out.status >= 0, out.message
            if out.status == 1:
                return (out.t_events[0][0], *out.y_events[0][0])
            t, y = te, out.y[:, -1].copy()
            if te == self.t1 and self.drop_inert:
                y[2] -= self.drop
        raise AssertionError("the twin never reached r_next")

    def to_radius(self, state, theta, r_next):
        """A state within millimetres of r_next moved onto it by one Euler step of the twin's eqs."""
        t, V, g, m, r, b = state
        tau = (r_next - r) / (V * math.sin(g))
        d = self.rhs(theta, phase_at(t, self.P))(t, np.array([V, g, m, r, b]))
        return (t + tau, V + tau * d[0], g + tau * d[1], m + tau * d[2], r_next, b + tau * d[4])


# ------------------------------------------------------------------------------------------------ the cases

def build_cases():
    """(problem, model, {name: (start state, commanded alpha, r_next)})."""
    prob = default_problem()
    model = DynamicModel(prob)   # fly_arc's P and fast tables, as the sweep passes them
    mi = prob.mission
    launch = (mi.t0, mi.initial_speed, mi.gamma0, prob.vehicle.liftoff_mass, model.radii[0], mi.beta0, mi.gamma0)
    # Start states on a real path: the 30-layer default network's solution, at its layer landings (unpolished:
    # the tolerances below were measured on its path).
    coarse = prob.replace(dynamic={"layers": 30, "gamma_bins": 64, "n_controls": 7, "polish_knots": 0})
    sol = solve(coarse.replace(options={"resimulate": False}))
    tr, radii = sol.trajectory, DynamicModel.layer_radii(coarse)

    def on_path(j):
        k = np.flatnonzero(np.abs(tr["h"] + mi.R0 - radii[j]) <= LAND_TOL_M)[0]
        return ((tr["t"][k], tr["V"][k], tr["gamma"][k], tr["m"][k], radii[j], tr["beta"][k], tr["theta"][k]),
                tr["alpha_cmd"][k])

    cases = {
        # The network's first arc: 381 m/s at lift-off, q = 89 kPa, so +20 deg is clipped to (q alpha)_max / q.
        "liftoff_first_arc": (launch, 20 * DEG, model.radii[1]),
        # Lift-off to the default grid's layer 10 (2.55 km): 13 steps, q*alpha saturated throughout.
        "liftoff_to_2.5km": (launch, -20 * DEG, model.radii[10]),
        # Mid-atmosphere (24 -> 30 km, q 22 -> 12 kPa): -8.9 deg stays inside min(alpha_max, 5000 Pa / q).
        "mid_atmosphere": (on_path(9)[0], -(2 / 3) ** 2 * 20 * DEG, radii[10]),
        # 66.9 -> 76.1 km on the path's own control, across t1 = 81.87 s (stage-1 inert mass dropped).
        "staging": (*on_path(15), radii[16]),
        # 118.9 -> 131.1 km, above dynamic.high_altitude: the 2 s step (dt_max_high).
        "high_long_step": (*on_path(20), radii[21]),
        # 233 km to 300 km (above the top layer) at +20 deg: across t2 = 271.98 s (burnout, then a coast).
        "burnout": (on_path(28)[0], 20 * DEG, mi.R0 + 300e3),
    }
    return prob, model, cases


@pytest.fixture(scope="module")
def setup():
    return build_cases()


# Measured |fly_arc - twin| at the landing (fly_arc moved onto r_next), default dt_max 0.5 s / dt_max_high 2 s,
# with the twin flying fly_arc's own attitude history: see TOL (10x the measured errors, rounded up, floored
# at 1e-9 s, 1e-6 m/s, 1e-9 rad, 1e-6 kg, 1e-13 rad). It is RK4 truncation and the atmosphere table; a
# wrong model costs orders more: an attitude 0.1 deg off, a missing 1600 kg inert drop, or gravity 0.1 % off
# (test_twin_tells_a_wrong_model_apart).
TOL = {                  # t (s), V (m/s), gamma (rad), m (kg), beta (rad); measured: 10x below these
    "liftoff_first_arc": (1e-9, 1e-6, 1e-9, 1e-6, 1e-13),
    "liftoff_to_2.5km": (4e-5, 3e-3, 2e-6, 8e-3, 1e-10),
    "mid_atmosphere": (9e-8, 4e-5, 8e-8, 2e-5, 4e-11),
    "staging": (6e-9, 1e-5, 7e-9, 1e-6, 2e-11),
    "high_long_step": (8e-8, 1e-6, 1e-9, 2e-6, 4e-11),
    "burnout": (8e-6, 3e-3, 2e-7, 1e-6, 2e-10),
}
FIELDS = ("t", "V", "gamma", "m", "beta")


def attitude_of(start, rec, n):
    """theta(t) of fly_arc's record: linear between its step points, from the start."""
    t = np.concatenate([[start[0]], rec[:n, REC_T]])
    th = np.concatenate([[start[6]], rec[:n, REC_THETA]])
    keep = np.concatenate([[True], np.diff(t) > 0])   # the staging instant repeats no time
    t, th = t[keep], th[keep]
    return lambda x: float(np.interp(x, t, th)), t, th


def fly_both(setup, name, **twin_kw):
    prob, model, cases = setup
    start, ac, r_next = cases[name]
    rec = np.zeros((4000, N_REC))
    res = fly_arc(*start, ac, r_next, model.P, *model.arc_tables, rec)
    assert res[FA_STATUS] == ARC_LANDED
    assert abs(res[FA_R] - r_next) <= LAND_TOL_M
    theta, _, _ = attitude_of(start, rec, int(res[FA_STEPS]))
    twin = Twin(prob, **twin_kw)
    ref = twin.fly(start[:6], theta, r_next)
    got = twin.to_radius(tuple(res[k] for k in (FA_T, FA_V, FA_GAMMA, FA_M, FA_R, FA_BETA)), theta, r_next)
    err = np.abs(np.array([got[0] - ref[0], got[1] - ref[1], got[2] - ref[2], got[3] - ref[3], got[5] - ref[5]]))
    return res, ref, err, rec


@pytest.mark.parametrize("name", list(TOL))
def test_fly_arc_matches_its_twin(setup, name):
    prob, model, cases = setup
    start, ac, r_next = cases[name]
    res, ref, err, rec = fly_both(setup, name)
    n = int(res[FA_STEPS])
    twin = Twin(prob)
    c = prob.constraints
    # The attitude law: continuous from the start, every step within the rate limit, alpha within its limit.
    _, t, th = attitude_of(start, rec, n)
    rate = np.abs(np.diff(th) / np.diff(t))
    assert rate.max() <= c.pitch_rate_max * (1 + 1e-9), f"{name}: pitch rate {np.degrees(rate.max()):.4f} deg/s"
    alpha = rec[:n, REC_THETA] - rec[:n, REC_GAMMA]
    lim = np.array([twin.limit(V, r) for V, r in zip(rec[:n, REC_V], rec[:n, REC_R])])
    assert np.all(np.abs(alpha) <= lim * (1 + LIMIT_SLACK)), f"{name}: alpha beyond its limit"
    assert res[FA_THETA] == rec[n - 1, REC_THETA]
    lim0 = twin.limit(start[1], start[4])   # the alpha limit at the start
    # Each case exercises what it is named for.
    if name.startswith("liftoff"):
        assert lim0 < c.alpha_max / 5                # clipped hard at (q alpha)_max / q
        assert res[FA_SAT_UP] if ac > 0 else res[FA_SAT_DOWN]   # held at the rate or the q*alpha limit
    if name == "liftoff_first_arc":   # one short step: the rate limit binds before q*alpha does
        assert rate.min() == pytest.approx(c.pitch_rate_max, rel=1e-9) and res[FA_QA_MAX] < c.q_alpha_max
    if name == "liftoff_to_2.5km":    # the attitude turns at the rate limit until alpha rides the q*alpha limit
        assert res[FA_QA_MAX] == pytest.approx(c.q_alpha_max, rel=1e-2) and res[FA_QA_MAX] <= c.q_alpha_max
    if name == "mid_atmosphere":
        assert not (res[FA_SAT_UP] or res[FA_SAT_DOWN]) and 0 < res[FA_QA_MAX] < c.q_alpha_max
        assert abs(ac) < lim0 < c.alpha_max   # the q*alpha limit is below alpha_max, but above this command
    if name == "staging":
        assert start[0] < twin.t1 < res[FA_T]
    if name == "high_long_step":
        assert start[4] - prob.mission.R0 > prob.dynamic.high_altitude and n >= 4
    if name == "burnout":
        assert start[0] < twin.t2 < res[FA_T]
    bad = [f"{f}: |fly_arc - twin| = {e:.2e} > {tol:.0e}" for f, e, tol in zip(FIELDS, err, TOL[name]) if not e <= tol]
    assert not bad, f"{name}: " + "; ".join(bad)


@pytest.mark.parametrize("name,perturbation", [("liftoff_to_2.5km", dict(theta_offset=0.1 * DEG)),
                                               ("staging", dict(drop_inert=False)),
                                               ("high_long_step", dict(mu_scale=1.001))])
def test_twin_tells_a_wrong_model_apart(setup, name, perturbation):
    """The bounds are tight enough: a twin with one rule wrong misses them on the case that exercises it."""
    _, _, err, _ = fly_both(setup, name, **perturbation)
    assert np.any(err > np.array(TOL[name]) * 100)

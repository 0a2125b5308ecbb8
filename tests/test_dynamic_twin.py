"""An independent twin of one dynamic-mode arc: fly_arc (fixed-step RK4, fast atmosphere table) against
scipy's DOP853 on the same eqs 1-5, saturation, staging and landing rule.

The twin shares only the right-hand side of eqs 1-5 (solver.model.physics.eom, with the exact U.S. 1976
atmosphere `atmosphere` instead of the 25 m log-linear table `atmosphere_fast` that fly_arc reads) and
stage_at. Everything the arc kernel adds on top is re-done here from the Problem: alpha clipped at
min(alpha_max, (q alpha)_max / q) at every evaluation, the integration split at t1 (stage-1 inert mass dropped)
and t2 (burnout), and a terminal event at r = r_next.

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

from solver import default_problem, solve
from solver.model.params import P_DROP1, P_MU, pack
from solver.model.physics import atmosphere, eom, stage_at
from solver.network.modes.dynamic import DynamicModel
from solver.network.modes.kernels_dynamic import (ARC_LANDED, FA_BETA, FA_GAMMA, FA_M, FA_QA_MAX, FA_R, FA_SATURATED,
                                                   FA_STATUS, FA_STEPS, FA_T, FA_V, LAND_TOL_M, fly_arc)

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

    def __init__(self, problem, *, saturate=True, drop_inert=True, mu_scale=1.0):
        self.problem = problem
        self.P, self.tab = pack(problem)
        self.P[P_MU] *= mu_scale   # 1 but in the gravity perturbation below
        mi, v, c = problem.mission, problem.vehicle, problem.constraints
        self.R0 = mi.R0
        self.t1, self.t2 = mi.t0 + v.t1, mi.t0 + v.t2         # absolute stage times, from the Problem
        self.alpha_max, self.qa_max = c.alpha_max, c.q_alpha_max
        self.drop = self.P[P_DROP1]
        assert self.drop == v.stages[0].inert_mass
        self.saturate, self.drop_inert = saturate, drop_inert

    def q(self, V, r):
        t = self.tab
        rho = atmosphere(r - self.R0, t.atm_h, t.atm_t, t.atm_logp, t.atm_logrho)[0]
        return 0.5 * rho * V * V

    def alpha(self, ac, V, r):
        """|alpha| <= min(alpha_max, (q alpha)_max / q)."""
        if not self.saturate:
            return ac
        q = self.q(V, r)
        lim = self.alpha_max if q * self.alpha_max <= self.qa_max else self.qa_max / q
        return min(max(ac, -lim), lim)

    def rhs(self, ac, stage):
        def f(t, y):
            a = self.alpha(ac, y[0], y[3])
            return eom(t, y[0], y[1], y[2], y[3], a, stage, self.P, *self.tab)
        return f

    def fly(self, start, ac, r_next):
        """(t, V, gamma, m, r, beta) where r first reaches r_next (climbing)."""
        t, V, g, m, r, b = start
        y = np.array([V, g, m, r, b], float)

        def land(_, yy):
            return yy[3] - r_next
        land.terminal, land.direction = True, 1
        ends = [x for x in (self.t1, self.t2) if x > t] + [t + 2000.0]
        for te in ends:
            stage = stage_at(0.5 * (t + te), self.P)
            out = solve_ivp(self.rhs(ac, stage), (t, te), y, method="DOP853", rtol=TWIN_RTOL, atol=TWIN_ATOL,
                            max_step=TWIN_MAX_STEP, events=land)
            assert out.status >= 0, out.message
            if out.status == 1:
                return (out.t_events[0][0], *out.y_events[0][0])
            t, y = te, out.y[:, -1].copy()
            if te == self.t1 and self.drop_inert:
                y[2] -= self.drop
        raise AssertionError("the twin never reached r_next")

    def to_radius(self, state, ac, r_next):
        """A state within millimetres of r_next moved onto it by one Euler step of the twin's eqs."""
        t, V, g, m, r, b = state
        tau = (r_next - r) / (V * math.sin(g))
        d = self.rhs(ac, stage_at(t, self.P))(t, np.array([V, g, m, r, b]))
        return (t + tau, V + tau * d[0], g + tau * d[1], m + tau * d[2], r_next, b + tau * d[4])


# ------------------------------------------------------------------------------------------------ the cases

def build_cases():
    """(problem, model, {name: (start state, commanded alpha, r_next)})."""
    prob = default_problem()
    model = DynamicModel(prob)   # fly_arc's P and fast tables, as the sweep passes them
    mi = prob.mission
    launch = (mi.t0, mi.initial_speed, mi.gamma0, prob.vehicle.liftoff_mass, model.radii[0], mi.beta0)
    # Start states on a real path: the 30-layer default network's solution, at its layer landings.
    coarse = prob.replace(dynamic={"layers": 30, "gamma_bins": 64, "n_controls": 7})
    sol = solve(coarse.replace(options={"resimulate": False}))
    tr, radii = sol.trajectory, DynamicModel.layer_radii(coarse)

    def on_path(j):
        k = np.flatnonzero(np.abs(tr["h"] + mi.R0 - radii[j]) <= LAND_TOL_M)[0]
        return (tr["t"][k], tr["V"][k], tr["gamma"][k], tr["m"][k], radii[j], tr["beta"][k]), tr["alpha_cmd"][k]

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


# Measured |fly_arc - twin| at the landing (fly_arc moved onto r_next), default dt_max 0.5 s / dt_max_high 2 s:
#                       t (s)     V (m/s)   gamma (rad)  m (kg)    beta (rad)
#   liftoff_first_arc   8.2e-12   6.4e-08   2.6e-11      1.7e-09   5.0e-17   (all of it the atmosphere table's)
#   liftoff_to_2.5km    1.1e-06   1.6e-04   1.6e-07      2.3e-04   8.5e-14
#   mid_atmosphere      1.4e-08   1.1e-05   1.1e-08      3.0e-06   6.1e-12
#   staging             3.6e-09   5.5e-07   2.4e-10      8.7e-08   2.1e-12
#   high_long_step      7.7e-09   3.3e-08   8.2e-11      1.9e-07   3.6e-12
#   burnout             8.9e-07   2.8e-04   1.4e-08      1.1e-11   2.7e-10
# Halving both dt caps cuts them 1.3-40x (the burnout arc, smooth: 14x, i.e. dt^4; the Mach-table, saturation
# and stage kinks cost orders elsewhere), so this is RK4 truncation; the twin itself agrees with rtol 1e-13 to
# < 1e-7 m/s. The bounds are 10x the measured errors rounded up to one significant figure, floored at
# (1e-9 s, 1e-6 m/s, 1e-9 rad, 1e-6 kg, 1e-13 rad) near the twin's and the table's own accuracy. A real bug costs
# orders more: no q*alpha clip (20 deg flown instead of 3.2 deg at lift-off), a missing 1600 kg inert drop,
# or gravity 0.1 % off (test_twin_tells_a_wrong_model_apart).
TOL = {                  # t (s), V (m/s), gamma (rad), m (kg), beta (rad)
    "liftoff_first_arc": (1e-9, 1e-6, 1e-9, 1e-6, 1e-13),
    "liftoff_to_2.5km": (2e-5, 2e-3, 2e-6, 3e-3, 9e-13),
    "mid_atmosphere": (2e-7, 2e-4, 2e-7, 3e-5, 7e-11),
    "staging": (4e-8, 6e-6, 3e-9, 1e-6, 3e-11),
    "high_long_step": (8e-8, 1e-6, 1e-9, 2e-6, 4e-11),
    "burnout": (9e-6, 3e-3, 2e-7, 1e-6, 3e-9),
}
FIELDS = ("t", "V", "gamma", "m", "beta")


def fly_both(setup, name, **twin_kw):
    prob, model, cases = setup
    start, ac, r_next = cases[name]
    res = fly_arc(*start, ac, r_next, model.P, *model.arc_tables, np.zeros((0, 8)))
    assert res[FA_STATUS] == ARC_LANDED
    assert abs(res[FA_R] - r_next) <= LAND_TOL_M
    twin = Twin(prob, **twin_kw)
    ref = twin.fly(start, ac, r_next)
    got = twin.to_radius(tuple(res[k] for k in (FA_T, FA_V, FA_GAMMA, FA_M, FA_R, FA_BETA)), ac, r_next)
    err = np.abs(np.array([got[0] - ref[0], got[1] - ref[1], got[2] - ref[2], got[3] - ref[3], got[5] - ref[5]]))
    return res, ref, err


@pytest.mark.parametrize("name", list(TOL))
def test_fly_arc_matches_its_twin(setup, name):
    prob, model, cases = setup
    start, ac, r_next = cases[name]
    res, ref, err = fly_both(setup, name)
    # Each case exercises what it is named for.
    twin = Twin(prob)
    c = prob.constraints
    lim0 = min(c.alpha_max, c.q_alpha_max / twin.q(start[1], start[4]))   # the alpha limit at the start
    if name.startswith("liftoff"):
        assert lim0 < c.alpha_max / 5                # clipped hard at (q alpha)_max / q
        assert res[FA_SATURATED] and res[FA_QA_MAX] == pytest.approx(c.q_alpha_max, rel=1e-9)
    if name == "mid_atmosphere":
        assert not res[FA_SATURATED] and 0 < res[FA_QA_MAX] < c.q_alpha_max
        assert abs(ac) < lim0 < c.alpha_max   # the q*alpha limit is below alpha_max, but above this command
    if name == "staging":
        assert start[0] < twin.t1 < res[FA_T]
    if name == "high_long_step":
        assert start[4] - prob.mission.R0 > prob.dynamic.high_altitude and int(res[FA_STEPS]) >= 4
    if name == "burnout":
        assert start[0] < twin.t2 < res[FA_T]
    bad = [f"{f}: |fly_arc - twin| = {e:.2e} > {tol:.0e}" for f, e, tol in zip(FIELDS, err, TOL[name]) if not e <= tol]
    assert not bad, f"{name}: " + "; ".join(bad)


@pytest.mark.parametrize("name,perturbation", [("liftoff_to_2.5km", dict(saturate=False)),
                                               ("staging", dict(drop_inert=False)),
                                               ("high_long_step", dict(mu_scale=1.001))])
def test_twin_tells_a_wrong_model_apart(setup, name, perturbation):
    """The bounds are tight enough: a twin with one rule wrong misses them on the case that exercises it."""
    _, _, err = fly_both(setup, name, **perturbation)
    assert np.any(err > np.array(TOL[name]) * 100)

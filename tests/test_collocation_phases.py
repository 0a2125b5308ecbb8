"""Multi-phase collocation (solver.baselines.collocation_phases): the Delta III benchmark (Betts, Example 6.15) at
its published optimum, its maximum-payload variant, the terminal conditions' independence, the model against
its numpy twin, and small meshes with coasts, a free launch time and a custom atmosphere."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from solver.baselines import collocation_phases as cp

DEG = math.pi / 180.0
COARSE = (4, 4, 6, 33)           # ~20 s intervals: ~1 s to solve, ~5.7 kg short of the optimum
COARSE_SHORTFALL_KG = 8.0
BETTS_TOL_KG = 1.0
ANGLE_TOL_RAD = 1e-8
A_TOL_M = 1.0
E_TOL = 1e-8


def check_elements(err: dict):
    assert abs(err["da"]) < A_TOL_M and abs(err["de"]) < E_TOL and abs(err["di"]) < ANGLE_TOL_RAD
    for k in ("draan", "dargp"):
        assert math.isnan(err[k]) or abs(err[k]) < ANGLE_TOL_RAD


@pytest.fixture(scope="module")
def delta3():
    return cp.delta3_phases()


@pytest.fixture(scope="module")
def best(delta3):
    return cp.solve_phases(**delta3)


def test_delta3_data(delta3):
    """The derived flows and masses: Isp by the brief's formula, the lift-off mass and the last phase's drop."""
    ph = delta3["phases"]
    assert delta3["liftoff_mass"] == pytest.approx(301454.0)
    assert cp.isp_s(cp.DELTA3_SOLID) == pytest.approx(628500 * 75.2 / (17010 * 9.80665))
    assert ph[0].mass_flow == pytest.approx(6 * 17010 / 75.2 + 95550 / 261)
    assert ph[3].drop_at_start == pytest.approx(104380 - 95550)
    assert ph[3].free_end and ph[3].t_end == pytest.approx(961.0)
    # six solids' propellant burnt by 75.2 s, three more by 150.4 s, the core's by 261 s
    burnt = sum(p.mass_flow * p.duration for p in ph[:3])
    assert burnt == pytest.approx(9 * 17010 + 95550)


def test_delta3_max_final_mass(best, delta3):
    """The published optimum 7529.712 kg within 1 kg, on the target orbit, with the published insertion."""
    assert best.success, best.status
    assert best.final_mass == pytest.approx(cp.DELTA3_FINAL_MASS_KG, abs=BETTS_TOL_KG)
    check_elements(best.element_errors)
    el = best.elements
    assert el["altitude"] == pytest.approx(199.3e3, abs=0.5e3)
    assert el["gamma"] / DEG == pytest.approx(2.9, abs=0.1)
    assert el["nu"] / DEG == pytest.approx(6.8, abs=0.2)
    assert best.final_time == pytest.approx(924.1, abs=1.0)
    t = np.concatenate([p["t"] for p in best.phases])
    h = np.linalg.norm(np.concatenate([p["r"] for p in best.phases]), axis=1) - delta3["earth"].radius
    k = np.argmax(h)
    assert h[k] == pytest.approx(209.7e3, abs=0.5e3) and t[k] == pytest.approx(508.0, abs=10.0)
    late = t > 600.0
    j = np.argmin(h[late])
    assert h[late][j] == pytest.approx(174.0e3, abs=0.5e3) and t[late][j] == pytest.approx(800.0, abs=15.0)
    # the mass steps down by the drops at the phase joins
    for a, b, ph in zip(best.phases, best.phases[1:], delta3["phases"][1:]):
        assert a["m"][-1] - b["m"][0] == pytest.approx(ph.drop_at_start, abs=1e-6)
        assert np.allclose(a["r"][-1], b["r"][0], atol=1e-6) and np.allclose(a["v"][-1], b["v"][0], atol=1e-9)


def test_delta3_reflight(best):
    """The thrust-direction history flown with DOP853 ends where the collocation does."""
    rf = cp.reflight(best)
    assert rf["max_phase_end_dr_m"] < 1e3 and rf["max_phase_end_dv_m_s"] < 1.0
    assert rf["dr_m"] < 1.0 and rf["dv_m_s"] < 1e-3 and abs(rf["dm_kg"]) < 1e-4


def test_delta3_max_payload(best, delta3):
    """Maximum payload, propellant left >= 0: the stage burns out at its latest end, and the payload gained lies
    between the propellant the maximum-final-mass answer left (a heavier payload can burn it) and the gain the
    rocket equation allows at that answer's ideal velocity (the heavier, longer flight loses more)."""
    res = cp.solve_phases(**delta3, objective="max_payload")
    assert res.success, res.status
    check_elements(res.element_errors)
    assert abs(res.propellant_left) < 1e-2
    assert res.final_time == pytest.approx(961.0, abs=1e-3)
    assert res.final_mass == pytest.approx(res.payload + delta3["final_dry_mass"], abs=1e-2)

    def ideal_dv(payload, final_mass):
        m, dv = delta3["liftoff_mass"] - delta3["payload"] + payload, 0.0
        for k, ph in enumerate(delta3["phases"]):
            m -= ph.drop_at_start
            m_end = m - ph.mass_flow * ph.duration if k < len(delta3["phases"]) - 1 else final_mass
            dv += ph.vacuum_thrust / ph.mass_flow * math.log(m / m_end)
            m = m_end
        return dv

    from scipy.optimize import brentq
    dv0 = ideal_dv(delta3["payload"], best.final_mass)
    p_rocket = brentq(lambda p: ideal_dv(p, p + delta3["final_dry_mass"]) - dv0, delta3["payload"], 2e4)
    gain = res.payload - delta3["payload"]
    assert best.propellant_left < gain < p_rocket - delta3["payload"]


def test_coarse_mesh_fast(delta3):
    """A coarse mesh straight from the crude guess: converged, on the orbit, a few kg short, re-flown closely."""
    res = cp.solve_phases(**delta3, mesh=COARSE, coarse_mesh=None)
    assert res.success, res.status
    assert cp.DELTA3_FINAL_MASS_KG - COARSE_SHORTFALL_KG < res.final_mass < cp.DELTA3_FINAL_MASS_KG
    check_elements(res.element_errors)
    rf = cp.reflight(res)
    assert rf["dr_m"] < 1e3 and rf["dv_m_s"] < 1.0
    assert len(res.phases) == 4 and res.phases[3]["u"].shape == (COARSE[3], 3)
    assert np.allclose(np.linalg.norm(res.phases[0]["u"], axis=1), 1.0, atol=1e-6)


def test_continuation_reaches_the_same_optimum(delta3):
    a = cp.solve_phases(**delta3, mesh=COARSE, coarse_mesh=COARSE, continuation=True)
    b = cp.solve_phases(**delta3, mesh=COARSE, coarse_mesh=None)
    assert [s["orient"] for s in a.solves] == [False, True, True]
    assert a.final_mass == pytest.approx(b.final_mass, abs=1e-3)


def test_a_coast_and_a_free_launch_time(delta3):
    """A 20 s coast before the second stage and the pad's ECI longitude free (the launch time for the RAAN)."""
    ph = delta3["phases"]
    shift = 20.0
    last = replace(ph[3], t_start=ph[3].t_start + shift, t_end=ph[3].t_end + shift, drop_at_start=0.0)
    phases = ph[:3] + [cp.coast_phase(ph[2].t_end, ph[2].t_end + shift, drop_at_start=ph[3].drop_at_start), last]
    inp = dict(delta3, phases=phases, launch=cp.Launch(delta3["launch"].latitude, None))
    res = cp.solve_phases(**inp, mesh=(4, 4, 6, 4, 33), coarse_mesh=None)
    assert res.success, res.status
    check_elements(res.element_errors)
    assert res.phases[3]["u"] is None
    assert abs(cp._wrap(res.launch_longitude)) < 5 * DEG
    rf = cp.reflight(res)
    assert rf["dr_m"] < 1e3 and rf["dv_m_s"] < 1.0
    # the coast: mass constant after the drop
    assert np.ptp(res.phases[3]["m"]) < 1e-6


def test_fewer_elements_and_a_custom_atmosphere(delta3):
    """RAAN and argp free: no less final mass than with them; the same exponential atmosphere as a CasADi hook
    (not expanded) gives the same optimum."""
    import casadi as ca
    tg = delta3["target"]
    free = cp.solve_phases(**dict(delta3, target=cp.OrbitTarget(tg.a, tg.e, tg.i)), mesh=COARSE, coarse_mesh=None)
    fixed = cp.solve_phases(**delta3, mesh=COARSE, coarse_mesh=None)
    assert free.success and free.final_mass >= fixed.final_mass - 1e-6
    check_elements(free.element_errors)
    atm = cp.Atmosphere(model=lambda h: (cp.DELTA3_RHO0_KG_M3 * ca.exp(-h / cp.DELTA3_SCALE_HEIGHT_M), 0.0 * h))
    hook = cp.solve_phases(**dict(delta3, atmosphere=atm), mesh=COARSE, coarse_mesh=None)
    assert hook.success and hook.final_mass == pytest.approx(fixed.final_mass, abs=1e-4)


TARGETS = [
    cp.OrbitTarget(24361.14e3, 0.7308, 28.5 * DEG, 269.8 * DEG, 130.5 * DEG),
    cp.OrbitTarget(24361.14e3, 0.7308, 28.5 * DEG, 269.8 * DEG),
    cp.OrbitTarget(24361.14e3, 0.7308, 28.5 * DEG, None, 130.5 * DEG),
    cp.OrbitTarget(24361.14e3, 0.7308, 28.5 * DEG),
    cp.OrbitTarget(6778e3, 0.0, 51.6 * DEG),
    cp.OrbitTarget(6778e3, 0.0, 51.6 * DEG, 40.0 * DEG),
    cp.OrbitTarget(42164e3, 0.1, 0.0),
]
N_FREE = [1, 2, 2, 3, 2, 1, 2]   # elements left free, of a, e, i, RAAN, argp, nu (an equatorial RAAN is none)


@pytest.mark.parametrize("k", range(len(TARGETS)))
def test_terminal_conditions_vanish_on_the_orbit_and_are_independent(k):
    """At a state on the target orbit (any true anomaly) the conditions vanish and their Jacobian has full row
    rank (LICQ), leaving exactly the free elements free."""
    import casadi as ca
    tg = TARGETS[k]
    mu, R = cp.DELTA3_MU_M3_S2, cp.DELTA3_R_E_M
    x = ca.MX.sym("x", 6)
    g = cp._terminal(ca, x[:3], x[3:], tg, mu, R, True)
    f = ca.Function("g", [x], [g, ca.jacobian(g, x)])
    P, Q, _ = cp.perifocal_axes(tg.i, tg.raan or 0.3, tg.argp or 0.7)
    p = tg.a * (1 - tg.e ** 2)
    for nu in (0.1, 2.0, 4.0):
        r = p / (1 + tg.e * math.cos(nu)) * (math.cos(nu) * P + math.sin(nu) * Q)
        v = math.sqrt(mu / p) * (-math.sin(nu) * P + (tg.e + math.cos(nu)) * Q)
        val, jac = (np.array(a) for a in f(np.concatenate([r, v])))
        assert np.max(np.abs(val)) < 1e-9
        jac = jac * np.array([R] * 3 + [1e3] * 3)   # per metre of R_e and km/s
        assert np.linalg.matrix_rank(jac, tol=1e-8 * np.abs(jac).max()) == jac.shape[0] == 6 - N_FREE[k]
        el = cp.orbital_elements(r, v, mu)
        check_elements(cp.element_errors(el, tg))
        if tg.e > 0:
            assert el["nu"] == pytest.approx(nu, abs=1e-9)


def test_the_casadi_model_is_the_numpy_model(delta3):
    import casadi as ca
    rng = np.random.default_rng(3)
    scale = np.array([cp.R_SCALE_M] * 3 + [cp.V_SCALE_M_S] * 3 + [cp.M_SCALE_KG])
    atm = cp.Atmosphere(rho0=1.225, scale_height=7200.0, p0=101325.0)
    for ph in delta3["phases"] + [replace(delta3["phases"][3], exit_area=0.5), cp.coast_phase(0.0, 1.0)]:
        f = cp._rhs(ca, ph, delta3["earth"], atm, delta3["drag"], True)
        for _ in range(20):
            up = rng.normal(size=3)
            up /= np.linalg.norm(up)
            y = np.concatenate([(delta3["earth"].radius + rng.uniform(0, 3e5)) * up, rng.normal(0, 5e3, 3),
                                [rng.uniform(5e3, 3e5)]])
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            dx, _ = f(y / scale, u)
            d_np = cp.rhs_numpy(0.0, y, u, ph, delta3["earth"], atm, delta3["drag"])
            assert np.allclose(np.array(dx).ravel() * scale, d_np, rtol=1e-12, atol=1e-12)


def test_bad_inputs(delta3):
    with pytest.raises(ValueError, match="objective"):
        cp.solve_phases(**delta3, objective="min_time")
    with pytest.raises(ValueError, match="consecutive"):
        cp.solve_phases(**dict(delta3, phases=delta3["phases"][:2] + delta3["phases"][3:]))
    with pytest.raises(ValueError, match="final_dry_mass"):
        cp.solve_phases(**dict(delta3, final_dry_mass=None), objective="max_payload")
    with pytest.raises(ValueError, match="one interval count per phase"):
        cp.solve_phases(**delta3, mesh=(4, 4, 6))
    with pytest.raises(ValueError, match="circular"):
        cp.OrbitTarget(7e6, 0.0, 0.5, 0.1, 0.2)


# ------------------------------------------------------------------------------------------------ from a Problem

def test_the_delta_iii_vehicle_file_through_the_collocation():
    """assets/vehicles/delta3.toml, read as any vehicle file, gives the benchmark's inputs and its optimum."""
    from solver import load_problem
    from solver.baselines.collocation_phases import problem_inputs, solve_problem
    from solver.model.resources import VEHICLES_DIR
    p = load_problem(VEHICLES_DIR / "delta3.toml")
    inp, ref = problem_inputs(p), cp.delta3_phases()
    assert inp["liftoff_mass"] == pytest.approx(ref["liftoff_mass"])
    row = lambda ph: (ph.t_start, ph.t_end, ph.vacuum_thrust, ph.mass_flow, ph.drop_at_start)
    assert [row(ph) for ph in inp["phases"]] == [pytest.approx(row(ph)) for ph in ref["phases"]]
    assert (inp["earth"].mu, inp["earth"].radius, inp["earth"].omega) == (ref["earth"].mu, ref["earth"].radius,
                                                                         ref["earth"].omega)
    assert inp["drag"].cd == ref["drag"].cd and inp["drag"].area == pytest.approx(ref["drag"].area)
    t, tr = inp["target"], ref["target"]
    assert (t.a, t.e, t.i, t.raan, t.argp) == pytest.approx((tr.a, tr.e, tr.i, tr.raan, tr.argp))
    r = solve_problem(p)
    assert r.success and abs(r.final_mass - cp.DELTA3_FINAL_MASS_KG) < BETTS_TOL_KG


def test_a_problem_the_multi_phase_collocation_cannot_take_is_a_one_line_error():
    from solver import ProblemError, default_problem
    from solver.baselines.collocation_phases import problem_inputs
    with pytest.raises(ProblemError, match=r"^model.dynamics: must be 'rotating'"):
        problem_inputs(default_problem())
    with pytest.raises(ProblemError, match=r"^aero.model: must be 'drag_only'"):
        problem_inputs(default_problem(model={"dynamics": "rotating"}))

"""The direct-collocation baseline on the rotating-Earth 3-DOF model: its CasADi right-hand side
against the Numba model (solver.model.rotating_eom), and the optimum from the network's guess at 50 deg on a small
mesh (20 + 30 intervals)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from solver import ProblemError, default_problem, mode_class
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.baselines.collocation_rotating import (ALPHA_PATH_EPS, SCALE, build_rotating_model, plane_normal_ecef,
                                                   rhs_with_air, solve_collocation_rotating)
from solver.model import rotating
from solver.model.params import P_LPN_X, P_LPN_Z, P_RHO_SCALE, pack
from solver.model.physics import atmosphere
from solver.model.rotating_eom import (CTL_THETA, D_ALPHA_TOTAL, D_DRAG, D_LIFT, D_Q, N_DIAG, derivs_air, rhs)

DEG = math.pi / 180.0
SMALL_MESH = dict(n1=20, n2=30)
NETWORK_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "m", "theta", "lat", "lon", "h", "V", "gamma", "q",
                   "q_alpha_total", "alpha_total", "sideslip", "V_rel")


def rotating_problem(inclination: float = 50.0, **model):
    """The brief's network setting: the dynamic mode's interactive grid with 40 refined arcs."""
    p = default_problem(model={"dynamics": "rotating", **model}, mission={"inclination": inclination * DEG})
    dyn = dict(mode_class("dynamic").interactive["dynamic"])
    dyn["refine_arcs"] = 40
    return p.replace(dynamic=dyn)


def random_states(p, n_e, n: int, seed: int):
    """(t, y, theta, stage) rows: altitudes 0-150 km, v_rel of 30-7000 m/s near the launch plane (sideslip up to
    ~3 deg) at flight-path angles of -10..90 deg, the attitude within 15 deg of it (inside the aero table)."""
    rng = np.random.default_rng(seed)
    w = p.mission.omega_e
    for k in range(n):
        t = rng.uniform(0.0, 250.0)
        up = rng.normal(size=3)
        up /= np.linalg.norm(up)
        r = (p.mission.R0 + rng.uniform(0.0, 150e3)) * up
        c, s = math.cos(w * t), math.sin(w * t)
        n = np.array([c * n_e[0] - s * n_e[1], s * n_e[0] + c * n_e[1], n_e[2]])   # the plane's normal in ECI
        e = np.cross(n, up)
        e /= np.linalg.norm(e)
        gam, V = rng.uniform(-10.0, 90.0) * DEG, rng.uniform(30.0, 7000.0)
        v_rel = V * (math.cos(gam) * e + math.sin(gam) * up + rng.normal(0.0, 0.02) * np.cross(up, e))
        v = v_rel + w * np.cross(rotating.Z_AXIS, r)
        th = gam + rng.uniform(-15.0, 15.0) * DEG
        yield t, np.concatenate([r, v, [rng.uniform(3e3, 2e4)]]), th, 1 + k % 2


@pytest.mark.parametrize("j2", [False, True])
def test_the_casadi_rhs_is_the_numba_model(j2):
    p = rotating_problem(50.0, j2=j2)
    P, tab = pack(p)
    az = rotating.launch_azimuths(p.mission)[0] + 0.01    # a trimmed plane, as the network flies
    n_e = plane_normal_ecef(p.mission, az)
    assert np.allclose(n_e, rotating.launch_plane_normal(p.mission.latitude, p.mission.longitude, az), rtol=0,
                       atol=1e-15)
    P[P_LPN_X:P_LPN_Z + 1] = n_e
    with_air = {s: rhs_with_air(p, s) for s in (1, 2)}
    smooth, _ = build_rotating_model(p, "linear")   # the B-spline atmosphere, the exact (bilinear) aero tables
    dy, diag = np.empty(7), np.empty(N_DIAG)
    checked = 0
    top = 0.0
    for t, y, th, st in random_states(p, n_e, 120, seed=7):
        h = np.linalg.norm(y[:3]) - p.mission.R0
        rho, pa, a, _ = atmosphere(h, *tab[:4])
        rho *= P[P_RHO_SCALE]
        derivs_air(t, y, th, CTL_THETA, st, P, rho, pa, a, *tab[4:], dy, diag)
        checked += 1
        # The air given: the same equations to rounding.
        d_ca = np.array(with_air[st](y, th, t, n_e, rho, pa, a)).ravel()
        assert np.allclose(d_ca, dy, rtol=1e-11, atol=1e-9)
        # The collocation's smooth model: within its atmosphere interpolants' error (rho 3e-4 relative).
        dx, alpha_t, q, hh, _ = smooth[st](np.append(y, th) / SCALE, t, n_e)
        d_sm = np.array(dx).ravel() * SCALE[:7]
        aero = (diag[D_DRAG] + diag[D_LIFT]) / y[6]
        assert np.abs(d_sm[3:6] - dy[3:6]).max() <= 2e-3 * aero + 1e-9 * np.abs(dy[3:6]).max()
        # (alpha_t of the path constraints is smoothed: it overstates by ~ALPHA_PATH_EPS^2 / (2 alpha_t))
        assert 0.0 <= float(alpha_t) - diag[D_ALPHA_TOTAL] <= ALPHA_PATH_EPS ** 2 / diag[D_ALPHA_TOTAL] + 1e-12
        top = max(top, diag[D_ALPHA_TOTAL])
        assert float(q) == pytest.approx(diag[D_Q], rel=2e-3, abs=1e-9)
        assert float(hh) == pytest.approx(h, abs=1e-6)
        # And rotating_eom.rhs reads the same air from its own atmosphere.
        assert np.allclose(rhs(t, y, th, CTL_THETA, st, P, *tab), dy, rtol=1e-12, atol=0.0)
    assert checked == 120 and top > 10.0 * DEG   # lift and drag off the axis, too


def test_bad_input_is_refused_before_building():
    with pytest.raises(ProblemError, match="model.dynamics"):
        solve_collocation_rotating(default_problem(), guesses=("program",))
    p = rotating_problem()
    with pytest.raises(ValueError, match="needs network="):
        solve_collocation_rotating(p)
    with pytest.raises(ValueError, match="unknown initial guess 'linear'"):
        solve_collocation_rotating(p, guesses=("linear",))
    with pytest.raises(ValueError, match="azimuth: 'free', 'network' or an angle"):
        solve_collocation_rotating(p, guesses=("program",), azimuth="east")
    with pytest.raises(ValueError, match="azimuth='network' needs network="):
        solve_collocation_rotating(p, guesses=("program",), azimuth="network")
    with pytest.raises(ValueError, match="lacks column"):
        solve_collocation_rotating(p, network={"t": [0.0, 1.0]}, **SMALL_MESH)


@pytest.fixture(scope="module")
def network50():
    sol = solve(rotating_problem(50.0), verdict=False)
    assert sol.status == "optimal"
    return sol


@pytest.fixture(scope="module")
def co50(network50):
    return solve_collocation_rotating(network50.problem, network50, **SMALL_MESH)


def test_from_the_network_guess_it_converges_on_the_orbit(co50, network50):
    co = co50
    s = co.summary
    assert co.success and co.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert [st["aero"] for st in co.runs[0].stages] == ["bspline", "linear"]   # the smooth solve, then the polish
    # The terminal conditions are equalities: far inside the network's tolerances (0.5 %, 0.5 deg, 0.1 deg).
    assert abs(s["dV_rel"]) < 1e-6 and abs(s["dgamma_deg"]) < 1e-5 and abs(s["dh_m"]) < 0.01
    assert abs(s["inclination_error_deg"]) < 1e-5 and s["within_tolerance"]
    assert co.final_inclination_deg == pytest.approx(50.0, abs=1e-5)
    # A local optimum from the network's guess is not worse than the network (which ends within its gamma
    # tolerance, not at gamma = 0): measured 130.4 kg on this mesh, the network 127.3 kg (119.3 before its margin
    # polish).
    net = network50.summary["propellant_left_kg"]
    assert co.margin_kg >= net - 1.0
    assert co.margin_kg == pytest.approx(s["propellant_left_kg"])
    assert co.t_f == pytest.approx(s["final_time_s"])
    # The azimuth moved from the network's trimmed one by a little (the inclination is matched by it).
    assert abs(co.launch_azimuth_deg - network50.summary["launch_azimuth_deg"]) < 0.1
    # The limits hold on the mesh (with the exact atmosphere) and the attitude never passes the vertical.
    lim = network50.problem.constraints
    assert s["max_pitch_rate_deg_s"] <= math.degrees(lim.pitch_rate_max) + 1e-6
    assert s["max_alpha_total_deg"] <= math.degrees(lim.alpha_max) + 1e-4
    assert s["q_alpha_total_max_on_mesh"] <= lim.q_alpha_max * 1.002
    assert np.max(co.trajectory["theta"]) <= 0.5 * math.pi + 1e-9
    # The network's rotating columns.
    missing = [k for k in NETWORK_COLUMNS if k not in co.trajectory]
    assert not missing and all(np.size(co.trajectory[k]) == co.trajectory["t"].size for k in NETWORK_COLUMNS)


def test_the_reflight_of_its_attitude_stays_close(co50):
    rs, rf = co50.resim, co50.reflight
    assert rs["status"] == "ok" and rs["reached_end"] and rs["points_compared"] == 20 + 30 + 1
    # Measured on this mesh: 4.6 m, 0.011 m/s, 1.6e-4 deg, 5.3 m in position, inclination 2e-6 deg.
    assert abs(rs["final_dh_m"]) < 20.0 and abs(rs["final_dV_m_s"]) < 0.05 and abs(rs["final_dgamma_deg"]) < 2e-3
    assert rs["max_dr_m"] < 30.0
    assert abs(rs["inclination_error_deg"]) < 1e-3
    assert rf["status"] == "ok" and rf["within_tolerance"]
    assert rf["max_q_alpha_total"] <= 5000.0 * 1.002


def test_a_fixed_azimuth_flies_the_networks_plane(network50):
    co = solve_collocation_rotating(network50.problem, network50, azimuth="network", n1=12, n2=18)
    assert co.success and not co.azimuth_free and not co.summary["match_inclination"]
    assert co.launch_azimuth_deg == pytest.approx(network50.summary["launch_azimuth_deg"], abs=1e-9)
    # Without the inclination constraint the trimmed plane still lands within the network's 0.1 deg (-0.0024).
    assert abs(co.summary["inclination_error_deg"]) < 0.01

"""The rotating-Earth 3-DOF model against physics: the planar model at omega_E = 0, the pad's speed,
conservation in a vacuum coast, the azimuth formula and the orbit's inclination, dog-legs refused, J2 node drift."""
from __future__ import annotations

import math

import numpy as np
import pytest

from solver import ProblemError, default_problem, load_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.model import rotating
from solver.model.params import P_AERO_SCALE, P_LPN_X, P_LPN_Z, P_MU, P_T2, P_THRUST_SCALE, pack
from solver.model.program import fly_program
from solver.model.resources import VEHICLES_DIR
from solver.model.rotating_flight import AttitudeControl, fly_rotating, launch_plane_state
from solver.model.simulate import PiecewiseAttitude, ProgramAlpha, fly, initial_state

DEG = math.pi / 180.0
ROT = {"dynamics": "rotating"}
INCLINATIONS = (35.0, 50.0, 70.0, 90.0, 98.0)   # deg, from 35 N: due east to retrograde


def rotating_problem(inclination=None, orbit_pass="ascending", j2=False, **mission):
    inc = None if inclination is None else inclination * DEG
    return default_problem(model={"dynamics": "rotating", "j2": j2},
                           mission={"inclination": inc, "orbit_pass": orbit_pass, **mission})


# ------------------------------------------------------------------ omega_E = 0: the planar model
def _attitude_profile(problem):
    """A smooth, rate-limited pitch attitude: every 20th point of the eq 9 program's flight."""
    tr = fly_program(problem)["trajectory"]
    k = np.r_[np.flatnonzero(np.diff(tr["t"]) > 0), tr["t"].size - 1]
    return PiecewiseAttitude(tr["t"][k][::20], tr["theta"][k][::20])


@pytest.mark.parametrize("inclination, orbit_pass", [(None, "ascending"), (70.0, "descending")])
@pytest.mark.parametrize("control", ["program", "attitude"])
def test_omega_zero_reproduces_the_planar_flight(inclination, orbit_pass, control):
    # The planar V0 must be > 0: both start from the same near-rest vertical state (0.01 m/s up).
    planar = default_problem(mission={"omega_e": 0.0, "v0": 0.01, "orbit_pass": orbit_pass,
                                      "inclination": None if inclination is None else inclination * DEG})
    rot = planar.replace(model=ROT)
    P, _ = pack(planar)
    ctl = ProgramAlpha(P, saturated=True) if control == "program" else _attitude_profile(planar)
    te = np.arange(1.0, P[P_T2], 1.0)
    pl = fly(planar, ctl, 0.0, initial_state(planar), P[P_T2], t_eval=te)
    ro = fly_rotating(rot, ctl, t_eval=te)
    assert pl.status == ro["status"] == "ok"
    assert np.array_equal(pl.t, ro["t"])
    # The eq 9 program's saturation kinks cost the adaptive integrators accuracy; the smooth attitude does not.
    # Measured: program 0.23 m, 5e-4 m/s, 3e-7 rad; attitude 4e-3 m, 4e-5 m/s, 3e-8 rad.
    tol_h, tol_v, tol_g = (1.0, 5e-3, 1e-6) if control == "program" else (0.05, 2e-4, 2e-7)
    assert np.max(np.abs(ro["h"] - pl.h)) < tol_h
    assert np.max(np.abs(ro["V_relative"] - pl.y[:, 0])) < tol_v
    assert np.max(np.abs(ro["V_inertial"] - pl.y[:, 0])) < tol_v
    assert np.max(np.abs(ro["gamma_relative"] - pl.y[:, 1])) < tol_g
    assert np.max(np.abs(ro["gamma_inertial"] - pl.y[:, 1])) < tol_g
    assert np.max(np.abs(ro["m"] - pl.y[:, 2])) < 1e-6
    assert np.max(np.abs(ro["beta"] - pl.y[:, 4])) * planar.mission.R0 < tol_h
    assert np.max(np.abs(ro["sideslip"])) < 1e-10
    # No rotation, no out-of-plane force: the flight stays in the plane of the computed azimuth.
    i_goal = rotating.target_inclination(rot.mission)
    assert abs(ro["elements"]["inclination"] - i_goal) < 1e-9
    assert ro["figures"]["final_altitude_m"] > 2e5   # it flew the whole ascent (the check has teeth)


# ------------------------------------------------------------------ the pad
def test_liftoff_inertial_speed_is_the_pads_due_east():
    p = rotating_problem()   # inclination auto: the latitude, due east
    fl = fly_rotating(p, ProgramAlpha(pack(p)[0], saturated=True), t_span=(0.0, 10.0))
    mi = p.mission
    assert fl["V_relative"][0] == pytest.approx(0.0, abs=1e-9)
    assert fl["V_inertial"][0] == pytest.approx(mi.omega_e * mi.R0 * math.cos(35 * DEG), rel=1e-12)
    assert fl["V_inertial"][0] == pytest.approx(381.0, abs=0.05)
    assert fl["heading_inertial"][0] == pytest.approx(90 * DEG, abs=1e-9)
    assert fl["figures"]["launch_azimuth_deg"] == pytest.approx(90.0, abs=1e-9)
    lat, lon = fl["lat"][0], fl["lon"][0]
    assert (lat, lon) == pytest.approx((mi.latitude, mi.longitude), abs=1e-12)
    assert fl["h"][-1] > 100.0 and fl["status"] == "ok"   # it lifted off, vertically
    assert np.max(np.abs(fl["theta"][fl["t"] < p.alpha_program.vertical_time] - 90 * DEG)) < 1e-12


# ------------------------------------------------------------------ vacuum coast
def _coast(problem, y0, t_end, n_out=201, rtol=1e-10):
    P, tab = pack(problem)
    P[P_AERO_SCALE] = 0.0
    P[P_THRUST_SCALE] = 0.0
    fl = fly_rotating(problem, lambda t: 0.0, (0.0, t_end), y0, P=P, tab=tab, rtol=rtol,
                      t_eval=np.linspace(0.0, t_end, n_out)[1:])
    assert fl["status"] == "ok"
    return fl, rotating.orbit_elements(fl["r"], fl["v"], P[P_MU])


def _injected(problem, speed_factor=1.0):
    """A state above the site at final.altitude, horizontal along the inertial azimuth at speed_factor times
    the circular speed; and the circular orbit's period."""
    mi = problem.mission
    r = mi.R0 + mi.h_f
    az = rotating.launch_azimuths(mi)[1]
    up = rotating.radial(mi.latitude, mi.longitude)
    y0 = np.concatenate([r * up, speed_factor * math.sqrt(mi.mu / r) * rotating.horizontal(az, up), [5e4]])
    return y0, 2 * math.pi * math.sqrt(r ** 3 / mi.mu)


@pytest.mark.parametrize("j2", [False, True])
def test_vacuum_coast_conserves_energy_and_angular_momentum(j2):
    p = rotating_problem(70.0, j2=j2)
    y0, T = _injected(p, 1.02)      # an ellipse: speed, radius and flight-path angle all vary
    fl, el = _coast(p, y0, 1.2 * T)
    mi = p.mission
    r = np.linalg.norm(fl["r"], axis=1)
    E = el["energy"]
    if j2:   # U = -mu/r (1 - J2 (R0/r)^2 P2(sin lat)): the force must be its gradient
        sin_lat = fl["r"][:, 2] / r
        E = E + mi.mu / r * rotating.J2_EARTH * (mi.R0 / r) ** 2 * 0.5 * (3 * sin_lat ** 2 - 1)
    assert np.ptp(r) > 1e5 and np.ptp(fl["V_inertial"]) > 100.0
    assert np.max(np.abs(E / E[0] - 1.0)) < 2e-9
    H = el["h"]
    if j2:   # J2 is axisymmetric: only h_z is conserved
        assert np.max(np.abs(H[:, 2] / H[0, 2] - 1.0)) < 2e-9
        assert np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0]) > 1e-5   # and J2 did act
    else:
        assert np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0]) < 2e-9


# ------------------------------------------------------------------ inclination and azimuth
@pytest.mark.parametrize("orbit_pass", ["ascending", "descending"])
@pytest.mark.parametrize("inclination", INCLINATIONS)
def test_the_azimuth_formula_gives_the_orbit_and_a_coast_keeps_it(inclination, orbit_pass):
    p = rotating_problem(inclination, orbit_pass)
    y0, T = _injected(p)
    el0 = rotating.orbit_elements(y0[:3], y0[3:6], p.mission.mu)
    assert el0["inclination"] == pytest.approx(inclination * DEG, abs=1e-11)
    assert el0["e"] < 1e-12
    # The pass: northbound past the ascending node (argument of latitude below 90 deg at 35 N), or southbound.
    due_east = inclination == 35.0
    if not due_east:
        assert (el0["arg_latitude"] < 0.5 * math.pi) == (orbit_pass == "ascending")
        assert (y0[5] > 0) == (orbit_pass == "ascending")
    fl, el = _coast(p, y0, 0.5 * T, n_out=21)
    assert np.max(np.abs(el["inclination"] - inclination * DEG)) < 1e-10
    assert np.max(np.abs(fl["lat"])) <= min(inclination, 180 - inclination) * DEG + 1e-9


@pytest.mark.parametrize("inclination, orbit_pass", [(50.0, "ascending"), (90.0, "ascending"),
                                                     (98.0, "descending"), (70.0, "descending")])
def test_a_powered_flight_along_the_corrected_azimuth_reaches_the_inclination(inclination, orbit_pass):
    p = rotating_problem(inclination, orbit_pass)
    P, tab = pack(p)
    f = fly_rotating(p, ProgramAlpha(P, saturated=True), P=P, tab=tab)["figures"]
    assert abs(f["inclination_error_deg"]) < 0.2        # measured 0.08-0.15 deg (docs/MODEL.md section 12)
    # Steering along the inertial azimuth instead (no correction for the pad's 381 m/s) misses by degrees.
    mi = p.mission
    az_i = rotating.launch_azimuths(mi)[1]
    P[P_LPN_X:P_LPN_Z + 1] = rotating.launch_plane_normal(mi.latitude, mi.longitude, az_i)
    f_naive = fly_rotating(p, ProgramAlpha(P, saturated=True), P=P, tab=tab)["figures"]
    assert abs(f_naive["inclination_error_deg"]) > 5 * abs(f["inclination_error_deg"]) + 0.5


def test_launch_azimuths_by_hand():
    mi = rotating_problem(50.0).mission
    az_rel, az_in = rotating.launch_azimuths(mi)
    assert math.sin(az_in) == pytest.approx(math.cos(50 * DEG) / math.cos(35 * DEG), rel=1e-14)
    v_e = mi.omega_e * mi.R0 * math.cos(35 * DEG)
    assert math.tan(az_rel) == pytest.approx((mi.v_f * math.sin(az_in) - v_e) / (mi.v_f * math.cos(az_in)), rel=1e-12)
    assert (math.degrees(az_in), math.degrees(az_rel)) == pytest.approx((51.693, 49.879), abs=1e-3)
    assert rotating.azimuth_inclination(az_in, mi.latitude) == pytest.approx(50 * DEG, abs=1e-12)
    desc = rotating_problem(50.0, "descending").mission
    assert math.degrees(rotating.launch_azimuths(desc)[1]) == pytest.approx(180 - 51.693, abs=1e-3)
    retro = rotating.launch_azimuths(rotating_problem(98.0).mission)
    assert 270 < math.degrees(retro[0]) < math.degrees(retro[1]) < 360   # north-north-west, more west relative


def test_frames_round_trip_and_turn_with_the_earth():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, 3))
    t = rng.uniform(0, 5000, 5)
    om = 7.292115e-5
    assert np.allclose(rotating.ecef_to_eci(rotating.eci_to_ecef(x, t, om), t, om), x, atol=1e-14)
    # A point fixed on the Earth moves east in ECI: a quarter day later its longitude in ECI grew by 90 deg.
    p_ecef = rotating.radial(0.3, 0.2)
    p_eci = rotating.ecef_to_eci(p_ecef, 0.25 * 2 * math.pi / om, om)
    assert rotating.lat_lon(p_eci) == pytest.approx((0.3, 0.2 + 0.5 * math.pi), abs=1e-12)


# ------------------------------------------------------------------ J2
@pytest.mark.parametrize("inclination, sign", [(50.0, -1.0), (98.0, +1.0)])
def test_j2_regresses_the_node_of_a_prograde_orbit(inclination, sign):
    drift = {}
    for j2 in (False, True):
        p = rotating_problem(inclination, j2=j2)
        y0, T = _injected(p)
        _, el = _coast(p, y0, 10 * T, n_out=11)
        drift[j2] = (el["raan"][-1] - el["raan"][0] + math.pi) % (2 * math.pi) - math.pi
    mi = p.mission
    a = mi.R0 + mi.h_f
    secular = -1.5 * (2 * math.pi / T) * rotating.J2_EARTH * (mi.R0 / a) ** 2 * math.cos(inclination * DEG) * 10 * T
    assert abs(drift[False]) < 1e-10
    assert math.copysign(1.0, drift[True]) == sign
    assert drift[True] == pytest.approx(secular, rel=0.01)   # measured 0.07 % (osculating vs mean elements)


# ------------------------------------------------------------------ what is refused
def test_an_inclination_the_site_cannot_reach_directly_is_refused(tmp_path):
    msg = "final.inclination: no dog-legs: the site at 35.0 deg N reaches inclinations in [35.0, 145.0] deg, got 20"
    with pytest.raises(ProblemError) as e:
        rotating_problem(20.0)
    assert str(e.value) == msg and e.value.field == "final.inclination"
    text = (VEHICLES_DIR / "rotating_example.toml").read_text().replace("inclination = 50.0", "inclination = 20.0")
    (tmp_path / "v.toml").write_text(text)
    with pytest.raises(ProblemError, match="^" + msg.replace("[", r"\[").replace("]", r"\]") + r" \(.*v\.toml, line \d+\)$"):
        load_problem(tmp_path / "v.toml")   # from a file: the same, with the file and the line
    with pytest.raises(ProblemError, match=r"reaches inclinations in \[35.0, 145.0\] deg, got 150"):
        rotating_problem(150.0)
    with pytest.raises(ProblemError, match=r"site at 35.0 deg S"):
        rotating_problem(30.0, latitude=-35 * DEG)
    with pytest.raises(ProblemError, match=r"^initial.launch_latitude: must be in \(-90, 90\) deg"):
        rotating_problem(90.0, latitude=90 * DEG, v0=1.0)
    assert rotating_problem(145.0).mission.inclination == 145 * DEG            # the edge is reachable: due west
    assert default_problem(mission={"inclination": 20 * DEG}).model.dynamics == "planar"   # ignored when planar
    with pytest.raises(ProblemError) as e:   # and becomes an error when the model changes to rotating
        default_problem(mission={"inclination": 20 * DEG}).replace(model=ROT)
    assert str(e.value) == msg


@pytest.mark.parametrize("mode, text", [("paper", "the paper mode flies 'planar' arcs only so far")])
def test_solve_refuses_a_rotating_problem_until_the_network_flies_it(mode, text):
    p = rotating_problem(50.0).replace(options={"mode": mode})
    with pytest.raises(ProblemError) as e:
        solve(p)
    assert str(e.value) == f"model.dynamics: {text}, got 'rotating'"


def test_fly_rotating_refuses_a_planar_problem():
    with pytest.raises(ProblemError, match="^model.dynamics: must be 'rotating' for fly_rotating, got 'planar'$"):
        fly_rotating(default_problem(), lambda t: 0.0)


def test_the_example_vehicle_file():
    p = load_problem(VEHICLES_DIR / "rotating_example.toml")
    assert (p.model.dynamics, p.model.j2, p.mission.orbit_pass) == ("rotating", False, "ascending")
    assert p.mission.inclination == pytest.approx(50 * DEG)
    default = default_problem()
    assert p.vehicle.liftoff_mass == default.vehicle.liftoff_mass and p.mission.h_f == default.mission.h_f
    P, tab = pack(p)
    fl = fly_rotating(p, AttitudeControl([0.0, 10.0, 150.0, P[P_T2]], [90 * DEG, 90 * DEG, 10 * DEG, -5 * DEG]),
                      t_eval=np.arange(1.0, P[P_T2], 1.0))
    assert fl["status"] == "ok"
    assert fl["figures"]["launch_azimuth_deg"] == pytest.approx(49.879, abs=1e-3)
    assert abs(fl["figures"]["max_pitch_rate_deg_s"]) <= 0.6 + 1e-9   # the attitude's own slopes
    # The ground track heads north-east from the pad.
    assert fl["lat"][-1] > p.mission.latitude and fl["lon"][-1] > p.mission.longitude


def test_a_state_on_the_launch_plane():
    p = rotating_problem(70.0)
    mi = p.mission
    for beta in (0.0, 0.01):
        y = launch_plane_state(p, 100.0, 30 * DEG, 1e4, mi.R0 + 5e3, beta=beta)
        fl = fly_rotating(p, lambda t: 0.0, (0.0, 1e-6), y)
        assert fl["V_relative"][0] == pytest.approx(100.0, rel=1e-12)
        assert fl["gamma_relative"][0] == pytest.approx(30 * DEG, abs=1e-12)
        assert fl["beta"][0] == pytest.approx(beta, abs=1e-12)
        assert abs(fl["sideslip"][0]) < 1e-12
        assert fl["h"][0] == pytest.approx(5e3, abs=1e-6)
    assert fl["heading_relative"][0] != pytest.approx(rotating.launch_azimuths(mi)[0], abs=1e-4)  # a great circle
    y = launch_plane_state(p, 100.0, 30 * DEG, 1e4, mi.R0 + 5e3)
    fl = fly_rotating(p, lambda t: 0.0, (0.0, 1e-6), y)
    assert fl["heading_relative"][0] == pytest.approx(rotating.launch_azimuths(mi)[0], abs=1e-12)

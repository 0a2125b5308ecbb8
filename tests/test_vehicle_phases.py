"""The vehicle as burn phases (stages in series, strap-on booster groups, coasts and a fairing, compiled once and
read by every integrator), elliptic targets, and the errors for a vehicle that cannot be staged or lift off or an
orbit that cannot be flown to."""
from __future__ import annotations

import math

import numpy as np
import pytest

from solver import ProblemError, build_problem, default_problem, flat_values, load_problem, solve
from solver.model.constants import DEFAULT_GAMMA_TOLERANCE_RAD, DEFAULT_SPEED_TOLERANCE, G0_M_S2
from solver.model.params import P_M_BURNOUT2, P_T2, pack
from solver.model.physics import event_drops, event_times, phase_at, stage_v, thrust_mdot
from solver.model.program import fly_program
from solver.model.resources import VEHICLES_DIR
from solver.model.simulate import PiecewiseAlpha, fly, initial_state

THREE_STAGE = VEHICLES_DIR / "three_stage_coast.toml"


def with_keys(**keys):
    """The default problem with dotted keys set (double underscores for dots)."""
    return build_problem({k.replace("__", "."): v for k, v in keys.items()}, base=default_problem())


def boosted(**extra):
    """The default vehicle with two strap-on groups: two motors from lift-off, two more at their burnout."""
    b = dict(count=2, propellant_mass=900.0, inert_mass=150.0, vacuum_thrust=60000.0, vacuum_isp=260.0,
             nozzle_exit_area=0.1)
    keys = {f"booster.1.{k}": v for k, v in b.items()} | {"booster.1.name": "first pair"}
    keys |= {f"booster.2.{k}": v for k, v in b.items()} | {"booster.2.name": "second pair",
                                                           "booster.2.ignition": "first pair"}
    return build_problem(keys | extra, base=default_problem())


def test_default_vehicle_is_two_phases_at_the_stage_burnouts():
    v = default_problem().vehicle
    assert [(p.stage, p.drop) for p in v.phases] == [(1, 1600.0), (2, 0.0)]
    assert v.phases[0].t_end == v.stages[0].burn_time
    assert v.phases[1].t_end == v.stages[0].burn_time + v.stages[1].burn_time   # the sum the kernels always used


def test_three_stage_vehicle_with_a_coast_compiles_and_flies():
    p = load_problem(THREE_STAGE)
    v = p.vehicle
    s1, s2, s3 = v.stages
    t2 = s1.burn_time + s2.burn_time
    assert [(ph.stage, round(ph.t_end, 6)) for ph in v.phases] == [
        (1, round(s1.burn_time, 6)), (2, round(t2, 6)), (0, round(t2 + 15.0, 6)),
        (3, round(t2 + 15.0 + s3.burn_time, 6))]
    coast = v.phases[2]
    assert coast.coast and coast.vacuum_thrust == 0.0 and coast.drop == 0.0
    assert [ph.drop for ph in v.phases] == [s1.inert_mass, s2.inert_mass, 0.0, 0.0]
    P, tab = pack(p)
    assert P[P_M_BURNOUT2] == v.upper_mass + s3.inert_mass
    mid = 0.5 * (v.phases[2].t_start + v.phases[2].t_end)
    assert phase_at(mid, P) == 3 and thrust_mdot(3, 0.0, P) == (0.0, 0.0)
    assert stage_v([1.0, mid, P[P_T2] - 1.0, P[P_T2] + 1.0], P).tolist() == [1, 0, 3, 0]
    # An uncontrolled flight to the last burnout, by solve_ivp: the mass there is the burnout mass (every
    # propellant burnt, every inert mass dropped, nothing lost in the coast).
    t_end = float(P[P_T2])
    fl = fly(p, PiecewiseAlpha([0.0, t_end], [0.0, 0.0]), 0.0, initial_state(p), t_end, P=P, tab=tab)
    assert fl.status == "ok"
    assert fl.y[-1, 2] == pytest.approx(v.upper_mass + s3.inert_mass, abs=1e-6)


def test_three_stage_solve_reaches_orbit_and_its_re_simulation_agrees():
    s = solve(load_problem(THREE_STAGE), certify=False)
    assert s.status == "optimal", s.message
    assert s.summary["propellant_left_kg"] > 100.0          # the kick motor's propellant left
    assert abs(s.resim["final_dm_kg"]) < 1e-6 and abs(s.resim["final_dh_m"]) < 1.0
    cert = solve(load_problem(THREE_STAGE)).summary["certificate"]
    assert cert["status"] == "not run" and "two burn phases" in cert["reason"]


def test_a_booster_group_igniting_at_another_groups_burnout():
    p = boosted()
    v = p.vehicle
    b1, b2 = v.boosters
    tb = b1.burn_time
    assert tb == pytest.approx(2 * 900.0 / (2 * 60000.0 / (260.0 * G0_M_S2)))
    phases = v.phases
    assert [ph.boosters for ph in phases] == [("first pair",), ("second pair",), (), ()]
    assert phases[0].t_end == pytest.approx(tb) and phases[1].t_end == pytest.approx(2 * tb)
    assert phases[0].drop == 2 * 150.0 and phases[1].drop == 2 * 150.0
    assert phases[2].drop == v.stages[0].inert_mass
    s1 = v.stages[0]
    assert phases[0].vacuum_thrust == s1.vacuum_thrust + 2 * 60000.0
    assert phases[0].mass_flow == pytest.approx(s1.mass_flow + b1.mass_flow)
    assert v.liftoff_mass == default_problem().vehicle.liftoff_mass + 4 * 1050.0
    # Every integrator sees the same staging: the eq 9 program flight by RK4 and by solve_ivp end alike, and the
    # mass bookkeeping of the solve_ivp flight closes.
    P, tab = pack(p)
    assert event_times(P).size == 4 and event_drops(P).tolist() == [300.0, 300.0, 1600.0, 0.0]
    rk = fly_program(p, method="rk4")["figures"]
    ref = fly_program(p, method="solve_ivp")["figures"]
    assert rk["final_time_s"] == pytest.approx(ref["final_time_s"], abs=0.05)
    assert rk["final_mass_kg"] == pytest.approx(ref["final_mass_kg"], abs=0.05)
    assert rk["final_V_m_s"] == pytest.approx(ref["final_V_m_s"], abs=0.5)


def test_a_fairing_is_dropped_at_its_time():
    p = with_keys(vehicle__fairing_mass=40.0, vehicle__fairing_jettison_time=150.0)
    v = p.vehicle
    assert [round(ph.t_end, 3) for ph in v.phases] == [round(v.t1, 3), 150.0, round(v.t2, 3)]
    assert v.phases[1].drop == 40.0 and v.phases[1].jettisoned == ("fairing",)
    assert v.phases[1].stage == v.phases[2].stage == 2
    assert v.liftoff_mass == default_problem().vehicle.liftoff_mass + 40.0
    P, tab = pack(p)
    t_end = float(P[P_T2])
    fl = fly(p, PiecewiseAlpha([0.0, t_end], [0.0, 0.0]), 0.0, initial_state(p), t_end, P=P, tab=tab)
    assert fl.y[-1, 2] == pytest.approx(v.burnout_mass, abs=1e-6)


def test_new_vehicle_keys_round_trip_through_flat_values():
    p = boosted(**{"stage.2.coast_before": 5.0})
    q = build_problem(flat_values(p))
    assert q.vehicle == p.vehicle
    assert [ph.t_end for ph in q.vehicle.phases] == [ph.t_end for ph in p.vehicle.phases]


@pytest.mark.parametrize("keys, field, words", [
    # an empty group
    ({"booster.1.count": 0}, "booster.1.count", "an integer in [1, 100]"),
    # groups that overlap: one outlasts stage 1 (it would burn beside stage 2), two of one name
    ({"booster.1.propellant_mass": 20000.0}, "booster.1.propellant_mass", "burns out by stage 1's separation"),
    ({"booster.2.name": "first pair"}, "booster.2.name", "a name no other booster group has"),
    ({"booster.2.ignition": "third pair"}, "booster.2.ignition", "or the name of a booster group listed before"),
    # a zero burn time
    ({"stage.2.vacuum_isp": 1e-6}, "stage.2.propellant_mass", "a burn time propellant / mass flow of at least"),
    # a coast before the first stage; a fairing without its time
    ({"stage.1.coast_before": 3.0}, "stage.1.coast_before", "0 s (stage 1 ignites at lift-off)"),
    ({"vehicle.fairing_mass": 40.0}, "vehicle.fairing_jettison_time", "before the last burnout"),
    # an orbit below the surface
    ({"final.altitude": -1000.0}, "final.altitude", "a finite number in (0, 2e+06] m"),
    # a payload the vehicle cannot lift off with
    ({"vehicle.upper_mass": 40000.0}, "vehicle.upper_mass", "a mass the lift-off thrust can raise"),
])
def test_bad_vehicles_are_one_line_errors_naming_the_field(keys, field, words):
    with pytest.raises(ProblemError) as e:
        boosted(**keys)
    msg = str(e.value)
    assert msg.startswith(f"{field}: must be ") and words in msg and "\n" not in msg, msg


def test_the_lift_off_check_names_the_largest_upper_mass():
    with pytest.raises(ProblemError) as e:
        with_keys(vehicle__upper_mass=30000.0)
    most = float(str(e.value).split("upper mass below ")[1].split(" kg")[0])
    with_keys(vehicle__upper_mass=most - 1.0)                      # lifts off
    with pytest.raises(ProblemError):
        with_keys(vehicle__upper_mass=most + 1.0)


def test_stage_and_booster_counts_are_bounded(tmp_path):
    text = (VEHICLES_DIR / "default.toml").read_text()
    stage = text[text.index("[[stage]]"):text.index("[[stage]]", text.index("[[stage]]") + 1)]
    path = tmp_path / "six.toml"
    path.write_text(text.replace(stage, stage * 5, 1))
    with pytest.raises(ProblemError, match=r"^stage: must be 1 to 5 \[\[stage\]\] tables, got 6"):
        load_problem(path)


def test_the_vertical_rise_must_end_before_the_first_staging_event():
    p = boosted()
    with pytest.raises(ProblemError, match=r"^alpha_program.vertical_time: must be below the first staging event"):
        p.replace(alpha_program={"vertical_time": p.vehicle.phases[0].t_end + 1.0})
    p.replace(alpha_program={"vertical_time": p.vehicle.phases[0].t_end - 1.0})


DELTA3_FILE = """
[vehicle]
name = "delta-iii"
reference_diameter = 4.0          # m: S = 4 pi m^2
upper_mass = 4164.0               # kg, payload

[[stage]]
name = "core"
propellant_mass = 95550.0
inert_mass = 8830.0
vacuum_thrust = 1083100.0
vacuum_isp = {core_isp!r}
nozzle_exit_area = 0.0

[[stage]]
name = "second"
propellant_mass = 16820.0
inert_mass = 2480.0
vacuum_thrust = 110094.0
vacuum_isp = {second_isp!r}
nozzle_exit_area = 0.0

[[booster]]
name = "six solids"
count = 6
propellant_mass = 17010.0
inert_mass = 2280.0
vacuum_thrust = 628500.0
vacuum_isp = {solid_isp!r}
nozzle_exit_area = 0.0

[[booster]]
name = "three solids"
count = 3
ignition = "six solids"
propellant_mass = 17010.0
inert_mass = 2280.0
vacuum_thrust = 628500.0
vacuum_isp = {solid_isp!r}
nozzle_exit_area = 0.0
"""


def test_the_delta_iii_vehicle_is_entered_as_a_vehicle_file(tmp_path):
    from solver.baselines.collocation_phases import (DELTA3_CORE, DELTA3_SECOND, DELTA3_SOLID, burn_phases,
                                                     delta3_vehicle, isp_s)
    path = tmp_path / "delta3.toml"
    path.write_text(DELTA3_FILE.format(core_isp=isp_s(DELTA3_CORE), second_isp=isp_s(DELTA3_SECOND),
                                       solid_isp=isp_s(DELTA3_SOLID)))
    v = load_problem(path).vehicle
    assert v.liftoff_mass == pytest.approx(301454.0)
    assert [round(ph.t_end, 6) for ph in v.phases] == [75.2, 150.4, 261.0, 961.0]
    assert [ph.drop for ph in v.phases] == pytest.approx([6 * 2280.0, 3 * 2280.0, 8830.0, 0.0])
    assert v.reference_area == pytest.approx(4 * 3.141592653589793)
    # the collocation's phases come from the same table
    row = lambda p: (p.t_start, p.t_end, p.vacuum_thrust, p.mass_flow, p.drop_at_start, float(p.free_end))
    assert [row(p) for p in burn_phases(v)] == [pytest.approx(row(p)) for p in burn_phases(delta3_vehicle())]


def test_a_solution_file_written_before_phases_and_elliptic_targets_still_loads(tmp_path):
    """Files of version 0.2.0 have no boosters, coasts, fairing or orbit keys, and the mission's gamma_f."""
    import json

    from solver import Solution
    s = solve(default_problem(dynamic={"layers": 12, "polish_knots": 0}), certify=False)
    path = s.save(tmp_path)["json"]
    d = json.loads(path.read_text())
    veh, mission = d["problem"]["vehicle"], d["problem"]["mission"]
    for k in ("boosters", "fairing_mass", "fairing_jettison_time"):
        del veh[k]
    for st in veh["stages"]:
        del st["coast_before"]
    mission["gamma_f"] = mission.pop("flight_path_angle")
    d["summary"]["stage2_propellant_left_kg"] = d["summary"].pop("propellant_left_kg")
    del d["summary"]["propellant_stage"]
    for k in ("perigee_altitude", "apogee_altitude", "semi_major_axis", "eccentricity", "raan",
              "argument_of_perigee"):
        del mission[k]
    path.write_text(json.dumps(d))
    old = Solution.load(path)
    assert old.problem.vehicle == s.problem.vehicle and old.problem.mission == s.problem.mission
    assert old.summary["propellant_left_kg"] == s.summary["propellant_left_kg"]


def test_a_study_table_written_before_the_margin_was_renamed_still_loads(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from solver.study.store import PARQUET, finished_rows, read_table
    pq.write_table(pa.table({"sample_id": [1, 2], "status": ["optimal", "unreachable"],
                             "stage2_propellant_left_kg": [171.4, None]}), tmp_path / PARQUET)
    assert read_table(tmp_path).column("propellant_left_kg").to_pylist() == [171.4, None]
    assert finished_rows(tmp_path)[1]["propellant_left_kg"] == 171.4


# ------------------------------------------------------------------------------------------------ elliptic targets

def elliptic(**keys):
    return with_keys(final__flight_path_angle="auto", **keys)


def test_an_elliptic_target_by_perigee_and_apogee_or_by_a_and_e():
    m = elliptic(final__perigee_altitude=200e3, final__apogee_altitude=600e3).mission
    r_p, r_a = m.R0 + 200e3, m.R0 + 600e3
    a, e = 0.5 * (r_p + r_a), (r_a - r_p) / (r_a + r_p)
    assert (m.orbit_a, m.orbit_e) == pytest.approx((a, e))
    r = m.R0 + m.h_f                                         # the insertion at final.altitude, 250 km
    assert m.v_f == pytest.approx(math.sqrt(m.mu * (2 / r - 1 / a)))
    h = math.sqrt(m.mu * a * (1 - e * e))
    assert m.gamma_f == pytest.approx(math.acos(h / (r * m.v_f))) and m.gamma_f > 0   # climbing, past perigee
    same = elliptic(final__semi_major_axis=a, final__eccentricity=e).mission
    assert (same.v_f, same.gamma_f) == pytest.approx((m.v_f, m.gamma_f))
    # a circular target is as it always was
    c = default_problem().mission
    assert (c.v_f, c.gamma_f, c.orbit_e) == (math.sqrt(c.mu / (c.R0 + c.h_f)), 0.0, 0.0)


def test_the_network_flies_to_an_elliptic_target_at_its_insertion_altitude():
    p = elliptic(final__perigee_altitude=200e3, final__apogee_altitude=600e3)
    s = solve(p, certify=False)
    assert s.status == "optimal", s.message
    m = p.mission
    V, g = s.trajectory["V"][-1], s.trajectory["gamma"][-1]
    assert abs(V - m.v_f) <= DEFAULT_SPEED_TOLERANCE * m.v_f
    assert abs(g - m.gamma_f) <= DEFAULT_GAMMA_TOLERANCE_RAD
    assert abs(s.trajectory["h"][-1] - m.h_f) < 1000.0


@pytest.mark.parametrize("keys, field, words", [
    ({"final.perigee_altitude": 200e3}, "final.apogee_altitude", "given with final.perigee_altitude"),
    ({"final.perigee_altitude": 300e3, "final.apogee_altitude": 200e3}, "final.apogee_altitude",
     "at least final.perigee_altitude"),
    # an orbit below the surface
    ({"final.semi_major_axis": 7.0e6, "final.eccentricity": 0.2}, "final.eccentricity",
     "an orbit with its perigee above the surface"),
    ({"final.perigee_altitude": -10e3, "final.apogee_altitude": 600e3}, "final.perigee_altitude",
     "a finite number in (0, 1e+09] m"),
    # the insertion altitude off the orbit
    ({"final.perigee_altitude": 300e3, "final.apogee_altitude": 600e3}, "final.altitude",
     "an insertion altitude on the target orbit"),
    ({"final.perigee_altitude": 200e3, "final.apogee_altitude": 600e3, "final.semi_major_axis": 7.0e6,
      "final.eccentricity": 0.01}, "final.semi_major_axis", "auto when final.perigee_altitude"),
])
def test_bad_orbits_are_one_line_errors_naming_the_field(keys, field, words):
    with pytest.raises(ProblemError) as e:
        build_problem({"final.flight_path_angle": "auto", **keys}, base=default_problem())
    msg = str(e.value)
    assert msg.startswith(f"{field}: must be ") and words in msg and "\n" not in msg, msg


def test_a_flight_path_angle_off_the_elliptic_orbit_is_refused():
    with pytest.raises(ProblemError, match=r"^final.flight_path_angle: must be auto or \+-1.1"):
        with_keys(final__perigee_altitude=200e3, final__apogee_altitude=600e3)   # the default file's 0 deg
    flipped = elliptic(final__perigee_altitude=200e3, final__apogee_altitude=600e3).mission
    down = with_keys(final__perigee_altitude=200e3, final__apogee_altitude=600e3,
                     final__flight_path_angle=-math.degrees(flipped.gamma_f)).mission
    assert down.gamma_f == pytest.approx(-flipped.gamma_f)


def test_the_network_refuses_an_orientation_it_does_not_fly_to():
    p = elliptic(final__perigee_altitude=200e3, final__apogee_altitude=600e3, final__raan=270.0)
    with pytest.raises(ProblemError, match=r"^final.raan: must be off for the network"):
        solve(p, certify=False)


# ------------------------------------------------------------------------------------------------ objectives

def test_max_payload_finds_the_upper_mass_that_uses_the_last_propellant():
    p = default_problem(dynamic={"layers": 40}, options={"objective": "max_payload"})
    s = solve(p, certify=False)
    info = s.summary["max_payload"]
    found = s.summary["max_payload_kg"]
    assert s.status == "optimal" and s.problem.vehicle.upper_mass == found == info["upper_mass_kg"]
    assert s.problem.options.objective == "max_payload"
    assert 0.0 < s.summary["propellant_left_kg"] <= 5.0          # within the search's stop of the edge
    # just above it the same grid reaches the target with nothing left, or not at all
    over = [h for h in info["history"] if h["upper_mass_kg"] > found]
    assert over and all(h["margin_kg"] in (None, 0.0) for h in over)
    base = solve(default_problem(dynamic={"layers": 40}), certify=False).summary["propellant_left_kg"]
    assert found > p.vehicle.upper_mass + 0.8 * base          # most of the margin became payload


def test_the_report_figures_mark_every_staging_event():
    from explorer.report import staging_marks
    p = load_problem(THREE_STAGE)
    marks = staging_marks(p)
    assert [m[1] for m in marks] == ["stage-1 off", "stage-2 off", "stage 3 ignition", "burnout"]
    assert [m[0] for m in marks] == [ph.t_end for ph in p.vehicle.phases]
    assert [m[1] for m in staging_marks(boosted())] == ["first pair off", "second pair off", "stage-1 off", "burnout"]


def test_the_scene_draws_an_elliptic_target_from_perigee_to_apogee():
    import viser

    from explorer.scene import SceneView, insertion_anomaly, orbit_radii
    p = elliptic(final__perigee_altitude=200e3, final__apogee_altitude=600e3)
    m = p.mission
    nu = insertion_anomaly(m)
    assert orbit_radii(m, nu) == pytest.approx(m.R0 + m.h_f)
    assert orbit_radii(m, 0.0) == pytest.approx(m.R0 + 200e3) and orbit_radii(m, math.pi) == pytest.approx(
        m.R0 + 600e3)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        for prob in (p, p.replace(model={"dynamics": "rotating"})):
            view = SceneView(server, prob)
            r = np.linalg.norm(np.asarray(view.orbit.points, float).reshape(-1, 3), axis=1)
            k = view.k
            assert r.min() == pytest.approx(m.R0 + k * 200e3, rel=1e-4)
            assert r.max() == pytest.approx(m.R0 + k * 600e3, rel=1e-4)
    finally:
        server.stop()


def test_a_study_varies_and_disperses_the_new_vehicle_and_orbit_keys(tmp_path):
    from solver.study.spec import load_spec
    vehicle = tmp_path / "three_stage_elliptic.toml"
    vehicle.write_text(THREE_STAGE.read_text().replace("flight_path_angle = 0.0             # deg",
                                                       'perigee_altitude = 250000.0\napogee_altitude = 300000.0'))
    spec = tmp_path / "study.toml"
    spec.write_text(f"""
[study]
vehicle = "{vehicle}"
seed = 3
samples = 4

[[vary]]
key = "stage.3.coast_before"
values = [10.0, 20.0]

[[vary]]
key = "final.apogee_altitude"
values = [250000.0, 400000.0]

[[disperse]]
key = "stage.3.vacuum_isp"
distribution = "normal"
sigma_rel = 0.01
""")
    s = load_spec(spec)
    samples = s.build_samples()
    assert len(samples) == 2 * 2 * 4
    probs = [s.problem(x) for x in samples]
    assert {p.vehicle.stages[2].coast_before for p in probs} == {10.0, 20.0}
    assert {round(p.mission.orbit_radii[1] - p.mission.R0) for p in probs} == {250000, 400000}
    assert len({p.vehicle.stages[2].vacuum_isp for p in probs}) == 16


def test_a_motor_by_mass_flow_and_sea_level_thrust_is_the_same_motor():
    from solver.model.constants import P_SEA_LEVEL_PA
    st = default_problem().vehicle.stages[0]
    alt = with_keys(**{"stage__1__vacuum_isp": "auto", "stage__1__mass_flow": st.mass_flow,
                       "stage__1__nozzle_exit_area": "auto",
                       "stage__1__sea_level_thrust": st.vacuum_thrust - st.nozzle_exit_area * P_SEA_LEVEL_PA})
    a = alt.vehicle.stages[0]
    assert a.mass_flow == st.mass_flow and a.isp == pytest.approx(st.vacuum_isp)
    assert a.exit_area == pytest.approx(st.nozzle_exit_area)
    assert alt.vehicle.phases[0].t_end == pytest.approx(default_problem().vehicle.phases[0].t_end)
    with pytest.raises(ProblemError, match=r"^stage.1.vacuum_isp: must be auto when stage.1.mass_flow is given"):
        with_keys(stage__1__mass_flow=200.0)
    with pytest.raises(ProblemError, match=r"^stage.2.nozzle_exit_area: must be present in the vehicle file, or "
                       r"stage.2.sea_level_thrust instead"):
        with_keys(stage__2__nozzle_exit_area="auto")
    with pytest.raises(ProblemError, match=r"^stage.1.sea_level_thrust: must be at most stage.1.vacuum_thrust"):
        with_keys(stage__1__nozzle_exit_area="auto", stage__1__sea_level_thrust=9e5)

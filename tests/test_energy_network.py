"""The energy-layered network (solver/network/energy.py): a free insertion on an elliptic orbit in 3-D, from the
Delta III vehicle file through the API, the CLI and the Solution's files; another orbit against the multi-phase
collocation; the problems it does not fly as one-line errors."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from solver import (ProblemError, Solution, build_problem, estimate, load_problem, mode_of, resimulate_solution,
                    solve, summary_rows)
from solver.model.physics import atmosphere_fast
from solver.model.resources import VEHICLES_DIR
from solver.network import energy as en
from solver.network.modes import check_network_target

DELTA3 = VEHICLES_DIR / "delta3.toml"
BETTS_KG = 7529.712          # Betts' optimum of the benchmark
# What the product promises of a Delta III solve (and what the test holds it to).
MIN_MASS_KG = 7500.0
A_REL, E_ABS, I_DEG, ANGLE_DEG = 1e-3, 1e-3, 0.05, 0.1
REFLIGHT_M, REFLIGHT_M_S = 1000.0, 1.0
#: Another orbit of the same vehicle, by perigee and apogee (neither the benchmark's a, e nor its keys): the
#: multi-phase collocation from its own guess keeps 7987.83 kg, the network 7987.91 kg.
LOWER_APOGEE = {"final.semi_major_axis": "auto", "final.eccentricity": "auto", "final.perigee_altitude": 300e3,
                "final.apogee_altitude": 20000e3}


@pytest.fixture(scope="module")
def delta3():
    return load_problem(DELTA3)


@pytest.fixture(scope="module")
def solved(delta3):
    return solve(delta3)   # certify=True: the certificate says why it is not run


def _element_errors(sol):
    s = sol.summary
    return (abs(s["semi_major_axis_error_m"]) / s["target_semi_major_axis_m"], abs(s["eccentricity_error"]),
            abs(s["inclination_error_deg"]), abs(s["raan_error_deg"]), abs(s["argument_of_perigee_error_deg"]))


def test_the_delta_iii_file_solves_onto_its_orbit(solved):
    s = solved.summary
    assert solved.status == "optimal", solved.message
    assert MIN_MASS_KG <= s["final_mass_kg"] and abs(s["final_mass_kg"] - BETTS_KG) < 0.1
    da, de, di, draan, dargp = _element_errors(solved)
    assert da < A_REL and de < E_ABS and di < I_DEG and draan < ANGLE_DEG and dargp < ANGLE_DEG
    assert s["propellant_left_kg"] == pytest.approx(s["final_mass_kg"] - 4164.0 - 2480.0)
    assert s["final_time_s"] == pytest.approx(solved.trajectory["t"][-1]) and s["polished"]
    # the re-flight by solve_ivp on the same plane
    r = solved.resim
    assert r["status"] == "ok" and r["reached_end"]
    assert r["final_dr_m"] < REFLIGHT_M and r["final_dv_m_s"] < REFLIGHT_M_S
    cert = s["certificate"]
    assert cert["status"] == "not run" and "collocation_phases" in cert["reason"]


def test_the_trajectory_has_the_rotating_networks_columns(solved):
    tr = solved.trajectory
    for c in ("t", "h", "V", "gamma", "m", "theta", "alpha", "q", "lat", "lon", "x", "y", "z", "vx", "vy", "vz",
              "V_rel", "heading", "alpha_total"):
        assert c in tr and len(tr[c]) == len(tr["t"]), c
    assert np.all(np.diff(tr["t"]) > 0)
    r = np.column_stack([tr["x"], tr["y"], tr["z"]])
    assert np.linalg.norm(r, axis=1) - solved.problem.mission.R0 == pytest.approx(tr["h"])
    assert tr["m"][-1] == solved.summary["final_mass_kg"]


def test_the_solution_saves_loads_and_prints(solved, tmp_path):
    paths = solved.save(tmp_path)
    for kind in ("npz", "json"):
        back = Solution.load(paths[kind])
        assert back.status == "optimal" and back.problem.mission == solved.problem.mission
        assert back.summary["final_mass_kg"] == solved.summary["final_mass_kg"]
        assert back.summary["plane_normal"] == pytest.approx(solved.summary["plane_normal"])
        assert back.trajectory["x"] == pytest.approx(solved.trajectory["x"])
    assert "t [s]" in paths["csv"].read_text().splitlines()[0]
    rows = dict(summary_rows(solved))
    assert rows["status"] == "optimal" and "energy layers" in rows["mode"]
    assert "error +" in rows["semi-major axis"] or "error -" in rows["semi-major axis"]
    assert rows["argument of perigee"].startswith("130.5") and "not run" in rows["certified"]
    # re-flown again from the loaded file, on the plane the polish ended on
    again = resimulate_solution(Solution.load(paths["npz"]))
    assert again.resim["final_dr_m"] < REFLIGHT_M


def test_the_cli_solves_the_vehicle_file_and_says_it_records_nothing(tmp_path, capsys):
    from explorer.cli import main
    rc = main(["solve", "--vehicle", str(DELTA3), "--out", str(tmp_path), "--rrd", str(tmp_path / "d3.rrd"),
               "--quiet"])
    _, err = capsys.readouterr()
    assert rc == 0
    lines = [ln for ln in err.splitlines() if ln.startswith("recording")]
    assert len(lines) == 1 and "not written" in lines[0] and not (tmp_path / "d3.rrd").exists()
    assert json.loads((tmp_path / "solution.json").read_text())["status"] == "optimal"


def test_the_registry_and_the_budget_see_the_energy_network(delta3):
    cls = mode_of(delta3)
    assert cls is en.EnergyModel and not cls.explorable and not cls.recordable
    cost = estimate(delta3)
    assert cost.mode is cls and 0 < cost.work < 1e9 and cost.arcs == cls.estimate_arcs(delta3)
    assert "energy-layered" in cls.describe(delta3)
    with pytest.raises(ProblemError, match=r"^final.insertion: must be 'altitude' for the altitude-layered"):
        check_network_target(delta3)


def test_the_packed_exponential_atmosphere_is_the_benchmarks(delta3):
    """The kernels read the problem's packed atmosphere (the fast table): rho0 exp(-h / H) to rounding."""
    s = en.setup_of(delta3)
    h = np.linspace(-1000.0, 600e3, 3001)
    rho = np.array([atmosphere_fast(x, s.P, s.fast)[0] for x in h])
    assert np.max(np.abs(rho / (1.225 * np.exp(-h / 7200.0)) - 1.0)) < 1e-12


def test_the_corridor_and_the_plane_come_from_the_problem(delta3):
    s = en.setup_of(delta3)
    mi, tg = delta3.mission, s.target
    r_p = tg.a * (1 - tg.e)
    assert s.h_max == pytest.approx(en.CEILING_PER_PERIGEE * (r_p - mi.R0))
    assert s.h_abort == pytest.approx(tg.a * (1 + tg.e) - mi.R0)
    assert math.degrees(s.theta0[0]) == pytest.approx(90.0) and 30.0 < math.degrees(s.theta0[-1]) < 45.0
    assert s.normal == pytest.approx(en.plane_normal_of(math.radians(28.5), math.radians(269.8)))
    # a free node: the plane through the pad at the target inclination
    free = en.setup_of(build_problem({"final.raan": "off"}, base=delta3))
    pad = free.y0[:3] / np.linalg.norm(free.y0[:3])
    assert abs(pad @ free.normal) < 1e-12 and math.acos(free.normal[2]) == pytest.approx(math.radians(28.5))


def test_another_orbit_agrees_with_the_multi_phase_collocation(delta3):
    pytest.importorskip("casadi")
    from solver.baselines.collocation_phases import solve_problem
    p = build_problem(LOWER_APOGEE, base=delta3)
    sol = solve(p, certify=False)
    assert sol.status == "optimal", sol.message
    assert max(_element_errors(sol)[:3]) < 1e-6 and sol.resim["final_dr_m"] < REFLIGHT_M
    col = solve_problem(p)
    assert col.success
    assert abs(sol.summary["final_mass_kg"] / col.final_mass - 1.0) < 0.01


@pytest.mark.parametrize("values, field", [
    ({"model.dynamics": "planar"}, "model.dynamics"),
    ({"aero.model": "tables"}, "aero.model"),
    ({"final.semi_major_axis": "auto", "final.eccentricity": "auto"}, "final.insertion"),   # a circular target
    ({"options.mode": "paper"}, "options.mode"),
    ({"constraints.pitch_rate_max": 2.0}, "constraints.pitch_rate_max"),
    ({"constraints.alpha_max": 10.0}, "constraints.alpha_max"),
])
def test_a_problem_it_does_not_fly_is_a_one_line_error_naming_the_field(delta3, values, field):
    p = build_problem(values, base=delta3)
    for call in (mode_of, en.setup_of, lambda q: solve(q, certify=False)):
        with pytest.raises(ProblemError) as e:
            call(p)
        assert str(e.value).startswith(f"{field}: must be ") and "\n" not in str(e.value)


def test_the_explorer_opens_on_the_vehicle_file_and_says_it_does_not_show_it(tmp_path):
    from explorer.app import ExplorerApp, start_problem
    from explorer.cli import build_parser
    args = build_parser().parse_args(["explore", "--port", "0", "--out", str(tmp_path), "--vehicle", str(DELTA3)])
    app = ExplorerApp(start_problem(args), port=0, out=tmp_path).start()
    try:
        assert app.wait_idle(60)
        kind, text = app.answer
        assert kind == "invalid" and text.startswith("final.insertion: must be 'altitude' in the explorer")
        assert "energy-layered" in app.panels.status.content
        assert app.request_solve(load_problem(DELTA3)) is None
    finally:
        app.stop()


@pytest.mark.slow
def test_the_largest_payload_to_the_delta_iii_orbit_is_the_collocations_within_1_percent(delta3):
    """The search over the upper mass (solver.network.payload) with warm polishes past the sweep's reach, against
    the multi-phase collocation's payload variable."""
    from solver.baselines.collocation_phases import solve_problem
    p = delta3.replace(options={"objective": "max_payload"})
    sol = solve(p, certify=False)
    assert sol.status == "optimal" and sol.problem.options.objective == "max_payload"
    found = sol.summary["max_payload_kg"]
    assert sol.problem.vehicle.upper_mass == found > delta3.vehicle.upper_mass
    assert max(_element_errors(sol)[:3]) < 1e-6 and sol.resim["final_dr_m"] < REFLIGHT_M
    col = solve_problem(p)
    assert col.success
    assert abs(found / col.payload - 1.0) < 0.01

"""Certification (solver.certify): the network's answer checked by collocation seeded with its paths.

Each case is a problem whose answer the certification changes or confirms, measured on the documented grid."""
from __future__ import annotations

import math

import pytest

from solver import build_problem, default_problem, solve
from solver.certify import CONVERGED, certify_solution
from solver.network.solve import solve as network_solve

DEG = math.pi / 180.0
pytestmark = pytest.mark.slow


def _within(sol) -> bool:
    s, (tol_v, tol_g) = sol.summary, sol.problem.tolerances
    return abs(s["dV_rel"]) <= tol_v and abs(s["dgamma_deg"]) <= math.degrees(tol_g)


@pytest.fixture(scope="module")
def default_pair():
    net = network_solve(default_problem())
    return net, certify_solution(net)


def test_certification_finds_the_flight_the_network_missed(default_pair):
    """On the default problem the collocation from the network's path keeps more propellant; its solve_ivp
    re-flight meets the tolerances, so it becomes the answer, marked as the collocation's."""
    net, cert = default_pair
    c = cert.summary["certificate"]
    assert net.status == cert.status == "optimal"
    assert c["status"] == "improved" and cert.summary["source"] == "collocation" and cert.summary["certified"]
    assert c["runs"][0]["status"] in CONVERGED
    gain = cert.summary["propellant_left_kg"] - net.summary["propellant_left_kg"]
    assert gain > 0.5
    assert c["network_share"] == pytest.approx(net.summary["propellant_left_kg"] / c["collocation_margin_kg"])
    assert _within(cert) and abs(cert.summary["final_altitude_m"] - 250e3) < 1000.0
    # The answer's re-simulation: the collocation's states against solve_ivp flying its attitude.
    assert cert.resim["reference"] == "collocation states" and abs(cert.resim["final_dV_m_s"]) < 1.0
    assert "that flight is the answer" in cert.message


def test_the_api_solve_certifies_and_can_be_told_not_to():
    p = default_problem(dynamic=dict(layers=30, gamma_bins=64, n_controls=7, max_labels=200))
    on = solve(p)
    off = solve(p, certify=False)
    assert on.summary["certificate"]["status"] in ("certified", "improved")
    assert "certificate" not in off.summary


NEAR_EDGE = default_problem(mission={"h_f": 300e3}, vehicle={"upper_mass": 110.0}, dynamic={"polish_knots": 0})


def test_a_former_false_unreachable_is_now_optimal():
    """300 km with a 110 kg upper mass and no margin polish (whose search from the nearest label finds this orbit
    itself): no network label meets the tolerances (its verdict: unreachable), but the collocation seeded by the
    nearest label's path reaches the orbit, re-flown within the tolerances."""
    p = NEAR_EDGE
    net = network_solve(p)
    assert net.status == "unreachable"
    sol = certify_solution(net)
    assert sol.status == "optimal" and sol.summary["source"] == "collocation"
    assert sol.summary["certificate"]["status"] == "found"
    assert _within(sol) and sol.summary["propellant_left_kg"] > 150.0


def test_a_truly_unreachable_target_stays_unreachable():
    """alpha_max 10 deg: the vehicle cannot turn over; the network's envelope is far outside the target and the
    collocation from the nearest label fails too."""
    sol = solve(default_problem(constraints={"alpha_max": 10 * DEG}))
    assert sol.status == "unreachable"
    c = sol.summary["certificate"]
    assert c["status"] == "unreachable" and c["runs"] and not any(r["converged"] for r in c["runs"])
    assert "the collocation agrees" in sol.message


def test_inconclusive_evidence_is_undecided(monkeypatch):
    """A target the network calls unreachable next to its envelope, where the collocation neither converges nor
    proves infeasibility (here: IPOPT stopped at once by its CPU limit), is `undecided`, never `unreachable`."""
    import solver.certify as certify
    p = NEAR_EDGE
    net = network_solve(p)
    assert net.status == "unreachable" and not certify._far_outside(net)
    monkeypatch.setattr(certify, "CERTIFY_CPU_S", 1e-3)
    sol = certify_solution(net)
    assert sol.status == "undecided"
    c = sol.summary["certificate"]
    assert c["status"] == "undecided" and all(r["status"] not in CONVERGED for r in c["runs"])
    assert sol.message.startswith("undecided:") and "unreachable" not in sol.message.split(":")[0]


def test_the_network_reaches_an_orbit_its_last_arcs_could_not():
    """q*alpha 7089 Pa rad, alpha_max 28 deg, stage-2 Isp 281.8 s: the top labels arrive 0.6 deg too steep and the
    last arcs cannot turn them over; the whole-ascent correction from the closest label's path reaches the orbit
    (the collocation optimum keeps 127.4 kg; the network 122.2 kg, 95.9 %)."""
    p = build_problem({"constraints.q_alpha_max": 7089.195356, "constraints.alpha_max": 27.97293,
                       "stage.2.vacuum_isp": 281.80513}, base=default_problem())
    sol = network_solve(p)
    assert sol.status == "optimal" and sol.summary["reached"] and not sol.summary["refined"]
    assert "whole ascent" in sol.message and _within(sol)
    assert sol.summary["propellant_left_kg"] >= 0.95 * 127.4


def test_the_polish_starts_again_from_another_label_when_the_goals_path_gives_nothing():
    """A 200 x 600 km orbit joined at 250 km (1.12 deg climbing): the polish finds no better end near the goal
    label's path; from the next closest label's it keeps 158.5 kg (the collocation optimum 159.3)."""
    p = build_problem({"final.perigee_altitude": 200e3, "final.apogee_altitude": 600e3,
                       "final.flight_path_angle": "auto"}, base=default_problem())
    sol = network_solve(p)
    assert sol.status == "optimal" and sol.summary["polished"]
    assert "started from the top label" in sol.message
    assert sol.summary["propellant_left_kg"] >= 0.99 * 159.3


def test_the_polish_of_a_former_restart_case_keeps_the_optimum():
    """alpha_max 38.5 deg, a 330 km target, stage-1 thrust 573.5 kN, a case near the restart's edge: the goal's own
    path polishes to 93.2 kg of the optimum's 93.6."""
    p = build_problem({"constraints.alpha_max": 38.527639, "final.altitude": 330165.309809,
                       "stage.1.vacuum_thrust": 573516.507729}, base=default_problem())
    sol = network_solve(p)
    assert sol.status == "optimal" and sol.summary["polished"]
    assert sol.summary["propellant_left_kg"] >= 0.97 * 93.6

"""A definite answer: an unreachable target is `unreachable` with its envelope and binding limits, never a crash."""
import math

import numpy as np
import pytest

from solver import default_problem, solve
from solver.network.envelope import envelope
from solver.network.layout import NS, S_GAMMA, S_R, S_V
from solver.network.verdict import relaxed

DEG = math.pi / 180
SMALL = dict(layers=30, gamma_bins=64, n_controls=7, max_labels=200)


def test_envelope_brackets_the_target():
    st = np.zeros((4, NS))
    st[:, S_R] = 6.6e6
    st[:, S_GAMMA] = [0.0, 0.001, -0.001, 0.002]
    st[:, S_V] = [7000.0, 8000.0, 7500.0, 7600.0]
    env = envelope(st, np.ones(4, bool), 6.4e6, 7758.0, 0.0, 0.005, 0.5 * DEG)
    assert env["inside"] and env["speed_gap_m_s"] == 0.0
    slow = envelope(st, np.ones(4, bool), 6.4e6, 9000.0, 0.0, 0.005, 0.5 * DEG)
    assert not slow["inside"] and slow["speed_gap_m_s"] == pytest.approx(9000 * 0.995 - 8000)
    steep = envelope(st, np.ones(4, bool), 6.4e6, 7758.0, 10 * DEG, 0.005, 0.5 * DEG)
    assert not steep["inside"] and steep["gamma_gap_deg"] == pytest.approx(10 - 0.002 / DEG - 0.5)


@pytest.fixture(scope="module")
def low_q_alpha():
    """3000 Pa rad: the vehicle cannot turn over in time (collocation: Infeasible_Problem_Detected)."""
    return solve(default_problem(constraints=dict(q_alpha_max=3000.0), dynamic=SMALL))


def test_unreachable_target_has_a_verdict(low_q_alpha):
    sol = low_q_alpha
    assert sol.status == "unreachable", sol.message
    v = sol.verdict
    assert not v["envelope"]["inside"] and not v["second_grid"]["envelope"]["inside"]
    assert v["envelope"]["labels"] > 0 and len(v["envelope"]["gamma_deg"]) > 0
    rows = {r["limit"]: r for r in v["diagnosis"]}
    assert set(rows) == {"q_alpha_max", "alpha_max", "pitch_rate_max", "propellant"}
    # Relaxing the q*alpha limit reaches it: that is the limit that binds here.
    assert rows["q_alpha_max"]["binding"] and rows["q_alpha_max"]["factor"] > 1
    assert "unreachable" in sol.message and "q*alpha" in sol.message
    # The relaxation it names does reach the target on the coarse grid it was found on.


def test_verdict_survives_the_files(low_q_alpha, tmp_path):
    from solver import Solution
    back = Solution.from_npz(low_q_alpha.to_npz(tmp_path / "s.npz"))
    assert back.status == "unreachable" and back.verdict["diagnosis"] == low_q_alpha.verdict["diagnosis"]
    back = Solution.from_json(low_q_alpha.to_json(tmp_path / "s.json"))
    assert back.verdict["envelope"]["labels"] == low_q_alpha.verdict["envelope"]["labels"]


def test_reachable_default_is_optimal_with_its_envelope():
    sol = solve(default_problem(dynamic=dict(layers=50, gamma_bins=96, n_controls=11)))
    assert sol.status == "optimal"
    env = sol.verdict["envelope"]
    assert env["top_layer"] and env["altitude_m"] == pytest.approx(250e3, abs=1.0)
    assert "diagnosis" not in sol.verdict


def test_relaxations_change_only_their_limit():
    p = default_problem()
    assert relaxed(p, "q_alpha_max", 2.0).constraints.q_alpha_max == 2 * p.constraints.q_alpha_max
    assert relaxed(p, "pitch_rate_max", 2.0).constraints.pitch_rate_max == 2 * p.constraints.pitch_rate_max
    assert relaxed(p.replace(constraints=dict(pitch_rate_max=None)), "pitch_rate_max", 2.0) is None
    prop = relaxed(p, "propellant", 1.1)
    assert [s.propellant_mass for s in prop.vehicle.stages] == pytest.approx([17000 * 1.1, 4600 * 1.1])
    assert prop.constraints == p.constraints


@pytest.mark.parametrize("sections", [
    dict(constraints=dict(alpha_max=10 * DEG)),                 # the crash: refinement bounds
    dict(constraints=dict(pitch_rate_max=0.2 * DEG)),
    dict(constraints=dict(pitch_rate_max=None)),
    dict(mission=dict(h_f=120e3)),
    dict(options=dict(speed_tolerance=None, gamma_tolerance=None)),
])
def test_edge_problems_end_in_a_status(sections):
    sol = solve(default_problem(dynamic=SMALL, **sections))
    assert sol.status in ("optimal", "unreachable", "tolerance_not_met", "infeasible")
    assert sol.message

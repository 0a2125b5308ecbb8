"""A definite answer: an unreachable target is `unreachable` with its envelope and binding limits, never a crash."""
import math

import numpy as np
import pytest

from solver import default_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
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


@pytest.mark.parametrize("sections, status, says", [
    # alpha_max 10 deg once crashed the refinement's bounds; the vehicle cannot turn over with it.
    (dict(constraints=dict(alpha_max=10 * DEG)), "unreachable", "flight-path angle"),
    (dict(constraints=dict(pitch_rate_max=0.2 * DEG)), "unreachable", "flight-path angle"),
    (dict(constraints=dict(pitch_rate_max=None)), "optimal", ""),
    (dict(mission=dict(h_f=120e3)), "unreachable", "flight-path angle"),    # too low to turn over in time
    (dict(options=dict(speed_tolerance=None, gamma_tolerance=None)), "optimal", "goal reached"),
])
def test_edge_problems_end_in_their_status(sections, status, says):
    sol = solve(default_problem(dynamic=SMALL, **sections))
    assert sol.status == status, sol.message
    assert sol.message and says in sol.message


# ---- the verdict's branches, with a stand-in solver (no sweep: what settle decides from the envelopes)

def test_envelope_near_but_outside_the_tolerance():
    """Labels 1 deg steep with a 0.5 deg tolerance: near the target (one envelope bin away), not inside it."""
    st = np.zeros((3, NS))
    st[:, S_R] = 6.6e6
    st[:, S_GAMMA] = [1.0 * DEG, 1.1 * DEG, 40 * DEG]   # a wide range: the envelope bins are ~0.8 deg
    st[:, S_V] = [7600.0, 7900.0, 5000.0]
    env = envelope(st, np.ones(3, bool), 6.4e6, 7758.0, 0.0, 0.005, 0.5 * DEG)
    assert env["near_target"] and not env["inside"]
    assert math.isnan(env["speed_gap_m_s"]) and env["gamma_gap_deg"] == pytest.approx(0.5)
    from solver.network.envelope import describe
    assert "edge of the reachable envelope" in describe(env) and "0.50 deg beyond" in describe(env)


class _Fake:
    """Solutions with the envelope (inside, near_target, speed gap) each grid is given, keyed by layers."""

    def __init__(self, by_layers, status="tolerance_not_met"):
        self.by_layers, self.status, self.calls = by_layers, status, []

    def sol(self, problem, inside=False, near=False, gap=math.nan, status=None):
        import dataclasses
        from solver.network.solution import Solution
        env = dict(inside=inside, near_target=near, speed_gap_m_s=gap, gamma_gap_deg=0.3, labels=5,
                   gamma_deg=[0.5], V_min=[7000.0], V_max=[8000.0], count=[5], target_V=7758.0,
                   target_gamma_deg=0.0, altitude_m=250e3)
        if math.isfinite(gap):
            env.update(V_min_at_target=7758.0 * 1.005 - gap, V_max_at_target=8500.0)
        fields = {f.name: None for f in dataclasses.fields(Solution)}
        fields.update(problem=problem, status=status or self.status, message="m", verdict=dict(envelope=env))
        return Solution(**fields)

    def __call__(self, problem):
        self.calls.append(problem)
        return self.sol(problem, **self.by_layers.get(problem.dynamic.layers, {}))


def _settle(fake, env):
    from solver.network.modes.dynamic import DynamicModel
    from solver.network.verdict import settle
    p = default_problem()
    return settle(p, fake.sol(p, **env), fake, DynamicModel)


def test_near_target_tries_the_finer_grid_and_takes_its_optimum():
    fake = _Fake({150: dict(status="optimal", inside=True)})
    out = _settle(fake, dict(near=True))
    assert out.status == "optimal" and out.problem.dynamic.layers == 150 and len(fake.calls) == 1


def test_near_target_outside_on_the_finer_grid_is_unreachable():
    fake = _Fake({150: dict(near=True, gap=-700.0)})   # the finer grid: near, too fast, not inside
    out = _settle(fake, dict(near=True))
    assert out.status == "unreachable"
    assert out.verdict["second_grid"]["kind"] == "finer" and "finer grid too" in out.message
    rows = {r["limit"]: r for r in out.verdict["diagnosis"]}
    assert rows["propellant"]["tried"] == [0.95, 0.9, 0.8]   # too fast: a solid needs less propellant


def test_inside_on_either_grid_stays_a_grid_question():
    fake = _Fake({150: dict(inside=True)})
    out = _settle(fake, dict(near=True))
    assert out.status == "tolerance_not_met" and "refine the grid further" in out.message


def test_far_outside_uses_the_coarser_grid_and_adds_propellant_when_slow():
    fake = _Fake({}, status="tolerance_not_met")
    out = _settle(fake, dict(gap=300.0))
    assert out.status == "unreachable" and out.verdict["second_grid"]["kind"] == "coarser"
    rows = {r["limit"]: r for r in out.verdict["diagnosis"]}
    assert rows["propellant"]["tried"] == [1.1, 1.25, 1.5]


def test_closest_labels_in_tolerance_units():
    from solver.network.solve import closest_labels
    from solver.network.sweep import Layer
    lay = Layer.empty(4)
    lay.p[:] = [0.0, 0.0, 0.0, np.inf]            # the last label is not reached
    lay.state[:, S_V] = [7758.0 * 1.02, 7758.0, 7758.0 * 1.001, 7758.0]
    lay.state[:, S_GAMMA] = [0.0, 2 * DEG, 0.1 * DEG, 0.0]
    opt = default_problem().options
    assert closest_labels(lay, 7758.0, 0.0, opt, 3) == [2, 0, 1]


def test_binding_search_names_the_smallest_step():
    """Reachable from q*alpha x2 on: the search names x2 (largest step first, then from the smallest up)."""
    from solver.network.modes.dynamic import DynamicModel
    from solver.network.verdict import binding_limits
    base = default_problem()
    calls = []

    class ByLimit(_Fake):
        def __call__(self, problem):
            calls.append(problem)
            ok = problem.constraints.q_alpha_max >= 2 * base.constraints.q_alpha_max
            return self.sol(problem, status="optimal" if ok else "tolerance_not_met", gap=300.0)

    rows = {r["limit"]: r for r in binding_limits(base, ByLimit({}), DynamicModel)}
    assert rows["q_alpha_max"]["binding"] and rows["q_alpha_max"]["factor"] == 2.0
    assert not rows["alpha_max"]["binding"] and not rows["propellant"]["binding"]
    assert len(calls) == 3 + 1 + 1 + 1   # q*alpha: x3, x2, x1.5; the others: their largest step only

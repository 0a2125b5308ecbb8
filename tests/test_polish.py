"""The dynamic mode's margin polish (DynamicModel.polish): after an optimal solve, a smooth correction of the
whole ascent's alpha that ends exactly on the orbit (V = V_f at h_f, gamma = gamma_f) with more propellant left.

Family member 08 (alpha_max 30 deg) is the case that needs it: the network alone keeps 136.4 kg of the
collocation optimum's 174.8 kg (78 %); polished, 174.3 kg (99.7 %), on the documented grid (bench/family.py).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from solver import load_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.network.modes.dynamic import DynamicModel

MEMBER_08 = Path(__file__).resolve().parent.parent / "assets" / "vehicles" / "family" / "08_alpha_max_30deg.toml"


@pytest.fixture(scope="module")
def pair():
    p = load_problem(MEMBER_08)
    return solve(p), solve(p.replace(dynamic={"polish_knots": 0}))


def test_the_polish_gains_margin_and_ends_on_the_orbit(pair):
    sol, plain = pair
    s, info = sol.summary, sol.summary["polish"]
    assert sol.status == "optimal" and plain.status == "optimal"
    assert s["polished"] and not plain.summary["polished"] and plain.summary["polish"] == {}
    gain = s["propellant_left_kg"] - plain.summary["propellant_left_kg"]
    assert gain == pytest.approx(info["gain_kg"], abs=1e-6) and gain > 20.0
    # The end is the speed event, on the target altitude with the target flight-path angle.
    mi = sol.problem.mission
    assert abs(sol.trajectory["V"][-1] - mi.v_f) <= 1e-2
    from solver.network.modes.polish import POLISH_ALTITUDE_TOL_M, POLISH_GAMMA_FRACTION
    assert abs(s["final_altitude_m"] - sol.problem.target_altitude) <= POLISH_ALTITUDE_TOL_M
    assert abs(s["dgamma_deg"]) <= POLISH_GAMMA_FRACTION * math.degrees(sol.problem.tolerances[1])
    assert "margin polish" in sol.message


def test_the_polished_flight_keeps_the_limits_and_re_flies(pair):
    sol, plain = pair
    s, c = sol.summary, sol.problem.constraints
    assert s["max_pitch_rate_deg_s"] <= math.degrees(c.pitch_rate_max) * (1 + 1e-6)
    assert s["max_q_alpha"] <= c.q_alpha_max * (1 + 2e-3)
    assert np.all(np.abs(sol.trajectory["alpha"]) <= c.alpha_max * (1 + 2e-3))
    # The re-simulation (solve_ivp under the same attitude history) lands where the polished flight ends.
    assert sol.resim["status"] == "ok"
    assert abs(sol.resim["final_dV_m_s"]) < 0.05 and abs(sol.resim["final_dh_m"]) < 1.0
    assert np.all(np.diff(sol.trajectory["t"]) > 0)


def test_the_polish_is_off_in_evidence_solves_and_never_loses_margin():
    p = load_problem(MEMBER_08)
    assert DynamicModel.evidence(p).dynamic.polish_knots == 0
    # On the explorer's grid, default problem: kept only with a gain,
    # so never below the unpolished margin.
    from solver import default_problem
    q = default_problem(dynamic={**DynamicModel.interactive["dynamic"], "polish_knots": 8}, options={"resimulate": False})
    a, b = solve(q), solve(q.replace(dynamic={"polish_knots": 0}))
    assert a.status == b.status == "optimal"
    assert a.summary["propellant_left_kg"] >= b.summary["propellant_left_kg"]
    assert a.summary["polished"] == (a.summary["propellant_left_kg"] > b.summary["propellant_left_kg"])


def test_a_pending_polish_done_later_is_the_inline_one(pair):
    """solve(..., polish=False) (the explorer shows the network's path first) leaves the polish pending;
    polish_solution then gives the inline polish's flight exactly, and redoes a re-simulation already done."""
    from solver import polish_solution, summary_rows
    sol, plain = pair
    first = solve(sol.problem, polish=False)
    assert first.summary["polish"] == {"status": "pending"} and not first.summary["polished"]
    assert first.summary["propellant_left_kg"] == pytest.approx(plain.summary["propellant_left_kg"], abs=1e-9)
    assert ("margin polish", "pending") in summary_rows(first)
    later = polish_solution(first)
    assert later.pending_polish is None and later.summary["polished"]
    assert later.summary["propellant_left_kg"] == pytest.approx(sol.summary["propellant_left_kg"], abs=1e-9)
    assert np.array_equal(later.trajectory["t"], sol.trajectory["t"])
    assert later.resim["status"] == "ok" and later.resim["final_dV_m_s"] == pytest.approx(sol.resim["final_dV_m_s"], abs=1e-9)
    assert polish_solution(later) is later and polish_solution(plain) is plain


def test_partial_flights_give_the_whole_flights_ends_exactly(monkeypatch):
    """The polish's finite differences fly each perturbed row on from where it leaves the point's flight
    (kernels_dynamic.path_starts, speed_ends_from): the ends must be those of the whole flights, bit for bit."""
    from solver import default_problem
    from solver.network.modes.kernels_dynamic import (ARC_LANDED, END_STATUS, N_END, path_ends, path_starts,
                                                      speed_ends_from)
    from solver.network.modes.polish import PartialFlights
    from solver.network.layout import S_ALPHA, S_BETA, S_GAMMA, S_M, S_R, S_T, S_THETA, S_V
    seen = {}
    real = DynamicModel.polish

    def spy(self, states, *a, **kw):
        seen.setdefault("model", self), seen.setdefault("states", states.copy())
        return real(self, states, *a, **kw)
    monkeypatch.setattr(DynamicModel, "polish", spy)
    solve(default_problem(options={"resimulate": False}))
    model, states = seen["model"], seen["states"]
    v_f = model.problem.mission.v_f
    start = np.ascontiguousarray(states[0, [S_T, S_V, S_GAMMA, S_M, S_R, S_BETA, S_THETA]])
    radii = np.ascontiguousarray(model.radii[1:])
    c0 = np.ascontiguousarray(states[1:, S_ALPHA])

    def every_end(C):
        out = np.empty((C.shape[0], N_END))
        path_ends(start, C, radii, v_f, model.P, *model.arc_tables, out)
        return out

    def starts(c):
        at, end = np.empty((c.size, start.size)), np.empty(N_END)
        return path_starts(start, c, radii, v_f, model.P, *model.arc_tables, at, end), at, end

    def flown_from(at, first, C):
        out = np.empty((C.shape[0], N_END))
        speed_ends_from(at, first, C, radii, v_f, model.P, *model.arc_tables, out)
        return out
    partial = PartialFlights(every_end, starts, flown_from)
    rng = np.random.default_rng(7)
    first = rng.integers(0, c0.size, 40)
    C = np.repeat(c0[None], first.size, axis=0)
    for i, f in enumerate(first):   # rows that change c0 from arc f on (some past where the flight ends)
        C[i, f:] += rng.normal(0.0, 0.02, c0.size - f)
    C = np.clip(C, -model.problem.constraints.alpha_max, model.problem.constraints.alpha_max)
    whole = every_end(C)
    assert np.array_equal(partial.ends(c0[None]), every_end(c0[None]), equal_nan=True)
    assert np.array_equal(partial.ends_from(c0, first, C), whole, equal_nan=True)
    assert (whole[:, END_STATUS] == ARC_LANDED).sum() >= 10   # most rows arrive: the ends compared are flights

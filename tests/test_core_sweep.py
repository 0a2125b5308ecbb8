"""The paper-mode layer sweep against its naive twin (tests/naive.py), the optimality conditions (eqs 14-15),
a plain DAG shortest path (scipy) with a state-independent cost, goal selection, backtracking and determinism."""
from __future__ import annotations

import functools
import math

import numba
import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

import naive
from solver import Weights
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.model.constants import DEG
from solver.network.grid import range_angles
from solver.network.layout import NC, S_ALPHA, S_ALPHA_TRIM, S_GAMMA, S_M, S_T, S_V
from solver.network.modes.paper import PaperModel

# (id, grid, weights, constraints, options, other sections). Tiny grids: m 12..30, n 4..8, K 3..m.
CASES = [
    ("quad-1deg", dict(m=20, n=8, K=8, beta_max=1 * DEG), (0.2, 0.4, 0.4), dict(q_alpha_max=1e5), {}, {}),
    ("default-qa-paper-beta", dict(m=12, n=4, K=3), (0, 0.5, 0.5), {}, {}, {}),
    ("K=m-linear", dict(m=30, n=8, K=30, beta_max=10 * DEG, beta_spacing="linear", altitude_spacing="linear"),
     (1 / 3, 1 / 3, 1 / 3), dict(q_alpha_max=1e5), {}, {}),
    ("trim-mixed-spacing", dict(m=16, n=8, K=5, beta_max=3 * DEG, beta_spacing="linear"), (0, 0.5, 0.5),
     dict(q_alpha_max=1e5), dict(enforce_trim=True), {}),
    ("trim-signed", dict(m=24, n=7, K=12, beta_max=1 * DEG, altitude_spacing="linear"), (0.5, 0.25, 0.25),
     dict(q_alpha_max=1e5), dict(enforce_trim=True, paper_cost="signed"), {}),
    ("time-only", dict(m=18, n=5, K=18, beta_max=2 * DEG, beta_spacing="linear"), (1, 0, 0), {}, {}, {}),
    ("speed-only-signed", dict(m=20, n=8, K=8, beta_max=10 * DEG), (0, 1, 0), dict(q_alpha_max=1e5),
     dict(paper_cost="signed"), {}),
    ("gamma-only", dict(m=20, n=8, K=6, beta_max=10 * DEG), (0, 0, 1), dict(q_alpha_max=1e5), {}, {}),
    ("trim-wide-qa", dict(m=30, n=8, K=10, beta_max=2 * DEG), (0.2, 0.4, 0.4), dict(q_alpha_max=1e6),
     dict(enforce_trim=True), {}),
    ("a2-positive", dict(m=14, n=8, K=14, beta_max=5 * DEG, beta_spacing="linear", altitude_spacing="linear"),
     (0.1, 0.6, 0.3), dict(q_alpha_max=1e5), dict(paper_cost="signed"),
     dict(alpha_program=dict(stage2_amplitude=5 * DEG, time_constant=8.0))),
    ("raised-pad-late-t0", dict(m=22, n=8, K=4, beta_max=0.5 * DEG), (0.1, 0.6, 0.3), dict(q_alpha_max=2e4), {},
     dict(mission=dict(h0=1000.0, t0=10.0))),
    ("high-target", dict(m=26, n=8, K=9, beta_max=20 * DEG, beta_spacing="linear", altitude_spacing="linear",
                         target_altitude=300e3), (0.3, 0.3, 0.4), {}, {}, {}),
    ("default-qa-prunes", dict(m=20, n=8, K=8), (0.2, 0.4, 0.4), {}, {}, {}),
]


def make_problem(case):
    _, grid, w, con, opt, other = case
    return naive.paper_problem(grid=grid, weights=Weights.normalised(*w), constraints=con,
                               options={"resimulate": False, **opt}, **other)


def kernel_run(prob):
    """solve() with the layers' state rows captured by a 4-argument on_layer."""
    states = {}

    def grab(j, p, reached, state):
        states[j] = state.copy()
    sol = solve(prob, on_layer=grab)
    return sol, states


@pytest.fixture(scope="module")
def runs():
    out = {}
    for case in CASES:
        prob = make_problem(case)
        sol, states = kernel_run(prob)
        out[case[0]] = (prob, sol, states, naive.sweep(prob))
    return out


def label_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| / max(1, |a|) over finite entries (labels are sums of O(1) costs, signed ones cross 0)."""
    fin = np.isfinite(a)
    if not fin.any():
        return 0.0
    return float(np.max(np.abs(a[fin] - b[fin]) / np.maximum(1.0, np.abs(a[fin]))))


IDS = [c[0] for c in CASES]


@pytest.mark.parametrize("cid", IDS)
def test_naive_twin_reach_parents_and_counters(runs, cid):
    prob, sol, _, nv = runs[cid]
    p_naive = np.array(nv["p"])
    assert np.array_equal(np.isfinite(p_naive), np.isfinite(sol.labels))
    assert np.array_equal(np.array(nv["parent"]), sol.parent)
    c, k = nv["counts"], sol.summary["counters"]
    assert (c["evaluated"], c["feasible"], c["q_alpha"], c["trim"], c["stall"]) == \
        (k["evaluated"], k["feasible"], k["pruned_q_alpha"], k["pruned_trim"], k["pruned_stall"])
    assert c["evaluated"] > 0


@pytest.mark.parametrize("cid", IDS)
def test_naive_twin_labels_and_states(runs, cid):
    """Labels to 1e-12 (relative, or absolute below 1) and every reached node's state to ~1e-11."""
    prob, sol, states, nv = runs[cid]
    assert label_error(np.array(nv["p"]), sol.labels) < 1e-12
    for j in range(1, len(states)):
        for i in np.flatnonzero(np.isfinite(sol.labels[j])):
            s_n, s_k = nv["states"][j][i], states[j][i]
            for key, col in (("t", S_T), ("V", S_V), ("gamma", S_GAMMA), ("m", S_M), ("alpha", S_ALPHA)):
                assert s_k[col] == pytest.approx(s_n[key], rel=1e-11, abs=1e-11), (j, i, key)
            # near-vertical arcs high up: C_L = L / (q S) with q ~ 1e-3 Pa amplifies rounding in L
            assert s_k[S_ALPHA_TRIM] == pytest.approx(s_n["alpha_trim"], abs=1e-7), (j, i)


def test_short_vertical_arc_time_is_exact():
    """Paper grid (n = 200): the first layer is 6.3 m up; the vertical arc's dt must be dr / V0 (no cancellation
    in the chord length, which r_i^2 + r_k^2 - 2 r_i r_k cos(db) would lose to 1e-4)."""
    prob = naive.paper_problem(grid=dict(m=10, n=200, K=1))
    model = PaperModel(prob)
    l0 = model.first_layer()
    l1 = model.step(1, l0, np.zeros(NC, np.int64))
    dt = l1.state[0, S_T] - l0.state[0, S_T]
    exact = (model.radii[1] - model.radii[0]) / l0.state[0, S_V]
    assert dt == pytest.approx(exact, rel=1e-12)


def test_cases_cover_every_branch(runs):
    """The tiny cases exercise every pruning reason, both stage splits, and both reached and unreached tops."""
    tot = {k: sum(nv["counts"][k] for _, _, _, nv in runs.values()) for k in
           ("q_alpha", "trim", "stall", "split_t1", "split_t2", "feasible")}
    assert all(v > 0 for v in tot.values()), tot
    tops = [bool(np.isfinite(sol.labels[-1]).any()) for _, sol, _, _ in runs.values()]
    assert any(tops) and not all(tops)


# ------------------------------------------------------------------------------------------- eqs 14-15

@pytest.mark.parametrize("cid", IDS)
def test_optimality_conditions(runs, cid):
    """At every node: p(i,j) <= p(k,j-1) + C for every feasible arc (eq 14), = for the parent arc (eq 15),
    with C recomputed (naive code) from the states the kernel stored in layer j-1. Unreached <=> no feasible arc."""
    prob, sol, states, _ = runs[cid]
    s = naive.Setup(prob)
    p, par = sol.labels, sol.parent
    checked = 0
    for j in range(1, len(states)):
        st_prev = [dict(t=r[S_T], V=r[S_V], gamma=r[S_GAMMA], m=r[S_M]) for r in states[j - 1]]
        air = naive.air(s, s.radii[j - 1])
        for i in range(s.m):
            ks, arcs = naive.arcs_into(s, j, i, list(p[j - 1]), st_prev, air)
            costs = naive.arc_costs(s, arcs)
            feasible = [(k, c) for k, c in zip(ks, costs) if c is not None]
            if not feasible:
                assert p[j, i] == math.inf and par[j, i] == -1
                continue
            tol = 1e-12 * max(1.0, abs(p[j, i]))
            for k, c in feasible:
                assert p[j, i] <= p[j - 1, k] + c + tol, (j, i, k)                     # eq 14
                checked += 1
            c_par = dict(feasible)[par[j, i]]
            assert p[j, i] == pytest.approx(p[j - 1, par[j, i]] + c_par, abs=tol)   # eq 15
            a = arcs[ks.index(par[j, i])]
            assert states[j][i, S_V] == pytest.approx(a["V_end"], rel=1e-11)
            assert states[j][i, S_T] == pytest.approx(a["t_end"], rel=1e-11)
    assert checked > 0


# ------------------------------------------------------------------------------------------- a plain DAG

def chord_dag(prob):
    """The field-of-view DAG with chord-length weights; node id j * m + i."""
    r, b = PaperModel.layer_radii(prob), range_angles(prob)
    m, n, K = prob.grid.m, prob.grid.n, prob.grid.K
    rows, cols, w = [], [], []
    for j in range(1, n):
        for i in range(m):
            for k in range(max(0, i - K + 1), i + 1):
                d = b[i] - b[k]
                rows.append((j - 1) * m + k)
                cols.append(j * m + i)
                w.append(math.hypot(r[j] * math.cos(d) - r[j - 1], r[j] * math.sin(d)))
    return coo_matrix((w, (rows, cols)), shape=(n * m, n * m)).tocsr()


CHORD_GRIDS = [
    dict(m=12, n=5, K=4),
    dict(m=30, n=8, K=7, beta_spacing="linear", altitude_spacing="linear"),
    dict(m=25, n=6, K=25, beta_max=5 * DEG),
    dict(m=40, n=10, K=3, altitude_spacing="linear"),
    dict(m=60, n=12, K=9, beta_max=80 * DEG, beta_spacing="linear"),
]


def chord_solve(grid):
    prob = naive.paper_problem(grid=grid, options=dict(paper_cost="chord", resimulate=False),
                               constraints=dict(q_alpha_max=1e-6))   # constraints are off for the chord cost
    sol = solve(prob)
    m, n = prob.grid.m, prob.grid.n
    dist, pred = dijkstra(chord_dag(prob), directed=True, indices=0, return_predecessors=True)
    return prob, sol, dist.reshape(n, m), pred.reshape(n, m)


@functools.cache
def _chord_solved(items: tuple):
    return chord_solve(dict(items))


def chord_result(grid):
    """chord_solve(grid), computed once per grid for the tests that share it."""
    return _chord_solved(tuple(sorted(grid.items())))


def chord_error(sol, dist) -> float:
    fin = np.isfinite(dist)
    return float(np.max(np.abs(sol.labels[fin] - dist[fin]) / np.maximum(dist[fin], 1.0)))


@pytest.mark.parametrize("grid", CHORD_GRIDS)
def test_chord_cost_equals_dag_shortest_path(grid):
    prob, sol, dist, pred = chord_result(grid)
    m, n, K = prob.grid.m, prob.grid.n, prob.grid.K
    j_idx, i_idx = np.indices((n, m))
    assert np.array_equal(np.isfinite(dist), i_idx <= j_idx * (K - 1))
    assert np.array_equal(np.isfinite(sol.labels), np.isfinite(dist))
    assert chord_error(sol, dist) < 1e-9
    reached = np.isfinite(dist[1:])
    assert np.array_equal(sol.parent[1:][reached], (pred[1:] % m)[reached])
    assert sol.status == "optimal"
    assert sol.summary["counters"]["evaluated"] == sol.summary["counters"]["feasible"]


def test_chord_cost_to_1e12():
    assert max(chord_error(*chord_result(g)[1:3]) for g in CHORD_GRIDS) < 1e-12


# ------------------------------------------------------------------------------------------- goal and backtracking

def test_goal_is_the_smallest_top_label_and_path_follows_parents(runs):
    prob, sol, states, nv = runs["quad-1deg"]
    top = sol.labels[-1]
    assert np.isfinite(top).any() and sol.status == "optimal"
    assert sol.path[-1] == int(np.argmin(top))
    assert sol.path[0] == 0
    for j in range(len(sol.path) - 1, 0, -1):
        assert sol.path[j - 1] == sol.parent[j, sol.path[j]]
    goal = [nv["states"][j][int(i)] for j, i in enumerate(sol.path)]
    assert np.allclose(sol.trajectory["V"][1:], [g["V"] for g in goal[1:]], rtol=1e-7)
    assert np.allclose(sol.trajectory["t"][1:], [g["t"] for g in goal[1:]], rtol=1e-7)
    assert sol.trajectory["h"][-1] == pytest.approx(prob.target_altitude)
    assert sol.summary["goal_cost"] == pytest.approx(float(top.min()))


def test_terminal_tolerance_filters_the_goal(runs):
    base, sol0, states, _ = runs["K=m-linear"]
    top, v_f = sol0.labels[-1], base.mission.v_f
    V = states[len(states) - 1][:, S_V]
    err = np.where(np.isfinite(top), np.abs(V - v_f) / v_f, np.inf)
    goal0 = sol0.path[-1]
    better = err < err[goal0]
    assert better.any()                                  # the case has top nodes closer to V_f than its goal
    tol = 0.5 * (float(np.max(err[better])) + float(err[goal0]))
    sol = solve(base.replace(options={"speed_tolerance": tol}))
    assert sol.status == "optimal" and "within the terminal tolerances" in sol.message
    assert sol.path[-1] == int(np.argmin(np.where(err <= tol, top, np.inf))) != goal0
    tight = solve(base.replace(options={"speed_tolerance": 1e-9}))
    assert tight.status == "tolerance_not_met" and "closest" in tight.message
    assert tight.path[-1] == int(np.argmin(err))         # the closest one, in tolerance units


# ------------------------------------------------------------------------------------------- determinism

def test_same_input_same_bits_any_thread_count():
    prob = naive.paper_problem(grid=dict(m=300, n=30, K=30), options=dict(resimulate=False))
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        a, b = solve(prob), solve(prob)
        numba.set_num_threads(1)
        c = solve(prob)
    finally:
        numba.set_num_threads(threads)
    assert np.isfinite(a.labels).sum() > 300
    for other in (b, c):
        assert np.array_equal(a.labels, other.labels)
        assert np.array_equal(a.parent, other.parent)
        assert np.array_equal(a.path, other.path)
        for k, v in a.trajectory.items():
            assert np.array_equal(v, other.trajectory[k]), k
        assert a.summary["counters"] == other.summary["counters"]

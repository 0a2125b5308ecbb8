"""The Solution: files (JSON, NPZ, CSV, atomic), statuses (optimal, cancelled, infeasible), callbacks, CLI."""
from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import solver.network.solution as solution_mod
import solver.network.sweep as sweep_mod
from naive import paper_problem
from explorer.cli import STATUS_EXIT
from solver import Solution, summary_rows
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.network.layout import NS, S_BETA, S_R
from solver.model.params import pack
from solver.model.physics import atmosphere_v
from solver.network.solution import STATUSES, TRAJECTORY_COLUMNS, UNITS

REPO = Path(__file__).resolve().parent.parent
SMALL = dict(m=200, n=20, K=20)


@pytest.fixture(scope="module")
def sol():
    return solve(paper_problem(grid=SMALL))


def same(a, b) -> bool:
    """Equal values, NaN equal to NaN, for scalars, arrays, dicts and lists."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and not isinstance(b, np.ndarray):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, (np.ndarray, list, tuple)) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f"
                                                  else a == b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


# ------------------------------------------------------------------------------------------- content

def test_solution_content(sol):
    assert sol.status == "optimal" and sol.status in STATUSES
    n_pts = len(sol.trajectory["t"])
    assert n_pts == SMALL["n"]
    for c in TRAJECTORY_COLUMNS:
        assert c in UNITS and len(sol.trajectory[c]) == n_pts, c
    for key in ("flight_time_s", "final_mass_kg", "propellant_left_kg", "dV_m_s", "dV_rel", "dgamma_deg",
                "max_q_pa", "max_q_alpha", "solve_time_s", "arcs_evaluated", "arcs_per_s", "labels_reached",
                "counters", "mode"):
        assert key in sol.summary, key
    assert sol.summary["labels_reached"] == int(np.isfinite(sol.labels).sum())
    assert sol.summary["arcs_evaluated"] == sol.summary["counters"]["evaluated"] > 0
    assert sol.labels.shape == sol.parent.shape == (SMALL["n"], SMALL["m"])
    assert sol.positions.shape == (SMALL["n"], SMALL["m"], 2)
    for key in ("final_dh_m", "final_dV_m_s", "final_dgamma_deg", "max_dh_m", "status"):
        assert key in sol.resim
    assert {"t", "h", "V", "gamma", "m", "beta", "alpha"} <= set(sol.resim["flight"])
    rows = dict(summary_rows(sol))
    assert rows["status"] == "optimal" and rows["arcs evaluated"] == f"{sol.summary['arcs_evaluated']:,d}"


def test_trajectory_columns_are_consistent(sol):
    tr, prob = sol.trajectory, sol.problem
    R0 = prob.mission.R0
    assert np.allclose(tr["theta"], tr["alpha"] + tr["gamma"])
    assert np.allclose(tr["downrange"], R0 * (tr["beta"] - tr["beta"][0]))
    _, tab = pack(prob)
    rho, _, a, _ = atmosphere_v(tr["h"], tab)
    assert np.allclose(tr["q"], 0.5 * rho * tr["V"] ** 2)
    assert np.allclose(tr["mach"], tr["V"] / a)
    assert np.allclose(tr["q_alpha"], tr["q"] * tr["alpha"])
    assert tr["h"][0] == pytest.approx(0.0) and tr["h"][-1] == pytest.approx(prob.target_altitude)
    assert np.all(np.diff(tr["t"]) > 0) and np.all(np.diff(tr["h"]) > 0)
    st = tr["stage"]
    assert set(np.unique(st)) <= {0.0, 1.0, 2.0} and np.all(np.diff(st[st > 0]) >= 0)
    pos = sol.positions
    j = np.arange(len(sol.path))
    assert np.allclose(pos[j, sol.path, 0] - R0, tr["h"])
    assert np.allclose(pos[j, sol.path, 1], tr["beta"])


# ------------------------------------------------------------------------------------------- files

def test_json_npz_csv_round_trip(sol, tmp_path):
    paths = sol.save(tmp_path)
    assert {p.name for p in tmp_path.iterdir()} == {"solution.json", "solution.npz", "solution.csv"}
    assert {k: Path(v).name for k, v in paths.items()} == {"json": "solution.json", "npz": "solution.npz",
                                                         "csv": "solution.csv"}
    for load in (Solution.from_json, Solution.from_npz):
        back = load(paths["json"] if load is Solution.from_json else paths["npz"])
        assert back.status == sol.status and back.message == sol.message
        assert same(back.summary, sol.summary), load.__name__
        for c in TRAJECTORY_COLUMNS:
            assert same(back.trajectory[c], sol.trajectory[c]), (load.__name__, c)
        assert np.array_equal(back.path, sol.path)
        assert same(back.problem.to_dict(), sol.problem.to_dict())
        for k, v in sol.resim.items():
            if k != "flight":
                assert same(back.resim[k], v), k
    back = Solution.from_npz(paths["npz"])
    assert np.array_equal(back.labels, sol.labels)
    assert np.array_equal(back.parent, sol.parent)
    assert same(back.positions, sol.positions)
    for k, v in sol.resim["flight"].items():
        assert np.array_equal(back.resim["flight"][k], v), k
    with open(paths["csv"], newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [f"{c} [{UNITS[c]}]" for c in TRAJECTORY_COLUMNS]
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    assert data.shape == (len(sol.trajectory["t"]), len(TRAJECTORY_COLUMNS))
    for k, c in enumerate(TRAJECTORY_COLUMNS):
        assert same(data[:, k], np.asarray(sol.trajectory[c], float)), c


def test_a_reloaded_solution_solves_the_same_problem(sol, tmp_path):
    back = Solution.from_json(sol.to_json(tmp_path / "s.json"))
    again = solve(back.problem.replace(options={"resimulate": False}))
    assert np.array_equal(again.labels, sol.labels) and np.array_equal(again.path, sol.path)


def test_writes_are_atomic(sol, tmp_path, monkeypatch):
    """A failed write leaves the previous file intact and no temp file behind."""
    target = tmp_path / "solution.json"
    sol.to_json(target)
    before = target.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(solution_mod.os, "replace", boom)
    for write in (lambda: sol.to_json(target), lambda: sol.to_npz(tmp_path / "solution.npz"),
                  lambda: sol.to_csv(tmp_path / "solution.csv")):
        with pytest.raises(OSError, match="disk full"):
            write()
    monkeypatch.undo()
    assert target.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["solution.json"]


# ------------------------------------------------------------------------------------------- statuses

def test_cancel_between_layers():
    prob = paper_problem(grid=SMALL, options={"resimulate": False})
    ev = threading.Event()
    seen = []

    def on_layer(j, p, reached):
        seen.append(j)
        if j == 3:
            ev.set()
    s = solve(prob, on_layer=on_layer, cancel=ev)
    assert s.status == "cancelled" and "cancelled after layer 3" in s.message
    assert seen == [0, 1, 2, 3]
    assert 1 < len(s.trajectory["t"]) <= 4 and np.all(np.isfinite(s.trajectory["t"]))
    assert np.all(np.isinf(s.labels[4:]))


def test_cancel_before_start():
    ev = threading.Event()
    ev.set()
    s = solve(paper_problem(grid=SMALL, options={"resimulate": False}), cancel=ev)
    assert s.status == "cancelled" and len(s.trajectory["t"]) == 1


@pytest.mark.parametrize("sections,counter", [
    (dict(options={"enforce_trim": True}), "pruned_trim"),
    (dict(constraints={"q_alpha_max": 1e-3}), "pruned_q_alpha"),
])
def test_unreachable_goal_is_infeasible_not_an_exception(sections, counter):
    prob = paper_problem(grid=dict(m=20, n=8, K=8, beta_spacing="linear", altitude_spacing="linear"), **sections)
    s = solve(prob)
    assert s.status == "infeasible"
    assert "no label reached layer" in s.message and counter.split("_", 1)[1] in s.message
    assert s.summary["counters"][counter] > 0
    assert not np.isfinite(s.labels[-1]).any()
    n_pts = len(s.trajectory["t"])
    assert n_pts >= 1 and all(len(s.trajectory[c]) == n_pts for c in TRAJECTORY_COLUMNS)
    assert s.summary["goal_layer"] == n_pts - 1 < prob.grid.n - 1
    assert s.resim["status"]                                       # re-simulation ran or said why not


# ------------------------------------------------------------------------------------------- on_layer

def test_on_layer_called_once_per_layer_in_order():
    prob = paper_problem(grid=SMALL, options={"resimulate": False})
    calls, calls4 = [], []
    s3 = solve(prob, on_layer=lambda j, p, reached: calls.append((j, p.copy(), reached.copy())))
    s4 = solve(prob, on_layer=lambda j, p, reached, state: calls4.append((j, state.copy())))
    assert [c[0] for c in calls] == list(range(prob.grid.n))
    assert [c[0] for c in calls4] == list(range(prob.grid.n))
    for j, p, reached in calls:
        assert p.shape == (prob.grid.m,) and np.array_equal(reached, np.isfinite(p))
        assert np.array_equal(p, s3.labels[j])
    for j, state in calls4:
        assert state.shape == (prob.grid.m, NS)
        assert np.allclose(state[:, S_R], s4.positions[j, :, 0]) and np.allclose(state[:, S_BETA],
                                                                                   s4.positions[j, :, 1])
    assert np.array_equal(s3.labels, s4.labels)


def test_no_callback_means_no_callback_work(monkeypatch):
    prob = paper_problem(grid=SMALL, options={"resimulate": False})
    ref = solve(prob, on_layer=lambda j, p, r: None)

    def forbidden(*a, **k):
        raise AssertionError("_emit called without a callback")
    monkeypatch.setattr(sweep_mod, "_emit", forbidden)
    monkeypatch.setattr(sweep_mod, "_arity", forbidden)
    s = solve(prob, on_layer=None)
    assert np.array_equal(s.labels, ref.labels) and np.array_equal(s.parent, ref.parent)


# ------------------------------------------------------------------------------------------- CLI

def test_cli_solve_prints_the_summary_and_writes_files(tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "launch.py", "solve", "--grid.m", "200", "--grid.n", "20", "--grid.K", "20", "--mode", "paper",
                        "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in r.stderr
    for row in ("status", "mode", "flight time", "final mass", "max |q alpha|", "re-sim final dV", "arcs evaluated",
                "labels reached", "message"):
        assert any(line.startswith(row + " ") for line in r.stdout.splitlines()), row
    assert sorted(p.name for p in out.iterdir()) == ["solution.csv", "solution.json", "solution.npz"]
    back = Solution.from_npz(out / "solution.npz")
    assert back.labels.shape == (20, 200) and back.summary["mode"] == "paper"
    assert r.returncode == STATUS_EXIT[back.status], (back.status, r.stderr)
    status_row = next(line for line in r.stdout.splitlines() if line.startswith("status "))
    assert status_row.split() == ["status", back.status]

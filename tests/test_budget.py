"""The work budget: every request's cost is known before it starts (no sweep), bounds what the solve does, and
the command line prints it and refuses a request over it unless --yes."""
from __future__ import annotations

import time

import pytest

from explorer.cli import STATUS_EXIT, main
from solver import Budget, default_problem, estimate, estimate_arcs, load_problem, mode_of, solve
from solver.model import schema
from solver.network.modes import MODES

PAPER_4000_CUBED = ["--mode", "paper", "--grid.m", "4000", "--grid.n", "4000", "--grid.K", "4000"]
ESTIMATE_S = 0.1     # s: the most the estimate of the largest grids the schema allows may take
SOLVED = tuple(c for s, c in STATUS_EXIT.items() if s != "cancelled")   # a solve's exit codes: not 2 (bad input)


@pytest.fixture(scope="module")
def base():
    return default_problem(options={"resimulate": False})


def test_paper_estimate_is_the_sweep_s_arcs(base):
    g = dict(m=300, n=20, K=40)
    p = base.replace(options={"mode": "paper"}, grid=g)
    # node i of a layer is fed by min(i + 1, K) nodes below it, on each of the n - 1 layers above the launch
    assert estimate_arcs(p) == (g["n"] - 1) * sum(min(i + 1, g["K"]) for i in range(g["m"]))
    assert solve(p).summary["arcs_evaluated"] <= estimate_arcs(p)
    assert estimate(p).work == estimate_arcs(p)


@pytest.mark.parametrize("dynamic", [dict(layers=12, n_controls=5, max_labels=40, gamma_bins=32),
                                     dict(layers=10, n_controls=3, max_labels=5, gamma_bins=8),   # labels saturate
                                     MODES["dynamic"].interactive["dynamic"]])
def test_dynamic_estimate_bounds_the_sweep(base, dynamic):
    p = base.replace(dynamic=dynamic)
    sol = solve(p, verdict=False, polish=False)
    assert sol.summary["arcs_evaluated"] <= estimate_arcs(p)
    c = estimate(p)
    assert c.work > c.arcs * mode_of(p).arc_work(p)         # refinement, polish and the verdict's re-solves
    assert c.labels >= int((sol.labels < float("inf")).sum())


def test_rotating_estimate_bounds_the_sweep():
    p = load_problem("assets/vehicles/rotating_example.toml",
                     dynamic=dict(layers=10, n_controls=5, max_labels=30, gamma_bins=32))
    assert solve(p, verdict=False, polish=False).summary["arcs_evaluated"] <= estimate_arcs(p)


def test_estimate_is_cheap_at_the_schema_s_largest_grids(base):
    hi = {s.attr: int(s.hi) for s in schema.section_specs("dynamic") if s.kind == "int"}
    cases = [base.replace(dynamic=hi),
             base.replace(options={"mode": "paper"}, grid=dict(m=100000, n=10000, K=100000))]
    for p in cases:
        t0 = time.perf_counter()
        c = estimate(p)
        assert time.perf_counter() - t0 < ESTIMATE_S and Budget().over(c) == "work"


def test_every_documented_grid_fits_the_default_budget(base):
    rot = load_problem("assets/vehicles/rotating_example.toml")
    for p in (default_problem(), base.replace(options={"mode": "paper"}), rot,
              base.replace(dynamic=dict(layers=150, n_controls=41)),
              *(base.replace(**m.interactive) for m in MODES.values()), rot.replace(**mode_of(rot).interactive)):
        assert Budget().over(estimate(p)) is None, (mode_of(p).describe(p), estimate(p))


def test_memory_budget(base):
    p = base.replace(options={"mode": "paper"}, grid=dict(m=100000, n=60, K=1))   # few arcs, many labels
    c = estimate(p)
    assert c.work < Budget().max_arcs and Budget().over(c) == "memory"


def test_cli_prints_the_estimate_and_solves(tmp_path, capsys):
    code = main(["solve", "--mode", "paper", "--grid.m", "60", "--grid.n", "12", "--grid.K", "12", "--no-resim",
                 "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code in SOLVED and err.splitlines()[0] == "estimate: about 7.2e3 arcs", err
    assert (tmp_path / "solution.json").exists()


def test_cli_refuses_the_4000_cubed_paper_grid_without_yes(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["solve", *PAPER_4000_CUBED, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.splitlines() == [
        "estimate: about 3.2e10 arcs",
        "error: over the budget: about 3.2e10 arcs (budget 1e9, --max-arcs); lower grid.m, grid.n or grid.K, "
        "or pass --yes"]
    assert not out.exists()
    assert main(["compare", *PAPER_4000_CUBED, "--out", str(out)]) == 2   # its network solve: refused the same
    assert "over the budget: about 3.2e10 arcs" in capsys.readouterr().err and not out.exists()


def test_cli_yes_solves_over_the_budget(tmp_path, capsys):
    small = ["--mode", "paper", "--grid.m", "60", "--grid.n", "12", "--grid.K", "12", "--no-resim", "--out",
             str(tmp_path)]
    assert main(["solve", *small, "--max-arcs", "100"]) == 2
    assert main(["solve", *small, "--max-arcs", "100", "--yes"]) in SOLVED
    assert "estimate: about 7.2e3 arcs" in capsys.readouterr().err

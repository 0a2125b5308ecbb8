"""`launch.py compare` on a free insertion (solver.compare, explorer.report): the Delta III benchmark's energy-layered
network against the multi-phase collocation, their rows, orbit errors, report and figures; a failed collocation
as a row with its reason."""
from __future__ import annotations

import json

import pytest

from solver import load_problem
from solver.compare import method_row, run_all, run_phases
from solver.model.resources import VEHICLES_DIR

DELTA3 = VEHICLES_DIR / "delta3.toml"
FINAL_MASS_KG, MASS_TOL_KG = 7529.7, 1.0     # both methods' final mass on the benchmark (Betts: 7529.712 kg)
MIN_SHARE_PCT = 99.9                         # the network's final mass in % of the collocation's, at least
# The orbit each method's end must be on: a to 0.1 %, e to 0.001, i to 0.05 deg, RAAN and argp to 0.1 deg.
A_PCT, E_ABS, I_DEG, ANGLE_DEG = 0.1, 1e-3, 0.05, 0.1


@pytest.fixture(scope="module")
def delta3():
    return load_problem(DELTA3)


@pytest.fixture(scope="module")
def report(delta3, tmp_path_factory):
    from explorer.report import write_report
    out = tmp_path_factory.mktemp("compare_delta3")
    entries = run_all(delta3, log=lambda *a: None)
    return entries, write_report(delta3, entries, out), out


@pytest.mark.slow
def test_the_network_and_the_collocation_reach_the_orbit_with_the_same_mass(report):
    _, rows, _ = report
    by = {r["method"]: r for r in rows}
    assert [r["method"] for r in rows] == ["network-dynamic", "network-paper", "GA", "collocation"]
    net, col = by["network-dynamic"], by["collocation"]
    assert net["available"] and col["available"], (net["status"], col["status"])
    for r in (net, col):
        assert abs(r["final_mass_kg"] - FINAL_MASS_KG) < MASS_TOL_KG
        assert abs(r["da_pct"]) < A_PCT and abs(r["de"]) < E_ABS and abs(r["di_deg"]) < I_DEG
        assert abs(r["draan_deg"]) < ANGLE_DEG and abs(r["dargp_deg"]) < ANGLE_DEG
        assert r["within_tolerance"] and r["propellant_margin_kg"] == r["propellant_left_kg"] > 0
        assert r["dh_m"] is None and r["dV_m_s"] is None and r["dgamma_deg"] is None
        assert r["resim_status"] == "ok" and r["resim_final_dr_m"] < 1e3 and r["resim_final_dv_m_s"] < 1.0
        assert r["wall_time_s"] > 0 and r["evaluations"] > 0
    assert net["final_mass_pct_of_collocation"] >= MIN_SHARE_PCT
    # the GA and the paper mode say why they do not run
    assert not by["GA"]["available"] and "planar" in by["GA"]["status"]
    assert not by["network-paper"]["available"] and "options.mode" in by["network-paper"]["status"]


@pytest.mark.slow
def test_the_report_shows_both_methods_their_orbit_errors_and_figures(report):
    _, rows, out = report
    md = (out / "report.md").read_text()
    assert "| network-dynamic | optimal |" in md and "| collocation | Solve_Succeeded |" in md
    assert "Orbit errors" in md and "argument of perigee deg" in md
    share = next(r for r in rows if r["method"] == "network-dynamic")["final_mass_pct_of_collocation"]
    assert f"{share:.3f} % of the multi-phase collocation's" in md
    for f in ("fig_h.png", "fig_V.png", "fig_m.png", "fig_gamma.png", "fig_theta.png", "fig_q.png", "fig_2-6.png",
              "fig_ground_track.png", "fig_resim.png"):
        assert (out / f).stat().st_size > 0 and f"]({f})" in md, f
    for f in ("trajectories.npz", "comparison.md", "comparison.json"):
        assert (out / f).stat().st_size > 0, f
    assert not (out / "fig_alpha.png").exists()    # no alpha limit, and the collocation flies no alpha
    data = json.loads((out / "comparison.json").read_text())
    assert data["details"]["collocation"]["reflight"]["dr_m"] < 1e3
    assert "orbit_residual" in data["meta"]["tolerances"]


def test_a_failed_collocation_is_a_row_with_its_reason(delta3, monkeypatch):
    from explorer.report import markdown_table
    from solver.baselines import collocation_phases as cp

    def fail(problem, **options):
        raise RuntimeError("IPOPT could not start")
    monkeypatch.setattr(cp, "solve_problem", fail)
    entry = run_phases(delta3, log=lambda *a: None)
    row = method_row(delta3, entry)
    assert row["available"] is False and entry["method"] == row["method"] == "collocation"
    assert "RuntimeError: IPOPT could not start" in row["status"]
    assert "IPOPT could not start" in markdown_table([row], None)

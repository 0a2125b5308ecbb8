"""The dispersion factors data.aero_axial_scale (C_A) and data.density_scale (rho): loaded and checked like
every field, and seen by every part of the model that uses C_A or rho (docs/MODEL.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from solver import ProblemError, build_problem, default_problem, flat_values, load_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.baselines.collocation import build_model
from solver.baselines.fastsim import R_MAXQ
from solver.baselines.ga import fast_flight
from solver.model.params import P_R0, P_RHO_SCALE, pack
from solver.model.physics import atmosphere, atmosphere_fast, atmosphere_v, eom, fast_atmosphere, flight_quantities
from solver.model.problem import DataFiles, Problem, _read_csv
from solver.model.program import fly_program
from solver.model.resources import DEFAULT_AXIAL, DEFAULT_VEHICLE
from solver.model.simulate import saturate
from solver.network.layout import NC
from solver.network.modes import paper as paper_mode

DEG = math.pi / 180
KEYS = ("data.aero_axial_scale", "data.density_scale")
#: The small dynamic grid of tests/test_dynamic.py's resimulation test (about 1 s a solve).
SMALL = dict(layers=30, gamma_bins=64, n_controls=7)


@pytest.fixture(scope="module")
def base():
    return default_problem()


def _vehicle_file(tmp_path, body: str):
    path = tmp_path / "vehicle.toml"
    path.write_text(DEFAULT_VEHICLE.read_text() + "\n[data]\n" + body + "\n")
    return path


# ----------------------------------------------------------------------------- the fields

def test_defaults_are_one_and_change_nothing(base):
    assert (base.data.aero_axial_scale, base.data.density_scale) == (1.0, 1.0)
    assert pack(base)[0][P_RHO_SCALE] == 1.0


def test_the_fields_load_from_a_vehicle_file(tmp_path, base):
    prob = load_problem(_vehicle_file(tmp_path, "aero_axial_scale = 1.1\ndensity_scale = 1.05"))
    assert (prob.data.aero_axial_scale, prob.data.density_scale) == (1.1, 1.05)
    assert pack(prob)[0][P_RHO_SCALE] == 1.05
    assert {k: flat_values(prob)[k] for k in KEYS} == {"data.aero_axial_scale": 1.1, "data.density_scale": 1.05}
    assert not np.array_equal(prob.aero.cd, base.aero.cd)      # the tables were built with the scaled C_A
    assert "x 1.1" in prob.aero.source


def test_the_fields_build_from_dotted_keys(base):
    p = build_problem({"data.density_scale": 1.05}, base=base)
    assert p.data.density_scale == 1.05 and pack(p)[0][P_RHO_SCALE] == 1.05
    assert p.aero is base.aero and p.atmosphere is base.atmosphere   # rho is scaled through P, not the tables
    a = build_problem({"data.aero_axial_scale": 1.1}, base=base)
    assert a.data.aero_axial_scale == 1.1 and not np.array_equal(a.aero.cd, base.aero.cd)


@pytest.mark.parametrize("key", KEYS)
@pytest.mark.parametrize("bad", [0, -1, 20])
def test_out_of_range_is_refused_naming_the_key(key, bad, base, tmp_path):
    want = f"{key}: must be a finite number in (0, 10], got {bad!r}"
    with pytest.raises(ProblemError) as e:
        build_problem({key: bad}, base=base)
    assert str(e.value) == want and e.value.field == key
    path = _vehicle_file(tmp_path, f"{key.split('.')[1]} = {bad}")
    with pytest.raises(ProblemError) as e:
        load_problem(path)
    assert str(e.value).startswith(f"{want} ({path}, line "), str(e.value)   # and where in the file
    with pytest.raises(ProblemError, match=f"^{key}: must be"):
        base.replace(data={key.split(".")[1]: float(bad)})


def test_replace_rebuilds_the_aero_tables_only_when_c_a_changes(base):
    a = base.replace(data={"aero_axial_scale": 1.1})
    b = build_problem({"data.aero_axial_scale": 1.1}, base=base)
    np.testing.assert_array_equal(a.aero.cd, b.aero.cd)
    np.testing.assert_array_equal(a.aero.cl, b.aero.cl)
    assert base.replace(data={"density_scale": 1.05}).aero is base.aero
    assert base.replace(data=DataFiles(aero_axial_scale=1.1)).aero.source == a.aero.source
    # A saved problem keeps its (scaled) tables: from_dict does not scale them again.
    np.testing.assert_array_equal(Problem.from_dict(a.to_dict()).aero.cd, a.aero.cd)


# ----------------------------------------------------------------------------- C_A

def test_axial_scale_raises_drag_by_the_axial_part(base):
    """D = q S (C_N sin alpha + C_A cos alpha), L = q S (C_N cos alpha - C_A sin alpha): scaling C_A by 1.1
    adds 0.1 q S C_A cos alpha to the drag and takes 0.1 q S C_A sin alpha off the lift, at any fixed state."""
    scaled = build_problem({"data.aero_axial_scale": 1.1}, base=base)
    k = int(np.argmin(np.abs(base.aero.alpha - 3.0 * DEG)))     # a node of the alpha grid: C_D is exact there
    alpha = np.array([base.aero.alpha[k], 0.0])
    state = dict(t=np.array([30.0, 30.0]), h=np.array([10e3, 10e3]), V=np.array([560.0, 560.0]),
                 gamma=np.array([0.8, 0.8]), m=np.array([2e4, 2e4]), alpha=alpha)
    f0, f1 = flight_quantities(base, **state), flight_quantities(scaled, **state)
    np.testing.assert_array_equal(f0["q"], f1["q"])
    ax = _read_csv(DEFAULT_AXIAL, 2)
    ca = np.interp(f0["mach"], ax[:, 0], ax[:, 1])       # C_A is linear in Mach between the file's rows
    axial = f0["q"] * base.vehicle.reference_area * ca
    np.testing.assert_allclose(f1["drag"] - f0["drag"], 0.1 * axial * np.cos(alpha), rtol=1e-9)
    np.testing.assert_allclose(f1["lift"] - f0["lift"], -0.1 * axial * np.sin(alpha), rtol=1e-9, atol=1e-9)
    assert f1["drag"][1] == pytest.approx(1.1 * f0["drag"][1], rel=1e-12)   # at alpha = 0 the drag is all axial


# ----------------------------------------------------------------------------- rho, unit by unit

def test_density_scale_in_the_numba_atmosphere_and_eom(base):
    p = build_problem({"data.density_scale": 1.05}, base=base)
    (P0, tab), (P1, _) = pack(base), pack(p)
    fa = fast_atmosphere(tab)
    for h in (0.0, 11e3, 40e3, 120e3):
        a0, a1 = atmosphere_fast(h, P0, fa), atmosphere_fast(h, P1, fa)
        assert a1[0] == a0[0] * 1.05 and a1[1:] == a0[1:]     # p and the speed of sound unchanged
    r0, _, _, _ = atmosphere_v([5e3], tab, P0)
    r1, p1, c1, _ = atmosphere_v([5e3], tab, P1)
    assert r1[0] == r0[0] * 1.05 and (p1[0], c1[0]) == tuple(x[0] for x in atmosphere_v([5e3], tab)[1:3])
    # eom: the drag deceleration grows by 5 % (thrust and gravity terms unchanged), alpha = 0 so no lift.
    vac = base.replace(data={"density_scale": 1e-9})   # ~no air: isolates the thrust and gravity terms
    dV = {s: eom(20.0, 500.0, 1.0, 3e4, P0[P_R0] + 8e3, 0.0, 1, pack(prob)[0], *tab)[0]
          for s, prob in ((1.0, base), (1.05, p), (0.0, vac))}
    assert dV[1.05] - dV[0.0] == pytest.approx(1.05 * (dV[1.0] - dV[0.0]), rel=1e-6)
    # simulate.saturate: the q alpha limit sees the scaled q.
    q0 = 0.5 * atmosphere(8e3, *tab[:4])[0] * 1000.0 ** 2
    assert saturate(1.0, P0[P_R0] + 8e3, 1000.0, P1, tab) == pytest.approx(base.constraints.q_alpha_max / (1.05 * q0))


def test_paper_mode_layers_see_the_scaled_density(base, monkeypatch):
    got = []
    monkeypatch.setattr(paper_mode, "paper_layer", lambda *a: got.append(a[6]))
    for s in (1.0, 1.05):
        prob = build_problem({"data.density_scale": s, "options.mode": "paper", "grid.m": 20, "grid.n": 5,
                              "grid.K": 5}, base=base)
        model = paper_mode.PaperModel(prob)
        model.step(2, model.first_layer(), np.zeros(NC, np.int64))
    rho0 = atmosphere(model.radii[1] - model.P[P_R0], *model.tab[:4])[0]
    assert got == [rho0, rho0 * 1.05]


def test_program_flight_and_ga_flight_see_the_scaled_density(base):
    p = build_problem({"data.density_scale": 1.05}, base=base)
    # The eq 9 flight: its Numba RK4 (program._alpha, eom) agrees with solve_ivp (simulate) as closely as at 1.0.
    # program.py's docstring: the RK4's final states agree with solve_ivp within ~0.01 m/s.
    figs = {prob.data.density_scale: [fly_program(prob, method=m)["figures"] for m in ("rk4", "solve_ivp")]
            for prob in (base, p)}
    for s, (rk, iv) in figs.items():
        assert rk["final_V_m_s"] == pytest.approx(iv["final_V_m_s"], abs=0.05), s
        assert rk["final_altitude_m"] == pytest.approx(iv["final_altitude_m"], abs=1.0), s
    assert figs[1.05][1]["final_V_m_s"] != figs[1.0][1]["final_V_m_s"]
    # The GA's RK4 (fastsim): q at lift-off, its largest, is 5 % higher.
    x = np.array([8.0, 6.0 * DEG, 30.0, -3.0 * DEG])
    r0, r1 = fast_flight(base, x)[0], fast_flight(p, x)[0]
    assert r1[R_MAXQ] == pytest.approx(1.05 * r0[R_MAXQ], rel=1e-12)


def test_collocation_model_check_passes_with_a_density_scale(base):
    """The interpolant of log rho is built from the scaled rho and checked against it: the same error as at 1."""
    _, fq0, c0 = build_model(base)
    _, fq1, c1 = build_model(base.replace(data={"density_scale": 1.05}))
    assert c1["max_rel_err_rho"] == pytest.approx(c0["max_rel_err_rho"], rel=1e-3, abs=1e-9)
    assert c1["max_rel_err_rho"] < 1e-3
    assert (c1["max_rel_err_p"], c1["max_rel_err_a"]) == (c0["max_rel_err_p"], c0["max_rel_err_a"])
    xs = np.array([0.5, 1.0, 5.0, 0.1, 0.01])     # scaled state: 500 m/s at 10 km
    assert float(fq1(xs)) == pytest.approx(1.05 * float(fq0(xs)), rel=1e-12)


# ----------------------------------------------------------------------------- rho, a dynamic solve

@pytest.fixture(scope="module")
def solves(base):
    small = base.replace(dynamic=SMALL)
    return {s: solve(build_problem({"data.density_scale": s}, base=small), verdict=False) for s in (1.0, 1.05)}


def test_density_scale_raises_max_q_by_five_percent(solves):
    """On the default vehicle q peaks at lift-off (V0 = R0 omega_E cos(35 deg) = 381 m/s at sea level; the
    climb thins the air faster than the vehicle gains speed), where the state is fixed: the peak scales by
    1.05 to rounding. rel 1e-3 also allows a peak a step later; a peak a few seconds later (t = 5 s) already
    moves by 0.5 % because the denser air slows the climb, so a looser tolerance would hide a wrong factor."""
    a, b = solves[1.0], solves[1.05]
    assert a.status == b.status == "optimal"
    assert b.summary["max_q_pa"] == pytest.approx(1.05 * a.summary["max_q_pa"], rel=1e-3)
    assert b.summary["max_q_alpha"] <= b.problem.constraints.q_alpha_max * (1 + 1e-9)


def test_density_scale_changes_the_flight_consistently(solves):
    """The solve's arcs (kernels_dynamic via atmosphere_fast), its trajectory columns (flight_quantities) and
    its solve_ivp re-flight (simulate via eom) all use the scaled rho. Measured on this grid, the re-flight
    divergence is max_dV 2e-4 m/s at 1.0 and 2-5e-4 m/s for scales 0.9-1.1; arcs flown without the scale
    diverge by 6.6 m/s at 1.05 (seen with a stale Numba cache of kernels_dynamic). The bounds hold both
    solves to the same small level."""
    a, b = solves[1.0], solves[1.05]
    assert b.summary["final_mass_kg"] != a.summary["final_mass_kg"]
    tr = b.trajectory
    P, tab = pack(b.problem)
    rho = atmosphere_v(tr["h"], tab)[0]
    np.testing.assert_allclose(tr["q"], 0.5 * 1.05 * rho * tr["V"] ** 2, rtol=1e-12)
    np.testing.assert_allclose(tr["q_alpha"], tr["q"] * tr["alpha"], rtol=1e-12, atol=1e-9)
    for sol in (a, b):
        r = sol.resim
        assert "max_dV_m_s" in r, r["status"]
        assert r["max_dV_m_s"] < 0.01, (sol.problem.data.density_scale, r)
        assert r["max_dh_m"] < 1.0, (sol.problem.data.density_scale, r)
        assert r["max_dgamma_deg"] < 1e-3, (sol.problem.data.density_scale, r)

"""The environment's model options: [atmosphere] model (U.S. 1976 with its cubic above 86 km, or exponential),
[aero] model (tables or drag only), vehicle.reference_area and constants.mu. Each model against its formula, in
every evaluator of the air (the Numba model, the arcs' fast table, the collocation's CasADi interpolants), and
each key checked like every field (docs/MODEL.md sections 1, 4 and 5)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from solver import ProblemError, build_problem, default_problem, flat_values, load_problem
from solver.baselines.collocation import casadi_tables
from solver.model.constants import G0_M_S2, GAMMA_AIR, P_SEA_LEVEL_PA, R_AIR_J_KG_K
from solver.model.params import P_G0, P_MU, P_R0, P_S, pack
from solver.model.physics import aero_v, atmosphere, atmosphere_fast, atmosphere_v, fast_atmosphere
from solver.model.problem import AeroTables, DataFiles, ModelOptions, Problem, load_tables
from solver.model.resources import DEFAULT_VEHICLE
from solver.network.budget import estimate
from solver.network.modes import mode_of

#: rho0 (kg/m^3), H (m): the default's, and a thin, tall atmosphere to show both reach every evaluator
EXPONENTIALS = ((1.225, 7200.0), (0.02, 11100.0))
#: A small dynamic grid (about a second a solve once compiled)
SMALL = dict(layers=30, gamma_bins=64, n_controls=7)


@pytest.fixture(scope="module")
def base():
    return default_problem()


def exponential(base, rho0=1.225, H=7200.0):
    return build_problem({"atmosphere.model": "exponential", "atmosphere.density0": rho0,
                          "atmosphere.scale_height": H}, base=base)


def expected(h, rho0, H):
    """(rho, p, a, T) of the exponential model's formula: isothermal at T = p0 / (rho0 R)."""
    rho = rho0 * np.exp(-np.asarray(h, float) / H)
    T = P_SEA_LEVEL_PA / (rho0 * R_AIR_J_KG_K)
    return rho, P_SEA_LEVEL_PA * rho / rho0, math.sqrt(GAMMA_AIR * R_AIR_J_KG_K * T), T


def one_line_error(fn, key: str) -> str:
    with pytest.raises(ProblemError) as ei:
        fn()
    msg = str(ei.value)
    assert msg.startswith(f"{key}: ") and "\n" not in msg, msg
    assert ei.value.field == key
    return msg


# ------------------------------------------------------------------------- the exponential atmosphere

@pytest.mark.parametrize("rho0,H", EXPONENTIALS)
def test_exponential_atmosphere_is_the_formula(base, rho0, H):
    """From below any launch site to beyond the table's top (its end slope carries the exponential on)."""
    P, tab = pack(exponential(base, rho0, H))
    h = np.concatenate([np.linspace(-4000.0, 1.5e6, 30001), [0.0, 86000.0, 1e6, 2e6]])
    rho, p, a, T = atmosphere_v(h, tab)
    rho_x, p_x, a_x, T_x = expected(h, rho0, H)
    np.testing.assert_allclose(rho, rho_x, rtol=1e-12)
    np.testing.assert_allclose(p, p_x, rtol=1e-12)
    np.testing.assert_allclose(a, a_x, rtol=1e-14)
    np.testing.assert_allclose(T, T_x, rtol=1e-14)
    # the scalar kernel reads the same arrays
    r1, p1, a1, T1 = atmosphere(12345.0, tab.atm_h, tab.atm_t, tab.atm_logp, tab.atm_logrho)
    assert (r1, p1, a1, T1) == pytest.approx(tuple(float(np.atleast_1d(x)[0]) for x in expected(12345.0, rho0, H)),
                                             rel=1e-12)


def test_exponential_sea_level_is_the_isothermal_standard(base):
    """rho0 = 1.225 kg/m^3 with p0 = 101325 Pa is 288.15 K: the speed of sound of the 1976 sea level."""
    rho, p, a, T = (x[0] for x in atmosphere_v([0.0], pack(exponential(base))[1]))
    assert (rho, p) == (pytest.approx(1.225, rel=1e-14), pytest.approx(101325.0, rel=1e-14))
    assert T == pytest.approx(288.15, abs=1e-4) and a == pytest.approx(340.294, abs=1e-3)


@pytest.mark.parametrize("rho0,H", EXPONENTIALS)
def test_exponential_fast_table_is_the_formula(base, rho0, H):
    """The arcs' uniform table (log-linear, exact for an exponential) and its extrapolation past its top."""
    P, tab = pack(exponential(base, rho0, H))
    fa = fast_atmosphere(tab)
    h = np.linspace(-900.0, 1.2e6, 4001)
    got = np.array([atmosphere_fast(x, P, fa) for x in h])
    rho_x, p_x, a_x, _ = expected(h, rho0, H)
    np.testing.assert_allclose(got[:, 0], rho_x, rtol=1e-9)
    np.testing.assert_allclose(got[:, 1], p_x, rtol=1e-9)
    np.testing.assert_allclose(got[:, 2], a_x, rtol=1e-12)


@pytest.mark.parametrize("rho0,H", EXPONENTIALS)
def test_exponential_in_the_collocation_model(base, rho0, H):
    """The CasADi interpolants the collocations fly are sampled from the same model: the formula, and a model
    check of ~0 against the Numba model."""
    tabs, check = casadi_tables(exponential(base, rho0, H))
    h = np.linspace(-1000.0, 400e3, 2001) + 17.0
    rho_x, p_x, a_x, _ = expected(h, rho0, H)
    np.testing.assert_allclose(np.exp(np.array(tabs["log_rho"](h)).ravel()), rho_x, rtol=1e-9)
    np.testing.assert_allclose(np.exp(np.array(tabs["log_p"](h)).ravel()), p_x, rtol=1e-9)
    np.testing.assert_allclose(np.array(tabs["a_sound"](h)).ravel(), a_x, rtol=1e-12)
    assert max(check["max_rel_err_rho"], check["max_rel_err_p"], check["max_rel_err_a"]) < 1e-9, check


def test_us1976_collocation_model_check_still_passes(base):
    _, check = casadi_tables(base)
    assert check["max_rel_err_rho"] < 1e-3 and check["max_rel_err_p"] < 1e-3 and check["max_rel_err_a"] < 1e-3, check


def test_the_model_switch_builds_the_tables_again_and_back(base):
    e = exponential(base)
    assert e.atmosphere.altitude[0] < 0.0 and "exponential" in e.atmosphere.source
    np.testing.assert_array_equal(e.aero.cd, base.aero.cd)       # the aero model did not change
    back = e.replace(model={"atmosphere": "us1976"})
    np.testing.assert_array_equal(back.atmosphere.density, base.atmosphere.density)
    assert e.replace(model={"dynamics": "planar"}).atmosphere is e.atmosphere    # nothing they depend on changed
    again = build_problem({"atmosphere.scale_height": 8000.0}, base=e)
    assert atmosphere_v([8000.0], pack(again)[1])[0][0] == pytest.approx(1.225 / math.e, rel=1e-12)
    # density0 and the scale height do not build the U.S. 1976 tables again
    assert build_problem({"atmosphere.density0": 1.0}, base=base).atmosphere is base.atmosphere


def test_the_tables_follow_the_model_through_to_dict(base):
    p = build_problem({"atmosphere.model": "exponential", "aero.model": "drag_only", "aero.drag_coefficient": 0.3},
                      base=base)
    q = Problem.from_dict(p.to_dict())
    assert q.model == p.model
    np.testing.assert_array_equal(q.atmosphere.density, p.atmosphere.density)
    np.testing.assert_array_equal(q.aero.cd, p.aero.cd)


# ------------------------------------------------------------------------- the U.S. 1976 cubic above 86 km

def test_above_86_km_is_the_monotone_cubic_of_the_rows(base):
    """Between the rows log rho and log p are the PCHIP (Fritsch-Carlson) cubic of the rows: scipy's."""
    _, tab = pack(base)
    a = base.atmosphere
    h = np.linspace(a.altitude[0], a.altitude[-1], 20001)
    rho, p, _, _ = atmosphere_v(h, tab)
    np.testing.assert_allclose(np.log(rho), PchipInterpolator(a.altitude, np.log(a.density))(h), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.log(p), PchipInterpolator(a.altitude, np.log(a.pressure))(h), rtol=0, atol=1e-12)
    at_rows = atmosphere_v(a.altitude, tab)
    np.testing.assert_allclose(at_rows[0], a.density, rtol=1e-14)
    np.testing.assert_allclose(at_rows[1], a.pressure, rtol=1e-14)


def _bits(a):
    return np.asarray(a, np.float64).view(np.int64)


@pytest.mark.parametrize("kind", ["us1976", "exponential", "random", "repeats", "two_rows"])
def test_pchip_slopes_are_scipys_bit_for_bit(base, kind):
    """atmosphere.pchip_slopes (numpy, so `import solver` needs no scipy.interpolate) is the derivative of
    scipy's PchipInterpolator at the rows to the last bit: the slopes at the rows and the last row's, read off
    the last segment's polynomial; flat runs and sign changes (0 slopes) and the end slopes' limiter included."""
    from solver.model.atmosphere import exponential_rows, pchip_slopes
    rng = np.random.default_rng(7)
    cases = []
    if kind == "us1976":
        a = base.atmosphere
        cases = [(a.altitude, np.log(a.density)), (a.altitude, np.log(a.pressure))]
    elif kind == "exponential":
        for rho0, H in EXPONENTIALS + ((5.0, 2000.0),):
            r = exponential_rows(rho0, H)
            cases += [(r["altitude"], np.log(r["density"])), (r["altitude"], np.log(r["pressure"]))]
    for n in (3, 4, 7, 40) if kind in ("random", "repeats") else ():
        for _ in range(50):
            x = np.cumsum(rng.uniform(0.01, 10.0, n)) * rng.choice([1.0, 1e3, 1e5]) + rng.normal() * 1e3
            y = rng.normal(size=n) if kind == "random" else np.round(rng.normal(size=n), 1)
            cases.append((x, y))
    if kind == "two_rows":
        cases = [(np.array([86000.0, 90000.0]), np.log([6.958e-6, 3.416e-6]))]
    for x, y in cases:
        ref = PchipInterpolator(x, y).derivative()(x)
        np.testing.assert_array_equal(_bits(pchip_slopes(x, y)), _bits(ref))


def test_above_the_last_row_the_cubic_end_slope_carries_on(base):
    _, tab = pack(base)
    top = base.atmosphere.altitude[-1]
    rho = atmosphere_v([top, top + 1e5, top + 2e5], tab)[0]
    slope = PchipInterpolator(base.atmosphere.altitude, np.log(base.atmosphere.density)).derivative()(top)
    assert slope < 0
    np.testing.assert_allclose(np.log(rho[1:] / rho[0]), [1e5 * slope, 2e5 * slope], rtol=1e-12)


def test_below_the_first_row_the_closed_form_does_not_read_the_table(base):
    """The closed-form layers up to the table's first row: rows above it change nothing below."""
    h = np.linspace(0.0, 85999.0, 500)
    other = base.atmosphere.__class__(altitude=base.atmosphere.altitude, temperature=base.atmosphere.temperature,
                                      pressure=base.atmosphere.pressure * 1.5, density=base.atmosphere.density * 0.5)
    lo = atmosphere_v(h, pack(base)[1])
    lo2 = atmosphere_v(h, pack(dataclasses.replace(base, atmosphere=other))[1])
    for x, y in zip(lo, lo2):
        np.testing.assert_array_equal(x, y)


def test_a_us1976_table_must_start_where_the_closed_form_layers_end(tmp_path):
    path = tmp_path / "atm.csv"
    path.write_text("altitude_m,temperature_K,pressure_Pa,density_kg_m3\n90000,186.87,0.1836,3.416e-6\n"
                    "100000,195.08,0.03201,5.604e-7\n")
    with pytest.raises(ProblemError) as ei:
        load_tables(DataFiles(atmosphere=str(path)))
    msg = str(ei.value)
    assert msg.startswith(f"{path}, line 2: must be a first row at or below 86000 m") and "\n" not in msg, msg
    # the exponential model reads no atmosphere file
    assert load_tables(DataFiles(atmosphere=str(path)), ModelOptions(atmosphere="exponential"))[1].altitude[0] < 0


# ------------------------------------------------------------------------- drag-only aerodynamics

def test_drag_only_coefficients_everywhere(base):
    p = build_problem({"aero.model": "drag_only", "aero.drag_coefficient": 0.42}, base=base)
    assert not p.aero.lifting and base.aero.lifting
    alpha = np.radians([-179.0, -30.0, -5.0, 0.0, 3.0, 45.0, 90.0, 180.0, 250.0])
    for mach in (0.0, 0.3, 1.0, 4.5, 25.0, 150.0):
        cl, cd = aero_v(alpha, np.full(alpha.size, mach), pack(p)[1])
        assert np.all(cl == 0.0), mach
        np.testing.assert_allclose(cd, 0.42, rtol=1e-15)      # bilinear weights of a constant: rounding only
    assert "drag only" in p.aero.source


def test_drag_only_takes_the_axial_dispersion_factor(base):
    p = build_problem({"aero.model": "drag_only", "aero.drag_coefficient": 0.5, "data.aero_axial_scale": 1.1},
                      base=base)
    assert aero_v([0.1], [2.0], pack(p)[1])[1][0] == pytest.approx(0.55, rel=1e-15)


def test_aero_tables_still_refuse_a_lift_that_cannot_be_inverted(base):
    a = base.aero
    AeroTables(alpha=a.alpha, mach=a.mach, cl=np.zeros_like(a.cl), cd=a.cd)     # no lift: accepted
    bad = np.array(a.cl)
    bad[5] = bad[6]
    msg = one_line_error(lambda: AeroTables(alpha=a.alpha, mach=a.mach, cl=bad, cd=a.cd), "aero.cl")
    assert "strictly increasing in alpha" in msg


def test_the_paper_mode_refuses_drag_only(base):
    p = build_problem({"aero.model": "drag_only", "options.mode": "paper"}, base=base)
    msg = one_line_error(lambda: mode_of(p), "aero.model")
    assert "'tables'" in msg and msg.endswith("got 'drag_only'"), msg
    one_line_error(lambda: estimate(p), "aero.model")              # before any work is estimated
    assert mode_of(p.replace(options={"mode": "dynamic"})).name == "dynamic"


def test_a_drag_only_exponential_problem_solves_and_reflies(base):
    """Both new models through the dynamic network and its re-simulation (the exact model). Without lift the
    default vehicle cannot pitch over within 5000 Pa rad of q alpha (the collocation finds it unreachable too):
    the thrust alone turns it, so the limit is raised."""
    from solver.network.solve import solve
    p = build_problem({"atmosphere.model": "exponential", "aero.model": "drag_only", "aero.drag_coefficient": 0.3,
                       "constraints.q_alpha_max": 20000.0}, base=base).replace(dynamic=SMALL)
    sol = solve(p, polish=False)
    assert sol.status == "optimal", sol.status
    assert abs(sol.resim["final_dV_m_s"]) < 1.0 and abs(sol.resim["final_dgamma_deg"]) < 0.01, sol.resim


# ------------------------------------------------------------------------- vehicle.reference_area, constants.mu

def test_reference_area_overrides_the_diameter(base):
    assert pack(base)[0][P_S] == pytest.approx(math.pi * base.vehicle.reference_diameter ** 2 / 4, rel=1e-15)
    p = build_problem({"vehicle.reference_area": 4 * math.pi}, base=base)
    assert p.vehicle.reference_area == 4 * math.pi and pack(p)[0][P_S] == 4 * math.pi
    assert flat_values(p)["vehicle.reference_area"] == 4 * math.pi
    assert build_problem({"vehicle.reference_area": "auto"}, base=p).vehicle.reference_area == base.vehicle.reference_area


def test_constants_mu_sets_the_gravity_but_not_the_isp(base):
    mu = 3.986012e14
    p = build_problem({"constants.mu": mu}, base=base)
    P = pack(p)[0]
    assert p.mission.mu == mu and P[P_MU] == mu
    assert P[P_G0] == pytest.approx(mu / P[P_R0] ** 2, rel=1e-15) and p.mission.surface_gravity == P[P_G0]
    assert p.mission.v_f == pytest.approx(math.sqrt(mu / (p.mission.R0 + p.mission.h_f)), rel=1e-15)
    s = p.vehicle.stages[0]
    assert s.mass_flow == s.vacuum_thrust / (s.vacuum_isp * G0_M_S2)          # standard gravity, as before
    assert [st.mass_flow for st in p.vehicle.stages] == [st.mass_flow for st in base.vehicle.stages]
    assert base.mission.mu == base.mission.g0 * base.mission.R0 ** 2        # auto: g0 R0^2
    assert pack(base)[0][P_MU] == base.mission.mu


def test_constants_mu_must_give_a_surface_gravity_in_g0s_range(base):
    msg = one_line_error(lambda: build_problem({"constants.mu": 1e10}, base=base), "constants.mu")   # 2.5e-4 m/s^2
    assert "surface gravity" in msg and msg.endswith("got 10000000000.0"), msg


# ------------------------------------------------------------------------- bad input, one line naming the key

@pytest.mark.parametrize("key,value,allowed", [
    ("atmosphere.scale_height", -7200.0, "a finite number in [2000, 1e+06] m"),
    ("atmosphere.scale_height", 0.0, "a finite number in [2000, 1e+06] m"),
    ("atmosphere.density0", 0.0, "a finite number in [1e-06, 1000] kg/m^3"),
    ("atmosphere.model", "isa", "one of 'us1976', 'exponential'"),
    ("aero.model", "lift_only", "one of 'tables', 'drag_only'"),
    ("aero.drag_coefficient", -0.1, "a finite number in [0, 100]"),
    ("vehicle.reference_area", 0.0, "a finite number in (0, 1000] m^2, or 'auto'"),
    ("constants.mu", -1.0, "a finite number in [1000, 1e+17] m^3/s^2, or 'auto'"),
])
def test_bad_values_are_one_line_errors_naming_the_key(base, key, value, allowed):
    msg = one_line_error(lambda: build_problem({key: value}, base=base), key)
    assert msg == f"{key}: must be {allowed}, got {value!r}", msg


def test_bad_values_in_a_vehicle_file_name_the_key_and_line(tmp_path):
    path = tmp_path / "vehicle.toml"
    path.write_text(DEFAULT_VEHICLE.read_text() + '\n[atmosphere]\nmodel = "exponential"\nscale_height = -7200.0\n')
    msg = one_line_error(lambda: load_problem(path), "atmosphere.scale_height")
    assert msg.endswith(f"got -7200.0 ({path}, line {len(path.read_text().splitlines())})"), msg
    path.write_text(DEFAULT_VEHICLE.read_text() + '\n[aero]\nmodel = "lift_only"\n')
    msg = one_line_error(lambda: load_problem(path), "aero.model")
    assert "one of 'tables', 'drag_only'" in msg and "\n" not in msg


def test_the_new_tables_load_from_a_vehicle_file(tmp_path):
    path = tmp_path / "vehicle.toml"
    path.write_text(DEFAULT_VEHICLE.read_text() + '\n[atmosphere]\nmodel = "exponential"\ndensity0 = 1.2\n'
                    'scale_height = 8000.0\n\n[aero]\nmodel = "drag_only"\ndrag_coefficient = 0.5\n')
    p = load_problem(path)
    assert (p.model.atmosphere, p.model.density0, p.model.scale_height) == ("exponential", 1.2, 8000.0)
    assert (p.model.aero, p.model.drag_coefficient) == ("drag_only", 0.5)
    assert atmosphere_v([8000.0], pack(p)[1])[0][0] == pytest.approx(1.2 / math.e, rel=1e-12)

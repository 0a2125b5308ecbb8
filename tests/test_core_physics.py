"""Atmosphere (U.S. 1976), aero tables and their inversion, and eqs 1-5 in a vacuum coast."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from solver import default_problem
from solver.model.constants import DEG
from solver.network.modes.kernels_paper import coeff_at, invert_at
from solver.model.params import P_AERO_SCALE, P_MU, P_R0, P_THRUST_SCALE, pack
from solver.model.physics import _bracket, aero_coeffs, aero_v, atmosphere_v, invert_cl, invert_cl_v
from solver.model.problem import _read_csv
from solver.model.simulate import ProgramAlpha, fly

ASSETS = Path(__file__).resolve().parent.parent / "assets"


@pytest.fixture(scope="module")
def packed():
    prob = default_problem()
    P, tab = pack(prob)
    return prob, P, tab


# ------------------------------------------------------------------------------------------- atmosphere

def test_atmosphere_matches_ambiance_below_81_km(packed):
    import ambiance                        # a test dependency (pyproject [test]); missing it is a failure
    _, _, tab = packed
    h = np.concatenate([np.linspace(0.0, 81000.0, 1621), [10999.9, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0,
                                                          71000.0]])
    ref = ambiance.Atmosphere(h)
    rho, p, a, T = atmosphere_v(h, tab)
    for name, got, want in (("density", rho, ref.density), ("pressure", p, ref.pressure),
                            ("temperature", T, ref.temperature), ("speed of sound", a, ref.speed_of_sound)):
        err = np.abs(got / want - 1.0)
        assert err.max() < 1e-4, f"{name}: worst relative error {err.max():.2e} at h = {h[err.argmax()]:.0f} m"


def test_atmosphere_sea_level_values(packed):
    _, _, tab = packed
    rho, p, a, T = (x[0] for x in atmosphere_v([0.0], tab))
    assert p == pytest.approx(101325.0, rel=1e-12)
    assert T == pytest.approx(288.15, rel=1e-12)
    assert rho == pytest.approx(1.225, rel=1e-4)
    assert a == pytest.approx(340.294, rel=1e-5)


# Published U.S. Standard Atmosphere 1976 values (geometric altitude km: T K, p Pa, rho kg/m^3), typed in here
# independently of assets/atmosphere/us1976_above_86km.csv.
US1976_ROWS = {
    86: (186.87, 3.7338e-1, 6.958e-6),
    90: (186.87, 1.8359e-1, 3.416e-6),
    100: (195.08, 3.2011e-2, 5.604e-7),
    110: (240.00, 7.1042e-3, 9.708e-8),
    120: (360.00, 2.5382e-3, 2.222e-8),
    150: (634.39, 4.5422e-4, 2.076e-9),
    200: (854.56, 8.4736e-5, 2.541e-10),
    250: (941.33, 2.4767e-5, 6.073e-11),
    300: (976.01, 8.7704e-6, 1.916e-11),
    400: (995.83, 1.4518e-6, 2.803e-12),
    500: (999.24, 3.0236e-7, 5.215e-13),
    1000: (1000.00, 7.5138e-9, 3.561e-15),
}


@pytest.mark.parametrize("z_km", sorted(US1976_ROWS))
def test_atmosphere_at_1976_rows_above_86_km(packed, z_km):
    _, _, tab = packed
    T_ref, p_ref, rho_ref = US1976_ROWS[z_km]
    rho, p, a, T = (x[0] for x in atmosphere_v([z_km * 1e3], tab))
    assert rho == pytest.approx(rho_ref, rel=0.05)
    assert p == pytest.approx(p_ref, rel=0.05)
    assert T == pytest.approx(T_ref, rel=0.05)


def t_1976(z_km: float) -> float:
    """The 1976 standard's kinetic temperature above 86 km (its defining formulas, sections 1.2.5-1.2.7)."""
    if z_km <= 91.0:
        return 186.8673
    if z_km <= 110.0:                       # elliptical segment
        return 263.1905 - 76.3232 * math.sqrt(1.0 - ((z_km - 91.0) / 19.9429) ** 2)
    if z_km <= 120.0:                       # linear, 12 K/km
        return 240.0 + 12.0 * (z_km - 110.0)
    xi = (z_km - 120.0) * (6356.766 + 120.0) / (6356.766 + z_km)
    return 1000.0 - 640.0 * math.exp(-0.01875 * xi)


@pytest.mark.parametrize("z_km", [88, 95, 105, 115, 125, 130, 135, 140, 160, 175, 180, 225, 275, 350, 450, 700, 900])
def test_temperature_between_rows_within_5_percent_of_1976(packed, z_km):
    _, _, tab = packed
    T = atmosphere_v([z_km * 1e3], tab)[3][0]
    assert T == pytest.approx(t_1976(z_km), rel=0.05)


def test_t_1976_formula_reproduces_the_rows():
    """Guards the reference formula above: it must give the published row temperatures."""
    for z, (T_ref, _, _) in US1976_ROWS.items():
        assert t_1976(z) == pytest.approx(T_ref, abs=0.02)


# Published 1976 values between the rows of the asset table (km: rho, p or None).
US1976_BETWEEN = {
    95: (1.393e-6, 7.5966e-2),
    115: (4.289e-8, 4.0096e-3),
    130: (8.152e-9, 1.2505e-3),
    140: (3.831e-9, None),
    175: (6.339e-10, 1.7936e-4),
    180: (5.194e-10, None),
    350: (7.014e-12, None),
    450: (1.184e-12, None),
    600: (1.137e-13, 8.2130e-8),
    700: (3.070e-14, 3.1908e-8),
    800: (1.136e-14, 1.7036e-8),
    900: (5.759e-15, 1.0873e-8),
}
WITHIN_5_PERCENT_NOW = (95, 350, 450)   # mid-points where even log-linear interpolation of the rows is within 5 %


def _between_errors(tab, altitudes):
    bad = []
    for z in altitudes:
        rho_ref, p_ref = US1976_BETWEEN[z]
        rho, p, _, _ = atmosphere_v([z * 1e3], tab)
        for name, got, want in (("rho", rho[0], rho_ref), ("p", p[0], p_ref)):
            if want is not None and abs(got / want - 1.0) > 0.05:
                bad.append(f"{name}({z} km) off by {100 * (got / want - 1):+.0f} %")
    return bad


def test_density_between_rows_where_the_table_is_dense_enough(packed):
    _, _, tab = packed
    assert not _between_errors(tab, WITHIN_5_PERCENT_NOW)


def test_density_and_pressure_between_rows_within_5_percent(packed):
    """The monotone cubic in log rho and log p between the 19 rows (docs/MODEL.md section 5): within 1 % at
    every altitude checked; log-linear interpolation was 7.4 % high at 140 km."""
    _, _, tab = packed
    bad = _between_errors(tab, sorted(US1976_BETWEEN))
    assert not bad, "; ".join(bad)


def test_atmosphere_continuous_at_86_km(packed):
    _, _, tab = packed
    lo = atmosphere_v([86000.0 - 1e-6], tab)
    hi = atmosphere_v([86000.0], tab)
    for name, a, b in zip(("rho", "p", "a", "T"), lo, hi):
        assert abs(a[0] / b[0] - 1.0) < 1e-3, name


def test_speed_of_sound_above_86_km_is_the_86_km_value(packed):
    _, _, tab = packed
    a86 = atmosphere_v([86000.0], tab)[2][0]
    a = atmosphere_v(np.linspace(86e3, 1000e3, 50), tab)[2]
    assert np.all(a == a86)
    assert a86 == pytest.approx(math.sqrt(1.4 * 287.05287 * 186.87), rel=1e-9)


def test_atmosphere_monotone_density_and_pressure(packed):
    _, _, tab = packed
    h = np.linspace(0.0, 1000e3, 4001)
    rho, p, _, _ = atmosphere_v(h, tab)
    assert np.all(np.diff(rho) < 0) and np.all(np.diff(p) < 0)
    assert np.all(np.isfinite(rho)) and np.all(rho > 0)


# ------------------------------------------------------------------------------------------- aero

def test_aero_table_is_built_as_model_md_states(packed):
    """C_N = C_N_alpha(M) alpha, C_L = C_N cos a - C_A sin a, C_D = C_N sin a + C_A cos a, at the CSV Mach rows."""
    _, _, tab = packed
    ax = _read_csv(ASSETS / "aero" / "aero_axial.csv", 2)
    nr = _read_csv(ASSETS / "aero" / "aero_normal_slope.csv", 2)
    for mach, ca in ax:
        cna = np.interp(mach, nr[:, 0], nr[:, 1]) / DEG
        for a_deg in (-20.0, -7.5, -0.5, 0.0, 3.0, 12.5, 29.5):
            a = a_deg * DEG
            cn = cna * a
            cl, cd = aero_coeffs(a, mach, tab.aero_alpha, tab.aero_mach, tab.aero_cl, tab.aero_cd)
            assert cl == pytest.approx(cn * math.cos(a) - ca * math.sin(a), rel=1e-9, abs=1e-12)
            assert cd == pytest.approx(cn * math.sin(a) + ca * math.cos(a), rel=1e-9, abs=1e-12)


def test_aero_inversion_round_trips(packed):
    _, _, tab = packed
    alpha = np.linspace(tab.aero_alpha[0] + 1e-6, tab.aero_alpha[-1] - 1e-6, 97)
    machs = np.concatenate([tab.aero_mach, 0.5 * (tab.aero_mach[1:] + tab.aero_mach[:-1]), [0.03, 1.07, 4.9]])
    machs = machs[(machs >= tab.aero_mach[0]) & (machs <= tab.aero_mach[-1])]
    A, M = np.meshgrid(alpha, machs, indexing="ij")
    cl, _ = aero_v(A.ravel(), M.ravel(), tab)
    back, clamped = invert_cl_v(cl, M.ravel(), tab)
    assert not clamped.any()
    assert np.max(np.abs(back - A.ravel())) < 1e-9


def test_kernel_inversion_round_trips(packed):
    """The paper kernel's own inversion (invert_at with a precomputed Mach bracket) round-trips, and the alpha
    bracket it returns reads the same C_L and C_D as the table lookup at the trim alpha."""
    _, _, tab = packed
    args = (tab.aero_alpha, tab.aero_mach, tab.aero_cl, tab.aero_cd)
    for mach in (0.0, 0.35, 0.95, 1.2, 2.7, float(tab.aero_mach[-1])):
        km, wm = _bracket(mach, tab.aero_mach)
        for a in np.linspace(-29.0, 29.0, 59) * DEG:
            cl, cd = aero_coeffs(a, mach, *args)
            back, clamped, ka, wa = invert_at(cl, km, wm, tab.aero_alpha, tab.aero_cl)
            assert not clamped
            assert abs(back - a) < 1e-9
            assert coeff_at(ka, wa, km, wm, tab.aero_cl) == pytest.approx(cl, rel=1e-9, abs=1e-12)
            assert coeff_at(ka, wa, km, wm, tab.aero_cd) == pytest.approx(cd, rel=1e-9, abs=1e-12)


def test_aero_inversion_clamps_outside_the_table(packed):
    _, _, tab = packed
    lo, hi = tab.aero_alpha[0], tab.aero_alpha[-1]
    for mach in (0.2, 1.0, 3.0):
        cl_hi = aero_coeffs(hi, mach, tab.aero_alpha, tab.aero_mach, tab.aero_cl, tab.aero_cd)[0]
        cl_lo = aero_coeffs(lo, mach, tab.aero_alpha, tab.aero_mach, tab.aero_cl, tab.aero_cd)[0]
        for cl, edge in ((cl_hi * 1.5 + 1.0, hi), (1e30, hi), (cl_lo * 1.5 - 1.0, lo), (-1e30, lo)):
            a, clamped = invert_cl(cl, mach, tab.aero_alpha, tab.aero_mach, tab.aero_cl)
            assert a == edge and clamped
            km, wm = _bracket(mach, tab.aero_mach)
            a2, clamped2, ka, wa = invert_at(cl, km, wm, tab.aero_alpha, tab.aero_cl)
            assert a2 == edge and clamped2
            assert coeff_at(ka, wa, km, wm, tab.aero_cd) == pytest.approx(
                aero_coeffs(edge, mach, tab.aero_alpha, tab.aero_mach, tab.aero_cl, tab.aero_cd)[1], rel=1e-12)


def test_aero_clamps_alpha_and_mach_to_the_table(packed):
    _, _, tab = packed
    args = (tab.aero_alpha, tab.aero_mach, tab.aero_cl, tab.aero_cd)
    m_hi = float(tab.aero_mach[-1])
    assert aero_coeffs(0.1, 50.0, *args) == aero_coeffs(0.1, m_hi, *args)
    assert aero_coeffs(2.0, 1.0, *args) == aero_coeffs(float(tab.aero_alpha[-1]), 1.0, *args)
    assert aero_coeffs(-2.0, 1.0, *args) == aero_coeffs(float(tab.aero_alpha[0]), 1.0, *args)


# ------------------------------------------------------------------------------------------- eqs 1-5

def _vacuum(P):
    P = P.copy()
    P[P_AERO_SCALE] = 0.0
    P[P_THRUST_SCALE] = 0.0
    return P


def test_unpowered_vacuum_arc_conserves_energy_and_angular_momentum(packed):
    prob, P0, tab = packed
    P = _vacuum(P0)
    y0 = [7500.0, 5.0 * DEG, 1000.0, P[P_R0] + 300e3, 0.0]
    t0 = 1000.0                                    # after stage-2 burnout: no staging event on the way
    t_eval = np.linspace(t0, t0 + 2000.0, 401)[1:]
    fl = fly(prob, ProgramAlpha(P), t0, y0, t0 + 2000.0, t_eval=t_eval, P=P, tab=tab)
    assert fl.status == "ok" and fl.t[-1] == pytest.approx(t0 + 2000.0)
    V, gam, m, r, beta = fl.y.T
    assert np.ptp(r) > 200e3                       # a real arc: it climbs and falls hundreds of km
    E = 0.5 * V ** 2 - P[P_MU] / r
    H = r * V * np.cos(gam)
    assert np.max(np.abs(E / E[0] - 1.0)) < 1e-6
    assert np.max(np.abs(H / H[0] - 1.0)) < 1e-6
    assert np.all(np.diff(beta) > 0)
    assert np.all(m[1:] == m[0])                   # no mass flow with thrust off


def test_powered_flight_does_not_conserve_energy(packed):
    """The conservation check above can fail: with thrust on, specific energy grows."""
    prob, P0, tab = packed
    P = P0.copy()
    P[P_AERO_SCALE] = 0.0
    y0 = [7500.0, 5.0 * DEG, 5000.0, P[P_R0] + 300e3, 0.0]
    t1 = float(prob.vehicle.t1)
    fl = fly(prob, ProgramAlpha(P), t1 + 1.0, y0, t1 + 50.0, P=P, tab=tab)
    V, _, m, r, _ = fl.y.T
    E = 0.5 * V ** 2 - P[P_MU] / r
    assert E[-1] - E[0] > 1e5 and m[-1] < m[0]

"""The atmosphere models' tables, in plain arrays: the exponential model's rows and the cubic's slopes.

`physics.atmosphere` evaluates the U.S. 1976 closed-form layers below a table's first row and a monotone
cubic (PCHIP) in log p and log rho between its rows (docs/MODEL.md, section 5). Both models are such a table:
"us1976" is the standard's published rows from 86 km (assets/atmosphere/), "exponential" rows of
rho = rho0 exp(-h / H) that start below any launch site, so the closed-form layers never apply to it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .constants import (GAMMA_AIR, G0_M_S2, NUMBA_OPTS, P_SEA_LEVEL_PA, R_AIR_J_KG_K, R_EARTH_GEOPOT_M,
                        T_SEA_LEVEL_K)

EXP_TABLE_BOTTOM_M = -5000.0     # m; below every launch site, the impact altitude and the collocation's grid
EXP_TABLE_TOP_M = 1_000_000.0    # m; above it the cubic's end slope, exact here, carries on
EXP_ROWS = 6                     # log rho is linear in h: the cubic is exact on any rows


def exponential_rows(density0: float, scale_height: float) -> dict[str, np.ndarray]:
    """Rows (altitude m, T K, p Pa, rho kg/m^3) of rho = rho0 exp(-h / H), isothermal: p = p0 rho / rho0 with
    p0 the sea-level pressure (it only sets the nozzles' back-pressure), T = p0 / (rho0 R)."""
    h = np.concatenate([[EXP_TABLE_BOTTOM_M], np.linspace(0.0, EXP_TABLE_TOP_M, EXP_ROWS - 1)])
    ratio = np.exp(-h / scale_height)
    temperature = P_SEA_LEVEL_PA / (density0 * R_AIR_J_KG_K)
    return dict(altitude=h, temperature=np.full(h.size, temperature), pressure=P_SEA_LEVEL_PA * ratio,
                density=density0 * ratio)


def log_interpolant(altitude: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(n, 2) contiguous array of log(values) and its PCHIP (Fritsch-Carlson) slope d/dh at each row, what
    `physics.atmosphere` interpolates. The slopes keep the cubic monotone between rows, so rho and p never
    rise with altitude, and reproduce a log-linear (exponential) table exactly."""
    y = np.log(np.asarray(values, np.float64))
    h = np.asarray(altitude, np.float64)
    return np.ascontiguousarray(np.column_stack([y, pchip_slopes(h, y)]))


def _pchip_end(h0, h1, m0, m1):
    """One-sided three-point end slope, zeroed or limited to 3 m0 where it would break the monotony."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if np.sign(m0) != np.sign(m1) and abs(d) > 3.0 * abs(m0):
        return 3.0 * m0
    return d


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """d/dx at each x of the PCHIP (Fritsch-Butland) cubic through (x, y): bit for bit
    scipy.interpolate.PchipInterpolator(x, y).derivative()(x). Here in numpy because scipy.interpolate (with
    the scipy.special and scipy.optimize it pulls in) costs a few tenths of a second at `import solver`, for
    slopes needed once a table. The same float operations in the same order, including the last row's slope,
    which scipy reads off the last segment's derivative polynomial, not the Hermite slope the segment was built
    from (tests/test_env_models.py compares the two)."""
    hk = x[1:] - x[:-1]
    mk = (y[1:] - y[:-1]) / hk
    dk = np.zeros_like(y)
    if y.size == 2:   # two rows: the line through them
        dk[:] = mk[0]
    else:
        smk = np.sign(mk)
        flat = (smk[1:] != smk[:-1]) | (mk[1:] == 0) | (mk[:-1] == 0)
        w1 = 2 * hk[1:] + hk[:-1]
        w2 = hk[1:] + 2 * hk[:-1]
        with np.errstate(divide="ignore", invalid="ignore"):   # where a secant is 0: masked by `flat`
            whmean = (w1 / mk[:-1] + w2 / mk[1:]) / (w1 + w2)
        dk[1:-1][~flat] = 1.0 / whmean[~flat]
        dk[0] = _pchip_end(hk[0], hk[1], mk[0], mk[1])
        dk[-1] = _pchip_end(hk[-1], hk[-2], mk[-1], mk[-2])
    # The last segment's Hermite cubic, c3 s^3 + c2 s^2 + d s + y, differentiated and evaluated at its right end
    # term by term from the constant up, as scipy's piecewise-polynomial evaluation does.
    dx, slope = hk[-1], mk[-1]
    t = (dk[-2] + dk[-1] - 2 * slope) / dx
    c3 = t / dx
    c2 = (slope - dk[-2]) / dx - t
    out = dk + 0.0   # scipy's sums start at +0.0
    out[-1] = 0.0 + dk[-2] + (2.0 * c2) * dx + (3.0 * c3) * (dx * dx)
    return out


# U.S. 1976, geopotential layer bases (m) and lapse rates (K/m) up to 84.852 km (= 86 km geometric).
_HB = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0, 84852.0])
_LB = np.array([-6.5e-3, 0.0, 1.0e-3, 2.8e-3, 0.0, -2.8e-3, -2.0e-3, 0.0])
_G0_M0_OVER_R = G0_M_S2 / R_AIR_J_KG_K     # K/m; g0 M0 / R* of the 1976 standard


def _layer_bases():
    tb = np.empty(8)
    pb = np.empty(8)
    tb[0], pb[0] = T_SEA_LEVEL_K, P_SEA_LEVEL_PA
    for k in range(7):
        dh = _HB[k + 1] - _HB[k]
        tb[k + 1] = tb[k] + _LB[k] * dh
        if _LB[k] == 0.0:
            pb[k + 1] = pb[k] * math.exp(-_G0_M0_OVER_R * dh / tb[k])
        else:
            pb[k + 1] = pb[k] * (tb[k + 1] / tb[k]) ** (-_G0_M0_OVER_R / _LB[k])
    return tb, pb


_TB, _PB = _layer_bases()


@njit(**NUMBA_OPTS)
def _log_cubic(k, w, dh, y):
    """The cubic Hermite interpolant of y[:, 0] with slopes y[:, 1] at fraction w of segment k (length dh)."""
    w2 = w * w
    u = 1.0 - w
    u2 = u * u
    return ((1.0 + 2.0 * w) * u2 * y[k, 0] + w * u2 * dh * y[k, 1]
            + w2 * (3.0 - 2.0 * w) * y[k + 1, 0] - w2 * u * dh * y[k + 1, 1])


@njit(**NUMBA_OPTS)
def atmosphere(h, atm_h, atm_t, atm_logp, atm_logrho):
    """(rho kg/m^3, p Pa, a m/s, T K) at geometric altitude h (m), unscaled: multiply rho by P[P_RHO_SCALE].

    Below the table's first row the U.S. 1976 closed-form layers (the packaged table starts at their top, 86 km;
    the exponential model's below the launch); from it up log p and log rho are the cubic of the (n, 2) arrays
    atm_logp, atm_logrho (value, slope per metre: AtmosphereTable.log_pressure), continued along the last row's
    slope above the table, and T is linear between rows, held above."""
    if h < atm_h[0]:
        hg = R_EARTH_GEOPOT_M * h / (R_EARTH_GEOPOT_M + h)
        k = 0
        while k < 6 and hg >= _HB[k + 1]:
            k += 1
        tb = _TB[k]
        lb = _LB[k]
        dh = hg - _HB[k]
        if lb == 0.0:
            temp = tb
            p = _PB[k] * math.exp(-_G0_M0_OVER_R * dh / tb)
        else:
            temp = tb + lb * dh
            p = _PB[k] * (temp / tb) ** (-_G0_M0_OVER_R / lb)
        rho = p / (R_AIR_J_KG_K * temp)
        a = math.sqrt(GAMMA_AIR * R_AIR_J_KG_K * temp)
        return rho, p, a, temp
    n = atm_h.shape[0]
    if h >= atm_h[n - 1]:
        up = h - atm_h[n - 1]
        p = math.exp(atm_logp[n - 1, 0] + up * atm_logp[n - 1, 1])
        rho = math.exp(atm_logrho[n - 1, 0] + up * atm_logrho[n - 1, 1])
        temp = atm_t[n - 1]
    else:
        k = np.searchsorted(atm_h, h, side="right") - 1
        if k > n - 2:   # h is NaN: stay inside the arrays
            k = n - 2
        dh = atm_h[k + 1] - atm_h[k]
        w = (h - atm_h[k]) / dh
        p = math.exp(_log_cubic(k, w, dh, atm_logp))
        rho = math.exp(_log_cubic(k, w, dh, atm_logrho))
        temp = atm_t[k] + w * (atm_t[k + 1] - atm_t[k])
    # docs/MODEL.md: above 86 km the speed of sound keeps its 86 km value (the exponential model's is constant).
    a = math.sqrt(GAMMA_AIR * R_AIR_J_KG_K * atm_t[0])
    return rho, p, a, temp

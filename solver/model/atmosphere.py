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
from scipy.interpolate import PchipInterpolator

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
    slope = PchipInterpolator(h, y).derivative()(h)
    return np.ascontiguousarray(np.column_stack([y, slope]))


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

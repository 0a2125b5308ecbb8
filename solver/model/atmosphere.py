"""The atmosphere models' tables, in plain arrays: the exponential model's rows and the cubic's slopes.

`physics.atmosphere` evaluates the U.S. 1976 closed-form layers below a table's first row and a monotone
cubic (PCHIP) in log p and log rho between its rows (docs/MODEL.md, section 5). Both models are such a table:
"us1976" is the standard's published rows from 86 km (assets/atmosphere/), "exponential" rows of
rho = rho0 exp(-h / H) that start below any launch site, so the closed-form layers never apply to it.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from .constants import P_SEA_LEVEL_PA, R_AIR_J_KG_K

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

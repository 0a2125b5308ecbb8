"""The margin polish of the dynamic arc models (docs/MODEL.md section 10): the optimiser they share.

An optimal path's commands get a smooth correction alpha_k + sum_i c_i phi_i(t_k) (hat functions phi_i evenly
spaced in time over the arcs after the vertical rise); the model flies it to the speed event V = V_f (not the
tangent top layer) and SLSQP minimises that end time, i.e. maximises the stage-2 propellant left, subject to
h = h_f and gamma = gamma_f there. The model supplies the flight; this module the basis and the search.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

POLISH_MAX_ITERATIONS = 25    # SLSQP iterations at most, planar (measured: docs/MODES.md)
POLISH_MAX_ITERATIONS_3D = 60  # ... over the rotating Earth: its steeper start needs more (measured, 50 deg: 25 -> none kept)
POLISH_FD_STEP = 1e-4         # rad, the finite-difference step of its gradients
POLISH_ALTITUDE_TOL_M = 1.0   # m: a polished end farther than this from the target altitude is not kept
POLISH_GAMMA_FRACTION = 0.01  # ... nor one off in gamma by more than this fraction of the tolerance
POLISH_RESTORE_EVALUATIONS = 60  # least-squares evaluations that bring SLSQP's last point onto the end conditions
POLISH_TAIL_POINTS = 4096     # points recorded on the polished flight's last segment, at most
LIVE_FRACTION = 0.99          # of alpha_max: inside the kernels' aim (TRACK_FRACTION = 0.995 of the limit)


def hat_basis(t_start: np.ndarray, t_hold: float, k: int) -> np.ndarray | None:
    """(arcs, k) hat functions evenly spaced in time over the arcs starting at or after t_hold (the vertical
    rise's end), 0 before; None when fewer than two arcs are free or k < 1."""
    free = np.flatnonzero(t_start >= t_hold)
    if k <= 0 or free.size < 2:
        return None
    t = t_start[free]
    tau = (t - t[0]) / max(t[-1] - t[0], 1e-9)
    basis = np.zeros((t_start.size, k))
    basis[free] = (np.maximum(0.0, 1.0 - np.abs(tau[:, None] - np.linspace(0.0, 1.0, k)[None, :]) * (k - 1))
                   if k > 1 else 1.0)
    return basis


def live_commands(commands: np.ndarray, alpha_max: float) -> np.ndarray:
    """The commands moved just inside the alpha the arcs fly at most (kernels_dynamic.TRACK_FRACTION of
    alpha_max): beyond it a small change flies the same arc, and the polish's finite differences see no
    gradient there (measured: three of eight knots dead on the rotating explorer preset at 50 deg, where the
    polish then kept nothing). The rotating model starts from them; the planar one from its commands as
    they are (measured on the family: from these, member 12 kept 91.9 % of the collocation margin instead of
    97.2 %, 00 and 02 gained 0.2 and 2.3 kg)."""
    lim = LIVE_FRACTION * alpha_max
    return np.clip(commands, -lim, lim)


def best_commands(base: np.ndarray, basis: np.ndarray, span: float, end_of: Callable, r_top: float,
                  gamma_f: float, tol_g: float, t_ref: float, max_iterations: int = POLISH_MAX_ITERATIONS):
    """(commands, SLSQP result) of the earliest acceptable end found, or None.

    end_of(commands) -> None (the flight failed) or (t_end, r_end, gamma_end). Acceptable: within
    POLISH_ALTITUDE_TOL_M of r_top, POLISH_GAMMA_FRACTION of the gamma tolerance, and earlier than t_ref (the
    unpolished path's end). Every flight tried is a candidate: SLSQP's last iterate need not be one.
    """
    from scipy.optimize import least_squares, minimize
    k = basis.shape[1]
    memo: dict = {}
    best = [t_ref, None]

    def commands(c):
        return np.clip(base + basis @ c, -span, span)

    def flight(c):
        key = c.tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = end = end_of(commands(c))
            if end is not None and acceptable(end) and end[0] < best[0]:
                best[:] = [end[0], c.copy()]
        return memo[key]

    def acceptable(end):
        return abs(end[1] - r_top) <= POLISH_ALTITUDE_TOL_M and abs(end[2] - gamma_f) <= POLISH_GAMMA_FRACTION * tol_g

    def end_time(c):
        end = flight(c)
        return t_ref + 100.0 if end is None else end[0]

    def misses(c):   # h - h_f per km and gamma - gamma_f per tolerance at the end
        end = flight(c)
        return np.array([-10.0, -10.0]) if end is None else np.array([(end[1] - r_top) / 1e3, (end[2] - gamma_f) / tol_g])

    fit = minimize(end_time, np.zeros(k), method="SLSQP", bounds=[(-span, span)] * k,
                   constraints=[dict(type="eq", fun=misses)],
                   options=dict(maxiter=max_iterations, ftol=1e-6, eps=POLISH_FD_STEP))
    end = flight(fit.x)
    if end is None or not acceptable(end):
        # SLSQP stopped short of the end conditions: a few Gauss-Newton steps on them alone, from there.
        scale = np.array([1e3 / POLISH_ALTITUDE_TOL_M, 1.0 / POLISH_GAMMA_FRACTION])
        least_squares(lambda c: misses(c) * scale, fit.x, diff_step=POLISH_FD_STEP,
                      max_nfev=POLISH_RESTORE_EVALUATIONS, bounds=(-span, span))
    return None if best[1] is None else (commands(best[1]), fit)


def polish_info(fit, knots: int, gain_kg: float, dr_m: float, dgamma_rad: float, change: np.ndarray) -> dict:
    """The summary's `polish` entry."""
    return dict(knots=int(knots), gain_kg=float(gain_kg), iterations=int(fit.nit), path_flights=int(fit.nfev),
                converged=bool(fit.success), end_altitude_error_m=float(dr_m),
                end_gamma_error_deg=float(np.degrees(dgamma_rad)), max_change_deg=float(np.degrees(np.max(np.abs(change)))))

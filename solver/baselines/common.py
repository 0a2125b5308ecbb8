"""Shared pieces of the baselines: initial state, trajectory columns, terminal figures, re-simulation divergence."""
from __future__ import annotations

import math

import numpy as np

from ..model.constants import TARGET_ALTITUDE_TOLERANCE_M
from ..model.params import pack
from ..model.physics import event_times
from ..model.problem import Problem
from ..model.simulate import divergence, flight_arrays, fly
from ..model.trajectory import build_trajectory, propellant_left


def within_target(problem: Problem, h: float, V: float, gamma: float) -> bool:
    """Whether a final state (h m, V m/s, gamma rad) is on the target: within TARGET_ALTITUDE_TOLERANCE_M of
    its altitude and within the problem's speed and flight-path tolerances (Problem.tolerances)."""
    mi = problem.mission
    tol_v, tol_g = problem.tolerances
    return bool(abs(h - problem.target_altitude) <= TARGET_ALTITUDE_TOLERANCE_M and abs(V - mi.v_f) <= tol_v * mi.v_f
                and abs(gamma - mi.gamma_f) <= tol_g)


def trajectory_from_states(problem: Problem, t, y, alpha, theta=None) -> dict:
    """The reported columns (as in solver.model.trajectory.TRAJECTORY_COLUMNS) from t, y = (V, gamma, m, r, beta),
    alpha and optionally the attitude theta (default gamma + alpha); theta_dot is pitch_rate(t, theta)."""
    y = np.asarray(y, float)
    wp = dict(t=np.asarray(t, float), V=y[:, 0], gamma=y[:, 1], m=y[:, 2], r=y[:, 3], beta=y[:, 4],
              alpha=np.asarray(alpha, float))
    if theta is not None:
        wp["theta"] = np.asarray(theta, float)
    return build_trajectory(problem, wp)


def terminal_summary(problem: Problem, traj: dict) -> dict:
    """Flight time, final mass, terminal errors, max q, max |q alpha|, max |d theta/dt|, propellant left and margin."""
    mi = problem.mission
    t_f, m_f, V_f, g_f, h_f = (float(traj[k][-1]) for k in ("t", "m", "V", "gamma", "h"))
    left = propellant_left(problem, pack(problem)[0], t_f, m_f)
    within = within_target(problem, h_f, V_f, g_f)
    qa = np.abs(np.asarray(traj["q_alpha"]))
    return dict(flight_time_s=t_f - float(traj["t"][0]), final_time_s=t_f, final_mass_kg=m_f, final_altitude_m=h_f,
                final_V_m_s=V_f, final_gamma_deg=math.degrees(g_f), dh_m=h_f - problem.target_altitude,
                dV_m_s=V_f - mi.v_f, dV_rel=(V_f - mi.v_f) / mi.v_f, dgamma_deg=math.degrees(g_f - mi.gamma_f),
                max_q_pa=float(np.max(traj["q"])), max_q_alpha=float(np.max(qa)),
                q_alpha_limit=problem.constraints.q_alpha_max,
                q_alpha_violation=float(max(np.max(qa) - problem.constraints.q_alpha_max, 0.0)),
                max_abs_alpha_deg=float(np.degrees(np.max(np.abs(traj["alpha"])))),
                propellant_left_kg=left, within_tolerance=within,
                propellant_margin_kg=left if within else None,
                downrange_m=float(traj["downrange"][-1]),
                max_pitch_rate_deg_s=math.degrees(float(np.max(np.abs(traj["theta_dot"])))) if "theta_dot" in traj
                else math.nan,
                pitch_rate_limit_deg_s=math.degrees(lim) if (lim := problem.constraints.pitch_rate_max) is not None
                else math.nan)


def safe_t_eval(te, control, P, t_start: float, t_end: float) -> np.ndarray:
    """t_eval for solver.simulate.fly: the given times plus every break (the staging events, control switches)
    inside (t_start, t_end] and t_end itself, so the re-flight is sampled at the control switches and the end."""
    br = np.concatenate([np.asarray(te, float), np.asarray(control.breaks, float), event_times(P), [t_end]])
    br = np.unique(br)
    return br[(br > t_start) & (br <= t_end)]


REFLIGHT_SAMPLE_S = 0.1     # s, output spacing of a re-flight (where q*alpha is sampled)


def resimulate_baseline(problem: Problem, t_ref, y_ref, control, t_end: float, P=None, tab=None):
    """Re-fly `control` from y_ref[0] with solver.simulate.fly (rtol 1e-10) to t_end, the method's final time.

    Returns (resim, reflight, reflight_trajectory):
    - resim: the divergence from the reference states y_ref (V, gamma, m, r, beta) at the times t_ref that
      the re-flight reached; keys as Solution.resim (final_* at the last compared time, max_* over all).
    - reflight: terminal_summary of the re-flown trajectory at t_end (its own terminal errors, q*alpha
      sampled every 0.1 s and at every control switch), plus its status.
    """
    if P is None:
        P, tab = pack(problem)
    t_ref = np.asarray(t_ref, float)
    y_ref = np.asarray(y_ref, float)
    t0 = float(t_ref[0])
    te = safe_t_eval(np.concatenate([t_ref, np.arange(t0 + REFLIGHT_SAMPLE_S, t_end, REFLIGHT_SAMPLE_S)]), control,
                     P, t0, float(t_end))
    fl = fly(problem, control, t0, y_ref[0], float(t_end), t_eval=te, P=P, tab=tab)
    ft, fy, fa = fl.t, fl.y, fl.alpha
    idx = np.minimum(np.searchsorted(ft, t_ref), ft.size - 1)
    ok = np.abs(ft[idx] - t_ref) < 1e-9
    dup = np.zeros_like(ok)
    dup[1:] = np.diff(t_ref) == 0     # the reference's post-drop row at t1
    ok &= ~dup
    d = fy[idx[ok], :4] - y_ref[ok, :4]
    n = int(ok.sum())
    resim = dict(status=fl.status, points_compared=n, t_end_s=float(ft[-1]))
    if n >= 2:
        resim.update(divergence(d, y_ref[ok][-1, 0]))
    else:
        resim["status"] = f"re-simulation ended early ({fl.status})"
    resim["flight"] = flight_arrays(fl)
    traj = trajectory_from_states(problem, ft, fy, fa)
    refl = terminal_summary(problem, traj)
    refl["status"] = fl.status
    return resim, refl, traj
